#include "ct/noise.hpp"

#include "ct/denoise.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace ct {

namespace {
double normal_cdf(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }
constexpr double kTail4 = 3.167e-5;  // P(Z > 4) of a standard normal
}  // namespace

NoiseEstimate estimate_noise(const Histogram& h, std::int64_t t) {
  NoiseEstimate e;
  std::vector<std::int64_t> c = h.counts;  // a working copy: end spikes are dropped from it
  auto occupied = [&](std::int64_t& lo, std::int64_t& hi, std::int64_t& N) {
    lo = hi = -1, N = 0;
    for (std::size_t v = 0; v < c.size(); ++v)
      if (c[v] > 0) {
        if (lo < 0) lo = std::int64_t(v);
        hi = std::int64_t(v);
        N += c[v];
      }
  };
  std::int64_t lo, hi, N;
  occupied(lo, hi, N);
  if (lo < 0 || lo == hi) return e;  // empty or constant: no noise, no material
  // a spike at 0 or at the top of the 8- or 16-bit range (zero padding outside the reconstruction circle, air
  // clipped at 0, saturation): dropped when it holds over 1 % of the voxels and 20 × the mean of the next 16 values
  for (const bool low : {true, false}) {
    const std::int64_t v = low ? lo : hi;
    if (low ? v != 0 : (v != 255 && v != 65535)) continue;
    double next = 0;
    for (int k = 1; k <= 16; ++k) {
      const std::int64_t u = low ? v + k : v - k;
      if (u >= 0 && u < std::int64_t(c.size())) next += double(c[std::size_t(u)]);
    }
    if (double(c[std::size_t(v)]) > 0.01 * double(N) && double(c[std::size_t(v)]) > 20.0 * next / 16.0)
      c[std::size_t(v)] = 0;
  }
  occupied(lo, hi, N);
  if (lo < 0 || lo == hi) return e;
  t = std::clamp(t, lo, hi);
  std::vector<std::int64_t> prefix(std::size_t(hi - lo + 2), 0);
  for (std::int64_t v = lo; v <= hi; ++v) prefix[std::size_t(v - lo + 1)] = prefix[std::size_t(v - lo)] + c[std::size_t(v)];
  auto count = [&](std::int64_t a, std::int64_t b) {  // voxels of values in [a, b]
    a = std::max(a, lo), b = std::min(b, hi);
    return a > b ? 0 : prefix[std::size_t(b - lo + 1)] - prefix[std::size_t(a - lo)];
  };
  // 1. the air's mode on the window-averaged histogram (window w, centred)
  auto mode_below_t = [&](std::int64_t win) {
    const std::int64_t wh = win / 2;
    std::int64_t m = lo, best = -1;
    for (std::int64_t v = lo; v <= t; ++v)
      if (const std::int64_t x = count(v - wh, v - wh + win - 1); x > best) best = x, m = v;
    return m;
  };
  // 2. σ from the low side, over [m − 6σ', m] (σ' the previous estimate), each value v spread over [v − ½, v + ½]:
  //    the mass below the mode m counts half of m's own value; σ = m − the point where 0.3174 of it is reached
  auto low_side_sigma = [&](std::int64_t m, double s_prev) {
    const std::int64_t a = std::max(lo, static_cast<std::int64_t>(std::floor(double(m) - 6.0 * s_prev)));
    const double mass = double(count(a, m - 1)) + 0.5 * double(c[std::size_t(m)]);
    const double target = 0.3174 * mass;
    double acc = 0;
    for (std::int64_t v = a; v <= m; ++v) {
      const double cv = v == m ? 0.5 * double(c[std::size_t(v)]) : double(c[std::size_t(v)]);
      if (acc + cv >= target && cv > 0) return double(m) - (double(v) - 0.5 + (target - acc) / double(c[std::size_t(v)]));
      acc += cv;
    }
    return 0.0;
  };
  const std::int64_t w = std::max<std::int64_t>(1, (hi - lo) / 1024);
  std::int64_t m0 = mode_below_t(w);
  double s = low_side_sigma(m0, double(m0 - lo));
  m0 = mode_below_t(std::max<std::int64_t>(w, static_cast<std::int64_t>(std::llround(0.5 * s))));
  // then the median of the voxels within ±1.5σ of it, three times (a mode's argmax is the noisier location)
  for (int it = 0; it < 3; ++it) {
    s = low_side_sigma(m0, s > 0 ? s : double(m0 - lo));
    const std::int64_t a = static_cast<std::int64_t>(std::ceil(double(m0) - 1.5 * s));
    const std::int64_t b = static_cast<std::int64_t>(std::floor(double(m0) + 1.5 * s));
    const std::int64_t n_in = count(a, b);
    std::int64_t m = std::max(a, lo);
    for (std::int64_t acc = 0; m <= std::min(b, hi); ++m)
      if ((acc += c[std::size_t(m)]) * 2 >= n_in) break;
    m = std::min(m, t);
    if (m == m0) break;
    m0 = m;
  }
  s = low_side_sigma(m0, s > 0 ? s : double(m0 - lo));
  e.air_level = double(m0);
  e.air_sigma = s;
  const double A = 2.0 * (double(count(lo, m0 - 1)) + 0.5 * double(c[std::size_t(m0)]));
  // 3. what lies above the air's Gaussian
  auto air_count = [&](std::int64_t v) {
    if (s <= 0) return v == m0 ? double(c[std::size_t(m0)]) : 0.0;  // a noise-free air: one value
    return A * (normal_cdf((double(v) + 0.5 - double(m0)) / s) - normal_cdf((double(v) - 0.5 - double(m0)) / s));
  };
  std::vector<double> excess(std::size_t(hi - lo + 1), 0.0);
  double beyond = 0;
  for (std::int64_t v = m0 + 1; v <= hi; ++v) {
    const double x = std::max(0.0, double(c[std::size_t(v)]) - air_count(v));
    excess[std::size_t(v - lo)] = x;
    if (double(v) > double(m0) + 4 * s) beyond += x;
  }
  e.excess_fraction = beyond / double(N);
  // material when the excess beyond 4σ exceeds three times the air's own tail there (so that a few % error in σ is
  // not material) and 50 voxels
  e.material_found = beyond > std::max(3.0 * A * kTail4, 50.0);
  if (!e.material_found) return e;
  // the material's level: the mode of the excess above both t and m0 + 1.5σ, over a window of max(w, σ) values
  // (partial-volume voxels spread below its level); its bright level: the 0.9 quantile of the excess above m0 + 1.5σ
  const std::int64_t ww = std::max<std::int64_t>(w, static_cast<std::int64_t>(std::llround(s))), wh = ww / 2;
  std::vector<double> ex_prefix(excess.size() + 1, 0.0);
  for (std::size_t i = 0; i < excess.size(); ++i) ex_prefix[i + 1] = ex_prefix[i] + excess[i];
  auto ex_sum = [&](std::int64_t a, std::int64_t b) {
    a = std::max(a, lo), b = std::min(b, hi);
    return a > b ? 0.0 : ex_prefix[std::size_t(b - lo + 1)] - ex_prefix[std::size_t(a - lo)];
  };
  const std::int64_t above = std::max(m0 + 1, static_cast<std::int64_t>(std::ceil(double(m0) + 1.5 * s)));
  double top = -1;
  for (std::int64_t v = std::max(above, t + 1); v <= hi; ++v)
    if (const double x = ex_sum(v - wh, v - wh + ww - 1); x > top) top = x, e.material_level = double(v);
  if (top < 0) e.material_level = double(hi);
  const double total = ex_sum(above, hi);
  e.material_high_level = double(hi);
  for (std::int64_t v = above; v <= hi; ++v)
    if (ex_sum(above, v) >= 0.9 * total) {
      e.material_high_level = double(v);
      break;
    }
  const double inf = std::numeric_limits<double>::infinity();
  e.cnr = s > 0 ? (e.material_level - e.air_level) / s : inf;
  e.cnr_high = s > 0 ? (e.material_high_level - e.air_level) / s : inf;
  return e;
}

