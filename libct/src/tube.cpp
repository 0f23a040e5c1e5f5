#include "ct/tube.hpp"

#include <fmt/core.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <vector>

#include "ct/denoise.hpp"
#include "ct/error.hpp"

namespace ct {

void TubeOptions::validate() const {
  auto bad = [](const std::string &m) { throw ParameterError(m); };
  if (sample_slices < 1) bad(fmt::format("tube sample_slices = {} must be ≥ 1", sample_slices));
  if (min_ring_slices < 1) bad(fmt::format("tube min_ring_slices = {} must be ≥ 1", min_ring_slices));
  if (!(min_ring_fraction >= 0 && min_ring_fraction <= 1))
    bad(fmt::format("tube min_ring_fraction = {} must be in [0, 1]", min_ring_fraction));
  if (!(min_ray_fraction > 0 && min_ray_fraction <= 1))
    bad(fmt::format("tube min_ray_fraction = {} must be in (0, 1]", min_ray_fraction));
  if (!(max_slice_rms_vox > 0) || !(max_rms_vox > 0))
    bad(fmt::format("tube max_slice_rms_vox = {}, max_rms_vox = {} must be > 0", max_slice_rms_vox, max_rms_vox));
  if (ray_average < 0 || noisy_ray_average < 0)
    bad(fmt::format("tube ray_average = {}, noisy_ray_average = {} must be ≥ 0", ray_average, noisy_ray_average));
  if (!(min_inner_radius_vox >= 0) || !(min_wall_vox >= 0))
    bad(fmt::format("tube min_inner_radius_vox = {}, min_wall_vox = {} must be ≥ 0", min_inner_radius_vox,
                    min_wall_vox));
}

namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;

constexpr double kPi = std::numbers::pi;
constexpr double kStep = 0.25;      // profile sample step (x-voxel units)
constexpr double kOutside = 4.0;    // profiles start this far outside the outer circle
constexpr double kMinReject = 1.0;  // rejection threshold floor (x-voxel units)

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  double m = *mid;
  if (v.size() % 2 == 0) m = 0.5 * (m + *std::max_element(v.begin(), mid));
  return m;
}

// Levenberg–Marquardt on a state re-linearised at every step: eval(state, JᵀJ,
// Jᵀr) returns the cost Σr² and the normal equations of the residuals w.r.t. a
// local parameter step; apply(state, δ) returns the moved state.
template <class State, class Eval, class Apply>
State levenberg_marquardt(State s, int n, Eval eval, Apply apply, int max_iter = 60) {
  Eigen::MatrixXd A(n, n), A2(n, n);
  Eigen::VectorXd g(n), g2(n);
  double cost = eval(s, A, g);
  double lambda = 1e-4;
  for (int it = 0; it < max_iter; ++it) {
    Eigen::MatrixXd M = A;
    for (int i = 0; i < n; ++i) M(i, i) += lambda * A(i, i) + 1e-12;
    const Eigen::VectorXd delta = -M.ldlt().solve(g);
    if (!delta.allFinite()) break;
    State s2 = apply(s, delta);
    const double cost2 = eval(s2, A2, g2);
    if (std::isfinite(cost2) && cost2 <= cost) {
      const double gain = cost - cost2;
      s = s2;
      A = A2;
      g = g2;
      cost = cost2;
      lambda = std::max(lambda * 0.1, 1e-12);
      if (gain <= 1e-14 * (cost + 1e-30) || delta.norm() < 1e-10) break;
    } else {
      lambda *= 10;
      if (lambda > 1e8) break;
    }
  }
  return s;
}

// Robust scale of residuals: 1.4826 · median |r| over the given ones.
double robust_sigma(const std::vector<double> &r) {
  std::vector<double> a(r.size());
  for (std::size_t i = 0; i < r.size(); ++i) a[i] = std::abs(r[i]);
  return 1.4826 * median(std::move(a));
}

// ---- concentric circles in a slice (physical 2D coordinates) --------------------------------------------------------
struct Rings {
  Vector2d c = Vector2d::Zero();
  std::array<double, 2> r{0, 0};  // [0] outer, [1] inner
};
struct EdgePoint2 {
  Vector2d p;
  int set;  // 0 outer, 1 inner
};

// Kåsa: minimise Σ (x² + y² + D x + E y + F)²; nullopt when degenerate.
std::optional<Rings> kasa_fit(const std::vector<EdgePoint2> &pts) {
  if (pts.size() < 3) return std::nullopt;
  Vector2d mean = Vector2d::Zero();
  for (const auto &e : pts) mean += e.p;
  mean /= static_cast<double>(pts.size());
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const auto &e : pts) {
    const Vector2d q = e.p - mean;
    const Eigen::Vector3d row(q.x(), q.y(), 1.0);
    A += row * row.transpose();
    b -= row * q.squaredNorm();
  }
  const Eigen::Vector3d x = A.ldlt().solve(b);
  if (!x.allFinite()) return std::nullopt;
  Rings out;
  out.c = mean + Vector2d(-0.5 * x(0), -0.5 * x(1));
  const double r2 = 0.25 * (x(0) * x(0) + x(1) * x(1)) - x(2);
  if (!(r2 > 0)) return std::nullopt;
  out.r = {std::sqrt(r2), 0.0};
  return out;
}

// Geometric fit of `nsets` concentric circles to the inliers.
Rings fit_rings(Rings start, const std::vector<EdgePoint2> &pts, const std::vector<char> &inlier, int nsets) {
  const int n = 2 + nsets;
  auto eval = [&](const Rings &s, Eigen::MatrixXd &A, Eigen::VectorXd &g) {
    A.setZero();
    g.setZero();
    double cost = 0;
    Eigen::VectorXd J(n);
    for (std::size_t i = 0; i < pts.size(); ++i) {
      if (!inlier[i]) continue;
      const Vector2d d = pts[i].p - s.c;
      const double rho = d.norm();
      if (rho == 0) continue;
      const double res = rho - s.r[pts[i].set];
      J.setZero();
      J(0) = -d.x() / rho;
      J(1) = -d.y() / rho;
      J(2 + pts[i].set) = -1.0;
      A.selfadjointView<Eigen::Lower>().rankUpdate(J);
      g += J * res;
      cost += res * res;
    }
    A = A.selfadjointView<Eigen::Lower>();
    return cost;
  };
  auto apply = [&](Rings s, const Eigen::VectorXd &d) {
    s.c += Vector2d(d(0), d(1));
    for (int k = 0; k < nsets; ++k) s.r[k] += d(2 + k);
    return s;
  };
  return levenberg_marquardt(start, n, eval, apply);
}

std::vector<double> ring_residuals(const Rings &s, const std::vector<EdgePoint2> &pts) {
  std::vector<double> r(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) r[i] = (pts[i].p - s.c).norm() - s.r[pts[i].set];
  return r;
}

