// The scan's edge width, measured on its fitted particles: the blur every fit assumes (MatchOptions::psf_sigma_vox),
// read off the scan instead of taken on trust.
//
// Model. Each of a particle's caps (a sphere: its ball) is a profile group g, and across its surface, away from the
// rim, the other arms, the neighbours and the container, the grey is
//   I = b_g + Δ_g · P(ρ; r + δ_g, σ_e),
//   P = Φ(u) + Φ(v) − 1 − (σ_e/ρ)(φ(u) − φ(v)),  u = (R − ρ)/σ_e, v = (R + ρ)/σ_e,
// the exact Gaussian-blurred ball of radius R = r + δ_g at distance ρ from its centre (the ball's indicator
// convolved with the isotropic Gaussian), b_g and Δ_g the group's levels, δ_g its radius offset (an error of the
// fitted radius or tip along the surface normal), σ_e one edge width for the whole scan. A group with
// ball_radius_vox = 0 is a plane edge, P = Φ(−(s − δ)/σ_e). A plane edge imaged by a Gaussian PSF of σ through unit
// voxels has the profile Φ with σ_e² = σ² + 1/12 (the unit box projects on any normal with variance 1/12), so
// psf_sigma_from_edge inverts edge_sigma_vox (template_match.hpp); a PSF of another shape is measured as the Gaussian
// of its edge's width. The arms' sides are not used: their blurred profile is the disc's (a Marcum Q function), and
// the plane edge fitted to it reads σ high by 1.8 / 5.2 / 11.9 % at r = 4 voxels and σ = 1 / 1.5 / 2 (0.7 / 1.8 /
// 3.8 % at r = 6); the ball fitted to a cap is exact, and a particle has six. Measured on particles rendered alone at
// their true poses (test_edge_profile, PSF σ 0.7–2): spheres d = 12 and hexapods α = 3.3, d = 10 within 0.2–0.8 %
// (+0.7 % at σ = 2); α = 10, d = 8 1.6–2.7 % low (the unit voxel's box is not Gaussian on so small a ball).
//
// Selection (edge_samples). A voxel is a sample of the cap at the end of arm segment a (ContactBody's, from the
// centre to the cap's centre) when its distance ρ from the cap's centre gives |ρ − r| ≤ band_vox (and ρ − r ≥
// −inside_fraction · r), when it lies beyond the cap's plane with the rim — where the side's solid goes on behind
// the cap — at least `margin` away, and when every other solid — the particle's other arms and every neighbour's
// arms — lies at least `margin` away (margin = margin_sigmas · σ_e + 1: beyond the blur's reach, for a voxel inside
// the cap as for one outside); voxels non-zero in `foreign` (the container, a neighbour whose fit failed) are left out. The voxels
// are visited row by row inside each ball of radius r + band_vox, on the lattice x + 3y + 7z ≡ 0 (mod m) whose m
// keeps about 4 × max_samples of the balls' shells, then every k-th (more than max_samples: k = ⌈n / max_samples⌉).
//
// Fit (fit_edge_width). Levenberg–Marquardt on (σ_e; b_g, Δ_g, δ_g for every group) over all samples at once, the
// per-group 3 × 3 blocks eliminated by their Schur complement (the block-arrowhead normal equations of bundle
// adjustment: Triggs et al., "Bundle adjustment — a modern synthesis", 2000, sec. 6.1), Tukey's biweight per
// group (c = 4.685 × 1.4826 × the median |residual|: a bent arm's or a misfitted particle's samples drop out), each
// group's residuals in its own noise σ, the levels started by linear least squares, a step kept only when it lowers
// Σ Tukey ρ, σ_e's at most a factor 1.5; converged when the undamped step in σ_e is below tol_vox. sd: the Schur complement's
// inverse by Huber's M-estimator formula (robust_fit.hpp) — white noise; the caller scales it for correlated noise.
// Groups with fewer than min_samples samples, or whose levels leave no contrast (Δ_g ≤ 0), are left out.
// Deterministic: samples in crop order, groups in the order given, per-group sums in parallel (OpenMP) added in
// group order.
//
// Conventions: positions (x, y, z) in voxels of the whole volume; voxel [i, j, k] of a crop at (k + lo.x,
// j + lo.y, i + lo.z). Memory: 8 bytes per sample.
#pragma once
#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "ct/contacts.hpp"
#include "ct/volume.hpp"

