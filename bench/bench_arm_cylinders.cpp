// Error against run time of ct::fit_arm_cylinders (each arm's blurred cylinder fitted to the grey image): bend-angle
// error (median, 95th percentile, max over particles × 12 pairs) and wall time per particle against the settings
// (voxels per arm, sweeps, the curvature test), the shape (α, d) and the image (noise), next to the grey-point line
// fits (ct::particle_grey_points + ct::fit_arms) on the same renders. Each particle: one hexapod at a random pose and
// sub-voxel centre, arms straight or bent at random (tip angle uniform in ±max_bend, random direction, straight part
// uniform in [0, h/2]), rendered alone (synth::render_slab, blur σ = 1 voxel), fitted with the TRUE pose; truth:
// synth::true_bend_angles_deg on the fit range used. Prints markdown tables (bench/results/arm_cylinders.md).
//
// Each noisy row also gives the Cramér–Rao bound of its bend angles (bend_crlb_deg, with the bend start s₀ unknown
// and known) as the median and p95 of |N(0, s_q²)| pooled over the row's angles, and the defaults' ratio to it; a
// summary table closes the output. The bound's median, fitted over the 8 noisy bent rows (α 3.3–10, d 10–37, noise
// 3–10 %; every row within 4 %): ≈ 184° · (σ_n/Δ) · d^−0.71 · ℓ^−1.36, σ_n/Δ the noise over the contrast, d the
// arm diameter and ℓ = h − d/2 = (α − 2) d / 2 the fit range, both in voxels — linear in the noise (F ∝ 1/σ_n²),
// about d^−2 at a fixed α, ℓ^−1.36 at a fixed d; the p95 is ≈ 2.95 × the median. Independent of the bend's size.
//
//   bench_arm_cylinders                  the default tables (about 10 minutes on 2 cores)
//   bench_arm_cylinders --n 6            particles per row
//   bench_arm_cylinders --case K         only the K-th case of the list in main (0-based)
//   bench_arm_cylinders --max-ratio R    exit 1 when the defaults' median or p95 on a bent row exceeds R × the bound
//   bench_arm_cylinders --mc K [--case C]  one render of case C (default 1) under K noise draws: each angle's bias
//                                        and SD against its bound (a fit's inefficiency apart from its model error)
#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <array>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "ct/arm_cylinders.hpp"
#include "ct/arms.hpp"
#include "ct/distance.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/truth.hpp"
#include "ct/threshold.hpp"

using ct::index_t;

namespace {

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

struct Render {
  ct::StarShape shape;
  ct::synth::SceneParticle p;
  Eigen::Vector3d centre_vox;
  ct::Volume<std::uint16_t> grey;
  ct::synth::RenderParams rp;
};

// seed: the pose, bends and sub-voxel shift; noise_seed (0: = seed) the noise
Render render(double alpha, double d_vox, double max_bend, double noise, std::uint64_t seed,
              std::uint64_t noise_seed = 0) {
  const double vox = 0.3;
  Render o;
  o.shape = ct::StarShape::hexapod(d_vox * vox, alpha * d_vox * vox);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> nd;
  Eigen::Quaterniond q(nd(rng), nd(rng), nd(rng), nd(rng));
  q.normalize();
  o.p.R = q.toRotationMatrix();
  for (int a = 0; a < 6 && max_bend > 0; ++a) {
    ct::synth::ArmBend b;
    b.tip_angle_deg = max_bend * (2 * u(rng) - 1);
    const Eigen::Vector3d arm = o.shape.arms[a], r(nd(rng), nd(rng), nd(rng));
    b.bend_dir_body = (r - r.dot(arm) * arm).normalized();
    b.start_mm = 0.5 * o.shape.arm_half_length_mm() * u(rng);
    o.p.bends.push_back(b);
  }
  ct::synth::RenderParams& rp = o.rp;
  rp.blur_sigma_vox = 1.0;
  rp.noise_sigma = noise * (rp.particle_level - rp.background_level);
  rp.seed = noise_seed ? noise_seed : seed;
  const Eigen::Vector3d shift(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
  ct::synth::Alone al = ct::synth::render_alone(o.shape, o.p.R, o.p.bends, vox, shift, rp);
  o.p = al.scene.particles[0];
  o.centre_vox = al.centre_vox;
  o.grey = std::move(al.grey);
  return o;
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, std::size_t(q * double(v.size())))];
}

