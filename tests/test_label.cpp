// Connected components (ct/label.hpp) against an analytic neighbourhood rule, a brute-force flood fill, and the peers
// scipy.ndimage.label / find_objects / center_of_mass and skimage.morphology.remove_small_objects.
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <array>
#include <cstdlib>
#include <deque>
#include <map>
#include <string>
#include <vector>

#include "ct/label.hpp"
#include "testutil.hpp"

using namespace ct;
using ct::test::blob_mask;
using ct::test::random_mask;

namespace {

constexpr std::array<Connectivity, 3> kAll{Connectivity::c6, Connectivity::c18, Connectivity::c26};
int rank_of(Connectivity c) { return c == Connectivity::c6 ? 1 : c == Connectivity::c18 ? 2 : 3; }

// Independent reference: breadth-first flood fill over the explicit neighbour offsets, started from each unlabelled
// foreground voxel in raster order (so labels are numbered in raster order of each component's first voxel).
Volume<std::uint32_t> flood_fill(const Mask& m, Connectivity c, index_t* n_out) {
  std::vector<std::array<index_t, 3>> offs;
  for (index_t dz = -1; dz <= 1; ++dz)
    for (index_t dy = -1; dy <= 1; ++dy)
      for (index_t dx = -1; dx <= 1; ++dx) {
        const index_t s = std::abs(dz) + std::abs(dy) + std::abs(dx);
        if (s > 0 && s <= rank_of(c)) offs.push_back({dz, dy, dx});
      }
  Volume<std::uint32_t> lab(m.shape());
  std::uint32_t n = 0;
  std::deque<std::array<index_t, 3>> q;
  for (index_t i = 0; i < m.nz(); ++i)
    for (index_t j = 0; j < m.ny(); ++j)
      for (index_t k = 0; k < m.nx(); ++k) {
        if (!m(i, j, k) || lab(i, j, k)) continue;
        lab(i, j, k) = ++n;
        q.push_back({i, j, k});
        while (!q.empty()) {
          auto [a, b, d] = q.front();
          q.pop_front();
          for (auto [dz, dy, dx] : offs) {
            const index_t z = a + dz, y = b + dy, x = d + dx;
            if (m.in_bounds(z, y, x) && m(z, y, x) && !lab(z, y, x)) {
              lab(z, y, x) = n;
              q.push_back({z, y, x});
            }
          }
        }
      }
  *n_out = n;
  return lab;
}

// Statistics by definition, from a label volume.
std::vector<ComponentStats> brute_stats(const Volume<std::uint32_t>& lab, index_t n) {
  std::vector<ComponentStats> st(static_cast<std::size_t>(n));
  std::vector<bool> seen(static_cast<std::size_t>(n), false);
  for (index_t i = 0; i < lab.nz(); ++i)
    for (index_t j = 0; j < lab.ny(); ++j)
      for (index_t k = 0; k < lab.nx(); ++k) {
        const auto l = lab(i, j, k);
        if (!l) continue;
        auto& s = st[l - 1];
        if (!seen[l - 1]) {
          seen[l - 1] = true;
          s.box_lo = {i, j, k};
          s.box_hi = {i + 1, j + 1, k + 1};
        }
        s.voxels++;
        s.sum_x += k;
        s.sum_y += j;
        s.sum_z += i;
        s.box_lo = {std::min(s.box_lo.z, i), std::min(s.box_lo.y, j), std::min(s.box_lo.x, k)};
        s.box_hi = {std::max(s.box_hi.z, i + 1), std::max(s.box_hi.y, j + 1), std::max(s.box_hi.x, k + 1)};
      }
  return st;
}

template <class T>
::testing::AssertionResult volumes_equal(const Volume<T>& a, const Volume<T>& b) {
  if (!(a.shape() == b.shape())) return ::testing::AssertionFailure() << "shapes " << to_string(a.shape()) << " vs "
                                                                      << to_string(b.shape());
  for (index_t n = 0; n < a.size(); ++n)
    if (a[n] != b[n])
      return ::testing::AssertionFailure() << "first difference at linear index " << n << ": " << +a[n] << " vs "
                                           << +b[n];
  return ::testing::AssertionSuccess();
}

bool same_run_labels(const RunLabels& a, const RunLabels& b) {
  return a.shape == b.shape && a.n_components == b.n_components && a.row_start == b.row_start && a.runs == b.runs &&
         a.stats == b.stats;
}

// The set of voxels of a painted RunLabels as a 0/1 mask.
Mask foreground_of(const RunLabels& rl) {
  Volume<std::uint32_t> v = label_volume(rl);
  Mask m(rl.shape);
  for (index_t n = 0; n < m.size(); ++n) m[n] = v[n] != 0;
  return m;
}

struct ThreadCount {  // restores the OpenMP thread count on scope exit
  int saved = omp_get_max_threads();
  explicit ThreadCount(int n) { omp_set_num_threads(n); }
  ~ThreadCount() { omp_set_num_threads(saved); }
};

}  // namespace

