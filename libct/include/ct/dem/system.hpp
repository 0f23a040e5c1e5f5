// The DEM system: particle types, walls, state, and the stepping of rigid star particles (SI units inside).
//
// Particles are rigid unions of capsules (ct/dem/capsule_contact.hpp). Contacts: every capsule of particle i
// against every capsule of particle j (9 pairs for two hexapods), Hertz–Mindlin with one tangential spring per
// capsule-pair contact keyed by (i, capsule a, j, capsule b) (ct/dem/hertz_mindlin.hpp); walls
// (ct/dem/walls.hpp) per capsule end point.
//
// Integration (document of record; ct/dem/integrator.cpp implements it). Velocity Verlet for translation and the
// NO_SQUISH symplectic splitting for rotation (Miller, Eleftheriou, Pattnaik, Ndirango & Newns 2002, J. Chem. Phys.
// 116:8649; the scheme of LAMMPS fix rigid/nve), in the principal body frame with principal moments I_k and body
// angular momentum L (ω_body,k = L_k/I_k):
//   1. v ← v + (dt/2) F/m,   L ← L + (dt/2) Rᵀ τ                                  (half kick, lab torque τ)
//   2. x ← x + dt v
//      free rotation by the exact sub-flows of H_k = L_k²/(2 I_k), in the order 3(dt/2) 2(dt/2) 1(dt) 2(dt/2) 3(dt/2):
//      a sub-flow k over h turns the body about its axis k by φ = h L_k/I_k:  q ← q ⊗ (cos φ/2, sin φ/2 e_k),
//      and L ← R_k(−φ) L (the body-frame momentum counter-rotates)               (symplectic, time-reversible)
//   3. t ← t + dt; walls move; forces F, τ from the new positions and the half-step velocities v, ω
//   4. v ← v + (dt/2) F/m,   L ← L + (dt/2) Rᵀ τ
// R(q) maps principal-frame vectors to the lab; the pose rotation (columns = the shape's body axes, particle.hpp)
// is R(q) Pᵀ where P holds the principal axes in the shape's body frame (P = I for hexapods and spheres). The
// quaternion is renormalised after each step (a 1e-16 correction; it does not break the energy behaviour).
//
// Determinism: pair forces are computed in parallel into a per-pair array, then summed per particle in
// increasing pair index (each particle keeps its ordered list of pairs) — identical for 1 or N OpenMP threads.
// Neighbours, two levels: particle pairs whose bounding spheres are within the skin (cell list, ct/dem/neighbor.hpp),
// and for each such pair the capsule pairs whose axes are within r_a + r_b + skin. Both are rebuilt when any capsule
// end point has moved more than skin/2 since the last build (translation or rotation). Exact: every point of a
// segment moves by at most the larger end-point displacement, so a capsule pair left out cannot touch before then.
#pragma once
#include <cstdint>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/Geometry>

#include "ct/dem/capsule_contact.hpp"
#include "ct/dem/hertz_mindlin.hpp"
#include "ct/dem/neighbor.hpp"
#include "ct/dem/walls.hpp"
#include "ct/particle.hpp"

