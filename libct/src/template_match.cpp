#include "ct/template_match.hpp"

#include <fmt/core.h>

#include <algorithm>
#include <array>
#include <limits>
#include <span>
#include <cmath>
#include <string>
#include <vector>

#include "ct/error.hpp"
#include "ct/geometry/segment_distance.hpp"
#include "robust_fit.hpp"

namespace ct {

namespace {

using detail::kTukey;
using detail::normal_cdf;
using detail::normal_pdf;
using detail::NormalEquations;
using detail::robust_scale;
using detail::tukey;

double mean_spacing(const Spacing& s) { return (s.x_mm + s.y_mm + s.z_mm) / 3.0; }
double edge_sigma_mm(const MatchOptions& o, const Spacing& s) {
  return edge_sigma_vox(o.psf_sigma_vox) * mean_spacing(s);
}
void append_flag(std::string& f, const char* s) {
  if (!f.empty()) f += '|';
  f += s;
}
void check_spacing(const Spacing& s, const char* who) {
  if (!(s.x_mm > 0 && s.y_mm > 0 && s.z_mm > 0 && std::isfinite(s.x_mm + s.y_mm + s.z_mm)))
    throw ParameterError(std::string(who) + ": spacing must be positive and finite");
}

// Closest arm segment of a straight star: (distance to its axis segment, arm index, unit normal).
struct Nearest {
  double dist;
  int arm;
  Eigen::Vector3d n;
  bool cap = false;  // beyond the cap centre (the round end)
};
Nearest nearest_arm(const StarShape& s, const Eigen::Vector3d& p) {
  const double h = s.arm_half_length_mm();
  Nearest best{1e300, -1, Eigen::Vector3d::UnitX()};
  for (int a = 0; a < s.n_arms(); ++a) {
    const double t0 = p.dot(s.arms[a]), t = std::clamp(t0, 0.0, h);
    const Eigen::Vector3d v = p - t * s.arms[a];
    const double d = v.norm();
    if (d < best.dist) best = {d, a, d > 0 ? Eigen::Vector3d(v / d) : Eigen::Vector3d(s.arms[a]), t0 > h};
  }
  return best;
}

// Samples on shells of radii rho (with thickness drho) around arm `a`'s axis segment [0, h]·e: the cylinder part and
// the hemispherical cap; emit(p, weight) with weight = volume element. Arc spacing ≈ s.
template <class Emit>
void arm_shell_samples(const Eigen::Vector3d& e, double h, double rho, double drho, double s, int phase, Emit&& emit) {
  Eigen::Vector3d u = std::abs(e.x()) < 0.9 ? e.cross(Eigen::Vector3d::UnitX()) : e.cross(Eigen::Vector3d::UnitY());
  u.normalize();
  const Eigen::Vector3d v = e.cross(u);
  constexpr double kGolden = 0.6180339887498949;
  if (h > 0) {
    const int nt = std::max(1, int(std::ceil(h / s)));
    const double dt = h / nt;
    const int nphi = std::max(3, int(std::ceil(2 * M_PI * rho / s)));
    const double dphi = 2 * M_PI / nphi;
    for (int i = 0; i < nt; ++i) {
      const double t = (i + 0.5) * dt;
      const double off = std::fmod((i + phase) * kGolden, 1.0);
      for (int m = 0; m < nphi; ++m) {
        const double phi = (m + off) * dphi;
        emit(Eigen::Vector3d(t * e + rho * (std::cos(phi) * u + std::sin(phi) * v)), dt * rho * dphi * drho);
      }
    }
  }
  const int nth = std::max(1, int(std::ceil(0.5 * M_PI * rho / s)));
  const double dth = 0.5 * M_PI / nth;
  for (int i = 0; i < nth; ++i) {
    const double th = (i + 0.5) * dth;
    const double ring = rho * std::sin(th);
    const int nphi = std::max(1, int(std::ceil(2 * M_PI * ring / s)));
    const double dphi = 2 * M_PI / nphi;
    const double off = std::fmod((i + phase) * kGolden, 1.0);
    for (int m = 0; m < nphi; ++m) {
      const double phi = (m + off) * dphi;
      const Eigen::Vector3d dir = std::cos(th) * e + std::sin(th) * (std::cos(phi) * u + std::sin(phi) * v);
      emit(Eigen::Vector3d(h * e + rho * dir), rho * rho * std::sin(th) * dth * dphi * drho);
    }
  }
}

// The grey crop with its foreign mask, read in lab mm.
struct Image {
  VolumeView<const std::uint16_t> grey;
  MaskView foreign;
  Eigen::Vector3d inv_s;  // 1 / spacing (x, y, z)
  Eigen::Vector3d lo;     // crop corner (x, y, z) in voxels
  bool has_foreign;

