#include "ct/crops.hpp"

#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <numeric>

#include <fmt/core.h>
#include <omp.h>

#include "ct/error.hpp"

namespace ct {

std::pair<Offset, Shape> crop_box(const RunLabels& rl, std::uint32_t label, index_t pad) {
  if (label < 1 || label > rl.stats.size())
    throw ParameterError(fmt::format("crop_box: label {} outside 1..{}", label, rl.stats.size()));
  if (pad < 0) throw ParameterError(fmt::format("crop_box: pad_vox {} < 0", pad));
  const ComponentStats& c = rl.component(label);
  const Offset lo{std::max<index_t>(0, c.box_lo.z - pad), std::max<index_t>(0, c.box_lo.y - pad),
                  std::max<index_t>(0, c.box_lo.x - pad)};
  const Offset hi{std::min(rl.shape.nz, c.box_hi.z + pad), std::min(rl.shape.ny, c.box_hi.y + pad),
                  std::min(rl.shape.nx, c.box_hi.x + pad)};
  return {lo, Shape{hi.z - lo.z, hi.y - lo.y, hi.x - lo.x}};
}

namespace {

// Along one line of n values at stride s: v ← 1 where some 1 lies within r steps. Two sweeps with the distance to
// the last 1 seen; `tmp` holds n entries. (Any r; the byte sweeps below need r < 255.)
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

// One line of the forward sweep: g ← (p ? 0 : min(g + 1, 255)), p ← g. Branch-free so that it vectorises.
void forward_line(std::uint8_t* __restrict p, std::uint8_t* __restrict g, index_t nx) {
  for (index_t k = 0; k < nx; ++k) {
    const std::uint8_t inc = static_cast<std::uint8_t>(g[k] + (g[k] < 255));
    const std::uint8_t v = static_cast<std::uint8_t>(inc & static_cast<std::uint8_t>(-(p[k] == 0)));
    g[k] = v;
    p[k] = v;
  }
}

// One line of the backward sweep: g ← (p == 0 ? 0 : min(g + 1, 255)), p ← (min(p, g) ≤ r).
void backward_line(std::uint8_t* __restrict p, std::uint8_t* __restrict g, index_t nx, std::uint8_t r) {
  for (index_t k = 0; k < nx; ++k) {
    const std::uint8_t f = p[k];
    const std::uint8_t inc = static_cast<std::uint8_t>(g[k] + (g[k] < 255));
    const std::uint8_t b = static_cast<std::uint8_t>(inc & static_cast<std::uint8_t>(-(f != 0)));
    g[k] = b;
    p[k] = static_cast<std::uint8_t>(std::min(f, b) <= r);
  }
}

// Dilation along the axis whose consecutive lines (rows of nx values) are `line(0) … line(n − 1)`: forward, each
// value becomes its distance to the last 1 at or before it (0 exactly on the 1s, saturating at 255); backward, the
// distance to the next 1 is carried in `g` and the result is min(forward, backward) ≤ r. Whole lines at a time.
template <class Line>
void dilate_lines(Line line, index_t n, index_t nx, index_t r, std::vector<std::uint8_t>& g) {
  g.assign(static_cast<std::size_t>(nx), 255);
  for (index_t a = 0; a < n; ++a) forward_line(line(a), g.data(), nx);
  std::fill(g.begin(), g.end(), std::uint8_t{255});
  for (index_t a = n - 1; a >= 0; --a) backward_line(line(a), g.data(), nx, static_cast<std::uint8_t>(r));
}

// The y and z sweeps of dilate_cube (the x sweep done already).
void dilate_yz(VolumeView<std::uint8_t> m, index_t r) {
  if (r <= 0 || m.size() == 0) return;
  const index_t nz = m.nz(), ny = m.ny(), nx = m.nx();
  if (r >= 255) {
    std::vector<index_t> tmp(std::max({nz, ny, nx}));  // beyond the byte distances: the strided line sweeps
    for (index_t i = 0; i < nz; ++i)
      for (index_t k = 0; k < nx; ++k) dilate_line(m.row(i, 0) + k, ny, m.stride_y(), r, tmp);
    for (index_t j = 0; j < ny; ++j)
      for (index_t k = 0; k < nx; ++k) dilate_line(m.row(0, j) + k, nz, m.stride_z(), r, tmp);
    return;
  }
  std::vector<std::uint8_t> g;
  for (index_t i = 0; i < nz; ++i) dilate_lines([&](index_t j) { return m.row(i, j); }, ny, nx, r, g);
  for (index_t j = 0; j < ny; ++j) dilate_lines([&](index_t i) { return m.row(i, j); }, nz, nx, r, g);
}

}  // namespace

void dilate_cube(VolumeView<std::uint8_t> m, index_t r) {
  if (r <= 0 || m.size() == 0) return;
  std::vector<index_t> tmp(static_cast<std::size_t>(m.nx()));
  for (index_t i = 0; i < m.nz(); ++i)
    for (index_t j = 0; j < m.ny(); ++j) dilate_line(m.row(i, j), m.nx(), 1, r, tmp);
  dilate_yz(m, r);
}

namespace {

// The whole volume's address range as 16-bit values, of which only the window's slices are backed by memory.
class SliceStore {
 public:
  SliceStore(const io::VolumeInfo& info) : info_(info), plane_(info.shape.ny * info.shape.nx) {
    bytes_ = static_cast<std::size_t>(info.shape.size()) * sizeof(std::uint16_t);
    page_ = static_cast<std::size_t>(sysconf(_SC_PAGESIZE));
    void* p = mmap(nullptr, std::max<std::size_t>(bytes_, 1), PROT_READ | PROT_WRITE,
                   MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
    if (p == MAP_FAILED)
      throw ResourceError(fmt::format("crops: cannot reserve {:.2f} GiB of address space for '{}': {}",
                                      double(bytes_) / (1u << 30), info.source, std::strerror(errno)));
    base_ = static_cast<std::uint16_t*>(p);
  }
  ~SliceStore() { munmap(base_, std::max<std::size_t>(bytes_, 1)); }
  SliceStore(const SliceStore&) = delete;
  SliceStore& operator=(const SliceStore&) = delete;

  void fill(io::SlabReader& reader, index_t z0, index_t n) {
    std::uint16_t* dst = base_ + z0 * plane_;
    // Fault the slab's pages in at once (cheaper than one fault per page in a VM); a kernel without it faults on use.
    const std::size_t page_lo = static_cast<std::size_t>(z0 * plane_) * 2 / page_ * page_;
    const std::size_t page_hi = std::min(bytes_, (static_cast<std::size_t>((z0 + n) * plane_) * 2 + page_ - 1) / page_ * page_);
    if (page_hi > page_lo) madvise(reinterpret_cast<char*>(base_) + page_lo, page_hi - page_lo, MADV_POPULATE_WRITE);
    if (info_.dtype == DType::u16) {
      reader.read(z0, n, dst);
    } else {
      const Volume<std::uint16_t> v = io::read_slab_u16(reader, z0, n);  // widens 8-bit input, refuses others
      std::memcpy(dst, v.data(), v.bytes());
    }
  }
  // Slices below z no longer needed: their whole pages go back to the system.
  void release_below(index_t z) {
    const std::size_t end = static_cast<std::size_t>(z * plane_) * sizeof(std::uint16_t) / page_ * page_;
    if (end <= released_) return;
    madvise(reinterpret_cast<char*>(base_) + released_, end - released_, MADV_DONTNEED);
    released_ = end;
  }
  VolumeView<const std::uint16_t> box(Offset lo, Shape sh) const {
    return {base_ + lo.z * plane_ + lo.y * info_.shape.nx + lo.x, sh, info_.shape.nx, plane_, info_.spacing, lo};
  }

 private:
  const io::VolumeInfo& info_;
  index_t plane_;
  std::size_t bytes_ = 0, page_ = 4096, released_ = 0;
  std::uint16_t* base_ = nullptr;
};

// own / foreign painted straight from the runs (no label volume of the box), into buffers kept between batches.
ParticleCrop cut(const SliceStore& store, const RunLabels& rl, std::uint32_t label, const CropOptions& o,
                 const Spacing& spacing, std::vector<std::uint8_t>& buf) {
  const auto [lo, sh] = crop_box(rl, label, o.pad_vox);
  const ComponentStats& st = rl.component(label);
  ParticleCrop c;
  c.label = label;
  c.touches_border = lo.z > st.box_lo.z - o.pad_vox || lo.y > st.box_lo.y - o.pad_vox ||
                     lo.x > st.box_lo.x - o.pad_vox || lo.z + sh.nz < st.box_hi.z + o.pad_vox ||
                     lo.y + sh.ny < st.box_hi.y + o.pad_vox || lo.x + sh.nx < st.box_hi.x + o.pad_vox;
  c.grey = store.box(lo, sh);
  const index_t n = sh.size();
  buf.assign(static_cast<std::size_t>(2 * n), 0);  // no reallocation once the buffer has grown to the largest box
  c.own = VolumeView<std::uint8_t>(buf.data(), sh, sh.nx, sh.nx * sh.ny, spacing, lo);
  c.foreign = VolumeView<std::uint8_t>(buf.data() + n, sh, sh.nx, sh.nx * sh.ny, spacing, lo);
  for (index_t i = 0; i < sh.nz; ++i)
    for (index_t j = 0; j < sh.ny; ++j) {
      std::uint8_t* own = c.own.row(i, j);
      std::uint8_t* foreign = c.foreign.row(i, j);
      for (const LabelRun& run : rl.row_runs(lo.z + i, lo.y + j)) {
        const index_t b = std::max<index_t>(run.x_begin, lo.x), e = std::min<index_t>(run.x_end, lo.x + sh.nx);
        if (b >= e) continue;
        if (run.label == label) {
          std::fill(own + (b - lo.x), own + (e - lo.x), std::uint8_t{1});
        } else {  // dilated along x as painted (the run's part inside the box grown by the reach, kept in the box)
          const index_t fb = std::max(lo.x, b - o.foreign_reach_vox), fe = std::min(lo.x + sh.nx, e + o.foreign_reach_vox);
          std::fill(foreign + (fb - lo.x), foreign + (fe - lo.x), std::uint8_t{1});
        }
      }
    }
  dilate_yz(c.foreign, o.foreign_reach_vox);
  return c;
}

}  // namespace

void for_each_crop(io::SlabReader& reader, const RunLabels& rl, const CropOptions& o,
                   const std::function<void(std::vector<ParticleCrop>&)>& fn) {
  const io::VolumeInfo& info = reader.info();
  if (!(info.shape == rl.shape))
    throw ParameterError(fmt::format("crops: '{}' has shape {} but the labels {}", info.source,
                                     to_string(info.shape), to_string(rl.shape)));
  if (o.pad_vox < 0 || o.foreign_reach_vox < 0 || o.slab_slices < 1)
    throw ParameterError(fmt::format("crops: pad_vox {}, foreign_reach_vox {} must be ≥ 0, slab_slices {} ≥ 1",
                                     o.pad_vox, o.foreign_reach_vox, o.slab_slices));
  const index_t n = rl.n_components;
  if (n == 0) return;
  const std::size_t max_batch =
      o.max_batch > 0 ? o.max_batch : static_cast<std::size_t>(std::max(2, 2 * omp_get_max_threads()));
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
  SliceStore store(info);
  std::vector<std::vector<std::uint8_t>> buffers(max_batch);  // one batch slot's own + foreign masks
  for (index_t z0 = 0; z0 < info.shape.nz && next_hi < by_hi.size(); z0 += o.slab_slices) {
    const index_t m = std::min(o.slab_slices, info.shape.nz - z0);
    while (first_open < by_lo.size() && done[by_lo[first_open]]) ++first_open;
    const index_t keep_from = first_open < by_lo.size() ? z_lo[by_lo[first_open]] : info.shape.nz;
    if (z0 + m <= keep_from) continue;  // no box needs these slices
    store.fill(reader, z0, m);
    std::vector<std::uint32_t> ready;
    while (next_hi < by_hi.size() && z_hi[by_hi[next_hi]] <= z0 + m) ready.push_back(by_hi[next_hi++]);
    std::sort(ready.begin(), ready.end());
    for (std::size_t b = 0; b < ready.size(); b += max_batch) {
      const std::size_t e = std::min(ready.size(), b + max_batch);
      std::vector<ParticleCrop> batch(e - b);
#pragma omp parallel for schedule(dynamic)
      for (std::size_t i = b; i < e; ++i) batch[i - b] = cut(store, rl, ready[i], o, info.spacing, buffers[i - b]);
      fn(batch);
      for (std::size_t i = b; i < e; ++i) done[ready[i]] = 1;
    }
    while (first_open < by_lo.size() && done[by_lo[first_open]]) ++first_open;
    store.release_below(first_open < by_lo.size() ? z_lo[by_lo[first_open]] : info.shape.nz);
  }
}

}  // namespace ct
