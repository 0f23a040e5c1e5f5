// Capsule contact geometry against brute force (dense sampling of both capsule surfaces), the star shape's capsule
// decomposition (3 capsules for a hexapod, 9 pairs), and continuity of overlap, normal and Hertz force as two arms
// pass through the parallel configuration.
#include "ct/dem/capsule_contact.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "ct/dem/hertz_mindlin.hpp"
#include "ct/error.hpp"
#include "ct/geometry/segment_distance.hpp"

using ct::dem::capsule_contact;
using ct::dem::Segment;
using Eigen::Vector3d;

namespace {

// Points on the surface of a capsule: the cylinder (n_ax × n_ar) and both hemispherical caps (lat-long grid).
std::vector<Vector3d> capsule_surface(const Segment& s, double r, int n_ar) {
  std::vector<Vector3d> pts;
  Vector3d u = s.p1 - s.p0;
  const double len = u.norm();
  u = len > 0 ? Vector3d(u / len) : Vector3d(0, 0, 1);
  const Vector3d e1 = u.unitOrthogonal(), e2 = u.cross(e1);
  const int n_ax = std::max(1, static_cast<int>(std::ceil(len / (2 * M_PI * r / n_ar))));
  for (int a = 0; a <= n_ax; ++a)
    for (int k = 0; k < n_ar; ++k) {
      const double ph = 2 * M_PI * k / n_ar;
      pts.push_back(s.p0 + (len * a / n_ax) * u + r * (std::cos(ph) * e1 + std::sin(ph) * e2));
    }
  const int n_lat = n_ar / 4;
  for (int cap = 0; cap < 2; ++cap) {
    const Vector3d c = cap == 0 ? s.p0 : s.p1;
    const Vector3d ax = cap == 0 ? Vector3d(-u) : u;
    for (int l = 1; l <= n_lat; ++l) {
      const double th = 0.5 * M_PI * l / n_lat;  // from the equator to the pole
      const int n_ph = std::max(1, static_cast<int>(std::round(n_ar * std::cos(th))));
      for (int k = 0; k < n_ph; ++k) {
        const double ph = 2 * M_PI * k / n_ph;
        pts.push_back(c + r * (std::sin(th) * ax + std::cos(th) * (std::cos(ph) * e1 + std::sin(ph) * e2)));
      }
    }
  }
  return pts;
}

struct BruteGap {
  double gap;
  Vector3d pa, pb;
};
BruteGap brute_pairs(const std::vector<Vector3d>& A, const std::vector<Vector3d>& B) {
  BruteGap best{1e300, {}, {}};
  for (const Vector3d& p : A)
    for (const Vector3d& q : B) {
      const double d = (p - q).squaredNorm();
      if (d < best.gap) best = {d, p, q};
    }
  best.gap = std::sqrt(best.gap);
  return best;
}
std::vector<Vector3d> near(const std::vector<Vector3d>& P, const Vector3d& c, double rad) {
  std::vector<Vector3d> out;
  for (const Vector3d& p : P)
    if ((p - c).norm() <= rad) out.push_back(p);
  return out;
}
// Coarse sampling of both whole surfaces (spacing 2πr/48), then dense sampling (2πr/400) of both surfaces in
// patches around the coarse optimum (radius: 3 coarse spacings + gap/4; the gap is a smooth function there). A convexity
// argument bounds the coarse error, so the true optimum lies inside the patches.
BruteGap brute_gap(const Segment& a, double ra, const Segment& b, double rb) {
  const BruteGap coarse = brute_pairs(capsule_surface(a, ra, 48), capsule_surface(b, rb, 48));
  const double rad = 3 * 2 * M_PI * std::max(ra, rb) / 48 + 0.25 * coarse.gap;
  const auto A = near(capsule_surface(a, ra, 400), coarse.pa, rad), B = near(capsule_surface(b, rb, 400), coarse.pb, rad);
  return brute_pairs(A, B);
}

void check_separated(const Segment& a, double ra, const Segment& b, double rb, const char* what) {
  SCOPED_TRACE(what);
  const auto c = capsule_contact(a, ra, b, rb);
  const BruteGap g = brute_gap(a, ra, b, rb);
  ASSERT_FALSE(c.touching);
  // Dense spacing h = 2πr/400 ≈ 0.016 r; the sampled gap exceeds the true one by ~h²/r (+ h × gap/r).
  EXPECT_NEAR(-c.overlap, g.gap, 0.003 * std::min(ra, rb) + 0.003 * g.gap);
  EXPECT_GE(g.gap, -c.overlap - 1e-12);  // a sampled pair can never be closer than the exact gap
  // The normal is along the closest surface points (from B to A).
  const Vector3d dir = (g.pa - g.pb).normalized();
  EXPECT_GT(dir.dot(c.normal), std::cos(0.12)) << "normal " << c.normal.transpose() << " brute " << dir.transpose();
}

}  // namespace

