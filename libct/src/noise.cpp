#include "ct/noise.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace ct {

namespace {
double normal_cdf(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }
}  // namespace

NoiseEstimate estimate_noise(const Histogram& h, std::int64_t t) {
  NoiseEstimate e;
  const auto& c = h.counts;
  std::int64_t lo = -1, hi = -1, N = 0;
  for (std::size_t v = 0; v < c.size(); ++v)
    if (c[v] > 0) {
      if (lo < 0) lo = std::int64_t(v);
      hi = std::int64_t(v);
      N += c[v];
    }
  if (lo < 0 || lo == hi) return e;  // empty or constant: no noise, no material
  t = std::clamp(t, lo, hi);
  // 1. the air's mode on the window-averaged histogram (a running sum over w bins centred on v)
  const std::int64_t w = std::max<std::int64_t>(1, (hi - lo) / 1024), half = w / 2;
  std::vector<std::int64_t> prefix(std::size_t(hi - lo + 2), 0);
  for (std::int64_t v = lo; v <= hi; ++v) prefix[std::size_t(v - lo + 1)] = prefix[std::size_t(v - lo)] + c[std::size_t(v)];
  auto window = [&](std::int64_t v) {
    const std::int64_t a = std::max(lo, v - half), b = std::min(hi, v - half + w - 1);
    return prefix[std::size_t(b - lo + 1)] - prefix[std::size_t(a - lo)];
  };
  auto mode_below_t = [&](std::int64_t win) {  // the window-averaged histogram's argmax over [lo, t]
    const std::int64_t wh = win / 2;
    std::int64_t m = lo, best = -1;
    for (std::int64_t v = lo; v <= t; ++v) {
      const std::int64_t a = std::max(lo, v - wh), b = std::min(hi, v - wh + win - 1);
      if (const std::int64_t x = prefix[std::size_t(b - lo + 1)] - prefix[std::size_t(a - lo)]; x > best) best = x, m = v;
    }
    return m;
  };
  auto low_side_sigma = [&](std::int64_t m) {  // m − the 0.3174 quantile of the voxels ≤ m
    const double target = 0.3174 * double(prefix[std::size_t(m - lo + 1)]);
    std::int64_t q = lo;
    for (std::int64_t acc = 0; q <= m; ++q) {
      acc += c[std::size_t(q)];
      if (double(acc) >= target) break;
    }
    return double(m - q);
  };
  // the mode on a window of w, then again on a window of σ/2 (a sparse 16-bit histogram's argmax wanders)
  std::int64_t m0 = mode_below_t(w);
  m0 = mode_below_t(std::max<std::int64_t>(w, static_cast<std::int64_t>(std::llround(0.5 * low_side_sigma(m0)))));
  // then the median of the voxels within ±1.5σ of it, three times (a mode's argmax is the noisier location)
  for (int it = 0; it < 3; ++it) {
    const double sg = low_side_sigma(m0);
    const std::int64_t a = std::max(lo, static_cast<std::int64_t>(std::ceil(double(m0) - 1.5 * sg)));
    const std::int64_t b = std::min(hi, static_cast<std::int64_t>(std::floor(double(m0) + 1.5 * sg)));
    const std::int64_t n_in = prefix[std::size_t(b - lo + 1)] - prefix[std::size_t(a - lo)];
    std::int64_t acc = 0, m = a;
    for (; m <= b; ++m)
      if ((acc += c[std::size_t(m)]) * 2 >= n_in) break;
    if (m == m0) break;
    m0 = std::min(m, t);
  }
  const std::int64_t below = prefix[std::size_t(m0 - lo + 1)];
  e.air_level = double(m0);
  e.air_sigma = low_side_sigma(m0);
  const double A = 2.0 * double(below), s = e.air_sigma;
  // 3. what lies above the air's Gaussian
  auto air_count = [&](std::int64_t v) {
    if (s <= 0) return v == m0 ? A / 2 : 0.0;  // a noise-free air: one value (half of A counted below)
    return A * (normal_cdf((double(v) + 0.5 - double(m0)) / s) - normal_cdf((double(v) - 0.5 - double(m0)) / s));
  };
  std::vector<double> excess(std::size_t(hi - lo + 1), 0.0);
  double total = 0, beyond = 0;
  for (std::int64_t v = m0 + 1; v <= hi; ++v) {
    const double x = std::max(0.0, double(c[std::size_t(v)]) - air_count(v));
    excess[std::size_t(v - lo)] = x;
    total += x;
    if (double(v) > double(m0) + 4 * s) beyond += x;
  }
  e.excess_fraction = beyond / double(N);
  if (!e.material() || total <= 0) return e;
  // the mode of the excess, averaged over a window of max(w, σ) values (partial-volume voxels spread below the
  // material's own level: its median would sit among them)
  const std::int64_t ww = std::max<std::int64_t>(w, static_cast<std::int64_t>(std::llround(s))), wh = ww / 2;
  std::vector<double> ex_prefix(excess.size() + 1, 0.0);
  for (std::size_t i = 0; i < excess.size(); ++i) ex_prefix[i + 1] = ex_prefix[i] + excess[i];
  double top = -1;
  for (std::int64_t v = std::max({m0 + 1, t + 1, static_cast<std::int64_t>(std::ceil(double(m0) + 1.5 * s))}); v <= hi;
       ++v) {
    const std::int64_t a = std::max(lo, v - wh), b = std::min(hi, v - wh + ww - 1);
    const double x = ex_prefix[std::size_t(b - lo + 1)] - ex_prefix[std::size_t(a - lo)];
    if (x > top) top = x, e.material_level = double(v);
  }
  e.cnr = s > 0 ? (e.material_level - e.air_level) / s : std::numeric_limits<double>::infinity();
  return e;
}

