// Exact Euclidean distance transform (Felzenszwalb & Huttenlocher 2012) and the erosion built on it.
// Conventions, units and memory are stated in ct/distance.hpp.
#include "ct/distance.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <fmt/core.h>
#include <omp.h>

namespace ct {

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
// Columns handled together by the y and z passes: they are gathered from the volume into contiguous lines (B
// consecutive floats per row or slice = whole cache lines), transformed, and scattered back.
constexpr index_t kBlock = 32;

struct Weights {
  double wx = 1, wy = 1, wz = 1;  // (spacing / unit)² per axis
  double unit2 = 1;               // unit² in mm² (the smallest spacing squared)
};

void check_spacing(const Spacing& s, const char* where) {
  for (double v : {s.z_mm, s.y_mm, s.x_mm})
    if (!(v > 0.0) || !std::isfinite(v))
      throw ParameterError(fmt::format("{}: spacing (z, y, x) = ({}, {}, {}) mm must be finite and > 0", where, s.z_mm,
                                       s.y_mm, s.x_mm));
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
struct StoreSq {   // intermediate passes, or the squared transform: d · scale
  double scale = 1.0;
  float operator()(double d) const { return static_cast<float>(d * scale); }
};
struct StoreRoot {  // the distance: sqrt(d · scale)
  double scale = 1.0;
  float operator()(double d) const { return static_cast<float>(std::sqrt(d * scale)); }
};

// Per-thread working memory of the lower envelope of one line (n + 1 entries each) and the gathered block.
struct Scratch {
  std::vector<double> v, z, f;  // parabola apex positions, boundaries, apex values
  std::vector<float> block;     // kBlock gathered lines
  void reserve(index_t n) {
    if (static_cast<index_t>(v.size()) < n + 1) {
      v.resize(n + 1);
      z.resize(n + 2);
      f.resize(n + 1);
    }
    if (static_cast<index_t>(block.size()) < kBlock * n) block.resize(kBlock * n);
  }
};

// Pass 1 (along x), from the mask row: d = (distance in voxels to the nearest 0 of the row)² · wx, then store(d);
// +inf when the row has no background. Values ≥ clamp are replaced by +inf (the erosion; clamp = inf otherwise).
template <class Store>
void x_pass(const std::uint8_t* m, float* out, index_t nx, double wx, double clamp, const Store& store) {
  // forward: distance to the last zero at or before k; backward: min with the next zero at or after k.
  index_t last = -1;
  for (index_t k = 0; k < nx; ++k) {
    if (m[k] == 0) last = k;
    out[k] = last < 0 ? kInf : static_cast<float>(k - last);  // exact: integer < 2^24 for any real row
  }
  if (last < 0) return;  // no background in the row: all +inf
  index_t next = -1;
  for (index_t k = nx - 1; k >= 0; --k) {
    if (m[k] == 0) {
      next = k;
      out[k] = 0.0f;
      continue;
    }
    double d = out[k];  // may be +inf before the first zero
    if (next >= 0) d = std::min(d, static_cast<double>(next - k));
    const double d2 = d * d * wx;
    out[k] = d2 < clamp ? store(d2) : kInf;
  }
}

// The lower envelope of the parabolas p ↦ f[p] + w (q − p)² over p ∈ [lo, hi] (entries +inf are no parabola),
// evaluated at q ∈ [a, b) ⊂ [lo, hi] and written in place (the envelope keeps copies of the values it needs).
// Positions are taken relative to lo, so the numbers stay small.
template <class Store>
void envelope(float* f, index_t lo, index_t hi, index_t a, index_t b, double w, Scratch& s, const Store& store) {
  double* V = s.v.data();
  double* Z = s.z.data();
  double* F = s.f.data();
  const double inv2w = 0.5 / w;
  index_t k = -1;
  for (index_t p = lo; p <= hi; ++p) {
    const double fp = f[p];
    if (!(fp < static_cast<double>(kInf))) continue;
    const double q = static_cast<double>(p - lo);
    const double hq = fp + w * q * q;
    double x = -std::numeric_limits<double>::infinity();
    while (k >= 0) {
      // abscissa where parabola p overtakes parabola V[k]
      x = (hq - (F[k] + w * V[k] * V[k])) * inv2w / (q - V[k]);
      if (x <= Z[k]) {
        --k;
        continue;
      }
      break;
    }
    if (k < 0) x = -std::numeric_limits<double>::infinity();
    ++k;
    V[k] = q;
    F[k] = fp;
    Z[k] = x;
  }
  if (k < 0) {
    for (index_t q = a; q < b; ++q) f[q] = kInf;
    return;
  }
  Z[k + 1] = std::numeric_limits<double>::infinity();
  index_t j = 0;
  for (index_t p = a; p < b; ++p) {
    const double q = static_cast<double>(p - lo);
    while (Z[j + 1] < q) ++j;
    const double dq = q - V[j];
    f[p] = store(F[j] + w * dq * dq);
  }
}

// Passes 2 and 3 on one contiguous line: each run of non-zero values is transformed with the zeros that bound it
// (a zero is background: no parabola beyond it can win on its other side). Zeros stay 0.
template <class Store>
void line_pass(float* f, index_t n, double w, Scratch& s, const Store& store) {
  index_t i = 0;
  while (i < n) {
    if (f[i] == 0.0f) {
      ++i;
      continue;
    }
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

template <class Final>
Volume<float> edt_sq_impl(MaskView mask, Spacing spacing, Final final_store) {
  check_spacing(spacing, "distance_transform");
  Volume<float> out = Volume<float>::uninitialized(mask.shape(), spacing, mask.offset());
  if (mask.size() == 0) return out;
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

Volume<float> distance_transform_sq(MaskView mask, Spacing spacing) {
  return edt_sq_impl(mask, spacing, StoreSq{});
}

Volume<float> distance_transform(MaskView mask, Spacing spacing) {
  return edt_sq_impl(mask, spacing, StoreRoot{});
}

// ---------------------------------------------------------------------------------------------------------------
// Erosion.

Eroder::Eroder(Shape shape, Radius r, Spacing spacing) : shape_(shape), spacing_(spacing) {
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
    throw ParameterError(fmt::format("erode: the radius reaches {} slices along z, more than the 32766 supported",
                                     reach_));
  block_ = std::max<index_t>(reach_, 1);
  const index_t sl = shape.ny * shape.nx;
  g_.resize(static_cast<std::size_t>(sl));
  e_.resize(static_cast<std::size_t>(2 * block_ * sl));
  fwd_.assign(static_cast<std::size_t>(sl), std::int16_t(-1));
  bwd_.resize(static_cast<std::size_t>(sl));
}

std::size_t Eroder::window_bytes() const {
  return g_.size() * sizeof(float) + (e_.size() + fwd_.size() + bwd_.size()) * sizeof(std::int16_t);
}

// One slice: x pass (clamped at r²) into g_, then the y pass in column blocks; instead of scattering the squared
// distances back, each gathered value becomes its reach e = max{k ≥ 0 : g + k² wz < r²} (−1 if none).
void Eroder::slice_reach(MaskView slice, std::int16_t* e) {
  const index_t ny = shape_.ny, nx = shape_.nx;
  float* g = g_.data();
  const StoreSq inter{1.0};
  const double r2 = r2_, wz = wz_;
  const index_t cap = reach_;
  const std::int16_t bg = static_cast<std::int16_t>(reach_);
  auto reach_of = [&](float gv) -> std::int16_t {
    if (gv == 0.0f) return bg;
    const double d = gv;
    if (!(d < r2)) return -1;
    index_t k = static_cast<index_t>(std::min(std::sqrt((r2 - d) / wz), static_cast<double>(cap)));
    while (k > 0 && !(d + static_cast<double>(k) * static_cast<double>(k) * wz < r2)) --k;
    while (k < cap && d + static_cast<double>(k + 1) * static_cast<double>(k + 1) * wz < r2) ++k;
    return static_cast<std::int16_t>(k);
  };
  const index_t nblocks = (nx + kBlock - 1) / kBlock;
#pragma omp parallel
  {
    Scratch s;
    s.reserve(ny);
#pragma omp for schedule(static)
    for (index_t j = 0; j < ny; ++j) x_pass(slice.row(0, j), g + j * nx, nx, wx_, r2, inter);
#pragma omp for schedule(dynamic, 1)
    for (index_t b = 0; b < nblocks; ++b) {
      const index_t c0 = b * kBlock, bw = std::min(kBlock, nx - c0);
      float* buf = s.block.data();
      for (index_t t = 0; t < ny; ++t)
        for (index_t c = 0; c < bw; ++c) buf[c * ny + t] = g[t * nx + c0 + c];
      if (ny > 1)
        for (index_t c = 0; c < bw; ++c) line_pass(buf + c * ny, ny, wy_, s, inter);
      for (index_t t = 0; t < ny; ++t)
        for (index_t c = 0; c < bw; ++c) e[t * nx + c0 + c] = reach_of(buf[c * ny + t]);
    }
  }
}

// Emits the `count0` slices of block 0 (starting at block_start_), given the `count1` slices of block 1 held after
// it. With B(i) = max_{j ≥ i} e_j − (j − i) (backward) and C(i) = max(C(i−1) − 1, B(i)) = max_j e_j − |i − j|,
// voxel i is kept iff C(i) < 0.
static void finalize_block(std::int16_t* e0, const std::int16_t* e1, index_t count0, index_t count1, index_t sl,
                           std::int16_t* fwd, std::int16_t* bwd, std::uint8_t* out) {
#pragma omp parallel for schedule(static)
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
    // forward: C(i) = max(C(i − 1) − 1, B(i)); keep iff C < 0
    for (index_t t = 0; t < count0; ++t) {
      const std::int16_t* et = e0 + t * sl;
      std::uint8_t* ot = out + t * sl;
      for (index_t p = p0; p < p1; ++p) {
        const std::int16_t c = std::max<std::int16_t>(std::int16_t(fwd[p] - 1), et[p]);
        fwd[p] = std::max<std::int16_t>(c, std::int16_t(-1));
        ot[p] = c < 0 ? 1 : 0;
      }
    }
  }
}

void Eroder::emit(index_t count0, index_t count1, Sink sink) {
  const index_t sl = shape_.ny * shape_.nx;
  std::int16_t* e0 = e_.data() + static_cast<index_t>(head_) * block_ * sl;
  const std::int16_t* e1 = e_.data() + static_cast<index_t>(1 - head_) * block_ * sl;
  finalize_block(e0, e1, count0, count1, sl, fwd_.data(), bwd_.data(), sink.base + (block_start_ - sink.z0) * sl);
  n_out_ += count0;
  block_start_ += count0;
  head_ ^= 1;
}

void Eroder::feed(MaskView slab, Sink sink) {
  const index_t sl = shape_.ny * shape_.nx;
  for (index_t s = 0; s < slab.nz(); ++s) {
    const index_t rel = n_in_ - block_start_;  // 0 ≤ rel < 2·block_
    const index_t half = rel < block_ ? head_ : 1 - head_;
    slice_reach(slab.slab(s, 1), e_.data() + (half * block_ + rel % block_) * sl);
    ++n_in_;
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
    throw ParameterError(fmt::format("Eroder::push: {} slices fed, {} more exceed the volume's nz = {}", n_in_,
                                     slab.nz(), shape_.nz));
  const index_t after = n_in_ + slab.nz();
  const index_t blocks = std::max<index_t>(0, (after - block_start_) / block_ - 1);
  Mask out = Mask::uninitialized(Shape{blocks * block_, shape_.ny, shape_.nx}, spacing_, Offset{block_start_, 0, 0});
  feed(slab, Sink{out.data(), block_start_});
  return out;
}

Mask Eroder::finish() {
  if (n_in_ != shape_.nz)
    throw ParameterError(fmt::format("Eroder::finish: {} slices fed, the volume has nz = {}", n_in_, shape_.nz));
  Mask out = Mask::uninitialized(Shape{n_in_ - block_start_, shape_.ny, shape_.nx}, spacing_,
                                 Offset{block_start_, 0, 0});
  flush(Sink{out.data(), block_start_});
  return out;
}

Mask erode(MaskView mask, Radius r, Spacing spacing) {
  Eroder er(mask.shape(), r, spacing);
  Mask out = Mask::uninitialized(mask.shape(), spacing, mask.offset());
  er.feed(mask, Eroder::Sink{out.data(), 0});
  er.flush(Eroder::Sink{out.data(), 0});
  return out;
}

}  // namespace ct
