// The synthetic scene: what the DEM writes and the renderer and the ground truth read.
//
// A scene is a list of particle shapes (ct::StarShape), particles placed in the LAB frame (mm), optional container
// walls (tubes) and floor, the geometry of the volume to render (so lab mm ↔ voxel coordinates are explicit), and
// optionally the contacts the DEM found.
//
// Conventions:
//   * lab frame in mm, right-handed, gravity along −z. The volume's axes are the lab axes: voxel (x, y, z) runs
//     along lab X, Y, Z. Voxel [i, j, k] of the (nz, ny, nx) volume is centred at voxel coordinates
//     (x, y, z) = (k, j, i) (see volume.hpp), i.e. at lab  p_mm = origin_mm + voxel_mm · (k, j, i).
//     Hence  vox = (p_mm − origin_mm) / voxel_mm  and  p_mm = origin_mm + voxel_mm · vox.  Voxels are isotropic.
//   * particle rotation R: columns are the body axes in the lab frame, p_lab = centre + R · p_body (particle.hpp);
//     hexapod arm a points along (−1)^a × column ⌊a/2⌋.
//   * a bent arm (ArmBend): the arm's centreline is straight from the centre out to `start_mm` along the arm
//     direction a, then a circular arc of length h − start_mm (h = L/2 − d/2, so the centreline keeps its length)
//     lying in the plane spanned by (a, b), b = bend_dir_body (a unit body vector ⟂ a), starting tangent to a and
//     turning towards +b so that the tip tangent is cos φ · a + sin φ · b, φ = tip_angle_deg (negative φ turns
//     towards −b). The arm's solid is every point within d/2 of that centreline (tube + hemispherical cap).
//     φ = 0 is a straight arm. |φ| < 180°.
//   * contacts: normal is a unit lab vector pointing from particle a to particle b (for a wall or floor contact:
//     from the particle into the wall); force_n is the force ON b BY a in newtons (lab); overlap_mm ≥ 0 is the
//     penetration depth. Particle ids ≥ 0; id_b = kWallId (−1) for a tube wall (arm_b is then the tube index),
//     kFloorId (−2) for the floor. arm = −1 when the particle is a sphere (no arms).
//
// JSON file format (all lengths mm, angles degrees; written by write_scene, read by read_scene):
//   {
//     "format": "ct-scene", "version": 1,
//     "volume":   {"shape": [nz, ny, nx], "voxel_mm": 0.08, "origin_mm": [X0, Y0, Z0]},
//     "shapes":   [{"kind": "hexapod", "d_mm": 3.0, "L_mm": 30.0},
//                  {"kind": "sphere",  "d_mm": 9.5},
//                  {"kind": "star", "d_mm": 3.0, "L_mm": 20.0, "arms": [[1,0,0], ...]}],   // other arm sets
//     "particles": [{"id": 0, "shape": 0, "centre_mm": [X, Y, Z],
//                    "rotation": [[r00, r01, r02], [r10, r11, r12], [r20, r21, r22]],        // rows of R
//                    "bends": [{"arm": 0, "tip_angle_deg": 4.0, "bend_dir_body": [0, 1, 0], "start_mm": 0.0}]}],
//                                                          // "bends" optional; arms not listed are straight
//     "tubes":    [{"axis_point_mm": [X, Y, Z], "axis_dir": [0, 0, 1], "inner_radius_mm": 48.0,
//                   "outer_radius_mm": 51.0, "extent_mm": [t0, t1]}],  // optional list; extent = axial range from
//                                                          // axis_point along axis_dir, omitted = infinite
//     "floor":    {"z_mm": 0.0, "thickness_mm": 0.0},      // optional; top surface at z_mm; thickness 0 = not drawn
//     "contacts": [{"a": 0, "b": 1, "arm_a": 2, "arm_b": 5, "point_mm": [X, Y, Z], "normal": [nx, ny, nz],
//                   "force_n": [fx, fy, fz], "overlap_mm": 0.01}],   // optional (force_n, overlap_mm optional)
//     "meta":     {...}                                    // optional, free-form (provenance, time, strain, ...)
//   }
// read_scene validates: types, sizes, finite numbers, d > 0, L ≥ d, rotation orthonormal with det +1 (to 1e-6),
// shape indices in range, unique particle ids, bend arms in range with bend_dir ⟂ arm (to 1e-6, then
// re-orthonormalised), 0 ≤ start_mm ≤ h, |tip| < 180, 0 < inner ≤ outer radius; any violation throws
// ct::InputError naming the file and the JSON key (e.g. "particles[3].rotation").
#pragma once
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <nlohmann/json.hpp>

