// Error against run time of the pose stage (ct/pose.hpp initial_pose + ct/template_match.hpp match_template):
// synthetic round trips (synth renderer, blur σ = 1 voxel, noise σ = 10 % of the contrast unless the row says
// otherwise; threshold at mid-level, erosion by d/3, labelling, then the pose per component), centre and
// orientation errors (median, 95th percentile, max) against the scene's truth and CPU time per particle, for the
// matcher's settings (template sampling, radial samples, coarse-to-fine levels, tolerance, robust weights), for
// noise and blur, and at the paper's resolution (α = 10, d = 37 voxels).
//
//   bench_template_match                 all tables (markdown on stdout), ~5 min on 2 cores
//   bench_template_match --quick         the default row of each scene only
//   bench_template_match --paper N       N particles at paper resolution (default 4; 0 skips)
//   bench_template_match --csv FILE      also the rows as CSV (for plot_template_match.py)
// Single-threaded per particle (the pipeline runs particles in parallel); times are CPU seconds of this thread.
#include <time.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "bench_common.hpp"
#include "ct/distance.hpp"
#include "ct/label.hpp"
#include "ct/pose.hpp"
#include "ct/score.hpp"
#include "ct/synth/random_scene.hpp"
#include "ct/synth/render.hpp"
#include "ct/template_match.hpp"
#include "ct/threshold.hpp"

using namespace ct;

