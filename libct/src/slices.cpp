#include "ct/slices.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <utility>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "ct/error.hpp"
#include "ct/io/atomic_file.hpp"

namespace ct {

namespace {

constexpr index_t kMaxPictureSide = 65535;  // PNG and cv::Mat are happy far beyond; a picture this big is a mistake
// ~16 bytes per pixel while a picture is drawn (label, depth, BGR, grey): 2^26 pixels ≈ 1 GiB
constexpr index_t kMaxPicturePixels = index_t(1) << 26;

index_t nearest_index(double c) { return static_cast<index_t>(std::floor(c + 0.5)); }

// How one picture maps to the volume: image column u along volume axis au, row v along av (flipped: z up), the
// plane at coordinate `plane` along axis an (0 = x, 1 = y, 2 = z).
struct PlaneMap {
  SlicePlane plane_kind = SlicePlane::xy;
  int au = 0, av = 1, an = 2;
  bool flip_v = false;
  index_t nu = 0, nv = 0, index = 0;
  double plane = 0, s = 1;
  int width = 0, height = 0;

  double coord_u(int u) const { return (u + 0.5) / s - 0.5; }
  double coord_v(int v) const {
    const double c = (v + 0.5) / s - 0.5;
    return flip_v ? double(nv - 1) - c : c;
  }
  Eigen::Vector3d point(int u, int v) const {
    Eigen::Vector3d p;
    p[au] = coord_u(u);
    p[av] = coord_v(v);
    p[an] = plane;
    return p;
  }
  // Pixel coordinates (continuous, pixel centres at integers) of a volume point projected onto the plane.
  cv::Point2d pixel(const Eigen::Vector3d& p) const {
    const double cv = flip_v ? double(nv - 1) - p[av] : p[av];
    return {(p[au] + 0.5) * s - 0.5, (cv + 0.5) * s - 0.5};
  }
  // The voxel index (along u, v) whose value a pixel shows.
  index_t voxel_u(int u) const { return std::clamp(index_t(std::floor((u + 0.5) / s)), index_t(0), nu - 1); }
  index_t voxel_v(int v) const {
    const index_t i = std::clamp(index_t(std::floor((v + 0.5) / s)), index_t(0), nv - 1);
    return flip_v ? nv - 1 - i : i;
  }
  // Pixel index range [first, last] whose centres lie in the coordinate interval [lo, hi] along u (or v).
  std::pair<int, int> pixels_u(double lo, double hi) const { return clip((lo + 0.5) * s - 0.5, (hi + 0.5) * s - 0.5, width); }
  std::pair<int, int> pixels_v(double lo, double hi) const {
    if (flip_v) std::tie(lo, hi) = std::pair{double(nv - 1) - hi, double(nv - 1) - lo};
    return clip((lo + 0.5) * s - 0.5, (hi + 0.5) * s - 0.5, height);
  }
  static std::pair<int, int> clip(double a, double b, int n) {
    const double first = std::max(0.0, std::ceil(a)), last = std::min(double(n - 1), std::floor(b));
    return {int(first), int(last)};
  }
};

// The strip below a picture: a scale bar of a round length in mm, the contact colours, what the fill means. As wide
// as the picture, or as its text needs (kLegendMinWidth at least).
void draw_legend(double voxel_mm, double scale, SlicePicture& pic) {
  const double font = 0.42;
  auto text_width = [&](const std::string& t) {
    int base = 0;
    return cv::getTextSize(t, cv::FONT_HERSHEY_SIMPLEX, font, 1, &base).width;
  };
  const int w = std::max(pic.image.cols, kLegendMinWidth), h = kLegendHeight;
  const double px_per_mm = scale / voxel_mm, limit = 0.25 * w;
  double bar = 0;
  for (double k = std::pow(10.0, std::floor(std::log10(limit / px_per_mm)) - 1); k * px_per_mm <= limit * 10; k *= 10)
    for (double m : {1.0, 2.0, 5.0})
      if (m * k * px_per_mm <= limit) bar = std::max(bar, m * k);
  const int bar_px = int(std::lround(bar * px_per_mm));
  const int x0 = 8;
  // drawn on a strip wide enough for any text, then cut to the picture's width or the text's end
  cv::Mat strip(h, w + 1000, CV_8UC3, cv::Scalar(0, 0, 0));
  pic.scale_bar_mm = bar;
  pic.scale_bar_px = bar_px;
  const cv::Scalar white(255, 255, 255);
  const int y = h / 2;
  if (bar_px > 0) {
    cv::rectangle(strip, cv::Point(x0, y - 2), cv::Point(x0 + bar_px - 1, y + 1), white, cv::FILLED);
    cv::line(strip, cv::Point(x0, y - 6), cv::Point(x0, y + 5), white);
    cv::line(strip, cv::Point(x0 + bar_px - 1, y - 6), cv::Point(x0 + bar_px - 1, y + 5), white);
  }
  int x = x0 + bar_px + 6;
  auto text = [&](const std::string& t) {
    cv::putText(strip, t, cv::Point(x, y + 5), cv::FONT_HERSHEY_SIMPLEX, font, white, 1, cv::LINE_AA);
    x += text_width(t) + 10;
  };
  auto disc = [&](const cv::Vec3b& c) {
    cv::circle(strip, cv::Point(x + 5, y), 5, cv::Scalar(c[0], c[1], c[2]), cv::FILLED, cv::LINE_AA);
    x += 14;
  };
  text(fmt::format("{:g} mm", bar));
  disc(kContactColour);
  text("contact");
  disc(kWallContactColour);
  text("wall/floor");
  text("fill: particle id");
  pic.legend = strip(cv::Rect(0, 0, std::min(strip.cols, std::max(w, x)), h)).clone();
}

index_t picture_side(index_t n, double s) { return std::max<index_t>(1, index_t(std::llround(double(n) * s))); }

PlaneMap plane_map(SlicePlane kind, const Shape& sh, const Eigen::Vector3d& at, double s) {
  PlaneMap m;
  m.plane_kind = kind;
  m.s = s;
  const std::array<index_t, 3> n{sh.nx, sh.ny, sh.nz};
  switch (kind) {
    case SlicePlane::xy: m.au = 0, m.av = 1, m.an = 2, m.flip_v = false; break;
    case SlicePlane::xz: m.au = 0, m.av = 2, m.an = 1, m.flip_v = true; break;
    case SlicePlane::yz: m.au = 1, m.av = 2, m.an = 0, m.flip_v = true; break;
  }
  m.nu = n[std::size_t(m.au)];
  m.nv = n[std::size_t(m.av)];
  m.index = nearest_index(at[m.an]);
  m.plane = double(m.index);
  m.width = int(picture_side(m.nu, s));
  m.height = int(picture_side(m.nv, s));
  return m;
}

// Value of element e of a buffer of the given dtype, as float.
float value_at(const unsigned char* buf, DType t, index_t e) {
  switch (t) {
    case DType::u8: return float(buf[e]);
    case DType::u16: { std::uint16_t v; std::memcpy(&v, buf + 2 * e, 2); return float(v); }
    case DType::u32: { std::uint32_t v; std::memcpy(&v, buf + 4 * e, 4); return float(v); }
    case DType::f32: { float v; std::memcpy(&v, buf + 4 * e, 4); return v; }
  }
  return 0;
}

// The q-th percentile (0..100) of the finite values, linear between closest ranks.
double percentile(std::vector<float> v, double q) {
  v.erase(std::remove_if(v.begin(), v.end(), [](float x) { return !std::isfinite(x); }), v.end());
  if (v.empty()) return 0;
  const double r = q / 100.0 * double(v.size() - 1);
  const auto lo = std::size_t(std::floor(r)), hi = std::min(v.size() - 1, lo + 1);
  std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(lo), v.end());
  const double a = v[lo];
  if (hi == lo) return a;
  const double b = *std::min_element(v.begin() + std::ptrdiff_t(hi), v.end());
  return a + (r - double(lo)) * (b - a);
}

double segment_distance(const Eigen::Vector3d& q, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d ab = b - a;
  const double l2 = ab.squaredNorm();
  const double t = l2 > 0 ? std::clamp((q - a).dot(ab) / l2, 0.0, 1.0) : 0.0;
  return (q - (a + t * ab)).norm();
}

// The segments (centre → cap centre, voxels) whose capsules make the model of one particle; one point for a sphere.
std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> model_segments(const FoundParticle& p, const StarShape& shape,
                                                                        double h_vox) {
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> s;
  if (shape.is_sphere()) s.emplace_back(p.centre_vox, p.centre_vox);
  for (const Eigen::Vector3d& a : shape.arms) s.emplace_back(p.centre_vox, p.centre_vox + h_vox * (p.R * a).normalized());
  return s;
}

// True when the segment comes within r of the plane.
bool near_plane(const PlaneMap& m, const Eigen::Vector3d& a, const Eigen::Vector3d& b, double r) {
  const double na = a[m.an] - m.plane, nb = b[m.an] - m.plane;
  return !((na > r && nb > r) || (na < -r && nb < -r));
}

cv::Point shifted(const cv::Point2d& p) {
  return {int(std::lround(p.x * 16)), int(std::lround(p.y * 16))};  // 4 fractional bits for cv drawing calls
}

struct Model {
  std::vector<std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>>> segments;  // per particle
  double r = 0;                                                                    // capsule radius (voxels)
};

void draw_picture(const PlaneMap& m, const std::vector<float>& vox, std::span<const FoundParticle> particles,
                  const Model& model, std::span<const FoundContact> contacts, const SliceOptions& o,
                  SlicePicture& out) {
  out.plane = m.plane_kind;
  out.index = m.index;
  out.window_low = percentile(vox, o.low_percentile);
  out.window_high = percentile(vox, o.high_percentile);
  const double lo = out.window_low, span = out.window_high > lo ? out.window_high - lo : 1.0;
  out.grey = cv::Mat(m.height, m.width, CV_8UC1);
  for (int v = 0; v < m.height; ++v) {
    const index_t iv = m.voxel_v(v);
    auto* row = out.grey.ptr<std::uint8_t>(v);
    for (int u = 0; u < m.width; ++u) {
      const double g = (double(vox[std::size_t(iv * m.nu + m.voxel_u(u))]) - lo) / span * 255.0;
      row[u] = std::isfinite(g) ? std::uint8_t(std::clamp(std::lround(g), 0L, 255L)) : 0;
    }
  }
  // the models cut by the plane: per pixel the particle it is deepest in
  const std::size_t npix = std::size_t(m.width) * std::size_t(m.height);
  std::vector<int> label(npix, -1);
  std::vector<double> depth(npix, 0.0);
  const double r = model.r;
  for (std::size_t pi = 0; pi < particles.size(); ++pi)
    for (const auto& [a, b] : model.segments[pi]) {
      if (!a.allFinite() || !b.allFinite() || !near_plane(m, a, b, r)) continue;
      const auto [u0, u1] = m.pixels_u(std::min(a[m.au], b[m.au]) - r, std::max(a[m.au], b[m.au]) + r);
      const auto [v0, v1] = m.pixels_v(std::min(a[m.av], b[m.av]) - r, std::max(a[m.av], b[m.av]) + r);
      for (int v = v0; v <= v1; ++v)
        for (int u = u0; u <= u1; ++u) {
          const double dist = segment_distance(m.point(u, v), a, b) - r;
          const std::size_t e = std::size_t(v) * std::size_t(m.width) + std::size_t(u);
          if (dist < 0 && (label[e] < 0 || dist < depth[e])) label[e] = int(pi), depth[e] = dist;
        }
    }
  std::vector<cv::Vec3b> colour(particles.size());
  for (std::size_t pi = 0; pi < particles.size(); ++pi) colour[pi] = particle_colour(particles[pi].id);
  out.image = cv::Mat(m.height, m.width, CV_8UC3);
  const double al = o.fill_alpha;
  for (int v = 0; v < m.height; ++v) {
    const auto* g = out.grey.ptr<std::uint8_t>(v);
    auto* row = out.image.ptr<cv::Vec3b>(v);
    for (int u = 0; u < m.width; ++u) {
      const std::size_t e = std::size_t(v) * std::size_t(m.width) + std::size_t(u);
      const int l = label[e];
      if (l < 0) {
        row[u] = cv::Vec3b(g[u], g[u], g[u]);
        continue;
      }
      auto differs = [&](int du, int dv) {
        const int uu = u + du, vv = v + dv;
        if (uu < 0 || vv < 0 || uu >= m.width || vv >= m.height) return false;  // no outline at the picture's edge
        return label[std::size_t(vv) * std::size_t(m.width) + std::size_t(uu)] != l;
      };
      const cv::Vec3b& c = colour[std::size_t(l)];
      if (differs(-1, 0) || differs(1, 0) || differs(0, -1) || differs(0, 1)) {
        row[u] = c;
      } else {
        for (int ch = 0; ch < 3; ++ch)
          row[u][ch] = std::uint8_t(std::lround((1 - al) * g[u] + al * c[ch]));
      }
    }
  }
  // the arm axes near the plane, projected
  const int thick = m.s <= 2 ? 1 : int(std::lround(m.s / 2));
  for (std::size_t pi = 0; pi < particles.size(); ++pi)
    for (const auto& [a, b] : model.segments[pi])
      if (a.allFinite() && b.allFinite() && (b - a).norm() > 0 && near_plane(m, a, b, r)) {
        const cv::Vec3b& c = colour[pi];
        cv::line(out.image, shifted(m.pixel(a)), shifted(m.pixel(b)), cv::Scalar(c[0], c[1], c[2]), thick, cv::LINE_8, 4);
      }
  // the contacts near the plane
  const double rc = std::max(2.0, 0.15 * 2 * r * m.s);
  for (const FoundContact& k : contacts) {
    if (!k.point_vox.allFinite() || std::abs(k.point_vox[m.an] - m.plane) > r) continue;
    const cv::Vec3b c = is_container(k.id_b) ? kWallContactColour : kContactColour;
    const cv::Point p = shifted(m.pixel(k.point_vox));
    cv::circle(out.image, p, int(std::lround((rc + 1) * 16)), cv::Scalar(0, 0, 0), cv::FILLED, cv::LINE_8, 4);
    cv::circle(out.image, p, int(std::lround(rc * 16)), cv::Scalar(c[0], c[1], c[2]), cv::FILLED, cv::LINE_8, 4);
  }
  // the ids of the particles centred near the plane, just above-right of the centre
  const double font = std::max(0.3, 0.012 * 2 * r * m.s);
  for (const FoundParticle& p : particles) {
    if (!p.centre_vox.allFinite() || std::abs(p.centre_vox[m.an] - m.plane) > r) continue;
    const cv::Point2d c = m.pixel(p.centre_vox);
    const cv::Point at(int(std::lround(c.x)) + 2, int(std::lround(c.y)) - 2);
    const std::string text = std::to_string(p.id);
    cv::putText(out.image, text, at, cv::FONT_HERSHEY_SIMPLEX, font, cv::Scalar(0, 0, 0), 2, cv::LINE_AA);
    cv::putText(out.image, text, at, cv::FONT_HERSHEY_SIMPLEX, font, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  }
}

}  // namespace

cv::Mat SlicePicture::composed() const {
  if (legend.empty()) return image;
  const int w = std::max(image.cols, legend.cols);
  cv::Mat out(image.rows + legend.rows, w, CV_8UC3, cv::Scalar(0, 0, 0));
  image.copyTo(out(cv::Rect(0, 0, image.cols, image.rows)));
  legend.copyTo(out(cv::Rect(0, image.rows, legend.cols, legend.rows)));
  return out;
}

std::string_view slice_plane_name(SlicePlane p) {
  switch (p) {
    case SlicePlane::xy: return "xy";
    case SlicePlane::xz: return "xz";
    case SlicePlane::yz: return "yz";
  }
  return "?";
}

std::string slice_file_name(SlicePlane p) { return fmt::format("slice_{}.png", slice_plane_name(p)); }

cv::Vec3b particle_colour(std::int64_t id) {
  std::uint64_t x = std::uint64_t(id) + 0x9E3779B97F4A7C15ull;  // SplitMix64 finaliser
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  x ^= x >> 31;
  const double h = double(x >> 11) * 0x1.0p-53 * 6.0, s = 0.8, v = 0.95;
  const int sector = std::min(5, int(h));
  const double f = h - sector, p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  double rgb[3];
  switch (sector) {
    case 0: rgb[0] = v, rgb[1] = t, rgb[2] = p; break;
    case 1: rgb[0] = q, rgb[1] = v, rgb[2] = p; break;
    case 2: rgb[0] = p, rgb[1] = v, rgb[2] = t; break;
    case 3: rgb[0] = p, rgb[1] = q, rgb[2] = v; break;
    case 4: rgb[0] = t, rgb[1] = p, rgb[2] = v; break;
    default: rgb[0] = v, rgb[1] = p, rgb[2] = q; break;
  }
  auto b = [](double c) { return std::uint8_t(std::lround(255 * c)); };
  return {b(rgb[2]), b(rgb[1]), b(rgb[0])};
}

double SliceOptions::scale_for(const Shape& volume) const { return scale > 0 ? scale : auto_slice_scale(volume); }

double auto_slice_scale(const Shape& sh) {
  const index_t n = std::max({sh.nx, sh.ny, sh.nz, index_t(1)});
  return std::max(1.0, std::ceil(double(kReadablePictureSide) / double(n)));
}

void SliceOptions::validate(const io::VolumeInfo& info) const {
  if (!(std::isfinite(scale) && scale >= 0))
    throw ParameterError(fmt::format("slices: scale {} must be > 0 (or 0: automatic)", scale));
  const double scale = scale_for(info.shape);
  if (!(std::isfinite(voxel_mm) && voxel_mm > 0))
    throw ParameterError(fmt::format("slices: voxel_mm {} must be > 0", voxel_mm));
  if (!(shape.d_mm > 0 && shape.L_mm >= shape.d_mm))
    throw ParameterError(fmt::format("slices: the shape needs 0 < d ≤ L, found d = {} mm, L = {} mm", shape.d_mm, shape.L_mm));
  if (!(low_percentile >= 0 && low_percentile < high_percentile && high_percentile <= 100))
    throw ParameterError(fmt::format("slices: grey window percentiles {} and {} need 0 ≤ low < high ≤ 100",
                                     low_percentile, high_percentile));
  if (!(fill_alpha >= 0 && fill_alpha <= 1))
    throw ParameterError(fmt::format("slices: fill_alpha {} must be in [0, 1]", fill_alpha));
  if (slab_slices < 1) throw ParameterError(fmt::format("slices: slab_slices {} must be ≥ 1", slab_slices));
  const Shape& sh = info.shape;
  if (sh.empty()) throw InputError(fmt::format("'{}': an empty volume has no slices", info.source));
  for (index_t n : {sh.nx, sh.ny, sh.nz})
    if (picture_side(n, scale) > kMaxPictureSide)
      throw ParameterError(fmt::format("slices: scale {} makes a picture side of {} pixels (limit {})", scale,
                                       picture_side(n, scale), kMaxPictureSide));
  for (const auto& [w, h] : {std::pair{sh.nx, sh.ny}, std::pair{sh.nx, sh.nz}, std::pair{sh.ny, sh.nz}})
    if (picture_side(w, scale) * picture_side(h, scale) > kMaxPicturePixels)
      throw ParameterError(fmt::format("slices: scale {} makes a picture of {} × {} pixels (limit {} pixels, ~1 GiB "
                                       "while drawing): lower the scale",
                                       scale, picture_side(w, scale), picture_side(h, scale), kMaxPicturePixels));
  if (at_vox) {
    const Eigen::Vector3d& p = *at_vox;
    const std::array<index_t, 3> n{sh.nx, sh.ny, sh.nz};
    for (int a = 0; a < 3; ++a)
      if (!std::isfinite(p[a]) || nearest_index(p[a]) < 0 || nearest_index(p[a]) >= n[std::size_t(a)])
        throw ParameterError(fmt::format("slices: the point (x, y, z) = ({}, {}, {}) voxels is outside the volume "
                                         "(x in [0, {}], y in [0, {}], z in [0, {}])",
                                         p.x(), p.y(), p.z(), sh.nx - 1, sh.ny - 1, sh.nz - 1));
  }
}

std::vector<SlicePicture> make_slices(io::SlabReader& reader, std::span<const FoundParticle> particles,
                                      std::span<const FoundContact> contacts, const SliceOptions& o) {
  const io::VolumeInfo& info = reader.info();
  o.validate(info);
  const Shape sh = info.shape;
  const double scale = o.scale_for(sh);
  const Eigen::Vector3d at =
      o.at_vox.value_or(Eigen::Vector3d(0.5 * double(sh.nx - 1), 0.5 * double(sh.ny - 1), 0.5 * double(sh.nz - 1)));
  std::vector<PlaneMap> maps;
  for (SlicePlane p : {SlicePlane::xy, SlicePlane::xz, SlicePlane::yz})
    if (o.planes[std::size_t(p)]) maps.push_back(plane_map(p, sh, at, scale));
  // the voxels of each picture, (v, u) in volume index order
  std::vector<std::vector<float>> vox(maps.size());
  for (std::size_t q = 0; q < maps.size(); ++q) vox[q].resize(std::size_t(maps[q].nu * maps[q].nv));
  const bool pass = o.planes[std::size_t(SlicePlane::xz)] || o.planes[std::size_t(SlicePlane::yz)];
  const index_t iz = nearest_index(at.z()), jy = nearest_index(at.y()), kx = nearest_index(at.x());
  const index_t es = index_t(dtype_size(info.dtype)), plane_elems = sh.ny * sh.nx;
  const index_t z_begin = pass ? 0 : iz, z_end = pass ? sh.nz : iz + 1, step = pass ? o.slab_slices : 1;
  std::vector<unsigned char> buf;
  for (index_t z0 = z_begin; z0 < z_end; z0 += step) {
    const index_t n = std::min(step, z_end - z0);
    buf.resize(std::size_t(n * plane_elems * es));
    reader.read(z0, n, buf.data());
    for (index_t dz = 0; dz < n; ++dz) {
      const index_t z = z0 + dz, base = dz * plane_elems;
      for (std::size_t q = 0; q < maps.size(); ++q) {
        float* dst = vox[q].data();
        switch (maps[q].plane_kind) {
          case SlicePlane::xy:
            if (z == iz)
              for (index_t e = 0; e < plane_elems; ++e) dst[e] = value_at(buf.data(), info.dtype, base + e);
            break;
          case SlicePlane::xz:
            for (index_t k = 0; k < sh.nx; ++k) dst[z * sh.nx + k] = value_at(buf.data(), info.dtype, base + jy * sh.nx + k);
            break;
          case SlicePlane::yz:
            for (index_t j = 0; j < sh.ny; ++j) dst[z * sh.ny + j] = value_at(buf.data(), info.dtype, base + j * sh.nx + kx);
            break;
        }
      }
    }
  }
  Model model;
  model.r = 0.5 * o.shape.d_mm / o.voxel_mm;
  const double h = o.shape.arm_half_length_mm() / o.voxel_mm;
  for (const FoundParticle& p : particles) model.segments.push_back(model_segments(p, o.shape, h));
  std::vector<SlicePicture> out(maps.size());
  for (std::size_t q = 0; q < maps.size(); ++q) {
    draw_picture(maps[q], vox[q], particles, model, contacts, o, out[q]);
    out[q].scale = scale;
    if (o.legend) draw_legend(o.voxel_mm, scale, out[q]);
  }
  return out;
}

void write_png(const std::filesystem::path& path, const cv::Mat& image) {
  std::vector<unsigned char> png;
  if (image.empty() || !cv::imencode(".png", image, png))
    throw ResourceError(fmt::format("cannot encode '{}' as PNG ({} × {} pixels, {} channels)", path.string(),
                                    image.cols, image.rows, image.channels()));
  io::AtomicFile f(path);
  f.write_all(png.data(), png.size());
  f.commit();
}

std::vector<std::filesystem::path> write_slices(const std::filesystem::path& dir, std::span<const SlicePicture> pictures) {
  std::vector<std::filesystem::path> written;
  for (const SlicePicture& p : pictures) {
    written.push_back(dir / slice_file_name(p.plane));
    write_png(written.back(), p.composed());
  }
  return written;
}

}  // namespace ct