  Image(VolumeView<const std::uint16_t> g, Offset crop_lo, MaskView f, const Spacing& sp)
      : grey(g),
        foreign(f),
        inv_s(1.0 / sp.x_mm, 1.0 / sp.y_mm, 1.0 / sp.z_mm),
        lo(double(crop_lo.x), double(crop_lo.y), double(crop_lo.z)),
        has_foreign(f.data() != nullptr) {
    if (has_foreign && !(f.shape() == g.shape()))
      throw ParameterError("match_template: the foreign mask's shape " + to_string(f.shape()) +
                           " differs from the grey crop's " + to_string(g.shape()));
  }
  enum class At { ok, outside, foreign };
  // Trilinear grey at lab position q (mm).
  At sample(const Eigen::Vector3d& q_mm, double& value) const {
    const double x = q_mm.x() * inv_s.x() - lo.x(), y = q_mm.y() * inv_s.y() - lo.y(),
                 z = q_mm.z() * inv_s.z() - lo.z();
    const double fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
    const index_t k = index_t(fx), j = index_t(fy), i = index_t(fz);
    if (k < 0 || j < 0 || i < 0 || k + 1 >= grey.nx() || j + 1 >= grey.ny() || i + 1 >= grey.nz()) return At::outside;
    const double ax = x - fx, ay = y - fy, az = z - fz;
    const std::uint16_t* r00 = grey.row(i, j) + k;
    const std::uint16_t* r01 = r00 + grey.stride_y();
    const std::uint16_t* r10 = r00 + grey.stride_z();
    const std::uint16_t* r11 = r10 + grey.stride_y();
    if (has_foreign) {
      const std::uint8_t* m00 = foreign.row(i, j) + k;
      const std::uint8_t* m01 = m00 + foreign.stride_y();
      const std::uint8_t* m10 = m00 + foreign.stride_z();
      const std::uint8_t* m11 = m10 + foreign.stride_y();
      if (m00[0] | m00[1] | m01[0] | m01[1] | m10[0] | m10[1] | m11[0] | m11[1]) return At::foreign;
    }
    const double c00 = r00[0] + ax * (double(r00[1]) - r00[0]);
    const double c01 = r01[0] + ax * (double(r01[1]) - r01[0]);
    const double c10 = r10[0] + ax * (double(r10[1]) - r10[0]);
    const double c11 = r11[0] + ax * (double(r11[1]) - r11[0]);
    const double c0 = c00 + ay * (c01 - c00), c1 = c10 + ay * (c11 - c10);
    value = c0 + az * (c1 - c0);
    return At::ok;
  }
};

// Weighted LS of v ≈ b + Δ f.
bool solve_levels(double sw, double swf, double swff, double swv, double swfv, double& b, double& delta) {
  const double det = sw * swff - swf * swf;
  if (!(det > 1e-12 * sw * swff) || sw <= 0) return false;
  delta = (sw * swfv - swf * swv) / det;
  b = (swv - delta * swf) / sw;
  return true;
}

Eigen::Matrix3d rotation_exp(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a < 1e-15) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
}

// A band sample of the shape `from` (body mm) carried to the same place relative to the surface of `to` (another d
// and L, same arms): on a side its axial position scaled by h'/h and its radial offset from the surface kept; on a
// cap its offset from the cap centre kept, moved outward with the radius.
Eigen::Vector3d sample_on_shape(const Eigen::Vector3d& p, const StarShape& from, const StarShape& to) {
  const Nearest nr = nearest_arm(from, p);
  const Eigen::Vector3d& e = from.arms[std::size_t(nr.arm)];
  const double h = from.arm_half_length_mm(), h2 = to.arm_half_length_mm(), dr = to.radius_mm() - from.radius_mm();
  if (nr.cap) return h2 * e + (p - h * e) + dr * nr.n;
  const double t = p.dot(e);
  return (h > 0 ? t * h2 / h : t) * e + (p - t * e) + dr * nr.n;
}

// The final stage: forward-additive Gauss–Newton over the band's VOXELS at the current pose (each voxel once, no
// interpolation: the least-squares = maximum-likelihood estimate for white noise), on the 6 pose parameters and the
// two levels — and with kSize the particle's own size too: its radius r and cap-centre distance h (sd = dist − r +
// the curvature term, ∂(−sd)/∂r = 1 + k σ²/(2r²) with k = 1 on a side, 2 on a cap; ∂(−sd)/∂h = n·e_a on a cap, 0 on
// a side), on the voxels near one arm axis only (nearest_axis). The voxel set: the 8 trilinear corners of every fine
// band sample (carried to `shape`, sample_on_shape), deduplicated, every k-th kept so that at most `max_voxels`
// remain; with kSize chosen once more at the fitted size when it moved by more than a quarter of the band (a second
// round of steps).
struct VoxelRefine {
  int iterations = 0;
  bool converged = false;
  double rms = 0;
  PoseCovariance cov_mm = unmeasured_pose_covariance();  // (t in mm, ω) at the last step
  Eigen::Matrix2d size_cov_mm2 = Eigen::Matrix2d::Constant(std::numeric_limits<double>::quiet_NaN());  // (r, h)
};
// Neighbours (refine_pose_with_neighbours): capsules in lab mm, their blurred occupancies added to the model
// (I = b + Δ min(1, f + Σ_j Φ(−sd_j/σ))), and the edge's curvature term (sd + σ²/(2r) on a side, + σ²/r on a cap).
using detail::neighbour_occupancy;
using detail::NeighbourCapsule;

// The band's voxels (linear crop indices (i·ny + j)·nx + k) at pose (c, R) of `shape`.
std::vector<index_t> band_voxels(const Image& img, const TemplateModel& m, const StarShape& shape,
                                 const Eigen::Vector3d& c, const Eigen::Matrix3d& R) {
  const index_t nx = img.grey.nx(), ny = img.grey.ny(), nz = img.grey.nz();
  const bool carried = shape.d_mm != m.shape.d_mm || shape.L_mm != m.shape.L_mm;
  std::vector<std::uint64_t> seen(std::size_t((nx * ny * nz + 63) / 64), 0);
  std::vector<index_t> vox;
  for (const TemplateSample& t : m.levels.back().band) {
    Eigen::Vector3d p(t.p[0], t.p[1], t.p[2]);
    if (carried) p = sample_on_shape(p, m.shape, shape);
    const Eigen::Vector3d q = (c + R * p).cwiseProduct(img.inv_s) - img.lo;
    const index_t k0 = index_t(std::floor(q.x())), j0 = index_t(std::floor(q.y())), i0 = index_t(std::floor(q.z()));
    for (index_t di = 0; di < 2; ++di)
      for (index_t dj = 0; dj < 2; ++dj)
        for (index_t dk = 0; dk < 2; ++dk) {
          const index_t i = i0 + di, j = j0 + dj, k = k0 + dk;
          if (i < 0 || j < 0 || k < 0 || i >= nz || j >= ny || k >= nx) continue;
          const index_t lin = (i * ny + j) * nx + k;
          std::uint64_t& word = seen[std::size_t(lin >> 6)];
          const std::uint64_t bit = std::uint64_t(1) << (lin & 63);
          if (word & bit) continue;
          word |= bit;
          if (img.has_foreign && img.foreign(i, j, k)) continue;
          vox.push_back(lin);
        }
  }
  return vox;
}

// The size fit's voxels: those near ONE axis of the star only (the arms along one line — a hexapod's opposite pair —
// are one capsule). Where two axes' surfaces come within the band of each other (the creases where the arms meet) the
// blurred union is neither the min of the axes' sd (the pose's model: it misses the crease's blurred mass and fitted
// a hexapod's d 0.12 voxel too large noise-free at d = 10, σ_e = 1.04, a lone rod's 0.003) nor the independent
// product 1 − Π(1 − Φ_g) (exact for orthogonal half-spaces, but two crossing cylinders' surfaces meet at angles from
// 90° to tangent: −0.08 voxel on a cross of two axes): those voxels are left out, costing precision only.
// Returns the nearest arm (as nearest_arm) and in `second_sd` the distance to the surface of the nearest other axis.
Nearest nearest_axis(const StarShape& s, const Eigen::Vector3d& p, double r, double& second_sd) {
  const double h = s.arm_half_length_mm();
  Nearest best{1e300, -1, Eigen::Vector3d::UnitX()};
  std::array<double, 32> dist;  // refine_pose_with_neighbours admits at most 32 arms to a size fit
  for (int a = 0; a < s.n_arms(); ++a) {
    const Eigen::Vector3d& e = s.arms[std::size_t(a)];
    const double t0 = p.dot(e), t = std::clamp(t0, 0.0, h);
    const Eigen::Vector3d v = p - t * e;
    const double d = dist[std::size_t(a)] = v.norm();
    if (d < best.dist) best = {d, a, d > 0 ? Eigen::Vector3d(v / d) : Eigen::Vector3d(e), t0 > h};
  }
  double second = 1e300;
  for (int a = 0; a < s.n_arms(); ++a)
    if (a != best.arm && s.arms[std::size_t(a)].dot(s.arms[std::size_t(best.arm)]) > -0.999)
      second = std::min(second, dist[std::size_t(a)]);
  second_sd = second - r;
  return best;
}

template <bool kSize>
VoxelRefine refine_on_voxels(const Image& img, const TemplateModel& m, StarShape& shape, Eigen::Vector3d& c,
                             Eigen::Matrix3d& R, double& b, double& delta, const std::vector<NeighbourCapsule>& nb = {},
                             bool curvature = false, int iterations = -1, std::size_t max_voxels = 0) {
  constexpr int N = kSize ? 10 : 8;
  const MatchOptions& opt = m.options;
  const TemplateLevel& L = m.levels.back();
  const Eigen::Vector3d S(m.spacing.x_mm, m.spacing.y_mm, m.spacing.z_mm);
  const index_t nx = img.grey.nx(), ny = img.grey.ny();
  const double sigma = L.sigma_mm, wband = opt.band_sigmas * sigma, vx = mean_spacing(m.spacing);
  const double r0 = m.shape.radius_mm();
  double r = shape.radius_mm(), h = shape.arm_half_length_mm();
  VoxelRefine out;
  const int n_iter = iterations >= 0 ? iterations : opt.refine_iterations;
  std::vector<double> abs_e;
  for (int round = 0; round < (kSize ? 2 : 1); ++round) {
    const double r_start = r, h_start = h;
    const std::vector<index_t> vox = band_voxels(img, m, shape, c, R);
    const std::size_t cap = max_voxels > 0 ? max_voxels : opt.refine_max_voxels;
    const std::size_t stride = std::max<std::size_t>(1, (vox.size() + cap - 1) / cap);
    std::vector<float> occ;  // the neighbours' occupancy per used voxel (they do not move)
    if (!nb.empty()) {
      occ.assign(vox.size(), 0.0f);
      for (std::size_t n = 0; n < vox.size(); n += stride) {
        const index_t lin = vox[n], k = lin % nx, j = (lin / nx) % ny, i = lin / (nx * ny);
        const Eigen::Vector3d x = (Eigen::Vector3d(double(k), double(j), double(i)) + img.lo).cwiseProduct(S);
        occ[n] = float(neighbour_occupancy(nb, x, sigma));
      }
    }
    auto occupancy = [&](std::size_t n) { return occ.empty() ? 0.0 : double(occ[n]); };
    out.converged = false;
    for (int it = 0; it < n_iter; ++it) {
      const double c1 = curvature ? sigma * sigma / (2 * r) : 0.0;
      // residuals first (for the robust scale), then the normal equations
      abs_e.clear();
      for (std::size_t n = 0; n < vox.size(); n += stride) {
        const index_t lin = vox[n], k = lin % nx, j = (lin / nx) % ny, i = lin / (nx * ny);
        const Eigen::Vector3d x = (Eigen::Vector3d(double(k), double(j), double(i)) + img.lo).cwiseProduct(S);
        double second = 1e300;
        const Nearest nr = kSize ? nearest_axis(shape, R.transpose() * (x - c), r, second)
                                 : nearest_arm(shape, R.transpose() * (x - c));
        const double sd = nr.dist - r + (nr.cap ? 2 * c1 : c1);
        if (std::abs(sd) >= wband || second < wband) continue;
        const double f = std::min(1.0, normal_cdf(-sd / sigma) + occupancy(n));
        abs_e.push_back(std::abs(double(img.grey(i, j, k)) - b - delta * f));
      }
      if (abs_e.size() < 64) break;
      const double cut = opt.robust ? kTukey * robust_scale(abs_e) : 0.0;
      NormalEquations<N> ne;
      for (std::size_t n = 0; n < vox.size(); n += stride) {
        const index_t lin = vox[n], k = lin % nx, j = (lin / nx) % ny, i = lin / (nx * ny);
        const Eigen::Vector3d x = (Eigen::Vector3d(double(k), double(j), double(i)) + img.lo).cwiseProduct(S);
        const Eigen::Vector3d q = x - c;
        double second = 1e300;
        const Nearest nr = kSize ? nearest_axis(shape, R.transpose() * q, r, second) : nearest_arm(shape, R.transpose() * q);
        const double sd = nr.dist - r + (nr.cap ? 2 * c1 : c1);
        if (std::abs(sd) >= wband || second < wband) continue;
        const double z = sd / sigma, fsum = normal_cdf(-z) + occupancy(n), f = std::min(1.0, fsum);
        const double e = double(img.grey(i, j, k)) - b - delta * f;
        const double w = opt.robust ? tukey(e, cut) : 1.0;
        if (w == 0) continue;
        const Eigen::Vector3d nl = R * nr.n;
        const double dm = fsum < 1.0 ? delta * normal_pdf(z) / sigma : 0.0;  // ∂m/∂(−sd)
        Eigen::Matrix<double, N, 1> J;
        if constexpr (kSize) {
          const double dr = 1.0 + (nr.cap ? 2.0 : 1.0) * c1 / r;  // ∂(−sd)/∂r (c1 / r = σ²/(2r²))
          const double dh = nr.cap ? nr.n.dot(shape.arms[std::size_t(nr.arm)]) : 0.0;
          J << dm * nl, dm * q.cross(nl), dm * dr, dm * dh, 1.0, f;
        } else {
          J << dm * nl, dm * q.cross(nl), 1.0, f;
        }
        ne.add_counted(J, w, e);
      }
      out.rms = ne.rms();
      const Eigen::Matrix<double, N, N> C = ne.covariance();
      out.cov_mm = C.template topLeftCorner<6, 6>();
      if constexpr (kSize) out.size_cov_mm2 = C.template block<2, 2>(6, 6);
      const Eigen::Matrix<double, N, 1> d = ne.solve();
      if (!d.allFinite()) break;
      const Eigen::Vector3d t = d.template head<3>(), w = d.template segment<3>(3);
      // a step beyond a quarter of the band means the start was not converged: stop, keep the pose
      if (t.norm() > 0.25 * wband || w.norm() * m.reach_mm > 0.25 * wband) break;
      double ds = 0;
      if constexpr (kSize) {
        ds = std::max(std::abs(d[6]), std::abs(d[7]));
        // a size step beyond a quarter of the band is shortened to it (a size far from the template's converges
        // in a few steps); one leaving (0.3 r₀, 3 r₀) × [0, ∞) ends the fit at the last size
        const double f = ds > 0.25 * wband ? 0.25 * wband / ds : 1.0;
        if (!(r + f * d[6] > 0.3 * r0 && r + f * d[6] < 3 * r0) || !(h + f * d[7] >= 0)) break;
        r += f * d[6], h += f * d[7];
        shape.d_mm = 2 * r;
        shape.L_mm = 2 * (h + r);
      }
      c += t;
      R = nearest_rotation(rotation_exp(w) * R);
      b += d[N - 2], delta += d[N - 1];
      ++out.iterations;
      if (t.norm() < opt.tol_centre_vox * vx && w.norm() < opt.tol_angle_deg * M_PI / 180 &&
          ds < opt.tol_centre_vox * vx) {
        out.converged = true;
        break;
      }
    }
    // the size moved the band: once more on the voxels of the fitted one
    if (!(std::max(std::abs(r - r_start), std::abs(h - h_start)) > 0.25 * wband)) break;
  }
  return out;
}

}  // namespace

