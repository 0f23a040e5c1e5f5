#include "ct/io/tiff.hpp"

#include <fmt/core.h>
#include <tiffio.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "ct/io/atomic_file.hpp"
#include "ct/io/raw_json.hpp"

namespace ct::io {

namespace {

// libtiff messages are collected per handle (TIFFOpenExt), never printed: they end up in the exception text.
struct TiffLog {
  std::string error;
  std::string io_warning;  // "IO error during reading of <tag>": the file ends inside a directory's values
};
int on_error(TIFF*, void* user, const char* module, const char* fmt, va_list ap) {
  auto* log = static_cast<TiffLog*>(user);
  char buf[512];
  std::vsnprintf(buf, sizeof buf, fmt, ap);
  if (log->error.empty()) log->error = (module && *module ? std::string(module) + ": " : std::string()) + buf;
  return 1;
}
int on_warning(TIFF*, void* user, const char* module, const char* fmt, va_list ap) {
  auto* log = static_cast<TiffLog*>(user);
  char buf[512];
  std::vsnprintf(buf, sizeof buf, fmt, ap);
  if (log->io_warning.empty() && std::strstr(buf, "IO error"))
    log->io_warning = (module && *module ? std::string(module) + ": " : std::string()) + buf;
  return 1;
}

TIFF* tiff_open(const fs::path& p, const char* mode, TiffLog* log) {
  TIFFOpenOptions* o = TIFFOpenOptionsAlloc();
  TIFFOpenOptionsSetErrorHandlerExtR(o, on_error, log);
  TIFFOpenOptionsSetWarningHandlerExtR(o, on_warning, log);
  TIFF* t = TIFFOpenExt(p.c_str(), mode, o);
  TIFFOpenOptionsFree(o);
  return t;
}

struct TiffCloser {
  void operator()(TIFF* t) const {
    if (t) TIFFClose(t);
  }
};
using TiffPtr = std::unique_ptr<TIFF, TiffCloser>;

std::string libtiff_says(const TiffLog& log) { return log.error.empty() ? std::string() : " (libtiff: " + log.error + ")"; }

// The layout of one page.
struct Page {
  std::uint32_t width = 0, height = 0;
  DType dtype = DType::u8;
  bool tiled = false;
  std::uint32_t tile_w = 0, tile_h = 0, rows_per_strip = 0;
  std::uint16_t compression = COMPRESSION_NONE;
  bool same_as(const Page& o) const { return width == o.width && height == o.height && dtype == o.dtype; }
  std::string text() const { return fmt::format("width {} height {} {}", width, height, dtype_name(dtype)); }
};

constexpr std::uint64_t kMaxTileBytes = std::uint64_t(256) << 20;

// Reads and checks the current directory of `t`. `where` names the page for messages ("'f' page 3").
Page read_page_layout(TIFF* t, const std::string& where, std::uint64_t file_size, TiffLog& log) {
  if (!log.io_warning.empty()) {
    const std::string w = log.io_warning;
    log.io_warning.clear();
    throw InputError(where + " is truncated: its directory points beyond the end of the file (libtiff: " + w + ")");
  }
  Page p;
  std::uint16_t spp = 1, bps = 1, fmt_ = SAMPLEFORMAT_UINT, photometric = PHOTOMETRIC_MINISBLACK;
  if (!TIFFGetField(t, TIFFTAG_IMAGEWIDTH, &p.width) || !TIFFGetField(t, TIFFTAG_IMAGELENGTH, &p.height) ||
      p.width == 0 || p.height == 0)
    throw InputError(where + " has no valid image size");
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLESPERPIXEL, &spp);
  TIFFGetFieldDefaulted(t, TIFFTAG_BITSPERSAMPLE, &bps);
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLEFORMAT, &fmt_);
  if (spp != 1)
    throw InputError(fmt::format("{} has {} samples per pixel (expected 1: a grayscale volume)", where, spp));
  if (TIFFGetField(t, TIFFTAG_PHOTOMETRIC, &photometric) && photometric != PHOTOMETRIC_MINISBLACK &&
      photometric != PHOTOMETRIC_MINISWHITE)
    throw InputError(fmt::format("{} has photometric interpretation {} (expected grayscale: 0 or 1)", where, photometric));
  if (fmt_ == SAMPLEFORMAT_UINT && bps == 8)
    p.dtype = DType::u8;
  else if (fmt_ == SAMPLEFORMAT_UINT && bps == 16)
    p.dtype = DType::u16;
  else if (fmt_ == SAMPLEFORMAT_UINT && bps == 32)
    p.dtype = DType::u32;
  else if (fmt_ == SAMPLEFORMAT_IEEEFP && bps == 32)
    p.dtype = DType::f32;
  else {
    const char* kind = fmt_ == SAMPLEFORMAT_INT ? "signed integer" : fmt_ == SAMPLEFORMAT_IEEEFP ? "float"
                       : fmt_ == SAMPLEFORMAT_UINT ? "unsigned integer" : "unknown-format";
    throw InputError(fmt::format("{} holds {}-bit {} samples (expected uint8, uint16, uint32 or float32)", where, bps,
                                 kind));
  }
  TIFFGetFieldDefaulted(t, TIFFTAG_COMPRESSION, &p.compression);
  if (!TIFFIsCODECConfigured(p.compression))
    throw InputError(fmt::format("{} uses compression {}, which this libtiff cannot decode", where, p.compression));
  const std::uint64_t es = dtype_size(p.dtype);
  p.tiled = TIFFIsTiled(t);
  std::uint32_t nstriles = 0;
  if (p.tiled) {
    if (!TIFFGetField(t, TIFFTAG_TILEWIDTH, &p.tile_w) || !TIFFGetField(t, TIFFTAG_TILELENGTH, &p.tile_h) ||
        p.tile_w == 0 || p.tile_h == 0)
      throw InputError(where + " is tiled without a valid tile size");
    const std::uint64_t tb = std::uint64_t(p.tile_w) * p.tile_h * es;
    if (tb > kMaxTileBytes || static_cast<std::uint64_t>(TIFFTileSize64(t)) != tb)
      throw InputError(fmt::format("{} has implausible {}x{} tiles", where, p.tile_w, p.tile_h));
    const std::uint64_t across = (p.width + std::uint64_t(p.tile_w) - 1) / p.tile_w;
    const std::uint64_t down = (p.height + std::uint64_t(p.tile_h) - 1) / p.tile_h;
    if (TIFFNumberOfTiles(t) != across * down)
      throw InputError(fmt::format("{} has {} tiles, expected {}", where, TIFFNumberOfTiles(t), across * down));
    nstriles = TIFFNumberOfTiles(t);
  } else {
    TIFFGetFieldDefaulted(t, TIFFTAG_ROWSPERSTRIP, &p.rows_per_strip);
    if (p.rows_per_strip == 0 || p.rows_per_strip > p.height) p.rows_per_strip = p.height;
    if (static_cast<std::uint64_t>(TIFFScanlineSize64(t)) != p.width * es)
      throw InputError(where + " has an unexpected scanline size");
    const std::uint64_t strips = (std::uint64_t(p.height) + p.rows_per_strip - 1) / p.rows_per_strip;
    if (TIFFNumberOfStrips(t) != strips)
      throw InputError(fmt::format("{} has {} strips, expected {}", where, TIFFNumberOfStrips(t), strips));
    nstriles = TIFFNumberOfStrips(t);
  }
  // Each strip/tile has an offset of at least 2 bytes in the file: a larger count is a corrupt directory.
  if (nstriles > 1 && nstriles > file_size / 2)
    throw InputError(fmt::format("{} claims {} {}s, more than its {} bytes can describe", where, nstriles,
                                 p.tiled ? "tile" : "strip", file_size));
  // Every strip/tile must lie inside the file: a truncated file fails here, not halfway through a stage.
  for (std::uint32_t s = 0; s < nstriles; ++s) {
    int err = 0;
    const std::uint64_t off = TIFFGetStrileOffsetWithErr(t, s, &err);
    const std::uint64_t cnt = err ? 0 : TIFFGetStrileByteCountWithErr(t, s, &err);
    if (err) throw InputError(fmt::format("{}: cannot read the position of {} {}", where, p.tiled ? "tile" : "strip", s));
    if (off > file_size || cnt > file_size - off)
      throw InputError(fmt::format("{} is truncated: {} {} ends at byte {}, but the file has {} bytes", where,
                                   p.tiled ? "tile" : "strip", s, off + cnt, file_size));
  }
  return p;
}

