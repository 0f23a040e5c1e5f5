#include "ct/io/raw_json.hpp"

#include <fcntl.h>
#include <fmt/core.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <vector>

#include "ct/io/atomic_file.hpp"

namespace ct::io {

namespace {

using json = nlohmann::json;

constexpr std::uintmax_t kMaxSidecarBytes = 1u << 20;

std::string describe(const Shape& s, DType t) { return fmt::format("shape {} of {}", to_string(s), dtype_name(t)); }

void byteswap_inplace(void* data, std::size_t count, std::size_t size) {
  auto* p = static_cast<unsigned char*>(data);
  if (size == 2) {
    for (std::size_t i = 0; i < count; ++i, p += 2) std::swap(p[0], p[1]);
  } else if (size == 4) {
    for (std::size_t i = 0; i < count; ++i, p += 4) {
      std::swap(p[0], p[3]);
      std::swap(p[1], p[2]);
    }
  }
}

// Reads a whole small text file (a sidecar or a header); InputError when missing, not regular or too large.
std::string read_small_file(const fs::path& p, std::uintmax_t max_bytes) {
  std::error_code ec;
  if (!fs::exists(p, ec)) throw InputError("'" + p.string() + "' does not exist");
  if (!fs::is_regular_file(p, ec)) throw InputError("'" + p.string() + "' is not a regular file");
  auto size = fs::file_size(p, ec);
  if (ec) throw InputError("cannot read '" + p.string() + "': " + ec.message());
  if (size > max_bytes)
    throw InputError(fmt::format("'{}' has {} bytes, more than the {} a header may have", p.string(), size, max_bytes));
  std::ifstream f(p, std::ios::binary);
  std::string s(static_cast<std::size_t>(size), '\0');
  if (!f.read(s.data(), static_cast<std::streamsize>(size))) throw InputError("cannot read '" + p.string() + "'");
  return s;
}

index_t positive_extent(const json& v, const std::string& source, const char* what) {
  if (v.is_number_unsigned()) {
    auto u = v.get<std::uint64_t>();
    if (u > 0 && u <= (std::uint64_t(1) << 40)) return static_cast<index_t>(u);
  } else if (v.is_number_integer()) {
    auto i = v.get<std::int64_t>();
    if (i > 0 && i <= (std::int64_t(1) << 40)) return i;
  }
  throw InputError(fmt::format("'{}': {} must be a positive integer, found {}", source, what, v.dump()));
}

double positive_mm(const json& v, const std::string& source) {
  if (v.is_number()) {
    double d = v.get<double>();
    if (d > 0 && std::isfinite(d)) return d;
  }
  throw InputError(fmt::format("'{}': voxel_size_mm must be a positive number, found {}", source, v.dump()));
}

class RawReader final : public SlabReader {
 public:
  RawReader(VolumeInfo info, int fd, RawLayout layout) : SlabReader(std::move(info)), fd_(fd), layout_(layout) {}
  ~RawReader() override { ::close(fd_); }

 protected:
  void read_impl(index_t z0, index_t n, void* dst) override {
    const std::uint64_t slice = static_cast<std::uint64_t>(info_.shape.ny * info_.shape.nx) * dtype_size(info_.dtype);
    std::uint64_t off = layout_.header_bytes + static_cast<std::uint64_t>(z0) * slice;
    std::uint64_t left = static_cast<std::uint64_t>(n) * slice;
    char* p = static_cast<char*>(dst);
    while (left > 0) {
      std::size_t chunk = static_cast<std::size_t>(std::min<std::uint64_t>(left, std::uint64_t(1) << 30));
      ssize_t r = ::pread(fd_, p, chunk, static_cast<off_t>(off));
      if (r < 0) {
        if (errno == EINTR) continue;
        throw InputError(fmt::format("cannot read '{}' at byte {}: {}", info_.source, off, std::strerror(errno)));
      }
      if (r == 0)
        throw InputError(fmt::format("'{}' is truncated: ends at byte {} while reading slices [{}, {}) (expected {} "
                                     "bytes in all)",
                                     info_.source, off, z0, z0 + n, layout_.header_bytes + info_.bytes()));
      p += r;
      off += static_cast<std::uint64_t>(r);
      left -= static_cast<std::uint64_t>(r);
    }
    if (layout_.byte_order != native_byte_order() && dtype_size(info_.dtype) > 1)
      byteswap_inplace(dst, static_cast<std::size_t>(n * info_.shape.ny * info_.shape.nx), dtype_size(info_.dtype));
  }