void MatchOptions::validate() const {
  auto bad = [](const char* name, double v, const char* what) {
    throw ParameterError(std::string("match options: ") + name + " = " + std::to_string(v) + " " + what);
  };
  if (!(psf_sigma_vox >= 0 && std::isfinite(psf_sigma_vox))) bad("psf_sigma_vox", psf_sigma_vox, "must be ≥ 0");
  if (!(band_sigmas > 0 && std::isfinite(band_sigmas))) bad("band_sigmas", band_sigmas, "must be > 0");
  if (!std::isfinite(surface_spacing_vox)) bad("surface_spacing_vox", surface_spacing_vox, "must be finite");
  if (radial_samples < 1) bad("radial_samples", radial_samples, "must be ≥ 1");
  if (levels < 1 || levels > 6) bad("levels", levels, "must be in 1..6");
  if (!(coarse_factor >= 1 && std::isfinite(coarse_factor))) bad("coarse_factor", coarse_factor, "must be ≥ 1");
  if (max_iterations < 1) bad("max_iterations", max_iterations, "must be ≥ 1");
  if (!(tol_centre_vox > 0)) bad("tol_centre_vox", tol_centre_vox, "must be > 0");
  if (!(tol_angle_deg > 0)) bad("tol_angle_deg", tol_angle_deg, "must be > 0");
  if (refine_iterations < 0) bad("refine_iterations", refine_iterations, "must be ≥ 0");
  if (refine_max_voxels < 1000) bad("refine_max_voxels", double(refine_max_voxels), "must be ≥ 1000");
  if (!std::isfinite(overlap_spacing_vox)) bad("overlap_spacing_vox", overlap_spacing_vox, "must be finite");
  if (!(noise_sigma >= 0 && std::isfinite(noise_sigma))) bad("noise_sigma", noise_sigma, "must be ≥ 0");
}