TEST(CapsuleContact, SeparatedAgainstSurfaceSampling) {
  const double r = 1.5;
  check_separated({{-5, 0, 0}, {5, 0, 0}}, r, {{0.7, -5, 3.4}, {0.7, 5, 3.4}}, r, "crossed");
  check_separated({{-5, 0, 0}, {5, 0, 0}}, r, {{-2, 0.4, 3.3}, {8, 0.4, 3.3}}, r, "parallel");
  check_separated({{-5, 0, 0}, {5, 0, 0}}, r, {{8.2, 0, 0}, {18, 0, 0}}, r, "end-on");
  check_separated({{-5, 0, 0}, {5, 0, 0}}, r, {{1.0, 0.3, 3.2}, {1.0, 0.3, 12}}, r, "end-to-side");
  check_separated({{-5, 0, 0}, {5, 0, 0}}, r, {{6.0, 0, 3.0}, {12, 0, 9}}, r, "end-to-end skew");
  check_separated({{-5, 0, 0}, {5, 0, 0}}, r, {{2, 1, 3.1}, {2, 1, 3.1}}, 1.4, "sphere-capsule");
  check_separated({{0, 0, 0}, {0, 0, 0}}, r, {{2, 1, 2.6}, {2, 1, 2.6}}, 0.9, "sphere-sphere");
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> U(-1, 1);
  int done = 0;
  while (done < 6) {
    Segment a{{5 * U(rng), 5 * U(rng), U(rng)}, {5 * U(rng), 5 * U(rng), U(rng)}};
    Segment b{{5 * U(rng), 5 * U(rng), 4 + U(rng)}, {5 * U(rng), 5 * U(rng), 4 + U(rng)}};
    const double ov = capsule_contact(a, 1.0, b, 1.0).overlap;
    if (ov > -0.05 || ov < -0.8) continue;
    check_separated(a, 1.0, b, 1.0, "random");
    ++done;
  }
}

TEST(CapsuleContact, OverlapAnalyticAndPointInsideBoth) {
  const double r = 1.5;
  // Crossed at right angles, axes 2.8 apart: overlap 0.2 along +z, point at the middle of the lens.
  auto c = capsule_contact({{0.3, -5, 2.8}, {0.3, 5, 2.8}}, r, {{-5, 0, 0}, {5, 0, 0}}, r);
  ASSERT_TRUE(c.touching);
  EXPECT_NEAR(c.overlap, 0.2, 1e-14);
  EXPECT_NEAR((c.normal - Vector3d(0, 0, 1)).norm(), 0.0, 1e-14);
  EXPECT_NEAR((c.point - Vector3d(0.3, 0, 1.4)).norm(), 0.0, 1e-14);
  // End-on collinear, 0.1 overlap.
  c = capsule_contact({{5, 0, 0}, {15, 0, 0}}, r, {{-5, 0, 0}, {2.1, 0, 0}}, r);
  EXPECT_NEAR(c.overlap, 0.1, 1e-14);
  EXPECT_NEAR((c.normal - Vector3d(1, 0, 0)).norm(), 0.0, 1e-14);
  EXPECT_NEAR(c.point.x(), 3.55, 1e-14);
  // Random overlapping pairs: the contact point is inside (or on) both capsules, the normal is unit.
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> U(-1, 1);
  for (int k = 0; k < 200; ++k) {
    Segment a{{3 * U(rng), 3 * U(rng), U(rng)}, {3 * U(rng), 3 * U(rng), U(rng)}};
    Segment b{{3 * U(rng), 3 * U(rng), 2 + U(rng)}, {3 * U(rng), 3 * U(rng), 2 + U(rng)}};
    c = capsule_contact(a, 1.0, b, 1.0);
    if (!c.touching) continue;
    EXPECT_NEAR(c.normal.norm(), 1.0, 1e-12);
    const auto da = ct::closest_points_segments(a.p0, a.p1, c.point, c.point).distance;
    const auto db = ct::closest_points_segments(b.p0, b.p1, c.point, c.point).distance;
    EXPECT_LE(da, 1.0 + 1e-12);
    EXPECT_LE(db, 1.0 + 1e-12);
    EXPECT_NEAR(da + db, 2.0 - c.overlap, 1e-9);  // on the segment between the axis points
  }
  // Intersecting axes: finite normal by convention.
  c = capsule_contact({{-1, 0, 0}, {1, 0, 0}}, r, {{0, -1, 0}, {0, 1, 0}}, r);
  EXPECT_TRUE(c.normal.allFinite());
  EXPECT_NEAR(c.overlap, 3.0, 1e-14);
}

