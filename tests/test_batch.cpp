// ct/batch.hpp without the command line: which scans a list of paths stands for (folders expanded in natural order,
// TIFF-slice folders kept whole, hidden entries and other files left out, clashing names refused), the output
// names, the parameter record's sensitivity, and a batch asked to stop before it starts.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <fstream>

#include "ct/batch.hpp"
#include "ct/error.hpp"
#include "ct/outputs.hpp"
#include "testutil.hpp"

using namespace ct;

namespace {

namespace fs = std::filesystem;

void touch(const fs::path& f) {
  fs::create_directories(f.parent_path());
  std::ofstream(f) << "x";
}

void write_slices(const fs::path& folder, int n) {
  fs::create_directories(folder);
  Volume<std::uint16_t> slice(Shape{1, 4, 5}, Spacing::isotropic(0.3));
  for (int i = 0; i < n; ++i) io::write_volume(folder / ("slice_" + std::to_string(i) + ".tif"), slice);
}

std::vector<std::string> names(const std::vector<fs::path>& v) {
  std::vector<std::string> r;
  for (const auto& p : v) r.push_back(p.filename().string());
  return r;
}

}  // namespace

TEST(Batch, FoldersExpandInNaturalOrderAndSliceFoldersStayWhole) {
  test::TempDir tmp;
  const fs::path d = tmp / "scans";
  for (const char* f : {"scan10.raw", "scan2.raw", "scan1.raw.json", "b.h5", "notes.txt", ".hidden.raw", "c.TIF"})
    touch(d / f);
  Volume<std::uint16_t> multi(Shape{3, 4, 5}, Spacing::isotropic(0.3));
  io::write_volume(d / "a.tif", multi);          // a multi-page TIFF: a scan of its own
  write_slices(d / "scan3", 3);                  // a TIFF-slice folder: one scan
  fs::create_directories(d / "other" / "x.raw");  // a folder of something else: not a scan
  EXPECT_TRUE(is_tiff_slice_folder(d / "scan3"));
  EXPECT_FALSE(is_tiff_slice_folder(d));
  const std::vector<fs::path> args = {d};
  EXPECT_EQ(names(expand_scans(args)),
            (std::vector<std::string>{"a.tif", "b.h5", "c.TIF", "scan2.raw", "scan3", "scan10.raw"}));
  // a TIFF-slice folder named directly is one scan; a file is taken as it is
  const std::vector<fs::path> direct = {d / "scan3", d / "notes.txt"};
  EXPECT_EQ(names(expand_scans(direct)), (std::vector<std::string>{"scan3", "notes.txt"}));
  EXPECT_EQ(scan_stem(d / "scan10.raw"), "scan10");
  EXPECT_EQ(scan_stem(d / "scan3"), "scan3");
  EXPECT_EQ(scan_stem(fs::path(d / "scan3") / ""), "scan3");
}

