// Hertz–Mindlin with tangential history; equations in ct/dem/hertz_mindlin.hpp.
#include "ct/dem/hertz_mindlin.hpp"

#include <cmath>
#include <map>
#include <mutex>
#include <string>

#include "ct/error.hpp"

namespace ct::dem {

double effective_modulus_pa(const Material& a, const Material& b) {
  return 1.0 / ((1 - a.nu * a.nu) / a.E_pa + (1 - b.nu * b.nu) / b.E_pa);
}
double effective_shear_modulus_pa(const Material& a, const Material& b) {
  return 1.0 / (2 * (2 - a.nu) * (1 + a.nu) / a.E_pa + 2 * (2 - b.nu) * (1 + b.nu) / b.E_pa);
}

DimensionlessCollision dimensionless_collision(double zeta) {
  // x'' = −max(0, x^{3/2} + c x^{1/4} x'), c = 2√(3/2) ζ, RK4 until x returns to 0 (linear interpolation of the
  // crossing) or the force vanishes while separating (then the velocity is final).
  const double c = 2.0 * std::sqrt(1.5) * zeta;
  auto acc = [c](double x, double v) {
    if (x <= 0) return 0.0;
    const double f = std::pow(x, 1.5) + c * std::pow(x, 0.25) * v;
    return f > 0 ? -f : 0.0;
  };
  const double h = 2e-4;
  double x = 0, v = 1, tau = 0, xmax = 0;
  for (int it = 0; it < 10000000; ++it) {
    const double k1x = v, k1v = acc(x, v);
    const double k2x = v + 0.5 * h * k1v, k2v = acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v);
    const double k3x = v + 0.5 * h * k2v, k3v = acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v);
    const double k4x = v + h * k3v, k4v = acc(x + h * k3x, v + h * k3v);
    const double xn = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x);
    const double vn = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
    xmax = std::max(xmax, xn);
    if (xn <= 0 && vn < 0) {
      tau += h * x / (x - xn);
      v = vn;
      break;
    }
    if (vn < 0 && acc(xn, vn) == 0.0) {  // force has vanished while separating: coasting from here on
      tau += h + xn / (-vn);
      v = vn;
      break;
    }
    x = xn, v = vn, tau += h;
  }
  return {-v, tau, xmax};
}

double damping_ratio_from_restitution(double e) {
  if (!(e > 0.0 && e <= 1.0))
    throw ParameterError("damping_ratio_from_restitution: restitution must be in (0, 1], found " + std::to_string(e));
  if (e == 1.0) return 0.0;
  // e(ζ) decreases monotonically; bracket then bisect (results cached per e: each costs ~0.1 s).
  static std::mutex m;
  static std::map<double, double> cache;
  {
    std::lock_guard<std::mutex> lock(m);
    auto it = cache.find(e);
    if (it != cache.end()) return it->second;
  }
  double lo = 0.0, hi = 0.5;
  while (dimensionless_collision(hi).restitution > e) hi *= 2;
  for (int it = 0; it < 32; ++it) {  // ζ to ~1e-10
    const double mid = 0.5 * (lo + hi);
    (dimensionless_collision(mid).restitution > e ? lo : hi) = mid;
  }
  const double z = 0.5 * (lo + hi);
  std::lock_guard<std::mutex> lock(m);
  cache[e] = z;
  return z;
}

double restitution_closed_form_zeta(double e) {
  const double l = std::log(e);
  return -std::sqrt(5.0 / 6.0) * l / std::sqrt(l * l + M_PI * M_PI);
}

ContactLaw make_contact_law(const Material& a, const Material& b, double restitution, double mu,
                            double modulus_softening) {
  if (!(modulus_softening > 0.0 && modulus_softening <= 1.0))
    throw ParameterError("make_contact_law: modulus_softening must be in (0, 1], found " +
                         std::to_string(modulus_softening));
  if (!(mu >= 0.0)) throw ParameterError("make_contact_law: mu must be >= 0, found " + std::to_string(mu));
  ContactLaw law;
  law.E_eff_pa = effective_modulus_pa(a, b) * modulus_softening;
  law.G_eff_pa = effective_shear_modulus_pa(a, b) * modulus_softening;
  law.mu = mu;
  law.zeta = damping_ratio_from_restitution(restitution);
  return law;
}

ContactForce hertz_mindlin_force(const ContactLaw& law, double R_eff_m, double m_eff_kg, double overlap_m,
                                 const Eigen::Vector3d& n, const Eigen::Vector3d& v_rel, Eigen::Vector3d& xi,
                                 double dt_s) {
  ContactForce out;
  if (overlap_m <= 0.0) {
    xi.setZero();
    return out;
  }
  const double vn = v_rel.dot(n);
  if (law.linear) {
    out.fn_n = std::max(0.0, law.k_lin_n_m * overlap_m - 2 * law.zeta * std::sqrt(m_eff_kg * law.k_lin_n_m) * vn);
    out.force_on_a = out.fn_n * n;
    xi.setZero();
    return out;
  }
  const double sqrt_Rd = std::sqrt(R_eff_m * overlap_m);
  const double Sn = 2.0 * law.E_eff_pa * sqrt_Rd;
  const double fel = (4.0 / 3.0) * law.E_eff_pa * sqrt_Rd * overlap_m;
  out.fn_n = std::max(0.0, fel - 2.0 * law.zeta * std::sqrt(m_eff_kg * Sn) * vn);
  out.force_on_a = out.fn_n * n;
  if (law.mu <= 0.0) {
    xi.setZero();
    return out;
  }
  // Tangential spring: rotate into the current tangent plane keeping its length, then increment.
  const double xi2 = xi.squaredNorm();
  if (xi2 > 0.0) {  // (a new contact's spring is zero: nothing to rotate)
    const Eigen::Vector3d xt = xi - xi.dot(n) * n;
    const double xt2 = xt.squaredNorm();
    xi = (xt2 > 0.0) ? Eigen::Vector3d(xt * std::sqrt(xi2 / xt2)) : Eigen::Vector3d::Zero();
  }
  const Eigen::Vector3d vt = v_rel - vn * n;
  xi += vt * dt_s;
  const double St = 8.0 * law.G_eff_pa * sqrt_Rd;
  const double eta_t = 2.0 * law.zeta * std::sqrt(m_eff_kg * St);
  Eigen::Vector3d ft = -St * xi - eta_t * vt;
  double ft_len = ft.norm();
  const double cap = law.mu * out.fn_n;
  if (ft_len > cap) {
    ft = (ft_len > 0.0) ? Eigen::Vector3d(ft * (cap / ft_len)) : Eigen::Vector3d::Zero();
    xi = (St > 0.0) ? Eigen::Vector3d(-(ft + eta_t * vt) / St) : Eigen::Vector3d::Zero();
    ft_len = cap;
    out.sliding = true;
  }
  out.ft_n = ft_len;
  out.force_on_a += ft;
  return out;
}

double hertz_normal_energy_j(const ContactLaw& law, double R_eff_m, double overlap_m) {
  if (overlap_m <= 0) return 0.0;
  if (law.linear) return 0.5 * law.k_lin_n_m * overlap_m * overlap_m;
  return (8.0 / 15.0) * law.E_eff_pa * std::sqrt(R_eff_m) * std::pow(overlap_m, 2.5);
}

}  // namespace ct::dem
