// Exact EDT and erosion (ct/distance.hpp) against brute force (all pairs), analytic cases and scipy.ndimage.
#include "ct/distance.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "testutil.hpp"

using namespace ct;
using ct::test::blob_mask;
using ct::test::random_mask;

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// Squared distance (mm², double) of every voxel to the nearest background voxel, all pairs; +inf without background.
std::vector<double> brute_sq(const Mask& m, Spacing s) {
  std::vector<index_t> bg;
  for (index_t n = 0; n < m.size(); ++n)
    if (m[n] == 0) bg.push_back(n);
  std::vector<double> d(static_cast<std::size_t>(m.size()), std::numeric_limits<double>::infinity());
  const index_t nx = m.nx(), ny = m.ny();
  for (index_t n = 0; n < m.size(); ++n) {
    if (m[n] == 0) {
      d[n] = 0;
      continue;
    }
    const index_t i = n / (ny * nx), j = (n / nx) % ny, k = n % nx;
    for (index_t b : bg) {
      const double dz = double(b / (ny * nx) - i) * s.z_mm, dy = double((b / nx) % ny - j) * s.y_mm,
                   dx = double(b % nx - k) * s.x_mm;
      d[n] = std::min(d[n], dz * dz + dy * dy + dx * dx);
    }
  }
  return d;
}

// Spacings whose squares are exact in binary and in integer ratios: every value is exact, compared with ==.
const Spacing kExactSpacings[] = {Spacing{1, 1, 1}, Spacing{2, 1, 1}, Spacing{1, 0.5, 0.25}, Spacing{0.5, 1, 1},
                                  Spacing{1, 1, 3}};
// Arbitrary spacings: float32 rounding of intermediate values, compared within 4 float ulps.
const Spacing kOtherSpacings[] = {Spacing::isotropic(0.08), Spacing{0.3, 0.7, 1.1}, Spacing{0.1, 0.08, 0.06}};

const Shape kShapes[] = {{7, 9, 11}, {12, 5, 13}, {1, 13, 17}, {5, 1, 8}, {6, 7, 1}, {1, 1, 23},
                         {19, 1, 1}, {1, 21, 1},  {1, 1, 1},   {2, 2, 2}, {3, 40, 2}};

void expect_matches_brute(const Mask& m, Spacing s, bool exact, const std::string& what) {
  const Volume<float> d = distance_transform_sq(m, s);
  const Volume<float> r = distance_transform(m, s);
  ASSERT_EQ(d.shape(), m.shape()) << what;
  ASSERT_EQ(r.shape(), m.shape()) << what;
  const std::vector<double> ref = brute_sq(m, s);
  for (index_t n = 0; n < m.size(); ++n) {
    const float want = static_cast<float>(ref[n]), want_root = static_cast<float>(std::sqrt(ref[n]));
    if (exact || std::isinf(want) || want == 0.0f) {
      ASSERT_EQ(d[n], want) << what << " voxel " << n;
      ASSERT_EQ(r[n], want_root) << what << " voxel " << n;  // sqrt of the exact double, rounded once
    } else {
      ASSERT_NEAR(d[n], want, 4.0f * 1.2e-7f * want) << what << " voxel " << n;
      ASSERT_NEAR(r[n], want_root, 4.0f * 1.2e-7f * want_root) << what << " voxel " << n;
    }
  }
}

}  // namespace

TEST(DistanceTransform, MatchesBruteForceOnRandomMasks) {
  std::uint64_t seed = 1;
  for (const Shape& sh : kShapes)
    for (double p : {0.5, 0.85, 0.97})
      for (int rep = 0; rep < 2; ++rep) {
        const Mask m = random_mask(sh, p, seed++);
        for (const Spacing& s : kExactSpacings)
          expect_matches_brute(m, s, true, to_string(sh) + " p=" + std::to_string(p) + " exact spacing");
        for (const Spacing& s : kOtherSpacings)
          expect_matches_brute(m, s, false, to_string(sh) + " p=" + std::to_string(p) + " other spacing");
      }
}

TEST(DistanceTransform, MatchesBruteForceOnBlobs) {
  const Mask m = blob_mask({14, 16, 18}, 5, 2.0, 6.0, 7);
  for (const Spacing& s : kExactSpacings) expect_matches_brute(m, s, true, "blobs");
  for (const Spacing& s : kOtherSpacings) expect_matches_brute(m, s, false, "blobs");
}

