#include "ct/candidates.hpp"

#include <fmt/core.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <numbers>
#include <queue>

#include "ct/distance.hpp"
#include "ct/error.hpp"
#include "ct/pipeline.hpp"

namespace ct {

std::string candidate_flags_string(std::uint32_t flags) {
  static constexpr std::array<const char*, 9> names{"multi_volume", "multi_arms",   "truncated_border",
                                                    "truncated_tube", "split_piece", "split_failed",
                                                    "truncated_floor", "residual_seed", "junction_seed"};
  std::string s;
  for (std::size_t b = 0; b < names.size(); ++b)
    if (flags & (1u << b)) {
      if (!s.empty()) s += '|';
      s += names[b];
    }
  return s;
}

void CandidateParams::validate() const {
  auto bad = [](const std::string& m) { throw ParameterError(m); };
  if (!(std::isfinite(expected_core_voxels) && expected_core_voxels > 0))
    bad(fmt::format("candidates: expected_core_voxels = {} must be > 0", expected_core_voxels));
  if (!(std::isfinite(core_reach_vox) && core_reach_vox >= 0) ||
      !(std::isfinite(core_arm_diameter_vox) && core_arm_diameter_vox >= 0))
    bad(fmt::format("candidates: core_reach_vox = {}, core_arm_diameter_vox = {} must be ≥ 0", core_reach_vox,
                    core_arm_diameter_vox));
  if (n_arms < 0) bad(fmt::format("candidates: n_arms = {} must be ≥ 0", n_arms));
  if (!(erosion_radius_vox >= 0) || !std::isfinite(erosion_radius_vox))
    bad(fmt::format("candidates: erosion_radius_vox = {} must be ≥ 0", erosion_radius_vox));
  if (!(multi_volume_ratio > 1))
    bad(fmt::format("candidates: multi_volume_ratio = {} must be > 1", multi_volume_ratio));
  if (border_margin_vox < 0) bad(fmt::format("candidates: border_margin_vox = {} must be ≥ 0", border_margin_vox));
  if (!std::isfinite(tube_margin_vox))
    bad(fmt::format("candidates: tube_margin_vox = {} must be finite", tube_margin_vox));
  if (!(min_piece_fraction > 0 && min_piece_fraction < 1))
    bad(fmt::format("candidates: min_piece_fraction = {} must be in (0, 1)", min_piece_fraction));
  if (min_reference_components < 1)
    bad(fmt::format("candidates: min_reference_components = {} must be ≥ 1", min_reference_components));
  if (!(spacing.x_mm > 0 && spacing.y_mm > 0 && spacing.z_mm > 0)) bad("candidates: the spacing must be positive");
}

CandidateParams candidate_params(const SegmentParams& p, const Segmentation& seg, double tube_margin_vox) {
  CandidateParams c;
  c.spacing = seg.input.spacing;
  const double sx = c.spacing.x_mm;
  c.erosion_radius_vox =
      seg.erosion_radius.unit == Radius::Unit::vox ? seg.erosion_radius.value : seg.erosion_radius.value / sx;
  SegmentParams q = p;  // the radius actually used, as a fraction of d
  q.erosion_fraction = seg.erosion_radius_mm / p.d_mm;
  c.expected_core_voxels = expected_core_voxels(q, c.spacing);
  const bool sphere = p.L_mm <= p.d_mm;
  c.n_arms = sphere ? 0 : 6;
  c.core_reach_vox = std::max(0.0, 0.5 * p.L_mm / sx - c.erosion_radius_vox);
  c.core_arm_diameter_vox = std::max(0.0, p.d_mm / sx - 2 * c.erosion_radius_vox);
  c.tube_margin_vox = tube_margin_vox;
  if (seg.floor) c.floor_top_vox = seg.floor->z_vox + p.floor_margin_vox;
  return c;
}

namespace {

using Eigen::Vector3d;

// Voxel runs in raster order, volume coordinates: f(z, y, x_begin, x_end).
template <class F>
void runs_of_component(const RunLabels& rl, std::uint32_t label, F&& f) {
  const ComponentStats& st = rl.component(label);
  for (index_t z = st.box_lo.z; z < st.box_hi.z; ++z)
    for (index_t y = st.box_lo.y; y < st.box_hi.y; ++y)
      for (const LabelRun& r : rl.row_runs(z, y))
        if (r.label == label)
          f(z + rl.origin.z, y + rl.origin.y, index_t(r.x_begin) + rl.origin.x, index_t(r.x_end) + rl.origin.x);
}
template <class F>
void runs_of_mask(const Mask& m, F&& f) {
  const Offset o = m.offset();
  for (index_t i = 0; i < m.nz(); ++i)
    for (index_t j = 0; j < m.ny(); ++j) {
      const std::uint8_t* row = m.row(i, j);
      for (index_t k = 0; k < m.nx();) {
        if (!row[k]) {
          ++k;
          continue;
        }
        const index_t b = k;
        while (k < m.nx() && row[k]) ++k;
        f(i + o.z, j + o.y, b + o.x, k + o.x);
      }
    }
}

// Union–find over a sorted list of voxels (box-local linear indices) with 26-neighbour lookups by binary search.
// Returns the sizes of the connected pieces.
std::vector<index_t> piece_sizes(const std::vector<index_t>& vox, Shape box) {
  const index_t n = static_cast<index_t>(vox.size());
  std::vector<index_t> parent(static_cast<std::size_t>(n));
  for (index_t i = 0; i < n; ++i) parent[i] = i;
  auto find = [&](index_t a) {
    while (parent[a] != a) a = parent[a] = parent[parent[a]];
    return a;
  };
  const index_t sy = box.nx, sz = box.nx * box.ny;
  for (index_t i = 0; i < n; ++i) {
    const index_t v = vox[i], z = v / sz, y = (v / sy) % box.ny, x = v % sy;
    for (int dz = -1; dz <= 0; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          if (dz == 0 && (dy > 0 || (dy == 0 && dx >= 0))) continue;  // the 13 earlier neighbours
          const index_t zz = z + dz, yy = y + dy, xx = x + dx;
          if (zz < 0 || yy < 0 || xx < 0 || yy >= box.ny || xx >= box.nx) continue;
          const index_t w = zz * sz + yy * sy + xx;
          const auto it = std::lower_bound(vox.begin(), vox.begin() + i, w);
          if (it == vox.begin() + i || *it != w) continue;
          const index_t a = find(i), b = find(index_t(it - vox.begin()));
          if (a != b) parent[std::max(a, b)] = std::min(a, b);
        }
  }
  std::vector<index_t> size(static_cast<std::size_t>(n), 0);
  for (index_t i = 0; i < n; ++i) ++size[find(i)];
  std::vector<index_t> out;
  for (index_t i = 0; i < n; ++i)
    if (size[i] > 0) out.push_back(size[i]);
  return out;
}

// Classification of one set of voxel runs (`each(f)` enumerates them in raster order, volume coordinates).
template <class Each>
Candidate classify(Each&& each, const RunLabels& rl, const CandidateParams& p, const std::optional<TubeFit>& tube) {
  Candidate c;
  const Vector3d k(1.0, p.spacing.y_mm / p.spacing.x_mm, p.spacing.z_mm / p.spacing.x_mm);
  index_t sx = 0, sy = 0, sz = 0;
  c.box_lo = {INT64_MAX, INT64_MAX, INT64_MAX};
  c.box_hi = {INT64_MIN, INT64_MIN, INT64_MIN};
  double max_rad = -1;
  each([&](index_t z, index_t y, index_t xb, index_t xe) {
    const index_t n = xe - xb;
    c.voxels += n;
    sx += n * (xb + xe - 1) / 2;
    sy += n * y;
    sz += n * z;
    c.box_lo = {std::min(c.box_lo.z, z), std::min(c.box_lo.y, y), std::min(c.box_lo.x, xb)};
    c.box_hi = {std::max(c.box_hi.z, z + 1), std::max(c.box_hi.y, y + 1), std::max(c.box_hi.x, xe)};
    if (tube) {  // the radial distance² is convex along a run: its maximum is at an end
      max_rad = std::max({max_rad, tube_radial_distance_vox(*tube, Vector3d(double(xb), double(y), double(z))),
                          tube_radial_distance_vox(*tube, Vector3d(double(xe - 1), double(y), double(z)))});
    }
  });
  if (c.voxels == 0) return c;
  // Σx over a run [b, e) is n(b + e − 1)/2: n(b + e − 1) is always even, the division above exact.
  c.centroid_vox = Vector3d(double(sx), double(sy), double(sz)) / double(c.voxels);
  c.core_ratio = double(c.voxels) / p.expected_core_voxels;
  if (c.core_ratio > p.multi_volume_ratio) c.flags |= candidate_flag::multi_volume;
  const Offset o = rl.origin;
  const index_t m = p.border_margin_vox;
  if (c.box_lo.z - o.z <= m || c.box_lo.y - o.y <= m || c.box_lo.x - o.x <= m || c.box_hi.z - o.z >= rl.shape.nz - m ||
      c.box_hi.y - o.y >= rl.shape.ny - m || c.box_hi.x - o.x >= rl.shape.nx - m)
    c.flags |= candidate_flag::truncated_border;
  if (tube) {
    c.max_radial_vox = max_rad;
    if (max_rad >= tube->inner_radius_vox - p.tube_margin_vox - p.erosion_radius_vox - 1.0)
      c.flags |= candidate_flag::truncated_tube;
  }
  if (p.floor_top_vox && double(c.box_lo.z) <= *p.floor_top_vox + p.erosion_radius_vox + 1.0)
    c.flags |= candidate_flag::truncated_floor;
  // Arm directions: pieces of the shell [0.5 R', 0.85 R'] around the centroid.
  const double rlo = 0.5 * p.core_reach_vox, rhi = 0.85 * p.core_reach_vox;
  if (p.n_arms > 0 && rlo >= p.core_arm_diameter_vox + 1 && !(c.flags & candidate_flag::truncated_border)) {
    const Shape box{c.box_hi.z - c.box_lo.z, c.box_hi.y - c.box_lo.y, c.box_hi.x - c.box_lo.x};
    std::vector<index_t> shell;
    const double lo2 = rlo * rlo, hi2 = rhi * rhi;
    each([&](index_t z, index_t y, index_t xb, index_t xe) {
      const double dz = (double(z) - c.centroid_vox.z()) * k.z(), dy = (double(y) - c.centroid_vox.y()) * k.y();
      const double q = dz * dz + dy * dy;
      if (q > hi2) return;
      const index_t base = ((z - c.box_lo.z) * box.ny + (y - c.box_lo.y)) * box.nx - c.box_lo.x;
      for (index_t x = xb; x < xe; ++x) {
        const double dx = double(x) - c.centroid_vox.x(), r2 = q + dx * dx;
        if (r2 >= lo2 && r2 <= hi2) shell.push_back(base + x);
      }
    });
    const double blob = std::numbers::pi * 0.25 * p.core_arm_diameter_vox * p.core_arm_diameter_vox * (rhi - rlo);
    const index_t min_blob = std::max<index_t>(2, static_cast<index_t>(std::ceil(0.2 * blob)));
    c.arm_directions = 0;
    for (index_t s : piece_sizes(shell, box)) c.arm_directions += s >= min_blob;
    if (c.arm_directions > p.n_arms) c.flags |= candidate_flag::multi_arms;
  }
  return c;
}

Candidate classify_component(const RunLabels& rl, std::uint32_t label, const CandidateParams& p,
                             const std::optional<TubeFit>& tube) {
  Candidate c = classify([&](auto&& f) { runs_of_component(rl, label, f); }, rl, p, tube);
  c.label = label;
  return c;
}

// ---- split -------------------------------------------------------------------------------------------------
constexpr std::array<std::array<int, 3>, 26> kN26 = [] {
  std::array<std::array<int, 3>, 26> n{};
  int q = 0;
  for (int dz = -1; dz <= 1; ++dz)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx)
        if (dz || dy || dx) n[q++] = {dz, dy, dx};
  return n;
}();

struct Flood {
  std::vector<std::int32_t> region;  // per crop voxel: 0 = not core, −1 = core unassigned, ≥ 1 region
  std::vector<index_t> size;         // per region (index 0 unused)
};

// Seeded watershed: markers (seed > 0) grow over the body (body != 0), highest D first, ties FIFO.
Flood flood(const Mask& core, const Volume<float>& D, const Volume<std::uint32_t>& seeds, index_t n_seeds) {
  const index_t nz = core.nz(), ny = core.ny(), nx = core.nx(), n = core.size();
  Flood f;
  f.region.assign(static_cast<std::size_t>(n), 0);
  f.size.assign(static_cast<std::size_t>(n_seeds + 1), 0);
  struct Item {
    float d;
    index_t order, v;
    std::int32_t label;
    bool operator<(const Item& o) const { return d != o.d ? d < o.d : order > o.order; }
  };
  std::priority_queue<Item> q;
  index_t order = 0;
  for (index_t v = 0; v < n; ++v) {
    if (!core[v]) continue;
    f.region[v] = seeds[v] ? std::int32_t(seeds[v]) : -1;
    if (seeds[v]) ++f.size[seeds[v]];
  }
  // Each voxel is queued once, by the first region to reach it, and takes that region's label when popped (the
  // heap watershed of scikit-image's watershed does the same).
  auto push_neighbours = [&](index_t v) {
    const index_t z = v / (ny * nx), y = (v / nx) % ny, x = v % nx;
    for (const auto& d : kN26) {
      const index_t zz = z + d[0], yy = y + d[1], xx = x + d[2];
      if (zz < 0 || yy < 0 || xx < 0 || zz >= nz || yy >= ny || xx >= nx) continue;
      const index_t w = (zz * ny + yy) * nx + xx;
      if (f.region[w] != -1) continue;
      f.region[w] = -2;  // queued
      q.push({D[w], order++, w, f.region[v]});
    }
  };
  for (index_t v = 0; v < n; ++v)
    if (f.region[v] > 0) push_neighbours(v);
  while (!q.empty()) {
    const Item it = q.top();
    q.pop();
    f.region[it.v] = it.label;
    ++f.size[it.label];
    push_neighbours(it.v);
  }
  return f;
}

// Merges every region below min_size into a neighbour, highest saddle first: the saddle of two 26-adjacent
// regions is the largest min(D(u), D(w)) over their adjacent voxel pairs (u, w), the level at which a flood would
// join them (ties: more adjacent pairs, then the lower labels). A fragment cut off its own particle by a dip of
// its ridge rejoins it across that dip rather than a neighbour across a lower neck. Returns the final label of
// every region (0 for none).
std::vector<std::int32_t> merge_small(const Flood& f, const Volume<float>& D, index_t min_size) {
  const index_t nz = D.nz(), ny = D.ny(), nx = D.nx();
  const std::int32_t m = static_cast<std::int32_t>(f.size.size()) - 1;
  struct Link {
    float saddle = -1;
    index_t pairs = 0;
  };
  std::map<std::pair<std::int32_t, std::int32_t>, Link> links;
  for (index_t z = 0; z < nz; ++z)
    for (index_t y = 0; y < ny; ++y)
      for (index_t x = 0; x < nx; ++x) {
        const index_t v = (z * ny + y) * nx + x;
        const std::int32_t a = f.region[v];
        if (a <= 0) continue;
        for (int q = 13; q < 26; ++q) {  // the 13 later neighbours
          const auto& d = kN26[q];
          const index_t zz = z + d[0], yy = y + d[1], xx = x + d[2];
          if (zz >= nz || yy < 0 || yy >= ny || xx < 0 || xx >= nx) continue;
          const index_t w = (zz * ny + yy) * nx + xx;
          const std::int32_t b = f.region[w];
          if (b <= 0 || a == b) continue;
          Link& l = links[{std::min(a, b), std::max(a, b)}];
          l.saddle = std::max(l.saddle, std::min(D[v], D[w]));
          ++l.pairs;
        }
      }
  std::vector<std::int32_t> owner(static_cast<std::size_t>(m + 1));
  std::vector<index_t> size(f.size.begin(), f.size.end());
  for (std::int32_t a = 0; a <= m; ++a) owner[a] = a;
  auto root = [&](std::int32_t a) {
    while (owner[a] != a) a = owner[a];
    return a;
  };
  for (;;) {
    // the best link from a small root region to another root region
    std::map<std::pair<std::int32_t, std::int32_t>, Link> root_links;
    for (const auto& [ab, l] : links) {
      const std::int32_t a = root(ab.first), b = root(ab.second);
      if (a == b) continue;
      Link& r = root_links[{std::min(a, b), std::max(a, b)}];
      r.saddle = std::max(r.saddle, l.saddle);
      r.pairs += l.pairs;
    }
    std::int32_t from = 0, into = 0;
    Link best;
    for (const auto& [ab, l] : root_links) {
      for (int side = 0; side < 2; ++side) {
        const std::int32_t s = side ? ab.second : ab.first, o = side ? ab.first : ab.second;
        if (size[s] >= min_size) continue;
        if (l.saddle > best.saddle || (l.saddle == best.saddle && l.pairs > best.pairs)) {
          best = l, from = s, into = o;
        }
      }
    }
    if (from == 0) break;
    owner[from] = into;
    size[into] += size[from];
  }
  std::vector<std::int32_t> out(static_cast<std::size_t>(m + 1), 0);
  for (std::int32_t a = 1; a <= m; ++a) out[a] = root(a);
  return out;
}

// Room for the dilation by r around a core crop.
index_t split_pad(const CandidateParams& p) { return static_cast<index_t>(std::ceil(p.erosion_radius_vox)) + 3; }

// The crop `m` grown by `pad` (clipped to the labelled volume), values copied; offset in volume coordinates.
Mask padded(const Mask& m, const RunLabels& rl, index_t pad) {
  const Offset o = m.offset();
  const Offset lo{std::max(rl.origin.z, o.z - pad), std::max(rl.origin.y, o.y - pad), std::max(rl.origin.x, o.x - pad)};
  const Offset hi{std::min(rl.origin.z + rl.shape.nz, o.z + m.nz() + pad),
                  std::min(rl.origin.y + rl.shape.ny, o.y + m.ny() + pad),
                  std::min(rl.origin.x + rl.shape.nx, o.x + m.nx() + pad)};
  Mask out({hi.z - lo.z, hi.y - lo.y, hi.x - lo.x}, m.spacing(), lo);
  for (index_t i = 0; i < m.nz(); ++i)
    for (index_t j = 0; j < m.ny(); ++j)
      std::copy_n(m.row(i, j), m.nx(), out.row(i + o.z - lo.z, j + o.y - lo.y) + (o.x - lo.x));
  return out;
}

// Markers for the watershed from the component tree of the level sets {D ≥ λ}: one sweep over the body voxels in
// decreasing D (ties: raster order), union–find over 26-neighbours (union by size, no path compression, each link
// stamped with its sweep step), each set counting its core voxels. When two sets of ≥ min_size core voxels meet,
// each of them that has not met another such set before is a marker, as it was just before that step. Returns the
// marker label (1..M, 0 = none) of every voxel and M.
std::pair<Volume<std::uint32_t>, index_t> tree_markers(const Mask& body, const Mask& core, const Volume<float>& D,
                                                       index_t min_size) {
  const index_t nz = body.nz(), ny = body.ny(), nx = body.nx(), n = body.size();
  std::vector<index_t> order;
  for (index_t v = 0; v < n; ++v)
    if (body[v]) order.push_back(v);
  std::stable_sort(order.begin(), order.end(), [&](index_t a, index_t b) { return D[a] > D[b]; });
  std::vector<index_t> parent(static_cast<std::size_t>(n), -1), stamp(static_cast<std::size_t>(n), 0);
  std::vector<index_t> area(static_cast<std::size_t>(n), 0), size(static_cast<std::size_t>(n), 0);
  std::vector<char> met(static_cast<std::size_t>(n), 0);
  std::vector<std::int32_t> leaf_of(static_cast<std::size_t>(n), -1);
  std::vector<index_t> leaf_step;
  auto find = [&](index_t a) {
    while (parent[a] != a) a = parent[a];
    return a;
  };
  for (index_t t = 0; t < index_t(order.size()); ++t) {
    const index_t v = order[t];
    parent[v] = v;
    area[v] = core[v] ? 1 : 0;
    size[v] = 1;
    const index_t z = v / (ny * nx), y = (v / nx) % ny, x = v % nx;
    for (const auto& d : kN26) {
      const index_t zz = z + d[0], yy = y + d[1], xx = x + d[2];
      if (zz < 0 || yy < 0 || xx < 0 || zz >= nz || yy >= ny || xx >= nx) continue;
      const index_t w = (zz * ny + yy) * nx + xx;
      if (parent[w] < 0) continue;
      index_t a = find(v), b = find(w);
      if (a == b) continue;
      const bool both = area[a] >= min_size && area[b] >= min_size;
      if (both) {
        for (const index_t r : {a, b})
          if (!met[r]) {
            leaf_of[r] = static_cast<std::int32_t>(leaf_step.size());
            leaf_step.push_back(t);
          }
      }
      if (size[a] < size[b] || (size[a] == size[b] && a > b)) std::swap(a, b);
      parent[b] = a;
      stamp[b] = t;
      size[a] += size[b];
      area[a] += area[b];
      met[a] = met[a] || met[b] || both;
    }
  }
  // A voxel belongs to the marker of an ancestor reached through links made before the marker's step.
  Volume<std::uint32_t> markers(body.shape(), body.spacing(), body.offset());
  std::vector<index_t> pos(static_cast<std::size_t>(n), -1);
  for (index_t t = 0; t < index_t(order.size()); ++t) pos[order[t]] = t;
  for (const index_t u : order) {
    index_t x = u, latest = pos[u];
    for (;;) {
      const std::int32_t l = leaf_of[x];
      if (l >= 0 && leaf_step[l] > latest) {
        markers[u] = static_cast<std::uint32_t>(l + 1);
        break;
      }
      if (parent[x] == x) break;
      latest = std::max(latest, stamp[x]);
      x = parent[x];
    }
  }
  return {std::move(markers), index_t(leaf_step.size())};
}

// The pieces of one core crop (`core`, offset in volume coordinates, padded by ⌈r⌉ + 2 background voxels where the
// volume allows).
std::vector<Candidate> split_core(const Mask& core, const RunLabels& rl, std::uint32_t label, const CandidateParams& p,
                                  const std::optional<TubeFit>& tube, const Mask* foreground, int depth) {
  const Spacing unit{p.spacing.z_mm / p.spacing.x_mm, p.spacing.y_mm / p.spacing.x_mm, 1.0};
  const index_t n = core.size();
  // The particle back from its core: the binarized foreground within r + 1.5 of the core when given, else the core
  // dilated by r (the opening of the binarized particle).
  Mask body(core.shape(), core.spacing(), core.offset());
  {
    for (index_t v = 0; v < n; ++v) body[v] = !core[v];
    const Volume<float> to_core = distance_transform_sq(body.view(), unit);
    const double r = p.erosion_radius_vox, r2 = foreground ? (r + 1.5) * (r + 1.5) : r * r;
    const Offset o{core.offset().z - rl.origin.z, core.offset().y - rl.origin.y, core.offset().x - rl.origin.x};
    for (index_t i = 0; i < core.nz(); ++i)
      for (index_t j = 0; j < core.ny(); ++j)
        for (index_t k = 0; k < core.nx(); ++k) {
          const index_t v = core.index(i, j, k);
          const bool near = core[v] || double(to_core[v]) <= r2;
          body[v] = near && (!foreground || core[v] || (*foreground)(i + o.z, j + o.y, k + o.x));
        }
  }
  const Volume<float> D = distance_transform_sq(body.view(), unit);
  const index_t min_piece = static_cast<index_t>(std::ceil(p.min_piece_fraction * p.expected_core_voxels));
  const auto [markers, n_markers] = tree_markers(body, core, D, min_piece);
  if (n_markers < 2) return {};
  {
    Flood f = flood(body, D, markers, n_markers);
    // Only the core is split: the regions restricted to it.
    std::fill(f.size.begin(), f.size.end(), 0);
    for (index_t v = 0; v < n; ++v) {
      if (!core[v]) f.region[v] = 0;
      if (f.region[v] > 0) ++f.size[f.region[v]];
    }
    index_t big = 0;
    for (std::size_t a = 1; a < f.size.size(); ++a) big += f.size[a] >= min_piece;
    if (big < 2) return {};
    const std::vector<std::int32_t> owner = merge_small(f, D, min_piece);
    // Final regions, numbered in raster order of their first voxel.
    std::vector<std::int32_t> number(owner.size(), 0);
    std::int32_t count = 0;
    for (index_t v = 0; v < n; ++v)
      if (f.region[v] > 0 && number[owner[f.region[v]]] == 0) number[owner[f.region[v]]] = ++count;
    std::vector<Candidate> out;
    for (std::int32_t r = 1; r <= count; ++r) {
      Mask piece(core.shape(), core.spacing(), core.offset());
      for (index_t v = 0; v < n; ++v) piece[v] = f.region[v] > 0 && number[owner[f.region[v]]] == r;
      Candidate c = candidate_from_mask(piece, rl, label, p, tube);
      if (c.core_ratio > p.multi_volume_ratio && depth < 3) {
        auto sub = split_core(padded(*c.mask, rl, split_pad(p)), rl, label, p, tube, foreground, depth + 1);
        if (!sub.empty()) {
          for (auto& q : sub) out.push_back(std::move(q));
          continue;
        }
      }
      out.push_back(std::move(c));
    }
    return out;
  }
  return {};
}

}  // namespace

