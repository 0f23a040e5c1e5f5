// The run report: which stages ran or were skipped (and why), each with its wall time and the process's peak
// resident memory after it. The pipeline fills one; `ct` prints it and writes it as report.json.
#pragma once
#include <chrono>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace ct {

// libct's version ("0.1.0"), as recorded in reports.
std::string version();

// Peak resident set size of this process so far, in bytes (getrusage).
double peak_rss_bytes();
// Current resident set size, in bytes (/proc/self/statm; 0 where unavailable).
double current_rss_bytes();

struct StageRecord {
  std::string name;
  bool ran = false;
  std::string note;            // why it was skipped, or what it did ("t = 19997", "253 components")
  double wall_s = 0.0;
  double cpu_s = 0.0;           // the process's user + system CPU time over the stage (all threads)
  double read_bytes = 0.0;      // bytes the scan's reader delivered during the stage (0 without a read counter)
  double peak_rss_bytes = 0.0;  // process peak after the stage
};

class RunReport {
 public:
  // Times `f()` as stage `name` (steady clock) and records it; returns what f returns. The record is appended before
  // f runs: when f throws, the exception passes through and the record stays with ran = true, wall_s = 0,
  // peak_rss_bytes = 0 (and the hook's finished call is not made).
  template <class F>
  auto run(const std::string& name, F&& f) {
    const std::size_t idx = begin(name);  // recorded first, so f may attach a note()
    const auto t0 = std::chrono::steady_clock::now();
    if constexpr (std::is_void_v<decltype(f())>) {
      f();
      finish(idx, t0);
    } else {
      auto r = f();
      finish(idx, t0);
      return r;
    }
  }
  // Optional progress hook: called as each run() stage starts (finished = false) and ends (finished = true, with
  // its wall time and the note its f attached). It may throw to stop the work at that stage boundary: the
  // exception leaves run(). Unset (the default): nothing is called.
  using StageHook = std::function<void(const StageRecord& stage, bool finished)>;
  void set_stage_hook(StageHook hook) { hook_ = std::move(hook); }
  // Optional: the running total of bytes the scan's reader has delivered (io::SlabReader::bytes_read); each stage
  // then records what it read. Unset: read_bytes stays 0.
  using ReadCounter = std::function<double()>;
  void set_read_counter(ReadCounter counter) { read_counter_ = std::move(counter); }
  void skip(const std::string& name, const std::string& why);  // records a stage not run (the hook is not called)
  // Attaches (replaces) the note of the last record of that name; nothing when there is none.
  void note(const std::string& name, const std::string& text);
  const std::vector<StageRecord>& stages() const { return stages_; }
  double total_wall_s() const;  // Σ wall_s of the records
  double total_read_bytes() const;  // Σ read_bytes of the records
  // {"libct_version", "stages": [{"stage", "ran", "note", "wall_s", "cpu_s", "read_bytes", "peak_rss_bytes"}...],
  //  "total_wall_s", "total_read_bytes", "peak_rss_bytes" (the process's, now)}
  nlohmann::json to_json() const;
  std::string table() const;  // a plain text table for the terminal

 private:
  std::size_t begin(const std::string& name);
  void finish(std::size_t idx, std::chrono::steady_clock::time_point t0);
  std::vector<StageRecord> stages_;
  std::vector<std::pair<double, double>> started_;  // per record: CPU seconds and bytes read when it began
  StageHook hook_;
  ReadCounter read_counter_;
};

}  // namespace ct
