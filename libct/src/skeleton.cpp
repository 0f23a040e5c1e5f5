// Lee, Kashyap & Chu (1994) 3D thinning: see skeleton.hpp for the conventions and the exact visiting order.
#include "ct/skeleton.hpp"

#include <omp.h>
#include <sys/mman.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <memory>
#include <new>
#include <string>

namespace ct {
namespace {

constexpr int kCentre = 13;
constexpr std::uint32_t kCentreBit = 1u << kCentre;
constexpr int bit_of(int dz, int dy, int dx) { return 9 * (dz + 1) + 3 * (dy + 1) + (dx + 1); }

// Local Euler number (×8) of the vertex shared by a 2×2×2 block of voxels, for the cubical complex of closed unit
// voxels: χ = Σ over cells (−1)^dim; a cell of dimension dim touches 2^dim vertices, so a vertex
// block owns its vertex wholly, 1/2 of its 6 edges, 1/4 of its 12 faces and 1/8 of its 8 voxels. A cell is present
// iff any block voxel containing it is. `cfg` bit (4a + 2b + c) = block voxel at local (z, y, x) = (a, b, c).
int vertex_euler8(unsigned cfg) {
  int chi = 0;
  // Per axis: 2 = the cell is degenerate on that axis (contains the vertex's coordinate only), 0/1 = it extends to
  // that side of the vertex.
  for (int tz = 0; tz < 3; ++tz)
    for (int ty = 0; ty < 3; ++ty)
      for (int tx = 0; tx < 3; ++tx) {
        const int dim = (tz != 2) + (ty != 2) + (tx != 2);
        bool present = false;
        for (int a = 0; a < 2; ++a)
          for (int b = 0; b < 2; ++b)
            for (int c = 0; c < 2; ++c) {
              if ((tz != 2 && a != tz) || (ty != 2 && b != ty) || (tx != 2 && c != tx)) continue;
              if (cfg >> (4 * a + 2 * b + c) & 1u) present = true;
            }
        if (present) chi += (dim % 2 ? -1 : 1) * (1 << (3 - dim));
      }
  return chi;
}

struct Tables {
  // Octant o (signs sz, sy, sx = ±1 from its bits): the neighbour bit index of block voxel (a, b, c), which sits at
  // offset (a·sz, b·sy, c·sx) from the centre; local voxel (0, 0, 0) is the centre.
  std::array<std::array<int, 8>, 8> octant_bits{};
  // Change ×8 of the vertex's local Euler number when the centre (local bit 0) is deleted; indexed by cfg, bit 0 set.
  std::array<int, 256> euler_delta{};
  // Neighbours of each of the 27 positions (26-adjacent, excluding itself and the centre).
  std::array<std::uint32_t, 27> adjacent{};
  Tables() {
    for (int o = 0; o < 8; ++o) {
      const int sz = (o & 4) ? 1 : -1, sy = (o & 2) ? 1 : -1, sx = (o & 1) ? 1 : -1;
      for (int l = 0; l < 8; ++l) octant_bits[o][l] = bit_of((l >> 2 & 1) * sz, (l >> 1 & 1) * sy, (l & 1) * sx);
    }
    for (unsigned cfg = 0; cfg < 256; ++cfg)
      euler_delta[cfg] = (cfg & 1u) ? vertex_euler8(cfg) - vertex_euler8(cfg & ~1u) : 0;
    for (int p = 0; p < 27; ++p) {
      const int pz = p / 9 - 1, py = p / 3 % 3 - 1, px = p % 3 - 1;
      for (int q = 0; q < 27; ++q) {
        const int qz = q / 9 - 1, qy = q / 3 % 3 - 1, qx = q % 3 - 1;
        if (q == p || q == kCentre) continue;
        if (std::abs(pz - qz) <= 1 && std::abs(py - qy) <= 1 && std::abs(px - qx) <= 1) adjacent[p] |= 1u << q;
      }
    }
  }
};
const Tables& tables() {
  static const Tables t;
  return t;
}

// Deleting the centre keeps the Euler characteristic (26-connected object, closed voxels).
inline bool euler_invariant(std::uint32_t nb, const Tables& t) {
  int sum = 0;
  for (int o = 0; o < 8; ++o) {
    unsigned cfg = 0;
    for (int l = 0; l < 8; ++l) cfg |= (nb >> t.octant_bits[o][l] & 1u) << l;
    sum += t.euler_delta[cfg | 1u];
  }
  return sum == 0;
}

// The foreground 26-neighbours (centre excluded) form at most one 26-connected component.
inline bool at_most_one_component(std::uint32_t nb, const Tables& t) {
  const std::uint32_t obj = nb & ~kCentreBit;
  if (obj == 0) return true;
  std::uint32_t comp = obj & (~obj + 1u), frontier = comp;
  while (frontier) {
    std::uint32_t grow = 0;
    for (std::uint32_t f = frontier; f; f &= f - 1) grow |= t.adjacent[std::countr_zero(f)];
    grow &= obj & ~comp;
    comp |= grow;
    frontier = grow;
  }
  return comp == obj;
}

// The full deletion test (a) of skeleton.hpp: not an end point, Euler invariant, one object component.
inline bool deletable(std::uint32_t nb, const Tables& t) {
  const int n = std::popcount(nb & ~kCentreBit);
  if (n == 1) return false;  // end point
  if (!euler_invariant(nb, t)) return false;
  return n > 0 && at_most_one_component(nb, t);
}

// f(v) for each foreground voxel (bit 0) of the padded slices [z_lo, z_hi], in raster order.
template <class F>
void for_each_foreground(const std::uint8_t* P, index_t z_lo, index_t z_hi, const Shape& s, index_t sy, index_t sz,
                         F&& f) {
  for (index_t i = z_lo; i <= z_hi; ++i)
    for (index_t j = 1; j <= s.ny; ++j) {
      const index_t base = i * sz + j * sy;
      for (index_t k = 1; k <= s.nx; ++k)
        if (P[base + k] & 1u) f(base + k);
    }
}

}  // namespace

Mask skeletonize(MaskView mask, const SkeletonOptions& options) {
  const Shape s = mask.shape();
  Mask out = Mask::uninitialized(s, mask.spacing(), mask.offset());
  if (s.empty()) return out;
  {
    // The dense output is the only whole-volume write; on a sparse crop its first-touch page faults cost more than
    // the thinning, so ask for transparent huge pages before zeroing it (a hint: ignored where unsupported).
    const auto lo = (reinterpret_cast<std::uintptr_t>(out.data()) + (2u << 20) - 1) & ~std::uintptr_t((2u << 20) - 1);
    const auto hi = (reinterpret_cast<std::uintptr_t>(out.data()) + out.bytes()) & ~std::uintptr_t((2u << 20) - 1);
    if (hi > lo) madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_HUGEPAGE);
    std::memset(out.data(), 0, out.bytes());
  }
  const Tables& t = tables();

