// Contacts by the local connectivity test; see contacts.hpp for the method and conventions.
#include "ct/contacts.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <tuple>

#include "ct/arms.hpp"
#include "ct/error.hpp"
#include "ct/geometry/segment_distance.hpp"
#include "ct/io/atomic_file.hpp"
#include "ct/io/reader.hpp"
#include "robust_fit.hpp"

namespace ct {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

double point_segment_distance(const Eigen::Vector3d& p, const ArmSegment& s) {
  const Eigen::Vector3d u = s.p1 - s.p0;
  const double uu = u.squaredNorm();
  const double t = uu > 0 ? std::clamp((p - s.p0).dot(u) / uu, 0.0, 1.0) : 0.0;
  return (p - (s.p0 + t * u)).norm();
}

// The arms of a sphere: one point segment.
std::vector<ArmSegment> sphere_arms(const Eigen::Vector3d& c) { return {ArmSegment{c, c}}; }

// ---- boxes ----------------------------------------------------------------------------------------------------
struct Box {  // voxel index ranges [lo, hi) in volume coordinates, (z, y, x)
  index_t lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  index_t n(int a) const { return std::max<index_t>(0, hi[a] - lo[a]); }
  index_t size() const { return n(0) * n(1) * n(2); }
};
// The local box: side n (odd) around the voxel nearest p, clipped to the view.
Box local_box(const Eigen::Vector3d& p, double d_vox, double box_d, double seed_depth,
              VolumeView<const std::uint16_t> v, bool* clipped) {
  index_t n = static_cast<index_t>(std::llround(box_d * d_vox));
  if (n % 2 == 0) n += (box_d * d_vox >= double(n)) ? 1 : -1;
  n = std::max<index_t>(n, 2 * static_cast<index_t>(std::ceil(seed_depth)) + 5);
  const index_t half = n / 2;
  const index_t c[3] = {std::llround(p.z()), std::llround(p.y()), std::llround(p.x())};
  const index_t o[3] = {v.offset().z, v.offset().y, v.offset().x};
  const index_t e[3] = {v.nz(), v.ny(), v.nx()};
  Box b;
  bool clip = false;
  for (int a = 0; a < 3; ++a) {
    b.lo[a] = c[a] - half;
    b.hi[a] = c[a] + half + 1;
    if (b.lo[a] < o[a]) b.lo[a] = o[a], clip = true;
    if (b.hi[a] > o[a] + e[a]) b.hi[a] = o[a] + e[a], clip = true;
  }
  if (clipped) *clipped = clip;
  return b;
}
Box clip_box(double lo_x, double lo_y, double lo_z, double hi_x, double hi_y, double hi_z,
             VolumeView<const std::uint16_t> v, bool* clipped) {
  const double lo[3] = {lo_z, lo_y, lo_x}, hi[3] = {hi_z, hi_y, hi_x};
  const index_t o[3] = {v.offset().z, v.offset().y, v.offset().x};
  const index_t e[3] = {v.nz(), v.ny(), v.nx()};
  Box b;
  bool clip = false;
  for (int a = 0; a < 3; ++a) {
    b.lo[a] = static_cast<index_t>(std::ceil(lo[a]));
    b.hi[a] = static_cast<index_t>(std::floor(hi[a])) + 1;
    if (b.lo[a] < o[a]) b.lo[a] = o[a], clip = true;
    if (b.hi[a] > o[a] + e[a]) b.hi[a] = o[a] + e[a], clip = true;
  }
  if (clipped) *clipped = clip;
  return b;
}

// ---- ownership ------------------------------------------------------------------------------------------------
// One body that may own voxels of a box: the arms of a particle that reach the box, or the wall.
struct Owner {
  std::vector<ArmSegment> arms;
  double r = 0;
  const TubeFit* tube = nullptr;    // the wall
  const FloorFit* floor = nullptr;  // the floor
  double sd(const Eigen::Vector3d& p) const {
    if (tube) return tube->inner_radius_vox - tube_radial_distance_vox(*tube, p);
    if (floor) return p.z() - floor->z_vox;
    double m = kInf;
    for (const auto& s : arms) m = std::min(m, point_segment_distance(p, s));
    return m - r;
  }
};
Owner make_owner(const ContactBody& b, const Eigen::Vector3d& centre, double reach) {
  Owner o;
  o.r = b.radius_vox;
  for (const auto& s : b.arms)
    if (point_segment_distance(centre, s) - b.radius_vox <= reach) o.arms.push_back(s);
  return o;
}

// The owners of a candidate: [a, b, the other container part (a wall candidate: the floor; a floor candidate: the
// tube), neighbours...], each particle restricted to the arms within `reach` of `centre`.
std::vector<Owner> owners_for(std::span<const ContactBody> bodies, const ContactCandidate& c,
                              std::span<const index_t> neighbours, const TubeFit* tube, const FloorFit* floor,
                              const Eigen::Vector3d& centre, double reach) {
  std::vector<Owner> own;
  own.push_back(make_owner(bodies[static_cast<std::size_t>(c.a)], centre, reach));
  if (c.b == kContactWall) {
    Owner w;
    w.tube = tube;
    own.push_back(w);
  } else if (c.b == kContactFloor) {
    Owner f;
    f.floor = floor;
    own.push_back(f);
  } else {
    own.push_back(make_owner(bodies[static_cast<std::size_t>(c.b)], centre, reach));
  }
  // the other container part owns its voxels too (left out like a neighbour's): in the corner where the floor meets
  // the tube wall, the floor's bright voxels must not join a particle to the wall (nor the wall's to the floor)
  if (c.b == kContactWall && floor) {
    Owner f;
    f.floor = floor;
    own.push_back(f);
  } else if (c.b == kContactFloor && tube) {
    Owner w;
    w.tube = tube;
    own.push_back(w);
  }
  for (index_t k : neighbours) {
    if (k == c.a || k == c.b) continue;
    Owner o = make_owner(bodies[static_cast<std::size_t>(k)], centre, reach);
    if (!o.arms.empty()) own.push_back(std::move(o));
  }
  return own;
}

// Per box voxel (raster order): 0 = left out, 1 = owned by a, 2 = owned by b; | 4 = seed.
std::vector<std::uint8_t> classify_box(const Box& bx, const std::vector<Owner>& own, double seed_depth,
                                       double max_unowned) {
  std::vector<std::uint8_t> cls(static_cast<std::size_t>(bx.size()), 0);
  std::size_t n = 0;
  for (index_t z = bx.lo[0]; z < bx.hi[0]; ++z)
    for (index_t y = bx.lo[1]; y < bx.hi[1]; ++y)
      for (index_t x = bx.lo[2]; x < bx.hi[2]; ++x, ++n) {
        const Eigen::Vector3d p{static_cast<double>(x), static_cast<double>(y), static_cast<double>(z)};
        double best = kInf;
        std::size_t who = 0;
        for (std::size_t o = 0; o < own.size(); ++o) {
          const double s = own[o].sd(p);
          if (s < best) best = s, who = o;
        }
        if (who > 1 || !(best <= max_unowned)) continue;
        cls[n] = static_cast<std::uint8_t>((who + 1) | (best <= -seed_depth ? 4 : 0));
      }
  return cls;
}

std::vector<std::array<int, 3>> neighbour_offsets(Connectivity c) {
  std::vector<std::array<int, 3>> off;
  for (int dz = -1; dz <= 1; ++dz)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int m = std::abs(dz) + std::abs(dy) + std::abs(dx);
        if (m == 0) continue;
        if (c == Connectivity::c6 && m > 1) continue;
        if (c == Connectivity::c18 && m > 2) continue;
        off.push_back({dz, dy, dx});
      }
  return off;
}

