// Particle–floor contacts end to end through the command line: a small DEM pour (14 hexapods, α = 3.3, in a 24 mm
// tube) rendered by `ct synth --floor-thickness-mm` (the floor drawn, the volume grown below it; without the option
// the scene's geometry is kept), `ct analyze` (the floor found within a quarter voxel of the truth, masked, its
// contacts in contacts.csv), the floor contacts per particle against the truth's (recall and precision), and
// `ct score` reporting them. A scan without a floor (data-synthetic/pour-a3.3) reports none.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "testutil.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// A CSV of our tables: header → column index, rows of cells.
struct Table {
  std::map<std::string, std::size_t> col;
  std::vector<std::vector<std::string>> rows;
  const std::string& at(std::size_t r, const std::string& c) const { return rows[r][col.at(c)]; }
  double num(std::size_t r, const std::string& c) const { return std::stod(at(r, c)); }
};
Table read_table(const fs::path& f) {
  Table t;
  std::istringstream in(ct::test::slurp(f));
  std::string line;
  auto split = [](const std::string& l) {
    std::vector<std::string> cells;
    std::string cell;
    std::istringstream s(l);
    while (std::getline(s, cell, ',')) cells.push_back(cell);
    if (!l.empty() && l.back() == ',') cells.emplace_back();
    return cells;
  };
  std::getline(in, line);
  const auto head = split(line);
  for (std::size_t i = 0; i < head.size(); ++i) t.col[head[i]] = i;
  while (std::getline(in, line))
    if (!line.empty()) t.rows.push_back(split(line));
  return t;
}

json read_json(const fs::path& f) { return json::parse(ct::test::slurp(f)); }

}  // namespace

