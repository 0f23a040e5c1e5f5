// Closest points between segments against brute force (a refined dense grid over (s, t)), for random, crossed,
// parallel, end-on, end-to-side and degenerate (point) segments.
#include "ct/geometry/segment_distance.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

using Eigen::Vector3d;

namespace {

struct Brute {
  double s, t, dist;
};

// Dense grid over [0,1]², then four zoomed grids around the best cell: the distance is accurate to ~1e-10 of the
// scale for these sizes (the objective is convex and smooth).
Brute brute(const Vector3d& a0, const Vector3d& a1, const Vector3d& b0, const Vector3d& b1) {
  double s_lo = 0, s_hi = 1, t_lo = 0, t_hi = 1;
  Brute best{0, 0, 1e300};
  const int n = 120;
  for (int level = 0; level < 6; ++level) {
    for (int i = 0; i <= n; ++i) {
      const double s = s_lo + (s_hi - s_lo) * i / n;
      const Vector3d pa = a0 + s * (a1 - a0);
      for (int j = 0; j <= n; ++j) {
        const double t = t_lo + (t_hi - t_lo) * j / n;
        const double d = (pa - (b0 + t * (b1 - b0))).norm();
        if (d < best.dist) best = {s, t, d};
      }
    }
    const double ws = 4 * (s_hi - s_lo) / n, wt = 4 * (t_hi - t_lo) / n;
    s_lo = std::max(0.0, best.s - ws), s_hi = std::min(1.0, best.s + ws);
    t_lo = std::max(0.0, best.t - wt), t_hi = std::min(1.0, best.t + wt);
  }
  return best;
}

void check(const Vector3d& a0, const Vector3d& a1, const Vector3d& b0, const Vector3d& b1, bool unique_points,
           const char* what) {
  const ct::SegmentClosest r = ct::closest_points_segments(a0, a1, b0, b1);
  const Brute b = brute(a0, a1, b0, b1);
  SCOPED_TRACE(what);
  EXPECT_NEAR(r.distance, b.dist, 1e-9) << "brute s,t = " << b.s << "," << b.t << " got " << r.s << "," << r.t;
  EXPECT_GE(r.s, 0.0);
  EXPECT_LE(r.s, 1.0);
  EXPECT_GE(r.t, 0.0);
  EXPECT_LE(r.t, 1.0);
  EXPECT_NEAR((r.point_a - (a0 + r.s * (a1 - a0))).norm(), 0.0, 1e-12);
  EXPECT_NEAR((r.point_b - (b0 + r.t * (b1 - b0))).norm(), 0.0, 1e-12);
  EXPECT_NEAR((r.point_a - r.point_b).norm(), r.distance, 1e-12);
  if (unique_points) {
    EXPECT_NEAR(r.s, b.s, 1e-5);
    EXPECT_NEAR(r.t, b.t, 1e-5);
  }
}

}  // namespace

TEST(SegmentDistance, CrossedSkewAnalytic) {
  // x axis segment and a y-direction segment 2 above: closest at the crossing, distance 2.
  const auto r = ct::closest_points_segments({-1, 0, 0}, {1, 0, 0}, {0.3, -1, 2}, {0.3, 1, 2});
  EXPECT_NEAR(r.distance, 2.0, 1e-15);
  EXPECT_NEAR(r.s, 0.65, 1e-15);
  EXPECT_NEAR(r.t, 0.5, 1e-15);
  check({-1, 0, 0}, {1, 0, 0}, {0.3, -1, 2}, {0.3, 1, 2}, true, "crossed");
}

TEST(SegmentDistance, ParallelOverlappingAndDisjoint) {
  // Parallel, overlapping along x over [0.5, 1]: distance 1 (the offset), s at the overlap's midpoint.
  auto r = ct::closest_points_segments({0, 0, 0}, {1, 0, 0}, {0.5, 1, 0}, {2, 1, 0});
  EXPECT_NEAR(r.distance, 1.0, 1e-15);
  EXPECT_NEAR(r.s, 0.75, 1e-15);
  EXPECT_NEAR(r.point_b.x(), 0.75, 1e-15);
  check({0, 0, 0}, {1, 0, 0}, {0.5, 1, 0}, {2, 1, 0}, false, "parallel overlap");
  // Antiparallel.
  check({0, 0, 0}, {1, 0, 0}, {2, 1, 0}, {0.5, 1, 0}, false, "antiparallel overlap");
  // Parallel, disjoint along the axis: end to end, distance sqrt(1 + 1).
  r = ct::closest_points_segments({0, 0, 0}, {1, 0, 0}, {2, 1, 0}, {3, 1, 0});
  EXPECT_NEAR(r.distance, std::sqrt(2.0), 1e-15);
  EXPECT_EQ(r.s, 1.0);
  EXPECT_EQ(r.t, 0.0);
  check({0, 0, 0}, {1, 0, 0}, {3, 1, 0}, {2, 1, 0}, true, "parallel disjoint reversed");
  // Nearly parallel (1e-9 rad): the distance is continuous with the parallel value.
  r = ct::closest_points_segments({0, 0, 0}, {1, 0, 0}, {0.5, 1, 0}, {2, 1, 1.5e-9});
  EXPECT_NEAR(r.distance, 1.0, 1e-9);
}

