// ct score SCENE.json DIR: a `ct analyze` output (DIR/particles.csv, DIR/contacts.csv when present) scored against
// the synthetic scene it was measured on — the numbers of the issues' targets (ct/score_analysis.hpp).
#include <filesystem>
#include <fstream>

#include <fmt/core.h>

#include "commands.hpp"
#include "ct/error.hpp"
#include "ct/score_analysis.hpp"
#include "ct/tables.hpp"

namespace ct::app {

void add_score(CLI::App& app) {
  auto* cmd = app.add_subcommand("score", "score a ct analyze output against the scene's ground truth");
  struct Args {
    std::string scene, dir, json;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("scene", a->scene, "the scene file (scene.json, ct-scene format)")->required();
  cmd->add_option("results", a->dir, "the ct analyze output folder (particles.csv, contacts.csv)")->required();
  cmd->add_option("--json", a->json, "also write the score here (JSON)");
  on_run(cmd, [a] {
    const std::filesystem::path dir = a->dir;
    if (!std::filesystem::exists(dir / "particles.csv"))
      throw InputError(fmt::format("{}: no particles.csv (not a ct analyze output?)", dir.string()));
    const synth::Scene scene = synth::read_scene(a->scene);
    const synth::Truth truth = synth::compute_truth(scene);
    const auto found = read_found_particles(dir / "particles.csv");
    std::optional<std::vector<FoundContact>> contacts;
    if (std::filesystem::exists(dir / "contacts.csv")) contacts = read_found_contacts(dir / "contacts.csv");
    // the floor's contacts are scored when the analysis found the floor (report.json's "floor")
    bool floor_measured = false;
    if (std::filesystem::exists(dir / "report.json")) {
      nlohmann::json r;
      try {
        r = nlohmann::json::parse(std::ifstream(dir / "report.json"));
      } catch (const nlohmann::json::exception& e) {
        throw InputError(fmt::format("{}: not JSON: {}", (dir / "report.json").string(), e.what()));
      }
      floor_measured = r.is_object() && r.contains("floor") && r["floor"].is_object();
    }
    const AnalysisScore s = score_analysis(scene, truth, found, contacts ? &*contacts : nullptr, floor_measured);
    fmt::print("{}", score_table(s));
    if (!a->json.empty()) write_text_file(a->json, score_json(s).dump(2) + "\n");
  });
}

}  // namespace ct::app