TEST(AppFloor, PourRenderedWithItsFloorAnalysedAndScored) {
  ct::test::TempDir tmp;
  std::string log;
  const std::string pour = (tmp / "pour").string(), s = (tmp / "s").string(), plain = (tmp / "plain").string(),
                    a = (tmp / "a").string();
  ASSERT_EQ(ct::test::ct_cli("dem --count 14 --per-release 7 --d-mm 3 --L-mm 9.9 --tube-diameter-mm 24 --voxel-mm 0.3 "
                             "--softening 0.01 --max-time-s 1.5 --seed 5 --out " + pour,
                             &log),
            0)
      << log;
  // without the option the scene's geometry (and floor) are kept; with it the slab is drawn below z = 0
  ASSERT_EQ(ct::test::ct_cli("synth " + pour + "/scene.json --out " + plain + " --slab 64", &log), 0) << log;
  ASSERT_EQ(ct::test::ct_cli("synth " + pour + "/scene.json --out " + s +
                                 " --floor-thickness-mm 2.4 --blur-vox 1 --noise 0.1 --slab 64",
                             &log),
            0)
      << log;
  const json p0 = read_json(tmp / "pour" / "scene.json"), p1 = read_json(tmp / "plain" / "scene.json"),
             sc = read_json(tmp / "s" / "scene.json");
  EXPECT_EQ(p1["volume"], p0["volume"]);
  EXPECT_EQ(p1["floor"]["thickness_mm"], 0.0);
  EXPECT_EQ(sc["floor"]["thickness_mm"], 2.4);
  const double vox = sc["volume"]["voxel_mm"], z0 = sc["volume"]["origin_mm"][2];
  const int nz = sc["volume"]["shape"][0], nz0 = p0["volume"]["shape"][0];
  EXPECT_GE(nz, nz0);
  EXPECT_GE(z0, -2.4 - 1e-9);             // the bottom slice in the slab ...
  EXPECT_LT(z0, -2.4 + vox);              // ... within a voxel above its base
  EXPECT_EQ(nz - nz0, int(std::lround((double(p0["volume"]["origin_mm"][2]) - z0) / vox)));
  const double z_true = (0.0 - z0) / vox;  // the floor's top, voxels
  {  // the bottom slices hold the slab: the wall's grey (34000) across the slice, not the background
    std::ifstream f(tmp / "s" / "volume.raw", std::ios::binary);
    const int ny = sc["volume"]["shape"][1], nx = sc["volume"]["shape"][2];
    std::vector<std::uint16_t> slice(std::size_t(ny) * std::size_t(nx));
    f.seekg(std::streamoff(2) * ny * nx * 3);
    f.read(reinterpret_cast<char*>(slice.data()), std::streamsize(slice.size() * 2));
    double mean = 0;
    for (auto v : slice) mean += v;
    mean /= double(slice.size());
    EXPECT_GT(mean, 30000) << "slice 3";
  }
  ASSERT_EQ(ct::test::ct_cli("analyze " + s + "/volume.raw --out " + a + " --d-mm 3 --L-mm 9.9 --no-analyses", &log),
            0)
      << log;
  const json rep = read_json(tmp / "a" / "report.json");
  ASSERT_TRUE(rep["floor"].is_object()) << rep.dump();
  EXPECT_NEAR(double(rep["floor"]["z_floor_vox"]), z_true, 0.1);
  EXPECT_EQ(rep["parameters"]["floor"], "auto");
  std::printf("floor: found at %.4f vox, truth %.4f\n", double(rep["floor"]["z_floor_vox"]), z_true);

  // the floor contacts per particle: found (analysis ids mapped to the truth's by the nearest centre) against true
  const Table fp = read_table(tmp / "a" / "particles.csv"), tp = read_table(tmp / "s" / "particles.csv");
  ASSERT_EQ(fp.rows.size(), tp.rows.size());
  std::map<std::string, std::string> to_truth;
  for (std::size_t i = 0; i < fp.rows.size(); ++i) {
    double best = 1e9;
    for (std::size_t j = 0; j < tp.rows.size(); ++j) {
      const double d = std::hypot(fp.num(i, "x") - tp.num(j, "x"), fp.num(i, "y") - tp.num(j, "y"),
                                  fp.num(i, "z") - tp.num(j, "z"));
      if (d < best) best = d, to_truth[fp.at(i, "id")] = tp.at(j, "id");
    }
    EXPECT_LT(best, 1.0);
  }
  std::set<std::string> true_floor, near_floor, found_floor, within3;
  const Table tc = read_table(tmp / "s" / "contacts.csv"), nc = read_table(tmp / "s" / "near_pairs.csv");
  for (std::size_t r = 0; r < tc.rows.size(); ++r)
    if (tc.at(r, "id_b") == "floor") true_floor.insert(tc.at(r, "id_a"));
  for (std::size_t r = 0; r < nc.rows.size(); ++r)
    if (nc.at(r, "id_b") == "floor") {
      if (nc.num(r, "gap_vox") < 1.0) near_floor.insert(nc.at(r, "id_a"));
      if (nc.num(r, "gap_vox") < 3.0) within3.insert(nc.at(r, "id_a"));
    }
  // the floor mask cuts the particles resting on it: flagged truncated_floor, as the tube's are truncated_tube;
  // none that stays 3 voxels or more above it
  for (std::size_t i = 0; i < fp.rows.size(); ++i) {
    const std::string t = to_truth.at(fp.at(i, "id"));
    const bool flagged = fp.at(i, "flags").find("truncated_floor") != std::string::npos;
    if (true_floor.count(t)) EXPECT_TRUE(flagged) << "particle " << t << " rests on the floor: " << fp.at(i, "flags");
    if (!within3.count(t)) EXPECT_FALSE(flagged) << "particle " << t << " is 3 voxels or more above the floor";
  }
  const Table fc = read_table(tmp / "a" / "contacts.csv");
  int rows = 0;
  for (std::size_t r = 0; r < fc.rows.size(); ++r) {
    if (fc.at(r, "id_b") != "floor") continue;
    ++rows;
    found_floor.insert(to_truth.at(fc.at(r, "id_a")));
    EXPECT_EQ(fc.num(r, "nz"), -1.0);
    EXPECT_NEAR(fc.num(r, "z"), z_true, 0.5);
  }
  int tp_n = 0;
  for (const auto& id : found_floor) tp_n += true_floor.count(id) > 0;
  for (const auto& id : found_floor) EXPECT_TRUE(near_floor.count(id)) << "particle " << id << ": no floor within 1 vox";
  ASSERT_GE(true_floor.size(), 4u);  // a pour rests several particles on the floor
  const double recall = double(tp_n) / double(true_floor.size()), precision = double(tp_n) / double(found_floor.size());
  std::printf("floor contacts: %zu particles on the floor in the truth, %zu found (%d rows), recall %.3f, precision "
              "%.3f\n",
              true_floor.size(), found_floor.size(), rows, recall, precision);
  EXPECT_EQ(recall, 1.0);
  EXPECT_GE(precision, 0.9);
  // particles.csv counts them
  int in_particles = 0;
  for (std::size_t i = 0; i < fp.rows.size(); ++i) in_particles += int(fp.num(i, "floor_contacts"));
  EXPECT_EQ(in_particles, rows);
  // the sweep in report.json
  const auto& th = rep["contacts"]["thresholds"];
  bool seen = false;
  for (const auto& t : th)
    if (t["name"] == "contrast") {
      seen = true;
      EXPECT_EQ(int(t["floor_contacts"]), rows);
    }
  EXPECT_TRUE(seen) << rep["contacts"].dump();

  // ct score reports the floor contacts (the analysis found the floor)
  ASSERT_EQ(ct::test::ct_cli("score " + s + "/scene.json " + a + " --json " + (tmp / "score.json").string(), &log), 0)
      << log;
  EXPECT_NE(log.find("floor contacts true " + std::to_string(true_floor.size())), std::string::npos) << log;
  const json score = read_json(tmp / "score.json");
  ASSERT_TRUE(score.contains("floor_contacts")) << score.dump();
  EXPECT_EQ(int(score["floor_contacts"]["true"]), int(true_floor.size()));
  EXPECT_EQ(double(score["floor_contacts"]["recall"]), recall);
  EXPECT_EQ(double(score["floor_contacts"]["precision"]), precision);
  EXPECT_EQ(int(score["floor_contacts"]["false_far"]), 0);

  // a scan without a floor: none found, none scored
  ASSERT_EQ(ct::test::ct_cli("segment " + (fs::path(CT_SOURCE_DIR) / "data-synthetic/pour-a3.3/volume.raw").string() +
                                 " --d-mm 3 --L-mm 9.9 --out " + (tmp / "seg").string(),
                             &log),
            0)
      << log;
  const json seg = read_json(tmp / "seg" / "report.json");
  EXPECT_TRUE(seg.contains("floor") && seg["floor"].is_null()) << seg.dump();
  EXPECT_NE(ct::test::ct_cli("analyze " + s + "/volume.raw --out " + (tmp / "x").string() +
                                 " --d-mm 3 --L-mm 9.9 --floor maybe",
                             &log),
            0);
  EXPECT_NE(log.find("--floor"), std::string::npos) << log;
}
