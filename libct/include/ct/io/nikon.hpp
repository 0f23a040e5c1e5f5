// Nikon (X-Tek / CT Pro 3D) reconstructions: "scan.vol", a headerless little-endian array (x fastest, then y, then
// z), described by "scan.xtekVolume" and/or the VGStudio header "scan.vgi" beside it.
//
// .xtekVolume (INI, "key=value", sections like [XTekCT]; keys matched case-insensitively in any section):
//   VoxelsX, VoxelsY, VoxelsZ                   -> shape (nz, ny, nx) = (VoxelsZ, VoxelsY, VoxelsX)
//   VoxelSizeX, VoxelSizeY, VoxelSizeZ (mm)     -> spacing
//   data type, first of: Scaling_DataTypeVolume | DataType | VolumeDataType | OutputDataType | VoxelDataType
//   (values like Float, UnsignedShort, UnsignedChar, UInt16, "16 bit", ...), or BitsPerVoxel | BitsPerElement |
//   BitsPerSample | Bits (8, 16, 32 — 32 meaning float32 unless the type says integer).
// .vgi (VGStudio; "{volume1}" blocks, [sections], "key = value"; the first occurrence of a key wins):
//   [file1]    Size = X Y Z, Datatype = unsigned integer | float | ..., BitsPerElement = 8|16|32,
//              SkipHeader = bytes, Name = data file (relative to the .vgi), Endian = little|big (optional)
//   [geometry] resolution = x y z (or one value), unit = mm | um | µm | cm | m (default mm)
// When the type is given nowhere, it is inferred from the file size (1, 2 or 4 bytes per voxel; 4 = float32,
// CT Pro's native output). When both headers exist their shapes and types must agree (else InputError).
// Signed types are rejected (libct's dtypes are uint8/16/32 and float32).
#pragma once
#include <optional>
#include <string>
#include <string_view>

#include "ct/io/reader.hpp"

namespace ct::io {

// What one header says (unset fields: the header does not say).
struct NikonHeader {
  std::optional<Shape> shape;
  std::optional<DType> dtype;
  std::optional<Spacing> spacing;
  std::uint64_t header_bytes = 0;
  ByteOrder byte_order = ByteOrder::little;
  std::string data_file;  // .vgi "Name", empty otherwise
};
// Parse header text; InputError naming `source` when a needed field is malformed or out of range (a missing
// shape is reported by open_nikon, which may have the other header).
NikonHeader parse_xtek_volume(std::string_view text, const std::string& source);
NikonHeader parse_vgi(std::string_view text, const std::string& source);

// Opens a Nikon volume given any of its files: the .vol, the .xtekVolume or the .vgi. The headers are found
// beside the data as "<stem>.xtekVolume" / "<stem>.vgi" (also "<file>.vgi", case-insensitive extensions).
std::unique_ptr<SlabReader> open_nikon(const fs::path& path, const OpenOptions& opts = {});

}  // namespace ct::io
