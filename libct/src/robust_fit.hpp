// Private helpers of the grey-model fits (template_match.cpp, arm_cylinders.cpp): the blurred-edge profile, the
// robust (Tukey biweight) weights with a MAD scale, and the weighted normal equations of a Gauss–Newton step.
#pragma once
#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace ct::detail {

inline constexpr double kTukey = 4.685;       // biweight tuning constant (95 % efficiency for Gaussian noise)
inline constexpr double kMadToSigma = 1.4826;  // σ = 1.4826 × median |e| for Gaussian noise

inline double normal_pdf(double z) { return 0.3989422804014327 * std::exp(-0.5 * z * z); }
inline double normal_cdf(double z) { return 0.5 * std::erfc(-z * 0.7071067811865476); }

// 1.4826 × the median of |e| (the vector is partially sorted in place).
inline double robust_scale(std::vector<double>& abs_e) {
  if (abs_e.empty()) return 0;
  const auto mid = abs_e.begin() + static_cast<std::ptrdiff_t>(abs_e.size() / 2);
  std::nth_element(abs_e.begin(), mid, abs_e.end());
  return kMadToSigma * *mid;
}
// Tukey biweight w(e) = (1 − (e/c)²)² for |e| < c, else 0; c ≤ 0: no weighting (1).
inline double tukey(double e, double c) {
  if (c <= 0) return 1.0;
  const double u = e / c;
  return std::abs(u) < 1 ? (1 - u * u) * (1 - u * u) : 0.0;
}

// Weighted normal equations of a Gauss–Newton step: H = Σ w J Jᵀ, g = Σ w e J, and the weighted residual sums.
template <int N>
struct NormalEquations {
  Eigen::Matrix<double, N, N> H = Eigen::Matrix<double, N, N>::Zero();  // lower triangle
  Eigen::Matrix<double, N, 1> g = Eigen::Matrix<double, N, 1>::Zero();
  double e2 = 0, wsum = 0, psi2 = 0, dpsi = 0;  // Σ w e², Σ w, Σ ψ², Σ ψ' (covariance)
  long n = 0;
  void add(const Eigen::Matrix<double, N, 1>& J, double w, double e) {
    H.template selfadjointView<Eigen::Lower>().rankUpdate(J, w);
    g += (w * e) * J;
    e2 += w * e * e;
    wsum += w;
    ++n;
  }
  // add, plus the sums covariance() needs (Σ ψ², Σ ψ'): only the fits that report a covariance pay for the √w
  void add_counted(const Eigen::Matrix<double, N, 1>& J, double w, double e) {
    add(J, w, e);
    psi2 += w * w * e * e;
    const double sw = std::sqrt(w);
    dpsi += sw * (5 * sw - 4);
  }
  // Parameter q held at its value: its row and column replaced by the identity's, its gradient zeroed (its step is 0)
  void hold(int q) {
    H.row(q).setZero();
    H.col(q).setZero();
    H(q, q) = 1;
    g[q] = 0;
  }
  double rms() const { return wsum > 0 ? std::sqrt(e2 / wsum) : 0.0; }
  Eigen::Matrix<double, N, N> full() const { return H.template selfadjointView<Eigen::Lower>(); }
  // The parameters' covariance for independent residuals, by Huber's M-estimator formula for Tukey biweight (or unit)
  // weights: C = [n / (n − N)] · mean ψ² / (mean ψ')² · (Σ J Jᵀ)⁻¹, ψ(e) = w e, ψ' = √w (5√w − 4) (the biweight's
  // derivative written with its weight), Σ J Jᵀ ≈ H / mean w. Taking the weights as fixed (σ̂² H⁻¹) would be ≈ 8 %
  // low in σ for Gaussian noise at c = 4.685 σ (measured 9–12 %, test_template_match). NaN when H is singular or
  // n ≤ N, or when the samples were not added with add_counted.
  Eigen::Matrix<double, N, N> covariance() const {
    Eigen::Matrix<double, N, N> C = Eigen::Matrix<double, N, N>::Constant(std::numeric_limits<double>::quiet_NaN());
    if (n <= N || !(dpsi > 0)) return C;
    const Eigen::LDLT<Eigen::Matrix<double, N, N>> f(full());
    if (f.info() != Eigen::Success || !(f.vectorD().minCoeff() > 0)) return C;
    const double nn = double(n);
    const double scale = psi2 * nn * wsum / ((nn - N) * dpsi * dpsi);
    return scale * f.solve(Eigen::Matrix<double, N, N>::Identity());
  }
  Eigen::Matrix<double, N, 1> solve(double ridge = 0) const {
    Eigen::Matrix<double, N, N> F = full();
    F.diagonal() *= 1.0 + ridge;
    return F.ldlt().solve(g);
  }
};

// A neighbour's arm as a capsule (lab mm, or mm relative to any common origin): axis segment p0–p1, radius, and the
// index of the body it belongs to (a body's arms adjacent in the list).
struct NeighbourCapsule {
  Eigen::Vector3d p0, p1;
  double radius;
  std::size_t body;
};
// The neighbours' blurred occupancy at x: Σ over bodies of Φ(−sd_body/σ), sd_body the min over the body's capsules of
// |x − segment| − radius + the edge's curvature term (σ²/(2·radius) on a side, twice that beyond an end).
inline double neighbour_occupancy(const std::vector<NeighbourCapsule>& nb, const Eigen::Vector3d& x, double sigma) {
  double occ = 0, body_sd = 1e300;
  for (std::size_t q = 0; q < nb.size(); ++q) {
    const Eigen::Vector3d ab = nb[q].p1 - nb[q].p0;
    const double L2 = ab.squaredNorm();
    const double t = L2 > 0 ? (x - nb[q].p0).dot(ab) / L2 : 0.0, tc = std::clamp(t, 0.0, 1.0);
    const double cc = sigma * sigma / (2 * nb[q].radius);
    body_sd = std::min(body_sd, (x - nb[q].p0 - tc * ab).norm() - nb[q].radius + (t > 1 || L2 == 0 ? 2 * cc : cc));
    if (q + 1 == nb.size() || nb[q + 1].body != nb[q].body) {
      occ += normal_cdf(-body_sd / sigma);
      body_sd = 1e300;
    }
  }
  return occ;
}

}  // namespace ct::detail
