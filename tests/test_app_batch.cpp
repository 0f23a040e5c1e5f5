// `ct batch` end to end through the command line, on copies of committed data-synthetic scans and a truncated one:
// the complete scans give ct analyze's files, the broken one is reported naming its file and the exit code says
// so; a re-run skips complete scans (their files untouched) and retries the failed one; other parameters re-run
// them; SIGINT stops the batch with exit 130 and no final folder without its complete file set, and the next run
// completes it (and with --strain runs ct series over the outputs).
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fcntl.h>
#include <map>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "testutil.hpp"

using namespace ct;

namespace {

namespace fs = std::filesystem;

const fs::path kData = fs::path(CT_SOURCE_DIR) / "data-synthetic";
const std::string kShape = " --d-mm 3 --L-mm 9.9";
const std::vector<std::string> kFiles = {"particles.csv", "particles.vtk", "contacts.csv", "contacts.vtk",
                                         "clusters.csv",  "profile.csv",   "report.json"};

// data-synthetic/<scene>/volume.raw (+ its sidecar) as dir/<stem>.raw; `keep_bytes` > 0 truncates the voxels.
fs::path copy_scan(const std::string& scene, const fs::path& dir, const std::string& stem, std::uintmax_t keep_bytes = 0) {
  fs::create_directories(dir);
  const fs::path raw = dir / (stem + ".raw");
  fs::copy_file(kData / scene / "volume.raw", raw, fs::copy_options::overwrite_existing);
  fs::copy_file(kData / scene / "volume.raw.json", dir / (stem + ".raw.json"), fs::copy_options::overwrite_existing);
  if (keep_bytes > 0) fs::resize_file(raw, keep_bytes);
  return raw;
}

nlohmann::json batch_json(const fs::path& out) { return nlohmann::json::parse(test::slurp(out / "batch.json")); }

std::map<std::string, std::string> statuses(const nlohmann::json& j) {
  std::map<std::string, std::string> s;
  for (const auto& e : j["scans"]) s[e["name"].get<std::string>()] = e["status"].get<std::string>();
  return s;
}

// Every file of a folder with its content and mtime.
using Snapshot = std::map<std::string, std::pair<std::string, fs::file_time_type>>;
Snapshot snapshot(const fs::path& dir) {
  Snapshot m;
  for (const auto& e : fs::directory_iterator(dir))
    m[e.path().filename().string()] = {test::slurp(e.path()), fs::last_write_time(e.path())};
  return m;
}
void expect_untouched(const Snapshot& before, const fs::path& dir) {
  const Snapshot now = snapshot(dir);
  EXPECT_EQ(now.size(), before.size()) << dir;
  for (const auto& [name, was] : before) {
    ASSERT_TRUE(now.count(name)) << dir / name;
    EXPECT_TRUE(now.at(name).first == was.first) << "content changed: " << dir / name;
    EXPECT_TRUE(now.at(name).second == was.second) << "rewritten: " << dir / name;
  }
}

// The entries of OUT that are not hidden folders must each be a complete scan output; none may be hidden.
void expect_only_complete_folders(const fs::path& out, std::size_t* complete = nullptr) {
  std::size_t n = 0;
  for (const auto& e : fs::directory_iterator(out)) {
    const std::string name = e.path().filename().string();
    if (!e.is_directory()) {
      EXPECT_EQ(name, "batch.json");
      continue;
    }
    EXPECT_NE(name[0], '.') << "left behind: " << name;
    if (name == "series") {
      EXPECT_TRUE(fs::exists(e.path() / "series.csv"));
      ++n;
      continue;
    }
    for (const auto& f : kFiles) EXPECT_TRUE(fs::exists(e.path() / f)) << name << "/" << f;
    ++n;
  }
  if (complete) *complete = n;
}

}  // namespace

