// Otsu against scikit-image (the peer) and against brute force; degenerate inputs; per-slice mode.
#include <gtest/gtest.h>

#include <omp.h>

#include <random>
#include <sstream>

#include "ct/error.hpp"

#include "ct/threshold.hpp"
#include "testutil.hpp"

using namespace ct;

namespace {

// Brute force: try every t in [min, max), maximise w1·w2·(m1−m2)² in long double, first maximiser.
std::int64_t brute_otsu(const Volume<std::uint16_t>& v) {
  std::int64_t lo = 65535, hi = 0;
  for (auto x : v) lo = std::min<std::int64_t>(lo, x), hi = std::max<std::int64_t>(hi, x);
  if (lo == hi) return lo;
  long double best = -1;
  std::int64_t bt = lo;
  for (std::int64_t t = lo; t < hi; ++t) {
    long double w1 = 0, w2 = 0, s1 = 0, s2 = 0;
    for (auto x : v) (x <= t ? (w1 += 1, s1 += x) : (w2 += 1, s2 += x));
    long double d = s1 / w1 - s2 / w2, var = w1 * w2 * d * d;
    if (var > best * (1 + 1e-15L)) best = var, bt = t;
  }
  return bt;
}

Volume<std::uint16_t> bimodal(Shape s, double lo, double hi, double sigma, double frac, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, sigma);
  std::bernoulli_distribution fg(frac);
  Volume<std::uint16_t> v(s);
  for (auto& x : v) x = static_cast<std::uint16_t>(std::clamp((fg(rng) ? hi : lo) + n(rng), 0.0, 65535.0));
  return v;
}

std::int64_t skimage_otsu(const Volume<std::uint16_t>& v) {
  test::TempDir tmp;
  test::write_npy(tmp / "v.npy", v);
  std::string out;
  int rc = test::run_python(
      "import sys, numpy as np\n"
      "from skimage.filters import threshold_otsu\n"
      "print(int(threshold_otsu(np.load(sys.argv[1]))))\n",
      {(tmp / "v.npy").string()}, &out);
  EXPECT_EQ(rc, 0) << out;
  return std::stoll(out);
}

}  // namespace

TEST(Otsu, EqualsScikitImageOnIntegerData) {
  ASSERT_TRUE(test::peers_available()) << "python3-skimage is missing: run setup.sh";
  struct Case { double lo, hi, sigma, frac; };
  const Case cases[] = {{10000, 30000, 2000, 0.2}, {1000, 1100, 30, 0.5}, {200, 60000, 5000, 0.05},
                        {5, 9, 1.5, 0.3},            {40000, 40003, 0.7, 0.5}, {0, 65535, 100, 0.5}};
  std::uint64_t seed = 1;
  for (const auto& c : cases) {
    auto v = bimodal({9, 17, 23}, c.lo, c.hi, c.sigma, c.frac, seed++);
    const auto ours = otsu_threshold(v.view());
    EXPECT_EQ(ours, skimage_otsu(v)) << "case lo=" << c.lo << " hi=" << c.hi;
    EXPECT_EQ(ours, brute_otsu(v));
  }
}

TEST(Otsu, DegenerateInputs) {
  Volume<std::uint16_t> constant(Shape{4, 4, 4}, std::uint16_t(777));
  EXPECT_EQ(otsu_threshold(constant.view()), 777);
  EXPECT_EQ(otsu(histogram(constant.view())).effectiveness, 0.0);
  EXPECT_EQ(binarize(constant.view(), 777).view().size(), 64);
  for (auto x : binarize(constant.view(), otsu_threshold(constant.view()))) EXPECT_EQ(x, 0);

  Volume<std::uint16_t> two(Shape{2, 2, 2}, std::uint16_t(100));
  two(1, 1, 1) = 5000;
  EXPECT_EQ(otsu_threshold(two.view()), 100);  // foreground = the 5000 voxel
  auto m = binarize(two.view(), 100);
  std::int64_t n = 0;
  for (auto x : m) n += x;
  EXPECT_EQ(n, 1);

  Volume<std::uint16_t> empty(Shape{0, 3, 3});
  EXPECT_EQ(otsu_threshold(empty.view()), 0);
  Volume<std::uint16_t> saturated(Shape{3, 3, 3}, std::uint16_t(65535));
  EXPECT_EQ(otsu_threshold(saturated.view()), 65535);
}

TEST(Otsu, TwoValuesMatchScikitImage) {
  ASSERT_TRUE(test::peers_available());
  Volume<std::uint16_t> two(Shape{3, 5, 7}, std::uint16_t(300));
  for (index_t n = 0; n < two.size(); n += 3) two[n] = 9000;
  EXPECT_EQ(otsu_threshold(two.view()), skimage_otsu(two));
  EXPECT_EQ(otsu_threshold(two.view()), 300);
}

TEST(Otsu, EightBit) {
  Volume<std::uint8_t> v(Shape{2, 8, 8});
  for (index_t n = 0; n < v.size(); ++n) v[n] = (n % 4 == 0) ? 200 : 20;
  EXPECT_EQ(otsu_threshold(v.view()), 20);
}

