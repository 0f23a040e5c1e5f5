// ct batch SCANS... --out DIR: every scan analysed as ct analyze does it, each into DIR/<stem>/ (ct/batch.hpp):
// progress per stage, a failed scan recorded and the rest done, complete scans skipped on a re-run, Ctrl-C stopping
// at the next stage boundary with nothing half-written in a final folder. Under mpirun the scans are shared out
// between the processes (mpi_share.hpp) and rank 0 writes the one batch.json and runs the series.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <csignal>
#include <cstdio>
#include <filesystem>

#include <fmt/core.h>

#include "commands.hpp"
#include "ct/batch.hpp"
#include "ct/error.hpp"
#include "mpi_share.hpp"
#include "options.hpp"

namespace ct::app {

namespace {

std::atomic<bool> g_stop{false};
static_assert(std::atomic<bool>::is_always_lock_free, "the signal handler stores to g_stop");

extern "C" void on_stop_signal(int) { g_stop.store(true); }

// SIGINT / SIGTERM set the flag; the handler is reset by the first one, so a second Ctrl-C kills at once.
void install_stop_handler() {
  struct sigaction sa {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESETHAND;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

std::string progress_line(const BatchProgress& e) {
  std::string s = fmt::format("[{}/{}] {}", e.index + 1, e.count, e.name);
  using E = BatchProgress::Event;
  s += e.event == E::scan_finished ? "  " + e.status : e.event == E::scan_started ? std::string("  start") : "  " + e.stage;
  if (e.particles) s += fmt::format("  {} particles", *e.particles);
  s += fmt::format("  {:.1f} s", e.scan_elapsed_s);
  s += e.eta_s ? fmt::format("  ETA {:.0f} s", *e.eta_s) : std::string("  ETA ?");
  if (!e.error.empty()) s += ": " + e.error;
  return s;
}

// A process's error as it travels to rank 0: "!<exit code> rank <r>: <message>", the code as main() gives it.
std::string error_record(int rank, const std::exception& e) {
  const int code = dynamic_cast<const InputError*>(&e)       ? 2
                   : dynamic_cast<const ParameterError*>(&e) ? 3
                   : dynamic_cast<const ResourceError*>(&e)  ? 4
                                                             : 1;
  return fmt::format("!{} rank {}: {}", code, rank, e.what());
}

// On rank 0: prints the error records among `parts` and returns the first one's exit code (0: none).
int report_errors(const std::vector<std::string>& parts) {
  int code = 0;
  for (const std::string& t : parts)
    if (t.starts_with("!") && t.size() > 2) {
      fmt::print(stderr, "ct: {}\n", t.substr(3));
      if (code == 0) code = t[1] - '0';
    }
  return code;
}

// The processes' "ready" records (rank 0 has them all): 0 when every process is ready with the same scan list, else
// the exit code, after rank 0 said why. Every process returns the same (collective).
int agree(const MpiShare& mpi, const std::vector<std::string>& ready) {
  int code = 0;
  if (mpi.rank() == 0) {
    code = report_errors(ready);
    if (code == 0 && std::any_of(ready.begin(), ready.end(), [&](const std::string& r) { return r != ready[0]; })) {
      fmt::print(stderr, "ct: the batch's processes see different scan lists (a folder that differs between machines?): "
                         "nothing analysed\n");
      code = 2;
    }
  }
  return mpi.broadcast(code);
}

}  // namespace

void add_batch(CLI::App& app) {
  auto* cmd = app.add_subcommand("batch", "analyse many scans as ct analyze does, each into OUT/<scan name>/, "
                                          "resumable; a failed scan does not stop the others");
  struct Args {
    std::vector<std::string> scans;
    std::string out;
    bool force = false;
    std::vector<double> strain;
    double max_move_d = 0.5;
    AnalyzeArgs an;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("scans", a->scans,
                  "volume files or TIFF-slice folders; any other folder stands for the scans in it (natural order)")
      ->required();
  cmd->add_option("--out", a->out,
                  "output folder (created): one folder per scan with ct analyze's files, and batch.json")
      ->required();
  cmd->add_flag("--force", a->force, "analyse every scan again, complete ones too");
  cmd->add_option("--strain", a->strain,
                  "then run ct series over the outputs into OUT/series, with these strains (one per scan, in order)")
      ->group("Series");
  cmd->add_option("--max-move-d", a->max_move_d, "series: the tracking limit between consecutive scans (units of d)")
      ->capture_default_str()
      ->group("Series");
  add_analyze_options(*cmd, a->an);
  on_run(cmd, [a] {
    const MpiShare mpi;  // under mpirun: this process's share of the scans (ct/batch.hpp, BatchShare)
    const bool shared = mpi.ranks() > 1;
    // Everything before the work. Under mpirun the processes agree first (no error anywhere, the same scan list)
    // before any scan is touched: a process that cannot see a file stops them all instead of leaving them waiting,
    // and processes that expand different lists never write the same folder.
    AnalyzeParams p;
    std::vector<std::filesystem::path> scans;
    const std::filesystem::path out = a->out;
    std::string ready;
    try {
      p = a->an.params();
      const std::vector<std::filesystem::path> args(a->scans.begin(), a->scans.end());
      scans = expand_scans(args);
      if (!a->strain.empty() && a->strain.size() != scans.size())
        throw ParameterError(fmt::format("--strain has {} values for {} scans", a->strain.size(), scans.size()));
      if (!a->strain.empty())
        for (const auto& s : scans)
          if (scan_stem(s) == "series")
            throw ParameterError(fmt::format("{}: a scan named 'series' would share OUT/series with --strain's "
                                             "series analysis; rename it",
                                             s.string()));
      make_output_dir(out);
      std::string list;
      for (const auto& s : scans) list += s.string() + "\n";
      ready = "ok " + parameters_hash(nlohmann::json(list));
    } catch (const std::exception& e) {
      if (!shared) throw;
      ready = error_record(mpi.rank(), e);
    }
    if (const int code = agree(mpi, mpi.gather(ready))) {
      mpi.leaving_together();
      throw CLI::RuntimeError(code);
    }
    const bool tty = isatty(STDERR_FILENO) != 0 && !shared;  // the processes' lines interleave: plain lines
    const std::string who = shared ? fmt::format("rank {}/{} ", mpi.rank(), mpi.ranks()) : "";
    BatchOptions o;
    o.force = a->force;
    o.pictures = a->an.pictures;
    o.write_labels = a->an.write_labels;
    o.stop = &g_stop;
    o.extra = {{"scans_given", a->scans}, {"out", out.string()}, {"processes", mpi.ranks()}};
    o.share = {mpi.rank(), mpi.ranks()};
    o.progress = [tty, who](const BatchProgress& e) {
      using E = BatchProgress::Event;
      if (tty) {
        fmt::print(stderr, "\r\033[K{}{}", progress_line(e), e.event == E::scan_finished ? "\n" : "");
      } else if (e.event != E::stage_finished) {
        fmt::print(stderr, "{}{}\n", who, progress_line(e));
      }
      std::fflush(stderr);
    };
    install_stop_handler();
    // Every process reaches the gather, whatever happened to its share (a process stuck in a collective call would
    // hang the others): its error travels as the part's text.
    std::string part;
    try {
      part = batch_json(run_batch(scans, out, p, a->an.vol.open_options(), o), nlohmann::json()).dump();
    } catch (const std::exception& e) {
      if (!shared) throw;
      part = error_record(mpi.rank(), e);
    }
    signal(SIGINT, SIG_DFL);  // from here on Ctrl-C stops at once (the series writes its files atomically)
    signal(SIGTERM, SIG_DFL);
    const std::vector<std::string> parts = mpi.gather(part);
    int code = 0;
    std::exception_ptr failure;
    if (mpi.rank() == 0) {
      try {
        std::vector<BatchResult> results;
        if (const int failed = report_errors(parts)) {
          code = failed;
          throw CLI::RuntimeError(failed);
        }
        for (const std::string& t : parts) results.push_back(batch_result_from_json(nlohmann::json::parse(t)));
        BatchResult r = merge_batch_parts(results);
        if (g_stop.load()) r.interrupted = true;  // a signal after the last stage of the last scan
        if (shared) write_batch_json(out, r, batch_parameters_json(p, a->an.vol.open_options(), o), o.extra);
        fmt::print("{}", batch_table(r));
        fmt::print("→ {}\n", (out / "batch.json").string());
        if (!a->strain.empty() && r.status() == "done" && !r.interrupted) {
          std::vector<std::filesystem::path> dirs;
          for (const auto& e : r.scans) dirs.push_back(out / e.name);
          run_series(dirs, a->strain, a->max_move_d, a->an.shear_plane_z_vox, out / "series");
        } else if (!a->strain.empty()) {
          fmt::print("series not run: not every scan is complete\n");
        }
        code = r.interrupted ? 130 : r.count("failed") > 0 ? 2 : 0;
      } catch (const CLI::RuntimeError&) {  // a process's error, printed above: code already set
      } catch (...) {
        failure = std::current_exception();
        code = -1;
      }
    }
    code = mpi.broadcast(code);  // every process exits with rank 0's verdict
    mpi.leaving_together();
    if (failure) std::rethrow_exception(failure);
    if (code == -1) throw CLI::RuntimeError(1);  // rank 0 said why
    if (code != 0) throw CLI::RuntimeError(code);
  });
}

}  // namespace ct::app
