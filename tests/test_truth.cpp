// Tests of the ground truth (synth/truth): true bend angles against an independent fit written here, analytic
// cases, contact / near-pair / wall gaps against analytic values and brute-force sampling, and the files.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <random>
#include <sstream>

#include "ct/error.hpp"
#include "ct/particle.hpp"
#include "ct/synth/scene.hpp"
#include "ct/synth/truth.hpp"
#include "testutil.hpp"

namespace {

using namespace ct;
using namespace ct::synth;
constexpr double kPi = std::numbers::pi;

Eigen::Matrix3d random_rotation(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n;
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

// The test's own centreline: straight to `start`, then an arc of the remaining length turning towards b by phi.
Eigen::Vector3d my_arc_point(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double phi_deg, double start, double h,
                             double s) {
  if (phi_deg == 0 || s <= start) return s * a;
  const double phi = phi_deg * kPi / 180, len = h - start, R = len / phi;  // phi may be negative: R negative, same arc
  const double t = (s - start) / R;
  return start * a + R * std::sin(t) * a + R * (1 - std::cos(t)) * b;
}

// Independent fit: 2e5 points uniform in arc length (random grid phase), selected by centre distance, TLS by
// Eigen's SVD of the centred point matrix.
std::array<double, 12> my_bend_angles(const StarShape& sh, const std::vector<ArmBend>& bends, double from, double to,
                                      std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  const double h = sh.arm_half_length_mm();
  std::uniform_real_distribution<double> us(0, 1);
  std::array<Eigen::Vector3d, 6> u;
  for (int a = 0; a < 6; ++a) {
    const ArmBend b = bends.empty() ? ArmBend{} : bends[a];
    std::vector<Eigen::Vector3d> pts;
    const int n = 100000;
    const double jitter = us(rng);  // a random phase of the uniform grid: independent of the library's nodes
    for (int i = 0; i < n; ++i) {
      Eigen::Vector3d p = my_arc_point(sh.arms[a], b.bend_dir_body, b.tip_angle_deg, b.start_mm, h, h * (i + jitter) / n);
      if (p.norm() >= from && p.norm() <= to) pts.push_back(p);
    }
    Eigen::MatrixXd M(pts.size(), 3);
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& p : pts) mean += p;
    mean /= double(pts.size());
    for (std::size_t i = 0; i < pts.size(); ++i) M.row(Eigen::Index(i)) = (pts[i] - mean).transpose();
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(M, Eigen::ComputeThinV);
    Eigen::Vector3d dir = svd.matrixV().col(0);
    if (dir.dot(mean) < 0) dir = -dir;
    u[a] = dir;
  }
  std::array<double, 12> th{};
  for (int q = 0; q < 12; ++q) {
    auto [a, b] = kHexapodArmPairs[q];
    th[q] = 90.0 - std::acos(std::clamp(u[a].dot(u[b]), -1.0, 1.0)) * 180 / kPi;
  }
  return th;
}

TEST(Truth, StraightArmsGiveZero) {
  Scene s;
  s.volume.shape = {10, 10, 10};
  s.shapes = {StarShape::hexapod(3, 30), StarShape::hexapod(3, 9.9)};
  for (int i = 0; i < 4; ++i) {
    SceneParticle p;
    p.id = i;
    p.shape = i % 2;
    p.centre_mm = {100.0 * i, 0, 0};
    p.R = random_rotation(i + 1);
    s.particles.push_back(p);
  }
  Truth t = compute_truth(s);
  ASSERT_EQ(t.particles.size(), 4u);
  for (const auto& p : t.particles) {
    for (double b : p.bend_deg) EXPECT_LT(std::abs(b), 1e-9);
    EXPECT_LT(p.theta_sum_deg, 1e-8);
    EXPECT_DOUBLE_EQ(p.fit_from_mm, 1.5);
    EXPECT_DOUBLE_EQ(p.fit_to_mm, 0.5 * (p.L_mm - p.d_mm));
    ASSERT_EQ(p.arm_line_dir.size(), 6u);
    EXPECT_LT((p.arm_line_dir[3] - (-p.R.col(1))).norm(), 1e-12);  // arm 3 = −y body axis, in the lab
  }
  EXPECT_TRUE(t.pairs.empty());
}

// A uniformly sampled circular arc from the centre is symmetric about its chord's perpendicular bisector, so its
// TLS line runs along the chord: turned by φ/2. Arm 0 (+x) bent towards +y (arm 2) by φ over the whole fit range:
// θ(0,2) = +φ/2 (closing), θ(0,3) = −φ/2 (opening), the others 0.
TEST(Truth, ArcFromTheCentreTurnsTheLineByHalfTheTipAngle) {
  StarShape sh = StarShape::hexapod(2, 22);  // h = 10
  for (double phi : {4.0, 15.0, -30.0}) {
    std::vector<ArmBend> b(6);
    b[0] = {phi, {0, 1, 0}, 0.0};
    auto th = true_bend_angles_deg(sh, b, 0.0, 10.0, 4001);
    EXPECT_NEAR(th[0], phi / 2, 1e-9) << phi;   // (0,2)
    EXPECT_NEAR(th[1], -phi / 2, 1e-9) << phi;  // (0,3)
    EXPECT_NEAR(th[2], 0, 1e-9);                // (0,4)
    EXPECT_NEAR(th[3], 0, 1e-9);                // (0,5)
    for (int q = 4; q < 12; ++q) EXPECT_NEAR(th[q], 0, 1e-9);
  }
}

TEST(Truth, BendAnglesMatchAnIndependentDenseFit) {
  std::mt19937_64 rng(21);
  std::uniform_real_distribution<double> uphi(-25, 25), uang(0, 2 * kPi), ust(0, 3);
  for (double L : {9.9, 30.0}) {
    StarShape sh = StarShape::hexapod(3, L);
    const double h = sh.arm_half_length_mm();
    std::vector<ArmBend> bends(6);
    for (int a = 0; a < 6; ++a) {
      Eigen::Vector3d e1 = sh.arms[a].unitOrthogonal(), e2 = sh.arms[a].cross(e1);
      const double w = uang(rng);
      bends[a] = {uphi(rng), std::cos(w) * e1 + std::sin(w) * e2, std::min(ust(rng), 0.5 * h)};
    }
    for (auto [from, to] : {std::pair{1.5, h}, std::pair{0.0, h}, std::pair{0.3 * h, 0.8 * h}}) {
      auto mine = true_bend_angles_deg(sh, bends, from, to, 4000);
      auto ref = my_bend_angles(sh, bends, from, to, 5);
      if (from == 0.0) {
        auto fine = true_bend_angles_deg(sh, bends, from, to, 64000);  // the library's own O(N⁻²) convergence
        for (int q = 0; q < 12; ++q) EXPECT_NEAR(mine[q], fine[q], 1e-6);
      }
      double worst = 0;
      for (int q = 0; q < 12; ++q) {
        EXPECT_NEAR(mine[q], ref[q], 2e-4) << "L " << L << " pair " << q << " from " << from;
        worst = std::max(worst, std::abs(mine[q] - ref[q]));
      }
      std::printf("L %g fit [%.3g, %.3g] mm: max |theta - independent fit| = %.2e deg\n", L, from, to, worst);
      // sanity: these bends are far from zero
      double tot = 0;
      for (double x : mine) tot += std::abs(x);
      EXPECT_GT(tot, 1.0);
    }
  }
  // compute_truth uses the default range d/2 .. h and sums |θ|
  Scene s;
  s.volume.shape = {1, 1, 1};
  s.shapes = {StarShape::hexapod(3, 30)};
  SceneParticle p;
  p.bends.assign(6, ArmBend{});
  p.bends[4] = {10.0, {1, 0, 0}, 0.0};
  p.R = random_rotation(9);
  s.particles = {p};
  Truth t = compute_truth(s);
  auto ref = my_bend_angles(s.shapes[0], p.bends, 1.5, 13.5, 8);
  double sum = 0;
  for (int q = 0; q < 12; ++q) {
    EXPECT_NEAR(t.particles[0].bend_deg[q], ref[q], 2e-4);
    sum += std::abs(ref[q]);
  }
  EXPECT_NEAR(t.particles[0].theta_sum_deg, sum, 1e-3);
  EXPECT_NE(t.particles[0].flags.find("bent"), std::string::npos);
  EXPECT_THROW(true_bend_angles_deg(s.shapes[0], {}, 20.0, 30.0, 101), ParameterError);
}

Scene two_hexapods(double dz, double voxel_mm) {
  Scene s;
  s.volume.shape = {40, 40, 40};
  s.volume.voxel_mm = voxel_mm;
  s.shapes = {StarShape::hexapod(2, 20), StarShape::hexapod(2, 30)};  // r = 1, h = 9 and 14
  SceneParticle a, b;
  a.id = 10;
  b.id = 20;
  b.shape = 1;
  b.centre_mm = {5, 0, 17 + dz};  // its −z arm (arm 5) ends (cap centre) at (5, 0, 3 + dz), above A's +x arm;
                                  // its horizontal arms pass 8 mm above A's +z arm tip
  s.particles = {a, b};
  return s;
}

TEST(Truth, CrossedArmsAnalyticGap) {
  // centreline distance 3 + dz → gap 1 + dz mm
  {
    Truth t = compute_truth(two_hexapods(0.0, 0.5));  // gap 1 mm = 2 vox: a near pair, not a contact
    ASSERT_EQ(t.pairs.size(), 1u);
    const auto& k = t.pairs[0];
    EXPECT_EQ(k.a, 10);
    EXPECT_EQ(k.b, 20);
    EXPECT_EQ(k.arm_a, 0);
    EXPECT_EQ(k.arm_b, 5);
    EXPECT_NEAR(k.gap_mm, 1.0, 1e-12);
    EXPECT_NEAR(k.gap_vox, 2.0, 1e-12);
    EXPECT_NEAR((k.normal - Eigen::Vector3d(0, 0, 1)).norm(), 0, 1e-12);
    EXPECT_NEAR((k.point_mm - Eigen::Vector3d(5, 0, 1.5)).norm(), 0, 1e-12);
  }
  {
    Truth t = compute_truth(two_hexapods(-1.3, 0.5));  // overlap 0.3 mm: a contact
    ASSERT_EQ(t.pairs.size(), 1u);
    EXPECT_NEAR(t.pairs[0].gap_mm, -0.3, 1e-12);
  }
  EXPECT_TRUE(compute_truth(two_hexapods(0.6, 0.5)).pairs.empty());  // gap 1.6 mm = 3.2 vox ≥ 3
}

// Random bent pairs: the reported gap against brute force on densely sampled centrelines (test's own formula).
TEST(Truth, BentPairGapAgainstBruteForce) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(-1, 1), uphi(-30, 30);
  StarShape sh = StarShape::hexapod(2, 16);  // h = 7
  int tested = 0;
  for (int trial = 0; trial < 30 && tested < 6; ++trial) {
    Scene s;
    s.volume.shape = {10, 10, 10};
    s.volume.voxel_mm = 1.0;
    s.shapes = {sh};
    SceneParticle a, b;
    a.id = 0;
    b.id = 1;
    a.R = random_rotation(trial * 2 + 1);
    b.R = random_rotation(trial * 2 + 2);
    b.centre_mm = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized() * 10.0;
    for (auto* p : {&a, &b}) {
      p->bends.assign(6, ArmBend{});
      for (int k = 0; k < 6; ++k) p->bends[k] = {uphi(rng), sh.arms[k].unitOrthogonal(), 1.0};
    }
    s.particles = {a, b};
    TruthParams prm;
    prm.near_gap_vox = 100;  // report everything
    Truth t = compute_truth(s, prm);
    ASSERT_FALSE(t.pairs.empty());
    double best = 1e300;
    const int m = 600;
    std::vector<std::vector<Eigen::Vector3d>> pa(6), pb(6);
    for (int k = 0; k < 6; ++k)
      for (int i = 0; i <= m; ++i) {
        const double sg = 7.0 * i / m;
        pa[k].push_back(a.centre_mm + a.R * my_arc_point(sh.arms[k], a.bends[k].bend_dir_body, a.bends[k].tip_angle_deg, 1.0, 7, sg));
        pb[k].push_back(b.centre_mm + b.R * my_arc_point(sh.arms[k], b.bends[k].bend_dir_body, b.bends[k].tip_angle_deg, 1.0, 7, sg));
      }
    for (int ka = 0; ka < 6; ++ka)
      for (int kb = 0; kb < 6; ++kb)
        for (const auto& x : pa[ka])
          for (const auto& y : pb[kb]) best = std::min(best, (x - y).squaredNorm());
    const double brute_gap = std::sqrt(best) - 2.0;
    // the sampled minimum is an upper bound; its excess over the true one is ≤ half a sample spacing (5.8e-3 mm)
    EXPECT_LE(t.pairs[0].gap_mm, brute_gap + 1e-9);
    EXPECT_GT(t.pairs[0].gap_mm, brute_gap - 6e-3);
    ++tested;
  }
  EXPECT_EQ(tested, 6);
}