TEST(Batch, BadListsNameTheCulprit) {
  test::TempDir tmp;
  const auto message = [](const std::vector<fs::path>& args) {
    try {
      expand_scans(args);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message({tmp / "missing"}).find("missing"), std::string::npos);
  fs::create_directories(tmp / "empty");
  touch(tmp / "empty" / "readme.txt");
  EXPECT_NE(message({tmp / "empty"}).find("holds no scan"), std::string::npos);
  touch(tmp / "a" / "s.raw");
  touch(tmp / "b" / "s.tif");
  const std::string clash = message({tmp / "a", tmp / "b"});
  EXPECT_NE(clash.find("s.raw"), std::string::npos) << clash;
  EXPECT_NE(clash.find("s.tif"), std::string::npos) << clash;
}

TEST(Batch, EveryParameterChangesTheRecord) {
  AnalyzeParams p;
  const io::OpenOptions o;
  const nlohmann::json base = analyze_parameters_json(p, o);
  EXPECT_EQ(parameters_hash(base), parameters_hash(analyze_parameters_json(p, o)));
  EXPECT_EQ(parameters_hash(base).size(), 16u);
  auto differs = [&](auto change) {
    AnalyzeParams q = p;
    io::OpenOptions oo = o;
    change(q, oo);
    const nlohmann::json j = analyze_parameters_json(q, oo);
    return j != base && parameters_hash(j) != parameters_hash(base);
  };
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.segment.d_mm = 2.5; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.contacts = false; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.skeletons = true; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.segment.floor = FloorMode::required; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.segment.floor_margin_vox = 2.0; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.segment.floor_options.percentile = 0.2; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.segment.min_component_voxels = 5; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.contact.max_model_gap_vox = INFINITY; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.analysis.shear_plane_z_vox = 10.0; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.particle_size = ParticleSize::nominal; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.size_spread_ratio = 0.9; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.contact.model_gap_sigmas = INFINITY; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.contact.model_gap_bias_vox = 0.2; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.reseed_multi_pieces = false; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.fragmented_core_fraction = 0.1; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.polydisperse_erosion_fraction = 0.2; }));
  EXPECT_TRUE(differs([](AnalyzeParams& q, io::OpenOptions&) { q.polydisperse_p10_ratio = 0.9; }));
  EXPECT_TRUE(differs([](AnalyzeParams&, io::OpenOptions& oo) { oo.spacing = Spacing::isotropic(0.25); }));
  EXPECT_TRUE(differs([](AnalyzeParams&, io::OpenOptions& oo) { oo.header_bytes = 8; }));
  // report.json's "parameters" hold the same segmentation record (one serialisation of SegmentParams)
  EXPECT_EQ(base["segment"], segment_parameters_json(p.segment));
  // the record read back from report.json compares equal (what resume relies on)
  EXPECT_EQ(nlohmann::json::parse(base.dump(2)), base);
}

TEST(Batch, StopBeforeTheStartRunsNothingAndSaysSo) {
  test::TempDir tmp;
  touch(tmp / "scans" / "a.raw");
  touch(tmp / "scans" / "b.raw");
  fs::create_directories(tmp / "out" / ".a.partial");  // left by an interrupted run
  const std::vector<fs::path> args = {tmp / "scans"};
  const auto scans = expand_scans(args);
  std::atomic<bool> stop{true};
  BatchOptions o;
  o.stop = &stop;
  const BatchResult r = run_batch(scans, tmp / "out", AnalyzeParams{}, io::OpenOptions{}, o);
  EXPECT_TRUE(r.interrupted);
  EXPECT_EQ(r.status(), "interrupted");
  EXPECT_EQ(r.count("pending"), 2u);
  EXPECT_FALSE(fs::exists(tmp / "out" / ".a.partial"));
  const auto j = nlohmann::json::parse(test::slurp(tmp / "out" / "batch.json"));
  EXPECT_EQ(j["status"], "interrupted");
  EXPECT_EQ(j["scans"].size(), 2u);
  // not stopped: both fail (one-byte files), each with its own message, and the batch says failed
  stop = false;
  const BatchResult f = run_batch(scans, tmp / "out", AnalyzeParams{}, io::OpenOptions{}, o);
  EXPECT_EQ(f.status(), "failed");
  ASSERT_EQ(f.scans.size(), 2u);
  EXPECT_EQ(f.scans[0].status, "failed");
  EXPECT_NE(f.scans[0].error.find("a.raw"), std::string::npos) << f.scans[0].error;
  EXPECT_NE(f.scans[1].error.find("b.raw"), std::string::npos) << f.scans[1].error;
  EXPECT_FALSE(fs::exists(tmp / "out" / "a"));
  EXPECT_FALSE(fs::exists(tmp / "out" / ".a.partial"));
}

