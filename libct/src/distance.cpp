// Exact Euclidean distance transform (Felzenszwalb & Huttenlocher 2012) and the erosion built on it.
// Conventions, units and memory are stated in ct/distance.hpp.
#include "ct/distance.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include <fmt/core.h>
#include <omp.h>
#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace ct {

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
// Columns handled together by the y and z passes: they are gathered from the volume into contiguous lines (B
// consecutive floats per row or slice = whole cache lines), transformed, and scattered back.
// 16 measured best at 512³ (z pass: 8 → 0.69 s, 16 → 0.55 s, 32 → 0.83 s, 64 → 1.27 s of CPU, one thread): a block
// of 16 lines of 512 floats (32 KiB) stays in L1 while it is transformed.
constexpr index_t kBlock = 16;
// The erosion's z blocks hold at least this many slices (see Eroder).
constexpr index_t kMinBlock = 16;

struct Weights {
  double wx = 1, wy = 1, wz = 1;  // (spacing / unit)² per axis
  double unit2 = 1;               // unit² in mm² (the smallest spacing squared)
};

void check_spacing(const Spacing& s, const char* where) {
  for (double v : {s.z_mm, s.y_mm, s.x_mm})
    if (!(v > 0.0) || !std::isfinite(v))
      throw ParameterError(
          fmt::format("{}: spacing (z, y, x) = ({}, {}, {}) mm must be finite and > 0", where, s.z_mm, s.y_mm, s.x_mm));
}

Weights weights_of(const Spacing& s) {
  const double u = std::min({s.z_mm, s.y_mm, s.x_mm});
  Weights w;
  w.wx = (s.x_mm / u) * (s.x_mm / u);
  w.wy = (s.y_mm / u) * (s.y_mm / u);
  w.wz = (s.z_mm / u) * (s.z_mm / u);
  w.unit2 = u * u;
  return w;
}

// What the last pass does with a squared distance d (in units²) before storing it.
struct StoreSq {  // intermediate passes, or the squared transform: d · scale
  double scale = 1.0;
  float operator()(double d) const { return static_cast<float>(d * scale); }
};
struct StoreRoot {  // the distance: sqrt(d · scale)
  double scale = 1.0;
  float operator()(double d) const { return static_cast<float>(std::sqrt(d * scale)); }
};

// Per-thread working memory of the lower envelope of one line (n + 1 entries each) and the gathered block.
struct Scratch {
  std::vector<double> v, f, h, zn, zd;  // the envelope: apex positions and values, f + w v², left boundaries
  std::vector<float> block;             // kBlock gathered lines
  void reserve(index_t n) {
    if (static_cast<index_t>(v.size()) < n + 1)
      for (auto* a : {&v, &f, &h, &zn, &zd}) a->resize(static_cast<std::size_t>(n + 1));
    if (static_cast<index_t>(block.size()) < kBlock * n) block.resize(kBlock * n);
  }
};

// Pass 1 (along x), from the mask row: d = (distance in voxels to the nearest 0 of the row)² · wx, then store(d);
// +inf when the row has no background. Values ≥ clamp are replaced by +inf (the erosion; clamp = inf otherwise).
// The row is walked run by run: background runs are skipped 8 bytes at a time and filled with 0, and in a
// foreground run [s, e) the distance is min(q − s + 1, e − q) (only the sides bounded by a zero count).
template <class Store>
void x_pass(const std::uint8_t* m, float* out, index_t nx, double wx, double clamp, const Store& store) {
  index_t k = 0;
  while (k < nx) {
    const index_t a = k;
    for (std::uint64_t word; k + 8 <= nx; k += 8) {
      std::memcpy(&word, m + k, 8);
      if (word != 0) break;
    }
    while (k < nx && m[k] == 0) ++k;
    std::fill(out + a, out + k, 0.0f);
    if (k == nx) break;
    const index_t s = k;
    while (k < nx && m[k] != 0) ++k;
    const index_t e = k;
    // sides without a zero (the row's ends) are as far as the row is long: they never win unless both are missing
    const double big = static_cast<double>(4 * nx + 4);
    const double left = s > 0 ? static_cast<double>(s - 1) : -big;  // position of the zero before the run
    const double right = e < nx ? static_cast<double>(e) : big;     // position of the zero after it
    if (s == 0 && e == nx) {
      std::fill(out + s, out + e, kInf);
      break;
    }
    for (index_t q = s; q < e; ++q) {
      const double x = static_cast<double>(q);
      const double d = std::min(x - left, right - x);
      const double d2 = d * d * wx;
      out[q] = d2 < clamp ? store(d2) : kInf;
    }
  }
}

