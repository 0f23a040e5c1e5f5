// Lee 3D thinning (ct/skeleton.hpp) against the peer skimage.morphology.skeletonize_3d (Debian python3-skimage
// 0.19.3) voxel for voxel, against a brute-force topology count (26-components and the Euler number of the closed
// voxel complex, counted cell by cell), and the thin-bar behaviour with and without preserve_thin.
#include <gtest/gtest.h>
#include <omp.h>

#include <array>
#include <cmath>
#include <cstdlib>
#include <deque>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "ct/skeleton.hpp"
#include "testutil.hpp"

using namespace ct;
using ct::test::blob_mask;

namespace {

const char* kSkimageSkeleton = R"PY(
import sys, numpy as np
from skimage.morphology import skeletonize_3d
d, n = sys.argv[1], int(sys.argv[2])
for i in range(n):
    m = np.load(f"{d}/in{i}.npy")
    s = skeletonize_3d(m)
    np.save(f"{d}/out{i}.npy", (s != 0).astype(np.uint8))
)PY";

// The peer's skeleton of each mask (one python run for all of them).
std::vector<Mask> peer_skeletons(const std::vector<Mask>& masks) {
  ct::test::TempDir tmp;
  for (std::size_t i = 0; i < masks.size(); ++i)
    ct::test::write_npy(tmp / ("in" + std::to_string(i) + ".npy"), masks[i]);
  std::string out;
  const int rc = ct::test::run_python(kSkimageSkeleton, {tmp.path.string(), std::to_string(masks.size())}, &out);
  EXPECT_EQ(rc, 0) << out;
  std::vector<Mask> ref;
  if (rc != 0) return ref;
  for (std::size_t i = 0; i < masks.size(); ++i)
    ref.push_back(ct::test::read_npy<std::uint8_t>(tmp / ("out" + std::to_string(i) + ".npy")));
  return ref;
}

index_t count(const Mask& m) {
  index_t n = 0;
  for (auto v : m) n += v != 0;
  return n;
}

index_t n_differ(const Mask& a, const Mask& b) {
  if (a.shape() != b.shape()) return -1;
  index_t n = 0;
  for (index_t v = 0; v < a.size(); ++v) n += (a[v] != 0) != (b[v] != 0);
  return n;
}

// Brute-force topology: 26-connected components by flood fill.
index_t components26(const Mask& m) {
  Mask seen(m.shape());
  index_t n = 0;
  std::deque<std::array<index_t, 3>> q;
  for (index_t i = 0; i < m.nz(); ++i)
    for (index_t j = 0; j < m.ny(); ++j)
      for (index_t k = 0; k < m.nx(); ++k) {
        if (!m(i, j, k) || seen(i, j, k)) continue;
        ++n;
        seen(i, j, k) = 1;
        q.push_back({i, j, k});
        while (!q.empty()) {
          auto [a, b, c] = q.front();
          q.pop_front();
          for (index_t dz = -1; dz <= 1; ++dz)
            for (index_t dy = -1; dy <= 1; ++dy)
              for (index_t dx = -1; dx <= 1; ++dx) {
                const index_t z = a + dz, y = b + dy, x = c + dx;
                if (m.in_bounds(z, y, x) && m(z, y, x) && !seen(z, y, x)) {
                  seen(z, y, x) = 1;
                  q.push_back({z, y, x});
                }
              }
        }
      }
  return n;
}

// Euler number V − E + F − C of the union of closed unit voxels (the 26-connected object's χ = components −
// tunnels + cavities), by listing every cell: cells are keyed by their centre in doubled coordinates.
long euler_number(const Mask& m) {
  std::set<std::tuple<index_t, index_t, index_t>> cells[4];
  for (index_t i = 0; i < m.nz(); ++i)
    for (index_t j = 0; j < m.ny(); ++j)
      for (index_t k = 0; k < m.nx(); ++k) {
        if (!m(i, j, k)) continue;
        for (int a = 0; a < 3; ++a)
          for (int b = 0; b < 3; ++b)
            for (int c = 0; c < 3; ++c) {
              const int dim = (a == 1) + (b == 1) + (c == 1);
              cells[dim].insert({2 * i + a, 2 * j + b, 2 * k + c});
            }
      }
  return long(cells[0].size()) - long(cells[1].size()) + long(cells[2].size()) - long(cells[3].size());
}