// Decodes the current directory (layout p) into dst: height rows of width elements.
void read_page(TIFF* t, const Page& p, void* dst, const std::string& where, TiffLog& log) {
  const std::size_t es = dtype_size(p.dtype);
  const std::size_t row = std::size_t(p.width) * es;
  char* out = static_cast<char*>(dst);
  log.error.clear();
  if (!p.tiled) {
    const std::uint32_t strips = TIFFNumberOfStrips(t);
    for (std::uint32_t s = 0; s < strips; ++s) {
      const std::uint32_t y0 = s * p.rows_per_strip;
      const std::uint32_t rows = std::min(p.rows_per_strip, p.height - y0);
      const tmsize_t want = static_cast<tmsize_t>(rows * row);
      const tmsize_t got = TIFFReadEncodedStrip(t, s, out + std::size_t(y0) * row, want);
      if (got != want)
        throw InputError(fmt::format("{}: cannot decode strip {} ({} of {} bytes){}", where, s, got < 0 ? 0 : got, want,
                                     libtiff_says(log)));
    }
    return;
  }
  const tmsize_t tb = static_cast<tmsize_t>(std::size_t(p.tile_w) * p.tile_h * es);
  std::vector<char> buf(static_cast<std::size_t>(tb));
  for (std::uint32_t ty = 0; ty < p.height; ty += p.tile_h)
    for (std::uint32_t tx = 0; tx < p.width; tx += p.tile_w) {
      const ttile_t tile = TIFFComputeTile(t, tx, ty, 0, 0);
      const tmsize_t got = TIFFReadEncodedTile(t, tile, buf.data(), tb);
      if (got != tb)
        throw InputError(fmt::format("{}: cannot decode tile {} ({} of {} bytes){}", where, tile, got < 0 ? 0 : got, tb,
                                     libtiff_says(log)));
      const std::uint32_t rows = std::min(p.tile_h, p.height - ty), cols = std::min(p.tile_w, p.width - tx);
      for (std::uint32_t r = 0; r < rows; ++r)
        std::memcpy(out + (std::size_t(ty) + r) * row + std::size_t(tx) * es, buf.data() + std::size_t(r) * p.tile_w * es,
                    std::size_t(cols) * es);
    }
}

