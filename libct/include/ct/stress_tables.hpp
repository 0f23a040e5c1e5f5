// The stress analyses of one DEM scene (ct/stress.hpp) as tables — what `ct stress` writes (issue 5, "Analyses").
//
// Input: a scene with every contact's force (ct dem's scene.json or a shear snapshot shear_<k>.json). Scene
// convention (ct/synth/scene.hpp): force_n is the force ON b BY a, so particle a feels −force_n and b +force_n at
// point_mm; a wall/floor/piston contact (b < 0) acts on a only. Lengths mm in the scene, SI in the tables (σ in Pa).
// Geometry of the regions (ct::ShearGeometry): the axis and R of the scene's first tube (the fixed bottom tube of a
// shear cell); the shear plane z0 and the top tube's displacement from the scene meta (shear_plane_mm,
// shear_displacement_mm, shear_direction_xy, written by ct dem into its shear snapshots) unless given; L from the
// particles' shape unless given. Particle volume V_i = the true union volume of its shape (ct::volume_mm3).
// Regions: the paper's window4L and the four semicircular ones, and "all" = every particle with V = Σ V_i (the
// solid volume: σ_all = Σ V_i σ_i / Σ V_i, the volume-weighted mean particle stress).
// Walls: with walls = false the wall/floor/piston contacts are left out of σ, φ and Θ_i (and of the contact counts).
#pragma once
#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "ct/stress.hpp"
#include "ct/synth/scene.hpp"

namespace ct {

// Reads a scene for the stress analysis: read_scene plus the check that it has contacts and that every contact
// carries its force (force_n); InputError naming the file otherwise ("no contact forces").
synth::Scene read_scene_with_forces(const std::filesystem::path& path);

struct SceneStressParams {
  std::optional<double> shear_plane_mm;  // default: scene meta "shear_plane_mm" (else ParameterError)
  std::optional<double> L_mm;            // default: the particles' shape span (one L for all of them)
  bool walls = true;                     // wall/floor/piston forces in σ
};

// Every region reported, in table order.
inline constexpr std::array<const char*, 6> kStressRegionNames{"all",        "window4L",     "top_front",
                                                               "top_back",   "bottom_front", "bottom_back"};
inline constexpr int kPhiBins = 18;  // 5° bins over [0°, 90°]; φ_th = the bins' upper edges 5°, 10°, …, 90°

struct ParticleStressRow {
  std::int64_t id = 0;
  Eigen::Vector3d centre_mm = Eigen::Vector3d::Zero();
  double volume_m3 = 0;
  Eigen::Matrix3d sigma_pa = Eigen::Matrix3d::Zero();
  PrincipalStress principal{};
  double theta = 0;          // Θ_i = Σ δ/ℓ (dimensionless)
  int contacts = 0;          // contact ends on it from particles
  int wall_contacts = 0;     // from walls, floor, piston (0 with walls = false)
};
struct RegionStressRow {
  std::string name;
  std::size_t particles = 0;
  std::size_t contact_ends = 0;  // contacts acting on its particles
  double volume_m3 = 0;
  Eigen::Matrix3d sigma_pa = Eigen::Matrix3d::Zero();
  PrincipalStress principal{};
  std::vector<std::int64_t> phi_counts;          // kPhiBins
  std::vector<PhiDecomposition> decomposition;  // at φ_th = 5°, 10°, …, 90°
};
struct SceneStress {
  std::string name;                      // the scene's file stem
  ShearGeometry geometry;                // SI
  double L_mm = 0, shear_plane_mm = 0;
  std::optional<double> displacement_mm;  // the top tube's (scene meta), when known
  bool walls = true;
  std::size_t contact_ends = 0;          // all contact ends in σ
  std::vector<ParticleStressRow> particles;
  std::vector<RegionStressRow> regions;  // kStressRegionNames order
};

// The whole analysis of one scene; `name` labels it. ParameterError for a missing or non-finite plane, L ≤ 0,
// several L without L_mm, no tube or a first tube that is not vertical; InputError for no particles, a contact
// naming an unknown particle, or a scene meta value (shear_*) of the wrong type.
SceneStress scene_stress(const synth::Scene& scene, const SceneStressParams& p, const std::string& name);

// stress_particles.csv: id,x_mm,y_mm,z_mm,volume_m3,sigma_xx_pa,…,sigma_zz_pa (σ_ab = (1/V) Σ f_a r_b, row by
// row),sigma1_pa,sigma2_pa,sigma3_pa,p_pa,q_paper_pa,q_von_mises_pa,sigma3_over_sigma1,theta,contacts,wall_contacts
std::string stress_particles_csv(const SceneStress& s);
// stress_regions.csv: region,particles,contact_ends,volume_m3,sigma_xx_pa…sigma_zz_pa,sigma1_pa,sigma2_pa,
// sigma3_pa,axis1_x,axis1_y,axis1_z,axis2_…,axis3_…,p_pa,q_paper_pa,q_von_mises_pa,sigma3_over_sigma1,
// antisymmetric_norm_pa
std::string stress_regions_csv(const SceneStress& s);
// stress_phi.csv: region,phi_lo_deg,phi_hi_deg,count,phi_th_deg,sigma3_proj_over_sigma1,sigma3_eigen_over_sigma1 —
// one row per region and 5° bin [lo, hi) (the last closed), with the decomposition at φ_th = hi (φ ≤ φ_th).
std::string stress_phi_csv(const SceneStress& s);
// series_stress.csv: scene,displacement_mm,window_particles,window_p_pa,window_q_paper_pa,window_q_von_mises_pa,
// window_sigma1_pa,window_sigma3_pa,window_sigma3_over_sigma1,top_back_sigma3_over_sigma1 — one row per scene.
std::string stress_series_csv(const std::vector<SceneStress>& scenes);
// The scene's summary for report.json: geometry (mm), counts, each region's p, q, σ1..σ3, σ3/σ1.
nlohmann::json stress_summary_json(const SceneStress& s);

}  // namespace ct
