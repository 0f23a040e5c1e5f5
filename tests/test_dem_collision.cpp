// Two spheres head-on with the automatic time step: the coefficient of restitution within 1 % of the set value, and,
// undamped, the maximum overlap within 1 % of the analytic Hertz solution δ_max = (15 m* v² / (16 E* √R*))^{2/5},
// for E = 1 MPa, 1.5 GPa and 100 GPa. Also the ζ(e) inversion against the closed form's known few-% bias, and
// the tangential spring (sticking stiffness, Coulomb cap, rotation into the tangent plane).
#include <gtest/gtest.h>

#include <cmath>

#include "ct/dem/hertz_mindlin.hpp"
#include "ct/dem/system.hpp"
#include "ct/dem/timestep.hpp"
#include "ct/error.hpp"

using namespace ct::dem;
using Eigen::Vector3d;

namespace {

struct Outcome {
  double restitution, max_overlap_m, analytic_max_overlap_m, dt_s, t_c_s;
  TimeStepReport ts;
};

Outcome collide(double E_pa, double e_set, double v_rel) {
  Material m = Material::acrylic();
  m.E_pa = E_pa;
  const double d_mm = 9.5, r = 0.5 * d_mm * 1e-3;
  ct::StarShape sp;
  sp.d_mm = sp.L_mm = d_mm;
  const double mass = m.rho_kg_m3 * 4.0 / 3.0 * M_PI * r * r * r;  // test-local: the analytic ball
  const ParticleType t = make_particle_type(sp, m, mass, Eigen::Matrix3d::Identity() * (0.4 * mass * r * r));
  System sys;
  sys.gravity_m_s2.setZero();
  add_type(sys, t, e_set, m, e_set, 0.0);
  sys.laws[0][0].mu = 0.0;
  const double m_eff = 0.5 * mass, R_eff = 0.5 * r;
  TimeStepOptions opt;
  opt.v_max_m_s = v_rel;
  const TimeStepReport ts = choose_time_step(m, r, R_eff, m_eff, opt);
  sys.dt_s = ts.dt_s;
  Body a, b;
  a.x_m = Vector3d(-r - 1e-6, 0, 0);
  b.x_m = Vector3d(r + 1e-6, 0, 0);
  a.v_m_s = Vector3d(0.5 * v_rel, 0, 0);
  b.v_m_s = Vector3d(-0.5 * v_rel, 0, 0);
  add_body(sys, a);
  add_body(sys, b);
  double max_ov = 0;
  bool touched = false;
  for (int step = 0; step < 100000; ++step) {
    advance(sys, 1);
    const double ov = 2 * r - (sys.bodies[1].x_m - sys.bodies[0].x_m).norm();
    max_ov = std::max(max_ov, ov);
    if (ov > 0) touched = true;
    if (touched && ov < -1e-6) break;
  }
  const double E_eff = effective_modulus_pa(m, m);
  Outcome o;
  o.restitution = (sys.bodies[1].v_m_s.x() - sys.bodies[0].v_m_s.x()) / v_rel;
  o.max_overlap_m = max_ov;
  o.analytic_max_overlap_m = std::pow(15 * m_eff * v_rel * v_rel / (16 * E_eff * std::sqrt(R_eff)), 0.4);
  o.dt_s = ts.dt_s;
  o.t_c_s = ts.collision_time_s;
  o.ts = ts;
  return o;
}

}  // namespace

TEST(DemCollision, RestitutionAndHertzOverlapAutomaticStep) {
  for (double E : {1e6, 1.5e9, 100e9}) {
    SCOPED_TRACE(E);
    const Outcome el = collide(E, 1.0, 1.0);
    EXPECT_NEAR(el.max_overlap_m / el.analytic_max_overlap_m, 1.0, 0.01);
    EXPECT_NEAR(el.restitution, 1.0, 0.01);
    for (double e : {0.6, 0.9}) {
      const Outcome o = collide(E, e, 1.0);
      EXPECT_NEAR(o.restitution / e, 1.0, 0.01) << "dt/t_c = " << o.ts.fraction_of_collision;
      EXPECT_LT(o.max_overlap_m, el.max_overlap_m);  // damping reduces the overlap
    }
    std::printf("E=%.3g Pa: dt=%.3g s (%.3f T_R, %.4f t_c, limited by %s), e(0.6) -> %.5f, delta_max/analytic=%.5f\n", E,
                el.dt_s, el.ts.fraction_of_rayleigh, el.ts.fraction_of_collision, el.ts.limited_by.c_str(),
                collide(E, 0.6, 1.0).restitution, el.max_overlap_m / el.analytic_max_overlap_m);
  }
}

TEST(DemCollision, RestitutionIndependentOfSpeed) {
  // The Tsuji-form damping gives a speed-independent e: check at 0.1 and 3 m/s with E = 1.5 GPa.
  for (double v : {0.1, 3.0}) EXPECT_NEAR(collide(1.5e9, 0.6, v).restitution / 0.6, 1.0, 0.01) << v;
}

