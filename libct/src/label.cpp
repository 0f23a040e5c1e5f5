// Connected components on runs: see label.hpp for the conventions, the algorithm and the memory figures.
#include "ct/label.hpp"

#include <algorithm>
#include <cstring>
#include <limits>
#include <memory>
#include <new>
#include <string>
#include <type_traits>

#include <sys/mman.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <cstdlib>

#include <fmt/core.h>
#include <omp.h>

namespace ct {

namespace {

constexpr index_t kMaxLabel = std::numeric_limits<std::uint32_t>::max();
// Below this many voxels per thread a parallel region costs more than it saves (and far more on a loaded machine).
constexpr index_t kMinVoxelsPerThread = index_t(1) << 16;

// ---- run extraction --------------------------------------------------------------------------------------------

// Bit j set iff p[j] != 0, for j < 64 (the next 64 bytes).
inline std::uint64_t foreground_bits(const std::uint8_t* p) {
#if defined(__SSE2__)
  const __m128i zero = _mm_setzero_si128();
  std::uint64_t bg = 0;
  for (int q = 0; q < 4; ++q) {
    const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(p + 16 * q));
    bg |= std::uint64_t(std::uint32_t(_mm_movemask_epi8(_mm_cmpeq_epi8(v, zero)))) << (16 * q);
  }
  return ~bg;
#else
  std::uint64_t f = 0;
  for (int j = 0; j < 64; ++j) f |= std::uint64_t(p[j] != 0) << j;
  return f;
#endif
}
// The same for the last n < 64 bytes of a row (bits n..63 clear).
inline std::uint64_t foreground_bits_tail(const std::uint8_t* p, index_t n) {
  std::uint64_t f = 0;
  for (index_t j = 0; j < n; ++j) f |= std::uint64_t(p[j] != 0) << j;
  return f;
}

// Calls emit(x_begin, x_end) for each maximal foreground run of one row, in x order; returns how many.
// The row is read 64 voxels at a time as a bit mask; run starts are the 0→1 steps, run ends the 1→0 steps.
template <class Emit>
inline index_t scan_row(const std::uint8_t* p, index_t nx, Emit&& emit) {
  index_t n = 0, begin = 0, k = 0;
  std::uint64_t carry = 0;  // 1 when voxel k − 1 is foreground
  auto word = [&](std::uint64_t f) {
    const std::uint64_t prev = (f << 1) | carry;
    std::uint64_t starts = f & ~prev, ends = ~f & prev;
    carry = f >> 63;
    if constexpr (std::is_invocable_v<Emit, index_t, index_t>) {
      // starts and ends alternate along x; take them in order
      while (starts | ends) {
        const std::uint64_t low_s = starts & (0 - starts), low_e = ends & (0 - ends);
        if (low_s && (!low_e || low_s < low_e)) {
          begin = k + __builtin_ctzll(starts);
          starts ^= low_s;
        } else {
          emit(begin, k + index_t(__builtin_ctzll(ends)));
          ends ^= low_e;
          ++n;
        }
      }
    }
    if constexpr (!std::is_invocable_v<Emit, index_t, index_t>) n += __builtin_popcountll(f & ~prev);
  };
  for (; k + 64 <= nx; k += 64) word(foreground_bits(p + k));
  word(foreground_bits_tail(p + k, nx - k));  // also closes a run open at the row's end
  return n;
}
struct CountOnly {};  // scan_row(p, nx, CountOnly{}) only counts

constexpr std::size_t kHugePage = std::size_t(2) << 20;
constexpr std::size_t kLargeBlock = std::size_t(4) << 20;

// Asks for transparent huge pages on the 2 MiB-aligned interior of a fresh, large, untouched buffer.
void advise_huge_pages(void* p, std::size_t bytes) {
  if (bytes < kLargeBlock) return;
  const auto lo = (reinterpret_cast<std::uintptr_t>(p) + kHugePage - 1) / kHugePage * kHugePage;
  const auto hi = (reinterpret_cast<std::uintptr_t>(p) + bytes) / kHugePage * kHugePage;
  if (hi > lo) (void)madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_HUGEPAGE);  // advice only: ignore failure
}

// ---- union-find over runs (root = smallest run index of the set) ----------------------------------------------

