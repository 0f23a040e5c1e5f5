#include "ct/io/nikon.hpp"

#include <fmt/core.h>

#include <charconv>
#include <cmath>
#include <fstream>
#include <vector>

#include "ct/io/raw_json.hpp"

namespace ct::io {

namespace {

constexpr std::uintmax_t kMaxHeaderBytes = 1u << 20;

std::string lower(std::string_view s) {
  std::string r(s);
  for (auto& c : r) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return r;
}

std::string_view trim(std::string_view s) {
  const char* ws = " \t\r\n\f\v";
  const auto a = s.find_first_not_of(ws);
  if (a == std::string_view::npos) return {};
  const auto b = s.find_last_not_of(ws);
  return s.substr(a, b - a + 1);
}

// Header text as 8-bit characters: UTF-16 (with BOM, as some Windows tools write) is narrowed, a UTF-8 BOM dropped.
std::string narrow(std::string_view t) {
  auto u = [&](std::size_t i) { return static_cast<unsigned char>(t[i]); };
  if (t.size() >= 2 && ((u(0) == 0xff && u(1) == 0xfe) || (u(0) == 0xfe && u(1) == 0xff))) {
    const bool le = u(0) == 0xff;
    std::string r;
    r.reserve(t.size() / 2);
    for (std::size_t i = 2; i + 1 < t.size(); i += 2) {
      const unsigned lo = le ? u(i) : u(i + 1), hi = le ? u(i + 1) : u(i);
      r.push_back(hi == 0 ? static_cast<char>(lo) : '?');
    }
    return r;
  }
  if (t.size() >= 3 && u(0) == 0xef && u(1) == 0xbb && u(2) == 0xbf) return std::string(t.substr(3));
  return std::string(t);
}

struct Entry {
  std::string section;  // lower case, without brackets
  std::string key;      // lower case
  std::string value;    // trimmed
};

// INI-like "key = value" lines under [section] headers; "{block}" lines (VGStudio) and comments are skipped.
std::vector<Entry> parse_ini(std::string_view raw) {
  const std::string text = narrow(raw);
  std::vector<Entry> out;
  std::string section;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    std::string_view line = trim(std::string_view(text).substr(pos, end - pos));
    pos = end + 1;
    if (line.empty() || line[0] == ';' || line[0] == '#' || line[0] == '{') continue;
    if (line[0] == '[') {
      const auto close = line.find(']');
      section = lower(trim(line.substr(1, close == std::string_view::npos ? std::string_view::npos : close - 1)));
      continue;
    }
    const auto eq = line.find('=');
    if (eq == std::string_view::npos) continue;
    std::string key = lower(trim(line.substr(0, eq)));
    if (key.empty()) continue;
    out.push_back({section, std::move(key), std::string(trim(line.substr(eq + 1)))});
  }
  return out;
}

// First value of `key` (lower case) in `section` (lower case; empty: any section).
const Entry* find(const std::vector<Entry>& es, std::string_view key, std::string_view section = {}) {
  for (const auto& e : es)
    if (e.key == key && (section.empty() || e.section == section)) return &e;
  return nullptr;
}

std::vector<std::string_view> split_ws(std::string_view s) {
  std::vector<std::string_view> r;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == ',')) ++i;
    std::size_t j = i;
    while (j < s.size() && s[j] != ' ' && s[j] != '\t' && s[j] != ',') ++j;
    if (j > i) r.push_back(s.substr(i, j - i));
    i = j;
  }
  return r;
}

std::optional<double> to_double(std::string_view s) {
  s = trim(s);
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  double v = 0;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size() || s.empty()) return std::nullopt;
  return v;
}

index_t extent(const Entry& e, const std::string& source) {
  auto v = to_double(e.value);
  if (!v || !(*v >= 1) || *v > 2147483647.0 || std::floor(*v) != *v)
    throw InputError(fmt::format("'{}': {} = '{}' is not a positive integer", source, e.key, e.value));
  return static_cast<index_t>(*v);
}

double length_mm(std::string_view value, const std::string& key, const std::string& source, double unit_mm) {
  auto v = to_double(value);
  if (!v || !(*v > 0) || !std::isfinite(*v))
    throw InputError(fmt::format("'{}': {} = '{}' is not a positive voxel size", source, key, value));
  return *v * unit_mm;
}

double unit_to_mm(std::string_view unit, const std::string& source) {
  const std::string u = lower(trim(unit));
  if (u.empty() || u == "mm" || u == "millimeter" || u == "millimetre" || u == "millimeters" || u == "millimetres") return 1.0;
  if (u == "um" || u == "\xc2\xb5m" || u == "\xb5m" || u == "micron" || u == "microns" || u == "micrometer" ||
      u == "micrometre")
    return 1e-3;
  if (u == "cm") return 10.0;
  if (u == "m") return 1000.0;
  throw InputError(fmt::format("'{}': unknown length unit '{}' (expected mm, um, cm or m)", source, unit));
}

