// Shear cell walls and the shear mode: the support acts only outside the bottom tube's footprint and moves with the
// top tube; a sphere on the support is held at the support height while the moving top tube's wall pushes it;
// snapshots and the force curve are recorded at the requested displacements; the inertial number is reported.
#include "ct/dem/shear.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "ct/error.hpp"

using namespace ct::dem;
using Eigen::Vector3d;

TEST(DemShear, CellWallGeometry) {
  ShearCell c;
  Walls ws = shear_cell_walls(c);
  ASSERT_EQ(ws.list.size(), 4u);
  const double r = 1.5e-3;
  // Bottom tube: a point 0.5 mm from the wall at z = 40 mm overlaps by r − 0.5 mm, normal inwards.
  WallHit h = wall_contact(ws.list[1], Vector3d(0.0475, 0, 0.04), r);
  EXPECT_TRUE(h.touching);
  EXPECT_NEAR(h.overlap_m, 1e-3, 1e-12);
  EXPECT_NEAR((h.normal - Vector3d(-1, 0, 0)).norm(), 0.0, 1e-12);
  EXPECT_FALSE(wall_contact(ws.list[2], Vector3d(0.0475, 0, 0.04), r).touching);  // the top tube is higher
  // Displace the top tube by 30 mm: its wall follows, the support appears outside the bottom footprint only.
  ws.list[kShearTopTube].offset_m.x() = 0.03;
  ws.list[kShearSupport].offset_m.x() = 0.03;
  h = wall_contact(ws.list[kShearTopTube], Vector3d(0.0775, 0, 0.1), r);
  EXPECT_NEAR(h.overlap_m, 1e-3, 1e-12);
  const double z_sup = c.bottom_height_m + c.gap_m;
  h = wall_contact(ws.list[kShearSupport], Vector3d(0.06, 0, z_sup + 1e-3), r);
  EXPECT_TRUE(h.touching);
  EXPECT_NEAR(h.overlap_m, 0.5e-3, 1e-12);
  EXPECT_FALSE(wall_contact(ws.list[kShearSupport], Vector3d(0.03, 0, z_sup + 1e-3), r).touching);  // over the bottom
  // No end point can pass through the gap: at the gap mid-plane one of the tubes acts.
  const Vector3d in_gap(0.0475, 0, c.bottom_height_m + 0.5 * c.gap_m);
  ws.list[kShearTopTube].offset_m.setZero();
  EXPECT_TRUE(wall_contact(ws.list[1], in_gap, r).touching || wall_contact(ws.list[2], in_gap, r).touching);
}

namespace {

// 9.5 mm acrylic spheres in the default shear cell with the top tube already displaced by 30 mm, and one sphere on
// the support (x = 72 mm, outside the bottom footprint), 0.5 mm from the top tube's +x wall (at 78 mm).
struct SupportedSphere {
  Material m = Material::acrylic();
  double r = 4.75e-3, mass = m.rho_kg_m3 * 4.0 / 3.0 * M_PI * r * r * r;
  ShearCell cell;
  double z_sup = cell.bottom_height_m + cell.gap_m;
  System sys;
  SupportedSphere() {
    add_type(sys,
             make_particle_type(ct::StarShape::sphere(9.5), m, mass, Eigen::Matrix3d::Identity() * 0.4 * mass * r * r),
             0.6, m, 0.6, 0.36);
    install_shear_cell(sys, cell);
    sys.walls.list[kShearTopTube].offset_m.x() = 0.03;
    sys.walls.list[kShearSupport].offset_m.x() = 0.03;
    Body b;
    b.x_m = Vector3d(0.078 - r - 0.5e-3, 0, z_sup + r);
    add_body(sys, b);
  }
};

}  // namespace

