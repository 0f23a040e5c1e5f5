// ct analyze VOLUME --out DIR: the per-particle measurement — segmentation (with the tube), candidates, pose by
// template matching, arm fits and bend angles, contacts, analyses — written as ct/outputs.hpp's files.
#include <filesystem>

#include <fmt/core.h>

#include "commands.hpp"
#include "ct/io/reader.hpp"
#include "ct/outputs.hpp"
#include "ct/pipeline.hpp"
#include "options.hpp"

namespace ct::app {

void add_analyze(CLI::App& app) {
  auto* cmd = app.add_subcommand("analyze", "measure every particle of a CT volume: centre, orientation, bend angles");
  struct Args {
    std::string volume, out;
    AnalyzeArgs an;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("volume", a->volume, "volume file: .raw (+ .json sidecar), .tif/.tiff, TIFF folder, .h5, Nikon .vol")
      ->required();
  cmd->add_option("--out", a->out,
                  "output folder (created): particles.csv, contacts.csv, clusters.csv, profile.csv, results.h5, "
                  "report.json, particles.vtk, contacts.vtk (and slice_*.png with --pictures, skeletons.csv and "
                  "skeletons.vtk with --write-skeletons)")
      ->required();
  add_analyze_options(*cmd, a->an);
  on_run(cmd, [a] {
    const AnalyzeParams p = a->an.params();
    auto reader = io::open_volume(a->volume, a->an.vol.open_options());
    const std::filesystem::path out = a->out;
    make_output_dir(out);
    RunReport report;
    const Analysis an = analyze(*reader, p, report);
    write_scan_outputs(out, an, p, report, nlohmann::json::object(), a->an.pictures ? reader.get() : nullptr,
                       a->an.write_labels);
    fmt::print("{}", report.table());
    fmt::print("{} particles → {}\n", an.particles.size(), (out / "particles.csv").string());
  });
}

}  // namespace ct::app
