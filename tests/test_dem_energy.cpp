// Undamped, frictionless hexapods bouncing in a closed box under gravity: the total energy (kinetic + rotational +
// gravitational + Hertz elastic) drifts by less than 1e-4 (relative) over 1e5 steps of the automatic time step —
// the test of the velocity-Verlet / NO_SQUISH integrator, the conservative capsule contact forces and the walls.
// Also: a free asymmetric rigid body conserves energy and angular momentum (NO_SQUISH alone).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "ct/dem/system.hpp"
#include "ct/dem/timestep.hpp"
#include "ct/particle.hpp"

using namespace ct::dem;
using Eigen::Vector3d;

namespace {

System hexapod_box(int n, std::uint64_t seed, double L_mm) {
  Material m = Material::polypropylene();
  m.mu = 0.0;
  const ParticleType t = make_particle_type(ct::StarShape::hexapod(3.0, L_mm), m);
  System sys;
  add_type(sys, t, 1.0, m, 1.0, 0.0);
  const double hw = 0.02, top = 0.05;
  sys.walls.list = {Wall::plane({0, 0, 0}, {0, 0, 1}, true),   Wall::plane({0, 0, top}, {0, 0, -1}, true),
                    Wall::plane({-hw, 0, 0}, {1, 0, 0}, true), Wall::plane({hw, 0, 0}, {-1, 0, 0}, true),
                    Wall::plane({0, -hw, 0}, {0, 1, 0}, true), Wall::plane({0, hw, 0}, {0, -1, 0}, true)};
  TimeStepOptions o;
  o.v_max_m_s = 2.0;
  const auto ts = choose_time_step(m, t.capsules.radius_m, 0.5 * t.capsules.radius_m, 0.5 * t.mass_kg, o);
  sys.dt_s = ts.dt_s;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> U(-1, 1);
  const double rb = t.capsules.bounding_radius_m;
  while (static_cast<int>(sys.bodies.size()) < n) {
    Body b;
    b.x_m = Vector3d(U(rng) * (hw - rb), U(rng) * (hw - rb), rb + (0.5 + 0.5 * U(rng)) * (top - 2 * rb));
    bool ok = true;
    for (const Body& o2 : sys.bodies) ok = ok && (o2.x_m - b.x_m).norm() > 2 * rb;
    if (!ok) continue;
    b.q = Eigen::Quaterniond(U(rng), U(rng), U(rng), U(rng)).normalized();
    b.v_m_s = 0.6 * Vector3d(U(rng), U(rng), U(rng));
    b.L_body = t.inertia_kg_m2.cwiseProduct(Vector3d(U(rng), U(rng), U(rng)) * 40.0);  // ω ~ 40 rad/s
    add_body(sys, b);
  }
  return sys;
}

double total_energy(const System& s) { return kinetic_energy_j(s) + potential_energy_j(s); }

}  // namespace

TEST(DemEnergy, UndampedFrictionlessHexapodsInABox) {
  System sys = hexapod_box(4, 42, 15.0);
  const double E0 = total_energy(sys);
  double max_dev = 0;
  std::int64_t steps_in_contact = 0;
  for (int chunk = 0; chunk < 100; ++chunk) {
    for (int k = 0; k < 100; ++k) {
      advance(sys, 10);
      if (!contacts(sys).empty()) steps_in_contact += 10;
    }
    const double E = total_energy(sys);
    ASSERT_TRUE(std::isfinite(E));
    max_dev = std::max(max_dev, std::abs(E - E0) / E0);
  }
  const double drift = std::abs(total_energy(sys) - E0) / E0;
  std::printf("dt = %.3g s, 1e5 steps: %lld steps with contacts, final drift %.3g, max deviation %.3g, max overlap %.3g m\n",
              sys.dt_s, static_cast<long long>(steps_in_contact), drift, max_dev, sys.stats.max_overlap_m);
  EXPECT_LT(drift, 1e-4);
  EXPECT_LT(max_dev, 1e-4);
  EXPECT_GT(steps_in_contact, 2000);  // the particles did collide (with walls and each other) many times
  // Still inside the box.
  for (const Body& b : sys.bodies) {
    EXPECT_LT(std::abs(b.x_m.x()), 0.02);
    EXPECT_GT(b.x_m.z(), 0.0);
  }
}

TEST(DemEnergy, FreeAsymmetricRotorConservesEnergyAndMomentum) {
  Material m = Material::polypropylene();
  ParticleType t = make_particle_type(ct::StarShape::hexapod(3.0, 15.0), m, 1e-3,
                                      Eigen::Vector3d(1e-7, 2e-7, 3.5e-7).asDiagonal());
  System sys;
  sys.gravity_m_s2.setZero();
  add_type(sys, t, 1.0, m, 1.0, 0.0);
  sys.dt_s = 1e-4;
  Body b;
  b.L_body = Vector3d(1e-6, 3e-5, 1e-6);  // near the unstable middle axis: a tumbling rotor
  add_body(sys, b);
  const double E0 = kinetic_energy_j(sys);
  const Vector3d L0 = sys.bodies[0].q * sys.bodies[0].L_body;
  double max_dLy = 0;
  for (int k = 0; k < 200; ++k) {
    advance(sys, 100);
    max_dLy = std::max(max_dLy, std::abs(sys.bodies[0].L_body.y() - 3e-5));
  }
  const Vector3d L1 = sys.bodies[0].q * sys.bodies[0].L_body;
  EXPECT_NEAR(kinetic_energy_j(sys) / E0, 1.0, 1e-4);
  EXPECT_NEAR((L1 - L0).norm() / L0.norm(), 0.0, 1e-12);  // each sub-flow conserves |L| and the lab L exactly
  // It did tumble: the body-frame momentum flipped (L_y → −L_y) on the way.
  EXPECT_GT(max_dLy, 5e-5);
}
