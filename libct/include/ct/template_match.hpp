// Template matching of a star particle (hexapod) in the grey image (issue 4, item 4), and the sphere fit (item 7).
//
// Paper (sec. "CT analysis"): "a template-matching technique on the original binarized image ... The template is
// taken to be an ideal hexapod with the appropriate dimensions. We check that all template overlap values are
// greater than 87 % ... Overlaps of less than 95 % are attributable to the bending of hexapod arms".
// Here the template is matched to the GREY image (sub-voxel, noise-averaging) and the overlap with the
// binarized image is reported as the paper's quality figure.
//
// Model. The image near the particle is  I(x) ≈ b + Δ · Φ(−sd(x)/σ_e),  sd the signed distance (mm, negative
// inside) of the straight particle at the trial pose (ct::signed_distance_mm), Φ the normal CDF and
// σ_e² = σ_psf² + 1/12 voxel² (the scanner's Gaussian blur plus the unit-voxel box of partial volume: a plane
// edge imaged by both has exactly this profile). The levels b (background) and Δ (contrast) are solved for by
// linear least squares at every iteration, so the grey scale need not be known.
//
// Template. Samples p_s in the body frame, in the band |sd| < band_sigmas · σ_level around the surface: per arm,
// rings on the cylinder (arc spacing `surface_spacing_vox` along and around the arm, `radial_samples` offsets
// across the band) and on the hemispherical cap, each sample kept only on the arm whose axis segment is closest
// (no double counting where arms meet) and weighted by its volume element, so sums are band-volume integrals.
// The image is read at the samples by trilinear interpolation.
//
// Optimiser. Inverse-compositional Gauss–Newton (Baker & Matthews, IJCV 56 (2004) 221) on the 6 rigid degrees of
// freedom: the Jacobian of the model w.r.t. a body-frame motion (translation t, rotation ω) is constant per
// sample, J_s = Δ · [∇f_s, p_s × ∇f_s]; each step solves (Σ w J Jᵀ) δ = Σ w J e, e = I(pose(p_s)) − b − Δ f_s,
// and composes pose ← pose ∘ W(δ)⁻¹. Robust weights (Tukey biweight, c = 4.685 × 1.4826 × median |e|) drop
// samples the model cannot explain — a touching neighbour, a bent arm's deviation — so they do not pull the fit;
// samples in `foreign` voxels (other particles, when the caller has them) or outside the crop are left out.
// Coarse to fine: `levels` model widths σ_k = σ_e · coarse_factor^k (k = levels−1 … 0; the coarse ones capped at
// d/4), the band and the sample spacing growing with σ_k, for a capture range of a few σ_k around the initial
// pose. Converged when a step moves the centre by < tol_centre_vox and turns by < tol_angle_deg.
//
// Overlap = the fraction of the template's volume (uniform samples inside the fitted straight particle, spacing
// `overlap_spacing_vox`) where the trilinearly interpolated grey exceeds the particle's fitted mid level b + Δ/2
// (its sub-voxel binarized image; the caller's threshold only when the levels could not be fitted — a global
// threshold off the mid level would move the binarized surface and the overlap with it), samples outside the crop or in foreign voxels not counted. The template's solid is first shrunk by the
// blur's half-level shift σ_e²/(2r) (a blurred cylinder of radius r crosses the mid level that far inside its
// surface; without it a straight d = 10 voxel arm scores 0.91 at σ = 1.5 and 0.81 at σ = 2), so a straight
// particle scores ≈ 1 whatever the blur and bends or failures lower it. Noise lowers it too (at a CNR of 2–3 by
// 15–20 %): the flags compare it with expected_overlap, the overlap a perfect fit would have under the noise σ_n
// (MatchOptions::noise_sigma, else the fit's residual rms; ≈ 1 at a CNR of 8 and above). Flags ('|'-separated):
// "bent" (overlap < overlap_bent × expected_overlap, 0.95), "failed" (overlap < overlap_failed × expected_overlap,
// 0.87, or no fit), "not_converged", "truncated" (more
// than 2 % of the template's interior outside the crop), "masked" (more than 2 % of it in foreign voxels: a touching
// neighbour or the tube wall), "few_samples" (under 50 % of the band usable).
//
// Sphere (StarShape::is_sphere()): fit_sphere — Gauss–Newton on centre, radius and the two levels directly over
// the voxels in the band ||x − c| − r| < band_sigmas · σ_e, same robust weights and foreign mask; no orientation.
// The profile is Φ((r − σ_e²/r − |x − c|)/σ_e): a blurred ball's half level lies σ²/r inside its surface (exact
// to first order in σ/r; without it the radius comes out 0.11 voxel short for r = 10, σ = 1).
// A band of more than refine_max_voxels voxels (d ≳ 50 voxels) is thinned to about that many, every stride-th plane
// of the lattice X + 3Y + 7Z (volume voxel indices; test: d = 60, σ × √2 as expected, error 0.003 voxel).
// Its overlap counts the voxel centres inside the fitted ball shrunk by σ_e²/r; "failed" when it lies below
// overlap_failed × the overlap a perfect fit would have under the noise (SphereFit::expected_overlap), or when no
// voxel centre lies inside.
//
// Conventions: positions (x, y, z) in voxels of the whole volume (voxel [i, j, k] of a crop at (k + lo.x,
// j + lo.y, i + lo.z)); geometry in mm through the spacing (anisotropic allowed; σ_e uses the mean spacing).
// Rotation columns = body axes in the lab frame. foreign: uint8, the grey crop's shape, non-zero = ignore; an
// empty view (data() == nullptr) = none. Memory: 44 bytes per band sample and 20 per interior sample (about 1 to
// 3 MB for a paper-size α = 10 particle; the TemplateModel is built once per shape and shared read-only by
// threads); no copy of the image. Single-threaded per call (the pipeline runs particles in parallel).
#pragma once
#include <Eigen/Dense>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "ct/contacts.hpp"
#include "ct/particle.hpp"
#include "ct/pose.hpp"
#include "ct/volume.hpp"

