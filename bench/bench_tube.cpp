// Tube detection, tube masking and particle candidates: time and peak memory.
//   find_tube on a tube volume at the paper's slice size (a 1000²-pixel slice, tube 48/51 mm at 0.08 mm → inner
//   radius 600 voxels would not fit; 0.1 mm: 480 / 510 voxels) and on a volume without a tube, against one full
//   read of the same volume (what segment()'s pass costs anyway);
//   mask_tube on a binarized slab against the brute-force per-voxel radial test (the peer, same run, same result);
//   classify_components / find_candidates on a segmented random hexapod packing, per component;
//   split_component on two hexapods whose parallel arms overlap.
//   bench_tube [slices=48] [n=1024]
#include <omp.h>

#include <chrono>
#include <cstdio>
#include <ctime>
#include <random>

#include "bench_common.hpp"
#include "ct/candidates.hpp"
#include "ct/distance.hpp"
#include "ct/io/memory_reader.hpp"
#include "ct/label.hpp"
#include "ct/pipeline.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/scene.hpp"
#include "ct/threshold.hpp"
#include "ct/tube.hpp"

using namespace ct;
using Eigen::Vector3d;
using Clock = std::chrono::steady_clock;

namespace {

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// The machine is shared: the figures are process CPU seconds (all threads), the best of `reps`.
template <class F>
double best_of(int reps, F&& f) {
  double best = 1e300;
  for (int r = 0; r < reps; ++r) {
    const double c0 = ct::bench::cpu_seconds();
    f();
    best = std::min(best, ct::bench::cpu_seconds() - c0);
  }
  return best;
}

// A tube (axis tilted 1°, inner / outer radius) with a linear partial-volume ramp, blurred by nothing, noise σ 2000:
// background 6000, wall 34000; some bright blobs inside touching the wall.
Volume<std::uint16_t> tube_volume(index_t nz, index_t n, double r_in, double r_out, Vector3d& a, Vector3d& u) {
  a = Vector3d(0.5 * double(n - 1) + 3.3, 0.5 * double(n - 1) - 2.1, 0.0);
  u = Vector3d(std::sin(0.0175), 0.0, std::cos(0.0175));
  Volume<std::uint16_t> v({nz, n, n});
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> ang(0, 2 * M_PI);
  std::vector<Vector3d> blobs;
  for (int b = 0; b < 40; ++b) {
    const double t = ang(rng), z = ang(rng) / (2 * M_PI) * double(nz);
    blobs.push_back(a + z * u + (r_in - 12.0) * Vector3d(std::cos(t), std::sin(t), 0));
  }
#pragma omp parallel for schedule(static)
  for (index_t i = 0; i < nz; ++i) {
    std::mt19937_64 g(1000 + std::uint64_t(i));
    std::normal_distribution<double> noise(0, 2000);
    for (index_t j = 0; j < n; ++j)
      for (index_t k = 0; k < n; ++k) {
        const Vector3d d = Vector3d(double(k), double(j), double(i)) - a;
        const double rho = (d - d.dot(u) * u).norm();
        const double wall = std::clamp(std::min(rho - r_in, r_out - rho) + 0.5, 0.0, 1.0);
        double part = 0;
        if (rho > r_in - 26)
          for (const auto& c : blobs)
            part = std::max(part, std::clamp(12.5 - (Vector3d(double(k), double(j), double(i)) - c).norm(), 0.0, 1.0));
        const double g0 = 6000 + 28000 * wall + 20000 * part * (1 - wall) + noise(g);
        v(i, j, k) = std::uint16_t(std::clamp(g0, 0.0, 65535.0));
      }
  }
  return v;
}

synth::Scene parallel_pair() {
  synth::Scene s;
  const double vox = 0.3;
  s.volume.voxel_mm = vox;
  s.volume.shape = {72, 76, 110};
  s.shapes = {StarShape::hexapod(10 * vox, 60 * vox)};
  const Vector3d a(36.3, 35.6, 35.8);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.05, Vector3d(0.3, 0.5, 1).normalized()).toRotationMatrix();
  synth::SceneParticle pa, pb;
  pa.id = 0;
  pa.centre_mm = s.volume.to_mm(a);
  pa.R = R;
  pb.id = 1;
  pb.centre_mm = s.volume.to_mm(a + R * Vector3d(36.0, 7.0, 0.0));
  pb.R = R;
  s.particles = {pa, pb};
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  const index_t nz = argc > 1 ? std::atoll(argv[1]) : 48;
  const index_t n = argc > 2 ? std::atoll(argv[2]) : 1024;
  std::printf("bench_tube: %lld slices of %lld², %d threads; times are process CPU seconds\n", (long long)nz,
              (long long)n, omp_get_max_threads());