  const index_t px = s.nx + 2, py = s.ny + 2, pz = s.nz + 2;
  const index_t sy = px, sz = px * py;
  // calloc: the zero pages come from the kernel untouched, so only pages holding foreground are ever written.
  std::unique_ptr<std::uint8_t, void (*)(void*)> padded(
      static_cast<std::uint8_t*>(std::calloc(static_cast<std::size_t>(pz * py * px), 1)), &std::free);
  if (!padded)
    throw ResourceError("skeletonize: cannot allocate the padded copy (" + std::to_string(pz * py * px) +
                        " bytes) of a mask of shape " + to_string(s));
  std::uint8_t* P = padded.get();
  // Every foreground voxel in raster order, while that list is smaller than the volume (a sparse particle crop);
  // a denser mask is re-scanned instead (the list would cost 8 bytes per voxel).
  std::vector<index_t> foreground;
  const std::size_t list_cap = static_cast<std::size_t>(std::max<index_t>(1, s.size() / 8));
  bool dense = false;
  index_t z_lo = s.nz, z_hi = -1;  // padded slices holding foreground
  try {
    for (index_t i = 0; i < s.nz; ++i)
      for (index_t j = 0; j < s.ny; ++j) {
        const std::uint8_t* src = mask.row(i, j);
        const index_t base = (i + 1) * sz + (j + 1) * sy + 1;
        index_t k = 0;
        while (k < s.nx) {
          if (k + 8 <= s.nx) {  // skip background 8 voxels at a time
            std::uint64_t w;
            std::memcpy(&w, src + k, 8);
            if (w == 0) {
              k += 8;
              continue;
            }
          }
          if (src[k]) {
            P[base + k] = 1;
            z_lo = std::min(z_lo, i + 1), z_hi = std::max(z_hi, i + 1);
            if (!dense) {
              if (foreground.size() < list_cap)
                foreground.push_back(base + k);
              else
                dense = true;
            }
          }
          ++k;
        }
      }
  } catch (const std::bad_alloc&) {
    throw ResourceError("skeletonize: cannot allocate the voxel list for a mask of shape " + to_string(s));
  }

