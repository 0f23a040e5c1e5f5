#include "ct/io/memory_reader.hpp"

#include <cstring>
#include <variant>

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

MemoryReader::MemoryReader(VolumeInfo info, AnyVolume owned) : SlabReader(std::move(info)), owned_(std::move(owned)) {
  data_ = std::visit([](const auto& v) -> const void* { return v.data(); }, owned_);
  stride_y_ = info_.shape.nx;
  stride_z_ = info_.shape.ny * info_.shape.nx;
}

std::unique_ptr<MemoryReader> MemoryReader::read_whole(SlabReader& source) {
  return std::unique_ptr<MemoryReader>(new MemoryReader(source.info(), source.read_all()));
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
