#include "ct/outputs.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include <fmt/core.h>

#include "ct/error.hpp"
#include "ct/io/hdf5_tables.hpp"
#include "ct/paraview.hpp"
#include "ct/score_analysis.hpp"
#include "ct/slices.hpp"
#include "ct/tables.hpp"

namespace ct {

nlohmann::json segment_parameters_json(const SegmentParams& s) {
  const auto opt = [](const auto& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); };
  const auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(fmt::format("{}", v)); };
  return {{"d_mm", num(s.d_mm)},
          {"L_mm", num(s.L_mm)},
          {"threshold_mode", std::string(threshold_mode_name(s.threshold_mode))},
          {"manual_threshold", s.manual_threshold},
          {"erosion_fraction", num(s.erosion_fraction)},
          {"erosion_radius_vox", opt(s.erosion_radius_vox)},
          {"tube", std::string(tube_mode_name(s.tube))},
          {"tube_margin_vox", num(s.tube_margin_vox)},
          {"floor", std::string(detect_mode_name(s.floor))},
          {"floor_margin_vox", num(s.floor_margin_vox)},
          {"floor_search_slices", s.floor_options.search_slices},
          {"floor_percentile", num(s.floor_options.percentile)},
          {"floor_disc_margin_vox", num(s.floor_options.disc_margin_vox)},
          {"floor_edge_window_vox", s.floor_options.edge_window_vox},
          {"floor_min_disc_voxels", s.floor_options.min_disc_voxels},
          {"connectivity", static_cast<int>(s.connectivity)},
          {"min_component_fraction", num(s.min_component_fraction)},
          {"min_component_voxels", opt(s.min_component_voxels)},
          {"slab_slices", s.slab_slices},
          {"min_cnr", num(s.min_cnr)},
          {"denoise_below_cnr", num(s.denoise_below_cnr)},
          {"denoise_sigma_vox", num(s.denoise_sigma_vox)}};
}

nlohmann::json segmentation_json(const Segmentation& s, const SegmentParams& p) {
  nlohmann::json j;
  j["input"] = {{"source", s.input.source},
                {"shape_zyx", {s.input.shape.nz, s.input.shape.ny, s.input.shape.nx}},
                {"dtype", std::string(dtype_name(s.input.dtype))},
                {"voxel_mm_zyx", {s.input.spacing.z_mm, s.input.spacing.y_mm, s.input.spacing.x_mm}},
                {"voxel_size_known", s.input.spacing_known}};
  j["parameters"] = segment_parameters_json(p);
  j["segmentation"] = {{"threshold", s.threshold},
                       {"slice_thresholds", s.slice_thresholds},
                       {"erosion_radius_mm", s.erosion_radius_mm},
                       {"foreground_voxels", s.foreground_voxels},
                       {"core_voxels", s.core_voxels},
                       {"min_component_voxels", s.min_component_voxels},
                       {"specks_removed", s.specks_removed},
                       {"speck_voxels", s.speck_voxels},
                       {"components", s.components.n_components},
                       {"denoised", s.denoised},
                       {"not_measured", s.not_measured.empty() ? nlohmann::json(nullptr) : nlohmann::json(s.not_measured)}};
  if (p.threshold_mode == ThresholdMode::manual) {
    j["noise"] = nullptr;  // not measured: no histogram pass
  } else {
    // a non-finite value (the CNR of noise-free data) as null, as everywhere in report.json; noise_free says so
    const NoiseEstimate& e = s.noise;
    auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
    j["noise"] = {{"air_level", num(e.air_level)},
                  {"air_sigma", num(e.air_sigma)},
                  {"noise_free", e.air_sigma == 0 && e.material()},
                  {"material", e.material()},
                  {"material_level", num(e.material_level)},
                  {"material_high_level", num(e.material_high_level)},
                  {"excess_fraction", num(e.excess_fraction)},
                  {"cnr", num(e.cnr)},
                  {"cnr_high", num(e.cnr_high)},
                  {"lag1_correlation", num(e.lag1_correlation)},
                  {"correlation_sigma_vox", num(e.correlation_sigma_vox)},
                  {"air_pairs", e.air_pairs}};
  }
  if (s.tube)
    j["tube"] = {{"axis_point_vox", {s.tube->axis_point_vox.x(), s.tube->axis_point_vox.y(), s.tube->axis_point_vox.z()}},
                 {"axis_dir", {s.tube->axis_dir.x(), s.tube->axis_dir.y(), s.tube->axis_dir.z()}},
                 {"inner_radius_vox", s.tube->inner_radius_vox},
                 {"outer_radius_vox", s.tube->outer_radius_vox},
                 {"inner_radius_mm", s.tube->inner_radius_mm},
                 {"outer_radius_mm", s.tube->outer_radius_mm},
                 {"rms_residual_vox", s.tube->rms_residual_vox},
                 {"edge_sigma_vox", s.tube->edge_sigma_vox},
                 {"ray_average", s.tube->ray_average},
                 {"radii_from", s.tube->edge_sigma_vox > 0 ? "wall profile" : "edge crossings"},
                 {"slices_used", s.tube->slices_used}};
  else
    j["tube"] = nullptr;
  if (s.floor)
    j["floor"] = {{"z_floor_vox", s.floor->z_vox},
                  {"bottom_slice", s.floor->bottom_slice},
                  {"top_slice", s.floor->top_slice},
                  {"floor_level", s.floor->floor_level},
                  {"background_level", s.floor->background_level},
                  {"disc_voxels", s.floor->disc_voxels}};
  else
    j["floor"] = nullptr;
  if (s.tube && s.tube->upper)
    j["tube"]["split"] = {{"z_vox", s.tube->split_z_vox},
                          {"upper_axis_point_vox", {s.tube->upper->axis_point_vox.x(), s.tube->upper->axis_point_vox.y(),
                                                    s.tube->upper->axis_point_vox.z()}},
                          {"upper_axis_dir", {s.tube->upper->axis_dir.x(), s.tube->upper->axis_dir.y(),
                                              s.tube->upper->axis_dir.z()}}};
  return j;
}