TEST(CapsuleContact, ContinuousThroughParallel) {
  // B (length 10, radius 1.5) above A, tilting in the xz plane through parallel (θ = 0), axes 2.9 apart at θ = 0:
  // overlap, normal and the Hertz force must change by O(Δθ) per step — no jump at θ = 0.
  const double r = 1.5e-3;  // metres, as in the DEM
  ct::dem::Material m = ct::dem::Material::polypropylene();
  const auto law = ct::dem::make_contact_law(m, m, 1.0, 0.0);
  const Segment a{{-5e-3, 0, 0}, {5e-3, 0, 0}};
  double prev_ov = 0, prev_f = 0;
  Vector3d prev_n(0, 0, 0);
  const double dth = 2e-6;
  double max_dov = 0, max_df = 0, max_dn = 0;
  for (int k = -500; k <= 500; ++k) {
    const double th = dth * k;
    const Vector3d c(1e-3, 0, 2.9e-3), u(std::cos(th), 0, std::sin(th));
    const auto cc = capsule_contact(a, r, {c - 5e-3 * u, c + 5e-3 * u}, r);
    ASSERT_TRUE(cc.touching);
    Vector3d xi(0, 0, 0);
    const double f = ct::dem::hertz_mindlin_force(law, 0.5 * r, 1e-3, cc.overlap, cc.normal, Vector3d::Zero(), xi, 1e-6)
                         .fn_n;
    if (k > -500) {
      max_dov = std::max(max_dov, std::abs(cc.overlap - prev_ov));
      max_df = std::max(max_df, std::abs(f - prev_f));
      max_dn = std::max(max_dn, (cc.normal - prev_n).norm());
    }
    prev_ov = cc.overlap, prev_f = f, prev_n = cc.normal;
  }
  // d overlap/dθ ≤ B's half length (5 mm): |Δδ| ≤ 5e-3 × Δθ; the force follows with its own Lipschitz bound.
  EXPECT_LE(max_dov, 5.01e-3 * dth);
  EXPECT_GT(max_dov, 0.0);  // the overlap does vary (the test is not vacuous)
  EXPECT_LE(max_dn, 10 * dth);
  Vector3d xi0(0, 0, 0);
  const double fmax = ct::dem::hertz_mindlin_force(law, 0.5 * r, 1e-3, 0.1e-3 + 5e-3 * dth * 500, {0, 0, 1},
                                                   Vector3d::Zero(), xi0, 1e-6).fn_n;
  const double dfdd = 1.5 * fmax / (0.1e-3);  // |dF/dδ| ≤ 3/2 F/δ
  EXPECT_LE(max_df, dfdd * 5.01e-3 * dth);
}

TEST(CapsuleContact, StarShapeCapsules) {
  ct::StarShape hx;
  hx.d_mm = 3;
  hx.L_mm = 30;
  for (int a = 0; a < 6; ++a) {
    Vector3d e = Vector3d::Zero();
    e[a / 2] = (a % 2 == 0) ? 1.0 : -1.0;
    hx.arms.push_back(e);
  }
  const auto bc = ct::dem::body_capsules_m(hx);
  ASSERT_EQ(bc.axes_m.size(), 3u);
  EXPECT_NEAR(bc.radius_m, 1.5e-3, 1e-18);
  EXPECT_NEAR(bc.bounding_radius_m, 15e-3, 1e-15);
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR((bc.axes_m[c].p1 - bc.axes_m[c].p0).norm(), 27e-3, 1e-15);  // L − d
    EXPECT_NEAR((bc.axes_m[c].p1 + bc.axes_m[c].p0).norm(), 0.0, 1e-18);    // through the centre
    ASSERT_EQ(bc.arms_of_capsule[c].size(), 2u);
    EXPECT_NEAR(bc.axes_m[c].p1.normalized().dot(hx.arms[bc.arms_of_capsule[c][0]]), 1.0, 1e-15);
  }
  ct::StarShape sp;
  sp.d_mm = sp.L_mm = 9.5;
  const auto bs = ct::dem::body_capsules_m(sp);
  ASSERT_EQ(bs.axes_m.size(), 1u);
  EXPECT_EQ((bs.axes_m[0].p1 - bs.axes_m[0].p0).norm(), 0.0);
  EXPECT_NEAR(bs.bounding_radius_m, 4.75e-3, 1e-18);
  // A tripod-like set (no opposite arms) keeps one capsule per arm, from the centre.
  ct::StarShape tri = hx;
  tri.arms = {Vector3d(1, 0, 0), Vector3d(0, 1, 0), Vector3d(0, 0, 1)};
  const auto bt = ct::dem::body_capsules_m(tri);
  ASSERT_EQ(bt.axes_m.size(), 3u);
  EXPECT_EQ(bt.axes_m[0].p0.norm(), 0.0);
  ct::StarShape bad = hx;
  bad.L_mm = 2;
  EXPECT_THROW(ct::dem::body_capsules_m(bad), ct::ParameterError);
}