namespace ct {

// The PSF σ whose edge width is sigma_e (voxels): √(σ_e² − 1/12), 0 below the unit voxel's own width.
double psf_sigma_from_edge(double edge_sigma_vox);

// The model profile P at signed distance s_vox from a group's surface and its derivatives in the offset δ
// (shift_vox) and in σ_e: the blurred ball of radius ball_radius_vox + δ (ball_radius_vox > 0), else the plane edge.
struct EdgeProfileValue {
  double F, dF_dshift, dF_dsigma;
};
EdgeProfileValue edge_profile_value(double s_vox, double shift_vox, double edge_sigma_vox, double ball_radius_vox);

struct EdgeSampleOptions {
  double band_vox = 4.5;          // |s| ≤ band: the samples' half-width across the surface
  double inside_fraction = 0.8;   // and s ≥ −inside_fraction · r
  double edge_sigma_vox = 1.04;   // the edge width assumed (σ_e of the fits' PSF σ): sets the margin
  double margin_sigmas = 3.0;     // margin = margin_sigmas · edge_sigma_vox + 1 voxel
  std::size_t max_samples = 6000;  // per particle; more are thinned by a stride
  void validate() const;           // ParameterError naming the option
};

// One profile group: its samples and its model.
struct EdgeSamples {
  std::vector<float> s_vox;    // signed distance from the fitted surface
  std::vector<float> grey;
  double ball_radius_vox = 0;  // > 0: the blurred ball of this radius (caps, spheres); 0: a plane edge
  std::int64_t particle = 0;   // the body's id
};

// The profile groups of `body` in a grey crop (volume voxel crop_lo at its [0, 0, 0]): one per cap with samples (a
// sphere: its ball). `foreign`: the crop's shape, non-zero = leave out, or empty
// (data() == nullptr). Bodies with no arm or a radius ≤ 0 give none. ParameterError for bad options or a `foreign` of
// another shape.
std::vector<EdgeSamples> edge_samples(VolumeView<const std::uint16_t> grey_crop, Offset crop_lo, MaskView foreign,
                         const ContactBody& body, std::span<const ContactBody> neighbours,
                         const EdgeSampleOptions& opt = {});

struct EdgeWidthOptions {
  double start_edge_sigma_vox = 1.04;  // σ_e to start from (the fits' assumption)
  std::size_t min_samples = 50;        // per group (a cap, a sphere)
  int max_iterations = 30;
  double tol_vox = 1e-4;               // converged when a step changes σ_e by less
  void validate() const;               // ParameterError naming the option
};

struct EdgeWidthFit {
  double edge_sigma_vox = std::numeric_limits<double>::quiet_NaN();     // σ_e
  double edge_sigma_sd_vox = std::numeric_limits<double>::quiet_NaN();  // its standard deviation (white noise)
  double psf_sigma_vox = std::numeric_limits<double>::quiet_NaN();      // psf_sigma_from_edge(σ_e)
  double psf_sigma_sd_vox = std::numeric_limits<double>::quiet_NaN();   // its standard deviation (σ_e / σ · sd)
  double median_shift_vox = std::numeric_limits<double>::quiet_NaN();   // the groups' δ_g, median
  std::size_t profiles = 0;  // profile groups in the fit
  std::size_t particles = 0; // the particles they belong to (distinct EdgeSamples::particle)
  std::size_t samples = 0;   // their samples
  int iterations = 0;
  bool converged = false;
  bool measured() const { return profiles > 0 && edge_sigma_vox == edge_sigma_vox; }
};

// The scan's σ_e from the profile groups (see the header comment); not measured (profiles = 0, NaN) when no group
// has min_samples samples with contrast. ParameterError for bad options.
EdgeWidthFit fit_edge_width(std::span<const EdgeSamples> groups, const EdgeWidthOptions& opt = {});

}  // namespace ct