#include "ct/particle.hpp"
#include "ct/volume.hpp"

namespace ct::synth {

inline constexpr std::int64_t kWallId = -1;   // contact partner: a tube wall
inline constexpr std::int64_t kFloorId = -2;  // contact partner: the floor

struct ArmBend {
  double tip_angle_deg = 0.0;                           // φ: tip tangent turned by φ from the arm direction
  Eigen::Vector3d bend_dir_body = Eigen::Vector3d::Zero();  // unit, ⟂ arm direction (body frame)
  double start_mm = 0.0;                                // straight from the centre up to here, then the arc
  bool straight() const { return tip_angle_deg == 0.0; }
};

struct SceneParticle {
  std::int64_t id = 0;
  int shape = 0;                                         // index into Scene::shapes
  Eigen::Vector3d centre_mm = Eigen::Vector3d::Zero();   // lab frame
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();       // columns = body axes in the lab frame
  std::vector<ArmBend> bends;                            // empty (all straight) or one per arm of the shape
  bool bent() const;                                     // any arm with a non-zero tip angle
};

struct Tube {
  Eigen::Vector3d axis_point_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_dir = Eigen::Vector3d::UnitZ();   // unit
  double inner_radius_mm = 48.0;
  double outer_radius_mm = 51.0;
  std::optional<std::pair<double, double>> extent_mm;    // axial range [t0, t1] from axis_point; none = infinite
};

struct Floor {
  double z_mm = 0.0;          // top surface (particles rest above)
  double thickness_mm = 0.0;  // > 0: rendered as a slab [z − thickness, z] at the wall level; 0: not drawn
};

struct VolumeGeometry {
  Shape shape{};                                        // (nz, ny, nx)
  double voxel_mm = 1.0;                                // isotropic voxel size
  Eigen::Vector3d origin_mm = Eigen::Vector3d::Zero();  // lab position of the centre of voxel [0, 0, 0]

