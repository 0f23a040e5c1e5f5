// Volume files in and out: the common slab-reader / slab-writer interface and the dispatch on the format.
//
//   auto r = ct::io::open_volume("scan.tif");           // format from the extension, checked against magic bytes
//   r->info();                                          // shape (nz, ny, nx), dtype, spacing, source
//   auto slab = r->read_slab<std::uint16_t>(z0, n);     // n whole z-slices, without reading the rest
//   ct::AnyVolume v = ct::io::read_volume("scan.h5");   // everything
//   ct::io::write_volume("out.tif", v);                 // by extension: .raw (+ .raw.json), .tif/.tiff, .h5/.hdf5
//
// Formats (one file pair each, see their headers):
//   raw + JSON sidecar (raw_json.hpp), headerless raw with the layout in OpenOptions (raw_json.hpp),
//   TIFF multi-page / BigTIFF and folders of numbered TIFF slices (tiff.hpp), HDF5 (hdf5.hpp),
//   Nikon .vol with .xtekVolume and/or VGStudio .vgi header (nikon.hpp).
//
// Conventions:
//   * data are delivered in native byte order, x fastest, then y, then z: slice i of the file is z = i;
//   * every offset and size is 64-bit (files beyond 4 GB are normal here);
//   * every problem with an input raises ct::InputError whose message names the file and the expected vs found
//     size or type; a bad request (slab outside the volume, wrong element type asked) raises ParameterError /
//     InputError as documented per function; a writer that cannot write raises ResourceError and leaves nothing;
//   * NaN: a float32 volume may hold NaN, which the later stages do not accept. Either set
//     OpenOptions::reject_nan (every read() then scans what it delivered and throws InputError naming the file
//     and the (z, y, x) of the first NaN), or call find_first_nan() / check_no_nan() on a volume in memory.
#pragma once
#include <array>
#include <atomic>
#include <bit>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "ct/error.hpp"
#include "ct/volume.hpp"

namespace ct::io {

namespace fs = std::filesystem;

enum class ByteOrder { little, big };
enum class Format { automatic, raw, tiff, tiff_stack, hdf5, nikon };
std::string_view format_name(Format f);  // "raw", "tiff", "tiff-stack", "hdf5", "nikon"
constexpr ByteOrder native_byte_order() {
  return std::endian::native == std::endian::little ? ByteOrder::little : ByteOrder::big;
}

// What a file holds, known after opening it (before reading any voxel).
struct VolumeInfo {
  Shape shape;
  DType dtype = DType::u8;
  Spacing spacing;             // mm per voxel along z, y, x; (1, 1, 1) when !spacing_known
  bool spacing_known = false;  // false when neither the file, its sidecar nor OpenOptions gave a voxel size
  std::string source;          // the file (or folder) that is read
  Format format = Format::automatic;
  std::string detail;          // human-readable notes: "BigTIFF, tiled", "dataset /volume, deflate", ...
  std::uint64_t bytes() const { return static_cast<std::uint64_t>(shape.size()) * dtype_size(dtype); }
};

// What the caller (the command line) may add or impose when opening a file.
struct OpenOptions {
  Format format = Format::automatic;  // force a format instead of extension + magic-byte detection
  // Headerless raw files: the layout. Other formats: when given, must match the file (else InputError).
  std::optional<Shape> shape;          // (nz, ny, nx)
  std::optional<DType> dtype;
  ByteOrder byte_order = ByteOrder::little;  // raw only (ignored when a sidecar gives it)
  std::uint64_t header_bytes = 0;            // raw only: bytes to skip at the start of the file
  std::optional<Spacing> spacing;            // voxel size in mm; overrides whatever the file says
  std::string dataset = "/volume";           // HDF5: the dataset to read
  bool reject_nan = false;                   // float32: read() throws InputError at the first NaN it delivers
};

// Reads whole z-slices of one volume file. Not thread-safe: one reader per thread (HDF5 calls are serialised
// internally). Keeps the file open until destroyed.
class SlabReader {
 public:
  virtual ~SlabReader() = default;
  const VolumeInfo& info() const { return info_; }

