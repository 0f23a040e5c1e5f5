// Contacts between star particles (and with the tube wall) by a local connectivity test in the grey image
// (issue 5, "Contacts" 1–5): the method of the hexapod-shear paper (Sec. "x-ray micro-CT", after Barés et al.,
// Phys. Rev. E 2017 / Papers in Physics 2017): "If the shortest distance between a pair of arm skeletons is smaller
// than 1.1 d, the midpoint of the shortest line segment connecting them is stored as a possible contact. We then zoom
// into a box of edge length 21 px [≈ 0.6 d] centered at each possible contact in the original 16-bit density image
// and binarize the image using the threshold [of the binarization step]. If this produces two disconnected domains,
// we conclude that there is no contact." — plus the threshold sensitivity (median, maximum, symmetric minimum).
//
// Model of a particle (ContactBody): the union of capsules of radius r = d/2 around arm segments p0 → p1 (voxel
// coordinates). From a pose (body_from_pose): p0 = centre, p1 = centre + h·u_a, h = L/2 − d/2 the cap centre, u_a
// the arm direction ((−1)^a × column ⌊a/2⌋ of R for a hexapod, R·shape.arms[a] in general) — the exact solid of the
// straight particle (its tips at L/2). From the arm fits (body_from_fit): p1 = centre + h × the fitted direction
// (a bent arm's mean direction). Measured (bench_contacts, data-synthetic pours): use body_from_pose in the pipeline —
// the template-matched pose gives recall 0.99 on pour-a3.3, the fitted directions 0.58–0.68, because ct::analyze
// fits each arm with its neighbours' voxels blanked, which pulls the fitted arm away from exactly its contacts.
// A sphere has no segment: p0 = p1 = centre. Signed distance: min over arms of |x − segment| − r (< 0 inside).
//
// 1. Candidates (find_contact_candidates): every pair of arms of two different bodies whose capsules' surface gap
//    (axis distance − r_a − r_b) is below (max_axis_distance_d − 1) × d (default 1.1; d = 2r of the thinner body) —
//    for equal bodies, axis segments closer than max_axis_distance_d × d; for bodies of other sizes (polydisperse
//    spheres at their fitted radii) the same surface tolerance — found with a uniform grid over
//    the segments' bounding boxes (cell = the longest segment's box side, at least the reach; each pair tested once,
//    in the cell holding the low corner of the two boxes' intersection), not all pairs. Closest points by
//    ct::closest_points_segments (robust for parallel arms: the midpoint of the overlap). Candidate point = the
//    midpoint of the shortest connecting segment; normal = unit (q_b − q_a) (from a to b; a pair whose axes
//    intersect, distance < 1e-9, takes the cross product of the arm directions, or any unit vector ⟂ arm a);
//    gap_vox = axis distance − r_a − r_b. Per pair of bodies the arm pairs are taken in increasing distance (ties:
//    arm_a, then arm_b), and one is kept only when its point lies farther than d from every point already kept
//    (distinct contacts — the rule of synth::compute_truth, so arms meeting at a junction give one candidate).
//    Ordered by (a, b), then distance. Wall candidates (find_wall_candidates, a ct::TubeFit): per arm the largest
//    radial distance of its segment (an endpoint: the distance from a line is convex along a segment; ties: p1),
//    clearance = inner radius − (that + r); a candidate when clearance < (max_axis_distance_d − 1) × d, point =
//    halfway between the arm surface and the wall along the outward normal, normal = outward (into the wall).
//    Per body, distinct points as above. Floor candidates (find_floor_candidates, a ct::FloorFit): per arm the lowest
//    point of its segment (an endpoint; ties: p1), clearance = its height − r − z_floor, a candidate under the same
//    tolerance, point = halfway between the arm surface and the floor below it, normal = (0, 0, −1) (into the floor),
//    arm_b = −1; per body, distinct points.
// 2. Local test (merge_level): the grey is first averaged over 3×3×3 voxels (binomial weights 1-2-1, σ ≈ 0.7
//    voxel; `smooth`, default on: without it the maximin path below follows the noise — 10 % noise lifts the merge
//    level of a 1-voxel gap from 0.65 to 0.85 of the contrast). The box of side n = the odd integer nearest
//    box_d × d (voxels; at least 2⌈seed_depth_vox⌉ + 5, so that at low resolution — d = 6 voxels, a 3-voxel box — it
//    still holds seeds) centred
//    on the voxel nearest the candidate point, clipped to the grey view (so it works at the volume border: the box
//    just holds fewer voxels). Each box voxel is OWNED by the nearest body (smallest signed distance, ties: the lower
//    index in the list a, b, then the neighbours in the order given) among the two bodies of the candidate and the
//    neighbours (every other body whose capsules reach the box; contact_neighbours finds them); voxels owned by a
//    neighbour, or farther than max_unowned_vox from every body (an object the analysis does not know), are left
//    out. So a third particle can neither bridge the two (its voxels are removed) nor hide their contact (only its
//    own Voronoi cell is removed; the neck between a and b is nearer to them). SEEDS of a body: its owned voxels at
//    least seed_depth_vox inside it (sd ≤ −seed_depth). At threshold t the foreground is {owned voxels with
//    grey > t} (foreground = value > t, as everywhere); the contact holds iff one connected domain (26-connected by
//    default, `connectivity`) holds a seed of a and a seed of b. Instead of binarizing once per threshold, the test
//    returns the MERGE LEVEL m: the voxels are added in decreasing grey (ties: raster order) with union–find, and m
//    is the grey of the voxel whose addition first joins a seed of a to a seed of b (the maximin path value). The
//    contact holds at t iff t < m (m = −1: never, e.g. no seed of a body in the box). test_contact_at does the plain
//    binarize-and-label at one t (the reference the tests hold merge_level to).
//    The wall in a box: body sd = inner radius − radial distance (negative in the wall and beyond); the floor:
//    sd = z − z_floor (negative in the slab and below).
// 3. Threshold sensitivity: the verdict of every contact at every threshold is m > t. Median = the segmentation's
//    (Otsu) threshold. Maximum, automatic (contact_threshold_range), the paper's "increasing the median threshold to
//    a point where clearly identifiable contacts are missed, such as the contacts that support particles on top of
//    the packing" made explicit: a contact SUPPORTS body i when its point lies below i's centre (along `down`, by at
//    least support_margin_vox); body i's support level s_i = the largest merge level of its supporting contacts
//    (particle or wall); ELIGIBLE bodies have at least one supporting candidate and their lowest point more than d
//    above `floor_z_vox` (the volume bottom by default: particles resting on what the volume does not show are
//    skipped). t_max = the largest integer t with s_i > t for a fraction `support_fraction` (default 1: all) of the
//    eligible bodies, i.e. the (n − ⌈f·n⌉ + 1)-th smallest s_i minus 1, never below the median. Minimum =
//    2·median − max (clamped to ≥ 0). sweep_thresholds reports contacts, wall contacts and mean Z at each.
//    Global-threshold mode (global_merge_level): the same union–find without the box and without seeds — every voxel
//    owned by a or b within the region where both bodies can meet (the parts of the two arm segments within 2·(r +
//    max_unowned_vox) of each other, their boxes grown by r + max_unowned_vox) counts, i.e. "a and b touch in the
//    binarized volume labelled by the particles" — the usual global approach, shown side by side (same `smooth`
//    option; bench_contacts runs it on the raw grey).
//    Model gap (max_model_gap_vox, default 0.3 voxel, and model_gap_sigmas × gap_sd_vox + model_gap_bias_vox): the
//    verdict also needs gap_vox, the gap between the bodies' capsules (from the fitted poses), to be at most both —
//    level = box_level when it is, −1 otherwise. The box test
//    cannot tell a sub-voxel gap from a contact (smoothed merge levels at blur 0.5–1.5: touching 0.85–0.96, gap 0.25
//    0.80–0.91, gap 0.5 0.75–0.84 of the contrast), the fitted poses can: on data-synthetic pour-a3.3 the gaps from
//    ct::analyze's poses are within 0.009 / 0.042 / 0.097 voxel (median / p95 / max) of the truth's. The model is the
//    nominal solid (d, L), so a batch whose particles differ from the nominal diameter by more than the tolerance
//    should widen it (+inf: the paper's test alone); bent arms are straight capsules in the model.
// 4. Wall and floor contacts: the same local test between a body and the wall (floor) body (the model gap: the
//    clearance to the tube's inner wall, to the floor's top surface).
// 5. Output: Contact (ids, arms, point, normal, gap from the model, merge level), contacts_csv / write_contacts_csv.
//
// Conventions: positions (x, y, z) in voxels of the whole volume, voxel [i, j, k] centred at (x, y, z) = (k, j, i);
// a grey view carries its offset (a slab or crop of the volume). Lengths in voxels (index units: isotropic voxels;
// with anisotropic spacing the tube geometry is physical, the rest index units). Ids are the caller's (≥ 0);
// id_b = kContactWall (−1) for the tube, kContactFloor (−2) for the floor. Memory: the grid (16 bytes per segment and cell it touches); a box test
// ~40 bytes per box voxel; the streamed pass holds (slab + box) × ny × nx × 2 bytes of grey. Deterministic for any
// thread count (OpenMP over candidates, results in candidate order).
#pragma once
#include <Eigen/Dense>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "ct/label.hpp"
#include "ct/particle.hpp"
#include "ct/pose.hpp"
#include "ct/floor.hpp"
#include "ct/tube.hpp"
#include "ct/volume.hpp"

