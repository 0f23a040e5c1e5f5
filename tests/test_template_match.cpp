// Template matching (ct/template_match.hpp) on rendered scenes against the scene's ground truth: hexapods at random
// orientations and sub-voxel offsets (α = 3.3 and 10, d = 10 voxels), touching neighbours, bent arms (overlap flags),
// spheres (centre and radius). Images from the synth renderer with blur σ = 1 voxel and Gaussian noise σ = 10 % of the
// contrast; the chain before the matcher is the library's: threshold at mid-level, erode by d/3, label, initial_pose on
// each core.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>

#include "ct/distance.hpp"
#include "ct/error.hpp"
#include "ct/geometry/segment_distance.hpp"
#include "ct/label.hpp"
#include "ct/pose.hpp"
#include "ct/score.hpp"
#include "ct/synth/random_scene.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/scene.hpp"
#include "ct/template_match.hpp"
#include "ct/threshold.hpp"
#include "testutil.hpp"

using namespace ct;
namespace fs = std::filesystem;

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

using test::random_rotation;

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

// The targets: centre median ≤ 0.2, p95 ≤ 0.5 voxel; orientation median ≤ 0.1°, p95 ≤ 0.3°.
void expect_targets(const char* what, const Errors& e, double orient_median_deg = 0.1) {
  print(what, e);
  const Percentiles c = percentiles(e.centre_vox), o = percentiles(e.orient_deg);
  EXPECT_LE(c.median, 0.2) << what;
  EXPECT_LE(c.p95, 0.5) << what;
  EXPECT_LE(o.median, orient_median_deg) << what;
  EXPECT_LE(o.p95, 0.3) << what;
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

// Spheres of diameter d_mm at 0.1 mm voxels, touching allowed, 0.3 mm from the faces.
synth::RandomPackingParams sphere_packing(Shape vol, double d_mm, int count, std::uint64_t seed) {
  synth::RandomPackingParams pp;
  pp.volume_shape = vol;
  pp.voxel_mm = 0.1;
  pp.shape = StarShape::sphere(d_mm);
  pp.count = count;
  pp.min_gap_mm = 0.0;
  pp.margin_mm = 0.3;
  pp.seed = seed;
  return pp;
}

}  // namespace

TEST(TemplateMatch, TemplateSamplesIntegrateTheBandVolume) {
  // Σ weights over the band = the volume of {|sd| < w} = V(r + w) − V(r − w) of the union, and Σ interior weights = the
  // volume (volume_mm3) of the solid shrunk by σ_e²/(2r), to the sampling's accuracy.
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
  // the interior: the solid shrunk by the blur's half-level shift σ_e²/(2r)
  const double sig = m.levels[0].sigma_mm, shrink = sig * sig / s.d_mm;
  EXPECT_NEAR(inside / volume_mm3(StarShape::hexapod(s.d_mm - 2 * shrink, s.L_mm - 2 * shrink)), 1.0, 0.01);
}

TEST(TemplateMatch, Alpha33RandomPosesMeetTheTargets) {
  const auto sc = hexapod_scene(10.0, 3.3, 12, Shape{96, 96, 96}, 2.0, 11);
  const auto grey = synth::render_slab(sc, paper_like_render(5), 0, sc.volume.shape.nz);
  const auto ms = measure(sc, grey, true);
  ASSERT_EQ(ms.size(), sc.particles.size());
  expect_targets("alpha 3.3", errors(sc, ms));
  for (const Measured& m : ms) {
    EXPECT_GE(m.fit.overlap, 0.95);
    EXPECT_TRUE(m.fit.converged);
    EXPECT_EQ(m.fit.flags, "");
    EXPECT_NEAR(m.fit.background_level, kBackground, 0.05 * (kParticle - kBackground));
    EXPECT_NEAR(m.fit.particle_level, kParticle, 0.05 * (kParticle - kBackground));
  }
}

TEST(TemplateMatch, Alpha10RandomPosesMeetTheTargets) {
  const auto sc = hexapod_scene(10.0, 10.0, 6, Shape{200, 200, 200}, 2.0, 12);
  const auto grey = synth::render_slab(sc, paper_like_render(6), 0, sc.volume.shape.nz);
  const auto ms = measure(sc, grey, false);
  ASSERT_EQ(ms.size(), sc.particles.size());
  expect_targets("alpha 10", errors(sc, ms));
  for (const Measured& m : ms) {
    EXPECT_GE(m.fit.overlap, 0.95);
    EXPECT_EQ(m.fit.flags, "");
  }
}