  std::array<index_t, 27> off{};
  for (int n = 0; n < 27; ++n) off[n] = (n / 9 - 1) * sz + (n / 3 % 3 - 1) * sy + (n % 3 - 1);
  auto gather = [&](index_t v) {
    std::uint32_t nb = 0;
    for (int n = 0; n < 27; ++n) nb |= std::uint32_t(P[v + off[n]] & 1u) << n;
    return nb;
  };
  constexpr std::uint8_t kFg = 1, kSurface = 2, kDeletedNow = 4;
  const index_t six[6] = {-sy, +sy, +1, -1, +sz, -sz};  // −y, +y, +x, −x, +z, −z (scikit-image's order)
  const int n_dirs = s.nz == 1 ? 4 : 6;
  const bool thin = options.preserve_thin;

  std::vector<index_t> surface, candidates, fresh, deleted;
  try {
    if (dense) {
      foreground.clear();
      foreground.shrink_to_fit();
    }
    auto add_if_surface = [&](index_t v) {
      if (!P[v - 1] || !P[v + 1] || !P[v - sy] || !P[v + sy] || !P[v - sz] || !P[v + sz]) {
        P[v] |= kSurface;
        surface.push_back(v);
      }
    };
    if (!dense)
      for (const index_t v : foreground) add_if_surface(v);
    else
      for_each_foreground(P, z_lo, z_hi, s, sy, sz, add_if_surface);

    int unchanged = 0;
    while (unchanged < n_dirs) {
      unchanged = 0;
      for (int d = 0; d < n_dirs; ++d) {
        const index_t step = six[d];
        candidates.clear();
        for (const index_t v : surface)
          if (!(P[v + step] & kFg) && deletable(gather(v), t)) candidates.push_back(v);
        fresh.clear();
        deleted.clear();
        for (const index_t v : candidates) {
          const std::uint32_t nb = gather(v);
          if (!at_most_one_component(nb, t)) continue;
          if (thin && !(P[v - step] & kFg)) {  // one voxel thick along d: no chain of deletions through it
            bool near_deleted = false;
            for (int n = 0; n < 27 && !near_deleted; ++n) near_deleted = P[v + off[n]] & kDeletedNow;
            if (near_deleted) continue;
          }
          P[v] = thin ? kDeletedNow : 0;
          deleted.push_back(v);
          for (const index_t st : six)
            if (P[v + st] == kFg) {  // foreground, not yet in the surface list
              P[v + st] |= kSurface;
              fresh.push_back(v + st);
            }
        }
        if (deleted.empty()) {
          ++unchanged;
          continue;
        }
        for (const index_t v : deleted) P[v] = 0;
        surface.erase(std::remove_if(surface.begin(), surface.end(), [&](index_t v) { return !(P[v] & kFg); }),
                      surface.end());
        std::sort(fresh.begin(), fresh.end());
        const auto mid = surface.size();
        surface.insert(surface.end(), fresh.begin(), fresh.end());
        std::inplace_merge(surface.begin(), surface.begin() + std::ptrdiff_t(mid), surface.end());
      }
    }
  } catch (const std::bad_alloc&) {
    throw ResourceError("skeletonize: cannot allocate the surface list for a mask of shape " + to_string(s));
  }

  auto emit = [&](index_t v) { out(v / sz - 1, v % sz / sy - 1, v % sy - 1) = 1; };
  if (!dense) {
    for (const index_t v : foreground)
      if (P[v] & kFg) emit(v);
  } else {
    for_each_foreground(P, z_lo, z_hi, s, sy, sz, emit);
  }
  return out;
}

std::vector<Mask> skeletonize_each(const std::vector<MaskView>& crops, const SkeletonOptions& options) {
  std::vector<Mask> out(crops.size());
  std::vector<std::exception_ptr> err(crops.size());  // one slot per crop: the same error whatever the threads
  const auto n = static_cast<std::int64_t>(crops.size());
#pragma omp parallel for schedule(dynamic, 1) if (n > 1)
  for (std::int64_t c = 0; c < n; ++c) {
    try {
      out[std::size_t(c)] = skeletonize(crops[std::size_t(c)], options);
    } catch (...) {
      err[std::size_t(c)] = std::current_exception();
    }
  }
  for (const auto& e : err)
    if (e) std::rethrow_exception(e);
  return out;
}

}  // namespace ct