// ---- the neighbourhood, analytically ---------------------------------------------------------------------------

// A run x ∈ [2, 5) in row (z, y) = (2, 2) and one voxel at every position of the 5×5×9 volume around it: the two are
// one component iff the voxel is a c-neighbour of some run voxel, i.e. with dx the x distance from the voxel to
// [2, 4]: max(|dz|, |dy|, dx) <= 1 and |dz| + |dy| + dx <= rank (1, 2, 3 for 6, 18, 26).
TEST(Label, NeighbourhoodOfARunIsExactForEachConnectivity) {
  for (Connectivity c : kAll) {
    int checked = 0;
    for (index_t z = 0; z < 5; ++z)
      for (index_t y = 0; y < 5; ++y)
        for (index_t x = 0; x < 9; ++x) {
          if (z == 2 && y == 2 && x >= 1 && x <= 5) continue;  // on or extending the run itself
          Mask m(Shape{5, 5, 9});
          for (index_t k = 2; k < 5; ++k) m(2, 2, k) = 1;
          m(z, y, x) = 1;
          const index_t dz = std::abs(z - 2), dy = std::abs(y - 2), dx = x < 2 ? 2 - x : x > 4 ? x - 4 : 0;
          const bool touch = std::max({dz, dy, dx}) <= 1 && dz + dy + dx <= rank_of(c);
          const RunLabels rl = label_runs(m, c);
          ASSERT_EQ(rl.n_components, touch ? 1 : 2)
              << "connectivity " << int(c) << ", voxel (z, y, x) = (" << z << ", " << y << ", " << x << ")";
          ++checked;
        }
    EXPECT_EQ(checked, 5 * 5 * 9 - 5);
  }
}

// ---- brute force -----------------------------------------------------------------------------------------------

TEST(Label, EqualsFloodFillOnRandomMasks) {
  int cases = 0;
  for (Connectivity c : kAll)
    for (double p : {0.1, 0.25, 0.35, 0.5, 0.75})
      for (std::uint64_t seed : {1u, 2u, 3u}) {
        const Shape s{9 + index_t(seed), 11, 13 + index_t(seed)};
        const Mask m = random_mask(s, p, seed * 101 + std::uint64_t(p * 100) + std::uint64_t(c));
        index_t n_ref = 0;
        const auto ref = flood_fill(m, c, &n_ref);
        const Labels got = label(m, c);
        ASSERT_EQ(got.n_components, n_ref) << "c=" << int(c) << " p=" << p << " seed=" << seed;
        ASSERT_TRUE(volumes_equal(got.labels, ref)) << "c=" << int(c) << " p=" << p << " seed=" << seed;
        ASSERT_EQ(got.stats, brute_stats(ref, n_ref)) << "c=" << int(c) << " p=" << p << " seed=" << seed;
        ++cases;
      }
  EXPECT_EQ(cases, 45);
}