// The lower envelope of the parabolas p ↦ f[p] + w (q − p)² over p ∈ [lo, hi] (entries +inf are no parabola),
// evaluated at q ∈ [a, b) ⊂ [lo, hi] and written in place (the envelope keeps copies of the values it needs).
// Positions are taken relative to lo, so the numbers stay small. The abscissa where parabola q overtakes parabola v
// is N / (2w·D) with N = (f_q + w q²) − (f_v + w v²), D = q − v > 0; it is kept as the pair (N, D) and compared by
// cross-multiplication, so there is no division and, for integer inputs, no rounding at all.
template <class Store>
void envelope(float* f, index_t lo, index_t hi, index_t a, index_t b, double w, Scratch& s, const Store& store) {
  double* V = s.v.data();    // apex positions
  double* F = s.f.data();    // apex values
  double* H = s.h.data();    // f + w·v²
  double* ZN = s.zn.data();  // left boundary of parabola k: ZN[k] / (2w·ZD[k]), k ≥ 1
  double* ZD = s.zd.data();
  index_t k = -1;
  for (index_t p = lo; p <= hi; ++p) {
    const double fp = f[p];
    if (!(fp < static_cast<double>(kInf))) continue;
    const double q = static_cast<double>(p - lo);
    const double hq = fp + w * q * q;
    double N = 0, D = 1;
    while (k >= 0) {
      N = hq - H[k];
      D = q - V[k];
      if (k > 0 && N * ZD[k] <= ZN[k] * D) {  // q overtakes k before k overtook k − 1: k is never lowest
        --k;
        continue;
      }
      break;
    }
    ++k;
    V[k] = q;
    F[k] = fp;
    H[k] = hq;
    ZN[k] = N;
    ZD[k] = D;
  }
  if (k < 0) {
    for (index_t p = a; p < b; ++p) f[p] = kInf;
    return;
  }
  const double w2 = 2.0 * w;
  index_t j = 0;
  for (index_t p = a; p < b; ++p) {
    const double q = static_cast<double>(p - lo);
    while (j < k && ZN[j + 1] < w2 * q * ZD[j + 1]) ++j;
    const double dq = q - V[j];
    f[p] = store(F[j] + w * dq * dq);
  }
}

// Passes 2 and 3 on one contiguous line: each run of non-zero values is transformed with the zeros that bound it
// (a zero is background: no parabola beyond it can win on its other side). Zeros stay 0 (+0.0f: all bits zero, so
// background is skipped four values at a time).
template <class Store>
void line_pass(float* f, index_t n, double w, Scratch& s, const Store& store) {
  index_t i = 0;
  while (i < n) {
    for (std::uint64_t u[2]; i + 4 <= n; i += 4) {
      std::memcpy(u, f + i, 16);
      if ((u[0] | u[1]) != 0) break;
    }
    while (i < n && f[i] == 0.0f) ++i;
    if (i == n) break;
    const index_t a = i;
    while (i < n && f[i] != 0.0f) ++i;
    const index_t b = i;
    envelope(f, a > 0 ? a - 1 : a, b < n ? b : b - 1, a, b, w, s, store);
  }
}