namespace ct {

// The model edge width σ_e (voxels) of a scanner blur σ: √(σ² + 1/12), the blur plus the unit voxel's partial volume
// (the template, the sphere fit, the arm cylinders and the pipeline's halos all use it).
inline double edge_sigma_vox(double psf_sigma_vox) { return std::sqrt(psf_sigma_vox * psf_sigma_vox + 1.0 / 12.0); }

struct MatchOptions {
  double psf_sigma_vox = 1.0;        // scanner blur (Gaussian σ, voxels); the edge model uses σ_e² = σ² + 1/12
  double band_sigmas = 3.0;          // band half-width in model widths σ_k
  double surface_spacing_vox = 0.0;  // sample spacing on the surface at the finest level; ≤ 0: max(1, d_vox / 6)
  int radial_samples = 6;            // sample offsets across the band
  int levels = 2;                    // coarse-to-fine levels (1 = the fine level only)
  double coarse_factor = 3.0;        // σ_{k+1} / σ_k
  int max_iterations = 30;           // per level
  double tol_centre_vox = 2e-3;      // convergence: step below this (voxels) ...
  double tol_angle_deg = 2e-3;       // ... and below this (degrees)
  bool robust = true;                // Tukey biweight on the residuals
  int refine_iterations = 5;         // final voxel-domain Gauss–Newton steps (0 skips)
  std::size_t refine_max_voxels = 50000;  // band voxels used by that stage (every k-th beyond; a sphere's fit too)
  double overlap_spacing_vox = 0.0;       // interior sample spacing for the overlap; ≤ 0: max(1, d_vox / 12)
  double overlap_bent = 0.95;             // flag "bent" below this overlap (paper: bending)
  double overlap_failed = 0.87;           // flag "failed" below this overlap (paper: failure)
  // fit_sphere: the scan's noise σ (grey) its expected overlap assumes; 0: the fit's own residual rms (which also
  // holds its misfit: more lenient the worse the fit — the pipeline gives the measured air σ)
  double noise_sigma = 0;
  void validate() const;                  // ParameterError naming the option
};

// One template sample (body frame, mm).
struct TemplateSample {
  float p[3];  // position
  float f;     // model profile value Φ(−sd/σ_k) ∈ (0, 1)
  float g[6];  // ∇f (1/mm) and p × ∇f: the Jacobian row per unit contrast
  float w;     // volume element (mm³)
};
struct InteriorSample {
  float p[3];  // position (body mm)
  float w;     // volume element (mm³)
  float f;     // the model's occupancy there, Φ(−(dist − r + σ_e²/(2r))/σ_e) (the expected overlap's grey)
};
struct TemplateLevel {
  double sigma_mm = 0;  // model edge width σ_k
  std::vector<TemplateSample> band;
};
// The template of one shape at one spacing: the band samples per level (coarse first) and the interior samples.
struct TemplateModel {
  StarShape shape;
  Spacing spacing;
  MatchOptions options;
  std::vector<TemplateLevel> levels;     // levels[0] coarsest, back() = fine
  std::vector<InteriorSample> interior;  // interior samples (body mm) for the overlap
  double reach_mm = 0;                   // bounding radius + band: samples lie within this of the centre
};
// Throws ParameterError for a sphere (use fit_sphere), bad options or a non-positive spacing.
TemplateModel build_template(const StarShape& shape, const Spacing& spacing, const MatchOptions& opt = {});

struct MatchResult {
  Pose pose;
  // The voxel-domain refinement's covariance at its last step (Huber's M-estimator formula for the biweight, white
  // noise, the levels marginalised; test_template_match: within 10 % of the spread over noise seeds); unmeasured
  // without that stage (refine_iterations = 0, or too few voxels).
  PoseCovariance pose_cov = unmeasured_pose_covariance();
  double overlap = 0;           // fraction of the template volume above threshold (see above)
  // the overlap a perfect fit would have under the noise (as SphereFit::expected_overlap): "failed" and "bent" are
  // judged on overlap / expected_overlap
  double expected_overlap = 1;
  double background_level = 0;  // fitted b
  double particle_level = 0;    // fitted b + Δ
  double rms_residual = 0;      // weighted RMS of e at the end (grey units)
  int evaluations = 0;          // image evaluations of the band (all levels)
  int iterations = 0;           // Gauss–Newton steps (all levels)
  bool converged = false;       // the fine level met the tolerances
  std::string flags;            // see above
};

// Refines `init` against the grey crop (whose voxel [0,0,0] is volume voxel crop_lo). `threshold`: foreground =
// grey > threshold, for the overlap only and only when the levels could not be fitted (see Overlap above).
// init.R is first replaced by its nearest rotation. The model's spacing is used (not the crop's). ParameterError
// when `foreign` is given with another shape than the grey crop, or when the initial pose is not finite.
MatchResult match_template(VolumeView<const std::uint16_t> grey_crop, Offset crop_lo, MaskView foreign,
                           double threshold, const TemplateModel& model, const Pose& init);
// Convenience: builds the template for this call (prefer building it once per scan); build_template's errors.
MatchResult match_template(VolumeView<const std::uint16_t> grey_crop, Offset crop_lo, MaskView foreign,
                           double threshold, const StarShape& shape, const Spacing& spacing, const Pose& init,
                           const MatchOptions& opt = {});

struct SphereFit {
  Eigen::Vector3d centre_vox = Eigen::Vector3d::Zero();
  double radius_mm = 0;
  double radius_vox = 0;  // radius_mm / mean spacing
  // The last Gauss–Newton step's covariance (as MatchResult::pose_cov; the levels marginalised): the centre's (voxels²) and the
  // radius' variance (voxels²); NaN when not measured.
  Eigen::Matrix3d centre_cov_vox = Eigen::Matrix3d::Constant(std::numeric_limits<double>::quiet_NaN());
  double radius_var_vox2 = std::numeric_limits<double>::quiet_NaN();
  Eigen::Vector3d centre_radius_cov_vox2 = Eigen::Vector3d::Zero();  // Cov(centre, radius), voxels²
  double overlap = 0;     // as for the template: fraction of the fitted ball above threshold
  // The overlap a perfect fit would have under the noise (Σ Φ((m − t)/σ_n) / n over the same voxels, m the model's
  // grey, σ_n = MatchOptions::noise_sigma or the fit's residual rms): "failed" when overlap < overlap_failed ×
  // expected_overlap (1 without noise for a threshold below the mid level; at a CNR of 2–3 ≈ 0.9, where the plain
  // overlap test failed correctly fitted spheres).
  double expected_overlap = 1;
  double background_level = 0, particle_level = 0, rms_residual = 0;
  int iterations = 0;
  bool converged = false;
  std::string flags;
};
// Fits centre and radius of a sphere; `shape` gives the nominal diameter (start radius and the band).
// ParameterError for bad options, a spacing not positive and finite, a `foreign` of another shape, or an initial
// centre that is not finite.
SphereFit fit_sphere(VolumeView<const std::uint16_t> grey_crop, Offset crop_lo, MaskView foreign, double threshold,
                     const StarShape& shape, const Spacing& spacing, const Eigen::Vector3d& init_centre_vox,
                     const MatchOptions& opt = {});

// What surrounds a sphere in its second fit: the neighbours' balls (centre_vox, radius_vox; nothing else of them is
// used) and the container — the tube's wall (inner and outer cylinder) and the floor's half-space below z_vox — each
// a blurred occupancy at its own grey level (the tube's wall_level, the floor's median_level: a container lighter or
// denser than the particles). Null pointers: no tube, no floor.
struct SphereSurroundings {
  std::span<const ContactBody> neighbours;
  const TubeFit* tube = nullptr;
  double wall_level = 0;
  const FloorFit* floor = nullptr;
  double floor_level = 0;
};
// The second pass of a sphere (as refine_pose_with_neighbours for the hexapods): centre, radius and levels refined
// from `first` with the surroundings in the model instead of masked,
//   I = b (1 − f_c) + Σ_c level_c f_c + Δ · min(1, f + Σ_j f_j),   f = Φ(−(|x − c| − r + σ_e²/r)/σ_e)
// (f_j the neighbours' balls, f_c the wall's Φ((ρ − r_in)/σ_e) − Φ((ρ − r_out)/σ_e) and the floor's
// Φ((z_floor − z)/σ_e); exact for disjoint bodies up to the curvature term). A first pass with the neighbours masked
// leaves their halo — 2–3 voxels of blur beyond the mask — in a sphere's band and pulls the centre towards them
// (a gravity packing: down), and the floor's mask takes the band's lower half and couples z with r. `foreign`:
// what must still be left out (e.g. a neighbour whose fit failed). Returns `first` unchanged when the refinement
// fails; overlap and flags are the first pass's. ParameterError for bad options or spacing, a `foreign` of another
// shape, iterations < 0, or a first fit without a finite centre, a positive radius and Δ > 0.
SphereFit refine_sphere_with_neighbours(VolumeView<const std::uint16_t> grey_crop, Offset crop_lo, MaskView foreign,
                                        const Spacing& spacing, const SphereFit& first,
                                        const SphereSurroundings& surroundings, const MatchOptions& opt = {},
                                        int iterations = 8);

// A star particle's own size: its arm diameter d and span L (mm) as fitted with its pose, their covariance (mm²; order
// d, L). Unfitted: the shape the fit was given, covariance NaN.
struct StarSize {
  double d_mm = std::numeric_limits<double>::quiet_NaN();
  double L_mm = std::numeric_limits<double>::quiet_NaN();
  Eigen::Matrix2d cov_mm2 = Eigen::Matrix2d::Constant(std::numeric_limits<double>::quiet_NaN());
  bool fitted = false;
};

// The voxel-domain refinement of a matched pose (the last stage of match_template) with the neighbours in the model:
// their blurred occupancies added (I = b + Δ · min(1, f + Σ_j Φ(−sd_j/σ_e)), sd_j of body j's straight capsules at
// its pose, ct::body_from_pose; exact for disjoint bodies), and the edge profile's first-order curvature term
// (sd + σ_e²/(2r) on an arm's side, + σ_e²/r on a cap: a blurred convex surface's half level lies that far inside).
// For the second pass of the pipeline, once every particle has a pose: the neighbours then need not be masked (a
// touching neighbour's halo is explained instead of pulling the fit). `iterations` Gauss–Newton steps on the pose
// and the two levels, stopping at the model's tolerances.
//
// The particle's own size. `own_shape` (null: the template's): the particle at another d and L than the template's
// (same arms; the band's voxels carried to it). `fit_size`: its radius r = d/2 and cap-centre distance h = (L − d)/2
// are fitted with the pose (10 parameters; on a side ∂(−sd)/∂r = 1 + σ_e²/(2r²), on a cap 1 + σ_e²/r² and
// ∂(−sd)/∂h = n·e_a) on the band's voxels near one arm axis only (the creases where two axes meet are left out: there
// the min-of-sd model misses the blurred union's extra mass, which fitted d 0.12 voxel large at d = 10), the band
// chosen again at the fitted size when it moved by more than a quarter of the band; the result's `size` holds them
// with their covariance (Huber's formula as the pose's). A size step is shortened to a
// quarter of the band; one leaving 0.3–3 × the template's r ends the fit at the last size. Polydisperse
// hexapods (±25 % in d and L): the contacts' model gap needs each particle's size to a few hundredths of a voxel
// (test_template_match: d within 0.05 voxel, L within 0.15, at 10 % noise).
// ParameterError for a non-finite pose, iterations < 0, max_voxels in 1..999, or an own shape that is no star of the
// template's arms.
struct PoseRefinement {
  Pose pose;
  PoseCovariance pose_cov = unmeasured_pose_covariance();  // as MatchResult::pose_cov
  double background_level = 0, particle_level = 0;
  int iterations = 0;
  bool converged = false;
  StarSize size;  // the size the fit used (fitted with fit_size, and then its covariance)
  // fit_size: the overlap at the fitted size and pose (as MatchResult's, at the mid level b + Δ/2, the expected one
  // under the fit's residual rms; the template's interior carried to the size), NaN otherwise
  double overlap = std::numeric_limits<double>::quiet_NaN();
  double expected_overlap = std::numeric_limits<double>::quiet_NaN();
};
struct RefineOptions {
  int iterations = 8;                    // Gauss–Newton steps at most
  const StarShape* own_shape = nullptr;  // the particle's own size to start from (null: the template's)
  bool fit_size = false;                 // fit d and L with the pose
  std::size_t max_voxels = 0;            // band voxels used (every k-th beyond); 0: MatchOptions::refine_max_voxels
};
PoseRefinement refine_pose_with_neighbours(VolumeView<const std::uint16_t> grey_crop, Offset crop_lo, MaskView foreign,
                                          const TemplateModel& model, const Pose& pose, double background,
                                          double particle, std::span<const ContactBody> neighbours,
                                          const RefineOptions& options = {});

}  // namespace ct
