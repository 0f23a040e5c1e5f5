// The scan's edge width measured on the fitted particles: see include/ct/edge_profile.hpp.
#include "ct/edge_profile.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "ct/error.hpp"
#include "robust_fit.hpp"

namespace ct {

namespace {

[[noreturn]] void bad(const char* what, double v, const char* why) {
  throw ParameterError(fmt::format("edge width: {} = {} {}", what, v, why));
}

double segment_distance(const Eigen::Vector3d& p, const ArmSegment& s) {
  const Eigen::Vector3d ab = s.p1 - s.p0;
  const double L2 = ab.squaredNorm();
  const double t = L2 > 0 ? std::clamp((p - s.p0).dot(ab) / L2, 0.0, 1.0) : 0.0;
  return (p - s.p0 - t * ab).norm();
}

// The x-range (inclusive, voxels) of row (y, z) within `reach` of the point c; false when none.
bool row_range(const Eigen::Vector3d& c, double y, double z, double reach, double& x_lo, double& x_hi) {
  const double dy = y - c.y(), dz = z - c.z(), q = reach * reach - dy * dy - dz * dz;
  if (q < 0) return false;
  x_lo = c.x() - std::sqrt(q), x_hi = c.x() + std::sqrt(q);
  return true;
}

// The neighbours' arms that can come within `reach` of segment s (bounding spheres).
std::vector<ArmSegment> arms_near(const ArmSegment& s, double reach, std::span<const ContactBody> neighbours,
                                  std::vector<double>& radii) {
  std::vector<ArmSegment> out;
  radii.clear();
  const Eigen::Vector3d m = 0.5 * (s.p0 + s.p1);
  const double hs = 0.5 * (s.p1 - s.p0).norm();
  for (const ContactBody& b : neighbours)
    for (const ArmSegment& a : b.arms) {
      const double ha = 0.5 * (a.p1 - a.p0).norm();
      if ((0.5 * (a.p0 + a.p1) - m).norm() <= hs + reach + ha + b.radius_vox) {
        out.push_back(a);
        radii.push_back(b.radius_vox);
      }
    }
  return out;
}

}  // namespace

double psf_sigma_from_edge(double edge_sigma_vox) {
  return std::sqrt(std::max(0.0, edge_sigma_vox * edge_sigma_vox - 1.0 / 12.0));
}

void EdgeSampleOptions::validate() const {
  if (!(band_vox > 0) || !std::isfinite(band_vox)) bad("band_vox", band_vox, "must be finite and > 0");
  if (!(inside_fraction > 0 && inside_fraction <= 1)) bad("inside_fraction", inside_fraction, "must be in (0, 1]");
  if (!(edge_sigma_vox > 0) || !std::isfinite(edge_sigma_vox)) bad("edge_sigma_vox", edge_sigma_vox, "must be > 0");
  if (!(margin_sigmas >= 0) || !std::isfinite(margin_sigmas)) bad("margin_sigmas", margin_sigmas, "must be ≥ 0");
  if (max_samples < 1) bad("max_samples", double(max_samples), "must be ≥ 1");
}

void EdgeWidthOptions::validate() const {
  if (!(start_edge_sigma_vox > 0) || !std::isfinite(start_edge_sigma_vox))
    bad("start_edge_sigma_vox", start_edge_sigma_vox, "must be finite and > 0");
  if (min_samples < 4) bad("min_samples", double(min_samples), "must be ≥ 4");
  if (max_iterations < 1) bad("max_iterations", max_iterations, "must be ≥ 1");
  if (!(tol_vox > 0)) bad("tol_vox", tol_vox, "must be > 0");
}

std::vector<EdgeSamples> edge_samples(VolumeView<const std::uint16_t> grey, Offset lo, MaskView foreign,
                                      const ContactBody& body, std::span<const ContactBody> neighbours,
                                      const EdgeSampleOptions& opt) {
  opt.validate();
  if (foreign.data() && !(foreign.shape() == grey.shape()))
    throw ParameterError("edge width: the foreign mask's shape differs from the grey crop's");
  const double r = body.radius_vox;
  if (!(r > 0) || body.arms.empty() || !body.centre_vox.allFinite()) return {};
  const double band = opt.band_vox, inside = std::min(band, opt.inside_fraction * r);
  const double margin = opt.margin_sigmas * opt.edge_sigma_vox + 1.0;
  const double reach = r + band;
  // The lattice stride that keeps about 4 × max_samples of the balls' shells (x + 3y + 7z ≡ 0 mod stride, as the
  // sphere fit thins its band; a cap's usable cone is a fraction of its ball), the rest thinned at the end.
  const double rin = std::max(0.0, r - inside);
  const double shell = double(body.arms.size()) * 4.0 / 3.0 * std::numbers::pi * (reach * reach * reach - rin * rin * rin);
  const index_t stride = std::max<index_t>(1, static_cast<index_t>(std::ceil(shell / (4.0 * double(opt.max_samples)))));
  std::vector<EdgeSamples> out;
  std::vector<double> nb_radii;
  for (std::size_t ai = 0; ai < body.arms.size(); ++ai) {
    const ArmSegment& a = body.arms[ai];
    const Eigen::Vector3d ab = a.p1 - a.p0;
    const double len = ab.norm();
    const Eigen::Vector3d u = len > 0 ? Eigen::Vector3d(ab / len) : Eigen::Vector3d::Zero();
    const ArmSegment ball{a.p1, a.p1};  // the cap's ball (a sphere's: p0 = p1)
    const std::vector<ArmSegment> nb = arms_near(ball, reach + margin, neighbours, nb_radii);
    EdgeSamples g;
    g.ball_radius_vox = r;
    g.particle = body.id;
    const Eigen::Vector3d bmin = (a.p1.array() - reach).matrix(), bmax = (a.p1.array() + reach).matrix();
    const index_t z0 = std::max<index_t>(lo.z, index_t(std::ceil(bmin.z())));
    const index_t z1 = std::min<index_t>(lo.z + grey.nz() - 1, index_t(std::floor(bmax.z())));
    const index_t y0 = std::max<index_t>(lo.y, index_t(std::ceil(bmin.y())));
    const index_t y1 = std::min<index_t>(lo.y + grey.ny() - 1, index_t(std::floor(bmax.y())));
    for (index_t z = z0; z <= z1; ++z)
      for (index_t y = y0; y <= y1; ++y) {
        double xl, xh;
        if (!row_range(a.p1, double(y), double(z), reach, xl, xh)) continue;
        index_t x = index_t(std::ceil(std::max(xl, double(lo.x))));
        const index_t xe = index_t(std::floor(std::min(xh, double(lo.x + grey.nx() - 1))));
        const index_t phase = ((x + 3 * y + 7 * z) % stride + stride) % stride;  // the first x on the lattice
        if (phase) x += stride - phase;
        for (; x <= xe; x += stride) {
          const index_t i = z - lo.z, j = y - lo.y, k = x - lo.x;
          if (foreign.data() && foreign(i, j, k)) continue;
          const Eigen::Vector3d p(static_cast<double>(x), static_cast<double>(y), static_cast<double>(z));
          const double s = (p - a.p1).norm() - r;
          if (s > band || s < -inside) continue;
          if (len > 0) {  // a cap: beyond its plane, and the rim (where the side's solid goes on) beyond the blur
            const double t = (p - a.p0).dot(u);
            if (t <= len) continue;
            if (std::hypot(t - len, (p - a.p0 - t * u).norm() - r) < margin) continue;
          }
          bool clear = true;
          for (std::size_t bi = 0; clear && bi < body.arms.size(); ++bi)
            if (bi != ai && segment_distance(p, body.arms[bi]) - r < margin) clear = false;
          for (std::size_t q = 0; clear && q < nb.size(); ++q)
            if (segment_distance(p, nb[q]) - nb_radii[q] < margin) clear = false;
          if (!clear) continue;
          g.s_vox.push_back(float(s));
          g.grey.push_back(float(grey(i, j, k)));
        }
      }
    if (!g.s_vox.empty()) out.push_back(std::move(g));
  }
  // more than max_samples: every k-th of each group
  std::size_t total = 0;
  for (const EdgeSamples& g : out) total += g.s_vox.size();
  if (total > opt.max_samples) {  // every k-th sample counted over all groups: at most max_samples in all
    const std::size_t k = (total + opt.max_samples - 1) / opt.max_samples;
    std::size_t count = 0;
    for (EdgeSamples& g : out) {
      std::size_t m = 0;
      for (std::size_t q = 0; q < g.s_vox.size(); ++q, ++count)
        if (count % k == 0) g.s_vox[m] = g.s_vox[q], g.grey[m] = g.grey[q], ++m;
      g.s_vox.resize(m);
      g.grey.resize(m);
    }
  }
  return out;
}

namespace {

struct ParticleState {
  double b = 0, delta = 0, shift = 0;  // b_i, Δ_i, δ_i
  double scale = 0;                    // robust residual σ
  bool active = false;
};

// The profile of a group and its derivatives in δ and σ_e at signed distance s: a plane edge's Φ(−(s − δ)/σ), or
// (ball_r > 0) the exact Gaussian-blurred ball of radius R = ball_r + δ at ρ = s + ball_r from its centre,
//   F = Φ(u) + Φ(v) − 1 − (σ/ρ) (φ(u) − φ(v)),  u = (R − ρ)/σ, v = (R + ρ)/σ
// (the ball's indicator convolved with the isotropic Gaussian; → Φ(u) as R → ∞).
}  // namespace

EdgeProfileValue edge_profile_value(double s, double shift, double sigma, double ball_r) {
  using detail::normal_cdf;
  using detail::normal_pdf;
  if (ball_r <= 0) {
    const double sm = s - shift, u = -sm / sigma, f = normal_pdf(u);
    return {normal_cdf(u), f / sigma, f * sm / (sigma * sigma)};
  }
  const double rho = std::max(s + ball_r, 1e-6), R = ball_r + shift;
  const double u = (R - rho) / sigma, v = (R + rho) / sigma;
  const double fu = normal_pdf(u), fv = normal_pdf(v);
  const double F = normal_cdf(u) + normal_cdf(v) - 1 - sigma / rho * (fu - fv);
  const double dR = (fu + fv) / sigma + (u * fu - v * fv) / rho;
  const double dsig = -(u * fu + v * fv) / sigma - (fu - fv) / rho - (u * u * fu - v * v * fv) / rho;
  return {F, dR, dsig};
}

namespace {

double median_of(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// Levels by linear least squares at σ_e and δ = 0: (b, Δ) minimising Σ (I − b − Δ P)².
void start_levels(const EdgeSamples& e, double sigma, ParticleState& st) {
  double n = 0, sf = 0, sff = 0, sg = 0, sgf = 0;
  for (std::size_t q = 0; q < e.s_vox.size(); ++q) {
    const double F = edge_profile_value(e.s_vox[q], 0.0, sigma, e.ball_radius_vox).F;
    n += 1, sf += F, sff += F * F, sg += e.grey[q], sgf += e.grey[q] * F;
  }
  const double det = n * sff - sf * sf;
  st.active = det > 1e-9 * n * n;
  if (!st.active) return;
  st.delta = (n * sgf - sf * sg) / det;
  st.b = (sg - st.delta * sf) / n;
  st.shift = 0;
  st.active = st.delta > 0 && std::isfinite(st.b);
}

// The robust scale (1.4826 × median |residual|) of a group at its parameters; a noise-free group gets a tiny one.
double group_scale(const EdgeSamples& e, const ParticleState& p, double sigma, std::vector<double>& abs_e) {
  abs_e.resize(e.s_vox.size());
  for (std::size_t q = 0; q < e.s_vox.size(); ++q)
    abs_e[q] = std::abs(e.grey[q] - p.b - p.delta * edge_profile_value(e.s_vox[q], p.shift, sigma, e.ball_radius_vox).F);
  const double s = detail::robust_scale(abs_e);
  return s > 0 ? s : 1e-6 * std::max(1.0, std::abs(p.delta));
}

// Σ of Tukey's ρ(e / scale) over a group: the cost the steps must lower (scales held fixed within a step).
double group_cost(const EdgeSamples& e, const ParticleState& p, double sigma) {
  const double c = detail::kTukey, c2 = c * c / 6;
  double cost = 0;
  for (std::size_t q = 0; q < e.s_vox.size(); ++q) {
    const double z = (e.grey[q] - p.b - p.delta * edge_profile_value(e.s_vox[q], p.shift, sigma, e.ball_radius_vox).F) / p.scale;
    const double u = z / c;
    cost += std::abs(u) < 1 ? c2 * (1 - (1 - u * u) * (1 - u * u) * (1 - u * u)) : c2;
  }
  return cost;
}

// One group's part of the normal equations: its 3 × 3 block A (b, Δ, δ), the coupling c with σ_e, σ_e's own term d,
// the gradients g (and h for σ_e), each residual in the group's σ; and the sums of Huber's variance formula.
struct GroupEquations {
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d c = Eigen::Vector3d::Zero(), g = Eigen::Vector3d::Zero();
  double d = 0, h = 0, psi2 = 0, dpsi = 0, wsum = 0;
  long n = 0;
};
GroupEquations group_equations(const EdgeSamples& e, const ParticleState& p, double sigma) {
  GroupEquations q;
  const double cut = detail::kTukey * p.scale, inv_var = 1.0 / (p.scale * p.scale);
  for (std::size_t k = 0; k < e.s_vox.size(); ++k) {
    const EdgeProfileValue pr = edge_profile_value(e.s_vox[k], p.shift, sigma, e.ball_radius_vox);
    const double res = e.grey[k] - p.b - p.delta * pr.F;
    const double w = detail::tukey(res, cut);
    if (w <= 0) continue;
    const Eigen::Vector3d J(1.0, pr.F, p.delta * pr.dF_dshift);
    const double Js = p.delta * pr.dF_dsigma, ww = w * inv_var;
    q.A.noalias() += ww * J * J.transpose();
    q.c += ww * Js * J;
    q.g += ww * res * J;
    q.d += ww * Js * Js;
    q.h += ww * res * Js;
    const double z = res / p.scale, sw = std::sqrt(w);
    q.psi2 += w * w * z * z;
    q.dpsi += sw * (5 * sw - 4);
    q.wsum += w;
    ++q.n;
  }
  return q;
}

}  // namespace

EdgeWidthFit fit_edge_width(std::span<const EdgeSamples> groups, const EdgeWidthOptions& opt) {
  opt.validate();
  EdgeWidthFit fit;
  double sigma = opt.start_edge_sigma_vox;
  const std::size_t ng = groups.size();
  std::vector<ParticleState> st(ng);
  for (std::size_t i = 0; i < ng; ++i)
    if (groups[i].s_vox.size() >= opt.min_samples && groups[i].s_vox.size() == groups[i].grey.size())
      start_levels(groups[i], sigma, st[i]);
  std::vector<double> abs_e, cost(ng);
  std::vector<GroupEquations> eq(ng);
  double S = 0, psi2 = 0, dpsi = 0, wsum = 0, lambda = 1e-3;
  long n_used = 0;
  for (int it = 0; it < opt.max_iterations; ++it) {
    // the normal equations at the current parameters, each group's scale held for this step
    psi2 = dpsi = wsum = 0, n_used = 0;
    // per group in parallel, summed in group order below: the same for any thread count
#pragma omp parallel for schedule(dynamic) private(abs_e)
    for (std::size_t i = 0; i < ng; ++i) {
      ParticleState& p = st[i];
      if (!p.active) continue;
      p.scale = group_scale(groups[i], p, sigma, abs_e);
      eq[i] = group_equations(groups[i], p, sigma);
      cost[i] = group_cost(groups[i], p, sigma);
    }
    for (std::size_t i = 0; i < ng; ++i)
      if (st[i].active) psi2 += eq[i].psi2, dpsi += eq[i].dpsi, wsum += eq[i].wsum, n_used += eq[i].n;
    // Levenberg–Marquardt: the step of the damped equations (diagonal × (1 + λ)), σ_e's at most a factor 1.5; λ grown
    // until the cost goes down over the groups that stay valid (a group the step takes to Δ ≤ 0 leaves the fit)
    bool taken = false;
    double undamped = 0;  // |the undamped Gauss–Newton step in σ_e|
    for (int attempt = 0; attempt < 12 && !taken; ++attempt, lambda *= 4) {
      double S_l = 0, rhs = 0, rhs0 = 0;
      S = 0;
      std::vector<Eigen::LDLT<Eigen::Matrix3d>> Af(ng);
      for (std::size_t i = 0; i < ng; ++i) {
        if (!st[i].active) continue;
        Eigen::Matrix3d A = eq[i].A;
        A.diagonal() *= 1 + lambda;
        Af[i].compute(A);
        const Eigen::LDLT<Eigen::Matrix3d> A0(eq[i].A);
        if (Af[i].info() != Eigen::Success || !(Af[i].vectorD().minCoeff() > 0) || !(A0.vectorD().minCoeff() > 0)) {
          st[i].active = false;
          continue;
        }
        S_l += eq[i].d * (1 + lambda) - eq[i].c.dot(Af[i].solve(eq[i].c));
        rhs += eq[i].h - eq[i].c.dot(Af[i].solve(eq[i].g));
        S += eq[i].d - eq[i].c.dot(A0.solve(eq[i].c));  // undamped: the variance below and the convergence test
        rhs0 += eq[i].h - eq[i].c.dot(A0.solve(eq[i].g));
      }
      if (!(S_l > 0)) return EdgeWidthFit{};
      if (attempt == 0) undamped = S > 0 ? std::abs(rhs0 / S) : 0.0;
      const double ds = std::clamp(rhs / S_l, sigma / 1.5 - sigma, 0.5 * sigma), next = sigma + ds;
      if (!(next > 0.05)) continue;
      std::vector<ParticleState> trial = st;
      std::vector<double> tcost(ng, 0.0);
#pragma omp parallel for schedule(dynamic)
      for (std::size_t i = 0; i < ng; ++i) {
        ParticleState& p = trial[i];
        if (!p.active) continue;
        const Eigen::Vector3d d = Af[i].solve(eq[i].g - eq[i].c * ds);
        p.b += d(0), p.delta += d(1), p.shift += d(2);
        p.active = p.delta > 0 && std::isfinite(p.b + p.delta + p.shift);
        if (p.active) tcost[i] = group_cost(groups[i], p, next);
      }
      double trial_cost = 0, base_cost = 0;
      for (std::size_t i = 0; i < ng; ++i)
        if (trial[i].active) trial_cost += tcost[i], base_cost += cost[i];
      if (trial_cost <= base_cost && base_cost > 0) {
        st = std::move(trial);
        sigma = next;
        taken = true;
        lambda /= 16;  // the ×4 of the loop's step follows: net ÷4
      }
    }
    fit.iterations = it + 1;
    // converged when the undamped step is below the tolerance (a damped one can be small far from the minimum); no
    // step that lowers the cost and a large undamped one: stopped, not converged
    fit.converged = undamped < opt.tol_vox;
    if (fit.converged || !taken) break;
  }
  std::vector<double> shifts;
  std::vector<std::int64_t> ids;
  for (std::size_t i = 0; i < ng; ++i)
    if (st[i].active) {
      ++fit.profiles;
      fit.samples += groups[i].s_vox.size();
      shifts.push_back(st[i].shift);
      ids.push_back(groups[i].particle);
    }
  std::sort(ids.begin(), ids.end());
  fit.particles = static_cast<std::size_t>(std::unique(ids.begin(), ids.end()) - ids.begin());
  if (fit.profiles == 0) return EdgeWidthFit{};
  fit.edge_sigma_vox = sigma;
  fit.psf_sigma_vox = psf_sigma_from_edge(sigma);
  fit.median_shift_vox = median_of(shifts);
  // Huber's M-estimator variance for the biweight (robust_fit.hpp NormalEquations::covariance), on the residuals in
  // their groups' σ: the inverse Schur complement is the σ_e block of the normal equations' inverse.
  const double N = 1.0 + 3.0 * double(fit.profiles), n = double(n_used);
  if (n > N && dpsi > 0 && S > 0) fit.edge_sigma_sd_vox = std::sqrt(psi2 * n * wsum / ((n - N) * dpsi * dpsi) / S);
  // dσ/dσ_e = σ_e/σ (σ² = σ_e² − 1/12)
  fit.psf_sigma_sd_vox = fit.psf_sigma_vox > 0 ? fit.edge_sigma_sd_vox * sigma / fit.psf_sigma_vox : NAN;
  return fit;
}

}  // namespace ct