// One strided pass over `count` columns starting at base (column c at base + c, element t at + t·stride, t < n):
// gather kBlock columns into contiguous lines, transform, scatter back.
template <class Store>
void strided_block_pass(float* base, index_t count, index_t n, index_t stride, double w, Scratch& s,
                        const Store& store) {
  float* buf = s.block.data();
  for (index_t c0 = 0; c0 < count; c0 += kBlock) {
    const index_t bw = std::min(kBlock, count - c0);
    float* src = base + c0;
    for (index_t t = 0; t < n; ++t) {
      const float* r = src + t * stride;
      for (index_t c = 0; c < bw; ++c) buf[c * n + t] = r[c];
    }
    for (index_t c = 0; c < bw; ++c) line_pass(buf + c * n, n, w, s, store);
    for (index_t t = 0; t < n; ++t) {
      float* r = src + t * stride;
      for (index_t c = 0; c < bw; ++c) r[c] = buf[c * n + t];
    }
  }
}

// Asks the kernel for transparent huge pages on a large fresh buffer (Linux, THP in "madvise" mode): its first touch
// then costs one fault per 2 MiB instead of one per 4 KiB, which on this VM was ~20 % of the whole transform.
void advise_huge_pages(void* p, std::size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  constexpr std::uintptr_t huge = std::uintptr_t(2) << 20;
  const std::uintptr_t a = (reinterpret_cast<std::uintptr_t>(p) + huge - 1) & ~(huge - 1);
  const std::uintptr_t b = (reinterpret_cast<std::uintptr_t>(p) + bytes) & ~(huge - 1);
  if (b > a) madvise(reinterpret_cast<void*>(a), b - a, MADV_HUGEPAGE);
#else
  (void)p;
  (void)bytes;
#endif
}

template <class Final>
Volume<float> edt_sq_impl(MaskView mask, Spacing spacing, Final final_store) {
  check_spacing(spacing, "distance_transform");
  Volume<float> out = Volume<float>::uninitialized(mask.shape(), spacing, mask.offset());
  if (mask.size() == 0) return out;
  advise_huge_pages(out.data(), out.bytes());
  const index_t nz = mask.nz(), ny = mask.ny(), nx = mask.nx();
  const Weights w = weights_of(spacing);
  final_store.scale = w.unit2;
  const StoreSq inter{1.0};
  const double no_clamp = std::numeric_limits<double>::infinity();
  float* o = out.data();
  const index_t slice = ny * nx;

  // Passes 1 and 2, one z-slice at a time (the slice stays in cache between them).
#pragma omp parallel
  {
    Scratch s;
    s.reserve(ny);
#pragma omp for schedule(dynamic, 1)
    for (index_t i = 0; i < nz; ++i) {
      float* sl = o + i * slice;
      for (index_t j = 0; j < ny; ++j) {
        if (ny == 1 && nz == 1)
          x_pass(mask.row(i, j), sl + j * nx, nx, w.wx, no_clamp, final_store);
        else
          x_pass(mask.row(i, j), sl + j * nx, nx, w.wx, no_clamp, inter);
      }
      if (ny > 1) {
        if (nz == 1)
          strided_block_pass(sl, nx, ny, nx, w.wy, s, final_store);
        else
          strided_block_pass(sl, nx, ny, nx, w.wy, s, inter);
      }
    }
  }
  if (nz == 1) return out;
  // Pass 3 along z: work items are (row j, block of kBlock columns).
  const index_t nblocks = (nx + kBlock - 1) / kBlock;
#pragma omp parallel
  {
    Scratch s;
    s.reserve(nz);
#pragma omp for schedule(dynamic, 4)
    for (index_t t = 0; t < ny * nblocks; ++t) {
      const index_t j = t / nblocks, c0 = (t % nblocks) * kBlock;
      strided_block_pass(o + j * nx + c0, std::min(kBlock, nx - c0), nz, slice, w.wz, s, final_store);
    }
  }
  return out;
}

}  // namespace

Volume<float> distance_transform_sq(MaskView mask, Spacing spacing) { return edt_sq_impl(mask, spacing, StoreSq{}); }

