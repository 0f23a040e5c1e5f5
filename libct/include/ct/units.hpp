// Unit conversions shared by the stages: the DEM works in SI, its interfaces and the tables in mm; angles are computed
// in radians and reported in degrees.
#pragma once
#include <numbers>

namespace ct {
inline constexpr double kMm = 1e-3;                           // metres per millimetre
inline constexpr double kRad2Deg = 180.0 / std::numbers::pi;  // degrees per radian
}  // namespace ct
