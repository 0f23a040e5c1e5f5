// Junction seeds and the arm axes at a seed (ct/junction_seeds.hpp). References: the cube counts by brute force on
// random masks; two interlocked α = 10 hexapod cores at d = 8 voxels eroded by d/3 (the case the watershed split
// cannot separate: tuning scene t15), rasterised here at known poses.
#include <gtest/gtest.h>

#include <random>

#include "ct/error.hpp"
#include "ct/junction_seeds.hpp"
#include "ct/particle.hpp"
#include "ct/pose.hpp"
#include "testutil.hpp"

using namespace ct;

namespace {

// The voxels of `shape` (corner lo) within r_core of the arms' axis segments [0, h] of each star (centre, R).
Mask cores(Shape shape, Offset lo, const StarShape& s, double h, double r_core,
           const std::vector<std::pair<Eigen::Vector3d, Eigen::Matrix3d>>& stars) {
  Mask m(shape, Spacing::isotropic(1.0), lo);
  for (index_t i = 0; i < shape.nz; ++i)
    for (index_t j = 0; j < shape.ny; ++j)
      for (index_t k = 0; k < shape.nx; ++k) {
        const Eigen::Vector3d x(double(k + lo.x), double(j + lo.y), double(i + lo.z));
        bool in = false;
        for (const auto& [c, R] : stars) {
          const Eigen::Vector3d p = R.transpose() * (x - c);
          for (const auto& a : s.arms) in = in || (p - std::clamp(p.dot(a), 0.0, h) * a).norm() <= r_core;
          if (in) break;
        }
        m(i, j, k) = in;
      }
  return m;
}

}  // namespace

TEST(JunctionSeeds, ScoresAreTheSmoothedMaskAndSeedsTheGreedyMaxima) {
  const Mask m = test::random_mask(Shape{14, 17, 19}, 0.3, 7);
  Mask shifted(m.shape(), Spacing::isotropic(1.0), Offset{5, -3, 11});
  for (index_t q = 0; q < m.size(); ++q) shifted.data()[q] = m.data()[q];
  JunctionSeedOptions o;
  o.sigma_vox = 1.2;
  o.separation_vox = 4.5;
  o.min_score_fraction = 0.8;
  o.max_seeds = 6;
  double norm = 0;  // the 1-D weights' sum (each axis' weights are normalised to 1)
  for (int q = -4; q <= 4; ++q) norm += std::exp(-0.5 * q * q / 1.44);
  auto brute = [&](index_t i, index_t j, index_t k) {  // the 3-D Gaussian sum over the voxels within ⌈3σ⌉ per axis
    double n = 0;
    for (index_t a = i - 4; a <= i + 4; ++a)
      for (index_t b = j - 4; b <= j + 4; ++b)
        for (index_t c = k - 4; c <= k + 4; ++c)
          if (a >= 0 && b >= 0 && c >= 0 && a < m.nz() && b < m.ny() && c < m.nx() && m(a, b, c))
            n += std::exp(-0.5 * double((a - i) * (a - i) + (b - j) * (b - j) + (c - k) * (c - k)) / 1.44);
    return n / (norm * norm * norm);
  };
  double best = 0;
  for (index_t i = 0; i < m.nz(); ++i)
    for (index_t j = 0; j < m.ny(); ++j)
      for (index_t k = 0; k < m.nx(); ++k)
        if (m(i, j, k)) best = std::max(best, brute(i, j, k));
  const auto seeds = junction_seeds(shifted.view(), o);
  ASSERT_GE(seeds.size(), 2u);
  EXPECT_NEAR(seeds.front().score, best, 1e-4 * best);
  for (std::size_t s = 0; s < seeds.size(); ++s) {
    const Eigen::Vector3d c = seeds[s].centre_vox - Eigen::Vector3d(11, -3, 5);  // back to mask indices
    const index_t i = index_t(c.z()), j = index_t(c.y()), k = index_t(c.x());
    ASSERT_TRUE(m(i, j, k)) << "a seed lies on a core voxel";
    EXPECT_NEAR(seeds[s].score, brute(i, j, k), 1e-4 * best);
    EXPECT_GE(seeds[s].score, o.min_score_fraction * best * (1 - 1e-6));
    if (s > 0) EXPECT_LE(seeds[s].score, seeds[s - 1].score);
    for (std::size_t t = 0; t < s; ++t) EXPECT_GT((seeds[s].centre_vox - seeds[t].centre_vox).norm(), 4.5);
  }
  // the same mask as a strided view into a larger box: the same seeds
  Mask big(Shape{m.nz() + 3, m.ny() + 5, m.nx() + 7});
  for (index_t i = 0; i < m.nz(); ++i)
    for (index_t j = 0; j < m.ny(); ++j)
      for (index_t k = 0; k < m.nx(); ++k) big(i + 1, j + 2, k + 3) = m(i, j, k);
  const MaskView strided(big.data() + (1 * big.ny() + 2) * big.nx() + 3, m.shape(), big.nx(), big.nx() * big.ny(),
                         Spacing::isotropic(1.0), Offset{5, -3, 11});
  ASSERT_FALSE(strided.contiguous());
  const auto again = junction_seeds(strided, o);
  ASSERT_EQ(again.size(), seeds.size());
  for (std::size_t s = 0; s < seeds.size(); ++s) {
    EXPECT_EQ(again[s].centre_vox, seeds[s].centre_vox);
    EXPECT_EQ(again[s].score, seeds[s].score);
  }
  EXPECT_TRUE(junction_seeds(Mask(Shape{4, 4, 4}).view(), o).empty());
  o.sigma_vox = 0;
  EXPECT_THROW(junction_seeds(shifted.view(), o), ParameterError);
}