Volume<float> distance_transform(MaskView mask, Spacing spacing) { return edt_sq_impl(mask, spacing, StoreRoot{}); }

// ---------------------------------------------------------------------------------------------------------------
// Erosion.

Eroder::Eroder(Shape shape, Radius r, Spacing spacing) : Eroder(shape, r, spacing, false) {}

Eroder::Eroder(Shape shape, Radius r, Spacing spacing, bool serial)
    : shape_(shape), spacing_(spacing), serial_(serial) {
  if (shape.nz < 0 || shape.ny < 0 || shape.nx < 0)
    throw ParameterError("Eroder: shape " + to_string(shape) + " has a negative extent");
  if (!(r.value >= 0.0))
    throw ParameterError(fmt::format("erode: radius must be ≥ 0 (or +inf), found {} {}", r.value,
                                     r.unit == Radius::Unit::mm ? "mm" : "vox"));
  Weights w;  // spacing treated as 1 on every axis for a radius in voxels
  if (r.unit == Radius::Unit::mm) {
    check_spacing(spacing, "erode (radius in mm)");
    w = weights_of(spacing);
  }
  // r2_: the smallest squared distance x (in units²) that is kept, i.e. with sqrt(x · unit²) ≥ r in double — the
  // test applied to scipy's distances — so that "x < r2_" is exactly "distance < r" (r = √5 keeps x = 5, although
  // √5·√5 > 5 in double). sqrt and the product are monotone, so the kept x form an interval [r2_, ∞).
  {
    const double u2 = w.unit2, rv = r.value;
    auto kept = [&](double x) { return std::sqrt(x * u2) >= rv; };
    double t = (rv / std::sqrt(u2)) * (rv / std::sqrt(u2));
    for (int it = 0; it < 64 && t > 0 && kept(std::nextafter(t, 0.0)); ++it) t = std::nextafter(t, 0.0);
    for (int it = 0; it < 64 && !kept(t); ++it) t = std::nextafter(t, std::numeric_limits<double>::infinity());
    if (!kept(t) || (t > 0 && kept(std::nextafter(t, 0.0))))
      throw ParameterError(fmt::format("erode: cannot place the radius {} on the squared-distance scale", rv));
    r2_ = t;
  }
  wx_ = w.wx;
  wy_ = w.wy;
  wz_ = w.wz;
  // R: the largest k with (k·sz)² < r² (a background voxel drops the voxels up to R slices away), at least 0 (it
  // drops itself), at most nz − 1 (nothing is farther apart).
  const index_t cap = std::max<index_t>(shape.nz - 1, 0);
  if (r2_ == std::numeric_limits<double>::infinity()) {
    reach_ = cap;
  } else {
    index_t k = static_cast<index_t>(std::min(std::sqrt(r2_ / wz_), static_cast<double>(cap) + 1.0));
    while (k > 0 && !(static_cast<double>(k) * static_cast<double>(k) * wz_ < r2_)) --k;
    while (k < cap && static_cast<double>(k + 1) * static_cast<double>(k + 1) * wz_ < r2_) ++k;
    reach_ = std::min(k, cap);
  }
  if (reach_ > std::numeric_limits<std::int16_t>::max() - 1)
    throw ParameterError(
        fmt::format("erode: the radius reaches {} slices along z, more than the 32766 supported", reach_));
  // Blocks of at least kMinBlock slices, so that a slab's slices are transformed several at a time (one per thread)
  // and the z recursions run once per block, not once per slice; a serial Eroder needs only R ≥ 1.
  block_ = std::max<index_t>(reach_, serial ? 1 : std::min<index_t>(kMinBlock, std::max<index_t>(shape.nz, 1)));
  const index_t sl = shape.ny * shape.nx;
  e_.resize(static_cast<std::size_t>(2 * block_ * sl));
  fwd_.assign(static_cast<std::size_t>(sl), std::int16_t(-1));
  bwd_.resize(static_cast<std::size_t>(sl));
}