namespace {

template <class T>
void stream_labels(io::SlabWriter& w, const RunLabels& rl) {
  const Shape& s = rl.shape;
  for (index_t z = 0; z < s.nz; z += 16) {
    const index_t n = std::min<index_t>(16, s.nz - z);
    w.write(label_volume<T>(rl, Offset{z, 0, 0}, Shape{n, s.ny, s.nx}));
  }
}

}  // namespace

void write_label_volume(const std::filesystem::path& file, const RunLabels& labels) {
  const bool small = labels.n_components <= 65535;
  auto w = io::open_writer(file, labels.shape, small ? DType::u16 : DType::u32, labels.spacing);
  if (small)
    stream_labels<std::uint16_t>(*w, labels);
  else
    stream_labels<std::uint32_t>(*w, labels);
  w->commit();
}

nlohmann::json write_scan_outputs(const std::filesystem::path& dir, const Analysis& an, const AnalyzeParams& p,
                                  const RunReport& report, const nlohmann::json& extra, io::SlabReader* pictures_from,
                                  const std::string& write_labels) {
  const StarShape shape = StarShape::from_d_L(p.segment.d_mm, p.segment.L_mm);
  const bool skeletons = p.skeletons && !shape.is_sphere();
  // A folder written before with other options: the optional files this run does not write would be read as its
  // own (ct slices, ct series read contacts.csv): removed first.
  {
    std::vector<std::string> stale;
    if (!an.contacts) stale.insert(stale.end(), {"contacts.csv", "contacts.vtk"});
    if (!an.analyses) stale.insert(stale.end(), {"clusters.csv", "profile.csv"});
    if (!skeletons) stale.insert(stale.end(), {"skeletons.csv", "skeletons.vtk"});
    if (!pictures_from) stale.insert(stale.end(), {"slice_xy.png", "slice_xz.png", "slice_yz.png"});
    for (const std::string& f : stale) {
      std::error_code ec;
      std::filesystem::remove(dir / f, ec);
      if (ec) throw ResourceError(fmt::format("cannot remove the stale '{}': {}", (dir / f).string(), ec.message()));
    }
  }
  std::vector<io::NamedTable> tables;
  tables.push_back({"particles", particles_csv(an), {"flags"}});
  write_text_file(dir / "particles.csv", tables.back().csv);
  nlohmann::json j = segmentation_json(an.segmentation, p.segment);
  j["parameters"]["arm_points"] = std::string(arm_points_name(p.arm_points));
  j["parameters"]["bends"] = p.bends;
  j["parameters"]["split"] = p.split;
  j["parameters"]["polydisperse_erosion_fraction"] = p.polydisperse_erosion_fraction;
  j["parameters"]["sphere_passes"] = p.sphere_passes;
  j["parameters"]["missed_spheres"] = p.missed_spheres;
  j["parameters"]["reseed_multi_pieces"] = p.reseed_multi_pieces;
  j["parameters"]["fragmented_core_fraction"] = p.fragmented_core_fraction;
  j["fragmented_rerun"] = an.fragmented_rerun;
  j["fragmented_rerun_rejected"] = an.fragmented_rerun_rejected;
  j["polydisperse_rerun"] = an.polydisperse_rerun;
  j["polydisperse_rerun_rejected"] = an.polydisperse_rerun_rejected;
  j["parameters"]["psf_sigma_vox"] = p.match.psf_sigma_vox;
  j["parameters"]["skeletons"] = p.skeletons;
  if (!shape.is_sphere() && p.bends) {
    const FitRange fr = arm_fit_range(shape, p.arms);
    j["arm_fit_range_mm"] = {fr.from_mm, fr.to_mm};
    j["arm_fit_range_vox"] = {fr.from_mm / an.segmentation.input.spacing.x_mm,
                              fr.to_mm / an.segmentation.input.spacing.x_mm};
  }
  j["particles"] = an.particles.size();
  j["parameters"]["edge_width"] = p.edge_width;
  // the scan's edge width measured on the fitted particles (null when not asked for or not measured), against the
  // PSF σ the fits assumed (parameters.psf_sigma_vox)
  if (an.edge_width && an.edge_width->measured()) {
    auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
    const EdgeWidthFit& e = *an.edge_width;
    j["edge_width"] = {{"edge_sigma_vox", num(e.edge_sigma_vox)},
                       {"edge_sigma_sd_vox", num(e.edge_sigma_sd_vox)},
                       {"psf_sigma_vox", num(e.psf_sigma_vox)},
                       {"psf_sigma_sd_vox", num(e.psf_sigma_sd_vox)},
                       {"assumed_psf_sigma_vox", p.match.psf_sigma_vox},
                       {"assumed_edge_sigma_vox", edge_sigma_vox(p.match.psf_sigma_vox)},
                       {"median_shift_vox", num(e.median_shift_vox)},
                       {"particles", e.particles},
                       {"profiles", e.profiles},
                       {"samples", e.samples},
                       {"converged", e.converged}};
  } else {
    j["edge_width"] = nullptr;
  }
  write_text_file(dir / "particles.vtk", particles_vtk(an, shape, an.segmentation.input.spacing.x_mm));
  if (an.contacts) {
    const ContactResult& c = *an.contacts;
    tables.push_back({"contacts", contacts_csv(c.contacts, c.thresholds, c.primary), {"id_b", "holds_at"}});
    write_text_file(dir / "contacts.csv", tables.back().csv);
    write_text_file(dir / "contacts.vtk", contacts_vtk(an));
    nlohmann::json t = nlohmann::json::array();
    for (std::size_t i = 0; i < c.thresholds.size(); ++i)
      t.push_back({{"name", c.threshold_names[i]},
                   {"threshold", c.thresholds[i]},
                   {"contacts", c.sweep[i].contacts},
                   {"wall_contacts", c.sweep[i].wall_contacts},
                   {"floor_contacts", c.sweep[i].floor_contacts},
                   {"mean_z", c.sweep[i].mean_z},
                   {"mean_z_with_walls", c.sweep[i].mean_z_with_walls}});
    j["contacts"] = {{"candidates", c.contacts.size()},
                     {"bodies", c.bodies},
                     {"primary", c.threshold_names[c.primary]},
                     {"box_d", p.contact.local.box_d},
                     {"contrast_fraction", p.contact_fraction},
                     {"max_model_gap_vox", std::isfinite(p.contact.max_model_gap_vox)
                                               ? nlohmann::json(p.contact.max_model_gap_vox)
                                               : nlohmann::json("inf")},
                     {"model_gap_sigmas", std::isfinite(p.contact.model_gap_sigmas)
                                              ? nlohmann::json(p.contact.model_gap_sigmas)
                                              : nlohmann::json("inf")},
                     {"model_gap_bias_vox", p.contact.model_gap_bias_vox},
                     {"max_rule", c.range.rule},
                     {"thresholds", t}};
    auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
    // ⟨Z⟩ at the primary threshold with the range the undecidable pairs span (contact_number_range)
    auto zr = [&](const ContactNumberRange& r) {
      return nlohmann::json{{"mean_z", num(r.mean_z)},
                            {"mean_z_min", num(r.mean_z_min)},
                            {"mean_z_max", num(r.mean_z_max)},
                            {"mean_z_expected", num(r.mean_z_expected)},
                            {"undecidable", r.undecidable},
                            {"unknown_sd", r.unknown_sd}};
    };
    j["contacts"]["z_range"] = zr(c.z_range);
    j["contacts"]["z_range_with_walls"] = zr(c.z_range_with_walls);
    j["contacts"]["undecidable_sigmas"] = kUndecidableSigmas;
    j["contacts"]["pose_variance_factor"] = c.pose_variance_factor;
    j["contacts"]["surface_sd_vox"] = p.contact.surface_sd_vox;
    // the grey levels the verdicts stand on, and each container's contrast as a fraction of the particles'
    const ContrastLevels& lv = c.levels;
    j["contacts"]["levels"] = {{"background", num(lv.background)},
                               {"particle", num(lv.particle)},
                               {"wall", num(lv.wall)},
                               {"floor", num(lv.floor)},
                               {"wall_contrast_fraction", num(lv.fraction(lv.wall))},
                               {"floor_contrast_fraction", num(lv.fraction(lv.floor))},
                               {"wall_on_own_contrast", c.wall_on_own_contrast},
                               {"floor_on_own_contrast", c.floor_on_own_contrast}};
    // the contrast-to-noise ratio of the fits: the particles' fitted interior over the air, in the air's σ
    const double sigma = an.segmentation.noise.air_sigma;
    if (j["noise"].is_object()) j["noise"]["cnr_fitted"] = num(sigma > 0 ? (lv.particle - lv.background) / sigma : NAN);
  }
  if (an.analyses) {
    tables.push_back({"clusters", clusters_csv(scan_particles(an), *an.analyses)});
    write_text_file(dir / "clusters.csv", tables.back().csv);
    tables.push_back({"profile", profile_csv(*an.analyses)});
    write_text_file(dir / "profile.csv", tables.back().csv);
    j["analyses"] = scan_analyses_json(*an.analyses);
  }
  if (skeletons) {
    tables.push_back({"skeletons", skeletons_csv(an)});
    write_text_file(dir / "skeletons.csv", tables.back().csv);
    write_text_file(dir / "skeletons.vtk", skeletons_vtk(an));
    std::size_t voxels = 0, with = 0;
    for (const ParticleResult& r : an.particles) voxels += r.skeleton_vox.size(), with += !r.skeleton_vox.empty();
    j["skeletons"] = {{"voxels", voxels}, {"particles", with}};
  }
  if (!write_labels.empty()) {
    write_label_volume(dir / write_labels, an.segmentation.components);
    j["labels"] = {{"file", write_labels}, {"components", an.segmentation.components.n_components}};
  }
  if (pictures_from) {
    SliceOptions so;
    so.shape = shape;
    so.voxel_mm = an.segmentation.input.spacing.x_mm;
    const std::vector<FoundParticle> fp = found_particles(an);
    const std::vector<FoundContact> fc = found_contacts(an).value_or(std::vector<FoundContact>{});
    std::vector<std::string> files;
    for (const auto& f : write_slices(dir, make_slices(*pictures_from, fp, fc, so))) files.push_back(f.filename().string());
    j["pictures"] = files;
  }
  j["report"] = report.to_json();
  for (const auto& [k, v] : extra.items()) j[k] = v;
  const std::string report_text = j.dump(2) + "\n";
  const std::pair<std::string, std::string> attrs[] = {{"report_json", report_text}};
  io::write_tables_hdf5(dir / "results.h5", tables, attrs);
  write_text_file(dir / "report.json", report_text);
  return j;
}

}  // namespace ct
