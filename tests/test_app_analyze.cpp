// `ct analyze` end to end through the command line on the committed pour-a3.3 scene: the files written, their
// columns, the run report's stages (what ran, what was skipped), the analyses' numbers against particles.csv and
// contacts.csv of the same run, `--no-analyses` / `--no-contacts` leaving their files out, and bad input → a message
// naming the culprit, a non-zero exit and nothing half-written.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "ct/io/reader.hpp"
#include "testutil.hpp"

using namespace ct;

namespace {

namespace fs = std::filesystem;

std::vector<std::vector<std::string>> rows(const fs::path& f) {
  std::vector<std::vector<std::string>> r;
  std::istringstream in(test::slurp(f));
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells;
    std::istringstream l(line);
    for (std::string c; std::getline(l, c, ',');) cells.push_back(c);
    if (!line.empty() && line.back() == ',') cells.emplace_back();
    r.push_back(cells);
  }
  return r;
}

std::size_t col(const std::vector<std::string>& header, const std::string& name) {
  for (std::size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return i;
  ADD_FAILURE() << "no column " << name;
  return 0;
}

std::string fmt_points(std::size_t n) { return "POINTS " + std::to_string(n) + " double\n"; }

const std::string kScene = std::string(CT_SOURCE_DIR) + "/data-synthetic/pour-a3.3/volume.raw";
const std::string kShape = " --d-mm 3 --L-mm 9.9";

}  // namespace