// Rows longer than the 64-voxel words the row scan reads: runs crossing, starting and ending on word boundaries.
TEST(Label, EqualsFloodFillOnLongRows) {
  for (Connectivity c : kAll)
    for (double p : {0.5, 0.9, 0.97})
      for (index_t nx : {64, 128, 200}) {
        const Mask m = random_mask({5, 6, nx}, p, std::uint64_t(nx * 7) + std::uint64_t(p * 100));
        index_t n_ref = 0;
        const auto ref = flood_fill(m, c, &n_ref);
        const Labels got = label(m, c);
        ASSERT_EQ(got.n_components, n_ref) << "c=" << int(c) << " p=" << p << " nx=" << nx;
        ASSERT_TRUE(volumes_equal(got.labels, ref)) << "c=" << int(c) << " p=" << p << " nx=" << nx;
        ASSERT_EQ(got.stats, brute_stats(ref, n_ref));
      }
  // Runs placed on the word boundaries of a 192-voxel row.
  Mask row(Shape{1, 1, 192});
  const std::vector<std::pair<index_t, index_t>> expect{{0, 1},     {60, 64},   {65, 70},  {127, 128},
                                                        {129, 131}, {132, 133}, {140, 192}};
  for (auto [b, e] : expect)
    for (index_t k = b; k < e; ++k) row[k] = 1;
  const RunLabels rl = label_runs(row);
  std::vector<std::pair<index_t, index_t>> got;
  for (const LabelRun& r : rl.row_runs(0, 0)) got.emplace_back(r.x_begin, r.x_end);
  EXPECT_EQ(got, expect);
  EXPECT_EQ(rl.n_components, 7);
  Mask full(Shape{2, 1, 128}, 1);
  EXPECT_EQ(label_runs(full).n_runs(), 2);
  EXPECT_EQ(label_runs(full).component(1).voxels, 256);
}

TEST(Label, EqualsFloodFillOnBlobs) {
  for (Connectivity c : kAll)
    for (std::uint64_t seed = 1; seed <= 3; ++seed) {
      const Mask m = blob_mask({24, 20, 28}, 14, 1.0, 3.5, seed);
      index_t n_ref = 0;
      const auto ref = flood_fill(m, c, &n_ref);
      const Labels got = label(m, c);
      EXPECT_GT(n_ref, 1);
      ASSERT_EQ(got.n_components, n_ref);
      ASSERT_TRUE(volumes_equal(got.labels, ref)) << "c=" << int(c) << " seed=" << seed;
      ASSERT_EQ(got.stats, brute_stats(ref, n_ref));
    }
}

TEST(Label, StatsOfKnownShapes) {
  // A 3×4×5 box at (z, y, x) = (1, 2, 3) and a single voxel at (6, 0, 9): counts, boxes and centroids by hand.
  Mask m(Shape{8, 7, 10});
  for (index_t i = 1; i < 4; ++i)
    for (index_t j = 2; j < 6; ++j)
      for (index_t k = 3; k < 8; ++k) m(i, j, k) = 1;
  m(6, 0, 9) = 1;
  for (Connectivity c : kAll) {
    const RunLabels rl = label_runs(m, c);
    ASSERT_EQ(rl.n_components, 2);
    const auto& a = rl.component(1);
    EXPECT_EQ(a.voxels, 60);
    EXPECT_EQ(a.box_lo, (Offset{1, 2, 3}));
    EXPECT_EQ(a.box_hi, (Offset{4, 6, 8}));
    EXPECT_EQ(a.box_shape(), (Shape{3, 4, 5}));
    EXPECT_EQ(a.centroid_vox(), Eigen::Vector3d(5.0, 3.5, 2.0));  // (x, y, z)
    const auto& b = rl.component(2);
    EXPECT_EQ(b.voxels, 1);
    EXPECT_EQ(b.box_lo, (Offset{6, 0, 9}));
    EXPECT_EQ(b.box_hi, (Offset{7, 1, 10}));
    EXPECT_EQ(b.centroid_vox(), Eigen::Vector3d(9.0, 0.0, 6.0));
    EXPECT_EQ(rl.n_runs(), 3 * 4 + 1);
  }
}

TEST(Label, StatsFromALabelVolumeEqualStatsFromRuns) {
  for (Connectivity c : kAll) {
    const Mask m = blob_mask({20, 22, 24}, 12, 1.0, 4.0, 7);
    const Labels l = label(m, c);
    EXPECT_EQ(component_stats(l.labels, l.n_components), l.stats);
  }
  Volume<std::uint32_t> bad(Shape{1, 1, 3});
  bad[1] = 5;
  EXPECT_THROW(component_stats(bad, 4), ParameterError);
}

