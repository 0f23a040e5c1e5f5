// ct slices VOLUME ANALYSIS_DIR: three orthogonal slice pictures (slice_xy.png, slice_xz.png, slice_yz.png) of a
// ct analyze output drawn over its volume — the fitted models, arm axes, ids and contacts (ct/slices.hpp).
#include <filesystem>

#include <fmt/core.h>

#include "commands.hpp"
#include "ct/error.hpp"
#include "ct/series.hpp"
#include "ct/slices.hpp"
#include "options.hpp"

namespace ct::app {

namespace fs = std::filesystem;

void add_slices(CLI::App& app) {
  auto* cmd = app.add_subcommand("slices", "orthogonal slice pictures of a ct analyze output over its volume (PNG)");
  struct Args {
    std::string volume, dir, out;
    VolumeArgs vol;
    std::vector<double> at;
    double scale = 0.0;  // 0: automatic (≥ 800 pixels on the longest side)
    index_t slab = 16;
    bool no_legend = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("volume", a->volume, "the volume ct analyze measured (.raw + .json, .tif, TIFF folder, .h5, .vol)")
      ->required();
  cmd->add_option("analysis", a->dir, "the ct analyze output folder (particles.csv, report.json, contacts.csv if any)")
      ->required();
  cmd->add_option("--out", a->out, "folder for slice_xy.png, slice_xz.png, slice_yz.png (default: the analysis folder)");
  cmd->add_option("--at", a->at, "the point X Y Z (voxels) the three planes pass through (default: the volume centre)")
      ->expected(3);
  auto* scale_opt = cmd->add_option("--scale", a->scale,
                  "pixels per voxel (nearest neighbour; default: the smallest whole number giving the longest side "
                  "≥ 800 pixels)");
  cmd->add_flag("--no-legend", a->no_legend, "no scale bar and colour strip below the pictures");
  cmd->add_option("--slab", a->slab, "slices per read")->capture_default_str();
  add_volume_options(*cmd, a->vol);
  on_run(cmd, [a, scale_opt] {
    if (scale_opt->count() > 0 && !(a->scale > 0))
      throw ParameterError(fmt::format("--scale {} must be > 0 (pixels per voxel)", a->scale));
    if (a->slab < 1) throw ParameterError(fmt::format("--slab {} must be ≥ 1", a->slab));
    const fs::path dir = a->dir, report = dir / "report.json", particles_csv = dir / "particles.csv",
                   contacts_csv = dir / "contacts.csv";
    if (!fs::is_regular_file(particles_csv))
      throw InputError(fmt::format("{}: missing (not a ct analyze output?)", particles_csv.string()));
    const AnalysisGeometry g = read_analysis_geometry(report);
    SliceOptions o;
    o.voxel_mm = g.voxel_mm_zyx[2];
    o.shape = StarShape::from_d_L(g.d_mm, g.L_mm);  // as ct analyze
    o.scale = a->scale;
    o.legend = !a->no_legend;
    o.slab_slices = a->slab;
    if (!a->at.empty()) o.at_vox = Eigen::Vector3d(a->at[0], a->at[1], a->at[2]);
    auto reader = io::open_volume(a->volume, a->vol.open_options());
    const Shape& sh = reader->info().shape;
    if (!(sh == g.shape))
      throw InputError(fmt::format("{} is {} × {} × {} (z y x) but {} measured a volume of {} × {} × {}", a->volume,
                                   sh.nz, sh.ny, sh.nx, report.string(), g.shape.nz, g.shape.ny, g.shape.nx));
    o.validate(reader->info());  // a point outside the volume before anything is read or written
    const auto particles = read_found_particles(particles_csv);
    std::vector<FoundContact> contacts;
    if (fs::exists(contacts_csv)) contacts = read_found_contacts(contacts_csv);
    const auto pictures = make_slices(*reader, particles, contacts, o);
    const fs::path out = a->out.empty() ? dir : fs::path(a->out);
    make_output_dir(out);
    for (const fs::path& f : write_slices(out, pictures)) fmt::print("{}\n", f.string());
  });
}

}  // namespace ct::app
