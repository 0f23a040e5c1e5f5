// Orthogonal slice pictures of one scan's measurement (issue 6, item 3): the grey image with each particle's fitted
// model, its arm axes, its id and the contacts drawn over it — for looking at a result, not for measuring.
//
// Three planes through a point p = (x, y, z) in voxels (default the volume centre ((nx−1)/2, (ny−1)/2, (nz−1)/2)),
// each at the voxel index nearest to p along its normal (i = round(z), j = round(y), k = round(x), halves rounded
// up, i.e. ⌊c + 1/2⌋):
//   xy — the slice z = i:  image column u ↔ x (left to right), image row v ↔ y (top to bottom): the slice as it is
//        in memory, origin (x, y) = (0, 0) at the top-left corner. Size nx × ny pixels (× scale).
//   xz — the plane y = j:  column u ↔ x (left to right), row v ↔ z with z UP: row 0 is the top slice z = nz − 1,
//        origin (x, z) = (0, 0) at the bottom-left corner (the packing stands as it was poured). nx × nz pixels.
//   yz — the plane x = k:  column u ↔ y (left to right), row v ↔ z with z up as in xz. ny × nz pixels.
// Scale s (pixels per voxel, > 0, e.g. 2–4 for small volumes): pixel u covers voxel coordinates
// [u/s − 1/2, (u+1)/s − 1/2), its centre is at (u + 1/2)/s − 1/2; the grey is the nearest voxel's (no smoothing),
// the models are rasterised at the pixel centres (smooth outlines when upscaled). The picture is round(n·s) pixels
// (at least 1) along a volume axis of n voxels.
//
// What is drawn, in this order (BGR, CV_8UC3):
//   1. grey: each picture windowed on its own voxels' robust range — the low_percentile and high_percentile values
//      (default 0.5 % and 99.5 %) map to 0 and 255, linearly, clamped (SlicePicture::grey holds this alone);
//   2. the particle models: hexapods (or any StarShape's arms) as the union of capsules of diameter d from the
//      centre to h = L/2 − d/2 along R · arm (arm a of a hexapod along (−1)^a × column ⌊a/2⌋ of R), spheres as the
//      ball of diameter d, cut by the plane: inside → the grey blended with the particle's colour (fill_alpha), the
//      boundary pixels (a 4-neighbour outside it or in another particle) in the full colour. Where two models
//      overlap the pixel goes to the one it is deeper in. Colour: particle_colour(id), stable across runs;
//   3. the arm axes (centre to cap centre) whose segment comes within d/2 of the plane, projected onto it, as
//      full-colour lines (1 pixel wide up to scale 2, ≈ s/2 beyond);
//   4. the contacts whose point lies within d/2 of the plane: filled discs with a black rim, kContactColour for two
//      particles, kWallContactColour for a particle and the tube or the floor;
//   5. the id of every particle whose centre lies within d/2 of the plane, in white on black just above-right of
//      its centre (the centre pixel itself keeps the axes' colour).
// Default scale (scale = 0): auto_slice_scale, the smallest whole number of pixels per voxel that gives the longest
// volume axis at least kReadablePictureSide (800) pixels (1 for volumes that long already): a 224-voxel scan gives
// 896-pixel pictures, a 1500³ one 1500.
// Written files (SlicePicture::composed, write_slices): the picture with a strip below it (legend = true): a scale
// bar of a round length in mm (1, 2 or 5 × 10^k, the longest within a quarter of the width; voxel_mm × the scale),
// the contact colours and "fill: particle id"; the picture is padded with black on the right when the strip needs
// more width (kLegendMinWidth). SlicePicture::image stays the drawing alone.
// Reading: one pass over z in slabs of slab_slices (the xz and yz pictures need every slice; each slice is read
// once, at most slab_slices · ny · nx voxels are held); only the xy picture → only slice i is read. Any file dtype
// (uint8/16/32, float32). Indices and sizes are 64-bit.
#pragma once
#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <opencv2/core.hpp>