TemplateModel build_template(const StarShape& shape, const Spacing& spacing, const MatchOptions& opt) {
  opt.validate();
  check_spacing(spacing, "build_template");
  if (shape.is_sphere()) throw ParameterError("build_template: the shape is a sphere (use fit_sphere)");
  TemplateModel m;
  m.shape = shape;
  m.spacing = spacing;
  m.options = opt;
  const double vox = mean_spacing(spacing);
  const double d_vox = shape.d_mm / vox;
  const double s_fine = (opt.surface_spacing_vox > 0 ? opt.surface_spacing_vox : std::max(1.0, d_vox / 6.0)) * vox;
  const double sigma_e = edge_sigma_mm(opt, spacing);
  const double r = shape.radius_mm(), h = shape.arm_half_length_mm();
  double reach = 0;
  for (int k = opt.levels - 1; k >= 0; --k) {
    TemplateLevel L;
    // Coarse widths are capped at half the arm radius (a wider edge model than the arm makes no sense).
    L.sigma_mm = k == 0 ? sigma_e : std::max(sigma_e, std::min(sigma_e * std::pow(opt.coarse_factor, k), 0.5 * r));
    const double w = opt.band_sigmas * L.sigma_mm;
    const double s = s_fine * std::sqrt(std::pow(opt.coarse_factor, k));
    reach = std::max(reach, h + r + w);
    const double drho = 2 * w / opt.radial_samples;
    for (int a = 0; a < shape.n_arms(); ++a)
      for (int j = 0; j < opt.radial_samples; ++j) {
        const double rho = r - w + (j + 0.5) * drho;
        if (rho <= 0.05 * r) continue;  // a coarse band wider than the arm: its inner part is dropped
        arm_shell_samples(shape.arms[a], h, rho, drho, s, j, [&](const Eigen::Vector3d& p, double wt) {
          const Nearest nr = nearest_arm(shape, p);
          if (nr.arm != a) return;
          const double sd = nr.dist - r;
          if (std::abs(sd) >= w) return;
          const double z = sd / L.sigma_mm;
          const Eigen::Vector3d g = -normal_pdf(z) / L.sigma_mm * nr.n;  // ∇f, f = Φ(−sd/σ)
          const Eigen::Vector3d pg = p.cross(g);
          TemplateSample t;
          for (int c = 0; c < 3; ++c) t.p[c] = float(p[c]), t.g[c] = float(g[c]), t.g[3 + c] = float(pg[c]);
          t.f = float(normal_cdf(-z));
          t.w = float(wt);
          L.band.push_back(t);
        });
      }
    m.levels.push_back(std::move(L));
  }
  m.reach_mm = reach;
  // Interior samples for the overlap: the solid shrunk by the blur's half-level shift σ_e²/(2r) of a cylinder.
  const double r_bin = r - sigma_e * sigma_e / (2 * r);
  const double so = (opt.overlap_spacing_vox > 0 ? opt.overlap_spacing_vox : std::max(1.0, d_vox / 12.0)) * vox;
  const int nr = std::max(1, int(std::ceil(r_bin / so)));
  const double dr = r_bin / nr;
  for (int a = 0; a < shape.n_arms(); ++a)
    for (int j = 0; j < nr; ++j) {
      const double rho = (j + 0.5) * dr;
      arm_shell_samples(shape.arms[a], h, rho, dr, so, j, [&](const Eigen::Vector3d& p, double wt) {
        const Nearest n = nearest_arm(shape, p);
        if (n.arm != a || n.dist >= r_bin) return;
        const double f = normal_cdf(-(n.dist - r + sigma_e * sigma_e / (2 * r)) / sigma_e);
        m.interior.push_back({{float(p.x()), float(p.y()), float(p.z())}, float(wt), float(f)});
      });
    }
  return m;
}

namespace {

// The template's interior sample p (body mm, of `from`) carried to the solid of `to` (another d and L, same arms):
// its axial position on a side scaled by h'/h and its distance from the axis by r'/r, its offset from a cap's centre
// by r'/r; *w scaled by the volume element's change.
Eigen::Vector3d interior_on_shape(const Eigen::Vector3d& p, const StarShape& from, const StarShape& to, double* w) {
  const Nearest nr = nearest_arm(from, p);
  const Eigen::Vector3d& e = from.arms[std::size_t(nr.arm)];
  const double h = from.arm_half_length_mm(), h2 = to.arm_half_length_mm(), k = to.radius_mm() / from.radius_mm();
  if (nr.cap) {
    *w *= k * k * k;
    return h2 * e + k * (p - h * e);
  }
  const double t = p.dot(e), a = h > 0 ? h2 / h : 1.0;
  *w *= a * k * k;
  return a * t * e + k * (p - t * e);
}

// The overlap (see the header) of `shape` at pose (c, R) — the template's own shape, or another size of it (the
// interior samples carried, interior_on_shape): the fraction of the solid above `level`, the expected one under noise
// σ_n (0: the model's own step), and the volumes (mm³) of the samples in all, inside the crop and not foreign, and
// outside the crop.
struct Overlap {
  double overlap = 0, expected = 1, in_all = 0, in_ok = 0, in_out = 0;
};
Overlap overlap_at(const Image& img, const TemplateModel& model, const StarShape& shape, const Eigen::Vector3d& c,
                   const Eigen::Matrix3d& R, double b, double delta, double level, double sigma_n) {
  const bool carried = shape.d_mm != model.shape.d_mm || shape.L_mm != model.shape.L_mm;
  const double sigma = model.levels.back().sigma_mm, r = shape.radius_mm();
  double in_all = 0, in_ok = 0, in_fg = 0, in_out = 0, in_expected = 0;
  for (const InteriorSample& t : model.interior) {
    double w = t.w, f = t.f;
    Eigen::Vector3d p(t.p[0], t.p[1], t.p[2]);
    if (carried) {
      p = interior_on_shape(p, model.shape, shape, &w);
      const Nearest nr = nearest_arm(shape, p);
      f = normal_cdf(-(nr.dist - r + sigma * sigma / (2 * r)) / sigma);  // as the template's InteriorSample::f
    }
    const Eigen::Vector3d q = c + R * p;
    double v = 0;
    in_all += w;
    const Image::At at = img.sample(q, v);
    if (at == Image::At::outside) in_out += w;
    if (at != Image::At::ok) continue;
    in_ok += w;
    if (v > level) in_fg += w;
    const double m = b + delta * f;
    in_expected += w * (sigma_n > 0 ? normal_cdf((m - level) / sigma_n) : double(m > level));
  }
  Overlap o;
  o.overlap = in_ok > 0 ? in_fg / in_ok : 0.0;
  o.expected = in_ok > 0 ? in_expected / in_ok : 1.0;
  o.in_all = in_all, o.in_ok = in_ok, o.in_out = in_out;
  return o;
}

}  // namespace