// ---- peers -----------------------------------------------------------------------------------------------------

namespace {
const char* kScipyLabel = R"PY(
import sys, numpy as np, scipy.ndimage as ndi
d, n_masks = sys.argv[1], int(sys.argv[2])
for i in range(n_masks):
    m = np.load(f"{d}/m{i}.npy") != 0
    for r in (1, 2, 3):
        lab, n = ndi.label(m, ndi.generate_binary_structure(3, r))
        np.save(f"{d}/l{i}_{r}.npy", lab.astype(np.int32))
        idx = np.arange(1, n + 1)
        z, y, x = np.indices(m.shape)
        f = lab.ravel()
        cnt = np.bincount(f, minlength=n + 1)[1:].astype(np.int64)
        sums = [np.bincount(f, weights=a.ravel().astype(np.float64), minlength=n + 1)[1:] for a in (x, y, z)]
        st = np.zeros((n, 10), np.int64)
        st[:, 0] = cnt
        for a in range(3):
            st[:, 1 + a] = np.rint(sums[a]).astype(np.int64)
        for l, sl in enumerate(ndi.find_objects(lab)):
            st[l, 4:7] = [s.start for s in sl]
            st[l, 7:10] = [s.stop for s in sl]
        com = np.array(ndi.center_of_mass(m, lab, idx), np.float64).reshape(n, 3)[:, ::-1].copy()  # (x, y, z)
        np.save(f"{d}/s{i}_{r}.npy", st)
        np.save(f"{d}/c{i}_{r}.npy", com)
        print(i, r, n)
)PY";
}  // namespace

TEST(LabelPeer, SamePartitionNumberingAndStatsAsScipy) {
  ASSERT_TRUE(ct::test::peers_available()) << "python3 with numpy/scipy/skimage is required (setup.sh installs it)";
  ct::test::TempDir tmp;
  std::vector<Mask> masks;
  // ~48³ voxels each; rows longer than 64 so that runs cross the row scan's 64-voxel words.
  masks.push_back(random_mask({40, 48, 72}, 0.05, 11));  // sparse
  masks.push_back(random_mask({40, 48, 72}, 0.3, 12));   // near percolation
  masks.push_back(random_mask({40, 48, 72}, 0.6, 13));   // dense
  masks.push_back(blob_mask({32, 40, 160}, 40, 1.5, 6.0, 14));
  for (std::size_t i = 0; i < masks.size(); ++i) ct::test::write_npy(tmp / ("m" + std::to_string(i) + ".npy"), masks[i]);
  std::string out;
  ASSERT_EQ(ct::test::run_python(kScipyLabel, {tmp.path.string(), std::to_string(masks.size())}, &out), 0) << out;
  int compared = 0;
  for (std::size_t i = 0; i < masks.size(); ++i)
    for (Connectivity c : kAll) {
      const std::string tag = std::to_string(i) + "_" + std::to_string(rank_of(c));
      SCOPED_TRACE("mask " + std::to_string(i) + ", connectivity " + std::to_string(int(c)));
      const auto ref = ct::test::read_npy<std::int32_t>(tmp / ("l" + tag + ".npy"));
      const auto st = ct::test::read_npy<std::int64_t>(tmp / ("s" + tag + ".npy"));
      const auto com = ct::test::read_npy<double>(tmp / ("c" + tag + ".npy"));
      const Labels got = label(masks[i], c);
      const index_t n = st.ny();
      ASSERT_EQ(got.n_components, n);
      ASSERT_GT(n, 0);
      // Same partition: the label pairs (ours, scipy's) met on the foreground form a bijection.
      std::vector<std::int64_t> to_ref(n + 1, -1), to_ours(n + 1, -1);
      for (index_t v = 0; v < ref.size(); ++v) {
        const std::int64_t a = got.labels[v], b = ref[v];
        ASSERT_EQ(a == 0, b == 0) << "foreground differs at " << v;
        if (!a) continue;
        ASSERT_LE(b, n);
        if (to_ref[a] < 0) to_ref[a] = b;
        if (to_ours[b] < 0) to_ours[b] = a;
        ASSERT_EQ(to_ref[a], b) << "our component " << a << " meets two scipy labels";
        ASSERT_EQ(to_ours[b], a) << "scipy component " << b << " meets two of ours";
      }
      // scipy numbers in raster order of first voxel too: the labels are equal, not only the partition.
      for (index_t l = 1; l <= n; ++l) ASSERT_EQ(to_ref[l], l) << "numbering differs at label " << l;
      for (index_t l = 0; l < n; ++l) {
        const ComponentStats& s = got.stats[l];
        ASSERT_EQ(s.voxels, st(0, l, 0));
        ASSERT_EQ(s.sum_x, st(0, l, 1));
        ASSERT_EQ(s.sum_y, st(0, l, 2));
        ASSERT_EQ(s.sum_z, st(0, l, 3));
        ASSERT_EQ(s.box_lo, (Offset{st(0, l, 4), st(0, l, 5), st(0, l, 6)}));
        ASSERT_EQ(s.box_hi, (Offset{st(0, l, 7), st(0, l, 8), st(0, l, 9)}));
        const Eigen::Vector3d cv = s.centroid_vox();
        for (int a = 0; a < 3; ++a) ASSERT_NEAR(cv[a], com(0, l, a), 1e-9 * (1.0 + std::abs(cv[a])));
      }
      ++compared;
    }
  EXPECT_EQ(compared, 12);
}