std::uint64_t file_size_of(const fs::path& p) {
  std::error_code ec;
  auto s = fs::file_size(p, ec);
  if (ec) throw InputError("cannot read '" + p.string() + "': " + ec.message());
  return s;
}

// Checks existence, emptiness and the magic bytes, for a clear message before libtiff speaks.
void check_tiff_file(const fs::path& p) {
  std::error_code ec;
  if (!fs::exists(p, ec)) throw InputError("'" + p.string() + "' does not exist");
  if (!fs::is_regular_file(p, ec)) throw InputError("'" + p.string() + "' is not a regular file");
  if (file_size_of(p) == 0) throw InputError("'" + p.string() + "' is empty (expected a TIFF file)");
  unsigned char b[4] = {0, 0, 0, 0};
  std::ifstream f(p, std::ios::binary);
  f.read(reinterpret_cast<char*>(b), 4);
  const bool ok = f.gcount() == 4 && ((b[0] == 'I' && b[1] == 'I' && (b[2] == 42 || b[2] == 43) && b[3] == 0) ||
                                      (b[0] == 'M' && b[1] == 'M' && b[2] == 0 && (b[3] == 42 || b[3] == 43)));
  if (!ok)
    throw InputError(fmt::format("'{}' is not a TIFF file (starts with bytes {:02x} {:02x} {:02x} {:02x}, expected "
                                 "49 49 2a 00 or 4d 4d 00 2a)",
                                 p.string(), b[0], b[1], b[2], b[3]));
}

// Millimetres per `unit` (ImageJ's and OME's length units); InputError naming the source and the field otherwise.
double mm_per_unit(const std::string& unit, const std::string& where, const std::string& field) {
  static const std::vector<std::pair<std::string_view, double>> units = {
      {"mm", 1.0},        {"μm", 1e-3},        {"millimeter", 1.0}, {"millimetre", 1.0}, {"um", 1e-3},  {"µm", 1e-3},
      {"\\u00B5m", 1e-3}, {"micron", 1e-3},    {"microns", 1e-3},   {"micrometer", 1e-3}, {"nm", 1e-6},
      {"nanometer", 1e-6}, {"cm", 10.0},       {"m", 1000.0},       {"meter", 1000.0}, {"inch", 25.4},
      {"in", 25.4}};
  for (const auto& [name, mm] : units)
    if (unit == name) return mm;
  throw InputError(fmt::format("{}: {} '{}' is not a length unit libct knows (mm, µm/um/micron, nm, cm, m, inch)",
                               where, field, unit));
}

double positive_length(double v, const std::string& where, const std::string& field) {
  if (!(std::isfinite(v) && v > 0))
    throw InputError(fmt::format("{}: {} = {} is not a positive length", where, field, v));
  return v;
}

