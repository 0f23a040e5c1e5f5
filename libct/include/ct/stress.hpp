// Stress tensors from contact forces (issue 5, "Analyses"): the hexapod-shear paper, Sec. "Simulations", Eq.
// (stressTensor), after Rothenburg & Selvadurai 1981 / Moreau 1997 and Wood 1990 for p and q:
//
//   σ = (1/V) Σ_i Σ_k f_k,i ⊗ r_k,i,        (σ_ab = (1/V) Σ f_a r_b)
//
// f_k,i the force ON particle i at its contact k, r_k,i = contact point − centre of i. Sign: compression < 0
// (a particle squeezed by inward forces, f ∥ −r, gives a negative σ). The sum is over the particles whose centres
// lie in the chosen volume V (one particle: V its own volume, or any V the caller wants).
// Principal stresses: eigenvalues of the symmetric part (σ + σᵀ)/2 (σ is symmetric when every particle is in torque
// balance; the antisymmetric part is returned as a norm so a caller can check), Eigen::SelfAdjointEigenSolver.
// ORDER (the paper's): σ1 ≤ σ2 ≤ σ3 algebraically — σ1 the major (most compressive) principal stress, σ3 the minor
// (tensile when > 0); σ3/σ1 < 0 means tension along axis 3 while σ1 is compressive.
//   p = tr σ / 3;  s = σ_sym − p I;
//   q_paper      = || (3/2) s ||_F = (3/2) sqrt(s:s)   (the paper's formula read with the Frobenius norm)
//   q_von_mises  = sqrt((3/2) s:s)                     (the usual deviatoric invariant; = |σ_axial| in uniaxial stress)
// φ_k,i = the acute angle between f and r: acos(|f·r| / (|f| |r|)) ∈ [0°, 90°] (a zero f or r: φ = 0, counted).
// Decomposition (paper Fig. decomposition): σ(φ_th) = (1/V) Σ over the contacts with φ ≤ φ_th (≤ so that
// φ_th = 90° gives the whole σ). Reported both as the projection n3ᵀ σ(φ_th) n3 on the full tensor's minor axis n3
// (additive over contacts: "the net contribution to the global σ3") and as the largest eigenvalue of σ(φ_th)_sym,
// each divided by the full σ1.
// Regions (paper): the window of width 4L around the shear plane, |z − z0| ≤ 2L, volume π R² 4L; the four
// semicircular regions, each half of a cylinder of radius R and height L: top = z ∈ [z0, z0 + L], bottom =
// z ∈ [z0 − L, z0); front = (x − axis)·shear_dir ≥ 0 (the half the top tube moves towards), back = < 0; volume
// π R² L / 2. A particle belongs to a region by its centre (and r ≤ R from the axis in the horizontal plane).
// Sheared cell: the part above the plane (z ≥ z0) is measured from the top tube's axis, axis + top_axis_offset_m
// (the shear displacement; 0 before the shear), so each half keeps its volume and the top regions move with the top
// tube, as the paper's do; front/back of a top region is relative to that axis.
// Θ_i = Σ_k δ_k / ℓ_k (paper: the DEM analogue of θ_i): δ the overlap of contact k, ℓ = |r_k,i| the moment arm.
// Units: SI (m, N, m³ → Pa); any consistent units work (the names say SI because the DEM's forces are SI).
// Ids: a contact names its particle by id. stress_tensor_pa, contact_phi_deg and phi_decomposition skip contacts of
// particles not listed (that is how a region is chosen); particle_stresses_pa and dem_bending throw InputError for
// them. Duplicates in the centre list are a ParameterError. Deterministic (plain sums in input order).
#pragma once
#include <Eigen/Dense>
#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace ct {
namespace dem {
struct ContactRecord;
}

struct ContactForce {
  std::int64_t particle_id = 0;                       // the particle the force acts on
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();  // contact point
  Eigen::Vector3d force_n = Eigen::Vector3d::Zero();  // force on that particle
  double overlap_m = 0;                               // δ (DEM), for Θ_i; 0 when unknown
};
struct ParticleCentre {
  std::int64_t id = 0;
  Eigen::Vector3d centre_m = Eigen::Vector3d::Zero();
};

// From the DEM's contact records (dem::contacts): a particle–particle record (j ≥ 0) gives the force force_on_i_n on
// particle i and its opposite on j, both at point_m with the record's overlap; a wall record (j < 0) gives the force
// on i only (with_walls; wall forces are forces on the particle, so they belong in σ). Particle ids = DEM indices.
std::vector<ContactForce> contact_forces_from_dem(std::span<const dem::ContactRecord> records, bool with_walls = true);