 private:
  int fd_;
  RawLayout layout_;
};

}  // namespace

// ---------------------------------------------------------------------------------------------- sidecar

Sidecar parse_sidecar(std::string_view text, const std::string& source) {
  json j = json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) throw InputError("'" + source + "' is not valid JSON");
  if (!j.is_object()) throw InputError("'" + source + "' is not a JSON object (expected {\"shape\": [nz, ny, nx], ...})");
  Sidecar s;
  if (auto it = j.find("shape"); it != j.end()) {
    if (!it->is_array() || it->size() != 3)
      throw InputError(fmt::format("'{}': shape must be [nz, ny, nx], found {}", source, it->dump()));
    s.shape = Shape{positive_extent((*it)[0], source, "shape[0] (nz)"), positive_extent((*it)[1], source, "shape[1] (ny)"),
                    positive_extent((*it)[2], source, "shape[2] (nx)")};
    checked_volume_bytes(*s.shape, DType::u8, source);  // the voxel count must fit in 63 bits
  }
  if (auto it = j.find("dtype"); it != j.end()) {
    if (!it->is_string()) throw InputError(fmt::format("'{}': dtype must be a string, found {}", source, it->dump()));
    try {
      s.dtype = parse_dtype(it->get<std::string>());
    } catch (const ParameterError&) {
      throw InputError(fmt::format("'{}': dtype {} is not supported (expected uint8, uint16, uint32 or float32)",
                                   source, it->dump()));
    }
  }
  if (auto it = j.find("voxel_size_mm"); it != j.end()) {
    if (it->is_array()) {
      if (it->size() == 3)
        s.spacing = Spacing{positive_mm((*it)[0], source), positive_mm((*it)[1], source), positive_mm((*it)[2], source)};
      else if (it->size() == 1)
        s.spacing = Spacing::isotropic(positive_mm((*it)[0], source));
      else
        throw InputError(fmt::format("'{}': voxel_size_mm must be a number or [z, y, x], found {}", source, it->dump()));
    } else {
      s.spacing = Spacing::isotropic(positive_mm(*it, source));
    }
  }
  if (auto it = j.find("byte_order"); it != j.end()) {
    if (it->is_string() && it->get<std::string>() == "little")
      s.byte_order = ByteOrder::little;
    else if (it->is_string() && it->get<std::string>() == "big")
      s.byte_order = ByteOrder::big;
    else
      throw InputError(fmt::format("'{}': byte_order must be \"little\" or \"big\", found {}", source, it->dump()));
  }
  if (auto it = j.find("header_bytes"); it != j.end()) {
    if (it->is_number_unsigned() && it->get<std::uint64_t>() < (std::uint64_t(1) << 62))
      s.header_bytes = it->get<std::uint64_t>();
    else if (it->is_number_integer() && it->get<std::int64_t>() == 0)
      s.header_bytes = 0;
    else
      throw InputError(fmt::format("'{}': header_bytes must be a non-negative integer, found {}", source, it->dump()));
  }
  return s;
}

Sidecar read_sidecar(const fs::path& json_file) {
  return parse_sidecar(read_small_file(json_file, kMaxSidecarBytes), json_file.string());
}

fs::path sidecar_path_for(const fs::path& raw_file) { return fs::path(raw_file.string() + ".json"); }

std::optional<fs::path> find_sidecar(const fs::path& data_path) {
  std::error_code ec;
  fs::path base = data_path;
  if (base.has_filename() == false) base = base.parent_path();  // "folder/" -> "folder"
  fs::path a = sidecar_path_for(base);
  if (fs::is_regular_file(a, ec)) return a;
  if (fs::is_directory(base, ec)) {
    fs::path b = base / "volume.json";
    if (fs::is_regular_file(b, ec)) return b;
    return std::nullopt;
  }
  if (base.has_extension()) {
    fs::path b = base;
    b.replace_extension(".json");
    if (b != base && fs::is_regular_file(b, ec)) return b;
  }
  return std::nullopt;
}

// ---------------------------------------------------------------------------------------------- reading

