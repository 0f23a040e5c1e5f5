#include "options.hpp"

#include <unistd.h>

#include <fmt/core.h>

namespace ct::app {

void add_volume_options(CLI::App& cmd, VolumeArgs& a) {
  cmd.add_option("--shape", a.shape, "headerless raw: nz ny nx")->expected(3)->group("Input");
  cmd.add_option("--dtype", a.dtype, "headerless raw: uint8, uint16, uint32 or float32")->group("Input");
  cmd.add_option("--byte-order", a.byte_order, "headerless raw: little or big")
      ->check(CLI::IsMember({"little", "big"}))
      ->group("Input");
  cmd.add_option("--header-bytes", a.header_bytes, "headerless raw: bytes to skip")->group("Input");
  cmd.add_option("--dataset", a.dataset, "HDF5 dataset")->group("Input");
  cmd.add_option("--voxel-mm", a.voxel_mm, "voxel size in mm: one value, or three (z y x); overrides the file")
      ->expected(1, 3)
      ->group("Input");
}

io::OpenOptions VolumeArgs::open_options() const {
  io::OpenOptions o;
  if (!shape.empty()) o.shape = Shape{shape[0], shape[1], shape[2]};
  if (!dtype.empty()) o.dtype = parse_dtype(dtype);
  o.byte_order = byte_order == "big" ? io::ByteOrder::big : io::ByteOrder::little;
  o.header_bytes = header_bytes;
  o.dataset = dataset;
  if (!voxel_mm.empty()) {
    if (voxel_mm.size() == 2) throw ParameterError("--voxel-mm takes one value or three (z y x), not two");
    for (double v : voxel_mm)
      if (!(std::isfinite(v) && v > 0)) throw ParameterError(fmt::format("--voxel-mm {} must be > 0", v));
    o.spacing = voxel_mm.size() == 1 ? Spacing::isotropic(voxel_mm[0]) : Spacing{voxel_mm[0], voxel_mm[1], voxel_mm[2]};
  }
  return o;
}

void add_segment_options(CLI::App& cmd, SegmentArgs& a) {
  cmd.add_option("--d-mm", a.d_mm, "arm diameter d (mm)")->capture_default_str()->group("Particles");
  cmd.add_option("--L-mm", a.L_mm, "tip-to-tip span L (mm); L = d for spheres")->capture_default_str()->group("Particles");
  cmd.add_option("--threshold", a.threshold, "otsu, otsu-per-slice or manual")
      ->check(CLI::IsMember({"otsu", "otsu-per-slice", "manual"}))
      ->capture_default_str()
      ->group("Segmentation");
  cmd.add_option("--t", a.manual_t, "manual threshold (foreground = value > t); implies --threshold manual")
      ->check(CLI::Range(0, 65535))
      ->group("Segmentation");
  cmd.add_option("--erosion-fraction", a.erosion_fraction, "erosion radius as a fraction of d")
      ->default_str(fmt::format("{}", a.erosion_fraction))  // full precision: a printed config reads back to 1/3
      ->group("Segmentation");
  cmd.add_option("--erosion-vox", a.erosion_vox, "erosion radius in voxels (overrides --erosion-fraction)")
      ->group("Segmentation");
  cmd.add_option("--connectivity", a.connectivity, "6, 18 or 26")
      ->check(CLI::IsMember({6, 18, 26}))
      ->capture_default_str()
      ->group("Segmentation");
  cmd.add_option("--min-fraction", a.min_fraction, "components below this fraction of one particle's core are dropped")
      ->capture_default_str()
      ->group("Segmentation");
  cmd.add_option("--min-voxels", a.min_voxels, "components below this many voxels are dropped (overrides --min-fraction)")
      ->group("Segmentation");
  cmd.add_option("--tube", a.tube, "tube detection: auto (find it if there is one), none (skip), required")
      ->check(CLI::IsMember({"auto", "none", "required"}))
      ->capture_default_str()
      ->group("Segmentation");
  cmd.add_option("--tube-margin-vox", a.tube_margin_vox, "voxels this close to the tube's inner wall are dropped too")
      ->capture_default_str()
      ->group("Segmentation");
  cmd.add_option("--slab", a.slab, "slices per slab when streaming")->capture_default_str()->group("Segmentation");
}

SegmentParams SegmentArgs::params() const {
  SegmentParams p;
  p.d_mm = d_mm;
  p.L_mm = L_mm;
  p.threshold_mode = manual_t ? ThresholdMode::manual : parse_threshold_mode(threshold);
  if (p.threshold_mode == ThresholdMode::manual) {
    if (!manual_t) throw ParameterError("--threshold manual needs --t");
    p.manual_threshold = static_cast<std::uint16_t>(*manual_t);
  }
  p.erosion_fraction = erosion_fraction;
  p.erosion_radius_vox = erosion_vox;
  p.connectivity = connectivity_from_int(connectivity);
  p.min_component_fraction = min_fraction;
  p.min_component_voxels = min_voxels;
  p.slab_slices = slab;
  p.tube = parse_tube_mode(tube);
  p.tube_margin_vox = tube_margin_vox;
  return p;
}

void make_output_dir(const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir))
    throw ResourceError(fmt::format("cannot create the output folder '{}': {}", dir.string(),
                                    ec ? ec.message() : "not a folder"));
  if (access(dir.c_str(), W_OK) != 0)
    throw ResourceError(fmt::format("the output folder '{}' is not writable", dir.string()));
}