#include "ct/io/reader.hpp"
#include "ct/particle.hpp"
#include "ct/score_analysis.hpp"

namespace ct {

enum class SlicePlane { xy, xz, yz };
std::string_view slice_plane_name(SlicePlane p);  // "xy", "xz", "yz"
std::string slice_file_name(SlicePlane p);        // "slice_xy.png", ...

struct SliceOptions {
  StarShape shape = StarShape::hexapod(3.0, 30.0);  // the model drawn for every particle (mm)
  double voxel_mm = 0.1;                              // mm per voxel (x spacing): d_vox = d_mm / voxel_mm
  std::optional<Eigen::Vector3d> at_vox;              // the point (x, y, z) the planes pass through; none: the centre
  double scale = 0.0;                                 // pixels per voxel, > 0; 0: auto_slice_scale of the volume
  bool legend = true;                                 // the written files carry the scale bar and colour strip
  double scale_for(const Shape& volume) const;        // scale, or auto_slice_scale(volume) when it is 0
  double low_percentile = 0.5, high_percentile = 99.5;  // grey window, percent of the picture's voxels
  double fill_alpha = 0.35;                           // weight of the particle colour inside a model
  index_t slab_slices = 16;                           // slices per read
  std::array<bool, 3> planes{true, true, true};       // which of xy, xz, yz to make
  void validate(const io::VolumeInfo& info) const;    // ParameterError naming the parameter (or the point);
                                                      // InputError for an empty volume
};

struct SlicePicture {
  SlicePlane plane = SlicePlane::xy;
  index_t index = 0;          // the slice along the plane's normal: z for xy, y for xz, x for yz
  cv::Mat grey;               // CV_8UC1, the windowed grey alone
  cv::Mat image;              // CV_8UC3 (BGR), grey + drawing
  double window_low = 0, window_high = 0;  // grey values mapped to 0 and 255
  double scale = 1;                        // pixels per voxel used
  cv::Mat legend;                          // CV_8UC3, the strip written below the image (empty: none)
  double scale_bar_mm = 0;                 // the bar's length in mm (0: no legend)
  int scale_bar_px = 0;                    // and in pixels
  // The image with the legend strip below it (the image alone when there is none): what write_slices writes.
  cv::Mat composed() const;
};

inline constexpr int kReadablePictureSide = 800;
inline constexpr int kLegendMinWidth = 420;
inline constexpr int kLegendHeight = 28;
// ceil(kReadablePictureSide / the longest axis), at least 1.
double auto_slice_scale(const Shape& volume_shape);

// Stable colour (BGR) of a particle id: a hue from a hash of the id, saturation 0.8, value 0.95 (never grey, never
// the contact colours).
cv::Vec3b particle_colour(std::int64_t id);
inline const cv::Vec3b kContactColour{0, 255, 255};      // yellow: particle–particle contact
inline const cv::Vec3b kWallContactColour{255, 0, 255};  // magenta: particle–tube (and particle–floor) contact

// The pictures requested in options.planes, in the order xy, xz, yz. Contacts with id_b = kContactWall (kContactFloor) are wall (floor)
// contacts. ParameterError for bad options (SliceOptions::validate: scale, voxel_mm, the shape, the percentiles,
// fill_alpha, slab_slices, a picture side beyond the limit) or a point outside the volume; InputError for an empty
// volume and from the reader.
std::vector<SlicePicture> make_slices(io::SlabReader& reader, std::span<const FoundParticle> particles,
                                      std::span<const FoundContact> contacts, const SliceOptions& options);

// Writes one image as PNG through a temporary file renamed into place (ResourceError naming the file).
void write_png(const std::filesystem::path& path, const cv::Mat& image);
// Writes each picture's image as dir / slice_file_name(plane) (write_png: ResourceError); returns the paths written.
std::vector<std::filesystem::path> write_slices(const std::filesystem::path& dir, std::span<const SlicePicture> pictures);

}  // namespace ct
