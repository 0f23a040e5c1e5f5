// Hexapod centres inside a core that holds several particles, and an orientation at each, for a split piece whose
// particles the watershed could not separate (candidates.hpp) — interlocked long thin arms, whose junctions hold too
// few core voxels at any erosion level to become markers of their own.
//
// Seeds (junction_seeds). A star particle's centre is where its arms meet: there the core's voxels crowd closest (a
// point on one arm sees two half-arms near it, the centre n_arms, a point where two arms of different particles
// cross four). Each core voxel's score is the mask smoothed by a Gaussian of σ = `sigma_vox` (separable, weights
// summing to 1, truncated at ⌈3σ⌉, zero outside the box): peaked at the centre, where a cube count would be flat along the arms. The seeds are
// taken greedily in decreasing score (ties: raster order), each one farther than `separation_vox` from those taken,
// down to `min_score_fraction` × the best score, at most `max_seeds`.
//
// Orientation (hexapod_axes_at). The core voxels at distance [inner_vox, outer_vox] from the seed point along the
// arms: their unit directions u (mm, the spacing). The triad is the one of most support, searched over pairs of
// directions (a₁ among up to `axis_trials` of them, a₂ among those within 10° of orthogonal to it, a₃ = a₁ × a₂): a
// direction supports it when |u · a_k| ≥ cos(`cone_deg`) for some k (the arms of the other particles in the cube
// support fewer axes at once). Then `rounds` rounds of: each supporting u to the axis of largest |u · a|, a_k = the
// principal direction of Σ u uᵀ over its group, the closest rotation (nearest_rotation). Defined up to the
// hexapod's symmetry (pose.hpp); the template match refines it.
//
// Conventions: positions (x, y, z) in voxels of the whole volume, the mask's offset its corner (pose.hpp); the
// result does not depend on the thread count (single-threaded). Memory: 5 bytes per voxel of the mask's box (a
// float map and the mask's copy) plus 16 per core voxel.
#pragma once
#include <Eigen/Dense>
#include <optional>
#include <vector>

#include "ct/volume.hpp"

namespace ct {

struct JunctionSeedOptions {
  double sigma_vox = 4.0;            // the smoothing (about d/2)
  double separation_vox = 16.0;      // seeds at least this far apart
  double min_score_fraction = 0.5;   // of the best seed's score
  int max_seeds = 4;
};

struct JunctionSeed {
  Eigen::Vector3d centre_vox = Eigen::Vector3d::Zero();  // (x, y, z), volume coordinates
  double score = 0;                                      // the smoothed mask there
};

// The seeds in `core` (non-zero = core), best first. Empty for an empty mask.
std::vector<JunctionSeed> junction_seeds(MaskView core, const JunctionSeedOptions& opt = {});

struct AxesOptions {
  double inner_vox = 12.0;  // shell of the arm directions
  double outer_vox = 30.0;
  double cone_deg = 12.0;
  int axis_trials = 48;
  int rounds = 3;
  int max_directions = 3000;  // subsampled evenly beyond
};

// Three orthogonal arm axes (the rotation's columns) at `centre_vox` from the core voxels around it; nullopt when
// fewer than 12 directions lie in the shell or no orthogonal pair is found.
std::optional<Eigen::Matrix3d> hexapod_axes_at(MaskView core, const Eigen::Vector3d& centre_vox, const Spacing& spacing,
                                               const AxesOptions& opt = {});

}  // namespace ct
