// ct slices VOLUME ANALYSIS_DIR: three orthogonal slice pictures (slice_xy.png, slice_xz.png, slice_yz.png) of a
// ct analyze output drawn over its volume — the fitted models, arm axes, ids and contacts (ct/slices.hpp).
#include <filesystem>
#include <fstream>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "ct/error.hpp"
#include "ct/slices.hpp"
#include "options.hpp"

namespace ct::app {

namespace {

namespace fs = std::filesystem;

const nlohmann::json& key(const nlohmann::json& j, const char* name, const fs::path& file) {
  if (!j.is_object() || !j.contains(name))
    throw InputError(fmt::format("{}: no key '{}' (not a ct analyze report?)", file.string(), name));
  return j[name];
}

double positive_number(const nlohmann::json& j, const std::string& what, const fs::path& file) {
  if (!j.is_number() || !(j.get<double>() > 0))
    throw InputError(fmt::format("{}: '{}' must be a number > 0, found {}", file.string(), what, j.dump()));
  return j.get<double>();
}

}  // namespace

void add_slices(CLI::App& app) {
  auto* cmd = app.add_subcommand("slices", "orthogonal slice pictures of a ct analyze output over its volume (PNG)");
  struct Args {
    std::string volume, dir, out;
    VolumeArgs vol;
    std::vector<double> at;
    double scale = 1.0;
    index_t slab = 16;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("volume", a->volume, "the volume ct analyze measured (.raw + .json, .tif, TIFF folder, .h5, .vol)")
      ->required();
  cmd->add_option("analysis", a->dir, "the ct analyze output folder (particles.csv, report.json, contacts.csv if any)")
      ->required();
  cmd->add_option("--out", a->out, "folder for slice_xy.png, slice_xz.png, slice_yz.png (default: the analysis folder)");
  cmd->add_option("--at", a->at, "the point X Y Z (voxels) the three planes pass through (default: the volume centre)")
      ->expected(3);
  cmd->add_option("--scale", a->scale, "pixels per voxel (nearest neighbour; 2–4 makes small volumes legible)")
      ->capture_default_str();
  cmd->add_option("--slab", a->slab, "slices per read")->capture_default_str();
  add_volume_options(*cmd, a->vol);
  on_run(cmd, [a] {
    if (!(a->scale > 0)) throw ParameterError(fmt::format("--scale {} must be > 0 (pixels per voxel)", a->scale));
    if (a->slab < 1) throw ParameterError(fmt::format("--slab {} must be ≥ 1", a->slab));
    const fs::path dir = a->dir, report = dir / "report.json", particles_csv = dir / "particles.csv",
                   contacts_csv = dir / "contacts.csv";
    for (const fs::path& f : {particles_csv, report})
      if (!fs::is_regular_file(f)) throw InputError(fmt::format("{}: missing (not a ct analyze output?)", f.string()));
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(std::ifstream(report));
    } catch (const nlohmann::json::exception& e) {
      throw InputError(fmt::format("{}: not JSON: {}", report.string(), e.what()));
    }
    const nlohmann::json& par = key(j, "parameters", report);
    const nlohmann::json& in = key(j, "input", report);
    const double d_mm = positive_number(key(par, "d_mm", report), "parameters.d_mm", report);
    const double L_mm = positive_number(key(par, "L_mm", report), "parameters.L_mm", report);
    const nlohmann::json& vz = key(in, "voxel_mm_zyx", report);
    if (!vz.is_array() || vz.size() != 3) throw InputError(fmt::format("{}: 'input.voxel_mm_zyx' is not 3 numbers", report.string()));
    SliceOptions o;
    o.voxel_mm = positive_number(vz[2], "input.voxel_mm_zyx", report);
    o.shape = StarShape::from_d_L(d_mm, L_mm);  // as ct analyze
    o.scale = a->scale;
    o.slab_slices = a->slab;
    if (!a->at.empty()) o.at_vox = Eigen::Vector3d(a->at[0], a->at[1], a->at[2]);
    auto reader = io::open_volume(a->volume, a->vol.open_options());
    const Shape& sh = reader->info().shape;
    if (in.contains("shape_zyx") && in["shape_zyx"] != nlohmann::json{sh.nz, sh.ny, sh.nx})
      throw InputError(fmt::format("{} is {} × {} × {} (z y x) but {} measured a volume of {} (z y x)", a->volume,
                                   sh.nz, sh.ny, sh.nx, report.string(), in["shape_zyx"].dump()));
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
