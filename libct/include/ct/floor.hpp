// The floor the packing rests on (a horizontal base plate at the bottom of the scan), found from the volume: its top
// surface at sub-voxel precision, and a mask that drops it (and what lies below it) from binarized slabs, so that
// the slab is not taken for a giant particle and particles resting on it separate from it (as mask_tube does for
// the tube wall). Issue 5, item 4 (particle–floor contacts).
//
// Method (find_floor), on the bottom slices, read slab by slab from z = 0:
//   1. The DISC of a slice: with a tube, the voxels at radial distance < inner radius − disc_margin_vox from its
//      axis (at that slice's height; TubeFit geometry); without one, the whole slice. Its grey statistic P(z) =
//      the `percentile` (default 0.1) of the disc's grey values: particles only raise grey values, so a low
//      percentile is the level of the disc's emptiest tenth — the background above the floor, the slab's grey in it.
//   2. Floor slices: P(z) > threshold (the segmentation's Otsu t: foreground = value > t), i.e. at least 90 % of the
//      disc is foreground — no packing fills a slice like that. The slab = the first run of consecutive floor
//      slices [k0, k1], which must start within the bottom `search_slices` slices (0: max(16, nz / 10)); none there
//      (or the run reaching the volume's top) → no floor (nullopt), after reading only those slices.
//   3. Levels: F = median of P over the slab's slices deeper than k1 − edge_window_vox (all of them when the slab is
//      thinner, their maximum), B = median of P over the slices k1 + w + 1 .. k1 + w + 3 (w = edge_window_vox),
//      those just above the edge: particles are sparse there.
//   4. The top surface, from the area under the normalised profile (exact for a partial-volume step under any
//      symmetric blur narrower than w: the samples of a box-filtered function sum to its integral):
//          z_vox = z_s − ½ + Σ_{z = z_s}^{k1 + w} (P(z) − B) / (F − B),   z_s = max(k0, k1 − w).
//      The same percentile on every slice cancels the bias of additive noise (P = profile + the noise quantile).
//      Measured (test_floor: blur σ 0–1.5 voxel, noise 0–10 % of the contrast, with and without a tube and
//      particles resting on it): |z_vox − truth| ≤ 0.011 voxel.
// No floor (nullopt) also when a slice's disc holds fewer than min_disc_voxels voxels, when the volume ends less than
// w + 2 slices above the slab, or when F ≤ B.
// Limits: the floor is horizontal (⟂ z) and at the bottom of the volume; a tilted base plate is not modelled; a slab
// with background below it must be at least 2w + 1 slices thick (its lower face is then outside the sum).
//
// Conventions: positions in voxels (voxel [i, j, k] at (x, y, z) = (k, j, i)); z_vox is the height of the top
// surface in voxel coordinates (a voxel centred at z lies below it when z < z_vox).
#pragma once
#include <cstdint>
#include <optional>

#include "ct/io/reader.hpp"
#include "ct/tube.hpp"
#include "ct/volume.hpp"

namespace ct {

struct FloorOptions {
  index_t search_slices = 0;     // the slab must start within the bottom this many slices (0: max(16, nz / 10))
  double percentile = 0.1;       // the disc's grey statistic, in (0, 0.5]
  double disc_margin_vox = 2.0;  // with a tube: the disc ends this far inside its inner wall
  index_t edge_window_vox = 4;   // w: slices either side of the edge in the surface's sum (≥ 1; ~3σ of the blur + 1)
  index_t min_disc_voxels = 64;  // a slice with a smaller disc has no statistic (no floor)
  void validate() const;         // ParameterError naming the option
};

struct FloorFit {
  double z_vox = 0;               // the top surface (voxel z coordinate)
  index_t bottom_slice = 0;       // k0: the slab's lowest slice (full floor: P > threshold)
  index_t top_slice = 0;          // k1: its highest one
  double floor_level = 0;         // F (the percentile's grey in the slab)
  double background_level = 0;    // B (just above it)
  index_t disc_voxels = 0;        // in the top slice's disc
  index_t slices_read = 0;
};

// Finds the floor in a volume of 8- or 16-bit integers (InputError otherwise, naming the source); `tube`: the
// container found before (its bore is the disc), or nullptr.
std::optional<FloorFit> find_floor(io::SlabReader& reader, std::uint16_t threshold, const TubeFit* tube,
                                   const FloorOptions& options = {});

// Zeroes every voxel of `slab` (slices z0 .. z0 + nz − 1 of the volume) whose centre lies at z ≤ z_vox + margin_vox:
// the slab, what lies below it and a band of margin_vox above its surface. ParameterError when margin_vox is not
// finite or < 0.
void mask_floor(const FloorFit& floor, double margin_vox, VolumeView<std::uint8_t> slab, index_t z0);

}  // namespace ct
