#include "options.hpp"

#include <fmt/core.h>

#include "ct/plot.hpp"
#include "ct/series.hpp"
#include "ct/slices.hpp"
#include "ct/tables.hpp"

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
  cmd.add_option("--floor", a.floor,
                 "floor detection: auto (a slab filling the tube's bore, or the slice, in the bottom slices), none "
                 "(skip), required")
      ->check(CLI::IsMember({"auto", "none", "required"}))
      ->capture_default_str()
      ->group("Segmentation");
  cmd.add_option("--floor-margin-vox", a.floor_margin_vox, "voxels this close above the floor's top surface are dropped too")
      ->capture_default_str()
      ->group("Segmentation");
  cmd.add_option("--slab", a.slab, "slices per slab when streaming")->capture_default_str()->group("Segmentation");
  cmd.add_option("--memory-limit", a.memory_limit_bytes,
                 "read the scan once into memory when it and the streamed run's working set (1.2 byte per voxel "
                 "+ 512 MiB) fit this budget, per process (bytes; k, M, G are 10³, 10⁶, 10⁹, KiB, MiB, GiB 2¹⁰, 2²⁰, "
                 "2³⁰: e.g. 12G, 800MiB); default: every stage streams from the file, which measured faster where "
                 "the page cache holds the scan (bench/RESULTS.md)")
      ->transform(CLI::AsSizeValue(true))
      ->group("Segmentation");
  cmd.add_option("--min-cnr", a.min_cnr,
                 "below this measured contrast-to-noise ratio nothing is measured (an empty result saying why)")
      ->capture_default_str()
      ->group("Segmentation");
  cmd.add_option("--denoise-below-cnr", a.denoise_below_cnr,
                 "below this measured CNR the segmentation runs on the scan smoothed by a Gaussian (the fits keep "
                 "the raw grey); 0: never, inf: always")
      ->capture_default_str()
      ->group("Segmentation");
  cmd.add_option("--denoise-sigma-vox", a.denoise_sigma_vox, "σ of that Gaussian (voxels)")
      ->capture_default_str()
      ->group("Segmentation");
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
  p.memory_limit_bytes = memory_limit_bytes;
  p.tube = parse_tube_mode(tube);
  p.tube_margin_vox = tube_margin_vox;
  p.floor = parse_detect_mode(floor, "floor");
  p.floor_margin_vox = floor_margin_vox;
  p.min_cnr = min_cnr;
  p.denoise_below_cnr = denoise_below_cnr;
  p.denoise_sigma_vox = denoise_sigma_vox;
  return p;
}

void add_analyze_options(CLI::App& cmd, AnalyzeArgs& a) {
  add_volume_options(cmd, a.vol);
  add_segment_options(cmd, a.seg);
  cmd.add_option("--psf-sigma-vox", a.psf_sigma_vox, "scanner blur σ (voxels) in the template's edge model")
      ->capture_default_str()->group("Measurement");
  cmd.add_flag("--no-edge-width", a.no_edge_width,
               "do not measure the scan's edge width (PSF σ) on the fitted particles (report.json edge_width)")
      ->group("Measurement");
  cmd.add_option("--multi-ratio", a.multi_ratio, "a core this many times one particle's holds several particles")
      ->capture_default_str()->group("Measurement");
  cmd.add_flag("--no-split", a.no_split, "do not split components that hold several particles")->group("Measurement");
  cmd.add_option("--fragmented-core-fraction", a.fragmented_core_fraction,
                 "segmented on the raw scan, more than this fraction of the core voxels in specks (noise holes in "
                 "thin arms): the analysis again on the smoothed scan's segmentation, kept when it fits more (0: never)")
      ->capture_default_str()->group("Measurement");
  cmd.add_option("--polydisperse-erosion-fraction", a.polydisperse_erosion_fraction,
                 "spheres whose fitted diameters spread (p10 below 0.95 × the median) are analysed again with this "
                 "erosion (fraction of d; 0: never; only with the default erosion)")
      ->capture_default_str()->group("Measurement");
  cmd.add_option("--sphere-passes", a.sphere_passes,
                 "spheres: sweeps of the refit with the neighbours and the container in the model (0: the first fit, "
                 "neighbours masked)")
      ->capture_default_str()->group("Measurement");
  cmd.add_flag("--no-reseed", a.no_reseed,
               "hexapods: do not fit a failed split piece of several particles' core again from its junction seeds")
      ->group("Measurement");
  cmd.add_flag("--no-missed-spheres", a.no_missed_spheres,
               "spheres: do not look for spheres the segmentation lost in the grey the fits leave unexplained")
      ->group("Measurement");
  cmd.add_flag("--no-bends", a.no_bends, "pose only: no arm fits, no bend angles")->group("Measurement");
  cmd.add_option("--arm-points", a.arm_points, "how the arm lines are measured: cylinder (each arm's blurred cylinder fitted to the grey image; default), or lines through grey, core or skeleton points")
      ->check(CLI::IsMember({"cylinder", "grey", "core", "skeleton"}))->capture_default_str()->group("Measurement");
  cmd.add_option("--particle-size", a.particle_size,
                 "hexapods: the size of each particle's model (contacts, arms): nominal (--d-mm, --L-mm), fitted (each "
                 "particle's own d and L, fitted with its pose) or auto (fitted, used when the fitted sizes spread or "
                 "differ from the nominal)")
      ->check(CLI::IsMember({"nominal", "fitted", "auto"}))->capture_default_str()->group("Measurement");
  cmd.add_flag("--no-contacts", a.no_contacts, "no contact detection (no contacts.csv)")->group("Contacts");
  cmd.add_option("--contact-box-d", a.contact_box_d, "side of the local test's box, in units of d (paper: 0.6)")
      ->capture_default_str()->group("Contacts");
  cmd.add_option("--contact-fraction", a.contact_fraction,
                  "the primary verdict's threshold: background + this fraction of the contrast")
      ->capture_default_str()->group("Contacts");
  cmd.add_option("--contact-max-gap-vox", a.contact_max_gap_vox,
                  "a contact also needs the fitted poses' gap to be at most this (voxels; inf: the box test alone)")
      ->capture_default_str()->group("Contacts");
  cmd.add_option("--contact-gap-sigmas", a.contact_gap_sigmas,
                  "... and at most this many of its σ plus --contact-gap-bias-vox (inf: the fixed tolerance alone)")
      ->capture_default_str()->group("Contacts");
  cmd.add_option("--contact-gap-bias-vox", a.contact_gap_bias_vox,
                  "the model gap's allowance for an offset of the touching pairs' gaps (a PSF the fits do not assume)")
      ->capture_default_str()->group("Contacts");
  cmd.add_flag("--no-analyses", a.no_analyses, "no rigid cluster, Z, profile or fabric (no clusters.csv, profile.csv)")
      ->group("Analyses");
  cmd.add_flag("--pictures", a.pictures,
               "also slice_xy.png, slice_xz.png, slice_yz.png: orthogonal slices through the volume centre with the "
               "fitted models, arms and contacts drawn (one more pass over the volume)")
      ->group("Output");
  cmd.add_option("--write-labels", a.write_labels,
                 "also write the components (eroded cores; particles.csv's label column) as a label volume to this "
                 "file in the output folder (.h5, .tif or .raw; uint16 up to 65535 components, else uint32)")
      ->group("Output");
  cmd.add_flag("--write-skeletons", a.write_skeletons,
               "also skeletons.csv (id,x,y,z: each hexapod's Lee skeleton voxels, of its eroded core) and "
               "skeletons.vtk (ParaView: 26-adjacent skeleton voxels joined by lines), and the table in results.h5")
      ->group("Output");
  cmd.add_option("--shear-plane-z-vox", a.shear_plane_z_vox,
                  "height z0 of the shear plane for the theta profile (default: mid-height of the particle centres)")
      ->group("Analyses");
}

