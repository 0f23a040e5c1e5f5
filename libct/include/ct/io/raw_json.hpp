// Raw volumes: a headerless (or fixed-header) array of nz * ny * nx voxels, x fastest, described either by a JSON
// sidecar or by the caller (the command line).
//
// Sidecar: "<file>.json" (e.g. vol.raw.json, what write_raw_json writes) or "<stem>.json" (vol.json), e.g.
//   {"shape": [nz, ny, nx], "dtype": "uint16", "voxel_size_mm": 0.08, "byte_order": "little"}
// Keys: shape (3 positive integers, z y x; required for raw), dtype (uint8 | uint16 | uint32 | float32, also
// u8..f32; required for raw), voxel_size_mm (one positive number, or [z, y, x]; optional), byte_order
// ("little" | "big", default little), header_bytes (bytes to skip, default 0). Other keys are ignored.
// TIFF and HDF5 volumes may have the same sidecar for the voxel size; its shape/dtype, when present, must agree.
//
// The file size must be exactly header_bytes + nz*ny*nx*sizeof(dtype): smaller is "truncated", larger is
// "oversized" (a wrong shape or a forgotten header), both InputError naming the file and both sizes.
#pragma once
#include <optional>
#include <string>
#include <string_view>

#include "ct/io/reader.hpp"

namespace ct::io {

// The content of a sidecar; absent keys are empty.
struct Sidecar {
  std::optional<Shape> shape;
  std::optional<DType> dtype;
  std::optional<Spacing> spacing;
  std::optional<ByteOrder> byte_order;
  std::optional<std::uint64_t> header_bytes;
};
// Parses sidecar JSON text; InputError naming `source` for invalid JSON, a wrong key type or an invalid value.
Sidecar parse_sidecar(std::string_view json_text, const std::string& source);
// Reads and parses a sidecar file (at most 1 MiB); InputError naming it when it is missing, not a regular file,
// larger, or invalid (parse_sidecar).
Sidecar read_sidecar(const fs::path& json_file);
// The sidecar of a data file or folder, if one exists: "<path>.json", then for a folder "<folder>/volume.json", for a
// file with an extension "<stem>.json".
std::optional<fs::path> find_sidecar(const fs::path& data_path);
// The sidecar name write_raw_json uses: "<raw_file>.json".
fs::path sidecar_path_for(const fs::path& raw_file);

// The complete layout of a raw file.
struct RawLayout {
  Shape shape;
  DType dtype = DType::u16;
  ByteOrder byte_order = ByteOrder::little;
  std::uint64_t header_bytes = 0;
  Spacing spacing;
  bool spacing_known = false;
};
// Opens a raw file of a known layout (checks the file size exactly). `format` is recorded in info().
std::unique_ptr<SlabReader> open_raw(const fs::path& file, const RawLayout& layout, Format format = Format::raw);
// Opens "vol.raw" with its sidecar (or the sidecar "vol.raw.json" / "vol.json" itself), or, without a
// sidecar, with opts.shape and opts.dtype (InputError "no sidecar" when those are missing too). Options that
// contradict the sidecar raise InputError; opts.spacing overrides.
std::unique_ptr<SlabReader> open_raw_json(const fs::path& file, const OpenOptions& opts = {});

// Writes raw_file (native byte order) and its sidecar "<raw_file>.json" (shape, dtype, voxel_size_mm [z, y, x],
// byte_order), each through a temporary file; the sidecar is renamed last, so a reader never finds a sidecar
// without its complete data. The data file's full size is reserved (fallocate) before writing, so a disk that is
// too small fails at once with ResourceError.
void write_raw_json(const fs::path& raw_file, AnyView v, const WriteOptions& opts = {});
std::unique_ptr<SlabWriter> open_raw_json_writer(const fs::path& raw_file, Shape shape, DType dtype,
                                                 Spacing spacing, const WriteOptions& opts = {});

}  // namespace ct::io
