// Neighbour search for the DEM: a cell list over bounding spheres with a skin (a Verlet list).
//
// Returns every pair (i, j), i < j, with |x_i − x_j| < rb_i + rb_j + skin, sorted by (i, j). Cells are boxes of
// edge at least max(2 max rb + skin, 1e-12) over the particles' bounding box (coarsened, halving the counts per
// axis, until there are at most 8 n + 64 cells); each particle looks at the 27 cells around it.
// ParameterError when rb and x differ in size or a position is not finite.
// The per-particle searches run in parallel (OpenMP); the result is concatenated in i order, so it is identical for
// any thread count. Units are the caller's (metres in the DEM).
#pragma once
#include <cstdint>
#include <utility>
#include <vector>

#include <Eigen/Dense>

namespace ct::dem {

std::vector<std::pair<std::int64_t, std::int64_t>> neighbor_pairs(const std::vector<Eigen::Vector3d>& x,
                                                                  const std::vector<double>& rb, double skin);

}  // namespace ct::dem