namespace {
const char* kSkimageRemove = R"PY(
import sys, warnings, numpy as np, skimage.morphology as mo
d = sys.argv[1]
m = np.load(f"{d}/m.npy") != 0
for r in (1, 2, 3):
    for s in sys.argv[2 + r - 1].split(","):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out = mo.remove_small_objects(m, min_size=int(s), connectivity=r)
        np.save(f"{d}/k{r}_{s}.npy", out.astype(np.uint8))
)PY";
}  // namespace

TEST(LabelPeer, RemoveSmallEqualsSkimageRemoveSmallObjects) {
  ASSERT_TRUE(ct::test::peers_available()) << "python3 with numpy/scipy/skimage is required (setup.sh installs it)";
  ct::test::TempDir tmp;
  const Mask m = random_mask({40, 44, 48}, 0.2, 21);
  ct::test::write_npy(tmp / "m.npy", m);
  // Thresholds per connectivity: 0, 1, 2, 5, a size some component has exactly (kept: skimage removes only the
  // objects *smaller* than min_size, and so do we), that size + 1, and more than the largest component.
  std::vector<std::vector<index_t>> sizes;
  std::vector<std::string> args{tmp.path.string()};
  for (Connectivity c : kAll) {
    const RunLabels rl = label_runs(m, c);
    index_t biggest = 0;
    std::map<index_t, int> hist;
    for (const auto& s : rl.stats) {
      biggest = std::max(biggest, s.voxels);
      hist[s.voxels]++;
    }
    index_t exact = 3;
    for (auto [v, k] : hist)
      if (v >= 3 && v < biggest) exact = v;  // the largest size below the maximum that occurs
    sizes.push_back({0, 1, 2, 5, exact, exact + 1, biggest + 1});
    std::string a;
    for (index_t s : sizes.back()) a += (a.empty() ? "" : ",") + std::to_string(s);
    args.push_back(a);
  }
  std::string out;
  ASSERT_EQ(ct::test::run_python(kSkimageRemove, args, &out), 0) << out;
  for (std::size_t ci = 0; ci < kAll.size(); ++ci) {
    const Connectivity c = kAll[ci];
    const RunLabels rl = label_runs(m, c);
    for (index_t s : sizes[ci]) {
      SCOPED_TRACE("connectivity " + std::to_string(int(c)) + ", min_voxels " + std::to_string(s));
      const RunLabels kept = remove_small_components(rl, s);
      const auto ref = ct::test::read_npy<std::uint8_t>(tmp / ("k" + std::to_string(rank_of(c)) + "_" +
                                                              std::to_string(s) + ".npy"));
      const Mask fg = foreground_of(kept);
      ASSERT_TRUE(volumes_equal(fg, ref));
      // Renumbered consecutively in the old order = labelling the kept voxels afresh.
      const RunLabels fresh = label_runs(fg, c);
      ASSERT_TRUE(same_run_labels(kept, fresh));
      index_t expect_kept = 0;
      for (const auto& st : rl.stats) expect_kept += st.voxels >= s;
      EXPECT_EQ(kept.n_components, expect_kept);
      // The label-volume version agrees.
      Volume<std::uint32_t> v = label_volume(rl);
      EXPECT_EQ(remove_small_components(v.view(), rl.n_components, s), kept.n_components);
      ASSERT_TRUE(volumes_equal(v, label_volume(kept)));
    }
    EXPECT_EQ(remove_small_components(rl, sizes[ci].back()).n_components, 0);
  }
  EXPECT_THROW(remove_small_components(label_runs(m), -1), ParameterError);
}