TEST(DemCollision, DampingRatioInversion) {
  for (double e : {0.3, 0.6, 0.9, 0.99}) {
    const double z = damping_ratio_from_restitution(e);
    EXPECT_NEAR(dimensionless_collision(z).restitution, e, 1e-6);
  }
  EXPECT_EQ(damping_ratio_from_restitution(1.0), 0.0);
  // Undamped dimensionless collision: x_max = (5/4)^{2/5}, duration τ_c ≈ 3.2180 (Hertz: 2.9432 (5/4)^{2/5}).
  const auto c0 = dimensionless_collision(0.0);
  EXPECT_NEAR(c0.max_overlap, std::pow(1.25, 0.4), 1e-6);
  EXPECT_NEAR(c0.duration, 2.9432 * std::pow(1.25, 0.4), 2e-3);
  EXPECT_NEAR(c0.restitution, 1.0, 1e-6);
  // The closed-form ζ is not exact for this clamped model: it misses e = 0.6 by more than 1 %.
  EXPECT_GT(std::abs(dimensionless_collision(restitution_closed_form_zeta(0.6)).restitution - 0.6), 0.006);
  EXPECT_THROW(damping_ratio_from_restitution(0.0), ct::ParameterError);
  EXPECT_THROW(damping_ratio_from_restitution(1.2), ct::ParameterError);
}

TEST(DemCollision, TangentialSpringStickSlipAndRotation) {
  Material m = Material::polypropylene();
  const ContactLaw law = make_contact_law(m, m, 1.0, 0.3);
  const double R = 0.75e-3, d = 1e-6, mm = 1e-4, dt = 1e-6;
  const Vector3d n(0, 0, 1);
  Vector3d xi(0, 0, 0);
  // Sticking: a constant tangential velocity v builds ξ = v t, F_t = −8 G* √(R δ) ξ (no damping: e = 1).
  const Vector3d v(1e-3, 0, 0);
  ContactForce f;
  for (int k = 0; k < 10; ++k) f = hertz_mindlin_force(law, R, mm, d, n, v, xi, dt);
  const double St = 8 * law.G_eff_pa * std::sqrt(R * d);
  EXPECT_NEAR(f.force_on_a.x(), -St * 10 * dt * v.x(), 1e-12 * St);
  EXPECT_FALSE(f.sliding);
  const double Fn = 4.0 / 3.0 * law.E_eff_pa * std::sqrt(R) * std::pow(d, 1.5);
  EXPECT_NEAR(f.fn_n, Fn, 1e-12 * Fn);
  // Sliding: |F_t| capped at μ F_n, and the spring is rescaled to that force.
  for (int k = 0; k < 100000 && !f.sliding; ++k) f = hertz_mindlin_force(law, R, mm, d, n, v, xi, dt);
  EXPECT_TRUE(f.sliding);
  EXPECT_NEAR(f.ft_n, 0.3 * Fn, 1e-9 * Fn);
  EXPECT_NEAR(xi.norm() * St, 0.3 * Fn, 1e-9 * Fn);
  // Rotation of the stored spring into a new tangent plane keeps its length.
  const double len = xi.norm();
  const Vector3d n2 = Vector3d(0.1, 0, 1).normalized();
  f = hertz_mindlin_force(law, R, mm, d, n2, Vector3d::Zero(), xi, dt);
  EXPECT_NEAR(xi.dot(n2), 0.0, 1e-15);
  EXPECT_NEAR(xi.norm(), len, 1e-12 * len);
  // Separation clears the spring.
  f = hertz_mindlin_force(law, R, mm, -1e-9, n, v, xi, dt);
  EXPECT_EQ(xi.norm(), 0.0);
  EXPECT_EQ(f.fn_n, 0.0);
}

TEST(DemCollision, TimeStepFormulas) {
  const Material m = Material::polypropylene();
  const double G = m.E_pa / (2 * (1 + m.nu));
  EXPECT_NEAR(rayleigh_time_s(1.5e-3, m), M_PI * 1.5e-3 * std::sqrt(900 / G) / (0.1631 * 0.43 + 0.8766), 1e-18);
  // Softening by s scales T_R by s^{-1/2} and t_c by s^{-2/5}.
  TimeStepOptions o;
  const auto a = choose_time_step(m, 1.5e-3, 0.75e-3, 2e-4, o);
  o.modulus_softening = 0.01;
  const auto b = choose_time_step(m, 1.5e-3, 0.75e-3, 2e-4, o);
  EXPECT_NEAR(b.rayleigh_time_s / a.rayleigh_time_s, 10.0, 1e-9);
  EXPECT_NEAR(b.collision_time_s / a.collision_time_s, std::pow(100.0, 0.4), 1e-9);
  EXPECT_EQ(b.modulus_softening, 0.01);
  o.modulus_softening = 0;
  EXPECT_THROW(choose_time_step(m, 1.5e-3, 0.75e-3, 2e-4, o), ct::ParameterError);
}