TEST(AppAnalyze, WritesEveryTableAndTheReportSaysWhatRan) {
  test::TempDir tmp;
  std::string log;
  ASSERT_EQ(test::ct_cli("analyze " + kScene + " --out " + (tmp / "out").string() + kShape, &log), 0) << log;
  for (const char* f : {"particles.csv", "contacts.csv", "clusters.csv", "profile.csv", "report.json", "particles.vtk",
                        "contacts.vtk", "results.h5"})
    EXPECT_TRUE(fs::exists(tmp / "out" / f)) << f;
  std::size_t files = 0;  // nothing else (no temporary left, no pictures unless asked for)
  for (const auto& e : fs::directory_iterator(tmp / "out")) ++files, (void)e;
  EXPECT_EQ(files, 8u);
  // results.h5 holds every table, column by column, and the report (read by h5py against the CSV files)
  {
    std::string out;
    const int rc = test::run_python(R"PY(
import sys, csv, json, math, h5py
d = sys.argv[1]
f = h5py.File(d + "/results.h5", "r")
assert sorted(f.keys()) == ["clusters", "contacts", "particles", "profile"], list(f.keys())
for name in f.keys():
    rows = list(csv.reader(open(d + "/" + name + ".csv")))
    head, body = rows[0], rows[1:]
    g = f[name]
    cols = g.attrs["columns"]
    cols = cols.decode() if isinstance(cols, bytes) else cols
    assert cols.split(",") == head, (name, cols)
    for k, c in enumerate(head):
        v = g[c][...]
        assert len(v) == len(body), (name, c, len(v), len(body))
        for r, row in enumerate(body):
            cell = row[k] if k < len(row) else ""
            x = v[r]
            if isinstance(x, bytes): x = x.decode()
            if isinstance(x, str):
                assert x == cell, (name, c, r, x, cell)
            elif cell == "":
                assert math.isnan(x), (name, c, r, x)
            else:
                assert float(x) == float(cell), (name, c, r, x, cell)
# the types are fixed by the table: text for flags / id_b / holds_at, float64 for every other column
for name in f.keys():
    for c in f[name].keys():
        text = (name, c) in (("particles", "flags"), ("contacts", "id_b"), ("contacts", "holds_at"))
        assert (h5py.check_string_dtype(f[name][c].dtype) is not None) == text, (name, c, f[name][c].dtype)
        assert text or f[name][c].dtype == "float64", (name, c, f[name][c].dtype)
rep = f.attrs["report_json"]
rep = rep.decode() if isinstance(rep, bytes) else rep
assert json.loads(rep) == json.load(open(d + "/report.json"))
print("h5 ok")
)PY",
                                    {(tmp / "out").string()}, &out);
    EXPECT_EQ(rc, 0) << out;
    EXPECT_NE(out.find("h5 ok"), std::string::npos) << out;
  }

  const auto P = rows(tmp / "out" / "particles.csv");
  const auto C = rows(tmp / "out" / "contacts.csv");
  const auto K = rows(tmp / "out" / "clusters.csv");
  ASSERT_EQ(P.size(), 31u);  // header + 30 particles
  ASSERT_EQ(K.size(), 31u);
  EXPECT_EQ(K[0].size(), 14u);
  // clusters.csv against the run's own particles.csv and contacts.csv
  std::map<std::string, std::set<std::string>> nb;
  std::map<std::string, int> wall;
  const std::size_t ia = col(C[0], "id_a"), ib = col(C[0], "id_b");
  for (std::size_t r = 1; r < C.size(); ++r) {
    if (C[r][ib] == "wall") {
      ++wall[C[r][ia]];
      continue;
    }
    nb[C[r][ia]].insert(C[r][ib]);
    nb[C[r][ib]].insert(C[r][ia]);
  }
  const std::size_t kt = col(K[0], "theta_deg"), kz = col(K[0], "z"), kw = col(K[0], "z_wall"),
                    kc = col(K[0], "c14"), pt = col(P[0], "theta_sum"), pc = col(P[0], "contacts");
  int in_c = 0;
  double min_c = 1e9, max_o = -1e9;
  for (std::size_t r = 1; r < K.size(); ++r) {
    const std::string id = K[r][0];
    ASSERT_EQ(P[r][0], id);
    EXPECT_NEAR(std::stod(K[r][kt]), std::stod(P[r][pt]), 1e-6) << id;
    EXPECT_EQ(std::stoi(K[r][kz]), int(nb[id].size())) << id;
    EXPECT_GE(std::stoi(P[r][pc]), std::stoi(K[r][kz])) << id;  // arm-pair rows ≥ distinct neighbours
    EXPECT_EQ(std::stoi(K[r][kw]), wall[id]) << id;
    const double th = std::stod(K[r][kt]);
    if (K[r][kc] == "1") {
      ++in_c;
      min_c = std::min(min_c, th);
    } else {
      EXPECT_EQ(K[r][kc], "0");
      max_o = std::max(max_o, th);
    }
  }
  EXPECT_EQ(in_c, 4);  // 14 % of 30
  EXPECT_GE(min_c, max_o);

  const auto Z = rows(tmp / "out" / "profile.csv");
  ASSERT_GE(Z.size(), 3u);
  EXPECT_EQ(Z[0], (std::vector<std::string>{"z_rel_vox", "z_vox", "count", "mean_theta_deg"}));

  // particles.vtk: 30 × 6 arm lines from each centre of particles.csv to its tips at L/2 (16.5 voxels)
  {
    std::istringstream v(test::slurp(tmp / "out" / "particles.vtk"));
    std::string line;
    std::getline(v, line);
    EXPECT_EQ(line, "# vtk DataFile Version 4.2");
    while (std::getline(v, line) && line.rfind("POINTS", 0) != 0) {
    }
    EXPECT_EQ(line, "POINTS 360 double");
    const std::size_t px = col(P[0], "x");
    for (int arm = 0; arm < 6; ++arm) {  // the first particle's six lines
      Eigen::Vector3d c, t;
      v >> c.x() >> c.y() >> c.z() >> t.x() >> t.y() >> t.z();
      EXPECT_NEAR(c.x(), std::stod(P[1][px]), 1e-6);
      EXPECT_NEAR((t - c).norm(), 0.5 * 9.9 / 0.3, 1e-6);
    }
    std::getline(v, line);
    while (std::getline(v, line) && line.rfind("LINES", 0) != 0) {
    }
    EXPECT_EQ(line, "LINES 180 540");
    const std::string all = test::slurp(tmp / "out" / "particles.vtk");
    for (const char* a : {"CELL_DATA 180", "SCALARS particle_id int 1", "SCALARS theta_sum_deg double 1",
                          "SCALARS cluster int 1"})
      EXPECT_NE(all.find(a), std::string::npos) << a;
    const std::string cv = test::slurp(tmp / "out" / "contacts.vtk");
    EXPECT_NE(cv.find(fmt_points(C.size() - 1)), std::string::npos);  // one vertex per contacts.csv row
    EXPECT_NE(cv.find("VECTORS normal double"), std::string::npos);
  }
  const auto j = nlohmann::json::parse(test::slurp(tmp / "out" / "report.json"));
  ASSERT_TRUE(j.contains("analyses"));
  EXPECT_EQ(j["analyses"]["clusters"][0]["q_percent"], 14.0);
  EXPECT_EQ(j["analyses"]["clusters"][0]["n_cluster"], 4);
  const double i2 = j["analyses"]["clusters"][0]["shape"]["i2_over_i1"];
  EXPECT_GT(i2, 0.0);
  EXPECT_LE(i2, 1.0);
  EXPECT_NEAR(double(j["analyses"]["profile"]["window_vox"]), 0.5 * 9.9 / 0.3, 1e-9);
  std::map<std::string, bool> ran;
  for (const auto& s : j["report"]["stages"]) ran[s["stage"].get<std::string>()] = s["ran"].get<bool>();
  EXPECT_TRUE(ran.at("tube"));
  EXPECT_TRUE(ran.at("contacts"));
  EXPECT_TRUE(ran.at("analyses"));
  EXPECT_FALSE(ran.at("skeleton"));  // the cylinder fits need no skeleton
}