index_t find_root(std::vector<index_t>& parent, index_t i) {
  while (parent[static_cast<std::size_t>(i)] != i) {
    index_t& p = parent[static_cast<std::size_t>(i)];
    p = parent[static_cast<std::size_t>(p)];
    i = p;
  }
  return i;
}

// The grey of the box voxels (raster order), or with `smooth` the 3×3×3 binomial average (weights 1-2-1 per axis,
// σ ≈ 0.7 voxel; neighbours outside the view left out and the weights renormalised), rounded to the nearest integer.
std::vector<std::uint16_t> box_values(VolumeView<const std::uint16_t> grey, const Box& bx, bool smooth) {
  std::vector<std::uint16_t> v(static_cast<std::size_t>(bx.size()));
  const Offset& o = grey.offset();
  std::size_t n = 0;
  for (index_t z = bx.lo[0]; z < bx.hi[0]; ++z)
    for (index_t y = bx.lo[1]; y < bx.hi[1]; ++y)
      for (index_t x = bx.lo[2]; x < bx.hi[2]; ++x, ++n) {
        const index_t i = z - o.z, j = y - o.y, k = x - o.x;
        if (!smooth) {
          v[n] = grey(i, j, k);
          continue;
        }
        double sum = 0, wsum = 0;
        for (int dz = -1; dz <= 1; ++dz)
          for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
              if (!grey.in_bounds(i + dz, j + dy, k + dx)) continue;
              const double w = double((2 - std::abs(dz)) * (2 - std::abs(dy)) * (2 - std::abs(dx)));
              sum += w * grey(i + dz, j + dy, k + dx);
              wsum += w;
            }
        v[n] = static_cast<std::uint16_t>(std::lround(sum / wsum));
      }
  return v;
}

// The maximin sweep over the classified box (see the header comment).
MergeLevel sweep_box(VolumeView<const std::uint16_t> grey, const Box& bx, const std::vector<std::uint8_t>& cls,
                     Connectivity conn, bool smooth) {
  MergeLevel out;
  out.box_voxels = bx.size();
  const index_t ny = bx.n(1), nx = bx.n(2);
  const auto val = box_values(grey, bx, smooth);
  std::vector<std::pair<std::uint16_t, index_t>> order;
  order.reserve(cls.size());
  for (std::size_t n = 0; n < cls.size(); ++n) {
    if (!cls[n]) continue;
    if (cls[n] & 4) ((cls[n] & 3) == 1 ? out.seeds_a : out.seeds_b)++;
    order.emplace_back(val[n], static_cast<index_t>(n));
  }
  if (out.seeds_a == 0 || out.seeds_b == 0) return out;
  std::sort(order.begin(), order.end(),
            [](const auto& p, const auto& q) { return p.first != q.first ? p.first > q.first : p.second < q.second; });
  std::vector<index_t> parent(cls.size(), -1);
  std::vector<std::uint8_t> flags(cls.size(), 0);  // per root: 1 = holds a seed of a, 2 = of b
  const auto off = neighbour_offsets(conn);
  for (const auto& [g, v] : order) {
    const std::size_t vs = static_cast<std::size_t>(v);
    parent[vs] = v;
    flags[vs] = (cls[vs] & 4) ? (cls[vs] & 3) : 0;
    const index_t z = v / (ny * nx), y = (v / nx) % ny, x = v % nx;
    index_t root = v;
    for (const auto& d : off) {
      const index_t zz = z + d[0], yy = y + d[1], xx = x + d[2];
      if (zz < 0 || yy < 0 || xx < 0 || zz >= bx.n(0) || yy >= ny || xx >= nx) continue;
      const index_t w = (zz * ny + yy) * nx + xx;
      if (parent[static_cast<std::size_t>(w)] < 0) continue;
      const index_t rw = find_root(parent, w);
      if (rw == root) continue;
      const index_t lo = std::min(rw, root), hi = std::max(rw, root);
      parent[static_cast<std::size_t>(hi)] = lo;
      flags[static_cast<std::size_t>(lo)] |= flags[static_cast<std::size_t>(hi)];
      root = lo;
    }
    if (flags[static_cast<std::size_t>(root)] == 3) {
      out.level = g;
      return out;
    }
  }
  return out;
}

double reach_of(const LocalTestOptions& opt, double d_vox) {
  const double side = std::max(2.0 * std::ceil(opt.seed_depth_vox) + 5.0, opt.box_d * d_vox + 1.0);
  return 0.5 * std::sqrt(3.0) * side + opt.max_unowned_vox + 1.0;
}

// The candidate's bodies exist, and so does its container part.
void check_candidate(std::span<const ContactBody> bodies, const ContactCandidate& c, const TubeFit* tube,
                     const FloorFit* floor) {
  const index_t n = static_cast<index_t>(bodies.size());
  if (c.a < 0 || c.a >= n || (!is_container(c.b) && (c.b < 0 || c.b >= n)))
    throw ParameterError(fmt::format("contacts: candidate bodies ({}, {}) outside 0..{}", c.a, c.b, n - 1));
  if (c.b == kContactWall && !tube) throw ParameterError("contacts: a wall candidate needs the tube (tube == nullptr)");
  if (c.b == kContactFloor && !floor)
    throw ParameterError("contacts: a floor candidate needs the floor (floor == nullptr)");
}