std::size_t Eroder::window_bytes() const {
  return g_.size() * sizeof(float) + (e_.size() + fwd_.size() + bwd_.size()) * sizeof(std::int16_t);
}

namespace {
// The reach of a clamped 2D squared distance g: max{k ≥ 0 : g + k² wz < r2} (−1 if none), `bg` for background.
struct ReachOf {
  double r2, wz;
  index_t cap;
  std::int16_t bg;
  std::int16_t operator()(float gv) const {
    if (gv == 0.0f) return bg;
    const double d = gv;
    if (!(d < r2)) return -1;
    index_t k = static_cast<index_t>(std::min(std::sqrt((r2 - d) / wz), static_cast<double>(cap)));
    while (k > 0 && !(d + static_cast<double>(k) * static_cast<double>(k) * wz < r2)) --k;
    while (k < cap && d + static_cast<double>(k + 1) * static_cast<double>(k + 1) * wz < r2) ++k;
    return static_cast<std::int16_t>(k);
  }
};

// Columns [c0, c0 + bw) of a slice whose x pass is in g: gathered, y pass, turned into reaches in e.
void reach_columns(const float* g, std::int16_t* e, index_t ny, index_t nx, index_t c0, index_t bw, double wy,
                   const ReachOf& reach_of, Scratch& s) {
  float* buf = s.block.data();
  for (index_t t = 0; t < ny; ++t)
    for (index_t c = 0; c < bw; ++c) buf[c * ny + t] = g[t * nx + c0 + c];
  if (ny > 1)
    for (index_t c = 0; c < bw; ++c) line_pass(buf + c * ny, ny, wy, s, StoreSq{1.0});
  for (index_t t = 0; t < ny; ++t)
    for (index_t c = 0; c < bw; ++c) e[t * nx + c0 + c] = reach_of(buf[c * ny + t]);
}
}  // namespace

// Reaches of `count` consecutive slices of a slab (slice t → e[t·ny·nx ...]): the x pass clamped at r² into a float
// slice, then the y pass in column blocks whose squared distances become reaches instead of being scattered back.
// Several slices: one per thread at a time (each thread its own float slice); one slice: its rows and column
// blocks are shared among the threads.
void Eroder::slices_reach(MaskView slab, index_t first, index_t count, std::int16_t* e) {
  const index_t ny = shape_.ny, nx = shape_.nx, sl = ny * nx;
  if (count <= 0 || sl == 0) return;
  const ReachOf reach_of{r2_, wz_, reach_, static_cast<std::int16_t>(reach_)};
  const index_t nblocks = (nx + kBlock - 1) / kBlock;
  const StoreSq inter{1.0};
  const int threads = serial_ ? 1 : std::max(1, omp_get_max_threads());
  if (count == 1 || threads == 1) {
    if (g_.size() < static_cast<std::size_t>(sl)) g_.resize(static_cast<std::size_t>(sl));
    float* g = g_.data();
    for (index_t t = 0; t < count; ++t) {
      const MaskView slice = slab.slab(first + t, 1);
      std::int16_t* et = e + t * sl;
#pragma omp parallel if (!serial_ && sl >= 16384)
      {
        Scratch s;
        s.reserve(ny);
#pragma omp for schedule(static)
        for (index_t j = 0; j < ny; ++j) x_pass(slice.row(0, j), g + j * nx, nx, wx_, r2_, inter);
#pragma omp for schedule(dynamic, 1)
        for (index_t b = 0; b < nblocks; ++b)
          reach_columns(g, et, ny, nx, b * kBlock, std::min(kBlock, nx - b * kBlock), wy_, reach_of, s);
      }
    }
    return;
  }
  if (g_.size() < static_cast<std::size_t>(sl * threads)) g_.resize(static_cast<std::size_t>(sl * threads));
#pragma omp parallel num_threads(threads)
  {
    Scratch s;
    s.reserve(ny);
    float* g = g_.data() + static_cast<index_t>(omp_get_thread_num()) * sl;
#pragma omp for schedule(dynamic, 1)
    for (index_t t = 0; t < count; ++t) {
      const MaskView slice = slab.slab(first + t, 1);
      for (index_t j = 0; j < ny; ++j) x_pass(slice.row(0, j), g + j * nx, nx, wx_, r2_, inter);
      for (index_t b = 0; b < nblocks; ++b)
        reach_columns(g, e + t * sl, ny, nx, b * kBlock, std::min(kBlock, nx - b * kBlock), wy_, reach_of, s);
    }
  }
}

