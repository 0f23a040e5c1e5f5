// The paper's per-scan analyses composed from one scan's measurements (issue 5, "Analyses ... and tables in the scan's
// output"): θ_i and contact numbers per particle, the rigid cluster C at each cut q (rigid_cluster.hpp) with its
// ⟨Z⟩, ⟨Z⟩_C, ⟨Z⟩_O, Σθ and shape, the ⟨θ_i⟩(z) profile, and the fabric tensor of the contact normals.
//
// Conventions (the definitions are in rigid_cluster.hpp; this file only says what goes in):
// - θ_i: the caller's (one scan alone: θ sum Σ_q |θ_q|, the deformation against straight arms; against a reference
//   scan: theta_against_reference_deg). NaN = not measured (a failed fit, a sphere): ranked in no set.
// - Contacts: those holding at `threshold` (Contact::holds). Z_i (`z`) = the number of DISTINCT particles touching i
//   (a neighbour touching at two arm pairs counts once); `z_arm_pairs` counts each arm-pair contact (contacts.csv's
//   rows, particles.csv's `contacts` column); `z_wall` the contacts with the container (the tube wall and the
//   floor); `arm_contacts[a]` the contacts (particle, wall or floor) on arm a. ⟨Z⟩ in the cluster statistics uses `z` (particle–particle, distinct).
// - Profile: heights relative to the shear plane z0 (`shear_plane_z_vox`; default the mid-height of the particle
//   centres, (min + max)/2), windows of width window_L·L centred every step_L·L out to the farthest centre.
// - Fabric: the unit normals of the particle–particle contacts holding at `threshold` (wall contacts left out).
// Units: voxels (centres, heights, inertia in voxel²), degrees.
#pragma once
#include <Eigen/Dense>
#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "ct/contacts.hpp"
#include "ct/rigid_cluster.hpp"

namespace ct {

struct ScanAnalysesParams {
  std::vector<double> cluster_percents = {14.0, 10.0, 20.0};  // the cuts q (%); the paper's 14, and 10 and 20
  double profile_window_L = 0.5;                              // window width in units of L (paper: 0.5 L)
  double profile_step_L = 0.25;                               // spacing of the window centres, units of L
  std::optional<double> shear_plane_z_vox;                    // default: mid-height of the particle centres
  void validate() const;                                      // ParameterError naming the field
};

struct ScanParticle {
  std::int64_t id = 0;
  Eigen::Vector3d centre_vox = Eigen::Vector3d::Zero();
  double theta_deg = 0;  // θ_i; NaN = not measured
};

struct ClusterAtCut {
  double q_percent = 0;
  std::vector<Member> member;         // per particle (input order)
  ClusterStats stats;                 // mean_z* from the distinct-neighbour Z (NaN when contacts were not measured)
  // The same means over z_min and over z_max (ScanAnalyses): the range the undecidable pairs span (NaN likewise).
  std::array<double, 2> mean_z_range{}, mean_z_cluster_range{}, mean_z_other_range{};
  std::optional<ClusterShape> shape;  // of C's centres; none when C is empty
};

struct ScanAnalyses {
  std::vector<double> theta_deg;                        // per particle (input order)
  bool contacts_measured = false;
  std::vector<int> z, z_arm_pairs, z_wall;              // per particle; empty without contacts
  // Distinct neighbours by the poses (contacts.hpp kUndecidableSigmas): with a sure arm-pair contact (Contact::sure),
  // and with a sure or undecidable one (Contact::possible). z_min ≤ z_max; z may lie outside (the verdict's
  // tolerance calls pairs the poses place apart).
  std::vector<int> z_min, z_max;
  std::vector<std::array<int, 6>> arm_contacts;         // per particle; empty without contacts
  std::vector<ClusterAtCut> clusters;                   // one per cut of params.cluster_percents
  double shear_plane_z_vox = 0, profile_window_vox = 0;
  std::vector<ProfileBin> profile;
  std::optional<Fabric> fabric;                         // with contacts
};

// `contacts`: the scan's contact candidates (body ids = particle ids), `contacts_measured` false when contacts did
// not run (then `contacts` is ignored); `L_vox` the particle span in voxels (> 0). ParameterError on bad parameters,
// an id that appears twice in `particles`, or a contact holding at `threshold` that names an id not in `particles`.
// Per-particle outputs are in the order of `particles`.
ScanAnalyses scan_analyses(std::span<const ScanParticle> particles, std::span<const Contact> contacts,
                           bool contacts_measured, std::int64_t threshold, double L_vox,
                           const ScanAnalysesParams& params = {});

// clusters.csv: id,theta_deg,z,z_arm_pairs,z_wall,arm_contacts_0..5, then one column c<q> (1 in C, 0 in O, empty
// unranked) per cut; contact columns empty without contacts.
std::string clusters_csv(std::span<const ScanParticle> particles, const ScanAnalyses& a);
// profile.csv: z_rel_vox,z_vox,count,mean_theta_deg (window centres relative to the shear plane and absolute).
std::string profile_csv(const ScanAnalyses& a);
// analysis.json's body: per cut the statistics and shape, the profile's plane and window, the fabric (NaN → null).
nlohmann::json scan_analyses_json(const ScanAnalyses& a);

}  // namespace ct