// ---- determinism -----------------------------------------------------------------------------------------------

TEST(Label, IdenticalForAnyThreadCount) {
  // Large enough (> 7 · 2^16 voxels) for label_runs to cut 7 slabs with 7 threads; small planes are not split.
  std::vector<Mask> masks;
  masks.push_back(random_mask({72, 80, 80}, 0.3, 31));
  masks.push_back(blob_mask({75, 80, 80}, 24, 1.0, 6.0, 32));
  masks.push_back(random_mask({3, 400, 400}, 0.35, 33));  // fewer planes than some thread counts
  for (const Mask& m : masks)
    for (Connectivity c : kAll) {
      RunLabels one;
      Volume<std::uint32_t> one_vol;
      {
        ThreadCount t(1);
        one = label_runs(m, c);
        one_vol = label(m, c).labels;
      }
      for (int threads : {2, 3, 7}) {
        ThreadCount t(threads);
        const RunLabels many = label_runs(m, c);
        EXPECT_TRUE(same_run_labels(one, many)) << "connectivity " << int(c) << ", " << threads << " threads";
        if (threads == 2) {
          EXPECT_TRUE(volumes_equal(one_vol, label(m, c).labels)) << threads << " threads";
        }
      }
    }
}

// ---- edge cases ------------------------------------------------------------------------------------------------

TEST(Label, EdgeCases) {
  for (Connectivity c : kAll) {
    {  // empty mask
      const Labels l = label(Mask(Shape{4, 5, 6}), c);
      EXPECT_EQ(l.n_components, 0);
      EXPECT_TRUE(l.stats.empty());
      for (auto v : l.labels) ASSERT_EQ(v, 0u);
    }
    {  // all foreground
      const Labels l = label(Mask(Shape{4, 5, 6}, 1), c);
      ASSERT_EQ(l.n_components, 1);
      for (auto v : l.labels) ASSERT_EQ(v, 1u);
      EXPECT_EQ(l.stats[0].voxels, 120);
      EXPECT_EQ(l.stats[0].box_lo, (Offset{0, 0, 0}));
      EXPECT_EQ(l.stats[0].box_hi, (Offset{4, 5, 6}));
      EXPECT_EQ(l.stats[0].centroid_vox(), Eigen::Vector3d(2.5, 2.0, 1.5));
    }
    {  // a single voxel, in a corner and in the middle
      for (Offset o : {Offset{0, 0, 0}, Offset{2, 3, 4}, Offset{3, 4, 5}}) {
        Mask m(Shape{4, 5, 6});
        m(o.z, o.y, o.x) = 1;
        const Labels l = label(m, c);
        ASSERT_EQ(l.n_components, 1);
        EXPECT_EQ(l.labels(o.z, o.y, o.x), 1u);
        EXPECT_EQ(l.stats[0].box_lo, o);
        EXPECT_EQ(l.stats[0].voxels, 1);
      }
    }
    {  // nz = 1, a 1×1×N row, an N×1×1 column
      for (Shape s : {Shape{1, 17, 19}, Shape{1, 1, 40}, Shape{40, 1, 1}, Shape{1, 1, 1}}) {
        const Mask m = random_mask(s, 0.5, 41);
        index_t n_ref = 0;
        const auto ref = flood_fill(m, c, &n_ref);
        const Labels l = label(m, c);
        EXPECT_EQ(l.n_components, n_ref) << to_string(s);
        EXPECT_TRUE(volumes_equal(l.labels, ref)) << to_string(s);
      }
      Mask row(Shape{1, 1, 9});
      for (index_t k : {0, 1, 3, 5, 6, 7}) row[k] = 1;
      EXPECT_EQ(label(row, c).n_components, 3);  // runs [0,2), [3,4), [5,8): never joined along x across a gap
    }
    {  // zero-size shapes
      for (Shape s : {Shape{0, 3, 3}, Shape{3, 0, 3}, Shape{3, 3, 0}}) {
        const RunLabels rl = label_runs(Mask(s), c);
        EXPECT_EQ(rl.n_components, 0);
        EXPECT_EQ(rl.n_runs(), 0);
        EXPECT_EQ(label(Mask(s), c).labels.shape(), s);
      }
    }
  }
  EXPECT_THROW(connectivity_from_int(8), ParameterError);
  EXPECT_EQ(connectivity_from_int(18), Connectivity::c18);
  EXPECT_THROW(label_runs(Mask(Shape{2, 2, 2}), static_cast<Connectivity>(4)), ParameterError);
}