std::unique_ptr<SlabReader> open_raw(const fs::path& file, const RawLayout& layout, Format format) {
  const std::string src = file.string();
  std::error_code ec;
  if (!fs::exists(file, ec)) throw InputError("'" + src + "' does not exist");
  if (!fs::is_regular_file(file, ec)) throw InputError("'" + src + "' is not a regular file");
  const std::uint64_t data = checked_volume_bytes(layout.shape, layout.dtype, src);
  const std::uint64_t expected = layout.header_bytes + data;
  int fd = ::open(file.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw InputError(fmt::format("cannot open '{}': {}", src, std::strerror(errno)));
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    int e = errno;
    ::close(fd);
    throw InputError(fmt::format("cannot stat '{}': {}", src, std::strerror(e)));
  }
  const auto found = static_cast<std::uint64_t>(st.st_size);
  const std::string what = layout.header_bytes
                               ? fmt::format("{} header bytes + {}", layout.header_bytes, describe(layout.shape, layout.dtype))
                               : describe(layout.shape, layout.dtype);
  if (found != expected) {
    ::close(fd);
    if (found == 0) throw InputError(fmt::format("'{}' is empty (expected {} bytes for {})", src, expected, what));
    if (found < expected)
      throw InputError(fmt::format("'{}' is truncated: expected {} bytes for {}, found {} ({} missing)", src, expected,
                                   what, found, expected - found));
    throw InputError(fmt::format("'{}' is oversized: expected {} bytes for {}, found {} ({} too many: wrong shape or "
                                 "dtype, or a header not declared)",
                                 src, expected, what, found, found - expected));
  }
  VolumeInfo info;
  info.shape = layout.shape;
  info.dtype = layout.dtype;
  info.spacing = layout.spacing_known ? layout.spacing : Spacing{};
  info.spacing_known = layout.spacing_known;
  info.source = src;
  info.format = format;
  info.detail = fmt::format("{}-endian, {} header bytes", layout.byte_order == ByteOrder::little ? "little" : "big",
                            layout.header_bytes);
  return std::make_unique<RawReader>(std::move(info), fd, layout);
}

std::unique_ptr<SlabReader> open_raw_json(const fs::path& file, const OpenOptions& opts) {
  fs::path data = file;
  std::optional<fs::path> side;
  std::string ext = file.extension().string();
  for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".json") {
    side = file;
    fs::path q = file;
    q.replace_extension();  // vol.raw.json -> vol.raw ; vol.json -> vol
    data = q.has_extension() ? q : fs::path(q.string() + ".raw");
    // "vol.tif.json", "vol.h5.json": the sidecar of a self-describing file, which its own reader opens.
    std::error_code ec2;
    if (fs::exists(data, ec2) && detect_format(data) != Format::raw && detect_format(data) != Format::nikon)
      return open_volume(data, opts);
  } else {
    side = find_sidecar(file);
  }
  std::error_code ec;
  if (!fs::exists(data, ec))
    throw InputError("'" + data.string() + "' does not exist" +
                     (side ? " (named by sidecar '" + side->string() + "')" : std::string()));

  RawLayout L;
  L.byte_order = opts.byte_order;
  L.header_bytes = opts.header_bytes;
  if (side) {
    Sidecar s = read_sidecar(*side);
    const std::string ss = side->string();
    if (s.shape && opts.shape && *s.shape != *opts.shape)
      throw InputError(fmt::format("'{}' says shape {}, but {} was given", ss, to_string(*s.shape), to_string(*opts.shape)));
    if (s.dtype && opts.dtype && *s.dtype != *opts.dtype)
      throw InputError(fmt::format("'{}' says dtype {}, but {} was given", ss, dtype_name(*s.dtype), dtype_name(*opts.dtype)));
    if (!s.shape && !opts.shape) throw InputError("'" + ss + "' gives no shape [nz, ny, nx] for '" + data.string() + "'");
    if (!s.dtype && !opts.dtype) throw InputError("'" + ss + "' gives no dtype for '" + data.string() + "'");
    L.shape = s.shape ? *s.shape : *opts.shape;
    L.dtype = s.dtype ? *s.dtype : *opts.dtype;
    if (s.byte_order) L.byte_order = *s.byte_order;
    if (s.header_bytes) L.header_bytes = *s.header_bytes;
    if (s.spacing) {
      L.spacing = *s.spacing;
      L.spacing_known = true;
    }
  } else {
    if (!opts.shape || !opts.dtype)
      throw InputError("'" + data.string() + "' has no sidecar ('" + sidecar_path_for(data).string() + "' or '" +
                       fs::path(data).replace_extension(".json").string() +
                       "') and no shape and dtype were given for it as a headerless raw file");
    L.shape = *opts.shape;
    L.dtype = *opts.dtype;
  }
  if (opts.spacing) {
    L.spacing = *opts.spacing;
    L.spacing_known = true;
  }
  auto r = open_raw(data, L, Format::raw);
  if (opts.spacing) r->set_spacing(*opts.spacing);
  r->set_reject_nan(opts.reject_nan);
  return r;
}