// A data-type text ("Float", "UnsignedShort", "unsigned integer", "UInt16", "16 bit", ...) with optional bit count.
DType dtype_from(std::string_view type_text, int bits, const std::string& source, const std::string& key) {
  std::string t;
  for (char c : lower(type_text))
    if (std::isalnum(static_cast<unsigned char>(c))) t.push_back(c);
  auto has = [&](const char* w) { return t.find(w) != std::string::npos; };
  auto bad = [&](const char* why) {
    return InputError(fmt::format("'{}': {} = '{}'{} is {} (expected uint8, uint16, uint32 or float32)", source, key,
                                  type_text, bits ? fmt::format(" ({} bits)", bits) : std::string(), why));
  };
  if (t.empty()) {
    if (bits == 8) return DType::u8;
    if (bits == 16) return DType::u16;
    if (bits == 32) return DType::f32;
    throw bad("not a supported size");
  }
  if (has("double") || has("float64") || has("real64")) throw bad("64-bit floating point");
  if (has("float") || has("real") || has("single")) {
    if (bits != 0 && bits != 32) throw bad("not 32-bit floating point");
    return DType::f32;
  }
  const bool is_unsigned = has("unsigned") || t.rfind("uint", 0) == 0 || t.rfind("uchar", 0) == 0 ||
                           t.rfind("ushort", 0) == 0 || t.rfind("u8", 0) == 0 || t.rfind("u16", 0) == 0 ||
                           t.rfind("u32", 0) == 0;
  const bool is_signed = !is_unsigned && (has("signed") || t.rfind("int", 0) == 0 || t.rfind("short", 0) == 0);
  int b = bits;
  if (b == 0) {
    if (has("char") || has("byte") || has("8")) b = 8;
    else if (has("short") || has("16")) b = 16;
    else if (has("32") || has("long") || has("int")) b = 32;
  }
  if (is_signed && !(t == "short" && bits == 0)) throw bad("signed");  // Nikon's bare "Short" volumes are unsigned
  if (b == 8) return DType::u8;
  if (b == 16) return DType::u16;
  if (b == 32) return DType::u32;
  throw bad("not understood");
}

int bits_from(const Entry& e, const std::string& source) {
  auto v = to_double(e.value);
  if (!v || (*v != 8 && *v != 16 && *v != 32 && *v != 64))
    throw InputError(fmt::format("'{}': {} = '{}' is not 8, 16 or 32", source, e.key, e.value));
  if (*v == 64) throw InputError(fmt::format("'{}': {} = 64 bits is not supported (expected 8, 16 or 32)", source, e.key));
  return static_cast<int>(*v);
}

std::string read_header(const fs::path& p) {
  std::error_code ec;
  if (!fs::is_regular_file(p, ec)) throw InputError("'" + p.string() + "' does not exist or is not a regular file");
  const auto size = fs::file_size(p, ec);
  if (ec) throw InputError("cannot read '" + p.string() + "': " + ec.message());
  if (size == 0) throw InputError("'" + p.string() + "' is empty (expected a volume header)");
  if (size > kMaxHeaderBytes)
    throw InputError(fmt::format("'{}' has {} bytes: too large for a volume header", p.string(), size));
  std::ifstream f(p, std::ios::binary);
  std::string s(static_cast<std::size_t>(size), '\0');
  if (!f.read(s.data(), static_cast<std::streamsize>(size))) throw InputError("cannot read '" + p.string() + "'");
  return s;
}

// A file beside `dir` named `name`, matched case-insensitively (Windows-born names).
std::optional<fs::path> sibling(const fs::path& dir, const std::string& name) {
  std::error_code ec;
  const fs::path d = dir.empty() ? fs::path(".") : dir;
  if (fs::is_regular_file(d / name, ec)) return d / name;
  const std::string want = lower(name);
  for (const auto& e : fs::directory_iterator(d, ec))
    if (lower(e.path().filename().string()) == want && e.is_regular_file(ec)) return e.path();
  return std::nullopt;
}

}  // namespace

