// ct series --out DIR SCAN_DIR...: the ct analyze outputs of one shear run, in strain order, tracked particle by
// particle and analysed across strain (ct/series.hpp): θ_i against the first scan, the rigid cluster per step and how
// much of it changes, ⟨Z⟩, ⟨Z⟩_C, ⟨Z⟩_O, the cluster's inertia ratios and the ⟨θ_i⟩(z) profiles.
#include <filesystem>
#include <fstream>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "ct/error.hpp"
#include "ct/plot.hpp"
#include "ct/report.hpp"
#include "ct/series.hpp"
#include "ct/slices.hpp"
#include "ct/tables.hpp"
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
  cmd->callback([a] {
    if (!a->strain.empty() && a->strain.size() != a->scans.size())
      throw ParameterError(fmt::format("--strain has {} values for {} scans", a->strain.size(), a->scans.size()));
    if (!(a->max_move_d > 0)) throw ParameterError(fmt::format("--max-move-d {} must be > 0", a->max_move_d));
    RunReport report;
    std::vector<SeriesScan> scans;
    double d_vox = 0, L_vox = 0;
    std::string shape_key;
    report.run("read", [&] {
      for (std::size_t k = 0; k < a->scans.size(); ++k) {
        const std::filesystem::path dir = a->scans[k];
        const std::filesystem::path rj = dir / "report.json";
        std::ifstream in(rj);
        if (!in) throw InputError(fmt::format("{}: cannot open (not a ct analyze output?)", rj.string()));
        nlohmann::json j;
        try {
          j = nlohmann::json::parse(in);
        } catch (const std::exception& e) {
          throw InputError(fmt::format("{}: not JSON ({})", rj.string(), e.what()));
        }
        const double d = j.at("parameters").at("d_mm"), L = j.at("parameters").at("L_mm");
        const double vox = j.at("input").at("voxel_mm_zyx").at(2);
        const std::string key = fmt::format("d = {} mm, L = {} mm, voxel {} mm, volume {}", d, L, vox,
                                            j.at("input").at("shape_zyx").dump());
        if (k == 0) {
          shape_key = key;
          d_vox = d / vox;
          L_vox = L / vox;
        } else if (key != shape_key) {
          throw InputError(fmt::format("{}: the scans differ ({} against the first scan's {})", dir.string(), key,
                                       shape_key));
        }
        SeriesScan s;
        s.name = dir.filename().empty() ? dir.parent_path().filename().string() : dir.filename().string();
        s.strain = a->strain.empty() ? double(k) : a->strain[k];
        s.particles = read_found_particles(dir / "particles.csv");
        if (std::filesystem::exists(dir / "contacts.csv")) s.contacts = read_found_contacts(dir / "contacts.csv");
        scans.push_back(std::move(s));
      }
      return 0;
    });
    report.note("read", fmt::format("{} scans, {}", scans.size(), shape_key));
    ScanAnalysesParams sp;
    sp.shear_plane_z_vox = a->shear_plane_z_vox;
    const Series s = report.run("series", [&] { return series_analysis(scans, a->max_move_d * d_vox, L_vox, sp); });
    std::size_t lost = 0, appeared = 0;
    for (const auto& st : s.steps) lost += st.lost, appeared += st.appeared;
    report.note("series", fmt::format("tracked within {:.3g} voxels: {} lost, {} new over {} steps",
                                      a->max_move_d * d_vox, lost, appeared, s.steps.size()));
    const std::filesystem::path out = a->out;
    make_output_dir(out);
    write_text_file(out / "series.csv", series_csv(scans, s));
    write_text_file(out / "tracks.csv", tracks_csv(scans, s));
    write_text_file(out / "profiles.csv", profiles_csv(scans, s));
    write_png(out / "series.png", series_plot(scans, s));
    write_png(out / "profiles.png", profiles_plot(scans, s));
    nlohmann::json j;
    j["scans"] = a->scans;
    j["max_move_vox"] = a->max_move_d * d_vox;
    j["report"] = report.to_json();
    write_text_file(out / "report.json", j.dump(2) + "\n");
    fmt::print("{}", report.table());
    fmt::print("{}", series_csv(scans, s));
  });
}

}  // namespace ct::app
