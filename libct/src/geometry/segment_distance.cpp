// Closest points between two segments: minimise |a0 + s u − b0 − t v|² over the unit square (s,t) ∈ [0,1]².
//   With u = a1 − a0, v = b1 − b0, w = a0 − b0:  A = u·u, B = u·v, C = v·v, D = u·w, E = v·w,
//   unconstrained stationary point: s = (B E − C D) / (A C − B²), t = (A E − B D) / (A C − B²).
// The constrained minimum is found by clamping s, recomputing t = clamp((B s + E) / C), and, when t was
// clamped, recomputing s = clamp((B t − D) / A) (the standard two-step clamping, exact for a convex quadratic on
// a box since each step is the exact 1D minimiser on an edge). See segment_distance.hpp for the parallel rule.
#include "ct/geometry/segment_distance.hpp"

#include <algorithm>
#include <cmath>

namespace ct {

namespace {
inline double clamp01(double x) { return std::min(1.0, std::max(0.0, x)); }
}  // namespace

SegmentClosest closest_points_segments(const Eigen::Vector3d& a0, const Eigen::Vector3d& a1, const Eigen::Vector3d& b0,
                                       const Eigen::Vector3d& b1) {
  const Eigen::Vector3d u = a1 - a0, v = b1 - b0, w = a0 - b0;
  const double A = u.squaredNorm(), B = u.dot(v), C = v.squaredNorm(), D = u.dot(w), E = v.dot(w);
  // A length is "zero" relative to the other segment and to the separation; 1e-24 of the squared scale.
  const double scale2 = std::max({A, C, w.squaredNorm(), 1e-300});
  const double tiny = 1e-24 * scale2;
  double s = 0.0, t = 0.0;
  if (A <= tiny && C <= tiny) {
    s = t = 0.0;
  } else if (A <= tiny) {
    s = 0.0;
    t = clamp01(E / C);
  } else if (C <= tiny) {
    t = 0.0;
    s = clamp01(-D / A);
  } else {
    const double denom = u.cross(v).squaredNorm();  // = A C − B², without the cancellation
    if (denom <= 1e-18 * A * C) {
      // Parallel: B's end points project onto A's line at s = (b·u − a0·u)/A, i.e. −D/A and (B − D)/A.
      const double sb0 = -D / A, sb1 = (B - D) / A;
      const double lo = std::max(0.0, std::min(sb0, sb1)), hi = std::min(1.0, std::max(sb0, sb1));
      if (lo <= hi) {
        s = 0.5 * (lo + hi);
      } else {
        s = (std::max(sb0, sb1) < 0.0) ? 0.0 : 1.0;  // B lies entirely before or after A
      }
      t = clamp01((B * s + E) / C);
      s = clamp01((B * t - D) / A);
      if (lo <= hi) s = std::min(hi, std::max(lo, s));  // stay inside the overlap (the distance is flat there)
    } else {
      s = clamp01((B * E - C * D) / denom);
      t = (B * s + E) / C;
      if (t < 0.0) {
        t = 0.0;
        s = clamp01(-D / A);
      } else if (t > 1.0) {
        t = 1.0;
        s = clamp01((B - D) / A);
      }
    }
  }
  SegmentClosest r;
  r.s = s;
  r.t = t;
  r.point_a = a0 + s * u;
  r.point_b = b0 + t * v;
  r.distance = (r.point_a - r.point_b).norm();
  return r;
}

}  // namespace ct