  // ---- find_tube
  Vector3d a, u;
  const double r_in = 0.47 * double(n), r_out = r_in + 30;
  const auto v = tube_volume(nz, n, r_in, r_out, a, u);
  const std::uint16_t t = otsu_threshold(v.view());
  io::MemoryReader reader(v.view(), "tube");
  std::optional<TubeFit> fit;
  const double t_find = best_of(3, [&] { fit = find_tube(reader, t); });
  const double t_read = best_of(3, [&] {
    for (index_t z = 0; z < nz; z += 16) {
      auto s = reader.read_slab<std::uint16_t>(z, std::min<index_t>(16, nz - z));
      (void)s;
    }
  });
  if (!fit) {
    std::printf("find_tube: NO TUBE FOUND\n");
    return 1;
  }
  const Vector3d truth_point = a + ((0.5 * double(nz - 1)) - a.z()) / u.z() * u;
  std::printf(
      "find_tube (tube, %lld slices read): %.3f s = %.2f x one full read of the volume (%.3f s); "
      "point err %.3f vox, angle err %.4f deg, r_in err %+.3f, r_out err %+.3f vox, rms %.3f\n",
      (long long)fit->slices_sampled, t_find, t_find / t_read, t_read, (fit->axis_point_vox - truth_point).norm(),
      std::acos(std::min(1.0, fit->axis_dir.dot(u))) * 180 / M_PI, fit->inner_radius_vox - r_in,
      fit->outer_radius_vox - r_out, fit->rms_residual_vox);

  const auto packing = bench::hexapod_volume(256, 12.0, 40.0);
  io::MemoryReader preader(packing.view(), "packing");
  const std::uint16_t tp = otsu_threshold(packing.view());
  std::optional<TubeFit> none;
  const double t_none = best_of(3, [&] { none = find_tube(preader, tp); });
  const double t_pread = best_of(3, [&] {
    for (index_t z = 0; z < 256; z += 16) (void)preader.read_slab<std::uint16_t>(z, 16);
  });
  std::printf("find_tube (no tube, 256³ hexapod packing): %.4f s = %.3f x one full read; %s\n", t_none,
              t_none / t_pread, none ? "FOUND A TUBE (wrong)" : "nullopt");

  // ---- mask_tube vs the per-voxel radial test
  const index_t slab = std::min<index_t>(16, nz);
  Mask bin = binarize(v.crop({0, 0, 0}, {slab, n, n}), t);
  Mask m1 = bin, m2 = bin;
  const double t_copy = best_of(5, [&] { std::copy(bin.begin(), bin.end(), m1.begin()); });
  const double t_mask = best_of(5, [&] {
    std::copy(bin.begin(), bin.end(), m1.begin());
    mask_tube(*fit, 1.0, m1.view(), 0);
  });
  const double t_brute = best_of(3, [&] {
    std::copy(bin.begin(), bin.end(), m2.begin());
    const double R = fit->inner_radius_vox - 1.0;
#pragma omp parallel for schedule(static)
    for (index_t i = 0; i < slab; ++i)
      for (index_t j = 0; j < n; ++j)
        for (index_t k = 0; k < n; ++k)
          if (tube_radial_distance_vox(*fit, Vector3d(double(k), double(j), double(i))) >= R) m2(i, j, k) = 0;
  });
  const bool same = std::equal(m1.begin(), m1.end(), m2.begin());
  std::printf(
      "mask_tube (%lld × %lld²): %.4f s (%.2f ns/voxel, after a %.4f s copy) vs per-voxel radial test %.4f s: "
      "%.1f x faster, %s\n",
      (long long)slab, (long long)n, t_mask - t_copy, 1e9 * (t_mask - t_copy) / double(bin.size()), t_copy,
      t_brute - t_copy, (t_brute - t_copy) / std::max(1e-9, t_mask - t_copy), same ? "identical" : "DIFFERENT");

