// Particle candidates from the labelled, eroded core (ct::segment's RunLabels): per component its voxel count,
// centroid and box; flags for components that hold more than one particle and for particles truncated by the
// volume border or the tube mask; and the split of a multi-particle component into one piece per particle.
//
// Rules (CandidateParams; r = the erosion radius, R' = L/2 − r the eroded core's reach from the centre, d' = d − 2r
// its arm diameter; all lengths in x-voxel units, see tube.hpp):
//   * the reference core V: the median voxel count of the components not flagged truncated, when there are at least
//     min_reference_components of them, clamped to [0.75, 2] × expected_core_voxels; else expected_core_voxels.
//     (The continuous formula expected_core_voxels undercounts the discrete core: a voxel is kept at distance ≥ r
//     from the nearest background voxel CENTRE, ~½ voxel beyond the surface, and d' is only a few voxels at low
//     resolution: measured 1.37 × at d = 10 voxels, α = 3.3 and 1.67 × at d = 8, α = 6.7 on data-synthetic.)
//   * multi_volume: voxels > multi_volume_ratio · V (default 1.5; single particles measured 0.9–1.1 V, two ≈ 2 V).
//   * multi_arms:   more than n_arms arm directions. The arm directions are counted as the 26-connected pieces of
//     the component's SHELL, its voxels at distance [0.5 R', 0.85 R'] from its centroid; pieces smaller than
//     max(2, 0.2 · π (d'/2)² · 0.35 R') voxels are noise. A single star particle crosses the shell once per arm.
//     Evaluated only for star shapes whose arms are apart on the shell (0.5 R' ≥ d' + 1) and components not
//     truncated by the border (a shifted centroid can see an arm twice); arm_directions = −1 otherwise.
//   * truncated_border: the component's box reaches within border_margin_vox of a volume face (the core of a
//     particle cut by a face reaches that face: outside the array is not background for the erosion).
//   * truncated_tube: (with a tube) some core voxel lies at radial distance ≥ inner − tube_margin − r − 1 from the
//     axis: within one voxel of the core of a particle cut by mask_tube's band (the core stays r inside it).
//   * truncated_floor: (with a floor) the core's lowest slice z ≤ z_floor + floor_margin + r + 1: within one voxel
//     of the core of a particle cut by mask_floor's band (a particle resting on the floor is, as one touching the
//     tube wall is truncated_tube).
//   * multi = multi_volume or multi_arms. find_candidates splits every multi component (split_component); its
//     pieces replace it in the list, flagged split_piece (and the parent's multi flags); a component that no
//     stronger erosion separates stays whole, flagged split_failed.
//
// Split (split_component), on the component alone: its core crop (padded by ⌈r⌉ + 3 voxels where the volume
// allows) and its BODY, the core dilated by r (the opening of the binarized particle), or, when the binarized
// foreground is given, the foreground within r + 1.5 of the core. D = the exact squared EDT of the body
// (ct::distance_transform_sq, physical x-voxel units): a stronger erosion keeps D ≥ λ. Markers come from the
// component tree of those level sets, in one sweep over the body in decreasing D (ties: raster order) with
// union–find over 26-neighbours, each set counting its core voxels: when two sets of ≥ min_piece_fraction · V core
// voxels meet, each of them that has not met such a set before becomes a marker, as it was just before (so a
// cluster of k particles gives k markers at once, each at the level where it joins the rest). Every body voxel is
// then given to a marker by a seeded watershed on D (priority flood, highest D first, ties first-in first-out,
// each voxel queued once by the first region to reach it; 26-connected), so each region grows back along its own
// ridges before it crosses a thin neck; the regions are restricted to the core. Regions below min_piece_fraction ·
// V (none in practice, kept for safety) are merged, highest saddle first, into the neighbour they join at the
// highest level (saddle = the largest min(D(u), D(w)) over their 26-adjacent voxel pairs). Pieces are numbered in
// raster order of their first voxel; a piece still above multi_volume_ratio · V is split again (depth ≤ 3).
// No marker pair: split_failed. Measured (test_candidates): two α = 6 hexapods at d = 10 voxels whose parallel
// arms overlap (axes 7 voxels apart over 14 voxels) are split with 98.5–100 % of each piece's voxels its own
// particle's; the pieces' centroids are then as far from the true centres as the true per-particle cores'
// (~1.1 voxel: the union of the overlapping arms is fatter than either arm). Cost (bench_tube, loaded 2-core
// machine): 65 ms for that pair (box 0.3 M voxels), 2.2 s for a 23-particle cluster (box 1.4 M voxels).
//
// Conventions: coordinates (x, y, z) in voxels of the volume (the RunLabels' origin added), voxel [i, j, k] at
// (x, y, z) = (k, j, i); boxes [box_lo, box_hi) in (z, y, x). Results do not depend on the thread count.
// Memory: classification O(shell voxels) per component; a split ~70 bytes per voxel of the component's padded box
// (two float distance maps, marker and region labels, five 8-byte sweep arrays, masks) plus its priority queue.
#pragma once
#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "ct/label.hpp"
#include "ct/tube.hpp"
#include "ct/volume.hpp"

