// The streamed segmentation (read → Otsu → binarize → erode → label → drop specks) against the same stages
// composed by hand on the whole volume, for several slab sizes; its plan (what is skipped), and its refusals.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>

#include "ct/io/memory_reader.hpp"
#include "ct/pipeline.hpp"
#include "testutil.hpp"

using namespace ct;

namespace {

Volume<std::uint16_t> grey_blobs(Shape s, std::uint64_t seed, double spacing_mm = 0.1) {
  const Mask m = test::blob_mask(s, 14, 2.5, 6.0, seed);
  std::mt19937_64 rng(seed + 7);
  std::normal_distribution<double> noise(0, 900);
  Volume<std::uint16_t> v(s, Spacing::isotropic(spacing_mm));
  for (index_t n = 0; n < v.size(); ++n)
    v[n] = static_cast<std::uint16_t>(std::clamp(9000.0 + 14000.0 * m[n] + noise(rng), 0.0, 65535.0));
  return v;
}

SegmentParams params_for_test() {
  SegmentParams p;
  p.d_mm = 0.9;  // r = 0.3 mm = 3 voxels at 0.1 mm
  p.L_mm = 0.9;  // spheres: the speck size is a fraction of a sphere's core
  return p;
}

RunLabels by_hand(const Volume<std::uint16_t>& v, const SegmentParams& p, std::uint16_t* t_out = nullptr) {
  const std::uint16_t t = otsu_threshold(v.view());
  if (t_out) *t_out = t;
  const Mask bin = binarize(v.view(), t);
  const Mask core = erode(bin.view(), Radius::mm(p.erosion_fraction * p.d_mm), v.spacing());
  RunLabels rl = label_runs(core.view(), p.connectivity);
  const auto min_vox = static_cast<index_t>(std::floor(p.min_component_fraction * expected_core_voxels(p, v.spacing())));
  return remove_small_components(rl, min_vox);
}

}  // namespace

TEST(Pipeline, StreamedSegmentationEqualsTheComposedStages) {
  const auto v = grey_blobs({37, 41, 43}, 3);
  const SegmentParams base = params_for_test();
  std::uint16_t t = 0;
  const RunLabels expect = by_hand(v, base, &t);
  ASSERT_GT(expect.n_components, 3);
  for (index_t slab : {1, 4, 16, 64}) {
    SegmentParams p = base;
    p.slab_slices = slab;
    io::MemoryReader r(v.view(), "blobs");
    RunReport rep;
    const Segmentation s = segment(r, p, rep);
    EXPECT_EQ(s.threshold, t) << "slab " << slab;
    EXPECT_EQ(s.components.n_components, expect.n_components) << "slab " << slab;
    EXPECT_EQ(s.components.stats, expect.stats) << "slab " << slab;
    EXPECT_EQ(s.components.runs, expect.runs) << "slab " << slab;
    EXPECT_FALSE(s.core.has_value());
    // read into memory (skipped: a MemoryReader is in memory already), histogram, noise, denoise (skipped:
    // noise-free), tube and floor (skipped: mode none is segment's default), the bore's threshold (skipped: no
    // tube), erode, label
    ASSERT_EQ(rep.stages().size(), 9u);
    EXPECT_EQ(rep.stages().front().name, "read into memory");
    EXPECT_EQ(rep.stages().front().note, "the scan is in memory already");
    for (const auto& st : rep.stages())
      EXPECT_EQ(st.ran, st.name != "tube" && st.name != "floor" && st.name != "bore threshold" &&
                            st.name != "denoise" && st.name != "read into memory")
          << st.name;
  }
}

