#include "ct/io/memory_reader.hpp"

#include <algorithm>
#include <cstdint>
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

std::unique_ptr<MemoryReader> MemoryReader::read_whole(SlabReader& source, index_t slab_slices) {
  // In slabs (~256 MiB by default) straight into the copy, as the stages read: no multi-GB request to the reader.
  const VolumeInfo& info = source.info();
  const Shape s = info.shape;
  const auto slice_bytes = static_cast<std::uint64_t>(s.ny * s.nx) * dtype_size(info.dtype);
  const index_t slab =
      slab_slices > 0 ? slab_slices
                      : std::max<index_t>(1, static_cast<index_t>((std::uint64_t{256} << 20) /
                                                                  std::max<std::uint64_t>(slice_bytes, 1)));
  AnyVolume owned = [&]() -> AnyVolume {
    switch (info.dtype) {
      case DType::u8: return Volume<std::uint8_t>::uninitialized(s, info.spacing);
      case DType::u16: return Volume<std::uint16_t>::uninitialized(s, info.spacing);
      case DType::u32: return Volume<std::uint32_t>::uninitialized(s, info.spacing);
      case DType::f32: return Volume<float>::uninitialized(s, info.spacing);
    }
    throw InputError("'" + info.source + "': unknown dtype");
  }();
  auto* dst = static_cast<char*>(std::visit([](auto& v) -> void* { return v.data(); }, owned));
  for (index_t z0 = 0; z0 < s.nz; z0 += slab) {
    const index_t n = std::min(slab, s.nz - z0);
    source.read(z0, n, dst + static_cast<std::uint64_t>(z0) * slice_bytes);
  }
  return std::unique_ptr<MemoryReader>(new MemoryReader(info, std::move(owned)));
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
