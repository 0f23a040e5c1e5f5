// A SlabReader over a volume already in memory, so the slab-wise pipeline runs the same code on a file and on a
// volume a program holds (a rendered scene, a crop) — or on a scan read once from its file (read_whole), so that
// the stages that each pass over the scan read the disk once between them.
#pragma once
#include <memory>

#include "ct/io/reader.hpp"

namespace ct::io {

class MemoryReader final : public SlabReader {
 public:
  // The view must outlive the reader. `name` stands for the source in messages and reports. info(): the view's
  // shape, dtype and spacing (spacing_known = true), format automatic, detail "in memory".
  template <class T>
  explicit MemoryReader(VolumeView<T> v, std::string name = "<memory>")
      : SlabReader(make_info(v.shape(), dtype_of<std::remove_const_t<T>>::value, v.spacing(), std::move(name))),
        data_(v.data()), stride_y_(v.stride_y()), stride_z_(v.stride_z()) {}

  // Not copyable: a copy would point into the original's data.
  MemoryReader(const MemoryReader&) = delete;
  MemoryReader& operator=(const MemoryReader&) = delete;

  // Reads all of `source` once (read_all: InputError etc. as source.read) and serves it from memory:
  // nz·ny·nx·dtype_size bytes. info() is the source's (name, spacing, detail), so what the stages report is
  // unchanged. ResourceError when the memory cannot be allocated.
  static std::unique_ptr<MemoryReader> read_whole(SlabReader& source);

 protected:
  void read_impl(index_t z0, index_t n, void* dst) override;

 private:
  MemoryReader(VolumeInfo info, AnyVolume owned);
  static VolumeInfo make_info(Shape s, DType t, Spacing sp, std::string name);
  AnyVolume owned_;  // read_whole's copy of the scan (empty for a view)
  const void* data_;
  index_t stride_y_, stride_z_;
};

}  // namespace ct::io
