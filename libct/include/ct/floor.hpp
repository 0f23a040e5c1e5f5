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
//   3. Levels: F = the largest P of the slab's slices (its blurred faces only lower P), B = the smallest P of the
//      slices k1 + 1 .. k1 + w + 3 (w = edge_window_vox) just above it: particles resting on the floor only raise P
//      there (a first layer of arms lying on the floor raises it a few voxels up; the minimum is nearest the
//      background).
//   4. The top surface: where P crosses the half level (F + B) / 2 going up from the plateau's slice, by linear
//      interpolation between the two slices that bracket it (the half-level iso-surface of a blurred step is its
//      surface; the same percentile on every slice cancels additive noise: P = profile + the noise quantile).
//      Measured (test_floor: blur σ 0–1.5 voxel, noise 0–10 % of the contrast, with and without a tube and
//      particles resting on it; a DEM pour rendered with its floor): |z_vox − truth| ≤ 0.08 voxel (the largest for
//      a sharp step: linear interpolation of a partial-volume voxel).
// No floor (nullopt) also when a slice's disc holds fewer than min_disc_voxels voxels, when fewer than
// w + 1 slices of the volume lie above the slab, or when F ≤ B.
// Limits: the floor is horizontal (⟂ z) and at the bottom of the volume; a tilted base plate is not modelled; the
// slab should be a few voxels thick (its plateau is F).
//
// Conventions: positions in voxels (voxel [i, j, k] at (x, y, z) = (k, j, i)); z_vox is the height of the top
// surface in voxel coordinates (a voxel centred at z lies below it when z < z_vox). Cost: per slice read, one count
// of its disc's 65 536 values (the percentile and the median as exact ranks), the 16 slices of a slab in parallel
// (the same result for any thread count); memory: one slab of 16 slices (2 bytes per voxel) and its disc mask (1).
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
  index_t edge_window_vox = 4;   // w: B is looked for up to w + 3 slices above the slab (≥ 1; ~3σ of the blur + 1)
  index_t min_disc_voxels = 64;  // a slice with a smaller disc has no statistic (no floor)
  void validate() const;         // ParameterError naming the option
};

struct FloorFit {
  double z_vox = 0;               // the top surface (voxel z coordinate)
  index_t bottom_slice = 0;       // k0: the slab's lowest slice (full floor: P > threshold)
  index_t top_slice = 0;          // k1: its highest one
  double floor_level = 0;         // F (the percentile's grey in the slab)
  double median_level = 0;        // the median grey of the disc in the slice of F: the floor material's level
  double background_level = 0;    // B (just above it)
  index_t disc_voxels = 0;        // in the top slice's disc
  index_t slices_read = 0;
};

// Finds the floor in a volume of 8- or 16-bit integers (InputError otherwise, naming the source); `tube`: the
// container found before (its bore is the disc), or nullptr.
std::optional<FloorFit> find_floor(io::SlabReader& reader, std::uint16_t threshold, const TubeFit* tube,
                                   const FloorOptions& options = {});

// The level find_floor's slices are judged against: the segmentation's threshold, or — with a tube whose wall lies
// darker than that — the midpoint of the tube's wall and background levels (a base plate of the tube's material,
// less dense than the particles, can have its low percentile P below the particles' threshold under noise).
std::uint16_t floor_threshold(std::uint16_t threshold, const TubeFit* tube);

// Zeroes every voxel of `slab` (slices z0 .. z0 + nz − 1 of the volume) whose centre lies at z ≤ z_vox + margin_vox:
// the slab, what lies below it and a band of margin_vox above its surface. ParameterError when margin_vox is not
// finite or < 0.
void mask_floor(const FloorFit& floor, double margin_vox, VolumeView<std::uint8_t> slab, index_t z0);

}  // namespace ct
