// `ct score` and `ct demo` through the command line. `ct score` on ct analyze's output for data-synthetic/pour-a3.3
// is held to the independent Python scorer bench/score_analyze.py (numpy, its own matching and symmetry search) on
// the same files: particle counts, centre / orientation / bend percentiles and the contact P / R / F1. Bad input
// names the culprit. `ct demo` (the README's first command) runs the whole chain and prints the score.
#include <gtest/gtest.h>

#include <fstream>
#include <regex>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "testutil.hpp"

using namespace ct;

namespace {

namespace fs = std::filesystem;

const fs::path kSrc = CT_SOURCE_DIR;

// The three numbers "a/b/c" after `what ` in the Python scorer's line.
std::array<double, 3> triple(const std::string& text, const std::string& what) {
  const std::regex re(what + " ([0-9.eE+-]+)/([0-9.eE+-]+)/([0-9.eE+-]+)");
  std::smatch m;
  if (!std::regex_search(text, m, re)) {
    ADD_FAILURE() << "no '" << what << "' in: " << text;
    return {0, 0, 0};
  }
  return {std::stod(m[1]), std::stod(m[2]), std::stod(m[3])};
}
double after(const std::string& text, const std::string& what) {
  const std::regex re(what + " ([0-9.]+)");
  std::smatch m;
  if (!std::regex_search(text, m, re)) {
    ADD_FAILURE() << "no '" << what << "' in: " << text;
    return 0;
  }
  return std::stod(m[1]);
}

}  // namespace

TEST(AppScore, EqualsThePythonScorerOnThePour) {
  test::TempDir tmp;
  const fs::path scene = kSrc / "data-synthetic/pour-a3.3/scene.json";
  std::string log;
  ASSERT_EQ(test::ct_cli("analyze " + (kSrc / "data-synthetic/pour-a3.3/volume.raw").string() + " --out " +
                             (tmp / "out").string() + " --d-mm 3 --L-mm 9.9",
                         &log),
            0)
      << log;
  ASSERT_EQ(test::ct_cli("score " + scene.string() + " " + (tmp / "out").string() + " --json " +
                             (tmp / "score.json").string(),
                         &log),
            0)
      << log;
  EXPECT_NE(log.find("particles      true 30  found 30  matched 30  missed 0  false 0"), std::string::npos) << log;
  const auto j = nlohmann::json::parse(test::slurp(tmp / "score.json"));
  std::string py;
  const std::string code = "import runpy, sys\nsys.argv = ['score_analyze.py'] + sys.argv[1:]\nrunpy.run_path('" +
                           (kSrc / "bench/score_analyze.py").string() + "', run_name='__main__')\n";
  ASSERT_EQ(test::run_python(code, {scene.string(), (tmp / "out" / "particles.csv").string(), "--p95", "nearest"}, &py),
            0)
      << py;
  // the Python prints 4 significant digits
  auto near = [](double a, double b) { return std::abs(a - b) <= 6e-4 * std::max(std::abs(b), 1e-3); };
  const auto c = triple(py, "centre"), o = triple(py, "orientation"), b = triple(py, "\\|bend\\|");
  const char* k[3] = {"median", "p95", "max"};
  for (int i = 0; i < 3; ++i) {
    EXPECT_TRUE(near(double(j["centre_vox"][k[i]]), c[std::size_t(i)])) << k[i] << " " << py;
    EXPECT_TRUE(near(double(j["orientation_deg"][k[i]]), o[std::size_t(i)])) << k[i] << " " << py;
    // the truth's bends are 0 (straight arms) up to round-off: |θ − θ_true| = |θ|
    EXPECT_TRUE(near(double(j["bend_deg"][k[i]]), b[std::size_t(i)])) << k[i] << " " << py;
  }
  EXPECT_EQ(j["contacts"]["true"], int(after(py, "contacts:")));
  EXPECT_NEAR(double(j["contacts"]["precision"]), after(py, " P"), 6e-4);
  EXPECT_NEAR(double(j["contacts"]["recall"]), after(py, " R"), 6e-4);
  EXPECT_NEAR(double(j["contacts"]["f1"]), after(py, " F1"), 6e-4);
  EXPECT_NEAR(double(j["contacts"]["f1_resolved"]), after(py, "F1 without 0 < gap < 1"), 6e-4);
  EXPECT_EQ(j["contacts"]["false_far"], int(after(py, "false at gap >= 1:")));
  EXPECT_NEAR(double(j["contacts"]["f1_target"]), after(py, "F1 by the target's truth"), 6e-4);
}

