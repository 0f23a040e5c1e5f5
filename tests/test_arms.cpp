// Tests of ct::fit_arms (arm line fits and bend angles): exact synthetic point sets (known line directions give
// exact angles; axis-parallel and degenerate sets; an arm with too few points is flagged, never NaN; uncertainty
// calibration on noisy lines), and rendered hexapods (synth renderer, blur σ = 1 voxel, noise 10 % of the contrast)
// against the synthetic truth (synth::true_bend_angles_deg on the same fit range), fitted with the TRUE pose.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "ct/arms.hpp"
#include "ct/distance.hpp"
#include "ct/error.hpp"
#include "ct/label.hpp"
#include "ct/skeleton.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/truth.hpp"
#include "ct/threshold.hpp"
#include "testutil.hpp"

namespace {

using namespace ct;
constexpr double kDeg = std::numbers::pi / 180.0;

using test::random_rotation;

// A unit vector turned from u by `deg` towards a random perpendicular direction.
Eigen::Vector3d tilt(const Eigen::Vector3d& u, double deg, std::mt19937_64& rng) {
  std::normal_distribution<double> n;
  Eigen::Vector3d r(n(rng), n(rng), n(rng));
  r = (r - r.dot(u) * u).normalized();
  return (std::cos(deg * kDeg) * u + std::sin(deg * kDeg) * r).normalized();
}

// Points every `step` voxels along c + t·u for t in [t0, t1].
void add_line(std::vector<Eigen::Vector3d>& pts, const Eigen::Vector3d& c, const Eigen::Vector3d& u, double t0,
              double t1, double step) {
  for (double t = t0; t <= t1 + 1e-12; t += step) pts.push_back(c + t * u);
}

double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const double x = q * double(v.size() - 1);
  const auto i = static_cast<std::size_t>(x);
  return i + 1 < v.size() ? v[i] + (x - double(i)) * (v[i + 1] - v[i]) : v[i];
}

// d = 10 voxels of 1 mm: h = L/2 − d/2.
const StarShape kHex = StarShape::hexapod(10.0, 100.0);
const Spacing kUnit{};

// ------------------------------------------------------------------------------------------- exact point sets ----

TEST(Arms, ExactLinesGiveExactAngles) {
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Matrix3d R = random_rotation(rng);
    const Eigen::Vector3d c(50.3, 49.1, 51.7);
    std::vector<Eigen::Vector3d> pts, u(6);
    for (int a = 0; a < 6; ++a) {
      u[a] = tilt(R * kHex.arms[a], 3.0 * (a + 1) / 6.0, rng);  // arms tilted by 0.5°..3° from the pose
      add_line(pts, c, u[a], 1.0, 45.0, 0.37);
    }
    const BendResult r = fit_arms(pts, c, R, kHex, kUnit);
    ASSERT_TRUE(r.ok()) << r.flags;
    EXPECT_EQ(r.flags, "");
    for (int a = 0; a < 6; ++a) {
      EXPECT_NEAR((r.arms[a].dir - u[a]).norm(), 0.0, 1e-9) << "arm " << a;
      EXPECT_NEAR(r.arms[a].rms_vox, 0.0, 1e-9);
      EXPECT_NEAR(r.arms[a].dir_sigma_rad, 0.0, 1e-9);
      EXPECT_NEAR(r.arms[a].angle_to_pose_deg, 3.0 * (a + 1) / 6.0, 1e-7);
      // the line passes through the centre: its point is on c + t u
      const Eigen::Vector3d q = r.arms[a].point_vox - c;
      EXPECT_NEAR((q - q.dot(u[a]) * u[a]).norm(), 0.0, 1e-9);
    }
    double sum = 0;
    for (std::size_t k = 0; k < 12; ++k) {
      const auto [a, b] = kHexapodArmPairs[k];
      const double want = 90.0 - std::acos(u[a].dot(u[b])) / kDeg;
      EXPECT_NEAR(r.bend_deg[k], want, 1e-7) << "pair " << k;
      EXPECT_NEAR(r.bend_sigma_deg[k], 0.0, 1e-7);
      sum += std::abs(want);
    }
    EXPECT_NEAR(r.theta_sum_deg, sum, 1e-6);
    EXPECT_DOUBLE_EQ(r.fit_from_mm, 5.0);  // d/2
    EXPECT_DOUBLE_EQ(r.fit_to_mm, 45.0);   // h
    EXPECT_DOUBLE_EQ(r.fit_from_vox, 5.0);
  }
}