AnalyzeParams AnalyzeArgs::params() const {
  if (!write_labels.empty()) {  // checked before the analysis, not after it
    const std::filesystem::path f(write_labels);
    const std::string ext = f.extension().string();
    if (f.has_parent_path() || f.filename() != f ||
        !(ext == ".h5" || ext == ".hdf5" || ext == ".tif" || ext == ".tiff" || ext == ".raw"))
      throw ParameterError(fmt::format("--write-labels '{}' must be a file name (no folder) ending in .h5, .hdf5, "
                                       ".tif, .tiff or .raw",
                                       write_labels));
  }
  AnalyzeParams p;
  p.segment = seg.params();
  p.match.psf_sigma_vox = psf_sigma_vox;
  p.multi_volume_ratio = multi_ratio;
  p.split = !no_split;
  p.fragmented_core_fraction = fragmented_core_fraction;
  p.polydisperse_erosion_fraction = polydisperse_erosion_fraction;
  p.sphere_passes = sphere_passes;
  p.missed_spheres = !no_missed_spheres;
  p.reseed_multi_pieces = !no_reseed;
  p.bends = !no_bends;
  p.arm_points = parse_arm_points(arm_points);
  p.particle_size = parse_particle_size(particle_size);
  p.skeleton.preserve_thin = true;
  p.skeletons = write_skeletons;
  p.contacts = !no_contacts;
  p.contact.local.box_d = contact_box_d;
  p.contact_fraction = contact_fraction;
  p.contact.max_model_gap_vox = contact_max_gap_vox;
  p.contact.model_gap_sigmas = contact_gap_sigmas;
  p.contact.model_gap_bias_vox = contact_gap_bias_vox;
  p.analyses = !no_analyses;
  p.edge_width = !no_edge_width;
  p.analysis.shear_plane_z_vox = shear_plane_z_vox;
  p.validate();
  return p;
}

void run_series(const std::vector<std::filesystem::path>& dirs, const std::vector<double>& strain, double max_move_d,
                std::optional<double> shear_plane_z_vox, const std::filesystem::path& out) {
  if (!(max_move_d > 0)) throw ParameterError(fmt::format("--max-move-d {} must be > 0", max_move_d));
  RunReport report;
  const SeriesInput in = report.run("read", [&] { return read_series_scans(dirs, strain); });
  report.note("read", fmt::format("{} scans, {}", in.scans.size(), in.geometry));
  ScanAnalysesParams sp;
  sp.shear_plane_z_vox = shear_plane_z_vox;
  const double max_move_vox = max_move_d * in.d_vox;
  const Series s = report.run("series", [&] { return series_analysis(in.scans, max_move_vox, in.L_vox, sp); });
  std::size_t lost = 0, appeared = 0;
  for (const auto& st : s.steps) lost += st.lost, appeared += st.appeared;
  report.note("series", fmt::format("tracked within {:.3g} voxels: {} lost, {} new over {} steps", max_move_vox, lost,
                                    appeared, s.steps.size()));
  make_output_dir(out);
  write_series_tables(out, in.scans, s);
  write_png(out / "series.png", series_plot(in.scans, s));
  write_png(out / "profiles.png", profiles_plot(in.scans, s));
  nlohmann::json j;
  std::vector<std::string> names;
  for (const auto& d : dirs) names.push_back(d.string());
  j["scans"] = names;
  j["max_move_vox"] = max_move_vox;
  j["report"] = report.to_json();
  write_text_file(out / "report.json", j.dump(2) + "\n");
  fmt::print("{}", report.table());
  fmt::print("{}", series_csv(in.scans, s));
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