struct Row {
  std::vector<double> err;
  double seconds = 0;
  int particles = 0;
};

void print(const char* label, const Row& r) {
  std::printf("| %s | %.3f° / %.3f° / %.3f° | %.1f |\n", label, quantile(r.err, 0.5), quantile(r.err, 0.95),
              quantile(r.err, 1.0), 1e3 * r.seconds / std::max(1, r.particles));
}

// o == nullptr: the grey-point line fits; else fit_arm_cylinders with *o
// pose_error_deg > 0: the fit starts from the true pose turned by that much about an axis drawn from the render's
// seed (what a pose stage's error does to the bends)
void add(Row& row, const Render& R, const ct::CylinderFitOptions* o, double pose_error_deg = 0) {
  const ct::Spacing sp = ct::Spacing::isotropic(0.3);
  Eigen::Matrix3d R0 = R.p.R;
  if (pose_error_deg > 0) {
    std::mt19937_64 g(R.rp.seed + 77);
    std::normal_distribution<double> nd;
    const Eigen::Vector3d axis = Eigen::Vector3d(nd(g), nd(g), nd(g)).normalized();
    R0 = Eigen::AngleAxisd(pose_error_deg / 180.0 * M_PI, axis).toRotationMatrix() * R0;
  }
  const double t0 = now_s();
  ct::BendResult b;
  if (o) {
    b = ct::fit_arm_cylinders(R.grey.view(), {}, R.centre_vox, R0, R.shape, sp, R.rp.background_level,
                              R.rp.particle_level, {}, *o);
  } else {
    const double d_vox = R.shape.d_mm / 0.3;
    const ct::Mask core = ct::erode(ct::binarize(R.grey.view(), ct::otsu_threshold(R.grey.view())),
                                    ct::Radius::vox(d_vox / 3.0));
    const ct::WeightedPoints g = ct::particle_grey_points(R.grey.view(), core.view(), d_vox / 3.0 + 2.0);
    b = ct::fit_arms(g.points_vox, R.centre_vox, R.p.R, R.shape, sp, {}, g.weights);
  }
  row.seconds += now_s() - t0;
  ++row.particles;
  const auto truth = ct::synth::true_bend_angles_deg(R.shape, R.p.bends, b.fit_from_mm, b.fit_to_mm, 4000);
  for (int k = 0; k < 12; ++k) row.err.push_back(std::abs(b.bend_deg[k] - truth[k]));
}

// The Cramér–Rao bound of the 12 bend angles for this render. Fisher information F = JᵀJ / σ_n² of the noise-free
// float render (render_slab_f32, the same blur and coverage), J by central differences over 26 parameters: the centre
// (3), a rotation (3), each arm's bend vector (tip angle × bend direction, 2 per arm), each arm's bend start s₀ (the
// arc's straight part, 1 per arm) and the two grey levels. var θ_q ≥ g_qᵀ F⁺ g_q with g_q = ∂θ_q/∂params through
// synth::true_bend_angles_deg on the fit range. Returned twice: with s₀ unknown (all 26: what a fit that does not
// know where each arc starts can reach) and with s₀ known (F without the 6 start rows and columns, the 2026-12-18
// bound). Both know the blur σ_psf (the scan's edge width is measured to ±0.2 %, bench/RESULTS.md) and are floors for
// unbiased estimators only. F⁺ is the pseudo-inverse on the parameters that move the image: a straight arm's s₀
// does not (its column is zero and its θ's do not depend on it), so it is left out. s₀ < step: a forward difference.
struct BendBound {
  std::array<double, 12> start_unknown_deg{}, start_known_deg{};
  std::array<double, 12> fit_voxels_deg{};  // s₀ unknown, only the voxels the fit sees (largest arm projection ≥ from)
};

