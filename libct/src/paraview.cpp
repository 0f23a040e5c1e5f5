#include "ct/paraview.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>
#include <vector>

namespace ct {

namespace {

std::string vtk_num(double v) { return std::isfinite(v) ? fmt::format("{:.9g}", v) : std::string("nan"); }

std::string header(const char* title) { return fmt::format("# vtk DataFile Version 4.2\n{}\nASCII\nDATASET POLYDATA\n", title); }

template <class T>
std::string scalars(const char* name, const char* type, const std::vector<T>& v) {
  std::string s = fmt::format("SCALARS {} {} 1\nLOOKUP_TABLE default\n", name, type);
  for (const T& x : v) {
    if constexpr (std::is_floating_point_v<T>)
      s += vtk_num(x);
    else
      s += fmt::format("{}", x);
    s += '\n';
  }
  return s;
}

}  // namespace

std::string particles_vtk(const Analysis& a, const StarShape& shape, double voxel_mm) {
  const bool sphere = shape.is_sphere();
  const double tip_vox = 0.5 * shape.L_mm / voxel_mm;
  std::vector<Eigen::Vector3d> pts;
  std::vector<int> id, arm, cluster;
  std::vector<double> theta, overlap, bend, radius;
  // the first cut's membership, in particle order (scan_particles has the same order)
  const std::vector<Member>* member =
      a.analyses && !a.analyses->clusters.empty() ? &a.analyses->clusters.front().member : nullptr;
  for (std::size_t i = 0; i < a.particles.size(); ++i) {
    const ParticleResult& r = a.particles[i];
    const double th = r.bends ? r.bends->theta_sum_deg : std::numeric_limits<double>::quiet_NaN();
    const int cl = member ? (*member)[i] == Member::cluster ? 1 : (*member)[i] == Member::other ? 0 : -1 : -1;
    const int na = sphere ? 1 : shape.n_arms();
    for (int k = 0; k < na; ++k) {
      id.push_back(r.id);
      arm.push_back(sphere ? -1 : k);
      theta.push_back(th);
      overlap.push_back(r.overlap);
      cluster.push_back(cl);
      radius.push_back(sphere ? r.radius_vox : 0.5 * shape.d_mm / voxel_mm);
      double b = std::numeric_limits<double>::quiet_NaN();
      if (r.bends && !sphere && shape.n_arms() == 6) {
        b = 0;
        for (std::size_t q = 0; q < kHexapodArmPairs.size(); ++q)
          if (kHexapodArmPairs[q].first == k || kHexapodArmPairs[q].second == k)
            b = std::max(b, std::abs(r.bends->bend_deg[q]));
      }
      bend.push_back(b);
      pts.push_back(r.pose.centre_vox);
      if (!sphere) pts.push_back(r.pose.centre_vox + tip_vox * (r.pose.R * shape.arms[std::size_t(k)]).normalized());
    }
  }
  const std::size_t cells = id.size();
  std::string s = header("libct particles (voxel coordinates): arms as lines from the centre to the tips");
  s += fmt::format("POINTS {} double\n", pts.size());
  for (const auto& p : pts) s += fmt::format("{} {} {}\n", vtk_num(p.x()), vtk_num(p.y()), vtk_num(p.z()));
  if (sphere) {
    s += fmt::format("VERTICES {} {}\n", cells, 2 * cells);
    for (std::size_t c = 0; c < cells; ++c) s += fmt::format("1 {}\n", c);
  } else {
    s += fmt::format("LINES {} {}\n", cells, 3 * cells);
    for (std::size_t c = 0; c < cells; ++c) s += fmt::format("2 {} {}\n", 2 * c, 2 * c + 1);
  }
  s += fmt::format("CELL_DATA {}\n", cells);
  s += scalars("particle_id", "int", id);
  s += scalars("arm", "int", arm);
  s += scalars("theta_sum_deg", "double", theta);
  s += scalars("overlap", "double", overlap);
  s += scalars("bend_of_arm_deg", "double", bend);
  s += scalars("radius_vox", "double", radius);
  s += scalars("cluster", "int", cluster);
  return s;
}

std::string contacts_vtk(const Analysis& a) {
  const std::vector<const Contact*> held = a.contacts ? a.contacts->holding() : std::vector<const Contact*>{};
  std::string s = header("libct contacts (voxel coordinates) at the primary threshold");
  s += fmt::format("POINTS {} double\n", held.size());
  for (const Contact* c : held) s += fmt::format("{} {} {}\n", vtk_num(c->point_vox.x()), vtk_num(c->point_vox.y()), vtk_num(c->point_vox.z()));
  s += fmt::format("VERTICES {} {}\n", held.size(), 2 * held.size());
  for (std::size_t i = 0; i < held.size(); ++i) s += fmt::format("1 {}\n", i);
  if (held.empty()) return s;
  std::vector<long long> ia, ib;
  std::vector<int> aa, ab;
  std::vector<double> gap;
  for (const Contact* c : held) {
    ia.push_back(c->id_a);
    ib.push_back(c->id_b);
    aa.push_back(c->arm_a);
    ab.push_back(c->arm_b);
    gap.push_back(c->gap_vox);
  }
  s += fmt::format("POINT_DATA {}\n", held.size());
  s += scalars("id_a", "long", ia);
  s += scalars("id_b", "long", ib);
  s += scalars("arm_a", "int", aa);
  s += scalars("arm_b", "int", ab);
  s += scalars("gap_vox", "double", gap);
  s += "VECTORS normal double\n";
  for (const Contact* c : held) s += fmt::format("{} {} {}\n", vtk_num(c->normal.x()), vtk_num(c->normal.y()), vtk_num(c->normal.z()));
  return s;
}

std::string skeletons_vtk(const Analysis& a) {
  std::vector<const Eigen::Vector3d*> pts;
  std::vector<int> id;
  std::vector<std::pair<std::size_t, std::size_t>> lines;
  // (z, y, x): the raster order skeleton_vox is in, so a neighbour is found by binary search
  const auto before = [](const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
    return std::tie(u.z(), u.y(), u.x()) < std::tie(v.z(), v.y(), v.x());
  };
  for (const ParticleResult& r : a.particles) {
    const std::vector<Eigen::Vector3d>& v = r.skeleton_vox;
    const std::size_t first = pts.size();
    for (std::size_t n = 0; n < v.size(); ++n) {
      pts.push_back(&v[n]);
      id.push_back(r.id);
      for (int dz = 0; dz <= 1; ++dz)  // the 13 neighbours after it in raster order: each pair once
        for (int dy = dz ? -1 : 0; dy <= 1; ++dy)
          for (int dx = dz || dy ? -1 : 1; dx <= 1; ++dx) {
            const Eigen::Vector3d q = v[n] + Eigen::Vector3d(dx, dy, dz);
            const auto it = std::lower_bound(v.begin() + std::ptrdiff_t(n) + 1, v.end(), q, before);
            if (it != v.end() && *it == q) lines.emplace_back(first + n, first + std::size_t(it - v.begin()));
          }
    }
  }
  std::string s = header("libct skeletons (voxel coordinates): 26-adjacent skeleton voxels joined");
  s += fmt::format("POINTS {} double\n", pts.size());
  for (const Eigen::Vector3d* p : pts) s += fmt::format("{} {} {}\n", vtk_num(p->x()), vtk_num(p->y()), vtk_num(p->z()));
  s += fmt::format("LINES {} {}\n", lines.size(), 3 * lines.size());
  for (const auto& [u, w] : lines) s += fmt::format("2 {} {}\n", u, w);
  if (pts.empty()) return s;
  s += fmt::format("POINT_DATA {}\n", pts.size());
  s += scalars("particle_id", "int", id);
  return s;
}

}  // namespace ct