namespace {
void check_foreground(const RunLabels& rl, const Mask* fg) {
  if (fg && !(fg->shape() == rl.shape))
    throw ParameterError(fmt::format("candidates: the foreground mask has shape {}, the labelled volume {}",
                                     to_string(fg->shape()), to_string(rl.shape)));
}
}  // namespace

Candidate candidate_from_mask(const Mask& piece, const RunLabels& rl, std::uint32_t label, const CandidateParams& p,
                              const std::optional<TubeFit>& tube) {
  Candidate c = classify([&](auto&& fn) { runs_of_mask(piece, fn); }, rl, p, tube);
  c.label = label;
  if (c.voxels == 0) return c;
  // the piece on its own box
  Mask own({c.box_hi.z - c.box_lo.z, c.box_hi.y - c.box_lo.y, c.box_hi.x - c.box_lo.x}, piece.spacing(), c.box_lo);
  const Offset o = piece.offset();
  for (index_t i = 0; i < own.nz(); ++i)
    for (index_t j = 0; j < own.ny(); ++j)
      std::copy_n(piece.row(i + c.box_lo.z - o.z, j + c.box_lo.y - o.y) + (c.box_lo.x - o.x), own.nx(), own.row(i, j));
  c.mask = std::move(own);
  return c;
}