TEST(Label, AnyNonZeroByteIsForeground) {
  Mask m = random_mask({12, 13, 14}, 0.4, 51);
  Mask w = m;
  std::uint8_t vals[] = {1, 7, 128, 255};
  for (index_t n = 0; n < w.size(); ++n)
    if (w[n]) w[n] = vals[n % 4];
  for (Connectivity c : kAll) EXPECT_TRUE(same_run_labels(label_runs(m, c), label_runs(w, c)));
}

TEST(Label, StridedCropLabelsLikeItsCopyAndKeepsItsOffset) {
  const Mask big = blob_mask({30, 30, 30}, 25, 1.0, 4.0, 61);
  const auto crop = big.crop({3, 5, 7}, {20, 21, 19});
  const Mask copy = Mask::copy_of(crop);
  for (Connectivity c : kAll) {
    const RunLabels a = label_runs(crop, c), b = label_runs(copy, c);
    EXPECT_TRUE(same_run_labels(a, b));
    EXPECT_EQ(a.origin, (Offset{3, 5, 7}));
    const Labels l = label(crop, c);
    EXPECT_EQ(l.labels.offset(), (Offset{3, 5, 7}));
    EXPECT_TRUE(volumes_equal(l.labels, label(copy, c).labels));
  }
}

// ---- painting --------------------------------------------------------------------------------------------------

TEST(Label, PaintingABoxEqualsCroppingTheFullPainting) {
  const Mask m = blob_mask({26, 27, 28}, 16, 1.0, 4.5, 71);
  const RunLabels rl = label_runs(m, Connectivity::c26);
  ASSERT_GT(rl.n_components, 3);
  const Volume<std::uint32_t> full = label_volume(rl);
  std::mt19937_64 rng(72);
  for (int t = 0; t < 40; ++t) {
    std::uniform_int_distribution<index_t> uz(0, 25), uy(0, 26), ux(0, 27);
    index_t z0 = uz(rng), z1 = uz(rng), y0 = uy(rng), y1 = uy(rng), x0 = ux(rng), x1 = ux(rng);
    if (z0 > z1) std::swap(z0, z1);
    if (y0 > y1) std::swap(y0, y1);
    if (x0 > x1) std::swap(x0, x1);
    const Offset lo{z0, y0, x0};
    const Shape s{z1 - z0 + 1, y1 - y0 + 1, x1 - x0 + 1};
    const auto box = label_volume<std::uint16_t>(rl, lo, s);
    EXPECT_EQ(box.offset(), lo);
    for (index_t i = 0; i < s.nz; ++i)
      for (index_t j = 0; j < s.ny; ++j)
        for (index_t k = 0; k < s.nx; ++k) ASSERT_EQ(box(i, j, k), full(z0 + i, y0 + j, x0 + k));
  }
  for (std::uint32_t l = 1; l <= rl.n_components; ++l)
    for (index_t pad : {0, 2}) {
      const Mask cm = component_mask(rl, l, pad);
      const ComponentStats& st = rl.component(l);
      const Offset lo{std::max<index_t>(0, st.box_lo.z - pad), std::max<index_t>(0, st.box_lo.y - pad),
                      std::max<index_t>(0, st.box_lo.x - pad)};
      EXPECT_EQ(cm.offset(), lo);
      index_t count = 0;
      for (index_t i = 0; i < cm.nz(); ++i)
        for (index_t j = 0; j < cm.ny(); ++j)
          for (index_t k = 0; k < cm.nx(); ++k) {
            ASSERT_EQ(cm(i, j, k), full(lo.z + i, lo.y + j, lo.x + k) == l ? 1 : 0);
            count += cm(i, j, k);
          }
      EXPECT_EQ(count, st.voxels);
      if (pad == 0) {
        EXPECT_EQ(cm.shape(), st.box_shape());
      }
    }
  Volume<std::uint32_t> too_big(Shape{5, 5, 5});
  EXPECT_THROW(paint_labels(rl, too_big.view(), Offset{22, 0, 0}), ParameterError);
  EXPECT_THROW(component_mask(rl, 0), ParameterError);
  EXPECT_THROW(component_mask(rl, static_cast<std::uint32_t>(rl.n_components + 1)), ParameterError);
}