TEST(TemplateMatch, BlurDoesNotLowerTheOverlapOfStraightParticles) {
  // Blur σ = 1.5 voxels (model told so): straight particles still score ≥ 0.95 (the template is shrunk by the
  // blur's half-level shift), and the pose stays within the targets' p95.
  const auto sc = hexapod_scene(10.0, 3.3, 12, Shape{96, 96, 96}, 2.0, 11);
  const auto grey = synth::render_slab(sc, paper_like_render(5, 1.5), 0, sc.volume.shape.nz);
  MatchOptions o;
  o.psf_sigma_vox = 1.5;
  const auto ms = measure(sc, grey, true, o);
  ASSERT_EQ(ms.size(), sc.particles.size());
  for (const Measured& m : ms) {
    EXPECT_GE(m.fit.overlap, 0.95);
    EXPECT_EQ(m.fit.flags, "");
  }
  const Errors e = errors(sc, ms);
  print("blur 1.5", e);
  EXPECT_LE(percentiles(e.centre_vox).p95, 0.5);
  EXPECT_LE(percentiles(e.orient_deg).p95, 0.3);
}

namespace {
// Pairs of touching hexapods (surface gap −0.1 voxel, as a DEM overlap), random orientations, one pair every
// `pitch` voxels along x: B is slid towards A along a random direction until the closest arms touch (bisection
// on the exact capsule gap).
synth::Scene touching_pairs(int pairs, double d_vox, double alpha, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  synth::Scene sc;
  sc.volume.voxel_mm = 1.0;
  sc.shapes.push_back(StarShape::hexapod(d_vox, alpha * d_vox));
  const StarShape& s = sc.shapes[0];
  const double L = s.L_mm, h = s.arm_half_length_mm();
  const index_t pitch = index_t(2.2 * L), side = index_t(2.2 * L);
  sc.volume.shape = Shape{side, side, pitch * pairs};
  for (int p = 0; p < pairs; ++p) {
    synth::SceneParticle a, b;
    a.id = 2 * p, b.id = 2 * p + 1;
    a.R = random_rotation(rng), b.R = random_rotation(rng);
    Eigen::Vector3d dir(u(rng), u(rng), u(rng));
    dir.normalize();
    const Eigen::Vector3d mid(double(pitch) * (p + 0.5), 0.5 * double(side - 1), 0.5 * double(side - 1));
    auto gap = [&](double t) {
      double g = 1e300;
      const Eigen::Vector3d ca = mid - 0.5 * t * dir, cb = mid + 0.5 * t * dir;
      for (const auto& ea : s.arms)
        for (const auto& eb : s.arms)
          g = std::min(g, closest_points_segments(ca, ca + h * (a.R * ea), cb, cb + h * (b.R * eb)).distance - d_vox);
      return g;
    };
    double lo = 0, hi = L + d_vox;
    for (int it = 0; it < 60; ++it) (gap(0.5 * (lo + hi)) < -0.1 ? lo : hi) = 0.5 * (lo + hi);
    const double t = 0.5 * (lo + hi);
    a.centre_mm = mid - 0.5 * t * dir + Eigen::Vector3d(u(rng), u(rng), u(rng)) * 0.0;
    b.centre_mm = mid + 0.5 * t * dir;
    sc.particles.push_back(a);
    sc.particles.push_back(b);
  }
  return sc;
}
}  // namespace

TEST(TemplateMatch, TouchingNeighboursDoNotPullTheFit) {
  // 5 touching pairs of α = 3.3 hexapods. With the foreign mask (other cores grown, as the pipeline's crops give
  // it): the targets; robust weights alone: the targets but a median orientation error up to 0.15°.
  const auto sc = touching_pairs(5, 10.0, 3.3, 21);
  const auto grey = synth::render_slab(sc, paper_like_render(7), 0, sc.volume.shape.nz);
  for (bool mask : {false, true}) {
    const auto ms = measure(sc, grey, mask);
    ASSERT_EQ(ms.size(), sc.particles.size()) << "erosion by d/3 separates touching particles";
    // without the mask the neighbour's halo costs some precision
    expect_targets(mask ? "touching, foreign mask" : "touching, robust only", errors(sc, ms), mask ? 0.1 : 0.15);
    for (const Measured& m : ms) EXPECT_GE(m.fit.overlap, 0.95);
  }
}

