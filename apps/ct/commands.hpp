// Each subcommand registers itself on the CLI11 app; its callback does the work by calling the library.
#pragma once
#include <CLI/CLI.hpp>

namespace ct::app {

// True when `ct --print-config ...` runs: the command's values are printed and its action is not run.
bool& print_config_only();
// ParameterError when ct was launched as several MPI processes for a command other than batch (each process would
// write the same files); mpi_share.cpp.
void refuse_parallel_launch(const std::string& command);
// Registers `run` as the command's action (not run under --print-config). The callback keeps `run` — and the
// command's argument struct it holds — alive as long as the command exists.
template <class F>
void on_run(CLI::App* cmd, F run) {
  cmd->callback([run = std::move(run), name = cmd->get_name()] {
    if (print_config_only()) return;
    refuse_parallel_launch(name);
    run();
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
