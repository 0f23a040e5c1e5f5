// ct stress SCENE.json... --out DIR: the stress tables of DEM scenes (ct dem's scene.json or its shear snapshots
// shear_<k>.json, which carry every contact with its force): per particle, per region (the paper's window 4L and
// four semicircular regions, and the whole packing) and the φ distribution with its decomposition
// (ct/stress_tables.hpp). Every scene is read and analysed before anything is written.
#include <filesystem>
#include <map>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "ct/error.hpp"
#include "ct/report.hpp"
#include "ct/stress_tables.hpp"
#include "ct/tables.hpp"
#include "options.hpp"

namespace ct::app {

void add_stress(CLI::App& app) {
  auto* cmd = app.add_subcommand("stress", "stress tensors, p, q and the φ decomposition of DEM scenes with contact "
                                           "forces (ct dem's scene.json, shear_<k>.json)");
  struct Args {
    std::vector<std::string> scenes;
    std::string out;
    std::optional<double> shear_plane_mm, L_mm;
    bool no_walls = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("scenes", a->scenes, "scene files with contact forces (several: one folder per scene stem)")
      ->required();
  cmd->add_option("--out", a->out,
                  "output folder (created): stress_particles.csv, stress_regions.csv, stress_phi.csv, report.json; "
                  "several scenes: <stem>/ for each and series_stress.csv")
      ->required();
  cmd->add_option("--shear-plane-mm", a->shear_plane_mm,
                  "height z0 of the shear plane, mm (default: the scene's meta.shear_plane_mm, which ct dem writes "
                  "into its shear snapshots)");
  cmd->add_option("--L-mm", a->L_mm, "particle span L for the regions (window 4L, regions of height L), mm "
                                     "(default: the scene's shape)");
  cmd->add_flag("--no-walls", a->no_walls, "leave the wall, floor and piston forces out of σ, φ and Θ_i");
  on_run(cmd, [a] {
    if (a->L_mm && !(*a->L_mm > 0)) throw ParameterError(fmt::format("--L-mm {} must be > 0", *a->L_mm));
    SceneStressParams p;
    p.shear_plane_mm = a->shear_plane_mm;
    p.L_mm = a->L_mm;
    p.walls = !a->no_walls;
    RunReport report;
    std::vector<SceneStress> results;
    std::map<std::string, std::string> stems;  // stem → file, so two scenes never share a folder
    report.run("stress", [&] {
      for (const std::string& file : a->scenes) {
        const std::string stem = std::filesystem::path(file).stem().string();
        if (a->scenes.size() > 1 && !stems.emplace(stem, file).second)
          throw InputError(fmt::format("{} and {} have the same stem '{}' (one output folder per stem)", stems[stem],
                                       file, stem));
        results.push_back(scene_stress(read_scene_with_forces(file), p, file));  // messages name the file
        results.back().name = stem;                                              // the folder: the stem
      }
      return 0;
    });
    const std::filesystem::path out = a->out;
    make_output_dir(out);
    nlohmann::json scenes = nlohmann::json::array();
    for (std::size_t k = 0; k < results.size(); ++k) {
      const SceneStress& s = results[k];
      const std::filesystem::path dir = results.size() > 1 ? out / s.name : out;
      if (results.size() > 1) make_output_dir(dir);
      write_text_file(dir / "stress_particles.csv", stress_particles_csv(s));
      write_text_file(dir / "stress_regions.csv", stress_regions_csv(s));
      write_text_file(dir / "stress_phi.csv", stress_phi_csv(s));
      nlohmann::json j = stress_summary_json(s);
      j["file"] = a->scenes[k];
      scenes.push_back(j);
    }
    if (results.size() > 1) write_text_file(out / "series_stress.csv", stress_series_csv(results));
    nlohmann::json j;
    j["parameters"] = {
        {"shear_plane_mm", a->shear_plane_mm ? nlohmann::json(*a->shear_plane_mm) : nlohmann::json("from scene meta")},
        {"L_mm", a->L_mm ? nlohmann::json(*a->L_mm) : nlohmann::json("from the scene's shape")},
        {"walls_in_sigma", !a->no_walls},
        {"units", "sigma, p, q in Pa (compression < 0, sigma1 <= sigma2 <= sigma3: sigma1 the most compressive); "
                  "volumes m^3; positions mm; phi degrees; theta dimensionless"},
        {"phi_bin_deg", 90.0 / kPhiBins}};
    j["scenes"] = scenes;
    j["report"] = report.to_json();
    write_text_file(out / "report.json", j.dump(2) + "\n");
    fmt::print("{}", report.table());
    fmt::print("{}", stress_series_csv(results));
  });
}

}  // namespace ct::app
