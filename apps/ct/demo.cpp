// ct demo: the embedded default job. A random hexapod packing is rendered as a blurred, noisy 16-bit CT volume,
// then segmented (Otsu → erode → label) and each particle's core centroid is scored against the true centre.
#include <filesystem>

#include <fmt/core.h>

#include "commands.hpp"
#include "ct/io/memory_reader.hpp"
#include "ct/io/reader.hpp"
#include "ct/pipeline.hpp"
#include "ct/score.hpp"
#include "ct/synth/random_scene.hpp"
#include "ct/synth/render.hpp"
#include "ct/tables.hpp"
#include "options.hpp"

namespace ct::app {

void add_demo(CLI::App& app) {
  auto* cmd = app.add_subcommand("demo", "render an embedded synthetic hexapod scene, segment it, score it");
  struct Args {
    int count = 24;
    index_t n = 160;
    double voxel_mm = 0.3, d_mm = 3.0, L_mm = 9.9, blur_vox = 1.0, noise_fraction = 0.1;
    std::uint64_t seed = 1;
    std::string out;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--count", a->count, "hexapods")->capture_default_str();
  cmd->add_option("--size", a->n, "volume edge (voxels)")->capture_default_str();
  cmd->add_option("--voxel-mm", a->voxel_mm, "voxel size (mm)")->capture_default_str();
  cmd->add_option("--d-mm", a->d_mm, "arm diameter (mm)")->capture_default_str();
  cmd->add_option("--L-mm", a->L_mm, "tip-to-tip span (mm)")->capture_default_str();
  cmd->add_option("--blur-vox", a->blur_vox, "PSF σ (voxels)")->capture_default_str();
  cmd->add_option("--noise", a->noise_fraction, "Gaussian noise σ as a fraction of the contrast")->capture_default_str();
  cmd->add_option("--seed", a->seed, "random seed")->capture_default_str();
  cmd->add_option("--out", a->out, "also write scene.json, volume.raw (+ .json), components.csv, report.json here");
  cmd->callback([a] {
    RunReport report;
    synth::RandomPackingParams pp;
    pp.volume_shape = {a->n, a->n, a->n};
    pp.voxel_mm = a->voxel_mm;
    pp.shape = StarShape::hexapod(a->d_mm, a->L_mm);
    pp.count = a->count;
    pp.margin_mm = 2 * a->voxel_mm;
    pp.seed = a->seed;
    const synth::Scene scene = report.run("scene", [&] { return synth::random_packing(pp); });
    report.note("scene", fmt::format("{} hexapods d = {} mm, L = {} mm (α = {:.3g}), random, non-overlapping",
                                     a->count, a->d_mm, a->L_mm, a->L_mm / a->d_mm));
    synth::RenderParams rp;
    rp.blur_sigma_vox = a->blur_vox;
    rp.noise_sigma = a->noise_fraction * (rp.particle_level - rp.background_level);
    rp.seed = a->seed;
    const Volume<std::uint16_t> vol = report.run("render", [&] { return synth::render_slab(scene, rp, 0, a->n); });
    report.note("render", fmt::format("{}³ voxels of {} mm, blur σ = {} vox, noise σ = {}", a->n, a->voxel_mm,
                                      a->blur_vox, rp.noise_sigma));

    SegmentParams sp;
    sp.d_mm = a->d_mm;
    sp.L_mm = a->L_mm;
    io::MemoryReader reader(vol.view(), "demo scene");
    const Segmentation seg = segment(reader, sp, report);

    std::vector<Eigen::Vector3d> truth, found;
    for (const auto& p : scene.particles) truth.push_back(scene.volume.to_vox(p.centre_mm));
    for (index_t l = 1; l <= seg.components.n_components; ++l)
      found.push_back(seg.components.component(std::uint32_t(l)).centroid_vox());
    const CentreMatch m = match_centres(truth, found, 0.25 * a->L_mm / a->voxel_mm);

    fmt::print("{}", report.table());
    fmt::print("\nparticles      true {:>4}  found {:>4}  matched {:>4}  missed {:>3}  spurious {:>3}\n", truth.size(),
               found.size(), m.pairs.size(), m.missed.size(), m.spurious.size());
    fmt::print("core centroid − true centre [vox]: median {:.3f}  95th pct {:.3f}  max {:.3f}\n",
               m.error_stats.median, m.error_stats.p95, m.error_stats.max);
    fmt::print("total {:.2f} s, peak RSS {:.0f} MiB\n", report.total_wall_s(), peak_rss_bytes() / (1 << 20));

    if (!a->out.empty()) {
      const std::filesystem::path out = a->out;
      make_output_dir(out);
      synth::write_scene(out / "scene.json", scene);
      io::write_volume(out / "volume.raw", vol);
      write_text_file(out / "components.csv", components_csv(seg.components));
      nlohmann::json j = segmentation_json(seg, sp);
      j["report"] = report.to_json();
      j["score"] = {{"true", truth.size()},          {"found", found.size()},
                    {"matched", m.pairs.size()},     {"centre_error_median_vox", m.error_stats.median},
                    {"centre_error_p95_vox", m.error_stats.p95}, {"centre_error_max_vox", m.error_stats.max}};
      write_text_file(out / "report.json", j.dump(2) + "\n");
      fmt::print("written to {}\n", out.string());
    }
  });
}

}  // namespace ct::app