TEST(DemShear, SupportedSpherePushedByTopTube) {
  SupportedSphere t;
  auto& [m, r, mass, cell, z_sup, sys] = t;
  sys.dt_s = 2e-6;
  ShearOptions o;
  o.cell = cell;
  o.speed_m_s = -0.05;  // drive back towards the bottom tube: the +x wall pushes the sphere
  o.displacement_m = 0.005;
  o.record_every_m = 0.5e-3;
  o.snapshot_displacements_m = {0.0, 0.0025, 0.005};
  const ShearResult res = shear(sys, o);
  EXPECT_FALSE(res.nan_found);
  EXPECT_EQ(res.n_escaped, 0);
  ASSERT_EQ(res.snapshots.size(), 3u);
  EXPECT_NEAR(res.snapshots[2].displacement_m, 0.005, 1e-6);
  EXPECT_EQ(res.displacement_m.size(), 11u);
  EXPECT_NEAR(sys.walls.list[kShearTopTube].offset_m.x(), 0.025, 1e-6);
  // Pushed (struck at 0.05 m/s with e = 0.6 it slides ahead of the wall on the frictionless support): at least
  // 4.5 mm from its start, never behind the wall (now at 73 mm), and still held by the support.
  const Body& e = sys.bodies[0];
  EXPECT_LT(e.x_m.x(), 0.078 - r - 0.5e-3 - 0.0045);
  EXPECT_LT(e.x_m.x(), 0.073 - r + 1e-4);
  EXPECT_LT(e.v_m_s.x(), 0.0);
  EXPECT_NEAR(e.x_m.z(), z_sup + r, 2e-4);
  // The wall pushes the sphere towards −x: the force on the tube is +x (F_s = −Σ F_x on the particle > 0).
  double mean = 0;
  for (size_t k = res.shear_force_n.size() / 2; k < res.shear_force_n.size(); ++k) mean += res.shear_force_n[k];
  EXPECT_GE(mean, 0.0);
  // One sphere above the plane the whole run: I = |v| √(ρ A / (m g)) at every record, far from quasi-static.
  const double I1 = 0.05 * std::sqrt(m.rho_kg_m3 * M_PI * cell.radius_m * cell.radius_m / (mass * 9.81));
  ASSERT_EQ(res.inertial_number_curve.size(), res.displacement_m.size());
  for (double i : res.inertial_number_curve) EXPECT_NEAR(i, I1, 1e-9 * I1);
  EXPECT_NEAR(res.inertial_number, I1, 1e-9 * I1);
  EXPECT_FALSE(res.quasi_static);
  o.piston_force_n = -1.0;
  EXPECT_THROW(shear(sys, o), ct::ParameterError);
}

// The inertial number is followed through the run, not taken once: of two spheres above the plane, one falls into
// the bottom tube, the weight above the plane halves and I grows by √2; the run's I is that largest value.
TEST(DemShear, InertialNumberFollowsTheWeightAboveThePlane) {
  SupportedSphere t;
  auto& [m, r, mass, cell, z_sup, sys] = t;
  Body falling;
  falling.x_m = Vector3d(0, 0, cell.bottom_height_m + 1e-3);  // over the bottom tube: falls below the plane in 14 ms
  add_body(sys, falling);
  sys.dt_s = 2e-6;
  ShearOptions o;
  o.cell = cell;
  o.speed_m_s = -0.05;
  o.displacement_m = 0.005;
  o.record_every_m = 0.5e-3;  // a record every 10 ms
  const ShearResult res = shear(sys, o);
  ASSERT_FALSE(res.nan_found);
  EXPECT_LT(sys.bodies[1].x_m.z(), cell.bottom_height_m - 0.01);
  const double I1 = 0.05 * std::sqrt(m.rho_kg_m3 * M_PI * cell.radius_m * cell.radius_m / (mass * 9.81));
  ASSERT_EQ(res.inertial_number_curve.size(), 11u);
  EXPECT_NEAR(res.inertial_number_curve.front(), I1 / std::sqrt(2.0), 1e-9 * I1);
  for (size_t k = 2; k < res.inertial_number_curve.size(); ++k) EXPECT_NEAR(res.inertial_number_curve[k], I1, 1e-9 * I1);
  EXPECT_NEAR(res.inertial_number, I1, 1e-9 * I1);
  EXPECT_NEAR(inertial_number(sys, o), I1, 1e-9 * I1);
  // At the paper's 0.1 mm/s and under a 100 N piston the same state is quasi-static.
  o.speed_m_s = 1e-4;
  o.piston_force_n = 100.0;
  const double P = (mass * 9.81 + 100.0) / (M_PI * cell.radius_m * cell.radius_m);
  EXPECT_NEAR(inertial_number(sys, o), 1e-4 * std::sqrt(m.rho_kg_m3 / P), 1e-15);
  EXPECT_LT(inertial_number(sys, o), 1e-3);
}