TEST(DistanceTransform, AllForegroundIsInfinite) {
  for (const Shape& sh : kShapes) {
    const Mask m(sh, std::uint8_t(1));
    const Volume<float> d = distance_transform_sq(m, Spacing{0.5, 1, 2});
    const Volume<float> r = distance_transform(m, Spacing{0.5, 1, 2});
    for (index_t n = 0; n < m.size(); ++n) {
      ASSERT_EQ(d[n], kInf);
      ASSERT_EQ(r[n], kInf);
    }
  }
}

TEST(DistanceTransform, AllBackgroundIsZero) {
  for (const Shape& sh : kShapes) {
    const Mask m(sh);
    const Volume<float> d = distance_transform_sq(m, Spacing{0.5, 1, 2});
    for (index_t n = 0; n < m.size(); ++n) ASSERT_EQ(d[n], 0.0f);
  }
}

TEST(DistanceTransform, SingleBackgroundVoxelGivesEuclideanNorm) {
  // One background voxel at (i0, j0, k0): d² = Σ (Δ·s)² exactly, for a dyadic anisotropic spacing.
  const Shape sh{9, 10, 11};
  Mask m(sh, std::uint8_t(1));
  m(2, 7, 4) = 0;
  const Spacing s{0.5, 2.0, 0.25};
  const Volume<float> d = distance_transform_sq(m, s);
  const Volume<float> r = distance_transform(m, s);
  for (index_t i = 0; i < sh.nz; ++i)
    for (index_t j = 0; j < sh.ny; ++j)
      for (index_t k = 0; k < sh.nx; ++k) {
        const double want = std::pow((i - 2) * 0.5, 2) + std::pow((j - 7) * 2.0, 2) + std::pow((k - 4) * 0.25, 2);
        ASSERT_EQ(d(i, j, k), float(want));
        ASSERT_EQ(r(i, j, k), float(std::sqrt(want)));
      }
}

TEST(DistanceTransform, SingleVoxelAndEmptyShapes) {
  EXPECT_EQ(distance_transform_sq(Mask(Shape{1, 1, 1}, std::uint8_t(1)))[0], kInf);
  EXPECT_EQ(distance_transform_sq(Mask(Shape{1, 1, 1}))[0], 0.0f);
  for (const Shape& sh : {Shape{0, 5, 5}, Shape{5, 0, 5}, Shape{5, 5, 0}, Shape{0, 0, 0}}) {
    const Mask m(sh);
    EXPECT_EQ(distance_transform_sq(m).shape(), sh);
    EXPECT_EQ(distance_transform(m).shape(), sh);
    EXPECT_EQ(erode(m, Radius::vox(2)).shape(), sh);
  }
}

TEST(DistanceTransform, AnyNonZeroIsForegroundAndViewsWork) {
  Mask m = random_mask({10, 12, 14}, 0.8, 99);
  Mask m255 = m;
  for (auto& v : m255) v = v ? std::uint8_t(255 - (&v - m255.data()) % 7) : 0;
  const Spacing s{1, 0.5, 0.25};
  const Volume<float> a = distance_transform_sq(m, s), b = distance_transform_sq(m255, s);
  for (index_t n = 0; n < m.size(); ++n) ASSERT_EQ(a[n], b[n]);
  // A strided crop gives the same as its contiguous copy, and keeps the crop's offset.
  const MaskView crop = m.crop({2, 3, 1}, {6, 7, 9});
  const Mask copy = Mask::copy_of(crop);
  const Volume<float> c = distance_transform_sq(crop, s), e = distance_transform_sq(copy, s);
  EXPECT_EQ(c.offset(), (Offset{2, 3, 1}));
  EXPECT_EQ(c.spacing(), s);
  for (index_t n = 0; n < c.size(); ++n) ASSERT_EQ(c[n], e[n]);
  const Mask ec = erode(crop, Radius::vox(1.5), s), ee = erode(copy, Radius::vox(1.5), s);
  EXPECT_EQ(ec.offset(), (Offset{2, 3, 1}));
  for (index_t n = 0; n < ec.size(); ++n) ASSERT_EQ(ec[n], ee[n]);
  // The one-argument form uses the mask's own spacing.
  Mask ms = m;
  ms.set_spacing(s);
  const Volume<float> f = distance_transform_sq(ms);
  for (index_t n = 0; n < m.size(); ++n) ASSERT_EQ(f[n], a[n]);
}