// ImageJ's description ("ImageJ=…\nunit=…\nspacing=…\n"): x and y from XResolution / YResolution (pixels per unit),
// z from `spacing`. None without a unit, with the unit "pixel", or without `spacing`.
std::optional<Spacing> imagej_spacing(TIFF* t, const std::string& d, const std::string& where) {
  std::map<std::string, std::string> kv;
  std::istringstream in(d);
  for (std::string line; std::getline(in, line);)
    if (const auto eq = line.find('='); eq != std::string::npos) {
      std::string v = line.substr(eq + 1);
      if (!v.empty() && v.back() == '\r') v.pop_back();
      kv[line.substr(0, eq)] = v;
    }
  if (!kv.count("unit") || kv["unit"] == "pixel" || !kv.count("spacing")) return std::nullopt;
  const double mm = mm_per_unit(kv["unit"], where, "ImageJ unit");
  float xr = 0, yr = 0;
  if (!TIFFGetField(t, TIFFTAG_XRESOLUTION, &xr) || !TIFFGetField(t, TIFFTAG_YRESOLUTION, &yr)) return std::nullopt;
  double z = 0;
  try {
    z = std::stod(kv["spacing"]);
  } catch (const std::exception&) {
    throw InputError(fmt::format("{}: ImageJ spacing '{}' is not a number", where, kv["spacing"]));
  }
  // a TIFF resolution is a rational read as a float: its size carries 7 significant digits, no more (0.03 mm is
  // stored as 33.33333 pixels per mm and read back as 0.03, not 0.0300000003)
  auto float_digits = [](double v) { return std::stod(fmt::format("{:.7g}", v)); };
  Spacing s;
  s.x_mm = float_digits(mm / positive_length(xr, where, "XResolution"));
  s.y_mm = float_digits(mm / positive_length(yr, where, "YResolution"));
  s.z_mm = mm * positive_length(z, where, "ImageJ spacing");
  return s;
}

// OME-XML's <Pixels PhysicalSizeX=… PhysicalSizeXUnit=…> (default unit µm). None unless all three sizes are there.
std::optional<Spacing> ome_spacing(const std::string& d, const std::string& where) {
  const auto p = d.find("<Pixels");
  if (p == std::string::npos) return std::nullopt;
  const std::string tag = d.substr(p, d.find('>', p) - p);
  auto attr = [&](const std::string& name) -> std::optional<std::string> {
    const std::regex re("\\b" + name + "\\s*=\\s*\"([^\"]*)\"");
    std::smatch m;
    if (std::regex_search(tag, m, re)) return m[1].str();
    return std::nullopt;
  };
  std::array<double, 3> mm{};
  const char* axes[3] = {"X", "Y", "Z"};
  for (int a = 0; a < 3; ++a) {
    const std::string field = std::string("PhysicalSize") + axes[a];
    const auto v = attr(field);
    if (!v) return std::nullopt;
    double x = 0;
    try {
      x = std::stod(*v);
    } catch (const std::exception&) {
      throw InputError(fmt::format("{}: OME {} '{}' is not a number", where, field, *v));
    }
    mm[std::size_t(a)] = positive_length(x, where, "OME " + field) *
                         mm_per_unit(attr(field + "Unit").value_or("µm"), where, "OME " + field + "Unit");
  }
  Spacing s;
  s.x_mm = mm[0], s.y_mm = mm[1], s.z_mm = mm[2];
  return s;
}

