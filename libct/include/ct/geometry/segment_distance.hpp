// Closest points between two line segments in 3D — used by the DEM's capsule contacts and by contact detection.
//
// Segment A = a0 + s (a1 − a0), s ∈ [0,1]; segment B = b0 + t (b1 − b0), t ∈ [0,1]. Returns the minimising
// (s, t), the two points and their distance. Units are the caller's (the function is unit-free).
//
// Robustness (the cases that break the textbook formula):
//   * degenerate segments (a0 == a1 and/or b0 == b1, i.e. points) are handled exactly (s or t = 0);
//   * parallel or nearly parallel segments (|u × v|² ≤ 1e-18 |u|²|v|², i.e. below 1e-9 rad; the distance error of
//     treating them as parallel is then ≤ 1e-9 × the segment length): the minimiser is not unique; the returned
//     s is the midpoint of the part of A that lies over B (the overlap of B's projection onto A with [0,1]),
//     or the nearer end when there is no overlap, and t is the projection of that point, clamped. The distance
//     is continuous through the parallel configuration (it is a min over a compact set); only the reported
//     points can move along the set of equally close pairs.
//   * end-on (collinear) and end-to-side pairs fall out of the clamping steps of the general case.
// Tie rule: in the general case the unique minimiser is returned (the problem is strictly convex).
#pragma once
#include <Eigen/Dense>

namespace ct {

struct SegmentClosest {
  Eigen::Vector3d point_a;  // a0 + s (a1 − a0)
  Eigen::Vector3d point_b;  // b0 + t (b1 − b0)
  double s = 0.0;
  double t = 0.0;
  double distance = 0.0;    // |point_a − point_b|
};

SegmentClosest closest_points_segments(const Eigen::Vector3d& a0, const Eigen::Vector3d& a1, const Eigen::Vector3d& b0,
                                       const Eigen::Vector3d& b1);

}  // namespace ct
