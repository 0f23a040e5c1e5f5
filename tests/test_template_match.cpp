// Template matching (ct/template_match.hpp) on rendered scenes against the scene's ground truth: hexapods at random
// orientations and sub-voxel offsets (α = 3.3 and 10, d = 10 voxels), touching neighbours, bent arms (overlap flags),
// spheres (centre and radius). Images from the synth renderer with blur σ = 1 voxel and Gaussian noise σ = 10 % of the
// contrast; the chain before the matcher is the library's: threshold at mid-level, erode by d/3, label, initial_pose on
// each core.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "ct/distance.hpp"
#include "ct/label.hpp"
#include "ct/pose.hpp"
#include "ct/score.hpp"
#include "ct/synth/random_scene.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/scene.hpp"
#include "ct/template_match.hpp"
#include "ct/threshold.hpp"

using namespace ct;

namespace {

constexpr double kBackground = 6000, kParticle = 26000;

synth::RenderParams paper_like_render(std::uint64_t seed, double blur = 1.0, double noise_frac = 0.1) {
  synth::RenderParams rp;
  rp.background_level = kBackground;
  rp.particle_level = kParticle;
  rp.blur_sigma_vox = blur;
  rp.noise_sigma = noise_frac * (kParticle - kBackground);
  rp.seed = seed;
  return rp;
}

Eigen::Matrix3d random_rotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  q.normalize();
  return q.toRotationMatrix();
}

struct Measured {
  int truth = -1;  // index into scene.particles
  Pose init;
  MatchResult fit;
};

// The chain up to the matcher on a whole rendered volume: threshold, erode, label; per component its core crop, initial
// pose, grey crop (box grown by the erosion radius + the band), foreign mask = other cores grown by the erosion radius
// + 2 voxels (when `mask_others`), then match_template. Components are paired with the truth by their centroid (nearest
// truth centre).
std::vector<Measured> measure(const synth::Scene& sc, const Volume<std::uint16_t>& grey, bool mask_others,
                              const MatchOptions& opt = {}) {
  const StarShape& shape = sc.shapes[0];
  const Spacing sp = Spacing::isotropic(sc.volume.voxel_mm);
  const double d_vox = shape.d_mm / sc.volume.voxel_mm;
  const double thr = 0.5 * (kBackground + kParticle);
  const Mask fg = binarize(grey.view(), std::uint16_t(thr));
  const double re = d_vox / 3.0;
  const Mask core = erode(fg.view(), Radius::vox(re));
  const Labels lab = label(core.view());
  const TemplateModel model = build_template(shape, sp, opt);
  std::vector<Measured> out;
  for (index_t l = 1; l <= lab.n_components; ++l) {
    const ComponentStats& st = lab.stats[l - 1];
    if (st.voxels < 10) continue;
    const index_t pad = index_t(std::ceil(re + 3 * 1.1 + 3));
    Offset lo{std::max<index_t>(0, st.box_lo.z - pad), std::max<index_t>(0, st.box_lo.y - pad),
              std::max<index_t>(0, st.box_lo.x - pad)};
    Offset hi{std::min(grey.nz(), st.box_hi.z + pad), std::min(grey.ny(), st.box_hi.y + pad),
              std::min(grey.nx(), st.box_hi.x + pad)};
    const Shape box{hi.z - lo.z, hi.y - lo.y, hi.x - lo.x};
    Mask own(box), others(box, std::uint8_t(1));
    bool any_other = false;
    for (index_t i = 0; i < box.nz; ++i)
      for (index_t j = 0; j < box.ny; ++j)
        for (index_t k = 0; k < box.nx; ++k) {
          const std::uint32_t v = lab.labels(i + lo.z, j + lo.y, k + lo.x);
          own(i, j, k) = v == std::uint32_t(l);
          if (v != 0 && v != std::uint32_t(l)) others(i, j, k) = 0, any_other = true;
        }
    Mask foreign;
    if (mask_others && any_other) {
      const Volume<float> d2 = distance_transform_sq(others.view(), Spacing{});
      foreign = Mask(box);
      const double g = re + 2.0;
      for (index_t m = 0; m < box.size(); ++m) foreign[m] = d2[m] <= g * g;
    }
    Measured r;
    r.init = initial_pose(own.view(), lo, shape, sp);
    r.fit = match_template(grey.crop(lo, box), lo, foreign.view(), thr, model, r.init);
    double best = 1e300;
    for (int t = 0; t < int(sc.particles.size()); ++t) {
      const double dist = (sc.volume.to_vox(sc.particles[t].centre_mm) - r.fit.pose.centre_vox).norm();
      if (dist < best) best = dist, r.truth = t;
    }
    out.push_back(r);
  }
  return out;
}