TEST(TemplateMatch, BentArmsLowerTheOverlapAndAreFlagged) {
  // data-synthetic/bent: three α = 6.7 hexapods (d = 10 voxels) with three arms bent by (2°, −1°, 2°), twice and
  // four times that; rendered here with the test's grey model. The overlap falls with the bend; the straight
  // parts still give the pose.
  const auto sc = synth::read_scene(fs::path(CT_SOURCE_DIR) / "data-synthetic/bent/scene.json");
  const auto grey = synth::render_slab(sc, paper_like_render(8), 0, sc.volume.shape.nz);
  const auto ms = measure(sc, grey, true);
  ASSERT_EQ(ms.size(), 3u);
  std::vector<double> ov(3);
  for (const Measured& m : ms) {
    ov[m.truth] = m.fit.overlap;
    const auto& p = sc.particles[m.truth];
    EXPECT_LT((m.fit.pose.centre_vox - sc.volume.to_vox(p.centre_mm)).norm(), 0.5) << m.truth;
    EXPECT_LT(orientation_error_deg(m.fit.pose.R, p.R), 1.0) << m.truth;
    EXPECT_EQ(m.fit.flags.find("bent") != std::string::npos, m.fit.overlap < 0.95);
    EXPECT_GT(m.fit.overlap, 0.9);
  }
  std::printf("bent overlaps: %.4f %.4f %.4f\n", ov[0], ov[1], ov[2]);
  EXPECT_GT(ov[0], ov[1]);
  EXPECT_GT(ov[1], ov[2]);
  EXPECT_LT(ov[2], ov[0] - 0.02);  // 8°, −4°, 8° at the tips: 3 % less overlap than at 2°, −1°, 2°
}

TEST(TemplateMatch, CaptureRange) {
  // One α = 10 hexapod (d = 10 voxels): started 2 voxels and 3° off the truth, the fit converges to the targets.
  synth::Scene sc;
  sc.volume.voxel_mm = 1.0;
  sc.volume.shape = Shape{130, 130, 130};
  sc.shapes.push_back(StarShape::hexapod(10, 100));
  std::mt19937_64 rng(9);
  synth::SceneParticle p;
  p.R = random_rotation(rng);
  p.centre_mm = Eigen::Vector3d(64.3, 64.6, 64.8);
  sc.particles.push_back(p);
  const auto grey = synth::render_slab(sc, paper_like_render(9), 0, sc.volume.shape.nz);
  const TemplateModel model = build_template(sc.shapes[0], Spacing::isotropic(1.0));
  for (int t = 0; t < 4; ++t) {
    Pose init;
    Eigen::Vector3d dc(std::cos(t), std::sin(t), 0.5 * t - 1);
    init.centre_vox = p.centre_mm + 2.0 * dc.normalized();
    const Eigen::Vector3d axis = Eigen::Vector3d(1, 2 - t, 0.5 * t).normalized();
    init.R = Eigen::AngleAxisd(3.0 * M_PI / 180, axis).toRotationMatrix() * p.R;
    const MatchResult r = match_template(grey.view(), {}, MaskView{}, 16000, model, init);
    EXPECT_LT((r.pose.centre_vox - p.centre_mm).norm(), 0.2) << t;
    EXPECT_LT(orientation_error_deg(r.pose.R, p.R), 0.1) << t;
    EXPECT_TRUE(r.converged) << t;
  }
}

