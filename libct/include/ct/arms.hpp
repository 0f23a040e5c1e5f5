// Arms and bend angles of a star particle (issue 4, point 6): the measured points of one particle (its skeleton,
// eroded-core or grey-weighted voxels) are assigned to the arms by the particle's pose, the central junction and the
// tip are dropped, one straight line per arm is fitted by total least squares, and the 12 bend angles of a hexapod
// follow — the paper's method (hexapod-shear paper, Sec. "x-ray micro-CT", Fig. bendSch):
//     θ_ab = 90° − ∠(u_a, u_b)   (= asin(u_a · u_b)),   u the OUTWARD unit line directions,
// for the pairs of kHexapodArmPairs, so θ > 0 when arms a and b close towards each other; θ_sum = Σ |θ_ab|.
// It is the definition of the synthetic truth (synth/truth.hpp), whose fit range is the default here.
//
// Method, per particle (centre c and rotation R from the pose stage; R's columns are the body axes in the lab
// frame, arm a points along u⁰_a = R · shape.arms[a]: for a hexapod (−1)^a × column ⌊a/2⌋, particle.hpp):
//   1. points → lab mm: p = (x·sx, y·sy, z·sz) − c, with the spacing (isotropic volumes: voxels × voxel size).
//   2. assignment: a point goes to the arm whose pose direction makes the smallest angle with p (largest
//      p · u⁰_a / |p|; ties: the lower arm index).
//   3. range: only points whose projection t = p · u⁰_a on their arm's pose direction lies in [fit_from, fit_to]
//      are kept (the largest projection also picks the arm). For a straight arm t is the truth's distance from the
//      centre; for a bent one they differ by δ²/(2t), δ the arm's deviation from the pose axis (≤ 0.01 voxel for the
//      tests' ±8° bends). A cut along t, unlike one in |p|, keeps the other arms out: a point of arm b with t_a > d/2
//      is farther than d/2 from b's axis. Defaults (ArmOptions): fit_from = d/2 (the junction: inside it the arms
//      overlap, and the erosion by d/3 and the skeleton's junction bend the points towards the other arms),
//      fit_to = h = L/2 − d/2 (the cap centre: beyond it the eroded tip is a round cap and the skeleton's end
//      is pulled back). An arm too short for that (h ≤ d/2, α ≤ 2) is fitted over [0, h] and flagged "short_arms".
//   4. binning: the kept points of an arm are grouped in slabs of `bin_vox` along its pose direction
//      (bin ⌊(t − fit_from) / bin⌋); each non-empty bin becomes one point, its (weighted) centroid, with weight =
//      the bin's total point weight. For a core (a solid rod of voxels) the centroid of a cross-section lies on
//      the centreline to sub-voxel precision (an oblique cut of a cylinder is centred on its axis, so a pose error
//      does not bias it); for a skeleton (about one voxel per slab) it averages the staircase. bin_vox = 0 fits the
//      raw points.
//   5. line: weighted total least squares — the centroid m and the principal eigenvector u of the weighted scatter
//      matrix of the bin points (Eigen::SelfAdjointEigenSolver, 3×3), oriented outward (u · m > 0).
//      Outliers (skeleton spurs): points whose perpendicular distance exceeds max(trim_sigma × rms, trim_floor_vox)
//      are dropped and the line refitted, up to trim_iterations times.
//   6. uncertainty: residuals e_i ⟂ u of the n bin points; σ² = Σ |e_i|² / (2 (n − 2)) per perpendicular axis,
//      and the direction's standard deviation per perpendicular axis σ_u = σ / sqrt(Σ (t_i − t̄)²) (radians; the
//      slope variance of a line fit to n independent points, t_i = (q_i − m) · u; unweighted even when the fit is
//      weighted). A bend angle's σ_θ = sqrt(σ_u,a² + σ_u,b²): with isotropic direction errors,
//      dθ = (u_b·δu_a + u_a·δu_b)/cos θ and |P⟂(u_a) u_b| = cos θ, so the cos θ cancels.
//   7. an arm with fewer than `min_bins` bins (or a degenerate scatter) is not fitted: ok = false, its direction is
//      the pose direction u⁰_a (so every angle stays finite, never NaN), flag "arm<a>_unfitted"; the bend angles
//      that involve it are computed with u⁰_a and get σ = kUnmeasuredSigmaDeg (90°, "unmeasured").
// Shapes: a sphere (no arms) gives an empty result flagged "sphere"; a star shape with other than six arms is
// fitted arm by arm but has no bend angles (all 0, σ = 90°) and is flagged "not_hexapod".
//
// Which points (measured, bench/results/arms.md; rendered hexapods, d = 10 voxels, blur σ = 1, noise 10 %, arms bent
// ±8°, true pose; |bend error| median / p95): at α = 10 the grey-level points (particle_grey_points or
// arm_grey_points) 0.05° / 0.12°, the eroded-core voxels 0.15° / 0.43°, the skeleton voxels 0.32° / 0.94°; at
// α = 6.7 0.10° / 0.29°, 0.29° / 0.90°, 0.83° / 2.4°; at the paper's d = 37 (α = 10) 0.005°, 0.028°, 0.046° median.
// The grey points (partial-volume weights over the particle's core dilated to its blurred surface) are the choice
// for the pipeline; the skeleton (the paper's points) is a one-voxel staircase, the core's cross-sections a few
// voxels. For large crops use arm_grey_points (no distance map; 12× faster than particle_grey_points at 380³). All
// take the same
// options. Coordinates: points and centre in voxels ((x, y, z) = (k, j, i) of an (nz, ny, nx) array, crops carry
// their offset), R and the fitted directions in the lab frame (the voxel axes), lengths in `_vox` are in units of the
// x spacing (voxels for isotropic volumes). Deterministic, serial, no hidden state; O(points).
#pragma once
#include <Eigen/Dense>
#include <array>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "ct/particle.hpp"
#include "ct/volume.hpp"

