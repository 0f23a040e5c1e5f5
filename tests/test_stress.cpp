// Tests of ct/stress.hpp against analytic stress states: the paper's cross with four equal tangential forces
// (σ = diag(−σ0, σ0) in its plane), a hydrostatic and a uniaxial state, invariance under rotation, the regions.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "ct/dem/system.hpp"
#include "ct/error.hpp"
#include "ct/stress.hpp"

namespace {
using ct::ContactForce;
using ct::ParticleCentre;
using Eigen::Matrix3d;
using Eigen::Vector3d;

// The paper's cross (Fig. tensileExp) in the x–z plane: arms along the diagonals u1 = (1,0,1)/√2, u2 = (−1,0,1)/√2
// and their opposites at lever arm a; at ±a u1 the force ±f u2, at ±a u2 the force ±f u1 — four equal forces at
// φ = 90°, net force 0, net torque 0. σ = (2 f a / V) (u2 u1ᵀ + u1 u2ᵀ) = (2 f a / V) diag(−1, 0, 1) (x horizontal:
// compressive; z vertical: tensile).
std::vector<ContactForce> cross(const Vector3d& c, double a, double f, std::int64_t id = 0) {
  const Vector3d u1 = Vector3d(1, 0, 1).normalized(), u2 = Vector3d(-1, 0, 1).normalized();
  return {{id, c + a * u1, f * u2}, {id, c - a * u1, -f * u2}, {id, c + a * u2, f * u1}, {id, c - a * u2, -f * u1}};
}

TEST(Stress, PaperCrossIsDiagMinusSigma0Sigma0) {
  const double a = 0.02, f = 3.0, V = 1e-5, s0 = 2 * f * a / V;
  const Vector3d c(0.1, -0.2, 0.3);
  const auto cs = cross(c, a, f);
  const std::vector<ParticleCentre> centres{{0, c}};
  const Matrix3d s = ct::stress_tensor_pa(cs, centres, V);
  Matrix3d want = Matrix3d::Zero();
  want(0, 0) = -s0;
  want(2, 2) = s0;
  EXPECT_LT((s - want).norm(), 1e-9 * s0) << s;
  const auto ps = ct::principal_stress(s);
  EXPECT_NEAR(ps.values_pa[0], -s0, 1e-9 * s0);
  EXPECT_NEAR(ps.values_pa[1], 0, 1e-9 * s0);
  EXPECT_NEAR(ps.values_pa[2], s0, 1e-9 * s0);
  EXPECT_NEAR(std::abs(ps.axes.col(0).x()), 1, 1e-12);  // σ1 (compressive) horizontal
  EXPECT_NEAR(std::abs(ps.axes.col(2).z()), 1, 1e-12);  // σ3 (tensile) vertical
  EXPECT_NEAR(ps.ratio31, -1, 1e-12);
  EXPECT_NEAR(ps.p_pa, 0, 1e-9 * s0);
  EXPECT_NEAR(ps.q_von_mises_pa, std::sqrt(3.0) * s0, 1e-9 * s0);    // sqrt(3/2 · 2 s0²)
  EXPECT_NEAR(ps.q_paper_pa, 1.5 * std::sqrt(2.0) * s0, 1e-9 * s0);  // (3/2) sqrt(2 s0²)
  EXPECT_NEAR(ps.antisymmetric_norm_pa, 0, 1e-9 * s0);
  for (double phi : ct::contact_phi_deg(cs, centres)) EXPECT_NEAR(phi, 90, 1e-9);
  const std::vector<double> th{30, 89.9, 90};
  const auto dec = ct::phi_decomposition(cs, centres, V, th);
  ASSERT_EQ(dec.size(), 3u);
  EXPECT_NEAR(dec[0].sigma3_proj_over_sigma1, 0, 1e-12);  // no contact below 90°
  EXPECT_NEAR(dec[1].sigma3_eigen_over_sigma1, 0, 1e-12);
  EXPECT_NEAR(dec[2].sigma3_proj_over_sigma1, -1, 1e-9);  // all: σ3/σ1
  EXPECT_NEAR(dec[2].sigma3_eigen_over_sigma1, -1, 1e-9);
  const auto h = ct::phi_histogram(ct::contact_phi_deg(cs, centres), 9);
  EXPECT_EQ(h[8], 4);
}

TEST(Stress, HydrostaticHasQZero) {
  // Six inward radial forces f at lever arm a along ±x, ±y, ±z: σ = −(f a / V) Σ r̂ r̂ᵀ = −(2 f a / V) I.
  const double a = 0.5, f = 2.0, V = 4.0, s = 2 * f * a / V;
  std::vector<ContactForce> cs;
  for (int k = 0; k < 3; ++k)
    for (int sg : {-1, 1}) {
      Vector3d u = Vector3d::Zero();
      u[k] = sg;
      cs.push_back({7, a * u, -f * u});
    }
  const std::vector<ParticleCentre> centres{{7, Vector3d::Zero()}};
  const auto ps = ct::principal_stress(ct::stress_tensor_pa(cs, centres, V));
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(ps.values_pa[k], -s, 1e-12);
  EXPECT_NEAR(ps.p_pa, -s, 1e-12);
  EXPECT_NEAR(ps.q_paper_pa, 0, 1e-12);
  EXPECT_NEAR(ps.q_von_mises_pa, 0, 1e-12);
  EXPECT_NEAR(ps.ratio31, 1, 1e-12);
  for (double phi : ct::contact_phi_deg(cs, centres)) EXPECT_NEAR(phi, 0, 1e-9);
}

TEST(Stress, UniaxialVonMisesIsTheAxialStress) {
  // Two inward forces f along z at ±a: σ = diag(0, 0, −2 f a / V); von Mises q = 2 f a / V, p = −(2 f a / V)/3,
  // the paper's (3/2)||s||_F = (3/2) sqrt(6)/3 · 2 f a / V.
  const double a = 1.5, f = 4.0, V = 2.0, s = 2 * f * a / V;
  const std::vector<ContactForce> cs{{1, {0, 0, a}, {0, 0, -f}}, {1, {0, 0, -a}, {0, 0, f}}};
  const std::vector<ParticleCentre> centres{{1, Vector3d::Zero()}};
  const auto ps = ct::principal_stress(ct::stress_tensor_pa(cs, centres, V));
  EXPECT_NEAR(ps.values_pa[0], -s, 1e-12);
  EXPECT_NEAR(ps.values_pa[1], 0, 1e-12);
  EXPECT_NEAR(ps.values_pa[2], 0, 1e-12);
  EXPECT_NEAR(std::abs(ps.axes.col(0).z()), 1, 1e-12);
  EXPECT_NEAR(ps.p_pa, -s / 3, 1e-12);
  EXPECT_NEAR(ps.q_von_mises_pa, s, 1e-12);
  EXPECT_NEAR(ps.q_paper_pa, 1.5 * std::sqrt(6.0) / 3 * s, 1e-12);
  EXPECT_NEAR(ps.ratio31, 0, 1e-12);
}

TEST(Stress, InvariantUnderRotation) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g(0, 1);
  auto rv = [&] { return Vector3d(g(rng), g(rng), g(rng)); };
  std::vector<ParticleCentre> centres;
  std::vector<ContactForce> cs;
  for (int i = 0; i < 5; ++i) {
    centres.push_back({10 + i, rv()});
    for (int k = 0; k < 6; ++k) cs.push_back({10 + i, centres.back().centre_m + rv(), rv(), 0.0});
  }
  const Matrix3d R = Eigen::AngleAxisd(0.7, Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  auto rc = centres;
  auto rcs = cs;
  for (auto& c : rc) c.centre_m = R * c.centre_m;
  for (auto& c : rcs) c.point_m = R * c.point_m, c.force_n = R * c.force_n;
  const double V = 3.0;
  const Matrix3d s = ct::stress_tensor_pa(cs, centres, V), rs = ct::stress_tensor_pa(rcs, rc, V);
  // Independent reference: element-wise sum of f_a r_b.
  Matrix3d ref = Matrix3d::Zero();
  for (const auto& c : cs) {
    const Vector3d r = c.point_m - centres[static_cast<std::size_t>(c.particle_id - 10)].centre_m;
    for (int p = 0; p < 3; ++p)
      for (int q = 0; q < 3; ++q) ref(p, q) += c.force_n[p] * r[q] / V;
  }
  EXPECT_LT((s - ref).norm(), 1e-12 * ref.norm());
  EXPECT_LT((rs - R * s * R.transpose()).norm(), 1e-12 * s.norm());
  const auto a = ct::principal_stress(s), b = ct::principal_stress(rs);
  EXPECT_LT((a.values_pa - b.values_pa).norm(), 1e-12 * s.norm());
  EXPECT_NEAR(a.p_pa, b.p_pa, 1e-12 * s.norm());
  EXPECT_NEAR(a.q_paper_pa, b.q_paper_pa, 1e-12 * s.norm());
  EXPECT_NEAR(a.q_von_mises_pa, b.q_von_mises_pa, 1e-12 * s.norm());
  EXPECT_NEAR(a.antisymmetric_norm_pa, b.antisymmetric_norm_pa, 1e-12 * s.norm());
  EXPECT_GT(a.antisymmetric_norm_pa, 0);  // random forces are not in torque balance
  const auto pa = ct::contact_phi_deg(cs, centres), pb = ct::contact_phi_deg(rcs, rc);
  for (std::size_t k = 0; k < pa.size(); ++k) EXPECT_NEAR(pa[k], pb[k], 1e-9);
  // Decomposition at 90° is the whole tensor; the projected curve is additive so it is monotone between the
  // contacts' φ and ends at σ3/σ1.
  const std::vector<double> th{90};
  EXPECT_NEAR(ct::phi_decomposition(cs, centres, V, th)[0].sigma3_proj_over_sigma1, a.ratio31, 1e-12);
  // Per-particle stresses sum (× V_i) to the total × V.
  const auto per = ct::particle_stresses_pa(cs, centres, 0.5);
  Matrix3d sum = Matrix3d::Zero();
  for (const auto& m : per) sum += m * 0.5;
  EXPECT_LT((sum - s * V).norm(), 1e-12 * sum.norm());
}

TEST(Stress, RegionsAndPerRegionStress) {
  ct::ShearGeometry g;
  g.axis_x_m = 1;
  g.axis_y_m = 2;
  g.plane_z_m = 3;
  g.radius_m = 0.5;
  g.length_m = 0.1;
  using R = ct::ShearRegion;
  EXPECT_TRUE(ct::in_region({1.2, 2, 3.05}, g, R::top_front));
  EXPECT_TRUE(ct::in_region({0.8, 2, 3.05}, g, R::top_back));
  EXPECT_TRUE(ct::in_region({1.2, 2, 2.95}, g, R::bottom_front));
  EXPECT_TRUE(ct::in_region({0.8, 2.1, 2.95}, g, R::bottom_back));
  EXPECT_FALSE(ct::in_region({1.2, 2, 3.15}, g, R::top_front));  // above L
  EXPECT_TRUE(ct::in_region({1.2, 2, 3.15}, g, R::window4L));
  EXPECT_FALSE(ct::in_region({1.2, 2, 3.25}, g, R::window4L));  // beyond 2L
  EXPECT_FALSE(ct::in_region({1.6, 2, 3.0}, g, R::window4L));   // outside R
  EXPECT_NEAR(ct::region_volume_m3(g, R::top_back), std::numbers::pi * 0.25 * 0.1 / 2, 1e-15);
  EXPECT_NEAR(ct::region_volume_m3(g, R::window4L), std::numbers::pi * 0.25 * 0.4, 1e-15);
  // One cross in top_back, one hydrostatic particle in bottom_front: each region sees only its own.
  std::vector<ParticleCentre> centres{{0, {0.8, 2, 3.05}}, {1, {1.2, 2, 2.95}}};
  auto cs = cross(centres[0].centre_m, 0.01, 1.0, 0);
  cs.push_back({1, centres[1].centre_m + Vector3d(0.01, 0, 0), {-1, 0, 0}});
  cs.push_back({1, centres[1].centre_m - Vector3d(0.01, 0, 0), {1, 0, 0}});
  const auto tb = ct::region_stress(cs, centres, g, R::top_back);
  EXPECT_EQ(tb.particles, 1u);
  EXPECT_NEAR(tb.principal.values_pa[2], 2 * 0.01 / tb.volume_m3, 1e-9);
  EXPECT_NEAR(tb.principal.ratio31, -1, 1e-9);
  const auto bf = ct::region_stress(cs, centres, g, R::bottom_front);
  EXPECT_EQ(bf.particles, 1u);
  EXPECT_NEAR(bf.sigma_pa(0, 0), -2 * 0.01 / bf.volume_m3, 1e-9);
  EXPECT_EQ(ct::region_stress(cs, centres, g, R::window4L).particles, 2u);
  EXPECT_EQ(ct::region_name(R::bottom_back), "bottom_back");
  // Sheared: the top half is measured from the displaced top tube's axis, the bottom half from the fixed one.
  g.top_axis_offset_m = Eigen::Vector2d(0.4, 0);
  EXPECT_TRUE(ct::in_region({1.2, 2, 3.05}, g, R::top_back));     // x − (1 + 0.4) < 0
  EXPECT_TRUE(ct::in_region({1.8, 2, 3.05}, g, R::top_front));
  EXPECT_TRUE(ct::in_region({1.8, 2, 3.05}, g, R::window4L));     // inside the top tube, outside the bottom one
  EXPECT_FALSE(ct::in_region({1.8, 2, 2.95}, g, R::window4L));
  EXPECT_TRUE(ct::in_region({1.2, 2, 2.95}, g, R::bottom_front));  // the bottom half does not move
}

TEST(Stress, DemBendingIsSumOfOverlapOverLever) {
  const std::vector<ParticleCentre> centres{{3, Vector3d::Zero()}, {4, Vector3d(1, 0, 0)}};
  const std::vector<ContactForce> cs{{3, {0.5, 0, 0}, {1, 0, 0}, 0.01},
                                     {3, {0, 0.25, 0}, {1, 0, 0}, 0.02},
                                     {4, {1, 0, 0}, {1, 0, 0}, 0.5},  // at the centre: skipped
                                     {4, {1, 2, 0}, {1, 0, 0}, 0.1}};
  const auto t = ct::dem_bending(cs, centres);
  EXPECT_NEAR(t[0], 0.01 / 0.5 + 0.02 / 0.25, 1e-15);
  EXPECT_NEAR(t[1], 0.1 / 2, 1e-15);
}

TEST(Stress, FromDemRecords) {
  // Two particles pressed together along x at the midpoint, plus a wall pushing particle 0 up: action–reaction
  // each particle of the pair sees an inward force f = 2 at lever a = 0.5, so σ_xx = −2 f a / V; the wall adds
  // f_z r_z = 1 · (−0.5) to σ_zz.
  ct::dem::ContactRecord pp, w;
  pp.i = 0;
  pp.j = 1;
  pp.point_m = {0.5, 0, 0};
  pp.force_on_i_n = {-2, 0, 0};  // on 0 (centre at 0): pushed towards −x
  pp.overlap_m = 1e-3;
  w.i = 0;
  w.j = -1;
  w.point_m = {0, 0, -0.5};
  w.force_on_i_n = {0, 0, 1};
  const std::vector<ct::dem::ContactRecord> recs{pp, w};
  const auto cs = ct::contact_forces_from_dem(recs);
  ASSERT_EQ(cs.size(), 3u);
  EXPECT_EQ(cs[1].particle_id, 1);
  EXPECT_EQ(cs[1].force_n, Vector3d(2, 0, 0));
  EXPECT_EQ(ct::contact_forces_from_dem(recs, false).size(), 2u);
  const std::vector<ParticleCentre> centres{{0, Vector3d::Zero()}, {1, Vector3d(1, 0, 0)}};
  const Matrix3d s = ct::stress_tensor_pa(cs, centres, 1.0);
  EXPECT_NEAR(s(0, 0), -2 * 2 * 0.5, 1e-15);
  EXPECT_NEAR(s(2, 2), -0.5, 1e-15);
  const auto t = ct::dem_bending(cs, centres);
  EXPECT_NEAR(t[1], 1e-3 / 0.5, 1e-15);
}

TEST(Stress, Errors) {
  const std::vector<ParticleCentre> dup{{1, Vector3d::Zero()}, {1, Vector3d::Ones()}};
  const std::vector<ContactForce> cs{{2, Vector3d::Ones(), Vector3d::Ones()}};
  EXPECT_THROW(ct::stress_tensor_pa(cs, dup, 1.0), ct::ParameterError);
  const std::vector<ParticleCentre> one{{1, Vector3d::Zero()}};
  EXPECT_THROW(ct::stress_tensor_pa(cs, one, 0.0), ct::ParameterError);
  EXPECT_THROW(ct::particle_stresses_pa(cs, one, 1.0), ct::InputError);
  EXPECT_THROW(ct::dem_bending(cs, one), ct::InputError);
  EXPECT_TRUE(ct::stress_tensor_pa(cs, one, 1.0).isZero());  // not listed: not counted
  ct::ShearGeometry g;
  EXPECT_THROW(ct::region_volume_m3(g, ct::ShearRegion::window4L), ct::ParameterError);
}

}  // namespace
