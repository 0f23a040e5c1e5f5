#include "ct/io/memory_reader.hpp"

#include <cstring>

namespace ct::io {

VolumeInfo MemoryReader::make_info(Shape s, DType t, Spacing sp, std::string name) {
  VolumeInfo info;
  info.shape = s;
  info.dtype = t;
  info.spacing = sp;
  info.spacing_known = true;
  info.source = std::move(name);
  info.detail = "in memory";
  return info;
}

void MemoryReader::read_impl(index_t z0, index_t n, void* dst) {
  const index_t es = index_t(dtype_size(info_.dtype)), ny = info_.shape.ny, nx = info_.shape.nx;
  auto* out = static_cast<char*>(dst);
  const auto* in = static_cast<const char*>(data_);
  for (index_t i = 0; i < n; ++i)
    for (index_t j = 0; j < ny; ++j)
      std::memcpy(out + ((i * ny + j) * nx) * es, in + ((z0 + i) * stride_z_ + j * stride_y_) * es,
                  static_cast<std::size_t>(nx * es));
}

}  // namespace ct::io