// Parents kept in the runs' own label field (run count < 2^32).
struct InPlaceParents {
  LabelRun* runs;
  index_t get(index_t i) const { return runs[i].label; }
  void set(index_t i, index_t p) { runs[i].label = static_cast<std::uint32_t>(p); }
};
// A separate 64-bit parent array (run count >= 2^32).
struct WideParents {
  std::uint64_t* parent;
  index_t get(index_t i) const { return static_cast<index_t>(parent[i]); }
  void set(index_t i, index_t p) { parent[i] = static_cast<std::uint64_t>(p); }
};

template <class P>
inline index_t find_root(P& s, index_t x) {
  for (;;) {  // path halving; parent(x) <= x always holds
    const index_t p = s.get(x);
    if (p == x) return x;
    const index_t g = s.get(p);
    if (g == p) return p;
    s.set(x, g);
    x = g;
  }
}
// Joins the runs [a0, a1) of a row with the runs [b0, b1) of an earlier neighbour row that touch them: shared x when
// widen == 0, x distance <= 1 when widen == 1 (diagonal neighbours along x).
template <class P>
inline void join_rows(P& s, const LabelRun* runs, index_t a0, index_t a1, index_t b0, index_t b1, index_t widen) {
  index_t i = a0, j = b0;
  index_t ra = -1;  // root of run i, once looked up
  while (i < a1 && j < b1) {
    const LabelRun& A = runs[i];
    const LabelRun& B = runs[j];
    if (index_t(B.x_begin) < index_t(A.x_end) + widen && index_t(B.x_end) + widen > index_t(A.x_begin)) {
      if (ra < 0) ra = find_root(s, i);
      const index_t rb = find_root(s, j);
      if (ra < rb) s.set(rb, ra);
      else if (rb < ra) {
        s.set(ra, rb);
        ra = rb;
      }
    }
    // The run that ends first cannot touch anything further along the other row (runs are >= 1 voxel apart).
    if (A.x_end <= B.x_end) {
      ++i;
      ra = -1;
    } else {
      ++j;
    }
  }
}

struct NeighbourRow {
  index_t dz, dy, widen;
};
// The earlier rows a row (z, y) can touch, for each connectivity (see the header).
std::vector<NeighbourRow> neighbour_rows(Connectivity c) {
  switch (c) {
    case Connectivity::c6: return {{0, -1, 0}, {-1, 0, 0}};
    case Connectivity::c18: return {{0, -1, 1}, {-1, -1, 0}, {-1, 0, 1}, {-1, 1, 0}};
    case Connectivity::c26: return {{0, -1, 1}, {-1, -1, 1}, {-1, 0, 1}, {-1, 1, 1}};
  }
  throw ParameterError("connectivity " + std::to_string(static_cast<int>(c)) + " (expected 6, 18 or 26)");
}

template <class P>
void union_runs(P& s, RunLabels& rl, const std::vector<index_t>& slab_z) {
  const index_t ny = rl.shape.ny;
  const auto nb = neighbour_rows(rl.connectivity);
  const LabelRun* runs = rl.runs.data();
  const index_t* rs = rl.row_start.data();
  auto join_row = [&](index_t z, index_t y, bool lower_plane_only, index_t z_min) {
    const index_t r = z * ny + y;
    if (rs[r] == rs[r + 1]) return;
    for (const NeighbourRow& n : nb) {
      if (lower_plane_only && n.dz == 0) continue;
      const index_t zz = z + n.dz, yy = y + n.dy;
      if (zz < z_min || yy < 0 || yy >= ny) continue;
      const index_t q = zz * ny + yy;
      join_rows(s, runs, rs[r], rs[r + 1], rs[q], rs[q + 1], n.widen);
    }
  };
  const index_t n_slabs = static_cast<index_t>(slab_z.size()) - 1;
  // Inside each slab: its own thread, touching only its own runs.
#pragma omp parallel for schedule(static, 1) if (n_slabs > 1)
  for (index_t t = 0; t < n_slabs; ++t)
    for (index_t z = slab_z[t]; z < slab_z[t + 1]; ++z)
      for (index_t y = 0; y < ny; ++y) join_row(z, y, false, slab_z[t]);
  // Across slab boundaries, serially in z order.
  for (index_t t = 1; t < n_slabs; ++t)
    for (index_t y = 0; y < ny; ++y) join_row(slab_z[t], y, true, 0);
}

