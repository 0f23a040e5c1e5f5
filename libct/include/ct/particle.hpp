// The star-particle model shared by the DEM, the renderer and template matching.
//
// A star particle is a centre, a rotation and a set of arms along unit body-frame directions. Each arm is a
// sphero-cylinder (capsule) of diameter d whose axis runs from the centre to the arm's cap centre at distance
// h = L/2 − d/2, L being the tip-to-tip span of two opposite arms (so α = L/d; α = 1 gives h = 0, a sphere of
// diameter d). The particle is the union of its arms' capsules; a sphere is the shape with no arms (the union of
// nothing is replaced by the ball of diameter d around the centre).
//
// Conventions (fixed for the library, see also volume.hpp):
//   * lengths in mm (names say so); conversions to SI (DEM) or voxels (image stages) happen at the callers' edges.
//   * rotation matrix R: its columns are the body axes in the lab frame, p_lab = centre + R · p_body.
//   * hexapod arm a points along (−1)^a × body axis ⌊a/2⌋: arms 0,1 = ±x, 2,3 = ±y, 4,5 = ±z.
//   * the 12 nominally orthogonal arm pairs, in this order: (0,2), (0,3), (0,4), (0,5), (1,2), (1,3), (1,4),
//     (1,5), (2,4), (2,5), (3,4), (3,5)  — `kHexapodArmPairs`.
#pragma once
#include <array>
#include <utility>
#include <vector>

#include <Eigen/Dense>

namespace ct {

struct StarShape {
  double d_mm = 3.0;                   // arm (capsule) diameter
  double L_mm = 30.0;                  // tip-to-tip span of two opposite arms
  std::vector<Eigen::Vector3d> arms;   // unit arm directions in the body frame; empty for a sphere

  static StarShape hexapod(double d_mm, double L_mm);  // throws ParameterError unless 0 < d ≤ L
  static StarShape sphere(double d_mm);                // α = 1 (L = d), no arms; ParameterError unless finite d > 0
  // The rule of every command that takes --d-mm and --L-mm: L ≤ d is the sphere of diameter d, else the hexapod.
  static StarShape from_d_L(double d_mm, double L_mm);
  bool is_sphere() const { return arms.empty(); }
  int n_arms() const { return static_cast<int>(arms.size()); }
  double radius_mm() const { return 0.5 * d_mm; }
  double aspect_ratio() const { return L_mm / d_mm; }
  double arm_half_length_mm() const { return 0.5 * (L_mm - d_mm); }  // centre to cap centre, h
};

inline constexpr std::array<std::pair<int, int>, 12> kHexapodArmPairs{{{0, 2}, {0, 3}, {0, 4}, {0, 5}, {1, 2}, {1, 3},
                                                                       {1, 4}, {1, 5}, {2, 4}, {2, 5}, {3, 4}, {3, 5}}};

// The volume of the union of the arms' capsules (the overlapping core counted once), in mm³: exact for a sphere and
// for a hexapod whose arms are exactly (+x, −x, +y, −y, +z, −z) in that order (inclusion–exclusion when L ≥ 2d,
// else the quadrature below); any other arm set (other stars, or a hexapod along other axes) uses a fixed
// 400 × 800 Gauss–Legendre × uniform grid over the sphere of directions (∫ ρ³/3 dΩ of the union's radial function,
// exact only to the grid's resolution of the capsules' edges).
double volume_mm3(const StarShape& s);
// The inertia tensor about the centre, in the body frame, of the union at unit density (mm⁵; × density → mass·mm²);
// exact for spheres and (+x, −x, …) hexapods (isotropic), the same direction grid as volume_mm3 otherwise.
Eigen::Matrix3d inertia_unit_density_mm5(const StarShape& s);
// Mass (kg) of the union at the given density (kg/m³): volume_mm3 × 1e-9 × density.
double mass_kg(const StarShape& s, double density_kg_m3);
// Radius (mm) of the smallest centred ball holding the straight particle: L/2 (d/2 for a sphere).
double bounding_radius_mm(const StarShape& s);
// The two independent hexapod volume evaluations behind volume_mm3 (exposed for tests and benchmarks):
// closed-form inclusion–exclusion (valid for L ≥ 2d only; throws ParameterError otherwise) and the cone-slab
// tanh-sinh quadrature (any 0 < d ≤ L; ≈ 1e-13 relative).
double hexapod_volume_inclusion_exclusion_mm3(double d_mm, double L_mm);
double hexapod_volume_quadrature_mm3(double d_mm, double L_mm);
// Signed distance (mm, negative inside) from a body-frame point (mm) to the straight (unbent) particle's surface:
// min over the arms' axis segments [0, h·arm] (and the centre) of the distance, minus d/2. Arms are assumed unit.
double signed_distance_mm(const StarShape& s, const Eigen::Vector3d& p_body_mm);

}  // namespace ct