TEST(DistanceTransform, RejectsBadSpacing) {
  const Mask m(Shape{3, 3, 3}, std::uint8_t(1));
  EXPECT_THROW(distance_transform_sq(m, Spacing{0, 1, 1}), ParameterError);
  EXPECT_THROW(distance_transform(m, Spacing{1, -1, 1}), ParameterError);
  EXPECT_THROW(distance_transform_sq(m, Spacing{1, 1, std::nan("")}), ParameterError);
  EXPECT_THROW(distance_transform_sq(m, Spacing{1, 1, kInf}), ParameterError);
  EXPECT_THROW(erode(m, Radius::mm(1.0), Spacing{1, 0, 1}), ParameterError);
  EXPECT_NO_THROW(erode(m, Radius::vox(1.0), Spacing{1, 0, 1}));  // spacing is not used in voxel units
  EXPECT_THROW(erode(m, Radius::vox(-1.0)), ParameterError);
  EXPECT_THROW(erode(m, Radius::mm(std::nan("")), Spacing{}), ParameterError);
}

TEST(DistanceTransform, IdenticalForOneAndTwoThreads) {
  Mask m = blob_mask({40, 37, 45}, 25, 2.0, 7.0, 3);
  const Mask noise = random_mask(m.shape(), 0.03, 4);
  for (index_t n = 0; n < m.size(); ++n) m[n] = m[n] && !noise[n];
  const Spacing s{0.3, 0.7, 1.1};
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const Volume<float> d1 = distance_transform_sq(m, s), r1 = distance_transform(m, s);
  const Mask e1 = erode(m, Radius::mm(1.9), s), v1 = erode(m, Radius::vox(2.2));
  omp_set_num_threads(2);
  const Volume<float> d2 = distance_transform_sq(m, s), r2 = distance_transform(m, s);
  const Mask e2 = erode(m, Radius::mm(1.9), s), v2 = erode(m, Radius::vox(2.2));
  omp_set_num_threads(saved);
  index_t kept = 0;
  for (index_t n = 0; n < m.size(); ++n) {
    ASSERT_EQ(d1[n], d2[n]);
    ASSERT_EQ(r1[n], r2[n]);
    ASSERT_EQ(e1[n], e2[n]);
    ASSERT_EQ(v1[n], v2[n]);
    kept += e1[n];
  }
  EXPECT_GT(kept, 0);  // the erosion is not trivially empty
}

// ---------------------------------------------------------------------------------------------------------------
// Erosion.

namespace {
// (sqrt of the brute-force squared distance ≥ r), the way scipy's EDT is thresholded; distances in voxels when
// `vox`, else in mm.
Mask brute_erode(const Mask& m, double r, Spacing s) {
  const std::vector<double> d2 = brute_sq(m, s);
  Mask out(m.shape(), m.spacing(), m.offset());
  for (index_t n = 0; n < m.size(); ++n) out[n] = (m[n] != 0 && std::sqrt(d2[n]) >= r) ? 1 : 0;
  return out;
}
void expect_same(const Mask& a, const Mask& b, const std::string& what) {
  ASSERT_EQ(a.shape(), b.shape()) << what;
  for (index_t n = 0; n < a.size(); ++n) ASSERT_EQ(a[n], b[n]) << what << " voxel " << n;
}
}  // namespace

TEST(Erode, MatchesBruteForce) {
  std::uint64_t seed = 100;
  for (const Shape& sh : kShapes)
    for (double p : {0.7, 0.95}) {
      const Mask m = random_mask(sh, p, seed++);
      for (double r : {0.0, 0.5, 1.0, 1.5, 2.0, std::sqrt(5.0), 3.0, 4.5, 100.0, double(kInf)})
        expect_same(erode(m, Radius::vox(r)), brute_erode(m, r, Spacing{}),
                    to_string(sh) + " vox r=" + std::to_string(r));
      for (const Spacing& s : kExactSpacings)
        for (double r : {0.75, 1.0, 2.0, 2.6})
          expect_same(erode(m, Radius::mm(r), s), brute_erode(m, r, s), to_string(sh) + " mm r=" + std::to_string(r));
      for (double r : {0.13, 0.25, 0.41})
        expect_same(erode(m, Radius::mm(r), Spacing{0.1, 0.08, 0.06}), brute_erode(m, r, Spacing{0.1, 0.08, 0.06}),
                    to_string(sh) + " aniso mm r=" + std::to_string(r));
    }
}