TEST(Arms, KnownBendSignAndPairOrder) {
  // Arm 0 (+x) turned by 2° towards +y (arm 2): θ(0,2) = +2° (closing), θ(0,3) = −2°; the rest 0.
  const Eigen::Vector3d c(0, 0, 0);
  std::vector<Eigen::Vector3d> pts;
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  const Eigen::Vector3d u0(std::cos(2 * kDeg), std::sin(2 * kDeg), 0);
  for (int a = 0; a < 6; ++a) add_line(pts, c, a == 0 ? u0 : kHex.arms[a], 0.0, 45.0, 0.5);
  const BendResult r = fit_arms(pts, c, I, kHex, kUnit);
  const std::array<double, 12> want{2, -2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
  for (int k = 0; k < 12; ++k) EXPECT_NEAR(r.bend_deg[k], want[k], 1e-9) << k;
  EXPECT_NEAR(r.theta_sum_deg, 4.0, 1e-9);
}

TEST(Arms, AxisParallelLinesAndRawPoints) {
  // Lines along the lattice axes, pose = identity: every bin holds identical-x points; exact 0 everywhere; the same
  // with raw points (bin_vox = 0) and with an axis-parallel line offset from the centre (a shifted arm).
  for (double bin : {1.0, 0.0, 2.5}) {
    std::vector<Eigen::Vector3d> pts;
    const Eigen::Vector3d c(10, 20, 30);
    for (int a = 0; a < 6; ++a)
      add_line(pts, c + (a == 3 ? Eigen::Vector3d(0.4, 0, -0.7) : Eigen::Vector3d::Zero()), kHex.arms[a], 0, 50, 1.0);
    ArmOptions o;
    o.bin_vox = bin;
    const BendResult r = fit_arms(pts, c, Eigen::Matrix3d::Identity(), kHex, kUnit, o);
    ASSERT_TRUE(r.ok()) << r.flags;
    for (int k = 0; k < 12; ++k) EXPECT_EQ(r.bend_deg[k], 0.0) << k;
    for (int a = 0; a < 6; ++a) EXPECT_NEAR((r.arms[a].dir - kHex.arms[a]).norm(), 0.0, 1e-12);
    EXPECT_NEAR(r.arms[3].point_vox.x(), 10.4, 1e-9);
    EXPECT_NEAR(r.arms[3].point_vox.z(), 29.3, 1e-9);
    // raw points inside [5, 45] every voxel: 41 per arm
    if (bin == 0.0) EXPECT_EQ(r.arms[0].n_points, 41);
  }
}

TEST(Arms, TooFewPointsFlaggedNotNaN) {
  const Eigen::Vector3d c(0, 0, 0);
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  std::vector<Eigen::Vector3d> pts;
  for (int a = 0; a < 6; ++a)
    if (a == 3)
      add_line(pts, c, kHex.arms[a], 20.0, 21.0, 1.0);  // two bins: too few
    else if (a != 5)
      add_line(pts, c, tilt(kHex.arms[a], 1.0, *std::make_unique<std::mt19937_64>(a)), 0.0, 45.0, 1.0);
  // arm 5 has no points at all; and a point exactly at the centre is ignored
  pts.push_back(c);
  const BendResult r = fit_arms(pts, c, I, kHex, kUnit);
  EXPECT_FALSE(r.ok());
  EXPECT_EQ(r.flags, "arm3_unfitted|arm5_unfitted");
  EXPECT_FALSE(r.arms[3].ok);
  EXPECT_FALSE(r.arms[5].ok);
  EXPECT_EQ(r.arms[5].n_points, 0);
  EXPECT_EQ(r.arms[3].n_points, 2);
  EXPECT_EQ(r.arms[3].dir, kHex.arms[3]);  // the pose direction
  for (int k = 0; k < 12; ++k) {
    EXPECT_TRUE(std::isfinite(r.bend_deg[k])) << k;
    EXPECT_TRUE(std::isfinite(r.bend_sigma_deg[k])) << k;
    const auto [a, b] = kHexapodArmPairs[k];
    const bool unmeasured = a == 3 || b == 3 || a == 5 || b == 5;
    EXPECT_EQ(r.bend_sigma_deg[k] == kUnmeasuredSigmaDeg, unmeasured) << k;
  }
  // (3, 5) uses the two pose directions: exactly orthogonal
  EXPECT_EQ(r.bend_deg[11], 0.0);
  EXPECT_TRUE(std::isfinite(r.theta_sum_deg));

  // no points at all
  const BendResult e = fit_arms({}, c, I, kHex, kUnit);
  EXPECT_EQ(e.flags, "arm0_unfitted|arm1_unfitted|arm2_unfitted|arm3_unfitted|arm4_unfitted|arm5_unfitted");
  for (double b : e.bend_deg) EXPECT_EQ(b, 0.0);
}

TEST(Arms, DegenerateScatterIsUnfitted) {
  // Every point of arm 1 in the same place (one bin with many points, or raw duplicates): no direction.
  const Eigen::Vector3d c(0, 0, 0);
  std::vector<Eigen::Vector3d> pts;
  for (int a = 0; a < 6; ++a)
    if (a == 1)
      for (int i = 0; i < 10; ++i) pts.push_back(Eigen::Vector3d(-20, 0, 0));
    else
      add_line(pts, c, kHex.arms[a], 0.0, 45.0, 1.0);
  ArmOptions o;
  o.bin_vox = 0;
  const BendResult r = fit_arms(pts, c, Eigen::Matrix3d::Identity(), kHex, kUnit, o);
  EXPECT_EQ(r.flags, "arm1_unfitted");
  EXPECT_EQ(r.arms[1].n_points, 10);
}

TEST(Arms, NoisyLinesSigmaIsCalibrated) {
  // Gaussian scatter of σ = 0.3 voxel about exact lines: bend errors have the predicted spread
  // (≈ 95 % within 2σ_θ) and the predicted σ_u matches σ/√Σ(t − t̄)².
  std::mt19937_64 rng(11);
  std::normal_distribution<double> n;
  int within = 0, total = 0;
  std::vector<double> ratio;
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Matrix3d R = random_rotation(rng);
    const Eigen::Vector3d c(0, 0, 0);
    std::vector<Eigen::Vector3d> pts, u(6);
    for (int a = 0; a < 6; ++a) {
      u[a] = tilt(R * kHex.arms[a], 2.0, rng);
      for (double t = 5.25; t < 45; t += 1.0)
        pts.push_back(c + t * u[a] + 0.3 * Eigen::Vector3d(n(rng), n(rng), n(rng)));
    }
    const BendResult r = fit_arms(pts, c, R, kHex, kUnit);
    ASSERT_TRUE(r.ok());
    for (int a = 0; a < 6; ++a)
      ratio.push_back(r.arms[a].dir_sigma_rad / (0.3 / std::sqrt(40.0 * (40 * 40 - 1) / 12.0)));
    for (std::size_t k = 0; k < 12; ++k) {
      const auto [a, b] = kHexapodArmPairs[k];
      const double err = r.bend_deg[k] - (90.0 - std::acos(u[a].dot(u[b])) / kDeg);
      within += std::abs(err) <= 2 * r.bend_sigma_deg[k];
      ++total;
    }
  }
  EXPECT_NEAR(double(within) / total, 0.954, 0.025);
  EXPECT_NEAR(quantile(ratio, 0.5), 1.0, 0.05);
}