TEST(TemplateMatch, SpheresCentreAndRadius) {
  // 12 spheres of d = 20 voxels at random sub-voxel positions; the core centroid starts fit_sphere.
  const synth::RandomPackingParams pp = sphere_packing(Shape{90, 90, 90}, 2.0, 12, 4);
  const auto sc = synth::random_packing(pp);
  const auto grey = synth::render_slab(sc, paper_like_render(10), 0, sc.volume.shape.nz);
  const double thr = 0.5 * (kBackground + kParticle);
  const Mask core = erode(binarize(grey.view(), std::uint16_t(thr)).view(), Radius::vox(20.0 / 3));
  const Labels lab = label(core.view());
  ASSERT_EQ(lab.n_components, 12);
  std::vector<double> ce, re;
  for (const auto& st : lab.stats) {
    const Eigen::Vector3d init = st.centroid_vox();
    const SphereFit f = fit_sphere(grey.view(), {}, MaskView{}, thr, pp.shape, Spacing::isotropic(0.1), init);
    double best = 1e9;
    for (const auto& p : sc.particles) best = std::min(best, (sc.volume.to_vox(p.centre_mm) - f.centre_vox).norm());
    ce.push_back(best);
    re.push_back(std::abs(f.radius_vox - 10.0));
    EXPECT_TRUE(f.converged);
    EXPECT_GE(f.overlap, 0.95);
    EXPECT_NEAR(f.background_level, kBackground, 0.05 * (kParticle - kBackground));
  }
  const Percentiles c = percentiles(ce), r = percentiles(re);
  std::printf("spheres: centre med %.4f p95 %.4f, radius error med %.4f max %.4f vox\n", c.median, c.p95, r.median,
              r.max);
  EXPECT_LE(c.median, 0.1);
  EXPECT_LE(c.p95, 0.2);
  EXPECT_LE(r.max, 0.1);
}

TEST(TemplateMatch, TruncatedAndErrors) {
  // A hexapod cut by the volume's face: flagged truncated, pose still found from what is visible.
  synth::Scene sc;
  sc.volume.voxel_mm = 1.0;
  sc.volume.shape = Shape{50, 50, 40};
  sc.shapes.push_back(StarShape::hexapod(10, 33));
  synth::SceneParticle p;
  std::mt19937_64 rng(12);
  p.R = random_rotation(rng);
  p.centre_mm = Eigen::Vector3d(32.2, 24.7, 25.1);  // about a quarter of the span beyond x = 39
  sc.particles.push_back(p);
  const auto grey = synth::render_slab(sc, paper_like_render(11), 0, sc.volume.shape.nz);
  Pose init{p.centre_mm + Eigen::Vector3d(0.3, -0.2, 0.1), p.R};
  const MatchResult r = match_template(grey.view(), {}, MaskView{}, 16000, sc.shapes[0], Spacing::isotropic(1.0), init);
  EXPECT_NE(r.flags.find("truncated"), std::string::npos) << r.flags;
  EXPECT_LT((r.pose.centre_vox - p.centre_mm).norm(), 0.2);
  EXPECT_LT(orientation_error_deg(r.pose.R, p.R), 0.3);
  // Errors name the parameter.
  MatchOptions bad;
  bad.levels = 0;
  EXPECT_THROW(build_template(sc.shapes[0], Spacing::isotropic(1.0), bad), ParameterError);
  EXPECT_THROW(build_template(StarShape::sphere(1.0), Spacing::isotropic(1.0)), ParameterError);
  EXPECT_THROW(build_template(sc.shapes[0], Spacing{1.0, -1.0, 1.0}), ParameterError);
  const Mask wrong(Shape{2, 2, 2});
  EXPECT_THROW(match_template(grey.view(), {}, wrong.view(), 16000, sc.shapes[0], Spacing::isotropic(1.0), init),
               ParameterError);
  Pose nan_pose = init;  // a NaN initial pose (a failed upstream fit) is refused, not iterated on
  nan_pose.centre_vox.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(match_template(grey.view(), {}, MaskView{}, 16000, sc.shapes[0], Spacing::isotropic(1.0), nan_pose),
               ParameterError);
  nan_pose = init;
  nan_pose.R(1, 2) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(match_template(grey.view(), {}, MaskView{}, 16000, sc.shapes[0], Spacing::isotropic(1.0), nan_pose),
               ParameterError);
  EXPECT_THROW(fit_sphere(grey.view(), {}, MaskView{}, 16000, StarShape::sphere(10.0), Spacing::isotropic(1.0),
                          Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 1, 1)),
               ParameterError);
  try {
    bad.levels = 2, bad.radial_samples = 0;
    bad.validate();
    FAIL();
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("radial_samples"), std::string::npos);
  }
}

