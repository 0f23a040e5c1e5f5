// Scoring one scan's measurement against the synthetic scene it was rendered from: the numbers of issue 4's and
// issue 5's targets, for `ct score`, `ct demo` and the round-trip tests.
//
// Particles: found centres matched one-to-one to the true ones (match_centres, within d/2); recall = matched / true,
// false particles = found without a match. Pose errors over the matched particles NOT flagged `truncated_border`
// (fragments cut by the volume faces, counted apart): centre |found − true| (voxels); orientation = the smallest
// rotation between the found and true frames modulo the hexapod's 24 symmetries (orientation_error_deg); bends
// |θ_found − θ_true| per arm pair after mapping the found arms onto the true ones (hexapod_arm_map,
// bends_in_true_order), θ_true from synth::compute_truth on its fit range. Spheres: centres only.
// Contacts, per pair (particle–particle, particle–wall per particle, and particle–floor per particle when the scan's
// floor was found — floor_measured; else the truth's floor contacts are left out, the floor not being measured):
// a truth pair is a contact iff its smallest gap ≤ 0; a found contact is mapped to truth ids through the particle
// match (a found particle without a match makes its contact false). P / R / F1 over every pair; "resolved" leaves
// out the truth pairs at 0 < gap < 1 voxel (calls there are neither right nor wrong); "target" takes the contact
// targets' own truth: a contact at a gap ≤ 0.01 voxel, none at ≥ 0.25, the pairs between not scored; false_far =
// calls at a true gap ≥ 1 voxel (or no near truth pair at all). The floor's pairs alone are scored once more (floor_contacts).
// The targets quoted (score_table): centre median ≤ 0.2 / p95 ≤ 0.5 voxel, orientation ≤ 0.1° / 0.3°, bends ≤ 0.15° /
// 0.4°, recall 100 %, no false particle, contact F1 ≥ 0.98 by the target's truth. Sizes: |fitted d − true d| (voxels) of the particles
// whose d was fitted (spheres; hexapods with particles.csv's d_vox), no target.
#pragma once
#include <Eigen/Dense>
#include <array>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "ct/pipeline.hpp"
#include "ct/score.hpp"
#include "ct/synth/scene.hpp"
#include "ct/synth/truth.hpp"

namespace ct {

struct FoundParticle {
  std::int64_t id = 0;
  Eigen::Vector3d centre_vox = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  std::optional<std::array<double, 12>> bend_deg;  // hexapods with bends
  double overlap = 0;
  std::string flags;
  // the particle's fitted diameter (voxels: a sphere's 2 × radius_vox, a hexapod's d_vox), NaN when not fitted
  double d_vox = std::numeric_limits<double>::quiet_NaN();
};
struct FoundContact {
  std::int64_t id_a = 0, id_b = 0;  // id_b = kContactWall for the tube, kContactFloor for the floor
  Eigen::Vector3d point_vox = Eigen::Vector3d::Zero();
  int arm_a = -1, arm_b = -1;
  Eigen::Vector3d normal = Eigen::Vector3d::UnitX();
  // the model gap and its σ (contacts.csv's gap_vox, gap_sd_vox; NaN when the file has no such column)
  double gap_vox = std::numeric_limits<double>::quiet_NaN(), gap_sd_vox = std::numeric_limits<double>::quiet_NaN();
};

struct ContactScore {
  int true_contacts = 0, called = 0, tp = 0, fp = 0, fn = 0;
  int near_misses = 0, called_near_misses = 0;  // truth pairs at 0 < gap < 1 voxel, and how many were called
  int false_far = 0;                            // called at a true gap ≥ 1 voxel (or no truth pair)
  double precision = 0, recall = 0, f1 = 0, f1_resolved = 0;
  // by the targets' truth (a contact at a gap ≤ kTargetContactGap, none at ≥ kTargetApartGap, the pairs between
  // not scored: neither a call nor a miss there counts)
  double precision_target = 0, recall_target = 0, f1_target = 0;
};
inline constexpr double kTargetContactGap = 0.01, kTargetApartGap = 0.25;  // voxels (issue 14's targets)
struct AnalysisScore {
  std::size_t n_true = 0, n_found = 0, matched = 0, missed = 0, spurious = 0, fragments = 0;
  bool spheres = false;
  Percentiles centre_vox, orientation_deg, bend_deg;
  std::size_t n_bends = 0;  // angles scored
  Percentiles size_d_vox;   // |fitted d − true d| over the scored particles with a fitted d (voxels)
  std::size_t n_sizes = 0;
  double min_overlap = 1;   // over the scored particles
  std::optional<ContactScore> contacts;
  std::optional<ContactScore> floor_contacts;  // the particle–floor pairs alone (floor_measured)
};

// `contacts` null: contacts were not measured. floor_measured: the scan's floor was found (its contacts measured).
AnalysisScore score_analysis(const synth::Scene& scene, const synth::Truth& truth,
                             std::span<const FoundParticle> found, const std::vector<FoundContact>* contacts,
                             bool floor_measured = false);

// From a pipeline result (contacts at the primary threshold).
std::vector<FoundParticle> found_particles(const Analysis& a);
// The contacts holding at the primary threshold, in the pipeline's order; none when contacts did not run.
std::optional<std::vector<FoundContact>> found_contacts(const Analysis& a);
// From `ct analyze`'s files (particles.csv, contacts.csv; columns by name). InputError naming the file and line on a
// missing column or a bad number.
std::vector<FoundParticle> read_found_particles(const std::filesystem::path& particles_csv);
// contacts.csv: id_b "wall" → kContactWall, "floor" → kContactFloor.
std::vector<FoundContact> read_found_contacts(const std::filesystem::path& contacts_csv);

// A short table of the errors against the issues' targets (plain text, one line per measure).
std::string score_table(const AnalysisScore& s);
nlohmann::json score_json(const AnalysisScore& s);

}  // namespace ct
