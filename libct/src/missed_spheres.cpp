#include "ct/missed_spheres.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/core.h>

#include "ct/error.hpp"
#include "gaussian_blur.hpp"

namespace ct {

void ResidualBlobOptions::validate() const {
  auto positive = [](double v, const char* name) {
    if (!(std::isfinite(v) && v > 0)) throw ParameterError(fmt::format("residual_blobs: {} = {} must be > 0", name, v));
  };
  positive(edge_sigma_vox, "edge_sigma_vox");
  positive(smooth_sigma_vox, "smooth_sigma_vox");
  positive(min_fraction, "min_fraction");
  if (!(std::isfinite(margin_vox) && margin_vox >= 0))
    throw ParameterError(fmt::format("residual_blobs: margin_vox = {} must be ≥ 0", margin_vox));
}

std::vector<Eigen::Vector3d> residual_blobs(VolumeView<const std::uint16_t> grey, MaskView excluded,
                                            std::span<const FittedBall> balls, double background_level,
                                            double contrast, const ResidualBlobOptions& o) {
  o.validate();
  if (!(std::isfinite(contrast) && contrast > 0) || !std::isfinite(background_level))
    throw ParameterError(fmt::format("residual_blobs: background {} and contrast {} (must be finite, contrast > 0)",
                                     background_level, contrast));
  if (excluded.size() && !(excluded.shape() == grey.shape()))
    throw ParameterError(fmt::format("residual_blobs: the excluded mask has shape {}, the crop {}",
                                     to_string(excluded.shape()), to_string(grey.shape())));
  const index_t nz = grey.nz(), ny = grey.ny(), nx = grey.nx();
  const Offset lo = grey.offset();
  std::vector<float> rho(static_cast<std::size_t>(grey.size()), 0.0f);
  const double reach = 4.0 * o.edge_sigma_vox;  // Φ(−4) ≈ 3e−5: beyond it a ball adds nothing
  std::vector<const FittedBall*> near;  // the balls whose blur reaches the row
  for (index_t i = 0; i < nz; ++i)
    for (index_t j = 0; j < ny; ++j) {
      const double y = double(j + lo.y), z = double(i + lo.z);
      near.clear();
      for (const FittedBall& b : balls) {
        const double out = b.radius_vox + reach, dy = y - b.centre_vox.y(), dz = z - b.centre_vox.z();
        if (dy * dy + dz * dz < out * out) near.push_back(&b);
      }
      for (index_t k = 0; k < nx; ++k) {
        if (excluded.size() && excluded(i, j, k)) continue;
        const Eigen::Vector3d x(double(k + lo.x), y, z);
        double f = 0;
        for (const FittedBall* b : near) {
          const double d2 = (x - b->centre_vox).squaredNorm(), out = b->radius_vox + reach;
          if (d2 >= out * out) continue;  // beyond the ball's blur
          const double s = std::sqrt(d2) - b->radius_vox;
          if (s <= -reach) {  // deep inside: the model saturates
            f = 1;
            break;
          }
          f += 0.5 * std::erfc(s / (o.edge_sigma_vox * std::sqrt(2.0)));
        }
        rho[(i * ny + j) * nx + k] = float(double(grey(i, j, k)) - background_level - contrast * std::min(1.0, f));
      }
    }
  // the matched filter
  detail::gaussian_blur(rho, nz, ny, nx, o.smooth_sigma_vox);
  // seeds: local maxima above the line, away from the fitted spheres
  const float line = float(o.min_fraction * contrast);
  std::vector<Eigen::Vector3d> seeds;
  for (index_t i = 0; i < nz; ++i)
    for (index_t j = 0; j < ny; ++j)
      for (index_t k = 0; k < nx; ++k) {
        const index_t v = (i * ny + j) * nx + k;
        if (rho[v] < line) continue;
        bool peak = true;
        for (index_t di = -1; di <= 1 && peak; ++di)
          for (index_t dj = -1; dj <= 1 && peak; ++dj)
            for (index_t dk = -1; dk <= 1 && peak; ++dk) {
              const index_t a = i + di, b = j + dj, c = k + dk;
              if ((di == 0 && dj == 0 && dk == 0) || a < 0 || b < 0 || c < 0 || a >= nz || b >= ny || c >= nx) continue;
              const index_t u = (a * ny + b) * nx + c;
              peak = rho[u] < rho[v] || (rho[u] == rho[v] && u > v);  // ties: the first in raster order
            }
        if (!peak) continue;
        const Eigen::Vector3d x(double(k + lo.x), double(j + lo.y), double(i + lo.z));
        const bool away = std::all_of(balls.begin(), balls.end(), [&](const FittedBall& b) {
          return (x - b.centre_vox).norm() > b.radius_vox + o.margin_vox;
        });
        if (away) seeds.push_back(x);
      }
  return seeds;
}

}  // namespace ct
