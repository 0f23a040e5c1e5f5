// A particle's pose (centre + rotation) and its first estimate from the eroded core (issue 4, item 3), plus the
// orientation error modulo the particle's symmetry.
//
// Initial pose (paper, sec. "CT analysis": the connected regions of the eroded image "allow for an estimate of the
// center of mass of each particle and the Euler angles specifying its orientation"):
//   * centre = centroid of the core voxels (the eroded component), in voxels of the whole volume;
//   * orientation NOT from the inertia tensor (a symmetric hexapod's is isotropic) but from the directions of the
//     core voxels far from the centre: the voxels farther than `far_fraction` × (the farthest core voxel's
//     distance) are the arm ends; their unit directions u (from the centre, in mm with the spacing) are grouped
//       - hexapod (arms = ± three orthogonal body axes): into three ± axes. Seeds: the farthest voxel's direction,
//         then the farthest voxel roughly orthogonal to it (|cos| < 0.5), then their cross product; then a few
//         rounds of: assign each u to the axis of largest |u·a|, a_k = principal direction of Σ w u uᵀ over its
//         group (sign-free), orthonormalise [a1 a2 a3] by SVD (the closest rotation, Procrustes / polar
//         decomposition; each column keeps the previous round's sign, so det = +1). Weights w = distance from
//         the centre.
//       - other star shapes: into n_arms directions (spherical k-means seeded by farthest-point sampling), then
//         the rotation minimising Σ |R·arm_body − u_cluster|² over every assignment of clusters to arms (Wahba's
//         problem by SVD for each of the n! assignments; n ≤ 8).
//       - sphere: R = identity.
//     The hexapod's result is defined up to its symmetry (any signed permutation of the columns with det +1);
//     template matching refines it, and orientation_error_deg compares modulo that symmetry.
//
// Conventions: (x, y, z) in voxels of the whole volume; voxel [i, j, k] of the crop is voxel
// [i + lo.z, j + lo.y, k + lo.x] of the volume, centred at (x, y, z) = (k + lo.x, j + lo.y, i + lo.z). Directions
// are taken in mm (the spacing), so anisotropic voxels give an undistorted rotation. Rotation columns = body axes
// in the lab frame; hexapod arm a points along (−1)^a × column ⌊a/2⌋ (particle.hpp). Foreground = mask != 0.
// Memory: 24 bytes per core voxel (their positions) + 32 per far voxel.
#pragma once
#include <Eigen/Dense>
#include <limits>

#include "ct/particle.hpp"
#include "ct/volume.hpp"

namespace ct {

struct Pose {
  Eigen::Vector3d centre_vox = Eigen::Vector3d::Zero();  // (x, y, z) in voxels of the whole volume
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();       // columns = body axes in the lab (x, y, z) frame
};

// A pose's covariance: parameters (t_x, t_y, t_z) in voxels and (ω_x, ω_y, ω_z) in radians, lab frame, a small
// motion taking a point p of the body to p + t + ω × (p − centre). NaN everywhere: not measured.
using PoseCovariance = Eigen::Matrix<double, 6, 6>;
inline PoseCovariance unmeasured_pose_covariance() {
  return PoseCovariance::Constant(std::numeric_limits<double>::quiet_NaN());
}
// The covariance in voxels of a fit's (t in mm, ω) covariance, for a voxel of vox_mm (isotropic: the mean spacing).
inline PoseCovariance pose_covariance_vox(const PoseCovariance& cov_mm, double vox_mm) {
  Eigen::Matrix<double, 6, 1> s;
  s << 1 / vox_mm, 1 / vox_mm, 1 / vox_mm, 1, 1, 1;
  return s.asDiagonal() * cov_mm * s.asDiagonal();
}

struct InitialPoseOptions {
  double far_fraction = 0.5;  // arm-end voxels: distance ≥ far_fraction × the largest core voxel distance
  int rounds = 6;             // clustering / orthonormalisation rounds
};

// True when the shape has six arms in opposite pairs (arm 2k + 1 = −arm 2k) along three mutually orthogonal
// directions (tolerance 1e-9; any axes and any order of the pairs, but each pair adjacent, as StarShape::hexapod).
bool is_hexapod_arm_set(const StarShape& s);

// The pose estimate from the eroded core of ONE particle: `core_crop` holds 1 on that particle's core voxels
// (other labels 0), `crop_lo` is the crop's corner in the volume. Throws ParameterError for an empty core, a
// non-positive spacing, far_fraction outside [0, 1), or a star shape with more than 8 arms that is not a hexapod.
Pose initial_pose(MaskView core_crop, Offset crop_lo, const StarShape& shape, const Spacing& spacing,
                  const InitialPoseOptions& opt = {});

// The angle (degrees, in [0, 180]) of the relative rotation A·Bᵀ (the one taking B to A).
double rotation_angle_deg(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B);
// Hexapod orientation error (degrees): min over the signed permutation matrices P (octahedral group) of the
// rotation angle between R_found·P and R_true, P restricted to those with det(R_found·P) = det(R_true) (the 24 with
// det P = +1 when both are rotations, the 24 with det P = −1 when exactly one is improper). Both inputs are expected
// to be rotations (or reflections): the angle is that of R_found·P·R_trueᵀ.
double orientation_error_deg(const Eigen::Matrix3d& R_found, const Eigen::Matrix3d& R_true);
// R_found·P for the signed permutation P (det P = +1 for two rotations; see orientation_error_deg) that brings it
// closest to R_ref: the same hexapod pose, its columns relabelled like R_ref's (to compare arm by arm with a truth,
// or to keep arm numbers across scans). Ties: the first P in a fixed enumeration order.
Eigen::Matrix3d align_hexapod_axes(const Eigen::Matrix3d& R_found, const Eigen::Matrix3d& R_ref);

// Closest rotation (det +1) to a 3×3 matrix, by SVD (Kabsch): U·diag(1, 1, det(U Vᵀ))·Vᵀ.
Eigen::Matrix3d nearest_rotation(const Eigen::Matrix3d& M);

}  // namespace ct
