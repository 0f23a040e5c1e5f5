// `mpirun -n 2 ct batch` (built with CT_MPI=ON) against the single-process run on the same scans: the scans are
// shared out round robin (each analysed by one process: rank k mod 2), every table is byte-equal to the
// single-process run's, batch.json lists the same scans with the same statuses and counts (and the failed one's
// message), the exit code is the same, and a second 2-process run skips the complete scans.
#include <gtest/gtest.h>

#include <cstdlib>
#include <regex>

#include <nlohmann/json.hpp>

#include "testutil.hpp"

using namespace ct;

namespace {

namespace fs = std::filesystem;

const fs::path kData = fs::path(CT_SOURCE_DIR) / "data-synthetic";
const std::string kShape = " --d-mm 3 --L-mm 9.9";

void copy_scan(const std::string& scene, const fs::path& dir, const std::string& stem, std::uintmax_t keep = 0) {
  fs::create_directories(dir);
  fs::copy_file(kData / scene / "volume.raw", dir / (stem + ".raw"), fs::copy_options::overwrite_existing);
  fs::copy_file(kData / scene / "volume.raw.json", dir / (stem + ".raw.json"), fs::copy_options::overwrite_existing);
  if (keep > 0) fs::resize_file(dir / (stem + ".raw"), keep);
}

// `mpiexec LAUNCH` (e.g. "-n 2 ct ARGS", or an MPMD line "-n 1 ct A : -n 1 ct B" with "ct" standing for the built
// program), its exit code and output; `timeout` turns a hang into a failure.
int mpi_run(std::string launch, std::string* output) {
  // the test machine may run as root (CI containers) and may have fewer cores than processes
  setenv("OMPI_ALLOW_RUN_AS_ROOT", "1", 1);
  setenv("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1", 1);
  // containers often forbid the cross-memory attach of Open MPI's shared-memory transport: copy through the buffer
  setenv("OMPI_MCA_btl_vader_single_copy_mechanism", "none", 1);
  setenv("OMPI_MCA_plm", "isolated", 1);  // this machine only: no ssh / rsh agent needed to start the processes
  const std::string ct = std::string(CT_BINARY_DIR) + "/apps/ct";
  for (std::size_t at = 0; (at = launch.find(" ct ", at)) != std::string::npos; at += ct.size() + 2)
    launch.replace(at + 1, 2, ct);
  // Under the sanitizers: Open MPI's own leaks are ignored (support/lsan_openmpi.supp names the calls), which needs
  // the slow unwinder to see through libmpi's frames — for this command only; every other report fails the test.
  std::string env = "env";
  const auto add = [&env](const char* var, const std::string& opt) {
    const char* old = std::getenv(var);
    env += " " + std::string(var) + "='" + (old != nullptr && *old != '\0' ? std::string(old) + ":" : "") + opt + "'";
  };
  add("LSAN_OPTIONS", "suppressions=" + std::string(CT_TEST_SOURCE_DIR) + "/support/lsan_openmpi.supp");
  add("ASAN_OPTIONS", "fast_unwind_on_malloc=0");
  const int rc =
      test::run_command("timeout 300 " + env + " " + std::string(CT_MPIEXEC) + " --oversubscribe " + launch, output);
  for (const char* report : {"LeakSanitizer", "AddressSanitizer", "runtime error:"})
    EXPECT_EQ(output->find(report), std::string::npos) << "a process reported " << report << ":\n" << *output;
  return rc;
}

// `mpiexec -n 2 ct ARGS`.
int ct_mpi(const std::string& args, std::string* output) { return mpi_run("-n 2 ct " + args, output); }

nlohmann::json scans_without_times(const fs::path& batch_json) {
  auto j = nlohmann::json::parse(test::slurp(batch_json));
  for (auto& e : j["scans"]) e.erase("wall_s");
  return j;
}

}  // namespace