// Raster-order pass: labels (root → next label, other runs → their parent's label) and statistics.
template <class P>
void number_runs(P& s, RunLabels& rl) {
  const index_t ny = rl.shape.ny;
  const index_t n_rows = rl.shape.nz * ny;
  index_t n = 0;
  for (index_t row = 0; row < n_rows; ++row) {
    const index_t z = row / ny, y = row % ny;
    for (index_t r = rl.row_start[row]; r < rl.row_start[row + 1]; ++r) {
      const index_t p = s.get(r);  // read before run r's label field is overwritten
      LabelRun& run = rl.runs[r];
      const index_t b = run.x_begin, e = run.x_end, len = e - b;
      ComponentStats* st;
      if (p == r) {  // at most kMaxLabel roots: checked before (wide) or implied by the run count
        ++n;
        run.label = static_cast<std::uint32_t>(n);
        st = &rl.stats.emplace_back();
        st->box_lo = {z, y, b};
        st->box_hi = {z + 1, y + 1, e};
      } else {
        run.label = rl.runs[p].label;  // p < r: already numbered
        st = &rl.stats[run.label - 1];
        st->box_lo.y = std::min(st->box_lo.y, y);
        st->box_lo.x = std::min(st->box_lo.x, b);
        st->box_hi.z = z + 1;
        st->box_hi.y = std::max(st->box_hi.y, y + 1);
        st->box_hi.x = std::max(st->box_hi.x, e);
      }
      st->voxels += len;
      st->sum_x += (b + e - 1) * len / 2;
      st->sum_y += y * len;
      st->sum_z += z * len;
    }
  }
  rl.n_components = n;
}

void check_box(const RunLabels& rl, Offset lo, Shape s, const char* what) {
  if (lo.z < 0 || lo.y < 0 || lo.x < 0 || s.nz < 0 || s.ny < 0 || s.nx < 0 || lo.z + s.nz > rl.shape.nz ||
      lo.y + s.ny > rl.shape.ny || lo.x + s.nx > rl.shape.nx)
    throw ParameterError(fmt::format("{}: box {} at ({}, {}, {}) does not fit in the labelled volume of shape {}", what,
                                     to_string(s), lo.z, lo.y, lo.x, to_string(rl.shape)));
}

// Fills one output row covering x in [x0, x0 + n) from the runs of one labelled row: value(run) inside, 0 outside.
template <class T, class F>
inline void fill_row(std::span<const LabelRun> runs, index_t x0, index_t n, T* dst, F&& value) {
  const index_t x1 = x0 + n;
  auto it = std::partition_point(runs.begin(), runs.end(), [&](const LabelRun& r) { return r.x_end <= x0; });
  index_t cur = x0;
  for (; it != runs.end() && it->x_begin < x1; ++it) {
    const index_t b = std::max<index_t>(it->x_begin, x0), e = std::min<index_t>(it->x_end, x1);
    std::fill(dst + (cur - x0), dst + (b - x0), T(0));
    std::fill(dst + (b - x0), dst + (e - x0), value(*it));
    cur = e;
  }
  std::fill(dst + (cur - x0), dst + n, T(0));
}

}  // namespace

namespace detail {
void* large_alloc(std::size_t bytes) {
  if (bytes < kLargeBlock) return ::operator new(bytes);
  const std::size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
  void* p = std::aligned_alloc(kHugePage, rounded);
  if (!p) throw std::bad_alloc();
  advise_huge_pages(p, rounded);
  return p;
}
void large_free(void* p, std::size_t bytes) noexcept {
  if (bytes < kLargeBlock) ::operator delete(p);
  else std::free(p);
}
}  // namespace detail

Connectivity connectivity_from_int(int n) {
  if (n == 6) return Connectivity::c6;
  if (n == 18) return Connectivity::c18;
  if (n == 26) return Connectivity::c26;
  throw ParameterError(fmt::format("connectivity {} (expected 6, 18 or 26)", n));
}

std::size_t RunLabels::bytes() const {
  return row_start.capacity() * sizeof(index_t) + runs.capacity() * sizeof(LabelRun) +
         stats.capacity() * sizeof(ComponentStats);
}