TEST(AppScore, BadInputNamesTheCulprit) {
  test::TempDir tmp;
  const std::string scene = (kSrc / "data-synthetic/pour-a3.3/scene.json").string();
  std::string log;
  fs::create_directories(tmp / "empty");
  EXPECT_NE(test::ct_cli("score " + scene + " " + (tmp / "empty").string(), &log), 0);
  EXPECT_NE(log.find("particles.csv"), std::string::npos) << log;
  fs::create_directories(tmp / "bad");
  std::ofstream(tmp / "bad" / "particles.csv") << "id,x,y\n0,1,2\n";
  EXPECT_NE(test::ct_cli("score " + scene + " " + (tmp / "bad").string(), &log), 0);
  EXPECT_NE(log.find("no column 'z'"), std::string::npos) << log;
  // a number that is not one, reported with its file, line and column
  std::string csv = test::slurp(kSrc / "data-synthetic/pour-a3.3/particles.csv");
  const auto comma = csv.find(',', csv.find('\n') + 1);  // after the first data row's id
  ASSERT_NE(comma, std::string::npos);
  csv[comma + 1] = 'x';  // its x becomes "x…"
  std::ofstream(tmp / "bad" / "particles.csv") << csv;
  EXPECT_NE(test::ct_cli("score " + scene + " " + (tmp / "bad").string(), &log), 0);
  EXPECT_NE(log.find("line 2"), std::string::npos) << log;
  EXPECT_NE(log.find("column 'x'"), std::string::npos) << log;
  EXPECT_NE(test::ct_cli("score " + (tmp / "no_scene.json").string() + " " + (tmp / "bad").string(), &log), 0);
  EXPECT_NE(log.find("no_scene.json"), std::string::npos) << log;
}

TEST(AppDemo, RunsTheWholeChainAndScoresIt) {
  test::TempDir tmp;
  std::string log;
  ASSERT_EQ(test::ct_cli("demo --count 6 --max-time-s 2 --write-skeletons --out " + (tmp / "d").string(), &log), 0)
      << log;
  for (const char* stage :
       {"pour", "render", "tube", "pose+skeleton+bends", "skeleton", "contacts", "analyses", "score"})
    EXPECT_NE(log.find(std::string("\n") + stage + " "), std::string::npos) << stage << "\n" << log;
  EXPECT_NE(log.find("particles      true 6  found 6  matched 6  missed 0  false 0"), std::string::npos) << log;
  const auto j = nlohmann::json::parse(test::slurp(tmp / "d" / "score.json"));
  EXPECT_LE(double(j["centre_vox"]["median"]), 0.2);
  EXPECT_LE(double(j["orientation_deg"]["median"]), 0.1);
  EXPECT_LE(double(j["bend_deg"]["median"]), 0.15);
  for (const char* f : {"scene.json", "volume.raw", "particles.csv", "contacts.csv", "skeletons.csv", "skeletons.vtk",
                        "report.json"})
    EXPECT_TRUE(fs::exists(tmp / "d" / f)) << f;
  // the files it wrote score the same through ct score
  ASSERT_EQ(test::ct_cli("score " + (tmp / "d" / "scene.json").string() + " " + (tmp / "d").string() + " --json " +
                             (tmp / "again.json").string(),
                         &log),
            0)
      << log;
  const auto k = nlohmann::json::parse(test::slurp(tmp / "again.json"));
  EXPECT_EQ(k["matched"], j["matched"]);
  EXPECT_NEAR(double(k["centre_vox"]["median"]), double(j["centre_vox"]["median"]), 1e-9);
  EXPECT_EQ(k["contacts"]["called"], j["contacts"]["called"]);
  EXPECT_NE(test::ct_cli("demo --count 0", &log), 0);
  EXPECT_NE(log.find("--count"), std::string::npos) << log;
  EXPECT_NE(test::ct_cli("demo --write-skeletons", &log), 0);  // the skeletons go to files: --out needed
  EXPECT_NE(log.find("--out"), std::string::npos) << log;
}

