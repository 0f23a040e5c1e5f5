// The scan's noise measured from the scan (noise.hpp) against the noise put in, and the smoothed reader
// (denoise.hpp) against a brute-force 3D Gaussian of the whole volume.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "ct/denoise.hpp"
#include "ct/error.hpp"
#include "ct/io/memory_reader.hpp"
#include "ct/noise.hpp"
#include "ct/pipeline.hpp"
#include "ct/threshold.hpp"

using namespace ct;

namespace {

// Air at 10 000 with cubes of particle grey 20 000 (a quarter of the voxels, 6-voxel cubes on a grid), noise of σ
// (white, or white filtered by a Gaussian of sigma_c voxels and rescaled to σ).
Volume<std::uint16_t> scene(double sigma, double sigma_c, std::uint64_t seed) {
  const Shape sh{48, 64, 64};
  std::vector<double> noise(static_cast<std::size_t>(sh.size()));
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> N(0, 1);
  for (double& x : noise) x = N(rng);
  if (sigma_c > 0) {  // separable Gaussian filter, periodic, then rescaled to unit variance
    const int h = static_cast<int>(std::ceil(4 * sigma_c));
    std::vector<double> k(std::size_t(2 * h + 1));
    for (int i = -h; i <= h; ++i) k[std::size_t(i + h)] = std::exp(-0.5 * i * i / (sigma_c * sigma_c));
    const index_t n[3] = {sh.nx, sh.ny, sh.nz}, st[3] = {1, sh.nx, sh.nx * sh.ny};
    for (int ax = 0; ax < 3; ++ax) {
      std::vector<double> out(noise.size(), 0.0);
      for (index_t i = 0; i < sh.size(); ++i) {
        const index_t c = (i / st[ax]) % n[ax];
        double s = 0;
        for (int d = -h; d <= h; ++d) s += k[std::size_t(d + h)] * noise[std::size_t(i + (((c + d) % n[ax] + n[ax]) % n[ax] - c) * st[ax])];
        out[std::size_t(i)] = s;
      }
      noise.swap(out);
    }
    double ss = 0;
    for (double x : noise) ss += x * x;
    const double rms = std::sqrt(ss / double(noise.size()));
    for (double& x : noise) x /= rms;
  }
  Volume<std::uint16_t> v(sh, Spacing::isotropic(0.1));
  for (index_t z = 0; z < sh.nz; ++z)
    for (index_t y = 0; y < sh.ny; ++y)
      for (index_t x = 0; x < sh.nx; ++x) {
        const bool cube = (z % 12) < 6 && (y % 12) < 6 && (x % 12) < 6 && z < 42;
        const double g = (cube ? 20000.0 : 10000.0) + sigma * noise[std::size_t((z * sh.ny + y) * sh.nx + x)];
        v(z, y, x) = static_cast<std::uint16_t>(std::clamp(std::lround(g), 0L, 65535L));
      }
  return v;
}

}  // namespace

