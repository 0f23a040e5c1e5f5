// Exact Euclidean distance transform of a mask, and the erosion "keep the voxels at distance ≥ r from background".
//
// Algorithm: P. F. Felzenszwalb, D. P. Huttenlocher, "Distance Transforms of Sampled Functions", Theory of Computing
// 8 (2012) 415–428 — the squared Euclidean distance is separable, D(x,y,z) = min over (x',y',z') of
// (Δx·sx)² + (Δy·sy)² + (Δz·sz)² + [background?0:∞]; each 1D pass is the lower envelope of parabolas, O(n) per line.
// Pass 1 (along x) is the plain 1D distance to the nearest background voxel of the row, computed from the mask;
// passes 2 (y) and 3 (z) are lower envelopes. A line is cut at its zeros (a parabola never wins past a background
// voxel: |q − p'| > |q − p| for p between), so the work is proportional to foreground, not to the whole volume.
//
// Conventions:
//   * foreground = mask value != 0, background = 0. The distance of a voxel is the Euclidean distance between voxel
//     centres to the nearest background voxel INSIDE the array (outside the array is not background), in mm using
//     the spacing — the definition of scipy.ndimage.distance_transform_edt(mask, sampling=(sz, sy, sx)).
//   * background voxels have distance 0.
//   * a mask with no background voxel at all: every voxel gets +infinity. (scipy returns, there, distances to a
//     fictitious background voxel at index (-1, ..., -1); we do not copy that.)
//   * empty shapes (any extent 0) give an empty result of the same shape.
//   * errors: ParameterError for a spacing that is not finite and > 0 on every axis (distance_transform*, and
//     erode / Eroder with a radius in mm; checked before the shape, so also for an empty mask), a radius < 0 or NaN,
//     a radius whose reach along z exceeds 32766 slices, and Eroder misuse (see Eroder).
//   * results are identical for any number of OpenMP threads (each line is computed by one thread, in order).
//   * precision: squared distances are computed in double along each line and stored as float32 between passes. They
//     are held in units of the smallest spacing squared, so for isotropic spacing (or spacings in integer ratios whose
//     squares are exact) every intermediate value is an integer and exact below 2^24 (the envelope compares its
//     breakpoints by cross-multiplication, without division); the result is rounded once when scaled to mm².
//
// Erosion: keep the foreground voxels whose distance to the background is ≥ r. The tie rule: a voxel at exactly r is
// KEPT ("the 1's for which the distance is smaller than r are set to 0" in the paper); so r = 0 keeps all the
// foreground, and every background voxel stays 0. Precisely, a voxel of squared distance x is kept iff
// sqrt(x) ≥ r in double — the test `scipy_edt >= r` — so r = √5 voxels keeps a voxel at squared distance 5 although
// √5·√5 > 5 in double. Ties are exact in voxels and for dyadic spacings; at an exact tie with a spacing such as
// 0.08 mm the last bit of Σ(Δ·s)² decides, and may differ from scipy's rounding.
// The radius is given either in mm (distances use the spacing) or in voxels (distances computed with spacing 1 on
// every axis; the spacing is then ignored) — see Radius.
// The erosion never materialises a float distance map of the volume: only distances < r matter, so values ≥ r² are
// replaced by +∞ (a final value < r² derives only from intermediate values < r², which stay exact), the x and y
// passes run on one z-slice at a time, and the z pass becomes, per column, the test "is there a slice j with
// g_j + ((i−j)·sz)² < r²" where g_j is the 2D (x,y) squared distance of slice j. That test is decided exactly from
// the integer reach e_j = max{k ≥ 0 : g_j + (k·sz)² < r²} (−1 if none; background reaches at least 0): voxel i is
// dropped iff some j has |i − j| ≤ e_j, evaluated with a forward and a blocked backward max-recursion over e
// (O(1) per voxel). So the erosion streams slab by slab with a window of two blocks of B ≥ R slices of int16
// reaches, R = the reach of a background voxel = the largest k with (k·sz)² < r².
//
// Memory (B/voxel beyond the input mask; T = threads, n = longest line):
//   distance_transform_sq : output 4 (float32), working set: T per-thread line buffers of ~100·n bytes, i.e. ~0.
//   distance_transform    : same (the square root is taken in place).
//   Eroder                : window: (2·B + 2) int16 slices, B = max(R, min(16, nz)), and one float32 (y,x) slice per
//                           thread, i.e. (4·B + 4 + 4·T)·ny·nx bytes in all — that over nz per voxel of the volume
//                           (e.g. r = 4 vox, T = 2: 76/nz B/voxel). It holds only that window; its caller holds the
//                           slabs it feeds and gets (1 B/voxel each).
//   erode                 : output 1 (uint8); one z-chunk per thread, each with an Eroder window of B = max(R, 1):
//                           T·(4·B + 8)·ny·nx bytes (r = 4 vox: R = 3; T = 2, 512³: 0.08 B/voxel).
//
// Complexity: O(N) for N voxels in every function (O(foreground + lines) for the y and z passes).
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "ct/volume.hpp"