TEST(Label, MoreThan65535ComponentsDoNotFitUint16) {
  // Isolated voxels on the even sub-lattice of 56×100×100: 28·50·50 = 70000 components for every connectivity.
  Mask m(Shape{56, 100, 100});
  for (index_t i = 0; i < 56; i += 2)
    for (index_t j = 0; j < 100; j += 2)
      for (index_t k = 0; k < 100; k += 2) m(i, j, k) = 1;
  const RunLabels rl = label_runs(m, Connectivity::c26);
  ASSERT_EQ(rl.n_components, 70000);
  try {
    (void)label_volume<std::uint16_t>(rl);
    FAIL() << "no ResourceError";
  } catch (const ResourceError& e) {
    EXPECT_NE(std::string(e.what()).find("70000"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)label_volume<std::uint16_t>(rl, {0, 0, 0}, {1, 1, 1}), ResourceError);
  EXPECT_EQ(label_volume<std::uint32_t>(rl)(54, 98, 98), 70000u);
  // Exactly 65535 still fits: drop the last 4465 voxels.
  index_t extra = 70000 - 65535;
  for (index_t n = m.size() - 1; n >= 0 && extra > 0; --n)
    if (m[n]) m[n] = 0, --extra;
  const RunLabels fits = label_runs(m, Connectivity::c26);
  ASSERT_EQ(fits.n_components, 65535);
  const auto v16 = label_volume<std::uint16_t>(fits);
  EXPECT_EQ(*std::max_element(v16.begin(), v16.end()), 65535);
}

TEST(Label, RunRepresentationIsCompact) {
  const Mask m = blob_mask({32, 32, 32}, 10, 2.0, 5.0, 81);
  const RunLabels rl = label_runs(m, Connectivity::c26);
  EXPECT_EQ(sizeof(LabelRun), 12u);
  EXPECT_EQ(sizeof(ComponentStats), 80u);
  EXPECT_EQ(rl.row_start.size(), 32u * 32u + 1u);
  // Every run is maximal: non-empty, inside the row, separated from the next by at least one background voxel.
  for (index_t z = 0; z < 32; ++z)
    for (index_t y = 0; y < 32; ++y) {
      const auto runs = rl.row_runs(z, y);
      for (std::size_t r = 0; r < runs.size(); ++r) {
        ASSERT_LT(runs[r].x_begin, runs[r].x_end);
        ASSERT_GE(runs[r].x_begin, 0);
        ASSERT_LE(runs[r].x_end, 32);
        if (r + 1 < runs.size()) {
          ASSERT_LT(runs[r].x_end, runs[r + 1].x_begin);
        }
        for (index_t k = runs[r].x_begin; k < runs[r].x_end; ++k) ASSERT_TRUE(m(z, y, k));
      }
    }
  EXPECT_GE(rl.bytes(), rl.runs.size() * 12 + rl.row_start.size() * 8);
}
