// Volume<T>: a dense 3D array of shape (nz, ny, nx), x the fastest axis in memory, with its voxel spacing in mm per
// axis (anisotropic allowed) and its offset in the coordinates of the volume it was cropped from.
// VolumeView<T>: a cheap, non-owning, possibly strided window into a Volume (a crop), with the same accessors.
//
// Conventions (fixed for the whole library):
//   * voxel [i, j, k] (i along z, j along y, k along x) is centred at (x, y, z) = (k, j, i) in voxel units;
//     a crop's voxel [i, j, k] is voxel [i + offset.z, j + offset.y, k + offset.x] of its parent.
//   * all indices and sizes are std::int64_t (index_t): volumes may exceed 2^31 voxels.
//   * masks are Volume<std::uint8_t> holding 0 (background) or 1 (foreground).
#pragma once
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <memory>
#include <new>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <variant>

#include "ct/error.hpp"

namespace ct {

using index_t = std::int64_t;

struct Shape {
  index_t nz = 0, ny = 0, nx = 0;
  constexpr index_t size() const { return nz * ny * nx; }
  constexpr bool empty() const { return size() == 0; }
  constexpr bool operator==(const Shape&) const = default;
};

struct Spacing {
  double z_mm = 1.0, y_mm = 1.0, x_mm = 1.0;
  static constexpr Spacing isotropic(double mm) { return {mm, mm, mm}; }
  constexpr bool is_isotropic() const { return z_mm == y_mm && y_mm == x_mm; }
  constexpr bool operator==(const Spacing&) const = default;
};

struct Offset {
  index_t z = 0, y = 0, x = 0;
  constexpr bool operator==(const Offset&) const = default;
};

std::string to_string(const Shape& s);  // "(nz, ny, nx)"

// The element types a volume file may hold.
enum class DType { u8, u16, u32, f32 };
std::string_view dtype_name(DType t);         // "uint8", "uint16", "uint32", "float32"
// Accepts the names above (and u8/u16/u32/f32, float); throws ParameterError for any other.
DType parse_dtype(std::string_view name);
std::size_t dtype_size(DType t);              // bytes per element: 1, 2, 4, 4

template <class T> struct dtype_of;
template <> struct dtype_of<std::uint8_t> { static constexpr DType value = DType::u8; };
template <> struct dtype_of<std::uint16_t> { static constexpr DType value = DType::u16; };
template <> struct dtype_of<std::uint32_t> { static constexpr DType value = DType::u32; };
template <> struct dtype_of<float> { static constexpr DType value = DType::f32; };

template <class T>
class VolumeView {
 public:
  VolumeView() = default;
  VolumeView(T* data, Shape shape, index_t stride_y, index_t stride_z, Spacing spacing = {}, Offset offset = {})
      : data_(data), shape_(shape), stride_y_(stride_y), stride_z_(stride_z), spacing_(spacing), offset_(offset) {}
  // A const view from a mutable one.
  template <class U, class = std::enable_if_t<std::is_same_v<const U, T> && !std::is_same_v<U, T>>>
  VolumeView(const VolumeView<U>& o)
      : VolumeView(o.data(), o.shape(), o.stride_y(), o.stride_z(), o.spacing(), o.offset()) {}

  T* data() const { return data_; }
  const Shape& shape() const { return shape_; }
  index_t nz() const { return shape_.nz; }
  index_t ny() const { return shape_.ny; }
  index_t nx() const { return shape_.nx; }
  index_t size() const { return shape_.size(); }
  index_t stride_y() const { return stride_y_; }
  index_t stride_z() const { return stride_z_; }
  const Spacing& spacing() const { return spacing_; }
  const Offset& offset() const { return offset_; }
  bool contiguous() const { return stride_y_ == shape_.nx && stride_z_ == shape_.nx * shape_.ny; }

  // Element [i, j, k] (z, y, x); no bounds check (in_bounds tests).
  T& operator()(index_t i, index_t j, index_t k) const { return data_[i * stride_z_ + j * stride_y_ + k]; }
  T* row(index_t i, index_t j) const { return data_ + i * stride_z_ + j * stride_y_; }
  bool in_bounds(index_t i, index_t j, index_t k) const {
    return i >= 0 && j >= 0 && k >= 0 && i < shape_.nz && j < shape_.ny && k < shape_.nx;
  }

  // A window [lo, lo + shape) of this view; throws ParameterError when it does not fit.
  VolumeView crop(Offset lo, Shape s) const {
    if (lo.z < 0 || lo.y < 0 || lo.x < 0 || s.nz < 0 || s.ny < 0 || s.nx < 0 || lo.z + s.nz > shape_.nz ||
        lo.y + s.ny > shape_.ny || lo.x + s.nx > shape_.nx)
      throw ParameterError("crop " + to_string(s) + " at (" + std::to_string(lo.z) + ", " + std::to_string(lo.y) +
                           ", " + std::to_string(lo.x) + ") does not fit in a volume of shape " + to_string(shape_));
    return VolumeView(data_ + lo.z * stride_z_ + lo.y * stride_y_ + lo.x, s, stride_y_, stride_z_, spacing_,
                      {offset_.z + lo.z, offset_.y + lo.y, offset_.x + lo.x});
  }
  // Slices [z0, z0 + n) along z.
  VolumeView slab(index_t z0, index_t n) const { return crop({z0, 0, 0}, {n, shape_.ny, shape_.nx}); }

  template <class F>
  void for_each(F&& f) const {  // f(value&) in memory order
    for (index_t i = 0; i < shape_.nz; ++i)
      for (index_t j = 0; j < shape_.ny; ++j) {
        T* r = row(i, j);
        for (index_t k = 0; k < shape_.nx; ++k) f(r[k]);
      }
  }