TEST(Arms, SpurIsTrimmed) {
  // A skeleton-like spur: four points 4 voxels off arm 2 at t ≈ 20 do not move the fit (trimming), and do without.
  const Eigen::Vector3d c(0, 0, 0);
  std::vector<Eigen::Vector3d> pts;
  for (int a = 0; a < 6; ++a) add_line(pts, c, kHex.arms[a], 0, 45, 1.0);
  for (int i = 0; i < 4; ++i) pts.push_back(Eigen::Vector3d(4.0 + 0.5 * i, 20.0 + 0.5, 0.0));
  ArmOptions o;
  o.bin_vox = 0;
  const BendResult r = fit_arms(pts, c, Eigen::Matrix3d::Identity(), kHex, kUnit, o);
  EXPECT_NEAR(r.bend_deg[0], 0.0, 1e-9);
  EXPECT_EQ(r.arms[2].n_points, 41);
  o.trim_iterations = 0;
  const BendResult u = fit_arms(pts, c, Eigen::Matrix3d::Identity(), kHex, kUnit, o);
  EXPECT_GT(std::abs(u.bend_deg[0]), 0.5);
}

TEST(Arms, AnisotropicSpacing) {
  // Points given in voxels of spacing (z 2, y 1, x 0.5) mm; the physical lines are known; the fit is in mm.
  const Spacing sp{2.0, 1.0, 0.5};
  std::mt19937_64 rng(3);
  const Eigen::Matrix3d R = random_rotation(rng);
  const Eigen::Vector3d c_mm(40, 50, 60), s(0.5, 1.0, 2.0);
  std::vector<Eigen::Vector3d> pts, u(6);
  for (int a = 0; a < 6; ++a) {
    u[a] = tilt(R * kHex.arms[a], 1.5, rng);
    for (double t = 0; t <= 45; t += 0.25) pts.push_back((c_mm + t * u[a]).cwiseQuotient(s));
  }
  ArmOptions o;
  o.bin_vox = 2;  // 1 mm bins
  const BendResult r = fit_arms(pts, c_mm.cwiseQuotient(s), R, kHex, sp, o);
  ASSERT_TRUE(r.ok()) << r.flags;
  for (std::size_t k = 0; k < 12; ++k) {
    const auto [a, b] = kHexapodArmPairs[k];
    EXPECT_NEAR(r.bend_deg[k], 90.0 - std::acos(u[a].dot(u[b])) / kDeg, 1e-7);
  }
  EXPECT_DOUBLE_EQ(r.fit_from_vox, 10.0);  // 5 mm in x voxels of 0.5 mm
}