// A batch shared between processes (what ct batch does under mpirun), run here as three parts one after another:
// each part analyses its scans only (k mod 3 == rank), cleans only its own left-overs (rank 0 also unknown names),
// writes no batch.json; the parts round-trip through their JSON and merge to the single-process result.
TEST(Batch, SharedPartsMergeToTheSingleProcessResult) {
  test::TempDir tmp;
  for (const char* f : {"a.raw", "b.raw", "c.raw", "d.raw"}) touch(tmp / "scans" / f);
  const std::vector<fs::path> args = {tmp / "scans"};
  const auto scans = expand_scans(args);
  const fs::path out = tmp / "out";
  for (const char* f : {".a.partial", ".b.partial", ".zzz.partial", ".yyy.old"}) fs::create_directories(out / f);
  std::vector<BatchResult> parts;
  for (int rank : {1, 0, 2}) {
    BatchOptions o;
    o.share = {rank, 3};
    BatchResult part = run_batch(scans, out, AnalyzeParams{}, io::OpenOptions{}, o);
    ASSERT_EQ(part.scans.size(), 4u);
    for (std::size_t k = 0; k < 4; ++k)
      EXPECT_EQ(part.scans[k].status, static_cast<int>(k % 3) == rank ? "failed" : "elsewhere") << rank << " " << k;
    EXPECT_FALSE(fs::exists(out / "batch.json"));
    if (rank == 1) {  // its own (b) cleaned; a's (rank 0's) and the unknown names' (rank 0's) left alone
      EXPECT_FALSE(fs::exists(out / ".b.partial"));
      EXPECT_TRUE(fs::exists(out / ".a.partial"));
      EXPECT_TRUE(fs::exists(out / ".zzz.partial"));
    }
    if (rank == 0) {
      EXPECT_FALSE(fs::exists(out / ".a.partial"));
      EXPECT_FALSE(fs::exists(out / ".zzz.partial"));
      EXPECT_TRUE(fs::exists(out / "yyy"));  // a lone .old is put back, as in a single run
    }
    // what travels to rank 0
    const BatchResult back = batch_result_from_json(nlohmann::json::parse(batch_json(part, {}).dump()));
    EXPECT_EQ(batch_json(back, {}), batch_json(part, {}));
    parts.push_back(back);
  }
  std::swap(parts[0], parts[1]);  // rank order 0, 1, 2
  const BatchResult merged = merge_batch_parts(parts);
  const BatchResult single = run_batch(scans, tmp / "single", AnalyzeParams{}, io::OpenOptions{}, BatchOptions{});
  ASSERT_EQ(merged.scans.size(), single.scans.size());
  for (std::size_t k = 0; k < merged.scans.size(); ++k) {
    EXPECT_EQ(merged.scans[k].name, single.scans[k].name);
    EXPECT_EQ(merged.scans[k].status, "failed");
    EXPECT_EQ(merged.scans[k].error, single.scans[k].error);
  }
  EXPECT_EQ(merged.status(), "failed");
  write_batch_json(out, merged, {{"x", 1}}, {{"processes", 3}});
  const auto j = nlohmann::json::parse(test::slurp(out / "batch.json"));
  EXPECT_EQ(j["counts"]["failed"], 4);
  EXPECT_EQ(j["processes"], 3);
  EXPECT_EQ(j["parameters"]["x"], 1);

  // parts that disagree, a bad record, a bad share
  std::vector<BatchResult> bad = parts;
  bad[1].scans.pop_back();
  EXPECT_THROW(merge_batch_parts(bad), InputError);
  bad = parts;
  bad[2].scans[0].scan = "other.raw";
  EXPECT_THROW(merge_batch_parts(bad), InputError);
  EXPECT_THROW(batch_result_from_json(nlohmann::json{{"status", "done"}}), InputError);
  BatchOptions o;
  o.share = {2, 2};
  EXPECT_THROW(run_batch(scans, out, AnalyzeParams{}, io::OpenOptions{}, o), ParameterError);
}
