// The pour protocol, packing fractions and the DEM → scene edge; the protocol is stated in ct/dem/pour.hpp.
#include "ct/dem/pour.hpp"

#include <chrono>
#include <cmath>
#include <ctime>
#include <random>
#include <string>

#include "ct/error.hpp"
#include "ct/units.hpp"

namespace ct::dem {

namespace {

double halton(std::int64_t i, int base) {
  double f = 1, r = 0;
  while (i > 0) {
    f /= base;
    r += f * static_cast<double>(i % base);
    i /= base;
  }
  return r;
}

int arm_of(const ParticleType& t, int capsule, double s) {
  const auto& arms = t.capsules.arms_of_capsule[capsule];
  if (arms.empty()) return -1;
  if (arms.size() == 1) return arms[0];
  return s >= 0.5 ? arms[0] : arms[1];  // p1 = +h e_{arms[0]}, p0 = −h e_{arms[0]} = +h e_{arms[1]}
}
}  // namespace

System make_pour_system(const PourOptions& opt, TimeStepReport* ts_out) {
  if (opt.n_target < 1 || opt.n_per_release < 1)
    throw ParameterError("pour: n_target and n_per_release must be >= 1, found " + std::to_string(opt.n_target) +
                         ", " + std::to_string(opt.n_per_release));
  if (!(opt.tube_radius_m > 0) || !(opt.release_height_m > 0) || !(opt.release_interval_s > 0))
    throw ParameterError("pour: tube_radius_m, release_height_m and release_interval_s must be > 0");
  const ParticleType t = make_particle_type(opt.shape, opt.material);
  if (t.capsules.bounding_radius_m >= opt.tube_radius_m)
    throw ParameterError("pour: the particle (L/2 = " + std::to_string(t.capsules.bounding_radius_m / kMm) +
                         " mm) does not fit in the tube (radius " + std::to_string(opt.tube_radius_m / kMm) + " mm)");
  System sys;
  const double wall_mu = opt.wall_mu < 0 ? opt.material.mu : opt.wall_mu;
  add_type(sys, t, opt.restitution, opt.wall_material, opt.wall_restitution, wall_mu,
           opt.time_step.modulus_softening);
  sys.walls = tube_with_floor(opt.tube_radius_m, opt.tube_height_m, opt.tube_frictionless);
  TimeStepOptions to = opt.time_step;
  const double g = sys.gravity_m_s2.norm();
  if (!(to.v_max_m_s > 0)) to.v_max_m_s = 1.1 * std::sqrt(2 * g * opt.release_height_m);
  const double r = t.capsules.radius_m;
  const TimeStepReport ts = choose_time_step(opt.material, r, 0.5 * r, 0.5 * t.mass_kg, to);
  sys.dt_s = ts.dt_s;
  sys.skin_m = opt.skin_m > 0 ? opt.skin_m : r;
  if (ts_out) *ts_out = ts;
  return sys;
}

std::vector<Pose> poses(const System& sys) {
  std::vector<Pose> out;
  for (const Body& b : sys.bodies) out.push_back({b.x_m / kMm, pose_rotation(sys, b)});
  return out;
}

int count_escaped(const System& sys, double tube_radius_m) {
  int n = 0;
  for (const Body& b : sys.bodies) {
    const double d = sys.types[b.type].capsules.radius_m * 2;
    if (b.x_m.head<2>().norm() > tube_radius_m + d || b.x_m.z() < -d) ++n;
  }
  return n;
}

bool any_nonfinite(const System& sys) {
  for (const Body& b : sys.bodies)
    if (!b.x_m.allFinite() || !b.v_m_s.allFinite() || !b.q.coeffs().allFinite() || !b.L_body.allFinite()) return true;
  return false;
}

PourResult pour(const PourOptions& opt, System* out_system) {
  PourResult res;
  System sys = make_pour_system(opt, &res.time_step);
  const ParticleType& t = sys.types[0];
  const double g = sys.gravity_m_s2.norm();
  res.settle_ke_j = opt.settle_ke_j > 0 ? opt.settle_ke_j : 1e-4 * t.mass_kg * g * opt.shape.d_mm * kMm;
  const double fall_time = std::sqrt(2 * opt.release_height_m / g) + 0.05;
  std::mt19937_64 rng(opt.seed);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  std::normal_distribution<double> N(0.0, 1.0);
  const double rb = t.capsules.bounding_radius_m;
  const double rdisc = opt.tube_radius_m - rb;
  double next_release = 0.0, last_release = 0.0;
  const auto wall0 = std::chrono::steady_clock::now();
  const std::clock_t cpu0 = std::clock();
  while (true) {
    if (res.n_inserted < opt.n_target && sys.time_s >= next_release - 1e-12) {
      for (int k = 0; k < opt.n_per_release && res.n_inserted < opt.n_target; ++k) {
        for (int attempt = 0; attempt < 200; ++attempt) {
          const double rr = rdisc * std::sqrt(U(rng)), th = 2 * M_PI * U(rng);
          Body b;
          b.x_m = Eigen::Vector3d(rr * std::cos(th), rr * std::sin(th), opt.release_height_m);
          Eigen::Quaterniond q(N(rng), N(rng), N(rng), N(rng));
          b.q = q.normalized();
          bool free = true;
          for (const Body& o : sys.bodies)
            if ((o.x_m - b.x_m).squaredNorm() < 4 * rb * rb) {
              free = false;
              break;
            }
          if (!free) continue;
          add_body(sys, b);
          ++res.n_inserted;
          break;
        }
      }
      last_release = sys.time_s;
      next_release += opt.release_interval_s;
    }
    double t_next = sys.time_s + opt.check_interval_s;
    if (res.n_inserted < opt.n_target) t_next = std::min(t_next, next_release);
    const std::int64_t steps = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::ceil((t_next - sys.time_s) / sys.dt_s - 1e-9)));
    advance(sys, steps);
    res.steps += steps;
    res.particle_steps += steps * static_cast<std::int64_t>(sys.bodies.size());
    if (any_nonfinite(sys)) {
      res.nan_found = true;
      break;
    }
    res.ke_per_particle_j = kinetic_energy_j(sys) / static_cast<double>(sys.bodies.size());
    if (res.n_inserted >= opt.n_target && sys.time_s - last_release >= fall_time &&
        res.ke_per_particle_j < res.settle_ke_j) {
      res.settled = true;
      break;
    }
    if (sys.time_s >= opt.max_time_s) break;
  }
  res.wall_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  res.cpu_time_s = static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC;
  res.time_s = sys.time_s;
  res.n_escaped = count_escaped(sys, opt.tube_radius_m);
  res.max_overlap_m = sys.stats.max_overlap_m;
  if (out_system) *out_system = std::move(sys);
  return res;
}