// The region of the global mode: the parts of the two bodies' arms that come within reach of each other.
Box global_region(std::span<const ContactBody> bodies, const ContactCandidate& c, const TubeFit* tube,
                  const FloorFit* floor, const LocalTestOptions& opt, VolumeView<const std::uint16_t> v,
                  bool* clipped) {
  const ContactBody& A = bodies[static_cast<std::size_t>(c.a)];
  const ArmSegment& sa = A.arms.at(static_cast<std::size_t>(std::max(0, c.arm_a)));
  const double ra = A.radius_vox;
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(kInf), hi = Eigen::Vector3d::Constant(-kInf);
  auto cover = [&](const ArmSegment& s, double grow, auto&& near) {
    const double len = (s.p1 - s.p0).norm();
    const int steps = std::max(1, static_cast<int>(std::ceil(len / 0.5)));
    for (int i = 0; i <= steps; ++i) {
      const Eigen::Vector3d p = s.p0 + (double(i) / steps) * (s.p1 - s.p0);
      if (!near(p)) continue;
      lo = lo.cwiseMin(p - Eigen::Vector3d::Constant(grow));
      hi = hi.cwiseMax(p + Eigen::Vector3d::Constant(grow));
    }
  };
  const double m = opt.max_unowned_vox + 1.0;
  if (c.b == kContactWall) {
    const double D = ra + 2 * m;
    cover(sa, ra + D + m, [&](const Eigen::Vector3d& p) {
      return tube->inner_radius_vox - tube_radial_distance_vox(*tube, p) - ra <= D;
    });
  } else if (c.b == kContactFloor) {
    const double D = ra + 2 * m;
    cover(sa, ra + D + m, [&](const Eigen::Vector3d& p) { return p.z() - floor->z_vox - ra <= D; });
  } else {
    const ContactBody& B = bodies[static_cast<std::size_t>(c.b)];
    const ArmSegment& sb = B.arms.at(static_cast<std::size_t>(std::max(0, c.arm_b)));
    const double D = ra + B.radius_vox + 2 * m;
    cover(sa, ra + m, [&](const Eigen::Vector3d& p) { return point_segment_distance(p, sb) <= D; });
    cover(sb, B.radius_vox + m, [&](const Eigen::Vector3d& p) { return point_segment_distance(p, sa) <= D; });
  }
  if (!(lo.x() <= hi.x())) {  // nothing near (should not happen for a candidate): the local box
    return local_box(c.point_vox, 2 * ra, 1.0, opt.seed_depth_vox, v, clipped);
  }
  return clip_box(lo.x(), lo.y(), lo.z(), hi.x(), hi.y(), hi.z(), v, clipped);
}

Eigen::Vector3d unit_normal(const Eigen::Vector3d& qa, const Eigen::Vector3d& qb, const ArmSegment& a,
                            const ArmSegment& b) {
  const Eigen::Vector3d d = qb - qa;
  if (d.norm() > 1e-9) return d.normalized();
  const Eigen::Vector3d ua = a.p1 - a.p0, ub = b.p1 - b.p0;
  const Eigen::Vector3d c = ua.cross(ub);
  if (c.norm() > 1e-12) return c.normalized();
  if (ua.norm() > 1e-12) return ua.unitOrthogonal();
  return Eigen::Vector3d::UnitX();
}

// Keeps, in increasing gap, the candidates whose points lie farther than `dmin` from every one kept (per group).
void keep_distinct(std::vector<ContactCandidate>& group, std::vector<ContactCandidate>& out, double dmin) {
  std::stable_sort(group.begin(), group.end(), [](const ContactCandidate& x, const ContactCandidate& y) {
    return std::tie(x.gap_vox, x.arm_a, x.arm_b) < std::tie(y.gap_vox, y.arm_a, y.arm_b);
  });
  const std::size_t first = out.size();
  for (const auto& k : group) {
    bool distinct = true;
    for (std::size_t q = first; q < out.size(); ++q)
      distinct = distinct && (out[q].point_vox - k.point_vox).norm() > dmin;
    if (distinct) out.push_back(k);
  }
}

}  // namespace

// ---- bodies -----------------------------------------------------------------------------------------------------
ContactBody body_from_pose(std::int64_t id, const Pose& pose, const StarShape& shape, double voxel_mm) {
  if (!(voxel_mm > 0)) throw ParameterError(fmt::format("contacts: voxel_mm = {} must be > 0", voxel_mm));
  ContactBody b;
  b.id = id;
  b.centre_vox = pose.centre_vox;
  b.radius_vox = shape.radius_mm() / voxel_mm;
  const double h = shape.arm_half_length_mm() / voxel_mm;
  if (shape.is_sphere()) {
    b.arms = sphere_arms(pose.centre_vox);
    return b;
  }
  for (const auto& a : shape.arms) b.arms.push_back({pose.centre_vox, pose.centre_vox + h * (pose.R * a)});
  return b;
}

ContactBody body_from_fit(std::int64_t id, const Pose& pose, const BendResult& fit, const StarShape& shape,
                          double voxel_mm) {
  ContactBody b = body_from_pose(id, pose, shape, voxel_mm);
  if (shape.is_sphere()) return b;
  const double h = shape.arm_half_length_mm() / voxel_mm;
  for (std::size_t a = 0; a < b.arms.size() && a < fit.arms.size(); ++a) {
    const ArmFit& f = fit.arms[a];
    if (!f.ok || !f.dir.allFinite() || !f.point_vox.allFinite()) continue;
    b.arms[a].p1 = pose.centre_vox + h * f.dir.normalized();
  }
  return b;
}

double body_signed_distance_vox(const ContactBody& b, const Eigen::Vector3d& p) {
  double m = kInf;
  for (const auto& s : b.arms) m = std::min(m, point_segment_distance(p, s));
  if (b.arms.empty()) m = (p - b.centre_vox).norm();
  return m - b.radius_vox;
}

// ---- candidates -------------------------------------------------------------------------------------------------
void CandidateSearchOptions::validate() const {
  if (!(max_axis_distance_d >= 1.0) || !std::isfinite(max_axis_distance_d))
    throw ParameterError(fmt::format("contacts: max_axis_distance_d = {} must be finite and ≥ 1", max_axis_distance_d));
}