MatchResult match_template(VolumeView<const std::uint16_t> grey, Offset crop_lo, MaskView foreign, double threshold,
                           const TemplateModel& model, const Pose& init) {
  if (!init.centre_vox.allFinite() || !init.R.allFinite())
    throw ParameterError("match_template: the initial pose is not finite (centre " +
                         fmt::format("{} {} {}", init.centre_vox.x(), init.centre_vox.y(), init.centre_vox.z()) + ")");
  const Image img(grey, crop_lo, foreign, model.spacing);
  const MatchOptions& opt = model.options;
  const Eigen::Vector3d S(model.spacing.x_mm, model.spacing.y_mm, model.spacing.z_mm);
  const double vox = mean_spacing(model.spacing);
  Eigen::Vector3d c = init.centre_vox.cwiseProduct(S);
  Eigen::Matrix3d R = nearest_rotation(init.R);
  MatchResult res;
  double b = 0, delta = 0;
  bool have_levels = false;
  std::vector<double> val, abs_e;
  std::vector<float> rw;
  double usable_fraction = 1.0;
  bool failed = false;
  for (std::size_t lev = 0; lev < model.levels.size() && !failed; ++lev) {
    const TemplateLevel& L = model.levels[lev];
    const auto& band = L.band;
    const std::size_t n = band.size();
    val.assign(n, 0.0);
    rw.assign(n, 1.0f);
    const bool fine = lev + 1 == model.levels.size();
    const double scale = std::pow(opt.coarse_factor, double(model.levels.size() - 1 - lev));
    const double tol_t = opt.tol_centre_vox * scale * vox, tol_w = opt.tol_angle_deg * scale * M_PI / 180.0;
    const double w_band = opt.band_sigmas * L.sigma_mm;
    bool conv = false;
    for (int it = 0; it < opt.max_iterations; ++it) {
      // 1. the image at the samples
      double wsum_all = 0, wsum_ok = 0;
      for (std::size_t s = 0; s < n; ++s) {
        const TemplateSample& t = band[s];
        const Eigen::Vector3d q = c + R * Eigen::Vector3d(t.p[0], t.p[1], t.p[2]);
        wsum_all += t.w;
        if (img.sample(q, val[s]) == Image::At::ok) {
          wsum_ok += t.w;
        } else {
          val[s] = NAN;
        }
      }
      ++res.evaluations;
      usable_fraction = wsum_all > 0 ? wsum_ok / wsum_all : 0.0;
      // 2. levels b, Δ (weighted by the previous robust weights)
      double sw = 0, swf = 0, swff = 0, swv = 0, swfv = 0;
      for (std::size_t s = 0; s < n; ++s) {
        if (std::isnan(val[s])) continue;
        const double w = double(band[s].w) * rw[s], f = band[s].f;
        sw += w, swf += w * f, swff += w * f * f, swv += w * val[s], swfv += w * f * val[s];
      }
      if (!solve_levels(sw, swf, swff, swv, swfv, b, delta) || !(delta > 0)) {
        failed = true;
        break;
      }
      have_levels = true;
      // 3. residuals, robust weights
      abs_e.clear();
      for (std::size_t s = 0; s < n; ++s)
        if (!std::isnan(val[s])) abs_e.push_back(std::abs(val[s] - b - delta * band[s].f));
      const double cut = opt.robust ? kTukey * robust_scale(abs_e) : 0.0;
      // 4. Gauss–Newton step
      NormalEquations<6> ne;
      for (std::size_t s = 0; s < n; ++s) {
        if (std::isnan(val[s])) continue;
        const TemplateSample& t = band[s];
        const double e = val[s] - b - delta * t.f;
        const double r_w = opt.robust ? tukey(e, cut) : 1.0;
        rw[s] = float(r_w);
        const double w = double(t.w) * r_w;
        if (w == 0) continue;
        Eigen::Matrix<double, 6, 1> J;
        for (int k = 0; k < 6; ++k) J[k] = t.g[k];
        ne.add(J, w, e);
      }
      res.rms_residual = ne.rms();
      const Eigen::Matrix<double, 6, 1> d = ne.solve() / delta;
      if (!d.allFinite()) {
        failed = true;
        break;
      }
      // clamp the step to half the band
      Eigen::Vector3d t = d.head<3>(), w = d.tail<3>();
      const double lim = 0.5 * w_band;
      const double st = std::max(t.norm() / lim, w.norm() * model.reach_mm / lim);
      if (st > 1) t /= st, w /= st;
      ++res.iterations;
      R = nearest_rotation(R * rotation_exp(-w));
      c -= R * t;
      if (t.norm() < tol_t && w.norm() < tol_w) {
        conv = true;
        break;
      }
    }
    if (fine) res.converged = conv && !failed;
  }
  if (!failed && opt.refine_iterations > 0) {
    StarShape shape = model.shape;
    const VoxelRefine vr = refine_on_voxels<false>(img, model, shape, c, R, b, delta);
    res.iterations += vr.iterations;
    if (vr.iterations > 0) res.rms_residual = vr.rms;
    res.pose_cov = pose_covariance_vox(vr.cov_mm, vox);
    res.converged = res.converged && (vr.converged || vr.iterations == opt.refine_iterations);
  }
  res.pose.centre_vox = c.cwiseQuotient(S);
  res.pose.R = R;
  res.background_level = b;
  res.particle_level = b + delta;
  // Overlap with the (sub-voxel) binarized image, binarized at the particle's own mid level b + Δ/2 when the levels
  // were fitted: a global threshold away from it (Otsu on a packing in a tube: 10 % of Δ above the mid level on
  // data-synthetic/pour-a3.3) moves the binarized surface by a quarter of a voxel and costs a d = 10 particle 5 %.
  const double level = have_levels && delta != 0 ? b + 0.5 * delta : threshold;
  // and the overlap a perfect fit would have under the noise σ_n (MatchOptions::noise_sigma, else the fit's residual
  // rms): Σ w Φ((b + Δ f − level)/σ_n) over the same samples — at a CNR of 2–3 the noise alone takes 15–20 % of a
  // correctly fitted particle below its mid level, and the paper's 0.87 failed every particle of such a scan
  const double sigma_n = opt.noise_sigma > 0 ? opt.noise_sigma : res.rms_residual;
  const Overlap ov = overlap_at(img, model, model.shape, c, R, b, delta, level, have_levels ? sigma_n : 0.0);
  res.overlap = ov.overlap;
  res.expected_overlap = have_levels ? ov.expected : 1.0;
  const double in_all = ov.in_all, in_ok = ov.in_ok, in_out = ov.in_out;
  if (failed || !have_levels)
    append_flag(res.flags, "failed");
  else if (res.overlap < opt.overlap_failed * res.expected_overlap)
    append_flag(res.flags, "failed");
  if (res.overlap < opt.overlap_bent * res.expected_overlap) append_flag(res.flags, "bent");
  if (!res.converged) append_flag(res.flags, "not_converged");
  if (in_all > 0 && in_out > 0.02 * in_all) append_flag(res.flags, "truncated");
  if (in_all > 0 && in_all - in_ok - in_out > 0.02 * in_all) append_flag(res.flags, "masked");
  if (usable_fraction < 0.5) append_flag(res.flags, "few_samples");
  return res;
}

MatchResult match_template(VolumeView<const std::uint16_t> grey, Offset crop_lo, MaskView foreign, double threshold,
                           const StarShape& shape, const Spacing& spacing, const Pose& init, const MatchOptions& opt) {
  return match_template(grey, crop_lo, foreign, threshold, build_template(shape, spacing, opt), init);
}