// Re-selects the inliers as |r| ≤ max(3σ, kMinReject), σ per set (outer / inner) from the current inliers'
// residuals. True when any point changed side.
template <class Point>
bool reselect_inliers(const std::vector<double>& r, const std::vector<Point>& pts, std::vector<char>& inlier) {
  std::array<std::vector<double>, 2> rk;
  for (std::size_t i = 0; i < pts.size(); ++i)
    if (inlier[i]) rk[pts[i].set].push_back(r[i]);
  const std::array<double, 2> tau{std::max(3.0 * robust_sigma(rk[0]), kMinReject),
                                  std::max(3.0 * robust_sigma(rk[1]), kMinReject)};
  bool changed = false;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const char in = std::abs(r[i]) <= tau[pts[i].set];
    changed |= in != inlier[i];
    inlier[i] = in;
  }
  return changed;
}

// Robust loop: fit the inliers, re-select them, until stable.
Rings robust_rings(Rings s, const std::vector<EdgePoint2>& pts, std::vector<char>& inlier, int nsets) {
  inlier.assign(pts.size(), 1);
  for (int round = 0; round < 8; ++round) {
    s = fit_rings(s, pts, inlier, nsets);
    if (!reselect_inliers(ring_residuals(s, pts), pts, inlier)) break;
  }
  return s;
}

// ---- one slice ------------------------------------------------------------------------------------------------------
struct Slice {
  const std::uint16_t *g;
  index_t ny, nx;
  double ky;  // physical y per index y (sy / sx)
  double at(double x,
            double yi) const {  // bilinear, index coordinates; NaN outside
    if (!(x >= 0 && yi >= 0 && x <= double(nx - 1) && yi <= double(ny - 1))) return NAN;
    const index_t x0 = std::min<index_t>(static_cast<index_t>(x), nx - 2 < 0 ? 0 : nx - 2);
    const index_t y0 = std::min<index_t>(static_cast<index_t>(yi), ny - 2 < 0 ? 0 : ny - 2);
    const double fx = x - double(x0), fy = yi - double(y0);
    const index_t x1 = std::min(x0 + 1, nx - 1), y1 = std::min(y0 + 1, ny - 1);
    const double a = g[y0 * nx + x0], b = g[y0 * nx + x1], c = g[y1 * nx + x0], d = g[y1 * nx + x1];
    return (1 - fy) * ((1 - fx) * a + fx * b) + fy * ((1 - fx) * c + fx * d);
  }
};

struct SliceRing {
  double z_phys = 0;
  Rings rings;
  double rms = 0;
  std::vector<Vector3d> outer, inner;  // inlier edge points, physical 3D
  double wall = 0, background = 0;
};

// Extreme foreground points of rows and columns of the smoothed slice, off the border (physical coordinates).
std::vector<EdgePoint2> extreme_points(const Slice &s, std::uint16_t t) {
  std::vector<index_t> col_first(s.nx, -1), col_last(s.nx, -1);
  std::vector<EdgePoint2> pts;
  // on the slice averaged by the binomial 5-tap kernel (σ = 1): the noise of a faint wall (a container little brighter
  // than the air) would put foreground voxels outside the tube; the profiles (step 2) keep the raw grey, as
  // smoothing a thin wall moves its half-level edges
  const std::vector<float> g = binomial5_smoothed_slice(s.g, s.ny, s.nx);
  for (index_t j = 0; j < s.ny; ++j) {
    const float *row = g.data() + j * s.nx;
    index_t first = -1, last = -1;
    for (index_t k = 0; k < s.nx; ++k)
      if (row[k] > t) {
        if (first < 0) first = k;
        last = k;
        if (col_first[k] < 0) col_first[k] = j;
        col_last[k] = j;
      }
    if (first > 0) pts.push_back({{double(first), double(j) * s.ky}, 0});
    if (last >= 0 && last < s.nx - 1) pts.push_back({{double(last), double(j) * s.ky}, 0});
  }
  for (index_t k = 0; k < s.nx; ++k) {
    if (col_first[k] > 0) pts.push_back({{double(k), double(col_first[k]) * s.ky}, 0});
    if (col_last[k] >= 0 && col_last[k] < s.ny - 1) pts.push_back({{double(k), double(col_last[k]) * s.ky}, 0});
  }
  return pts;
}

double background_median(const Slice &s, std::uint16_t t) {
  std::vector<index_t> h(static_cast<std::size_t>(t) + 1, 0);
  index_t n = 0;
  for (index_t i = 0; i < s.ny * s.nx; ++i)
    if (s.g[i] <= t) {
      ++h[s.g[i]];
      ++n;
    }
  index_t acc = 0;
  for (std::size_t v = 0; v < h.size(); ++v) {
    acc += h[v];
    if (2 * acc >= n && n > 0) return double(v);
  }
  return 0.0;
}

// One ray's stored profile: samples at r = r0 − i·kStep.
struct Ray {
  Vector2d dir;
  std::vector<double> v;
  double r0 = 0;
  double r(double i) const { return r0 - i * kStep; }
};

// Each ray's samples replaced by their mean over the rays a − k … a + k (around the circle; NaN samples, outside the
// slice, left out): along a circular wall this averages the noise and leaves the radial edges where they are.
void average_along_wall(std::vector<Ray> &rays, int k) {
  const int n = int(rays.size());
  std::vector<std::vector<double>> out(rays.size());
  for (int a = 0; a < n; ++a) {
    out[std::size_t(a)].assign(rays[std::size_t(a)].v.size(), NAN);
    for (std::size_t i = 0; i < rays[std::size_t(a)].v.size(); ++i) {
      double sum = 0;
      int m = 0;
      for (int q = -k; q <= k; ++q) {
        const Ray &o = rays[std::size_t(((a + q) % n + n) % n)];
        if (i < o.v.size() && !std::isnan(o.v[i])) sum += o.v[i], ++m;
      }
      if (m > 0 && !std::isnan(rays[std::size_t(a)].v[i])) out[std::size_t(a)][i] = sum / m;
    }
  }
  for (int a = 0; a < n; ++a) rays[std::size_t(a)].v = std::move(out[std::size_t(a)]);
}