CandidateSet classify_components(const RunLabels& rl, const CandidateParams& p, const std::optional<TubeFit>& tube) {
  p.validate();
  CandidateSet out;
  out.candidates.resize(static_cast<std::size_t>(rl.n_components));
#pragma omp parallel for schedule(dynamic, 1)
  for (index_t l = 1; l <= rl.n_components; ++l)
    out.candidates[l - 1] = classify_component(rl, static_cast<std::uint32_t>(l), p, tube);
  // The reference core: the median of the whole (untruncated) components, clamped to [0.75, 2] × the expected one.
  std::vector<double> whole;
  for (const Candidate& c : out.candidates)
    if (!c.truncated()) whole.push_back(double(c.voxels));
  out.reference_core_voxels = p.expected_core_voxels;
  if (p.calibrate && index_t(whole.size()) >= p.min_reference_components) {
    std::sort(whole.begin(), whole.end());
    const std::size_t h = whole.size() / 2;
    const double med = whole.size() % 2 ? whole[h] : 0.5 * (whole[h - 1] + whole[h]);
    out.reference_core_voxels = std::clamp(med, 0.75 * p.expected_core_voxels, 2.0 * p.expected_core_voxels);
    out.reference_components = index_t(whole.size());
  }
  for (Candidate& c : out.candidates) {
    c.core_ratio = double(c.voxels) / out.reference_core_voxels;
    c.flags &= ~candidate_flag::multi_volume;
    if (c.core_ratio > p.multi_volume_ratio) c.flags |= candidate_flag::multi_volume;
  }
  return out;
}

