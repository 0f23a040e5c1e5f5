// fit_arm_cylinders (ct/arm_cylinders.hpp): each arm's blurred cylinder fitted to the grey image, scored against
// the renderer's truth (synth::true_bend_angles_deg on the same fit range) at the TRUE pose: exact on noise-free
// renders, the bend targets (median 0.15°, p95 0.4°) with blur σ = 1 and noise 10 % at d = 10 voxels, a
// touching neighbour in the model instead of in the arm, sensible σ's, and clear errors for bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "ct/arm_cylinders.hpp"
#include "ct/error.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/truth.hpp"
#include "testutil.hpp"

using namespace ct;
using test::random_rotation;

namespace {

constexpr double kVox = 0.3;

struct One {
  StarShape shape;
  synth::SceneParticle p;
  Eigen::Vector3d centre_vox;
  Volume<std::uint16_t> grey;
  synth::RenderParams rp;
};

// One hexapod of d_vox voxels and aspect α at a random pose and sub-voxel centre; arms bent at random (tip angle
// uniform in ±max_bend_deg, random direction, straight part uniform in [0, h/2]) when max_bend_deg > 0.
One render(double alpha, double d_vox, double max_bend_deg, double noise, std::uint64_t seed) {
  One o;
  o.shape = StarShape::hexapod(d_vox * kVox, alpha * d_vox * kVox);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> nd;
  o.p.R = random_rotation(rng);
  for (int a = 0; a < 6 && max_bend_deg > 0; ++a) {
    synth::ArmBend b;
    b.tip_angle_deg = max_bend_deg * (2 * u(rng) - 1);
    const Eigen::Vector3d arm = o.shape.arms[a], r(nd(rng), nd(rng), nd(rng));
    b.bend_dir_body = (r - r.dot(arm) * arm).normalized();
    b.start_mm = 0.5 * o.shape.arm_half_length_mm() * u(rng);
    o.p.bends.push_back(b);
  }
  synth::RenderParams& rp = o.rp;
  rp.blur_sigma_vox = 1.0;
  rp.noise_sigma = noise * (rp.particle_level - rp.background_level);
  rp.seed = seed;
  const Eigen::Vector3d shift(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
  synth::Alone al = synth::render_alone(o.shape, o.p.R, o.p.bends, kVox, shift, rp);
  o.p = al.scene.particles[0];
  o.centre_vox = al.centre_vox;
  o.grey = std::move(al.grey);
  return o;
}

struct Scores {
  std::vector<double> err, z;  // |θ − θ_true|, and the same over the reported σ
  int unfitted = 0;
};

Scores score(double alpha, double d_vox, double max_bend_deg, double noise, int n, std::uint64_t seed0,
             const CylinderFitOptions& options = {}) {
  Scores S;
  for (int i = 0; i < n; ++i) {
    const One o = render(alpha, d_vox, max_bend_deg, noise, seed0 + std::uint64_t(i));
    const BendResult r = fit_arm_cylinders(o.grey.view(), {}, o.centre_vox, o.p.R, o.shape, Spacing::isotropic(kVox),
                                           o.rp.background_level, o.rp.particle_level, {}, options);
    const auto truth = synth::true_bend_angles_deg(o.shape, o.p.bends, r.fit_from_mm, r.fit_to_mm, 4000);
    for (int k = 0; k < 12; ++k) {
      EXPECT_TRUE(std::isfinite(r.bend_deg[k]));
      S.err.push_back(std::abs(r.bend_deg[k] - truth[k]));
      S.z.push_back(S.err.back() / r.bend_sigma_deg[k]);
    }
    for (const ArmFit& a : r.arms) S.unfitted += !a.ok;
    EXPECT_LT((r.centre_vox - o.centre_vox).norm(), 0.1) << "the refined centre stays at the true one";
  }
  return S;
}

double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, std::size_t(q * double(v.size())))];
}

}  // namespace

