// Tests of ct/rigid_cluster.hpp on cases with known answers: a hand-built cluster (ties, NaN, q = 14/20/30 %), θ_i
// against a reference matched by id, the inertia of a symmetric point set (exact) and of points sampled in a solid
// ellipsoid (analytic M(b²+c²)/5 …), ⟨θ_i⟩ profiles, the fabric of isotropic and aligned normals.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "ct/error.hpp"
#include "ct/rigid_cluster.hpp"

namespace {
using ct::Member;
using Eigen::Matrix3d;
using Eigen::Vector3d;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

TEST(RigidCluster, HandBuiltClusterWithTiesAndNaN) {
  const std::vector<std::int64_t> ids{10, 11, 12, 13, 14, 15, 16, 17, 18, 19};
  const std::vector<double> th{5, 9, 7, 9, 1, 0, 3, 2, 7, kNaN};
  const std::vector<int> z{4, 8, 6, 10, 3, 2, 5, 4, 7, 1};
  // 9 finite: 14 % → floor(1.26 + 0.5) = 1: the tie 9 (ids 11, 13) goes to the lower id.
  auto m = ct::select_rigid_cluster(ids, th, 14);
  std::vector<Member> want(10, Member::other);
  want[1] = Member::cluster;
  want[9] = Member::unranked;
  EXPECT_EQ(m, want);
  // 20 % → floor(1.8 + 0.5) = 2: both 9s. 30 % → 3: then the tie 7 (ids 12, 18) → 12.
  m = ct::select_rigid_cluster(ids, th, 20);
  want[3] = Member::cluster;
  EXPECT_EQ(m, want);
  m = ct::select_rigid_cluster(ids, th, 30);
  want[2] = Member::cluster;
  EXPECT_EQ(m, want);
  const auto s = ct::cluster_stats(m, th, z);
  EXPECT_EQ(s.n_cluster, 3u);
  EXPECT_EQ(s.n_other, 6u);
  EXPECT_DOUBLE_EQ(s.mean_z_cluster, (8 + 10 + 6) / 3.0);
  EXPECT_DOUBLE_EQ(s.mean_z_other, (4 + 3 + 2 + 5 + 4 + 7) / 6.0);
  EXPECT_DOUBLE_EQ(s.mean_z, (8 + 10 + 6 + 4 + 3 + 2 + 5 + 4 + 7) / 9.0);
  EXPECT_DOUBLE_EQ(s.theta_sum_cluster_deg, 25);
  EXPECT_DOUBLE_EQ(s.theta_sum_other_deg, 18);
  EXPECT_DOUBLE_EQ(s.theta_total_deg, 43);
  // q = 0: C empty (⟨Z⟩_C NaN); q = 100: every finite one.
  const auto s0 = ct::cluster_stats(ct::select_rigid_cluster(ids, th, 0), th, z);
  EXPECT_EQ(s0.n_cluster, 0u);
  EXPECT_TRUE(std::isnan(s0.mean_z_cluster));
  EXPECT_EQ(ct::cluster_stats(ct::select_rigid_cluster(ids, th, 100), th, z).n_cluster, 9u);
  // Input order does not matter: reversed input, same members.
  std::vector<std::int64_t> rid(ids.rbegin(), ids.rend());
  std::vector<double> rth(th.rbegin(), th.rend());
  const auto rm = ct::select_rigid_cluster(rid, rth, 30);
  for (std::size_t i = 0; i < 10; ++i) EXPECT_EQ(rm[9 - i], m[i]);
  EXPECT_THROW(ct::select_rigid_cluster(ids, th, 101), ct::ParameterError);
  EXPECT_THROW(ct::select_rigid_cluster(std::vector<std::int64_t>{1}, th, 14), ct::ParameterError);
}

TEST(RigidCluster, ThetaAgainstReferenceById) {
  ct::ParticleBends a{5, {}}, b{6, {}}, ra{5, {}}, rc{7, {}};
  a.bend_deg[0] = 2;
  a.bend_deg[3] = -1;
  ra.bend_deg[0] = -0.5;
  ra.bend_deg[5] = 0.25;
  EXPECT_DOUBLE_EQ(ct::theta_sum_deg(a.bend_deg), 3);
  const std::vector<ct::ParticleBends> scan{a, b}, ref{rc, ra};
  const auto paper = ct::theta_against_reference_deg(scan, ref);
  EXPECT_DOUBLE_EQ(paper[0], std::abs(3 - 0.75));
  EXPECT_TRUE(std::isnan(paper[1]));  // id 6 has no reference
  const auto sad = ct::theta_against_reference_deg(scan, ref, ct::ThetaRule::sum_abs_difference);
  EXPECT_DOUBLE_EQ(sad[0], 2.5 + 1 + 0.25);
  const std::vector<ct::ParticleBends> dup{ra, ra};
  EXPECT_THROW(ct::theta_against_reference_deg(scan, dup), ct::ParameterError);
}

TEST(RigidCluster, InertiaOfSymmetricPointsIsExact) {
  // ±3 x, ±2 y, ±1 z (unit masses), shifted: I = diag(2(b²+c²), 2(a²+c²), 2(a²+b²)) = diag(10, 20, 26).
  const Vector3d c(5, -1, 2);
  std::vector<Vector3d> p{c + Vector3d(3, 0, 0), c - Vector3d(3, 0, 0), c + Vector3d(0, 2, 0),
                          c - Vector3d(0, 2, 0), c + Vector3d(0, 0, 1), c - Vector3d(0, 0, 1)};
  const auto s = ct::cluster_shape(p);
  EXPECT_LT((s.centre_of_mass - c).norm(), 1e-12);
  EXPECT_NEAR(s.moments[0], 26, 1e-12);
  EXPECT_NEAR(s.moments[1], 20, 1e-12);
  EXPECT_NEAR(s.moments[2], 10, 1e-12);
  EXPECT_NEAR(s.i2_over_i1, 20.0 / 26, 1e-12);
  EXPECT_NEAR(s.i3_over_i1, 10.0 / 26, 1e-12);
  EXPECT_NEAR(s.axes(2, 0), 1, 1e-12);  // I1 about z (sign rule: largest component positive)
  EXPECT_NEAR(s.axes(1, 1), 1, 1e-12);
  EXPECT_NEAR(s.axes(0, 2), 1, 1e-12);
  // Masses: doubling the z pair (at distance 1) adds 2 · 1² to I_xx and I_yy only: diag(10 + 2, 20 + 2, 26).
  const std::vector<double> m{1, 1, 1, 1, 2, 2};
  const auto sm = ct::cluster_shape(p, m);
  EXPECT_NEAR(sm.moments[0], 26, 1e-12);
  EXPECT_NEAR(sm.moments[1], 22, 1e-12);
  EXPECT_NEAR(sm.moments[2], 12, 1e-12);
  EXPECT_THROW(ct::cluster_shape({}), ct::ParameterError);
}

TEST(RigidCluster, InertiaOfSampledEllipsoid) {
  // Uniform points in a solid ellipsoid, semi-axes a = 3, b = 2, c = 1, rotated and shifted: per unit mass the
  // moments are (a²+b²)/5 = 2.6 (about c), (a²+c²)/5 = 2 (about b), (b²+c²)/5 = 1 (about a).
  const double a = 3, b = 2, c = 1;
  const Matrix3d R = Eigen::AngleAxisd(0.9, Vector3d(1, -1, 2).normalized()).toRotationMatrix();
  const Vector3d t(10, 20, 30);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Vector3d> p;
  while (p.size() < 40000) {
    const Vector3d q(u(rng), u(rng), u(rng));
    if (q.squaredNorm() <= 1) p.push_back(t + R * Vector3d(a * q.x(), b * q.y(), c * q.z()));
  }
  const auto s = ct::cluster_shape(p);
  const double n = static_cast<double>(p.size());
  EXPECT_NEAR(s.moments[0] / n, 2.6, 0.02 * 2.6);
  EXPECT_NEAR(s.moments[1] / n, 2.0, 0.02 * 2.0);
  EXPECT_NEAR(s.moments[2] / n, 1.0, 0.02 * 1.0);
  EXPECT_NEAR(s.i2_over_i1, 2.0 / 2.6, 0.02);
  EXPECT_NEAR(s.i3_over_i1, 1.0 / 2.6, 0.02);
  EXPECT_GT(std::abs(s.axes.col(0).dot(R.col(2))), 0.999);
  EXPECT_GT(std::abs(s.axes.col(2).dot(R.col(0))), 0.999);
  EXPECT_LT((s.centre_of_mass - t).norm(), 0.05);
}

TEST(RigidCluster, ClusterPointsAndProfile) {
  const std::vector<Vector3d> centres{{0, 0, 1}, {0, 0, 2}, {0, 0, 3}};
  const std::vector<Member> m{Member::cluster, Member::other, Member::cluster};
  const auto cp = ct::cluster_points(centres, m);
  ASSERT_EQ(cp.size(), 2u);
  EXPECT_EQ(cp[1].z(), 3);
  // Plane at z0 = 10, L = 4 → window 2, centres −2, 0, 2 (profile_centres(2, 2)).
  const std::vector<double> z{8.9, 9.5, 10.0, 10.99, 11.0, 12.5, 20}, th{1, 2, 3, 4, 5, kNaN, 7};
  const auto wc = ct::profile_centres(2, 2);
  ASSERT_EQ(wc, (std::vector<double>{-2, 0, 2}));
  const auto pr = ct::theta_profile(z, th, 10, 0.5 * 4, wc);
  ASSERT_EQ(pr.size(), 3u);
  EXPECT_EQ(pr[0].count, 1u);  // h ∈ [−3, −1): 8.9 → −1.1
  EXPECT_DOUBLE_EQ(pr[0].mean, 1);
  EXPECT_EQ(pr[1].count, 3u);  // [−1, 1): −0.5, 0, 0.99 (1.0 belongs to the next window)
  EXPECT_DOUBLE_EQ(pr[1].mean, 3);
  EXPECT_EQ(pr[2].count, 1u);  // [1, 3): 1.0 and 2.5 (NaN skipped)
  EXPECT_DOUBLE_EQ(pr[2].mean, 5);
  const std::vector<double> far{100};
  EXPECT_TRUE(std::isnan(ct::theta_profile(z, th, 10, 2, far)[0].mean));
}

TEST(RigidCluster, FabricOfKnownNormals) {
  const std::vector<Vector3d> axes6{{1, 0, 0}, {-1, 0, 0}, {0, 2, 0}, {0, -1, 0}, {0, 0, 3}, {0, 0, -1}};
  const auto f6 = ct::fabric_tensor(axes6);
  EXPECT_LT((f6.tensor - Matrix3d::Identity() / 3).norm(), 1e-15);
  EXPECT_NEAR(f6.anisotropy, 0, 1e-15);
  const std::vector<Vector3d> along_z{{0, 0, 1}, {0, 0, -2}, {0, 0, 0.5}, {0, 0, 0}};  // the zero one is skipped
  const auto fz = ct::fabric_tensor(along_z);
  EXPECT_EQ(fz.n, 3u);
  Matrix3d want = Matrix3d::Zero();
  want(2, 2) = 1;
  EXPECT_LT((fz.tensor - want).norm(), 1e-15);
  EXPECT_NEAR(fz.anisotropy, 1, 1e-12);
  EXPECT_NEAR(fz.eigenvalues[2], 1, 1e-12);
  EXPECT_NEAR(std::abs(fz.axes(2, 2)), 1, 1e-12);
  // Uniform random directions: F → 1/3 within sampling (σ of an entry ≈ 0.3/sqrt(N)).
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g(0, 1);
  std::vector<Vector3d> iso;
  for (int k = 0; k < 100000; ++k) iso.emplace_back(g(rng), g(rng), g(rng));
  const auto fi = ct::fabric_tensor(iso);
  EXPECT_LT((fi.tensor - Matrix3d::Identity() / 3).cwiseAbs().maxCoeff(), 0.005);
  EXPECT_LT(fi.anisotropy, 0.01);
  EXPECT_NEAR(fi.tensor.trace(), 1, 1e-12);
  EXPECT_EQ(ct::fabric_tensor({}).n, 0u);
}

}  // namespace
