// The rigid cluster and the structure analyses of the hexapod-shear paper (issue 5, "Analyses"; paper Sec.
// "x-ray micro-CT" and "Rigid cluster"): per-particle deformation θ_i, the rigid cluster C (top q % by θ_i) and the
// others O, contact numbers ⟨Z⟩, ⟨Z⟩_C, ⟨Z⟩_O, Σθ over C and O, the cluster's principal moments of inertia, ⟨θ_i⟩
// profiles in horizontal windows, and the fabric tensor of contact normals.
//
// θ_i (paper Eq. 1): θ_i = | Σ_q |θ_q| − Σ_q |θ_q,ref| |, the sums over the 12 arm pairs (kHexapodArmPairs order),
//   ref = the same particle in the reference scan (γ = 0), particles MATCHED BY ID (the caller's tracking gives the
//   ids). ThetaRule::sum_abs_difference gives instead Σ_q |θ_q − θ_q,ref| (≥ the paper's; it also sees bends that
//   change sign or move between pairs). Without a reference: θ_i = Σ_q |θ_q| (theta_sum_deg). A particle without a
//   reference (id not found) gets NaN.
// C (select_rigid_cluster): the particles with finite θ_i are ranked by θ_i DESCENDING, TIES BY ID ASCENDING (the
//   lower id ranks first); the first n_C = floor(q/100 · n + 1/2) (round half up; n = number of finite θ_i) form C,
//   the other finite ones O; NaN θ_i are in neither (Member::unranked). Paper: q = 14 % (CT), also 10 % and 20 %
//   (and 20 % for the DEM's Θ_i).
// ⟨Z⟩ = mean over ranked particles (C ∪ O), ⟨Z⟩_C, ⟨Z⟩_O over each (NaN when empty); Σθ_C, Σθ_O, θ_total = Σθ_C + Σθ_O.
// Shape (cluster_shape): point masses m_j at the particle centres x_j (unit masses by default); centre of mass
//   c = Σ m x / Σ m; inertia tensor I = Σ m_j (|r_j|² 1 − r_j r_jᵀ), r_j = x_j − c; principal moments ORDERED
//   DESCENDING I1 ≥ I2 ≥ I3 (I1 the major moment, the paper's normaliser: ratios I2/I1 and I3/I1 ∈ [0, 1]; I3 = 0
//   for collinear points, NaN ratios when I1 = 0, e.g. one point); axes = the unit eigenvectors (column k ↔ I_{k+1};
//   sign: the largest |component| made positive). A uniform solid ellipsoid of mass M and semi-axes a, b, c has
//   moments M(b²+c²)/5, M(a²+c²)/5, M(a²+b²)/5: prolate (a > b = c) → I2/I1 = 1, I3/I1 < 1; oblate (a = b > c)
//   → I2/I1 < 1, I3/I1 = I2/I1 … see the paper's Fig. clusterShape.
// Profiles (theta_profile): ⟨θ_i⟩ over the particles whose centre height relative to the shear plane, h = z − z0,
//   lies in the window [z_k − w/2, z_k + w/2) (half-open, so adjacent windows spaced by w never share a particle);
//   paper: w = 0.5 L. NaN θ_i are skipped; an empty window has mean NaN.
// Fabric (fabric_tensor): F = (1/N) Σ n nᵀ over the unit contact normals (inputs are normalised; zero vectors
//   skipped), tr F = 1; deviator D = F − 1/3; anisotropy a = sqrt((3/2) D:D) (0 isotropic, 1 all normals parallel);
//   eigenvalues ascending. Isotropic normals → F = 1/3; all along z → diag(0, 0, 1).
// Units: lengths as given (voxels or m), angles in degrees. Deterministic (plain loops in input order).
#pragma once
#include <Eigen/Dense>
#include <array>
#include <cstdint>
#include <span>
#include <vector>