namespace {

double floor_force_z(const System& sys, int floor_wall) {
  double f = 0;
  for (const ContactRecord& c : contacts(sys))
    if (c.j == -1 - floor_wall) f += c.force_on_i_n.z();
  return f;
}

}  // namespace

// Static balance with a piston: nine spheres in a frictionless tube (friction between the spheres) under a piston
// pressing with P. At rest the piston's contact force equals P (its force sum vanishes) and the floor carries the
// whole weight plus P (frictionless walls take no vertical load) — each within 1 %.
TEST(DemShear, PistonBalancedByPacking) {
  Material m = Material::acrylic();
  const double r = 4.75e-3, mass = m.rho_kg_m3 * 4.0 / 3.0 * M_PI * r * r * r;
  System sys;
  add_type(sys, make_particle_type(ct::StarShape::sphere(9.5), m, mass, Eigen::Matrix3d::Identity() * 0.4 * mass * r * r),
           0.6, m, 0.6, 0.0, 0.01);
  sys.walls = tube_with_floor(0.0125, 0.3, true);
  TimeStepOptions to;
  to.modulus_softening = 0.01;
  to.v_max_m_s = 0.5;
  sys.dt_s = choose_time_step(m, r, 0.5 * r, 0.5 * mass, to).dt_s;
  for (int k = 0; k < 9; ++k) {
    Body b;
    const double th = 2 * M_PI * (k % 3) / 3.0 + 0.3 * (k / 3);
    b.x_m = Vector3d(6e-3 * std::cos(th), 6e-3 * std::sin(th), r + 1e-4 + 0.0101 * (k / 3));
    add_body(sys, b);
  }
  advance(sys, static_cast<std::int64_t>(0.3 / sys.dt_s));
  const double P = 0.2, weight = 9 * mass * 9.81;  // P ≈ 4.3 × the spheres' weight
  const int piston = install_piston(sys, P, 0.01);
  EXPECT_EQ(piston, 2);
  const double z0 = wall_height_m(sys.walls.list[piston]);
  advance(sys, static_cast<std::int64_t>(0.6 / sys.dt_s));
  const Wall& pw = sys.walls.list[piston];
  std::printf(
      "piston: %.4f mm below its start, contact force %.5f N (P = %.3f N), floor %.5f N (weight + P = %.5f N)\n",
      (z0 - wall_height_m(pw)) * 1e3, sys.wall_force_n[piston].z(), P, floor_force_z(sys, 0), weight + P);
  EXPECT_LT(wall_height_m(pw), z0);                        // it came down onto the spheres
  EXPECT_GT(wall_height_m(pw), 3 * r);                     // and rests on them
  EXPECT_NEAR(sys.wall_force_n[piston].z(), P, 0.01 * P);  // force sum on the piston ≈ 0
  EXPECT_NEAR(floor_force_z(sys, 0), weight + P, 0.01 * (weight + P));
  EXPECT_NEAR(pw.velocity_m_s.z(), 0.0, 1e-4);
  for (const Body& b : sys.bodies) EXPECT_LT(b.x_m.z(), wall_height_m(pw));
}