// CNR 5 and 20, white and correlated (σ_c = 1, 1.5 voxel): the air's level and σ within 5 %, the material's level
// within 5 % of the contrast (sharp cubes: no partial volume), ρ1 ≈ 0 for white noise and the correlation length
// within 15 % for the filtered ones.
TEST(Noise, LevelsCnrAndCorrelationAsPutIn) {
  for (double cnr : {5.0, 20.0})
    for (double sc : {0.0, 1.0, 1.5}) {
      const double sigma = 10000 / cnr;
      const auto v = scene(sigma, sc, 7);
      const Histogram h = histogram(v.view());
      NoiseEstimate e = estimate_noise(h, otsu(h).threshold);
      io::MemoryReader r(v.view());
      measure_noise_correlation(r, e);
      const std::string at = "cnr " + std::to_string(cnr) + " sigma_c " + std::to_string(sc);
      EXPECT_TRUE(e.material()) << at;
      // against the realisation's own air mean and σ (correlated noise in a small box has few independent samples)
      double s1 = 0, s2 = 0, na = 0;
      for (auto x : v)
        if (x < 15000) s1 += x, s2 += double(x) * x, ++na;
      const double mean = s1 / na, sd = std::sqrt(s2 / na - mean * mean);
      EXPECT_NEAR(e.air_level, mean, 0.05 * sigma) << at;
      EXPECT_NEAR(e.air_sigma, sd, 0.05 * sigma) << at;
      EXPECT_NEAR(e.material_level, 20000, 500) << at;
      EXPECT_NEAR(e.cnr, cnr, 0.08 * cnr) << at;
      EXPECT_GT(e.air_pairs, 1000) << at;
      if (sc == 0) {
        EXPECT_LT(std::abs(e.lag1_correlation), 0.05) << at;
      } else {
        EXPECT_NEAR(e.correlation_sigma_vox, sc, 0.15 * sc) << at;
      }
    }
  // empty, constant and pure-noise histograms: no material, CNR 0
  Histogram empty;
  empty.counts.assign(65536, 0);
  EXPECT_FALSE(estimate_noise(empty, 0).material());
  Histogram constant = empty;
  constant.counts[500] = 1000;
  EXPECT_EQ(estimate_noise(constant, 500).cnr, 0.0);
  // noise-free two levels: σ is the quantisation's (each value spread over one grey level: 0.34), the CNR huge
  Histogram two = empty;
  two.counts[100] = 700, two.counts[900] = 300;
  const NoiseEstimate t = estimate_noise(two, 100);
  EXPECT_TRUE(t.material());
  EXPECT_NEAR(t.air_sigma, 0.5 * (1 - 0.3174), 1e-9);
  EXPECT_GT(t.cnr, 1000);
}

// The smoothed reader equals a brute-force 3D Gaussian of the whole volume (clamped borders, the same normalised
// weights, rounded), whatever the slab size asked for; σ must be > 0; float data are refused.
TEST(Denoise, SmoothedReaderEqualsTheWholeVolumeFiltered) {
  const auto v = scene(2000, 0, 3);
  const Shape sh = v.shape();
  io::MemoryReader base(v.view());
  for (double sigma : {0.7, 1.0}) {
    GaussianSmoothedReader r(base, sigma);
    const int h = static_cast<int>(std::ceil(3 * sigma));
    std::vector<double> k(std::size_t(2 * h + 1));
    double s = 0;
    for (int i = -h; i <= h; ++i) s += k[std::size_t(i + h)] = std::exp(-0.5 * i * i / (sigma * sigma));
    for (double& x : k) x /= s;
    auto at = [&](index_t z, index_t y, index_t x) {
      return double(v(std::clamp<index_t>(z, 0, sh.nz - 1), std::clamp<index_t>(y, 0, sh.ny - 1),
                      std::clamp<index_t>(x, 0, sh.nx - 1)));
    };
    for (index_t slab : {1, 5, 48}) {
      index_t differ = 0, checked = 0;
      for (index_t z0 = 0; z0 < sh.nz; z0 += slab) {
        const index_t n = std::min(slab, sh.nz - z0);
        const auto got = r.read_slab<std::uint16_t>(z0, n);
        for (index_t i = 0; i < n; i += 3)
          for (index_t y = 0; y < sh.ny; y += 5)
            for (index_t x = 0; x < sh.nx; x += 7) {
              double g = 0;
              for (int dz = -h; dz <= h; ++dz)
                for (int dy = -h; dy <= h; ++dy)
                  for (int dx = -h; dx <= h; ++dx)
                    g += k[std::size_t(dz + h)] * k[std::size_t(dy + h)] * k[std::size_t(dx + h)] *
                         at(z0 + i + dz, y + dy, x + dx);
              ++checked;
              // float accumulation: the rounding may differ by one where the value lies within 0.01 of a half
              differ += std::abs(double(got(i, y, x)) - std::round(g)) > 1.0;
            }
      }
      EXPECT_EQ(differ, 0) << "sigma " << sigma << " slab " << slab;
      EXPECT_GT(checked, 1000);
    }
  }
  EXPECT_THROW(GaussianSmoothedReader(base, 0.0), ParameterError);
  Volume<float> f({4, 4, 4});
  io::MemoryReader fr(f.view());
  EXPECT_THROW(GaussianSmoothedReader(fr, 1.0), InputError);
}