TEST(JunctionSeeds, TwoInterlockedLongHexapodsGiveBothCentresAndAxes) {
  // α = 10 at d = 8 voxels (spacing 1 mm): arms 40 long, the core r = 4 − 8/3 after the erosion; the centres 27
  // voxels apart (t15's pair), the arms of each through the other's cube
  const StarShape s = StarShape::hexapod(8.0, 80.0);
  const double h = s.arm_half_length_mm() + 4.0 - 8.0 / 3.0, r_core = 4.0 - 8.0 / 3.0;
  std::mt19937_64 rng(15);
  double worst_c = 0, worst_o = 0;
  for (int t = 0; t < 4; ++t) {
    const Eigen::Matrix3d R1 = test::random_rotation(rng), R2 = test::random_rotation(rng);
    const Eigen::Vector3d c1(60.3, 60.6, 60.2), c2 = c1 + Eigen::Vector3d(4.3, -13.9, 23.2);
    // the box that holds both (each reaches h + r_core < 41 from its centre)
    const Mask m = cores(Shape{108, 98, 90}, Offset{18, 5, 18}, s, h, r_core, {{c1, R1}, {c2, R2}});
    JunctionSeedOptions o;
    o.separation_vox = 16;
    o.max_seeds = 3;
    const auto seeds = junction_seeds(m.view(), o);
    ASSERT_GE(seeds.size(), 2u);
    // the two best seeds are the two centres (either order)
    const bool swap = (seeds[0].centre_vox - c2).norm() < (seeds[0].centre_vox - c1).norm();
    const Eigen::Vector3d e1 = seeds[swap ? 1 : 0].centre_vox - c1, e2 = seeds[swap ? 0 : 1].centre_vox - c2;
    worst_c = std::max({worst_c, e1.norm(), e2.norm()});
    AxesOptions ao;
    ao.inner_vox = 12;
    ao.outer_vox = h;
    for (const auto& [seed, R] : {std::pair{seeds[swap ? 1 : 0].centre_vox, R1}, std::pair{seeds[swap ? 0 : 1].centre_vox, R2}}) {
      const auto A = hexapod_axes_at(m.view(), seed, Spacing::isotropic(1.0), ao);
      ASSERT_TRUE(A.has_value());
      EXPECT_NEAR(A->determinant(), 1.0, 1e-9);
      worst_o = std::max(worst_o, orientation_error_deg(*A, R));
    }
  }
  // a seed within 2 voxels of its centre (measured ≤ 1.55: the voxel grid and the other arms) and axes within 3°:
  // inside the template match's capture range
  EXPECT_LT(worst_c, 2.0);
  EXPECT_LT(worst_o, 3.0);
  AxesOptions bad;
  bad.cone_deg = 50;
  EXPECT_THROW(hexapod_axes_at(Mask(Shape{4, 4, 4}).view(), Eigen::Vector3d::Zero(), Spacing::isotropic(1.0), bad),
               ParameterError);
  EXPECT_FALSE(hexapod_axes_at(Mask(Shape{4, 4, 4}).view(), Eigen::Vector3d::Zero(), Spacing::isotropic(1.0)));
}