// A crossing of the level m near sample position x (fractional index), refined by the straight line fitted (least
// squares) to the samples within ±1 voxel of it, twice re-centred: under noise the first sample pair to cross m lies
// early (towards the start of the ray). Kept only when the line crosses m with the expected sign of slope within the
// window; else x. (What remains for a faint wall is the mid level's own bias: the wall level from noisy profile
// maxima lies high, which moves both edges into the wall; step 6 replaces these radii by the profile fit's.)
double refine_crossing(const Ray &ray, double x, double m, bool rising) {
  const double half = 1.0 / kStep;  // ±1 voxel in samples
  for (int pass = 0; pass < 2; ++pass) {
    const index_t a = std::max<index_t>(0, static_cast<index_t>(std::ceil(x - half)));
    const index_t b = std::min<index_t>(index_t(ray.v.size()) - 1, static_cast<index_t>(std::floor(x + half)));
    double n = 0, si = 0, sv = 0, sii = 0, siv = 0;
    for (index_t i = a; i <= b; ++i) {
      const double v = ray.v[std::size_t(i)];
      if (std::isnan(v)) return x;
      n += 1, si += double(i), sv += v, sii += double(i) * double(i), siv += double(i) * v;
    }
    const double den = n * sii - si * si;
    if (n < 5 || !(std::abs(den) > 0)) return x;
    const double slope = (n * siv - si * sv) / den, icpt = (sv - slope * si) / n;
    if (rising ? !(slope > 0) : !(slope < 0)) return x;
    const double xn = (m - icpt) / slope;
    if (!(std::abs(xn - x) <= half)) return x;
    x = xn;
  }
  return x;
}

// Outer crossing (first rise to ≥ m from a valid sample < m) and the next fall
// below m: radii, NaN when absent; each refined by refine_crossing.
std::pair<double, double> crossings(const Ray &ray, double m) {
  double ro = NAN, ri = NAN;
  std::size_t i = 1;
  for (; i < ray.v.size(); ++i) {
    const double a = ray.v[i - 1], b = ray.v[i];
    if (std::isnan(a) || std::isnan(b)) continue;
    if (a < m && b >= m) {
      ro = ray.r(refine_crossing(ray, double(i - 1) + (m - a) / (b - a), m, true));
      break;
    }
    if (a >= m) return {NAN, NAN};  // starts inside the foreground: no outer edge on this ray
  }
  if (std::isnan(ro)) return {NAN, NAN};
  for (++i; i < ray.v.size(); ++i) {
    const double a = ray.v[i - 1], b = ray.v[i];
    if (std::isnan(b)) break;
    if (a >= m && b < m) {
      ri = ray.r(refine_crossing(ray, double(i - 1) + (a - m) / (a - b), m, false));
      break;
    }
  }
  return {ro, ri};
}

std::optional<SliceRing> ring_in_slice(const Slice &s, double z_phys, std::uint16_t t, const TubeOptions &o) {
  // 1. outer circle from the extreme points
  std::vector<EdgePoint2> ext = extreme_points(s, t);
  if (ext.size() < 12) return std::nullopt;
  const auto start = kasa_fit(ext);
  if (!start) return std::nullopt;
  std::vector<char> in;
  const Rings outer = robust_rings(*start, ext, in, 1);
  {
    const auto r = ring_residuals(outer, ext);
    double ss = 0;
    index_t n = 0;
    for (std::size_t i = 0; i < ext.size(); ++i)
      if (in[i]) ss += r[i] * r[i], ++n;
    // Extreme points are whole voxels: a circle gives rms ≈ 0.3–0.5; particles
    // alone scatter much more.
    if (n < index_t(0.6 * double(ext.size())) ||
        std::sqrt(ss / double(std::max<index_t>(n, 1))) > 2.0 * o.max_slice_rms_vox)
      return std::nullopt;
  }
  const double R = outer.r[0];
  if (!(R > o.min_inner_radius_vox + o.min_wall_vox) || !(R < 4.0 * double(s.nx + s.ny))) return std::nullopt;

  // 2. radial profiles, stored from r_out + 4 inward until the inner crossing
  // (or the centre)
  const int n_rays = static_cast<int>(std::clamp(std::ceil(2 * kPi * R), 64.0, 1024.0));
  const double bg = background_median(s, t);
  std::vector<Ray> rays(n_rays);
  std::vector<double> peaks;
  for (int a = 0; a < n_rays; ++a) {
    Ray &ray = rays[a];
    const double th = 2 * kPi * (a + 0.5) / n_rays;
    ray.dir = {std::cos(th), std::sin(th)};
    ray.r0 = R + kOutside;
    const index_t n_samp = static_cast<index_t>(std::floor(ray.r0 / kStep)) + 1;
    ray.v.resize(static_cast<std::size_t>(n_samp));
    for (index_t i = 0; i < n_samp; ++i) {
      const Vector2d p = outer.c + ray.r(double(i)) * ray.dir;
      ray.v[i] = s.at(p.x(), p.y() / s.ky);
    }
  }
  if (o.ray_average > 0) average_along_wall(rays, o.ray_average);
  for (const Ray &ray : rays) {
    double peak = NAN;
    for (std::size_t i = 0; i < ray.v.size(); ++i) {
      const double r = ray.r(double(i)), v = ray.v[i];
      if (r >= R - 3 && r <= R + 1 && !std::isnan(v)) peak = std::isnan(peak) ? v : std::max(peak, v);
    }
    if (!std::isnan(peak)) peaks.push_back(peak);
  }
  if (peaks.size() < std::size_t(n_rays / 2)) return std::nullopt;  // less than half the circle in view
  double wall = median(peaks);
  if (!(wall > t) || !(wall > bg)) return std::nullopt;

  // Edges at the mid level; the wall level refined from the middle of thick
  // walls, and the edges redone.
  std::vector<std::pair<double, double>> edge(n_rays);
  for (int pass = 0; pass < 2; ++pass) {
    const double m = 0.5 * (wall + bg);
    for (int a = 0; a < n_rays; ++a) edge[a] = crossings(rays[a], m);
    if (pass == 1) break;
    std::vector<double> mid;
    for (int a = 0; a < n_rays; ++a) {
      const auto [ro, ri] = edge[a];
      if (std::isnan(ri) || ro - ri < 3.5) continue;
      for (std::size_t i = 0; i < rays[a].v.size(); ++i) {
        const double r = rays[a].r(double(i));
        if (r < ro - 1.5 && r > ri + 1.5 && !std::isnan(rays[a].v[i])) mid.push_back(rays[a].v[i]);
      }
    }
    if (mid.size() < std::size_t(4 * n_rays)) break;  // thin wall: keep the peak level
    wall = median(std::move(mid));
  }

  // 3. concentric circles through the outer and inner edges
  std::vector<EdgePoint2> pts;
  std::vector<double> inner_r;
  index_t valid_rays = 0;
  for (int a = 0; a < n_rays; ++a) {
    const auto [ro, ri] = edge[a];
    if (std::isnan(ro)) continue;
    ++valid_rays;
    pts.push_back({outer.c + ro * rays[a].dir, 0});
    if (!std::isnan(ri)) {
      pts.push_back({outer.c + ri * rays[a].dir, 1});
      inner_r.push_back(ri);
    }
  }
  if (valid_rays < n_rays / 2 || inner_r.size() < std::size_t(valid_rays / 2)) return std::nullopt;
  Rings init = outer;
  init.r[1] = median(inner_r);
  const Rings fit = robust_rings(init, pts, in, 2);
  const auto res = ring_residuals(fit, pts);
  std::array<index_t, 2> n_in{0, 0};
  double ss = 0;
  for (std::size_t i = 0; i < pts.size(); ++i)
    if (in[i]) ss += res[i] * res[i], ++n_in[pts[i].set];
  SliceRing out;
  out.z_phys = z_phys;
  out.rings = fit;
  out.rms = std::sqrt(ss / double(std::max<index_t>(n_in[0] + n_in[1], 1)));
  out.wall = wall;
  out.background = bg;
  const double need = o.min_ray_fraction * double(valid_rays);
  if (double(n_in[0]) < need || double(n_in[1]) < need || out.rms > o.max_slice_rms_vox) return std::nullopt;
  if (!(fit.r[1] >= o.min_inner_radius_vox) || !(fit.r[0] - fit.r[1] >= o.min_wall_vox)) return std::nullopt;
  for (std::size_t i = 0; i < pts.size(); ++i)
    if (in[i]) (pts[i].set == 0 ? out.outer : out.inner).push_back({pts[i].p.x(), pts[i].p.y(), z_phys});
  return out;
}

