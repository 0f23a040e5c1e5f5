#include <gtest/gtest.h>

#include "ct/synth/random_scene.hpp"

using namespace ct;
using namespace ct::synth;

namespace {
// Distance between two segments by dense sampling of both (independent of closest_points_segments).
double sampled_distance(const Eigen::Vector3d& a0, const Eigen::Vector3d& a1, const Eigen::Vector3d& b0,
                        const Eigen::Vector3d& b1) {
  double best = 1e300;
  const int n = 400;
  for (int i = 0; i <= n; ++i)
    for (int j = 0; j <= n; ++j) {
      const Eigen::Vector3d p = a0 + (a1 - a0) * (double(i) / n), q = b0 + (b1 - b0) * (double(j) / n);
      best = std::min(best, (p - q).norm());
    }
  return best;
}
}  // namespace

TEST(RandomPacking, NonOverlappingInsideAndDeterministic) {
  RandomPackingParams p;
  p.volume_shape = {60, 70, 80};
  p.voxel_mm = 0.1;
  p.shape = StarShape::hexapod(0.6, 2.0);
  p.count = 12;
  p.min_gap_mm = 0.05;
  p.margin_mm = 0.1;
  p.seed = 4;
  const Scene s = random_packing(p);
  ASSERT_EQ(s.particles.size(), 12u);
  const double h = p.shape.arm_half_length_mm(), reach = h + p.shape.radius_mm();
  for (const auto& a : s.particles) {
    EXPECT_NEAR((a.R.transpose() * a.R - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
    EXPECT_NEAR(a.R.determinant(), 1, 1e-12);
    const Eigen::Vector3d v = s.volume.to_vox(a.centre_mm);
    EXPECT_GE(v.x() * 0.1, reach + 0.1 - 1e-9);
    EXPECT_LE(v.z() * 0.1, 5.9 - reach - 0.1 + 1e-9);
  }
  double min_axis_gap = 1e300;
  for (std::size_t i = 0; i < s.particles.size(); ++i)
    for (std::size_t j = i + 1; j < s.particles.size(); ++j)
      for (int ai = 0; ai < 3; ++ai)
        for (int aj = 0; aj < 3; ++aj) {
          const auto &P = s.particles[i], &Q = s.particles[j];
          const Eigen::Vector3d u = P.R.col(ai) * h, w = Q.R.col(aj) * h;
          min_axis_gap = std::min(min_axis_gap, sampled_distance(P.centre_mm - u, P.centre_mm + u,
                                                                 Q.centre_mm - w, Q.centre_mm + w));
        }
  EXPECT_GE(min_axis_gap, 0.6 + 0.05 - 1e-3);  // d + gap between axes (sampling error ≤ 1e-3 mm)
  const Scene again = random_packing(p);
  EXPECT_EQ(scene_to_json(again).dump(), scene_to_json(s).dump());
}

TEST(RandomPacking, SaysWhenItCannotPlaceThemAll) {
  RandomPackingParams p;
  p.volume_shape = {30, 30, 30};
  p.voxel_mm = 0.1;
  p.shape = StarShape::sphere(1.0);
  p.count = 500;
  p.max_attempts_per_particle = 50;
  try {
    (void)random_packing(p);
    FAIL();
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("placed only"), std::string::npos);
  }
  p.count = 1;
  p.voxel_mm = -1;
  EXPECT_THROW((void)random_packing(p), ParameterError);
  p.voxel_mm = 0.01;  // the sphere (reach 0.5 mm) does not fit in 0.3 mm
  EXPECT_THROW((void)random_packing(p), ParameterError);
}