namespace ct {

inline constexpr double kUnmeasuredSigmaDeg = 90.0;  // σ of a bend angle whose arm could not be fitted

struct ArmOptions {
  double fit_from_d = 0.5;      // fit range starts at this × d from the centre (the junction radius); truth: d/2
  double fit_to_h = 1.0;        // and ends at this × h, h = L/2 − d/2 (cap centre); truth: h
  double fit_from_mm = -1.0;    // ≥ 0: overrides fit_from_d (e.g. to match a truth computed on another range)
  double fit_to_mm = -1.0;      // ≥ 0: overrides fit_to_h
  double bin_vox = 1.0;         // slab width along the arm for the centroids (voxels of x spacing); 0: raw points
  int min_bins = 4;             // fewer bins (or raw points) than this: the arm is not fitted
  double trim_sigma = 3.0;      // outlier rejection: drop bins farther than max(trim_sigma·rms, trim_floor_vox)
  double trim_floor_vox = 1.0;  //   from the line …
  int trim_iterations = 2;      //   … and refit, at most this many times (0: no trimming)
  void validate() const;        // ParameterError naming the field
};

struct ArmFit {
  Eigen::Vector3d point_vox = Eigen::Vector3d::Zero();  // a point of the line (weighted centroid), voxel coords
  Eigen::Vector3d dir = Eigen::Vector3d::Zero();        // unit, outward, lab frame (pose direction when !ok)
  index_t n_points = 0;                                 // points (voxels) used, after range and trimming
  index_t n_bins = 0;                                   // bin centroids used in the fit (= n_points when bin_vox = 0)
  double rms_vox = 0.0;                                 // RMS perpendicular distance of the bin centroids from the line
  double dir_sigma_rad = 0.0;      // σ_u per perpendicular axis (see the header comment); π/2 when !ok
  double angle_to_pose_deg = 0.0;  // ∠(dir, pose direction): a large value means a wrong assignment or pose
  bool ok = false;
};

struct BendResult {
  std::vector<ArmFit> arms;                     // one per arm of the shape, in the shape's arm order
  std::array<double, 12> bend_deg{};            // θ for kHexapodArmPairs (0 when not a hexapod)
  std::array<double, 12> bend_sigma_deg{};      // their standard deviations (kUnmeasuredSigmaDeg when unmeasured)
  double theta_sum_deg = 0.0;                   // Σ |θ|
  double fit_from_mm = 0.0, fit_to_mm = 0.0;    // the radial fit range used
  double fit_from_vox = 0.0, fit_to_vox = 0.0;  // the same in voxels (x spacing)
  Eigen::Vector3d centre_vox = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
                                                // fit_arm_cylinders: the refined common centre; fit_arms: NaN
  std::string flags;                            // '|'-separated: sphere, not_hexapod, short_arms, arm<a>_unfitted
  bool ok() const;                              // every arm fitted
};

// The fit of one particle. `points_vox`: its skeleton or core voxels (any order; any other points, e.g. of a
// neighbour, should be left out by the caller); `weights`: empty (all 1) or one non-negative weight per point (e.g.
// a partial-volume fraction; points of weight ≤ 0 or NaN are ignored). `centre_vox`, `R`: the pose. Throws
// ParameterError for bad options, a weight count that does not match, a non-finite centre or R, a spacing not > 0,
// or a bin_vox giving more than 10⁷ bins.
BendResult fit_arms(const std::vector<Eigen::Vector3d>& points_vox, const Eigen::Vector3d& centre_vox,
                    const Eigen::Matrix3d& R, const StarShape& shape, const Spacing& spacing,
                    const ArmOptions& options = {}, std::span<const double> weights = {});

// The radial fit range [from, to] (mm) that fit_arms uses for `shape`, and whether the arms are too short for the
// default (the "short_arms" case, [0, h]).
struct FitRange {
  double from_mm = 0, to_mm = 0;
  bool short_arms = false;
};
FitRange arm_fit_range(const StarShape& shape, const ArmOptions& options = {});

// The foreground voxels of a mask or crop (value != 0) as voxel coordinates in the parent volume: (x, y, z) =
// (k + offset.x, j + offset.y, i + offset.z), raster order. For a skeleton from ct::skeletonize (which keeps the
// crop's offset) or an eroded-core crop.
std::vector<Eigen::Vector3d> mask_points_vox(MaskView mask);
// The voxels of a label volume (or crop) equal to `label`, likewise (the core of one particle).
std::vector<Eigen::Vector3d> label_points_vox(VolumeView<const std::uint32_t> labels, std::uint32_t label);

// The grey-level points of one particle, for fit_arms with weights: every voxel of the crop within `margin_vox`
// (Euclidean, voxels) of the particle's eroded core (`core`: a 0/1 crop with the same shape and offset as `grey`,
// only this particle's core voxels set), weighted by its partial-volume fraction
//     w = clamp((v − background) / (particle − background), 0, 1),   voxels with w = 0 left out.
// margin_vox ≈ erosion radius + 2 voxels reaches the blurred surface (a margin symmetric about the arm does not
// bias the centroids). Neighbours: `others` (same shape, or empty) marks the eroded cores of the other particles in
// the crop; a voxel nearer to another core than to this one is left out (a Voronoi split of the grey between the
// cores: at a contact the split runs through the contact, since every core lies d/3 inside its surface).
// Levels: given, or (NaN) estimated from the crop — particle = mean grey of the core voxels, background = median
// grey of the crop voxels farther than margin_vox + 2 from every core (ParameterError if the crop has none: pad it
// or give the levels). Memory: one or two float distance maps of the crop (4-8 B/voxel); O(crop voxels).
// ParameterError also when `grey`, `core` (and `others`, when given) differ in shape, margin_vox is not finite and
// ≥ 0, or the levels are not finite or equal. An empty core gives no points. Points in voxels of the whole volume
// (the grey crop's offset), raster order; a voxel as near to another core as to this one is kept.
struct WeightedPoints {
  std::vector<Eigen::Vector3d> points_vox;
  std::vector<double> weights;
  double background = 0, particle = 0;  // the levels used
};
WeightedPoints particle_grey_points(VolumeView<const std::uint16_t> grey, MaskView core, double margin_vox,
                                    double background = std::numeric_limits<double>::quiet_NaN(),
                                    double particle = std::numeric_limits<double>::quiet_NaN(), MaskView others = {});
// The same from a crop of the labelled eroded volume: core = (labels == label), others = the other non-zero labels.
WeightedPoints particle_grey_points(VolumeView<const std::uint16_t> grey, VolumeView<const std::uint32_t> labels,
                                    std::uint32_t label, double margin_vox,
                                    double background = std::numeric_limits<double>::quiet_NaN(),
                                    double particle = std::numeric_limits<double>::quiet_NaN());

// The grey-level points of one particle without a distance map of the crop (for large crops: particle_grey_points
// costs an EDT of the whole crop, 7.7 s at the paper's 380³; this is O(selected voxels)). Around each arm's core
// centreline — the centroids of the core points in the same bins as fit_arms (same range, `options.bin_vox`, 1 if
// 0), averaged over ±2 bins — every voxel of the bin's slab along the pose direction within `radius_vox` of that
// centreline point (perpendicular to the pose direction) and assigned to that arm by fit_arms' rule, weighted as in
// particle_grey_points. radius_vox ≈ d/2 + 2 voxels (the blurred surface). Bins with no core point within ±2 bins
// are skipped. Only points that fit_arms with the same options would keep are produced. Levels: given, or (NaN)
// particle = mean grey at the core points, background = median of a stride-3 sample of the crop (mostly background
// for a star's bounding box). Neighbours: with `labels` (the labelled eroded crop, same shape and offset) voxels of
// another label are left out — only their cores, not their surfaces within the radius: where another core is within
// radius_vox + d/3 of this arm, use particle_grey_points with the labels (exact Voronoi split) instead. `exclude`
// (same shape and offset as the grey crop, non-zero = leave out; empty = none): e.g. the crop's foreign mask.
// A sphere, no core point or an empty crop gives no points. ParameterError for bad options, radius_vox not finite
// and > 0, a non-finite pose, `labels` / `exclude` whose shape or offset differ from the grey crop's, no core point
// inside the crop when the particle level is estimated, or levels that are not finite or equal.
WeightedPoints arm_grey_points(VolumeView<const std::uint16_t> grey,
                               const std::vector<Eigen::Vector3d>& core_points_vox, const Eigen::Vector3d& centre_vox,
                               const Eigen::Matrix3d& R, const StarShape& shape, const Spacing& spacing,
                               double radius_vox, double background = std::numeric_limits<double>::quiet_NaN(),
                               double particle = std::numeric_limits<double>::quiet_NaN(),
                               const ArmOptions& options = {}, VolumeView<const std::uint32_t> labels = {},
                               std::uint32_t label = 0, MaskView exclude = {});

// θ = 90° − ∠(u, v) = asin(u·v) in degrees, for unit u, v (clamped; exact near 0).
double bend_angle_deg(const Eigen::Vector3d& u, const Eigen::Vector3d& v);

}  // namespace ct