struct PrincipalStress {
  Eigen::Vector3d values_pa = Eigen::Vector3d::Zero();  // σ1 ≤ σ2 ≤ σ3
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();   // column k = unit axis of values_pa[k]
  double p_pa = 0;                                      // tr σ / 3
  double q_paper_pa = 0;                                // ||(3/2)(σ − pI)||_F
  double q_von_mises_pa = 0;                            // sqrt((3/2) s:s)
  double ratio31 = 0;                                   // σ3/σ1 (NaN when σ1 = 0)
  double antisymmetric_norm_pa = 0;                     // ||(σ − σᵀ)/2||_F (0 in torque balance)
};
PrincipalStress principal_stress(const Eigen::Matrix3d& sigma_pa);

// σ = (1/V) Σ f ⊗ r over the contacts whose particle is in `centres` (only the listed particles count: pass the
// particles of the region). V > 0 (ParameterError).
Eigen::Matrix3d stress_tensor_pa(std::span<const ContactForce> contacts, std::span<const ParticleCentre> centres,
                                 double volume_m3);
// Per particle (in the order of `centres`): σ_i = (1/V_i) Σ_k f ⊗ r with V_i = particle_volume_m3 (> 0, finite:
// ParameterError). A particle without contacts gets 0.
std::vector<Eigen::Matrix3d> particle_stresses_pa(std::span<const ContactForce> contacts,
                                                  std::span<const ParticleCentre> centres, double particle_volume_m3);

// The paper's regions (see the header comment).
enum class ShearRegion { window4L, top_front, top_back, bottom_front, bottom_back };
std::string region_name(ShearRegion r);  // "window4L", "top_front", ...
struct ShearGeometry {
  double axis_x_m = 0, axis_y_m = 0;                     // tube axis (vertical)
  double plane_z_m = 0;                                  // the shear plane z0
  double radius_m = 0;                                   // R
  double length_m = 0;                                   // L (particle span)
  Eigen::Vector2d shear_dir = Eigen::Vector2d::UnitX();  // horizontal direction the top tube moves (unit)
  Eigen::Vector2d top_axis_offset_m = Eigen::Vector2d::Zero();  // top tube axis − axis (z ≥ z0)
  void validate() const;                                 // ParameterError: R, L > 0, shear_dir unit
};
// Membership by the centre (see the header comment; no validation of g here).
bool in_region(const Eigen::Vector3d& centre_m, const ShearGeometry& g, ShearRegion r);
// π R² 4L for window4L, π R² L / 2 for the four half regions. ParameterError from g.validate().
double region_volume_m3(const ShearGeometry& g, ShearRegion r);
// The particles whose centres lie in the region, in input order. ParameterError from g.validate().
std::vector<ParticleCentre> particles_in_region(std::span<const ParticleCentre> centres, const ShearGeometry& g,
                                                ShearRegion r);
struct RegionStress {
  ShearRegion region{};
  std::size_t particles = 0;
  double volume_m3 = 0;
  Eigen::Matrix3d sigma_pa = Eigen::Matrix3d::Zero();
  PrincipalStress principal{};
};
// σ of the region: stress_tensor_pa over particles_in_region, V = region_volume_m3.
RegionStress region_stress(std::span<const ContactForce> contacts, std::span<const ParticleCentre> centres,
                           const ShearGeometry& g, ShearRegion r);

// φ of each contact (degrees, in the order of `contacts`; contacts whose particle is not in `centres` get NaN).
std::vector<double> contact_phi_deg(std::span<const ContactForce> contacts, std::span<const ParticleCentre> centres);
// Histogram of φ over [0°, 90°] in `bins` equal bins (the last bin closed), NaN skipped; counts. Values outside
// [0°, 90°] are counted in the first or last bin. ParameterError when bins < 1.
std::vector<std::int64_t> phi_histogram(std::span<const double> phi_deg, int bins = 18);
struct PhiDecomposition {
  double phi_th_deg = 0;
  double sigma3_proj_over_sigma1 = 0;   // n3ᵀ σ(φ_th) n3 / σ1 (n3, σ1 of the full tensor)
  double sigma3_eigen_over_sigma1 = 0;  // largest eigenvalue of σ(φ_th)_sym / σ1
};
// σ3(φ ≤ φ_th)/σ1 for each threshold, over the listed particles (pass a region's particles) and volume V.
std::vector<PhiDecomposition> phi_decomposition(std::span<const ContactForce> contacts,
                                                std::span<const ParticleCentre> centres, double volume_m3,
                                                std::span<const double> phi_th_deg);

// Θ_i = Σ_k δ_k / |r_k,i| per particle (order of `centres`); contacts at the centre (|r| = 0) are skipped.
std::vector<double> dem_bending(std::span<const ContactForce> contacts, std::span<const ParticleCentre> centres);

}  // namespace ct
