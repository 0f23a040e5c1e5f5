#include "ct/io/reader.hpp"

#include <fmt/core.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>

#include "ct/io/hdf5.hpp"
#include "ct/io/nikon.hpp"
#include "ct/io/raw_json.hpp"
#include "ct/io/tiff.hpp"

namespace ct::io {

std::string_view format_name(Format f) {
  switch (f) {
    case Format::automatic: return "automatic";
    case Format::raw: return "raw";
    case Format::tiff: return "tiff";
    case Format::tiff_stack: return "tiff-stack";
    case Format::hdf5: return "hdf5";
    case Format::nikon: return "nikon";
  }
  return "?";
}

// ---------------------------------------------------------------------------------------------- SlabReader

void SlabReader::check_range(index_t z0, index_t n) const {
  if (z0 < 0 || n < 0 || z0 > info_.shape.nz - n)
    throw ParameterError(fmt::format("slab [{}, {}) is outside the {} slices of '{}'", z0, z0 + n, info_.shape.nz,
                                     info_.source));
}

void SlabReader::read(index_t z0, index_t n, void* dst) {
  check_range(z0, n);
  if (n == 0) return;
  read_impl(z0, n, dst);
  if (reject_nan_ && info_.dtype == DType::f32) {
    const index_t ny = info_.shape.ny, nx = info_.shape.nx;
    VolumeView<const float> v(static_cast<const float*>(dst), {n, ny, nx}, nx, nx * ny);
    if (auto p = find_first_nan(v))
      throw InputError(fmt::format("'{}' holds NaN at (z, y, x) = ({}, {}, {}); NaN volumes are rejected",
                                   info_.source, (*p)[0] + z0, (*p)[1], (*p)[2]));
  }
  bytes_read_.fetch_add(static_cast<std::uint64_t>(n * info_.shape.ny * info_.shape.nx) * dtype_size(info_.dtype),
                        std::memory_order_relaxed);
}

AnyVolume SlabReader::read_all() {
  const index_t nz = info_.shape.nz;
  switch (info_.dtype) {
    case DType::u8: return read_slab<std::uint8_t>(0, nz);
    case DType::u16: return read_slab<std::uint16_t>(0, nz);
    case DType::u32: return read_slab<std::uint32_t>(0, nz);
    case DType::f32: return read_slab<float>(0, nz);
  }
  throw InputError("'" + info_.source + "': unknown dtype");
}

VolumeView<const std::uint16_t> SlabBufferU16::read(SlabReader& r, index_t z0, index_t n) {
  const VolumeInfo& info = r.info();
  if (info.dtype != DType::u16 && info.dtype != DType::u8)
    throw InputError(fmt::format("'{}' holds {} voxels; 8- or 16-bit integer CT data expected", info.source,
                                 dtype_name(info.dtype)));
  const index_t plane = info.shape.ny * info.shape.nx;
  // (a range outside the volume is refused by read() before it writes)
  const auto count = static_cast<std::size_t>(std::clamp<index_t>(n, 0, info.shape.nz) * plane);
  if (wide_.size() < count) wide_.resize(count);
  if (info.dtype == DType::u16) {
    r.read(z0, n, wide_.data());
  } else {
    if (narrow_.size() < count) narrow_.resize(count);
    r.read(z0, n, narrow_.data());
    std::copy_n(narrow_.data(), count, wide_.data());
  }
  return VolumeView<const std::uint16_t>(wide_.data(), {n, info.shape.ny, info.shape.nx}, info.shape.nx, plane,
                                         info.spacing, {z0, 0, 0});
}

Volume<std::uint16_t> read_slab_u16(SlabReader& r, index_t z0, index_t n) {
  if (r.info().dtype == DType::u16) return r.read_slab<std::uint16_t>(z0, n);
  if (r.info().dtype == DType::u8) return Volume<std::uint16_t>::copy_of(r.read_slab<std::uint8_t>(z0, n).view());
  throw InputError(fmt::format("'{}' holds {} voxels; 8- or 16-bit integer CT data expected", r.info().source,
                               dtype_name(r.info().dtype)));
}

void SlabReader::set_spacing(Spacing s) {
  if (!(s.z_mm > 0 && s.y_mm > 0 && s.x_mm > 0) || !std::isfinite(s.z_mm) || !std::isfinite(s.y_mm) ||
      !std::isfinite(s.x_mm))
    throw ParameterError(fmt::format("voxel size ({}, {}, {}) mm for '{}' must be positive and finite", s.z_mm,
                                     s.y_mm, s.x_mm, info_.source));
  info_.spacing = s;
  info_.spacing_known = true;
}

// ---------------------------------------------------------------------------------------------- detection

namespace {
std::string lower_ext(const fs::path& p) {
  std::string e = p.extension().string();
  for (auto& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e;
}

bool is_tiff_magic(const unsigned char* b, std::size_t n) {
  if (n < 4) return false;
  return (b[0] == 'I' && b[1] == 'I' && (b[2] == 42 || b[2] == 43) && b[3] == 0) ||
         (b[0] == 'M' && b[1] == 'M' && b[2] == 0 && (b[3] == 42 || b[3] == 43));
}

bool has_hdf5_signature(const fs::path& p) {
  static const unsigned char sig[8] = {0x89, 'H', 'D', 'F', '\r', '\n', 0x1a, '\n'};
  std::ifstream f(p, std::ios::binary);
  for (std::streamoff off : {0, 512, 1024, 2048}) {
    unsigned char b[8];
    f.clear();
    f.seekg(off);
    if (!f.read(reinterpret_cast<char*>(b), 8)) return false;
    if (std::memcmp(b, sig, 8) == 0) return true;
  }
  return false;
}
}  // namespace

Format detect_format(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    // A raw file named through its sidecar may be missing while the sidecar exists: report the data file.
    throw InputError("'" + path.string() + "' does not exist");
  }
  if (fs::is_directory(path, ec)) return Format::tiff_stack;
  const std::string e = lower_ext(path);
  if (e == ".raw" || e == ".bin" || e == ".json") return Format::raw;
  if (e == ".tif" || e == ".tiff") return Format::tiff;
  if (e == ".h5" || e == ".hdf5" || e == ".hdf" || e == ".he5") return Format::hdf5;
  if (e == ".vol" || e == ".xtekvolume" || e == ".vgi") return Format::nikon;
  unsigned char b[4] = {0, 0, 0, 0};
  std::ifstream f(path, std::ios::binary);
  f.read(reinterpret_cast<char*>(b), 4);
  if (is_tiff_magic(b, static_cast<std::size_t>(f.gcount()))) return Format::tiff;
  if (has_hdf5_signature(path)) return Format::hdf5;
  return Format::raw;
}

std::unique_ptr<SlabReader> open_volume(const fs::path& path, const OpenOptions& opts) {
  Format f = opts.format == Format::automatic ? detect_format(path) : opts.format;
  switch (f) {
    case Format::raw: return open_raw_json(path, opts);
    case Format::tiff: return open_tiff(path, opts);
    case Format::tiff_stack: return open_tiff_stack(path, opts);
    case Format::hdf5: return open_hdf5(path, opts);
    case Format::nikon: return open_nikon(path, opts);
    case Format::automatic: break;
  }
  throw ParameterError("no reader for format " + std::string(format_name(f)));
}

AnyVolume read_volume(const fs::path& path, const OpenOptions& opts) { return open_volume(path, opts)->read_all(); }

std::uint64_t checked_volume_bytes(Shape s, DType t, const std::string& source) {
  if (s.nz <= 0 || s.ny <= 0 || s.nx <= 0)
    throw InputError(fmt::format("'{}': shape {} must have positive extents", source, to_string(s)));
  std::int64_t a = 0, b = 0;
  if (__builtin_mul_overflow(s.nz, s.ny, &a) || __builtin_mul_overflow(a, s.nx, &b) ||
      __builtin_mul_overflow(b, static_cast<std::int64_t>(dtype_size(t)), &a))
    throw InputError(fmt::format("'{}': shape {} of {} is too large (over 2^63 bytes)", source, to_string(s),
                                 dtype_name(t)));
  return static_cast<std::uint64_t>(a);
}

std::optional<std::array<index_t, 3>> find_first_nan(VolumeView<const float> v) {
  for (index_t i = 0; i < v.nz(); ++i)
    for (index_t j = 0; j < v.ny(); ++j) {
      const float* r = v.row(i, j);
      bool any = false;
      for (index_t k = 0; k < v.nx(); ++k) any |= std::isnan(r[k]);  // branch-free scan, then locate
      if (any)
        for (index_t k = 0; k < v.nx(); ++k)
          if (std::isnan(r[k])) return std::array<index_t, 3>{i, j, k};
    }
  return std::nullopt;
}

void check_no_nan(VolumeView<const float> v, const std::string& source) {
  if (auto p = find_first_nan(v))
    throw InputError(fmt::format("'{}' holds NaN at (z, y, x) = ({}, {}, {}); NaN volumes are rejected", source,
                                 (*p)[0] + v.offset().z, (*p)[1] + v.offset().y, (*p)[2] + v.offset().x));
}

// ---------------------------------------------------------------------------------------------- AnyView

AnyView::AnyView(const AnyVolume& v) {
  *this = std::visit([](const auto& x) { return AnyView(x.view()); }, v);
}

AnyView AnyView::slab(index_t z0, index_t n) const {
  if (z0 < 0 || n < 0 || z0 > shape_.nz - n)
    throw ParameterError(fmt::format("slab [{}, {}) is outside a view of {} slices", z0, z0 + n, shape_.nz));
  AnyView s = *this;
  s.data_ = static_cast<const char*>(data_) + z0 * stride_z_ * index_t(dtype_size(dtype_));
  s.shape_.nz = n;
  return s;
}

// ---------------------------------------------------------------------------------------------- SlabWriter

SlabWriter::SlabWriter(VolumeInfo info) : info_(std::move(info)) {
  const Shape& s = info_.shape;
  if (s.nz <= 0 || s.ny <= 0 || s.nx <= 0)
    throw ParameterError(fmt::format("cannot write '{}': shape {} must have positive extents", info_.source,
                                     to_string(s)));
  const Spacing& v = info_.spacing;
  if (!(v.z_mm > 0 && v.y_mm > 0 && v.x_mm > 0) || !std::isfinite(v.z_mm) || !std::isfinite(v.y_mm) ||
      !std::isfinite(v.x_mm))
    throw ParameterError(fmt::format("cannot write '{}': voxel size ({}, {}, {}) mm must be positive and finite",
                                     info_.source, v.z_mm, v.y_mm, v.x_mm));
}

void SlabWriter::write(AnyView slab) {
  if (committed_) throw ParameterError("writer for '" + info_.source + "' is already committed");
  if (failed_) throw ResourceError("writer for '" + info_.source + "' failed earlier; nothing will be written");
  if (slab.dtype() != info_.dtype)
    throw ParameterError(fmt::format("writing '{}': slab of {} into a {} file", info_.source, dtype_name(slab.dtype()),
                                     dtype_name(info_.dtype)));
  const Shape& s = slab.shape();
  if (s.ny != info_.shape.ny || s.nx != info_.shape.nx || s.nz < 0 || s.nz > info_.shape.nz - next_z_)
    throw ParameterError(fmt::format("writing '{}': slab of shape {} at z = {} does not fit a volume of shape {}",
                                     info_.source, to_string(s), next_z_, to_string(info_.shape)));
  if (s.nz == 0) return;
  try {
    write_impl(slab);
  } catch (...) {
    failed_ = true;
    throw;
  }
  next_z_ += s.nz;
}

void SlabWriter::commit() {
  if (committed_) return;
  if (failed_) throw ResourceError("writer for '" + info_.source + "' failed earlier; nothing was written");
  if (next_z_ != info_.shape.nz)
    throw ParameterError(fmt::format("writing '{}': only {} of {} slices were written", info_.source, next_z_,
                                     info_.shape.nz));
  try {
    commit_impl();
  } catch (...) {
    failed_ = true;
    throw;
  }
  committed_ = true;
}

std::unique_ptr<SlabWriter> open_writer(const fs::path& path, Shape shape, DType dtype, Spacing spacing,
                                        const WriteOptions& opts) {
  const std::string e = lower_ext(path);
  if (e == ".raw" || e == ".bin") return open_raw_json_writer(path, shape, dtype, spacing, opts);
  if (e == ".tif" || e == ".tiff") return open_tiff_writer(path, shape, dtype, spacing, opts);
  if (e == ".h5" || e == ".hdf5" || e == ".hdf") return open_hdf5_writer(path, shape, dtype, spacing, opts);
  throw ParameterError("cannot choose a volume format for '" + path.string() +
                       "' (expected extension .raw, .tif, .tiff, .h5 or .hdf5)");
}

void write_volume(const fs::path& path, AnyView v, const WriteOptions& opts) {
  auto w = open_writer(path, v.shape(), v.dtype(), v.spacing(), opts);
  w->write(v);
  w->commit();
}

}  // namespace ct::io
