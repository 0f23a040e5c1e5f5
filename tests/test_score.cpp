#include <gtest/gtest.h>

#include "ct/score.hpp"

using namespace ct;

TEST(Score, PercentilesNearestRank) {
  std::vector<double> v;
  for (int i = 1; i <= 100; ++i) v.push_back(double(101 - i));
  const auto p = percentiles(v);
  EXPECT_DOUBLE_EQ(p.median, 50.5);
  EXPECT_DOUBLE_EQ(p.p95, 95.0);
  EXPECT_DOUBLE_EQ(p.max, 100.0);
  EXPECT_DOUBLE_EQ(percentiles({3.0}).p95, 3.0);
  EXPECT_DOUBLE_EQ(percentiles({}).max, 0.0);
}

TEST(Score, MatchIsOneToOneNearestFirst) {
  const std::vector<Eigen::Vector3d> truth{{0, 0, 0}, {10, 0, 0}, {50, 50, 50}};
  const std::vector<Eigen::Vector3d> found{{10.5, 0, 0}, {0.2, 0, 0}, {0.3, 0, 0}, {200, 0, 0}};
  const auto m = match_centres(truth, found, 5.0);
  ASSERT_EQ(m.pairs.size(), 2u);
  EXPECT_EQ(m.pairs[0], std::make_pair(0, 1));  // 0.2 is the closest pair
  EXPECT_EQ(m.pairs[1], std::make_pair(1, 0));
  EXPECT_EQ(m.missed, std::vector<int>{2});
  EXPECT_EQ(m.spurious, (std::vector<int>{2, 3}));  // (0.3,0,0) lost to the nearer one; (200,0,0) too far
  EXPECT_NEAR(m.error_stats.max, 0.5, 1e-12);
  EXPECT_NEAR(m.recall(), 2.0 / 3.0, 1e-12);
  EXPECT_NEAR(m.precision(), 0.5, 1e-12);
}
