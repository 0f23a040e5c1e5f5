// ct series --out DIR SCAN_DIR...: the ct analyze outputs of one shear run, in strain order, tracked particle by
// particle and analysed across strain (ct/series.hpp): θ_i against the first scan, the rigid cluster per step and how
// much of it changes, ⟨Z⟩, ⟨Z⟩_C, ⟨Z⟩_O, the cluster's inertia ratios and the ⟨θ_i⟩(z) profiles.
#include <filesystem>

#include "commands.hpp"
#include "options.hpp"

namespace ct::app {

void add_series(CLI::App& app) {
  auto* cmd = app.add_subcommand("series", "track the particles of a strain series of ct analyze outputs and analyse "
                                           "the rigid cluster, contacts and bending across strain");
  struct Args {
    std::vector<std::string> scans;
    std::vector<double> strain;
    std::string out;
    double max_move_d = 0.5;
    std::optional<double> shear_plane_z_vox;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("scans", a->scans, "ct analyze output folders, in strain order")->required();
  cmd->add_option("--out", a->out, "output folder (created): series.csv, tracks.csv, profiles.csv, series.png, profiles.png, report.json")
      ->required();
  cmd->add_option("--strain", a->strain, "the strain of each scan (default 0, 1, 2, …)");
  cmd->add_option("--max-move-d", a->max_move_d,
                  "tracking: a particle moves less than this between consecutive scans (units of d)")
      ->capture_default_str();
  cmd->add_option("--shear-plane-z-vox", a->shear_plane_z_vox,
                  "height of the shear plane for the profiles (default: mid-height of the first scan's particles)");
  on_run(cmd, [a] {
    run_series(std::vector<std::filesystem::path>(a->scans.begin(), a->scans.end()), a->strain, a->max_move_d,
               a->shear_plane_z_vox, a->out);
  });
}

}  // namespace ct::app