// ---- coaxial cylinders in 3D (physical coordinates) -----------------------------------------------------------------
struct Cylinders {
  Vector3d a = Vector3d::Zero();   // point on the axis
  Vector3d u = Vector3d::UnitZ();  // unit direction
  std::array<double, 2> r{0, 0};   // outer, inner
};
struct EdgePoint3 {
  Vector3d p;
  int set;
};

void basis(const Vector3d &u, Vector3d &e1, Vector3d &e2) {
  const Vector3d h = std::abs(u.x()) < 0.9 ? Vector3d::UnitX() : Vector3d::UnitY();
  e1 = (h - h.dot(u) * u).normalized();
  e2 = u.cross(e1);
}

double cylinder_residual(const Cylinders &c, const EdgePoint3 &e) {
  const Vector3d d = e.p - c.a;
  return (d - d.dot(c.u) * c.u).norm() - c.r[e.set];
}

Cylinders fit_cylinders(Cylinders start, const std::vector<EdgePoint3> &pts, const std::vector<char> &inlier) {
  auto eval = [&](const Cylinders &c, Eigen::MatrixXd &A, Eigen::VectorXd &g) {
    Vector3d e1, e2;
    basis(c.u, e1, e2);
    A.setZero();
    g.setZero();
    double cost = 0;
    Eigen::Matrix<double, 6, 1> J;
    Eigen::Matrix<double, 6, 6> AA = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> gg = Eigen::Matrix<double, 6, 1>::Zero();
    for (std::size_t i = 0; i < pts.size(); ++i) {
      if (!inlier[i]) continue;
      const Vector3d d = pts[i].p - c.a;
      const double t = d.dot(c.u);
      const Vector3d w = d - t * c.u;
      const double rho = w.norm();
      if (rho == 0) continue;
      const Vector3d wh = w / rho;
      const double res = rho - c.r[pts[i].set];
      J << -wh.dot(e1), -wh.dot(e2), -t * wh.dot(e1), -t * wh.dot(e2), pts[i].set == 0 ? -1.0 : 0.0,
          pts[i].set == 1 ? -1.0 : 0.0;
      AA.selfadjointView<Eigen::Lower>().rankUpdate(J);
      gg += J * res;
      cost += res * res;
    }
    A = AA.selfadjointView<Eigen::Lower>();
    g = gg;
    return cost;
  };
  auto apply = [&](Cylinders c, const Eigen::VectorXd &d) {
    Vector3d e1, e2;
    basis(c.u, e1, e2);
    c.a += d(0) * e1 + d(1) * e2;
    c.u = (c.u + d(2) * e1 + d(3) * e2).normalized();
    c.r[0] += d(4);
    c.r[1] += d(5);
    return c;
  };
  return levenberg_marquardt(start, 6, eval, apply);
}

Cylinders robust_cylinders(Cylinders c, const std::vector<EdgePoint3>& pts, std::vector<char>& inlier) {
  inlier.assign(pts.size(), 1);
  for (int round = 0; round < 8; ++round) {
    c = fit_cylinders(c, pts, inlier);
    std::vector<double> r(pts.size());
    for (std::size_t i = 0; i < pts.size(); ++i) r[i] = cylinder_residual(c, pts[i]);
    if (!reselect_inliers(r, pts, inlier)) break;
  }
  return c;
}

Vector3d physical_scale(const Spacing &s) { return {1.0, s.y_mm / s.x_mm, s.z_mm / s.x_mm}; }

// ---- 6. the radii from the median radial profile --------------------------------------------------------------------
// The crossings of steps 2–3 lie inside a faint wall: where the wall is little brighter than the air (a wall CNR of
// 3), a noisy sample inside it falls below the mid level before the true inner edge, and the mid level itself, taken
// from noisy profile maxima, lies high — both edges move into the wall (by 0.35 voxel at a wall of 0.3 × the particle
// contrast). Here every voxel of the ring slices within kProfileReach voxels of the wall is binned by its distance r
// from the fitted axis (bins of kStep); each bin's median grey (the particles touching the wall from inside are a
// minority of every bin) is fitted by least squares, weighted by √(voxels in the bin), with the blurred wall between
// two backgrounds (the bore's, raised by particles and cupping, and the outside's)
//   v(r) = b_in + (w − b_in) · Φ((r − r_in)/σ) − (w − b_out) · Φ((r − r_out)/σ)
// in (b_in, b_out, w, r_in, r_out, σ). The noise is averaged out before the non-linear step, so the radii carry no
// bias from it. Kept only where the profile can tell the radii apart from the wall's contrast: the wall resolved
// (r_out − r_in ≥ 1.5σ: a thinner blurred wall is a bump whose width and height trade off — h109's 3.85-voxel wall
// under a PSF of σ 1.5 with rings fitted as a 0.2-voxel wall 17 times too bright), its step within a factor 2 of the
// crossings' wall level over the background, each radius within kProfileMaxShift of the crossings' and σ in
// (0.1, 5) voxel; else the crossings' radii stay.
constexpr double kProfileReach = 4.0;
constexpr double kProfileMaxShift = 0.75;

struct WallProfile {
  double b_in = 0, b_out = 0, w = 0, r_in = 0, r_out = 0, sigma = 1;
};

struct ProfileBin {
  double r = 0, v = 0, weight = 0;
};