  Eigen::Vector3d to_vox(const Eigen::Vector3d& p_mm) const { return (p_mm - origin_mm) / voxel_mm; }
  Eigen::Vector3d to_mm(const Eigen::Vector3d& vox) const { return origin_mm + voxel_mm * vox; }
};

struct SceneContact {
  std::int64_t a = 0, b = 0;     // particle ids; b = kWallId / kFloorId for walls
  int arm_a = -1, arm_b = -1;    // arm indices (−1: sphere / none); for a tube wall arm_b = tube index
  Eigen::Vector3d point_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();   // unit, from a towards b
  Eigen::Vector3d force_n = Eigen::Vector3d::Zero();  // force on b by a, N
  double overlap_mm = 0.0;
};

struct Scene {
  VolumeGeometry volume;
  std::vector<StarShape> shapes;
  std::vector<SceneParticle> particles;
  std::vector<Tube> tubes;
  std::optional<Floor> floor;
  std::vector<SceneContact> contacts;
  nlohmann::json meta = nlohmann::json::object();
};

// Checks the scene's invariants (those listed above); throws ParameterError naming the offending item.
void validate_scene(const Scene& s);

nlohmann::json scene_to_json(const Scene& s);
// `source` names the origin in error messages (a file name). The checks of read_scene (InputError naming `source`
// and the key).
Scene scene_from_json(const nlohmann::json& j, const std::string& source = "<json>");

// Reads a scene file; throws InputError (naming the file and the key) on a missing/garbled file or bad content.
Scene read_scene(const std::filesystem::path& path);
// The file's JSON, not yet checked as a scene (InputError naming the file when it is missing or not JSON);
// read_scene = scene_from_json(read_scene_json(path), path).
nlohmann::json read_scene_json(const std::filesystem::path& path);
// Writes atomically (a temporary file beside `path`, then rename); validate_scene first (ParameterError), then
// ResourceError when it cannot write.
void write_scene(const std::filesystem::path& path, const Scene& s);

// The lab-frame unit direction of arm `a` of particle p (straight part), = R · shape.arms[a].
Eigen::Vector3d arm_dir_lab(const Scene& s, const SceneParticle& p, int a);

// ---- geometry of a (possibly bent) arm, body frame, mm -------------------------------------------------------
// The centreline of arm `a`: arc length σ ∈ [0, h] from the centre (see the ArmBend convention above).
// `bend` may be nullptr (straight).
struct ArmCurve {
  Eigen::Vector3d a = Eigen::Vector3d::UnitX();  // unit arm direction
  double h_mm = 0;                               // centreline length, centre to cap centre
  double start_mm = 0;                           // end of the straight part
  double phi_rad = 0;                            // |tip angle| (0: straight)
  Eigen::Vector3d n = Eigen::Vector3d::Zero();   // unit turning direction (sign(φ) · bend_dir), ⟂ a
  bool straight() const { return phi_rad == 0.0; }
  double arc_radius_mm() const { return (h_mm - start_mm) / phi_rad; }
  Eigen::Vector3d point(double sigma_mm) const;    // centreline point at arc length σ (clamped to [0, h])
  Eigen::Vector3d tangent(double sigma_mm) const;  // unit tangent there
  Eigen::Vector3d tip() const { return point(h_mm); }
  // Exact Euclidean distance from p to the centreline (straight segment ∪ circular arc).
  double distance_mm(const Eigen::Vector3d& p) const;
  // Arc length σ of the centreline point closest to p (ties: the straight part first, then the smaller σ).
  double closest_sigma_mm(const Eigen::Vector3d& p) const;
};
ArmCurve arm_curve(const StarShape& shape, int a, const ArmBend* bend);
// Bends from the scene's contact forces by Euler–Bernoulli cantilever theory (the renderer's physically plausible
// bending of a sheared DEM snapshot). Each arm is clamped at `clamp_mm` from the centre (< 0: d/2, the junction)
// and loaded by the component F⊥ perpendicular to the arm of every contact force acting on that arm (on particle
// a: −force_n, on b: +force_n; wall contacts too), applied at ξ = the contact point's projection on the arm,
// clamped to [clamp, h]. A point load at a = ξ − clamp from the clamp turns the tangent beyond it by
// F⊥ a² / (2 E I), I = π d⁴ / 64 (units: N, mm, E in Pa = 1e-6 N/mm²); the slopes of several loads add as vectors
// ⟂ the arm (linear theory). The arm becomes the arc that starts at the clamp with that tip angle, turning along
// the summed slope (same tip slope as the cantilever; arc tip deflection φℓ/2 vs the cantilever's φ·2a/3 for a
// tip load). Arms without load keep the scene's bend; spheres are left alone. Tip angles are capped at
// `max_tip_deg` (linear theory is far out of range there); the number of capped arms goes to
// meta["cantilever_capped_arms"]. Throws ParameterError for E ≤ 0 or max_tip_deg outside (0, 180), and
// validate_scene's errors for the input scene.
Scene with_cantilever_bends(const Scene& s, double youngs_modulus_pa, double clamp_mm = -1.0, double max_tip_deg = 60.0);

// The scene with its floor drawn: a slab of `thickness_mm` below the floor's top surface (the scene's floor, or a
// floor at z = 0 — the DEM's — when it has none), and the volume grown downward (whole slices, the same voxels
// above) until its bottom slice lies in the slab, centred at most one voxel above the slab's base; a volume that
// reaches that low already is kept. ParameterError for a thickness that is not a finite length > 0, or a floor top
// above the volume.
Scene with_floor_drawn(const Scene& s, double thickness_mm);

// Signed distance (mm, negative inside) from a body point to the bent particle (union of the arms' solids; a sphere
// shape ignores bends). With no bends it equals ct::signed_distance_mm.
double signed_distance_bent_mm(const StarShape& shape, const std::vector<ArmBend>& bends, const Eigen::Vector3d& p_body);

}  // namespace ct::synth