TEST(Arms, ShapesAndRanges) {
  const Eigen::Vector3d c(0, 0, 0);
  const BendResult s =
      fit_arms({Eigen::Vector3d(1, 2, 3)}, c, Eigen::Matrix3d::Identity(), StarShape::sphere(3), kUnit);
  EXPECT_EQ(s.flags, "sphere");
  EXPECT_TRUE(s.arms.empty());
  // a four-armed star: fitted arm by arm, no bend angles
  StarShape star = kHex;
  star.arms.resize(4);
  std::vector<Eigen::Vector3d> pts;
  for (int a = 0; a < 4; ++a) add_line(pts, c, star.arms[a], 0, 45, 1.0);
  const BendResult st = fit_arms(pts, c, Eigen::Matrix3d::Identity(), star, kUnit);
  EXPECT_EQ(st.flags, "not_hexapod");
  ASSERT_EQ(st.arms.size(), 4u);
  for (const auto& a : st.arms) EXPECT_TRUE(a.ok);
  // short arms (α = 1.8 ≤ 2): [0, h], flagged; the truth's rule
  const StarShape stub = StarShape::hexapod(10, 18);
  const FitRange fr = arm_fit_range(stub);
  EXPECT_TRUE(fr.short_arms);
  EXPECT_DOUBLE_EQ(fr.from_mm, 0.0);
  EXPECT_DOUBLE_EQ(fr.to_mm, 4.0);
  // explicit ranges
  ArmOptions o;
  o.fit_from_mm = 7;
  o.fit_to_mm = 30;
  EXPECT_DOUBLE_EQ(arm_fit_range(kHex, o).from_mm, 7.0);
  EXPECT_DOUBLE_EQ(arm_fit_range(kHex, o).to_mm, 30.0);
  o = {};
  o.fit_from_d = 1.0;
  o.fit_to_h = 0.9;
  EXPECT_DOUBLE_EQ(arm_fit_range(kHex, o).from_mm, 10.0);
  EXPECT_DOUBLE_EQ(arm_fit_range(kHex, o).to_mm, 40.5);
}

TEST(Arms, BadParametersThrow) {
  const Eigen::Vector3d c(0, 0, 0);
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  auto with = [](auto f) {
    ArmOptions o;
    f(o);
    return o;
  };
  EXPECT_THROW(fit_arms({}, c, I, kHex, kUnit, with([](ArmOptions& o) { o.min_bins = 2; })), ParameterError);
  EXPECT_THROW(fit_arms({}, c, I, kHex, kUnit, with([](ArmOptions& o) { o.bin_vox = -1; })), ParameterError);
  EXPECT_THROW(fit_arms({}, c, I, kHex, kUnit, with([](ArmOptions& o) { o.fit_to_h = 0; })), ParameterError);
  EXPECT_THROW(fit_arms({}, c, I, kHex, kUnit, with([](ArmOptions& o) { o.fit_from_mm = NAN; })), ParameterError);
  EXPECT_THROW(fit_arms({}, c, I, kHex, kUnit, with([](ArmOptions& o) {
                          o.fit_from_mm = 5;
                          o.fit_to_mm = 4;
                        })),
               ParameterError);
  EXPECT_THROW(fit_arms({}, Eigen::Vector3d(NAN, 0, 0), I, kHex, kUnit), ParameterError);
  const std::vector<double> w{1.0};
  EXPECT_THROW(fit_arms({}, c, I, kHex, kUnit, {}, w), ParameterError);
  try {
    fit_arms({}, c, I, kHex, kUnit, with([](ArmOptions& o) { o.min_bins = 1; }));
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("min_bins"), std::string::npos);
  }
}