// Voxel size from the first page's ImageDescription: a JSON one (write_tiff's before it wrote ImageJ's, or any JSON
// with voxel_size_mm), ImageJ's, or OME-XML's. InputError naming the source and the field for a unit libct does not
// know or a size that is not positive; none when the description says nothing of the voxel size.
std::optional<Spacing> description_spacing(TIFF* t, const std::string& where) {
  const char* d = nullptr;
  if (!TIFFGetField(t, TIFFTAG_IMAGEDESCRIPTION, &d) || !d) return std::nullopt;
  const std::string desc(d);
  if (desc.rfind("ImageJ=", 0) == 0) return imagej_spacing(t, desc, where);
  if (desc.find("<OME") != std::string::npos) return ome_spacing(desc, where);
  if (d[0] != '{') return std::nullopt;
  try {
    auto j = nlohmann::json::parse(d, nullptr, false);
    if (j.is_discarded() || !j.is_object() || !j.contains("voxel_size_mm")) return std::nullopt;
    nlohmann::json only = {{"voxel_size_mm", j["voxel_size_mm"]}};
    return parse_sidecar(only.dump(), "ImageDescription").spacing;
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

// A voxel size the description got wrong is an error only when no sidecar or option gives one instead.
void throw_unless_overridden(const VolumeInfo& info, const std::optional<std::string>& bad_metadata) {
  if (bad_metadata && !info.spacing_known)
    throw InputError(*bad_metadata + " (give the voxel size with --voxel-mm or a JSON sidecar instead)");
}

// The same, its error kept in `error` (throw_unless_overridden decides once the sidecar and options are known).
std::optional<Spacing> spacing_from_description(TIFF* t, const std::string& where, std::optional<std::string>& error) {
  try {
    return description_spacing(t, where);
  } catch (const InputError& e) {
    error = e.what();
    return std::nullopt;
  }
}

// Sidecar and options against what the file holds; the voxel size by precedence.
void finish_info(VolumeInfo& info, const fs::path& data_path, const OpenOptions& opts, std::optional<Spacing> embedded) {
  std::optional<Spacing> sp = embedded;
  if (auto side = find_sidecar(data_path)) {
    Sidecar s = read_sidecar(*side);
    if (s.shape && *s.shape != info.shape)
      throw InputError(fmt::format("'{}' says shape {}, but '{}' holds {}", side->string(), to_string(*s.shape),
                                   info.source, to_string(info.shape)));
    if (s.dtype && *s.dtype != info.dtype)
      throw InputError(fmt::format("'{}' says dtype {}, but '{}' holds {}", side->string(), dtype_name(*s.dtype),
                                   info.source, dtype_name(info.dtype)));
    if (s.spacing) sp = s.spacing;
  }
  if (opts.shape && *opts.shape != info.shape)
    throw InputError(fmt::format("'{}' holds shape {}, but {} was expected", info.source, to_string(info.shape),
                                 to_string(*opts.shape)));
  if (opts.dtype && *opts.dtype != info.dtype)
    throw InputError(fmt::format("'{}' holds {}, but {} was expected", info.source, dtype_name(info.dtype),
                                 dtype_name(*opts.dtype)));
  if (opts.spacing) sp = opts.spacing;
  if (sp) {
    info.spacing = *sp;
    info.spacing_known = true;
  }
}

class TiffReader final : public SlabReader {
 public:
  TiffReader(VolumeInfo info, TiffPtr t, std::unique_ptr<TiffLog> log, Page page, std::vector<std::uint64_t> ifds)
      : SlabReader(std::move(info)), log_(std::move(log)), t_(std::move(t)), page_(page), ifds_(std::move(ifds)) {}

 protected:
  void read_impl(index_t z0, index_t n, void* dst) override {
    const std::size_t slice = std::size_t(page_.width) * page_.height * dtype_size(page_.dtype);
    for (index_t z = z0; z < z0 + n; ++z) {
      const std::string where = fmt::format("'{}' page {}", info_.source, z);
      log_->error.clear();
      if (!TIFFSetSubDirectory(t_.get(), ifds_[static_cast<std::size_t>(z)]))
        throw InputError(where + ": cannot read its directory" + libtiff_says(*log_));
      read_page(t_.get(), page_, static_cast<char*>(dst) + std::size_t(z - z0) * slice, where, *log_);
    }
  }

 private:
  std::unique_ptr<TiffLog> log_;  // outlives t_: libtiff may report while closing
  TiffPtr t_;
  Page page_;
  std::vector<std::uint64_t> ifds_;
};

class TiffStackReader final : public SlabReader {
 public:
  TiffStackReader(VolumeInfo info, std::vector<fs::path> files, Page page)
      : SlabReader(std::move(info)), files_(std::move(files)), page_(page) {}

 protected:
  void read_impl(index_t z0, index_t n, void* dst) override {
    const std::size_t slice = std::size_t(page_.width) * page_.height * dtype_size(page_.dtype);
    for (index_t z = z0; z < z0 + n; ++z) {
      const fs::path& f = files_[static_cast<std::size_t>(z)];
      const std::string where = "slice '" + f.string() + "'";
      TiffLog log;
      TiffPtr t(tiff_open(f, "r", &log));
      if (!t) throw InputError("cannot open " + where + libtiff_says(log));
      const Page p = read_page_layout(t.get(), where, file_size_of(f), log);
      if (!p.same_as(page_))
        throw InputError(fmt::format("{} is {}, the stack is {}", where, p.text(), page_.text()));
      read_page(t.get(), p, static_cast<char*>(dst) + std::size_t(z - z0) * slice, where, log);
    }
  }

 private:
  std::vector<fs::path> files_;
  Page page_;
};

bool has_tiff_extension(const fs::path& p) {
  std::string e = p.extension().string();
  for (auto& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e == ".tif" || e == ".tiff";
}

}  // namespace

// ---------------------------------------------------------------------------------------------- reading

std::unique_ptr<SlabReader> open_tiff(const fs::path& file, const OpenOptions& opts) {
  check_tiff_file(file);
  const std::string src = file.string();
  const std::uint64_t size = file_size_of(file);
  auto log = std::make_unique<TiffLog>();
  TiffPtr t(tiff_open(file, "r", log.get()));
  if (!t) throw InputError("'" + src + "' is not a readable TIFF file" + libtiff_says(*log));
  std::vector<std::uint64_t> ifds;
  Page first;
  std::optional<std::string> bad_metadata;  // thrown only when nothing else gives the voxel size
  std::optional<Spacing> embedded = spacing_from_description(t.get(), "'" + src + "'", bad_metadata);
  const bool big = TIFFIsBigTIFF(t.get());
  do {
    const std::string where = fmt::format("'{}' page {}", src, ifds.size());
    Page p = read_page_layout(t.get(), where, size, *log);
    if (ifds.empty())
      first = p;
    else if (!p.same_as(first))
      throw InputError(fmt::format("{} is {}, page 0 is {} (all pages of a volume must be alike)", where, p.text(),
                                   first.text()));
    ifds.push_back(TIFFCurrentDirOffset(t.get()));
    if (ifds.size() > (std::size_t(1) << 31)) throw InputError("'" + src + "' has too many pages");
    log->error.clear();
  } while (TIFFReadDirectory(t.get()));
  if (!log->error.empty())
    throw InputError(fmt::format("'{}': cannot read the directory of page {}{}", src, ifds.size(), libtiff_says(*log)));
  VolumeInfo info;
  info.shape = {static_cast<index_t>(ifds.size()), static_cast<index_t>(first.height), static_cast<index_t>(first.width)};
  info.dtype = first.dtype;
  info.source = src;
  info.format = Format::tiff;
  info.detail = fmt::format("{}, {} pages, {}", big ? "BigTIFF" : "TIFF", ifds.size(),
                            first.tiled ? fmt::format("{}x{} tiles", first.tile_w, first.tile_h)
                                        : fmt::format("{} rows per strip", first.rows_per_strip));
  checked_volume_bytes(info.shape, info.dtype, src);
  finish_info(info, file, opts, embedded);
  throw_unless_overridden(info, bad_metadata);
  auto r = std::make_unique<TiffReader>(std::move(info), std::move(t), std::move(log), first, std::move(ifds));
  r->set_reject_nan(opts.reject_nan);
  return r;
}

bool natural_less(std::string_view a, std::string_view b) {
  auto digit = [](char c) { return c >= '0' && c <= '9'; };
  std::size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (digit(a[i]) && digit(b[j])) {
      std::size_t i1 = i, j1 = j;
      while (i1 < a.size() && digit(a[i1])) ++i1;
      while (j1 < b.size() && digit(b[j1])) ++j1;
      std::size_t ia = i, jb = j;
      while (ia + 1 < i1 && a[ia] == '0') ++ia;  // strip leading zeros (keep one digit)
      while (jb + 1 < j1 && b[jb] == '0') ++jb;
      const std::string_view na = a.substr(ia, i1 - ia), nb = b.substr(jb, j1 - jb);
      if (na.size() != nb.size()) return na.size() < nb.size();
      if (na != nb) return na < nb;
      i = i1;
      j = j1;
    } else {
      if (a[i] != b[j]) return static_cast<unsigned char>(a[i]) < static_cast<unsigned char>(b[j]);
      ++i;
      ++j;
    }
  }
  if ((a.size() - i) != (b.size() - j)) return (a.size() - i) < (b.size() - j);
  return a < b;  // equal up to leading zeros: any fixed total order
}

std::vector<fs::path> list_tiff_slices(const fs::path& folder) {
  std::error_code ec;
  if (!fs::exists(folder, ec)) throw InputError("'" + folder.string() + "' does not exist");
  if (!fs::is_directory(folder, ec)) throw InputError("'" + folder.string() + "' is not a folder");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(folder, ec)) {
    const std::string name = e.path().filename().string();
    if (name.empty() || name[0] == '.' || !has_tiff_extension(e.path())) continue;
    if (!e.is_regular_file(ec)) continue;
    files.push_back(e.path());
  }
  if (ec) throw InputError("cannot list folder '" + folder.string() + "': " + ec.message());
  if (files.empty()) throw InputError("folder '" + folder.string() + "' holds no .tif/.tiff slices");
  std::sort(files.begin(), files.end(),
            [](const fs::path& x, const fs::path& y) { return natural_less(x.filename().string(), y.filename().string()); });
  return files;
}