Mask box(Shape s, Offset lo, Shape b) {
  Mask m(s);
  for (index_t i = lo.z; i < lo.z + b.nz; ++i)
    for (index_t j = lo.y; j < lo.y + b.ny; ++j)
      for (index_t k = lo.x; k < lo.x + b.nx; ++k) m(i, j, k) = 1;
  return m;
}

// Voxels whose centre satisfies f(x, y, z) (voxel units, relative to the volume centre).
template <class F>
Mask shape_mask(Shape s, F&& f) {
  Mask m(s);
  const double cz = 0.5 * double(s.nz - 1), cy = 0.5 * double(s.ny - 1), cx = 0.5 * double(s.nx - 1);
  for (index_t i = 0; i < s.nz; ++i)
    for (index_t j = 0; j < s.ny; ++j)
      for (index_t k = 0; k < s.nx; ++k) m(i, j, k) = f(double(k) - cx, double(j) - cy, double(i) - cz) ? 1 : 0;
  return m;
}

// Three orthogonal capsules (radius r, half-span h) along the columns of the rotation by `deg` about (1, 1, 1).
Mask hexapod(index_t n, double r, double h, double deg) {
  const double a = deg * M_PI / 180.0, c = std::cos(a), s = std::sin(a), t = 1 - c, u = 1 / std::sqrt(3.0);
  const double R[3][3] = {{t * u * u + c, t * u * u - s * u, t * u * u + s * u},
                          {t * u * u + s * u, t * u * u + c, t * u * u - s * u},
                          {t * u * u - s * u, t * u * u + s * u, t * u * u + c}};
  return shape_mask({n, n, n}, [&](double x, double y, double z) {
    for (int ax = 0; ax < 3; ++ax) {
      const double p = x * R[0][ax] + y * R[1][ax] + z * R[2][ax];
      const double q = std::clamp(p, -h, h);
      const double dx = x - q * R[0][ax], dy = y - q * R[1][ax], dz = z - q * R[2][ax];
      if (dx * dx + dy * dy + dz * dz <= r * r) return true;
    }
    return false;
  });
}

struct Case {
  std::string name;
  Mask mask;
};

std::vector<Case> peer_cases() {
  std::vector<Case> c;
  for (std::uint64_t seed : {1, 2, 3})
    c.push_back({"blobs" + std::to_string(seed), blob_mask({40, 40, 40}, 12, 3.0, 8.0, seed)});
  c.push_back({"dense_blobs", blob_mask({24, 30, 36}, 40, 2.0, 6.0, 7)});
  c.push_back({"box", box({20, 24, 28}, {3, 4, 5}, {12, 15, 19})});
  c.push_back({"hexapod", hexapod(40, 4.5, 15.0, 0.0)});
  c.push_back({"hexapod_rot", hexapod(40, 4.5, 14.0, 27.0)});
  c.push_back(
      {"sphere", shape_mask({25, 25, 25}, [](double x, double y, double z) { return x * x + y * y + z * z <= 100; })});
  c.push_back({"shell", shape_mask({27, 27, 27}, [](double x, double y, double z) {
                 const double r2 = x * x + y * y + z * z;
                 return r2 <= 144 && r2 > 64;
               })});
  c.push_back({"torus", shape_mask({14, 34, 34}, [](double x, double y, double z) {
                 const double q = std::hypot(x, y) - 11.0;
                 return q * q + z * z <= 16.0;
               })});
  // 1-voxel-thin objects: a straight line, a diagonal line, a plane, a thin ring.
  c.push_back({"line", box({9, 10, 30}, {4, 5, 2}, {1, 1, 25})});
  {
    Mask m({20, 20, 20});
    for (index_t t = 2; t < 18; ++t) m(t, t, 19 - t) = 1;
    c.push_back({"diagonal", std::move(m)});
  }
  c.push_back({"plane", box({10, 20, 20}, {5, 2, 3}, {1, 15, 14})});
  c.push_back({"ring", shape_mask({5, 25, 25}, [](double x, double y, double z) {
                 const double q = std::hypot(x, y);
                 return z == 0 && q <= 10.0 && q > 9.0;
               })});
  // Touching the border: a box filling the x range, a blob field cut by every face.
  c.push_back({"box_border", box({12, 14, 16}, {0, 2, 0}, {10, 12, 16})});
  c.push_back({"blobs_border", blob_mask({20, 22, 24}, 20, 3.0, 7.0, 11)});
  // nz = 1 volumes (the peer then runs only the four x/y sub-iterations).
  c.push_back({"slice_blobs", blob_mask({1, 40, 40}, 10, 3.0, 9.0, 5)});
  c.push_back({"slice_box", box({1, 12, 20}, {0, 2, 3}, {1, 7, 14})});
  c.push_back({"empty", Mask({8, 9, 10})});
  c.push_back({"full", Mask({12, 10, 9}, std::uint8_t(1))});
  c.push_back({"bar4", box({8, 8, 30}, {2, 2, 3}, {4, 4, 24})});
  c.push_back({"single", box({3, 3, 3}, {1, 1, 1}, {1, 1, 1})});
  // White noise: every local configuration, many thin and touching parts.
  c.push_back({"noise50", ct::test::random_mask({16, 18, 20}, 0.5, 9)});
  c.push_back({"noise75", ct::test::random_mask({16, 18, 20}, 0.75, 10)});
  c.push_back({"slice_noise", ct::test::random_mask({1, 30, 30}, 0.6, 11)});
  return c;
}

}  // namespace