TEST(Arms, ArmGreyPointsSelection) {
  // A uniform grey crop (every voxel at the particle level) and a straight core along +x only: the sparse selection
  // is exactly the voxels with t = x − c in [d/2, h] within the radius of the axis (and none for the other arms,
  // which have no core); the label crop drops voxels of another label; bad radii throw.
  const Shape sh{21, 21, 80};
  Volume<std::uint16_t> g(sh, std::uint16_t(1000), Spacing{}, Offset{0, 0, 0});
  const Eigen::Vector3d c(10, 10, 10);
  std::vector<Eigen::Vector3d> core;
  for (int x = 10; x < 60; ++x) core.emplace_back(x, 10, 10);
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  const WeightedPoints w = arm_grey_points(g.view(), core, c, I, kHex, kUnit, 3.0, 0.0, 1000.0);
  index_t want = 0;
  for (int x = 0; x < 80; ++x)
    for (int y = 0; y < 21; ++y)
      for (int z = 0; z < 21; ++z) {
        const double t = x - 10.0, r2 = (y - 10.0) * (y - 10.0) + (z - 10.0) * (z - 10.0);
        want += t >= 5 && t <= 45 && r2 <= 9 && t > std::sqrt(r2);  // the last: assigned to arm 0 (largest projection)
      }
  EXPECT_EQ(index_t(w.points_vox.size()), want);
  for (double x : w.weights) EXPECT_EQ(x, 1.0);
  const BendResult r = fit_arms(w.points_vox, c, I, kHex, kUnit, {}, w.weights);
  EXPECT_TRUE(r.arms[0].ok);
  EXPECT_NEAR((r.arms[0].dir - Eigen::Vector3d::UnitX()).norm(), 0.0, 1e-12);
  Volume<std::uint32_t> L(sh, Spacing{}, Offset{});
  L(10, 10, 30) = 2;  // another particle's core voxel on the axis
  L(10, 11, 30) = 1;  // our own label: kept
  const WeightedPoints wl = arm_grey_points(g.view(), core, c, I, kHex, kUnit, 3.0, 0.0, 1000.0, {}, L.view(), 1);
  EXPECT_EQ(wl.points_vox.size() + 1, w.points_vox.size());
  EXPECT_THROW(arm_grey_points(g.view(), core, c, I, kHex, kUnit, 0.0), ParameterError);
  EXPECT_THROW(arm_grey_points(g.view(), core, c, I, kHex, kUnit, NAN), ParameterError);
}

TEST(Arms, PointsOfMasksAndLabels) {
  Mask m(Shape{3, 4, 5});
  m(1, 2, 3) = 1;
  m(2, 0, 4) = 1;
  const MaskView crop = m.view().crop({1, 1, 2}, {2, 3, 3});
  const Volume<std::uint8_t> sub = Volume<std::uint8_t>::copy_of(crop);  // keeps the offset (1, 1, 2)
  const auto p = mask_points_vox(sub);
  ASSERT_EQ(p.size(), 1u);
  EXPECT_EQ(p[0], Eigen::Vector3d(3, 2, 1));  // (x, y, z) = (k, j, i) of the parent
  const auto q = mask_points_vox(m);
  ASSERT_EQ(q.size(), 2u);
  EXPECT_EQ(q[1], Eigen::Vector3d(4, 0, 2));
  Volume<std::uint32_t> L(Shape{2, 2, 2}, Spacing{}, Offset{10, 20, 30});
  L(1, 0, 1) = 7;
  L(0, 1, 0) = 3;
  const auto l = label_points_vox(L, 7);
  ASSERT_EQ(l.size(), 1u);
  EXPECT_EQ(l[0], Eigen::Vector3d(31, 20, 11));
}

// ------------------------------------------------------------------------------------------ rendered hexapods ----

struct Rendered {
  StarShape shape;
  std::vector<synth::ArmBend> bends;
  Eigen::Vector3d centre_vox;
  Eigen::Matrix3d R;
  Spacing spacing;
  Mask core;
  Volume<std::uint16_t> grey;
};