// Emits the `count0` slices of block 0 (starting at block_start_), given the `count1` slices of block 1 held after
// it. With B(i) = max_{j ≥ i} e_j − (j − i) (backward) and C(i) = max(C(i−1) − 1, B(i)) = max_j e_j − |i − j|,
// voxel i is kept iff C(i) < 0.
static void finalize_block(std::int16_t* e0, const std::int16_t* e1, index_t count0, index_t count1, index_t sl,
                           std::int16_t* fwd, std::int16_t* bwd, std::uint8_t* out, index_t w0, index_t w1,
                           bool parallel) {
#pragma omp parallel for schedule(static) if (parallel)
  for (index_t p0 = 0; p0 < sl; p0 += 4096) {
    const index_t p1 = std::min(sl, p0 + 4096);
    // backward recursion over block 1, from its end (nothing beyond it can reach block 0)
    for (index_t p = p0; p < p1; ++p) bwd[p] = -1;
    for (index_t t = count1 - 1; t >= 0; --t) {
      const std::int16_t* et = e1 + t * sl;
      for (index_t p = p0; p < p1; ++p) bwd[p] = std::max<std::int16_t>(std::int16_t(bwd[p] - 1), et[p]);
    }
    // backward recursion over block 0, in place: e0 becomes B
    for (index_t t = count0 - 1; t >= 0; --t) {
      std::int16_t* et = e0 + t * sl;
      for (index_t p = p0; p < p1; ++p) {
        const std::int16_t b = std::max<std::int16_t>(std::int16_t(bwd[p] - 1), et[p]);
        bwd[p] = b;
        et[p] = b;
      }
    }
    // forward: C(i) = max(C(i − 1) − 1, B(i)); keep iff C < 0 (written for the slices w0 ≤ t < w1 only)
    for (index_t t = 0; t < count0; ++t) {
      const std::int16_t* et = e0 + t * sl;
      std::uint8_t* ot = out + t * sl;
      const bool write = t >= w0 && t < w1;
      for (index_t p = p0; p < p1; ++p) {
        const std::int16_t c = std::max<std::int16_t>(std::int16_t(fwd[p] - 1), et[p]);
        fwd[p] = c;
        if (write) ot[p] = c < 0 ? 1 : 0;
      }
    }
  }
}

void Eroder::emit(index_t count0, index_t count1, Sink sink) {
  const index_t sl = shape_.ny * shape_.nx;
  std::int16_t* e0 = e_.data() + static_cast<index_t>(head_) * block_ * sl;
  const std::int16_t* e1 = e_.data() + static_cast<index_t>(1 - head_) * block_ * sl;
  const index_t w0 = std::clamp<index_t>(sink.lo - block_start_, 0, count0);
  const index_t w1 = std::clamp<index_t>(sink.hi - block_start_, 0, count0);
  finalize_block(e0, e1, count0, count1, sl, fwd_.data(), bwd_.data(), sink.base + (block_start_ - sink.z0) * sl, w0,
                 w1, !serial_ && sl >= 16384);
  n_out_ += count0;
  block_start_ += count0;
  head_ ^= 1;
}

