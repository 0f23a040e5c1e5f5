// Private helper of the seed finders (missed_spheres.cpp, junction_seeds.cpp): a box of floats smoothed in place
// by the separable Gaussian of σ voxels, weights normalised to 1, truncated at ⌈3σ⌉, zero beyond the box's faces.
// Memory: one line of doubles. Deterministic (no threads inside).
#pragma once
#include <algorithm>
#include <cmath>
#include <vector>

#include "ct/volume.hpp"

namespace ct::detail {

// One pass along the axis of stride `step` (n samples a line, `lines` lines, each line's first sample at
// line_start(l)).
template <class Start>
void blur_axis(std::vector<float>& v, index_t n, index_t step, index_t lines, Start&& line_start,
               const std::vector<double>& w) {
  const index_t h = index_t(w.size() / 2);
  std::vector<double> line(static_cast<std::size_t>(n));
  for (index_t l = 0; l < lines; ++l) {
    const index_t s = line_start(l);
    for (index_t a = 0; a < n; ++a) line[a] = v[s + a * step];
    for (index_t a = 0; a < n; ++a) {
      double acc = 0;
      for (index_t k = std::max<index_t>(0, a - h); k <= std::min(n - 1, a + h); ++k) acc += w[k - a + h] * line[k];
      v[s + a * step] = float(acc);
    }
  }
}

// v holds the box [nz][ny][nx], x fastest.
inline void gaussian_blur(std::vector<float>& v, index_t nz, index_t ny, index_t nx, double sigma_vox) {
  const index_t h = index_t(std::ceil(3.0 * sigma_vox));
  std::vector<double> w(static_cast<std::size_t>(2 * h + 1));
  double sum = 0;
  for (index_t a = -h; a <= h; ++a) sum += w[a + h] = std::exp(-0.5 * double(a * a) / (sigma_vox * sigma_vox));
  for (double& x : w) x /= sum;
  blur_axis(v, nx, 1, nz * ny, [&](index_t l) { return l * nx; }, w);
  blur_axis(v, ny, nx, nz * nx, [&](index_t l) { return (l / nx) * ny * nx + l % nx; }, w);
  blur_axis(v, nz, ny * nx, ny * nx, [&](index_t l) { return l; }, w);
}

}  // namespace ct::detail