TEST(AppAnalyze, AsksForLessRunsLess) {
  test::TempDir tmp;
  std::string log;
  ASSERT_EQ(
      test::ct_cli("analyze " + kScene + " --out " + (tmp / "a").string() + kShape + " --no-analyses --pictures", &log),
      0)
      << log;
  EXPECT_TRUE(fs::exists(tmp / "a" / "contacts.csv"));
  // --pictures: the three slices (126 × 126 × 83 voxels at the automatic 7 pixels per voxel, ⌈800 / 126⌉: xy 882 ×
  // 882, xz and yz 882 wide × 581 high, each with the legend strip of 28 pixels below), named in the report; they
  // decode as PNG (the cv::imread check is test_slices')
  for (const char* f : {"slice_xy.png", "slice_xz.png", "slice_yz.png"}) {
    const std::string png = test::slurp(tmp / "a" / f);
    ASSERT_GT(png.size(), 8u) << f;
    EXPECT_EQ(png.substr(1, 3), "PNG") << f;
    const auto be32 = [&](std::size_t at) {
      return (unsigned(std::uint8_t(png[at])) << 24) | (unsigned(std::uint8_t(png[at + 1])) << 16) |
             (unsigned(std::uint8_t(png[at + 2])) << 8) | unsigned(std::uint8_t(png[at + 3]));
    };
    EXPECT_EQ(be32(16), 882u) << f;                                                  // IHDR width
    EXPECT_EQ(be32(20), (std::string(f) == "slice_xy.png" ? 882u : 581u) + 28u) << f;  // IHDR height
  }
  EXPECT_EQ(nlohmann::json::parse(test::slurp(tmp / "a" / "report.json"))["pictures"].size(), 3u);
  EXPECT_FALSE(fs::exists(tmp / "a" / "clusters.csv"));
  EXPECT_FALSE(fs::exists(tmp / "a" / "profile.csv"));
  // the same folder again with less asked for: the optional files of the first run are gone, not left stale
  ASSERT_EQ(test::ct_cli("analyze " + kScene + " --out " + (tmp / "a").string() + kShape + " --no-contacts", &log), 0)
      << log;
  for (const char* f : {"contacts.csv", "contacts.vtk", "slice_xy.png", "slice_xz.png", "slice_yz.png"})
    EXPECT_FALSE(fs::exists(tmp / "a" / f)) << f;
  EXPECT_TRUE(fs::exists(tmp / "a" / "clusters.csv"));
  // without contacts the analyses still rank the particles; Z is empty
  ASSERT_EQ(test::ct_cli("analyze " + kScene + " --out " + (tmp / "b").string() + kShape + " --no-contacts", &log), 0)
      << log;
  EXPECT_FALSE(fs::exists(tmp / "b" / "contacts.csv"));
  EXPECT_FALSE(fs::exists(tmp / "b" / "slice_xy.png"));  // pictures only when asked for
  const auto K = rows(tmp / "b" / "clusters.csv");
  ASSERT_EQ(K.size(), 31u);
  EXPECT_EQ(K[1][col(K[0], "z")], "");
  const auto j = nlohmann::json::parse(test::slurp(tmp / "b" / "report.json"));
  EXPECT_TRUE(j["analyses"]["clusters"][0]["mean_z"].is_null());
  bool contacts_skipped = false;
  for (const auto& s : j["report"]["stages"]) contacts_skipped |= s["stage"] == "contacts" && !s["ran"].get<bool>();
  EXPECT_TRUE(contacts_skipped);
}