RunLabels label_runs(MaskView mask, Connectivity c) {
  (void)neighbour_rows(c);  // validates c
  RunLabels rl;
  rl.shape = mask.shape();
  rl.spacing = mask.spacing();
  rl.origin = mask.offset();
  rl.connectivity = c;
  const index_t nz = rl.shape.nz, ny = rl.shape.ny, nx = rl.shape.nx;
  if (nx > std::numeric_limits<std::int32_t>::max())
    throw ParameterError(fmt::format("label_runs: nx = {} exceeds the run coordinate range (at most {})", nx,
                                     std::numeric_limits<std::int32_t>::max()));
  const index_t n_rows = nz * ny;
  try {
    rl.row_start.assign(static_cast<std::size_t>(n_rows + 1), 0);
  } catch (const std::bad_alloc&) {
    throw ResourceError(fmt::format("label_runs: cannot allocate the row index of {} rows", n_rows));
  }
  if (n_rows == 0 || nx == 0) return rl;

  // Slabs of z, one per thread; the result does not depend on this split.
  const index_t n_slabs = std::max<index_t>(
      1, std::min({index_t(omp_get_max_threads()), nz, rl.shape.size() / kMinVoxelsPerThread}));
  std::vector<index_t> slab_z(static_cast<std::size_t>(n_slabs + 1));
  for (index_t t = 0; t <= n_slabs; ++t) slab_z[t] = nz * t / n_slabs;

  // 1. Runs: counted per row, then written once in place (runs numbered in raster order).
  index_t* rs = rl.row_start.data();
#pragma omp parallel for schedule(static, 1) if (n_slabs > 1)
  for (index_t t = 0; t < n_slabs; ++t)
    for (index_t z = slab_z[t]; z < slab_z[t + 1]; ++z)
      for (index_t y = 0; y < ny; ++y) rs[z * ny + y + 1] = scan_row(mask.row(z, y), nx, CountOnly{});
  for (index_t r = 0; r < n_rows; ++r) rs[r + 1] += rs[r];
  const index_t n_runs = rs[n_rows];
  const bool wide = n_runs > kMaxLabel;
  try {
    rl.runs.resize(static_cast<std::size_t>(n_runs));
  } catch (const std::bad_alloc&) {
    throw ResourceError(fmt::format("label_runs: cannot allocate {} runs ({} bytes)", n_runs,
                                    n_runs * index_t(sizeof(LabelRun))));
  }
  LabelRun* runs = rl.runs.data();
#pragma omp parallel for schedule(static, 1) if (n_slabs > 1)
  for (index_t t = 0; t < n_slabs; ++t) {
    index_t r = rs[slab_z[t] * ny];
    for (index_t z = slab_z[t]; z < slab_z[t + 1]; ++z)
      for (index_t y = 0; y < ny; ++y)
        scan_row(mask.row(z, y), nx, [&](index_t b, index_t e) {
          // the label field holds the union-find parent (itself) until the numbering pass
          runs[r] = LabelRun{static_cast<std::int32_t>(b), static_cast<std::int32_t>(e),
                             wide ? 0u : static_cast<std::uint32_t>(r)};
          ++r;
        });
  }

  // 2.–3. Union-find and numbering.
  if (!wide) {
    InPlaceParents s{rl.runs.data()};
    union_runs(s, rl, slab_z);
    number_runs(s, rl);
  } else {
    std::unique_ptr<std::uint64_t[]> parent(new (std::nothrow) std::uint64_t[static_cast<std::size_t>(n_runs)]);
    if (!parent) throw ResourceError(fmt::format("label_runs: cannot allocate the parents of {} runs", n_runs));
#pragma omp parallel for schedule(static) if (n_slabs > 1)
    for (index_t r = 0; r < n_runs; ++r) parent[r] = static_cast<std::uint64_t>(r);
    WideParents s{parent.get()};
    union_runs(s, rl, slab_z);
    index_t roots = 0;
    for (index_t r = 0; r < n_runs; ++r) roots += s.get(r) == r;
    if (roots > kMaxLabel)
      throw ResourceError(fmt::format("label_runs: {} components do not fit the uint32 label type (at most {})", roots,
                                      kMaxLabel));
    number_runs(s, rl);
  }
  return rl;
}

Labels label(MaskView mask, Connectivity c) {
  RunLabels rl = label_runs(mask, c);
  Labels out;
  out.labels = label_volume<std::uint32_t>(rl);
  out.n_components = rl.n_components;
  out.stats = std::move(rl.stats);
  return out;
}