std::unique_ptr<SlabReader> open_tiff_stack(const fs::path& folder, const OpenOptions& opts) {
  std::vector<fs::path> files = list_tiff_slices(folder);
  Page first;
  std::optional<Spacing> embedded;
  std::optional<std::string> bad_metadata;  // thrown only when nothing else gives the voxel size
  for (std::size_t z = 0; z < files.size(); ++z) {
    const fs::path& f = files[z];
    const std::string where = "slice '" + f.string() + "'";
    try {
      check_tiff_file(f);
    } catch (const InputError& e) {
      throw InputError(fmt::format("folder '{}', slice {}: {}", folder.string(), z, e.what()));
    }
    TiffLog log;
    TiffPtr t(tiff_open(f, "r", &log));
    if (!t) throw InputError("cannot open " + where + libtiff_says(log));
    Page p = read_page_layout(t.get(), where, file_size_of(f), log);
    if (z == 0) {
      first = p;
      embedded = spacing_from_description(t.get(), where, bad_metadata);
    } else if (!p.same_as(first)) {
      throw InputError(fmt::format("{} is {}, but the first slice '{}' is {} (all slices must be alike)", where,
                                   p.text(), files[0].string(), first.text()));
    }
    if (TIFFReadDirectory(t.get()))
      throw InputError(where + " has more than one page (expected one slice per file)");
  }
  VolumeInfo info;
  info.shape = {static_cast<index_t>(files.size()), static_cast<index_t>(first.height), static_cast<index_t>(first.width)};
  info.dtype = first.dtype;
  info.source = folder.string();
  info.format = Format::tiff_stack;
  info.detail = fmt::format("{} slice files", files.size());
  checked_volume_bytes(info.shape, info.dtype, info.source);
  finish_info(info, folder, opts, embedded);
  throw_unless_overridden(info, bad_metadata);
  auto r = std::make_unique<TiffStackReader>(std::move(info), std::move(files), first);
  r->set_reject_nan(opts.reject_nan);
  return r;
}

