#include "ct/crops.hpp"

#include <algorithm>
#include <deque>
#include <numeric>

#include <fmt/core.h>

#include "ct/error.hpp"

namespace ct {

std::pair<Offset, Shape> crop_box(const RunLabels& rl, std::uint32_t label, index_t pad) {
  const ComponentStats& c = rl.component(label);
  const Offset lo{std::max<index_t>(0, c.box_lo.z - pad), std::max<index_t>(0, c.box_lo.y - pad),
                  std::max<index_t>(0, c.box_lo.x - pad)};
  const Offset hi{std::min(rl.shape.nz, c.box_hi.z + pad), std::min(rl.shape.ny, c.box_hi.y + pad),
                  std::min(rl.shape.nx, c.box_hi.x + pad)};
  return {lo, Shape{hi.z - lo.z, hi.y - lo.y, hi.x - lo.x}};
}

namespace {

// Along one line of n values at stride s: v ← 1 where some 1 lies within r steps. Two sweeps with the distance to
// the last 1 seen; `tmp` holds n entries.
void dilate_line(std::uint8_t* p, index_t n, index_t s, index_t r, std::vector<index_t>& tmp) {
  constexpr index_t far = std::numeric_limits<index_t>::max() / 4;
  index_t last = -far;
  for (index_t i = 0; i < n; ++i) {
    if (p[i * s]) last = i;
    tmp[i] = i - last;
  }
  last = far;
  for (index_t i = n - 1; i >= 0; --i) {
    if (p[i * s]) last = i;
    p[i * s] = std::min(tmp[i], last - i) <= r;
  }
}

}  // namespace

void dilate_cube(VolumeView<std::uint8_t> m, index_t r) {
  if (r <= 0 || m.size() == 0) return;
  const index_t nz = m.nz(), ny = m.ny(), nx = m.nx();
  std::vector<index_t> tmp(std::max({nz, ny, nx}));
  for (index_t i = 0; i < nz; ++i)
    for (index_t j = 0; j < ny; ++j) dilate_line(m.row(i, j), nx, 1, r, tmp);
  for (index_t i = 0; i < nz; ++i)
    for (index_t k = 0; k < nx; ++k) dilate_line(m.row(i, 0) + k, ny, m.stride_y(), r, tmp);
  for (index_t j = 0; j < ny; ++j)
    for (index_t k = 0; k < nx; ++k) dilate_line(m.row(0, j) + k, nz, m.stride_z(), r, tmp);
}

namespace {

struct Slab {
  index_t z0, n;
  Volume<std::uint16_t> v;
};

ParticleCrop cut(const std::deque<Slab>& window, const RunLabels& rl, std::uint32_t label, const CropOptions& o,
                 const Spacing& spacing) {
  const auto [lo, sh] = crop_box(rl, label, o.pad_vox);
  ParticleCrop c;
  c.label = label;
  c.touches_border = [&] {
    const ComponentStats& s = rl.component(label);
    return s.box_lo.z - o.pad_vox < 0 || s.box_lo.y - o.pad_vox < 0 || s.box_lo.x - o.pad_vox < 0 ||
           s.box_hi.z + o.pad_vox > rl.shape.nz || s.box_hi.y + o.pad_vox > rl.shape.ny ||
           s.box_hi.x + o.pad_vox > rl.shape.nx;
  }();
  c.grey = Volume<std::uint16_t>::uninitialized(sh, spacing, lo);
  for (const Slab& s : window) {
    const index_t z_begin = std::max(lo.z, s.z0), z_end = std::min(lo.z + sh.nz, s.z0 + s.n);
    for (index_t z = z_begin; z < z_end; ++z)
      for (index_t j = 0; j < sh.ny; ++j)
        std::copy_n(s.v.view().row(z - s.z0, lo.y + j) + lo.x, sh.nx, c.grey.view().row(z - lo.z, j));
  }
  // own / foreign painted straight from the runs (no label volume of the box: 4 bytes per voxel less).
  c.own = Mask(sh, spacing, lo);
  c.foreign = Mask(sh, spacing, lo);
  for (index_t i = 0; i < sh.nz; ++i)
    for (index_t j = 0; j < sh.ny; ++j) {
      std::uint8_t* own = c.own.view().row(i, j);
      std::uint8_t* foreign = c.foreign.view().row(i, j);
      for (const LabelRun& run : rl.row_runs(lo.z + i, lo.y + j)) {
        const index_t b = std::max<index_t>(run.x_begin, lo.x), e = std::min<index_t>(run.x_end, lo.x + sh.nx);
        if (b >= e) continue;
        std::fill(run.label == label ? own + (b - lo.x) : foreign + (b - lo.x),
                  run.label == label ? own + (e - lo.x) : foreign + (e - lo.x), std::uint8_t{1});
      }
    }
  dilate_cube(c.foreign.view(), o.foreign_reach_vox);
  return c;
}

}  // namespace

void for_each_crop(io::SlabReader& reader, const RunLabels& rl, const CropOptions& o,
                   const std::function<void(std::vector<ParticleCrop>&)>& fn) {
  const io::VolumeInfo& info = reader.info();
  if (!(info.shape == rl.shape))
    throw ParameterError(fmt::format("crops: '{}' has shape {} but the labels {}", info.source,
                                     to_string(info.shape), to_string(rl.shape)));
  if (o.pad_vox < 0 || o.foreign_reach_vox < 0 || o.slab_slices < 1 || o.max_batch < 1)
    throw ParameterError(fmt::format("crops: pad_vox {}, foreign_reach_vox {} must be ≥ 0, slab_slices {} and "
                                     "max_batch {} ≥ 1", o.pad_vox, o.foreign_reach_vox, o.slab_slices, o.max_batch));
  const index_t n = rl.n_components;
  if (n == 0) return;
  // Boxes by first slice (to drop slices no open box needs) and by last slice (to know when a box is complete).
  std::vector<std::uint32_t> by_lo(static_cast<std::size_t>(n)), by_hi;
  std::iota(by_lo.begin(), by_lo.end(), 1u);
  std::vector<index_t> z_lo(n + 1), z_hi(n + 1);
  for (std::uint32_t l = 1; l <= n; ++l) {
    const auto [lo, sh] = crop_box(rl, l, o.pad_vox);
    z_lo[l] = lo.z;
    z_hi[l] = lo.z + sh.nz;
  }
  by_hi = by_lo;
  std::stable_sort(by_lo.begin(), by_lo.end(), [&](auto a, auto b) { return z_lo[a] < z_lo[b]; });
  std::stable_sort(by_hi.begin(), by_hi.end(), [&](auto a, auto b) { return z_hi[a] < z_hi[b]; });
  std::vector<char> done(n + 1, 0);
  std::size_t next_hi = 0, first_open = 0;  // into by_hi / by_lo
  std::deque<Slab> window;
  for (index_t z0 = 0; z0 < info.shape.nz && next_hi < by_hi.size(); z0 += o.slab_slices) {
    const index_t m = std::min(o.slab_slices, info.shape.nz - z0);
    while (first_open < by_lo.size() && done[by_lo[first_open]]) ++first_open;
    const index_t keep_from = first_open < by_lo.size() ? z_lo[by_lo[first_open]] : info.shape.nz;
    if (z0 + m <= keep_from) continue;  // no box needs these slices
    window.push_back({z0, m, io::read_slab_u16(reader, z0, m)});
    std::vector<std::uint32_t> ready;
    while (next_hi < by_hi.size() && z_hi[by_hi[next_hi]] <= z0 + m) ready.push_back(by_hi[next_hi++]);
    std::sort(ready.begin(), ready.end());
    for (std::size_t b = 0; b < ready.size(); b += o.max_batch) {
      const std::size_t e = std::min(ready.size(), b + o.max_batch);
      std::vector<ParticleCrop> batch(e - b);
#pragma omp parallel for schedule(dynamic)
      for (std::size_t i = b; i < e; ++i) batch[i - b] = cut(window, rl, ready[i], o, info.spacing);
      fn(batch);
      for (std::size_t i = b; i < e; ++i) done[ready[i]] = 1;
    }
    while (first_open < by_lo.size() && done[by_lo[first_open]]) ++first_open;
    const index_t need_from = first_open < by_lo.size() ? z_lo[by_lo[first_open]] : info.shape.nz;
    while (!window.empty() && window.front().z0 + window.front().n <= need_from) window.pop_front();
  }
}

}  // namespace ct
