// Connected-component labelling of a binary mask, with per-component statistics, built on a run-length
// representation so that a scan of the paper's size (1500³ voxels, > 2³¹) can be labelled without a label volume.
//
// Paper (sec. "X-ray micro-CT"): after Otsu and erosion by ~d/3, "the resulting connected regions of 1's correspond
// to individual particles, allowing for an estimate of the center of mass of each particle". This is that stage.
//
// Conventions
//   * foreground = mask value != 0 (any non-zero byte; masks from ct::threshold hold 0/1).
//   * connectivity: 6 (faces), 18 (faces + edges), 26 (faces + edges + corners) — the structuring elements
//     scipy.ndimage.generate_binary_structure(3, 1 / 2 / 3).
//   * numbering: components get labels 1..N consecutively, in raster order of each component's first voxel
//     (z slowest, then y, then x). 0 is background. The numbering does not depend on the number of threads.
//     scipy.ndimage.label numbers the same way (checked by the tests), so labels are equal, not only the partition.
//   * coordinates are voxel indices local to the labelled view (0-based), whatever its offset in a parent volume;
//     RunLabels keeps the view's offset and spacing (`origin`, `spacing`) and puts them on the volumes it paints.
//     Centroids are (x, y, z) in voxels, voxel [i, j, k] centred at (x, y, z) = (k, j, i).
//   * bounding boxes are inclusive-exclusive: [box_lo, box_hi) in (z, y, x) voxel indices.
//   * statistics are accumulated exactly in int64 (voxel count and coordinate sums); the centroid is sum / count,
//     computed once in double, so it is bit-identical for any thread count.
//   * remove_small_components keeps a component iff its voxel count >= min_voxels (the same rule as
//     skimage.morphology.remove_small_objects(min_size=min_voxels), which removes objects *smaller* than min_size),
//     and renumbers the kept components 1..M preserving their order (so still raster order of first voxel).
//
// Algorithm (label_runs)
//   1. Runs: each row (z, y) is scanned for maximal foreground runs [x_begin, x_end) along x, 64 voxels at a time
//      as a bit mask (starts = 0→1 steps, ends = 1→0 steps). Parallel over z-slabs (OpenMP), one slab per thread,
//      none thinner than 2¹⁶ voxels; a first pass counts the runs per row, a second writes them in place.
//   2. Union-find over runs, runs numbered in raster order. A run [b, e) of row (z, y) is joined to each run [b', e')
//      of the earlier neighbour rows that it touches:
//        6-connected:  rows (z, y−1) and (z−1, y), overlap b' < e && e' > b (a shared x);
//        18-connected: rows (z, y−1), (z−1, y) widened by one voxel (b' <= e && e' >= b: the edge neighbours
//                      (0,±1,±1), (±1,0,±1)); rows (z−1, y−1), (z−1, y+1) with plain overlap (edge (±1,±1,0));
//        26-connected: all four rows (z, y−1), (z−1, y−1), (z−1, y), (z−1, y+1) widened by one (corners included).
//      The later rows (y+1, z+1) are covered symmetrically when those rows are processed. Linking always hangs the
//      larger root under the smaller, so each set's root is its first run in raster order whatever the order of
//      the unions: each slab is merged by its own thread, then the slab boundaries serially in z order.
//   3. One raster-order pass gives each root the next label and each other run its root's label, and accumulates
//      the statistics.
//
// Memory (bytes; the mask itself is the caller's, 1 byte per voxel)
//   RunLabels holds 12 bytes per run (LabelRun: int32 x_begin, int32 x_end, uint32 label), 8 bytes per row
//   (row_start, nz·ny + 1 entries) and 80 bytes per component (ComponentStats); that is also label_runs' peak: the
//   runs are counted per row first (a second read of the mask is cheaper than a second copy of the runs), then
//   written once in place, and the union-find parents live in the runs' label fields. Only above 2³² − 1 runs does
//   it need 8 more bytes per run (a 64-bit parent array). On a hexapod scan (runs ≈ 8–10 voxels long, ~12 %
//   foreground) that is ~0.2 bytes per voxel, against 4 bytes per voxel for a uint32 label volume (13.5 GB at
//   1500³). label() adds its output, 4 bytes per voxel.
//   Large buffers (runs, rows, painted volumes) are asked for transparent huge pages (madvise): first touching fresh
//   memory is the dominant cost of painting a label volume, and it halves with 2 MiB pages.
#pragma once
#include <cstdint>
#include <new>
#include <span>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "ct/volume.hpp"

namespace ct {

namespace detail {
// Allocation of large blocks (>= 4 MiB: 2 MiB-aligned, MADV_HUGEPAGE; smaller: operator new).
void* large_alloc(std::size_t bytes);
void large_free(void* p, std::size_t bytes) noexcept;
// For the run vectors: large blocks as above, and elements default-initialised (resize does not zero what is about
// to be overwritten).
template <class T>
struct LargeAllocator {
  using value_type = T;
  LargeAllocator() = default;
  template <class U>
  LargeAllocator(const LargeAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) { return static_cast<T*>(large_alloc(n * sizeof(T))); }
  void deallocate(T* p, std::size_t n) noexcept { large_free(p, n * sizeof(T)); }
  template <class U>
  void construct(U* p) noexcept(std::is_nothrow_default_constructible_v<U>) {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... A>
  void construct(U* p, A&&... a) {
    ::new (static_cast<void*>(p)) U(std::forward<A>(a)...);
  }
  template <class U>
  bool operator==(const LargeAllocator<U>&) const noexcept {
    return true;
  }
};
}  // namespace detail

enum class Connectivity : int { c6 = 6, c18 = 18, c26 = 26 };
// 6, 18 or 26 → Connectivity; anything else throws ParameterError naming the value.
Connectivity connectivity_from_int(int n);

struct ComponentStats {
  index_t voxels = 0;
  Offset box_lo{};  // inclusive (z, y, x)
  Offset box_hi{};  // exclusive (z, y, x)
  index_t sum_x = 0, sum_y = 0, sum_z = 0;  // exact sums of the member voxels' coordinates