 private:
  T* data_ = nullptr;
  Shape shape_{};
  index_t stride_y_ = 0, stride_z_ = 0;
  Spacing spacing_{};
  Offset offset_{};
};

template <class T>
class Volume {
  static_assert(std::is_trivially_copyable_v<T>);

 public:
  using value_type = T;
  Volume() = default;
  // Zero-filled volume. Every constructor: ParameterError for a negative extent, ResourceError when the memory
  // cannot be allocated (the message gives the shape and GiB).
  explicit Volume(Shape shape, Spacing spacing = {}, Offset offset = {}) : Volume(uninitialized(shape, spacing, offset)) {
    if (size() > 0) std::memset(static_cast<void*>(buf_.get()), 0, static_cast<std::size_t>(size()) * sizeof(T));
  }
  Volume(Shape shape, T fill, Spacing spacing = {}, Offset offset = {})
      : Volume(uninitialized(shape, spacing, offset)) {
    std::fill_n(buf_.get(), size(), fill);
  }
  // Storage is allocated but not touched (pages are committed by whoever writes them first).
  static Volume uninitialized(Shape shape, Spacing spacing = {}, Offset offset = {}) {
    if (shape.nz < 0 || shape.ny < 0 || shape.nx < 0)
      throw ParameterError("volume shape " + to_string(shape) + " has a negative extent");
    Volume v;
    v.shape_ = shape;
    v.spacing_ = spacing;
    v.offset_ = offset;
    if (shape.size() > 0) {
      v.buf_.reset(new (std::nothrow) T[static_cast<std::size_t>(shape.size())]);
      if (!v.buf_)
        throw ResourceError("cannot allocate a volume of shape " + to_string(shape) + " (" +
                            std::to_string(static_cast<double>(shape.size()) * sizeof(T) / (1u << 30)) + " GiB)");
    }
    return v;
  }
  // A contiguous copy of any view (a crop becomes a volume of its own, keeping its offset and spacing); elements are
  // converted by static_cast<T> (no rounding or clamping).
  template <class U>
  static Volume copy_of(const VolumeView<U>& v) {
    Volume out = uninitialized(v.shape(), v.spacing(), v.offset());
    for (index_t i = 0; i < v.nz(); ++i)
      for (index_t j = 0; j < v.ny(); ++j) {
        const U* src = v.row(i, j);
        T* dst = out.row(i, j);
        for (index_t k = 0; k < v.nx(); ++k) dst[k] = static_cast<T>(src[k]);
      }
    return out;
  }

  Volume(Volume&&) noexcept = default;
  Volume& operator=(Volume&&) noexcept = default;
  Volume(const Volume& o) : Volume(copy_of(o.view())) {}
  Volume& operator=(const Volume& o) {
    if (this != &o) *this = copy_of(o.view());
    return *this;
  }

  T* data() { return buf_.get(); }
  const T* data() const { return buf_.get(); }
  T* begin() { return buf_.get(); }
  T* end() { return buf_.get() + size(); }
  const T* begin() const { return buf_.get(); }
  const T* end() const { return buf_.get() + size(); }
  const Shape& shape() const { return shape_; }
  index_t nz() const { return shape_.nz; }
  index_t ny() const { return shape_.ny; }
  index_t nx() const { return shape_.nx; }
  index_t size() const { return shape_.size(); }
  std::size_t bytes() const { return static_cast<std::size_t>(size()) * sizeof(T); }
  const Spacing& spacing() const { return spacing_; }
  void set_spacing(Spacing s) { spacing_ = s; }
  const Offset& offset() const { return offset_; }
  void set_offset(Offset o) { offset_ = o; }

  index_t index(index_t i, index_t j, index_t k) const { return (i * shape_.ny + j) * shape_.nx + k; }
  T& operator()(index_t i, index_t j, index_t k) { return buf_[index(i, j, k)]; }
  const T& operator()(index_t i, index_t j, index_t k) const { return buf_[index(i, j, k)]; }
  T& operator[](index_t n) { return buf_[n]; }
  const T& operator[](index_t n) const { return buf_[n]; }
  T* row(index_t i, index_t j) { return buf_.get() + index(i, j, 0); }
  const T* row(index_t i, index_t j) const { return buf_.get() + index(i, j, 0); }
  bool in_bounds(index_t i, index_t j, index_t k) const {
    return i >= 0 && j >= 0 && k >= 0 && i < shape_.nz && j < shape_.ny && k < shape_.nx;
  }

  VolumeView<T> view() { return {data(), shape_, shape_.nx, shape_.nx * shape_.ny, spacing_, offset_}; }
  VolumeView<const T> view() const { return {data(), shape_, shape_.nx, shape_.nx * shape_.ny, spacing_, offset_}; }
  operator VolumeView<T>() { return view(); }
  operator VolumeView<const T>() const { return view(); }
  VolumeView<T> crop(Offset lo, Shape s) { return view().crop(lo, s); }
  VolumeView<const T> crop(Offset lo, Shape s) const { return view().crop(lo, s); }

 private:
  std::unique_ptr<T[]> buf_;
  Shape shape_{};
  Spacing spacing_{};
  Offset offset_{};
};

using Mask = Volume<std::uint8_t>;
using MaskView = VolumeView<const std::uint8_t>;

// A volume of any of the file element types, as a reader delivers it.
using AnyVolume = std::variant<Volume<std::uint8_t>, Volume<std::uint16_t>, Volume<std::uint32_t>, Volume<float>>;
DType dtype_of_any(const AnyVolume& v);
Shape shape_of_any(const AnyVolume& v);

}  // namespace ct
