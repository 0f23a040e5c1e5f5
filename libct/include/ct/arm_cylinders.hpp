// Arm directions and bend angles of a star particle by fitting each arm's blurred cylinder to the grey image
// (issue 4, point 6: the accurate alternative to line fits through measured points, for thin, short or touching
// arms).
//
// Why. A line through the centroids of an arm's cross-sections (ct::fit_arms on grey, core or skeleton points) is
// biased as soon as part of a cross-section is missing: a neighbour masked out at a contact, the tube wall cut
// away, the arm's own junction. At d = 10 voxels in a packing that bias is several degrees. A model of the image,
// fitted by least squares to the voxels that are left, is not biased by leaving voxels out: masking only costs
// precision.
//
// Model (the template matcher's edge, ct/template_match.hpp, with each arm's centreline free):
//     I(x) ≈ b + Δ · min(1, Φ(−sd_own(x)/σ_e) + Σ_j Φ(−sd_j(x)/σ_e)),
//     sd_own(x) = min( sd_a(x), min_{b≠a} sd_b(x) ),   sd_a(x) = |x − c − s u_a − ½ (s − s₀)₊² k_a| − r + c₁,
// arm a's centreline straight from the centre c up to s₀, then a parabola (s = clamp((x − c)·u_a, 0, h), h = L/2 −
// d/2 the cap centre; u_a unit, k_a ⟂ u_a its curvature: the small-angle form of a circular arc, s₀ ∈ [0,
// max_bend_start · h] where the bend starts), r = d/2, a round cap beyond h;
// c₁ = σ_e²/(2r) on the side and 2·that on the cap — the first-order curvature term of a blurred convex surface
// (its half level lies that far inside), without which the planar profile's error at d = 10 tilts arms by tenths of
// a degree; Φ the normal CDF, σ_e² = σ_psf² + 1/12 voxel² (blur plus partial volume); b, Δ the levels. The
// particle's own arms overlap (the union: the min of their sd); the neighbours j (`neighbours`: straight capsule
// bodies at their poses, each the min over its arms) are separate bodies, so their blurred occupancies ADD (exact for
// disjoint bodies; the min of the sd would miss the crease where two touching bodies' halos overlap). While arm a is
// fitted the other arms and the neighbours are held; the arms are swept `sweeps` times, and after each sweep the
// common centre c is refined with the arms held (3 parameters over all arms' voxels; BendResult::centre_vox).
//
// Voxels of arm a: t = (x − c) · u⁰_a ≥ fit_from (the truth's d/2; the junction inside it is other arms' too),
// the arm a by fit_arms' assignment rule (largest projection), within band_sigmas · σ_e + 1 voxel of the pose's
// capsule surface (side and cap), not `foreign` (e.g. the tube wall; non-zero = leave out), inside the crop.
// Every k-th of them is kept, k = ⌊the band shell's voxel count / max_voxels_per_arm⌋, so that about
// max_voxels_per_arm remain (at most twice that; deterministic, raster order).
//
// Fit, per arm: Gauss–Newton on (α, β, k₁, k₂, s₀, b, Δ) — u turned by (α, β) about c, k moved by (k₁, k₂), in the
// basis e₁, e₂ ⟂ u re-based each step (u ← normalize(u + α e₁ + β e₂), k ← k + k₁ e₁ + k₂ e₂, then k ⟂ u); with
// ℓ = (s − s₀)₊ the bent length:
//     ∂ρ/∂α = −s (n·e₁) − ℓ (x·e₁)(n·k) on the side, −h (n·e₁) on the cap,   ∂ρ/∂k₁ = −½ ℓ² (n·e₁),   ∂ρ/∂s₀ = ℓ (n·k),
// n the unit vector from the centreline to x; ∂I/∂ρ = −Δ φ(z)/σ_e (0 where the occupancy saturates at 1);
// ∂I/∂b = 1, ∂I/∂Δ = the occupancy. Robust weights: Tukey biweight, c = 4.685 × max(1.4826 × median |e|, 5 % of
// Δ) (the floor: on nearly noise-free data the MAD of the model's own tiny errors makes the weights lopsided —
// measured 1.3° median error noise-free without it, 0.005° with). Steps turning by more than 5° (or moving s₀ by
// more than h/4) are halved (at most 4 times). Straight or curved: the straight model (k ≡ 0) is fitted first; the score statistic of the
// curvature at its solution (gᵀ H⁻¹ g / σ̂² with the full normal equations) decides whether the curved model is
// fitted too, and the curvature is kept only when the curved fit's Wald statistic kᵀ C_k⁻¹ k ≥ curvature_chi2 (χ²₂
// at 1 % by default; 0: always curved, +inf: never). A curved arm is fitted from s₀ = 0 (the straight part held),
// then once more with s₀ free where the fit range is at least bend_start_min_range_d diameters long, and s₀ is kept
// when its Wald statistic s₀²/C_s₀s₀ ≥ bend_start_chi2 (χ²₁ at 1 %): on short arms s₀ and k nearly trade off and a
// free s₀ costs more than the parabola-from-the-centre's bias; on long ones the bias dominates. At α = 3.3, d = 10, 10 % noise a free curvature costs a factor
// 2.5 in precision (0.34° against 0.136° median on straight arms), and a bend too small to detect is below that
// noise anyway; straight first also halves the time (most arms stop there). An arm ending more than max_turn_deg
// from its pose direction, or with fewer than min_voxels voxels, is not fitted (its direction the pose's, flag
// "arm<a>_unfitted", its bends' σ = kUnmeasuredSigmaDeg).
//
// Rigid roots (rigid_roots, opt-in): each arm leaves the centre along the body's axis, u_a = Q e_a, Q the pose's
// rotation refined with the centre after each sweep (∂I/∂ω = Δ φ(z)/σ · (x × n), the model at Q⁻¹(x − δ), 4 steps):
// (α, β) are held, s₀ is freed on every curved arm (and kept by the same Wald test), and only the bend (k, s₀) and
// the levels are the arm's; the bends' σ then counts k (also on a straight arm: the curvature it could have) and a
// kept s₀, not the roots (a common rotation leaves the bend angles alone). With fit_centre = false the rotation is
// not refined either: the roots stay at the pose's. The
// renderer's and a clamped cantilever's model (it cannot tell a root that leaves the centre off-axis, a moulding
// defect, from a bend), and the one the bend's Cramér–Rao bound assumes: from the true pose it removes the trade-off
// of each arm's root direction against its curvature and s₀. Not the default: from a pose that is off, the rotation
// and the bends trade off instead (sweeps of one then the other do not separate them), and a bent particle's pose
// from the template match is off by tenths of a degree.
//
// Bends: the arm's line is the truth's (synth/truth.hpp): the outward TLS line of the fitted centreline over
// [fit_from, fit_to] (33 points), θ_ab = asin(u_a · u_b) for the kHexapodArmPairs (arms.hpp). Uncertainty: C =
// σ̂² (JᵀWJ)⁻¹, σ̂² = Σ w e² / (Σ w − 7); σ_u² = the mean over the two axes ⟂ the line of D C Dᵀ, D the line
// direction's derivatives (central differences) in the fitted parameters (α, β unless rigid roots; k₁, k₂ if
// curved or rigid; s₀ if freed); the bends' σ as in fit_arms (measured: |error|/σ has median 0.5–0.9, a half-normal's is 0.67). ArmFit::rms_vox here is the robust
// residual RMS over the contrast (a fraction of Δ, not a distance); n_points = n_bins = the voxels used.
//
// Accuracy against the Cramér–Rao bound of the bend angles (bench_arm_cylinders: renders alone at the true pose,
// the bound with s₀ unknown; figures in bench/results/arm_cylinders.md, not here).
//
// Coordinates: voxels of the whole volume ((x, y, z) = (k + lo.x, j + lo.y, i + lo.z) of the crop), geometry in mm
// through the spacing. Cost: O(voxels used × iterations × arms × (arms + nearby neighbour arms)); 16 B per voxel
// used. Deterministic, serial, no hidden state.
#pragma once
#include <Eigen/Dense>
#include <cstdint>
#include <span>

