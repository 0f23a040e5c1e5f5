// 3D skeletonization by border-point thinning: Lee, Kashyap & Chu (1994), "Building skeleton models via 3-D medial
// surface/axis thinning algorithms", CVGIP: Graphical Models and Image Processing 56(6):462-478 (medial-axis
// variant: end points are kept). Used per particle on the crop of its eroded core (issue 4, point 5).
//
// Reproduces skimage.morphology.skeletonize_3d (scikit-image 0.19.3, Debian python3-skimage) voxel for voxel with
// the default options; the tests compare both on blobs, boxes, hexapods, spheres, shells, tori, thin objects,
// objects on the border, nz = 1, empty and full volumes.
//
// Conventions
//   * foreground = mask value != 0; the result is a 0/1 Mask of the same shape, spacing and offset.
//   * outside the volume is background (the volume is treated as zero-padded by one voxel on every side), so an
//     object touching the border is thinned from that side too.
//   * neighbourhood: 26-connectivity for the object, 6-connectivity for "border point". Neighbour (dz, dy, dx) of
//     the 3×3×3 cube has bit index 9 (dz+1) + 3 (dy+1) + (dx+1); the centre is bit 13.
//   * one thinning pass = six directional sub-iterations, in this order (scikit-image's, which follows Fiji's
//     Skeletonize3D): the border points whose 6-neighbour at  −y, +y, +x, −x, +z, −z  is background.
//     A volume with nz == 1 uses only the first four (the ±z sub-iterations are skipped, as in scikit-image).
//     Passes repeat until one whole pass deletes nothing.
//   * one sub-iteration:
//       (a) candidates: every foreground voxel that is a border point of the current direction, visited in raster
//           order (z slowest, then y, then x), tested on the image as it was at the start of the sub-iteration:
//           kept (not a candidate) if it is an end point (exactly one foreground 26-neighbour), or if deleting it
//           changes the Euler characteristic (sum over its 8 octants of the change of the octant's local Euler
//           number, the δG26 column of Lee's Table 2 — here derived at start-up from the cubical complex of closed
//           unit voxels, not tabulated by hand), or if its foreground 26-neighbours do not form exactly one
//           26-connected component (Lee's octree labelling; here a bit-parallel flood fill over the 26 neighbours,
//           which is the same relation: two neighbours share an octant iff they are 26-adjacent);
//       (b) sequential re-check: the candidates, in the same raster order, are deleted one at a time if, on the
//           image as modified by the deletions before them, their foreground 26-neighbours form at most one
//           26-component. (scikit-image re-checks only this condition — not the end-point and Euler conditions —
//           and counts "no neighbour at all" as simple; hence an even-width bar can vanish: see preserve_thin.)
//   * ties: there are none beyond the order above; the result is a deterministic function of the input.
//
// Implementation: a zero-padded copy of the mask (calloc'd, 1 byte per voxel of (nz+2)(ny+2)(nx+2), only the pages
// holding foreground are written; bit 0 = foreground, bit 1 = "in the surface list"), the list of foreground voxels,
// and a list of surface voxels (foreground voxels with a background 6-neighbour),
// kept sorted in raster order. A border point of any direction is a surface voxel, so scanning the sorted list
// visits exactly the voxels the full-volume raster scan would find, in the same order; after a sub-iteration the
// deleted voxels leave the list and their foreground 6-neighbours join it (sorted, merged). The cost per
// sub-iteration is proportional to the surface, not the volume.
// Memory: the padded copy + 8 bytes per foreground voxel (kept only while under 1 byte per volume voxel; a denser
// mask is re-scanned instead) + 8 per surface voxel (+ 8 per candidate), besides the output. Only the copy-in scan
// and the zeroing of the output (huge pages requested) touch the whole volume. Measured: bench/RESULTS.md.
#pragma once
#include <vector>

#include "ct/volume.hpp"

namespace ct {

struct SkeletonOptions {
  // false (default): scikit-image-identical (see above). An even-width bar (2×2×N, 4×4×N, …) is erased entirely
  // because the re-check lets a voxel that became an end point, or isolated, be deleted.
  // true: one change to the sequential re-check (b), none to the candidates (a): a candidate that is one voxel
  // thick along the sub-iteration's direction d (its inward 6-neighbour, opposite to d, is background) is not
  // deleted if one of its 26-neighbours was already deleted in this same sub-iteration; it is reconsidered in later
  // sub-iterations. This stops the raster-order chain that eats a 1-voxel-thick ribbon voxel after voxel (how the
  // peers erase a 4×4×N bar: the ribbon's end becomes an end point, then isolated, and is deleted each time).
  // Consequences (tested):
  //   * no component vanishes: a voxel isolated at its re-check lost its neighbours in this sub-iteration and is
  //     thin along every direction, so it is kept;
  //   * a 4×4×N or 2×2×N bar along any axis thins to a simple 26-path of N − 4 … N voxels inside the bar's central
  //     2×2 voxel lines (an even width has no central voxel line);
  //   * on random blobs the number of 26-components and the Euler number are kept (the default loses components);
  //   * a hexapod with even-width arms of radius 1.5-2.5 voxels keeps its six arms (the default keeps three);
  //   * on thick objects it keeps short spurs the default prunes by the same chain (eroded hexapod, arm radius
  //     12.3 voxels: 1144 voxels and 80 end points against 947 and 6; bench/RESULTS.md), so prune spurs downstream.
  // Deterministic like the default. Default off.
  bool preserve_thin = false;
};

// The skeleton of `mask` (any strides; foreground != 0) as a 0/1 mask with the mask's shape, spacing and offset.
// Serial (one particle per call); throws ResourceError if the work buffers cannot be allocated.
Mask skeletonize(MaskView mask, const SkeletonOptions& options = {});

// skeletonize() of each crop, in parallel over crops (OpenMP, one crop per thread at a time, dynamic schedule).
// result[n] == skeletonize(crops[n], options) whatever the thread count. When a crop throws, the others still run
// and the exception of the lowest-numbered crop that threw is rethrown at the end (the same for any thread count).
std::vector<Mask> skeletonize_each(const std::vector<MaskView>& crops, const SkeletonOptions& options = {});

}  // namespace ct
