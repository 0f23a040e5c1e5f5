// Benchmark of ct::fit_arms (arm line fits and bend angles) against the synthetic truth: bend-angle error (median,
// 95th percentile, max over particles × 12 pairs) against the points fitted (skeleton, skeleton with preserve_thin,
// eroded core), the fit range (junction radius, tip end), the bin width, and the image (blur, noise, d, α), with the
// time per particle of each stage. Each particle: one hexapod at a random pose (random centre within a voxel),
// arms bent at random (tip angle uniform in ±max_bend, random bend direction, start uniform in [0, h/2]),
// rendered alone (synth::render_slab: blur, Gaussian noise as a fraction of the contrast), Otsu, erosion by d/3
// (ct::erode), skeleton (ct::skeletonize), then fit_arms with the TRUE pose; truth: synth::true_bend_angles_deg
// on the fit range used.
//
//   bench_arms                               the default sweep (α = 3.3, 6.7, 10; d = 10; 10 particles each)
//   bench_arms --alpha 10 --d 10 --n 20 --blur 1 --noise 0.1 --max-bend 8 --seed 1
//   bench_arms --sweep range|bin|image|all   which table(s)
#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "bench_common.hpp"
#include "ct/arms.hpp"
#include "ct/distance.hpp"
#include "ct/skeleton.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/truth.hpp"
#include "ct/threshold.hpp"

using ct::index_t;

namespace {

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

struct Config {
  double alpha = 10, d_vox = 10, blur = 1, noise = 0.1, max_bend = 8;
  double pose_deg = 0, pose_vox = 0;  // error put on the pose given to fit_arms (random axis / direction)
  int n = 10;
  std::uint64_t seed = 1;
};

struct Particle {
  ct::StarShape shape;
  std::vector<ct::synth::ArmBend> bends;
  Eigen::Vector3d centre_vox;
  Eigen::Matrix3d R;
  Eigen::Vector3d centre_fit;
  Eigen::Matrix3d R_fit;
  ct::Spacing spacing;
  std::vector<Eigen::Vector3d> core, skel, skel_thin, mask, grey;
  std::vector<double> grey_w, sparse_w;
  std::vector<Eigen::Vector3d> sparse;
  double t_render = 0, t_threshold_erode = 0, t_skel = 0, t_grey = 0, t_sparse = 0;
};

Particle make_particle(const Config& c, std::uint64_t seed) {
  const double vox = 0.3;
  Particle P;
  P.shape = ct::StarShape::hexapod(c.d_vox * vox, c.alpha * c.d_vox * vox);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> nd;
  std::uniform_real_distribution<double> u(0, 1);
  P.R = Eigen::Quaterniond(nd(rng), nd(rng), nd(rng), nd(rng)).normalized().toRotationMatrix();
  const double h = P.shape.arm_half_length_mm();
  for (int a = 0; a < 6; ++a) {
    ct::synth::ArmBend b;
    b.tip_angle_deg = c.max_bend * (2 * u(rng) - 1);
    const Eigen::Vector3d arm = P.shape.arms[static_cast<std::size_t>(a)];
    Eigen::Vector3d r(nd(rng), nd(rng), nd(rng));
    b.bend_dir_body = (r - r.dot(arm) * arm).normalized();
    b.start_mm = 0.5 * h * u(rng);
    P.bends.push_back(b);
  }
  ct::synth::Scene s;
  s.shapes = {P.shape};
  const index_t n = static_cast<index_t>(std::ceil(ct::bounding_radius_mm(P.shape) * 2 / vox)) + 10;
  s.volume.shape = {n, n, n};
  s.volume.voxel_mm = vox;
  s.volume.origin_mm = Eigen::Vector3d::Zero();
  ct::synth::SceneParticle sp;
  sp.R = P.R;
  sp.bends = P.bends;
  sp.centre_mm = Eigen::Vector3d::Constant(0.5 * double(n - 1) * vox) +
                 Eigen::Vector3d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5) * vox;
  s.particles = {sp};
  P.centre_vox = s.volume.to_vox(sp.centre_mm);
  {  // the pose handed to fit_arms: the truth, off by pose_deg about a random axis and pose_vox in a random direction
    const Eigen::Vector3d ax = Eigen::Vector3d(nd(rng), nd(rng), nd(rng)).normalized();
    const Eigen::Vector3d dc = Eigen::Vector3d(nd(rng), nd(rng), nd(rng)).normalized();
    P.R_fit = Eigen::AngleAxisd(c.pose_deg * std::numbers::pi / 180, ax).toRotationMatrix() * P.R;
    P.centre_fit = P.centre_vox + c.pose_vox * dc;
  }
  P.spacing = ct::Spacing::isotropic(vox);
  ct::synth::RenderParams rp;
  rp.blur_sigma_vox = c.blur;
  rp.noise_sigma = c.noise * (rp.particle_level - rp.background_level);
  rp.seed = seed;
  double t0 = now_s();
  const auto vol = ct::synth::render_slab(s, rp, 0, n);
  double t1 = now_s();
  const std::uint16_t thr = ct::otsu_threshold(vol.view());
  const ct::Mask mask = ct::binarize(vol.view(), thr);
  ct::Mask core = ct::erode(mask, ct::Radius::vox(c.d_vox / 3.0));
  core.set_spacing(P.spacing);
  double t2 = now_s();
  const ct::Mask sk = ct::skeletonize(core);
  double t3 = now_s();
  const ct::Mask skt = ct::skeletonize(core, {.preserve_thin = true});
  P.t_render = t1 - t0;
  P.t_threshold_erode = t2 - t1;
  P.t_skel = t3 - t2;
  P.core = ct::mask_points_vox(core);
  {  // the binarized particle's voxels within d/3 + 2 of the core (the "mask" points)
    ct::Mask notcore(core.shape());
    for (index_t q = 0; q < core.size(); ++q) notcore[q] = !core[q];
    const auto dist = ct::distance_transform(notcore, ct::Spacing{});
    const double lim = c.d_vox / 3.0 + 2.0;
    for (index_t i = 0; i < n; ++i)
      for (index_t j = 0; j < n; ++j)
        for (index_t k = 0; k < n; ++k)
          if (dist(i, j, k) <= lim && mask(i, j, k)) P.mask.emplace_back(double(k), double(j), double(i));
  }
  const double t4 = now_s();
  ct::WeightedPoints g = ct::particle_grey_points(vol.view(), core.view(), c.d_vox / 3.0 + 2.0);
  P.t_grey = now_s() - t4;
  P.skel = ct::mask_points_vox(sk);
  P.skel_thin = ct::mask_points_vox(skt);
  const double t5 = now_s();
  ct::WeightedPoints g2 =
      ct::arm_grey_points(vol.view(), P.core, P.centre_fit, P.R_fit, P.shape, P.spacing, c.d_vox / 2 + 2.0);
  P.t_sparse = now_s() - t5;
  P.sparse = std::move(g2.points_vox);
  P.sparse_w = std::move(g2.weights);
  P.grey = std::move(g.points_vox);
  P.grey_w = std::move(g.weights);
  return P;
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const double x = q * double(v.size() - 1);
  const std::size_t i = static_cast<std::size_t>(x);
  return i + 1 < v.size() ? v[i] + (x - double(i)) * (v[i + 1] - v[i]) : v[i];
}

