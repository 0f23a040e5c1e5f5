// Each subcommand registers itself on the CLI11 app; its callback does the work by calling the library.
#pragma once
#include <CLI/CLI.hpp>

namespace ct::app {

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