namespace ct {

namespace io {
class SlabReader;
}
struct BendResult;

inline constexpr std::int64_t kContactWall = -1;   // id_b of a contact with the tube wall (= synth::kWallId)
inline constexpr std::int64_t kContactFloor = -2;  // id_b of a contact with the floor (= synth::kFloorId)
// A contact partner that is no particle (the tube wall, the floor).
inline constexpr bool is_container(std::int64_t b) { return b == kContactWall || b == kContactFloor; }

struct ArmSegment {
  Eigen::Vector3d p0 = Eigen::Vector3d::Zero(), p1 = Eigen::Vector3d::Zero();  // axis, voxels
};
struct ContactBody {
  std::int64_t id = 0;
  Eigen::Vector3d centre_vox = Eigen::Vector3d::Zero();
  double radius_vox = 0;         // d/2
  std::vector<ArmSegment> arms;  // in the shape's arm order; a sphere: one point segment at the centre
  // The pose's covariance (pose.hpp: voxels and radians, about centre_vox) and the radius' variance (voxels²: a
  // sphere's fitted radius; 0 for the nominal d): the source of each gap's standard deviation. Zero: exact (a truth,
  // a test's body); NaN: unknown (the gaps' σ NaN).
  PoseCovariance pose_cov = PoseCovariance::Zero();
  double radius_var_vox2 = 0;
  Eigen::Vector3d centre_radius_cov_vox2 = Eigen::Vector3d::Zero();  // Cov(translation, radius) (a sphere's fit)
};
// The straight particle at a pose (see the header comment). voxel_mm converts the shape's mm (isotropic voxels).
ContactBody body_from_pose(std::int64_t id, const Pose& pose, const StarShape& shape, double voxel_mm);
// The same with each arm's tip on its fitted line (BendResult of fit_arms); an arm not fitted keeps its pose tip.
ContactBody body_from_fit(std::int64_t id, const Pose& pose, const BendResult& fit, const StarShape& shape,
                          double voxel_mm);
double body_signed_distance_vox(const ContactBody& b, const Eigen::Vector3d& p_vox);

struct ContactCandidate {
  index_t a = 0, b = 0;    // indices into the body list; b = kContactWall for the wall, kContactFloor the floor
  int arm_a = -1, arm_b = -1;  // arm indices; wall: arm_b = 0; floor: arm_b = −1
  Eigen::Vector3d point_vox = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitX();  // unit, from a towards b (into the wall)
  double gap_vox = 0;                                 // model surface gap (axis distance − r_a − r_b; wall: clearance)
  double gap_sd_vox = 0;                              // its standard deviation from the poses (gap_sd_vox below)
};
// The standard deviation of a candidate's model gap from the bodies' pose covariances, to first order (the envelope
// theorem: the closest points of two rigidly moved solids stay put to first order). A small motion (t, ω) of body
// k moves its axis point q_k by t + ω × (q_k − c_k); the gap moves by n · (δq_b − δq_a) − δr_a − δr_b, n the unit
// normal from a to b (into a container). So σ_g² = Σ_k J_kᵀ C_k J_k + var r_k with J_k = [n, (q_k − c_k) × n]; the two
// bodies' fits taken as independent; a body's translation–radius covariance adds ∓ 2 n · Cov(t, r) (− for b, whose
// δg = + n·δq_b − δr_b; + for a and a container's body). A container's own geometry adds container_var_vox2 (the tube's inner radius:
// rms_residual² / edge points; the floor: 0). q_a, q_b: the closest axis points (a container: q_a only).
double gap_sd_vox(const ContactBody& a, const Eigen::Vector3d& q_a, const ContactBody* b, const Eigen::Vector3d& q_b,
                  const Eigen::Vector3d& n, double container_var_vox2 = 0);
// P(touching | gap g, σ): two hypotheses with equal prior odds — touching (true gap 0, g ~ N(0, σ²)) and apart (true
// gap uniform on (0, G], G = reach_vox, the candidate search's reach, (max_axis_distance_d − 1) × d):
//   P = N(g; 0, σ) / (N(g; 0, σ) + [Φ((G − g)/σ) − Φ(−g/σ)] / G).
// σ = 0: 1 for g ≤ 0, else 0. NaN for a NaN σ. (The image test is not in it: a verdict's probability is this when
// its box test holds, 0 when not.)
double touch_probability(double gap_vox, double sd_vox, double reach_vox);
// The poses' reading of a candidate whose box test holds at t (image_level > t; the image cannot rule it out):
// SURE touching when the gap lies more than 2σ below 0, UNDECIDABLE within 2σ of 0, APART more than 2σ above it. A
// contact number counted over the sure ones and over the sure plus undecidable ones brackets what the scan allows.
// This is not the verdict (holds(t): the box test and gap ≤ max_model_gap_vox, a tolerance of a few σ): a verdict
// can call a pair the poses place apart (on data-synthetic/pour-a3.3, σ ≈ 0.016 voxel, 26 of 89 called pairs lie
// 0.03–0.23 voxel apart by the poses; their true gaps 0.02–0.30). With σ unknown (NaN) sure = possible = holds(t).
inline constexpr double kUndecidableSigmas = 2.0;

struct CandidateSearchOptions {
  double max_axis_distance_d = 1.1;  // arm pairs with axes closer than this × d
  void validate() const;             // ParameterError naming the option
};
std::vector<ContactCandidate> find_contact_candidates(std::span<const ContactBody> bodies,
                                                      const CandidateSearchOptions& opt = {});
std::vector<ContactCandidate> find_wall_candidates(std::span<const ContactBody> bodies, const TubeFit& tube,
                                                   const CandidateSearchOptions& opt = {});
std::vector<ContactCandidate> find_floor_candidates(std::span<const ContactBody> bodies, const FloorFit& floor,
                                                    const CandidateSearchOptions& opt = {});

struct LocalTestOptions {
  double box_d = 0.6;                               // box side in units of d (paper: 21 px ≈ 0.6 d)
  Connectivity connectivity = Connectivity::c26;    // of the foreground domains
  double seed_depth_vox = 1.0;                      // seeds: owned voxels at least this deep inside their body
  double max_unowned_vox = 3.0;                     // voxels farther than this from every body are ignored
  bool smooth = true;                               // 3×3×3 binomial average of the grey before the test
  void validate() const;
};
struct MergeLevel {
  std::int64_t level = -1;  // contact at threshold t iff t < level; −1: never
  index_t box_voxels = 0;   // voxels in the (clipped) box / region
  index_t seeds_a = 0, seeds_b = 0;
  bool clipped = false;     // the box was cut by the view's faces
};
// Bodies other than a and b (indices) whose capsules reach the candidate's box grown by max_unowned_vox.
std::vector<index_t> contact_neighbours(std::span<const ContactBody> bodies, const ContactCandidate& c,
                                        double d_vox, const LocalTestOptions& opt = {});
// The local test of one candidate. `grey` is the volume or a part of it (its offset says where). `neighbours`:
// indices of the other bodies to own voxels (contact_neighbours). `tube` is needed for wall candidates, `floor` for
// floor candidates (ParameterError without).
MergeLevel merge_level(VolumeView<const std::uint16_t> grey, std::span<const ContactBody> bodies,
                       const ContactCandidate& c, std::span<const index_t> neighbours, double d_vox,
                       const LocalTestOptions& opt = {}, const TubeFit* tube = nullptr,
                       const FloorFit* floor = nullptr);
// Plain reference: binarize the box at t, label it (same ownership and seeds), one domain with both seeds?
bool test_contact_at(VolumeView<const std::uint16_t> grey, std::span<const ContactBody> bodies,
                     const ContactCandidate& c, std::span<const index_t> neighbours, double d_vox, std::uint16_t t,
                     const LocalTestOptions& opt = {}, const TubeFit* tube = nullptr,
                     const FloorFit* floor = nullptr);
// The global-threshold mode (see the header comment): no box, no seeds.
MergeLevel global_merge_level(VolumeView<const std::uint16_t> grey, std::span<const ContactBody> bodies,
                              const ContactCandidate& c, std::span<const index_t> neighbours, double d_vox,
                              const LocalTestOptions& opt = {}, const TubeFit* tube = nullptr,
                              const FloorFit* floor = nullptr);

struct Contact {
  std::int64_t id_a = 0, id_b = 0;  // body ids; id_b = kContactWall for the tube, kContactFloor for the floor
  index_t a = 0, b = 0;             // body indices (b = kContactWall / kContactFloor)
  int arm_a = -1, arm_b = -1;
  Eigen::Vector3d point_vox = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitX();
  double gap_vox = 0;               // from the model (the poses)
  double gap_sd_vox = std::numeric_limits<double>::quiet_NaN();  // its σ (gap_sd_vox; NaN: unknown)
  double p_touch = std::numeric_limits<double>::quiet_NaN();     // touch_probability of gap and σ (the poses alone)
  std::int64_t image_level = -1;    // box_level on the particles' scale (judge_containers_on_own_contrast scales it
                                    // for container contacts); level = image_level when the model gap passes
  std::int64_t level = -1;          // the verdict's merge level: holds at threshold t iff t < level (−1 when the
                                    // model gap exceeds ContactOptions::max_model_gap_vox)
  std::int64_t box_level = -1;      // the local box test's merge level alone (the paper's test)
  std::int64_t global_level = -1;   // the global-threshold mode's merge level (−1 when not computed)
  bool holds(std::int64_t t) const { return level > t; }
  bool undecidable(std::int64_t t) const {
    return image_level > t && std::abs(gap_vox) <= kUndecidableSigmas * gap_sd_vox;
  }
  // Touching in at least one reading of the undecidable pairs (sure or undecidable; see kUndecidableSigmas).
  bool possible(std::int64_t t) const {
    if (!(gap_sd_vox >= 0)) return holds(t);
    return image_level > t && gap_vox <= kUndecidableSigmas * gap_sd_vox;
  }
  // Touching in every reading.
  bool sure(std::int64_t t) const {
    if (!(gap_sd_vox >= 0)) return holds(t);
    return image_level > t && gap_vox < -kUndecidableSigmas * gap_sd_vox;
  }
};

struct ContactOptions {
  CandidateSearchOptions search{};
  LocalTestOptions local{};
  bool walls = true;          // with a tube: particle–wall candidates too; with a floor: particle–floor ones
  bool global_mode = false;   // also compute global_level
  double max_model_gap_vox = 0.3;  // the fitted poses' gap must not exceed this (+inf: the box test alone)
  // ... nor model_gap_sigmas × its σ (gap_sd_vox) + model_gap_bias_vox, when the σ is known (+inf sigmas: the fixed
  // tolerance alone). Touching pairs' model gaps scatter by their σ (0.05 voxel at a CNR of 8) about an offset that a
  // PSF the fits do not assume moves (+0.08 voxel at t24's Lorentzian σ 0.6), so a fixed 0.3 calls pairs 0.26 voxel
  // apart at 4σ. Chosen on the validation matrix's tuning set with contact_fraction (AnalyzeParams) 0.70: F1 by the
  // targets' truth (contact ≤ 0.01 voxel, none ≥ 0.25) ≥ 0.98 on all 16 of its scenes at a CNR ≥ 5 (15 at 0.3 and
  // 0.75: t1, t9, t10, t17 called pairs 0.26 voxel apart, t24 missed 12 touching ones), ≥ 0.9 on its 9 at CNR 2.5–4
  // (8); neighbouring values (0.68–0.72, 2.5–4σ, 0.05–0.1) within 0.01 of it.
  double model_gap_sigmas = 3.0;
  double model_gap_bias_vox = 0.1;
  // Whether a candidate's model gap (gap_vox, with its σ gap_sd_vox: NaN unknown) passes the two tolerances.
  bool model_gap_passes(double gap_vox, double gap_sd_vox) const {
    if (!(gap_vox <= max_model_gap_vox)) return false;
    if (std::isinf(model_gap_sigmas) || !(gap_sd_vox >= 0)) return true;
    return gap_vox <= model_gap_sigmas * gap_sd_vox + model_gap_bias_vox;
  }
  // The model's own error in placing a body's surface (voxels), beyond its fit's statistical covariance, added in
  // quadrature to each body of a gap's σ (ct::analyze adds its square to every body's radius_var_vox2). Chosen on the
  // validation matrix's tuning set (bench/validation/gap_calibration.py): its hexapod contacts' gap errors over σ
  // have median |z| 1.07 without it, 0.65 with 0.02 (a Gaussian's: 0.674); spheres 1.31 → 1.21 (their fitted radii
  // carry a blur-dependent bias this does not describe: their σ stays ≈ 1.8× low).
  double surface_sd_vox = 0.02;
  void validate() const;
};
// Candidates (and wall candidates) and the merge level of each, on a grey volume in memory (or the part of it the
// view holds). d_vox: the particle diameter in voxels (the box size). Every candidate is returned, with its level.
// `floor`: the floor found (floor.hpp), for the floor candidates (after the wall ones).
std::vector<Contact> detect_contacts(VolumeView<const std::uint16_t> grey, std::span<const ContactBody> bodies,
                                     double d_vox, const std::optional<TubeFit>& tube = std::nullopt,
                                     const ContactOptions& opt = {}, const std::optional<FloorFit>& floor = std::nullopt);
// The same streamed from a volume file: slabs of `slab_slices` plus the box height; each candidate is tested in the
// window holding its box (same results as the in-memory call).
std::vector<Contact> detect_contacts(io::SlabReader& reader, std::span<const ContactBody> bodies, double d_vox,
                                     const std::optional<TubeFit>& tube = std::nullopt, const ContactOptions& opt = {},
                                     index_t slab_slices = 32, const std::optional<FloorFit>& floor = std::nullopt);

struct SupportRule {
  Eigen::Vector3d down = -Eigen::Vector3d::UnitZ();  // gravity (voxel frame; z up in the scans)
  double support_margin_vox = 0.0;                   // a supporting point lies at least this far below the centre
  double floor_z_vox = 0.0;                          // bodies reaching within d of this height are not eligible
                                                     // (ct::analyze: the floor found, else the volume bottom)
  double support_fraction = 1.0;                     // of the eligible bodies that must keep a supporting contact
  void validate() const;
};
struct ThresholdRange {
  std::int64_t min = 0, median = 0, max = 0;
  index_t eligible = 0;        // bodies the max rule looked at
  std::string rule;            // how max was set (human-readable)
};
// The paper's three thresholds (see the header comment). `median`: the segmentation's threshold.
ThresholdRange contact_threshold_range(std::span<const Contact> contacts, std::span<const ContactBody> bodies,
                                       double d_vox, std::int64_t median, const SupportRule& rule = {});

// The contact threshold by the local contrast: background + fraction × (particle − background), rounded down.
// Measured (test_contacts, bench_contacts; d = 10 voxels, rendered pairs crossing at 90°, 45°, 20° and side by side,
// blur σ 0.5–1.5 voxel, noise 0–10 % of the contrast), merge levels as fractions of the contrast, with the default
// smoothing: touching arms 0.83–0.95, a 1-voxel gap 0.58–0.70, 2 voxels 0.37–0.52 — so kContactFraction = 0.75
// separates touching from ≥ 1 voxel apart at every blur and noise level tried, where the median (Otsu ≈ 0.5 of the
// contrast) calls every 1-voxel gap and a quarter of the 2-voxel gaps contacts. Without the smoothing noise lifts
// the 1-voxel levels up to 0.85 (the maximin path picks the noise). Gaps below 1 voxel are not resolved: 0.5 voxel
// gives 0.74–0.80. The levels: the scan's (e.g. the medians of the template matcher's fitted background and
// particle levels). ParameterError unless particle > background and 0 < fraction < 1.
// The pipeline's default is 0.70 (kContactFractionScan): chosen on the validation matrix with the model gap's σ
// tolerance (ContactOptions::model_gap_sigmas), which rejects the sub-voxel gaps the lower line lets through; under a
// PSF the fits do not assume the touching pairs' levels reach down to 0.70 (t24: 0.70–0.86, 12 of 62 below 0.75).
inline constexpr double kContactFraction = 0.75;
inline constexpr double kContactFractionScan = 0.70;
std::int64_t contrast_threshold(double background, double particle, double fraction = kContactFraction);

// Container contacts on the container's own contrast. The merge level of a particle–container pair cannot exceed
// the darker material's grey: a tube or floor less dense than the particles (grey c, b < c < q for the air b and the
// particles q) caps its contacts' levels near c, below the contrast threshold b + f (q − b) whenever
// c − b < f (q − b) — no wall contact would ever hold. So each container contact's verdict level is put on the
// particles' scale by the pair's contrast:  level = b + (box_level − b) · (q − b) / (min(q, c) − b)  (rounded down),
// i.e. it holds at t = b + f (q − b) iff its box level exceeds b + f (min(q, c) − b), the same fraction of the pair's
// own contrast — at every threshold of the sweep. A container at least as dense as the particles (c ≥ q) keeps its
// levels; one whose contrast is below kMinContainerContrast × (q − b) is too faint to judge a neck on and keeps them
// too (the function returns which were scaled). box_level stays the raw box test's level. Limit: for a container
// less dense than the particles the box cannot tell touching from a 1-voxel gap (the brighter particle's blurred edge
// fills the gap: a 1D two-step profile b + Δp Φ(−x/σ) + Δc Φ((x − g)/σ) has its minimum near the container's own
// level for g ≤ 1 voxel when Δp ≫ Δc), so there the model gap (the fitted pose against the fitted tube or floor)
// decides — the tube's and floor's geometry must be good to a fraction of max_model_gap_vox.
inline constexpr double kMinContainerContrast = 0.15;
struct ContrastLevels {
  double background = std::numeric_limits<double>::quiet_NaN();  // air: b
  double particle = std::numeric_limits<double>::quiet_NaN();    // the particles' interior: q
  double wall = std::numeric_limits<double>::quiet_NaN();        // the tube wall's grey (NaN: no tube)
  double floor = std::numeric_limits<double>::quiet_NaN();       // the floor's grey (NaN: no floor)
  // (c − b) / (q − b) of a container level c: its contrast as a fraction of the particles' (NaN when unknown).
  double fraction(double c) const { return (c - background) / (particle - background); }
};
// Rescales the verdict levels (Contact::level) of the wall and floor contacts in place, as above. Returns whether
// the wall's and the floor's were scaled.
std::pair<bool, bool> judge_containers_on_own_contrast(std::span<Contact> contacts, const ContrastLevels& levels);

struct ThresholdStats {
  std::int64_t threshold = 0;
  index_t contacts = 0;       // particle–particle contacts holding at this threshold
  index_t wall_contacts = 0;  // particle–wall
  index_t floor_contacts = 0; // particle–floor
  double mean_z = 0;          // 2 · contacts / bodies (particle–particle; a pair counts once per body)
  double mean_z_with_walls = 0;  // (2 · contacts + wall + floor contacts) / bodies
};
std::vector<ThresholdStats> sweep_thresholds(std::span<const Contact> contacts, index_t n_bodies,
                                             std::span<const std::int64_t> thresholds);
// The mean contact number at t (the verdicts), its range by the poses (over the sure contacts, and over the sure and
// the undecidable ones: kUndecidableSigmas) and its expectation (Σ touch_probability over the candidates whose box
// test holds), counted as sweep_thresholds' mean_z (2 · particle–particle contacts / bodies, each arm-pair contact
// once) and with_walls as its mean_z_with_walls. mean_z may lie above mean_z_max: verdicts the poses place apart.
struct ContactNumberRange {
  double mean_z = 0, mean_z_min = 0, mean_z_max = 0, mean_z_expected = 0;
  index_t undecidable = 0;  // undecidable candidates (of the kinds counted)
  index_t unknown_sd = 0;   // candidates whose box test holds but whose gap σ is unknown (kept at their verdict)
};
ContactNumberRange contact_number_range(std::span<const Contact> contacts, index_t n_bodies, std::int64_t t,
                                        bool with_walls = false);
// Per-body contact numbers at threshold t (particle–particle, and with_walls the wall and floor ones).
std::vector<int> contact_numbers(std::span<const Contact> contacts, index_t n_bodies, std::int64_t t,
                                 bool with_walls = true);

// contacts.csv: id_a,id_b,x,y,z,nx,ny,nz,arm_a,arm_b,gap_vox,level,holds_at,box_level,gap_sd_vox,p_touch — one row per contact that
// holds at `thresholds[primary]` (all of them with all_candidates); id_b = "wall" / "floor"; holds_at = the thresholds of the
// list at which it holds, '|'-separated; box_level the box test's level alone; gap_sd_vox the gap's σ (5 decimals),
// p_touch its touch_probability; x..nz with 4 decimals.
std::string contacts_csv(std::span<const Contact> contacts, std::span<const std::int64_t> thresholds,
                         std::size_t primary = 0, bool all_candidates = false);
// Written atomically (io::AtomicFile); ResourceError when it cannot.
void write_contacts_csv(const std::filesystem::path& path, std::span<const Contact> contacts,
                        std::span<const std::int64_t> thresholds, std::size_t primary = 0,
                        bool all_candidates = false);

}  // namespace ct