TEST(AppBatchMpi, TwoRanksShareTheScansAndEqualTheSingleProcessRun) {
  test::TempDir tmp;
  const fs::path scans = tmp / "scans";
  copy_scan("single", scans, "broken", 1000);  // natural order: broken, pour, single, single2
  copy_scan("pour-a3.3", scans, "pour");
  copy_scan("single", scans, "single");
  copy_scan("single", scans, "single2");
  std::string log1, log2;
  ASSERT_EQ(test::ct_cli("batch " + scans.string() + " --out " + (tmp / "one").string() + kShape, &log1), 2) << log1;
  ASSERT_EQ(ct_mpi("batch " + scans.string() + " --out " + (tmp / "two").string() + kShape, &log2), 2) << log2;

  // each scan started by exactly one process, rank = position mod 2
  const std::vector<std::string> names = {"broken", "pour", "single", "single2"};
  for (std::size_t k = 0; k < names.size(); ++k)
    for (int rank = 0; rank < 2; ++rank) {
      const std::string line = "rank " + std::to_string(rank) + "/2 [" + std::to_string(k + 1) + "/4] " + names[k] + "  start";
      EXPECT_EQ(log2.find(line) != std::string::npos, static_cast<int>(k % 2) == rank) << line << "\n" << log2;
    }

  const auto one = scans_without_times(tmp / "one" / "batch.json"), two = scans_without_times(tmp / "two" / "batch.json");
  EXPECT_EQ(two["scans"], one["scans"]);
  EXPECT_EQ(two["counts"], one["counts"]);
  EXPECT_EQ(two["status"], "failed");
  EXPECT_EQ(two["parameters_hash"], one["parameters_hash"]);
  EXPECT_EQ(two["processes"], 2);
  EXPECT_EQ(one["processes"], 1);
  ASSERT_EQ(two["scans"].size(), 4u);
  EXPECT_EQ(two["scans"][1]["particles"], 30);
  EXPECT_NE(two["scans"][0]["error"].get<std::string>().find("broken.raw"), std::string::npos) << two["scans"][0];
  // rank 0 printed the one table, with every scan
  EXPECT_NE(log2.find("4 scans: 3 done, 0 skipped, 1 failed"), std::string::npos) << log2;

  for (const std::string s : {"pour", "single", "single2"})
    for (const char* f : {"particles.csv", "contacts.csv", "clusters.csv", "profile.csv", "particles.vtk", "contacts.vtk"}) {
      const std::string a = test::slurp(tmp / "one" / s / f);
      EXPECT_FALSE(a.empty()) << s << "/" << f;
      EXPECT_TRUE(a == test::slurp(tmp / "two" / s / f)) << s << "/" << f;
    }
  EXPECT_FALSE(fs::exists(tmp / "two" / "broken"));
  for (const auto& e : fs::directory_iterator(tmp / "two"))
    EXPECT_NE(e.path().filename().string()[0], '.') << "left behind: " << e.path();

  // again with 2 processes: the complete scans skipped (each by its owner), the broken one retried
  ASSERT_EQ(ct_mpi("batch " + scans.string() + " --out " + (tmp / "two").string() + kShape, &log2), 2) << log2;
  const auto again = scans_without_times(tmp / "two" / "batch.json");
  EXPECT_EQ(again["counts"]["skipped"], 3) << again;
  EXPECT_EQ(again["counts"]["failed"], 1) << again;
  EXPECT_EQ(again["scans"][1]["particles"], 30);
}

// What must not hang or collide: a process that fails before the work (here: a scan folder only it cannot find) stops
// them all with its message and its exit code; processes that expand different scan lists analyse nothing; other
// commands refuse a launch as several processes.
TEST(AppBatchMpi, AProcessThatCannotStartStopsThemAllAndDifferentListsAreRefused) {
  test::TempDir tmp;
  const fs::path scans = tmp / "scans";
  copy_scan("single", scans, "a");
  copy_scan("single", scans, "b");
  const std::string out = " --out " + (tmp / "o").string() + kShape;
  std::string log;
  EXPECT_EQ(mpi_run("-n 1 ct batch " + scans.string() + out + " : -n 1 ct batch " + (tmp / "missing").string() + out,
                    &log),
            2)
      << log;
  EXPECT_NE(log.find("rank 1: '" + (tmp / "missing").string() + "' does not exist"), std::string::npos) << log;
  const std::string a = (scans / "a.raw").string(), b = (scans / "b.raw").string();
  EXPECT_EQ(mpi_run("-n 1 ct batch " + a + " " + b + out + " : -n 1 ct batch " + b + " " + a + out, &log), 2) << log;
  EXPECT_NE(log.find("different scan lists"), std::string::npos) << log;
  for (const auto& e : fs::directory_iterator(tmp / "o")) ADD_FAILURE() << "written: " << e.path();
  EXPECT_EQ(ct_mpi("analyze " + a + out, &log), 3) << log;
  EXPECT_NE(log.find("only ct batch shares its work"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(tmp / "o" / "particles.csv"));
}
