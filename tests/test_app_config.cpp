// Parameters from a TOML config file (`ct --config FILE CMD ...` or `ct CMD --config FILE ...`): its [CMD] section sets
// the command's options, the command line overrides them, a misspelt key or a value of the wrong type is an error
// naming it, and `--print-config` writes the effective parameters as a config that reads back to the same run.
#include <gtest/gtest.h>

#include <fstream>

#include <nlohmann/json.hpp>

#include "testutil.hpp"

using namespace ct;

namespace {

namespace fs = std::filesystem;

const std::string kVolume = std::string(CT_SOURCE_DIR) + "/data-synthetic/single/volume.raw";

void write(const fs::path& f, const std::string& text) { std::ofstream(f) << text; }

nlohmann::json report(const fs::path& dir) { return nlohmann::json::parse(test::slurp(dir / "report.json")); }

}  // namespace

TEST(AppConfig, SectionSetsTheCommandsOptionsAndTheCommandLineOverrides) {
  test::TempDir tmp;
  write(tmp / "run.toml",
        "# a config for two commands: only the [analyze] section applies to ct analyze\n"
        "[analyze]\nd-mm = 3.0\nL-mm = 9.9\nno-contacts = true\nerosion-fraction = 0.3\nwrite-skeletons = true\n"
        "[dem]\ncount = 7\n");
  std::string log;
  ASSERT_EQ(test::ct_cli("--config " + (tmp / "run.toml").string() + " analyze " + kVolume + " --out " +
                             (tmp / "a").string(),
                         &log),
            0)
      << log;
  nlohmann::json r = report(tmp / "a");
  EXPECT_EQ(r["parameters"]["L_mm"].get<double>(), 9.9);
  EXPECT_EQ(r["parameters"]["erosion_fraction"].get<double>(), 0.3);
  EXPECT_FALSE(fs::exists(tmp / "a" / "contacts.csv"));  // no-contacts = true
  EXPECT_TRUE(fs::exists(tmp / "a" / "skeletons.csv"));  // write-skeletons = true
  EXPECT_TRUE(r["parameters"]["skeletons"].get<bool>());
  // after the command's name too, and a command-line value wins over the file's
  ASSERT_EQ(test::ct_cli("analyze --config " + (tmp / "run.toml").string() + " " + kVolume + " --erosion-fraction 0.35 --out " +
                             (tmp / "b").string(),
                         &log),
            0)
      << log;
  r = report(tmp / "b");
  EXPECT_EQ(r["parameters"]["erosion_fraction"].get<double>(), 0.35);
  EXPECT_EQ(r["parameters"]["L_mm"].get<double>(), 9.9);
}

TEST(AppConfig, BadConfigNamesTheCulprit) {
  test::TempDir tmp;
  const std::string run = " analyze " + kVolume + " --out " + (tmp / "o").string();
  std::string log;
  write(tmp / "typo.toml", "[analyze]\nd-mmm = 3.0\n");
  EXPECT_NE(test::ct_cli("--config " + (tmp / "typo.toml").string() + run, &log), 0);
  EXPECT_NE(log.find("d-mmm"), std::string::npos) << log;
  write(tmp / "section.toml", "[frobnicate]\nx = 1\n");  // a section no command has: the file is named
  EXPECT_NE(test::ct_cli("--config " + (tmp / "section.toml").string() + run, &log), 0);
  EXPECT_NE(log.find("section.toml"), std::string::npos) << log;
  EXPECT_NE(log.find("frobnicate"), std::string::npos) << log;
  write(tmp / "type.toml", "[analyze]\nd-mm = \"three\"\n");
  EXPECT_NE(test::ct_cli("--config " + (tmp / "type.toml").string() + run, &log), 0);
  EXPECT_NE(log.find("d-mm"), std::string::npos) << log;
  EXPECT_NE(test::ct_cli("--config " + (tmp / "missing.toml").string() + run, &log), 0);
  EXPECT_NE(log.find("missing.toml"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(tmp / "o"));  // nothing was run
}

TEST(AppConfig, PrintedConfigReadsBackToTheSameRun) {
  test::TempDir tmp;
  std::string printed;
  ASSERT_EQ(test::ct_cli("--print-config analyze " + kVolume +
                             " --d-mm 3 --L-mm 9.9 --no-contacts --write-skeletons --out " + (tmp / "a").string(),
                         &printed),
            0)
      << printed;
  EXPECT_FALSE(fs::exists(tmp / "a"));  // printed, not run
  EXPECT_EQ(printed.rfind("[analyze]\n", 0), 0u) << printed;
  EXPECT_NE(printed.find("\nL-mm=9.9\n"), std::string::npos) << printed;
  EXPECT_NE(printed.find("\nerosion-fraction=0.3333333333333333\n"), std::string::npos) << printed;
  EXPECT_NE(printed.find("\nwrite-skeletons=true\n"), std::string::npos) << printed;
  write(tmp / "printed.toml", printed);
  std::string log;
  ASSERT_EQ(test::ct_cli("--config " + (tmp / "printed.toml").string() + " analyze", &log), 0) << log;
  ASSERT_EQ(test::ct_cli("analyze " + kVolume + " --d-mm 3 --L-mm 9.9 --no-contacts --write-skeletons --out " +
                             (tmp / "b").string(),
                         &log),
            0)
      << log;
  EXPECT_EQ(test::slurp(tmp / "a" / "particles.csv"), test::slurp(tmp / "b" / "particles.csv"));
  EXPECT_FALSE(test::slurp(tmp / "a" / "particles.csv").empty());
  EXPECT_EQ(test::slurp(tmp / "a" / "skeletons.csv"), test::slurp(tmp / "b" / "skeletons.csv"));
  EXPECT_GT(test::slurp(tmp / "a" / "skeletons.csv").size(), std::string("id,x,y,z\n").size());
  nlohmann::json ra = report(tmp / "a"), rb = report(tmp / "b");
  EXPECT_EQ(ra["parameters"], rb["parameters"]);
}
