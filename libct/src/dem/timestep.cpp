// Automatic time step; equations in ct/dem/timestep.hpp.
#include "ct/dem/timestep.hpp"

#include <cmath>
#include <string>

#include "ct/error.hpp"

namespace ct::dem {

double rayleigh_time_s(double radius_m, const Material& m, double s) {
  const double G = s * m.E_pa / (2 * (1 + m.nu));
  return M_PI * radius_m * std::sqrt(m.rho_kg_m3 / G) / (0.1631 * m.nu + 0.8766);
}

double hertz_collision_time_s(double E_eff_pa, double R_eff_m, double m_eff_kg, double v_m_s) {
  static const double tau_c = dimensionless_collision(0.0).duration;
  const double k = (4.0 / 3.0) * E_eff_pa * std::sqrt(R_eff_m);
  return tau_c * std::pow(m_eff_kg / k, 0.4) * std::pow(v_m_s, -0.2);
}

TimeStepReport choose_time_step(const Material& mat, double radius_m, double R_eff_m, double m_eff_kg,
                                const TimeStepOptions& opt) {
  if (!(opt.rayleigh_fraction > 0) || !(opt.steps_per_collision > 0) || !(opt.v_max_m_s > 0))
    throw ParameterError("choose_time_step: rayleigh_fraction, steps_per_collision and v_max_m_s must be > 0");
  if (!(opt.modulus_softening > 0 && opt.modulus_softening <= 1))
    throw ParameterError("choose_time_step: modulus_softening must be in (0,1], found " +
                         std::to_string(opt.modulus_softening));
  TimeStepReport r;
  r.modulus_softening = opt.modulus_softening;
  r.rayleigh_time_s = rayleigh_time_s(radius_m, mat, opt.modulus_softening);
  r.collision_time_s =
      hertz_collision_time_s(effective_modulus_pa(mat, mat) * opt.modulus_softening, R_eff_m, m_eff_kg, opt.v_max_m_s);
  const double a = opt.rayleigh_fraction * r.rayleigh_time_s, b = r.collision_time_s / opt.steps_per_collision;
  r.dt_s = std::min(a, b);
  r.limited_by = a <= b ? "rayleigh" : "collision";
  r.fraction_of_rayleigh = r.dt_s / r.rayleigh_time_s;
  r.fraction_of_collision = r.dt_s / r.collision_time_s;
  return r;
}

}  // namespace ct::dem
