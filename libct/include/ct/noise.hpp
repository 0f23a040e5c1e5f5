// The scan's noise, measured from the scan: the air's level and standard deviation, the level of the material
// above it, the contrast-to-noise ratio, and the noise's spatial correlation — for the run report, for the
// decision to denoise before thresholding, and to refuse a scan that holds nothing but noise.
//
// estimate_noise (from the full integer histogram and its Otsu threshold t, one pass already made):
//   1. Air level m0: the mode of the classes v ≤ t, on the histogram averaged over a window of
//      w = max(1, (max − min) / 1024) bins, then again over a window of max(w, σ/2) with σ from step 2 (16-bit
//      counts are sparse: a narrow window's argmax wanders), then the median of the voxels within ±1.5σ of it,
//      three times (converging on the air peak's centre).
//   2. Air σ from the air peak's LOW side only (particles, container and partial volume lie above the air): for a
//      Gaussian, the mass below m0 − σ is 0.1587 of the whole, i.e. 0.3174 of the mass below the mode, so
//      σ = m0 − the 0.3174 quantile of the voxels ≤ m0. The air count A = 2 × the voxels ≤ m0.
//   3. The material above the air: the histogram minus the air's Gaussian (A, m0, σ), clipped at 0, above m0.
//      Its mass beyond m0 + 4σ (where the air's own tail is 3·10⁻⁵ of it, so that a few % error in σ leaves little)
//      says whether there is any: `excess_fraction` = that mass / all voxels (under kNoMaterialFraction: pure
//      noise). Its mode above both t and m0 + 1.5σ (over a window of max(w, σ) values: the partial-volume voxels
//      spread below the material's level) = `material_level`: the particles — a container lighter than them lies
//      below t (it would otherwise be taken for the material wherever it outnumbers them: the floor slab), a denser
//      one above t only where it outnumbers them in voxels (then its level is taken).
//   4. CNR = (material_level − m0) / σ; +∞ when σ = 0 (noise-free data), 0 when there is no excess
//      (excess_fraction < kNoMaterialFraction: pure noise, an empty or constant scan).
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

inline constexpr double kNoMaterialFraction = 1e-3;  // excess beyond 4σ below this: nothing but noise

struct NoiseEstimate {
  double air_level = 0;          // m0
  double air_sigma = 0;          // σ of the air's grey
  double material_level = 0;     // mode of what lies above the air's Gaussian (particles, or a container)
  double excess_fraction = 0;    // its mass beyond m0 + 4σ, as a fraction of all voxels
  double cnr = 0;                // (material_level − m0) / σ; +inf when σ = 0 and there is material
  double lag1_correlation = 0;   // ρ1 of adjacent air voxels (measure_noise_correlation; 0 until measured)
  double correlation_sigma_vox = 0;  // the Gaussian correlation length that gives ρ1
  std::int64_t air_pairs = 0;    // voxel pairs ρ1 was measured on
  bool material() const { return excess_fraction >= kNoMaterialFraction; }
};

NoiseEstimate estimate_noise(const Histogram& h, std::int64_t otsu_threshold);
// Adds ρ1 and the correlation length to `e` (its air level and σ set by estimate_noise).
void measure_noise_correlation(io::SlabReader& reader, NoiseEstimate& e, index_t sample_slices = 8);

}  // namespace ct