#include "ct/arms.hpp"
#include "ct/contacts.hpp"
#include "ct/particle.hpp"
#include "ct/volume.hpp"

namespace ct {

struct CylinderFitOptions {
  double psf_sigma_vox = 1.0;             // scanner blur (Gaussian σ, voxels), as MatchOptions::psf_sigma_vox
  double band_sigmas = 3.0;               // voxels within this many σ_e (+ 1 voxel) of the pose's arm surface
  int max_iterations = 15;                // Gauss–Newton steps per arm and sweep
  int sweeps = 1;                         // passes over the six arms (more: the junction model uses the others'
                                          // fits; a second pass measured no better, bench/results/arm_cylinders.md)
  double tol_angle_deg = 1e-3;            // convergence
  std::size_t max_voxels_per_arm = 10000; // every k-th voxel beyond (paper scale: 0.009° max |θ|, 0.0035° at 30000)
  std::size_t min_voxels = 50;            // fewer: the arm is not fitted
  double max_turn_deg = 20.0;             // a fit farther than this from the pose direction is rejected
  double curvature_chi2 = 9.21;           // keep an arm's curvature when its Wald statistic kᵀC⁻¹k ≥ this (χ²₂, 1 %);
                                          // 0: always curved, +inf: always straight
  double bend_start_chi2 = 6.63;          // a curved arm's straight part s₀ freed and kept when its Wald
                                          // statistic s₀²/C ≥ this (χ²₁, 1 %); 0: always, +inf: s₀ = 0 (a
                                          // parabola from the centre)
  double max_bend_start = 0.75;           // s₀ ∈ [0, this × h]
  double bend_start_min_range_d = 1.0;    // free roots only: s₀ freed only where the fit range is ≥ this many
                                          // d long (on shorter arms it trades off with the root's direction:
                                          // α = 3.3 noise-free 0.17° against 0.12° held at 0)
  bool rigid_roots = false;               // each arm leaves the centre along the body's axis (the pose's, refined
                                          // with the centre after each sweep): only the bend (k, s₀) is the arm's
                                          // (see the header: not yet for poses that are off)
  bool robust = true;                     // Tukey biweight (scale floored at 5 % of the contrast)
  bool curvature_correction = true;       // the edge profile's first-order curvature term (see the header)
  bool fit_centre = true;                 // refine the common centre after each sweep (BendResult::centre_vox)
  void validate() const;                  // ParameterError naming the field
};

// `grey`: a crop around the particle (its offset places it in the volume); `foreign`: same shape and offset,
// non-zero = leave out, or empty (data() == nullptr) = none. `centre_vox`, `R`: the particle's pose. `background`,
// `particle`: the grey levels outside and inside (starting values; fitted per arm). `neighbours`: the particles
// around it as straight capsule bodies (ct::body_from_pose at their fitted poses, voxel coordinates): they join the
// model wherever they are nearer than this particle's arms — the halo of a touching neighbour left unmasked, or its
// whole body when it is not masked at all. `range`: the fit range options
// (fit_from / fit_to; the binning and trimming fields are unused). Throws ParameterError on bad options, shapes, a
// non-finite pose, a spacing not positive and finite, or levels that are not finite or equal.
BendResult fit_arm_cylinders(VolumeView<const std::uint16_t> grey, MaskView foreign, const Eigen::Vector3d& centre_vox,
                             const Eigen::Matrix3d& R, const StarShape& shape, const Spacing& spacing,
                             double background, double particle, const ArmOptions& range = {},
                             const CylinderFitOptions& options = {}, std::span<const ContactBody> neighbours = {});

// The rotation that carries the shape's arm directions closest to the fitted ones (Kabsch: R = argmin Σ_a |R e_a −
// u_a|² over the fitted arms, SVD of Σ u_a e_aᵀ with the determinant fixed to +1); `fallback` when fewer than two
// arms were fitted (or the result is not finite).
Eigen::Matrix3d rotation_from_arms(const BendResult& fit, const StarShape& shape, const Eigen::Matrix3d& fallback);

}  // namespace ct