namespace {

// What a sphere's band voxels see besides the sphere itself: the neighbours' blurred balls (particle occupancy
// f_nb) and the container's blurred wall and floor (occupancy f_c, grey g_c = Σ level · occupancy). All zero in the
// first pass (the neighbours and the container masked instead).
struct SphereBandVoxel {
  Eigen::Vector3d x;  // mm
  double v;           // grey
  double f_nb = 0, f_c = 0, g_c = 0;
  double rho = 0, z = 0, f = 0;  // this iteration's |x − c|, edge coordinate and own occupancy Φ(−z)
};

constexpr double kFarSigmas = 5.0;  // a blurred surface further than this many σ_e adds nothing measurable

// The others' occupancies at x (mm; its voxel coordinates x ⊘ S, the others' geometry in voxels of the x size —
// the pipeline's voxels are cubic).
void add_surroundings(const SphereSurroundings& s, std::span<const std::size_t> near, const Eigen::Vector3d& S,
                      double sigma, SphereBandVoxel& p) {
  const double sv = sigma / S.x();  // σ_e in voxels
  const Eigen::Vector3d xv = p.x.cwiseQuotient(S);
  for (std::size_t j : near) {
    const ContactBody& n = s.neighbours[j];
    const double rj = n.radius_vox, z = ((xv - n.centre_vox).norm() - rj + sv * sv / rj) / sv;
    if (z < kFarSigmas) p.f_nb += normal_cdf(-z);  // beyond: < 3·10⁻⁷ of Δ
  }
  // the container: the union of floor and wall (where they meet, the floor's level)
  double f_floor = 0, f_wall = 0;
  if (s.floor && xv.z() - s.floor->z_vox < kFarSigmas * sv) f_floor = normal_cdf((s.floor->z_vox - xv.z()) / sv);
  if (s.tube) {
    const double rho = tube_radial_distance_vox(*s.tube, xv);
    if (s.tube->inner_radius_vox - rho < kFarSigmas * sv)
      f_wall = normal_cdf((rho - s.tube->inner_radius_vox) / sv) - normal_cdf((rho - s.tube->outer_radius_vox) / sv);
  }
  p.f_c = f_floor + f_wall * (1 - f_floor);
  p.g_c = s.floor_level * f_floor + s.wall_level * f_wall * (1 - f_floor);
}

// Gauss–Newton on (centre, radius, b, Δ) over the voxels within the band of the current ball, the model
//   m(x) = b (1 − f_c) + g_c + Δ · min(1, Φ(−(|x − c| − r + σ²/r)/σ) + f_nb)
// (a blurred ball's half level lies σ²/r inside its surface; the others as SphereBandVoxel says; exact for disjoint
// bodies up to that curvature term), Tukey-weighted. `levels_first`: b, Δ by least squares at the starting geometry
// (the first pass, no others). Writes centre, radius, levels, covariance, rms, iterations and converged into out;
// false when the fit failed (too few voxels, a singular step, r or Δ not positive).
bool sphere_gauss_newton(VolumeView<const std::uint16_t> grey, Offset lo, MaskView foreign, const Spacing& sp,
                         const MatchOptions& opt, const SphereSurroundings* others, bool levels_first, int iterations,
                         Eigen::Vector3d& c, double& r, double& b, double& delta, SphereFit& out) {
  const bool has_foreign = foreign.data() != nullptr;
  const Eigen::Vector3d S(sp.x_mm, sp.y_mm, sp.z_mm);
  const Eigen::Vector3d L(double(lo.x), double(lo.y), double(lo.z));
  const double vox = mean_spacing(sp);
  const double sigma = edge_sigma_mm(opt, sp);
  const double wband = opt.band_sigmas * sigma;
  std::vector<SphereBandVoxel> band;
  std::vector<double> abs_e;
  std::vector<std::size_t> near;
  // The surroundings' occupancies do not depend on this sphere's parameters: computed once per voxel (lazily, in a
  // box around the start with a voxel of room; outside it, directly), from the neighbours that can reach the box.
  SphereSurroundings local;
  index_t bi0 = 0, bj0 = 0, bk0 = 0, bnz = 0, bny = 0, bnx = 0;
  std::vector<std::array<double, 3>> cache;  // f_nb, f_c, g_c; NaN = not yet computed
  if (others) {
    local = *others;
    const double room = (r + 2 * wband + 2 * vox + kFarSigmas * sigma) / S.x();  // voxels, from the start's centre
    const Eigen::Vector3d cv = c.cwiseQuotient(S);
    for (std::size_t j = 0; j < others->neighbours.size(); ++j) {
      const ContactBody& n = others->neighbours[j];
      if ((n.centre_vox - cv).norm() < room + n.radius_vox) near.push_back(j);
    }
    if (local.floor && cv.z() - room >= local.floor->z_vox) local.floor = nullptr;
    if (local.tube) {  // the clearance at the box's top and bottom too (a split cell's upper tube is offset)
      double clearance = tube_wall_clearance_vox(*local.tube, cv);
      for (double dz : {-room, room})
        clearance = std::min(clearance, tube_wall_clearance_vox(*local.tube, cv + Eigen::Vector3d(0, 0, dz)));
      if (clearance >= room) local.tube = nullptr;
    }
    const double ext = r + wband + 2 * vox;
    const Eigen::Vector3d a = (c - Eigen::Vector3d::Constant(ext)).cwiseQuotient(S) - L;
    const Eigen::Vector3d z = (c + Eigen::Vector3d::Constant(ext)).cwiseQuotient(S) - L;
    bk0 = std::max<index_t>(0, index_t(std::floor(a.x()))), bnx = std::min(grey.nx() - 1, index_t(std::ceil(z.x()))) - bk0 + 1;
    bj0 = std::max<index_t>(0, index_t(std::floor(a.y()))), bny = std::min(grey.ny() - 1, index_t(std::ceil(z.y()))) - bj0 + 1;
    bi0 = std::max<index_t>(0, index_t(std::floor(a.z()))), bnz = std::min(grey.nz() - 1, index_t(std::ceil(z.z()))) - bi0 + 1;
    if (bnx > 0 && bny > 0 && bnz > 0)
      cache.assign(std::size_t(bnx * bny * bnz), {std::numeric_limits<double>::quiet_NaN(), 0.0, 0.0});
  }
  const bool any_other = !near.empty() || local.floor || local.tube;
  auto surroundings = [&](index_t i, index_t j, index_t k, SphereBandVoxel& p) {
    const index_t ci = i - bi0, cj = j - bj0, ck = k - bk0;
    if (ci < 0 || cj < 0 || ck < 0 || ci >= bnz || cj >= bny || ck >= bnx) {
      add_surroundings(local, near, S, sigma, p);
      return;
    }
    std::array<double, 3>& e = cache[std::size_t((ci * bny + cj) * bnx + ck)];
    if (std::isnan(e[0])) {
      SphereBandVoxel q{p.x, p.v};
      add_surroundings(local, near, S, sigma, q);
      e = {q.f_nb, q.f_c, q.g_c};
    }
    p.f_nb = e[0], p.f_c = e[1], p.g_c = e[2];
  };
  // Voxel list of the box around the current sphere, rebuilt each iteration (the sphere moves little).
  // A large sphere's band is thinned to about refine_max_voxels (as the template's voxel stage): the voxels on every
  // stride-th plane of the lattice X + 3Y + 7Z ≡ 0 (mod stride), X, Y, Z the volume's voxel indices — the same voxels
  // whatever the crop and from one iteration to the next. d = 60 voxels at σ_e = 1: 70 000 band voxels, stride 2.
  const double band_voxels = 4 * 3.14159265358979323846 * (r / vox) * (r / vox) * 2 * (wband / vox);
  const auto stride = static_cast<index_t>(std::max(1.0, std::ceil(band_voxels / double(opt.refine_max_voxels))));
  auto collect = [&]() {
    band.clear();
    const double ext = r + wband + vox;
    const Eigen::Vector3d a = (c - Eigen::Vector3d::Constant(ext)).cwiseQuotient(S) - L;
    const Eigen::Vector3d z = (c + Eigen::Vector3d::Constant(ext)).cwiseQuotient(S) - L;
    const index_t k0 = std::max<index_t>(0, index_t(std::floor(a.x()))),
                  k1 = std::min(grey.nx() - 1, index_t(std::ceil(z.x())));
    const index_t j0 = std::max<index_t>(0, index_t(std::floor(a.y()))),
                  j1 = std::min(grey.ny() - 1, index_t(std::ceil(z.y())));
    const index_t i0 = std::max<index_t>(0, index_t(std::floor(a.z()))),
                  i1 = std::min(grey.nz() - 1, index_t(std::ceil(z.z())));
    for (index_t i = i0; i <= i1; ++i)
      for (index_t j = j0; j <= j1; ++j)
        for (index_t k = k0; k <= k1; ++k) {
          if (stride > 1 && ((k + lo.x) + 3 * (j + lo.y) + 7 * (i + lo.z)) % stride != 0) continue;
          if (has_foreign && foreign(i, j, k)) continue;
          const Eigen::Vector3d x = (Eigen::Vector3d(double(k), double(j), double(i)) + L).cwiseProduct(S);
          if (std::abs((x - c).norm() - r) >= wband) continue;
          SphereBandVoxel p{x, double(grey(i, j, k))};
          if (any_other) surroundings(i, j, k, p);
          band.push_back(p);
        }
  };
  auto own = [&](const SphereBandVoxel& p) {
    return normal_cdf(-((p.x - c).norm() - r + sigma * sigma / r) / sigma);
  };
  bool conv = false;
  for (int it = 0; it < iterations; ++it) {
    collect();
    if (band.size() < 16) return false;
    if (it == 0 && levels_first) {  // levels by LS at the starting geometry (afterwards they are GN parameters)
      double sw = 0, swf = 0, swff = 0, swv = 0, swfv = 0;
      for (const SphereBandVoxel& p : band) {
        const double f = own(p);
        sw += 1, swf += f, swff += f * f, swv += p.v, swfv += f * p.v;
      }
      if (!solve_levels(sw, swf, swff, swv, swfv, b, delta) || !(delta > 0)) return false;
    }
    abs_e.clear();
    for (SphereBandVoxel& p : band) {  // one erfc per voxel and iteration
      p.rho = (p.x - c).norm();
      p.z = (p.rho - r + sigma * sigma / r) / sigma;  // blur moves a ball's half level in by σ²/r
      p.f = normal_cdf(-p.z);
      abs_e.push_back(std::abs(p.v - b * (1 - p.f_c) - p.g_c - delta * std::min(1.0, p.f + p.f_nb)));
    }
    const double cut = opt.robust ? kTukey * robust_scale(abs_e) : 0.0;
    NormalEquations<6> ne;
    for (const SphereBandVoxel& p : band) {
      const Eigen::Vector3d dx = p.x - c;
      const double rho = p.rho, z = p.z, f = p.f + p.f_nb;
      const bool clamped = f > 1;
      const double dm = clamped ? 0.0 : delta * normal_pdf(z) / sigma;
      const double e = p.v - b * (1 - p.f_c) - p.g_c - delta * (clamped ? 1.0 : f);
      const double w = opt.robust ? tukey(e, cut) : 1.0;
      if (w == 0) continue;
      Eigen::Matrix<double, 6, 1> J;
      const Eigen::Vector3d u = rho > 0 ? Eigen::Vector3d(dx / rho) : Eigen::Vector3d::Zero();
      J << dm * u, dm * (1 + sigma * sigma / (r * r)), 1 - p.f_c, clamped ? 1.0 : f;  // ∂m/∂(c, r, b, Δ)
      ne.add_counted(J, w, e);
    }
    out.rms_residual = ne.rms();
    {
      const Eigen::Matrix<double, 6, 6> C = ne.covariance();
      out.centre_cov_vox = C.topLeftCorner<3, 3>() / (vox * vox);
      out.radius_var_vox2 = C(3, 3) / (vox * vox);
      out.centre_radius_cov_vox2 = C.block<3, 1>(0, 3) / (vox * vox);
    }
    const Eigen::Matrix<double, 6, 1> d = ne.solve(1e-9);
    if (!d.allFinite()) return false;
    Eigen::Vector3d dc = d.head<3>();
    double dr = d[3];
    const double st = std::max(dc.norm(), std::abs(dr)) / (0.5 * wband);
    if (st > 1) dc /= st, dr /= st;
    c += dc, r += dr, b += d[4], delta += d[5];
    ++out.iterations;
    if (!(r > 0) || !(delta > 0)) return false;
    if (dc.norm() < opt.tol_centre_vox * vox && std::abs(dr) < opt.tol_centre_vox * vox) {
      conv = true;
      break;
    }
  }
  out.converged = conv;
  return true;
}

void store_sphere(const Eigen::Vector3d& c, double r, double b, double delta, const Spacing& sp, SphereFit& out) {
  out.centre_vox = c.cwiseQuotient(Eigen::Vector3d(sp.x_mm, sp.y_mm, sp.z_mm));
  out.radius_mm = r;
  out.radius_vox = r / mean_spacing(sp);
  out.background_level = b;
  out.particle_level = b + delta;
}

}  // namespace