// Binned medians of the grey against the distance from the tube's axis, over the given slices (voxel z). Left out: the
// angular sectors (≈ 3 voxels of arc at the wall, per slice) where a particle touches the wall from inside — more
// than a fifth of the sector's voxels 1.5–3.5 voxels inside the wall are foreground (value > t on the slice smoothed
// as in extreme_points). Their grey would otherwise lift the bore's side of every bin near the wall and move r_in
// inwards (a sphere packing at CNR 3: by 0.11–0.15 voxel).
std::vector<ProfileBin> radial_profile(io::SlabReader &reader, const TubeFit &fit, const std::vector<index_t> &zs,
                                       std::uint16_t t) {
  const io::VolumeInfo &info = reader.info();
  const Shape sh = info.shape;
  const Vector3d k = physical_scale(info.spacing);
  const double r_lo = std::max(0.0, fit.inner_radius_vox - kProfileReach), r_hi = fit.outer_radius_vox + kProfileReach;
  const auto n_bins = static_cast<std::size_t>(std::ceil((r_hi - r_lo) / kStep));
  const auto n_sectors =
      static_cast<std::size_t>(std::clamp(std::round(2 * kPi * fit.inner_radius_vox / 3.0), 16.0, 720.0));
  std::vector<std::vector<float>> grey(n_bins);
  std::vector<double> r_sum(n_bins, 0.0);
  struct Sample {
    index_t at;
    double r;
    std::size_t sector;
  };
  std::vector<Sample> samples;
  for (const index_t z : zs) {
    const Volume<std::uint16_t> slice = io::read_slab_u16(reader, z, 1);
    const std::vector<float> smooth = binomial5_smoothed_slice(slice.data(), sh.ny, sh.nx);
    // the voxels to look at: per row, the x-intervals between the circle of radius r_lo − 1 and the ellipse (the
    // cut of the outer cylinder) of semi-axes ≤ (r_hi + 1) / |u_z| around the axis' point in this slice; all of
    // the slice for an axis far from z
    const bool upper = fit.upper && double(z) >= fit.split_z_vox;
    const Vector3d ap = upper ? fit.upper->axis_point_vox : fit.axis_point_vox;
    const Vector3d ad = (upper ? fit.upper->axis_dir : fit.axis_dir).cwiseQuotient(k);  // voxel units
    const bool boxed = std::abs(ad.z()) > 0.5 * ad.norm();
    const Vector3d c = boxed ? Vector3d(ap + (double(z) - ap.z()) / ad.z() * ad) : ap;
    const double R_out = r_hi / std::abs((upper ? fit.upper->axis_dir : fit.axis_dir).z()) + 1.0;
    const double R_in = std::max(0.0, r_lo - 1.0);
    samples.clear();
    std::vector<index_t> band(n_sectors, 0), band_fg(n_sectors, 0);
    for (index_t j = 0; j < sh.ny; ++j) {
      const double dy = (double(j) - c.y()) * k.y();
      index_t i0 = 0, i1 = sh.nx - 1, h0 = 1, h1 = 0;  // [i0, i1] minus the hole [h0, h1]
      if (boxed) {
        if (std::abs(dy) > R_out) continue;
        const double wo = std::sqrt(R_out * R_out - dy * dy);
        i0 = std::max<index_t>(0, static_cast<index_t>(std::floor(c.x() - wo)));
        i1 = std::min<index_t>(sh.nx - 1, static_cast<index_t>(std::ceil(c.x() + wo)));
        if (std::abs(dy) < R_in) {
          const double wi = std::sqrt(R_in * R_in - dy * dy);
          h0 = static_cast<index_t>(std::ceil(c.x() - wi)), h1 = static_cast<index_t>(std::floor(c.x() + wi));
        }
      }
      for (index_t i = i0; i <= i1; ++i) {
        if (i >= h0 && i <= h1) {
          i = h1;
          continue;
        }
        const double r = tube_radial_distance_vox(fit, Vector3d(double(i), double(j), double(z)));
        if (!(r >= r_lo && r < r_hi)) continue;
        const double phi = std::atan2(dy, double(i) - c.x()) + kPi;  // [0, 2π]
        const auto sector = std::min(n_sectors - 1, static_cast<std::size_t>(phi / (2 * kPi) * double(n_sectors)));
        const index_t at = j * sh.nx + i;
        samples.push_back({at, r, sector});
        if (r >= fit.inner_radius_vox - 3.5 && r <= fit.inner_radius_vox - 1.5)
          ++band[sector], band_fg[sector] += smooth[std::size_t(at)] > float(t);
      }
    }
    for (const Sample &q : samples) {
      if (boxed && 5 * band_fg[q.sector] > band[q.sector]) continue;  // a particle at the wall
      const auto b = std::min(n_bins - 1, static_cast<std::size_t>((q.r - r_lo) / kStep));
      grey[b].push_back(float(slice.data()[q.at]));
      r_sum[b] += q.r;
    }
  }
  std::vector<ProfileBin> out;
  for (std::size_t b = 0; b < n_bins; ++b) {
    if (grey[b].size() < 8) continue;
    std::vector<double> g(grey[b].begin(), grey[b].end());
    out.push_back({r_sum[b] / double(g.size()), median(std::move(g)), std::sqrt(double(grey[b].size()))});
  }
  return out;
}

std::optional<WallProfile> fit_wall_profile(const std::vector<ProfileBin> &bins, WallProfile start) {
  if (bins.size() < 12) return std::nullopt;
  auto eval = [&](const WallProfile &q, Eigen::MatrixXd &A, Eigen::VectorXd &g) {
    A.setZero();
    g.setZero();
    double cost = 0;
    Eigen::Matrix<double, 6, 1> J;
    const double c = 1.0 / std::sqrt(2.0 * kPi);
    for (const ProfileBin &p : bins) {
      const double si = (p.r - q.r_in) / q.sigma, so = (p.r - q.r_out) / q.sigma;
      const double Pi = 0.5 * std::erfc(-si / std::sqrt(2.0)), Po = 0.5 * std::erfc(-so / std::sqrt(2.0));
      const double fi = c * std::exp(-0.5 * si * si), fo = c * std::exp(-0.5 * so * so);
      const double hi = q.w - q.b_in, ho = q.w - q.b_out;
      const double res = p.weight * (q.b_in + hi * Pi - ho * Po - p.v);
      J << 1.0 - Pi, Po, Pi - Po, -hi * fi / q.sigma, ho * fo / q.sigma, (-hi * fi * si + ho * fo * so) / q.sigma;
      J *= p.weight;
      A += J * J.transpose();
      g += J * res;
      cost += res * res;
    }
    return cost;
  };
  auto apply = [](WallProfile q, const Eigen::VectorXd &d) {
    q.b_in += d(0), q.b_out += d(1), q.w += d(2), q.r_in += d(3), q.r_out += d(4);
    q.sigma = std::max(1e-3, q.sigma + d(5));
    return q;
  };
  const WallProfile q = levenberg_marquardt(start, 6, eval, apply, 100);
  if (!(std::isfinite(q.b_in) && std::isfinite(q.b_out) && std::isfinite(q.w) && std::isfinite(q.r_in) &&
        std::isfinite(q.r_out) && q.sigma > 0.1 && q.sigma < 5.0))
    return std::nullopt;
  return q;
}