TEST(Truth, TubeWallAndFloor) {
  Scene s;
  s.volume.shape = {10, 10, 10};
  s.volume.voxel_mm = 0.5;
  s.shapes = {StarShape::hexapod(2, 20), StarShape::sphere(4)};
  SceneParticle a;
  a.id = 1;
  a.centre_mm = {30, 0, 20};  // +x arm solid reaches ρ = 30 + 9 + 1 = 40
  SceneParticle b;
  b.id = 2;
  b.shape = 1;
  b.centre_mm = {0, 0, 1.9};  // sphere r = 2 on the floor z = 0: overlap 0.1
  s.particles = {a, b};
  Tube t;
  t.inner_radius_mm = 40.5;
  t.outer_radius_mm = 50;
  s.tubes = {t};
  s.floor = Floor{0.0, 0.0};
  Truth tr = compute_truth(s);
  int wall = 0, floor = 0;
  for (const auto& k : tr.pairs) {
    if (k.b == kWallId) {
      ++wall;
      EXPECT_EQ(k.a, 1);
      EXPECT_EQ(k.arm_a, 0);
      EXPECT_EQ(k.arm_b, 0);
      EXPECT_NEAR(k.gap_mm, 0.5, 1e-12);
      EXPECT_NEAR((k.normal - Eigen::Vector3d(1, 0, 0)).norm(), 0, 1e-12);
      EXPECT_NEAR((k.point_mm - Eigen::Vector3d(40.25, 0, 20)).norm(), 0, 1e-12);
    }
    if (k.b == kFloorId) {
      ++floor;
      EXPECT_EQ(k.a, 2);
      EXPECT_NEAR(k.gap_mm, -0.1, 1e-12);
      EXPECT_NEAR(k.point_mm.z(), -0.05, 1e-12);
    }
  }
  EXPECT_EQ(wall, 1);
  EXPECT_EQ(floor, 1);
  // a bent arm reaching further out: the wall gap follows the arc's farthest point (analytic: the tip tangent
  // turns away from the axis; compare with dense sampling)
  s.particles[0].bends.assign(6, ArmBend{});
  s.particles[0].bends[2] = {40.0, {1, 0, 0}, 0.0};  // the +y arm bends towards +x (outwards)
  s.tubes[0].inner_radius_mm = 45;
  TruthParams all;
  all.near_gap_vox = 100;  // report every wall gap below 50 mm
  tr = compute_truth(s, all);
  double rmax = 0;
  ArmCurve c = arm_curve(s.shapes[0], 2, &s.particles[0].bends[2]);
  for (int i = 0; i <= 200000; ++i) {
    Eigen::Vector3d p = s.particles[0].centre_mm + c.point(9.0 * i / 200000);
    rmax = std::max(rmax, std::hypot(p.x(), p.y()));
  }
  bool seen = false;
  for (const auto& k : tr.pairs)
    if (k.b == kWallId && k.arm_a == 2) {
      seen = true;
      EXPECT_NEAR(k.gap_mm, 45 - rmax - 1, 1e-8);
    }
  EXPECT_TRUE(seen);
  EXPECT_GT(rmax, 33.0);  // the bend moved the arm outwards (straight: ρ = √(30² + 9²) = 31.3)
}