void measure_noise_correlation(io::SlabReader& reader, NoiseEstimate& e, index_t sample_slices) {
  const Shape sh = reader.info().shape;
  if (sh.empty() || !(e.air_sigma > 0) || sh.nx < 8 || sh.ny < 8) return;
  const index_t S = std::min(std::max<index_t>(sample_slices, 1), sh.nz);
  const double limit = e.air_level + 2 * e.air_sigma;
  static constexpr double k[5] = {1.0 / 16, 4.0 / 16, 6.0 / 16, 4.0 / 16, 1.0 / 16};
  double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
  std::int64_t n = 0;
  const index_t ny = sh.ny, nx = sh.nx;
  std::vector<double> a(std::size_t(ny * nx)), b(a.size());
  std::vector<char> air(a.size());
  for (index_t q = 0; q < S; ++q) {
    const index_t z = static_cast<index_t>(std::floor((double(q) + 0.5) * double(sh.nz) / double(S)));
    const Volume<std::uint16_t> v = io::read_slab_u16(reader, z, 1);
    const std::uint16_t* g = v.data();
    for (index_t j = 0; j < ny; ++j)
      for (index_t x = 0; x < nx; ++x) {
        double s = 0;
        for (int d = -2; d <= 2; ++d) s += k[d + 2] * g[j * nx + std::clamp<index_t>(x + d, 0, nx - 1)];
        a[std::size_t(j * nx + x)] = s;
      }
    for (index_t j = 0; j < ny; ++j)
      for (index_t x = 0; x < nx; ++x) {
        double s = 0;
        for (int d = -2; d <= 2; ++d) s += k[d + 2] * a[std::size_t(std::clamp<index_t>(j + d, 0, ny - 1) * nx + x)];
        b[std::size_t(j * nx + x)] = s;
      }
    for (std::size_t i = 0; i < b.size(); ++i) air[i] = b[i] < limit;
    for (index_t j = 1; j + 1 < ny; ++j)
      for (index_t x = 1; x + 2 < nx; ++x) {
        bool ok = true;
        for (index_t dj = -1; dj <= 1 && ok; ++dj)
          for (index_t dx = -1; dx <= 2 && ok; ++dx) ok = air[std::size_t((j + dj) * nx + x + dx)] != 0;
        if (!ok) continue;
        const double p = g[j * nx + x], r = g[j * nx + x + 1];
        sx += p, sy += r, sxx += p * p, syy += r * r, sxy += p * r, ++n;
      }
  }
  e.air_pairs = n;
  if (n < 100) return;
  const double mx = sx / double(n), my = sy / double(n);
  const double vx = sxx / double(n) - mx * mx, vy = syy / double(n) - my * my, cxy = sxy / double(n) - mx * my;
  if (!(vx > 0 && vy > 0)) return;
  e.lag1_correlation = cxy / std::sqrt(vx * vy);
  e.correlation_sigma_vox =
      e.lag1_correlation > 0 && e.lag1_correlation < 1 ? std::sqrt(-1.0 / (4.0 * std::log(e.lag1_correlation))) : 0.0;
}

}  // namespace ct