namespace {
// Rotation vector ω of R_fit·R_trueᵀ (R_fit = exp(ω) R_true, the covariance's convention, pose.hpp).
Eigen::Vector3d rotation_vector(const Eigen::Matrix3d& R_fit, const Eigen::Matrix3d& R_true) {
  const Eigen::AngleAxisd aa(R_fit * R_true.transpose());
  return aa.angle() * aa.axis();
}
// The spread of the errors about their mean (per axis, pooled over the three) against the mean predicted σ.
double spread_over_predicted(const std::vector<Eigen::Vector3d>& err, const std::vector<Eigen::Vector3d>& var) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero(), pv = Eigen::Vector3d::Zero();
  for (const auto& e : err) mean += e / double(err.size());
  double ss = 0;
  for (const auto& e : err) ss += (e - mean).squaredNorm();
  for (const auto& v : var) pv += v / double(var.size());
  return std::sqrt(ss / (3.0 * double(err.size() - 1))) / std::sqrt(pv.sum() / 3.0);
}
}  // namespace

// The pose covariance (MatchResult::pose_cov, the voxel refinement's M-estimator covariance for white noise) against the spread of
// the fitted poses over independent noise realisations of one render: the same particle, 16 noise seeds. Monte Carlo
// with 16 × 3 degrees of freedom: the ratio of the two σ is within ±25 % at 2.5 standard errors. (64 seeds measure
// 1.09 for the centre and 1.06 for the rotation; with the weights taken as fixed, σ̂² H⁻¹, 1.18 and 1.14.)
TEST(TemplateMatch, PoseCovariancePredictsTheSpreadOverNoise) {
  const synth::Scene sc = hexapod_scene(10, 3.3, 1, Shape{56, 56, 56}, 0.0, 21);
  ASSERT_EQ(sc.particles.size(), 1u);
  const auto& p = sc.particles[0];
  const Spacing sp = Spacing::isotropic(sc.volume.voxel_mm);
  const TemplateModel model = build_template(sc.shapes[0], sp);
  const Pose truth{sc.volume.to_vox(p.centre_mm), p.R};
  std::vector<Eigen::Vector3d> et, ew, vt, vw;
  for (std::uint64_t s = 0; s < 16; ++s) {
    const auto grey = synth::render_slab(sc, paper_like_render(500 + s), 0, sc.volume.shape.nz);
    const MatchResult f = match_template(grey.view(), {}, MaskView{}, 0.5 * (kBackground + kParticle), model, truth);
    ASSERT_TRUE(f.pose_cov.allFinite());
    et.push_back(f.pose.centre_vox - truth.centre_vox);
    ew.push_back(rotation_vector(f.pose.R, truth.R));
    vt.push_back(f.pose_cov.diagonal().head<3>());
    vw.push_back(f.pose_cov.diagonal().tail<3>());
  }
  const double rt = spread_over_predicted(et, vt), rw = spread_over_predicted(ew, vw);
  std::printf("hexapod pose σ: spread / predicted = %.3f (centre, predicted %.4f vox), %.3f (rotation, %.4f°)\n", rt,
              std::sqrt(vt[0].mean()), rw, std::sqrt(vw[0].mean()) * 180 / M_PI);
  EXPECT_GT(rt, 0.75);
  EXPECT_LT(rt, 1.33);
  EXPECT_GT(rw, 0.75);
  EXPECT_LT(rw, 1.33);
}

