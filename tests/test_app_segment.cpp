// `ct segment` end to end through the command line: outputs and their columns, and bad input → a message naming
// the culprit, a non-zero exit and nothing half-written.
#include <gtest/gtest.h>

#include <fstream>
#include <random>
#include <sstream>

#include <nlohmann/json.hpp>

#include "ct/io/memory_reader.hpp"
#include "ct/io/reader.hpp"
#include "ct/pipeline.hpp"
#include "testutil.hpp"

using namespace ct;

namespace {

struct Run {
  int code;
  std::string out;
};
Run ct_cli(const std::string& args) {
  const std::string cmd = std::string(CT_BINARY_DIR) + "/apps/ct " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  char buf[4096];
  std::size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  const int st = pclose(p);
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, out};
}

Volume<std::uint16_t> scan() {
  const Mask m = test::blob_mask({30, 40, 40}, 10, 3.0, 6.0, 21);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0, 700);
  Volume<std::uint16_t> v(m.shape(), Spacing::isotropic(0.1));
  for (index_t n = 0; n < v.size(); ++n)
    v[n] = static_cast<std::uint16_t>(std::clamp(8000.0 + 15000.0 * m[n] + noise(rng), 0.0, 65535.0));
  return v;
}

}  // namespace

TEST(AppSegment, WritesComponentsAndReportEqualToTheLibrary) {
  test::TempDir tmp;
  const auto v = scan();
  io::write_volume(tmp / "scan.raw", v);
  const auto r = ct_cli("segment " + (tmp / "scan.raw").string() + " --out " + (tmp / "out").string() +
                        " --d-mm 0.9 --L-mm 0.9 --write-labels labels.h5");
  ASSERT_EQ(r.code, 0) << r.out;

  SegmentParams p;
  p.d_mm = p.L_mm = 0.9;
  io::MemoryReader mr(v.view());
  RunReport rep;
  const auto s = segment(mr, p, rep);
  ASSERT_GT(s.components.n_components, 2);

  std::istringstream csv(test::slurp(tmp / "out" / "components.csv"));
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line, "id,voxels,x,y,z,box_x0,box_y0,box_z0,box_x1,box_y1,box_z1");
  index_t rows = 0;
  while (std::getline(csv, line)) {
    ++rows;
    std::stringstream ls(line);
    std::string id, voxels;
    std::getline(ls, id, ',');
    std::getline(ls, voxels, ',');
    EXPECT_EQ(std::stoll(voxels), s.components.component(std::uint32_t(std::stoll(id))).voxels);
  }
  EXPECT_EQ(rows, s.components.n_components);

  const auto j = nlohmann::json::parse(test::slurp(tmp / "out" / "report.json"));
  EXPECT_EQ(j["segmentation"]["threshold"].get<int>(), s.threshold);
  EXPECT_EQ(j["segmentation"]["components"].get<index_t>(), s.components.n_components);
  // read into memory (skipped: streamed by default), histogram, noise, denoise, tube and floor (ct segment
  // looks for them by default: none in this scan), the bore's threshold (skipped: no tube), binarize+erode, label,
  // write-labels
  ASSERT_EQ(j["report"]["stages"].size(), 10u);
  EXPECT_EQ(j["report"]["stages"][0]["stage"], "read into memory");
  EXPECT_FALSE(j["report"]["stages"][0]["ran"].get<bool>());
  EXPECT_EQ(j["report"]["stages"][2]["stage"], "noise");
  EXPECT_EQ(j["report"]["stages"][3]["stage"], "denoise");
  EXPECT_EQ(j["report"]["stages"][4]["stage"], "tube");
  EXPECT_EQ(j["report"]["stages"][5]["stage"], "floor");
  EXPECT_EQ(j["report"]["stages"][6]["stage"], "bore threshold");
  EXPECT_FALSE(j["report"]["stages"][6]["ran"].get<bool>());
  EXPECT_TRUE(j["noise"]["material"].get<bool>());
  EXPECT_GT(j["noise"]["cnr"].get<double>(), 3.5);  // no denoising of this scan
  EXPECT_FALSE(j["report"]["stages"][3]["ran"].get<bool>());
  EXPECT_TRUE(j["tube"].is_null());
  EXPECT_TRUE(j["floor"].is_null());

  const auto labels = std::get<Volume<std::uint16_t>>(io::read_volume(tmp / "out" / "labels.h5"));
  const auto expect = label_volume<std::uint16_t>(s.components);
  EXPECT_TRUE(std::equal(labels.begin(), labels.end(), expect.begin()));
  // Nothing but the finished outputs in the folder (no temporary files left).
  int files = 0;
  for (const auto& e : test::fs::directory_iterator(tmp / "out")) ++files, (void)e;
  EXPECT_EQ(files, 3);
}

TEST(AppSegment, BadInputNamesTheCulpritAndExitsNonZero) {
  test::TempDir tmp;
  const auto v = scan();
  io::write_volume(tmp / "scan.raw", v);
  const std::string out = " --out " + (tmp / "out").string();

  auto r = ct_cli("segment " + (tmp / "missing.raw").string() + out);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("missing.raw"), std::string::npos) << r.out;

  // Truncated raw: the sidecar promises more than the file holds.
  test::fs::copy_file(tmp / "scan.raw", tmp / "cut.raw");
  test::fs::copy_file(tmp / "scan.raw.json", tmp / "cut.raw.json");
  test::fs::resize_file(tmp / "cut.raw", 1000);
  r = ct_cli("segment " + (tmp / "cut.raw").string() + out);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("cut.raw"), std::string::npos) << r.out;

  r = ct_cli("segment " + (tmp / "scan.raw").string() + out + " --d-mm -2");
  EXPECT_EQ(r.code, 3);
  EXPECT_NE(r.out.find("d_mm"), std::string::npos) << r.out;

  r = ct_cli("segment " + (tmp / "scan.raw").string() + out + " --no-such-option");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("no-such-option"), std::string::npos) << r.out;

  r = ct_cli("segment " + (tmp / "scan.raw").string() + out + " --voxel-mm 0");
  EXPECT_EQ(r.code, 3);
  EXPECT_NE(r.out.find("voxel-mm"), std::string::npos) << r.out;

  // An output folder that cannot be created (a file is in the way).
  std::ofstream(tmp / "blocker") << "x";
  r = ct_cli("segment " + (tmp / "scan.raw").string() + " --out " + (tmp / "blocker" / "sub").string());
  EXPECT_EQ(r.code, 4);
  EXPECT_NE(r.out.find("blocker"), std::string::npos) << r.out;

  EXPECT_FALSE(test::fs::exists(tmp / "out" / "components.csv"));  // none of the failed runs wrote a result
}
