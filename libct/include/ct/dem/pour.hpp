// The pour protocol of the paper (Sec. IV.A) and its outputs (SI inside; poses and scene in mm at the edge).
//
// Protocol: a tube of inner radius R (D = 96 mm) with a floor at z = 0; every release_interval_s (0.12 s) up to
// n_per_release particles are released at rest, at a random orientation (uniform on SO(3): a normalised 4D Gaussian
// quaternion), at random horizontal positions uniform on the disc of radius R − r_b (r_b = L/2, the bounding
// radius), with their centres release_height_m (0.18 m) above the floor; a candidate whose bounding sphere would
// overlap another particle's is redrawn (up to 200 tries; after that it waits for the next release). This repeats
// until n_target particles are in. The pour is settled when, at least fall_time = √(2 h / g) + 0.05 s after the
// last release, the mean kinetic energy (translational + rotational) per particle is below settle_ke_j (default:
// 1e-4 × m g d, the energy of lifting one particle by 1e-4 of its arm diameter — "at rest" for the packing), or it
// stops at max_time_s (reported, settled = false).
// Defaults (the paper): hexapods d = 3 mm, L = 10/20/30 mm of polypropylene (E = 1.5 GPa, ν = 0.43, μ = 0.3,
// ρ = 900 kg/m³); spheres 9.5 mm of acrylic (E = 3 GPa, ν = 0.35, μ = 0.36, ρ = 1180 kg/m³); restitution 0.6
// (the paper's LAMMPS model), tube wall acrylic, wall friction = the particle μ (the paper: particle–tube contacts
// modelled as particle–particle).
// Loss checks: a particle is "escaped" when its centre leaves the tube radius by more than d or falls below −d, and
// any non-finite state is reported (nan_found). The largest overlap seen is reported (max_overlap_m).
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "ct/dem/system.hpp"
#include "ct/dem/timestep.hpp"
#include "ct/particle.hpp"
#include "ct/synth/scene.hpp"

namespace ct::dem {

struct PourOptions {
  StarShape shape;                                 // mm; default: the α = 10 hexapod
  Material material = Material::polypropylene();
  double restitution = 0.6;
  Material wall_material = Material::acrylic();
  double wall_restitution = 0.6;
  double wall_mu = -1;                             // < 0: the particle μ
  double tube_radius_m = 0.048;
  double tube_height_m = 0.30;
  bool tube_frictionless = false;
  int n_target = 250;
  int n_per_release = 5;
  double release_interval_s = 0.12;
  double release_height_m = 0.18;
  double settle_ke_j = -1;                         // < 0: 1e-4 m g d
  double max_time_s = 30.0;
  double check_interval_s = 0.005;                 // how often the settled test runs
  std::uint64_t seed = 1;
  TimeStepOptions time_step{};                     // v_max defaults to √(2 g h) + 10 % when ≤ 0
  double skin_m = -1;                              // < 0: d/2
  PourOptions() : shape(StarShape::hexapod(3.0, 30.0)) { time_step.v_max_m_s = -1; }
};

struct Pose {
  Eigen::Vector3d centre_mm{0, 0, 0};
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  // columns = body axes in the lab
};

struct PourResult {
  TimeStepReport time_step;
  double time_s = 0.0;
  std::int64_t steps = 0;
  std::int64_t particle_steps = 0;
  double wall_time_s = 0.0;
  double cpu_time_s = 0.0;
  bool settled = false;
  double ke_per_particle_j = 0.0;
  double settle_ke_j = 0.0;
  int n_inserted = 0;
  int n_escaped = 0;
  bool nan_found = false;
  double max_overlap_m = 0.0;
};

// Sets up the system (types, laws, walls, time step) for the pour options — no particles yet. ParameterError for
// n_target or n_per_release < 1, a non-positive tube radius, release height or interval, a particle wider than the
// tube, or the errors of make_particle_type / choose_time_step.
System make_pour_system(const PourOptions& opt, TimeStepReport* ts = nullptr);
// Runs the whole protocol on a fresh system; the final system is returned through `out_system` when given.
PourResult pour(const PourOptions& opt, System* out_system = nullptr);

// Each body's pose in mm (centre) with the shape's rotation (pose_rotation), in body order.
std::vector<Pose> poses(const System& sys);
// Particle ↔ wall checks used by pour (and the tests): escaped count, any non-finite state.
int count_escaped(const System& sys, double tube_radius_m);
bool any_nonfinite(const System& sys);

// Packing fractions, the particle volume being the true union volume (ct::volume_mm3):
//   to_top: N V / (π R² H), H = the highest particle surface point above the floor;
//   bulk:   the solid fraction of the tube slab z ∈ [H/4, 3H/4] (mid-bed: the floor and top layers excluded),
//           measured by n_samples quasi-random points (a fixed Halton sequence) in the slab tested for being inside
//           any particle (ct::signed_distance_mm); standard error ≈ √(φ(1−φ)/n).
struct PackingFraction {
  double to_top = 0.0;
  double bulk = 0.0;
  double height_m = 0.0;
};
PackingFraction packing_fraction(const System& sys, double tube_radius_m, std::int64_t n_samples = 200000);

// The DEM → scene edge (mm): shapes, particles (ids = body index), the tube(s) and the floor of `walls`, and the
// contacts (scene convention: normal from a to b, force on b by a; walls: b = kWallId with arm_b = tube index, or
// kFloorId). The volume geometry covers the tube (or the particles) at voxel_mm with a 2-voxel margin.
// ParameterError unless voxel_mm > 0.
synth::Scene to_scene(const System& sys, double voxel_mm, const std::vector<ContactRecord>& contacts);

}  // namespace ct::dem