template <class T>
Volume<T> label_volume(const RunLabels& rl) {
  return label_volume<T>(rl, Offset{}, rl.shape);
}
template <class T>
Volume<T> label_volume(const RunLabels& rl, Offset box_lo, Shape box) {
  check_box(rl, box_lo, box, "label_volume");
  Volume<T> v = Volume<T>::uninitialized(box, rl.spacing,
                                         {rl.origin.z + box_lo.z, rl.origin.y + box_lo.y, rl.origin.x + box_lo.x});
  advise_huge_pages(v.data(), v.bytes());
  paint_labels<T>(rl, v.view(), box_lo);
  return v;
}
template Volume<std::uint16_t> label_volume<std::uint16_t>(const RunLabels&);
template Volume<std::uint32_t> label_volume<std::uint32_t>(const RunLabels&);
template Volume<std::uint16_t> label_volume<std::uint16_t>(const RunLabels&, Offset, Shape);
template Volume<std::uint32_t> label_volume<std::uint32_t>(const RunLabels&, Offset, Shape);

template <class T>
void paint_labels(const RunLabels& rl, VolumeView<T> out, Offset lo) {
  static_assert(std::is_same_v<T, std::uint16_t> || std::is_same_v<T, std::uint32_t>);
  check_box(rl, lo, out.shape(), "paint_labels");
  if (static_cast<std::uint64_t>(rl.n_components) > std::numeric_limits<T>::max())
    throw ResourceError(fmt::format("paint_labels: {} components do not fit a {}-bit label volume (at most {})",
                                    rl.n_components, 8 * sizeof(T), std::numeric_limits<T>::max()));
  const index_t nz = out.nz(), ny = out.ny(), nx = out.nx();
#pragma omp parallel for schedule(static) if (nz > 1 && nz * ny * nx > 2 * kMinVoxelsPerThread)
  for (index_t i = 0; i < nz; ++i)
    for (index_t j = 0; j < ny; ++j)
      fill_row(rl.row_runs(lo.z + i, lo.y + j), lo.x, nx, out.row(i, j),
               [](const LabelRun& r) { return static_cast<T>(r.label); });
}
template void paint_labels<std::uint16_t>(const RunLabels&, VolumeView<std::uint16_t>, Offset);
template void paint_labels<std::uint32_t>(const RunLabels&, VolumeView<std::uint32_t>, Offset);

void paint_component(const RunLabels& rl, std::uint32_t label, VolumeView<std::uint8_t> out, Offset lo) {
  check_box(rl, lo, out.shape(), "paint_component");
  const index_t nz = out.nz(), ny = out.ny(), nx = out.nx();
  for (index_t i = 0; i < nz; ++i)
    for (index_t j = 0; j < ny; ++j)
      fill_row(rl.row_runs(lo.z + i, lo.y + j), lo.x, nx, out.row(i, j),
               [label](const LabelRun& r) { return static_cast<std::uint8_t>(r.label == label ? 1 : 0); });
}

Mask component_mask(const RunLabels& rl, std::uint32_t label, index_t pad) {
  if (label < 1 || index_t(label) > rl.n_components)
    throw ParameterError(fmt::format("component_mask: label {} (expected 1..{})", label, rl.n_components));
  if (pad < 0) throw ParameterError(fmt::format("component_mask: pad_vox = {} (expected >= 0)", pad));
  const ComponentStats& st = rl.component(label);
  const Offset lo{std::max<index_t>(0, st.box_lo.z - pad), std::max<index_t>(0, st.box_lo.y - pad),
                  std::max<index_t>(0, st.box_lo.x - pad)};
  const Offset hi{std::min(rl.shape.nz, st.box_hi.z + pad), std::min(rl.shape.ny, st.box_hi.y + pad),
                  std::min(rl.shape.nx, st.box_hi.x + pad)};
  Mask m = Mask::uninitialized({hi.z - lo.z, hi.y - lo.y, hi.x - lo.x}, rl.spacing,
                               {rl.origin.z + lo.z, rl.origin.y + lo.y, rl.origin.x + lo.x});
  paint_component(rl, label, m.view(), lo);
  return m;
}