std::vector<ContactCandidate> find_contact_candidates(std::span<const ContactBody> bodies,
                                                      const CandidateSearchOptions& opt) {
  opt.validate();
  struct Seg {
    index_t body;
    int arm;
    Eigen::Vector3d lo, hi;  // box grown by half the reach
  };
  double rmax = 0;
  for (const auto& b : bodies) rmax = std::max(rmax, b.radius_vox);
  const double reach = opt.max_axis_distance_d * 2.0 * rmax;
  std::vector<Seg> segs;
  double side = reach;
  Eigen::Vector3d origin = Eigen::Vector3d::Constant(kInf);
  for (std::size_t i = 0; i < bodies.size(); ++i)
    for (std::size_t a = 0; a < bodies[i].arms.size(); ++a) {
      const ArmSegment& s = bodies[i].arms[a];
      if (!s.p0.allFinite() || !s.p1.allFinite())
        throw ParameterError(fmt::format("contacts: body {} arm {} is not finite", bodies[i].id, a));
      Seg g{static_cast<index_t>(i), static_cast<int>(a), s.p0.cwiseMin(s.p1) - Eigen::Vector3d::Constant(reach / 2),
            s.p0.cwiseMax(s.p1) + Eigen::Vector3d::Constant(reach / 2)};
      side = std::max(side, (g.hi - g.lo).maxCoeff());
      origin = origin.cwiseMin(g.lo);
      segs.push_back(g);
    }
  std::vector<ContactCandidate> found;
  if (segs.empty()) return found;
  auto cell_of = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d q = (p - origin) / side;
    return std::array<index_t, 3>{static_cast<index_t>(std::floor(q.z())), static_cast<index_t>(std::floor(q.y())),
                                  static_cast<index_t>(std::floor(q.x()))};
  };
  // (cell, segment) entries, sorted by cell.
  std::vector<std::pair<std::array<index_t, 3>, index_t>> entries;
  for (std::size_t s = 0; s < segs.size(); ++s) {
    const auto lo = cell_of(segs[s].lo), hi = cell_of(segs[s].hi);
    for (index_t z = lo[0]; z <= hi[0]; ++z)
      for (index_t y = lo[1]; y <= hi[1]; ++y)
        for (index_t x = lo[2]; x <= hi[2]; ++x) entries.push_back({{z, y, x}, static_cast<index_t>(s)});
  }
  std::sort(entries.begin(), entries.end());
  for (std::size_t g0 = 0; g0 < entries.size();) {
    std::size_t g1 = g0;
    while (g1 < entries.size() && entries[g1].first == entries[g0].first) ++g1;
    for (std::size_t i = g0; i < g1; ++i)
      for (std::size_t j = i + 1; j < g1; ++j) {
        const Seg& A = segs[static_cast<std::size_t>(entries[i].second)];
        const Seg& B = segs[static_cast<std::size_t>(entries[j].second)];
        if (A.body == B.body) continue;
        if ((A.lo.array() > B.hi.array()).any() || (B.lo.array() > A.hi.array()).any()) continue;
        if (cell_of(A.lo.cwiseMax(B.lo)) != entries[g0].first) continue;  // the pair's reference cell only
        const bool swap = A.body > B.body;
        const Seg& P = swap ? B : A;
        const Seg& Q = swap ? A : B;
        const ContactBody& bp = bodies[static_cast<std::size_t>(P.body)];
        const ContactBody& bq = bodies[static_cast<std::size_t>(Q.body)];
        const ArmSegment& sp = bp.arms[static_cast<std::size_t>(P.arm)];
        const ArmSegment& sq = bq.arms[static_cast<std::size_t>(Q.arm)];
        // the surface gap against (max_axis_distance_d − 1) × the thinner d: for equal bodies the axis distance
        // against max_axis_distance_d × d; for unequal ones (polydisperse spheres) it follows each body's radius
        const double limit = bp.radius_vox + bq.radius_vox +
                             (opt.max_axis_distance_d - 1.0) * 2.0 * std::min(bp.radius_vox, bq.radius_vox);
        const SegmentClosest cp = closest_points_segments(sp.p0, sp.p1, sq.p0, sq.p1);
        if (!(cp.distance < limit)) continue;
        ContactCandidate c;
        c.a = P.body;
        c.b = Q.body;
        c.arm_a = P.arm;
        c.arm_b = Q.arm;
        c.point_vox = 0.5 * (cp.point_a + cp.point_b);
        c.normal = unit_normal(cp.point_a, cp.point_b, sp, sq);
        c.gap_vox = cp.distance - bp.radius_vox - bq.radius_vox;
        c.gap_sd_vox = gap_sd_vox(bp, cp.point_a, &bq, cp.point_b, c.normal);
        found.push_back(c);
      }
    g0 = g1;
  }
  std::sort(found.begin(), found.end(), [](const ContactCandidate& x, const ContactCandidate& y) {
    return std::tie(x.a, x.b, x.gap_vox, x.arm_a, x.arm_b) < std::tie(y.a, y.b, y.gap_vox, y.arm_a, y.arm_b);
  });
  std::vector<ContactCandidate> out;
  for (std::size_t g0 = 0; g0 < found.size();) {
    std::size_t g1 = g0;
    while (g1 < found.size() && found[g1].a == found[g0].a && found[g1].b == found[g0].b) ++g1;
    std::vector<ContactCandidate> group(found.begin() + g0, found.begin() + g1);
    const double dmin = 2.0 * std::min(bodies[static_cast<std::size_t>(found[g0].a)].radius_vox,
                                       bodies[static_cast<std::size_t>(found[g0].b)].radius_vox);
    keep_distinct(group, out, dmin);
    g0 = g1;
  }
  return out;
}

namespace {

// The arm point of a body nearest a container part, the clearance of its solid to it and the unit normal into it.
struct ArmProbe {
  Eigen::Vector3d point;
  double clearance;
  Eigen::Vector3d normal;
};
// Per body, every arm whose solid comes closer to a container part (`part`: kContactWall / kContactFloor) than the
// candidate tolerance; `probe(arm, r)` measures an arm. Distinct points per body.
template <class Probe>
std::vector<ContactCandidate> container_candidates(std::span<const ContactBody> bodies,
                                                   const CandidateSearchOptions& opt, index_t part, int arm_b,
                                                   double container_var_vox2, Probe&& probe) {
  opt.validate();
  std::vector<ContactCandidate> out;
  for (std::size_t i = 0; i < bodies.size(); ++i) {
    const ContactBody& b = bodies[i];
    const double tol = (opt.max_axis_distance_d - 1.0) * 2.0 * b.radius_vox;
    std::vector<ContactCandidate> group;
    for (std::size_t a = 0; a < b.arms.size(); ++a) {
      const ArmProbe m = probe(b.arms[a], b.radius_vox);
      if (!(m.clearance < tol)) continue;
      ContactCandidate c;
      c.a = static_cast<index_t>(i);
      c.b = part;
      c.arm_a = static_cast<int>(a);
      c.arm_b = arm_b;
      c.normal = m.normal;
      c.point_vox = m.point + (b.radius_vox + 0.5 * m.clearance) * m.normal;
      c.gap_vox = m.clearance;
      c.gap_sd_vox = gap_sd_vox(b, m.point, nullptr, m.point, m.normal, container_var_vox2);
      group.push_back(c);
    }
    keep_distinct(group, out, 2.0 * b.radius_vox);
  }
  return out;
}

}  // namespace