double correlated_noise_variance_factor(double sc, double se) {
  if (!(sc > 0) || !std::isfinite(sc)) return 1.0;
  double L = 1;
  for (int n = 1; n < 64; ++n) {
    const double t = std::exp(-double(n) * n / (4 * sc * sc));
    L += 2 * t;
    if (t < 1e-12) break;
  }
  const double across = se > 0 ? L * se / std::sqrt(se * se + sc * sc) : 1.0;
  return L * L * std::max(1.0, across);
}

void measure_noise_correlation(io::SlabReader& reader, NoiseEstimate& e, index_t sample_slices) {
  const Shape sh = reader.info().shape;
  if (sh.empty() || !(e.air_sigma > 0) || sh.nx < 8 || sh.ny < 8) return;
  const index_t S = std::min(std::max<index_t>(sample_slices, 1), sh.nz);
  const double limit = e.air_level + 2 * e.air_sigma;
  double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
  std::int64_t n = 0;
  const index_t ny = sh.ny, nx = sh.nx;
  std::vector<char> air(std::size_t(ny * nx));
  for (index_t q = 0; q < S; ++q) {
    const index_t z = static_cast<index_t>(std::floor((double(q) + 0.5) * double(sh.nz) / double(S)));
    const Volume<std::uint16_t> v = io::read_slab_u16(reader, z, 1);
    const std::uint16_t* g = v.data();
    const std::vector<float> b = binomial5_smoothed_slice(g, ny, nx);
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