TEST(Skeleton, EqualsSkimageSkeletonize3d) {
  ASSERT_TRUE(ct::test::peers_available()) << "python3 with numpy/scipy/skimage is required (setup.sh installs it)";
  auto cases = peer_cases();
  std::vector<Mask> masks;
  for (auto& c : cases) masks.push_back(c.mask);
  const auto ref = peer_skeletons(masks);
  ASSERT_EQ(ref.size(), cases.size());
  index_t nontrivial = 0;
  for (std::size_t i = 0; i < cases.size(); ++i) {
    SCOPED_TRACE(cases[i].name);
    const Mask got = skeletonize(cases[i].mask);
    ASSERT_EQ(got.shape(), cases[i].mask.shape());
    EXPECT_EQ(n_differ(got, ref[i]), 0) << "ours " << count(got) << " voxels, skimage " << count(ref[i]);
    for (auto v : got) ASSERT_LE(v, 1);
    // The skeleton is a subset of the object.
    for (index_t v = 0; v < got.size(); ++v) ASSERT_TRUE(!got[v] || cases[i].mask[v]);
    nontrivial += count(got) > 0 && count(got) < count(cases[i].mask);
  }
  EXPECT_GE(nontrivial, 15);  // the cases really thin something
}

TEST(Skeleton, ShapeOffsetSpacingAndStridedInput) {
  Mask m = blob_mask({20, 22, 24}, 10, 2.0, 6.0, 3);
  m.set_spacing({0.1, 0.2, 0.3});
  m.set_offset({5, 6, 7});
  const auto crop = m.crop({2, 3, 4}, {15, 16, 17});  // strided view
  const Mask a = skeletonize(crop), b = skeletonize(Mask::copy_of(crop));
  EXPECT_EQ(a.shape(), (Shape{15, 16, 17}));
  EXPECT_EQ(a.offset(), (Offset{7, 9, 11}));
  EXPECT_EQ(a.spacing(), (Spacing{0.1, 0.2, 0.3}));
  EXPECT_EQ(n_differ(a, b), 0);
  EXPECT_GT(count(a), 0);
  // Foreground is any non-zero value.
  Mask g = Mask::copy_of(crop);
  for (auto& v : g) v = v ? 200 : 0;
  EXPECT_EQ(n_differ(skeletonize(g), a), 0);
  EXPECT_EQ(skeletonize(Mask(Shape{0, 4, 4})).shape(), (Shape{0, 4, 4}));
}