// The radii and the wall level of `fit` from its ring slices' median wall profile (above), when that fit is kept; σ
// of the wall's blurred edges in `edge_sigma_vox` then, 0 otherwise.
void radii_from_profile(io::SlabReader &reader, const std::vector<index_t> &zs, std::uint16_t t, const TubeOptions &o,
                        TubeFit &fit) {
  const WallProfile start{fit.background_level, fit.background_level, fit.wall_level,
                          fit.inner_radius_vox,  fit.outer_radius_vox,  1.0};
  const auto q = fit_wall_profile(radial_profile(reader, fit, zs, t), start);
  const double step0 = fit.wall_level - fit.background_level, step = q ? q->w - q->b_out : 0.0;
  if (!q || std::abs(q->r_in - fit.inner_radius_vox) > kProfileMaxShift ||
      std::abs(q->r_out - fit.outer_radius_vox) > kProfileMaxShift || !(q->r_in >= o.min_inner_radius_vox) ||
      !(q->r_out - q->r_in >= std::max(o.min_wall_vox, 1.5 * q->sigma)) || !(step * step0 > 0) ||
      !(std::abs(step) >= 0.5 * std::abs(step0) && std::abs(step) <= 2.0 * std::abs(step0)))
    return;
  fit.inner_radius_vox = q->r_in;
  fit.outer_radius_vox = q->r_out;
  fit.edge_sigma_vox = q->sigma;
  fit.wall_level = q->w;  // the plateau, not the noisy maxima's median of a thin wall (which lies high)
}

}  // namespace

namespace {
std::optional<TubeFit> find_tube_once(io::SlabReader &reader, std::uint16_t threshold, const TubeOptions &o);
}  // namespace

std::optional<TubeFit> find_tube(io::SlabReader &reader, std::uint16_t threshold, const TubeOptions &o) {
  o.validate();
  std::optional<TubeFit> fit = find_tube_once(reader, threshold, o);
  if (!fit && o.ray_average == 0 && o.noisy_ray_average > 0) {  // step 7: noisy crossings, averaged along the wall
    TubeOptions q = o;
    q.ray_average = o.noisy_ray_average;
    fit = find_tube_once(reader, threshold, q);
    if (fit) fit->ray_average = q.ray_average;
  }
  return fit;
}

