// Shear mode (paper Sec. II.A / IV.A): after pouring, the top tube of the shear cell moves along x at constant speed.
//
// install_shear_cell replaces the system's walls by the shear cell's (ct/dem/walls.hpp, keeping the contact laws);
// shear then drives the top tube and its support at speed_m_s along x up to displacement_m, and records
//   * the shear force: the x component of the total force the particles exert on the top tube,
//       F_s = −Σ_{contacts c with the top tube} F_c,x   (F_c = force on the particle),
//     every record_every_m of displacement (the force curve);
//   * snapshots (poses and every contact) at the requested displacements;
//   * the inertial number I = γ̇ l √(ρ / P), γ̇ = v / L (the paper's strain γ = s/L, L the particle span),
//     l = L the grain size, so I = |v| √(ρ / P); P = G / A the weight G of the particles whose centres are above the
//     shear plane (z > bottom height) over the tube section A = π R², ρ the densest particle material. It is
//     evaluated at every record (particles fall through the plane as the column shears, so P changes) and the run
//     is quasi-static when the largest value, ShearResult::inertial_number, is ≤ quasi_static_inertial_number
//     (1e-3) — checked and reported, so a faster rate than the paper's 0.1 mm/s can be justified.
// Piston (optional, piston_force_n > 0): a frictionless horizontal lid (walls.hpp free wall, normal −z) placed 1 mm
// above the highest particle point, free to move vertically under the constant downward force piston_force_n (its
// weight included) and the particles' reaction; mass piston_mass_kg (≤ 0: the particles' total mass). It rests for
// piston_settle_s before the top tube moves, and its height is recorded with the force curve. With a piston,
// P = (G + piston force) / A in the inertial number. In to_scene the piston is a plane like the floor (its contacts
// are reported with b = kFloorId).
#pragma once
#include <vector>

#include "ct/dem/pour.hpp"
#include "ct/dem/system.hpp"
#include "ct/dem/walls.hpp"

namespace ct::dem {

struct ShearOptions {
  ShearCell cell;
  double speed_m_s = 1e-4;               // the paper: 0.1 mm/s
  double displacement_m = 0.03;          // the paper: up to 30 mm
  double record_every_m = 1e-4;
  std::vector<double> snapshot_displacements_m;
  double quasi_static_inertial_number = 1e-3;
  double piston_force_n = 0.0;
  double piston_mass_kg = -1.0;
  double piston_settle_s = 0.2;
};

struct ShearSnapshot {
  double displacement_m = 0.0;
  double time_s = 0.0;
  double shear_force_n = 0.0;
  std::vector<Pose> poses;
  std::vector<ContactRecord> contacts;
};

struct ShearResult {
  std::vector<double> displacement_m, shear_force_n;  // the force curve
  std::vector<double> piston_z_m;                     // piston height at each record (with a piston)
  std::vector<double> inertial_number_curve;          // I at each record
  int piston_wall = -1;                               // its index in sys.walls.list
  std::vector<ShearSnapshot> snapshots;
  double inertial_number = 0.0;  // the largest I of the run (records and the end)
  bool quasi_static = false;      // inertial_number ≤ quasi_static_inertial_number
  int n_escaped = 0;
  bool nan_found = false;
};

void install_shear_cell(System& sys, const ShearCell& cell);
double top_tube_shear_force_n(const std::vector<ContactRecord>& contacts);
// Adds the piston (see above) and returns its wall index; mass_kg ≤ 0: the particles' total mass. ParameterError
// unless force_n > 0, and when there is neither a particle nor a mass.
int install_piston(System& sys, double force_n, double mass_kg, double gap_m = 1e-3);
// The piston's height (its plane's z).
double wall_height_m(const Wall& w);
// I of the system's present state (see above), with opt's cell, speed and piston force; +∞ when P = 0.
double inertial_number(const System& sys, const ShearOptions& opt);
// Installs the shear cell first when sys's walls are not one (fewer than 4 walls, or wall kShearTopTube not a tube).
// ParameterError for piston_force_n < 0, speed_m_s = 0, displacement_m ≤ 0 or record_every_m ≤ 0.
ShearResult shear(System& sys, const ShearOptions& opt);

}  // namespace ct::dem