// One hexapod (d_vox voxels of 0.3 mm, α) at a random pose and sub-voxel centre, arms bent at random (tip angle
// uniform in ±max_bend, random direction ⟂ the arm, straight part uniform in [0, h/2]), rendered alone with blur
// σ = 1 voxel and noise σ = 10 % of the contrast, Otsu, eroded by d/3.
Rendered render_one(double alpha, double d_vox, double max_bend, std::uint64_t seed) {
  const double vox = 0.3;
  Rendered P;
  P.shape = StarShape::hexapod(d_vox * vox, alpha * d_vox * vox);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> nd;
  std::uniform_real_distribution<double> u(0, 1);
  P.R = random_rotation(rng);
  const double h = P.shape.arm_half_length_mm();
  for (int a = 0; a < 6; ++a) {
    synth::ArmBend b;
    b.tip_angle_deg = max_bend * (2 * u(rng) - 1);
    const Eigen::Vector3d arm = P.shape.arms[a];
    const Eigen::Vector3d r(nd(rng), nd(rng), nd(rng));
    b.bend_dir_body = (r - r.dot(arm) * arm).normalized();
    b.start_mm = 0.5 * h * u(rng);
    P.bends.push_back(b);
  }
  synth::Scene s;
  s.shapes = {P.shape};
  const index_t n = static_cast<index_t>(std::ceil(bounding_radius_mm(P.shape) * 2 / vox)) + 10;
  s.volume.shape = {n, n, n};
  s.volume.voxel_mm = vox;
  synth::SceneParticle sp;
  sp.R = P.R;
  sp.bends = P.bends;
  sp.centre_mm = Eigen::Vector3d::Constant(0.5 * double(n - 1) * vox) +
                 Eigen::Vector3d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5) * vox;
  s.particles = {sp};
  P.centre_vox = s.volume.to_vox(sp.centre_mm);
  P.spacing = Spacing::isotropic(vox);
  synth::RenderParams rp;
  rp.blur_sigma_vox = 1.0;
  rp.noise_sigma = 0.1 * (rp.particle_level - rp.background_level);
  rp.seed = seed;
  P.grey = synth::render_slab(s, rp, 0, n);
  const Mask mask = binarize(P.grey.view(), otsu_threshold(P.grey.view()));
  P.core = erode(mask, Radius::vox(d_vox / 3.0));
  return P;
}

enum class Points { grey, core, skeleton, grey_sparse };

struct Errors {
  std::vector<double> err;  // |θ − θ_true| over particles × 12
  double max_abs_theta = 0;
  int unfitted = 0;
};

// The errors of each kind of points in `which`, from the same renders. pose_deg, pose_vox: the pose handed to
// fit_arms is off by this rotation (random axis) and shift (random direction), about what the pose stage leaves.
std::vector<Errors> measure(double alpha, double d_vox, double max_bend, int n, const std::vector<Points>& which,
                            std::uint64_t seed0, double pose_deg = 0, double pose_vox = 0) {
  std::vector<Errors> E(which.size());
  std::mt19937_64 rng(seed0 ^ 0x5eed);
  std::normal_distribution<double> nd;
  for (int i = 0; i < n; ++i) {
    Rendered P = render_one(alpha, d_vox, max_bend, seed0 + std::uint64_t(i));
    const Eigen::Vector3d ax = Eigen::Vector3d(nd(rng), nd(rng), nd(rng)).normalized();
    const Eigen::Vector3d dc = Eigen::Vector3d(nd(rng), nd(rng), nd(rng)).normalized();
    const Eigen::Matrix3d R_true = P.R;
    P.R = Eigen::AngleAxisd(pose_deg * kDeg, ax).toRotationMatrix() * R_true;
    P.centre_vox += pose_vox * dc;
    for (std::size_t w = 0; w < which.size(); ++w) {
      BendResult r;
      if (which[w] == Points::grey) {
        const WeightedPoints g = particle_grey_points(P.grey.view(), P.core.view(), d_vox / 3.0 + 2.0);
        r = fit_arms(g.points_vox, P.centre_vox, P.R, P.shape, P.spacing, {}, g.weights);
      } else if (which[w] == Points::grey_sparse) {
        const WeightedPoints g = arm_grey_points(P.grey.view(), mask_points_vox(P.core), P.centre_vox, P.R, P.shape,
                                                 P.spacing, d_vox / 2 + 2.0);
        r = fit_arms(g.points_vox, P.centre_vox, P.R, P.shape, P.spacing, {}, g.weights);
      } else if (which[w] == Points::core) {
        r = fit_arms(mask_points_vox(P.core), P.centre_vox, P.R, P.shape, P.spacing);
      } else {
        r = fit_arms(mask_points_vox(skeletonize(P.core)), P.centre_vox, P.R, P.shape, P.spacing);
      }
      const auto truth = synth::true_bend_angles_deg(P.shape, P.bends, r.fit_from_mm, r.fit_to_mm, 4000);
      for (int k = 0; k < 12; ++k) {
        EXPECT_TRUE(std::isfinite(r.bend_deg[k]));
        E[w].err.push_back(std::abs(r.bend_deg[k] - truth[k]));
        E[w].max_abs_theta = std::max(E[w].max_abs_theta, std::abs(r.bend_deg[k]));
      }
      for (const auto& a : r.arms) E[w].unfitted += !a.ok;
    }
  }
  return E;
}

void report(const char* what, const Errors& E) {
  std::printf("%s: %zu angles, |error| median %.3f°, p95 %.3f°, max %.3f°; max |θ| %.3f°\n", what, E.err.size(),
              quantile(E.err, 0.5), quantile(E.err, 0.95), quantile(E.err, 1.0), E.max_abs_theta);
}