TEST(ArmCylinders, NoiseFreeStraightArmsAreExact) {
  // The model is the renderer's image to first order in σ/r: straight arms come out straight.
  const Scores S = score(3.3, 10, 0, 0, 6, 100);
  EXPECT_EQ(S.unfitted, 0);
  EXPECT_LT(quantile(S.err, 0.5), 0.02);
  EXPECT_LT(quantile(S.err, 1.0), 0.05);
}

TEST(ArmCylinders, NoiseFreeBentArmsFollowTheTruth) {
  // Arcs from a random start s₀ ∈ [0, h/2]: the model's straight part is fitted too (measured 0.015° / 0.05°
  // median / p95 on the bench's renders); held at the centre (a parabola from c) it is 4× worse (0.061° / 0.23°).
  const Scores S = score(6.7, 10, 8, 0, 6, 200);
  EXPECT_EQ(S.unfitted, 0);
  EXPECT_LT(quantile(S.err, 0.5), 0.03);
  EXPECT_LT(quantile(S.err, 0.95), 0.1);
  CylinderFitOptions held;
  held.bend_start_chi2 = std::numeric_limits<double>::infinity();
  const Scores H = score(6.7, 10, 8, 0, 6, 200, held);
  EXPECT_GT(quantile(H.err, 0.5), 2 * quantile(S.err, 0.5));
}

TEST(ArmCylinders, ShortArmsMeetTheBendTargetAtD10) {
  // α = 3.3 at d = 10 voxels: 6.5 voxels of arm between the junction and the cap centre (measured 0.136° / 0.32°;
  // the grey-point line fits give about 0.7° median here).
  const Scores S = score(3.3, 10, 0, 0.1, 10, 100);
  EXPECT_LE(quantile(S.err, 0.5), 0.15);
  EXPECT_LE(quantile(S.err, 0.95), 0.4);
  // the reported σ is the right size: |error|/σ has the median of a half-normal (0.67) within a factor 2
  EXPECT_GT(quantile(S.z, 0.5), 0.33);
  EXPECT_LT(quantile(S.z, 0.5), 1.35);
}

TEST(ArmCylinders, BentArmsMeetTheBendTarget) {
  const Scores S = score(6.7, 10, 8, 0.1, 6, 300);
  EXPECT_LE(quantile(S.err, 0.5), 0.15);
  EXPECT_LE(quantile(S.err, 0.95), 0.4);
  // the σ through the curved fit's covariance (s₀ included where it was freed) is the right size
  EXPECT_GT(quantile(S.z, 0.5), 0.33);
  EXPECT_LT(quantile(S.z, 0.5), 1.35);
}

TEST(ArmCylinders, RigidRootsFromTheTruePose) {
  // each arm along the body's axis, only its bend fitted: from the true pose the bends of α = 6.7 at 10 % noise come
  // closer to their bound than with each root free (bench_arm_cylinders' seeds: 0.048° / 0.17° against 0.078° /
  // 0.24°, the bound 0.051° / 0.148°; these seeds, measured 0.057° / 0.162° against 0.070° / 0.214°)
  CylinderFitOptions rigid;
  rigid.rigid_roots = true;
  const Scores S = score(6.7, 10, 8, 0.1, 12, 300, rigid);
  const Scores F = score(6.7, 10, 8, 0.1, 12, 300);
  EXPECT_EQ(S.unfitted, 0);
  EXPECT_LT(quantile(S.err, 0.5), quantile(F.err, 0.5));
  EXPECT_LT(quantile(S.err, 0.95), quantile(F.err, 0.95));
}

TEST(ArmCylinders, RigidRootsKeepStraightArmsStraight) {
  // Straight arms come out straight by construction where the score test finds no curvature: this fails when it
  // calls half of them curved (and runs the rigid-roots path under the sanitizers: the test above is Release-only)
  CylinderFitOptions rigid;
  rigid.rigid_roots = true;
  const Scores T = score(3.3, 10, 0, 0.1, 6, 100, rigid);
  EXPECT_EQ(T.unfitted, 0);
  EXPECT_LT(quantile(T.err, 0.5), 1e-9);
}

