// ct synth: scene → 16-bit CT-like volume (streamed slab by slab) + ground truth.
//   ct synth SCENE.json --out DIR [imperfections]          a scene from the DEM (ct dem) or written by hand
//   ct synth --random N --out DIR [--d-mm --L-mm --size --voxel-mm --min-gap-mm]   a random non-overlapping packing
// Writes DIR/scene.json, DIR/volume.raw (+ .raw.json; or --volume-name with .tif / .h5), DIR/truth.json,
// DIR/particles.csv, DIR/contacts.csv, DIR/near_pairs.csv and DIR/report.json.
#include <cmath>
#include <filesystem>
#include <optional>

#include <fmt/core.h>

#include "commands.hpp"
#include "ct/io/reader.hpp"
#include "ct/report.hpp"
#include "ct/synth/random_scene.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/truth.hpp"
#include "ct/tables.hpp"
#include "options.hpp"

namespace ct::app {

void add_synth(CLI::App& app) {
  auto* cmd = app.add_subcommand("synth", "render a scene as a 16-bit CT volume and write its ground truth");
  struct Args {
    std::string scene, out, volume_name = "volume.raw";
    int random = -1;
    double d_mm = 3.0, L_mm = 9.9, voxel_mm = 0.3, min_gap_mm = 0.0, sphere_d_mm = 0.0;
    index_t size = 128, slab = 32;
    synth::RenderParams rp;
    double noise_fraction = 0.0;
    bool labels = false;
    double bend_modulus_pa = 0.0, bend_clamp_mm = -1.0;
    double floor_thickness_mm = 0.0;
    std::optional<double> wall_fraction;  // none: the renderer's wall level
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("scene", a->scene, "scene file (JSON, ct-scene format); omit with --random");
  cmd->add_option("--out", a->out, "output folder (created)")->required();
  cmd->add_option("--volume-name", a->volume_name, "volume file name in --out: .raw (+ .json), .tif or .h5")
      ->capture_default_str();
  auto* g = "Random scene";
  cmd->add_option("--random", a->random, "instead of a scene file: N random non-overlapping particles")->group(g);
  cmd->add_option("--d-mm", a->d_mm, "arm diameter (mm)")->capture_default_str()->group(g);
  cmd->add_option("--L-mm", a->L_mm, "tip-to-tip span (mm); = d-mm for spheres")->capture_default_str()->group(g);
  cmd->add_option("--size", a->size, "volume edge (voxels)")->capture_default_str()->group(g);
  cmd->add_option("--voxel-mm", a->voxel_mm, "voxel size (mm)")->capture_default_str()->group(g);
  cmd->add_option("--min-gap-mm", a->min_gap_mm, "surface clearance between particles (mm)")
      ->capture_default_str()
      ->group(g);
  auto* r = "Imperfections (0 = step skipped)";
  cmd->add_option("--subsamples", a->rp.coverage_subsamples, "partial-volume sub-voxels per axis")
      ->capture_default_str()
      ->group(r);
  cmd->add_option("--blur-vox", a->rp.blur_sigma_vox, "Gaussian PSF σ (voxels)")->capture_default_str()->group(r);
  cmd->add_option("--noise", a->noise_fraction, "Gaussian noise σ as a fraction of the particle contrast")
      ->capture_default_str()
      ->group(r);
  cmd->add_option("--photons", a->rp.photons_per_level, "Poisson noise: counts per grey level")
      ->capture_default_str()
      ->group(r);
  cmd->add_option("--cupping", a->rp.cupping_amplitude, "cupping amplitude (grey at the rim)")
      ->capture_default_str()
      ->group(r);
  cmd->add_option("--rings", a->rp.ring_amplitude, "ring artefact amplitude (grey)")->capture_default_str()->group(r);
  cmd->add_option("--seed", a->rp.seed, "noise seed (and random-scene seed)")->capture_default_str()->group(r);
  cmd->add_option("--slab", a->slab, "slices rendered per slab")->capture_default_str();
  cmd->add_flag("--labels", a->labels, "also write the true label volume (labels.h5)");
  cmd->add_option("--bend-modulus-pa", a->bend_modulus_pa,
                  "bend the arms by the scene's contact forces (Euler–Bernoulli cantilevers) with this Young's "
                  "modulus in Pa (0: the scene's bends as they are)")
      ->capture_default_str();
  cmd->add_option("--bend-clamp-mm", a->bend_clamp_mm,
                  "with --bend-modulus-pa: where each arm is clamped, from the centre (default d/2)")
      ->capture_default_str();
  cmd->add_option("--floor-thickness-mm", a->floor_thickness_mm,
                  "draw the scene's floor (or one at z = 0 mm) as a slab this thick below its top surface, the "
                  "volume grown downward to show it (0: the scene's floor as it is)")
      ->capture_default_str();
  cmd->add_option("--wall-fraction", a->wall_fraction,
                  "grey of the tube and floor as a fraction of the particle contrast above the background "
                  "(e.g. 0.4: a container less dense than the particles; default: the renderer's acrylic, 1.4)")
      ->group(r);
  on_run(cmd, [a] {
    RunReport report;
    synth::Scene scene;
    if (a->random >= 0) {
      if (!a->scene.empty()) throw ParameterError("give a scene file or --random, not both");
      synth::RandomPackingParams pp;
      pp.volume_shape = {a->size, a->size, a->size};
      pp.voxel_mm = a->voxel_mm;
      pp.shape = StarShape::from_d_L(a->d_mm, a->L_mm);
      pp.count = a->random;
      pp.min_gap_mm = a->min_gap_mm;
      pp.margin_mm = 2 * a->voxel_mm;
      pp.seed = a->rp.seed;
      scene = report.run("scene", [&] { return synth::random_packing(pp); });
    } else {
      if (a->scene.empty()) throw ParameterError("give a scene file, or --random N");
      scene = report.run("scene", [&] { return synth::read_scene(a->scene); });
    }
    if (a->bend_modulus_pa < 0 || !std::isfinite(a->bend_modulus_pa))
      throw ParameterError(fmt::format("--bend-modulus-pa {} must be ≥ 0", a->bend_modulus_pa));
    if (a->bend_modulus_pa > 0) {
      scene = report.run("bends", [&] { return synth::with_cantilever_bends(scene, a->bend_modulus_pa, a->bend_clamp_mm); });
      report.note("bends", fmt::format("arms bent by the {} contact forces, E = {:.3g} Pa", scene.contacts.size(),
                                       a->bend_modulus_pa));
    }
    if (a->floor_thickness_mm != 0) {
      if (!(a->floor_thickness_mm > 0) || !std::isfinite(a->floor_thickness_mm))
        throw ParameterError(fmt::format("--floor-thickness-mm {} must be ≥ 0", a->floor_thickness_mm));
      const index_t nz0 = scene.volume.shape.nz;
      scene = synth::with_floor_drawn(scene, a->floor_thickness_mm);
      report.note("scene", fmt::format("floor drawn: top z = {} mm, {} mm thick; {} slices added below", scene.floor->z_mm,
                                       a->floor_thickness_mm, scene.volume.shape.nz - nz0));
    }
    if (a->wall_fraction) {
      const double f = *a->wall_fraction;
      if (!(std::isfinite(f) && f >= 0)) throw ParameterError(fmt::format("--wall-fraction {} must be finite and ≥ 0", f));
      a->rp.wall_level = a->rp.background_level + f * (a->rp.particle_level - a->rp.background_level);
    }
    a->rp.noise_sigma = a->noise_fraction * (a->rp.particle_level - a->rp.background_level);
    synth::validate_render_params(a->rp);
    if (a->slab < 1) throw ParameterError(fmt::format("--slab {} must be ≥ 1", a->slab));
    const std::filesystem::path out = a->out;
    make_output_dir(out);
    const Shape shape = scene.volume.shape;
    report.run("render", [&] {
      auto w = io::open_writer(out / a->volume_name, shape, DType::u16, Spacing::isotropic(scene.volume.voxel_mm));
      synth::render_volume(scene, a->rp, a->slab, [&](const Volume<std::uint16_t>& s) { w->write(s); });
      w->commit();
    });
    report.note("render", fmt::format("{} voxels of {} mm → {}", to_string(shape), scene.volume.voxel_mm,
                                      a->volume_name));
    if (a->labels) {
      report.run("labels", [&] {
        io::write_volume(out / "labels.h5", synth::render_labels(scene, 0, shape.nz));
      });
    } else {
      report.skip("labels", "not asked (--labels)");
    }
    const synth::Truth truth = report.run("truth", [&] { return synth::compute_truth(scene); });
    synth::write_truth(out, truth);
    synth::write_scene(out / "scene.json", scene);
    index_t contacts = 0;
    for (const auto& c : truth.pairs) contacts += c.gap_mm <= 0;
    report.note("truth", fmt::format("{} particles, {} contacts, {} near pairs", truth.particles.size(), contacts,
                                     truth.pairs.size()));
    nlohmann::json j;
    j["render"] = {{"blur_sigma_vox", a->rp.blur_sigma_vox},   {"noise_sigma", a->rp.noise_sigma},
                   {"photons_per_level", a->rp.photons_per_level}, {"cupping_amplitude", a->rp.cupping_amplitude},
                   {"ring_amplitude", a->rp.ring_amplitude},   {"coverage_subsamples", a->rp.coverage_subsamples},
                   {"seed", a->rp.seed},
                   {"background_level", a->rp.background_level}, {"particle_level", a->rp.particle_level},
                   {"wall_level", a->rp.wall_level}};
    j["report"] = report.to_json();
    write_text_file(out / "report.json", j.dump(2) + "\n");
    fmt::print("{}", report.table());
  });
}

}  // namespace ct::app