namespace {
std::optional<TubeFit> find_tube_once(io::SlabReader &reader, std::uint16_t threshold, const TubeOptions &o) {
  const io::VolumeInfo &info = reader.info();
  if (info.dtype != DType::u16 && info.dtype != DType::u8)
    throw InputError(
        fmt::format("'{}' holds {} voxels; tube detection takes "
                    "8- or 16-bit integer CT data",
                    info.source, dtype_name(info.dtype)));
  const Shape sh = info.shape;
  if (sh.empty() || sh.nx < 3 || sh.ny < 3) return std::nullopt;
  const Vector3d k = physical_scale(info.spacing);
  const index_t S = std::min(o.sample_slices, sh.nz);

  std::vector<SliceRing> rings;
  for (index_t s = 0; s < S; ++s) {
    const index_t z = static_cast<index_t>(std::floor((double(s) + 0.5) * double(sh.nz) / double(S)));
    const Volume<std::uint16_t> slice = io::read_slab_u16(reader, z, 1);
    const Slice sl{slice.data(), sh.ny, sh.nx, k.y()};
    if (auto r = ring_in_slice(sl, double(z) * k.z(), threshold, o)) rings.push_back(std::move(*r));
  }
  const index_t need =
      std::max<index_t>(o.min_ring_slices, static_cast<index_t>(std::ceil(o.min_ring_fraction * double(S))));
  if (static_cast<index_t>(rings.size()) < need) return std::nullopt;

  // 4. TLS line through the ring centres, then the coaxial-cylinder fit of all inlier edge points (of a subset of
  // the ring slices: all of them, or one side of a split).
  struct Side {
    Cylinders c;
    double rms = 0;
    index_t n = 0, slices_used = 0;
  };
  // the TLS line through the ring centres (one trim, below); returns Σ min(d², 1) of the centres’ distances d (clipped: a
  // slice at a split, holding both tubes' rings, gives one wild centre)
  auto centre_line = [](const std::vector<const SliceRing *> &rs, Vector3d &mean, Vector3d &u) {
    auto pt = [](const SliceRing *r) { return Vector3d(r->rings.c.x(), r->rings.c.y(), r->z_phys); };
    auto fit = [&](std::size_t skip) {
      mean.setZero();
      double n = 0;
      for (std::size_t q = 0; q < rs.size(); ++q)
        if (q != skip) mean += pt(rs[q]), n += 1;
      mean /= n;
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      for (std::size_t q = 0; q < rs.size(); ++q)
        if (q != skip) cov += (pt(rs[q]) - mean) * (pt(rs[q]) - mean).transpose();
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
      u = es.eigenvectors().col(2).normalized();
      if (u.z() < 0) u = -u;
    };
    auto dist2 = [&](const SliceRing *r) {
      const Vector3d d = pt(r) - mean;
      return (d - d.dot(u) * u).squaredNorm();
    };
    fit(rs.size());
    // one trim: the worst centre left out of the line when it is an outlier (> 0.5 voxel and 3× the median)
    if (rs.size() >= 4) {
      std::vector<double> d2;
      for (const auto *r : rs) d2.push_back(dist2(r));
      const std::size_t w = std::size_t(std::max_element(d2.begin(), d2.end()) - d2.begin());
      if (d2[w] > 0.25 && d2[w] > 9 * median(d2)) fit(w);
    }
    double ss = 0;
    for (const auto *r : rs) ss += std::min(1.0, dist2(r));
    return ss;
  };
  auto fit_side = [&](const std::vector<const SliceRing *> &rs_in) {
    Side sd;
    centre_line(rs_in, sd.c.a, sd.c.u);
    // the ring slices whose centre lies within 0.5 voxel of the side's centre line (a slice at a split, holding
    // both rings, is left out; one tube keeps every slice)
    std::vector<const SliceRing *> rs;
    for (const auto *r : rs_in) {
      const Vector3d d = Vector3d(r->rings.c.x(), r->rings.c.y(), r->z_phys) - sd.c.a;
      if ((d - d.dot(sd.c.u) * sd.c.u).norm() <= 0.5) rs.push_back(r);
    }
    if (rs.size() < 3) rs = rs_in;
    std::vector<EdgePoint3> pts;
    std::vector<double> ro, ri;
    for (const auto *r : rs) {
      for (const auto &q : r->outer) pts.push_back({q, 0});
      for (const auto &q : r->inner) pts.push_back({q, 1});
      ro.push_back(r->rings.r[0]);
      ri.push_back(r->rings.r[1]);
    }
    sd.c.r = {median(ro), median(ri)};
    std::vector<char> in;
    sd.c = robust_cylinders(sd.c, pts, in);
    double ss = 0;
    std::size_t q = 0;
    for (const auto *r : rs) {
      index_t m = 0;
      for (std::size_t e = 0; e < r->outer.size() + r->inner.size(); ++e, ++q)
        if (in[q]) {
          const double res = cylinder_residual(sd.c, pts[q]);
          ss += res * res;
          ++m;
        }
      sd.n += m;
      sd.slices_used += m > 0;
    }
    sd.rms = std::sqrt(ss / double(std::max<index_t>(sd.n, 1)));
    if (sd.c.u.z() < 0) sd.c.u = -sd.c.u;
    return sd;
  };
  std::vector<const SliceRing *> all;
  for (const auto &r : rings) all.push_back(&r);  // in increasing z (the sampling order)
  auto ok = [&](const Side &sd, index_t need_slices) {
    return sd.rms <= o.max_rms_vox && sd.c.r[1] >= o.min_inner_radius_vox && sd.c.r[0] - sd.c.r[1] >= o.min_wall_vox &&
           sd.slices_used >= need_slices && sd.c.u.allFinite() && sd.c.a.allFinite();
  };
  Vector3d m_all, u_all;
  const double ss_all = centre_line(all, m_all, u_all);
  // 5. a split cell: the best split of the ring slices into a lower and an upper run, each on its own line
  std::optional<std::size_t> split;  // first ring slice of the upper side
  if (all.size() >= 6) {
    double best = ss_all;
    for (std::size_t q = 3; q + 3 <= all.size(); ++q) {
      Vector3d m1, u1, m2, u2;
      const std::vector<const SliceRing *> lo(all.begin(), all.begin() + std::ptrdiff_t(q)),
          hi(all.begin() + std::ptrdiff_t(q), all.end());
      const double ss = centre_line(lo, m1, u1) + centre_line(hi, m2, u2);
      if (ss < best) best = ss, split = q;
    }
    if (split && !(best <= 0.25 * ss_all)) split.reset();  // a pre-filter: the axes' offset decides below
  }
  TubeFit fit;
  Side lower;
  std::optional<Side> upper;
  if (split) {
    const std::vector<const SliceRing *> lo(all.begin(), all.begin() + std::ptrdiff_t(*split)),
        hi(all.begin() + std::ptrdiff_t(*split), all.end());
    lower = fit_side(lo);
    upper = fit_side(hi);
    // the two axes at the boundary between the sides
    const double zb = 0.5 * (lo.back()->z_phys + hi.front()->z_phys);
    auto at_z = [](const Cylinders &c, double z) { return Vector3d(c.a + (z - c.a.z()) / c.u.z() * c.u); };
    const bool apart = std::abs(lower.c.u.z()) > 1e-9 && std::abs(upper->c.u.z()) > 1e-9 &&
                       (at_z(lower.c, zb) - at_z(upper->c, zb)).norm() > 1.0;
    const index_t need_side = std::max<index_t>(o.min_ring_slices, 1);
    if (!apart || !ok(lower, need_side) || !ok(*upper, need_side) || std::abs(upper->c.r[0] - lower.c.r[0]) > 1.0 ||
        std::abs(upper->c.r[1] - lower.c.r[1]) > 1.0) {
      upper.reset();
    } else {
      // refine the split height: the slices between the bracketing ring slices, each to the nearer axis
      const index_t z_lo = index_t(std::llround(lo.back()->z_phys / k.z())), z_hi = index_t(std::llround(hi.front()->z_phys / k.z()));
      double split_phys = zb;
      index_t last_lower = z_lo, first_upper = z_hi;
      for (index_t z = z_lo + 1; z < z_hi; ++z) {
        const Volume<std::uint16_t> slice = io::read_slab_u16(reader, z, 1);
        const Slice sl{slice.data(), sh.ny, sh.nx, k.y()};
        const double zp = double(z) * k.z();
        if (auto r = ring_in_slice(sl, zp, threshold, o)) {
          const Vector3d cc(r->rings.c.x(), r->rings.c.y(), zp);
          const bool nearer_lower = (cc - at_z(lower.c, zp)).norm() <= (cc - at_z(upper->c, zp)).norm();
          if (nearer_lower) last_lower = std::max(last_lower, z);
          else first_upper = std::min(first_upper, z);
        }
      }
      if (first_upper > last_lower) split_phys = 0.5 * (double(last_lower) + double(first_upper)) * k.z();
      fit.split_z_vox = split_phys / k.z();
    }
  }
  if (!upper) {
    lower = fit_side(all);
    if (!ok(lower, need)) return std::nullopt;
  }
  const Cylinders &c = lower.c;
  fit.rms_residual_vox = upper ? std::sqrt((lower.rms * lower.rms * double(lower.n) + upper->rms * upper->rms * double(upper->n)) /
                                           double(std::max<index_t>(lower.n + upper->n, 1)))
                               : lower.rms;
  fit.edge_points = lower.n + (upper ? upper->n : 0);
  fit.slices_used = lower.slices_used + (upper ? upper->slices_used : 0);
  fit.slices_sampled = S;
  fit.outer_radius_vox = c.r[0];
  fit.inner_radius_vox = c.r[1];
  // The axis point in the middle slice (or, for an axis ⟂ z, the one nearest the volume's centre).
  const Vector3d centre(0.5 * double(sh.nx - 1), 0.5 * double(sh.ny - 1) * k.y(), 0.5 * double(sh.nz - 1) * k.z());
  Vector3d a = std::abs(c.u.z()) > 1e-9 ? Vector3d(c.a + (centre.z() - c.a.z()) / c.u.z() * c.u)
                                        : Vector3d(c.a + (centre - c.a).dot(c.u) * c.u);
  fit.axis_point_vox = a.cwiseQuotient(k);
  fit.axis_dir = c.u;
  if (upper) {
    const double zs = fit.split_z_vox * k.z();
    TubeFit::Segment seg;
    seg.axis_point_vox = Vector3d(upper->c.a + (zs - upper->c.a.z()) / upper->c.u.z() * upper->c.u).cwiseQuotient(k);
    seg.axis_dir = upper->c.u;
    fit.upper = seg;
  }
  std::vector<double> walls, bgs;
  for (const auto &r : rings) walls.push_back(r.wall), bgs.push_back(r.background);
  fit.wall_level = median(walls);
  fit.background_level = median(bgs);
  fit.spacing = info.spacing;
  std::vector<index_t> zs;
  for (const auto &r : rings) zs.push_back(static_cast<index_t>(std::llround(r.z_phys / k.z())));
  radii_from_profile(reader, zs, threshold, o, fit);
  fit.inner_radius_mm = fit.inner_radius_vox * info.spacing.x_mm;
  fit.outer_radius_mm = fit.outer_radius_vox * info.spacing.x_mm;
  return fit;
}
}  // namespace

