// ct demo: the embedded default job, the whole chain with no input — a small hexapod packing poured by the DEM into a
// tube, rendered as a blurred, noisy 16-bit CT volume, analysed (segmentation with the tube, poses, bends, contacts,
// analyses) and scored against the pour's ground truth; prints the run report and the errors against the issues'
// targets.
#include <filesystem>

#include <fmt/core.h>

#include "commands.hpp"
#include "ct/dem/pour.hpp"
#include "ct/error.hpp"
#include "ct/io/memory_reader.hpp"
#include "ct/io/reader.hpp"
#include "ct/outputs.hpp"
#include "ct/pipeline.hpp"
#include "ct/score_analysis.hpp"
#include "ct/synth/render.hpp"
#include "ct/tables.hpp"
#include "options.hpp"

namespace ct::app {

void add_demo(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "demo", "pour a small hexapod packing (DEM), render it as a CT scan, analyse it and score it against the truth");
  struct Args {
    int count = 20;
    double voxel_mm = 0.3, d_mm = 3.0, L_mm = 9.9, tube_d_mm = 30.0, blur_vox = 1.0, noise_fraction = 0.1;
    double softening = 0.01, max_time_s = 4.0;
    std::uint64_t seed = 3;
    std::string out;
    bool write_skeletons = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--count", a->count, "hexapods poured")->capture_default_str();
  cmd->add_option("--d-mm", a->d_mm, "arm diameter (mm)")->capture_default_str();
  cmd->add_option("--L-mm", a->L_mm, "tip-to-tip span (mm)")->capture_default_str();
  cmd->add_option("--tube-diameter-mm", a->tube_d_mm, "inner diameter of the tube (mm)")->capture_default_str();
  cmd->add_option("--voxel-mm", a->voxel_mm, "voxel size of the rendered scan (mm)")->capture_default_str();
  cmd->add_option("--blur-vox", a->blur_vox, "PSF σ (voxels)")->capture_default_str();
  cmd->add_option("--noise", a->noise_fraction, "Gaussian noise σ as a fraction of the contrast")->capture_default_str();
  cmd->add_option("--softening", a->softening, "DEM modulus softening (E × s; quick pours)")->capture_default_str();
  cmd->add_option("--max-time-s", a->max_time_s, "DEM simulated time limit (s)")->capture_default_str();
  cmd->add_option("--seed", a->seed, "random seed (pour and noise)")->capture_default_str();
  auto* out_opt = cmd->add_option(
      "--out", a->out,
      "also write scene.json, volume.raw (+ .json), the analysis tables, score.json and report.json here");
  cmd->add_flag("--write-skeletons", a->write_skeletons,
                "with --out: also skeletons.csv and skeletons.vtk (each hexapod's Lee skeleton, as ct analyze)")
      ->needs(out_opt);
  on_run(cmd, [a] {
    if (a->count < 1) throw ParameterError(fmt::format("--count {} must be ≥ 1", a->count));
    if (!(a->voxel_mm > 0)) throw ParameterError(fmt::format("--voxel-mm {} must be > 0", a->voxel_mm));
    if (!(a->d_mm > 0 && a->L_mm > a->d_mm))
      throw ParameterError(fmt::format("--d-mm {} and --L-mm {} must satisfy 0 < d < L", a->d_mm, a->L_mm));
    if (!(a->softening > 0 && a->softening <= 1))
      throw ParameterError(fmt::format("--softening {} must be in (0, 1]", a->softening));
    if (!(a->noise_fraction >= 0 && a->blur_vox >= 0))
      throw ParameterError("--noise and --blur-vox must be ≥ 0");
    RunReport report;
    dem::PourOptions po;
    po.shape = StarShape::hexapod(a->d_mm, a->L_mm);
    po.n_target = a->count;
    po.n_per_release = 5;
    po.tube_radius_m = 0.5e-3 * a->tube_d_mm;
    po.time_step.modulus_softening = a->softening;
    po.max_time_s = a->max_time_s;
    po.seed = a->seed;
    dem::System sys;
    const dem::PourResult pr = report.run("pour", [&] { return dem::pour(po, &sys); });
    if (pr.nan_found || pr.n_escaped > 0)
      throw ResourceError(fmt::format("the pour lost particles ({} escaped, NaN: {})", pr.n_escaped, pr.nan_found));
    const synth::Scene scene = dem::to_scene(sys, a->voxel_mm, dem::contacts(sys));
    report.note("pour", fmt::format("{} hexapods d = {} mm, L = {} mm (α = {:.3g}) in a {} mm tube, {} steps, "
                                    "settled: {}",
                                    pr.n_inserted, a->d_mm, a->L_mm, a->L_mm / a->d_mm, a->tube_d_mm, pr.steps,
                                    pr.settled ? "yes" : "no (time limit)"));
    synth::RenderParams rp;
    rp.blur_sigma_vox = a->blur_vox;
    rp.noise_sigma = a->noise_fraction * (rp.particle_level - rp.background_level);
    rp.seed = a->seed;
    const Volume<std::uint16_t> vol =
        report.run("render", [&] { return synth::render_slab(scene, rp, 0, scene.volume.shape.nz); });
    report.note("render", fmt::format("{} voxels of {} mm, blur σ = {} vox, noise σ = {:.0f} ({} of the contrast)",
                                      to_string(vol.shape()), a->voxel_mm, a->blur_vox, rp.noise_sigma,
                                      a->noise_fraction));
    const synth::Truth truth = synth::compute_truth(scene);

    AnalyzeParams p;
    p.segment.d_mm = a->d_mm;
    p.segment.L_mm = a->L_mm;
    p.skeletons = a->write_skeletons;
    p.skeleton.preserve_thin = true;  // as ct analyze
    p.validate();
    io::MemoryReader reader(vol.view(), "demo scan");
    const Analysis an = analyze(reader, p, report);
    const auto fc = found_contacts(an);
    const AnalysisScore s = report.run(
        "score", [&] { return score_analysis(scene, truth, found_particles(an), fc ? &*fc : nullptr,
                                                    an.segmentation.floor.has_value()); });

    fmt::print("{}", report.table());
    fmt::print("\nscore against the pour's ground truth (issue targets):\n{}", score_table(s));
    fmt::print("total {:.2f} s, peak RSS {:.0f} MiB\n", report.total_wall_s(), peak_rss_bytes() / (1 << 20));

    if (!a->out.empty()) {
      const std::filesystem::path out = a->out;
      make_output_dir(out);
      synth::write_scene(out / "scene.json", scene);
      io::write_volume(out / "volume.raw", vol);
      write_text_file(out / "score.json", score_json(s).dump(2) + "\n");
      write_scan_outputs(out, an, p, report, nlohmann::json{{"score", score_json(s)}});
      fmt::print("written to {}\n", out.string());
    }
  });
}

}  // namespace ct::app
