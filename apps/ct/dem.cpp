// ct dem: pour hexapods (or spheres) into a tube with the embedded DEM, as the experiment does, and write the
// settled packing as a scene (poses + contacts with forces) that `ct synth` renders. With --shear-mm > 0 the settled
// bed is then sheared in the shear cell (ct/dem/shear.hpp: the tube split at --shear-plane-mm, the top part driven
// along x, optional piston) and a scene is written at every --snapshot-mm displacement: shear_<k>.json.
#include <cmath>
#include <algorithm>
#include <cstdio>
#include <filesystem>

#include <fmt/core.h>

#include "commands.hpp"
#include "ct/dem/pour.hpp"
#include "ct/dem/shear.hpp"
#include "ct/report.hpp"
#include "ct/tables.hpp"
#include "options.hpp"

namespace ct::app {

namespace {

// Shears the settled bed in steps to each snapshot displacement (then to --shear-mm), writing shear_<k>.json (the
// scene at that displacement) per snapshot, all with one volume geometry; returns the report's "shear" entry.
template <class Args>
nlohmann::json run_shear(const Args& a, const dem::PourOptions& o, dem::System& sys, const std::filesystem::path& out) {
  if (!(a.shear_speed_mm_s > 0) || !(a.shear_plane_mm > 0) || !(a.piston_n >= 0))
    throw ParameterError(fmt::format("--shear-speed-mm-s {} and --shear-plane-mm {} must be > 0, --piston-n {} >= 0",
                                     a.shear_speed_mm_s, a.shear_plane_mm, a.piston_n));
  std::vector<double> stops;
  for (double s : a.snapshot_mm) {
    if (!(s > 0 && s <= a.shear_mm))
      throw ParameterError(fmt::format("--snapshot-mm {} must be in (0, --shear-mm = {}]", s, a.shear_mm));
    stops.push_back(s);
  }
  std::sort(stops.begin(), stops.end());
  const size_t n_snap = stops.size();
  if (stops.empty() || stops.back() < a.shear_mm) stops.push_back(a.shear_mm);
  dem::ShearOptions so;
  so.cell.radius_m = o.tube_radius_m;
  so.cell.bottom_height_m = 1e-3 * a.shear_plane_mm;
  so.speed_m_s = 1e-3 * a.shear_speed_mm_s;
  so.piston_force_n = a.piston_n;
  nlohmann::json j = {{"speed_mm_s", a.shear_speed_mm_s}, {"plane_mm", a.shear_plane_mm}, {"piston_n", a.piston_n}};
  nlohmann::json curve = nlohmann::json::array(), snaps = nlohmann::json::array();
  double done = 0, inertial = 0;
  bool quasi_static = true;
  // one volume geometry for every snapshot (a rendered series has one shape): the box around the tubes before the
  // shear, grown along +x by the top tube's whole travel
  synth::VolumeGeometry common = dem::to_scene(sys, a.voxel_mm, {}).volume;
  common.shape.nx += index_t(std::ceil(a.shear_mm / a.voxel_mm));
  for (size_t k = 0; k < stops.size(); ++k) {
    so.displacement_m = 1e-3 * (stops[k] - done);
    so.record_every_m = so.displacement_m / 10;
    const dem::ShearResult r = dem::shear(sys, so);
    if (r.nan_found || r.n_escaped > 0)
      throw ResourceError(fmt::format("the shear lost particles ({} escaped, NaN: {})", r.n_escaped, r.nan_found));
    for (size_t q = 0; q < r.displacement_m.size(); ++q)
      curve.push_back({1e3 * (done * 1e-3 + r.displacement_m[q]), r.shear_force_n[q]});
    inertial = std::max(inertial, r.inertial_number);
    quasi_static = quasi_static && r.quasi_static;
    done = stops[k];
    if (k < n_snap) {
      const std::string name = fmt::format("shear_{}.json", k);
      const auto cs = dem::contacts(sys);
      synth::Scene snap = dem::to_scene(sys, a.voxel_mm, cs);
      snap.volume = common;
      snap.meta["modulus_softening"] = a.softening;
      // what ct stress needs for the paper's regions: the plane, and how far and which way the top tube moved
      snap.meta["shear_plane_mm"] = a.shear_plane_mm;
      snap.meta["shear_displacement_mm"] = done;
      snap.meta["shear_direction_xy"] = nlohmann::json::array({1.0, 0.0});
      synth::write_scene(out / name, snap);
      snaps.push_back({{"displacement_mm", done}, {"file", name}, {"contacts", cs.size()},
                       {"shear_force_n", dem::top_tube_shear_force_n(cs)}});
    }
  }
  j["inertial_number"] = inertial;
  j["quasi_static"] = quasi_static;
  j["force_curve_mm_n"] = curve;
  j["snapshots"] = snaps;
  return j;
}

}  // namespace

void add_dem(CLI::App& app) {
  auto* cmd = app.add_subcommand("dem", "pour particles into a tube (DEM) and write the settled packing as a scene");
  struct Args {
    std::string out, shape = "hexapod";
    double d_mm = 3.0, L_mm = 30.0, tube_d_mm = 96.0, voxel_mm = 0.08, softening = 1.0, max_time_s = 30.0;
    int count = 250, per_release = 5;
    bool tube_frictionless = false;
    std::uint64_t seed = 1;
    double shear_mm = 0.0, shear_speed_mm_s = 0.1, shear_plane_mm = 85.0, piston_n = 0.0;
    std::vector<double> snapshot_mm;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--out", a->out, "output folder (created): scene.json, report.json")->required();
  cmd->add_option("--shape", a->shape, "hexapod or sphere")->check(CLI::IsMember({"hexapod", "sphere"}))
      ->capture_default_str();
  auto* d_opt = cmd->add_option("--d-mm", a->d_mm, "arm diameter, mm (sphere: diameter; default 9.5 for spheres)")
                    ->capture_default_str();
  cmd->add_option("--L-mm", a->L_mm, "hexapod tip-to-tip span, mm")->capture_default_str();
  cmd->add_option("--count", a->count, "particles to pour")->capture_default_str();
  auto* n_opt = cmd->add_option("--per-release", a->per_release,
                                "particles released every 0.12 s (default as the paper: 85 spheres, 115 hexapods "
                                "with α ≤ 5, 5 beyond)")
                    ->capture_default_str();
  cmd->add_flag("--tube-frictionless", a->tube_frictionless, "frictionless tube wall (Teflon-lined)");
  cmd->add_option("--tube-diameter-mm", a->tube_d_mm, "inner tube diameter, mm")->capture_default_str();
  cmd->add_option("--voxel-mm", a->voxel_mm, "voxel size of the scene's volume geometry, mm")->capture_default_str();
  cmd->add_option("--softening", a->softening,
                  "modulus softening s (E used = s·E; 1 = the real material; the run reports it)")
      ->capture_default_str();
  cmd->add_option("--max-time-s", a->max_time_s, "simulated time limit, s")->capture_default_str();
  cmd->add_option("--seed", a->seed, "random seed")->capture_default_str();
  cmd->add_option("--shear-mm", a->shear_mm, "after settling, shear the top tube by this much along x (0: no shear)")
      ->capture_default_str();
  cmd->add_option("--shear-speed-mm-s", a->shear_speed_mm_s, "top tube speed, mm/s (the paper: 0.1)")
      ->capture_default_str();
  cmd->add_option("--shear-plane-mm", a->shear_plane_mm, "height of the bottom tube (the shear plane), mm")
      ->capture_default_str();
  cmd->add_option("--piston-n", a->piston_n, "constant downward force of a piston on the bed while shearing, N")
      ->capture_default_str();
  cmd->add_option("--snapshot-mm", a->snapshot_mm, "shear displacements (mm) at which a scene is written");
  on_run(cmd, [a, d_opt, n_opt] {
    if (a->shape == "sphere" && d_opt->count() == 0) a->d_mm = 9.5;  // the paper's acrylic spheres
    if (n_opt->count() == 0) a->per_release = a->shape == "sphere" ? 85 : a->L_mm <= 5 * a->d_mm ? 115 : 5;
    if (!(a->softening > 0 && a->softening <= 1))
      throw ParameterError(fmt::format("--softening {} must be in (0, 1]", a->softening));
    if (a->count < 1) throw ParameterError(fmt::format("--count {} must be ≥ 1", a->count));
    if (a->per_release < 1) throw ParameterError(fmt::format("--per-release {} must be ≥ 1", a->per_release));
    if (!(a->tube_d_mm > 0)) throw ParameterError(fmt::format("--tube-diameter-mm {} must be > 0", a->tube_d_mm));
    if (!(a->voxel_mm > 0)) throw ParameterError(fmt::format("--voxel-mm {} must be > 0", a->voxel_mm));
    dem::PourOptions o;
    if (a->shape == "sphere") {
      o.shape = StarShape::sphere(a->d_mm);
      o.material = dem::Material::acrylic();
    } else {
      o.shape = StarShape::hexapod(a->d_mm, a->L_mm);
    }
    o.n_target = a->count;
    o.n_per_release = a->per_release;
    o.tube_radius_m = 0.5e-3 * a->tube_d_mm;
    o.tube_frictionless = a->tube_frictionless;
    o.time_step.modulus_softening = a->softening;
    o.max_time_s = a->max_time_s;
    o.seed = a->seed;
    const std::filesystem::path out = a->out;
    make_output_dir(out);
    RunReport report;
    dem::System sys;
    const dem::PourResult r = report.run("pour", [&] { return dem::pour(o, &sys); });
    report.note("pour", fmt::format("{} particles, {} steps of {:.3g} s ({} limited, {:.2f} T_R), settled: {}",
                                    r.n_inserted, r.steps, r.time_step.dt_s, r.time_step.limited_by,
                                    r.time_step.fraction_of_rayleigh, r.settled ? "yes" : "NO"));
    const dem::PackingFraction pf = dem::packing_fraction(sys, o.tube_radius_m);
    synth::Scene scene = dem::to_scene(sys, a->voxel_mm, dem::contacts(sys));
    scene.meta["modulus_softening"] = a->softening;  // the poses depend on it (bench/results/dem.md)
    synth::write_scene(out / "scene.json", scene);
    nlohmann::json shear_json;
    if (a->shear_mm > 0) shear_json = run_shear(*a, o, sys, out);
    nlohmann::json j;
    j["pour"] = {{"settled", r.settled},
                 {"time_s", r.time_s},
                 {"steps", r.steps},
                 {"dt_s", r.time_step.dt_s},
                 {"dt_fraction_of_rayleigh", r.time_step.fraction_of_rayleigh},
                 {"dt_fraction_of_collision", r.time_step.fraction_of_collision},
                 {"dt_limited_by", r.time_step.limited_by},
                 {"modulus_softening", r.time_step.modulus_softening},
                 {"particles", r.n_inserted},
                 {"escaped", r.n_escaped},
                 {"nan_found", r.nan_found},
                 {"max_overlap_over_d", r.max_overlap_m / (1e-3 * a->d_mm)},
                 {"particle_steps_per_cpu_s", r.cpu_time_s > 0 ? double(r.particle_steps) / r.cpu_time_s : 0.0},
                 {"packing_fraction_bulk", pf.bulk},
                 {"packing_fraction_to_top", pf.to_top},
                 {"bed_height_mm", 1e3 * pf.height_m},
                 {"contacts", scene.contacts.size()}};
    if (!shear_json.is_null()) j["shear"] = shear_json;
    j["report"] = report.to_json();
    write_text_file(out / "report.json", j.dump(2) + "\n");
    fmt::print("{}", report.table());
    fmt::print("packing fraction: bulk (z in [H/4, 3H/4]) {:.3f}, to the top (H = {:.1f} mm) {:.3f}; {} contacts\n",
               pf.bulk, 1e3 * pf.height_m, pf.to_top, scene.contacts.size());
    if (!shear_json.is_null())
      fmt::print("shear: largest inertial number {:.3g} — {}\n", shear_json["inertial_number"].get<double>(),
                 shear_json["quasi_static"].get<bool>() ? "quasi-static (≤ 1e-3)"
                                                        : "NOT quasi-static (> 1e-3): lower --shear-speed-mm-s");
    if (r.nan_found || r.n_escaped > 0)
      throw ResourceError(fmt::format("the pour lost particles ({} escaped, NaN: {}): lower --softening's stiffness "
                                      "or check the parameters",
                                      r.n_escaped, r.nan_found));
  });
}

}  // namespace ct::app