BendBound bend_crlb_deg(const Render& R, double noise_sigma) {
  const ct::FitRange range = ct::arm_fit_range(R.shape, {});
  ct::synth::Scene sc;
  sc.shapes = {R.shape};
  const double vox = 0.3;
  const index_t n = R.grey.nx();
  sc.volume.shape = {n, n, n};
  sc.volume.voxel_mm = vox;
  constexpr int kP = 26, kStart = 18, kLevels = 24;
  using Vec = Eigen::Matrix<double, kP, 1>;
  std::vector<ct::synth::ArmBend> base = R.p.bends;
  if (base.empty()) base.resize(6);
  auto apply = [&](const Vec& dp, ct::synth::SceneParticle& q, ct::synth::RenderParams& rp) {
    q = R.p;
    q.centre_mm += dp.head<3>() * vox;
    const Eigen::Vector3d w = dp.segment<3>(3) / 180.0 * M_PI;
    q.R = Eigen::AngleAxisd(w.norm(), w.norm() > 0 ? Eigen::Vector3d(w.normalized()) : Eigen::Vector3d::UnitX())
              .toRotationMatrix() * q.R;
    q.bends = base;
    for (int a = 0; a < 6; ++a) {
      ct::synth::ArmBend& b = q.bends[std::size_t(a)];
      const Eigen::Vector3d arm = R.shape.arms[std::size_t(a)].normalized();
      const Eigen::Vector3d e1 = arm.unitOrthogonal(), e2 = arm.cross(e1);
      Eigen::Vector3d v = b.tip_angle_deg * b.bend_dir_body;
      if (v.squaredNorm() > 0) v -= v.dot(arm) * arm;
      v += dp[6 + 2 * a] * e1 + dp[7 + 2 * a] * e2;
      b.tip_angle_deg = v.norm();
      b.bend_dir_body = v.norm() > 0 ? Eigen::Vector3d(v.normalized()) : e1;
      b.start_mm += dp[kStart + a] * vox;
    }
    rp = R.rp;
    rp.noise_sigma = 0;
    rp.background_level += dp[kLevels];
    rp.particle_level += dp[kLevels + 1];
  };
  double step[kP];
  for (int k = 0; k < kP; ++k) step[k] = k < 6 ? 0.02 : k < kStart ? 0.1 : k < kLevels ? 0.1 : 20;
  std::vector<std::vector<float>> J(kP);
  Eigen::Matrix<double, 12, kP> G = Eigen::Matrix<double, 12, kP>::Zero();
  std::vector<bool> moves(kP, true);
  for (int k = kStart; k < kLevels; ++k) moves[std::size_t(k)] = base[std::size_t(k - kStart)].tip_angle_deg != 0;
  for (int k = 0; k < kP; ++k) {
    if (!moves[std::size_t(k)]) continue;
    // s₀ near 0: forward difference (s₀ < 0 is not a shape)
    const bool forward = k >= kStart && k < kLevels && base[std::size_t(k - kStart)].start_mm < step[k] * vox;
    std::array<ct::Volume<float>, 2> img;
    std::array<std::array<double, 12>, 2> th{};
    for (int sgn = 0; sgn < 2; ++sgn) {
      Vec dp = Vec::Zero();
      dp[k] = sgn ? step[k] : forward ? 0.0 : -step[k];
      ct::synth::SceneParticle q;
      ct::synth::RenderParams rp;
      apply(dp, q, rp);
      sc.particles = {q};
      img[std::size_t(sgn)] = ct::synth::render_slab_f32(sc, rp, 0, n);
      th[std::size_t(sgn)] = ct::synth::true_bend_angles_deg(R.shape, q.bends, range.from_mm, range.to_mm, 4000);
    }
    const double h = forward ? step[k] : 2 * step[k];
    const std::size_t m = std::size_t(img[0].size());
    J[std::size_t(k)].resize(m);
    for (std::size_t v = 0; v < m; ++v) J[std::size_t(k)][v] = float((img[1].data()[v] - img[0].data()[v]) / h);
    for (int q = 0; q < 12; ++q) G(q, k) = (th[1][std::size_t(q)] - th[0][std::size_t(q)]) / h;
  }
  // the voxels the fit takes: the largest projection on an arm's pose direction ≥ the fit range's start
  std::vector<char> seen(J[0].size(), 0);
  for (index_t i = 0, v = 0; i < n; ++i)
    for (index_t j = 0; j < n; ++j)
      for (index_t k = 0; k < n; ++k, ++v) {
        const Eigen::Vector3d x = Eigen::Vector3d(double(k), double(j), double(i)) * vox - R.p.centre_mm;
        double t = -1e300;
        for (const Eigen::Vector3d& a : R.shape.arms) t = std::max(t, x.dot(R.p.R * a.normalized()));
        seen[std::size_t(v)] = t >= range.from_mm;
      }
  Eigen::Matrix<double, kP, kP> F = Eigen::Matrix<double, kP, kP>::Zero(), Fseen = F;
  for (int a = 0; a < kP; ++a)
    for (int b = a; b < kP; ++b) {
      if (!moves[std::size_t(a)] || !moves[std::size_t(b)]) continue;
      double s = 0, s_seen = 0;
      for (std::size_t v = 0; v < J[std::size_t(a)].size(); ++v) {
        const double p = double(J[std::size_t(a)][v]) * double(J[std::size_t(b)][v]);
        s += p;
        if (seen[v]) s_seen += p;
      }
      F(a, b) = F(b, a) = s / (noise_sigma * noise_sigma);
      Fseen(a, b) = Fseen(b, a) = s_seen / (noise_sigma * noise_sigma);
    }
  // g F⁺ gᵀ over the parameters kept[], F scaled to unit diagonal first (Jacobi) for its conditioning
  auto bound = [&](const std::vector<int>& kept, const Eigen::Matrix<double, kP, kP>& F) {
    const int m = int(kept.size());
    Eigen::MatrixXd Fk(m, m), Gk(12, m);
    for (int i = 0; i < m; ++i) {
      Gk.col(i) = G.col(kept[std::size_t(i)]);
      for (int j = 0; j < m; ++j) Fk(i, j) = F(kept[std::size_t(i)], kept[std::size_t(j)]);
    }
    const Eigen::VectorXd s = Fk.diagonal().cwiseSqrt().cwiseInverse();
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(s.asDiagonal() * Fk * s.asDiagonal());
    const double floor = 1e-12 * es.eigenvalues().maxCoeff();
    Eigen::VectorXd inv = es.eigenvalues();
    for (int i = 0; i < m; ++i) inv[i] = inv[i] > floor ? 1.0 / inv[i] : 0.0;
    const Eigen::MatrixXd C = s.asDiagonal() * es.eigenvectors() * inv.asDiagonal() *
                              es.eigenvectors().transpose() * s.asDiagonal();
    std::array<double, 12> sd{};
    for (int q = 0; q < 12; ++q)
      sd[std::size_t(q)] = std::sqrt(std::max(0.0, (Gk.row(q) * C * Gk.row(q).transpose()).value()));
    return sd;
  };
  std::vector<int> all, known;
  for (int k = 0; k < kP; ++k) {
    if (!moves[std::size_t(k)]) continue;
    all.push_back(k);
    if (k < kStart || k >= kLevels) known.push_back(k);
  }
  return {bound(all, F), bound(known, F), bound(all, Fseen)};
}

