// Initial pose from an eroded core (ct/pose.hpp) and the orientation helpers. References: analytic cores (the
// voxels within the eroded radius of the arms' axis segments, rasterised here at known poses), the 24 rotations of
// the cube built independently from axis–angle pairs (identity, 9 face, 8 vertex, 6 edge rotations).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "ct/error.hpp"
#include "ct/pose.hpp"
#include "testutil.hpp"

using namespace ct;

namespace {

using test::random_rotation;

// Voxels (of a volume of shape n³ with corner `lo`) within r_core of the star's axis segments [0, h]·R·arm at
// centre c (voxels, whole-volume coordinates).
Mask star_core(const StarShape& s, double h, double r_core, const Eigen::Vector3d& c, const Eigen::Matrix3d& R,
               index_t n, Offset lo) {
  Mask m(Shape{n, n, n});
  for (index_t i = 0; i < n; ++i)
    for (index_t j = 0; j < n; ++j)
      for (index_t k = 0; k < n; ++k) {
        const Eigen::Vector3d p =
            R.transpose() * (Eigen::Vector3d(double(k + lo.x), double(j + lo.y), double(i + lo.z)) - c);
        bool in = p.norm() <= r_core;
        for (const auto& a : s.arms) in = in || (p - std::clamp(p.dot(a), 0.0, h) * a).norm() <= r_core;
        m(i, j, k) = in;
      }
  return m;
}

// The 24 proper rotations of the cube, from axis–angle pairs.
std::vector<Eigen::Matrix3d> cube_rotations() {
  std::vector<Eigen::Matrix3d> out{Eigen::Matrix3d::Identity()};
  for (int a = 0; a < 3; ++a)
    for (int q = 1; q <= 3; ++q)
      out.push_back(Eigen::AngleAxisd(q * M_PI / 2, Eigen::Vector3d::Unit(a)).toRotationMatrix());
  for (int sx : {-1, 1})
    for (int sy : {-1, 1})
      for (int q = 1; q <= 2; ++q)
        out.push_back(Eigen::AngleAxisd(q * 2 * M_PI / 3, Eigen::Vector3d(1, sx, sy).normalized()).toRotationMatrix());
  for (const Eigen::Vector3d e : {Eigen::Vector3d(1, 1, 0), Eigen::Vector3d(1, -1, 0), Eigen::Vector3d(1, 0, 1),
                                  Eigen::Vector3d(1, 0, -1), Eigen::Vector3d(0, 1, 1), Eigen::Vector3d(0, 1, -1)})
    out.push_back(Eigen::AngleAxisd(M_PI, e.normalized()).toRotationMatrix());
  return out;
}

double angle_deg(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B) {
  return Eigen::AngleAxisd(A * B.transpose()).angle() * 180.0 / M_PI;
}

}  // namespace

TEST(Pose, OrientationErrorEqualsTheMinimumOverTheCubeGroup) {
  const auto G = cube_rotations();
  ASSERT_EQ(G.size(), 24u);
  std::mt19937_64 rng(1);
  for (int t = 0; t < 200; ++t) {
    const Eigen::Matrix3d A = random_rotation(rng), B = random_rotation(rng);
    double ref = 1e9;
    for (const auto& g : G) ref = std::min(ref, angle_deg(A * g, B));
    EXPECT_NEAR(orientation_error_deg(A, B), ref, 1e-6);
    EXPECT_LE(orientation_error_deg(A, B), 62.8);  // the octahedral group's covering radius is 62.8°
    // align_hexapod_axes gives one of the equivalent frames, with that error.
    const Eigen::Matrix3d C = align_hexapod_axes(A, B);
    EXPECT_NEAR(angle_deg(C, B), ref, 1e-6);
    EXPECT_NEAR(C.determinant(), 1.0, 1e-12);
    EXPECT_NEAR(orientation_error_deg(C, A), 0.0, 1e-6);
  }
  // Small angles are exact.
  const Eigen::Matrix3d R = random_rotation(rng);
  const Eigen::Matrix3d D = Eigen::AngleAxisd(0.05 * M_PI / 180, Eigen::Vector3d(3, -1, 2).normalized()).matrix();
  EXPECT_NEAR(orientation_error_deg(D * R * G[7], R), 0.05, 1e-9);
  EXPECT_NEAR(rotation_angle_deg(D * R, R), 0.05, 1e-9);
}