TEST(Pipeline, TheReportCountsWhatEachStageReads) {
  const auto v = grey_blobs({37, 41, 43}, 3);
  const double scan = double(v.size()) * 2;  // uint16
  for (index_t slab : {4, 64}) {
    SegmentParams p = params_for_test();
    p.slab_slices = slab;
    io::MemoryReader r(v.view(), "blobs");
    RunReport rep;
    (void)segment(r, p, rep);
    std::map<std::string, double> read;
    for (const auto& st : rep.stages()) {
      read[st.name] = st.read_bytes;
      EXPECT_GE(st.cpu_s, 0.0) << st.name;
      EXPECT_TRUE(std::isfinite(st.cpu_s)) << st.name;
      if (!st.ran) EXPECT_EQ(st.read_bytes, 0.0) << st.name;
    }
    EXPECT_EQ(read.at("histogram"), scan) << "slab " << slab;       // one pass over the scan
    EXPECT_EQ(read.at("binarize+erode"), scan) << "slab " << slab;  // and one more
    EXPECT_EQ(read.at("label"), 0.0) << "slab " << slab;            // on the runs, no read
    EXPECT_EQ(rep.total_read_bytes(), double(r.bytes_read())) << "slab " << slab;
    EXPECT_EQ(rep.to_json()["total_read_bytes"].get<double>(), rep.total_read_bytes());
  }
  // no counter outside segment/analyze: nothing counted
  RunReport plain;
  plain.run("x", [] {});
  EXPECT_EQ(plain.stages().front().read_bytes, 0.0);
}

TEST(Pipeline, PerSliceAndManualModes) {
  const auto v = grey_blobs({20, 30, 30}, 11);
  SegmentParams p = params_for_test();
  p.threshold_mode = ThresholdMode::otsu_per_slice;
  p.keep_core = true;
  io::MemoryReader r(v.view());
  RunReport rep;
  const Segmentation s = segment(r, p, rep);
  const auto g = otsu_threshold(v.view());
  const auto ts = otsu_threshold_per_slice(v.view(), g, p.per_slice);
  EXPECT_EQ(s.slice_thresholds, ts);
  const Mask core = erode(binarize_per_slice(v.view(), ts).view(), Radius::mm(0.3), v.spacing());
  ASSERT_TRUE(s.core.has_value());
  EXPECT_TRUE(std::equal(core.begin(), core.end(), s.core->begin()));

  SegmentParams m = params_for_test();
  m.threshold_mode = ThresholdMode::manual;
  m.manual_threshold = 16000;
  io::MemoryReader r2(v.view());
  RunReport rep2;
  const Segmentation s2 = segment(r2, m, rep2);
  EXPECT_EQ(s2.threshold, 16000);
  ASSERT_GE(rep2.stages().size(), 2u);
  EXPECT_FALSE(rep2.stages()[1].ran);  // no histogram pass for a manual threshold
  EXPECT_EQ(rep2.stages()[1].name, "histogram");
}

TEST(Pipeline, EightBitInputIsWidened) {
  const auto v16 = grey_blobs({16, 24, 24}, 5);
  Volume<std::uint8_t> v8(v16.shape(), v16.spacing());
  Volume<std::uint16_t> back(v16.shape(), v16.spacing());
  for (index_t n = 0; n < v16.size(); ++n) v8[n] = static_cast<std::uint8_t>(v16[n] / 256), back[n] = v8[n];
  SegmentParams p = params_for_test();
  io::MemoryReader r8(v8.view()), r16(back.view());
  RunReport a, b;
  const auto s8 = segment(r8, p, a), s16 = segment(r16, p, b);
  EXPECT_EQ(s8.threshold, s16.threshold);
  EXPECT_EQ(s8.components.stats, s16.components.stats);
}

TEST(Pipeline, DegenerateVolumesGiveEmptyResults) {
  for (std::uint16_t value : {std::uint16_t(0), std::uint16_t(1234), std::uint16_t(65535)}) {
    Volume<std::uint16_t> v(Shape{8, 9, 10}, value, Spacing::isotropic(0.1));
    io::MemoryReader r(v.view());
    RunReport rep;
    const auto s = segment(r, params_for_test(), rep);
    EXPECT_EQ(s.threshold, value);
    EXPECT_EQ(s.foreground_voxels, 0);
    EXPECT_EQ(s.components.n_components, 0);
  }
}