  // Fills dst with slices [z0, z0 + n): n * ny * nx elements of info().dtype. ParameterError when the range is
  // outside [0, nz); InputError when the file turns out truncated or corrupt, or holds a NaN with reject_nan.
  void read(index_t z0, index_t n, void* dst);

  // Slices [z0, z0 + n) as a volume with the file's spacing and offset (z0, 0, 0). InputError when T is not the
  // file's dtype (no silent conversion).
  template <class T>
  Volume<T> read_slab(index_t z0, index_t n) {
    if (dtype_of<T>::value != info_.dtype)
      throw InputError("'" + info_.source + "' holds " + std::string(dtype_name(info_.dtype)) + " voxels, not " +
                       std::string(dtype_name(dtype_of<T>::value)));
    check_range(z0, n);
    Volume<T> v = Volume<T>::uninitialized({n, info_.shape.ny, info_.shape.nx}, info_.spacing, {z0, 0, 0});
    read(z0, n, v.data());
    return v;
  }
  // The whole volume, of the file's dtype.
  AnyVolume read_all();
  // Bytes delivered by read() (and everything built on it) since the reader was opened: the run report's per-stage
  // read volume. Counted after each read that succeeded.
  std::uint64_t bytes_read() const { return bytes_read_.load(std::memory_order_relaxed); }

  void set_spacing(Spacing s);  // imposes a voxel size (spacing_known becomes true); ParameterError unless every
                                // axis is finite and > 0
  void set_reject_nan(bool on) { reject_nan_ = on; }

 protected:
  explicit SlabReader(VolumeInfo info) : info_(std::move(info)) {}
  virtual void read_impl(index_t z0, index_t n, void* dst) = 0;  // range already checked
  void check_range(index_t z0, index_t n) const;
  VolumeInfo info_;
  bool reject_nan_ = false;
  std::atomic<std::uint64_t> bytes_read_{0};
};

// Slices [z0, z0 + n) as uint16: 16-bit files as they are, 8-bit files widened (value kept); InputError naming the
// file for any other dtype. For the stages that take integer CT data of either width.
Volume<std::uint16_t> read_slab_u16(SlabReader& r, index_t z0, index_t n);

// read_slab_u16 into one buffer kept from read to read: a streamed pass then writes its slab memory once, not once
// per slab (a slab beyond malloc's mmap threshold is a fresh mapping each time, and every page of it faults on its
// first write: bench_memory's first touch, 0.9 GB/s on one thread here, against 8 GB/s for the read itself from
// the page cache). The view is valid until the next read(); offset (z0, 0, 0), the reader's spacing. The same
// errors as read_slab_u16.
class SlabBufferU16 {
 public:
  VolumeView<const std::uint16_t> read(SlabReader& r, index_t z0, index_t n);

 private:
  std::vector<std::uint16_t> wide_;
  std::vector<std::uint8_t> narrow_;
};

// The format of a path: a folder is a TIFF stack; otherwise the extension, case-insensitive (.raw/.bin/.json -> raw,
// .tif/.tiff -> tiff, .h5/.hdf5/.hdf/.he5 -> hdf5, .vol/.xtekVolume/.vgi -> nikon), and for other extensions the
// magic bytes (TIFF, HDF5), else raw. InputError when the path does not exist.
Format detect_format(const fs::path& path);

// Opens any supported volume file (see detect_format; opts.format forces one). Applies opts.spacing and
// opts.reject_nan. Throws InputError for a missing, empty, truncated, oversized, mis-typed or garbage input.
std::unique_ptr<SlabReader> open_volume(const fs::path& path, const OpenOptions& opts = {});
// open_volume + read_all.
AnyVolume read_volume(const fs::path& path, const OpenOptions& opts = {});

// Bytes of a volume of that shape and dtype; InputError naming `source` when an extent is not positive or the
// size does not fit in 63 bits (a corrupt header).
std::uint64_t checked_volume_bytes(Shape shape, DType dtype, const std::string& source);

// NaN detection for float32 volumes. find_first_nan returns the (z, y, x) of the first NaN in memory order (z
// slowest), or nothing; check_no_nan throws InputError("<source>: NaN at (z, y, x) = ...").
std::optional<std::array<index_t, 3>> find_first_nan(VolumeView<const float> v);
void check_no_nan(VolumeView<const float> v, const std::string& source);

// ------------------------------------------------------------------------------------------------------------
// Writing.

// A read-only, type-erased view of a volume of any file dtype, so that one writer function serves
// Volume<T>, VolumeView<T> (contiguous or strided crops) and AnyVolume alike.
class AnyView {
 public:
  template <class T, class = decltype(dtype_of<std::remove_const_t<T>>::value)>
  AnyView(VolumeView<T> v)  // NOLINT: implicit on purpose
      : data_(v.data()), dtype_(dtype_of<std::remove_const_t<T>>::value), shape_(v.shape()),
        stride_y_(v.stride_y()), stride_z_(v.stride_z()), spacing_(v.spacing()) {}
  template <class T, class = decltype(dtype_of<T>::value)>
  AnyView(const Volume<T>& v) : AnyView(v.view()) {}  // NOLINT
  AnyView(const AnyVolume& v);                         // NOLINT