TEST(Pose, NearestRotationIsProperAndOrthonormal) {
  std::mt19937_64 rng(2);
  std::normal_distribution<double> n(0, 0.05);
  for (int t = 0; t < 50; ++t) {
    const Eigen::Matrix3d R = random_rotation(rng);
    Eigen::Matrix3d M = R;
    for (int k = 0; k < 9; ++k) M(k % 3, k / 3) += n(rng);
    const Eigen::Matrix3d Q = nearest_rotation(M);
    EXPECT_LT((Q.transpose() * Q - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_NEAR(Q.determinant(), 1.0, 1e-12);
    EXPECT_LT(angle_deg(Q, R), 10.0);
    EXPECT_LT((nearest_rotation(R) - R).norm(), 1e-12);
  }
  Eigen::Matrix3d flip = Eigen::Matrix3d::Identity();
  flip(2, 2) = -1;
  EXPECT_NEAR(nearest_rotation(flip).determinant(), 1.0, 1e-12);
}

TEST(Pose, HexapodCoreGivesCentreAndAxes) {
  // d = 10 voxels eroded by d/3 (core radius 5/3), α = 3.3 and 10, random poses and sub-voxel centres.
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (double alpha : {3.3, 10.0}) {
    const StarShape s = StarShape::hexapod(1.0, alpha);  // mm; spacing 0.1 mm → d = 10 voxels
    const double h_vox = 10 * s.arm_half_length_mm(), r_core = 5.0 - 10.0 / 3.0;
    const index_t n = index_t(2 * (h_vox + 5) + 6);
    double worst_c = 0, worst_o = 0;
    for (int t = 0; t < 6; ++t) {
      const Eigen::Matrix3d R = random_rotation(rng);
      const Offset lo{100, 200, 300};
      const Eigen::Vector3d c = Eigen::Vector3d(300, 200, 100) + Eigen::Vector3d::Constant(0.5 * double(n - 1)) +
                                Eigen::Vector3d(u(rng), u(rng), u(rng));
      const Mask core = star_core(s, h_vox + 5 - 10.0 / 3.0, r_core, c, R, n, lo);
      const Pose p = initial_pose(core.view(), lo, s, Spacing::isotropic(0.1));
      worst_c = std::max(worst_c, (p.centre_vox - c).norm());
      worst_o = std::max(worst_o, orientation_error_deg(p.R, R));
      EXPECT_NEAR(p.R.determinant(), 1.0, 1e-9);
    }
    // The rasterised core is symmetric to within its voxelisation: centroid within 0.2 voxel, axes within 1.5°
    // (the template matching refines both; its capture range is several degrees).
    EXPECT_LT(worst_c, 0.2) << "alpha " << alpha;
    EXPECT_LT(worst_o, alpha < 5 ? 1.5 : 0.5) << "alpha " << alpha;
  }
}

TEST(Pose, AnisotropicSpacingIsUndistorted) {
  // The same physical hexapod sampled with voxels 0.1 × 0.1 × 0.2 mm (z coarser): the core in voxels is squashed
  // along z; the orientation in mm must still be the true one.
  const StarShape s = StarShape::hexapod(1.0, 6.0);
  std::mt19937_64 rng(4);
  const Eigen::Matrix3d R = random_rotation(rng);
  const double r_core = 0.5 - 1.0 / 3.0, h = s.arm_half_length_mm() + 0.5 - 1.0 / 3.0;
  const index_t nx = 80, nz = 40;
  const Eigen::Vector3d c_mm(3.95, 3.95, 3.9);
  Mask core(Shape{nz, nx, nx});
  for (index_t i = 0; i < nz; ++i)
    for (index_t j = 0; j < nx; ++j)
      for (index_t k = 0; k < nx; ++k) {
        const Eigen::Vector3d p = R.transpose() * (Eigen::Vector3d(0.1 * k, 0.1 * j, 0.2 * i) - c_mm);
        bool in = false;
        for (const auto& a : s.arms) in = in || (p - std::clamp(p.dot(a), 0.0, h) * a).norm() <= r_core;
        core(i, j, k) = in;
      }
  const Spacing sp{0.2, 0.1, 0.1};
  const Pose p = initial_pose(core.view(), {}, s, sp);
  EXPECT_LT(orientation_error_deg(p.R, R), 2.0);
  EXPECT_LT((p.centre_vox - Eigen::Vector3d(39.5, 39.5, 19.5)).norm(), 0.2);
}

TEST(Pose, OtherStarShapeIsMatchedByAssignment) {
  // A 4-armed tetrahedral star: no ± pairs, so the generic clustering + assignment path runs.
  StarShape s = StarShape::hexapod(1.0, 6.0);
  s.arms = {Eigen::Vector3d(1, 1, 1).normalized(), Eigen::Vector3d(1, -1, -1).normalized(),
            Eigen::Vector3d(-1, 1, -1).normalized(), Eigen::Vector3d(-1, -1, 1).normalized()};
  ASSERT_FALSE(is_hexapod_arm_set(s));
  std::mt19937_64 rng(5);
  for (int t = 0; t < 4; ++t) {
    const Eigen::Matrix3d R = random_rotation(rng);
    const Eigen::Vector3d c(35.2, 34.9, 35.1);
    const Mask core = star_core(s, 25.0, 1.7, c, R, 71, {});
    const Pose p = initial_pose(core.view(), {}, s, Spacing::isotropic(0.1));
    // every true arm direction is within 2° of a found one
    for (const auto& a : s.arms) {
      double best = 180;
      for (const auto& b : s.arms)
        best = std::min(best, std::acos(std::clamp((R * a).dot(p.R * b), -1.0, 1.0)) * 180 / M_PI);
      EXPECT_LT(best, 2.0);
    }
  }
}

TEST(Pose, SphereAndErrors) {
  Mask m(Shape{9, 9, 9});
  m(4, 4, 4) = m(4, 4, 5) = 1;
  const Pose p = initial_pose(m.view(), {1, 2, 3}, StarShape::sphere(1.0), Spacing::isotropic(0.1));
  EXPECT_NEAR((p.centre_vox - Eigen::Vector3d(3 + 4.5, 2 + 4, 1 + 4)).norm(), 0.0, 1e-12);
  EXPECT_TRUE(p.R.isIdentity());
  EXPECT_THROW(initial_pose(Mask(Shape{3, 3, 3}).view(), {}, StarShape::sphere(1.0), Spacing::isotropic(0.1)),
               ParameterError);
  EXPECT_THROW(initial_pose(m.view(), {}, StarShape::sphere(1.0), Spacing{0.1, 0.0, 0.1}), ParameterError);
  InitialPoseOptions o;
  o.far_fraction = 1.0;
  EXPECT_THROW(initial_pose(m.view(), {}, StarShape::hexapod(1, 3), Spacing::isotropic(0.1), o), ParameterError);
}