TEST(SegmentDistance, EndOnCollinearAndEndToSide) {
  // Collinear, end to end with a gap of 0.5.
  auto r = ct::closest_points_segments({0, 0, 0}, {1, 0, 0}, {1.5, 0, 0}, {3, 0, 0});
  EXPECT_NEAR(r.distance, 0.5, 1e-15);
  EXPECT_EQ(r.s, 1.0);
  EXPECT_EQ(r.t, 0.0);
  check({0, 0, 0}, {1, 0, 0}, {3, 0, 0}, {1.5, 0, 0}, true, "collinear reversed");
  // T: B's end points at the middle of A's side.
  r = ct::closest_points_segments({0, 0, 0}, {2, 0, 0}, {1, 0.25, 0}, {1, 3, 0});
  EXPECT_NEAR(r.distance, 0.25, 1e-15);
  EXPECT_NEAR(r.s, 0.5, 1e-15);
  EXPECT_EQ(r.t, 0.0);
  check({0, 0, 0}, {2, 0, 0}, {1, 3, 0}, {1, 0.25, 0}, true, "end to side");
  // End-on but not collinear: B's axis points at A's end cap region.
  check({0, 0, 0}, {1, 0, 0}, {1.2, 0.3, 0.1}, {2.5, 0.9, -0.4}, true, "end to end skew");
}

TEST(SegmentDistance, DegeneratePoints) {
  auto r = ct::closest_points_segments({1, 2, 3}, {1, 2, 3}, {1, 2, 5}, {1, 2, 5});
  EXPECT_NEAR(r.distance, 2.0, 1e-15);
  r = ct::closest_points_segments({0.5, 1, 0}, {0.5, 1, 0}, {0, 0, 0}, {1, 0, 0});
  EXPECT_NEAR(r.distance, 1.0, 1e-15);
  EXPECT_NEAR(r.t, 0.5, 1e-15);
  r = ct::closest_points_segments({0, 0, 0}, {1, 0, 0}, {2, 1, 0}, {2, 1, 0});
  EXPECT_NEAR(r.distance, std::sqrt(2.0), 1e-15);
  EXPECT_EQ(r.s, 1.0);
  check({0, 0, 0}, {1, 0, 0}, {0.3, 0.7, -0.2}, {0.3, 0.7, -0.2}, true, "point vs segment");
  check({0.3, 0.7, -0.2}, {0.3, 0.7, -0.2}, {0, 0, 0}, {1, 0, 0}, true, "segment vs point");
  // A segment shorter than 1e-13 of the scale is treated as a point: no NaN.
  r = ct::closest_points_segments({0, 0, 0}, {1e-14, 0, 0}, {0, 1, 0}, {1, 1, 0});
  EXPECT_TRUE(std::isfinite(r.s) && std::isfinite(r.t));
  EXPECT_NEAR(r.distance, 1.0, 1e-12);
}

TEST(SegmentDistance, RandomAgainstBruteForce) {
  std::mt19937_64 rng(12345);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  for (int k = 0; k < 60; ++k) {
    Vector3d a0(U(rng), U(rng), U(rng)), a1(U(rng), U(rng), U(rng)), b0(U(rng), U(rng), U(rng)),
        b1(U(rng), U(rng), U(rng));
    check(a0, a1, b0, b1, true, "random");
  }
  // Random nearly-parallel pairs (perturbation 1e-7): distance still matches brute force.
  for (int k = 0; k < 20; ++k) {
    Vector3d a0(U(rng), U(rng), U(rng)), dir(U(rng), U(rng), U(rng)), off(U(rng), U(rng), U(rng));
    Vector3d eps = 1e-7 * Vector3d(U(rng), U(rng), U(rng));
    const double sh = U(rng);
    check(a0, a0 + dir, a0 + off + sh * dir, a0 + off + (sh + 0.8) * dir + eps, false, "near parallel");
  }
}

TEST(SegmentDistance, DistanceContinuousThroughParallel) {
  // Rotate B about the common normal through 0: the distance must vary smoothly (no jump at θ = 0).
  double prev = -1;
  for (int k = -200; k <= 200; ++k) {
    const double th = 1e-3 * k;
    const Vector3d dir(std::cos(th), std::sin(th), 0);
    const Vector3d c(0.6, 0, 0.4);
    const auto r = ct::closest_points_segments({0, 0, 0}, {1, 0, 0}, c - 0.5 * dir, c + 0.5 * dir);
    EXPECT_NEAR(r.distance, 0.4, 1e-12);  // z offset: the segments stay in parallel planes z=0 and z=0.4
    if (prev >= 0) EXPECT_NEAR(r.distance, prev, 1e-9);
    prev = r.distance;
  }
}
