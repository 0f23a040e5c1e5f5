// Capsule–capsule contact geometry; equations in ct/dem/capsule_contact.hpp.
#include "ct/dem/capsule_contact.hpp"

#include <cmath>

#include "ct/error.hpp"
#include "ct/geometry/segment_distance.hpp"

namespace ct::dem {

CapsuleContact capsule_contact(const Segment& a, double r_a, const Segment& b, double r_b) {
  const SegmentClosest c = closest_points_segments(a.p0, a.p1, b.p0, b.p1);
  CapsuleContact out;
  out.s = c.s;
  out.t = c.t;
  out.distance = c.distance;
  out.overlap = r_a + r_b - c.distance;
  out.touching = out.overlap > 0.0;
  Eigen::Vector3d d = c.point_a - c.point_b;
  const double len2 = std::max({(a.p1 - a.p0).squaredNorm(), (b.p1 - b.p0).squaredNorm(), (r_a + r_b) * (r_a + r_b)});
  if (c.distance * c.distance > 1e-28 * len2) {  // distance > 1e-14 × the length scale
    out.normal = d / c.distance;
  } else {
    // Axes intersect: the normal is a convention (see header).
    const Eigen::Vector3d u = a.p1 - a.p0, v = b.p1 - b.p0;
    Eigen::Vector3d n = u.cross(v);
    if (n.squaredNorm() < 1e-24 * std::max(1e-300, u.squaredNorm() * v.squaredNorm())) {
      const Eigen::Vector3d base = u.squaredNorm() > 0 ? u : (v.squaredNorm() > 0 ? v : Eigen::Vector3d(1, 0, 0));
      n = base.unitOrthogonal();
    }
    n.normalize();
    const Eigen::Vector3d mid = 0.5 * (a.p0 + a.p1) - 0.5 * (b.p0 + b.p1);
    if (n.dot(mid) < 0) n = -n;
    out.normal = n;
  }
  out.point = c.point_b + (r_b - 0.5 * out.overlap) * out.normal;
  return out;
}

BodyCapsules body_capsules_m(const StarShape& shape) {
  if (!(shape.d_mm > 0.0) || !(shape.L_mm >= shape.d_mm))
    throw ParameterError("body_capsules_m: need 0 < d_mm <= L_mm, found d_mm=" + std::to_string(shape.d_mm) +
                         " L_mm=" + std::to_string(shape.L_mm));
  BodyCapsules bc;
  const double mm = 1e-3;
  bc.radius_m = shape.radius_mm() * mm;
  const double h_m = shape.arm_half_length_mm() * mm;
  if (shape.is_sphere()) {
    bc.axes_m.push_back({Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()});
    bc.arms_of_capsule.push_back({});
    bc.bounding_radius_m = bc.radius_m;
    return bc;
  }
  const int n = shape.n_arms();
  std::vector<bool> used(n, false);
  for (int a = 0; a < n; ++a) {
    if (used[a]) continue;
    used[a] = true;
    const Eigen::Vector3d ea = shape.arms[a].normalized();
    int partner = -1;
    for (int b = a + 1; b < n; ++b)
      if (!used[b] && shape.arms[b].normalized().dot(ea) < -1.0 + 1e-12) {
        partner = b;
        break;
      }
    if (partner >= 0) {
      used[partner] = true;
      bc.axes_m.push_back({-h_m * ea, h_m * ea});
      bc.arms_of_capsule.push_back({a, partner});
    } else {
      bc.axes_m.push_back({Eigen::Vector3d::Zero(), h_m * ea});
      bc.arms_of_capsule.push_back({a});
    }
  }
  bc.bounding_radius_m = h_m + bc.radius_m;
  return bc;
}

}  // namespace ct::dem