PackingFraction packing_fraction(const System& sys, double tube_radius_m, std::int64_t n_samples) {
  PackingFraction pf;
  if (sys.bodies.empty()) return pf;
  double top = 0, vol = 0;
  std::vector<Eigen::Matrix3d> Rs;
  for (const Body& b : sys.bodies) {
    const ParticleType& t = sys.types[b.type];
    const Eigen::Matrix3d R = pose_rotation(sys, b);
    Rs.push_back(R);
    for (const Segment& s : t.capsules.axes_m) {
      top = std::max(top, (b.x_m + R * s.p0).z() + t.capsules.radius_m);
      top = std::max(top, (b.x_m + R * s.p1).z() + t.capsules.radius_m);
    }
    vol += volume_mm3(t.shape) * kMm * kMm * kMm;
  }
  pf.height_m = top;
  pf.to_top = vol / (M_PI * tube_radius_m * tube_radius_m * top);
  const double z0 = 0.25 * top, z1 = 0.75 * top;
  std::int64_t inside = 0;
  const std::int64_t nb = static_cast<std::int64_t>(sys.bodies.size());
#pragma omp parallel for schedule(static) reduction(+ : inside)
  for (std::int64_t k = 1; k <= n_samples; ++k) {
    const double r = tube_radius_m * std::sqrt(halton(k, 2)), th = 2 * M_PI * halton(k, 3);
    const Eigen::Vector3d p(r * std::cos(th), r * std::sin(th), z0 + (z1 - z0) * halton(k, 5));
    for (std::int64_t i = 0; i < nb; ++i) {
      const Body& b = sys.bodies[i];
      const ParticleType& t = sys.types[b.type];
      const Eigen::Vector3d d = p - b.x_m;
      if (d.squaredNorm() > t.capsules.bounding_radius_m * t.capsules.bounding_radius_m) continue;
      if (signed_distance_mm(t.shape, Rs[i].transpose() * d / kMm) < 0) {
        ++inside;
        break;
      }
    }
  }
  pf.bulk = static_cast<double>(inside) / static_cast<double>(n_samples);
  return pf;
}