struct Errors {
  std::vector<double> centre_vox, orient_deg, overlap, init_centre_vox, init_orient_deg;
};
Errors errors(const synth::Scene& sc, const std::vector<Measured>& ms) {
  Errors e;
  for (const Measured& m : ms) {
    const auto& p = sc.particles[m.truth];
    const Eigen::Vector3d c = sc.volume.to_vox(p.centre_mm);
    e.centre_vox.push_back((m.fit.pose.centre_vox - c).norm());
    e.orient_deg.push_back(orientation_error_deg(m.fit.pose.R, p.R));
    e.overlap.push_back(m.fit.overlap);
    e.init_centre_vox.push_back((m.init.centre_vox - c).norm());
    e.init_orient_deg.push_back(orientation_error_deg(m.init.R, p.R));
  }
  return e;
}
void print(const char* what, const Errors& e) {
  const Percentiles c = percentiles(e.centre_vox), o = percentiles(e.orient_deg), ov = percentiles(e.overlap);
  const Percentiles ic = percentiles(e.init_centre_vox), io = percentiles(e.init_orient_deg);
  std::printf(
      "%s: n=%zu centre med %.3f p95 %.3f max %.3f vox | orient med "
      "%.4f p95 %.4f max %.4f deg | overlap "
      "med %.4f | init centre med %.2f, orient med %.2f max %.2f deg\n",
      what, e.centre_vox.size(), c.median, c.p95, c.max, o.median, o.p95, o.max, ov.median, ic.median, io.median,
      io.max);
}

// A scene of one hexapod shape at random orientations and sub-voxel positions (random sequential packing).
synth::Scene hexapod_scene(double d_vox, double alpha, int count, Shape vol, double min_gap_vox, std::uint64_t seed) {
  synth::RandomPackingParams p;
  p.volume_shape = vol;
  p.voxel_mm = 0.1;
  p.shape = StarShape::hexapod(d_vox * 0.1, alpha * d_vox * 0.1);
  p.count = count;
  p.min_gap_mm = min_gap_vox * 0.1;
  p.margin_mm = 0.3;
  p.seed = seed;
  return synth::random_packing(p);
}

}  // namespace

TEST(TemplateMatch, OrientationErrorIsSymmetryInvariant) {
  std::mt19937_64 rng(3);
  const Eigen::Matrix3d R = random_rotation(rng);
  Eigen::Matrix3d P;
  P << 0, 0, 1, -1, 0, 0, 0, -1, 0;  // a signed permutation with det +1
  EXPECT_NEAR(orientation_error_deg(R * P, R), 0.0, 1e-6);
  const Eigen::Matrix3d Rz =
      Eigen::AngleAxisd(0.5 * M_PI / 180, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  EXPECT_NEAR(orientation_error_deg(Rz * R * P, R), 0.5, 1e-6);
  // 45° about a body axis is the largest error about that axis (90° is a symmetry).
  const Eigen::Matrix3d R45 = R * Eigen::AngleAxisd(M_PI / 4, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  EXPECT_NEAR(orientation_error_deg(R45, R), 45.0, 1e-6);
  const Eigen::Matrix3d R60 = R * Eigen::AngleAxisd(M_PI / 3, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  EXPECT_NEAR(orientation_error_deg(R60, R), 30.0, 1e-6);
}

TEST(TemplateMatch, TemplateSamplesIntegrateTheBandVolume) {
  // Σ weights over the band = the volume of {|sd| < w} = V(r + w) − V(r − w) of the union, and Σ interior weights = the
  // particle volume (volume_mm3), to the sampling's accuracy.
  const StarShape s = StarShape::hexapod(1.0, 3.3);
  MatchOptions o;
  o.levels = 1;
  const Spacing sp = Spacing::isotropic(0.1);
  const TemplateModel m = build_template(s, sp, o);
  double band = 0, inside = 0;
  for (const auto& t : m.levels[0].band) band += t.w;
  for (const auto& t : m.interior) inside += t.w;
  const double w = o.band_sigmas * m.levels[0].sigma_mm;
  // The band of the union {r − w < dist < r + w}: outer union minus inner union (both hexapod-shaped with the same h:
  // diameters d ± 2w and spans L ± 2w).
  const double outer = volume_mm3(StarShape::hexapod(s.d_mm + 2 * w, s.L_mm + 2 * w));
  const double inner = volume_mm3(StarShape::hexapod(s.d_mm - 2 * w, s.L_mm - 2 * w));
  EXPECT_NEAR(band / (outer - inner), 1.0, 0.02);
  EXPECT_NEAR(inside / volume_mm3(s), 1.0, 0.01);
}

TEST(TemplateMatch, Alpha33RandomPosesMeetTheTargets) {
  const auto sc = hexapod_scene(10.0, 3.3, 12, Shape{96, 96, 96}, 2.0, 11);
  const auto grey = synth::render_slab(sc, paper_like_render(5), 0, sc.volume.shape.nz);
  const auto ms = measure(sc, grey, true);
  ASSERT_EQ(ms.size(), sc.particles.size());
  const Errors e = errors(sc, ms);
  print("alpha 3.3", e);
  const Percentiles c = percentiles(e.centre_vox), o = percentiles(e.orient_deg);
  EXPECT_LE(c.median, 0.2);
  EXPECT_LE(c.p95, 0.5);
  EXPECT_LE(o.median, 0.1);
  EXPECT_LE(o.p95, 0.3);
  for (const Measured& m : ms) {
    EXPECT_GE(m.fit.overlap, 0.95);
    EXPECT_TRUE(m.fit.converged);
    EXPECT_EQ(m.fit.flags, "");
    EXPECT_NEAR(m.fit.background_level, kBackground, 0.05 * (kParticle - kBackground));
    EXPECT_NEAR(m.fit.particle_level, kParticle, 0.05 * (kParticle - kBackground));
  }
}