// ---------------------------------------------------------------------------------------------- writing

namespace {

class RawJsonWriter final : public SlabWriter {
 public:
  RawJsonWriter(const fs::path& raw_file, VolumeInfo info, const WriteOptions& opts)
      : SlabWriter(std::move(info)), raw_(raw_file), side_(sidecar_path_for(raw_file)), sync_(opts.fsync) {
    // Reserve the whole file first: a disk too small fails now, not after hours of rendering. Writing then
    // fills the reserved space from byte 0 (filesystems without fallocate() are written without it).
    if (::fallocate(raw_.fd(), 0, 0, static_cast<off_t>(info_.bytes())) != 0 && errno != EOPNOTSUPP && errno != ENOSYS)
      throw ResourceError(fmt::format("cannot write '{}': cannot reserve {} bytes for it: {}", raw_file.string(),
                                      info_.bytes(), std::strerror(errno)));
  }

 protected:
  void write_impl(const AnyView& v) override {
    const std::size_t row = static_cast<std::size_t>(v.shape().nx) * dtype_size(v.dtype());
    if (v.contiguous()) {
      raw_.write_all(v.data(), row * static_cast<std::size_t>(v.shape().ny * v.shape().nz));
      return;
    }
    const std::size_t rows_per_buf = std::max<std::size_t>(1, (std::size_t(4) << 20) / std::max<std::size_t>(row, 1));
    buf_.resize(rows_per_buf * row);
    std::size_t filled = 0;
    for (index_t i = 0; i < v.shape().nz; ++i)
      for (index_t j = 0; j < v.shape().ny; ++j) {
        std::memcpy(buf_.data() + filled * row, v.row(i, j), row);
        if (++filled == rows_per_buf) {
          raw_.write_all(buf_.data(), filled * row);
          filled = 0;
        }
      }
    if (filled) raw_.write_all(buf_.data(), filled * row);
  }

  void commit_impl() override {
    json j;
    j["shape"] = {info_.shape.nz, info_.shape.ny, info_.shape.nx};
    j["dtype"] = std::string(dtype_name(info_.dtype));
    j["voxel_size_mm"] = {info_.spacing.z_mm, info_.spacing.y_mm, info_.spacing.x_mm};
    j["byte_order"] = native_byte_order() == ByteOrder::little ? "little" : "big";
    const std::string text = j.dump(2) + "\n";
    side_.write_all(text.data(), text.size());
    raw_.commit(sync_);
    try {
      side_.commit(sync_);
    } catch (...) {
      ::unlink(raw_.final_path().c_str());  // no data without its sidecar
      throw;
    }
  }

 private:
  AtomicFile raw_, side_;
  bool sync_;
  std::vector<char> buf_;
};

}  // namespace

std::unique_ptr<SlabWriter> open_raw_json_writer(const fs::path& raw_file, Shape shape, DType dtype, Spacing spacing,
                                                 const WriteOptions& opts) {
  VolumeInfo info;
  info.shape = shape;
  info.dtype = dtype;
  info.spacing = spacing;
  info.spacing_known = true;
  info.source = raw_file.string();
  info.format = Format::raw;
  return std::make_unique<RawJsonWriter>(raw_file, std::move(info), opts);
}

void write_raw_json(const fs::path& raw_file, AnyView v, const WriteOptions& opts) {
  auto w = open_raw_json_writer(raw_file, v.shape(), v.dtype(), v.spacing(), opts);
  w->write(v);
  w->commit();
}

}  // namespace ct::io