TEST(ArmCylinders, TouchingNeighbourInTheModel) {
  // B's arm 1 runs back along A's arm 0 with the surfaces touching (axes d apart, straight arms), noise-free: with
  // B in the model A's bends stay exact; without it B's halo and body pull A's arm 0 towards B.
  const StarShape shape = StarShape::hexapod(10 * kVox, 6.7 * 10 * kVox);
  const double h = shape.arm_half_length_mm(), d = shape.d_mm;
  std::mt19937_64 rng(7);
  const Eigen::Matrix3d R = random_rotation(rng);
  synth::Scene s;
  s.shapes = {shape};
  s.volume.voxel_mm = kVox;
  synth::SceneParticle A, B;
  A.id = 0;
  B.id = 1;
  A.R = B.R = R;
  A.centre_mm = Eigen::Vector3d::Zero();
  B.centre_mm = (h + d + 2 * kVox) * R.col(0) + d * R.col(1);
  const Eigen::Vector3d lo = A.centre_mm.cwiseMin(B.centre_mm).array() - (0.5 * shape.L_mm + 5 * kVox);
  const Eigen::Vector3d hi = A.centre_mm.cwiseMax(B.centre_mm).array() + (0.5 * shape.L_mm + 5 * kVox);
  s.volume.origin_mm = lo;
  const Eigen::Vector3d ext = (hi - lo) / kVox;
  s.volume.shape = {index_t(std::ceil(ext.z())) + 1, index_t(std::ceil(ext.y())) + 1, index_t(std::ceil(ext.x())) + 1};
  s.particles = {A, B};
  const synth::Truth truth = synth::compute_truth(s);
  ASSERT_FALSE(truth.pairs.empty());
  EXPECT_LT(truth.pairs[0].gap_vox, 0.01);  // touching
  synth::RenderParams rp;
  rp.blur_sigma_vox = 1.0;
  const auto grey = synth::render_slab(s, rp, 0, s.volume.shape.nz);
  Pose pb;
  pb.centre_vox = s.volume.to_vox(B.centre_mm);
  pb.R = R;
  const ContactBody body_b = body_from_pose(1, pb, shape, kVox);
  const Eigen::Vector3d ca = s.volume.to_vox(A.centre_mm);
  const Spacing sp = Spacing::isotropic(kVox);
  const BendResult with = fit_arm_cylinders(grey.view(), {}, ca, R, shape, sp, rp.background_level,
                                            rp.particle_level, {}, {}, std::span<const ContactBody>(&body_b, 1));
  const BendResult without =
      fit_arm_cylinders(grey.view(), {}, ca, R, shape, sp, rp.background_level, rp.particle_level);
  ASSERT_TRUE(with.ok()) << with.flags;
  double worst_with = 0, worst_without = 0;
  for (int k = 0; k < 12; ++k) {
    worst_with = std::max(worst_with, std::abs(with.bend_deg[k]));
    worst_without = std::max(worst_without, std::abs(without.bend_deg[k]));
  }
  std::printf("touching neighbour: max |θ| %.3f° in the model, %.3f° not\n", worst_with, worst_without);
  EXPECT_LT(worst_with, 0.1);
  EXPECT_GT(worst_without, 2 * worst_with);
}

