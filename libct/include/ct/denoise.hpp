// Denoising before the threshold: a reader that delivers the scan smoothed by a 3D Gaussian, slab by slab, so that
// the segmentation stages (histogram, tube, floor, bore threshold, binarize) can run on it while the fits (pose,
// bends, contacts) keep reading the raw grey values from the original reader.
//
// GaussianSmoothedReader: slices [z0, z0 + n) of the separable Gaussian of σ voxels (truncated at ⌈3σ⌉, weights
// normalised; the borders replicated), computed from slices [z0 − h, z0 + n + h) of the base reader (h = ⌈3σ⌉,
// clipped to the volume), rounded to the nearest integer; 16-bit out (an 8-bit base is widened). Along z the
// kernel runs over the slices the read holds, so every slice is the same whatever slab size the caller asks for
// (the halo is always read). Memory: (n + 2h) slices of the largest read so far, as uint16 and twice as float (the x
// and y passes), 10 bytes per voxel of them, kept from read to read (no fresh pages per read).
// Deterministic for any thread count (OpenMP over rows, no reduction).
#pragma once
#include <vector>

#include "ct/io/reader.hpp"

namespace ct {

// One z-slice (ny × nx, x fastest) averaged by the binomial 1-4-6-4-1 kernel along x and y (σ = 1 voxel; the borders
// replicated): the noise-robust view of a slice that find_tube's outer circle and measure_noise_correlation's air
// regions are taken on.
std::vector<float> binomial5_smoothed_slice(const std::uint16_t* slice, index_t ny, index_t nx);

class GaussianSmoothedReader final : public io::SlabReader {
 public:
  // ParameterError unless σ is finite and > 0; InputError when the base holds neither 8- nor 16-bit integers. The
  // base must outlive this reader.
  GaussianSmoothedReader(io::SlabReader& base, double sigma_vox);
  double sigma_vox() const { return sigma_; }

 protected:
  void read_impl(index_t z0, index_t n, void* dst) override;

 private:
  io::SlabReader& base_;
  double sigma_;
  std::vector<float> kernel_;  // 2h + 1 weights
  io::SlabBufferU16 in_;       // the base's slices of a read, and the x and y passes: kept from read to read
  std::vector<float> t1_, t2_;
};

}  // namespace ct
