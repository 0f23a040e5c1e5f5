#include "ct/volume.hpp"

#include <fmt/core.h>

namespace ct {

std::string to_string(const Shape& s) {
  return fmt::format("({}, {}, {})", s.nz, s.ny, s.nx);
}

std::string_view dtype_name(DType t) {
  switch (t) {
    case DType::u8: return "uint8";
    case DType::u16: return "uint16";
    case DType::u32: return "uint32";
    case DType::f32: return "float32";
  }
  return "?";
}

DType parse_dtype(std::string_view n) {
  if (n == "uint8" || n == "u8") return DType::u8;
  if (n == "uint16" || n == "u16") return DType::u16;
  if (n == "uint32" || n == "u32") return DType::u32;
  if (n == "float32" || n == "f32" || n == "float") return DType::f32;
  throw ParameterError("unknown dtype '" + std::string(n) + "' (expected uint8, uint16, uint32 or float32)");
}

std::size_t dtype_size(DType t) {
  switch (t) {
    case DType::u8: return 1;
    case DType::u16: return 2;
    case DType::u32: return 4;
    case DType::f32: return 4;
  }
  return 0;
}

DType dtype_of_any(const AnyVolume& v) {
  return std::visit([](const auto& x) { return dtype_of<typename std::decay_t<decltype(x)>::value_type>::value; }, v);
}
Shape shape_of_any(const AnyVolume& v) {
  return std::visit([](const auto& x) { return x.shape(); }, v);
}

}  // namespace ct