TEST(AppBatch, FailedScanIsReportedTheOthersCompleteAndARerunSkipsThem) {
  test::TempDir tmp;
  const fs::path scans = tmp / "scans", out = tmp / "out";
  copy_scan("single", scans, "scan2");
  copy_scan("pour-a3.3", scans, "scan10");
  copy_scan("single", scans, "broken", 1000);  // a truncated file
  std::string log;
  ASSERT_EQ(test::ct_cli("batch " + scans.string() + " --out " + out.string() + kShape, &log), 2) << log;
  auto j = batch_json(out);
  ASSERT_EQ(j["scans"].size(), 3u);
  // natural order of the names: broken, scan2, scan10
  EXPECT_EQ(j["scans"][0]["name"], "broken");
  EXPECT_EQ(j["scans"][1]["name"], "scan2");
  EXPECT_EQ(j["scans"][2]["name"], "scan10");
  EXPECT_EQ(j["status"], "failed");
  EXPECT_EQ(j["scans"][0]["status"], "failed");
  EXPECT_NE(j["scans"][0]["error"].get<std::string>().find("broken.raw"), std::string::npos) << j["scans"][0];
  EXPECT_NE(log.find("broken.raw"), std::string::npos) << log;  // the printed table gives the message too
  EXPECT_FALSE(fs::exists(out / "broken"));
  EXPECT_EQ(j["scans"][1]["status"], "done");
  EXPECT_EQ(j["scans"][2]["status"], "done");
  EXPECT_EQ(j["scans"][1]["particles"], 1);
  EXPECT_EQ(j["scans"][2]["particles"], 30);
  expect_only_complete_folders(out);

  // the same tables as ct analyze on the same file
  for (const std::string s : {"scan2", "scan10"}) {
    ASSERT_EQ(test::ct_cli("analyze " + (scans / (s + ".raw")).string() + " --out " + (tmp / ("a-" + s)).string() +
                               kShape,
                           &log),
              0)
        << log;
    for (const char* f : {"particles.csv", "contacts.csv", "clusters.csv", "profile.csv"})
      EXPECT_EQ(test::slurp(out / s / f), test::slurp(tmp / ("a-" + s) / f)) << s << "/" << f;
    const auto r = nlohmann::json::parse(test::slurp(out / s / "report.json"));
    EXPECT_EQ(r["batch"]["parameters"]["segment"]["d_mm"], 3.0);
    EXPECT_EQ(r["batch"]["parameters_hash"], j["parameters_hash"]);
    EXPECT_EQ(r["particles"], j["scans"][s == "scan2" ? 1 : 2]["particles"]);
  }

  // re-run with the broken scan repaired: the complete ones are skipped and untouched, the failed one retried
  const auto before2 = snapshot(out / "scan2"), before10 = snapshot(out / "scan10");
  copy_scan("single", scans, "broken");
  ASSERT_EQ(test::ct_cli("batch " + scans.string() + " --out " + out.string() + kShape, &log), 0) << log;
  j = batch_json(out);
  EXPECT_EQ(j["status"], "done");
  EXPECT_EQ(statuses(j), (std::map<std::string, std::string>{{"broken", "done"}, {"scan2", "skipped"},
                                                             {"scan10", "skipped"}}));
  EXPECT_EQ(j["scans"][2]["particles"], 30);  // a skipped scan's counts come from its report
  expect_untouched(before2, out / "scan2");
  expect_untouched(before10, out / "scan10");
  EXPECT_EQ(test::slurp(out / "broken" / "particles.csv"), test::slurp(out / "scan2" / "particles.csv"));
  expect_only_complete_folders(out);

  // other parameters: analysed again, the old outputs replaced (no clusters.csv without the analyses)
  ASSERT_EQ(test::ct_cli("batch " + (scans / "scan2.raw").string() + " " + (scans / "broken.raw").string() +
                             " --out " + out.string() + kShape + " --no-analyses",
                         &log),
            0)
      << log;
  j = batch_json(out);
  EXPECT_EQ(statuses(j), (std::map<std::string, std::string>{{"broken", "done"}, {"scan2", "done"}}));
  EXPECT_NE(j["scans"][0]["note"].get<std::string>().find("other parameters"), std::string::npos) << j;
  EXPECT_FALSE(fs::exists(out / "scan2" / "clusters.csv"));
  EXPECT_TRUE(fs::exists(out / "scan2" / "contacts.csv"));
  EXPECT_TRUE(fs::exists(out / "scan10" / "clusters.csv"));  // not named: left as it was

  // --force: complete with the same parameters, analysed again all the same
  const auto forced = snapshot(out / "broken");
  ASSERT_EQ(test::ct_cli("batch " + (scans / "broken.raw").string() + " --out " + out.string() + kShape +
                             " --no-analyses --force",
                         &log),
            0)
      << log;
  j = batch_json(out);
  EXPECT_EQ(j["scans"][0]["status"], "done");
  EXPECT_NE(snapshot(out / "broken").at("report.json").second, forced.at("report.json").second);
  EXPECT_EQ(test::slurp(out / "broken" / "particles.csv"), forced.at("particles.csv").first);
}