std::vector<ContactCandidate> find_wall_candidates(std::span<const ContactBody> bodies, const TubeFit& tube,
                                                   const CandidateSearchOptions& opt) {
  // the inner radius' variance from its fit (the axis' own uncertainty left out)
  const double var_r = tube.edge_points > 0 ? tube.rms_residual_vox * tube.rms_residual_vox / double(tube.edge_points)
                                            : 0.0;
  return container_candidates(bodies, opt, kContactWall, 0, var_r, [&](const ArmSegment& s, double r) {
    const double r0 = tube_radial_distance_vox(tube, s.p0), r1 = tube_radial_distance_vox(tube, s.p1);
    const Eigen::Vector3d& p = r1 >= r0 ? s.p1 : s.p0;
    return ArmProbe{p, tube.inner_radius_vox - (std::max(r0, r1) + r), tube_coordinates(tube, p).outward};
  });
}

std::vector<ContactCandidate> find_floor_candidates(std::span<const ContactBody> bodies, const FloorFit& floor,
                                                    const CandidateSearchOptions& opt) {
  return container_candidates(bodies, opt, kContactFloor, -1, 0.0, [&](const ArmSegment& s, double r) {
    const Eigen::Vector3d& p = s.p1.z() <= s.p0.z() ? s.p1 : s.p0;
    return ArmProbe{p, p.z() - r - floor.z_vox, Eigen::Vector3d(0.0, 0.0, -1.0)};
  });
}

// ---- the local test ---------------------------------------------------------------------------------------------
void LocalTestOptions::validate() const {
  if (!(box_d > 0) || !std::isfinite(box_d))
    throw ParameterError(fmt::format("contacts: box_d = {} must be finite and > 0", box_d));
  if (!(seed_depth_vox >= 0) || !std::isfinite(seed_depth_vox))
    throw ParameterError(fmt::format("contacts: seed_depth_vox = {} must be finite and ≥ 0", seed_depth_vox));
  if (!(max_unowned_vox >= 0) || !std::isfinite(max_unowned_vox))
    throw ParameterError(fmt::format("contacts: max_unowned_vox = {} must be finite and ≥ 0", max_unowned_vox));
}

std::vector<index_t> contact_neighbours(std::span<const ContactBody> bodies, const ContactCandidate& c, double d_vox,
                                        const LocalTestOptions& opt) {
  const double reach = reach_of(opt, d_vox);
  std::vector<index_t> out;
  for (std::size_t k = 0; k < bodies.size(); ++k) {
    const index_t ki = static_cast<index_t>(k);
    if (ki == c.a || ki == c.b) continue;
    if (body_signed_distance_vox(bodies[k], c.point_vox) <= reach) out.push_back(ki);
  }
  return out;
}

MergeLevel merge_level(VolumeView<const std::uint16_t> grey, std::span<const ContactBody> bodies,
                       const ContactCandidate& c, std::span<const index_t> neighbours, double d_vox,
                       const LocalTestOptions& opt, const TubeFit* tube, const FloorFit* floor) {
  opt.validate();
  check_candidate(bodies, c, tube, floor);
  bool clipped = false;
  const Box bx = local_box(c.point_vox, d_vox, opt.box_d, opt.seed_depth_vox, grey, &clipped);
  MergeLevel out;
  out.clipped = clipped;
  if (bx.size() == 0) return out;
  const auto own = owners_for(bodies, c, neighbours, tube, floor, c.point_vox, reach_of(opt, d_vox));
  const auto cls = classify_box(bx, own, opt.seed_depth_vox, opt.max_unowned_vox);
  out = sweep_box(grey, bx, cls, opt.connectivity, opt.smooth);
  out.clipped = clipped;
  return out;
}

MergeLevel global_merge_level(VolumeView<const std::uint16_t> grey, std::span<const ContactBody> bodies,
                              const ContactCandidate& c, std::span<const index_t> neighbours, double /*d_vox*/,
                              const LocalTestOptions& opt, const TubeFit* tube, const FloorFit* floor) {
  opt.validate();
  check_candidate(bodies, c, tube, floor);
  bool clipped = false;
  const Box bx = global_region(bodies, c, tube, floor, opt, grey, &clipped);
  MergeLevel out;
  out.clipped = clipped;
  if (bx.size() == 0) return out;
  const Eigen::Vector3d centre(0.5 * double(bx.lo[2] + bx.hi[2] - 1), 0.5 * double(bx.lo[1] + bx.hi[1] - 1),
                               0.5 * double(bx.lo[0] + bx.hi[0] - 1));
  const double reach =
      0.5 * Eigen::Vector3d(double(bx.n(2)), double(bx.n(1)), double(bx.n(0))).norm() + opt.max_unowned_vox + 1.0;
  const auto own = owners_for(bodies, c, neighbours, tube, floor, centre, reach);
  const auto cls = classify_box(bx, own, -kInf, opt.max_unowned_vox);  // every owned voxel is a seed
  out = sweep_box(grey, bx, cls, opt.connectivity, opt.smooth);
  out.clipped = clipped;
  return out;
}

bool test_contact_at(VolumeView<const std::uint16_t> grey, std::span<const ContactBody> bodies,
                     const ContactCandidate& c, std::span<const index_t> neighbours, double d_vox, std::uint16_t t,
                     const LocalTestOptions& opt, const TubeFit* tube, const FloorFit* floor) {
  opt.validate();
  check_candidate(bodies, c, tube, floor);
  const Box bx = local_box(c.point_vox, d_vox, opt.box_d, opt.seed_depth_vox, grey, nullptr);
  if (bx.size() == 0) return false;
  const auto own = owners_for(bodies, c, neighbours, tube, floor, c.point_vox, reach_of(opt, d_vox));
  const auto cls = classify_box(bx, own, opt.seed_depth_vox, opt.max_unowned_vox);
  // Binarize, then flood every domain from its first voxel (raster order) and look at its seeds.
  const index_t nz = bx.n(0), ny = bx.n(1), nx = bx.n(2);
  const auto val = box_values(grey, bx, opt.smooth);
  std::vector<std::uint8_t> fg(cls.size(), 0), seen(cls.size(), 0);
  for (std::size_t n = 0; n < cls.size(); ++n) fg[n] = cls[n] && val[n] > t;
  const auto off = neighbour_offsets(opt.connectivity);
  std::vector<index_t> stack;
  for (std::size_t s = 0; s < fg.size(); ++s) {
    if (!fg[s] || seen[s]) continue;
    int seeds = 0;
    stack.assign(1, static_cast<index_t>(s));
    seen[s] = 1;
    while (!stack.empty()) {
      const index_t v = stack.back();
      stack.pop_back();
      const std::size_t vs = static_cast<std::size_t>(v);
      if (cls[vs] & 4) seeds |= cls[vs] & 3;
      const index_t z = v / (ny * nx), y = (v / nx) % ny, x = v % nx;
      for (const auto& d : off) {
        const index_t zz = z + d[0], yy = y + d[1], xx = x + d[2];
        if (zz < 0 || yy < 0 || xx < 0 || zz >= nz || yy >= ny || xx >= nx) continue;
        const std::size_t w = static_cast<std::size_t>((zz * ny + yy) * nx + xx);
        if (fg[w] && !seen[w]) seen[w] = 1, stack.push_back(static_cast<index_t>(w));
      }
    }
    if (seeds == 3) return true;
  }
  return false;
}

