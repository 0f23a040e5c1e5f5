// Automatic DEM time step (SI units).
//
//   Rayleigh time (shear-wave transit of a particle, the usual DEM stability bound), r = contact radius (d/2):
//     T_R = π r √(ρ/G) / (0.1631 ν + 0.8766),   G = E / (2 (1 + ν))
//   Hertz collision time at the largest expected impact speed v_max (ct/dem/hertz_mindlin.hpp, undamped):
//     t_c = τ_c (m*/k)^{2/5} v_max^{−1/5},   k = (4/3) E* √R*,  τ_c ≈ 3.218 (computed)
//   dt = min(rayleigh_fraction × T_R, t_c / steps_per_collision)
// The moduli in both are the (optionally) softened ones: softening E by s scales T_R by s^{−1/2} and t_c by
// s^{−2/5}, and the report states s, the limiting bound and dt as fractions of T_R and t_c.
#pragma once
#include <string>

#include "ct/dem/hertz_mindlin.hpp"

namespace ct::dem {

struct TimeStepOptions {
  double rayleigh_fraction = 0.2;    // dt ≤ 0.2 T_R
  double steps_per_collision = 50;   // dt ≤ t_c / 50 at v_max
  double v_max_m_s = 2.0;            // largest expected impact speed (an 18 cm fall: 1.9 m/s)
  double modulus_softening = 1.0;    // E_used = s × E; 1 = the real material
};

struct TimeStepReport {
  double rayleigh_time_s = 0.0;
  double collision_time_s = 0.0;
  double dt_s = 0.0;
  double fraction_of_rayleigh = 0.0;   // dt / T_R
  double fraction_of_collision = 0.0;  // dt / t_c
  double modulus_softening = 1.0;
  std::string limited_by;              // "rayleigh" or "collision"
};

double rayleigh_time_s(double radius_m, const Material& m, double modulus_softening = 1.0);
double hertz_collision_time_s(double E_eff_pa, double R_eff_m, double m_eff_kg, double v_m_s);
// radius_m: contact radius; m_eff_kg, R_eff_m: the stiffest-lightest expected pair (e.g. two particles); the
// collision time uses E* of the material against itself. ParameterError unless rayleigh_fraction,
// steps_per_collision, v_max_m_s > 0 and modulus_softening ∈ (0, 1]. limited_by = "rayleigh" on a tie.
TimeStepReport choose_time_step(const Material& mat, double radius_m, double R_eff_m, double m_eff_kg,
                                const TimeStepOptions& opt = {});

}  // namespace ct::dem