void Eroder::feed(MaskView slab, Sink sink) {
  const index_t sl = shape_.ny * shape_.nx;
  index_t s = 0;
  while (s < slab.nz()) {
    // the slices up to the end of the current block go in together
    const index_t rel = n_in_ - block_start_;  // 0 ≤ rel < 2·block_
    const index_t half = rel < block_ ? head_ : 1 - head_;
    const index_t count = std::min((rel < block_ ? block_ : 2 * block_) - rel, slab.nz() - s);
    slices_reach(slab, s, count, e_.data() + (half * block_ + rel % block_) * sl);
    n_in_ += count;
    s += count;
    if (n_in_ == block_start_ + 2 * block_) emit(block_, block_, sink);
  }
}

void Eroder::flush(Sink sink) {
  index_t held = n_in_ - block_start_;
  if (held > block_) {
    emit(block_, held - block_, sink);
    held -= block_;
  }
  if (held > 0) emit(held, 0, sink);
}

Mask Eroder::push(MaskView slab) {
  if (slab.ny() != shape_.ny || slab.nx() != shape_.nx)
    throw ParameterError("Eroder::push: slab of shape " + to_string(slab.shape()) + " does not match the volume " +
                         to_string(shape_) + " (ny, nx)");
  if (n_in_ + slab.nz() > shape_.nz)
    throw ParameterError(
        fmt::format("Eroder::push: {} slices fed, {} more exceed the volume's nz = {}", n_in_, slab.nz(), shape_.nz));
  const index_t after = n_in_ + slab.nz();
  const index_t blocks = std::max<index_t>(0, (after - block_start_) / block_ - 1);
  Mask out = Mask::uninitialized(Shape{blocks * block_, shape_.ny, shape_.nx}, spacing_, Offset{block_start_, 0, 0});
  advise_huge_pages(out.data(), out.bytes());
  feed(slab, Sink{out.data(), block_start_});
  return out;
}

Mask Eroder::finish() {
  if (n_in_ != shape_.nz)
    throw ParameterError(fmt::format("Eroder::finish: {} slices fed, the volume has nz = {}", n_in_, shape_.nz));
  Mask out =
      Mask::uninitialized(Shape{n_in_ - block_start_, shape_.ny, shape_.nx}, spacing_, Offset{block_start_, 0, 0});
  flush(Sink{out.data(), block_start_});
  return out;
}

// The whole volume is cut along z into one chunk per thread, each eroded by a serial Eroder fed the chunk plus R
// slices on either side (a slice depends only on the slices within ±R), writing only its own slices: one parallel
// region for the whole erosion, no barrier per block (they cost dearly on a loaded machine), and a window per
// thread. The result does not depend on the chunking.
Mask erode(MaskView mask, Radius r, Spacing spacing) {
  const Eroder probe(Shape{mask.nz(), 0, 0}, r, spacing);  // validates r and the spacing; gives R
  const index_t nz = mask.nz(), R = probe.reach();
  Mask out = Mask::uninitialized(mask.shape(), spacing, mask.offset());
  advise_huge_pages(out.data(), out.bytes());
  const index_t sl = mask.ny() * mask.nx();
  const index_t threads = std::max(1, omp_get_max_threads());
  const index_t chunks = std::clamp<index_t>(nz / std::max<index_t>(4 * R, 32), 1, threads);
  if (chunks == 1) {
    Eroder er(mask.shape(), r, spacing);
    er.feed(mask, Eroder::Sink{out.data(), 0});
    er.flush(Eroder::Sink{out.data(), 0});
    return out;
  }
#pragma omp parallel for schedule(static, 1) num_threads(static_cast<int>(chunks))
  for (index_t c = 0; c < chunks; ++c) {
    const index_t z0 = nz * c / chunks, z1 = nz * (c + 1) / chunks;
    const index_t lo = std::max<index_t>(0, z0 - R), hi = std::min(nz, z1 + R);
    Eroder er(Shape{hi - lo, mask.ny(), mask.nx()}, r, spacing, true);
    const Eroder::Sink sink{out.data() + lo * sl, 0, z0 - lo, z1 - lo};
    er.feed(mask.slab(lo, hi - lo), sink);
    er.flush(sink);
  }
  return out;
}

}  // namespace ct
