#include "ct/threshold.hpp"

#include <omp.h>

#include <fmt/core.h>

namespace ct {

std::int64_t Histogram::total() const {
  std::int64_t s = 0;
  for (auto c : counts) s += c;
  return s;
}

void Histogram::add(const Histogram& o) {
  if (counts.empty()) counts.assign(o.counts.size(), 0);
  if (o.counts.size() != counts.size())
    throw ParameterError(fmt::format("histogram sizes differ: {} vs {} bins", counts.size(), o.counts.size()));
  for (std::size_t v = 0; v < counts.size(); ++v) counts[v] += o.counts[v];
}

namespace {

__extension__ typedef __int128 int128;  // exact w1·w2 (skimage's int64 product, without its overflow)

template <class T>
Histogram histogram_impl(VolumeView<const T> vol) {
  constexpr std::size_t nbins = std::size_t(1) << (8 * sizeof(T));
  Histogram h;
  h.counts.assign(nbins, 0);
  const index_t nrows = vol.nz() * vol.ny();
#pragma omp parallel
  {
    std::vector<std::int64_t> local(nbins, 0);
#pragma omp for schedule(static)
    for (index_t r = 0; r < nrows; ++r) {
      const T* row = vol.row(r / vol.ny(), r % vol.ny());
      for (index_t k = 0; k < vol.nx(); ++k) ++local[row[k]];
    }
#pragma omp critical
    for (std::size_t v = 0; v < nbins; ++v) h.counts[v] += local[v];  // integer sums: order-independent
  }
  return h;
}

// Single-threaded histogram of one slice (per-slice mode parallelises over slices).
template <class T>
void slice_histogram(VolumeView<const T> vol, index_t i, std::vector<std::int64_t>& counts) {
  std::fill(counts.begin(), counts.end(), 0);
  for (index_t j = 0; j < vol.ny(); ++j) {
    const T* row = vol.row(i, j);
    for (index_t k = 0; k < vol.nx(); ++k) ++counts[row[k]];
  }
}

OtsuResult otsu_counts(const std::vector<std::int64_t>& counts) {
  std::int64_t lo = -1, hi = -1;
  for (std::size_t v = 0; v < counts.size(); ++v)
    if (counts[v] > 0) {
      if (lo < 0) lo = std::int64_t(v);
      hi = std::int64_t(v);
    }
  if (lo < 0) return {0, 0.0};        // empty
  if (lo == hi) return {lo, 0.0};     // constant: nothing above it
  // Totals (exact in int64: ≤ 2^63 / 65535 voxels).
  std::int64_t W = 0, S = 0;
  double S2 = 0.0;
  for (std::int64_t v = lo; v <= hi; ++v) {
    W += counts[v];
    S += counts[v] * v;
    S2 += double(counts[v]) * double(v) * double(v);
  }
  // skimage 0.19 arithmetic: mean1 = cumsum(c·v)/cumsum(c) over [lo, t]; mean2 likewise over [t+1, hi];
  // variance12 = (w1·w2) · (mean1 − mean2)²  with w1·w2 an exact integer product; first argmax wins.
  std::int64_t w1 = 0, s1 = 0;
  double best = -1.0;
  std::int64_t best_t = lo;
  for (std::int64_t t = lo; t < hi; ++t) {
    w1 += counts[t];
    s1 += counts[t] * t;
    const std::int64_t w2 = W - w1, s2 = S - s1;
    const double m1 = double(s1) / double(w1);
    const double m2 = double(s2) / double(w2);
    const double d = m1 - m2;
    const double var = double(static_cast<int128>(w1) * w2) * (d * d);
    if (var > best) {
      best = var;
      best_t = t;
    }
  }
  // Effectiveness η = σ_B² / σ_T², with σ_B² = w1 w2 (m1 − m2)² / W² and σ_T² = S2/W − (S/W)².
  const double mean = double(S) / double(W);
  const double var_total = S2 / double(W) - mean * mean;
  const double var_between = best / (double(W) * double(W));
  double eta = var_total > 0 ? var_between / var_total : 0.0;
  eta = std::min(1.0, std::max(0.0, eta));
  return {best_t, eta};
}

template <class T, class Thr>
void binarize_rows(VolumeView<const T> vol, VolumeView<std::uint8_t> out, Thr thr_of_slice) {
  const index_t nrows = vol.nz() * vol.ny();
#pragma omp parallel for schedule(static)
  for (index_t r = 0; r < nrows; ++r) {
    const index_t i = r / vol.ny(), j = r % vol.ny();
    const T t = thr_of_slice(i);
    const T* src = vol.row(i, j);
    std::uint8_t* dst = out.row(i, j);
    for (index_t k = 0; k < vol.nx(); ++k) dst[k] = src[k] > t ? 1 : 0;
  }
}

}  // namespace

Histogram histogram(VolumeView<const std::uint16_t> vol) { return histogram_impl(vol); }
Histogram histogram(VolumeView<const std::uint8_t> vol) { return histogram_impl(vol); }

OtsuResult otsu(const Histogram& h) { return otsu_counts(h.counts); }

Otsu3Result otsu3(const Histogram& h, int bins) {
  if (bins < 3) throw ParameterError(fmt::format("otsu3: bins = {} must be ≥ 3", bins));
  const auto& c = h.counts;
  std::int64_t lo = -1, hi = -1, occupied = 0;
  for (std::size_t v = 0; v < c.size(); ++v)
    if (c[v] > 0) {
      if (lo < 0) lo = std::int64_t(v);
      hi = std::int64_t(v);
      ++occupied;
    }
  if (occupied < 3) {
    const std::int64_t t = otsu_counts(c).threshold;
    return {t, t};
  }
  // bins: the values themselves, or `bins` equal bins of [lo, hi]; upper[b] = the largest value of bin b
  const std::int64_t span = hi - lo + 1;
  const bool rebin = span > bins;
  const std::int64_t B = rebin ? bins : span;
  std::vector<double> w(static_cast<std::size_t>(B), 0.0), m(static_cast<std::size_t>(B), 0.0);
  std::vector<std::int64_t> upper(static_cast<std::size_t>(B));
  // bin b holds the values v with (v − lo)·B / span = b (rounded down): the largest is lo + ((b + 1)·span − 1) / B
  for (std::int64_t b = 0; b < B; ++b) upper[std::size_t(b)] = rebin ? lo + ((b + 1) * span - 1) / B : lo + b;
  for (std::int64_t v = lo; v <= hi; ++v) {
    const std::int64_t b = rebin ? (v - lo) * B / span : v - lo;
    w[std::size_t(b)] += double(c[std::size_t(v)]);
    m[std::size_t(b)] += double(c[std::size_t(v)]) * double(v);
  }
  // prefix sums of weight and first moment; maximise Σ S_k² / W_k over the three classes (same argmax as the
  // between-class variance)
  std::vector<double> W(std::size_t(B) + 1, 0.0), M(std::size_t(B) + 1, 0.0);
  for (std::int64_t b = 0; b < B; ++b) {
    W[std::size_t(b) + 1] = W[std::size_t(b)] + w[std::size_t(b)];
    M[std::size_t(b) + 1] = M[std::size_t(b)] + m[std::size_t(b)];
  }
  auto term = [&](std::int64_t a, std::int64_t e) {  // bins [a, e)
    const double ww = W[std::size_t(e)] - W[std::size_t(a)], mm = M[std::size_t(e)] - M[std::size_t(a)];
    return ww > 0 ? mm * mm / ww : 0.0;
  };
  double best = -1;
  std::int64_t b1 = 0, b2 = 1;
  for (std::int64_t i = 0; i + 2 < B; ++i)
    for (std::int64_t j = i + 1; j + 1 < B; ++j) {
      const double v = term(0, i + 1) + term(i + 1, j + 1) + term(j + 1, B);
      if (v > best) best = v, b1 = i, b2 = j;
    }
  return {upper[std::size_t(b1)], upper[std::size_t(b2)]};
}

std::uint16_t otsu_threshold(VolumeView<const std::uint16_t> vol) {
  return static_cast<std::uint16_t>(otsu(histogram(vol)).threshold);
}
std::uint8_t otsu_threshold(VolumeView<const std::uint8_t> vol) {
  return static_cast<std::uint8_t>(otsu(histogram(vol)).threshold);
}

std::vector<OtsuResult> otsu_slices(VolumeView<const std::uint16_t> vol) {
  std::vector<OtsuResult> r(static_cast<std::size_t>(vol.nz()));
#pragma omp parallel
  {
    std::vector<std::int64_t> counts(65536);
#pragma omp for schedule(dynamic, 1)
    for (index_t i = 0; i < vol.nz(); ++i) {
      slice_histogram(vol, i, counts);
      r[static_cast<std::size_t>(i)] = otsu_counts(counts);
    }
  }
  return r;
}

std::vector<std::uint16_t> resolve_slice_thresholds(const std::vector<OtsuResult>& slices,
                                                    std::uint16_t global_threshold,
                                                    const PerSliceOtsuOptions& opt) {
  if (!(opt.min_effectiveness >= 0.0 && opt.min_effectiveness <= 1.0))
    throw ParameterError(fmt::format("per-slice Otsu min_effectiveness = {} is outside [0, 1]", opt.min_effectiveness));
  std::vector<std::uint16_t> t(slices.size(), global_threshold);
  for (std::size_t i = 0; i < slices.size(); ++i) {
    const bool weak = slices[i].effectiveness <= 0.0 || slices[i].effectiveness < opt.min_effectiveness;
    if (!weak) t[i] = static_cast<std::uint16_t>(slices[i].threshold);
  }
  return t;
}

std::vector<std::uint16_t> otsu_threshold_per_slice(VolumeView<const std::uint16_t> vol,
                                                    std::uint16_t global_threshold,
                                                    const PerSliceOtsuOptions& opt) {
  return resolve_slice_thresholds(otsu_slices(vol), global_threshold, opt);
}

void binarize_into(VolumeView<const std::uint16_t> vol, std::uint16_t t, VolumeView<std::uint8_t> out) {
  if (!(out.shape() == vol.shape()))
    throw ParameterError("binarize: output shape " + to_string(out.shape()) + " differs from input " +
                         to_string(vol.shape()));
  binarize_rows<std::uint16_t>(vol, out, [t](index_t) { return t; });
}

Mask binarize(VolumeView<const std::uint16_t> vol, std::uint16_t t) {
  Mask m = Mask::uninitialized(vol.shape(), vol.spacing(), vol.offset());
  binarize_rows<std::uint16_t>(vol, m.view(), [t](index_t) { return t; });
  return m;
}
Mask binarize(VolumeView<const std::uint8_t> vol, std::uint8_t t) {
  Mask m = Mask::uninitialized(vol.shape(), vol.spacing(), vol.offset());
  binarize_rows<std::uint8_t>(vol, m.view(), [t](index_t) { return t; });
  return m;
}
Mask binarize_per_slice(VolumeView<const std::uint16_t> vol, const std::vector<std::uint16_t>& thresholds) {
  if (static_cast<index_t>(thresholds.size()) != vol.nz())
    throw ParameterError(fmt::format("binarize_per_slice: {} thresholds for {} slices", thresholds.size(), vol.nz()));
  Mask m = Mask::uninitialized(vol.shape(), vol.spacing(), vol.offset());
  binarize_rows<std::uint16_t>(vol, m.view(), [&](index_t i) { return thresholds[static_cast<std::size_t>(i)]; });
  return m;
}

}  // namespace ct