TEST(ArmsRendered, BentAlpha10GreyMeetsTarget) {
  const auto E = measure(10.0, 10.0, 8.0, 10, {Points::grey, Points::core, Points::skeleton, Points::grey_sparse}, 100);
  report("α = 10, d = 10, bends ±8°, grey", E[0]);
  EXPECT_EQ(E[0].unfitted, 0);
  EXPECT_LE(quantile(E[0].err, 0.5), 0.15);
  EXPECT_LE(quantile(E[0].err, 0.95), 0.4);
  // The binary alternatives, measured worse (bench/results/arms.md); bounds guard against regressions.
  report("α = 10, d = 10, bends ±8°, core", E[1]);
  EXPECT_LE(quantile(E[1].err, 0.5), 0.25);
  EXPECT_LE(quantile(E[1].err, 0.95), 0.7);
  report("α = 10, d = 10, bends ±8°, skeleton", E[2]);
  EXPECT_EQ(E[2].unfitted, 0);
  EXPECT_LE(quantile(E[2].err, 0.5), 0.5);
  EXPECT_LE(quantile(E[2].err, 0.95), 1.5);
  // the sparse grey selection (no distance map) meets the target too
  report("α = 10, d = 10, bends ±8°, grey (sparse)", E[3]);
  EXPECT_EQ(E[3].unfitted, 0);
  EXPECT_LE(quantile(E[3].err, 0.5), 0.15);
  EXPECT_LE(quantile(E[3].err, 0.95), 0.4);
}

TEST(ArmsRendered, StraightAlpha10GreyGivesSmallTheta) {
  const Errors E = measure(10.0, 10.0, 0.0, 10, {Points::grey}, 200)[0];
  report("α = 10, d = 10, straight, grey", E);
  EXPECT_LE(quantile(E.err, 0.5), 0.15);
  EXPECT_LE(quantile(E.err, 0.95), 0.4);
  EXPECT_LE(E.max_abs_theta, 0.6);
}

TEST(ArmsRendered, BentAlpha6p7GreyMeetsTarget) {
  const auto E2 = measure(6.7, 10.0, 8.0, 10, {Points::grey, Points::grey_sparse}, 300);
  for (const Errors& E : E2) {
    report(&E == &E2[0] ? "α = 6.7, d = 10, bends ±8°, grey" : "α = 6.7, d = 10, bends ±8°, grey (sparse)", E);
    EXPECT_LE(quantile(E.err, 0.5), 0.15);
    EXPECT_LE(quantile(E.err, 0.95), 0.4);
  }
}

TEST(ArmsRendered, BentAlpha3p3GreyMeetsTargetAtD30) {
  // α = 3.3 fits only h − d/2 = 0.65 d of each arm: at d = 10 voxels that is 6.5 voxels (median error 0.8°,
  // bench/results/arms.md); at d = 30 (20 voxels) the target holds.
  const Errors E = measure(3.3, 30.0, 8.0, 10, {Points::grey}, 500)[0];
  report("α = 3.3, d = 30, bends ±8°, grey", E);
  EXPECT_LE(quantile(E.err, 0.5), 0.15);
  EXPECT_LE(quantile(E.err, 0.95), 0.4);
}

TEST(ArmsRendered, PoseErrorOfThePoseStage) {
  // The pose off by 0.3° and 0.5 voxel (the pose stage's 95th-percentile targets) still meets the bend target.
  const Errors E = measure(10.0, 10.0, 8.0, 10, {Points::grey}, 600, 0.3, 0.5)[0];
  report("α = 10, d = 10, bends ±8°, grey, pose off by 0.3° / 0.5 vox", E);
  EXPECT_LE(quantile(E.err, 0.5), 0.15);
  EXPECT_LE(quantile(E.err, 0.95), 0.4);
}