  // ---- candidates on a segmented packing
  SegmentParams sp;
  sp.d_mm = 12.0 * 0.1;
  sp.L_mm = 40.0 * 0.1;
  Volume<std::uint16_t> pk = packing;
  pk.set_spacing(Spacing::isotropic(0.1));
  io::MemoryReader sreader(pk.view(), "packing");
  RunReport rep;
  const Segmentation seg = segment(sreader, sp, rep);
  const CandidateParams cp = candidate_params(sp, seg);
  CandidateSet cs;
  const double t_class = best_of(3, [&] { cs = classify_components(seg.components, cp); });
  index_t multi = 0, trunc = 0;
  for (const auto& c : cs.candidates) multi += c.multi(), trunc += c.truncated();
  CandidateSet all;
  const double t_all = best_of(1, [&] { all = find_candidates(seg.components, cp); });
  {
    CandidateParams q = cp;
    q.expected_core_voxels = cs.reference_core_voxels;
    double worst = 0;
    index_t worst_box = 0, worst_vox = 0;
    for (const auto& c : cs.candidates) {
      if (!c.multi()) continue;
      std::vector<Candidate> pieces;
      const double ts = best_of(1, [&] { pieces = split_component(seg.components, c.label, q); });
      const auto b = seg.components.component(c.label).box_shape();
      if (ts > worst) worst = ts, worst_box = b.size(), worst_vox = c.voxels;
    }
    std::printf("slowest split: %.3f s, box %lld voxels, %lld core voxels\n", worst, (long long)worst_box,
                (long long)worst_vox);
  }
  std::printf(
      "classify_components (256³ random packing, %lld components): %.4f s (%.1f µs/component); %lld multi, "
      "%lld truncated, reference core %.0f voxels (expected %.0f); find_candidates with splits: %.3f s → %zu "
      "candidates\n",
      (long long)seg.components.n_components, t_class, 1e6 * t_class / double(seg.components.n_components),
      (long long)multi, (long long)trunc, cs.reference_core_voxels, cp.expected_core_voxels, t_all,
      all.candidates.size());

  // ---- split of an overlapping pair
  const synth::Scene pair = parallel_pair();
  synth::RenderParams rp;
  rp.blur_sigma_vox = 1.0;
  rp.noise_sigma = 2000;
  const auto pv = synth::render_slab(pair, rp, 0, pair.volume.shape.nz);
  SegmentParams pp;
  pp.d_mm = 3.0;
  pp.L_mm = 18.0;
  io::MemoryReader pr(pv.view(), "pair");
  const Segmentation ps = segment(pr, pp, rep);
  const CandidateParams pcp = candidate_params(pp, ps);
  std::vector<Candidate> pieces;
  const double t_split = best_of(3, [&] { pieces = split_component(ps.components, 1, pcp); });
  const Mask fg = binarize(pv.view(), ps.threshold);
  const double t_split_fg = best_of(3, [&] { pieces = split_component(ps.components, 1, pcp, std::nullopt, &fg); });
  const auto box = ps.components.component(1).box_shape();
  std::printf(
      "split_component (2 hexapods d = 10, α = 6, box %s): %.3f s core only, %.3f s with the foreground → "
      "%zu pieces\n",
      to_string(box).c_str(), t_split, t_split_fg, pieces.size());
  std::printf("peak RSS %.0f MB\n", bench::peak_rss_bytes() / 1e6);
  // mask_tube must equal the per-voxel radial test (its header says so): the bench fails when it does not
  if (!same) {
    std::fprintf(stderr, "FAILED: mask_tube differs from the per-voxel radial test\n");
    return 1;
  }
  return 0;
}