// A zero-padded scan (a quarter of the voxels 0: outside the reconstruction circle) and a saturated slab: the
// spikes are left out, the air's level and σ and the CNR as without them; a sparse scan (one cube of 6³ voxels in
// 48 × 64 × 64, 1.1·10⁻³ of the voxels) still has material.
TEST(Noise, ZeroPaddingSaturationAndASparseScan) {
  const auto v = scene(1000, 0, 5);
  const Histogram h0 = histogram(v.view());
  const NoiseEstimate ref = estimate_noise(h0, otsu(h0).threshold);
  Histogram h = h0;
  h.counts[0] += h0.total() / 3;
  h.counts[65535] += h0.total() / 20;
  const NoiseEstimate e = estimate_noise(h, otsu(h0).threshold);
  EXPECT_NEAR(e.air_level, ref.air_level, 20);
  EXPECT_NEAR(e.air_sigma, ref.air_sigma, 0.03 * ref.air_sigma);
  EXPECT_NEAR(e.cnr, ref.cnr, 0.05 * ref.cnr);
  EXPECT_NEAR(ref.cnr, 10, 0.8);
  // sparse: one 6³ cube of grey 20 000 in noise of σ 1000 about 10 000
  Volume<std::uint16_t> s({48, 64, 64});
  std::mt19937_64 rng(2);
  std::normal_distribution<double> N(10000, 1000);
  for (auto& x : s) x = static_cast<std::uint16_t>(std::lround(N(rng)));
  for (index_t z = 20; z < 26; ++z)
    for (index_t y = 20; y < 26; ++y)
      for (index_t x = 20; x < 26; ++x) s(z, y, x) = static_cast<std::uint16_t>(std::lround(N(rng) + 10000));
  const Histogram hs = histogram(s.view());
  const NoiseEstimate es = estimate_noise(hs, otsu(hs).threshold);
  EXPECT_TRUE(es.material());
  EXPECT_GT(es.cnr_high, SegmentParams{}.min_cnr);  // not refused
}

// correlated_noise_variance_factor against a brute-force sum Σ_{i,j} J_i J_j ρ(i − j) / Σ J_i² over a 3D lattice, J a
// plane edge's derivative (a Gaussian of σ_e across z, constant over a 41 × 41 patch in x and y, whose edges the
// continuum formula leaves out: the patch is wide against σ_c).
TEST(Noise, CorrelatedNoiseVarianceFactor) {
  EXPECT_DOUBLE_EQ(correlated_noise_variance_factor(0.0, 1.04), 1.0);
  EXPECT_DOUBLE_EQ(correlated_noise_variance_factor(-1.0, 1.04), 1.0);
  for (double sc : {0.5, 1.0}) {
    const double se = 1.04;
    const int h = 20, hz = 8, r = int(std::ceil(4 * sc));
    // the sum factorises: along x and y each the lattice sum of ρ over a patch of 2h + 1 (edge effects included),
    // across z the double sum of the Gaussian profile
    auto rho1 = [&](int n) { return std::exp(-double(n) * n / (4 * sc * sc)); };
    double along = 0;
    for (int i = -h; i <= h; ++i)
      for (int j = -h; j <= h; ++j)
        if (std::abs(i - j) <= r) along += rho1(i - j);
    along /= double(2 * h + 1);
    double num = 0, den = 0;
    for (int i = -hz; i <= hz; ++i) {
      const double ji = std::exp(-0.5 * i * i / (se * se));
      den += ji * ji;
      for (int j = -hz; j <= hz; ++j) num += ji * std::exp(-0.5 * j * j / (se * se)) * rho1(i - j);
    }
    const double brute = along * along * num / den;
    const double f = correlated_noise_variance_factor(sc, se);
    std::printf("σ_c %.1f: factor %.3f, brute force %.3f\n", sc, f, brute);
    EXPECT_NEAR(f / brute, 1.0, 0.08);
  }
}
