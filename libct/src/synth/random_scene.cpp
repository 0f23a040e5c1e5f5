#include "ct/synth/random_scene.hpp"

#include <cmath>
#include <random>

#include <fmt/core.h>

#include "ct/error.hpp"
#include "ct/geometry/segment_distance.hpp"

namespace ct::synth {

namespace {

struct Segment {
  Eigen::Vector3d a, b;
};

// The particle's arms as lab-frame axis segments (centre → cap centre); a sphere is one point segment.
std::vector<Segment> arm_segments(const StarShape& s, const Eigen::Vector3d& c, const Eigen::Matrix3d& R) {
  std::vector<Segment> out;
  if (s.is_sphere()) return {{c, c}};
  for (const auto& a : s.arms) out.push_back({c, c + R * a * s.arm_half_length_mm()});
  return out;
}

}  // namespace

Scene random_packing(const RandomPackingParams& p) {
  const Shape& vs = p.volume_shape;
  if (vs.nz < 1 || vs.ny < 1 || vs.nx < 1)
    throw ParameterError("random_packing: volume_shape " + to_string(vs) + " must have positive extents");
  if (!(std::isfinite(p.voxel_mm) && p.voxel_mm > 0))
    throw ParameterError(fmt::format("random_packing: voxel_mm = {} must be > 0", p.voxel_mm));
  if (p.count < 0) throw ParameterError(fmt::format("random_packing: count = {} must be ≥ 0", p.count));
  if (!(std::isfinite(p.min_gap_mm) && p.min_gap_mm >= 0))
    throw ParameterError(fmt::format("random_packing: min_gap_mm = {} must be ≥ 0", p.min_gap_mm));
  if (!std::isfinite(p.margin_mm)) throw ParameterError("random_packing: margin_mm must be finite");

  Scene sc;
  sc.volume.shape = vs;
  sc.volume.voxel_mm = p.voxel_mm;
  sc.volume.origin_mm = Eigen::Vector3d::Zero();
  sc.shapes = {p.shape};
  sc.meta = {{"generator", "random_packing"}, {"seed", p.seed}, {"min_gap_mm", p.min_gap_mm}};

  const double reach = p.shape.is_sphere() ? p.shape.radius_mm() : p.shape.arm_half_length_mm() + p.shape.radius_mm();
  const Eigen::Vector3d hi_mm = p.voxel_mm * Eigen::Vector3d(double(vs.nx - 1), double(vs.ny - 1), double(vs.nz - 1));
  const double lo = reach + p.margin_mm;
  for (int a = 0; a < 3; ++a)
    if (hi_mm[a] - lo < lo)
      throw ParameterError(fmt::format("random_packing: a particle of reach {:.4g} mm (+ margin {:.4g} mm) does not "
                                       "fit in the volume {} at {} mm per voxel",
                                       reach, p.margin_mm, to_string(vs), p.voxel_mm));
  std::mt19937_64 rng(p.seed);
  std::uniform_real_distribution<double> ux(lo, hi_mm.x() - lo), uy(lo, hi_mm.y() - lo), uz(lo, hi_mm.z() - lo);
  std::normal_distribution<double> g(0.0, 1.0);
  const double clearance = p.shape.d_mm + p.min_gap_mm;  // between axes
  std::vector<std::vector<Segment>> placed;
  std::vector<Eigen::Vector3d> centres;
  const long long max_attempts = static_cast<long long>(p.max_attempts_per_particle) * std::max(p.count, 1);
  long long attempts = 0;
  while (static_cast<int>(placed.size()) < p.count && attempts < max_attempts) {
    ++attempts;
    const Eigen::Vector3d c(ux(rng), uy(rng), uz(rng));
    Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
    q.normalize();
    const Eigen::Matrix3d R = q.toRotationMatrix();
    const auto segs = arm_segments(p.shape, c, R);
    bool ok = true;
    for (std::size_t o = 0; o < placed.size() && ok; ++o) {
      if ((centres[o] - c).norm() >= 2 * reach + p.min_gap_mm) continue;
      for (const auto& s : segs)
        for (const auto& t : placed[o])
          if (closest_points_segments(s.a, s.b, t.a, t.b).distance < clearance) ok = false;
    }
    if (!ok) continue;
    SceneParticle sp;
    sp.id = static_cast<std::int64_t>(placed.size());
    sp.shape = 0;
    sp.centre_mm = c;
    sp.R = R;
    sc.particles.push_back(sp);
    placed.push_back(segs);
    centres.push_back(c);
  }
  if (static_cast<int>(placed.size()) < p.count)
    throw ParameterError(fmt::format("random_packing: placed only {} of count = {} particles in {} attempts; lower "
                                     "count or min_gap_mm, or enlarge the volume",
                                     placed.size(), p.count, attempts));
  return sc;
}

}  // namespace ct::synth