namespace ct {

struct ParticleBends {
  std::int64_t id = 0;
  std::array<double, 12> bend_deg{};  // θ of the 12 arm pairs (BendResult::bend_deg)
};
// Σ_q |θ_q| (the paper's "θ sum").
double theta_sum_deg(const std::array<double, 12>& bend_deg);
enum class ThetaRule { paper_abs_sum_difference, sum_abs_difference };
// θ_i of each particle of `scan` (its order) against `reference` matched by id; NaN when the id has no reference.
// ParameterError on duplicate ids in `reference`.
std::vector<double> theta_against_reference_deg(std::span<const ParticleBends> scan,
                                                std::span<const ParticleBends> reference,
                                                ThetaRule rule = ThetaRule::paper_abs_sum_difference);

enum class Member : std::int8_t { unranked = -1, other = 0, cluster = 1 };
// Membership of each particle (order of `theta_deg`); ids for the tie rule; q_percent in [0, 100] (ParameterError).
// `ids` and `theta_deg` have the same length (ParameterError).
std::vector<Member> select_rigid_cluster(std::span<const std::int64_t> ids, std::span<const double> theta_deg,
                                         double q_percent = 14.0);
struct ClusterStats {
  std::size_t n_cluster = 0, n_other = 0;
  double mean_z = 0, mean_z_cluster = 0, mean_z_other = 0;  // NaN when the set is empty
  double theta_sum_cluster_deg = 0, theta_sum_other_deg = 0, theta_total_deg = 0;
};
// z: per-particle contact numbers (contact_numbers of contacts.hpp); all spans the same length (ParameterError).
ClusterStats cluster_stats(std::span<const Member> member, std::span<const double> theta_deg, std::span<const int> z);

struct ClusterShape {
  std::size_t n = 0;
  Eigen::Vector3d centre_of_mass = Eigen::Vector3d::Zero();
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();   // about the centre of mass
  Eigen::Vector3d moments = Eigen::Vector3d::Zero();   // I1 ≥ I2 ≥ I3
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();  // column k: axis of moments[k]
  double i2_over_i1 = 0, i3_over_i1 = 0;               // NaN when I1 = 0
};
// masses empty: unit masses; else one per point, > 0 (ParameterError). No point: ParameterError.
ClusterShape cluster_shape(std::span<const Eigen::Vector3d> points, std::span<const double> masses = {});
// The centres of the particles with member == Member::cluster, in input order (convenience for cluster_shape);
// ParameterError when the two spans differ in length.
std::vector<Eigen::Vector3d> cluster_points(std::span<const Eigen::Vector3d> centres, std::span<const Member> member);

struct ProfileBin {
  double z_centre = 0;  // window centre, relative to the shear plane
  std::size_t count = 0;
  double mean = 0;  // ⟨θ_i⟩ (NaN when empty)
};
// Windows of width window (> 0; paper 0.5 L) centred at window_centres (heights relative to plane_z), one bin per
// centre in that order. z and theta the same length. ParameterError otherwise.
std::vector<ProfileBin> theta_profile(std::span<const double> z, std::span<const double> theta, double plane_z,
                                      double window, std::span<const double> window_centres);
// Centres −half_range, −half_range + step, …, ≤ half_range (+1e-9 step of slack); step > 0, half_range ≥ 0, else
// ParameterError.
std::vector<double> profile_centres(double half_range, double step);

struct Fabric {
  std::size_t n = 0;
  Eigen::Matrix3d tensor = Eigen::Matrix3d::Zero();       // F
  Eigen::Matrix3d deviator = Eigen::Matrix3d::Zero();     // F − 1/3 (zero when n = 0)
  Eigen::Vector3d eigenvalues = Eigen::Vector3d::Zero();  // of F, ascending
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();
  double anisotropy = 0;  // sqrt(3/2 D:D)
};
// No usable normal (n = 0): every field stays zero (axes identity).
Fabric fabric_tensor(std::span<const Eigen::Vector3d> normals);

}  // namespace ct
