// Error against run time of ct::fit_arm_cylinders (each arm's blurred cylinder fitted to the grey image): bend-angle
// error (median, 95th percentile, max over particles × 12 pairs) and wall time per particle against the settings
// (voxels per arm, sweeps, the curvature test), the shape (α, d) and the image (noise), next to the grey-point line
// fits (ct::particle_grey_points + ct::fit_arms) on the same renders. Each particle: one hexapod at a random pose and
// sub-voxel centre, arms straight or bent at random (tip angle uniform in ±max_bend, random direction, straight part
// uniform in [0, h/2]), rendered alone (synth::render_slab, blur σ = 1 voxel), fitted with the TRUE pose; truth:
// synth::true_bend_angles_deg on the fit range used. Prints markdown tables (bench/results/arm_cylinders.md).
//
//   bench_arm_cylinders            the default tables (about a minute on 2 cores)
//   bench_arm_cylinders --n 6      particles per row
//   bench_arm_cylinders --case K   only the K-th case of the list in main (0-based)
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

Render render(double alpha, double d_vox, double max_bend, double noise, std::uint64_t seed) {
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
  rp.seed = seed;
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
void add(Row& row, const Render& R, const ct::CylinderFitOptions* o) {
  const ct::Spacing sp = ct::Spacing::isotropic(0.3);
  const double t0 = now_s();
  ct::BendResult b;
  if (o) {
    b = ct::fit_arm_cylinders(R.grey.view(), {}, R.centre_vox, R.p.R, R.shape, sp, R.rp.background_level,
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

// The Cramér–Rao bound of the 12 bend angles for this render: Fisher information F = JᵀJ / σ_n² of the noise-free
// float render (render_slab_f32, the same blur and coverage) over 20 parameters — the centre (3), a rotation (3),
// each arm's bend vector (tip angle × bend direction, 2 per arm, the arc's straight part `start_mm` KNOWN) and the two
// grey levels — by central differences; var θ_q ≥ g_qᵀ F⁻¹ g_q, g_q = ∂θ_q/∂params through synth::true_bend_angles_deg
// on the fit range. A floor for ANY unbiased estimator that knows even more than the fit does (s0, σ_psf): returned
// as 12 standard deviations (degrees).
std::array<double, 12> bend_crlb_deg(const Render& R, double noise_sigma) {
  const ct::FitRange range = ct::arm_fit_range(R.shape, {});
  ct::synth::Scene sc;
  sc.shapes = {R.shape};
  const double vox = 0.3;
  const index_t n = R.grey.nx();
  sc.volume.shape = {n, n, n};
  sc.volume.voxel_mm = vox;
  constexpr int kP = 20;
  // params → particle, levels
  auto apply = [&](const Eigen::Matrix<double, kP, 1>& dp, ct::synth::SceneParticle& q, ct::synth::RenderParams& rp) {
    q = R.p;
    q.centre_mm += dp.head<3>() * vox;
    const Eigen::Vector3d w = dp.segment<3>(3) / 180.0 * M_PI;
    q.R = Eigen::AngleAxisd(w.norm(), w.norm() > 0 ? Eigen::Vector3d(w.normalized()) : Eigen::Vector3d::UnitX())
              .toRotationMatrix() * q.R;
    if (q.bends.empty()) q.bends.resize(6);
    for (int a = 0; a < 6; ++a) {
      ct::synth::ArmBend& b = q.bends[std::size_t(a)];
      const Eigen::Vector3d arm = R.shape.arms[std::size_t(a)].normalized();
      const Eigen::Vector3d e1 = arm.unitOrthogonal(), e2 = arm.cross(e1);
      Eigen::Vector3d v = b.tip_angle_deg * b.bend_dir_body;
      if (v.squaredNorm() > 0) v -= v.dot(arm) * arm;
      v += dp[6 + 2 * a] * e1 + dp[7 + 2 * a] * e2;
      b.tip_angle_deg = v.norm();
      b.bend_dir_body = v.norm() > 0 ? Eigen::Vector3d(v.normalized()) : e1;
    }
    rp = R.rp;
    rp.noise_sigma = 0;
    rp.background_level += dp[18];
    rp.particle_level += dp[19];
  };
  const double step[kP] = {0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1,
                           0.1,  0.1,  0.1,  0.1,  0.1,  0.1,  20,  20};
  std::vector<std::vector<float>> J(kP);
  Eigen::Matrix<double, 12, kP> G = Eigen::Matrix<double, 12, kP>::Zero();
  for (int k = 0; k < kP; ++k) {
    std::array<ct::Volume<float>, 2> img;
    std::array<std::array<double, 12>, 2> th{};
    for (int sgn = 0; sgn < 2; ++sgn) {
      Eigen::Matrix<double, kP, 1> dp = Eigen::Matrix<double, kP, 1>::Zero();
      dp[k] = sgn ? step[k] : -step[k];
      ct::synth::SceneParticle q;
      ct::synth::RenderParams rp;
      apply(dp, q, rp);
      sc.particles = {q};
      img[std::size_t(sgn)] = ct::synth::render_slab_f32(sc, rp, 0, n);
      th[std::size_t(sgn)] = ct::synth::true_bend_angles_deg(R.shape, q.bends, range.from_mm, range.to_mm, 4000);
    }
    const std::size_t m = std::size_t(img[0].size());
    J[std::size_t(k)].resize(m);
    for (std::size_t v = 0; v < m; ++v)
      J[std::size_t(k)][v] = float((img[1].data()[v] - img[0].data()[v]) / (2 * step[k]));
    for (int q = 0; q < 12; ++q) G(q, k) = (th[1][std::size_t(q)] - th[0][std::size_t(q)]) / (2 * step[k]);
  }
  Eigen::Matrix<double, kP, kP> F = Eigen::Matrix<double, kP, kP>::Zero();
  for (int a = 0; a < kP; ++a)
    for (int b = a; b < kP; ++b) {
      double s = 0;
      for (std::size_t v = 0; v < J[0].size(); ++v) s += double(J[std::size_t(a)][v]) * double(J[std::size_t(b)][v]);
      F(a, b) = F(b, a) = s / (noise_sigma * noise_sigma);
    }
  const Eigen::Matrix<double, kP, kP> C = F.ldlt().solve(Eigen::Matrix<double, kP, kP>::Identity());
  std::array<double, 12> sd{};
  for (int q = 0; q < 12; ++q) sd[std::size_t(q)] = std::sqrt(std::max(0.0, (G.row(q) * C * G.row(q).transpose()).value()));
  return sd;
}

std::string fmt_bend(double b) {
  char s[32];
  std::snprintf(s, sizeof s, "bent ±%.0f°", b);
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  int n = 8, only = -1;
  for (int i = 1; i + 1 < argc; ++i) {
    if (!std::strcmp(argv[i], "--n")) n = std::atoi(argv[i + 1]);
    if (!std::strcmp(argv[i], "--case")) only = std::atoi(argv[i + 1]);
  }
  if (n < 1) {
    std::fprintf(stderr, "bench_arm_cylinders: --n must be ≥ 1\n");
    return 2;
  }
  std::printf("## fit_arm_cylinders: error against run time (%d particles = %d angles per row, true pose, blur σ = 1)\n\n",
              n, 12 * n);
  struct Case {
    double alpha, d, bend, noise;
  };
  const Case cases[] = {{3.3, 10, 0, 0.1}, {3.3, 10, 8, 0.1}, {6.7, 10, 8, 0.1}, {10, 10, 8, 0.1},
                        {6.7, 10, 8, 0.0}, {3.3, 20, 8, 0.1}, {3.3, 10, 8, 0.0}, {3.3, 10, 2, 0.1}, {3.3, 10, 4, 0.1}};
  for (int ci = 0; ci < int(std::size(cases)); ++ci) {
    if (only >= 0 && ci != only) continue;
    const Case& c = cases[ci];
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
    };
    std::vector<Setting> settings;
    auto with = [](auto f) {
      ct::CylinderFitOptions o;
      f(o);
      return o;
    };
    settings.push_back({"cylinders, defaults (10000 voxels/arm, 1 sweep, score + Wald test)", {}});
    settings.push_back({"cylinders, 2000 voxels/arm", with([](auto& o) { o.max_voxels_per_arm = 2000; })});
    settings.push_back({"cylinders, 2 sweeps", with([](auto& o) { o.sweeps = 2; })});
    settings.push_back({"cylinders, always curved", with([](auto& o) { o.curvature_chi2 = 0; })});
    settings.push_back({"cylinders, always straight",
                        with([](auto& o) { o.curvature_chi2 = std::numeric_limits<double>::infinity(); })});
    settings.push_back({"cylinders, no curvature term", with([](auto& o) { o.curvature_correction = false; })});
    for (const Setting& s : settings) {
      Row row;
      for (const Render& r : R) add(row, r, &s.o);
      print(s.label, row);
    }
    if (c.noise > 0) {  // the floor: |N(0, s_q²)| pooled over the angles, 200 draws each (fixed seed)
      Row row;
      std::mt19937_64 g(7);
      std::normal_distribution<double> nd;
      const double t0 = now_s();
      for (const Render& r : R) {
        const auto sd = bend_crlb_deg(r, r.rp.noise_sigma);
        for (int k = 0; k < 12; ++k)
          for (int m = 0; m < 200; ++m) row.err.push_back(std::abs(sd[std::size_t(k)] * nd(g)));
      }
      row.seconds = now_s() - t0;
      row.particles = int(R.size());
      print("Cramér–Rao bound (unbiased, s0 and blur known; time = its computation)", row);
    }
  }
  return 0;
}
