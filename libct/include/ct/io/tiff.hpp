// TIFF volumes through libtiff: one multi-page file (classic TIFF or BigTIFF), page i = slice z = i, or a folder
// of single-page slice files in natural numeric order of their names (slice_2.tif before slice_10.tif).
//
// Accepted pages: one sample per pixel (grayscale), 8/16/32-bit unsigned integers or 32-bit IEEE floats, in
// strips or tiles, any compression libtiff was built with, either byte order. Every page (every slice file)
// must have the size and type of the first, else InputError naming the first offending page or slice; all strip
// and tile extents are checked against the file size when opening, so a truncated file fails at open_*().
//
// Voxel size, first found of: OpenOptions::spacing; the sidecar (see raw_json.hpp: "vol.tif.json", "vol.json";
// for a folder "<folder>.json" or "<folder>/volume.json"); the first page's ImageDescription — ImageJ's
// ("ImageJ=…": `unit` and `spacing` (z) with x and y from XResolution / YResolution in pixels per unit; what
// write_tiff writes), OME-XML's (<Pixels PhysicalSizeX/Y/Z=… PhysicalSize*Unit=…>, default µm) or a JSON one with
// "voxel_size_mm" (libct's before ImageJ's); otherwise unknown (also for ImageJ's uncalibrated "pixel" unit or a
// description without the z spacing). Units: mm, µm (um, micron, ImageJ's "\u00B5m"), nm, cm, m, inch; any other, or
// a size that is not positive, is an InputError naming the file and the field — unless a sidecar or the options
// give the voxel size. A sidecar's (or the options') shape
// and dtype, when present, must match the file: InputError otherwise (e.g. more pages than the sidecar says).
#pragma once
#include <string_view>
#include <vector>

#include "ct/io/reader.hpp"

namespace ct::io {

std::unique_ptr<SlabReader> open_tiff(const fs::path& file, const OpenOptions& opts = {});
std::unique_ptr<SlabReader> open_tiff_stack(const fs::path& folder, const OpenOptions& opts = {});

// The .tif/.tiff files of a folder (not hidden ones), in natural order. InputError when there are none.
std::vector<fs::path> list_tiff_slices(const fs::path& folder);
// Natural order: runs of digits compare by numeric value ("a2" < "a10"), the rest byte-wise; ties by the plain
// string, so that the order is total.
bool natural_less(std::string_view a, std::string_view b);

// Multi-page TIFF, uncompressed, rows in strips of about 1 MiB, native byte order, one page per z-slice; the first
// page carries ImageJ's calibration ("ImageJ=1.11a", unit=mm, spacing = the z voxel size; no "images=", so ImageJ
// reads the pages by their directories, which libtiff writes between them) and every page the x/y resolution in
// pixels per mm (resolution unit none). Fiji and tifffile read the calibration. BigTIFF when opts.bigtiff or when the file would exceed classic TIFF's 4 GiB.
void write_tiff(const fs::path& file, AnyView v, const WriteOptions& opts = {});
std::unique_ptr<SlabWriter> open_tiff_writer(const fs::path& file, Shape shape, DType dtype, Spacing spacing,
                                             const WriteOptions& opts = {});

}  // namespace ct::io
