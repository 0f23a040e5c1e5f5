// The floor: found from the bottom slices' grey statistic; see floor.hpp.
#include "ct/floor.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "ct/error.hpp"

namespace ct {

void FloorOptions::validate() const {
  if (search_slices < 0) throw ParameterError(fmt::format("floor search_slices = {} must be ≥ 0", search_slices));
  if (!(percentile > 0 && percentile <= 0.5))
    throw ParameterError(fmt::format("floor percentile = {} must be in (0, 0.5]", percentile));
  if (!(std::isfinite(disc_margin_vox) && disc_margin_vox >= 0))
    throw ParameterError(fmt::format("floor disc_margin_vox = {} must be finite and ≥ 0", disc_margin_vox));
  if (edge_window_vox < 1) throw ParameterError(fmt::format("floor edge_window_vox = {} must be ≥ 1", edge_window_vox));
  if (min_disc_voxels < 1) throw ParameterError(fmt::format("floor min_disc_voxels = {} must be ≥ 1", min_disc_voxels));
}

std::optional<FloorFit> find_floor(io::SlabReader& reader, std::uint16_t threshold, const TubeFit* tube,
                                   const FloorOptions& o) {
  o.validate();
  const io::VolumeInfo& info = reader.info();
  if (info.dtype != DType::u16 && info.dtype != DType::u8)
    throw InputError(fmt::format("'{}' holds {} voxels; floor detection takes 8- or 16-bit integer CT data",
                                 info.source, dtype_name(info.dtype)));
  const Shape sh = info.shape;
  if (sh.empty()) return std::nullopt;
  const index_t search = std::min(sh.nz, o.search_slices > 0 ? o.search_slices : std::max<index_t>(16, sh.nz / 10));
  const index_t w = o.edge_window_vox;
  const double limit = tube ? tube->inner_radius_vox - o.disc_margin_vox : 0.0;
  if (tube && !(limit > 0))
    throw ParameterError(fmt::format("floor disc_margin_vox = {} leaves no disc inside the tube's inner radius {:.4g}",
                                     o.disc_margin_vox, tube->inner_radius_vox));

  std::vector<double> P;         // the disc's percentile per slice read
  std::vector<double> M;         // and its median
  std::vector<index_t> n_disc;   // its voxels
  std::vector<std::uint16_t> vals;
  index_t k0 = -1, k1 = -1;      // the slab's run
  const index_t slab = 16;
  for (index_t z0 = 0; z0 < sh.nz; z0 += slab) {
    const index_t n = std::min(slab, sh.nz - z0);
    const Volume<std::uint16_t> v = io::read_slab_u16(reader, z0, n);
    // the discs of the slab's slices: mask_tube's bore (radial distance < inner − margin), row intervals
    Mask disc(v.shape());
    std::fill_n(disc.data(), disc.size(), std::uint8_t{1});
    if (tube) mask_tube(*tube, o.disc_margin_vox, disc.view(), z0);
    bool done = false;
    for (index_t i = 0; i < n && !done; ++i) {
      const index_t z = z0 + i;
      vals.clear();
      for (index_t j = 0; j < sh.ny; ++j) {
        const std::uint16_t* row = v.view().row(i, j);
        const std::uint8_t* in = disc.view().row(i, j);
        for (index_t k = 0; k < sh.nx; ++k)
          if (in[k]) vals.push_back(row[k]);
      }
      n_disc.push_back(static_cast<index_t>(vals.size()));
      if (static_cast<index_t>(vals.size()) < o.min_disc_voxels) return std::nullopt;
      const std::size_t q = static_cast<std::size_t>(std::floor(o.percentile * double(vals.size() - 1)));
      std::nth_element(vals.begin(), vals.begin() + static_cast<std::ptrdiff_t>(q), vals.end());
      P.push_back(double(vals[q]));
      const std::size_t mid = (vals.size() - 1) / 2;
      std::nth_element(vals.begin() + static_cast<std::ptrdiff_t>(q), vals.begin() + static_cast<std::ptrdiff_t>(mid),
                       vals.end());
      M.push_back(double(vals[mid]));
      const bool is_floor = P.back() > double(threshold);
      if (k0 < 0) {
        if (is_floor) k0 = k1 = z;
        else if (z + 1 >= search) return std::nullopt;  // no slab starts in the bottom slices
      } else if (k1 == z - 1 && is_floor) {
        k1 = z;
      }
      done = k0 >= 0 && z >= k1 + w + 3;  // the run has ended and the slices above it for B are read
    }
    if (done) break;
  }
  if (k0 < 0 || k1 + w + 1 >= sh.nz) return std::nullopt;  // no slab, or no room above it for the edge
  const index_t read = static_cast<index_t>(P.size());
  // F: the plateau (the run's largest value: the blurred faces only lower it); B: the lowest value above the edge
  // (particles resting on the floor only raise it further up)
  const auto top = std::max_element(P.begin() + k0, P.begin() + k1 + 1);
  const double F = *top;
  const double B = *std::min_element(P.begin() + k1 + 1, P.begin() + std::min(k1 + w + 4, read));
  if (!(F > B)) return std::nullopt;
  // the top surface: where the profile crosses the half level going up from the plateau, linearly interpolated
  const double half = 0.5 * (F + B);
  index_t zc = static_cast<index_t>(top - P.begin()) + 1;
  while (zc < read && P[std::size_t(zc)] > half) ++zc;
  if (zc >= read) return std::nullopt;
  const double p0 = P[std::size_t(zc - 1)], p1 = P[std::size_t(zc)];
  FloorFit f;
  f.z_vox = double(zc - 1) + (p0 - half) / (p0 - p1);
  f.bottom_slice = k0;
  f.top_slice = k1;
  f.floor_level = F;
  f.median_level = M[static_cast<std::size_t>(top - P.begin())];
  f.background_level = B;
  f.disc_voxels = n_disc[std::size_t(k1)];
  f.slices_read = read;
  return f;
}

std::uint16_t floor_threshold(std::uint16_t threshold, const TubeFit* tube) {
  if (!tube || !(tube->wall_level > tube->background_level)) return threshold;
  const double mid = 0.5 * (tube->wall_level + tube->background_level);
  return mid < double(threshold) ? static_cast<std::uint16_t>(std::floor(mid)) : threshold;
}

void mask_floor(const FloorFit& floor, double margin_vox, VolumeView<std::uint8_t> slab, index_t z0) {
  if (!(std::isfinite(margin_vox) && margin_vox >= 0))
    throw ParameterError(fmt::format("floor mask margin_vox = {} must be finite and ≥ 0", margin_vox));
  for (index_t i = 0; i < slab.nz(); ++i) {
    if (double(z0 + i) > floor.z_vox + margin_vox) break;
    for (index_t j = 0; j < slab.ny(); ++j) std::fill_n(slab.row(i, j), slab.nx(), std::uint8_t{0});
  }
}

}  // namespace ct
