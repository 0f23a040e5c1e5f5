// Each subcommand registers itself on the CLI11 app; its callback does the work by calling the library.
#pragma once
#include <CLI/CLI.hpp>

namespace ct::app {

// True when `ct --print-config ...` runs: the command's values are printed and its action is not run.
bool& print_config_only();
// Registers `run` as the command's action (not run under --print-config). The callback keeps `run` — and the
// command's argument struct it holds — alive as long as the command exists.
template <class F>
void on_run(CLI::App* cmd, F run) {
  cmd->callback([run = std::move(run)] {
    if (!print_config_only()) run();
  });
}

void add_segment(CLI::App& app);
void add_demo(CLI::App& app);
void add_synth(CLI::App& app);
void add_dem(CLI::App& app);
void add_analyze(CLI::App& app);
void add_score(CLI::App& app);
void add_series(CLI::App& app);
void add_slices(CLI::App& app);
void add_stress(CLI::App& app);
void add_batch(CLI::App& app);

}  // namespace ct::app