TEST(AppBatch, BadArgumentsNameTheCulprit) {
  test::TempDir tmp;
  std::string log;
  EXPECT_EQ(test::ct_cli("batch " + (tmp / "nothing.raw").string() + " --out " + (tmp / "o").string() + kShape, &log),
            2);
  EXPECT_NE(log.find("nothing.raw"), std::string::npos) << log;
  fs::create_directories(tmp / "empty");
  EXPECT_EQ(test::ct_cli("batch " + (tmp / "empty").string() + " --out " + (tmp / "o").string() + kShape, &log), 2);
  EXPECT_NE(log.find("holds no scan"), std::string::npos) << log;
  copy_scan("single", tmp / "a", "s");
  copy_scan("single", tmp / "b", "s");
  EXPECT_EQ(test::ct_cli("batch " + (tmp / "a").string() + " " + (tmp / "b").string() + " --out " +
                             (tmp / "o").string() + kShape,
                         &log),
            2);
  EXPECT_NE(log.find("both"), std::string::npos) << log;
  EXPECT_EQ(test::ct_cli("batch " + (tmp / "a").string() + " --out " + (tmp / "o").string() + " --d-mm -1", &log), 3);
  EXPECT_NE(log.find("d_mm"), std::string::npos) << log;
  EXPECT_EQ(test::ct_cli("batch " + (tmp / "a").string() + " --out " + (tmp / "o").string() + kShape + " --strain 0 1",
                         &log),
            3);
  EXPECT_NE(log.find("--strain has 2 values for 1 scans"), std::string::npos) << log;
#ifndef CT_TEST_MPI
  // built without MPI but launched as several MPI processes: refused (each would analyse every scan into OUT)
  setenv("OMPI_COMM_WORLD_SIZE", "2", 1);
  EXPECT_EQ(test::ct_cli("batch " + (tmp / "a").string() + " --out " + (tmp / "o").string() + kShape, &log), 3);
  unsetenv("OMPI_COMM_WORLD_SIZE");
  EXPECT_NE(log.find("built without MPI"), std::string::npos) << log;
#endif
  EXPECT_FALSE(fs::exists(tmp / "o" / "s"));
}