// ---- batch ------------------------------------------------------------------------------------------------------
void ContactOptions::validate() const {
  search.validate();
  local.validate();
  if (!(model_gap_sigmas >= 0) || std::isnan(model_gap_bias_vox))
    throw ParameterError(fmt::format("contact model_gap_sigmas = {} must be ≥ 0 (+inf: none) and model_gap_bias_vox = "
                                     "{} a number", model_gap_sigmas, model_gap_bias_vox));
  if (!(max_model_gap_vox >= 0))
    throw ParameterError(fmt::format("contact max_model_gap_vox = {} must be ≥ 0 (+inf: no model gap test)",
                                     max_model_gap_vox));
  if (!(surface_sd_vox >= 0) || !std::isfinite(surface_sd_vox))
    throw ParameterError(fmt::format("contact surface_sd_vox = {} must be finite and ≥ 0", surface_sd_vox));
}

namespace {

std::vector<ContactCandidate> all_candidates(std::span<const ContactBody> bodies, const TubeFit* tube,
                                             const FloorFit* floor, const ContactOptions& opt) {
  auto c = find_contact_candidates(bodies, opt.search);
  if (tube && opt.walls) {
    auto w = find_wall_candidates(bodies, *tube, opt.search);
    c.insert(c.end(), w.begin(), w.end());
  }
  if (floor && opt.walls) {
    auto f = find_floor_candidates(bodies, *floor, opt.search);
    c.insert(c.end(), f.begin(), f.end());
  }
  return c;
}

Contact to_contact(std::span<const ContactBody> bodies, const ContactCandidate& c, const CandidateSearchOptions& opt) {
  Contact k;
  const double r_a = bodies[static_cast<std::size_t>(c.a)].radius_vox;
  const double r_min = is_container(c.b) ? r_a : std::min(r_a, bodies[static_cast<std::size_t>(c.b)].radius_vox);
  k.gap_sd_vox = c.gap_sd_vox;
  k.p_touch = touch_probability(c.gap_vox, c.gap_sd_vox, (opt.max_axis_distance_d - 1.0) * 2.0 * r_min);
  k.a = c.a;
  k.b = c.b;
  k.id_a = bodies[static_cast<std::size_t>(c.a)].id;
  k.id_b = is_container(c.b) ? c.b : bodies[static_cast<std::size_t>(c.b)].id;
  k.arm_a = c.arm_a;
  k.arm_b = c.arm_b;
  k.point_vox = c.point_vox;
  k.normal = c.normal;
  k.gap_vox = c.gap_vox;
  return k;
}

void test_range(VolumeView<const std::uint16_t> grey, std::span<const ContactBody> bodies,
                const std::vector<ContactCandidate>& cand, const std::vector<std::size_t>& which, double d_vox,
                const TubeFit* tube, const FloorFit* floor, const ContactOptions& opt, std::vector<Contact>& out) {
  const std::int64_t n = static_cast<std::int64_t>(which.size());
#pragma omp parallel for schedule(dynamic, 4)
  for (std::int64_t q = 0; q < n; ++q) {
    const std::size_t i = which[static_cast<std::size_t>(q)];
    const auto nb = contact_neighbours(bodies, cand[i], d_vox, opt.local);
    out[i].box_level = merge_level(grey, bodies, cand[i], nb, d_vox, opt.local, tube, floor).level;
    out[i].image_level = out[i].box_level;
    out[i].level = opt.model_gap_passes(cand[i].gap_vox, cand[i].gap_sd_vox) ? out[i].image_level : -1;
    if (opt.global_mode) {
      // The global mode's region may reach farther than the local box: its own neighbour list.
      LocalTestOptions wide = opt.local;
      const ArmSegment& s =
          bodies[static_cast<std::size_t>(cand[i].a)].arms.at(static_cast<std::size_t>(std::max(0, cand[i].arm_a)));
      wide.box_d = std::max(opt.local.box_d, (2.0 * (s.p1 - s.p0).norm() + 4.0 * d_vox) / d_vox);
      const auto nbw = contact_neighbours(bodies, cand[i], d_vox, wide);
      out[i].global_level = global_merge_level(grey, bodies, cand[i], nbw, d_vox, opt.local, tube, floor).level;
    }
  }
}

}  // namespace

std::vector<Contact> detect_contacts(VolumeView<const std::uint16_t> grey, std::span<const ContactBody> bodies,
                                     double d_vox, const std::optional<TubeFit>& tube_fit, const ContactOptions& opt,
                                     const std::optional<FloorFit>& floor_fit) {
  opt.validate();
  if (!(d_vox > 0)) throw ParameterError(fmt::format("contacts: d_vox = {} must be > 0", d_vox));
  const TubeFit* tube = tube_fit ? &*tube_fit : nullptr;
  const FloorFit* floor = floor_fit ? &*floor_fit : nullptr;
  const auto cand = all_candidates(bodies, tube, floor, opt);
  std::vector<Contact> out;
  for (const auto& c : cand) out.push_back(to_contact(bodies, c, opt.search));
  std::vector<std::size_t> all(cand.size());
  std::iota(all.begin(), all.end(), std::size_t{0});
  test_range(grey, bodies, cand, all, d_vox, tube, floor, opt, out);
  return out;
}