// The q-quantile of |e| pooled over angles with e_k ~ N(0, s_k²) (equal weights): solves mean_k erf(x / (s_k √2)) = q
// by bisection. Exact, where 200 draws per angle were before.
double pooled_abs_normal_quantile(const std::vector<double>& s, double q) {
  double hi = 0;
  for (double v : s) hi = std::max(hi, v);
  if (s.empty() || !(hi > 0)) return 0;
  hi *= 10;
  double lo = 0;
  for (int it = 0; it < 200; ++it) {
    const double x = 0.5 * (lo + hi);
    double c = 0;
    for (double v : s) c += v > 0 ? std::erf(x / (v * std::sqrt(2.0))) : 1.0;
    (c / double(s.size()) < q ? lo : hi) = x;
  }
  return 0.5 * (lo + hi);
}

struct Case {
  double alpha, d, bend, noise;
};
const Case kCases[] = {{3.3, 10, 0, 0.1}, {3.3, 10, 8, 0.1}, {6.7, 10, 8, 0.1}, {10, 10, 8, 0.1},
                        {6.7, 10, 8, 0.0}, {3.3, 20, 8, 0.1}, {3.3, 10, 8, 0.0}, {3.3, 10, 2, 0.1}, {3.3, 10, 4, 0.1},
                        {3.3, 10, 8, 0.03}, {10, 10, 8, 0.03}, {3.3, 37, 8, 0.1}, {6.7, 20, 8, 0.1}};