TEST(Truth, FilesHaveTheIssueColumns) {
  test::TempDir tmp;
  Scene s = two_hexapods(-1.3, 0.5);
  Tube t;
  t.inner_radius_mm = 20.5;  // A's arms reach 10 from its centre at the axis: gap 10.5 → not near; B: 5 + 15 = 20 → 0.5
  t.outer_radius_mm = 22;
  s.tubes = {t};
  Truth tr = compute_truth(s);
  write_truth(tmp.path / "truth", tr);
  auto lines = [&](const char* name) {
    std::ifstream f(tmp.path / "truth" / name);
    std::vector<std::string> out;
    std::string l;
    while (std::getline(f, l)) out.push_back(l);
    return out;
  };
  auto p = lines("particles.csv");
  ASSERT_EQ(p.size(), 3u);
  EXPECT_EQ(p[0],
            "id,x,y,z,r00,r01,r02,r10,r11,r12,r20,r21,r22,overlap,bend_0,bend_1,bend_2,bend_3,bend_4,bend_5,bend_6,"
            "bend_7,bend_8,bend_9,bend_10,bend_11,theta_sum,flags");
  EXPECT_EQ(p[1].substr(0, 3), "10,");
  auto c = lines("contacts.csv");
  ASSERT_GE(c.size(), 2u);
  EXPECT_EQ(c[0], "id_a,id_b,x,y,z,nx,ny,nz,arm_a,arm_b");
  EXPECT_EQ(c[1].substr(0, 6), "10,20,");
  auto n = lines("near_pairs.csv");
  EXPECT_EQ(n[0], "id_a,id_b,x,y,z,nx,ny,nz,arm_a,arm_b,gap_vox");
  bool wall = false;
  for (const auto& l : n) wall = wall || l.rfind("20,wall,", 0) == 0;
  EXPECT_TRUE(wall);
  std::ifstream jf(tmp.path / "truth" / "truth.json");
  auto j = nlohmann::json::parse(jf);
  EXPECT_EQ(j["format"], "ct-truth");
  EXPECT_EQ(j["particles"].size(), 2u);
  EXPECT_EQ(j["pairs"][0]["contact"], true);
}

}  // namespace