// ---------------------------------------------------------------------------------------------- writing

namespace {

class TiffWriter final : public SlabWriter {
 public:
  TiffWriter(const fs::path& file, VolumeInfo info, const WriteOptions& opts)
      : SlabWriter(std::move(info)), file_(file), sync_(opts.fsync) {
    const std::uint64_t es = dtype_size(info_.dtype);
    const std::uint64_t row = std::uint64_t(info_.shape.nx) * es;
    rows_per_strip_ = static_cast<std::uint32_t>(std::clamp<std::uint64_t>((std::uint64_t(1) << 20) / row, 1,
                                                                           std::uint64_t(info_.shape.ny)));
    if (info_.shape.nx > 0xffffffffLL || info_.shape.ny > 0xffffffffLL)
      throw ParameterError("cannot write '" + file.string() + "': a TIFF page is at most 2^32-1 pixels wide and high");
    const std::uint64_t strips = (std::uint64_t(info_.shape.ny) + rows_per_strip_ - 1) / rows_per_strip_;
    const std::uint64_t estimate = info_.bytes() + std::uint64_t(info_.shape.nz) * (512 + 16 * strips) + 4096;
    big_ = opts.bigtiff || estimate >= 0xffffffffULL;
    file_.close();
    t_.reset(tiff_open(file_.temp_path(), big_ ? "w8" : "w", &log_));
    if (!t_) throw ResourceError("cannot write '" + file.string() + "'" + libtiff_says(log_));
    info_.detail = big_ ? "BigTIFF" : "TIFF";
  }