TEST(AppSeries, TracksAnAnalyzeOutputAndRejectsMismatchedScans) {
  test::TempDir tmp;
  std::string log;
  const std::string a = (tmp / "a").string();
  ASSERT_EQ(test::ct_cli("analyze " + (kSrc / "data-synthetic/pour-a3.3/volume.raw").string() + " --out " + a +
                             " --d-mm 3 --L-mm 9.9",
                         &log),
            0)
      << log;
  // the same scan three times: every particle tracked to itself, no deformation against the first
  ASSERT_EQ(test::ct_cli("series " + a + " " + a + " " + a + " --strain 0 0.05 0.1 --out " + (tmp / "s").string(), &log),
            0)
      << log;
  // the figures: four panels of 520 × 360 and the profile picture
  const cv::Mat fig = cv::imread((tmp / "s" / "series.png").string()), prof = cv::imread((tmp / "s" / "profiles.png").string());
  EXPECT_EQ(fig.cols, 1040);
  EXPECT_EQ(fig.rows, 720);
  EXPECT_EQ(prof.cols, 560);
  std::istringstream csv(test::slurp(tmp / "s" / "series.csv"));
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line.substr(0, 60), "step,name,strain,particles,matched,lost,new,theta_total_deg,");
  int rows = 0;
  while (std::getline(csv, line)) {
    std::vector<std::string> c;
    std::istringstream l(line);
    for (std::string x; std::getline(l, x, ',');) c.push_back(x);
    ASSERT_GE(c.size(), 8u) << line;
    // particles, matched, lost, new, θ_total
    EXPECT_EQ(std::vector<std::string>(c.begin() + 3, c.begin() + 8),
              (std::vector<std::string>{"30", "30", "0", "0", "0"}))
        << line;
    ++rows;
  }
  EXPECT_EQ(rows, 3);
  const std::string tracks = test::slurp(tmp / "s" / "tracks.csv");
  EXPECT_NE(tracks.find("\n2,17,17,0,"), std::string::npos) << tracks.substr(0, 200);
  for (const char* f : {"series.csv", "tracks.csv", "profiles.csv", "report.json"}) EXPECT_TRUE(fs::exists(tmp / "s" / f));
  // bad input: a strain list of the wrong length, a folder that is not an analyze output, scans of another shape
  EXPECT_NE(test::ct_cli("series " + a + " " + a + " --strain 0 --out " + (tmp / "x").string(), &log), 0);
  EXPECT_NE(log.find("--strain"), std::string::npos) << log;
  EXPECT_NE(test::ct_cli("series " + a + " " + (tmp / "nothing").string() + " --out " + (tmp / "x").string(), &log), 0);
  EXPECT_NE(log.find("nothing"), std::string::npos) << log;
  const std::string b = (tmp / "b").string();
  ASSERT_EQ(test::ct_cli("analyze " + (kSrc / "data-synthetic/single/volume.raw").string() + " --out " + b +
                             " --d-mm 3 --L-mm 9.9",
                         &log),
            0)
      << log;
  EXPECT_NE(test::ct_cli("series " + a + " " + b + " --out " + (tmp / "x").string(), &log), 0);
  EXPECT_NE(log.find("the scans differ"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(tmp / "x" / "series.csv"));
}
