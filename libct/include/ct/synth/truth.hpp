// Ground truth of a synthetic scene: per-particle poses and TRUE bend angles, contacts, near pairs, wall contacts.
//
// True bend angles, by the paper's definition (hexapod-shear paper, Sec. "CT analysis", Fig. bendSch): the part of
// each arm's true centreline (synth/scene.hpp ArmCurve) whose distance from the particle centre lies in
// [fit_from_mm, fit_to_mm] (an arc-length interval, as that distance grows along the arm; its ends found by
// bisection) is fitted by a straight line in the total-least-squares sense, weighted by arc length (centroid +
// principal axis of the scatter; midpoint rule with `samples_per_arm` points, error O(samples⁻²)); the direction
// is oriented OUTWARD (positive dot product with the centroid). For the 12 pairs (a, b) of kHexapodArmPairs,
//     θ_ab = 90° − ∠(u_a, u_b),   ∠ ∈ [0°, 180°] the angle between the outward directions,
// so θ > 0 when the two arms close towards each other and θ < 0 when they open. θ_sum = Σ |θ_ab| (degrees).
// Default fit range: from the junction radius d/2 to the cap centre h = L/2 − d/2 (the part of the arm outside
// the core, which is what a skeleton of the arm shows); the measurement stage (issue 4) should use the same range
// and record it. When h ≤ d/2 (α ≤ 2) the default range is empty and [0, h] is used instead (flag "short_arms").
// Straight arms give θ = 0 to rounding (|θ| < 1e-9°).
//
// Contacts and near pairs: for every pair of particles whose bounding balls come within `near_gap_vox`, the gap
// between every arm pair = (distance between the two centrelines) − r_a − r_b (a sphere is a centreline of one
// point). Straight arms: exact, by ct::closest_points_segments (geometry/segment_distance.hpp). Bent arms: the
// closest pair of a 64-piece polyline of each arc, then refined by alternating exact closest-point projections
// onto the true curves (converged to 1e-12 mm or 200 iterations). Per particle pair the smallest-gap arm pair is
// reported, plus any other arm pair whose gap is below the threshold and whose contact point is farther than d
// from every one already reported (distinct contacts). Contact point: midpoint of the two surface points on the
// line joining the closest centreline points; normal: unit, from a towards b. gap ≤ 0 is a contact.
// Wall contacts: gap to a tube's inner wall = inner radius − (largest distance of the arm's solid from the axis);
// to the floor = (lowest point of the solid) − floor z. Normal from the particle into the wall; id_b = kWallId
// (arm_b = tube index) or kFloorId. Bent arms: dense sampling (256 points) refined by golden-section search.
// Candidate pairs are found by an O(N²) bounding-ball test (fine up to ~10⁴ particles).
//
// Coordinates: CSV files in voxels (voxel [i,j,k] at (x,y,z) = (k,j,i)), rotation as in particle.hpp; JSON gives
// both voxels and mm.
#pragma once
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "ct/synth/scene.hpp"

namespace ct::synth {

struct TruthParams {
  double fit_from_mm = -1.0;   // < 0: d/2 (per particle shape)
  double fit_to_mm = -1.0;     // < 0: h = L/2 − d/2
  int samples_per_arm = 4000;  // midpoint samples over the fitted arc-length interval
  double near_gap_vox = 3.0;   // report pairs with a surface gap below this
};

struct ParticleTruth {
  std::int64_t id = 0;
  int shape = 0;
  Eigen::Vector3d centre_vox = Eigen::Vector3d::Zero();
  Eigen::Vector3d centre_mm = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  double d_mm = 0, L_mm = 0;
  std::vector<ArmBend> bends;                // as in the scene (empty: straight)
  std::vector<Eigen::Vector3d> arm_line_dir; // fitted outward line direction per arm, lab frame (empty for spheres)
  std::array<double, 12> bend_deg{};         // θ for kHexapodArmPairs (0 for non-hexapods)
  double theta_sum_deg = 0;
  double fit_from_mm = 0, fit_to_mm = 0;     // the range actually used
  std::string flags;                         // '|'-separated: sphere, not_hexapod, bent, short_arms, outside
};

struct ContactTruth {
  std::int64_t a = 0, b = 0;  // particle ids; b = kWallId / kFloorId for walls
  int arm_a = -1, arm_b = -1; // arm indices (−1: sphere); for a tube wall arm_b = tube index
  Eigen::Vector3d point_mm = Eigen::Vector3d::Zero(), point_vox = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  // unit, from a towards b (into the wall)
  double gap_mm = 0, gap_vox = 0;                    // ≤ 0: touching / overlapping
};

struct Truth {
  std::vector<ParticleTruth> particles;
  std::vector<ContactTruth> pairs;  // particle–particle and particle–wall, every gap < near_gap_vox (contacts too)
  TruthParams params;
};

// Outward TLS line direction of arm `a` (body frame) fitted to its centreline part with centre distance in
// [from_mm, to_mm]; throws ParameterError when that part is empty or samples < 2.
Eigen::Vector3d fit_arm_direction(const StarShape& shape, int a, const ArmBend* bend, double from_mm, double to_mm,
                                  int samples);
// θ for the 12 kHexapodArmPairs of a hexapod with these bends (empty = straight), degrees; ParameterError for a
// shape without six arms, and fit_arm_direction's.
std::array<double, 12> true_bend_angles_deg(const StarShape& hexapod, const std::vector<ArmBend>& bends,
                                            double from_mm, double to_mm, int samples);

// Particles in scene order; ParameterError from validate_scene, for near_gap_vox < 0 or samples_per_arm < 2.
Truth compute_truth(const Scene& scene, const TruthParams& params = {});

// Writes dir/truth.json, dir/particles.csv, dir/contacts.csv (gap ≤ 0), dir/near_pairs.csv (all of `pairs`), each
// atomically. particles.csv: id,x,y,z,r00,r01,r02,r10,r11,r12,r20,r21,r22,overlap,bend_0..bend_11,theta_sum,flags
// (overlap = 1); contacts.csv: id_a,id_b,x,y,z,nx,ny,nz,arm_a,arm_b (id_b = `wall` / `floor` for walls);
// near_pairs.csv: the same columns + gap_vox. ResourceError when the folder cannot be created or a file written.
void write_truth(const std::filesystem::path& dir, const Truth& truth);

}  // namespace ct::synth