std::vector<Candidate> split_component(const RunLabels& rl, std::uint32_t label, const CandidateParams& p,
                                       const std::optional<TubeFit>& tube, const Mask* foreground) {
  p.validate();
  check_foreground(rl, foreground);
  if (label < 1 || index_t(label) > rl.n_components)
    throw ParameterError(fmt::format("split_component: label {} (expected 1..{})", label, rl.n_components));
  const Candidate whole = classify_component(rl, label, p, tube);
  std::vector<Candidate> pieces =
      split_core(component_mask(rl, label, split_pad(p)), rl, label, p, tube, foreground, 1);
  if (pieces.empty()) {
    Candidate c = whole;
    c.flags |= candidate_flag::split_failed;
    return {c};
  }
  for (std::size_t i = 0; i < pieces.size(); ++i) {
    pieces[i].piece = static_cast<int>(i);
    pieces[i].flags |= candidate_flag::split_piece | (whole.flags & candidate_flag::multi);
  }
  return pieces;
}

CandidateSet find_candidates(const RunLabels& rl, const CandidateParams& p, const std::optional<TubeFit>& tube,
                             const Mask* foreground) {
  check_foreground(rl, foreground);
  CandidateSet all = classify_components(rl, p, tube);
  if (!p.split) return all;
  CandidateParams q = p;  // split with the reference core
  q.expected_core_voxels = all.reference_core_voxels;
  std::vector<std::vector<Candidate>> split(all.candidates.size());
#pragma omp parallel for schedule(dynamic, 1)
  for (index_t i = 0; i < index_t(all.candidates.size()); ++i)
    if (all.candidates[i].multi()) {
      split[i] = split_component(rl, all.candidates[i].label, q, tube, foreground);
      for (Candidate& c : split[i]) c.flags |= all.candidates[i].flags & candidate_flag::multi;
    }
  std::vector<Candidate> out;
  for (std::size_t i = 0; i < all.candidates.size(); ++i) {
    if (split[i].empty()) {
      out.push_back(std::move(all.candidates[i]));
    } else {
      for (auto& c : split[i]) out.push_back(std::move(c));
    }
  }
  all.candidates = std::move(out);
  return all;
}

Mask candidate_mask(const RunLabels& rl, const Candidate& c, index_t pad_vox) {
  if (pad_vox < 0) throw ParameterError(fmt::format("candidate_mask: pad_vox = {} (expected >= 0)", pad_vox));
  if (!c.mask) return component_mask(rl, c.label, pad_vox);
  return padded(*c.mask, rl, pad_vox);
}

}  // namespace ct
