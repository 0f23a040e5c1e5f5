// Result tables as CSV text, and writing text files atomically (temp file + rename: nothing half-written).
// Column conventions: (x, y, z) in voxels, voxel [i, j, k] centred at (x, y, z) = (k, j, i); boxes as
// inclusive-exclusive voxel index ranges.
#pragma once
#include <filesystem>
#include <string>

#include "ct/label.hpp"

namespace ct {

// components.csv: id,voxels,x,y,z,box_x0,box_y0,box_z0,box_x1,box_y1,box_z1 (centroid in voxels, 4 decimals; box
// exclusive end), one row per label 1..N in label order; coordinates in the parent volume (rl.origin added).
std::string components_csv(const RunLabels& rl);

// Writes `text` to `path` through a temporary file in the same folder, renamed on success.
// ResourceError naming the file when the folder cannot be written (or the write, fsync or rename fails).
void write_text_file(const std::filesystem::path& path, const std::string& text);
// Creates the output folder (and parents); ResourceError naming it when that fails or it is not writable.
void make_output_dir(const std::filesystem::path& dir);

}  // namespace ct