  Shape box_shape() const { return {box_hi.z - box_lo.z, box_hi.y - box_lo.y, box_hi.x - box_lo.x}; }
  // (x, y, z) in voxels.
  Eigen::Vector3d centroid_vox() const {
    const double n = static_cast<double>(voxels);
    return {static_cast<double>(sum_x) / n, static_cast<double>(sum_y) / n, static_cast<double>(sum_z) / n};
  }
  bool operator==(const ComponentStats&) const = default;
};

struct LabelRun {
  std::int32_t x_begin;  // first voxel of the run
  std::int32_t x_end;    // one past its last voxel
  std::uint32_t label;   // 1..N
  bool operator==(const LabelRun&) const = default;
};

// The labelled mask as runs: row (z, y) holds runs[row_start[z·ny + y] .. row_start[z·ny + y + 1]), sorted by x.
struct RunLabels {
  Shape shape{};
  Spacing spacing{};                 // of the labelled view
  Offset origin{};                   // the labelled view's offset in its parent
  Connectivity connectivity = Connectivity::c26;
  index_t n_components = 0;
  std::vector<index_t, detail::LargeAllocator<index_t>> row_start;  // nz·ny + 1 entries
  std::vector<LabelRun, detail::LargeAllocator<LabelRun>> runs;
  std::vector<ComponentStats> stats;  // stats[l − 1] describes label l

  index_t n_runs() const { return static_cast<index_t>(runs.size()); }
  std::span<const LabelRun> row_runs(index_t z, index_t y) const {
    const index_t r = z * shape.ny + y;
    return {runs.data() + row_start[r], static_cast<std::size_t>(row_start[r + 1] - row_start[r])};
  }
  const ComponentStats& component(std::uint32_t label) const { return stats.at(label - 1); }
  std::size_t bytes() const;  // memory held by the vectors
};

// Labels the foreground of `mask` into runs with statistics. Throws ParameterError when nx > 2³¹ − 1 or `c` is not
// 6, 18 or 26, and ResourceError when the runs cannot be allocated or, naming the count, when the component count
// would not fit the uint32 label.
RunLabels label_runs(MaskView mask, Connectivity c = Connectivity::c26);

// A label volume with its count and statistics.
struct Labels {
  Volume<std::uint32_t> labels;  // same shape, spacing and offset as the mask
  index_t n_components = 0;
  std::vector<ComponentStats> stats;
};
// label_runs + painting into a uint32 volume (4 bytes per voxel more).
Labels label(MaskView mask, Connectivity c = Connectivity::c26);

// Writes the labels of the box [box_lo, box_lo + out.shape()) (local voxel indices of the labelled volume) into
// `out`, background 0. T is std::uint16_t or std::uint32_t; for uint16 throws ResourceError, naming the count, when
// rl has more than 65535 components (whatever the box holds). Throws ParameterError when the box does not fit.
template <class T>
void paint_labels(const RunLabels& rl, VolumeView<T> out, Offset box_lo = {});
// The whole label volume, or the box [box_lo, box_lo + box), as a new volume (offset = origin + box_lo, spacing kept).
// T is std::uint16_t or std::uint32_t, with paint_labels' errors.
template <class T = std::uint32_t>
Volume<T> label_volume(const RunLabels& rl);
template <class T = std::uint32_t>
Volume<T> label_volume(const RunLabels& rl, Offset box_lo, Shape box);
// The indicator (1 inside, 0 elsewhere) of component `label` over the box [box_lo, box_lo + out.shape()).
// ParameterError when the box does not fit; a label outside 1..N paints all 0.
void paint_component(const RunLabels& rl, std::uint32_t label, VolumeView<std::uint8_t> out, Offset box_lo);
// Component `label` alone on its bounding box grown by pad_vox on every side (clipped to the volume);
// offset = origin + box corner. Throws ParameterError for a label outside 1..N or pad_vox < 0.
Mask component_mask(const RunLabels& rl, std::uint32_t label, index_t pad_vox = 0);

// Drops the components with fewer than min_voxels voxels and renumbers the rest 1..M in their previous order.
// ParameterError when min_voxels < 0.
RunLabels remove_small_components(const RunLabels& rl, index_t min_voxels);
// The same on a label volume (labels 1..n_components, in place); returns M. ParameterError as component_stats.
index_t remove_small_components(VolumeView<std::uint32_t> labels, index_t n_components, index_t min_voxels);

// Statistics of labels 1..n_components of a label volume (labels above n_components throw ParameterError).
std::vector<ComponentStats> component_stats(VolumeView<const std::uint32_t> labels, index_t n_components);

}  // namespace ct
