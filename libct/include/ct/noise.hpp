// The scan's noise, measured from the scan: the air's level and standard deviation, the level of the material
// above it, the contrast-to-noise ratio, and the noise's spatial correlation — for the run report, for the
// decision to denoise before thresholding, and to refuse a scan that holds nothing but noise.
//
// estimate_noise (from the full integer histogram and its Otsu threshold t, one pass already made):
//   0. A spike at 0 or at the top of the 8- or 16-bit range (zero padding outside the reconstruction circle, air
//      clipped at 0, saturation) is left out: over 1 % of the voxels and 20 × the mean of the next 16 values.
//   1. Air level m0: the mode of the values ≤ t on the histogram averaged over w = max(1, (max − min) / 1024) values,
//      again over max(w, σ/2), then the median of the voxels within ±1.5σ of it, three times.
//   2. Air σ from the air peak's LOW side only (particles, container and partial volume lie above the air): for a
//      Gaussian the mass below m0 − σ is 0.3174 of the mass below the mode, so σ = m0 − that quantile of the voxels
//      in [m0 − 6σ', m0] (σ' the previous estimate), each value spread over [v − ½, v + ½] and m0's own value counted
//      half (8-bit data: σ of a few grey values). The air count A = twice the mass below the mode.
//   3. The material above the air: the histogram minus the air's Gaussian (A, m0, σ), clipped at 0, above m0. There
//      is some (`material_found`) when its mass beyond m0 + 4σ exceeds three times the air's own tail there and 50
//      voxels (`excess_fraction` = that mass / all voxels). `material_level`: its mode above both t and m0 + 1.5σ
//      (over a window of max(w, σ) values: partial-volume voxels spread below the material's level) — the
//      particles; a container lighter than them can lie above t and outnumber them (a bulky floor), and its level
//      is then taken. `material_high_level`: the 0.9 quantile of the excess above m0 + 1.5σ, the brightest material.
//   4. CNR = (material_level − m0) / σ, cnr_high likewise from material_high_level; +∞ when σ = 0 (noise-free
//      data), 0 without material (pure noise, an empty or constant scan).
// measure_noise_correlation (reads `sample_slices` slices evenly spaced): over the voxels of air regions — the
// slice smoothed by a binomial 5×5 kernel below m0 + 2σ at the pair and at its 10 neighbours — the correlation coefficient ρ1
// of horizontally adjacent voxels (x and x + 1). For white noise ρ1 = 0; for white noise filtered by a Gaussian of
// σ_c voxels ρ1 = exp(−1 / (4 σ_c²)), so correlation_sigma_vox = √(−1 / (4 ln ρ1)) (0 when ρ1 ≤ 0).
//
// Conventions: grey values as the file holds them (8- or 16-bit); lengths in voxels. Cost: O(bins) for the
// histogram part; the correlation reads sample_slices slices (2 bytes/voxel of a slice, plus 4 for the smoothing).
#pragma once
#include <cstdint>

#include "ct/io/reader.hpp"
#include "ct/threshold.hpp"

namespace ct {

struct NoiseEstimate {
  double air_level = 0;          // m0
  double air_sigma = 0;          // σ of the air's grey
  double material_level = 0;     // mode of what lies above the air's Gaussian (particles, or a container)
  double material_high_level = 0;  // the 0.9 quantile of it: the brightest material
  double excess_fraction = 0;    // its mass beyond m0 + 4σ, as a fraction of all voxels
  bool material_found = false;   // that mass exceeds 3 × the air's own tail there and 50 voxels
  double cnr = 0;                // (material_level − m0) / σ; +inf when σ = 0 and there is material
  double cnr_high = 0;           // (material_high_level − m0) / σ
  double lag1_correlation = 0;   // ρ1 of adjacent air voxels (measure_noise_correlation; 0 until measured)
  double correlation_sigma_vox = 0;  // the Gaussian correlation length that gives ρ1
  std::int64_t air_pairs = 0;    // voxel pairs ρ1 was measured on
  bool material() const { return material_found; }
};

NoiseEstimate estimate_noise(const Histogram& h, std::int64_t otsu_threshold);
// Adds ρ1 and the correlation length to `e` (its air level and σ set by estimate_noise).
void measure_noise_correlation(io::SlabReader& reader, NoiseEstimate& e, index_t sample_slices = 8);

// How much correlated noise inflates the variance of a least-squares fit of blurred edges over what its white-noise
// formula σ̂² (JᵀJ)⁻¹ says (the template and sphere fits' covariances). Noise of correlation ρ(r) = exp(−r²/(4σ_c²))
// (measure_noise_correlation's model) and a fit whose Jacobian is the edge profile's derivative, a Gaussian of
// σ_e across the surface and smooth along it: Var_true / Var_white = Σ_{i,j} J_i J_j ρ(i − j) / Σ_i J_i², which is
//   L(σ_c)² · max(1, L(σ_c) · σ_e / √(σ_e² + σ_c²)),   L(σ_c) = Σ_{n ∈ ℤ} exp(−n²/(4σ_c²))
// (the two directions along the surface: the lattice sum of ρ; across it: the Gaussian overlap, its continuum form).
// 1 for white noise (σ_c = 0). σ_c = 0.5, σ_e = 1.04: 5.0; σ_c = 1: 32 (test_noise: within 6 % of the lattice double
// sum). On the validation matrix's correlated-noise tuning scenes (bench/validation/gap_calibration.py) the contact
// gaps' median |error / σ| went from 3.3, 8.7 and 4.0 without it (and with a ≈ 10 % smaller weights-fixed covariance)
// to 0.51, 1.45 and 0.57 with it and contacts.hpp's surface term (a Gaussian's: 0.674).
// Limit: a fit that keeps only every k-th of its voxels (the template refinement beyond refine_max_voxels, a
// paper-size α = 10 hexapod) has fewer correlated neighbours in it, and the factor then overstates its variance.
double correlated_noise_variance_factor(double correlation_sigma_vox, double edge_sigma_vox);

}  // namespace ct
