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
  std::string threshold = "otsu", tube = "auto";
  double tube_margin_vox = 1.0;
  std::optional<int> manual_t;
  int connectivity = 26;
  index_t slab = 32;
  SegmentParams params() const;
};
void add_segment_options(CLI::App& cmd, SegmentArgs& a);

// The parameters of a parsed subcommand as a TOML section "[name]" (with each option's description as a comment;
// options without a value are written commented out), readable back with `ct --config FILE`.
std::string config_section(const CLI::App& sub);

// Creates the folder (and parents); ResourceError naming it when that fails or it is not writable.
void make_output_dir(const std::filesystem::path& dir);
// What a segmentation found and with which parameters, for report.json.
nlohmann::json segmentation_json(const Segmentation& s, const SegmentParams& p);

}  // namespace ct::app
