// for_each_crop against brute force: every crop equals the same box cut from the whole volume, `own` and
// `foreign` equal their definitions evaluated voxel by voxel (Chebyshev distance to the nearest other core), for
// any slab size, and every component is handed over exactly once.
#include <gtest/gtest.h>

#include <map>
#include <random>

#include "ct/crops.hpp"
#include "ct/io/memory_reader.hpp"
#include "support/testutil.hpp"

using namespace ct;

namespace {

struct Case {
  Volume<std::uint16_t> grey;
  Mask core;
  RunLabels rl;
  Volume<std::uint32_t> labels;
};

Case make_case(std::uint64_t seed) {
  Case c;
  const Shape s{40, 33, 29};
  c.grey = Volume<std::uint16_t>(s);
  std::mt19937_64 g(seed);
  for (auto& v : c.grey) v = static_cast<std::uint16_t>(g() % 60000);
  c.core = Mask(s);
  // Boxes of assorted sizes, some touching the faces, some tall (so the window must span several slabs).
  std::uniform_int_distribution<index_t> pz(0, s.nz - 1), py(0, s.ny - 1), px(0, s.nx - 1), len(1, 14);
  for (int b = 0; b < 14; ++b) {
    const index_t z = pz(g), y = py(g), x = px(g), lz = len(g) * (b % 4 == 0 ? 2 : 1), ly = len(g) / 3 + 1,
                  lx = len(g) / 3 + 1;
    for (index_t i = z; i < std::min(s.nz, z + lz); ++i)
      for (index_t j = y; j < std::min(s.ny, y + ly); ++j)
        for (index_t k = x; k < std::min(s.nx, x + lx); ++k) c.core.view()(i, j, k) = 1;
  }
  c.rl = label_runs(c.core.view(), Connectivity::c26);
  c.labels = label_volume<std::uint32_t>(c.rl);
  return c;
}

}  // namespace

TEST(Crops, EqualBruteForceForAnySlabSize) {
  const Case c = make_case(3);
  ASSERT_GE(c.rl.n_components, 6);
  const Shape s = c.grey.shape();
  for (index_t slab : {1, 5, 16, 100}) {
    for (index_t reach : {0, 2}) {
      io::MemoryReader reader(c.grey.view());
      CropOptions o;
      o.pad_vox = 3;
      o.foreign_reach_vox = reach;
      o.slab_slices = slab;
      o.max_batch = 2;
      std::map<std::uint32_t, int> seen;
      for_each_crop(reader, c.rl, o, [&](std::vector<ParticleCrop>& batch) {
        ASSERT_LE(batch.size(), 2u);
        for (const ParticleCrop& p : batch) {
          ++seen[p.label];
          const auto [lo, sh] = crop_box(c.rl, p.label, o.pad_vox);
          ASSERT_EQ(p.grey.shape(), sh);
          EXPECT_EQ(p.grey.offset(), lo);
          for (index_t i = 0; i < sh.nz; ++i)
            for (index_t j = 0; j < sh.ny; ++j)
              for (index_t k = 0; k < sh.nx; ++k) {
                const index_t z = lo.z + i, y = lo.y + j, x = lo.x + k;
                ASSERT_EQ(p.grey(i, j, k), c.grey.view()(z, y, x));
                ASSERT_EQ(p.own(i, j, k), c.labels.view()(z, y, x) == p.label);
                // foreign: another core within Chebyshev distance `reach`, looking only inside the box.
                bool f = false;
                for (index_t a = std::max(lo.z, z - reach); a <= std::min(lo.z + sh.nz - 1, z + reach) && !f; ++a)
                  for (index_t b = std::max(lo.y, y - reach); b <= std::min(lo.y + sh.ny - 1, y + reach) && !f; ++b)
                    for (index_t d = std::max(lo.x, x - reach); d <= std::min(lo.x + sh.nx - 1, x + reach); ++d) {
                      const auto l = c.labels.view()(a, b, d);
                      if (l != 0 && l != p.label) {
                        f = true;
                        break;
                      }
                    }
                ASSERT_EQ(p.foreign(i, j, k), f) << "label " << p.label << " at " << z << "," << y << "," << x;
              }
          const ComponentStats& st = c.rl.component(p.label);
          const bool border = st.box_lo.z < 3 || st.box_lo.y < 3 || st.box_lo.x < 3 || st.box_hi.z + 3 > s.nz ||
                              st.box_hi.y + 3 > s.ny || st.box_hi.x + 3 > s.nx;
          EXPECT_EQ(p.touches_border, border);
        }
      });
      ASSERT_EQ(static_cast<index_t>(seen.size()), c.rl.n_components) << "slab " << slab;
      for (const auto& [l, n] : seen) EXPECT_EQ(n, 1) << "label " << l;
    }
  }
}

TEST(Crops, DilateCubeIsChebyshevBall) {
  Mask m(Shape{9, 11, 13});
  m.view()(4, 5, 6) = 1;
  m.view()(0, 0, 0) = 1;
  dilate_cube(m.view(), 2);
  index_t n = 0;
  for (index_t i = 0; i < 9; ++i)
    for (index_t j = 0; j < 11; ++j)
      for (index_t k = 0; k < 13; ++k) {
        const bool a = std::max({std::abs(i - 4), std::abs(j - 5), std::abs(k - 6)}) <= 2;
        const bool b = std::max({i, j, k}) <= 2;
        EXPECT_EQ(m.view()(i, j, k), a || b);
        n += m.view()(i, j, k);
      }
  EXPECT_EQ(n, 125 + 27);
}

TEST(Crops, ShapeMismatchAndBadOptionsAreRefused) {
  const Case c = make_case(5);
  Volume<std::uint16_t> other(Shape{40, 33, 30});
  io::MemoryReader r(other.view());
  EXPECT_THROW(for_each_crop(r, c.rl, {}, [](auto&) {}), ParameterError);
  io::MemoryReader r2(c.grey.view());
  CropOptions o;
  o.pad_vox = -1;
  EXPECT_THROW(for_each_crop(r2, c.rl, o, [](auto&) {}), ParameterError);
  // crop_box: a label outside 1..N (0 is background) or a negative pad names it
  const auto n = static_cast<std::uint32_t>(c.rl.stats.size());
  ASSERT_GT(n, 0u);
  EXPECT_NO_THROW(crop_box(c.rl, n, 0));
  for (std::uint32_t bad : {0u, n + 1})
    try {
      crop_box(c.rl, bad, 2);
      ADD_FAILURE() << bad;
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find("label " + std::to_string(bad)), std::string::npos) << e.what();
    }
  EXPECT_THROW(crop_box(c.rl, 1, -1), ParameterError);
}
