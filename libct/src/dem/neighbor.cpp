// Cell-list neighbour search; conventions in ct/dem/neighbor.hpp.
#include "ct/dem/neighbor.hpp"

#include <algorithm>
#include <cmath>

#include "ct/error.hpp"

namespace ct::dem {

std::vector<std::pair<std::int64_t, std::int64_t>> neighbor_pairs(const std::vector<Eigen::Vector3d>& x,
                                                                  const std::vector<double>& rb, double skin) {
  const std::int64_t n = static_cast<std::int64_t>(x.size());
  if (rb.size() != x.size()) throw ParameterError("neighbor_pairs: rb and x sizes differ");
  std::vector<std::pair<std::int64_t, std::int64_t>> out;
  if (n < 2) return out;
  double rmax = 0;
  Eigen::Vector3d lo = x[0], hi = x[0];
  for (std::int64_t i = 0; i < n; ++i) {
    if (!x[i].allFinite()) throw ParameterError("neighbor_pairs: particle " + std::to_string(i) + " is not finite");
    rmax = std::max(rmax, rb[i]);
    lo = lo.cwiseMin(x[i]);
    hi = hi.cwiseMax(x[i]);
  }
  const double cell = std::max(2 * rmax + skin, 1e-12);
  std::int64_t nc[3];
  for (int k = 0; k < 3; ++k) nc[k] = std::min<std::int64_t>(static_cast<std::int64_t>((hi[k] - lo[k]) / cell) + 1, 1 << 20);
  // A dense grid is fine while cells ≤ a few × particles; otherwise coarsen (large empty boxes).
  while (nc[0] * nc[1] * nc[2] > 8 * n + 64) {
    for (int k = 0; k < 3; ++k) nc[k] = std::max<std::int64_t>(1, (nc[k] + 1) / 2);
  }
  double csz[3];
  for (int k = 0; k < 3; ++k) csz[k] = std::max(cell, (hi[k] - lo[k]) / static_cast<double>(nc[k]) * (1 + 1e-12));
  auto cell_of = [&](const Eigen::Vector3d& p, int k) {
    return std::min<std::int64_t>(nc[k] - 1, static_cast<std::int64_t>((p[k] - lo[k]) / csz[k]));
  };
  const std::int64_t ncell = nc[0] * nc[1] * nc[2];
  // Counting sort of particles into cells (particles in a cell stay in increasing index order).
  std::vector<std::int64_t> start(ncell + 1, 0), order(n), cid(n);
  for (std::int64_t i = 0; i < n; ++i) {
    cid[i] = (cell_of(x[i], 2) * nc[1] + cell_of(x[i], 1)) * nc[0] + cell_of(x[i], 0);
    ++start[cid[i] + 1];
  }
  for (std::int64_t c = 0; c < ncell; ++c) start[c + 1] += start[c];
  {
    std::vector<std::int64_t> fill(start.begin(), start.end() - 1);
    for (std::int64_t i = 0; i < n; ++i) order[fill[cid[i]]++] = i;
  }
  std::vector<std::vector<std::int64_t>> nb(n);
  auto search = [&](std::int64_t i) {
    const std::int64_t ci[3] = {cell_of(x[i], 0), cell_of(x[i], 1), cell_of(x[i], 2)};
    for (std::int64_t dz = -1; dz <= 1; ++dz)
      for (std::int64_t dy = -1; dy <= 1; ++dy)
        for (std::int64_t dx = -1; dx <= 1; ++dx) {
          const std::int64_t cx = ci[0] + dx, cy = ci[1] + dy, cz = ci[2] + dz;
          if (cx < 0 || cy < 0 || cz < 0 || cx >= nc[0] || cy >= nc[1] || cz >= nc[2]) continue;
          const std::int64_t c = (cz * nc[1] + cy) * nc[0] + cx;
          for (std::int64_t k = start[c]; k < start[c + 1]; ++k) {
            const std::int64_t j = order[k];
            if (j <= i) continue;
            const double lim = rb[i] + rb[j] + skin;
            if ((x[i] - x[j]).squaredNorm() < lim * lim) nb[i].push_back(j);
          }
        }
    std::sort(nb[i].begin(), nb[i].end());
  };
  if (n > 64) {  // below this an OpenMP region costs more than the search
#pragma omp parallel for schedule(dynamic, 16)
    for (std::int64_t i = 0; i < n; ++i) search(i);
  } else {
    for (std::int64_t i = 0; i < n; ++i) search(i);
  }
  for (std::int64_t i = 0; i < n; ++i)
    for (std::int64_t j : nb[i]) out.emplace_back(i, j);
  return out;
}

}  // namespace ct::dem