RunLabels remove_small_components(const RunLabels& rl, index_t min_voxels) {
  if (min_voxels < 0)
    throw ParameterError(fmt::format("remove_small_components: min_voxels = {} (expected >= 0)", min_voxels));
  RunLabels out;
  out.shape = rl.shape;
  out.spacing = rl.spacing;
  out.origin = rl.origin;
  out.connectivity = rl.connectivity;
  std::vector<std::uint32_t> relabel(static_cast<std::size_t>(rl.n_components + 1), 0);
  index_t m = 0, kept_runs = 0;
  for (index_t l = 1; l <= rl.n_components; ++l)
    if (rl.stats[l - 1].voxels >= min_voxels) {
      relabel[l] = static_cast<std::uint32_t>(++m);
      out.stats.push_back(rl.stats[l - 1]);
    }
  for (const LabelRun& r : rl.runs) kept_runs += relabel[r.label] != 0;
  out.n_components = m;
  out.runs.reserve(static_cast<std::size_t>(kept_runs));
  out.row_start.resize(rl.row_start.size());
  out.row_start[0] = 0;
  const index_t n_rows = static_cast<index_t>(rl.row_start.size()) - 1;
  for (index_t row = 0; row < n_rows; ++row) {
    for (index_t r = rl.row_start[row]; r < rl.row_start[row + 1]; ++r)
      if (const std::uint32_t nl = relabel[rl.runs[r].label])
        out.runs.push_back({rl.runs[r].x_begin, rl.runs[r].x_end, nl});
    out.row_start[row + 1] = static_cast<index_t>(out.runs.size());
  }
  return out;
}

index_t remove_small_components(VolumeView<std::uint32_t> labels, index_t n_components, index_t min_voxels) {
  if (min_voxels < 0)
    throw ParameterError(fmt::format("remove_small_components: min_voxels = {} (expected >= 0)", min_voxels));
  std::vector<ComponentStats> st = component_stats(labels, n_components);
  std::vector<std::uint32_t> relabel(static_cast<std::size_t>(n_components + 1), 0);
  index_t m = 0;
  for (index_t l = 1; l <= n_components; ++l)
    if (st[l - 1].voxels >= min_voxels) relabel[l] = static_cast<std::uint32_t>(++m);
  const index_t nz = labels.nz(), ny = labels.ny(), nx = labels.nx();
#pragma omp parallel for schedule(static) if (nz > 1 && nz * ny * nx > 2 * kMinVoxelsPerThread)
  for (index_t i = 0; i < nz; ++i)
    for (index_t j = 0; j < ny; ++j) {
      std::uint32_t* p = labels.row(i, j);
      for (index_t k = 0; k < nx; ++k) p[k] = relabel[p[k]];
    }
  return m;
}

std::vector<ComponentStats> component_stats(VolumeView<const std::uint32_t> labels, index_t n_components) {
  if (n_components < 0 || n_components > kMaxLabel)
    throw ParameterError(fmt::format("component_stats: n_components = {} (expected 0..{})", n_components, kMaxLabel));
  std::vector<ComponentStats> st(static_cast<std::size_t>(n_components));
  for (auto& s : st) {
    s.box_lo = {std::numeric_limits<index_t>::max(), std::numeric_limits<index_t>::max(),
                std::numeric_limits<index_t>::max()};
    s.box_hi = {0, 0, 0};
  }
  for (index_t i = 0; i < labels.nz(); ++i)
    for (index_t j = 0; j < labels.ny(); ++j) {
      const std::uint32_t* p = labels.row(i, j);
      for (index_t k = 0; k < labels.nx(); ++k) {
        const std::uint32_t l = p[k];
        if (l == 0) continue;
        if (index_t(l) > n_components)
          throw ParameterError(fmt::format("component_stats: label {} at (z, y, x) = ({}, {}, {}) exceeds "
                                           "n_components = {}",
                                           l, i, j, k, n_components));
        ComponentStats& s = st[l - 1];
        ++s.voxels;
        s.sum_x += k;
        s.sum_y += j;
        s.sum_z += i;
        s.box_lo = {std::min(s.box_lo.z, i), std::min(s.box_lo.y, j), std::min(s.box_lo.x, k)};
        s.box_hi = {std::max(s.box_hi.z, i + 1), std::max(s.box_hi.y, j + 1), std::max(s.box_hi.x, k + 1)};
      }
    }
  for (auto& s : st)
    if (s.voxels == 0) s.box_lo = s.box_hi = {0, 0, 0};  // an absent label: empty box at the origin
  return st;
}

}  // namespace ct
