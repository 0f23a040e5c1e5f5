// Command-line options shared by subcommands, mapped onto library parameter structs.
#pragma once
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "ct/io/reader.hpp"
#include "ct/pipeline.hpp"
#include "ct/tables.hpp"  // make_output_dir

namespace ct::app {

struct VolumeArgs {
  std::vector<index_t> shape;  // nz ny nx, for headerless raw
  std::string dtype, byte_order = "little", dataset = "/volume";
  std::uint64_t header_bytes = 0;
  std::vector<double> voxel_mm;  // 1 value (isotropic) or 3 (z y x)
  io::OpenOptions open_options() const;
};
void add_volume_options(CLI::App& cmd, VolumeArgs& a);

struct SegmentArgs {
  double d_mm = 3.0, L_mm = 30.0, erosion_fraction = 1.0 / 3.0, min_fraction = 0.1;
  std::optional<double> erosion_vox;
  std::optional<index_t> min_voxels;
  std::string threshold = "otsu", tube = "auto", floor = "auto";
  double tube_margin_vox = 1.0, floor_margin_vox = 1.0;
  std::optional<int> manual_t;
  int connectivity = 26;
  index_t slab = 32;
  std::optional<std::uint64_t> memory_limit_bytes;  // --memory-limit (bytes; suffixes k, M, G, KiB, MiB, GiB…)
  // seeded from the library's defaults
  double min_cnr = SegmentParams{}.min_cnr, denoise_below_cnr = SegmentParams{}.denoise_below_cnr,
         denoise_sigma_vox = SegmentParams{}.denoise_sigma_vox;
  SegmentParams params() const;
};
void add_segment_options(CLI::App& cmd, SegmentArgs& a);

// The parameters of a parsed subcommand as a TOML section "[name]" (with each option's description as a comment;
// options without a value are written commented out), readable back with `ct --config FILE`.
std::string config_section(const CLI::App& sub);

// ct series over ct analyze output folders (`strain`: one per folder or empty; `max_move_d`: the tracking limit in
// units of d): read, track, analyse; series.csv, tracks.csv, profiles.csv and report.json into `out` (created); prints
// the run report and series.csv.
void run_series(const std::vector<std::filesystem::path>& dirs, const std::vector<double>& strain, double max_move_d,
                std::optional<double> shear_plane_z_vox, const std::filesystem::path& out);

// `ct analyze`'s options (and `ct batch`'s, which takes the same): the input, the segmentation, the measurement,
// the contacts and the analyses.
struct AnalyzeArgs {
  VolumeArgs vol;
  SegmentArgs seg;
  std::string arm_points = "cylinder";
  std::string particle_size{particle_size_name(AnalyzeParams{}.particle_size)};
  bool no_bends = false, no_split = false, no_contacts = false, no_analyses = false, pictures = false,
       write_skeletons = false, no_edge_width = false, no_missed_spheres = !AnalyzeParams{}.missed_spheres,
       no_reseed = !AnalyzeParams{}.reseed_multi_pieces;
  std::string write_labels;  // file name in the output folder, empty: none
  std::optional<double> shear_plane_z_vox;
  double fragmented_core_fraction = AnalyzeParams{}.fragmented_core_fraction;
  double polydisperse_erosion_fraction = AnalyzeParams{}.polydisperse_erosion_fraction;
  int sphere_passes = AnalyzeParams{}.sphere_passes;
  double psf_sigma_vox = 1.0, multi_ratio = 1.5, contact_box_d = 0.6, contact_fraction = AnalyzeParams{}.contact_fraction,
         contact_max_gap_vox = ContactOptions{}.max_model_gap_vox, contact_gap_sigmas = ContactOptions{}.model_gap_sigmas,
         contact_gap_bias_vox = ContactOptions{}.model_gap_bias_vox;
  AnalyzeParams params() const;  // validated (ParameterError naming the parameter)
};
void add_analyze_options(CLI::App& cmd, AnalyzeArgs& a);

}  // namespace ct::app