TEST(Erode, TieIsKept) {
  // A row 0 1 1 1 1 1 1 1 0: distances 1 2 3 4 3 2 1. r = 3 keeps exactly the three voxels at distance 3, 4, 3.
  Mask m(Shape{1, 1, 9}, std::uint8_t(1));
  m[0] = m[8] = 0;
  const Mask e3 = erode(m, Radius::vox(3.0));
  const std::uint8_t want3[9] = {0, 0, 0, 1, 1, 1, 0, 0, 0};
  for (int k = 0; k < 9; ++k) EXPECT_EQ(e3[k], want3[k]) << k;
  const Mask e3p = erode(m, Radius::vox(std::nextafter(3.0, 4.0)));
  for (int k = 0; k < 9; ++k) EXPECT_EQ(e3p[k], k == 4 ? 1 : 0) << k;
  // r = 0 keeps all the foreground; with the spacing 0.5 mm, r = 1.5 mm is the same tie as 3 voxels.
  const Mask e0 = erode(m, Radius::vox(0.0));
  for (int k = 0; k < 9; ++k) EXPECT_EQ(e0[k], m[k]) << k;
  const Mask emm = erode(m, Radius::mm(1.5), Spacing::isotropic(0.5));
  for (int k = 0; k < 9; ++k) EXPECT_EQ(emm[k], want3[k]) << k;
  // The same along z (the streamed axis) with the diagonal tie 3² + 4² = 5².
  Mask col(Shape{13, 1, 1}, std::uint8_t(1));
  col[0] = 0;
  Mask plane(Shape{13, 5, 1}, std::uint8_t(1));
  plane(0, 4, 0) = 0;  // voxel (i, j) is at distance sqrt(i² + (j − 4)²); (5, 1) → 5 exactly
  const Mask ep = erode(plane, Radius::vox(5.0));
  for (index_t i = 0; i < 13; ++i)
    for (index_t j = 0; j < 5; ++j) EXPECT_EQ(ep(i, j, 0), i * i + (j - 4) * (j - 4) >= 25 ? 1 : 0) << i << "," << j;
  const Mask ec = erode(col, Radius::vox(5.0));
  for (index_t i = 0; i < 13; ++i) EXPECT_EQ(ec[i], i >= 5 ? 1 : 0) << i;
}

TEST(Erode, NoBackgroundKeepsEverythingAndAllBackgroundNothing) {
  const Mask full(Shape{6, 5, 4}, std::uint8_t(3));
  for (double r : {0.0, 2.0, 1e6, double(kInf)}) {
    const Mask e = erode(full, Radius::vox(r));
    for (index_t n = 0; n < e.size(); ++n) ASSERT_EQ(e[n], 1);  // distance +inf ≥ r
  }
  const Mask empty(Shape{6, 5, 4});
  for (double r : {0.0, 2.0}) {
    const Mask e = erode(empty, Radius::vox(r));
    for (index_t n = 0; n < e.size(); ++n) ASSERT_EQ(e[n], 0);
  }
}