// --mc K: one render of case ci (seed 1000) under K noise draws: each angle's bias (mean error) and spread (SD) of the
// fit against its bound, for the defaults and the curved model with s₀ held at 0 or free — what separates a fit's
// inefficiency (SD above the bound) from its model error (bias).
int monte_carlo(int K, int ci) {
  const Case& c = kCases[ci];
  if (!(c.noise > 0)) {
    std::fprintf(stderr, "bench_arm_cylinders: --mc needs a case with noise (case %d is noise-free)\n", ci);
    return 2;
  }
  const Render R0 = render(c.alpha, c.d, c.bend, c.noise, 1000);
  const BendBound bb = bend_crlb_deg(R0, R0.rp.noise_sigma);
  struct Setting {
    const char* label;
    ct::CylinderFitOptions o;
  };
  std::vector<Setting> settings(5);
  settings[3].label = "rigid roots";
  settings[3].o.rigid_roots = true;
  settings[4].label = "rigid roots, always curved, s₀ free";
  settings[4].o.rigid_roots = true;
  settings[4].o.curvature_chi2 = 0;
  settings[4].o.bend_start_chi2 = 0;
  settings[4].o.bend_start_min_range_d = 0;
  settings[0].label = "defaults";
  settings[1].label = "always curved, s₀ = 0";
  settings[1].o.curvature_chi2 = 0;
  settings[1].o.bend_start_chi2 = std::numeric_limits<double>::infinity();
  settings[2].label = "always curved, s₀ free";
  settings[2].o.curvature_chi2 = 0;
  settings[2].o.bend_start_chi2 = 0;
  settings[2].o.bend_start_min_range_d = 0;
  std::vector<std::vector<std::array<double, 12>>> err(settings.size());
  for (int m = 0; m < K; ++m) {
    const Render R = render(c.alpha, c.d, c.bend, c.noise, 1000, 5000 + std::uint64_t(m));
    for (std::size_t si = 0; si < settings.size(); ++si) {
      const ct::BendResult b =
          ct::fit_arm_cylinders(R.grey.view(), {}, R.centre_vox, R.p.R, R.shape, ct::Spacing::isotropic(0.3),
                                R.rp.background_level, R.rp.particle_level, {}, settings[si].o);
      const auto truth = ct::synth::true_bend_angles_deg(R.shape, R.p.bends, b.fit_from_mm, b.fit_to_mm, 4000);
      std::array<double, 12> e{};
      for (int k = 0; k < 12; ++k) e[std::size_t(k)] = b.bend_deg[k] - truth[std::size_t(k)];
      err[si].push_back(e);
    }
  }
  std::printf("## Monte Carlo: α = %.1f, d = %.0f, bend ±%.0f°, noise %.0f %%, one render under %d noise draws\n\n",
              c.alpha, c.d, c.bend, 100 * c.noise, K);
  std::printf("| setting | median |bias| | median SD | median SD ÷ bound (s₀ unknown) | median SD ÷ bound (s₀ known) |\n");
  std::printf("|---|---|---|---|---|\n");
  for (std::size_t si = 0; si < settings.size(); ++si) {
    std::vector<double> bias, sd, r_unknown, r_known;
    for (std::size_t q = 0; q < 12; ++q) {
      double m1 = 0, m2 = 0;
      for (const auto& e : err[si]) m1 += e[q];
      m1 /= K;
      for (const auto& e : err[si]) m2 += (e[q] - m1) * (e[q] - m1);
      const double v = std::sqrt(m2 / std::max(1, K - 1));
      bias.push_back(std::abs(m1));
      sd.push_back(v);
      r_unknown.push_back(v / bb.start_unknown_deg[q]);
      r_known.push_back(v / bb.start_known_deg[q]);
    }
    std::printf("| %s | %.3f° | %.3f° | ×%.2f | ×%.2f |\n", settings[si].label, quantile(bias, 0.5), quantile(sd, 0.5),
                quantile(r_unknown, 0.5), quantile(r_known, 0.5));
  }
  return 0;
}

