// Global and per-slice Otsu thresholds on the full integer histogram, and binarization.
//
// Otsu, N. (1979) "A threshold selection method from gray-level histograms", IEEE Trans. SMC 9(1):62–66.
//
// Conventions
//   * foreground is value > t (t itself is background), as in skimage.filters.threshold_otsu's "upper threshold".
//   * integer data (uint8, uint16): one bin per integer value, 65 536 bins for uint16, never rebinned. The search
//     runs over the occupied range [min, max], maximises the between-class variance
//         σ_B²(t) = w₁(t) w₂(t) (μ₁(t) − μ₂(t))²,  w₁ = #{v ≤ t}, w₂ = #{v > t}
//     and returns the FIRST maximiser — the same arithmetic, in the same order, as scikit-image 0.19's
//     threshold_otsu, so the value is identical to skimage's on the same data (tested against it).
//   * degenerate inputs never give NaN: a constant volume (or slice) returns its value (nothing is foreground);
//     two values a < b return a (the b voxels are foreground); an empty volume returns 0.
//   * per-slice mode (the paper binarizes each 2D slice with Otsu): a slice whose Otsu split is weak — its
//     effectiveness η = σ_B²(t)/σ_T² is below `min_effectiveness` (a unimodal Gaussian slice gives η ≈ 2/π ≈ 0.64,
//     a clearly bimodal one > 0.8) or which is constant — takes the global threshold instead, so slices of pure
//     background noise (above the packing, say) are not split into noise foreground. Set min_effectiveness = 0 to
//     get the raw per-slice Otsu values.
// Memory: one 65 536-bin int64 histogram per thread (0.5 MiB); one read of the data.
#pragma once
#include <array>
#include <cstdint>
#include <vector>

#include "ct/volume.hpp"

namespace ct {

// A full integer histogram: counts[v] = number of voxels of value v.
struct Histogram {
  std::vector<std::int64_t> counts;  // 256 bins (uint8) or 65 536 bins (uint16)
  std::int64_t total() const;
  void add(const Histogram& other);  // bin-wise sum (slab-wise accumulation); an empty histogram takes other's size,
                                     // otherwise a different bin count is a ParameterError
};
// Parallel (per-thread histograms summed in integers: the same counts for any thread count).
Histogram histogram(VolumeView<const std::uint16_t> vol);
Histogram histogram(VolumeView<const std::uint8_t> vol);

struct OtsuResult {
  std::int64_t threshold = 0;   // foreground = value > threshold
  double effectiveness = 0.0;   // η = σ_B²/σ_T² in [0, 1]; 0 for constant or empty data
};
// Otsu on any histogram (bins = values; see the header comment for ties and degenerate cases).
OtsuResult otsu(const Histogram& h);

// Three-class Otsu (Liao, Chen & Chung, J. Inf. Sci. Eng. 17 (2001) 713–727; skimage.filters.threshold_multiotsu
// with classes = 3 on the same bins — skimage itself does not rebin integer data): t1 < t2 maximising the between-class variance Σ_k w_k (μ_k − μ)² of the classes v ≤ t1,
// t1 < v ≤ t2, v > t2 — e.g. air | a light container | the particles. An occupied range of at most `bins` values is
// searched value by value; a wider one (16-bit data) is first rebinned into `bins` equal bins of [min, max], each
// threshold then the largest value of its bin. The first maximiser in (t1, t2) lexicographic order. Fewer than three
// occupied values: t1 = t2 = the otsu() threshold. O(bins²).
struct Otsu3Result {
  std::int64_t t1 = 0, t2 = 0;
};
Otsu3Result otsu3(const Histogram& h, int bins = 256);

// otsu(histogram(vol)).threshold.
std::uint16_t otsu_threshold(VolumeView<const std::uint16_t> vol);
std::uint8_t otsu_threshold(VolumeView<const std::uint8_t> vol);

struct PerSliceOtsuOptions {
  double min_effectiveness = 0.75;  // below: the slice takes the global threshold (see the header comment)
};
// The raw Otsu result of each z-slice (index = slice), single pass, parallel over slices.
std::vector<OtsuResult> otsu_slices(VolumeView<const std::uint16_t> vol);
// Per-slice thresholds from raw results: weak (η < min_effectiveness) or constant (η = 0) slices take
// `global_threshold`. ParameterError when min_effectiveness is outside [0, 1].
std::vector<std::uint16_t> resolve_slice_thresholds(const std::vector<OtsuResult>& slices,
                                                    std::uint16_t global_threshold,
                                                    const PerSliceOtsuOptions& opt = {});
// One threshold per z-slice (index = slice) = resolve_slice_thresholds(otsu_slices(vol), ...). `global_threshold` is the fallback for weak or constant slices.
std::vector<std::uint16_t> otsu_threshold_per_slice(VolumeView<const std::uint16_t> vol, std::uint16_t global_threshold,
                                                    const PerSliceOtsuOptions& opt = {});

// Foreground (1) where value > t, else 0.
Mask binarize(VolumeView<const std::uint16_t> vol, std::uint16_t t);
Mask binarize(VolumeView<const std::uint8_t> vol, std::uint8_t t);
// Slice i uses thresholds[i]; thresholds.size() must equal vol.nz() (ParameterError otherwise).
Mask binarize_per_slice(VolumeView<const std::uint16_t> vol, const std::vector<std::uint16_t>& thresholds);
// Into an existing mask of the same shape (slab-wise pipelines reuse one buffer); ParameterError when the shapes
// differ. The other binarize functions return a mask with the input's shape, spacing and offset.
void binarize_into(VolumeView<const std::uint16_t> vol, std::uint16_t t, VolumeView<std::uint8_t> out);

}  // namespace ct
