// The pipeline composes the stages; it holds no algorithm of its own. Each function here plans from what is
// asked, runs the stages slab by slab where they allow it, and records in a RunReport what ran, what was skipped
// and why, with wall time and peak memory.
//
// segment(): read → threshold (Otsu global / per slice, or manual) → binarize → erode (r = fraction × d) → label
// → drop specks, streamed so that the 16-bit input is never whole in memory:
//   pass 1 (Otsu only): slab by slab, the 65 536-bin histogram (and per-slice Otsu);
//   pass 2: slab by slab, binarize and feed the streaming Eroder; eroded slices go into the core mask;
//   then label the core into runs (RunLabels) and drop components below the speck size.
// Memory: the core mask (1 byte/voxel) + one input slab + the eroder's window + the runs; no label volume (paint one
// per particle box from the runs, or label_volume() when a whole one is wanted).
#pragma once
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "ct/distance.hpp"
#include "ct/io/reader.hpp"
#include "ct/label.hpp"
#include "ct/report.hpp"
#include "ct/threshold.hpp"
#include "ct/volume.hpp"

namespace ct {

enum class ThresholdMode { otsu_global, otsu_per_slice, manual };
std::string_view threshold_mode_name(ThresholdMode m);  // "otsu", "otsu-per-slice", "manual"
ThresholdMode parse_threshold_mode(std::string_view s);  // ParameterError for an unknown name

struct SegmentParams {
  // Particle geometry, for the erosion radius and the speck size.
  double d_mm = 3.0;   // arm diameter
  double L_mm = 30.0;  // tip-to-tip span (L = d for spheres)
  // Threshold.
  ThresholdMode threshold_mode = ThresholdMode::otsu_global;
  std::uint16_t manual_threshold = 0;         // foreground = value > t, with ThresholdMode::manual
  PerSliceOtsuOptions per_slice{};
  // Erosion: voxels closer than r to the background are dropped. r = erosion_fraction × d unless
  // erosion_radius_vox is given (then in voxels, spacing ignored).
  double erosion_fraction = 1.0 / 3.0;
  std::optional<double> erosion_radius_vox;
  // Labelling.
  Connectivity connectivity = Connectivity::c26;
  // Components smaller than this fraction of one particle's expected eroded core are specks, dropped.
  double min_component_fraction = 0.1;
  std::optional<index_t> min_component_voxels;  // overrides the fraction when given
  // Streaming.
  index_t slab_slices = 32;
  bool keep_core = false;  // keep the eroded mask in the result (else freed after labelling)

  void validate() const;  // ParameterError naming the parameter
};

struct Segmentation {
  io::VolumeInfo input;
  std::uint16_t threshold = 0;                 // the global (or manual) threshold
  std::vector<std::uint16_t> slice_thresholds; // per-slice mode: one per z-slice
  Radius erosion_radius{};                     // as used
  double erosion_radius_mm = 0.0;              // the same in mm (x spacing for a voxel radius)
  index_t foreground_voxels = 0;               // after binarization
  index_t core_voxels = 0;                     // after erosion
  index_t min_component_voxels = 0;            // speck size used
  index_t specks_removed = 0;
  RunLabels components;                        // the particle candidates, numbered 1..N in raster order
  std::optional<Mask> core;                    // with keep_core
};

// Runs the chain on a volume file (or a MemoryReader). The input must hold 8- or 16-bit integers (InputError
// otherwise, naming the file); the voxel size must be known (from the file or set on the reader) unless
// erosion_radius_vox is given (ParameterError otherwise).
Segmentation segment(io::SlabReader& reader, const SegmentParams& params, RunReport& report);

// The expected eroded core of one particle, in voxels (the speck size is a fraction of it).
double expected_core_voxels(const SegmentParams& p, const Spacing& spacing);

}  // namespace ct