// The same for fit_sphere's centre and radius (SphereFit::centre_cov_vox, radius_var_vox2), 16 seeds.
TEST(TemplateMatch, SphereCovariancePredictsTheSpreadOverNoise) {
  const synth::RandomPackingParams pp = sphere_packing(Shape{40, 40, 40}, 1.6, 1, 5);
  const auto sc = synth::random_packing(pp);
  ASSERT_EQ(sc.particles.size(), 1u);
  const Eigen::Vector3d c = sc.volume.to_vox(sc.particles[0].centre_mm);
  std::vector<Eigen::Vector3d> et, vt;
  std::vector<double> er, vr;
  for (std::uint64_t s = 0; s < 16; ++s) {
    const auto grey = synth::render_slab(sc, paper_like_render(700 + s), 0, sc.volume.shape.nz);
    const SphereFit f = fit_sphere(grey.view(), {}, MaskView{}, 0.5 * (kBackground + kParticle), pp.shape,
                                   Spacing::isotropic(0.1), c);
    ASSERT_TRUE(f.centre_cov_vox.allFinite());
    ASSERT_TRUE(std::isfinite(f.radius_var_vox2));
    et.push_back(f.centre_vox - c);
    vt.push_back(f.centre_cov_vox.diagonal());
    er.push_back(f.radius_vox);
    vr.push_back(f.radius_var_vox2);
  }
  const double rt = spread_over_predicted(et, vt);
  double m = 0, ss = 0, pv = 0;
  for (double r : er) m += r / 16;
  for (double r : er) ss += (r - m) * (r - m);
  for (double v : vr) pv += v / 16;
  const double rr = std::sqrt(ss / 15) / std::sqrt(pv);  // 15 degrees of freedom: ±45 % at 2.5 standard errors
  std::printf("sphere σ: spread / predicted = %.3f (centre), %.3f (radius)\n", rt, rr);
  EXPECT_GT(rt, 0.75);
  EXPECT_LT(rt, 1.33);
  EXPECT_GT(rr, 0.55);
  EXPECT_LT(rr, 1.45);
}

// refine_sphere_with_neighbours: three touching spheres (d = 12 voxels) and a floor lighter than the particles (half
// their contrast): A rests on the floor, C beside it on the floor touching it, B on top of A. The first fit, neighbours and floor masked as the pipeline's crops mask them (their balls grown
// by a voxel, the floor and a voxel above it), is pulled by the halos it leaves; with them in the model the fit
// meets the noise's own precision.
TEST(TemplateMatch, SphereRefitWithNeighboursAndFloorModelled) {
  synth::Scene sc;
  sc.volume.shape = Shape{40, 40, 44};
  sc.volume.voxel_mm = 1.0;
  sc.shapes.push_back(StarShape::sphere(12.0));
  sc.floor = synth::Floor{8.0, 6.0};
  const Eigen::Vector3d a(20.3, 20.1, 14.0), c = a + Eigen::Vector3d(-12.0, 0.0, 0.0),
                        b = a + 12.0 * Eigen::Vector3d(0.3, 0.2, 0.93).normalized();
  for (const Eigen::Vector3d& p : {a, b, c}) {
    synth::SceneParticle q;
    q.id = static_cast<std::int64_t>(sc.particles.size());
    q.centre_mm = p;
    sc.particles.push_back(q);
  }
  synth::RenderParams rp = paper_like_render(31, 1.0, 0.0);
  rp.wall_level = kBackground + 0.5 * (kParticle - kBackground);
  rp.noise_sigma = 0.03 * (kParticle - kBackground);
  const auto grey = synth::render_slab(sc, rp, 0, sc.volume.shape.nz);
  const Spacing sp = Spacing::isotropic(1.0);
  const StarShape shape = StarShape::sphere(12.0);
  FloorFit floor;
  floor.z_vox = sc.volume.to_vox(Eigen::Vector3d(0, 0, 8.0)).z();
  floor.median_level = rp.wall_level;
  std::vector<Eigen::Vector3d> truth;
  for (const auto& p : sc.particles) truth.push_back(sc.volume.to_vox(p.centre_mm));
  double worst_first = 0, worst_refit = 0, worst_radius = 0;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    Mask foreign(grey.shape(), sp, {});
    for (index_t z = 0; z < grey.nz(); ++z)
      for (index_t y = 0; y < grey.ny(); ++y)
        for (index_t x = 0; x < grey.nx(); ++x) {
          const Eigen::Vector3d v{double(x), double(y), double(z)};
          bool m = double(z) <= floor.z_vox + 1.0;
          for (std::size_t j = 0; j < truth.size(); ++j) m = m || (j != i && (v - truth[j]).norm() <= 7.0);
          foreign(z, y, x) = m;
        }
    const SphereFit f = fit_sphere(grey.view(), {}, foreign.view(), 0.5 * (kBackground + kParticle), shape, sp,
                                   truth[i] + Eigen::Vector3d(0.4, -0.3, 0.2));
    ASSERT_EQ(f.flags.find("failed"), std::string::npos) << f.flags;
    std::vector<ContactBody> nb;
    for (std::size_t j = 0; j < truth.size(); ++j)
      if (j != i) {
        ContactBody k;
        k.centre_vox = truth[j];
        k.radius_vox = 6.0;
        nb.push_back(k);
      }
    SphereSurroundings s;
    s.neighbours = nb;
    s.floor = &floor;
    s.floor_level = floor.median_level;
    const SphereFit g = refine_sphere_with_neighbours(grey.view(), {}, MaskView{}, sp, f, s);
    EXPECT_TRUE(g.converged);
    worst_first = std::max(worst_first, (f.centre_vox - truth[i]).norm());
    worst_refit = std::max(worst_refit, (g.centre_vox - truth[i]).norm());
    worst_radius = std::max(worst_radius, std::abs(g.radius_vox - 6.0));
    // its covariance: the noise's (3 % of the contrast), a few thousandths of a voxel
    EXPECT_LT(std::sqrt(g.centre_cov_vox.trace()), 0.02);
  }
  std::printf("3 touching spheres on a light floor: worst centre error %.4f (masked) → %.4f voxel (modelled), "
              "radius %.4f\n", worst_first, worst_refit, worst_radius);
  EXPECT_LT(worst_refit, 0.03);
  EXPECT_LT(worst_radius, 0.03);
  EXPECT_GT(worst_first, 2.0 * worst_refit);  // what the model removes
  // bad input
  SphereFit bad;
  EXPECT_THROW(refine_sphere_with_neighbours(grey.view(), {}, MaskView{}, sp, bad, {}), ParameterError);
  SphereFit ok;
  ok.centre_vox = truth[0], ok.radius_mm = 6.0, ok.radius_vox = 6.0, ok.background_level = kBackground,
  ok.particle_level = kParticle;
  EXPECT_THROW(refine_sphere_with_neighbours(grey.view(), {}, MaskView{}, sp, ok, {}, {}, -1), ParameterError);
  Mask wrong(Shape{3, 3, 3}, sp, {});
  EXPECT_THROW(refine_sphere_with_neighbours(grey.view(), {}, wrong.view(), sp, ok, {}), ParameterError);
}

