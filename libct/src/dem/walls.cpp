// Wall contacts; equations in ct/dem/walls.hpp.
#include "ct/dem/walls.hpp"

#include <cmath>

namespace ct::dem {

Wall Wall::plane(const Eigen::Vector3d& point_m, const Eigen::Vector3d& normal, bool frictionless) {
  Wall w;
  w.kind = Kind::Plane;
  w.point_m = point_m;
  w.normal = normal.normalized();
  w.frictionless = frictionless;
  return w;
}

Wall Wall::tube(double radius_m, double z_lo_m, double z_hi_m, bool frictionless) {
  Wall w;
  w.kind = Kind::Tube;
  w.radius_m = radius_m;
  w.z_lo_m = z_lo_m;
  w.z_hi_m = z_hi_m;
  w.frictionless = frictionless;
  return w;
}

WallHit wall_contact(const Wall& w, const Eigen::Vector3d& p, double r) {
  WallHit h;
  const Eigen::Vector3d o = w.point_m + w.offset_m;
  if (w.kind == Wall::Kind::Plane) {
    if (w.exclude_radius_m > 0) {
      const Eigen::Vector2d c = w.exclude_centre_m;  // fixed in the lab (the bottom tube's footprint)
      if ((p.head<2>() - c).norm() <= w.exclude_radius_m) return h;
    }
    h.overlap_m = r - (p - o).dot(w.normal);
    h.normal = w.normal;
  } else {
    if (p.z() < w.z_lo_m + w.offset_m.z() || p.z() > w.z_hi_m + w.offset_m.z()) return h;
    const Eigen::Vector2d rad = p.head<2>() - o.head<2>();
    const double rho = rad.norm();
    h.overlap_m = rho + r - w.radius_m;
    if (rho > 0) h.normal = Eigen::Vector3d(-rad.x() / rho, -rad.y() / rho, 0.0);
    else h.normal = Eigen::Vector3d(1, 0, 0);
  }
  h.touching = h.overlap_m > 0;
  h.point_m = p - (r - 0.5 * h.overlap_m) * h.normal;
  return h;
}

Walls tube_with_floor(double radius_m, double height_m, bool tube_frictionless) {
  Walls ws;
  ws.list.push_back(Wall::plane({0, 0, 0}, {0, 0, 1}));
  ws.list.push_back(Wall::tube(radius_m, 0.0, height_m, tube_frictionless));
  return ws;
}

Walls shear_cell_walls(const ShearCell& c) {
  Walls ws;
  ws.list.push_back(Wall::plane({0, 0, 0}, {0, 0, 1}));
  // Each tube acts up to the gap's mid-plane, so no capsule end can slip through the 1 mm gap (d = 3 mm).
  const double z_mid = c.bottom_height_m + 0.5 * c.gap_m;
  ws.list.push_back(Wall::tube(c.radius_m, 0.0, z_mid, c.tube_frictionless));
  ws.list.push_back(Wall::tube(c.radius_m, z_mid, c.top_height_m, c.tube_frictionless));
  Wall sup = Wall::plane({0, 0, c.bottom_height_m + c.gap_m}, {0, 0, 1}, true);
  // Active where the point is outside the bottom tube's footprint (fixed in the lab, not moved by the offset).
  sup.exclude_radius_m = c.radius_m;
  sup.linear = true;
  sup.k_lin_n_m = c.support_k_n_m;
  ws.list.push_back(sup);
  return ws;
}

}  // namespace ct::dem