TEST(Erode, ReachAndWindow) {
  const Shape sh{50, 20, 30};
  EXPECT_EQ(Eroder(sh, Radius::vox(3.0), {}).reach(), 2);  // k² < 9 → k ≤ 2
  EXPECT_EQ(Eroder(sh, Radius::vox(3.5), {}).reach(), 3);
  EXPECT_EQ(Eroder(sh, Radius::vox(0.0), {}).reach(), 0);
  EXPECT_EQ(Eroder(sh, Radius::vox(1.0), {}).reach(), 0);
  EXPECT_EQ(Eroder(sh, Radius::mm(0.25), Spacing{0.1, 0.08, 0.06}).reach(), 2);  // 0.2 < 0.25 ≤ 0.3
  EXPECT_EQ(Eroder(sh, Radius::mm(0.3), Spacing{0.05, 1, 1}).reach(), 5);
  EXPECT_EQ(Eroder(sh, Radius::vox(1e9), {}).reach(), 49);  // capped at nz − 1
  EXPECT_EQ(Eroder(sh, Radius::vox(double(kInf)), {}).reach(), 49);
  // (2B + 2) int16 slices, B = max(R, min(16, nz)); plus one float slice per thread once slices are fed
  Eroder er(sh, Radius::vox(4.5), {});
  EXPECT_EQ(er.reach(), 4);
  EXPECT_EQ(er.window_bytes(), std::size_t(2 * (2 * 16 + 2) * 20 * 30));
  EXPECT_EQ(Eroder(sh, Radius::vox(20.5), {}).window_bytes(), std::size_t(2 * (2 * 20 + 2) * 20 * 30));
  EXPECT_EQ(Eroder({3, 20, 30}, Radius::vox(0.5), {}).window_bytes(), std::size_t(2 * (2 * 3 + 2) * 20 * 30));
  const int saved = omp_get_max_threads();
  omp_set_num_threads(2);
  er.push(Mask(Shape{10, 20, 30}, std::uint8_t(1)).view());
  EXPECT_EQ(er.window_bytes(), std::size_t((2 * (2 * 16 + 2) + 4 * 2) * 20 * 30));
  omp_set_num_threads(saved);
}

TEST(Erode, StreamingEqualsWholeVolume) {
  struct Case {
    Shape shape;
    Radius r;
    Spacing s;
    bool keeps_some;  // a check that the case is not trivially empty
  };
  const Mask blobs = blob_mask({37, 21, 26}, 12, 2.0, 6.0, 11);
  const Mask noisy = random_mask({29, 9, 11}, 0.97, 12);
  const Case cases[] = {{blobs.shape(), Radius::vox(3.2), {}, true},
                        {blobs.shape(), Radius::vox(1.0), {}, true},
                        {blobs.shape(), Radius::mm(1.3), {0.25, 1, 1}, true},
                        {noisy.shape(), Radius::vox(2.5), {}, true},
                        {noisy.shape(), Radius::vox(0.0), {}, true},
                        {noisy.shape(), Radius::vox(50.0), {}, false},
                        {noisy.shape(), Radius::mm(0.2), {0.05, 0.1, 0.1}, true}};
  for (const Case& c : cases) {
    const Mask& m = c.shape == blobs.shape() ? blobs : noisy;
    const Mask whole = erode(m, c.r, c.s);
    index_t kept = 0;
    for (auto v : whole) kept += v;
    const index_t R = Eroder(m.shape(), c.r, c.s).reach();
    for (index_t slab : {index_t(1), index_t(2), index_t(3), std::max<index_t>(R - 1, 1), std::max<index_t>(R, 1),
                         R + 1, index_t(7), m.nz() - 1, m.nz()}) {
      if (slab < 1) continue;
      const std::string what = "R=" + std::to_string(R) + " slab=" + std::to_string(slab);
      Eroder er(m.shape(), c.r, c.s);
      Mask got(m.shape());
      index_t next = 0;
      auto take = [&](const Mask& part) {
        ASSERT_EQ(part.offset().z, next) << what;
        ASSERT_EQ(part.ny(), m.ny());
        ASSERT_EQ(part.nx(), m.nx());
        std::copy(part.begin(), part.end(), got.data() + next * m.ny() * m.nx());
        next += part.nz();
      };
      for (index_t z = 0; z < m.nz(); z += slab) {
        take(er.push(m.view().slab(z, std::min(slab, m.nz() - z))));
        // a slice is released at most latency() slices after it was fed
        EXPECT_GE(er.slices_out(), er.slices_in() - er.latency()) << what;
        EXPECT_GE(er.latency(), R);
        EXPECT_LE(er.latency(), 2 * std::max<index_t>(R, 16) - 1);
        EXPECT_EQ(er.slices_out(), next);
      }
      take(er.finish());
      ASSERT_EQ(next, m.nz()) << what;
      expect_same(got, whole, what);
    }
    if (c.keeps_some) EXPECT_GT(kept, 0) << "r=" << c.r.value;
  }
}