NikonHeader parse_xtek_volume(std::string_view text, const std::string& source) {
  const auto es = parse_ini(text);
  NikonHeader h;
  const Entry *vx = find(es, "voxelsx"), *vy = find(es, "voxelsy"), *vz = find(es, "voxelsz");
  if (vx || vy || vz) {
    if (!vx || !vy || !vz)
      throw InputError("'" + source + "' gives only some of VoxelsX, VoxelsY, VoxelsZ (all three are needed)");
    h.shape = Shape{extent(*vz, source), extent(*vy, source), extent(*vx, source)};
  }
  double unit = 1.0;
  if (const Entry* u = find(es, "units")) unit = unit_to_mm(u->value, source);
  const Entry *sx = find(es, "voxelsizex"), *sy = find(es, "voxelsizey"), *sz = find(es, "voxelsizez");
  if (sx && sy && sz)
    h.spacing = Spacing{length_mm(sz->value, sz->key, source, unit), length_mm(sy->value, sy->key, source, unit),
                        length_mm(sx->value, sx->key, source, unit)};
  else if (sx && !sy && !sz)
    h.spacing = Spacing::isotropic(length_mm(sx->value, sx->key, source, unit));
  else if (sx || sy || sz)
    throw InputError("'" + source + "' gives only some of VoxelSizeX, VoxelSizeY, VoxelSizeZ");
  int bits = 0;
  for (const char* k : {"bitspervoxel", "bitsperelement", "bitspersample", "bits"})
    if (const Entry* e = find(es, k)) {
      bits = bits_from(*e, source);
      break;
    }
  const Entry* type = nullptr;
  for (const char* k : {"scaling_datatypevolume", "datatype", "volumedatatype", "outputdatatype", "voxeldatatype"})
    if ((type = find(es, k))) break;
  if (type)
    h.dtype = dtype_from(type->value, bits, source, type->key);
  else if (bits)
    h.dtype = dtype_from("", bits, source, "bits");
  return h;
}

NikonHeader parse_vgi(std::string_view text, const std::string& source) {
  const auto es = parse_ini(text);
  NikonHeader h;
  const Entry* size = find(es, "size", "file1");
  if (!size) size = find(es, "size", "representation");
  if (size) {
    const auto parts = split_ws(size->value);
    if (parts.size() != 3) throw InputError(fmt::format("'{}': size = '{}' is not three integers X Y Z", source, size->value));
    Entry ex{size->section, "size", ""};
    index_t d[3];
    for (int i = 0; i < 3; ++i) {
      ex.value = std::string(parts[static_cast<std::size_t>(i)]);
      d[i] = extent(ex, source);
    }
    h.shape = Shape{d[2], d[1], d[0]};
  }
  int bits = 0;
  const Entry* b = find(es, "bitsperelement", "file1");
  if (!b) b = find(es, "bitsperelement", "representation");
  if (b) bits = bits_from(*b, source);
  const Entry* type = find(es, "datatype", "file1");
  if (!type) type = find(es, "datatype", "representation");
  if (type || bits) h.dtype = dtype_from(type ? std::string_view(type->value) : std::string_view(), bits, source,
                                         type ? "datatype" : "bitsperelement");
  if (const Entry* skip = find(es, "skipheader", "file1")) {
    auto v = to_double(skip->value);
    if (!v || *v < 0 || std::floor(*v) != *v || *v > 1e15)
      throw InputError(fmt::format("'{}': SkipHeader = '{}' is not a byte count", source, skip->value));
    h.header_bytes = static_cast<std::uint64_t>(*v);
  }
  if (const Entry* n = find(es, "name", "file1")) h.data_file = n->value;
  for (const char* k : {"endian", "byteorder"})
    if (const Entry* e = find(es, k, "file1")) {
      const std::string v = lower(e->value);
      if (v.find("big") != std::string::npos || v == "msb")
        h.byte_order = ByteOrder::big;
      else if (v.find("little") == std::string::npos && v != "lsb")
        throw InputError(fmt::format("'{}': {} = '{}' (expected little or big)", source, e->key, e->value));
      break;
    }
  if (const Entry* r = find(es, "resolution", "geometry")) {
    const Entry* u = find(es, "unit", "geometry");
    const double unit = u ? unit_to_mm(u->value, source) : 1.0;
    const auto parts = split_ws(r->value);
    if (parts.size() == 3)
      h.spacing = Spacing{length_mm(parts[2], "resolution", source, unit), length_mm(parts[1], "resolution", source, unit),
                          length_mm(parts[0], "resolution", source, unit)};
    else if (parts.size() == 1)
      h.spacing = Spacing::isotropic(length_mm(parts[0], "resolution", source, unit));
    else
      throw InputError(fmt::format("'{}': resolution = '{}' is not one or three numbers", source, r->value));
  }
  return h;
}