std::string fmt_bend(double b) {
  char s[32];
  std::snprintf(s, sizeof s, "bent ±%.0f°", b);
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  int n = 8, only = -1;
  double max_ratio = 0;
  int mc = 0;
  for (int i = 1; i < argc; i += 2) {
    const bool known = !std::strcmp(argv[i], "--n") || !std::strcmp(argv[i], "--case") ||
                       !std::strcmp(argv[i], "--max-ratio") || !std::strcmp(argv[i], "--mc");
    if (!known || i + 1 >= argc) {
      std::fprintf(stderr, "bench_arm_cylinders: %s %s\n", argv[i], known ? "needs a value" : "is not an option");
      return 2;
    }
    if (!std::strcmp(argv[i], "--n")) n = std::atoi(argv[i + 1]);
    if (!std::strcmp(argv[i], "--case")) only = std::atoi(argv[i + 1]);
    if (!std::strcmp(argv[i], "--max-ratio")) max_ratio = std::atof(argv[i + 1]);
    if (!std::strcmp(argv[i], "--mc")) mc = std::atoi(argv[i + 1]);
  }
  if (only >= int(std::size(kCases))) {
    std::fprintf(stderr, "bench_arm_cylinders: --case %d: the list has %d cases\n", only, int(std::size(kCases)));
    return 2;
  }
  if (n < 1) {
    std::fprintf(stderr, "bench_arm_cylinders: --n must be ≥ 1\n");
    return 2;
  }
  std::printf("## fit_arm_cylinders: error against run time (%d particles = %d angles per row, true pose, blur σ = 1)\n\n",
              n, 12 * n);
  struct Summary {
    double alpha, d, bend, noise, fit_med, fit_p95, bound_med, bound_p95, known_med, known_p95;
  };
  std::vector<Summary> summary;
  if (mc > 0) return monte_carlo(mc, only < 0 ? 1 : only);

  for (int ci = 0; ci < int(std::size(kCases)); ++ci) {
    if (only >= 0 && ci != only) continue;
    const Case& c = kCases[ci];
    std::printf("\n### α = %.1f, d = %.0f voxels, arms %s, noise %.0f %%\n\n", c.alpha, c.d,
                c.bend > 0 ? fmt_bend(c.bend).c_str() : "straight", 100 * c.noise);
    std::printf("| method | |θ error| median / p95 / max | ms per particle |\n|---|---|---|\n");
    std::vector<Render> R;
    for (int i = 0; i < n; ++i) R.push_back(render(c.alpha, c.d, c.bend, c.noise, 1000 + std::uint64_t(i)));
    Row grey;
    for (const Render& r : R) add(grey, r, nullptr);
    print("grey points + line fits (fit_arms)", grey);
    struct Setting {
      const char* label;
      ct::CylinderFitOptions o;
      double pose_error_deg = 0;
    };
    std::vector<Setting> settings;
    auto with = [](auto f) {
      ct::CylinderFitOptions o;
      f(o);
      return o;
    };
    settings.push_back({"cylinders, defaults (10000 voxels/arm, 1 sweep, Wald tests of k and s₀)", {}});
    settings.push_back({"cylinders, 2000 voxels/arm", with([](auto& o) { o.max_voxels_per_arm = 2000; })});
    settings.push_back({"cylinders, 2 sweeps", with([](auto& o) { o.sweeps = 2; })});
    settings.push_back({"cylinders, always curved", with([](auto& o) { o.curvature_chi2 = 0; })});
    settings.push_back({"cylinders, always straight",
                        with([](auto& o) { o.curvature_chi2 = std::numeric_limits<double>::infinity(); })});
    settings.push_back({"cylinders, no curvature term", with([](auto& o) { o.curvature_correction = false; })});
    settings.push_back({"cylinders, bend start held at the centre (s₀ = 0, the parabola of 2026-12-15)",
                        with([](auto& o) { o.bend_start_chi2 = std::numeric_limits<double>::infinity(); })});
    settings.push_back({"cylinders, bend start always free", with([](auto& o) { o.bend_start_chi2 = 0; })});
    settings.push_back({"cylinders, rigid roots (each arm leaves along the body's axis)",
                        with([](auto& o) { o.rigid_roots = true; })});
    settings.push_back({"cylinders, defaults, pose 0.1° off", {}, 0.1});
    settings.push_back({"cylinders, rigid roots, pose 0.1° off", with([](auto& o) { o.rigid_roots = true; }), 0.1});
    settings.push_back({"cylinders, rigid roots, 2 sweeps, pose 0.1° off", with([](auto& o) {
                          o.rigid_roots = true;
                          o.sweeps = 2;
                        }), 0.1});
    Row defaults;
    for (const Setting& s : settings) {
      Row row;
      for (const Render& r : R) add(row, r, &s.o, s.pose_error_deg);
      print(s.label, row);
      if (&s == &settings.front()) defaults = row;
    }
    if (c.noise > 0) {  // the floors: |N(0, s_q²)| pooled over the angles, quantiles exact
      std::vector<double> unknown, known, seen;
      const double t0 = now_s();
      for (const Render& r : R) {
        const BendBound bb = bend_crlb_deg(r, r.rp.noise_sigma);
        unknown.insert(unknown.end(), bb.start_unknown_deg.begin(), bb.start_unknown_deg.end());
        known.insert(known.end(), bb.start_known_deg.begin(), bb.start_known_deg.end());
        seen.insert(seen.end(), bb.fit_voxels_deg.begin(), bb.fit_voxels_deg.end());
      }
      const double ms = 1e3 * (now_s() - t0) / double(R.size());
      Summary s{c.alpha, c.d, c.bend, c.noise, quantile(defaults.err, 0.5), quantile(defaults.err, 0.95),
                pooled_abs_normal_quantile(unknown, 0.5), pooled_abs_normal_quantile(unknown, 0.95),
                pooled_abs_normal_quantile(known, 0.5), pooled_abs_normal_quantile(known, 0.95)};
      std::printf("| Cramér–Rao bound, s₀ unknown (unbiased, blur known; time = its computation) | %.3f° / %.3f° / — | %.1f |\n",
                  s.bound_med, s.bound_p95, ms);
      std::printf("| Cramér–Rao bound, s₀ known | %.3f° / %.3f° / — | |\n", s.known_med, s.known_p95);
      std::printf("| Cramér–Rao bound, s₀ unknown, the fit's voxels only (largest arm projection ≥ d/2) | %.3f° / %.3f° / — | |\n",
                  pooled_abs_normal_quantile(seen, 0.5), pooled_abs_normal_quantile(seen, 0.95));
      std::printf("| defaults ÷ bound (s₀ unknown) | ×%.2f / ×%.2f | |\n", s.fit_med / s.bound_med,
                  s.fit_p95 / s.bound_p95);
      summary.push_back(s);
    }
  }
  if (!summary.empty()) {
    std::printf("\n## The defaults against the bound (s₀ unknown), median and p95 of |θ error| over each row's angles\n\n");
    std::printf("| α | d (vox) | bend | noise | fit median / p95 | bound median / p95 | fit ÷ bound | bound, s₀ known |\n");
    std::printf("|---|---|---|---|---|---|---|---|\n");
  }
  bool over = false;
  int checked_rows = 0;
  for (const Summary& s : summary) {
    const double rm = s.fit_med / s.bound_med, rp = s.fit_p95 / s.bound_p95;
    // the target covers bent arms (a straight arm's bound depends on a start it does not have)
    const bool checked = s.bend > 0 && max_ratio > 0;
    const bool fail = checked && !(rm <= max_ratio && rp <= max_ratio);  // NaN fails
    checked_rows += checked;
    over = over || fail;
    std::printf("| %.1f | %.0f | %s | %.0f %% | %.3f° / %.3f° | %.3f° / %.3f° | ×%.2f / ×%.2f%s | %.3f° / %.3f° |\n",
                s.alpha, s.d, s.bend > 0 ? fmt_bend(s.bend).c_str() : "straight", 100 * s.noise, s.fit_med, s.fit_p95,
                s.bound_med, s.bound_p95, rm, rp, fail ? " **over**" : "", s.known_med, s.known_p95);
  }
  if (over) {
    std::fprintf(stderr, "bench_arm_cylinders: the defaults exceed %.2f × the bound on a bent row (marked **over**)\n",
                 max_ratio);
    return 1;
  }
  if (max_ratio > 0 && checked_rows == 0) {
    std::fprintf(stderr, "bench_arm_cylinders: --max-ratio checked nothing (no bent row with noise ran)\n");
    return 1;
  }
  return 0;
}