SphereFit fit_sphere(VolumeView<const std::uint16_t> grey, Offset lo, MaskView foreign, double threshold,
                     const StarShape& shape, const Spacing& sp, const Eigen::Vector3d& init_centre_vox,
                     const MatchOptions& opt) {
  opt.validate();
  check_spacing(sp, "fit_sphere");
  const bool has_foreign = foreign.data() != nullptr;
  if (has_foreign && !(foreign.shape() == grey.shape()))
    throw ParameterError("fit_sphere: the foreign mask's shape " + to_string(foreign.shape()) +
                         " differs from the grey crop's " + to_string(grey.shape()));
  const Eigen::Vector3d S(sp.x_mm, sp.y_mm, sp.z_mm);
  const Eigen::Vector3d L(double(lo.x), double(lo.y), double(lo.z));
  const double sigma = edge_sigma_mm(opt, sp);
  if (!init_centre_vox.allFinite()) throw ParameterError("fit_sphere: the initial centre is not finite");
  Eigen::Vector3d c = init_centre_vox.cwiseProduct(S);
  double r = shape.radius_mm(), b = 0, delta = 0;
  SphereFit out;
  const bool ok = sphere_gauss_newton(grey, lo, foreign, sp, opt, nullptr, true, opt.max_iterations, c, r, b, delta, out);
  store_sphere(c, r, b, delta, sp, out);
  out.converged = out.converged && ok;
  // Overlap: voxel centres inside the fitted ball shrunk by the blur's half-level shift σ²/r; and the overlap a
  // perfect fit would have under the noise σ_n (MatchOptions::noise_sigma, else the fit's residual rms):
  // Σ Φ((m − t)/σ_n) over the same voxels, m the model grey there (at a CNR of 2–3 the noise alone takes 10–15 % of
  // a correctly fitted ball below t). No voxel inside: overlap 0 against 1, failed (as the template's).
  const double r_bin = r - sigma * sigma / r;
  const double sigma_n = opt.noise_sigma > 0 ? opt.noise_sigma : out.rms_residual;
  double n_in = 0, n_fg = 0, n_expected = 0;
  {
    const Eigen::Vector3d a = (c - Eigen::Vector3d::Constant(r)).cwiseQuotient(S) - L;
    const Eigen::Vector3d z = (c + Eigen::Vector3d::Constant(r)).cwiseQuotient(S) - L;
    for (index_t i = std::max<index_t>(0, index_t(std::ceil(a.z()))); i <= std::min(grey.nz() - 1, index_t(z.z())); ++i)
      for (index_t j = std::max<index_t>(0, index_t(std::ceil(a.y()))); j <= std::min(grey.ny() - 1, index_t(z.y()));
           ++j)
        for (index_t k = std::max<index_t>(0, index_t(std::ceil(a.x()))); k <= std::min(grey.nx() - 1, index_t(z.x()));
             ++k) {
          const Eigen::Vector3d x = (Eigen::Vector3d(double(k), double(j), double(i)) + L).cwiseProduct(S);
          const double rho = (x - c).norm();
          if (rho >= r_bin || (has_foreign && foreign(i, j, k))) continue;
          n_in += 1;
          if (double(grey(i, j, k)) > threshold) n_fg += 1;
          const double m = b + delta * normal_cdf(-(rho - r + sigma * sigma / r) / sigma);
          n_expected += sigma_n > 0 ? normal_cdf((m - threshold) / sigma_n) : double(m > threshold);
        }
  }
  out.overlap = n_in > 0 ? n_fg / n_in : 0;
  out.expected_overlap = n_in > 0 ? n_expected / n_in : 1.0;
  if (!ok || out.overlap < opt.overlap_failed * out.expected_overlap) append_flag(out.flags, "failed");
  if (!out.converged) append_flag(out.flags, "not_converged");
  return out;
}