struct Stats {
  double med, p95, max, within2s, t_fit_ms;
  int unfitted;
};

Stats evaluate(const std::vector<Particle>& ps, int source, const ct::ArmOptions& o) {
  std::vector<double> err;
  int ok2 = 0, unf = 0;
  double tfit = 0;
  for (const auto& P : ps) {
    const auto& pts = source == 0   ? P.core
                      : source == 1 ? P.skel
                      : source == 2 ? P.skel_thin
                      : source == 3 ? P.mask
                      : source == 4 ? P.grey
                                    : P.sparse;
    const double t0 = now_s();
    const ct::BendResult r = ct::fit_arms(pts, P.centre_fit, P.R_fit, P.shape, P.spacing, o,
                                          source == 4   ? std::span<const double>(P.grey_w)
                                          : source == 5 ? std::span<const double>(P.sparse_w)
                                                        : std::span<const double>());
    tfit += now_s() - t0;
    const auto tr = ct::synth::true_bend_angles_deg(P.shape, P.bends, r.fit_from_mm, r.fit_to_mm, 4000);
    for (int k = 0; k < 12; ++k) {
      const double e = std::abs(r.bend_deg[k] - tr[k]);
      err.push_back(e);
      ok2 += e <= 2 * r.bend_sigma_deg[k];
    }
    for (const auto& a : r.arms) unf += !a.ok;
  }
  return {quantile(err, 0.5),
          quantile(err, 0.95),
          quantile(err, 1.0),
          double(ok2) / double(err.size()),
          1e3 * tfit / double(ps.size()),
          unf};
}

const char* kSource[] = {"core", "skeleton", "skeleton(thin)", "mask", "grey", "grey (sparse)"};
constexpr int kSources = 6;

