// Contact geometry of sphero-cylinders (capsules) — the DEM's exact arm–arm, arm–sphere and sphere–sphere test.
//
// A capsule is the set of points within radius r of the segment [p0, p1]; a sphere is a capsule with p0 == p1.
// Two capsules A, B touch when the distance between their axes, dist(A, B) (ct::closest_points_segments), is below
// r_A + r_B. Then (units are the caller's; the DEM passes metres):
//   overlap δ = r_A + r_B − dist(A, B)                       (> 0 when touching)
//   normal  n = (c_A − c_B) / |c_A − c_B|                     (unit, from B towards A; the force on A is +F_n n)
//   point   x = c_B + (r_B − δ/2) n                           (midway between the two surface points on the line)
// where c_A, c_B are the closest axis points. δ and n are continuous in the configuration while dist > 0 (the
// distance is a min over a compact set; at a parallel configuration all minimising pairs share the same n), so the
// normal force has no jump when two arms pass through parallel. Only when the axes intersect (dist = 0, overlap =
// r_A + r_B, never reached in a sane run) is n set by convention: ±(u × v)/|u × v| (or any perpendicular of u when
// parallel), signed so that n · (mid_A − mid_B) ≥ 0.
//
// A star particle's capsules (body frame): opposite arm pairs are merged into one full capsule through the centre
// (a hexapod = 3 capsules of axis length L − d, i.e. cap centre to cap centre), an unpaired arm is a capsule from
// the centre to its cap centre, and a sphere is one zero-length capsule at the centre. So a hexapod pair has 9
// capsule pairs. Conventions as in ct/particle.hpp; the lengths returned are in metres (the DEM edge: ×1e-3).
#pragma once
#include <vector>

#include <Eigen/Dense>

#include "ct/particle.hpp"

namespace ct::dem {

struct Segment {
  Eigen::Vector3d p0, p1;
};

struct CapsuleContact {
  bool touching = false;     // δ > 0
  double overlap = 0.0;      // δ (negative: the gap)
  double distance = 0.0;     // axis distance
  Eigen::Vector3d normal{0, 0, 1};
  Eigen::Vector3d point{0, 0, 0};
  double s = 0.0, t = 0.0;   // closest-point parameters on A and B
};

CapsuleContact capsule_contact(const Segment& a, double r_a, const Segment& b, double r_b);

// The capsule axes of a star shape in the body frame, in metres (see above). arm_of_capsule[c] lists the arms
// (indices into StarShape::arms) that capsule c represents (two for a merged opposite pair, one otherwise, none
// for the sphere).
struct BodyCapsules {
  std::vector<Segment> axes_m;
  std::vector<std::vector<int>> arms_of_capsule;
  double radius_m = 0.0;
  double bounding_radius_m = 0.0;  // max distance of any surface point from the centre
};
// ParameterError unless 0 < d ≤ L.
BodyCapsules body_capsules_m(const StarShape& shape);

}  // namespace ct::dem