nlohmann::json segmentation_json(const Segmentation& s, const SegmentParams& p) {
  nlohmann::json j;
  j["input"] = {{"source", s.input.source},
                {"shape_zyx", {s.input.shape.nz, s.input.shape.ny, s.input.shape.nx}},
                {"dtype", std::string(dtype_name(s.input.dtype))},
                {"voxel_mm_zyx", {s.input.spacing.z_mm, s.input.spacing.y_mm, s.input.spacing.x_mm}},
                {"voxel_size_known", s.input.spacing_known}};
  j["parameters"] = {{"d_mm", p.d_mm},
                     {"L_mm", p.L_mm},
                     {"threshold_mode", std::string(threshold_mode_name(p.threshold_mode))},
                     {"erosion_fraction", p.erosion_fraction},
                     {"connectivity", static_cast<int>(p.connectivity)},
                     {"tube", std::string(tube_mode_name(p.tube))},
                     {"tube_margin_vox", p.tube_margin_vox},
                     {"slab_slices", p.slab_slices}};
  j["segmentation"] = {{"threshold", s.threshold},
                       {"slice_thresholds", s.slice_thresholds},
                       {"erosion_radius_mm", s.erosion_radius_mm},
                       {"foreground_voxels", s.foreground_voxels},
                       {"core_voxels", s.core_voxels},
                       {"min_component_voxels", s.min_component_voxels},
                       {"specks_removed", s.specks_removed},
                       {"components", s.components.n_components}};
  if (s.tube)
    j["tube"] = {{"axis_point_vox", {s.tube->axis_point_vox.x(), s.tube->axis_point_vox.y(), s.tube->axis_point_vox.z()}},
                 {"axis_dir", {s.tube->axis_dir.x(), s.tube->axis_dir.y(), s.tube->axis_dir.z()}},
                 {"inner_radius_vox", s.tube->inner_radius_vox},
                 {"outer_radius_vox", s.tube->outer_radius_vox},
                 {"inner_radius_mm", s.tube->inner_radius_mm},
                 {"outer_radius_mm", s.tube->outer_radius_mm},
                 {"rms_residual_vox", s.tube->rms_residual_vox},
                 {"slices_used", s.tube->slices_used}};
  else
    j["tube"] = nullptr;
  if (s.tube && s.tube->upper)
    j["tube"]["split"] = {{"z_vox", s.tube->split_z_vox},
                          {"upper_axis_point_vox", {s.tube->upper->axis_point_vox.x(), s.tube->upper->axis_point_vox.y(),
                                                    s.tube->upper->axis_point_vox.z()}},
                          {"upper_axis_dir", {s.tube->upper->axis_dir.x(), s.tube->upper->axis_dir.y(),
                                              s.tube->upper->axis_dir.z()}}};
  return j;
}

std::string config_section(const CLI::App& sub) {
  std::istringstream in(sub.config_to_str(true, true));
  std::string out = "[" + sub.get_name() + "]\n", line;
  while (std::getline(in, line)) {
    if (line.size() > 3 && line.compare(line.size() - 3, 3, "=\"\"") == 0) line = "# " + line;  // no value
    out += line + "\n";
  }
  return out;
}

}  // namespace ct::app