 protected:
  void write_impl(const AnyView& v) override {
    const std::size_t es = dtype_size(info_.dtype);
    const std::size_t row = std::size_t(info_.shape.nx) * es;
    buf_.resize(std::size_t(rows_per_strip_) * row);
    for (index_t i = 0; i < v.shape().nz; ++i, ++page_) {
      TIFF* t = t_.get();
      const auto w = static_cast<std::uint32_t>(info_.shape.nx), h = static_cast<std::uint32_t>(info_.shape.ny);
      TIFFSetField(t, TIFFTAG_SUBFILETYPE, FILETYPE_PAGE);
      TIFFSetField(t, TIFFTAG_IMAGEWIDTH, w);
      TIFFSetField(t, TIFFTAG_IMAGELENGTH, h);
      TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, static_cast<std::uint16_t>(8 * es));
      TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, static_cast<std::uint16_t>(1));
      TIFFSetField(t, TIFFTAG_SAMPLEFORMAT,
                   static_cast<std::uint16_t>(info_.dtype == DType::f32 ? SAMPLEFORMAT_IEEEFP : SAMPLEFORMAT_UINT));
      TIFFSetField(t, TIFFTAG_PHOTOMETRIC, static_cast<std::uint16_t>(PHOTOMETRIC_MINISBLACK));
      TIFFSetField(t, TIFFTAG_PLANARCONFIG, static_cast<std::uint16_t>(PLANARCONFIG_CONTIG));
      TIFFSetField(t, TIFFTAG_COMPRESSION, static_cast<std::uint16_t>(COMPRESSION_NONE));
      TIFFSetField(t, TIFFTAG_ROWSPERSTRIP, rows_per_strip_);
      TIFFSetField(t, TIFFTAG_PAGENUMBER, static_cast<std::uint16_t>(std::min<index_t>(page_, 65535)),
                   static_cast<std::uint16_t>(std::min<index_t>(info_.shape.nz, 65535)));
      // ImageJ's hyperstack calibration: x and y as pixels per mm (no TIFF resolution unit), z in the description
      TIFFSetField(t, TIFFTAG_RESOLUTIONUNIT, static_cast<std::uint16_t>(RESUNIT_NONE));
      TIFFSetField(t, TIFFTAG_XRESOLUTION, 1.0 / info_.spacing.x_mm);
      TIFFSetField(t, TIFFTAG_YRESOLUTION, 1.0 / info_.spacing.y_mm);
      TIFFSetField(t, TIFFTAG_SOFTWARE, "libct");
      if (page_ == 0) {
        // no "images=": ImageJ then reads the pages directory by directory (with it, it would read nz images as one
        // contiguous block, and libtiff writes each page's directory between the pages' pixels)
        const std::string d = fmt::format("ImageJ=1.11a\nunit=mm\nspacing={:.17g}\nloop=false\n", info_.spacing.z_mm);
        TIFFSetField(t, TIFFTAG_IMAGEDESCRIPTION, d.c_str());
      }
      for (std::uint32_t s = 0, y0 = 0; y0 < h; ++s, y0 += rows_per_strip_) {
        const std::uint32_t rows = std::min(rows_per_strip_, h - y0);
        for (std::uint32_t r = 0; r < rows; ++r) std::memcpy(buf_.data() + std::size_t(r) * row, v.row(i, y0 + r), row);
        if (TIFFWriteEncodedStrip(t, s, buf_.data(), static_cast<tmsize_t>(std::size_t(rows) * row)) < 0)
          throw ResourceError(fmt::format("cannot write '{}' (page {}){}", info_.source, page_, libtiff_says(log_)));
      }
      if (!TIFFWriteDirectory(t))
        throw ResourceError(fmt::format("cannot write '{}' (page {} directory){}", info_.source, page_, libtiff_says(log_)));
    }
  }

  void commit_impl() override {
    log_.error.clear();
    TIFF* t = t_.release();
    const int flushed = TIFFFlush(t);
    TIFFClose(t);
    if (!flushed || !log_.error.empty())
      throw ResourceError("cannot write '" + info_.source + "'" + libtiff_says(log_));
    file_.commit(sync_);
  }

 private:
  AtomicFile file_;
  bool sync_;
  TiffLog log_;
  TiffPtr t_;  // declared after file_: closed before the temporary file is removed
  bool big_ = false;
  std::uint32_t rows_per_strip_ = 1;
  index_t page_ = 0;
  std::vector<char> buf_;
};

}  // namespace

std::unique_ptr<SlabWriter> open_tiff_writer(const fs::path& file, Shape shape, DType dtype, Spacing spacing,
                                             const WriteOptions& opts) {
  VolumeInfo info;
  info.shape = shape;
  info.dtype = dtype;
  info.spacing = spacing;
  info.spacing_known = true;
  info.source = file.string();
  info.format = Format::tiff;
  return std::make_unique<TiffWriter>(file, std::move(info), opts);
}

void write_tiff(const fs::path& file, AnyView v, const WriteOptions& opts) {
  auto w = open_tiff_writer(file, v.shape(), v.dtype(), v.spacing(), opts);
  w->write(v);
  w->commit();
}

}  // namespace ct::io