// A large sphere (d = 60 voxels: 70 000 band voxels) is fitted on a thinned band (MatchOptions::refine_max_voxels,
// every second lattice plane here): still within a few thousandths of a voxel at 10 % noise, its σ the thinned
// band's (≈ √2 × the full band's).
TEST(TemplateMatch, LargeSphereOnAThinnedBand) {
  const synth::RandomPackingParams pp = sphere_packing(Shape{72, 72, 72}, 6.0, 1, 9);
  const auto sc = synth::random_packing(pp);
  ASSERT_EQ(sc.particles.size(), 1u);
  const Eigen::Vector3d c = sc.volume.to_vox(sc.particles[0].centre_mm);
  const auto grey = synth::render_slab(sc, paper_like_render(41), 0, sc.volume.shape.nz);
  const double thr = 0.5 * (kBackground + kParticle);
  MatchOptions full;
  full.refine_max_voxels = 1000000;  // no thinning
  const SphereFit f = fit_sphere(grey.view(), {}, MaskView{}, thr, pp.shape, Spacing::isotropic(0.1),
                                 c + Eigen::Vector3d(0.5, -0.4, 0.3));
  const SphereFit g = fit_sphere(grey.view(), {}, MaskView{}, thr, pp.shape, Spacing::isotropic(0.1),
                                 c + Eigen::Vector3d(0.5, -0.4, 0.3), full);
  std::printf("d = 60 sphere: centre error %.4f (thinned) / %.4f (full) voxel, radius %.4f / %.4f, σ ratio %.2f\n",
              (f.centre_vox - c).norm(), (g.centre_vox - c).norm(), f.radius_vox - 30.0, g.radius_vox - 30.0,
              std::sqrt(f.centre_cov_vox.trace() / g.centre_cov_vox.trace()));
  EXPECT_TRUE(f.converged);
  EXPECT_EQ(f.flags.find("failed"), std::string::npos);
  EXPECT_LT((f.centre_vox - c).norm(), 0.015);
  EXPECT_LT(std::abs(f.radius_vox - 30.0), 0.015);
  const double ratio = std::sqrt(f.centre_cov_vox.trace() / g.centre_cov_vox.trace());
  EXPECT_GT(ratio, 1.2);  // the band was thinned ...
  EXPECT_LT(ratio, 1.7);  // ... by about half
}