TEST(Pipeline, RefusesWhatItCannotDo) {
  Volume<float> f(Shape{4, 4, 4}, 1.0f, Spacing::isotropic(0.1));
  io::MemoryReader rf(f.view(), "floats.h5");
  RunReport rep;
  try {
    (void)segment(rf, params_for_test(), rep);
    FAIL() << "float input accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("floats.h5"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("float32"), std::string::npos);
  }
  SegmentParams bad = params_for_test();
  bad.d_mm = -1;
  Volume<std::uint16_t> v(Shape{4, 4, 4}, std::uint16_t(5), Spacing::isotropic(0.1));
  io::MemoryReader rv(v.view());
  EXPECT_THROW((void)segment(rv, bad, rep), ParameterError);
  bad = params_for_test();
  bad.slab_slices = 0;
  EXPECT_THROW(bad.validate(), ParameterError);
  bad = params_for_test();
  bad.L_mm = 0.5 * bad.d_mm;
  EXPECT_THROW(bad.validate(), ParameterError);
  bad = params_for_test();
  bad.erosion_fraction = 0.6;
  EXPECT_THROW(bad.validate(), ParameterError);
  EXPECT_THROW(parse_threshold_mode("triangle"), ParameterError);
}

// A particle's fit failed only with the flag "failed" itself: a candidate whose split failed ("split_failed", e.g. a
// large sphere of a polydisperse packing whose core exceeds the reference volume) may be fitted and takes part in
// the contacts and in its neighbours' models (the substring test left 12 of 38 spheres out of the contacts).
TEST(Pipeline, FailedFlagIsTheWholeToken) {
  ParticleResult r;
  for (const auto& [flags, failed] : std::vector<std::pair<std::string, bool>>{{"", false},
                                                                               {"multi_volume|split_failed", false},
                                                                               {"failed", true},
                                                                               {"masked|failed|not_converged", true},
                                                                               {"split_failed|failed", true},
                                                                               {"failed_x", false}}) {
    r.flags = flags;
    EXPECT_EQ(r.failed(), failed) << flags;
  }
}

// A scan of nothing but noise (Gaussian, σ = 1000 about 20 000): no material above the air's noise, so segment()
// measures nothing — no components, every later stage skipped saying why — where Otsu alone would split the noise
// into thousands of specks.
TEST(Pipeline, PureNoiseGivesAnEmptyResultSayingWhy) {
  Volume<std::uint16_t> v({40, 48, 48}, Spacing::isotropic(0.3));
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n(20000, 1000);
  for (auto& x : v) x = static_cast<std::uint16_t>(std::clamp(std::lround(n(rng)), 0L, 65535L));
  SegmentParams p;
  p.d_mm = 3;
  p.L_mm = 9.9;
  p.tube = TubeMode::auto_detect;
  p.floor = FloorMode::auto_detect;
  io::MemoryReader r(v.view(), "noise");
  RunReport rep;
  const Segmentation s = segment(r, p, rep);
  EXPECT_FALSE(s.noise.material());
  EXPECT_EQ(s.noise.cnr, 0.0);
  EXPECT_NEAR(s.noise.air_sigma, 1000, 60);
  EXPECT_NEAR(s.noise.air_level, 20000, 60);
  EXPECT_FALSE(s.not_measured.empty());
  EXPECT_EQ(s.components.n_components, 0);
  EXPECT_FALSE(s.tube);
  for (const auto& st : rep.stages())
    if (st.name == "label" || st.name == "tube" || st.name == "binarize+erode") {
      EXPECT_FALSE(st.ran) << st.name;
      EXPECT_EQ(st.note, s.not_measured);
    }
}