SphereFit refine_sphere_with_neighbours(VolumeView<const std::uint16_t> grey, Offset lo, MaskView foreign,
                                        const Spacing& sp, const SphereFit& first, const SphereSurroundings& others,
                                        const MatchOptions& opt, int iterations) {
  opt.validate();
  check_spacing(sp, "refine_sphere_with_neighbours");
  if (iterations < 0) throw ParameterError("refine_sphere_with_neighbours: iterations must be ≥ 0");
  if (foreign.data() != nullptr && !(foreign.shape() == grey.shape()))
    throw ParameterError("refine_sphere_with_neighbours: the foreign mask's shape " + to_string(foreign.shape()) +
                         " differs from the grey crop's " + to_string(grey.shape()));
  if (!first.centre_vox.allFinite() || !(first.radius_mm > 0) || !(first.particle_level > first.background_level))
    throw ParameterError("refine_sphere_with_neighbours: the first fit is not usable (centre, radius or levels)");
  Eigen::Vector3d c = first.centre_vox.cwiseProduct(Eigen::Vector3d(sp.x_mm, sp.y_mm, sp.z_mm));
  double r = first.radius_mm, b = first.background_level, delta = first.particle_level - first.background_level;
  SphereFit out = first;
  out.iterations = 0;
  out.converged = false;
  if (!sphere_gauss_newton(grey, lo, foreign, sp, opt, &others, false, iterations, c, r, b, delta, out)) return first;
  store_sphere(c, r, b, delta, sp, out);
  return out;
}

PoseRefinement refine_pose_with_neighbours(VolumeView<const std::uint16_t> grey, Offset crop_lo, MaskView foreign,
                                          const TemplateModel& model, const Pose& pose, double background,
                                          double particle, std::span<const ContactBody> neighbours,
                                          const RefineOptions& ro) {
  const int iterations = ro.iterations;
  const StarShape* own_shape = ro.own_shape;
  const bool fit_size = ro.fit_size;
  if (iterations < 0) throw ParameterError("refine_pose_with_neighbours: iterations must be ≥ 0");
  if (ro.max_voxels > 0 && ro.max_voxels < 1000)
    throw ParameterError(fmt::format("refine_pose_with_neighbours: max_voxels = {} must be 0 or ≥ 1000", ro.max_voxels));
  if (!pose.centre_vox.allFinite() || !pose.R.allFinite())
    throw ParameterError("refine_pose_with_neighbours: the pose is not finite");
  StarShape shape = own_shape ? *own_shape : model.shape;
  if (shape.arms.size() != model.shape.arms.size() || !(shape.d_mm > 0 && shape.L_mm > shape.d_mm) ||
      !std::isfinite(shape.L_mm) || (fit_size && shape.arms.size() > 32))
    throw ParameterError(fmt::format("refine_pose_with_neighbours: the particle's own shape (d {} mm, L {} mm, {} arms) "
                                     "is not a star of the template's {} arms",
                                     shape.d_mm, shape.L_mm, shape.arms.size(), model.shape.arms.size()));
  const Image img(grey, crop_lo, foreign, model.spacing);
  const Eigen::Vector3d S(model.spacing.x_mm, model.spacing.y_mm, model.spacing.z_mm);
  // only the neighbours' arms that come within the band of one of this particle's arms
  const double r = shape.radius_mm(), h = shape.arm_half_length_mm();
  const double reach = r + model.options.band_sigmas * model.levels.back().sigma_mm + mean_spacing(model.spacing) +
                       (fit_size ? 0.25 * r : 0.0);  // a size fit may grow the arms
  const Eigen::Vector3d c0 = pose.centre_vox.cwiseProduct(S);
  std::vector<NeighbourCapsule> nb;
  for (std::size_t j = 0; j < neighbours.size(); ++j)
    for (const ArmSegment& a : neighbours[j].arms) {
      const NeighbourCapsule k{a.p0.cwiseProduct(S), a.p1.cwiseProduct(S), neighbours[j].radius_vox * model.spacing.x_mm, j};
      bool near = false;
      for (int b = 0; b < shape.n_arms() && !near; ++b)
        near = closest_points_segments(c0, c0 + (fit_size ? 1.25 * h : h) * (pose.R * shape.arms[std::size_t(b)]),
                                       k.p0, k.p1).distance < reach + k.radius;
      if (near) nb.push_back(k);
    }
  PoseRefinement out;
  Eigen::Vector3d c = pose.centre_vox.cwiseProduct(S);
  Eigen::Matrix3d R = pose.R;
  double b = background, delta = particle - background;
  const VoxelRefine vr =
      fit_size ? refine_on_voxels<true>(img, model, shape, c, R, b, delta, nb, true, iterations, ro.max_voxels)
               : refine_on_voxels<false>(img, model, shape, c, R, b, delta, nb, true, iterations, ro.max_voxels);
  out.pose.centre_vox = c.cwiseQuotient(S);
  out.pose.R = R;
  out.background_level = b;
  out.particle_level = b + delta;
  out.iterations = vr.iterations;
  out.converged = vr.converged;
  out.pose_cov = pose_covariance_vox(vr.cov_mm, mean_spacing(model.spacing));
  out.size.d_mm = shape.d_mm;
  out.size.L_mm = shape.L_mm;
  if (fit_size && vr.iterations > 0) {
    // (d, L) = (2r, 2h + 2r): C_dL = A C_rh Aᵀ
    Eigen::Matrix2d A;
    A << 2, 0, 2, 2;
    out.size.cov_mm2 = A * vr.size_cov_mm2 * A.transpose();
    out.size.fitted = true;
    const Overlap ov = overlap_at(img, model, shape, c, R, b, delta, b + 0.5 * delta, vr.rms);
    out.overlap = ov.overlap;
    out.expected_overlap = ov.expected;
  }
  return out;
}

}  // namespace ct