// Each hexapod's own size (refine_pose_with_neighbours with fit_size): hexapods at 0.8, 1.0 and 1.2 × the nominal d
// and L (α kept, d = 10 voxels nominal, 10 % noise, blur 1), matched with the nominal template from a start 0.5
// voxel and 1° off, then refitted with their size free. d and L come back within a few hundredths of a voxel (measured
// max 0.026 / 0.077), inside 4 of their own σ (max 1.4), and the centre at least as well as the nominal template gives
// it. (Fitted on every band voxel, the creases where the arms meet included, d came out 0.1 voxel large.)
TEST(TemplateMatch, EachHexapodsOwnSizeIsFittedWithItsPose) {
  synth::Scene sc = hexapod_scene(12.0, 3.3, 9, Shape{110, 110, 110}, 4.0, 17);  // packed at the largest size
  ASSERT_GE(sc.particles.size(), 6u);
  const StarShape nominal = StarShape::hexapod(1.0, 3.3);
  const std::array<double, 3> scale{1.0, 1.2, 0.8};
  sc.shapes = {nominal, StarShape::hexapod(1.2, 1.2 * 3.3), StarShape::hexapod(0.8, 0.8 * 3.3)};
  for (std::size_t i = 0; i < sc.particles.size(); ++i) sc.particles[i].shape = int(i % 3);
  const auto grey = synth::render_slab(sc, paper_like_render(19), 0, sc.volume.shape.nz);
  const Spacing sp = Spacing::isotropic(0.1);
  const TemplateModel model = build_template(nominal, sp);
  const double thr = 0.5 * (kBackground + kParticle);
  std::vector<double> d_err, L_err, z_d, c_nom, c_own, o_nom, o_own;
  for (std::size_t i = 0; i < sc.particles.size(); ++i) {
    const auto& p = sc.particles[i];
    const Eigen::Vector3d c = sc.volume.to_vox(p.centre_mm);
    Pose init{c + Eigen::Vector3d(0.3, -0.3, 0.25),
              Eigen::AngleAxisd(M_PI / 180, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix() * p.R};
    const MatchResult m = match_template(grey.view(), {}, MaskView{}, thr, model, init);
    RefineOptions ro;
    ro.iterations = 12;
    ro.fit_size = true;
    const PoseRefinement f = refine_pose_with_neighbours(grey.view(), {}, MaskView{}, model, m.pose,
                                                         m.background_level, m.particle_level, {}, ro);
    ASSERT_TRUE(f.size.fitted) << i;
    const double s = scale[i % 3];
    d_err.push_back(std::abs(f.size.d_mm - s * 1.0) / 0.1);
    L_err.push_back(std::abs(f.size.L_mm - s * 3.3) / 0.1);
    z_d.push_back(std::abs(f.size.d_mm - s * 1.0) / std::sqrt(f.size.cov_mm2(0, 0)));
    c_nom.push_back((m.pose.centre_vox - c).norm());
    c_own.push_back((f.pose.centre_vox - c).norm());
    o_nom.push_back(orientation_error_deg(m.pose.R, p.R));
    o_own.push_back(orientation_error_deg(f.pose.R, p.R));
  }
  const Percentiles d = percentiles(d_err), L = percentiles(L_err), z = percentiles(z_d);
  const Percentiles cn = percentiles(c_nom), co = percentiles(c_own), on = percentiles(o_nom), oo = percentiles(o_own);
  std::printf("own size: |d| error med %.4f max %.4f vox, |L| med %.4f max %.4f vox, |d error|/σ med %.2f max %.2f; "
              "centre med %.3f → %.3f vox, orientation med %.3f → %.3f°\n",
              d.median, d.max, L.median, L.max, z.median, z.max, cn.median, co.median, on.median, oo.median);
  EXPECT_LE(d.max, 0.05);
  EXPECT_LE(L.max, 0.15);
  EXPECT_LE(z.max, 4.0);
  EXPECT_LE(co.median, 0.1);
  EXPECT_LE(co.max, 0.2);
  EXPECT_LE(oo.median, 0.12);  // the creases are left out of the size fit (refine_pose_with_neighbours): some precision
  EXPECT_LE(co.median, cn.median);
}