TEST(ArmsRendered, TouchingNeighbourIsExcluded) {
  // Two bent α = 10 hexapods side by side: B beyond A's tip, its arm 1 running back along A's arm 0 one voxel away
  // (axes d + 1 voxel apart over t ∈ [d, h] of A's arm; at gap 0 the blurred neck survives the erosion and the two
  // are one component, the candidate stage's case). Rendered together, Otsu, eroded, labelled; each is fitted from
  // its label (the other core excluded: particle_grey_points on the label crop) and compared with its truth.
  // Without the exclusion the neighbour's grey pulls A's arm 0 and B's arm 1 towards each other.
  const double vox = 0.3, d_vox = 10;
  const StarShape shape = StarShape::hexapod(d_vox * vox, 10 * d_vox * vox);
  const double h = shape.arm_half_length_mm(), d = shape.d_mm;
  std::mt19937_64 rng(77);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> nd;
  const Eigen::Matrix3d RA = random_rotation(rng);
  const Eigen::Vector3d e0 = RA.col(0), n = RA.col(1);
  synth::Scene s;
  s.shapes = {shape};
  s.volume.voxel_mm = vox;
  synth::SceneParticle A, B;
  A.id = 0;
  B.id = 1;
  A.R = RA;
  B.R = RA;
  A.centre_mm = Eigen::Vector3d::Zero();
  B.centre_mm = (h + d + 2 * vox) * e0 + (d + vox) * n;
  for (auto* p : {&A, &B})
    for (int a = 0; a < 6; ++a) {
      synth::ArmBend b;
      b.tip_angle_deg = 4.0 * (2 * u(rng) - 1);
      const Eigen::Vector3d arm = shape.arms[a];
      const Eigen::Vector3d r(nd(rng), nd(rng), nd(rng));
      b.bend_dir_body = (r - r.dot(arm) * arm).normalized();
      b.tip_angle_deg = 2.0 * (2 * u(rng) - 1);
      b.start_mm = 0.5 * h;
      p->bends.push_back(b);
    }
  // the volume: both bounding balls + 5 voxels
  Eigen::Vector3d lo = A.centre_mm.cwiseMin(B.centre_mm).array() - (0.5 * shape.L_mm + 5 * vox);
  Eigen::Vector3d hi = A.centre_mm.cwiseMax(B.centre_mm).array() + (0.5 * shape.L_mm + 5 * vox);
  s.volume.origin_mm = lo;
  const Eigen::Vector3d ext = (hi - lo) / vox;
  s.volume.shape = {index_t(std::ceil(ext.z())) + 1, index_t(std::ceil(ext.y())) + 1, index_t(std::ceil(ext.x())) + 1};
  s.particles = {A, B};
  const synth::Truth truth = synth::compute_truth(s);
  ASSERT_FALSE(truth.pairs.empty());
  EXPECT_LT(truth.pairs[0].gap_vox, 1.01);  // about one voxel apart (the bends bring them a little closer)
  EXPECT_GT(truth.pairs[0].gap_vox, 0.5);
  synth::RenderParams rp;
  rp.blur_sigma_vox = 1.0;
  rp.noise_sigma = 0.1 * (rp.particle_level - rp.background_level);
  rp.seed = 5;
  const auto grey = synth::render_slab(s, rp, 0, s.volume.shape.nz);
  const Mask core = erode(binarize(grey.view(), otsu_threshold(grey.view())), Radius::vox(d_vox / 3));
  const Labels L = label(core);
  ASSERT_EQ(L.n_components, 2);  // the erosion separated them
  double worst = 0, worst_plain = 0;
  for (int q = 0; q < 2; ++q) {
    const auto& t = truth.particles[q];
    const Eigen::Vector3d c = t.centre_vox;
    const std::uint32_t id =
        L.labels(index_t(std::lround(c.z())), index_t(std::lround(c.y())), index_t(std::lround(c.x())));
    ASSERT_NE(id, 0u);
    const WeightedPoints g = particle_grey_points(grey.view(), L.labels.view(), id, d_vox / 3 + 2);
    EXPECT_NEAR(g.background, rp.background_level, 0.03 * (rp.particle_level - rp.background_level));
    EXPECT_NEAR(g.particle, rp.particle_level, 0.03 * (rp.particle_level - rp.background_level));
    const BendResult r = fit_arms(g.points_vox, c, t.R, shape, Spacing::isotropic(vox), {}, g.weights);
    ASSERT_TRUE(r.ok()) << r.flags;
    EXPECT_DOUBLE_EQ(r.fit_from_mm, t.fit_from_mm);  // the truth's default range, d/2 .. h
    EXPECT_DOUBLE_EQ(r.fit_to_mm, t.fit_to_mm);
    // the same particle without the neighbour's exclusion: its core only
    Mask own(core.shape());
    for (index_t v = 0; v < own.size(); ++v) own[v] = L.labels[v] == id;
    const WeightedPoints gp = particle_grey_points(grey.view(), own.view(), d_vox / 3 + 2);
    const BendResult rp2 = fit_arms(gp.points_vox, c, t.R, shape, Spacing::isotropic(vox), {}, gp.weights);
    for (int k = 0; k < 12; ++k) {
      worst = std::max(worst, std::abs(r.bend_deg[k] - t.bend_deg[k]));
      worst_plain = std::max(worst_plain, std::abs(rp2.bend_deg[k] - t.bend_deg[k]));
    }
  }
  std::printf("side-by-side pair: max |bend error| %.3f° with the neighbour excluded, %.3f° without\n", worst,
              worst_plain);
  EXPECT_LE(worst, 0.4);
  EXPECT_GT(worst_plain, 2 * worst);
}

}  // namespace
