// The star-particle model: factories, the exact union volume, the inertia tensor and the signed distance.
//
// Volume and inertia of a hexapod (three orthogonal capsules of radius r, cap centres at ±h on each body axis):
//   * The union is invariant under the 48 symmetries of the cube, and inside the fundamental cone
//     C = {x ≥ y ≥ z ≥ 0} the union coincides with the x-capsule alone (for p ∈ C the distance to the x-segment is
//     never larger than to the y- or z-segment; proof in the comments of cone_integrals). Hence
//       V = 48 ∫_C 1_X,   ∫_union |p|² = 48 ∫_C |p|² 1_X,   I = (2/3) ∫_union |p|² · Identity  (cubic symmetry).
//   * A slab x = const of C ∩ X is the wedge 0 ≤ φ ≤ π/4 of the disk of radius ρ(x) (ρ = r for x ≤ h,
//     √(r² − (x−h)²) in the cap) cut by the line y = x: its area and polar moment are closed-form, and the 1-D
//     integral over x is done by tanh-sinh (double-exponential) quadrature on the pieces between the kinks
//     (x = h, ρ(x) = x, ρ(x) = √2 x), which converges to rounding for these piecewise-analytic integrands.
//   * For h ≥ r the classical inclusion–exclusion is exact in closed form (pairwise intersections are bicylinders
//     16r³/3, the triple one the tricylinder (16 − 8√2) r³, the caps never meeting another cylinder); it is used
//     for the volume there, and the tests check the quadrature against it.
// Other arm sets (tetrapods, crosses): the union is star-shaped about the centre (each capsule is convex and
// contains it), so V = ∫_{S²} ρ_max(u)³/3 dΩ with ρ_max the largest ray-exit distance over the capsules; this is
// integrated on a fixed Gauss–Legendre × trapezoid sphere grid (≈ 1e-5 relative, kinks between arms limit it).
#include "ct/particle.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <fmt/core.h>

#include "ct/error.hpp"