std::unique_ptr<SlabReader> open_nikon(const fs::path& path, const OpenOptions& opts) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError("'" + path.string() + "' does not exist");
  const std::string ext = lower(path.extension().string());
  const fs::path dir = path.parent_path();
  const std::string stem = path.stem().string();
  std::optional<fs::path> xtek, vgi;
  fs::path data;
  if (ext == ".xtekvolume") {
    xtek = path;
    vgi = sibling(dir, stem + ".vgi");
  } else if (ext == ".vgi") {
    vgi = path;
    xtek = sibling(dir, stem + ".xtekVolume");
  } else {
    data = path;
    xtek = sibling(dir, stem + ".xtekVolume");
    vgi = sibling(dir, stem + ".vgi");
    if (!vgi) vgi = sibling(dir, path.filename().string() + ".vgi");
  }
  std::optional<NikonHeader> hx, hv;
  if (xtek) hx = parse_xtek_volume(read_header(*xtek), xtek->string());
  if (vgi) hv = parse_vgi(read_header(*vgi), vgi->string());
  if (!hx && !hv)
    throw InputError("'" + path.string() + "' has no header: expected '" + (dir / (stem + ".xtekVolume")).string() +
                     "' or '" + (dir / (stem + ".vgi")).string() + "' beside it");
  const std::string names = hx && hv ? fmt::format("'{}' and '{}'", xtek->string(), vgi->string())
                            : fmt::format("'{}'", hx ? xtek->string() : vgi->string());
  if (data.empty()) {
    if (hv && !hv->data_file.empty()) {
      // A name from the header, resolved beside the header; Windows paths keep only their file name.
      std::string n = hv->data_file;
      if (auto s = n.find_last_of("/\\"); s != std::string::npos) n = n.substr(s + 1);
      auto found = sibling(vgi->parent_path(), n);
      data = found ? *found : vgi->parent_path() / n;
    } else {
      auto found = sibling(dir, stem + ".vol");
      data = found ? *found : dir / (stem + ".vol");
    }
  }
  if (!fs::exists(data, ec)) throw InputError("'" + data.string() + "' does not exist (the data of " + names + ")");

  // Merge the two headers; they must not contradict each other.
  if (hx && hv && hx->shape && hv->shape && *hx->shape != *hv->shape)
    throw InputError(fmt::format("'{}' says shape {}, but '{}' says {}", xtek->string(), to_string(*hx->shape),
                                 vgi->string(), to_string(*hv->shape)));
  if (hx && hv && hx->dtype && hv->dtype && *hx->dtype != *hv->dtype)
    throw InputError(fmt::format("'{}' says {}, but '{}' says {}", xtek->string(), dtype_name(*hx->dtype), vgi->string(),
                                 dtype_name(*hv->dtype)));
  std::optional<Shape> shape;
  std::optional<DType> dtype;
  std::optional<Spacing> spacing;
  for (const auto* h : {hv ? &*hv : nullptr, hx ? &*hx : nullptr}) {  // the .xtekVolume, when present, wins
    if (!h) continue;
    if (h->shape) shape = h->shape;
    if (h->dtype) dtype = h->dtype;
    if (h->spacing) spacing = h->spacing;
  }
  RawLayout L;
  L.header_bytes = hv ? hv->header_bytes : 0;
  L.byte_order = hv ? hv->byte_order : ByteOrder::little;
  if (!shape) throw InputError(names + " give no volume size (VoxelsX/Y/Z, or [file1] Size)");
  if (opts.shape && *opts.shape != *shape)
    throw InputError(fmt::format("{} say shape {}, but {} was given", names, to_string(*shape), to_string(*opts.shape)));
  if (dtype && opts.dtype && *dtype != *opts.dtype)
    throw InputError(fmt::format("{} say {}, but {} was given", names, dtype_name(*dtype), dtype_name(*opts.dtype)));
  if (!dtype) dtype = opts.dtype;
  const std::uint64_t nvox = checked_volume_bytes(*shape, DType::u8, names);
  if (!dtype) {
    // No type anywhere: the file size decides (1, 2 or 4 bytes per voxel; 4 is CT Pro's float32).
    const std::uint64_t size = fs::file_size(data, ec);
    const std::uint64_t payload = size >= L.header_bytes ? size - L.header_bytes : 0;
    if (payload == nvox) dtype = DType::u8;
    else if (payload == 2 * nvox) dtype = DType::u16;
    else if (payload == 4 * nvox) dtype = DType::f32;
    else
      throw InputError(fmt::format("'{}' has {} bytes; {} give shape {} but no data type, and the size is not {} "
                                   "(uint8), {} (uint16) or {} (float32) bytes",
                                   data.string(), size, names, to_string(*shape), L.header_bytes + nvox,
                                   L.header_bytes + 2 * nvox, L.header_bytes + 4 * nvox));
  }
  L.shape = *shape;
  L.dtype = *dtype;
  if (opts.spacing) spacing = opts.spacing;
  if (spacing) {
    L.spacing = *spacing;
    L.spacing_known = true;
  }
  auto r = open_raw(data, L, Format::nikon);
  r->set_reject_nan(opts.reject_nan);
  return r;
}

}  // namespace ct::io