synth::Scene to_scene(const System& sys, double voxel_mm, const std::vector<ContactRecord>& cs) {
  if (!(voxel_mm > 0)) throw ParameterError("to_scene: voxel_mm must be > 0, found " + std::to_string(voxel_mm));
  synth::Scene sc;
  for (const ParticleType& t : sys.types) sc.shapes.push_back(t.shape);
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e300), hi = Eigen::Vector3d::Constant(-1e300);
  for (std::int64_t i = 0; i < static_cast<std::int64_t>(sys.bodies.size()); ++i) {
    const Body& b = sys.bodies[i];
    synth::SceneParticle p;
    p.id = i;
    p.shape = b.type;
    p.centre_mm = b.x_m / kMm;
    p.R = pose_rotation(sys, b);
    sc.particles.push_back(p);
    const double rb = sys.types[b.type].capsules.bounding_radius_m / kMm;
    lo = lo.cwiseMin(p.centre_mm - Eigen::Vector3d::Constant(rb));
    hi = hi.cwiseMax(p.centre_mm + Eigen::Vector3d::Constant(rb));
  }
  std::vector<int> tube_index(sys.walls.list.size(), -1);
  for (size_t w = 0; w < sys.walls.list.size(); ++w) {
    const Wall& wall = sys.walls.list[w];
    if (wall.kind == Wall::Kind::Tube) {
      synth::Tube tb;
      const Eigen::Vector3d o = (wall.point_m + wall.offset_m) / kMm;
      const double z_lo = std::max(wall.z_lo_m + wall.offset_m.z(), -1.0) / kMm;
      const double z_hi = std::min(wall.z_hi_m + wall.offset_m.z(), 10.0) / kMm;
      tb.axis_point_mm = Eigen::Vector3d(o.x(), o.y(), z_lo);
      tb.inner_radius_mm = wall.radius_m / kMm;
      tb.outer_radius_mm = tb.inner_radius_mm + 3.0;
      tb.extent_mm = std::make_pair(0.0, z_hi - z_lo);
      tube_index[w] = static_cast<int>(sc.tubes.size());
      sc.tubes.push_back(tb);
      lo = lo.cwiseMin(Eigen::Vector3d(o.x() - tb.outer_radius_mm, o.y() - tb.outer_radius_mm, lo.z()));
      hi = hi.cwiseMax(Eigen::Vector3d(o.x() + tb.outer_radius_mm, o.y() + tb.outer_radius_mm, hi.z()));
    } else if (wall.exclude_radius_m == 0 && wall.normal.z() > 1 - 1e-12 && !sc.floor) {
      sc.floor = synth::Floor{(wall.point_m.z() + wall.offset_m.z()) / kMm, 0.0};
      lo.z() = std::min(lo.z(), sc.floor->z_mm);
    }
  }
  for (const ContactRecord& c : cs) {
    synth::SceneContact s;
    s.a = c.i;
    const ParticleType& ti = sys.types[sys.bodies[c.i].type];
    s.arm_a = arm_of(ti, c.capsule_i, c.s_i);
    if (c.j >= 0) {
      s.b = c.j;
      s.arm_b = arm_of(sys.types[sys.bodies[c.j].type], c.capsule_j, c.s_j);
    } else {
      const int w = static_cast<int>(-1 - c.j);
      if (tube_index[w] >= 0) {
        s.b = synth::kWallId;
        s.arm_b = tube_index[w];
      } else {
        s.b = synth::kFloorId;
        s.arm_b = -1;
      }
    }
    s.point_mm = c.point_m / kMm;
    s.normal = -c.normal;          // scene: from a to b
    s.force_n = -c.force_on_i_n;   // scene: on b by a
    s.overlap_mm = std::max(0.0, c.overlap_m / kMm);
    sc.contacts.push_back(s);
  }
  if (sc.particles.empty() && sc.tubes.empty()) lo = hi = Eigen::Vector3d::Zero();
  const Eigen::Vector3d margin = Eigen::Vector3d::Constant(2 * voxel_mm);
  lo -= margin;
  hi += margin;
  sc.volume.voxel_mm = voxel_mm;
  sc.volume.origin_mm = lo;
  const Eigen::Vector3d ext = (hi - lo) / voxel_mm;
  sc.volume.shape = Shape{static_cast<index_t>(std::ceil(ext.z())) + 1, static_cast<index_t>(std::ceil(ext.y())) + 1,
                          static_cast<index_t>(std::ceil(ext.x())) + 1};
  sc.meta["source"] = "ct::dem";
  sc.meta["time_s"] = sys.time_s;
  sc.meta["dt_s"] = sys.dt_s;
  return sc;
}

}  // namespace ct::dem