TEST(Skeleton, ThinBarVanishesInPeerKeptByPreserveThin) {
  ASSERT_TRUE(ct::test::peers_available()) << "python3 with numpy/scipy/skimage is required (setup.sh installs it)";
  // 4×4×N and 2×2×N bars along x (and a 4×4×N bar along z): the peer erases them completely (scikit-image #3757).
  std::vector<Mask> bars = {box({8, 8, 40}, {2, 2, 4}, {4, 4, 30}), box({6, 6, 30}, {2, 2, 3}, {2, 2, 20}),
                            box({36, 8, 8}, {3, 2, 2}, {28, 4, 4})};
  const index_t length[] = {30, 20, 28};
  const auto ref = peer_skeletons(bars);
  ASSERT_EQ(ref.size(), bars.size());
  for (std::size_t b = 0; b < bars.size(); ++b) {
    SCOPED_TRACE("bar " + std::to_string(b));
    EXPECT_EQ(count(ref[b]), 0) << "the peer no longer erases the bar";
    EXPECT_EQ(count(skeletonize(bars[b])), 0);
    const Mask thin = skeletonize(bars[b], {.preserve_thin = true});
    // A 1-voxel line along the bar's axis, N − 4 … N voxels long.
    EXPECT_LE(count(thin), length[b]);
    EXPECT_GE(count(thin), length[b] - 4);  // the ends shrink by up to two voxels each (measured: 26 of 30)
    EXPECT_EQ(components26(thin), 1);
    // A simple path (two end points, every other voxel with two 26-neighbours) inside the bar's central 2×2 voxel
    // lines (the even width has no central voxel line; the path may step between them).
    index_t ends = 0, inner = 0, outside = 0;
    const Offset lo = b == 2 ? Offset{3, 2, 2} : Offset{2, 2, b == 0 ? 4 : 3};
    const index_t w = b == 1 ? 2 : 4;
    for (index_t i = 0; i < thin.nz(); ++i)
      for (index_t j = 0; j < thin.ny(); ++j)
        for (index_t k = 0; k < thin.nx(); ++k) {
          if (!thin(i, j, k)) continue;
          int nb = 0;
          for (index_t dz = -1; dz <= 1; ++dz)
            for (index_t dy = -1; dy <= 1; ++dy)
              for (index_t dx = -1; dx <= 1; ++dx)
                nb += (dz || dy || dx) && thin.in_bounds(i + dz, j + dy, k + dx) && thin(i + dz, j + dy, k + dx);
          ends += nb == 1;
          inner += nb == 2;
          const index_t a0 = b == 2 ? j - lo.y : i - lo.z, a1 = b == 2 ? k - lo.x : j - lo.y;
          outside += std::abs(2 * a0 - (w - 1)) > 1 || std::abs(2 * a1 - (w - 1)) > 1;
        }
    EXPECT_EQ(ends, 2);
    EXPECT_EQ(inner, count(thin) - 2);
    EXPECT_EQ(outside, 0);
  }
  // A 5×5 (odd) bar has a centreline of its own: both modes give it, the same as the peer.
  const Mask odd = box({9, 9, 30}, {2, 2, 3}, {5, 5, 24});
  const auto odd_ref = peer_skeletons({odd});
  ASSERT_EQ(odd_ref.size(), 1u);
  EXPECT_EQ(n_differ(skeletonize(odd), odd_ref[0]), 0);
  EXPECT_GT(count(odd_ref[0]), 15);
}

TEST(Skeleton, PreserveThinKeepsTopologyOnRandomInputs) {
  int nontrivial = 0;
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const Mask m = blob_mask({24, 26, 28}, 25, 1.5, 5.0, 100 + seed);
    const index_t c0 = components26(m);
    const long e0 = euler_number(m);
    const Mask s = skeletonize(m, {.preserve_thin = true});
    EXPECT_EQ(components26(s), c0);
    EXPECT_EQ(euler_number(s), e0);
    EXPECT_LT(count(s), count(m) / 4);
    nontrivial += e0 != c0;  // some inputs have tunnels or cavities
  }
  EXPECT_GE(nontrivial, 1);
  // White noise (many thin parts): components never vanish; the Euler number, not guaranteed (the re-check keeps
  // the peer's component test only), is measured equal on these seeds.
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    SCOPED_TRACE("noise seed " + std::to_string(seed));
    const Mask m = ct::test::random_mask({14, 16, 18}, 0.45 + 0.1 * double(seed), 400 + seed);
    const Mask s = skeletonize(m, {.preserve_thin = true});
    EXPECT_EQ(components26(s), components26(m));
    EXPECT_EQ(euler_number(s), euler_number(m));
  }
  // Known objects: a torus keeps its tunnel (χ = 0), a shell its cavity (χ = 2).
  const Mask torus = shape_mask({14, 34, 34}, [](double x, double y, double z) {
    const double q = std::hypot(x, y) - 11.0;
    return q * q + z * z <= 16.0;
  });
  const Mask shell = shape_mask({27, 27, 27}, [](double x, double y, double z) {
    const double r2 = x * x + y * y + z * z;
    return r2 <= 144 && r2 > 64;
  });
  EXPECT_EQ(euler_number(torus), 0);
  EXPECT_EQ(euler_number(shell), 2);
  for (bool thin : {false, true}) {
    EXPECT_EQ(euler_number(skeletonize(torus, {.preserve_thin = thin})), 0);
    EXPECT_EQ(euler_number(skeletonize(shell, {.preserve_thin = thin})), 2);
  }
}