void row(const char* label, const Stats& s) {
  std::printf("| %-34s | %6.3f | %6.3f | %6.3f | %5.2f | %3d | %6.2f |\n", label, s.med, s.p95, s.max, s.within2s,
              s.unfitted, s.t_fit_ms);
}
void header(const char* first) {
  std::printf("| %-34s | median° | p95° | max° | ≤2σ | unfit | fit ms |\n|---|---|---|---|---|---|---|\n", first);
}

std::vector<Particle> make_set(const Config& c) {
  std::vector<Particle> ps;
  double tr = 0, te = 0, ts = 0, tg = 0, tsp = 0;
  for (int i = 0; i < c.n; ++i) {
    ps.push_back(make_particle(c, c.seed * 1000 + std::uint64_t(i)));
    tr += ps.back().t_render;
    te += ps.back().t_threshold_erode;
    ts += ps.back().t_skel;
    tg += ps.back().t_grey;
    tsp += ps.back().t_sparse;
  }
  std::printf(
      "\nα = %.1f, d = %.0f vox, L = %.0f vox, blur σ = %.2f vox, noise %.0f %% of contrast, bends ±%.0f°, %d "
      "particles (seed %llu), pose off by %.2f° and %.2f vox; per particle: render %.0f ms, Otsu+erode %.0f ms, "
      "skeleton %.0f ms, grey points %.0f ms (sparse %.1f ms) (crop %lld³)\n",
      c.alpha, c.d_vox, c.alpha * c.d_vox, c.blur, 100 * c.noise, c.max_bend, c.n, (unsigned long long)c.seed,
      c.pose_deg, c.pose_vox, 1e3 * tr / c.n, 1e3 * te / c.n, 1e3 * ts / c.n, 1e3 * tg / c.n, 1e3 * tsp / c.n,
      (long long)(std::ceil(c.alpha * c.d_vox) + 10));
  return ps;
}

void sweep_range(const std::vector<Particle>& ps) {
  header("points, fit range (× d from, × h to)");
  for (int src = 0; src < kSources; ++src)
    for (double from : {0.5, 0.75, 1.0})
      for (double to : {1.0, 0.9}) {
        ct::ArmOptions o;
        o.fit_from_d = from;
        o.fit_to_h = to;
        char lab[80];
        std::snprintf(lab, sizeof lab, "%s, %.2f d .. %.2f h", kSource[src], from, to);
        row(lab, evaluate(ps, src, o));
      }
}

void sweep_bin(const std::vector<Particle>& ps) {
  header("points, bin (vox), trimming");
  for (int src = 0; src < kSources; ++src)
    for (double bin : {0.0, 0.5, 1.0, 2.0})
      for (int trim : {0, 2}) {
        ct::ArmOptions o;
        o.bin_vox = bin;
        o.trim_iterations = trim;
        char lab[80];
        std::snprintf(lab, sizeof lab, "%s, bin %.1f, trim %d", kSource[src], bin, trim);
        row(lab, evaluate(ps, src, o));
      }
}

}  // namespace

int main(int argc, char** argv) {
  Config c;
  std::string sweep = "default";
  std::vector<double> alphas;
  for (int a = 1; a < argc; ++a) {
    const std::string s = argv[a];
    auto next = [&]() -> double {
      if (a + 1 >= argc) throw ct::ParameterError(s + " needs a value");
      return std::atof(argv[++a]);
    };
    if (s == "--alpha")
      alphas.push_back(next());
    else if (s == "--d")
      c.d_vox = next();
    else if (s == "--n")
      c.n = int(next());
    else if (s == "--blur")
      c.blur = next();
    else if (s == "--noise")
      c.noise = next();
    else if (s == "--max-bend")
      c.max_bend = next();
    else if (s == "--pose-deg")
      c.pose_deg = next();
    else if (s == "--pose-vox")
      c.pose_vox = next();
    else if (s == "--seed")
      c.seed = std::uint64_t(next());
    else if (s == "--sweep") {
      if (a + 1 >= argc) throw ct::ParameterError("--sweep needs a value");
      sweep = argv[++a];
    } else
      throw ct::ParameterError("unknown option " + s);
  }
  if (alphas.empty()) alphas = {3.3, 6.7, 10};
  for (double al : alphas) {
    c.alpha = al;
    const auto ps = make_set(c);
    if (sweep == "range" || sweep == "all") sweep_range(ps);
    if (sweep == "bin" || sweep == "all") sweep_bin(ps);
    if (sweep == "default") {
      header("points (default options)");
      for (int src = 0; src < kSources; ++src) row(kSource[src], evaluate(ps, src, {}));
    }
  }
  std::printf("\npeak RSS %.0f MB\n", ct::bench::peak_rss_bytes() / 1e6);
  return 0;
}