namespace ct {

struct SegmentParams;  // pipeline.hpp
struct Segmentation;

namespace candidate_flag {
inline constexpr std::uint32_t multi_volume = 1u << 0;
inline constexpr std::uint32_t multi_arms = 1u << 1;
inline constexpr std::uint32_t truncated_border = 1u << 2;
inline constexpr std::uint32_t truncated_tube = 1u << 3;
inline constexpr std::uint32_t split_piece = 1u << 4;
inline constexpr std::uint32_t split_failed = 1u << 5;
inline constexpr std::uint32_t truncated_floor = 1u << 6;
// a sphere found in the grey the fitted spheres leave unexplained (ct/missed_spheres.hpp), not in a core
inline constexpr std::uint32_t residual_seed = 1u << 7;
// a particle fitted from a junction seed in a failed piece of several particles' core (pipeline.hpp
// reseed_multi_pieces; ct/junction_seeds.hpp)
inline constexpr std::uint32_t junction_seed = 1u << 8;
inline constexpr std::uint32_t multi = multi_volume | multi_arms;
inline constexpr std::uint32_t truncated = truncated_border | truncated_tube | truncated_floor;
}  // namespace candidate_flag
// "multi_volume|truncated_border" (names as above, '|'-separated, in bit order; "" for none).
std::string candidate_flags_string(std::uint32_t flags);

struct CandidateParams {
  double expected_core_voxels = 0;   // V: one particle's eroded core
  double core_reach_vox = 0;         // R' = L/2 − r
  double core_arm_diameter_vox = 0;  // d' = d − 2r
  int n_arms = 6;                    // 0: spheres (no arm rule)
  double erosion_radius_vox = 0;     // r
  double multi_volume_ratio = 1.5;
  index_t border_margin_vox = 0;
  double tube_margin_vox = 0;       // the margin given to mask_tube
  std::optional<double> floor_top_vox;  // with a floor: the top of mask_floor's band (z_floor + its margin)
  double min_piece_fraction = 0.3;  // a split piece holds at least this fraction of V
  bool calibrate = true;            // V from the median of the whole components (see the header comment)
  index_t min_reference_components = 3;
  bool split = true;      // find_candidates splits multi components
  Spacing spacing{};      // of the volume (physical frame); only the ratios matter
  void validate() const;  // ParameterError naming the parameter
};
// The parameters for a segmentation made with `p` (V from ct::expected_core_voxels at the radius actually used;
// shape from d, L: a sphere when L ≤ d), the tube margin given to mask_tube, and the floor band's top when the
// segmentation found a floor.
CandidateParams candidate_params(const SegmentParams& p, const Segmentation& seg, double tube_margin_vox = 0.0);

struct Candidate {
  std::uint32_t label = 0;  // its component in the RunLabels (1..N)
  int piece = -1;           // −1: the whole component; else its piece number in the split
  index_t voxels = 0;
  Eigen::Vector3d centroid_vox = Eigen::Vector3d::Zero();  // (x, y, z), volume coordinates
  Offset box_lo{}, box_hi{};                               // [lo, hi) in (z, y, x), volume coordinates
  std::uint32_t flags = 0;                                 // candidate_flag bits
  double core_ratio = 0;                                   // voxels / V
  int arm_directions = -1;                                 // shell pieces (−1: not evaluated)
  double max_radial_vox = NAN;  // with a tube: the largest distance of a core voxel from the axis
  std::optional<Mask> mask;     // pieces only: the piece's core on [box_lo, box_hi), offset = box_lo
  bool multi() const { return (flags & candidate_flag::multi) != 0; }
  bool truncated() const { return (flags & candidate_flag::truncated) != 0; }
};

struct CandidateSet {
  std::vector<Candidate> candidates;
  double reference_core_voxels = 0;  // V used for core_ratio, multi_volume and the split
  index_t reference_components = 0;  // whole components behind its median (0: expected_core_voxels was used)
};

// One candidate per component (label order), with its flags; nothing split.
CandidateSet classify_components(const RunLabels& rl, const CandidateParams& p,
                                 const std::optional<TubeFit>& tube = std::nullopt);
// The pieces of component `label` (see the header comment), with V = p.expected_core_voxels; a single candidate
// flagged split_failed (the whole component) when no level separates it. `foreground`, when given, is the
// binarized (and tube-masked) volume the core was eroded from, of the labelled volume's shape: the split then
// works on it instead of the core dilated by r (finer necks at low resolution). ParameterError for a label outside
// 1..N or a foreground of another shape.
std::vector<Candidate> split_component(const RunLabels& rl, std::uint32_t label, const CandidateParams& p,
                                       const std::optional<TubeFit>& tube = std::nullopt,
                                       const Mask* foreground = nullptr);
// A piece of component `label`'s core given as a mask (volume coordinates in its offset, of any box within the
// labelled volume): classified as a whole component is (voxels, centroid, box, core_ratio against
// p.expected_core_voxels, the truncated flags), label set, `mask` the piece on its own box. No voxel: voxels = 0,
// no mask.
Candidate candidate_from_mask(const Mask& piece, const RunLabels& rl, std::uint32_t label, const CandidateParams& p,
                              const std::optional<TubeFit>& tube = std::nullopt);
// classify_components, then (with p.split) every multi component replaced by its pieces (split with the
// reference V), in label order.
CandidateSet find_candidates(const RunLabels& rl, const CandidateParams& p,
                             const std::optional<TubeFit>& tube = std::nullopt, const Mask* foreground = nullptr);
// The candidate's core (1 inside) on its box grown by pad_vox (clipped to the labelled volume), offset = that
// box's corner in volume coordinates: painted from the runs for a whole component, from `mask` for a piece.
Mask candidate_mask(const RunLabels& rl, const Candidate& c, index_t pad_vox = 0);

}  // namespace ct
