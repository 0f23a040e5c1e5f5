// DEM walls (SI units): planes (floor, box sides, the shear cell's support) and vertical tubes (inside contact).
//
// A wall acts on each capsule's two axis end points p (one for a sphere), which is exact for these walls: the
// penetration of a capsule into a half-space, or out of a cylinder (the radial distance from the axis is convex
// along the segment), is largest at an end point. For an end point p of a capsule of radius r:
//   plane (point o, unit normal n into the particle side):  δ = r − (p − o)·n,          normal n
//   tube (vertical axis through c = (c_x, c_y), radius R):   δ = |p_xy − c| + r − R,     normal −(p_xy − c)/|p_xy − c|
//   contact point: p − (r − δ/2) n
// A tube acts only on points with z_lo + offset_z ≤ p_z ≤ z_hi + offset_z; a plane with exclude_radius_m > 0 acts
// only on points whose horizontal distance from exclude_centre_m (fixed in the lab) is larger than that radius (the shear cell's support, which is there
// only where the top tube overhangs the bottom one). Walls translate rigidly by offset_m (advanced by
// velocity_m_s each step); the velocity enters the contact's relative velocity. A free wall (mass_kg > 0) moves along
// z under its applied force and its contacts' reaction (the piston of the shear mode, ct/dem/shear.hpp).
// The shear cell (paper Sec. II.A): bottom tube z ∈ [0, 85 mm], gap ≈ 1 mm, top tube above it driven along x,
// floor at z = 0, the support plane at the top tube's lower rim, frictionless (Teflon) and linear in the overlap
// (the paper's LAMMPS set-up). Each tube's wall acts on end points up to the gap's mid-plane (the gap is narrower
// than an arm, so this only closes the gap to capsule end points; the rims themselves are not modelled).
#pragma once
#include <vector>

#include <Eigen/Dense>

namespace ct::dem {

struct Wall {
  enum class Kind { Plane, Tube } kind = Kind::Plane;
  Eigen::Vector3d point_m{0, 0, 0};       // plane: a point; tube: (c_x, c_y, ·) of the axis
  Eigen::Vector3d normal{0, 0, 1};        // plane only
  double radius_m = 0.0;                  // tube only
  double z_lo_m = -1e300, z_hi_m = 1e300; // tube only: active z range
  double exclude_radius_m = 0.0;          // plane only (see above)
  Eigen::Vector2d exclude_centre_m{0, 0};
  Eigen::Vector3d offset_m{0, 0, 0};      // current rigid displacement
  Eigen::Vector3d velocity_m_s{0, 0, 0};
  bool frictionless = false;
  bool linear = false;                    // linear normal spring (k_lin_n_m) instead of Hertz
  double k_lin_n_m = 0.0;
  // A free wall (the shear cell's piston): a rigid body of mass_kg moving along z only, under applied_force_z_n plus
  // the z force of its particle contacts (integrated with the particles, velocity Verlet); 0 = fixed or driven.
  double mass_kg = 0.0;
  double applied_force_z_n = 0.0;
  bool free_z() const { return mass_kg > 0.0; }

  static Wall plane(const Eigen::Vector3d& point_m, const Eigen::Vector3d& normal, bool frictionless = false);
  static Wall tube(double radius_m, double z_lo_m, double z_hi_m, bool frictionless = false);
};

struct Walls {
  std::vector<Wall> list;
};

struct WallHit {
  bool touching = false;
  double overlap_m = 0.0;
  Eigen::Vector3d normal{0, 0, 1};  // into the particle
  Eigen::Vector3d point_m{0, 0, 0};
};
// The contact of an end point p_m (lab, m) of a capsule of radius r_m with w at its current offset (formulas above);
// touching = overlap > 0. A point on a tube's axis gets the normal +x.
WallHit wall_contact(const Wall& w, const Eigen::Vector3d& p_m, double r_m);

// A floor at z = 0 and a tube of the given radius (z from 0 to height_m).
Walls tube_with_floor(double radius_m, double height_m, bool tube_frictionless = false);
// The shear cell, in this order: floor (z = 0), bottom tube acting on z ∈ [0, z_mid], top tube acting on
// z ∈ [z_mid, top_height_m], z_mid = bottom_height_m + gap_m/2 (the gap's mid-plane, see the header), and the
// frictionless linear support plane at the top tube's lower rim z = bottom_height_m + gap_m, active outside the
// bottom tube's footprint (radius_m about the lab axis). Every offset starts at 0: the caller (shear) moves the top
// tube and the support along x by the shear displacement.
struct ShearCell {
  double radius_m = 0.048;
  double bottom_height_m = 0.085;
  double gap_m = 0.001;
  double top_height_m = 0.30;
  double support_k_n_m = 1e5;
  bool tube_frictionless = false;
};
Walls shear_cell_walls(const ShearCell& c);
// Indices of the top tube and the support plane in shear_cell_walls()'s list (they move together).
inline constexpr int kShearTopTube = 2, kShearSupport = 3;

}  // namespace ct::dem
