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
// A free wall (walls.hpp, the piston) gets the same kicks, v_z ← v_z + (dt/2) (F_applied + F_particles,z)/m, and
// moves with the walls in 3; its particle force is summed in particle order (deterministic).
// R(q) maps principal-frame vectors to the lab; the pose rotation (columns = the shape's body axes, particle.hpp)
// is R(q) Pᵀ where P holds the principal axes in the shape's body frame (P = I for hexapods and spheres). The
// quaternion is renormalised after each step (a 1e-16 correction; it does not break the energy behaviour).
//
// Determinism: pair forces are computed in parallel into a per-pair array, then summed per particle in
// increasing pair index (each particle keeps its ordered list of pairs) — identical for 1 or N OpenMP threads.
// Neighbours, two levels: particle pairs whose bounding spheres are within the skin (cell list, ct/dem/neighbor.hpp),
// and for each such pair the capsule pairs whose axes are within r_a + r_b + skin (only pairs with at least one are
// kept). With D_p the largest displacement of particle p's centre and capsule end points since the last build, both
// are rebuilt when the two largest D_p sum to more than the skin. Exact: every point of a segment moves by at most
// its larger end-point displacement, so a pair left out (distance ≥ r_a + r_b + skin at the build) cannot touch
// before then. So the forces do not depend on when the lists are rebuilt, nor on the skin: the skin is a speed
// parameter only (test_dem_neighbor checks bit-identity across skins). Spring history moves to the new lists by a
// merge of the (i, j)- and (a, b)-sorted old and new lists (no hashing). Within the lists, a capsule pair whose
// clearance at the build exceeds D_i + D_j is skipped (it cannot touch); walls are skipped per particle when its
// bounding sphere cannot reach them.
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
// Mass and inertia from the union's volume and inertia (ct::volume_mm3, ct::inertia_unit_density_mm5).
// ParameterError for a bad shape (body_capsules_m), a mass not > 0, a non-finite inertia or a principal moment ≤ 0.
ParticleType make_particle_type(const StarShape& shape, const Material& material);
// The same with a given mass and body-frame inertia tensor (kg, kg m²); a diagonal tensor (off-diagonal ≤ 1e-12 ×
// its largest entry) keeps P = I, otherwise P = its eigenvectors (det +1).
ParticleType make_particle_type(const StarShape& shape, const Material& material, double mass_kg,
                                const Eigen::Matrix3d& inertia_body_kg_m2);

struct Body {
  int type = 0;
  Eigen::Vector3d x_m{0, 0, 0};
  Eigen::Vector3d v_m_s{0, 0, 0};
  Eigen::Quaterniond q{1, 0, 0, 0};        // principal frame → lab
  Eigen::Vector3d L_body{0, 0, 0};         // angular momentum in the principal frame, kg m²/s
};

// One capsule pair (capsule a of i, capsule b of j) within r_a + r_b + skin at the last neighbour build, with its
// tangential spring; `touching` and xi_m are the state of the last force evaluation (xi_m = 0 when not touching).
struct CapsulePair {
  int a = 0, b = 0;
  bool touching = false;
  double clearance_m = 0.0;  // axis distance − (r_a + r_b) at the build (< skin)
  Eigen::Vector3d xi_m{0, 0, 0};
};
// A particle pair with at least one capsule pair within the skin: its capsule pairs are
// System::capsule_pairs[begin, end), in (a, b) order.
struct PairRecord {
  std::int64_t i = 0, j = 0;               // i < j
  std::int64_t begin = 0, end = 0;
  Eigen::Vector3d f_i{0, 0, 0}, t_i{0, 0, 0}, t_j{0, 0, 0};  // this step's force on i (j gets −f_i), torques
  double max_overlap_m = 0.0;
};
// One wall contact's tangential spring (capsule end point `end` of `capsule` against `wall`).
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
  std::vector<PairRecord> pairs;                      // sorted by (i, j)
  std::vector<CapsulePair> capsule_pairs;             // all pairs' capsule pairs, flat
  // per particle p: pair_codes[pairs_of_begin[p], pairs_of_begin[p + 1]) = increasing 2k (p is pair k's i) or
  // 2k + 1 (p is pair k's j)
  std::vector<std::int64_t> pairs_of_begin, pair_codes;
  std::vector<std::vector<WallSpring>> wall_springs;  // per particle, in (wall, capsule, end) order
  std::vector<Eigen::Vector3d> x_at_build;
  std::vector<double> disp_m;  // D_p: displacement since the last build
  std::vector<std::vector<Segment>> segs_at_build;
  std::vector<std::vector<Segment>> segs_lab;
  std::vector<Eigen::Vector3d> omega_lab;
  std::vector<double> wall_max_overlap_m;
  std::vector<Eigen::Vector3d> wall_force_n;       // [wall]: force of all particles on the wall (last evaluation)
  std::vector<Eigen::Vector3d> wall_force_of_n;    // [particle × wall]: the per-particle terms, summed in order
  bool forces_valid = false;
  SystemStats stats;
};

// Adds a type and sets its laws against all types (restitution e, friction μ of the pair = min of the two
// materials' μ) and against the walls (wall_material, wall restitution/μ).
int add_type(System& sys, const ParticleType& t, double restitution, const Material& wall_material,
             double wall_restitution, double wall_mu, double modulus_softening = 1.0);
// ParameterError for an undefined type or a non-finite position or velocity.
void add_body(System& sys, const Body& b);

Eigen::Matrix3d pose_rotation(const System& sys, const Body& b);  // columns = the shape's body axes
Eigen::Vector3d angular_velocity_lab(const System& sys, const Body& b);

void compute_forces(System& sys);       // forces at the current positions (and neighbour list if needed)
void advance(System& sys, std::int64_t n_steps);  // n_steps of sys.dt_s (ParameterError unless dt_s > 0)

// Σ ½ m v² + ½ Σ_k L_k²/I_k over the particles (translation + rotation); free walls not counted.
double kinetic_energy_j(const System& sys);
double potential_energy_j(const System& sys);  // gravity (relative to z = 0) + elastic normal energy of contacts
std::vector<ContactRecord> contacts(const System& sys);  // the contacts of the last force evaluation

}  // namespace ct::dem