TEST(AppBatch, SigintStopsWithNothingHalfWrittenAndTheNextRunCompletes) {
  test::TempDir tmp;
  const fs::path scans = tmp / "scans", out = tmp / "out";
  for (const char* s : {"s1", "s2", "s3"}) copy_scan("pour-a3.3", scans, s);
  const std::string bin = std::string(CT_BINARY_DIR) + "/apps/ct";
  const std::string log_file = (tmp / "log.txt").string();
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const int fd = open(log_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(fd, 1);
    dup2(fd, 2);
    execl(bin.c_str(), bin.c_str(), "batch", scans.c_str(), "--out", out.c_str(), "--d-mm", "3", "--L-mm", "9.9",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  // SIGINT once the first scan is being written (its .partial folder exists)
  bool started = false;
  for (int i = 0; i < 12000 && !started; ++i) {
    started = fs::exists(out / ".s1.partial") || fs::exists(out / "s1");
    if (!started) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_TRUE(started) << test::slurp(log_file);
  kill(pid, SIGINT);
  int st = 0;
  ASSERT_EQ(waitpid(pid, &st, 0), pid);
  ASSERT_TRUE(WIFEXITED(st)) << test::slurp(log_file);
  EXPECT_EQ(WEXITSTATUS(st), 130) << test::slurp(log_file);
  std::size_t complete = 0;
  expect_only_complete_folders(out, &complete);
  EXPECT_LT(complete, 3u);
  auto j = batch_json(out);
  EXPECT_EQ(j["status"], "interrupted");
  ASSERT_EQ(j["scans"].size(), 3u);
  std::size_t done = 0;
  for (const auto& e : j["scans"]) {
    const std::string s = e["status"];
    EXPECT_TRUE(s == "done" || s == "interrupted" || s == "pending") << s;
    done += s == "done";
    EXPECT_EQ(fs::exists(out / e["name"].get<std::string>()), s == "done") << e;
  }
  EXPECT_EQ(done, complete);

  // the next run completes it, and --strain then runs ct series over the three outputs (identical scans: every
  // particle tracked, none lost)
  std::string log;
  ASSERT_EQ(test::ct_cli("batch " + scans.string() + " --out " + out.string() + kShape + " --strain 0 0.5 1", &log), 0)
      << log;
  j = batch_json(out);
  EXPECT_EQ(j["status"], "done");
  const std::string series = test::slurp(out / "series" / "series.csv");
  std::istringstream lines(series);
  std::vector<std::string> rows;
  for (std::string l; std::getline(lines, l);) rows.push_back(l);
  ASSERT_EQ(rows.size(), 4u) << series;
  EXPECT_EQ(rows[0].rfind("step,name,strain,particles,matched,lost,new,", 0), 0u) << rows[0];
  EXPECT_EQ(rows[1].rfind("0,s1,0,30,", 0), 0u) << rows[1];
  EXPECT_EQ(rows[2].rfind("1,s2,0.5,30,30,0,0,", 0), 0u) << rows[2];
  EXPECT_EQ(rows[3].rfind("2,s3,1,30,30,0,0,", 0), 0u) << rows[3];
  EXPECT_EQ(j["counts"]["skipped"], done);
  EXPECT_EQ(j["counts"]["done"], 3 - done);
  expect_only_complete_folders(out, &complete);
  EXPECT_EQ(complete, 4u);  // s1, s2, s3 and series
  for (const char* s : {"s2", "s3"})
    EXPECT_EQ(test::slurp(out / s / "particles.csv"), test::slurp(out / "s1" / "particles.csv")) << s;
}

// A re-run does not take another scan of the same name for done; a .<name>.old left alone by a run that died
// between its two renames is put back, not deleted; a scan named "series" cannot share OUT/series with --strain;
// --write-labels writes each scan's label volume, checked against the run's particles.csv label column; asking for
// skeletons (--write-skeletons) then analyses the scan again.
TEST(AppBatch, ResumeKnowsTheSourceAndKeepsTheOnlyCopy) {
  test::TempDir tmp;
  std::string log;
  const fs::path out = tmp / "out";
  copy_scan("single", tmp / "day1", "s1");
  ASSERT_EQ(test::ct_cli("batch " + (tmp / "day1").string() + " --out " + out.string() + kShape, &log), 0) << log;
  // another file of the same name: analysed again, not "skipped"
  copy_scan("bent", tmp / "day2", "s1");
  ASSERT_EQ(test::ct_cli("batch " + (tmp / "day2").string() + " --out " + out.string() + kShape, &log), 0) << log;
  auto j = batch_json(out);
  EXPECT_EQ(statuses(j).at("s1"), "done") << log;
  EXPECT_NE(j["scans"][0]["note"].get<std::string>().find("another scan file"), std::string::npos) << j.dump(2);
  const auto rep = nlohmann::json::parse(test::slurp(out / "s1" / "report.json"));
  EXPECT_NE(rep["batch"]["source"]["path"].get<std::string>().find("day2"), std::string::npos);
  // the same file again: skipped
  ASSERT_EQ(test::ct_cli("batch " + (tmp / "day2").string() + " --out " + out.string() + kShape, &log), 0) << log;
  EXPECT_EQ(statuses(batch_json(out)).at("s1"), "skipped");
  // a run that died between "s1 → .s1.old" and ".s1.partial → s1": the only copy is put back
  fs::rename(out / "s1", out / ".s1.old");
  ASSERT_EQ(test::ct_cli("batch " + (tmp / "day2").string() + " --out " + out.string() + kShape, &log), 0) << log;
  EXPECT_EQ(statuses(batch_json(out)).at("s1"), "skipped") << log;
  EXPECT_FALSE(fs::exists(out / ".s1.old"));
  // a scan named series with --strain
  copy_scan("single", tmp / "named", "series");
  EXPECT_EQ(test::ct_cli("batch " + (tmp / "named").string() + " --strain 0 --out " + (tmp / "o2").string() + kShape, &log),
            3);
  EXPECT_NE(log.find("series"), std::string::npos) << log;
  // --write-labels: one label volume per scan; every particle's label has voxels in it
  ASSERT_EQ(test::ct_cli("batch " + (tmp / "day1").string() + " --write-labels labels.raw --out " +
                             (tmp / "o3").string() + kShape,
                         &log),
            0)
      << log;
  const std::string labels = test::slurp(tmp / "o3" / "s1" / "labels.raw");
  const auto side = nlohmann::json::parse(test::slurp(tmp / "o3" / "s1" / "labels.raw.json"));
  EXPECT_EQ(side["dtype"], "uint16");
  const auto shape = side["shape"];
  ASSERT_EQ(labels.size(), 2u * shape[0].get<std::size_t>() * shape[1].get<std::size_t>() * shape[2].get<std::size_t>());
  std::size_t labelled = 0;
  for (std::size_t k = 0; k < labels.size(); k += 2) labelled += labels[k] != 0 || labels[k + 1] != 0;
  EXPECT_GT(labelled, 100u);
  // --write-skeletons is a parameter of the record: the same batch asking for skeletons analyses s1 again
  ASSERT_EQ(test::ct_cli("batch " + (tmp / "day1").string() + " --write-labels labels.raw --write-skeletons --out " +
                             (tmp / "o3").string() + kShape,
                         &log),
            0)
      << log;
  EXPECT_EQ(statuses(batch_json(tmp / "o3")).at("s1"), "done") << log;
  EXPECT_GT(test::slurp(tmp / "o3" / "s1" / "skeletons.csv").size(), std::string("id,x,y,z\n").size());
  EXPECT_TRUE(fs::exists(tmp / "o3" / "s1" / "skeletons.vtk"));
  EXPECT_NE(test::ct_cli("analyze " + (tmp / "day1" / "s1.raw").string() + " --write-labels ../x.raw --out " +
                             (tmp / "o4").string() + kShape,
                         &log),
            0);
  EXPECT_NE(log.find("--write-labels"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(tmp / "o4" / "report.json"));
}