TEST(Skeleton, DefaultModeLosesComponentsPreserveThinDoesNot) {
  // The default (peer) re-check omits the end-point and Euler tests, so small or even-width parts of random blobs
  // vanish; preserve_thin keeps every component and the Euler number on the same inputs.
  index_t lost = 0;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const Mask m = blob_mask({24, 26, 28}, 12, 3.0, 6.0, 200 + seed);
    const index_t c0 = components26(m);
    const index_t c_default = components26(skeletonize(m));
    EXPECT_LE(c_default, c0);
    lost += c0 - c_default;
    const Mask s = skeletonize(m, {.preserve_thin = true});
    EXPECT_EQ(components26(s), c0);
    EXPECT_EQ(euler_number(s), euler_number(m));
  }
  EXPECT_GE(lost, 2);  // measured: seeds 3 and 4 lose 3 and 1 components
}

TEST(Skeleton, EachIsDeterministicAcrossThreads) {
  std::vector<Mask> masks;
  for (std::uint64_t seed = 1; seed <= 6; ++seed) masks.push_back(blob_mask({18, 20, 22}, 8, 2.0, 6.0, 300 + seed));
  masks.push_back(Mask({0, 3, 3}));
  masks.push_back(hexapod(30, 3.5, 11.0, 15.0));
  std::vector<MaskView> views;
  for (const auto& m : masks) views.push_back(m.view());
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const auto one = skeletonize_each(views, {.preserve_thin = true});
  omp_set_num_threads(2);
  const auto two = skeletonize_each(views, {.preserve_thin = true});
  const auto two_default = skeletonize_each(views);
  omp_set_num_threads(saved);
  ASSERT_EQ(one.size(), masks.size());
  ASSERT_EQ(two.size(), masks.size());
  for (std::size_t i = 0; i < masks.size(); ++i) {
    EXPECT_EQ(n_differ(one[i], two[i]), 0);
    EXPECT_EQ(n_differ(two[i], skeletonize(masks[i], {.preserve_thin = true})), 0);
    EXPECT_EQ(n_differ(two_default[i], skeletonize(masks[i])), 0);
  }
}

TEST(Skeleton, ThinArmedHexapodKeepsSixArms) {
  // Eroded arms a few voxels wide (the risk point 5 of issue 4 names): arm radius 1.5-2.5 voxels about axes through
  // the half-integer centre (even-width cross-sections). Measured: the default (= skimage) keeps only 3 of the 6
  // arms of the axis-aligned ones (the other three are eaten like the 4x4xN bar); preserve_thin keeps all six.
  for (double r : {1.5, 2.0, 2.5}) {
    SCOPED_TRACE("arm radius " + std::to_string(r));
    const Mask m = hexapod(36, r, 14.0, 0.0);
    for (bool thin : {false, true}) {
      const Mask s = skeletonize(m, {.preserve_thin = thin});
      EXPECT_EQ(components26(s), 1);
      // Arm reach along each of the six directions ±x, ±y, ±z (tips at 14 + r from the centre 17.5).
      int arms = 0;
      for (int ax = 0; ax < 3; ++ax)
        for (int sign : {-1, 1}) {
          double reach = -1e9;
          for (index_t i = 0; i < s.nz(); ++i)
            for (index_t j = 0; j < s.ny(); ++j)
              for (index_t k = 0; k < s.nx(); ++k)
                if (s(i, j, k)) {
                  const double p[3] = {double(k) - 17.5, double(j) - 17.5, double(i) - 17.5};
                  reach = std::max(reach, sign * p[ax]);
                }
          arms += reach >= 10.0;
        }
      EXPECT_EQ(arms, thin ? 6 : 3) << (thin ? "preserve_thin" : "default");
    }
  }
  // Rotated (27 degrees about (1, 1, 1)): preserve_thin keeps the topology (one tree, Euler number 1).
  for (double r : {1.5, 2.0, 2.5}) {
    const Mask s = skeletonize(hexapod(36, r, 14.0, 27.0), {.preserve_thin = true});
    EXPECT_EQ(components26(s), 1);
    EXPECT_EQ(euler_number(s), 1);
  }
}
