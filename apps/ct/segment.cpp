// ct segment VOLUME --out DIR: read → threshold → erode → label, streamed; writes components.csv and report.json.
#include <filesystem>

#include <fmt/core.h>

#include "commands.hpp"
#include "ct/io/reader.hpp"
#include "ct/outputs.hpp"
#include "ct/pipeline.hpp"
#include "ct/tables.hpp"
#include "options.hpp"

namespace ct::app {

void add_segment(CLI::App& app) {
  auto* cmd = app.add_subcommand("segment", "binarize (Otsu), erode and label a CT volume, slab by slab");
  struct Args {
    std::string volume, out;
    VolumeArgs vol;
    SegmentArgs seg;
    std::string labels_file;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("volume", a->volume, "volume file: .raw (+ .json sidecar), .tif/.tiff, TIFF folder, .h5, Nikon .vol")
      ->required();
  cmd->add_option("--out", a->out, "output folder (created)")->required();
  add_volume_options(*cmd, a->vol);
  add_segment_options(*cmd, a->seg);
  cmd->add_option("--write-labels", a->labels_file,
                  "also write the label volume (uint16 if ≤ 65535 components, else uint32) to this file in --out "
                  "(.h5, .tif or .raw)");
  on_run(cmd, [a] {
    const SegmentParams p = a->seg.params();
    p.validate();
    auto reader = io::open_volume(a->volume, a->vol.open_options());
    std::filesystem::path out = a->out;
    make_output_dir(out);
    RunReport report;
    Segmentation s = segment(*reader, p, report);
    write_text_file(out / "components.csv", components_csv(s.components));
    if (!a->labels_file.empty()) {
      report.run("write-labels", [&] { write_label_volume(out / a->labels_file, s.components); });
    }
    nlohmann::json j = segmentation_json(s, p);
    j["report"] = report.to_json();
    write_text_file(out / "report.json", j.dump(2) + "\n");
    fmt::print("{}", report.table());
    fmt::print("{} components → {}\n", s.components.n_components, (out / "components.csv").string());
  });
}

}  // namespace ct::app