namespace {

constexpr double kBg = 6000, kFg = 26000;

double thread_cpu_s() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

struct Case {
  std::string scene, setting;
  synth::Scene sc;
  Volume<std::uint16_t> grey;
};

struct Row {
  std::string scene, setting;
  int n = 0, flagged = 0;
  Percentiles centre, orient, overlap_all, init_centre, init_orient;
  double overlap_min = 1, init_ms = 0, match_ms = 0, iterations = 0, template_ms = 0;
  std::size_t samples = 0;
};

synth::Scene scene(double d_vox, double alpha, int count, Shape vol, std::uint64_t seed) {
  synth::RandomPackingParams p;
  p.volume_shape = vol;
  p.voxel_mm = 0.1;
  p.shape = StarShape::hexapod(d_vox * 0.1, alpha * d_vox * 0.1);
  p.count = count;
  p.min_gap_mm = 0.2;
  p.margin_mm = 0.3;
  p.seed = seed;
  return synth::random_packing(p);
}

Volume<std::uint16_t> render(const synth::Scene& sc, double blur, double noise_frac, std::uint64_t seed) {
  synth::RenderParams rp;
  rp.background_level = kBg;
  rp.particle_level = kFg;
  rp.blur_sigma_vox = blur;
  rp.noise_sigma = noise_frac * (kFg - kBg);
  rp.seed = seed;
  return synth::render_slab(sc, rp, 0, sc.volume.shape.nz);
}

// The chain up to the pose, timed per particle.
Row run(const std::string& scene_name, const std::string& setting, const synth::Scene& sc,
        const Volume<std::uint16_t>& grey, const MatchOptions& opt, bool mask_others = false) {
  Row row;
  row.scene = scene_name;
  row.setting = setting;
  const StarShape& shape = sc.shapes[0];
  const Spacing sp = Spacing::isotropic(sc.volume.voxel_mm);
  const double d_vox = shape.d_mm / sc.volume.voxel_mm, re = d_vox / 3.0, thr = 0.5 * (kBg + kFg);
  const Mask core = erode(binarize(grey.view(), std::uint16_t(thr)).view(), Radius::vox(re));
  // specks: components under 10 % of the largest are dropped (noise fragments at high noise)
  RunLabels rl = label_runs(core.view());
  index_t biggest = 0;
  for (const auto& st : rl.stats) biggest = std::max(biggest, st.voxels);
  rl = remove_small_components(rl, biggest / 10);
  double t0 = thread_cpu_s();
  const TemplateModel model = build_template(shape, sp, opt);
  row.template_ms = 1e3 * (thread_cpu_s() - t0);
  row.samples = model.levels.back().band.size();
  std::vector<double> ce, oe, ov, ice, ioe;
  for (std::uint32_t l = 1; l <= rl.n_components; ++l) {
    const ComponentStats& st = rl.component(l);
    if (st.voxels < 10) continue;
    const index_t pad = index_t(std::ceil(re + 3 * std::max(1.0, opt.psf_sigma_vox) * opt.coarse_factor + 2));
    const Offset lo{std::max<index_t>(0, st.box_lo.z - pad), std::max<index_t>(0, st.box_lo.y - pad),
                    std::max<index_t>(0, st.box_lo.x - pad)};
    const Shape box{std::min(grey.nz(), st.box_hi.z + pad) - lo.z, std::min(grey.ny(), st.box_hi.y + pad) - lo.y,
                    std::min(grey.nx(), st.box_hi.x + pad) - lo.x};
    Mask own(box);
    paint_component(rl, l, own.view(), lo);
    Mask foreign;
    if (mask_others) {  // other cores grown by re + 2 voxels
      Mask others(box, std::uint8_t(1));
      Volume<std::uint32_t> lab = label_volume<std::uint32_t>(rl, lo, box);
      for (index_t m = 0; m < box.size(); ++m)
        if (lab[m] != 0 && lab[m] != l) others[m] = 0;
      const Volume<float> d2 = distance_transform_sq(others.view(), Spacing{});
      foreign = Mask(box);
      for (index_t m = 0; m < box.size(); ++m) foreign[m] = d2[m] <= (re + 2) * (re + 2);
    }
    t0 = thread_cpu_s();
    const Pose init = initial_pose(own.view(), lo, shape, sp);
    const double t1 = thread_cpu_s();
    const MatchResult r = match_template(grey.crop(lo, box), lo, foreign.view(), thr, model, init);
    const double t2 = thread_cpu_s();
    row.init_ms += 1e3 * (t1 - t0);
    row.match_ms += 1e3 * (t2 - t1);
    row.iterations += r.iterations;
    int best = 0;
    for (int t = 1; t < int(sc.particles.size()); ++t)
      if ((sc.volume.to_vox(sc.particles[t].centre_mm) - r.pose.centre_vox).norm() <
          (sc.volume.to_vox(sc.particles[best].centre_mm) - r.pose.centre_vox).norm())
        best = t;
    const auto& p = sc.particles[best];
    ce.push_back((r.pose.centre_vox - sc.volume.to_vox(p.centre_mm)).norm());
    oe.push_back(orientation_error_deg(r.pose.R, p.R));
    ov.push_back(r.overlap);
    ice.push_back((init.centre_vox - sc.volume.to_vox(p.centre_mm)).norm());
    ioe.push_back(orientation_error_deg(init.R, p.R));
    row.overlap_min = std::min(row.overlap_min, r.overlap);
    row.flagged += !r.flags.empty();
  }
  row.n = int(ce.size());
  row.centre = percentiles(ce);
  row.orient = percentiles(oe);
  row.overlap_all = percentiles(ov);
  row.init_centre = percentiles(ice);
  row.init_orient = percentiles(ioe);
  if (row.n) row.init_ms /= row.n, row.match_ms /= row.n, row.iterations /= row.n;
  return row;
}

void header() {
  std::printf(
      "| scene | setting | n | centre med / p95 / max (vox) | orientation med / p95 / max (°) | overlap med / min | "
      "flagged | initial pose: centre med / max (vox), orientation med / max (°) | band samples | iterations | "
      "init ms | match ms | template ms |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
}
void print(const Row& r, std::FILE* csv) {
  std::printf(
      "| %s | %s | %d | %.3f / %.3f / %.3f | %.3f / %.3f / %.3f | %.3f / %.3f | %d | %.2f / %.2f, %.2f / %.2f | %zu | "
      "%.1f | %.2f | %.2f | %.0f |\n",
      r.scene.c_str(), r.setting.c_str(), r.n, r.centre.median, r.centre.p95, r.centre.max, r.orient.median,
      r.orient.p95, r.orient.max, r.overlap_all.median, r.overlap_min, r.flagged, r.init_centre.median,
      r.init_centre.max, r.init_orient.median, r.init_orient.max, r.samples, r.iterations, r.init_ms, r.match_ms,
      r.template_ms);
  std::fflush(stdout);
  if (csv)
    std::fprintf(csv, "\"%s\",\"%s\",%d,%g,%g,%g,%g,%g,%g,%g,%g,%g,%g\n", r.scene.c_str(), r.setting.c_str(), r.n,
                 r.centre.median, r.centre.p95, r.centre.max, r.orient.median, r.orient.p95, r.orient.max,
                 r.overlap_all.median, r.init_ms, r.match_ms, r.template_ms);
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  int paper = 4;
  std::FILE* csv = nullptr;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--quick"))
      quick = true;
    else if (!std::strcmp(argv[i], "--paper") && i + 1 < argc)
      paper = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--csv") && i + 1 < argc)
      csv = std::fopen(argv[++i], "w");
    else {
      std::fprintf(stderr, "usage: bench_template_match [--quick] [--paper N] [--csv FILE]\n");
      return 2;
    }
  }
  if (csv)
    std::fprintf(csv,
                 "scene,setting,n,centre_med,centre_p95,centre_max,orient_med,orient_p95,orient_max,overlap_med,"
                 "init_ms,match_ms,template_ms\n");
  header();
  const MatchOptions def;
  // α = 3.3, d = 10 voxels: the settings.
  {
    const synth::Scene sc = scene(10, 3.3, 32, Shape{140, 140, 140}, 11);
    const auto grey = render(sc, 1.0, 0.1, 5);
    print(run("α 3.3, d 10", "default", sc, grey, def), csv);
    if (!quick) {
      for (double s : {0.5, 1.0, 2.0, 3.0}) {
        MatchOptions o;
        o.surface_spacing_vox = s;
        print(run("α 3.3, d 10", "surface spacing " + std::to_string(s).substr(0, 3) + " vox", sc, grey, o), csv);
      }
      for (int nr : {2, 4, 12}) {
        MatchOptions o;
        o.radial_samples = nr;
        print(run("α 3.3, d 10", "radial samples " + std::to_string(nr), sc, grey, o), csv);
      }
      for (double b : {2.0, 4.0}) {
        MatchOptions o;
        o.band_sigmas = b;
        print(run("α 3.3, d 10", "band ±" + std::to_string(b).substr(0, 3) + " σ", sc, grey, o), csv);
      }
      for (int lv : {1, 3}) {
        MatchOptions o;
        o.levels = lv;
        print(run("α 3.3, d 10", "levels " + std::to_string(lv), sc, grey, o), csv);
      }
      for (double tol : {1e-2, 2e-4}) {
        MatchOptions o;
        o.tol_centre_vox = o.tol_angle_deg = tol;
        print(run("α 3.3, d 10", "tolerance " + std::to_string(tol).substr(0, 6), sc, grey, o), csv);
      }
      {
        MatchOptions o;
        o.refine_iterations = 0;
        print(run("α 3.3, d 10", "no voxel refinement (template samples only)", sc, grey, o), csv);
        o.surface_spacing_vox = 2.0;
        print(run("α 3.3, d 10", "no voxel refinement, surface spacing 2 vox", sc, grey, o), csv);
      }
      {
        MatchOptions o;
        o.robust = false;
        print(run("α 3.3, d 10", "least squares (no robust weights)", sc, grey, o), csv);
      }
      print(run("α 3.3, d 10", "foreign mask (other cores + re + 2)", sc, grey, def, true), csv);
      for (double psf : {0.5, 1.5}) {
        MatchOptions o;
        o.psf_sigma_vox = psf;
        print(run("α 3.3, d 10", "model psf σ " + std::to_string(psf).substr(0, 3) + " (image 1.0)", sc, grey, o), csv);
      }
      // noise and blur
      for (double nf : {0.0, 0.05, 0.2, 0.3}) {
        const auto g = render(sc, 1.0, nf, 5);
        print(run("α 3.3, d 10", "noise " + std::to_string(int(nf * 100)) + " %", sc, g, def), csv);
      }
      for (double bl : {0.5, 1.5, 2.0}) {
        const auto g = render(sc, bl, 0.1, 5);
        MatchOptions o;
        o.psf_sigma_vox = bl;
        print(run("α 3.3, d 10", "blur " + std::to_string(bl).substr(0, 3) + ", model psf matched", sc, g, o), csv);
        print(run("α 3.3, d 10", "blur " + std::to_string(bl).substr(0, 3) + ", model psf 1.0", sc, g, def), csv);
      }
    }
  }
  // α = 10, d = 10 voxels.
  {
    const synth::Scene sc = scene(10, 10, 6, Shape{200, 200, 200}, 12);
    const auto grey = render(sc, 1.0, 0.1, 6);
    print(run("α 10, d 10", "default", sc, grey, def), csv);
    if (!quick) {
      MatchOptions o;
      o.levels = 1;
      print(run("α 10, d 10", "levels 1", sc, grey, o), csv);
      o.levels = 2;
      o.refine_iterations = 0;
      print(run("α 10, d 10", "no voxel refinement", sc, grey, o), csv);
    }
  }
  // Paper resolution: α = 10, d = 37 voxels (L = 370): one particle per volume (its rotated bounding box + 12 voxels),
  // random orientation and sub-voxel centre; the rows pool the particles.
  if (paper > 0) {
    std::vector<std::pair<std::string, MatchOptions>> settings{{"default", def}};
    if (!quick) {
      for (double s : {1.5, 6.0}) {
        MatchOptions o;
        o.surface_spacing_vox = s;
        settings.emplace_back("surface spacing " + std::to_string(s).substr(0, 3) + " vox", o);
      }
      MatchOptions o;
      o.refine_iterations = 0;
      settings.emplace_back("no voxel refinement", o);
      o.surface_spacing_vox = 6.0;
      settings.emplace_back("no voxel refinement, surface spacing 6 vox", o);
      o = def;
      o.refine_max_voxels = 200000;
      settings.emplace_back("voxel refinement on 200k voxels", o);
    }
    std::vector<Row> acc(settings.size());
    std::vector<std::vector<double>> ce(settings.size()), oe(settings.size()), ov(settings.size()),
        ice(settings.size()), ioe(settings.size());
    std::mt19937_64 rng(13);
    std::uniform_real_distribution<double> u(0, 1);
    std::normal_distribution<double> g(0, 1);
    for (int p = 0; p < paper; ++p) {
      synth::Scene sc;
      sc.volume.voxel_mm = 0.1;
      sc.shapes.push_back(StarShape::hexapod(3.7, 37.0));
      Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
      q.normalize();
      synth::SceneParticle sp;
      sp.R = q.toRotationMatrix();
      const double h = sc.shapes[0].arm_half_length_mm() / 0.1, r = 18.5;
      index_t ext[3];
      for (int a = 0; a < 3; ++a) ext[a] = index_t(std::ceil(2 * (sp.R.row(a).cwiseAbs().sum() * h + r) + 24));
      sc.volume.shape = Shape{ext[2], ext[1], ext[0]};
      sp.centre_mm =
          0.1 * Eigen::Vector3d(0.5 * double(ext[0] - 1) + u(rng) - 0.5, 0.5 * double(ext[1] - 1) + u(rng) - 0.5,
                                0.5 * double(ext[2] - 1) + u(rng) - 0.5);
      sc.particles.push_back(sp);
      const auto grey = render(sc, 1.0, 0.1, 7 + p);
      for (std::size_t k = 0; k < settings.size(); ++k) {
        const Row r = run("α 10, d 37 (paper)", settings[k].first, sc, grey, settings[k].second);
        Row& a = acc[k];
        a.scene = r.scene, a.setting = r.setting, a.samples = r.samples, a.template_ms = r.template_ms;
        a.n += r.n, a.flagged += r.flagged, a.init_ms += r.init_ms * r.n, a.match_ms += r.match_ms * r.n;
        a.iterations += r.iterations * r.n;
        a.overlap_min = std::min(a.overlap_min, r.overlap_min);
        ce[k].push_back(r.centre.max), oe[k].push_back(r.orient.max), ov[k].push_back(r.overlap_all.max);
        ice[k].push_back(r.init_centre.max), ioe[k].push_back(r.init_orient.max);
      }
    }
    for (std::size_t k = 0; k < settings.size(); ++k) {
      Row& a = acc[k];
      a.centre = percentiles(ce[k]), a.orient = percentiles(oe[k]), a.overlap_all = percentiles(ov[k]);
      a.init_centre = percentiles(ice[k]), a.init_orient = percentiles(ioe[k]);
      if (a.n) a.init_ms /= a.n, a.match_ms /= a.n, a.iterations /= a.n;
      print(a, csv);
    }
  }
  std::printf("\npeak RSS %.0f MB\n", bench::peak_rss_bytes() / 1e6);
  if (csv) std::fclose(csv);
  return 0;
}