TEST(Erode, ZChunksPerThreadEqualOneChunkAndBruteForce) {
  // erode() cuts volumes of ≥ 2·max(4R, 32) slices into one z-chunk per thread, each with R slices of halo:
  // 1, 2 and 3 threads must give the same voxels, equal to brute force.
  Mask m = blob_mask({100, 9, 10}, 18, 1.5, 4.5, 31);
  const Mask noise = random_mask(m.shape(), 0.02, 32);
  for (index_t n = 0; n < m.size(); ++n) m[n] = m[n] && !noise[n];
  const int saved = omp_get_max_threads();
  for (const auto& [r, s] : {std::pair{Radius::vox(1.5), Spacing{}}, std::pair{Radius::vox(3.0), Spacing{}},
                             std::pair{Radius::mm(0.9), Spacing{0.25, 1, 1}}}) {
    omp_set_num_threads(1);
    const Mask one = erode(m, r, s);
    const Mask ref = brute_erode(m, r.value, r.unit == Radius::Unit::mm ? s : Spacing{});
    expect_same(one, ref, "1 thread vs brute force");
    for (int t : {2, 3}) {
      omp_set_num_threads(t);
      expect_same(erode(m, r, s), one, std::to_string(t) + " threads");
    }
  }
  omp_set_num_threads(saved);
}

TEST(Erode, StreamingRejectsMisuse) {
  const Shape sh{10, 4, 5};
  const Mask m(sh, std::uint8_t(1));
  {
    Eroder er(sh, Radius::vox(2), {});
    EXPECT_THROW(er.push(Mask(Shape{2, 4, 6}).view()), ParameterError);
    EXPECT_THROW(er.push(Mask(Shape{2, 3, 5}).view()), ParameterError);
    er.push(m.view().slab(0, 6));
    EXPECT_THROW(er.finish(), ParameterError);                           // 6 of 10 slices
    EXPECT_THROW(er.push(Mask(Shape{5, 4, 5}).view()), ParameterError);  // 11 > 10
  }
  EXPECT_THROW(Eroder(sh, Radius::vox(-0.5), {}), ParameterError);
  EXPECT_THROW(Eroder(sh, Radius::mm(1.0), Spacing{1, 1, -1}), ParameterError);
}

// ---------------------------------------------------------------------------------------------------------------
// Against scipy.ndimage.distance_transform_edt.