namespace ct {

namespace {

constexpr double kPi = std::numbers::pi;

// tanh-sinh quadrature of f over [a, b]; step 2^-6 over |t| ≤ 3.2 (error far below 1e-13 for integrands analytic
// inside (a, b) with algebraic endpoint singularities).
template <class F>
double tanh_sinh(F&& f, double a, double b) {
  if (!(b > a)) return 0.0;
  const double hw = 0.5 * (b - a);
  const double step = 1.0 / 64.0;
  double sum = 0.0;
  for (int k = -205; k <= 205; ++k) {
    const double t = k * step;
    const double u = 0.5 * kPi * std::sinh(t);
    const double w = 0.5 * kPi * std::cosh(t) / (std::cosh(u) * std::cosh(u));
    // node placed from its nearer end, without cancellation: 1 ∓ tanh(u) = 2 / (e^{±2u} + 1)
    const double xx = k >= 0 ? b - hw * (2.0 / (std::exp(2 * u) + 1.0)) : a + hw * (2.0 / (std::exp(-2 * u) + 1.0));
    if (!(xx > a && xx < b) || w == 0.0) continue;
    sum += w * f(xx);
  }
  return sum * step * hw;
}

struct SlabMoments {
  double area, polar;  // ∫ dA, ∫ (y² + z²) dA over the wedge 0 ≤ φ ≤ π/4, s ≤ min(ρ, x / cos φ)
};

SlabMoments wedge_slab(double x, double rho) {
  if (rho <= 0) return {0, 0};
  if (rho <= x) return {rho * rho * kPi / 8.0, std::pow(rho, 4) * kPi / 16.0};
  if (rho >= std::sqrt(2.0) * x) {
    // the whole triangle (0,0), (x,0), (x,x): area x²/2; polar moment ∫_0^{π/4} x⁴ sec⁴φ / 4 = x⁴/4 (1 + 1/3)
    return {0.5 * x * x, std::pow(x, 4) / 3.0};
  }
  const double tphi = std::sqrt(rho * rho - x * x) / x;  // tan φ*, φ* = arccos(x / ρ)
  const double phi = std::atan(tphi);
  const double area = 0.5 * x * x * tphi + 0.5 * rho * rho * (kPi / 4.0 - phi);
  const double polar = 0.25 * std::pow(x, 4) * (tphi + tphi * tphi * tphi / 3.0) + 0.25 * std::pow(rho, 4) * (kPi / 4.0 - phi);
  return {area, polar};
}

// ∫_C 1 and ∫_C |p|² over C ∩ X, C = {x ≥ y ≥ z ≥ 0}, X the x-capsule (radius r, segment [−h, h] on the x axis).
// Only x ≥ 0 occurs in C. Why the union equals X inside C: let p ∈ C. If y ≤ h, dist²(p, Y) = x² + z², while
// dist²(p, X) is y² + z² ≤ x² + z² (x ≤ h) or (x−h)² + y² + z² with (x−h)² + y² − x² = y² − h(2x − h) ≤ hy −
// h(2x − h) < 0 (since y ≤ x < 2x − h). If y > h then x > h and dist²(p,Y) − dist²(p,X) = 2h(x − y) ≥ 0.
// The same with z in place of y. So p ∈ Y ∪ Z ⇒ p ∈ X.
std::pair<double, double> cone_integrals(double r, double h) {
  auto rho = [&](double x) { return x <= h ? r : std::sqrt(std::max(0.0, r * r - (x - h) * (x - h))); };
  // breakpoints: x = h; ρ(x) = x and ρ(x) = √2 x (each solved in whichever piece it falls)
  std::vector<double> bp{0.0, h, h + r};
  for (double k : {1.0, std::sqrt(2.0)}) {
    // flat part: r = k x → x = r / k
    double xf = r / k;
    if (xf > 0 && xf < h) bp.push_back(xf);
    // cap part: r² − (x−h)² = k² x² → (1 + k²) x² − 2 h x + h² − r² = 0
    double A = 1 + k * k, B = -2 * h, Cc = h * h - r * r;
    double disc = B * B - 4 * A * Cc;
    if (disc >= 0) {
      for (double sg : {-1.0, 1.0}) {
        double xc = (-B + sg * std::sqrt(disc)) / (2 * A);
        if (xc > h && xc < h + r) bp.push_back(xc);
      }
    }
  }
  std::sort(bp.begin(), bp.end());
  bp.erase(std::unique(bp.begin(), bp.end()), bp.end());
  double v = 0, m2 = 0;
  for (std::size_t i = 0; i + 1 < bp.size(); ++i) {
    v += tanh_sinh([&](double x) { return wedge_slab(x, rho(x)).area; }, bp[i], bp[i + 1]);
    m2 += tanh_sinh(
        [&](double x) {
          auto m = wedge_slab(x, rho(x));
          return m.polar + x * x * m.area;
        },
        bp[i], bp[i + 1]);
  }
  return {v, m2};
}

bool is_axis_aligned_hexapod(const StarShape& s) {
  if (s.arms.size() != 6) return false;
  for (int a = 0; a < 6; ++a) {
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    e[a / 2] = (a % 2 == 0) ? 1.0 : -1.0;
    if ((s.arms[static_cast<std::size_t>(a)] - e).norm() > 1e-12) return false;
  }
  return true;
}

// Exit distance of the ray t·u (t ≥ 0, |u| = 1) from the capsule of radius r around the segment [0, h·a].
double ray_exit_capsule(const Eigen::Vector3d& u, const Eigen::Vector3d& a, double r, double h) {
  const double c = u.dot(a);
  if (c <= 0) return r;  // closest segment point is the centre for every t on this ray
  const double s2 = std::max(0.0, 1.0 - c * c);
  if (s2 > 0) {
    const double tc = r / std::sqrt(s2);
    if (tc * c <= h) return tc;  // leaves through the cylinder wall
  }
  // leaves through the cap sphere around h·a
  return c * h + std::sqrt(std::max(0.0, r * r - h * h * s2));
}

// ∫ over S² of ρ³/3 and of ρ⁵/5 · u uᵀ for a general star shape (fixed grid).
std::pair<double, Eigen::Matrix3d> sphere_grid_integrals(const StarShape& s) {
  const double r = s.radius_mm(), h = s.arm_half_length_mm();
  const int nt = 400, np = 800;
  // Gauss–Legendre nodes in cos θ by Newton iteration
  std::vector<double> xs(nt), ws(nt);
  for (int i = 0; i < nt; ++i) {
    double x = std::cos(kPi * (i + 0.75) / (nt + 0.5));
    for (int it = 0; it < 100; ++it) {
      double p0 = 1, p1 = x;
      for (int k = 2; k <= nt; ++k) {
        double p2 = ((2 * k - 1) * x * p1 - (k - 1) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      double dp = nt * (x * p1 - p0) / (x * x - 1);
      double dx = p1 / dp;
      x -= dx;
      if (std::abs(dx) < 1e-16) break;
    }
    double p0 = 1, p1 = x;
    for (int k = 2; k <= nt; ++k) {
      double p2 = ((2 * k - 1) * x * p1 - (k - 1) * p0) / k;
      p0 = p1;
      p1 = p2;
    }
    double dp = nt * (x * p1 - p0) / (x * x - 1);
    xs[static_cast<std::size_t>(i)] = x;
    ws[static_cast<std::size_t>(i)] = 2.0 / ((1 - x * x) * dp * dp);
  }
  double v = 0;
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  for (int i = 0; i < nt; ++i) {
    const double ct = xs[static_cast<std::size_t>(i)], st = std::sqrt(std::max(0.0, 1 - ct * ct));
    for (int k = 0; k < np; ++k) {
      const double ph = 2 * kPi * (k + 0.5) / np;
      Eigen::Vector3d u(st * std::cos(ph), st * std::sin(ph), ct);
      double rho = r;
      for (const auto& a : s.arms) rho = std::max(rho, ray_exit_capsule(u, a, r, h));
      const double w = ws[static_cast<std::size_t>(i)] * 2 * kPi / np;
      v += w * rho * rho * rho / 3.0;
      M += w * std::pow(rho, 5) / 5.0 * (u * u.transpose());
    }
  }
  return {v, M};
}

}  // namespace

StarShape StarShape::hexapod(double d_mm, double L_mm) {
  if (!(d_mm > 0) || !std::isfinite(d_mm) || !(L_mm >= d_mm) || !std::isfinite(L_mm))
    throw ParameterError(fmt::format("hexapod needs 0 < d_mm <= L_mm (finite), found d_mm = {}, L_mm = {}", d_mm, L_mm));
  StarShape s;
  s.d_mm = d_mm;
  s.L_mm = L_mm;
  for (int a = 0; a < 6; ++a) {
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    e[a / 2] = (a % 2 == 0) ? 1.0 : -1.0;
    s.arms.push_back(e);
  }
  return s;
}

StarShape StarShape::from_d_L(double d_mm, double L_mm) {
  return L_mm <= d_mm ? sphere(d_mm) : hexapod(d_mm, L_mm);
}

StarShape StarShape::sphere(double d_mm) {
  if (!(d_mm > 0) || !std::isfinite(d_mm))
    throw ParameterError(fmt::format("sphere needs a finite d_mm > 0, found {}", d_mm));
  StarShape s;
  s.d_mm = d_mm;
  s.L_mm = d_mm;
  return s;
}

double hexapod_volume_inclusion_exclusion_mm3(double d_mm, double L_mm) {
  const double r = 0.5 * d_mm, h = 0.5 * (L_mm - d_mm);
  if (!(h >= r)) throw ParameterError(fmt::format("inclusion–exclusion needs L >= 2d, found d {} L {}", d_mm, L_mm));
  const double capsule = kPi * r * r * 2 * h + 4.0 / 3.0 * kPi * r * r * r;
  return 3 * capsule - 3 * (16.0 / 3.0) * r * r * r + (16.0 - 8.0 * std::sqrt(2.0)) * r * r * r;
}

double hexapod_volume_quadrature_mm3(double d_mm, double L_mm) {
  return 48.0 * cone_integrals(0.5 * d_mm, 0.5 * (L_mm - d_mm)).first;
}

double volume_mm3(const StarShape& s) {
  const double r = s.radius_mm();
  if (s.is_sphere()) return 4.0 / 3.0 * kPi * r * r * r;
  if (is_axis_aligned_hexapod(s)) {
    if (s.arm_half_length_mm() >= r) return hexapod_volume_inclusion_exclusion_mm3(s.d_mm, s.L_mm);
    return hexapod_volume_quadrature_mm3(s.d_mm, s.L_mm);
  }
  return sphere_grid_integrals(s).first;
}

Eigen::Matrix3d inertia_unit_density_mm5(const StarShape& s) {
  const double r = s.radius_mm();
  if (s.is_sphere()) return (8.0 / 15.0 * kPi * std::pow(r, 5)) * Eigen::Matrix3d::Identity();
  if (is_axis_aligned_hexapod(s)) {
    const double m2 = 48.0 * cone_integrals(r, s.arm_half_length_mm()).second;  // ∫ |p|²
    return (2.0 / 3.0 * m2) * Eigen::Matrix3d::Identity();
  }
  const Eigen::Matrix3d M = sphere_grid_integrals(s).second;  // ∫ p pᵀ
  return M.trace() * Eigen::Matrix3d::Identity() - M;
}

double mass_kg(const StarShape& s, double density_kg_m3) { return volume_mm3(s) * 1e-9 * density_kg_m3; }

double bounding_radius_mm(const StarShape& s) { return s.is_sphere() ? s.radius_mm() : 0.5 * s.L_mm; }

double signed_distance_mm(const StarShape& s, const Eigen::Vector3d& p) {
  const double r = s.radius_mm();
  if (s.is_sphere()) return p.norm() - r;
  const double h = s.arm_half_length_mm();
  double best = p.norm();  // distance to the centre (every segment starts there)
  for (const auto& a : s.arms) {
    const double t = std::clamp(p.dot(a), 0.0, h);
    best = std::min(best, (p - t * a).norm());
  }
  return best - r;
}

}  // namespace ct