std::vector<Contact> detect_contacts(io::SlabReader& reader, std::span<const ContactBody> bodies, double d_vox,
                                     const std::optional<TubeFit>& tube_fit, const ContactOptions& opt,
                                     index_t slab_slices, const std::optional<FloorFit>& floor_fit) {
  opt.validate();
  if (!(d_vox > 0)) throw ParameterError(fmt::format("contacts: d_vox = {} must be > 0", d_vox));
  if (slab_slices < 1) throw ParameterError(fmt::format("contacts: slab_slices = {} must be ≥ 1", slab_slices));
  const Shape sh = reader.info().shape;
  const TubeFit* tube = tube_fit ? &*tube_fit : nullptr;
  const FloorFit* floor = floor_fit ? &*floor_fit : nullptr;
  const auto cand = all_candidates(bodies, tube, floor, opt);
  std::vector<Contact> out;
  for (const auto& c : cand) out.push_back(to_contact(bodies, c, opt.search));
  // Each candidate's z range: the local box (and the global region), against a view of the whole volume's extent.
  const VolumeView<const std::uint16_t> whole(nullptr, sh, sh.nx, sh.nx * sh.ny);
  std::vector<std::pair<index_t, index_t>> zr(cand.size());
  for (std::size_t i = 0; i < cand.size(); ++i) {
    const Box b = local_box(cand[i].point_vox, d_vox, opt.local.box_d, opt.local.seed_depth_vox, whole, nullptr);
    zr[i] = {b.lo[0] - 1, b.hi[0] + 1};  // + the smoothing's neighbours
    if (opt.global_mode) {
      const Box g = global_region(bodies, cand[i], tube, floor, opt.local, whole, nullptr);
      zr[i] = {std::min(zr[i].first, g.lo[0] - 1), std::max(zr[i].second, g.hi[0] + 1)};
    }
  }
  std::vector<std::size_t> order(cand.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) { return zr[x].first < zr[y].first; });
  io::SlabBufferU16 buffer;
  for (std::size_t q0 = 0; q0 < order.size();) {
    const index_t w0 = std::max<index_t>(0, zr[order[q0]].first);
    index_t w1 = w0;
    std::vector<std::size_t> batch;
    std::size_t q1 = q0;
    while (q1 < order.size() && zr[order[q1]].first < w0 + slab_slices) {
      batch.push_back(order[q1]);
      w1 = std::max(w1, zr[order[q1]].second);
      ++q1;
    }
    w1 = std::min(std::max(w1, w0 + 1), sh.nz);
    if (w0 >= sh.nz) break;  // boxes wholly above the volume: nothing to read (their level stays −1)
    test_range(buffer.read(reader, w0, w1 - w0), bodies, cand, batch, d_vox, tube, floor, opt, out);
    q0 = q1;
  }
  return out;
}

// ---- thresholds -------------------------------------------------------------------------------------------------
void SupportRule::validate() const {
  if (!down.allFinite() || down.norm() < 1e-12)
    throw ParameterError("contacts: SupportRule::down must be a non-zero vector");
  if (!(support_fraction > 0 && support_fraction <= 1))
    throw ParameterError(fmt::format("contacts: support_fraction = {} must be in (0, 1]", support_fraction));
  if (!std::isfinite(support_margin_vox) || !std::isfinite(floor_z_vox))
    throw ParameterError("contacts: support_margin_vox and floor_z_vox must be finite");
}

ThresholdRange contact_threshold_range(std::span<const Contact> contacts, std::span<const ContactBody> bodies,
                                       double d_vox, std::int64_t median, const SupportRule& rule) {
  rule.validate();
  const Eigen::Vector3d down = rule.down.normalized();
  const std::size_t n = bodies.size();
  std::vector<std::int64_t> support(n, -1);
  std::vector<char> has_below(n, 0);
  auto consider = [&](index_t i, const Eigen::Vector3d& p, std::int64_t level) {
    if (i < 0 || i >= static_cast<index_t>(n)) return;
    if ((p - bodies[static_cast<std::size_t>(i)].centre_vox).dot(down) < rule.support_margin_vox) return;
    has_below[static_cast<std::size_t>(i)] = 1;
    support[static_cast<std::size_t>(i)] = std::max(support[static_cast<std::size_t>(i)], level);
  };
  for (const auto& c : contacts) {
    consider(c.a, c.point_vox, c.level);
    if (!is_container(c.b)) consider(c.b, c.point_vox, c.level);
  }
  std::vector<std::int64_t> s;
  for (std::size_t i = 0; i < n; ++i) {
    if (!has_below[i]) continue;
    double lowest = kInf;  // height = −down · x
    for (const auto& a : bodies[i].arms) lowest = std::min({lowest, -down.dot(a.p0), -down.dot(a.p1)});
    if (bodies[i].arms.empty()) lowest = -down.dot(bodies[i].centre_vox);
    lowest -= bodies[i].radius_vox;
    if (lowest <= rule.floor_z_vox + d_vox) continue;
    s.push_back(support[i]);
  }
  ThresholdRange r;
  r.median = median;
  r.eligible = static_cast<index_t>(s.size());
  if (s.empty()) {
    r.max = median;
    r.rule = "max = median: no eligible body (none with a supporting candidate above the floor)";
  } else {
    std::sort(s.begin(), s.end());
    const std::size_t m = static_cast<std::size_t>(std::ceil(rule.support_fraction * double(s.size()) - 1e-9));
    const std::int64_t t = s[s.size() - std::max<std::size_t>(m, 1)] - 1;
    r.max = std::max(t, median);
    r.rule = fmt::format(
        "max = {}: the highest threshold at which {} of {} eligible bodies keep a contact below their "
        "centre{}",
        r.max, std::max<std::size_t>(m, 1), s.size(),
        t < median ? fmt::format(" (the rule gave {}, below the median: clamped)", t) : "");
  }
  r.min = std::max<std::int64_t>(0, 2 * median - r.max);
  return r;
}

std::int64_t contrast_threshold(double background, double particle, double fraction) {
  if (!(particle > background) || !std::isfinite(particle) || !std::isfinite(background))
    throw ParameterError(
        fmt::format("contacts: particle level {} must be finite and above the background {}", particle, background));
  if (!(fraction > 0 && fraction < 1))
    throw ParameterError(fmt::format("contacts: contrast fraction = {} must be in (0, 1)", fraction));
  return static_cast<std::int64_t>(std::floor(background + fraction * (particle - background)));
}

double gap_sd_vox(const ContactBody& a, const Eigen::Vector3d& q_a, const ContactBody* b, const Eigen::Vector3d& q_b,
                  const Eigen::Vector3d& n, double container_var_vox2) {
  // δg = s (J · δp) − δr, s = −1 for a (it moves towards b along n), +1 for b
  auto term = [&](const ContactBody& k, const Eigen::Vector3d& q, double s) {
    Eigen::Matrix<double, 6, 1> J;
    J << n, (q - k.centre_vox).cross(n);
    return J.dot(k.pose_cov * J) + k.radius_var_vox2 - 2.0 * s * n.dot(k.centre_radius_cov_vox2);
  };
  const double var = term(a, q_a, -1.0) + (b ? term(*b, q_b, 1.0) : container_var_vox2);
  return var >= 0 ? std::sqrt(var) : std::numeric_limits<double>::quiet_NaN();
}