TEST(ArmCylinders, RotationFromTheFittedArms) {
  const One o = render(6.7, 10, 0, 0.1, 400);
  const BendResult r = fit_arm_cylinders(o.grey.view(), {}, o.centre_vox, o.p.R, o.shape, Spacing::isotropic(kVox),
                                         o.rp.background_level, o.rp.particle_level);
  // started from a pose 1° off, the arms' Kabsch rotation is back within 0.1° of the truth
  const Eigen::Matrix3d off = Eigen::AngleAxisd(M_PI / 180, Eigen::Vector3d(1, 2, 3).normalized()) * o.p.R;
  const BendResult r2 = fit_arm_cylinders(o.grey.view(), {}, o.centre_vox, off, o.shape, Spacing::isotropic(kVox),
                                          o.rp.background_level, o.rp.particle_level);
  for (const BendResult* b : {&r, &r2}) {
    const Eigen::Matrix3d Rf = rotation_from_arms(*b, o.shape, Eigen::Matrix3d::Identity());
    const double ang = Eigen::AngleAxisd(Rf * o.p.R.transpose()).angle() * 180 / M_PI;
    EXPECT_LT(ang, 0.1);
  }
  BendResult none;
  EXPECT_TRUE(rotation_from_arms(none, o.shape, o.p.R).isApprox(o.p.R));  // nothing fitted: the fallback
}

TEST(ArmCylinders, SphereAndBadInput) {
  const One o = render(3.3, 10, 0, 0.1, 500);
  const Spacing sp = Spacing::isotropic(kVox);
  const double b = o.rp.background_level, p = o.rp.particle_level;
  EXPECT_EQ(fit_arm_cylinders(o.grey.view(), {}, o.centre_vox, o.p.R, StarShape::sphere(3.0), sp, b, p).flags,
            "sphere");
  auto throws = [&](auto f, const char* what) {
    try {
      f();
    } catch (const ParameterError& e) {
      return std::string(e.what()).find(what) != std::string::npos;
    }
    return false;
  };
  const Eigen::Vector3d nan = Eigen::Vector3d::Constant(std::nan(""));
  EXPECT_TRUE(throws([&] { fit_arm_cylinders(o.grey.view(), {}, nan, o.p.R, o.shape, sp, b, p); }, "pose"));
  EXPECT_TRUE(throws([&] { fit_arm_cylinders(o.grey.view(), {}, o.centre_vox, o.p.R, o.shape, sp, b, b); }, "levels"));
  Mask small(Shape{3, 3, 3});
  EXPECT_TRUE(throws([&] { fit_arm_cylinders(o.grey.view(), small.view(), o.centre_vox, o.p.R, o.shape, sp, b, p); },
                     "foreign"));
  CylinderFitOptions bad;
  bad.sweeps = 0;
  EXPECT_TRUE(throws([&] { fit_arm_cylinders(o.grey.view(), {}, o.centre_vox, o.p.R, o.shape, sp, b, p, {}, bad); },
                     "sweeps"));
  bad = {};
  bad.curvature_chi2 = std::nan("");
  EXPECT_TRUE(throws([&] { fit_arm_cylinders(o.grey.view(), {}, o.centre_vox, o.p.R, o.shape, sp, b, p, {}, bad); },
                     "curvature_chi2"));
  bad = {};
  bad.bend_start_chi2 = -1;
  EXPECT_TRUE(throws([&] { fit_arm_cylinders(o.grey.view(), {}, o.centre_vox, o.p.R, o.shape, sp, b, p, {}, bad); },
                     "bend_start_chi2"));
  bad = {};
  bad.max_bend_start = 1;
  EXPECT_TRUE(throws([&] { fit_arm_cylinders(o.grey.view(), {}, o.centre_vox, o.p.R, o.shape, sp, b, p, {}, bad); },
                     "max_bend_start"));
  // the particle outside the crop: no voxels, every arm unfitted, finite angles, σ = unmeasured
  const BendResult far = fit_arm_cylinders(o.grey.view(), {}, o.centre_vox + Eigen::Vector3d(500, 0, 0), o.p.R,
                                           o.shape, sp, b, p);
  EXPECT_FALSE(far.ok());
  for (int k = 0; k < 12; ++k) {
    EXPECT_TRUE(std::isfinite(far.bend_deg[k]));
    EXPECT_EQ(far.bend_sigma_deg[k], kUnmeasuredSigmaDeg);
  }
}