namespace ct::dem {

struct ParticleType {
  StarShape shape;                     // mm (the shared model)
  BodyCapsules capsules;               // m, body frame
  Material material;
  double mass_kg = 0.0;
  Eigen::Vector3d inertia_kg_m2{0, 0, 0};  // principal moments
  Eigen::Matrix3d principal_axes = Eigen::Matrix3d::Identity();  // P: columns = principal axes in the body frame
};
// Mass and inertia from the union's true volume and inertia (ct::volume_mm3, ct::inertia_unit_density_mm5).
ParticleType make_particle_type(const StarShape& shape, const Material& material);
// The same with a given mass and body-frame inertia tensor (kg, kg m²).
ParticleType make_particle_type(const StarShape& shape, const Material& material, double mass_kg,
                                const Eigen::Matrix3d& inertia_body_kg_m2);

struct Body {
  int type = 0;
  Eigen::Vector3d x_m{0, 0, 0};
  Eigen::Vector3d v_m_s{0, 0, 0};
  Eigen::Quaterniond q{1, 0, 0, 0};        // principal frame → lab
  Eigen::Vector3d L_body{0, 0, 0};         // angular momentum in the principal frame, kg m²/s
};

// One capsule-pair contact's tangential spring, carried while the contact lasts.
struct SpringRecord {
  int a = 0, b = 0;                        // capsule indices on i and j
  Eigen::Vector3d xi_m{0, 0, 0};
};
struct PairRecord {
  std::int64_t i = 0, j = 0;               // i < j
  std::vector<std::pair<int, int>> candidates;  // capsule pairs (a, b) within r_a + r_b + skin at the last build
  std::vector<SpringRecord> springs;       // active contacts, in (a, b) order
  Eigen::Vector3d f_i{0, 0, 0}, t_i{0, 0, 0}, t_j{0, 0, 0};  // this step's force on i (j gets −f_i), torques
  double max_overlap_m = 0.0;
};
struct WallSpring {
  int wall = 0, capsule = 0, end = 0;
  Eigen::Vector3d xi_m{0, 0, 0};
};

// A contact as reported (SI): particle–particle (j ≥ 0) or particle–wall (j = −1 − wall index).
struct ContactRecord {
  std::int64_t i = 0, j = 0;
  int capsule_i = 0, capsule_j = 0;        // capsule indices (BodyCapsules); capsule_j = end point for walls
  Eigen::Vector3d point_m{0, 0, 0};
  Eigen::Vector3d normal{0, 0, 1};         // from j (or the wall) towards i
  Eigen::Vector3d force_on_i_n{0, 0, 0};
  double overlap_m = 0.0;
  double s_i = 0.0, s_j = 0.0;             // closest-point parameters on the capsule axes (wall: s_i = end point)
};

struct SystemStats {
  std::int64_t steps = 0;
  std::int64_t neighbor_builds = 0;
  double max_overlap_m = 0.0;              // largest overlap seen (particle–particle or wall) since reset
};

struct System {
  // set-up
  std::vector<ParticleType> types;
  std::vector<std::vector<ContactLaw>> laws;  // [type][type]
  std::vector<ContactLaw> wall_laws;          // [type] (per wall friction: Wall::frictionless overrides μ)
  Walls walls;
  Eigen::Vector3d gravity_m_s2{0, 0, -9.81};
  double dt_s = 1e-6;
  double skin_m = 1e-3;
  // state
  std::vector<Body> bodies;
  double time_s = 0.0;
  // work data (derived; kept between steps)
  std::vector<Eigen::Vector3d> force_n, torque_nm;
  std::vector<PairRecord> pairs;
  std::vector<std::vector<std::int64_t>> pairs_of;  // per particle: pair indices, increasing (2k: as i, 2k+1: as j)
  std::vector<std::vector<WallSpring>> wall_springs;
  std::vector<Eigen::Vector3d> x_at_build;
  std::vector<std::vector<Segment>> segs_at_build;
  std::vector<std::vector<Segment>> segs_lab;
  std::vector<Eigen::Vector3d> omega_lab;
  std::vector<double> wall_max_overlap_m;
  bool forces_valid = false;
  SystemStats stats;
};

// Adds a type and sets its laws against all types (restitution e, friction μ of the pair = min of the two
// materials' μ) and against the walls (wall_material, wall restitution/μ).
int add_type(System& sys, const ParticleType& t, double restitution, const Material& wall_material,
             double wall_restitution, double wall_mu, double modulus_softening = 1.0);
void add_body(System& sys, const Body& b);

Eigen::Matrix3d pose_rotation(const System& sys, const Body& b);  // columns = the shape's body axes
Eigen::Vector3d angular_velocity_lab(const System& sys, const Body& b);

void compute_forces(System& sys);       // forces at the current positions (and neighbour list if needed)
void advance(System& sys, std::int64_t n_steps);

double kinetic_energy_j(const System& sys);
double potential_energy_j(const System& sys);  // gravity (relative to z = 0) + elastic normal energy of contacts
std::vector<ContactRecord> contacts(const System& sys);  // the contacts of the last force evaluation

}  // namespace ct::dem