double touch_probability(double g, double sd, double reach) {
  if (std::isnan(sd) || std::isnan(g)) return std::numeric_limits<double>::quiet_NaN();
  if (!(sd > 0)) return g <= 0 ? 1.0 : 0.0;
  const double G = std::max(reach, 1e-9);
  const double z = g / sd;
  const double touch = detail::normal_pdf(z) / sd;
  const double apart = (detail::normal_cdf((G - g) / sd) - detail::normal_cdf(-z)) / G;
  return touch + apart > 0 ? touch / (touch + apart) : (g <= 0 ? 1.0 : 0.0);
}

ContactNumberRange contact_number_range(std::span<const Contact> contacts, index_t n_bodies, std::int64_t t,
                                        bool with_walls) {
  ContactNumberRange r;
  if (n_bodies <= 0) return r;
  double n = 0, lo = 0, hi = 0, e = 0;
  for (const Contact& c : contacts) {
    const bool wall = is_container(c.b);
    if (wall && !with_walls) continue;
    const double w = wall ? 1.0 : 2.0;  // a particle pair counts for both bodies
    if (c.holds(t)) n += w;
    if (c.sure(t)) lo += w;
    if (c.possible(t)) hi += w;
    if (c.undecidable(t)) ++r.undecidable;
    if (c.image_level > t) {
      if (std::isfinite(c.p_touch))
        e += w * c.p_touch;
      else {
        ++r.unknown_sd;
        if (c.holds(t)) e += w;
      }
    }
  }
  const double N = double(n_bodies);
  r.mean_z = n / N;
  r.mean_z_min = lo / N;
  r.mean_z_max = hi / N;
  r.mean_z_expected = e / N;
  return r;
}

std::vector<int> contact_numbers(std::span<const Contact> contacts, index_t n_bodies, std::int64_t t, bool with_walls) {
  std::vector<int> z(static_cast<std::size_t>(std::max<index_t>(0, n_bodies)), 0);
  for (const auto& c : contacts) {
    if (!c.holds(t)) continue;
    if (is_container(c.b) && !with_walls) continue;
    if (c.a >= 0 && c.a < n_bodies) ++z[static_cast<std::size_t>(c.a)];
    if (c.b >= 0 && c.b < n_bodies) ++z[static_cast<std::size_t>(c.b)];
  }
  return z;
}

std::pair<bool, bool> judge_containers_on_own_contrast(std::span<Contact> contacts, const ContrastLevels& lv) {
  const double b = lv.background, dq = lv.particle - lv.background;
  // the factor (q − b) / (min(q, c) − b) for a container of grey c; 1 when it is not to be scaled
  auto factor = [&](double c) {
    if (!(std::isfinite(b) && std::isfinite(dq) && dq > 0 && std::isfinite(c))) return 1.0;
    const double dc = std::min(c - b, dq);
    return dc >= kMinContainerContrast * dq ? dq / dc : 1.0;
  };
  const double fw = factor(lv.wall), ff = factor(lv.floor);
  for (Contact& c : contacts) {
    const double f = c.b == kContactWall ? fw : c.b == kContactFloor ? ff : 1.0;
    if (f == 1.0) continue;
    auto scaled = [&](std::int64_t v) {
      return v < 0 ? v : static_cast<std::int64_t>(std::floor(b + (double(v) - b) * f));
    };
    c.level = scaled(c.level);  // level = image_level when the model gap passes: both scaled alike
    c.image_level = scaled(c.image_level);
  }
  return {fw != 1.0, ff != 1.0};
}

std::vector<ThresholdStats> sweep_thresholds(std::span<const Contact> contacts, index_t n_bodies,
                                             std::span<const std::int64_t> thresholds) {
  std::vector<ThresholdStats> out;
  for (std::int64_t t : thresholds) {
    ThresholdStats s;
    s.threshold = t;
    for (const auto& c : contacts)
      if (c.holds(t)) ++(c.b == kContactWall ? s.wall_contacts : c.b == kContactFloor ? s.floor_contacts : s.contacts);
    if (n_bodies > 0) {
      s.mean_z = 2.0 * double(s.contacts) / double(n_bodies);
      s.mean_z_with_walls =
          (2.0 * double(s.contacts) + double(s.wall_contacts) + double(s.floor_contacts)) / double(n_bodies);
    }
    out.push_back(s);
  }
  return out;
}

// ---- output -----------------------------------------------------------------------------------------------------
std::string contacts_csv(std::span<const Contact> contacts, std::span<const std::int64_t> thresholds,
                         std::size_t primary, bool all_candidates) {
  if (!thresholds.empty() && primary >= thresholds.size())
    throw ParameterError(
        fmt::format("contacts_csv: primary = {} outside the {} thresholds", primary, thresholds.size()));
  std::string s = "id_a,id_b,x,y,z,nx,ny,nz,arm_a,arm_b,gap_vox,level,holds_at,box_level,gap_sd_vox,p_touch\n";
  for (const auto& c : contacts) {
    if (!all_candidates && (thresholds.empty() || !c.holds(thresholds[primary]))) continue;
    std::string at;
    for (std::int64_t t : thresholds)
      if (c.holds(t)) {
        if (!at.empty()) at += '|';
        at += std::to_string(t);
      }
    s += fmt::format("{},{},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{},{},{:.4f},{},{},{},{:.5f},{:.4f}\n", c.id_a,
                     c.id_b == kContactWall    ? std::string("wall")
                     : c.id_b == kContactFloor ? std::string("floor")
                                               : std::to_string(c.id_b),
                     c.point_vox.x(),
                     c.point_vox.y(), c.point_vox.z(), c.normal.x(), c.normal.y(), c.normal.z(), c.arm_a, c.arm_b,
                     c.gap_vox, c.level, at, c.box_level, c.gap_sd_vox, c.p_touch);
  }
  return s;
}

void write_contacts_csv(const std::filesystem::path& path, std::span<const Contact> contacts,
                        std::span<const std::int64_t> thresholds, std::size_t primary, bool all_candidates) {
  const std::string text = contacts_csv(contacts, thresholds, primary, all_candidates);
  io::AtomicFile f(path);
  f.write_all(text.data(), text.size());
  f.commit();
}

}  // namespace ct
