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

namespace {

// One slice's disc: its voxel count, the value of rank ⌊percentile · (n − 1)⌋ and of rank ⌊(n − 1) / 2⌋ among its
// values in increasing order (what std::nth_element gives), from a count of the 65 536 values: O(voxels + 65 536),
// against the two selections' ~6 passes over a copy of the disc.
struct DiscStats {
  index_t voxels = 0;
  double percentile = 0, median = 0;
};
DiscStats disc_stats(VolumeView<const std::uint16_t> v, MaskView disc, index_t i, double percentile) {
  std::vector<std::uint32_t> count(65536, 0);
  DiscStats st;
  for (index_t j = 0; j < v.ny(); ++j) {
    const std::uint16_t* row = v.row(i, j);
    const std::uint8_t* in = disc.row(i, j);
    for (index_t k = 0; k < v.nx(); ++k)
      if (in[k]) ++count[row[k]], ++st.voxels;
  }
  if (st.voxels == 0) return st;
  const auto q = static_cast<std::uint64_t>(std::floor(percentile * double(st.voxels - 1)));
  const auto mid = static_cast<std::uint64_t>((st.voxels - 1) / 2);
  std::uint64_t below = 0;  // values smaller than the current one
  bool have_q = false;
  for (std::size_t g = 0; g < count.size(); ++g) {
    const std::uint64_t upto = below + count[g];
    if (!have_q && q < upto) st.percentile = double(g), have_q = true;
    if (mid < upto) {
      st.median = double(g);
      break;
    }
    below = upto;
  }
  return st;
}

}  // namespace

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
  index_t k0 = -1, k1 = -1;      // the slab's run
  const index_t slab = 16;
  std::vector<DiscStats> stats(static_cast<std::size_t>(slab));
  io::SlabBufferU16 buffer;
  for (index_t z0 = 0; z0 < sh.nz; z0 += slab) {
    const index_t n = std::min(slab, sh.nz - z0);
    const VolumeView<const std::uint16_t> v = buffer.read(reader, z0, n);
    // the discs of the slab's slices: mask_tube's bore (radial distance < inner − margin), row intervals
    Mask disc(v.shape());
    std::fill_n(disc.data(), disc.size(), std::uint8_t{1});
    if (tube) mask_tube(*tube, o.disc_margin_vox, disc.view(), z0);
    // each slice's statistics at once (one slice per thread), then the slices in order as they were read
#pragma omp parallel for schedule(static)
    for (index_t i = 0; i < n; ++i) stats[std::size_t(i)] = disc_stats(v, disc.view(), i, o.percentile);
    bool done = false;
    for (index_t i = 0; i < n && !done; ++i) {
      const index_t z = z0 + i;
      const DiscStats& st = stats[std::size_t(i)];
      n_disc.push_back(st.voxels);
      if (st.voxels < o.min_disc_voxels) return std::nullopt;
      P.push_back(st.percentile);
      M.push_back(st.median);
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