TEST(AppAnalyze, BadInputNamesTheCulpritAndExitsNonZero) {
  test::TempDir tmp;
  const std::string out = " --out " + (tmp / "out").string();
  std::string log;
  EXPECT_NE(test::ct_cli("analyze " + (tmp / "missing.raw").string() + out + kShape, &log), 0);
  EXPECT_NE(log.find("missing.raw"), std::string::npos) << log;
  EXPECT_NE(test::ct_cli("analyze " + kScene + out + " --d-mm -3 --L-mm 9.9", &log), 0);
  EXPECT_NE(log.find("d_mm"), std::string::npos) << log;
  EXPECT_NE(test::ct_cli("analyze " + kScene + out + kShape + " --shear-plane-z-vox nan", &log), 0);
  EXPECT_NE(log.find("shear"), std::string::npos) << log;
  EXPECT_NE(test::ct_cli("analyze " + kScene + out + kShape + " --no-such-option", &log), 0);
  EXPECT_NE(log.find("no-such-option"), std::string::npos) << log;
  EXPECT_NE(test::ct_cli("analyze " + kScene + out + kShape + " --memory-limit lots", &log), 0);
  EXPECT_NE(log.find("memory-limit"), std::string::npos) << log;
  // L < d, a contact box of size 0: parameter errors (exit 3) naming the parameter
  EXPECT_EQ(test::ct_cli("analyze " + kScene + out + " --d-mm 3 --L-mm 2", &log), 3) << log;
  EXPECT_NE(log.find("L"), std::string::npos) << log;
  EXPECT_EQ(test::ct_cli("analyze " + kScene + out + kShape + " --contact-box-d 0", &log), 3) << log;
  EXPECT_NE(log.find("box"), std::string::npos) << log;
  // a headerless raw whose given shape does not match its size: input error naming the file and the sizes
  const fs::path raw = tmp / "plain.raw";
  fs::copy_file(fs::path(CT_SOURCE_DIR) / "data-synthetic/single/volume.raw", raw);
  EXPECT_EQ(test::ct_cli("analyze " + raw.string() + out + kShape + " --shape 48 48 47 --dtype uint16 --voxel-mm 0.3",
                         &log),
            2)
      << log;
  EXPECT_NE(log.find("plain.raw"), std::string::npos) << log;
  // a folder of TIFF slices of which one has another size: input error naming that slice
  Volume<std::uint16_t> slice(Shape{1, 20, 20}, Spacing::isotropic(0.3)), odd(Shape{1, 20, 21}, Spacing::isotropic(0.3));
  fs::create_directories(tmp / "stack");
  for (int k = 0; k < 4; ++k)
    io::write_volume(tmp / "stack" / ("s" + std::to_string(k) + ".tif"), k == 2 ? odd.view() : slice.view());
  EXPECT_EQ(test::ct_cli("analyze " + (tmp / "stack").string() + out + kShape, &log), 2) << log;
  EXPECT_NE(log.find("s2.tif"), std::string::npos) << log;
  // voxels that are not cubic: refused naming the file and the sizes (the stages after segmentation need cubic ones)
  EXPECT_EQ(test::ct_cli("analyze " + kScene + out + kShape + " --voxel-mm 0.35 0.3 0.3", &log), 3) << log;
  EXPECT_NE(log.find("not cubic"), std::string::npos) << log;
  EXPECT_NE(log.find("volume.raw"), std::string::npos) << log;
  // an output folder that cannot be made (its name is a file): resource error naming it
  std::ofstream(tmp / "taken") << "x";
  EXPECT_EQ(test::ct_cli("analyze " + kScene + " --out " + (tmp / "taken").string() + kShape, &log), 4) << log;
  EXPECT_NE(log.find("taken"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(tmp / "out" / "particles.csv"));  // nothing written by the failed runs
}

// A volume without particles is a valid, empty result (the tables' headers, the report saying why the later stages
// did not run); a float volume with a NaN is refused naming the file.
TEST(AppAnalyze, EmptyVolumeIsAnEmptyResultAndFloatDataIsRefused) {
  test::TempDir tmp;
  Volume<std::uint16_t> empty(Shape{40, 48, 48}, Spacing::isotropic(0.3));
  std::fill(empty.data(), empty.data() + empty.size(), std::uint16_t{6000});
  io::write_volume(tmp / "empty.raw", empty.view());
  std::string log;
  ASSERT_EQ(test::ct_cli("analyze " + (tmp / "empty.raw").string() + " --out " + (tmp / "e").string() + kShape, &log),
            0)
      << log;
  const auto P = rows(tmp / "e" / "particles.csv");
  ASSERT_EQ(P.size(), 1u);  // the header only
  EXPECT_EQ(P[0][0], "id");
  const auto j = nlohmann::json::parse(test::slurp(tmp / "e" / "report.json"));
  EXPECT_EQ(j["particles"], 0);
  std::map<std::string, std::string> note;
  for (const auto& st : j["report"]["stages"])
    if (!st["ran"].get<bool>()) note[st["stage"].get<std::string>()] = st.value("note", "");
  EXPECT_EQ(note.at("contacts"), "no particles");
  EXPECT_EQ(note.at("analyses"), "no particles");
  EXPECT_NE(note.at("read into memory").find("no memory limit given"), std::string::npos);  // the default: stream
  // --memory-limit 1M (221 kB + 512 MiB of working set do not fit): streamed, and the report says why
  ASSERT_EQ(test::ct_cli("analyze " + (tmp / "empty.raw").string() + " --out " + (tmp / "e0").string() + kShape +
                             " --memory-limit 1M",
                         &log),
            0)
      << log;
  auto stage_note = [](const nlohmann::json& rj, bool* ran) {
    for (const auto& st : rj["report"]["stages"])
      if (st["stage"] == "read into memory") {
        *ran = st["ran"].get<bool>();
        return st.value("note", "");
      }
    return std::string();
  };
  bool ran = true;
  const std::string streamed = stage_note(nlohmann::json::parse(test::slurp(tmp / "e0" / "report.json")), &ran);
  EXPECT_FALSE(ran);
  EXPECT_NE(streamed.find("exceed the memory limit 976.6 KiB (1000000 B)"), std::string::npos) << streamed;  // M: 10⁶
  // --memory-limit 2GiB: held in memory
  ASSERT_EQ(test::ct_cli("analyze " + (tmp / "empty.raw").string() + " --out " + (tmp / "e2").string() + kShape +
                             " --memory-limit 2GiB",
                         &log),
            0)
      << log;
  const std::string held = stage_note(nlohmann::json::parse(test::slurp(tmp / "e2" / "report.json")), &ran);
  EXPECT_TRUE(ran);
  EXPECT_NE(held.find("memory limit 2.0 GiB (2147483648 B)"), std::string::npos) << held;
  Volume<float> f(Shape{20, 20, 20}, Spacing::isotropic(0.3));
  std::fill(f.data(), f.data() + f.size(), 1.0f);
  f(3, 4, 5) = std::numeric_limits<float>::quiet_NaN();
  io::write_volume(tmp / "nan.raw", f.view());
  EXPECT_NE(test::ct_cli("analyze " + (tmp / "nan.raw").string() + " --out " + (tmp / "n").string() + kShape, &log), 0);
  EXPECT_NE(log.find("nan.raw"), std::string::npos) << log;
  // the same refusal with a memory limit that would hold the scan (checked before anything is read or held)
  EXPECT_EQ(test::ct_cli("analyze " + (tmp / "nan.raw").string() + " --out " + (tmp / "n").string() + kShape +
                             " --memory-limit 2GiB",
                         &log),
            2)
      << log;
  EXPECT_NE(log.find("float32 voxels; segmentation takes 8- or 16-bit"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(tmp / "n" / "particles.csv"));
}

// --write-skeletons on the pairs scene (ten hexapods, one component split in two): skeletons.csv holds every
// particle's skeleton, each voxel inside its own particle (in its core's component of the label volume, within
// d/2 + 1 of one of its fitted arm axes and L/2 + 1 of its centre); skeletons.vtk the same voxels joined exactly where
// they are 26-adjacent within a particle (the pairs found here from the csv); results.h5 the same table; report.json
// the count. Run again in the same folder without it: the files are gone and the report says skipped.
TEST(AppAnalyze, WriteSkeletonsWritesEachParticlesSkeleton) {
  test::TempDir tmp;
  const fs::path out = tmp / "out";
  const std::string run = "analyze " + std::string(CT_SOURCE_DIR) + "/data-synthetic/pairs/volume.raw --out " +
                          out.string() + " --d-mm 3 --L-mm 20.1";
  std::string log;
  ASSERT_EQ(test::ct_cli(run + " --write-skeletons --write-labels labels.h5", &log), 0) << log;
  const auto P = rows(out / "particles.csv");
  const auto S = rows(out / "skeletons.csv");
  ASSERT_EQ(P.size(), 11u);
  ASSERT_EQ(S.at(0), (std::vector<std::string>{"id", "x", "y", "z"}));
  struct Part {
    Eigen::Vector3d c;
    Eigen::Matrix3d R;
    std::size_t voxels = 0;
  };
  std::map<int, Part> parts;
  const std::size_t px = col(P[0], "x"), pr = col(P[0], "r00");
  for (std::size_t i = 1; i < P.size(); ++i) {
    Part q;
    q.c = {std::stod(P[i][px]), std::stod(P[i][px + 1]), std::stod(P[i][px + 2])};
    for (int a = 0; a < 9; ++a) q.R(a / 3, a % 3) = std::stod(P[i][pr + std::size_t(a)]);
    parts[std::stoi(P[i][0])] = q;
  }
  const double half_d = 0.5 * 3 / 0.375, half_L = 0.5 * 20.1 / 0.375;
  using Voxel = std::array<long, 4>;  // id, x, y, z
  std::vector<Voxel> vox;
  std::map<Voxel, std::size_t> index;
  for (std::size_t i = 1; i < S.size(); ++i) {
    ASSERT_EQ(S[i].size(), 4u) << i;
    Voxel v{};
    for (int k = 0; k < 4; ++k) {
      std::size_t used = 0;
      v[std::size_t(k)] = std::stol(S[i][std::size_t(k)], &used);
      ASSERT_EQ(used, S[i][std::size_t(k)].size()) << "not an integer: " << S[i][std::size_t(k)];
    }
    ASSERT_TRUE(parts.count(int(v[0]))) << "skeleton of no particle " << v[0];
    Part& q = parts[int(v[0])];
    const Eigen::Vector3d r = Eigen::Vector3d(double(v[1]), double(v[2]), double(v[3])) - q.c;
    EXPECT_LE(r.norm(), half_L + 1) << "particle " << v[0];
    double off_axis = std::numeric_limits<double>::infinity();
    for (int a = 0; a < 3; ++a) off_axis = std::min(off_axis, (r - r.dot(q.R.col(a)) * q.R.col(a)).norm());
    EXPECT_LE(off_axis, half_d + 1) << "particle " << v[0] << " voxel " << v[1] << " " << v[2] << " " << v[3];
    ++q.voxels;
    EXPECT_TRUE(index.emplace(v, vox.size()).second) << "voxel listed twice";
    vox.push_back(v);
  }
  for (const auto& [id, q] : parts) EXPECT_GE(q.voxels, 20u) << "particle " << id;  // six arms of ≥ 3 voxels
  // the 26-adjacent pairs of the same particle, found from the csv
  std::set<std::pair<std::size_t, std::size_t>> adjacent;
  for (std::size_t n = 0; n < vox.size(); ++n)
    for (long dz = -1; dz <= 1; ++dz)
      for (long dy = -1; dy <= 1; ++dy)
        for (long dx = -1; dx <= 1; ++dx) {
          const auto it = index.find({vox[n][0], vox[n][1] + dx, vox[n][2] + dy, vox[n][3] + dz});
          if ((dx || dy || dz) && it != index.end()) adjacent.insert(std::minmax(n, it->second));
        }
  EXPECT_GT(adjacent.size(), vox.size() / 2);
  // skeletons.vtk: the csv's voxels in its order, a line per adjacent pair (each once), particle_id per point
  {
    std::istringstream v(test::slurp(out / "skeletons.vtk"));
    std::string line, word;
    std::getline(v, line);
    EXPECT_EQ(line, "# vtk DataFile Version 4.2");
    while (std::getline(v, line) && line.rfind("POINTS", 0) != 0) {
    }
    EXPECT_EQ(line + "\n", fmt_points(vox.size()));
    for (const Voxel& w : vox) {
      double x = 0, y = 0, z = 0;
      v >> x >> y >> z;
      EXPECT_EQ(Eigen::Vector3d(x, y, z), Eigen::Vector3d(double(w[1]), double(w[2]), double(w[3])));
    }
    std::size_t lines = 0, size = 0;
    v >> word >> lines >> size;
    EXPECT_EQ(word, "LINES");
    EXPECT_EQ(size, 3 * lines);
    std::set<std::pair<std::size_t, std::size_t>> drawn;
    for (std::size_t l = 0; l < lines; ++l) {
      std::size_t two = 0, a = 0, b = 0;
      v >> two >> a >> b;
      EXPECT_EQ(two, 2u);
      EXPECT_TRUE(drawn.insert(std::minmax(a, b)).second) << "pair drawn twice: " << a << " " << b;
    }
    EXPECT_EQ(lines, adjacent.size());
    EXPECT_EQ(drawn, adjacent);
    std::size_t n = 0;
    v >> word >> n;
    EXPECT_EQ(word, "POINT_DATA");
    EXPECT_EQ(n, vox.size());
    std::getline(v, line);
    std::getline(v, line);
    EXPECT_EQ(line, "SCALARS particle_id int 1");
    std::getline(v, line);
    for (const Voxel& w : vox) {
      long id = -1;
      v >> id;
      EXPECT_EQ(id, w[0]);
    }
    EXPECT_FALSE(v.fail());
  }
  // results.h5's skeletons table equals the csv; every voxel lies in its particle's core component (labels.h5)
  std::string py;
  ASSERT_EQ(test::run_python(R"PY(
import sys, csv, h5py
d = sys.argv[1]
rows = list(csv.reader(open(d + "/skeletons.csv")))
head, body = rows[0], rows[1:]
g = h5py.File(d + "/results.h5", "r")["skeletons"]
for k, c in enumerate(head):
    v = g[c][...]
    assert len(v) == len(body), (c, len(v), len(body))
    assert all(float(r[k]) == v[i] for i, r in enumerate(body)), c
lab = h5py.File(d + "/labels.h5", "r")["volume"][...]
label_of = {int(p["id"]): int(p["label"]) for p in csv.DictReader(open(d + "/particles.csv"))}
for r in body:
    i, x, y, z = map(int, r)
    assert lab[z, y, x] == label_of[i] != 0, (r, lab[z, y, x], label_of[i])
print("checked", len(body))
)PY",
                             {out.string()}, &py),
            0)
      << py;
  EXPECT_NE(py.find("checked " + std::to_string(vox.size())), std::string::npos) << py;
  auto j = nlohmann::json::parse(test::slurp(out / "report.json"));
  EXPECT_EQ(j["skeletons"]["voxels"].get<std::size_t>(), vox.size());
  EXPECT_EQ(j["skeletons"]["particles"].get<std::size_t>(), parts.size());
  EXPECT_TRUE(j["parameters"]["skeletons"].get<bool>());
  std::map<std::string, bool> ran;
  for (const auto& s : j["report"]["stages"]) ran[s["stage"].get<std::string>()] = s["ran"].get<bool>();
  EXPECT_TRUE(ran.at("skeleton"));  // asked for, with the cylinder arm fits
  // the same folder without the flag: no skeleton files left, the stage skipped and saying why
  ASSERT_EQ(test::ct_cli(run, &log), 0) << log;
  EXPECT_FALSE(fs::exists(out / "skeletons.csv"));
  EXPECT_FALSE(fs::exists(out / "skeletons.vtk"));
  j = nlohmann::json::parse(test::slurp(out / "report.json"));
  EXPECT_FALSE(j.contains("skeletons"));
  bool skipped = false;
  for (const auto& s : j["report"]["stages"])
    if (s["stage"] == "skeleton")
      skipped = !s["ran"].get<bool>() && s["note"].get<std::string>().find("not asked for") != std::string::npos;
  EXPECT_TRUE(skipped) << j["report"].dump(2);
}
