// Shear mode; definitions in ct/dem/shear.hpp.
#include "ct/dem/shear.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "ct/error.hpp"

namespace ct::dem {

void install_shear_cell(System& sys, const ShearCell& cell) {
  sys.walls = shear_cell_walls(cell);
  for (auto& s : sys.wall_springs) s.clear();  // the wall indices changed: no history carries over
  sys.forces_valid = false;
}

double top_tube_shear_force_n(const std::vector<ContactRecord>& contacts) {
  double f = 0;
  for (const ContactRecord& c : contacts)
    if (c.j == -1 - kShearTopTube) f -= c.force_on_i_n.x();
  return f;
}

int install_piston(System& sys, double force_n, double mass_kg, double gap_m) {
  if (!(force_n > 0)) throw ParameterError("install_piston: force_n must be > 0, found " + std::to_string(force_n));
  double top = 0, total = 0;
  for (const Body& b : sys.bodies) {
    const ParticleType& t = sys.types[b.type];
    const Eigen::Matrix3d R = pose_rotation(sys, b);
    for (const Segment& s : t.capsules.axes_m)
      top = std::max({top, (b.x_m + R * s.p0).z() + t.capsules.radius_m, (b.x_m + R * s.p1).z() + t.capsules.radius_m});
    total += t.mass_kg;
  }
  Wall p = Wall::plane({0, 0, top + gap_m}, {0, 0, -1}, true);
  p.mass_kg = mass_kg > 0 ? mass_kg : total;
  if (!(p.mass_kg > 0)) throw ParameterError("install_piston: no particles and no piston mass");
  p.applied_force_z_n = -force_n;
  sys.walls.list.push_back(p);
  sys.forces_valid = false;
  return static_cast<int>(sys.walls.list.size()) - 1;
}

double wall_height_m(const Wall& w) { return w.point_m.z() + w.offset_m.z(); }

double inertial_number(const System& sys, const ShearOptions& opt) {
  // I = γ̇ l √(ρ / P) with γ̇ = v / L and l = L: I = |v| √(ρ / P), P = (G_above + piston force) / (π R²).
  double G = 0, rho = 0;
  for (const Body& b : sys.bodies) {
    const ParticleType& t = sys.types[b.type];
    rho = std::max(rho, t.material.rho_kg_m3);
    if (b.x_m.z() > opt.cell.bottom_height_m) G += t.mass_kg * sys.gravity_m_s2.norm();
  }
  const double P = (G + opt.piston_force_n) / (M_PI * opt.cell.radius_m * opt.cell.radius_m);
  return P > 0 ? std::abs(opt.speed_m_s) * std::sqrt(rho / P) : INFINITY;
}

ShearResult shear(System& sys, const ShearOptions& opt) {
  if (!(opt.piston_force_n >= 0))
    throw ParameterError("shear: piston_force_n must be >= 0, found " + std::to_string(opt.piston_force_n));
  if (opt.speed_m_s == 0.0 || !(opt.displacement_m > 0) || !(opt.record_every_m > 0))
    throw ParameterError("shear: need speed_m_s != 0, displacement_m > 0 and record_every_m > 0");
  if (sys.walls.list.size() < 4 || sys.walls.list[kShearTopTube].kind != Wall::Kind::Tube)
    install_shear_cell(sys, opt.cell);
  ShearResult res;
  if (opt.piston_force_n > 0) {
    for (size_t w = 0; w < sys.walls.list.size(); ++w)
      if (sys.walls.list[w].free_z()) res.piston_wall = static_cast<int>(w);
    if (res.piston_wall < 0) {
      res.piston_wall = install_piston(sys, opt.piston_force_n, opt.piston_mass_kg);
      advance(sys, static_cast<std::int64_t>(std::ceil(opt.piston_settle_s / sys.dt_s)));
    }
  }
  const Eigen::Vector3d v(opt.speed_m_s, 0, 0);
  sys.walls.list[kShearTopTube].velocity_m_s = v;
  sys.walls.list[kShearSupport].velocity_m_s = v;
  const double s0 = sys.walls.list[kShearTopTube].offset_m.x();
  std::vector<double> snaps = opt.snapshot_displacements_m;
  std::sort(snaps.begin(), snaps.end());
  size_t next_snap = 0;
  double next_record = 0.0;
  const double total_time = opt.displacement_m / std::abs(opt.speed_m_s);
  const double t0 = sys.time_s;
  while (true) {
    const double s = std::abs(sys.walls.list[kShearTopTube].offset_m.x() - s0);
    const bool want_record = s >= next_record - 1e-12;
    const bool want_snap = next_snap < snaps.size() && s >= snaps[next_snap] - 1e-12;
    if (want_record || want_snap) {
      const std::vector<ContactRecord> cs = contacts(sys);
      const double f = top_tube_shear_force_n(cs);
      if (want_record) {
        res.displacement_m.push_back(s);
        res.shear_force_n.push_back(f);
        res.inertial_number_curve.push_back(inertial_number(sys, opt));
        if (res.piston_wall >= 0) res.piston_z_m.push_back(wall_height_m(sys.walls.list[res.piston_wall]));
        next_record += opt.record_every_m;
      }
      while (next_snap < snaps.size() && s >= snaps[next_snap] - 1e-12) {
        res.snapshots.push_back({s, sys.time_s, f, poses(sys), cs});
        ++next_snap;
      }
    }
    if (sys.time_s - t0 >= total_time - 0.5 * sys.dt_s) break;
    const double t_rec = t0 + next_record / std::abs(opt.speed_m_s);
    const double t_end = std::min(t0 + total_time, t_rec);
    const std::int64_t steps =
        std::max<std::int64_t>(1, static_cast<std::int64_t>(std::ceil((t_end - sys.time_s) / sys.dt_s - 1e-9)));
    advance(sys, steps);
    if (any_nonfinite(sys)) {
      res.nan_found = true;
      break;
    }
  }
  sys.walls.list[kShearTopTube].velocity_m_s.setZero();
  sys.walls.list[kShearSupport].velocity_m_s.setZero();
  sys.forces_valid = false;
  res.inertial_number = inertial_number(sys, opt);
  for (double i : res.inertial_number_curve) res.inertial_number = std::max(res.inertial_number, i);
  res.quasi_static = res.inertial_number <= opt.quasi_static_inertial_number;
  // Escaped: outside both tubes' footprints by more than d, or below the floor.
  for (const Body& b : sys.bodies) {
    const double d = 2 * sys.types[b.type].capsules.radius_m;
    const Eigen::Vector2d top = sys.walls.list[kShearTopTube].offset_m.head<2>();
    const bool in_bottom = b.x_m.head<2>().norm() <= opt.cell.radius_m + d;
    const bool in_top = (b.x_m.head<2>() - top).norm() <= opt.cell.radius_m + d;
    if (!(in_bottom || in_top) || b.x_m.z() < -d) ++res.n_escaped;
  }
  return res;
}

}  // namespace ct::dem