  DType dtype() const { return dtype_; }
  const Shape& shape() const { return shape_; }
  const Spacing& spacing() const { return spacing_; }
  index_t stride_y() const { return stride_y_; }  // in elements
  index_t stride_z() const { return stride_z_; }
  bool contiguous() const { return stride_y_ == shape_.nx && stride_z_ == shape_.nx * shape_.ny; }
  const void* data() const { return data_; }
  // Start of row (i, j): nx contiguous elements.
  const void* row(index_t i, index_t j) const {
    return static_cast<const char*>(data_) + (i * stride_z_ + j * stride_y_) * index_t(dtype_size(dtype_));
  }
  AnyView slab(index_t z0, index_t n) const;  // slices [z0, z0 + n); ParameterError when outside

 private:
  AnyView() = default;
  const void* data_ = nullptr;
  DType dtype_ = DType::u8;
  Shape shape_{};
  index_t stride_y_ = 0, stride_z_ = 0;
  Spacing spacing_{};
};

struct WriteOptions {
  bool bigtiff = false;              // TIFF: BigTIFF even when classic TIFF would do (automatic beyond ~4 GB)
  std::string dataset = "/volume";   // HDF5: dataset path (intermediate groups are created)
  int deflate_level = 1;             // HDF5: 0 (chunked, no compression) .. 9; byte shuffle is added when > 0
  bool fsync = true;                 // flush to disk before the final rename
};

// Streams a volume to disk slab by slab, in z order, into a temporary file renamed on commit(). Destroying it
// without commit() (or after a failure) removes every temporary file: nothing half-written is left behind.
class SlabWriter {
 public:
  virtual ~SlabWriter() = default;
  const VolumeInfo& info() const { return info_; }  // target shape, dtype, spacing; source = final path
  index_t next_z() const { return next_z_; }        // slices written so far
  // Appends slices [next_z(), next_z() + n): the slab must be (n, ny, nx) of info().dtype (ParameterError).
  // ResourceError when the disk refuses; the writer is then failed and commit() throws.
  void write(AnyView slab);
  // Finishes the file(s) and renames them into place. ParameterError when not all nz slices were written.
  void commit();

 protected:
  explicit SlabWriter(VolumeInfo info);  // ParameterError for an empty shape or a non-positive voxel size
  virtual void write_impl(const AnyView& slab) = 0;  // shape and dtype already checked
  virtual void commit_impl() = 0;
  VolumeInfo info_;

 private:
  index_t next_z_ = 0;
  bool failed_ = false, committed_ = false;
};

// A streaming writer chosen by extension (case-insensitive): .raw/.bin (+ "<file>.json" sidecar), .tif/.tiff,
// .h5/.hdf5/.hdf. ParameterError for another extension, an empty shape or a voxel size not finite and > 0;
// ResourceError when the folder cannot be written.
std::unique_ptr<SlabWriter> open_writer(const fs::path& path, Shape shape, DType dtype, Spacing spacing,
                                        const WriteOptions& opts = {});
// Writes a whole volume (spacing taken from the view), format by extension as open_writer.
void write_volume(const fs::path& path, AnyView v, const WriteOptions& opts = {});

}  // namespace ct::io
