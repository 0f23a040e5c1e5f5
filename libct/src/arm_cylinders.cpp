#include "ct/arm_cylinders.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <vector>

#include "ct/error.hpp"
#include "ct/geometry/segment_distance.hpp"
#include "ct/template_match.hpp"
#include "ct/units.hpp"
#include "robust_fit.hpp"

namespace ct {

namespace {

using detail::kTukey;
using detail::normal_cdf;
using detail::normal_pdf;
using detail::NormalEquations;
using detail::robust_scale;
using detail::tukey;

struct ArmVoxel {
  float x, y, z;  // position relative to the particle centre, mm
  float v;        // grey value
};

// An arm's centreline model: from the particle centre (the origin here), x(s) = s u + ½ (s − s₀)₊² k for s ∈ [0, h]
// (u unit, k ⟂ u its curvature vector: straight up to s₀, then a parabola, the small-angle form of a circular arc),
// radius r, a round cap about x(h).
struct Arm {
  Eigen::Vector3d u = Eigen::Vector3d::UnitX();
  Eigen::Vector3d k = Eigen::Vector3d::Zero();
  double s0 = 0;  // the bend's start (mm from the centre)
  double bent_length(double s) const { return std::max(0.0, s - s0); }
  Eigen::Vector3d point(double s) const { return s * u + 0.5 * bent_length(s) * bent_length(s) * k; }
};

// Two unit vectors completing u to an orthonormal basis.
void basis(const Eigen::Vector3d& u, Eigen::Vector3d& e1, Eigen::Vector3d& e2) {
  const Eigen::Vector3d a = std::abs(u.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  e1 = (a - a.dot(u) * u).normalized();
  e2 = u.cross(e1);
}

// Signed distance of x from an arm: s = clamp(x·u, 0, h), q = x − x(s) (⟂ u), sd = |q| − r (to first order in the
// slope (s − s₀)₊|k|; exact for a straight arm), n = q/|q|; cap = the clamp at h was active.
struct ArmDistance {
  double sd, s;
  Eigen::Vector3d n;
  bool cap;
};
// `c1` = σ_e²/(2r): the blurred surface's half level lies that far inside a cylinder (twice that inside the
// spherical cap) — the first-order curvature correction of the planar edge profile, added to sd.
ArmDistance arm_sd(const Arm& a, double h, double r, double c1, const Eigen::Vector3d& x) {
  const double t = x.dot(a.u), s = std::clamp(t, 0.0, h);
  const Eigen::Vector3d q = x - a.point(s);
  const double rho = q.norm();
  return {rho - r + (t > h ? 2 * c1 : c1), s, rho > 1e-12 ? Eigen::Vector3d(q / rho) : Eigen::Vector3d(a.u.unitOrthogonal()),
          t > h};
}

// The outward TLS line direction of the arm's centreline over the part at centre distance [from, to] (the truth's
// definition, synth/truth.hpp): 33 points of the centreline, principal axis of their scatter.
Eigen::Vector3d fitted_direction(const Arm& a, double from, double to) {
  constexpr int kN = 33;
  std::array<Eigen::Vector3d, kN> p;
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (int i = 0; i < kN; ++i) {
    const double s = from + (to - from) * i / (kN - 1);  // arc length ≈ centre distance to second order
    p[std::size_t(i)] = a.point(s);
    m += p[std::size_t(i)];
  }
  m /= kN;
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (const auto& q : p) C += (q - m) * (q - m).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  Eigen::Vector3d u = es.eigenvectors().col(2);
  return u.dot(a.u) < 0 ? Eigen::Vector3d(-u) : u;
}

// The standard deviation (rad; the mean variance over the two axes ⟂ it) of fitted_direction(a) under the covariance
// C of the fit's (α, β, k₁, k₂, s₀) (e₁, e₂ the basis of a.u; the first five of its seven parameters), through the
// direction's derivatives by central differences. fitted: bit p set = parameter p was fitted (α, β: 1 | 2; k₁, k₂:
// 4 | 8; s₀: 16); the others were held and add nothing.
double direction_sigma_rad(const Arm& a, double from, double to, const Eigen::Matrix<double, 7, 7>& C, int fitted,
                           double h) {
  Eigen::Vector3d e1, e2, f1, f2;
  basis(a.u, e1, e2);
  const Eigen::Vector3d d0 = fitted_direction(a, from, to);
  basis(d0, f1, f2);
  Eigen::Matrix<double, 2, 5> Jd = Eigen::Matrix<double, 2, 5>::Zero();
  for (int p = 0; p < 5; ++p) {
    if (!(fitted >> p & 1)) continue;
    const double st = p < 2 ? 1e-5 : p < 4 ? 1e-5 / h : 1e-4 * h;
    auto moved = [&](double t) {
      Arm b = a;
      if (p == 0) b.u = (a.u + t * e1).normalized();
      if (p == 1) b.u = (a.u + t * e2).normalized();
      if (p == 2) b.k += t * e1;
      if (p == 3) b.k += t * e2;
      if (p == 4) b.s0 += t;
      b.k -= b.k.dot(b.u) * b.u;
      return fitted_direction(b, from, to);
    };
    const Eigen::Vector3d dd = (moved(st) - moved(-st)) / (2 * st);
    Jd(0, p) = dd.dot(f1);
    Jd(1, p) = dd.dot(f2);
  }
  const Eigen::Matrix2d V = Jd * C.topLeftCorner<5, 5>() * Jd.transpose();
  return std::sqrt(std::max(0.0, 0.5 * V.trace()));
}

}  // namespace

void CylinderFitOptions::validate() const {
  auto bad = [](const char* name, double v, const char* what) {
    throw ParameterError(fmt::format("cylinder fit options: {} = {} {}", name, v, what));
  };
  if (!(psf_sigma_vox >= 0 && std::isfinite(psf_sigma_vox))) bad("psf_sigma_vox", psf_sigma_vox, "must be ≥ 0");
  if (!(band_sigmas > 0 && std::isfinite(band_sigmas))) bad("band_sigmas", band_sigmas, "must be > 0");
  if (max_iterations < 1) bad("max_iterations", max_iterations, "must be ≥ 1");
  if (sweeps < 1 || sweeps > 10) bad("sweeps", sweeps, "must be in 1..10");
  if (!(tol_angle_deg > 0)) bad("tol_angle_deg", tol_angle_deg, "must be > 0");
  if (max_voxels_per_arm < 100) bad("max_voxels_per_arm", double(max_voxels_per_arm), "must be ≥ 100");
  if (min_voxels < 10) bad("min_voxels", double(min_voxels), "must be ≥ 10");
  if (!(max_turn_deg > 0 && max_turn_deg <= 90)) bad("max_turn_deg", max_turn_deg, "must be in (0, 90]");
  if (!(curvature_chi2 >= 0)) bad("curvature_chi2", curvature_chi2, "must be ≥ 0 (+inf: never curved)");
  if (!(max_bend_start >= 0 && max_bend_start < 1)) bad("max_bend_start", max_bend_start, "must be in [0, 1)");
  if (!(bend_start_chi2 >= 0)) bad("bend_start_chi2", bend_start_chi2, "must be ≥ 0 (+inf: never freed)");
  if (!(bend_start_min_range_d >= 0)) bad("bend_start_min_range_d", bend_start_min_range_d, "must be ≥ 0");
}

BendResult fit_arm_cylinders(VolumeView<const std::uint16_t> grey, MaskView foreign, const Eigen::Vector3d& centre_vox,
                             const Eigen::Matrix3d& R, const StarShape& shape, const Spacing& sp, double background,
                             double particle, const ArmOptions& range_options, const CylinderFitOptions& o,
                             std::span<const ContactBody> neighbours) {
  o.validate();
  range_options.validate();
  const bool has_foreign = foreign.data() != nullptr;
  if (has_foreign && !(foreign.shape() == grey.shape() && foreign.offset() == grey.offset()))
    throw ParameterError("fit_arm_cylinders: the foreign mask " + to_string(foreign.shape()) +
                         " does not cover the grey crop " + to_string(grey.shape()));
  if (!centre_vox.allFinite() || !R.allFinite()) throw ParameterError("fit_arm_cylinders: the pose is not finite");
  if (!(sp.x_mm > 0 && sp.y_mm > 0 && sp.z_mm > 0 && std::isfinite(sp.x_mm + sp.y_mm + sp.z_mm)))
    throw ParameterError("fit_arm_cylinders: spacing must be positive and finite");
  if (!(std::isfinite(background) && std::isfinite(particle) && particle != background))
    throw ParameterError(fmt::format("fit_arm_cylinders: levels background = {}, particle = {} must be finite and differ",
                                     background, particle));

  BendResult res;
  res.bend_sigma_deg.fill(kUnmeasuredSigmaDeg);
  if (shape.is_sphere()) {
    res.flags = "sphere";
    return res;
  }
  const FitRange range = arm_fit_range(shape, range_options);
  res.fit_from_mm = range.from_mm;
  res.fit_to_mm = range.to_mm;
  res.fit_from_vox = range.from_mm / sp.x_mm;
  res.fit_to_vox = range.to_mm / sp.x_mm;
  if (range.short_arms) res.flags = "short_arms";

  const Eigen::Vector3d S(sp.x_mm, sp.y_mm, sp.z_mm);
  const double vox = (sp.x_mm + sp.y_mm + sp.z_mm) / 3.0;
  const double sigma = edge_sigma_vox(o.psf_sigma_vox) * vox;
  const double r = shape.radius_mm(), h = shape.arm_half_length_mm();
  const double half_band = o.band_sigmas * sigma + vox;
  const double c1 = o.curvature_correction ? sigma * sigma / (2 * r) : 0.0;
  const Eigen::Vector3d c = centre_vox.cwiseProduct(S);
  const Offset lo = grey.offset();
  const int na = shape.n_arms();
  std::vector<Eigen::Vector3d> u0(static_cast<std::size_t>(na));
  for (int a = 0; a < na; ++a) u0[std::size_t(a)] = (R * shape.arms[std::size_t(a)]).normalized();

  // The voxels of each arm (fixed for the whole fit: selected about the pose's capsules): from the fit range's start
  // out over the cap.
  std::vector<std::vector<ArmVoxel>> vox_of(static_cast<std::size_t>(na));
  for (int a = 0; a < na; ++a) {
    const Eigen::Vector3d& u = u0[std::size_t(a)];
    const double reach = r + half_band;
    Eigen::Vector3d bmin = Eigen::Vector3d::Constant(1e300), bmax = -bmin;
    for (double t : {range.from_mm, h}) {
      const Eigen::Vector3d q = c + t * u;
      bmin = bmin.cwiseMin(q - Eigen::Vector3d::Constant(reach));
      bmax = bmax.cwiseMax(q + Eigen::Vector3d::Constant(reach));
    }
    auto lo_idx = [&](int ax, index_t off, index_t n) {
      return std::clamp<index_t>(index_t(std::floor(bmin[ax] / S[ax])) - off, 0, n);
    };
    auto hi_idx = [&](int ax, index_t off, index_t n) {
      return std::clamp<index_t>(index_t(std::ceil(bmax[ax] / S[ax])) - off + 1, 0, n);
    };
    const index_t k0 = lo_idx(0, lo.x, grey.nx()), k1 = hi_idx(0, lo.x, grey.nx());
    const index_t j0 = lo_idx(1, lo.y, grey.ny()), j1 = hi_idx(1, lo.y, grey.ny());
    const index_t i0 = lo_idx(2, lo.z, grey.nz()), i1 = hi_idx(2, lo.z, grey.nz());
    std::vector<ArmVoxel>& out = vox_of[std::size_t(a)];
    // every k-th band voxel, k from the band's volume (a shell of the side plus a hemispherical one of the cap):
    // the list never holds more than about max_voxels_per_arm (the stores were the cost at the paper's d = 37)
    const double r_in = std::max(0.0, r - half_band), r_out = r + half_band;
    const double shell_mm3 = M_PI * (r_out * r_out - r_in * r_in) * std::max(0.0, h - range.from_mm) +
                             2.0 / 3.0 * M_PI * (r_out * r_out * r_out - r_in * r_in * r_in);
    const double est = shell_mm3 / (S.x() * S.y() * S.z());
    const std::size_t keep_every =
        std::max<std::size_t>(1, std::size_t(std::floor(est / double(o.max_voxels_per_arm))));
    std::size_t seen = 0;
    out.reserve(std::min<std::size_t>(std::size_t(est / double(keep_every)) + 64, 4 * o.max_voxels_per_arm));
    // per row (i, j), only the k where the voxel can be within `reach` of the axis (the cylinder about u of that
    // radius, t in [from, h + reach]): w(k) = w0 + k·dx, its part ⟂ u q0 + k·qd, |q|² ≤ reach² a quadratic in k
    const Eigen::Vector3d dx(S.x(), 0, 0);
    const Eigen::Vector3d qd = dx - dx.dot(u) * u;
    const double qa = qd.squaredNorm(), du = dx.dot(u);
    for (index_t i = i0; i < i1; ++i)
      for (index_t j = j0; j < j1; ++j) {
        const Eigen::Vector3d w0 = Eigen::Vector3d(double(lo.x), double(j + lo.y), double(i + lo.z)).cwiseProduct(S) - c;
        double klo = double(k0), khi = double(k1 - 1);
        const Eigen::Vector3d q0 = w0 - w0.dot(u) * u;
        const double qb = q0.dot(qd), qc = q0.squaredNorm() - reach * reach;
        if (qa < 1e-12 * S.x() * S.x()) {
          if (qc > 0) continue;
        } else {
          const double disc = qb * qb - qa * qc;
          if (disc < 0) continue;
          const double sq = std::sqrt(disc);
          klo = std::max(klo, (-qb - sq) / qa - 1);
          khi = std::min(khi, (-qb + sq) / qa + 1);
        }
        const double t0 = w0.dot(u), tlo = range.from_mm - vox, thi = h + reach;
        if (std::abs(du) < 1e-12 * S.x()) {
          if (t0 < tlo || t0 > thi) continue;
        } else {
          const double ka = (tlo - t0) / du, kb = (thi - t0) / du;
          klo = std::max(klo, std::min(ka, kb) - 1);
          khi = std::min(khi, std::max(ka, kb) + 1);
        }
        if (klo > khi) continue;
        const index_t ka = std::max(k0, index_t(std::floor(klo))), kb = std::min(k1 - 1, index_t(std::ceil(khi)));
        for (index_t k = ka; k <= kb; ++k) {
          const Eigen::Vector3d x =
              Eigen::Vector3d(double(k + lo.x), double(j + lo.y), double(i + lo.z)).cwiseProduct(S) - c;
          const double t = x.dot(u);
          if (t < range.from_mm) continue;
          const double rho = (x - std::min(t, h) * u).norm();
          if (std::abs(rho - r) >= half_band) continue;
          bool mine = true;  // fit_arms' assignment: the largest projection (ties: the lower arm index)
          for (int b = 0; b < na && mine; ++b)
            if (b != a) {
              const double tb = x.dot(u0[std::size_t(b)]);
              mine = b < a ? tb < t : tb <= t;
            }
          if (!mine) continue;
          if (has_foreign && foreign(i, j, k)) continue;
          if (seen++ % keep_every != 0) continue;
          out.push_back({float(x.x()), float(x.y()), float(x.z()), float(grey(i, j, k))});
        }
      }
    if (out.size() > 2 * o.max_voxels_per_arm) {  // the estimate was low: every k-th again
      const std::size_t stride = (out.size() + o.max_voxels_per_arm - 1) / o.max_voxels_per_arm;
      std::size_t n = 0;
      for (std::size_t m = 0; m < out.size(); m += stride) out[n++] = out[m];
      out.resize(n);
    }
  }

  // The neighbours' arms near each arm (mm, relative to the centre): those whose capsule comes within the band of
  // the arm's fit region, with the turn allowed.
  using Capsule = detail::NeighbourCapsule;
  std::vector<std::vector<Capsule>> near(static_cast<std::size_t>(na));
  for (std::size_t nbi = 0; nbi < neighbours.size(); ++nbi)
    for (const ArmSegment& seg : neighbours[nbi].arms) {
      const Capsule cap{seg.p0.cwiseProduct(S) - c, seg.p1.cwiseProduct(S) - c, neighbours[nbi].radius_vox * sp.x_mm,
                        nbi};
      for (int a = 0; a < na; ++a) {
        const Eigen::Vector3d& u = u0[std::size_t(a)];
        const double d = closest_points_segments(range.from_mm * u, h * u, cap.p0, cap.p1).distance;
        if (d < r + half_band + cap.radius + std::sin(o.max_turn_deg / kRad2Deg) * h) near[std::size_t(a)].push_back(cap);
      }
    }
  std::vector<Arm> arm(static_cast<std::size_t>(na));
  for (int a = 0; a < na; ++a) arm[std::size_t(a)].u = u0[std::size_t(a)];
  std::vector<Eigen::Matrix<double, 7, 7>> cov(static_cast<std::size_t>(na), Eigen::Matrix<double, 7, 7>::Zero());
  std::vector<char> ok(static_cast<std::size_t>(na), 0), bent(static_cast<std::size_t>(na), 0),
      free_start(static_cast<std::size_t>(na), 0);
  std::vector<double> rms(static_cast<std::size_t>(na), 0.0);
  const double max_turn = 5.0 / kRad2Deg, tol = o.tol_angle_deg / kRad2Deg;
  const double max_bend = max_turn / h;  // curvature step limit: 5° of tip turn
  const double contrast = std::abs(particle - background);
  std::vector<float> sd_other, nb_occ;
  std::vector<double> abs_e;

  // the bend's start stays in [0, s0_max]: beyond it too little of the arm is bent to tell s₀ from k
  const double s0_max = o.max_bend_start * h;
  // ... and is freed only on arms whose fit range is long enough for it (bend_start_min_range_d diameters)
  // (free roots only: with rigid roots nothing else moves the root, and s₀ is freed on every arm)
  const bool rigid = o.rigid_roots;
  const bool start_allowed = rigid || range.to_mm - range.from_mm >= o.bend_start_min_range_d * 2 * r;
  // Gauss–Newton on one arm from P (curvature and start free, or the curvature held at 0), the others fixed
  // (sd_other). Parameters (α, β, k₁, k₂, s₀, b, Δ).
  struct Fit {
    Arm P;
    double b = 0, delta = 0;
    NormalEquations<7> ne;
    bool failed = false;
    double score = 0;  // straight fits: the score (Lagrange multiplier) statistic of the curvature
    Eigen::Matrix<double, 7, 7> curved_cov = Eigen::Matrix<double, 7, 7>::Zero();  // straight fits: σ̂² H⁻¹ with k free
  };
  auto fit_one = [&](const std::vector<ArmVoxel>& V, Arm P, bool curved, bool free_start) {
    if (!free_start) P.s0 = 0;
    Fit F;
    if (!curved) P.k.setZero();
    double b = background, delta = particle - background;
    for (int it = 0; it < o.max_iterations; ++it) {
      Eigen::Vector3d e1, e2;
      basis(P.u, e1, e2);
      P.k -= P.k.dot(P.u) * P.u;  // the curvature stays ⟂ u
      abs_e.clear();
      for (std::size_t n = 0; n < V.size(); ++n) {
        const Eigen::Vector3d x(V[n].x, V[n].y, V[n].z);
        const double sd = std::min(arm_sd(P, h, r, c1, x).sd, double(sd_other[n]));
        const double F = std::min(1.0, normal_cdf(-sd / sigma) + double(nb_occ[n]));
        abs_e.push_back(std::abs(double(V[n].v) - b - delta * F));
      }
      // the scale floored at 5 % of the contrast: on (nearly) noise-free data the MAD of the model's own small
      // errors would make every voxel near the junction or the cap an outlier, and the weights lopsided
      const double cut = o.robust ? kTukey * std::max(robust_scale(abs_e), 0.05 * contrast) : 0.0;
      F.ne = NormalEquations<7>{};
      for (std::size_t n = 0; n < V.size(); ++n) {
        const Eigen::Vector3d x(V[n].x, V[n].y, V[n].z);
        const ArmDistance d = arm_sd(P, h, r, c1, x);
        const bool own = d.sd <= double(sd_other[n]);
        const double z = (own ? d.sd : double(sd_other[n])) / sigma, Fsum = normal_cdf(-z) + double(nb_occ[n]);
        const double Phi = std::min(1.0, Fsum);
        const double e = double(V[n].v) - b - delta * Phi;
        const double w = tukey(e, cut);
        if (w == 0) continue;
        const double g = own && Fsum < 1.0 ? -delta * normal_pdf(z) / sigma : 0.0;  // ∂I/∂ρ
        // with ℓ = (s − s₀)₊ the bent length: ∂ρ/∂α = −s (n·e₁) − ℓ (x·e₁)(n·k) on the side, −s (n·e₁) on the cap
        // (s = h there); ∂ρ/∂k₁ = −½ ℓ² (n·e₁); ∂ρ/∂s₀ = ℓ (n·k)
        const double n1 = d.n.dot(e1), n2 = d.n.dot(e2), nk = d.n.dot(P.k);
        const double l = P.bent_length(d.s), side = d.cap ? 0.0 : l;
        Eigen::Matrix<double, 7, 1> J;
        J << -g * (d.s * n1 + side * x.dot(e1) * nk), -g * (d.s * n2 + side * x.dot(e2) * nk), -g * 0.5 * l * l * n1,
            -g * 0.5 * l * l * n2, g * l * nk, 1.0, Phi;
        F.ne.add(J, w, e);
      }
      if (F.ne.n < long(o.min_voxels)) {
        F.failed = true;
        break;
      }
      // s₀ does not move a straight arm: held (its row and column replaced by the identity)
      if (!curved || !free_start || P.k.norm() * h < 1e-4) F.ne.hold(4);  // (k ≈ 0: s₀ has no gradient yet)
      if (rigid) {  // the root's direction is the body's (refined with the centre below), not the arm's
        F.ne.hold(0);
        F.ne.hold(1);
      }
      if (!curved) {  // the straight model: k held at 0 (its rows and columns replaced by the identity)
        // the score test of k ≠ 0 at this estimate: gᵀ H⁻¹ g / σ̂² with the full (curved) normal equations at s₀
        const Eigen::Matrix<double, 7, 7> Hf = F.ne.full();
        const double s2 = F.ne.wsum > 4 ? F.ne.e2 / (F.ne.wsum - 4) : 0.0;
        const Eigen::Matrix<double, 7, 1> gf = F.ne.g;
        F.score = s2 > 0 ? gf.dot(Hf.ldlt().solve(gf)) / s2 : 0.0;
        F.curved_cov = s2 * Hf.ldlt().solve(Eigen::Matrix<double, 7, 7>::Identity());
        F.ne.hold(2);
        F.ne.hold(3);
      }
      Eigen::Matrix<double, 7, 1> st = F.ne.solve(1e-9);
      if (!st.allFinite()) {
        F.failed = true;
        break;
      }
      const double turn = std::hypot(st[0], st[1]), bend = std::hypot(st[2], st[3]);
      double scale = 1.0;
      for (int halve = 0; halve < 4 && (turn * scale > max_turn || bend * scale > max_bend ||
                                        std::abs(st[4]) * scale > 0.25 * h);
           ++halve)
        scale *= 0.5;
      st *= scale;
      P.u = (P.u + st[0] * e1 + st[1] * e2).normalized();
      P.k += st[2] * e1 + st[3] * e2;
      const double s0_was = P.s0;
      P.s0 = std::clamp(P.s0 + st[4], 0.0, s0_max);
      b += st[5];
      delta += st[6];
      // converged: the direction, the tip's turn and the start's effect on it all below tol
      if (scale == 1.0 && turn < tol && bend * h < tol && std::abs(P.s0 - s0_was) * P.k.norm() < tol) break;
    }
    P.k -= P.k.dot(P.u) * P.u;
    F.P = P;
    F.b = b;
    F.delta = delta;
    return F;
  };
  auto covariance = [](const Fit& F) -> Eigen::Matrix<double, 7, 7> {
    const double dof = F.ne.wsum - 7.0;
    return (dof > 0 ? F.ne.e2 / dof : 0.0) * F.ne.full().inverse();
  };

  std::vector<std::vector<float>> occ_of(static_cast<std::size_t>(na));
  std::vector<double> lev_b(static_cast<std::size_t>(na), background), lev_d(static_cast<std::size_t>(na), particle - background);
  Eigen::Vector3d shift = Eigen::Vector3d::Zero();  // the centre's refinement (mm)
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  // the body's refinement: lab = rotation · model frame
  for (int sweep = 0; sweep < o.sweeps; ++sweep) {
    for (int a = 0; a < na; ++a) {
      const auto A = std::size_t(a);
      const std::vector<ArmVoxel>& V = vox_of[A];
      if (V.size() < o.min_voxels) {
        ok[A] = 0;
        continue;
      }
      // the other arms, fixed while this one moves: where they are nearer (the junction) they explain the image
      sd_other.assign(V.size(), std::numeric_limits<float>::infinity());
      nb_occ.assign(V.size(), 0.0f);
      for (std::size_t n = 0; n < V.size(); ++n) {
        const Eigen::Vector3d x(V[n].x, V[n].y, V[n].z);
        double m = std::numeric_limits<double>::infinity();
        for (int b = 0; b < na; ++b)
          if (b != a) m = std::min(m, arm_sd(arm[std::size_t(b)], h, r, c1, x).sd);
        sd_other[n] = float(m);
        // the neighbours' occupancy: Σ over bodies of Φ(−sd_body/σ) (a body's sd: the min over its arms)
        const double occ = detail::neighbour_occupancy(near[A], x, sigma);
        nb_occ[n] = float(occ);
      }
      // the straight model first; the curved one only when the score test says the curvature is significant
      // (kᵀC⁻¹k ≥ curvature_chi2 at the straight fit, to first order the Wald statistic of the curved fit), and kept
      // only if its own Wald statistic agrees
      if (rigid) arm[A].u = u0[A];
      Fit F = fit_one(V, arm[A], false, false);
      bool curved = false;
      if (!F.failed && (o.curvature_chi2 == 0 || F.score >= o.curvature_chi2)) {
        Arm start = arm[A];
        if (start.k.squaredNorm() == 0) start = F.P;
        const Fit G = fit_one(V, start, true, false);
        if (!G.failed) {
          const Eigen::Matrix<double, 7, 7> C = covariance(G);
          Eigen::Vector3d e1, e2;
          basis(G.P.u, e1, e2);
          const Eigen::Vector2d k(G.P.k.dot(e1), G.P.k.dot(e2));
          const Eigen::Matrix2d Ck = C.block<2, 2>(2, 2);
          const double wald = Ck.determinant() > 0 ? k.dot(Ck.ldlt().solve(k)) : 0.0;
          if (wald >= o.curvature_chi2) {
            F = G;
            curved = true;
          }
        }
      }
      // a curved arm: its straight part s₀ freed, kept when its Wald statistic s₀² / C_s₀s₀ ≥ bend_start_chi2 (s₀
      // and k nearly trade off on short arms, where freeing s₀ costs more precision than its bias)
      bool start_free = false;
      if (curved && start_allowed && std::isfinite(o.bend_start_chi2)) {
        const Fit G = fit_one(V, F.P, true, true);
        if (!G.failed) {
          const double var = covariance(G)(4, 4);
          const double wald = var > 0 ? G.P.s0 * G.P.s0 / var : 0.0;
          if (wald >= o.bend_start_chi2) {
            F = G;
            start_free = true;
          }
        }
      }
      const Eigen::Vector3d dir = fitted_direction(F.P, range.from_mm, range.to_mm);
      const double turn0 = std::acos(std::clamp(dir.dot(u0[A]), -1.0, 1.0)) * kRad2Deg;
      if (F.failed || !(turn0 <= o.max_turn_deg) || !(F.P.k.norm() * (h - F.P.s0) <= o.max_turn_deg / kRad2Deg) ||
          !(F.delta * (particle - background) > 0)) {
        ok[A] = 0;
        continue;
      }
      arm[A] = F.P;
      ok[A] = 1;
      bent[A] = curved;
      free_start[A] = start_free;
      // under rigid roots a straight arm has no direction of its own: its σ is that of the curvature it could have
      cov[A] = rigid && !curved ? F.curved_cov : covariance(F);
      rms[A] = F.ne.rms() / std::abs(F.delta);
      lev_b[A] = F.b;
      lev_d[A] = F.delta;
      occ_of[A] = nb_occ;
    }
    if (!o.fit_centre) continue;
    // The centre (and under rigid roots the body's rotation), the arms' shapes held: Gauss–Newton on its shift δ
    // (and rotation ω) over every fitted arm's voxels, ∂I/∂δ = Δ φ(z)/σ · n, ∂I/∂ω = Δ φ(z)/σ · (x × n) (n from the
    // nearest own arm's axis to the voxel; the model at x' = Q(ω)⁻¹(x − δ)), a step capped at half a voxel and 1°.
    abs_e.clear();
    auto own_sd = [&](const Eigen::Vector3d& x) {
      ArmDistance best{std::numeric_limits<double>::infinity(), 0, Eigen::Vector3d::UnitX(), false};
      for (int b = 0; b < na; ++b) {
        const ArmDistance d = arm_sd(arm[std::size_t(b)], h, r, c1, x);
        if (d.sd < best.sd) best = d;
      }
      return best;
    };
    const int np = rigid ? 6 : 3;
    const int steps = rigid ? 4 : 1;  // the rotation converges more slowly than the centre
    for (int pass = 0; pass <= steps; ++pass) {
      NormalEquations<6> ne;
      const double cut = pass == 0 ? 0.0 : kTukey * std::max(robust_scale(abs_e), 0.05 * contrast);
      for (int a = 0; a < na; ++a) {
        const auto A = std::size_t(a);
        if (!ok[A] || occ_of[A].size() != vox_of[A].size()) continue;
        const std::vector<ArmVoxel>& V = vox_of[A];
        for (std::size_t n = 0; n < V.size(); ++n) {
          const Eigen::Vector3d x(V[n].x, V[n].y, V[n].z);
          const ArmDistance d = own_sd(x);
          const double z = d.sd / sigma, Fsum = normal_cdf(-z) + double(occ_of[A][n]);
          const double e = double(V[n].v) - lev_b[A] - lev_d[A] * std::min(1.0, Fsum);
          if (pass == 0) {
            abs_e.push_back(std::abs(e));
            continue;
          }
          const double w = o.robust ? tukey(e, cut) : 1.0;
          if (w == 0 || Fsum >= 1.0) continue;
          const double g = lev_d[A] * normal_pdf(z) / sigma;
          Eigen::Matrix<double, 6, 1> J;
          J << g * d.n, rigid ? Eigen::Vector3d(g * x.cross(d.n)) : Eigen::Vector3d::Zero();
          ne.add(J, w, e);
        }
      }
      if (pass == 0) continue;
      if (ne.n < long(o.min_voxels)) break;
      for (int q = np; q < 6; ++q) ne.hold(q);  // the rotation held
      const Eigen::Matrix<double, 6, 1> step = ne.solve(1e-9);
      if (!step.allFinite()) break;
      Eigen::Vector3d dlt = step.head<3>(), w = step.tail<3>();
      if (dlt.norm() > 0.5 * vox) dlt *= 0.5 * vox / dlt.norm();
      if (w.norm() > 1.0 / kRad2Deg) w *= 1.0 / kRad2Deg / w.norm();
      shift += rotation * dlt;  // δ is in the model's frame
      const Eigen::Matrix3d Qi =
          w.norm() > 0 ? Eigen::AngleAxisd(-w.norm(), w.normalized()).toRotationMatrix() : Eigen::Matrix3d::Identity();
      rotation = rotation * Qi.transpose();  // lab = rotation · (the model's frame)
      auto move = [&](const Eigen::Vector3d& x) -> Eigen::Vector3d { return Qi * (x - dlt); };
      for (auto& V : vox_of)
        for (ArmVoxel& q : V) {
          if (!rigid) {  // the shift alone, in float as ever (the default path's results to the last bit)
            q.x -= float(dlt.x());
            q.y -= float(dlt.y());
            q.z -= float(dlt.z());
            continue;
          }
          const Eigen::Vector3d x = move(Eigen::Vector3d(q.x, q.y, q.z));
          q.x = float(x.x());
          q.y = float(x.y());
          q.z = float(x.z());
        }
      for (auto& list : near)
        for (Capsule& k : list) {
          k.p0 = move(k.p0);
          k.p1 = move(k.p1);
        }
    }
  }
  res.centre_vox = (c + shift).cwiseQuotient(S);

  res.arms.resize(static_cast<std::size_t>(na));
  for (int a = 0; a < na; ++a) {
    const auto A = std::size_t(a);
    ArmFit& af = res.arms[A];
    af.n_points = af.n_bins = index_t(vox_of[A].size());
    if (ok[A]) {
      af.ok = true;
      af.dir = rotation * fitted_direction(arm[A], range.from_mm, range.to_mm);
      const double tm = 0.5 * (range.from_mm + range.to_mm);
      af.point_vox = (rotation * arm[A].point(tm) + c + shift).cwiseQuotient(S);
      af.rms_vox = rms[A];
      const int fitted = (rigid ? 0 : 1 | 2) | (bent[A] || rigid ? 4 | 8 : 0) | (free_start[A] ? 16 : 0);
      af.dir_sigma_rad = direction_sigma_rad(arm[A], range.from_mm, range.to_mm, cov[A], fitted, h);
    } else {
      af.ok = false;
      af.dir = rotation * u0[A];  // the pose's axis, in the lab frame (the rotation refined under rigid roots)
      af.point_vox = centre_vox;
      af.dir_sigma_rad = 0.5 * std::numbers::pi;
      if (!res.flags.empty()) res.flags += '|';
      res.flags += fmt::format("arm{}_unfitted", a);
    }
    af.angle_to_pose_deg = std::acos(std::clamp(af.dir.dot(u0[A]), -1.0, 1.0)) * kRad2Deg;
  }
  if (na != 6) {
    if (!res.flags.empty()) res.flags += '|';
    res.flags += "not_hexapod";
    return res;
  }
  for (std::size_t k = 0; k < kHexapodArmPairs.size(); ++k) {
    const auto [a, b] = kHexapodArmPairs[k];
    const ArmFit& fa = res.arms[std::size_t(a)];
    const ArmFit& fb = res.arms[std::size_t(b)];
    res.bend_deg[k] = bend_angle_deg(fa.dir, fb.dir);
    res.bend_sigma_deg[k] =
        fa.ok && fb.ok ? std::hypot(fa.dir_sigma_rad, fb.dir_sigma_rad) * kRad2Deg : kUnmeasuredSigmaDeg;
    res.theta_sum_deg += std::abs(res.bend_deg[k]);
  }
  return res;
}

Eigen::Matrix3d rotation_from_arms(const BendResult& fit, const StarShape& shape, const Eigen::Matrix3d& fallback) {
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  int n = 0;
  for (std::size_t a = 0; a < fit.arms.size() && a < shape.arms.size(); ++a)
    if (fit.arms[a].ok) {
      H += fit.arms[a].dir * shape.arms[a].normalized().transpose();
      ++n;
    }
  if (n < 2) return fallback;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  const Eigen::Matrix3d R = svd.matrixU() * D * svd.matrixV().transpose();
  return R.allFinite() ? R : fallback;
}

}  // namespace ct
