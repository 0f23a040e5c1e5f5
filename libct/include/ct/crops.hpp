// Per-particle crops from a streamed volume: the grey values, the particle's own eroded core and the region of its
// neighbours, on the particle's padded bounding box, produced in one more pass over the input so that the per-
// particle stages (pose, template matching, skeleton) never need the whole volume in memory.
//
// Order and memory: the pass reads the input slab by slab into a window of whole slices spanning the boxes still
// open; a box is handed over as soon as the window holds its last slice, in a batch with the other boxes completed
// by the same slab (in label order; the order is the same for any thread count). The window lives in an address
// range reserved for the whole volume (anonymous mapping, no memory committed) where only the window's slices are
// backed: slices are read in place and released (madvise DONTNEED) once no open box needs them, so a crop's grey
// values are a strided view of the window — no copy — and one batch's masks come from buffers kept for the pass
// (a paper-size α = 10 crop is 400³ voxels: fresh 256 MB crops per particle cost more in page faults and copies
// than the template fit itself).
// Peak memory ≈ (tallest padded box + slab) × ny × nx × 2 bytes for the window + 2 bytes per box voxel for the
// masks of the largest batch.
//
// Conventions: a crop's views carry their box corner as offset (volume voxel indices, (z, y, x)) and the input's
// spacing. `own` = 1 on the voxels of this component's core. `foreign` = 1 on the voxels within `foreign_reach_vox`
// (Chebyshev, i.e. a cube of side 2·reach + 1) of another component's core: with reach = the erosion radius + 1
// that covers the neighbours' whole particles (erosion then dilation by the same radius is the opening) and a
// little more, so a fit that ignores `foreign` voxels is not pulled by the neighbours. Components outside the box
// are not seen; the volume border clips the box.
#pragma once
#include <cstdint>
#include <functional>
#include <vector>

#include "ct/io/reader.hpp"
#include "ct/label.hpp"
#include "ct/volume.hpp"

namespace ct {

// Views valid only inside the callback that receives them (copy what must outlive it: Volume::copy_of).
struct ParticleCrop {
  std::uint32_t label = 0;                // 1..N of the RunLabels
  VolumeView<const std::uint16_t> grey;   // input values (8-bit input widened); offset = box corner; strided
  VolumeView<std::uint8_t> own;           // this component's core (contiguous; the callee may write to it)
  VolumeView<std::uint8_t> foreign;       // neighbours' region (see above; contiguous, writable)
  bool touches_border = false;            // the padded box was clipped by the volume's faces
};

struct CropOptions {
  index_t pad_vox = 8;               // box growth on every side beyond the core's bounding box
  index_t foreign_reach_vox = 0;     // 0: foreign = the other cores only
  index_t slab_slices = 32;          // input slab size of the pass
  std::size_t max_batch = 0;         // at most this many crops at once (a batch is split beyond it); 0: 2 × threads
};

// The padded box of a component, clipped to the volume: {lo, shape}. ParameterError naming the label when it is
// outside 1..N, or for pad_vox < 0.
std::pair<Offset, Shape> crop_box(const RunLabels& rl, std::uint32_t label, index_t pad_vox);

// One pass over `reader` (the volume `rl` was labelled from: same shape, rl.origin = 0); `fn` receives the crops
// of each batch (it may process them in parallel) and may move from them. ParameterError for a shape mismatch or
// options out of range (pad_vox, foreign_reach_vox < 0, slab_slices < 1); ResourceError when the window's address
// range cannot be reserved; the reader's InputError passes through. No component: `fn` is never called.
void for_each_crop(io::SlabReader& reader, const RunLabels& rl, const CropOptions& options,
                   const std::function<void(std::vector<ParticleCrop>&)>& fn);

// Binary dilation by a cube of side 2·r + 1 (Chebyshev distance ≤ r), in place (input 0/1); separable, O(voxels)
// per axis; the y and z sweeps run over whole rows (contiguous, vectorised), with saturating byte distances.
// r ≤ 0 (or an empty view) leaves the mask as it is. Outside the view counts as background.
void dilate_cube(VolumeView<std::uint8_t> mask, index_t r);

}  // namespace ct
