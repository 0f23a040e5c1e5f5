// HDF5 volumes through the HDF5 C API: one rank-3 dataset (nz, ny, nx), C order (x fastest), default "/volume"
// (OpenOptions::dataset / WriteOptions::dataset choose another), element type uint8/16/32 or float32 of either
// byte order (HDF5 converts to native). Voxel size: the dataset attribute "voxel_size_mm", 3 values (z, y, x) or
// one (isotropic), any float or integer type; OpenOptions::spacing overrides; a sidecar (raw_json.hpp) may give it
// too, its shape/dtype must then agree.
//
// Reading: slabs by hyperslab; the dataset's chunk cache is sized to hold one layer of chunks (up to 256 MiB),
// so reading slab by slab decompresses each chunk once. A truncated file, a file longer than HDF5's end of
// allocation (trailing garbage), a missing dataset (the message lists the top-level names), a wrong rank or a
// wrong type raise InputError naming the file.
//
// Writing: chunks of (min(nz, 16), min(ny, 256), min(nx, 256)), deflate (level WriteOptions::deflate_level,
// default 1, with byte shuffle) when > 0 (a level outside 0..9 is a ParameterError), attribute voxel_size_mm =
// [z, y, x] as float64. The streaming writer
// buffers one chunk layer (16 slices) and writes it whole. The uncompressed size (+1.6 % + 4 MiB) is reserved on disk
// before writing and given back at the end: libhdf5 1.10 cannot recover from a failed write (its half-closed file
// crashes the process at exit), so a disk that is too small must fail before HDF5 writes — it needs the
// uncompressed size free even when the file will be smaller.
//
// The HDF5 library of Debian is not thread-safe: every call here holds one process-wide mutex.
// Known upstream bug: libhdf5 1.10.8 reads a freed block (≈ 1.4 MB) while it decodes the attribute messages of some
// corrupt object headers (tests/data/io/hdf5_attr_use_after_free.h5). Whether that read faults depends on glibc: a
// block above the mmap threshold (128 KiB until the process first frees a large mmapped block, then up to 32 MiB) is
// unmapped when freed and the read crashes; a heap block is still readable and libhdf5 then fails on the garbage,
// which the reader reports as an InputError. The library leaves malloc alone; `ct` (apps/ct/main.cpp) starts with
// mallopt(M_MMAP_THRESHOLD, 32 MiB) and mallopt(M_TRIM_THRESHOLD, 64 MiB) — the state glibc reaches by itself after
// one large free — and a program of yours that opens untrusted .h5 files may do the same.
#pragma once
#include "ct/io/reader.hpp"

namespace ct::io {

std::unique_ptr<SlabReader> open_hdf5(const fs::path& file, const OpenOptions& opts = {});

void write_hdf5(const fs::path& file, AnyView v, const WriteOptions& opts = {});
std::unique_ptr<SlabWriter> open_hdf5_writer(const fs::path& file, Shape shape, DType dtype, Spacing spacing,
                                             const WriteOptions& opts = {});

}  // namespace ct::io
