#include "ct/report.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <cstdio>

#include <fmt/core.h>

namespace ct {

std::string version() { return CT_VERSION; }

double peak_rss_bytes() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_maxrss) * 1024.0;  // Linux reports kilobytes
}

namespace {
// The process's user + system CPU time so far, all threads (getrusage).
double process_cpu_s() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_utime.tv_sec + u.ru_stime.tv_sec) + 1e-6 * double(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}
}  // namespace

double current_rss_bytes() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (!f) return 0.0;
  long pages = 0, resident = 0;
  const int n = std::fscanf(f, "%ld %ld", &pages, &resident);
  std::fclose(f);
  return n == 2 ? double(resident) * double(sysconf(_SC_PAGESIZE)) : 0.0;
}

std::size_t RunReport::begin(const std::string& name) {
  StageRecord r;
  r.name = name;
  r.ran = true;
  stages_.push_back(std::move(r));
  started_.emplace_back(process_cpu_s(), read_counter_ ? read_counter_() : 0.0);
  if (hook_) hook_(stages_.back(), false);
  return stages_.size() - 1;
}

void RunReport::finish(std::size_t idx, std::chrono::steady_clock::time_point t0) {
  stages_[idx].wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  stages_[idx].cpu_s = process_cpu_s() - started_[idx].first;
  if (read_counter_) stages_[idx].read_bytes = read_counter_() - started_[idx].second;
  stages_[idx].peak_rss_bytes = peak_rss_bytes();
  if (hook_) hook_(stages_[idx], true);
}

void RunReport::skip(const std::string& name, const std::string& why) {
  StageRecord r;
  r.name = name;
  r.ran = false;
  r.note = why;
  stages_.push_back(std::move(r));
  started_.emplace_back(0.0, 0.0);
}

void RunReport::note(const std::string& name, const std::string& text) {
  for (auto it = stages_.rbegin(); it != stages_.rend(); ++it)
    if (it->name == name) {
      it->note = text;
      return;
    }
}

double RunReport::total_wall_s() const {
  double s = 0;
  for (const auto& r : stages_) s += r.wall_s;
  return s;
}

double RunReport::total_read_bytes() const {
  double s = 0;
  for (const auto& r : stages_) s += r.read_bytes;
  return s;
}

nlohmann::json RunReport::to_json() const {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& r : stages_)
    a.push_back({{"stage", r.name}, {"ran", r.ran}, {"note", r.note}, {"wall_s", r.wall_s},
                 {"cpu_s", r.cpu_s}, {"read_bytes", r.read_bytes}, {"peak_rss_bytes", r.peak_rss_bytes}});
  return {{"libct_version", version()},          {"stages", a},
          {"total_wall_s", total_wall_s()},      {"total_read_bytes", total_read_bytes()},
          {"peak_rss_bytes", peak_rss_bytes()}};
}

std::string RunReport::table() const {
  std::string s = fmt::format("{:<16} {:<8} {:>9} {:>8} {:>9} {:>11}  {}\n", "stage", "status", "wall [s]", "cpu [s]",
                              "read [MB]", "peak [MiB]", "note");
  for (const auto& r : stages_)
    s += r.ran ? fmt::format("{:<16} {:<8} {:>9.3f} {:>8.2f} {:>9.1f} {:>11.1f}  {}\n", r.name, "ran", r.wall_s, r.cpu_s,
                             r.read_bytes / 1e6, r.peak_rss_bytes / (1 << 20), r.note)
               : fmt::format("{:<16} {:<8} {:>9} {:>8} {:>9} {:>11}  {}\n", r.name, "skipped", "-", "-", "-", "-", r.note);
  return s;
}

}  // namespace ct