namespace {
std::string fmt_double(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

// scipy's EDT of one mask for several samplings, in one python process: d_<i>.npy for sampling i.
const char* kScipyEdt = R"PY(
import sys, numpy as np
from scipy import ndimage
m = np.load(sys.argv[1])
v = [float(x) for x in sys.argv[3:]]
for i in range(len(v) // 3):
    d = ndimage.distance_transform_edt(m, sampling=tuple(v[3 * i:3 * i + 3]))
    np.save(f"{sys.argv[2]}/d_{i}.npy", d.astype(np.float64))
)PY";

std::vector<Volume<double>> scipy_edt(const Mask& m, const std::vector<Spacing>& spacings) {
  ct::test::TempDir tmp;
  ct::test::write_npy(tmp / "m.npy", m);
  std::vector<std::string> args{(tmp / "m.npy").string(), tmp.path.string()};
  for (const Spacing& s : spacings)
    for (double v : {s.z_mm, s.y_mm, s.x_mm}) args.push_back(fmt_double(v));
  std::string out;
  const int rc = ct::test::run_python(kScipyEdt, args, &out);
  EXPECT_EQ(rc, 0) << out;
  std::vector<Volume<double>> d;
  for (std::size_t i = 0; i < spacings.size(); ++i)
    d.push_back(ct::test::read_npy<double>(tmp / ("d_" + std::to_string(i) + ".npy")));
  return d;
}
}  // namespace

TEST(DistanceTransform, MatchesScipyOnBlobs) {
  ASSERT_TRUE(ct::test::peers_available()) << "Debian's python3-scipy is required (setup.sh installs it)";
  const Mask m = blob_mask({48, 48, 48}, 30, 3.0, 9.0, 21);
  index_t fg = 0;
  for (auto v : m) fg += v;
  ASSERT_GT(fg, m.size() / 10);
  ASSERT_LT(fg, m.size() * 9 / 10);
  const std::vector<Spacing> spacings{Spacing{1, 1, 1}, Spacing::isotropic(0.08), Spacing{0.1, 0.08, 0.06},
                                      Spacing{2.5, 1, 0.7}};
  const std::vector<Volume<double>> refs = scipy_edt(m, spacings);
  ASSERT_EQ(refs.size(), spacings.size());
  for (std::size_t si = 0; si < spacings.size(); ++si) {
    const Spacing& s = spacings[si];
    const Volume<double>& ref = refs[si];
    ASSERT_EQ(ref.shape(), m.shape());
    const Volume<float> d = distance_transform(m, s);
    const Volume<float> d2 = distance_transform_sq(m, s);
    double dmax = 0, err = 0, err2 = 0;
    for (index_t n = 0; n < m.size(); ++n) {
      dmax = std::max(dmax, ref[n]);
      err = std::max(err, std::abs(double(d[n]) - ref[n]));
      err2 = std::max(err2, std::abs(double(d2[n]) - ref[n] * ref[n]) / std::max(1e-30, ref[n] * ref[n]));
      if (m[n] == 0) ASSERT_EQ(d[n], 0.0f);
    }
    EXPECT_GT(dmax, 4.0 * std::min({s.z_mm, s.y_mm, s.x_mm}));  // deep enough to exercise all three passes
    EXPECT_LE(err, 1e-5 * dmax) << "spacing " << s.z_mm << "," << s.y_mm << "," << s.x_mm;
    EXPECT_LE(err2, 1e-6) << "relative error of the squared distance";
  }
}

TEST(Erode, MatchesScipyThresholdVoxelForVoxel) {
  ASSERT_TRUE(ct::test::peers_available()) << "Debian's python3-scipy is required (setup.sh installs it)";
  const Mask m = blob_mask({48, 44, 40}, 30, 3.0, 9.0, 22);
  struct Case {
    Spacing s;
    Radius r;
    double r_in_scipy_units;
  };
  // voxel radii (ties at integer squared distances are exact: √8 keeps the voxels at squared distance 8), and mm
  // radii with the spacing given to scipy, chosen where no voxel distance equals r (at an exact tie with a
  // non-dyadic spacing, the rounding of Σ(Δ·s)² decides, differently in scipy and here)
  const Case cases[] = {{{1, 1, 1}, Radius::vox(2.0), 2.0},
                        {{1, 1, 1}, Radius::vox(std::sqrt(8.0)), std::sqrt(8.0)},
                        {{1, 1, 1}, Radius::vox(3.0), 3.0},
                        {{1, 1, 1}, Radius::vox(4.7), 4.7},
                        {Spacing::isotropic(0.08), Radius::mm(0.25), 0.25},
                        {Spacing{0.1, 0.08, 0.06}, Radius::mm(0.33), 0.33},
                        {Spacing{2.5, 1, 0.7}, Radius::mm(2.95), 2.95}};  // no tie: see distance.hpp
  std::vector<Spacing> spacings;
  for (const Case& c : cases) spacings.push_back(c.s);
  const std::vector<Volume<double>> refs = scipy_edt(m, spacings);
  ASSERT_EQ(refs.size(), spacings.size());
  for (std::size_t ci = 0; ci < std::size(cases); ++ci) {
    const Case& c = cases[ci];
    const Volume<double>& ref = refs[ci];
    const Mask e = erode(m, c.r, c.s);
    Eroder er(m.shape(), c.r, c.s);
    Mask streamed(m.shape());
    index_t z = 0;
    for (index_t z0 = 0; z0 < m.nz(); z0 += 5) {
      const Mask part = er.push(m.view().slab(z0, std::min<index_t>(5, m.nz() - z0)));
      std::copy(part.begin(), part.end(), streamed.data() + z * m.ny() * m.nx());
      z += part.nz();
    }
    const Mask part = er.finish();
    std::copy(part.begin(), part.end(), streamed.data() + z * m.ny() * m.nx());
    index_t kept = 0, dropped = 0;
    for (index_t n = 0; n < m.size(); ++n) {
      const std::uint8_t want = (m[n] != 0 && ref[n] >= c.r_in_scipy_units) ? 1 : 0;
      ASSERT_EQ(e[n], want) << "r=" << c.r.value << " voxel " << n << " scipy distance " << ref[n];
      ASSERT_EQ(streamed[n], want) << "streamed, r=" << c.r.value << " voxel " << n;
      kept += want;
      dropped += m[n] && !want;
    }
    EXPECT_GT(kept, 0);
    EXPECT_GT(dropped, 0);
  }
}