namespace {
// The axis (point in voxel coordinates, direction in the physical frame) of the tube segment holding height z.
std::pair<Vector3d, Vector3d> axis_at(const TubeFit &tube, double z_vox) {
  if (tube.upper && z_vox >= tube.split_z_vox) return {tube.upper->axis_point_vox, tube.upper->axis_dir};
  return {tube.axis_point_vox, tube.axis_dir};
}
}  // namespace

TubeCoordinates tube_coordinates(const TubeFit &tube, const Eigen::Vector3d &p_vox) {
  const Vector3d k = physical_scale(tube.spacing);
  const auto [ap, ad] = axis_at(tube, p_vox.z());
  const Vector3d d = (p_vox - ap).cwiseProduct(k);
  TubeCoordinates out;
  out.axial_vox = d.dot(ad);
  const Vector3d w = d - out.axial_vox * ad;
  out.radial_vox = w.norm();
  if (out.radial_vox > 0) {
    out.outward = w / out.radial_vox;
  } else {
    Vector3d e2;
    basis(ad, out.outward, e2);
  }
  return out;
}

double tube_radial_distance_vox(const TubeFit &tube, const Eigen::Vector3d &p_vox) {
  const Vector3d k = physical_scale(tube.spacing);
  const auto [ap, ad] = axis_at(tube, p_vox.z());
  const Vector3d d = (p_vox - ap).cwiseProduct(k);
  return (d - d.dot(ad) * ad).norm();
}

void mask_tube(const TubeFit &tube, double margin_vox, VolumeView<std::uint8_t> slab, index_t z0) {
  const double R = tube.inner_radius_vox - margin_vox;
  if (!std::isfinite(margin_vox) || !(R > 0))
    throw ParameterError(
        fmt::format("tube mask margin_vox = {} must be finite "
                    "and below the inner radius {:.4g}",
                    margin_vox, tube.inner_radius_vox));
  const Vector3d k = physical_scale(tube.spacing);
  const index_t nx = slab.nx();
  auto inside = [&](index_t i, index_t j, index_t x) {
    return tube_radial_distance_vox(tube, Vector3d(double(x), double(j), double(i + z0))) < R;
  };
#pragma omp parallel for schedule(static)
  for (index_t r = 0; r < slab.nz() * slab.ny(); ++r) {
    const index_t i = r / slab.ny(), j = r % slab.ny();
    std::uint8_t *row = slab.row(i, j);
    // the segment of this row's height; along the row, w(x) = w0 + x·w1 (the component ⟂ u of the physical
    // offset): |w|² = A x² + 2B x + C
    const auto [ap, u] = axis_at(tube, double(i + z0));
    const Vector3d w1 = Vector3d::UnitX() - u.x() * u;
    const double A = w1.squaredNorm();
    const Vector3d d0 = (Vector3d(0.0, double(j), double(i + z0)) - ap).cwiseProduct(k);
    const Vector3d w0 = d0 - d0.dot(u) * u;
    const double B = w0.dot(w1), C = w0.squaredNorm() - R * R;
    index_t lo = 0, hi = -1;  // kept voxels [lo, hi]
    if (A > 1e-12) {
      const double disc = B * B - A * C;
      if (disc >= 0) {
        const double s = std::sqrt(disc);
        lo = static_cast<index_t>(std::clamp(std::ceil((-B - s) / A), -1.0, double(nx)));
        hi = static_cast<index_t>(std::clamp(std::floor((-B + s) / A), -1.0, double(nx)));
        lo = std::clamp<index_t>(lo, 0, nx);
        hi = std::clamp<index_t>(hi, -1, nx - 1);
        // exact ends by the distance function itself (the kept set of a row is
        // an interval)
        while (lo > 0 && inside(i, j, lo - 1)) --lo;
        while (lo <= hi && !inside(i, j, lo)) ++lo;
        while (hi < nx - 1 && hi >= lo && inside(i, j, hi + 1)) ++hi;
        while (hi >= lo && !inside(i, j, hi)) --hi;
      }
    } else if (C < 0) {  // axis along x: the whole row is in or out
      lo = 0;
      hi = nx - 1;
      while (hi >= lo && !inside(i, j, hi)) --hi;
    }
    if (hi < lo) {
      std::fill_n(row, nx, std::uint8_t{0});
    } else {
      std::fill_n(row, lo, std::uint8_t{0});
      std::fill(row + hi + 1, row + nx, std::uint8_t{0});
    }
  }
}

Histogram bore_histogram(io::SlabReader &reader, const TubeFit &tube, double margin_vox, double z_min_vox,
                         index_t sample_slices) {
  if (sample_slices < 1) throw ParameterError(fmt::format("bore_histogram: sample_slices = {} must be ≥ 1", sample_slices));
  const Shape sh = reader.info().shape;
  Histogram h;
  h.counts.assign(65536, 0);
  const index_t z_lo = std::max<index_t>(0, static_cast<index_t>(std::floor(z_min_vox)) + 1);
  if (z_lo >= sh.nz) return h;
  const index_t n = sh.nz - z_lo, S = std::min(sample_slices, n);
  Mask bore;
  for (index_t s = 0; s < S; ++s) {
    const index_t z = z_lo + static_cast<index_t>(std::floor((double(s) + 0.5) * double(n) / double(S)));
    const Volume<std::uint16_t> v = io::read_slab_u16(reader, z, 1);
    if (bore.nz() != 1) bore = Mask::uninitialized(v.shape(), v.spacing());
    std::fill_n(bore.data(), bore.size(), std::uint8_t{1});
    mask_tube(tube, margin_vox, bore.view(), z);
    for (index_t j = 0; j < sh.ny; ++j) {
      const std::uint16_t *row = v.view().row(0, j);
      const std::uint8_t *in = bore.view().row(0, j);
      for (index_t k = 0; k < sh.nx; ++k)
        if (in[k]) ++h.counts[row[k]];
    }
  }
  return h;
}

}  // namespace ct
