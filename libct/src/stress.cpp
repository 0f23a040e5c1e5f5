// Stress tensors from contact forces — see ct/stress.hpp for the equations and conventions.
#include "ct/stress.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <unordered_map>

#include "ct/dem/system.hpp"
#include "ct/error.hpp"

namespace ct {
namespace {

// id → index into centres; ParameterError on a duplicate id.
std::unordered_map<std::int64_t, std::size_t> index_by_id(std::span<const ParticleCentre> centres) {
  std::unordered_map<std::int64_t, std::size_t> m;
  m.reserve(centres.size());
  for (std::size_t i = 0; i < centres.size(); ++i)
    if (!m.emplace(centres[i].id, i).second)
      throw ParameterError("centres: duplicate particle id " + std::to_string(centres[i].id));
  return m;
}

void check_volume(double v) {
  if (!(v > 0) || !std::isfinite(v)) throw ParameterError("volume_m3 must be > 0");
}

// φ = acos(|f·r| / (|f||r|)) in degrees; 0 when f or r is zero.
double acute_angle_deg(const Eigen::Vector3d& f, const Eigen::Vector3d& r) {
  const double nf = f.norm(), nr = r.norm();
  if (nf == 0 || nr == 0) return 0.0;
  const double c = std::min(1.0, std::abs(f.dot(r)) / (nf * nr));
  return std::acos(c) * 180.0 / std::numbers::pi;
}

// σ(φ ≤ φ_th) · V over the contacts whose particle is listed (φ_th = +inf: all).
Eigen::Matrix3d sum_f_outer_r(std::span<const ContactForce> contacts, std::span<const ParticleCentre> centres,
                              double phi_th_deg) {
  const auto idx = index_by_id(centres);
  Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
  for (const ContactForce& c : contacts) {
    const auto it = idx.find(c.particle_id);
    if (it == idx.end()) continue;
    const Eigen::Vector3d r = c.point_m - centres[it->second].centre_m;
    if (acute_angle_deg(c.force_n, r) <= phi_th_deg) s += c.force_n * r.transpose();
  }
  return s;
}

}  // namespace

std::vector<ContactForce> contact_forces_from_dem(std::span<const dem::ContactRecord> records, bool with_walls) {
  std::vector<ContactForce> out;
  out.reserve(2 * records.size());
  for (const dem::ContactRecord& r : records) {
    if (r.j < 0 && !with_walls) continue;
    out.push_back({r.i, r.point_m, r.force_on_i_n, r.overlap_m});
    if (r.j >= 0) out.push_back({r.j, r.point_m, -r.force_on_i_n, r.overlap_m});
  }
  return out;
}

PrincipalStress principal_stress(const Eigen::Matrix3d& sigma) {
  PrincipalStress out;
  const Eigen::Matrix3d sym = 0.5 * (sigma + sigma.transpose());
  out.antisymmetric_norm_pa = (0.5 * (sigma - sigma.transpose())).norm();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(sym);  // eigenvalues ascending: σ1 ≤ σ2 ≤ σ3
  out.values_pa = es.eigenvalues();
  out.axes = es.eigenvectors();
  out.p_pa = sym.trace() / 3.0;
  const Eigen::Matrix3d s = sym - out.p_pa * Eigen::Matrix3d::Identity();
  const double ss = (s.array() * s.array()).sum();  // s:s
  out.q_paper_pa = 1.5 * std::sqrt(ss);
  out.q_von_mises_pa = std::sqrt(1.5 * ss);
  out.ratio31 = out.values_pa[0] != 0 ? out.values_pa[2] / out.values_pa[0] : std::numeric_limits<double>::quiet_NaN();
  return out;
}

Eigen::Matrix3d stress_tensor_pa(std::span<const ContactForce> contacts, std::span<const ParticleCentre> centres,
                                 double volume_m3) {
  check_volume(volume_m3);
  return sum_f_outer_r(contacts, centres, std::numeric_limits<double>::infinity()) / volume_m3;
}

std::vector<Eigen::Matrix3d> particle_stresses_pa(std::span<const ContactForce> contacts,
                                                  std::span<const ParticleCentre> centres, double particle_volume_m3) {
  check_volume(particle_volume_m3);
  const auto idx = index_by_id(centres);
  std::vector<Eigen::Matrix3d> out(centres.size(), Eigen::Matrix3d::Zero());
  for (const ContactForce& c : contacts) {
    const auto it = idx.find(c.particle_id);
    if (it == idx.end()) throw InputError("contacts: particle id " + std::to_string(c.particle_id) + " has no centre");
    out[it->second] += c.force_n * (c.point_m - centres[it->second].centre_m).transpose();
  }
  for (auto& m : out) m /= particle_volume_m3;
  return out;
}

std::string region_name(ShearRegion r) {
  switch (r) {
    case ShearRegion::window4L:
      return "window4L";
    case ShearRegion::top_front:
      return "top_front";
    case ShearRegion::top_back:
      return "top_back";
    case ShearRegion::bottom_front:
      return "bottom_front";
    case ShearRegion::bottom_back:
      return "bottom_back";
  }
  return "?";
}

void ShearGeometry::validate() const {
  if (!(radius_m > 0)) throw ParameterError("ShearGeometry.radius_m must be > 0");
  if (!(length_m > 0)) throw ParameterError("ShearGeometry.length_m must be > 0");
  if (std::abs(shear_dir.norm() - 1.0) > 1e-9) throw ParameterError("ShearGeometry.shear_dir must be a unit vector");
}

bool in_region(const Eigen::Vector3d& c, const ShearGeometry& g, ShearRegion r) {
  const double dz = c.z() - g.plane_z_m;
  const Eigen::Vector2d h =
      Eigen::Vector2d(c.x() - g.axis_x_m, c.y() - g.axis_y_m) - (dz >= 0 ? g.top_axis_offset_m : Eigen::Vector2d::Zero());
  if (h.squaredNorm() > g.radius_m * g.radius_m) return false;
  if (r == ShearRegion::window4L) return std::abs(dz) <= 2.0 * g.length_m;
  const bool front = h.dot(g.shear_dir) >= 0;
  const bool top = dz >= 0 && dz <= g.length_m;
  const bool bottom = dz < 0 && dz >= -g.length_m;
  switch (r) {
    case ShearRegion::top_front:
      return top && front;
    case ShearRegion::top_back:
      return top && !front;
    case ShearRegion::bottom_front:
      return bottom && front;
    case ShearRegion::bottom_back:
      return bottom && !front;
    default:
      return false;
  }
}

double region_volume_m3(const ShearGeometry& g, ShearRegion r) {
  g.validate();
  const double disc = std::numbers::pi * g.radius_m * g.radius_m;
  return r == ShearRegion::window4L ? disc * 4.0 * g.length_m : 0.5 * disc * g.length_m;
}

std::vector<ParticleCentre> particles_in_region(std::span<const ParticleCentre> centres, const ShearGeometry& g,
                                                ShearRegion r) {
  g.validate();
  std::vector<ParticleCentre> out;
  for (const auto& c : centres)
    if (in_region(c.centre_m, g, r)) out.push_back(c);
  return out;
}

RegionStress region_stress(std::span<const ContactForce> contacts, std::span<const ParticleCentre> centres,
                           const ShearGeometry& g, ShearRegion r) {
  RegionStress out;
  out.region = r;
  const auto in = particles_in_region(centres, g, r);
  out.particles = in.size();
  out.volume_m3 = region_volume_m3(g, r);
  out.sigma_pa = stress_tensor_pa(contacts, in, out.volume_m3);
  out.principal = principal_stress(out.sigma_pa);
  return out;
}

std::vector<double> contact_phi_deg(std::span<const ContactForce> contacts, std::span<const ParticleCentre> centres) {
  const auto idx = index_by_id(centres);
  std::vector<double> out;
  out.reserve(contacts.size());
  for (const ContactForce& c : contacts) {
    const auto it = idx.find(c.particle_id);
    out.push_back(it == idx.end() ? std::numeric_limits<double>::quiet_NaN()
                                  : acute_angle_deg(c.force_n, c.point_m - centres[it->second].centre_m));
  }
  return out;
}

std::vector<std::int64_t> phi_histogram(std::span<const double> phi_deg, int bins) {
  if (bins < 1) throw ParameterError("bins must be >= 1");
  std::vector<std::int64_t> h(static_cast<std::size_t>(bins), 0);
  for (double p : phi_deg) {
    if (std::isnan(p)) continue;
    const int b = std::clamp(static_cast<int>(std::floor(p / 90.0 * bins)), 0, bins - 1);
    ++h[static_cast<std::size_t>(b)];
  }
  return h;
}

std::vector<PhiDecomposition> phi_decomposition(std::span<const ContactForce> contacts,
                                                std::span<const ParticleCentre> centres, double volume_m3,
                                                std::span<const double> phi_th_deg) {
  const PrincipalStress full = principal_stress(stress_tensor_pa(contacts, centres, volume_m3));
  const Eigen::Vector3d n3 = full.axes.col(2);
  const double s1 = full.values_pa[0];
  std::vector<PhiDecomposition> out;
  for (double th : phi_th_deg) {
    const Eigen::Matrix3d part = sum_f_outer_r(contacts, centres, th) / volume_m3;
    const Eigen::Matrix3d sym = 0.5 * (part + part.transpose());
    const double proj = n3.dot(sym * n3);
    const double eig = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(sym, Eigen::EigenvaluesOnly).eigenvalues()[2];
    out.push_back({th, proj / s1, eig / s1});
  }
  return out;
}

std::vector<double> dem_bending(std::span<const ContactForce> contacts, std::span<const ParticleCentre> centres) {
  const auto idx = index_by_id(centres);
  std::vector<double> out(centres.size(), 0.0);
  for (const ContactForce& c : contacts) {
    const auto it = idx.find(c.particle_id);
    if (it == idx.end()) throw InputError("contacts: particle id " + std::to_string(c.particle_id) + " has no centre");
    const double l = (c.point_m - centres[it->second].centre_m).norm();
    if (l > 0) out[it->second] += c.overlap_m / l;
  }
  return out;
}

}  // namespace ct