namespace ct {

// Exact squared Euclidean distance (mm²) of each foreground voxel to the nearest background voxel, 0 on background.
// The result has the mask's shape and offset and the given spacing.
Volume<float> distance_transform_sq(MaskView mask, Spacing spacing);
inline Volume<float> distance_transform_sq(MaskView mask) { return distance_transform_sq(mask, mask.spacing()); }

// Its square root (mm): scipy.ndimage.distance_transform_edt(mask, sampling=(z_mm, y_mm, x_mm)) to float rounding.
Volume<float> distance_transform(MaskView mask, Spacing spacing);
inline Volume<float> distance_transform(MaskView mask) { return distance_transform(mask, mask.spacing()); }

// An erosion radius with its unit: Radius::mm(0.4) (distances in mm with the spacing) or Radius::vox(3.5) (distances
// in voxels, spacing treated as 1 on every axis). Must be finite-or-+inf and ≥ 0 (ParameterError otherwise).
struct Radius {
  enum class Unit { mm, vox };
  double value = 0.0;
  Unit unit = Unit::vox;
  static constexpr Radius mm(double r_mm) { return {r_mm, Unit::mm}; }
  static constexpr Radius vox(double r_vox) { return {r_vox, Unit::vox}; }
};

// The foreground voxels whose distance to the background is ≥ r (value 1), all others 0. Same shape, offset and
// spacing as the mask. The whole-volume form of Eroder (it feeds the mask as one slab).
Mask erode(MaskView mask, Radius r, Spacing spacing);
inline Mask erode(MaskView mask, Radius r) { return erode(mask, r, mask.spacing()); }

// Streaming erosion of a volume of a known shape: feed its slices in z order, in slabs of any size (≥ 1 slice), and
// receive the eroded slices once final (slice i needs slice i + R, R = reach(); they are released a block at a
// time, so at most latency() fed slices are held back).
// The concatenation of what push() and finish() return is exactly erode() of the whole volume.
//
//   Eroder er(shape, Radius::vox(4.0), spacing);
//   for (each slab read from the file, binarized)  consume(er.push(slab));
//   consume(er.finish());
//
// Each returned Mask holds consecutive slices; its offset().z is the index of its first slice (it may hold 0 slices).
class Eroder {
 public:
  // ParameterError for a negative extent, or the radius / spacing errors listed in the header comment.
  Eroder(Shape shape, Radius r, Spacing spacing);

  // The next slab.shape().nz slices (ny, nx must match the shape; the total must not exceed shape.nz:
  // ParameterError otherwise). Returns the slices that became final (offset {first slice, 0, 0}, the Eroder's
  // spacing; possibly 0 slices).
  Mask push(MaskView slab);
  // After the last slice (shape.nz slices in all, else ParameterError): the remaining eroded slices.
  Mask finish();

  index_t reach() const { return reach_; }            // R: how many slices a background voxel erodes along z
  index_t latency() const { return 2 * block_ - 1; }  // at most this many fed slices are held back (≥ R)
  index_t slices_in() const { return n_in_; }
  index_t slices_out() const { return n_out_; }
  std::size_t window_bytes() const;  // memory held between calls

 private:
  friend Mask erode(MaskView mask, Radius r, Spacing spacing);
  Eroder(Shape shape, Radius r, Spacing spacing, bool serial);
  struct Sink {  // where eroded slices go: slice z at base + (z − z0)·ny·nx, only those with lo ≤ z < hi
    std::uint8_t* base;
    index_t z0;
    index_t lo = 0, hi = INT64_MAX;
  };
  void feed(MaskView slab, Sink sink);                   // reaches of each slice; emits full blocks
  void flush(Sink sink);                                 // emits what is held after the last slice
  void emit(index_t count0, index_t count1, Sink sink);  // finalises block 0 given block 1
  void slices_reach(MaskView slab, index_t first, index_t count, std::int16_t* e);  // 2D clamped EDTs → reaches

  Shape shape_;
  Spacing spacing_;
  double wx_ = 1, wy_ = 1, wz_ = 1, r2_ = 0;  // weights and r² in units of the smallest spacing squared
  index_t reach_ = 0, block_ = 1;
  index_t n_in_ = 0, n_out_ = 0;
  std::vector<float> g_;           // per thread, one (y,x) slice of clamped squared distances
  std::vector<std::int16_t> e_;    // 2 blocks of `block_` slices of reaches (ring of two blocks)
  std::vector<std::int16_t> fwd_;  // forward max-recursion state, one slice
  std::vector<std::int16_t> bwd_;  // backward recursion at the start of the next block, one slice
  bool serial_ = false;            // run on the calling thread only (erode's z-chunks)
  index_t block_start_ = 0;        // first slice of block 0 (the oldest one held)
  int head_ = 0;                   // which half of e_ holds block 0
};

}  // namespace ct