TEST(Otsu, PerSliceMatchesScikitImageSliceBySliceAndFallsBackOnWeakSlices) {
  ASSERT_TRUE(test::peers_available());
  // Slices 0-3: particles (bimodal, contrast drifting with z, like cupping); slice 4: constant; slice 5: noise only.
  Volume<std::uint16_t> v(Shape{6, 32, 32});
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n(0, 400);
  for (index_t i = 0; i < 6; ++i)
    for (index_t j = 0; j < 32; ++j)
      for (index_t k = 0; k < 32; ++k) {
        double base = 8000 + 500 * double(i);
        bool fg = i < 4 && ((j / 8 + k / 8) % 2 == 0);
        double val = i == 4 ? 1234 : base + (fg ? 12000 : 0) + n(rng);
        v(i, j, k) = static_cast<std::uint16_t>(std::clamp(val, 0.0, 65535.0));
      }
  const std::uint16_t g = otsu_threshold(v.view());
  auto t = otsu_threshold_per_slice(v.view(), g);
  ASSERT_EQ(t.size(), 6u);
  for (index_t i = 0; i < 4; ++i) {
    auto s = Volume<std::uint16_t>::copy_of(v.view().slab(i, 1));
    EXPECT_EQ(t[i], skimage_otsu(s)) << "slice " << i;
  }
  EXPECT_EQ(t[4], g);  // constant slice → global
  EXPECT_EQ(t[5], g);  // unimodal noise → global (η ≈ 0.64 < 0.75)
  auto raw = otsu_threshold_per_slice(v.view(), g, {0.0});
  auto s5 = Volume<std::uint16_t>::copy_of(v.view().slab(5, 1));
  EXPECT_EQ(raw[5], skimage_otsu(s5));
  EXPECT_THROW(otsu_threshold_per_slice(v.view(), g, {1.5}), ParameterError);
  EXPECT_THROW(binarize_per_slice(v.view(), std::vector<std::uint16_t>(5, 0)), ParameterError);
}

TEST(Otsu, SameForOneAndTwoThreads) {
  auto v = bimodal({20, 40, 40}, 10000, 30000, 3000, 0.3, 99);
  omp_set_num_threads(1);
  auto a = otsu_threshold(v.view());
  auto ha = histogram(v.view());
  omp_set_num_threads(2);
  auto b = otsu_threshold(v.view());
  auto hb = histogram(v.view());
  EXPECT_EQ(a, b);
  EXPECT_EQ(ha.counts, hb.counts);
  EXPECT_EQ(ha.total(), v.size());
}

// Three-class Otsu against skimage.filters.threshold_multiotsu(classes=3): value by value on data of ≤ 256 values
// (the same thresholds), and on 16-bit data through the same rebinning into 256 bins (skimage given the rebinned
// histogram; the bin it picks mapped to its largest value) — air, a light container and particles.
TEST(Otsu, ThreeClassesEqualScikitImage) {
  ASSERT_TRUE(test::peers_available()) << "python3-skimage is missing: run setup.sh";
  std::mt19937_64 rng(4);
  struct Case { double a, b, c, sigma; };
  const Case cases[] = {{20, 90, 200, 12}, {24000, 28000, 34000, 900}, {6000, 14000, 26000, 2000}};
  for (const auto& k : cases) {
    std::normal_distribution<double> n(0, k.sigma);
    std::discrete_distribution<int> cls({0.6, 0.15, 0.25});
    Volume<std::uint16_t> v({16, 24, 24});
    const double hi = k.c < 256 ? 255.0 : 65535.0;
    for (auto& x : v) {
      const int q = cls(rng);
      x = static_cast<std::uint16_t>(std::clamp((q == 0 ? k.a : q == 1 ? k.b : k.c) + n(rng), 0.0, hi));
    }
    const Otsu3Result ours = otsu3(histogram(v.view()));
    EXPECT_LT(ours.t1, ours.t2);
    EXPECT_GT(double(ours.t1), k.a) << k.a;
    EXPECT_LT(double(ours.t1), k.b) << k.a;
    EXPECT_GT(double(ours.t2), k.b) << k.a;
    EXPECT_LT(double(ours.t2), k.c) << k.a;
    test::TempDir tmp;
    test::write_npy(tmp / "v.npy", v);
    std::string out;
    const int rc = test::run_python(
        "import sys, numpy as np\n"
        "from skimage.filters import threshold_multiotsu\n"
        "v = np.load(sys.argv[1]).astype(np.int64).ravel()\n"
        "lo, hi = int(v.min()), int(v.max()); span = hi - lo + 1\n"
        "if span <= 256:\n"
        "    t = threshold_multiotsu(v.astype(np.uint16), classes=3)\n"
        "else:\n"
        "    b = (v - lo) * 256 // span\n"
        "    counts = np.bincount(b, minlength=256)\n"
        "    idx = threshold_multiotsu(hist=(counts, np.arange(256)), classes=3)\n"
        "    t = [max(u for u in range(lo, hi + 1) if (u - lo) * 256 // span == int(i)) for i in idx]\n"
        "print(int(t[0]), int(t[1]))\n",
        {(tmp / "v.npy").string()}, &out);
    ASSERT_EQ(rc, 0) << out;
    std::istringstream is(out);
    std::int64_t s1 = 0, s2 = 0;
    is >> s1 >> s2;
    EXPECT_EQ(ours.t1, s1) << "case " << k.a;
    EXPECT_EQ(ours.t2, s2) << "case " << k.a;
  }
  // fewer than three values: both thresholds at Otsu's
  Volume<std::uint16_t> two({2, 2, 2});
  for (std::size_t i = 0; i < two.size(); ++i) two.data()[i] = i % 2 ? 900 : 100;
  const Otsu3Result t2 = otsu3(histogram(two.view()));
  EXPECT_EQ(t2.t1, 100);
  EXPECT_EQ(t2.t2, 100);
  EXPECT_THROW(otsu3(histogram(two.view()), 2), ParameterError);
}
