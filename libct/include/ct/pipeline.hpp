// The pipeline composes the stages; it holds no algorithm of its own. Each function here plans from what is
// asked, runs the stages slab by slab where they allow it, and records in a RunReport what ran, what was skipped
// and why, with wall time and peak memory.
//
// segment(): read → threshold (Otsu global / per slice, or manual) → [tube] → binarize → [mask the tube] → erode
// (r = fraction × d) → label → drop specks, streamed so that the 16-bit input is never whole in memory:
//   pass 1 (Otsu only): slab by slab, the 65 536-bin histogram (and per-slice Otsu);
//   tube (TubeMode auto / required): find_tube on a sample of slices (tube.hpp); TubeMode::none skips it;
//   floor (FloorMode auto / required): find_floor on the bottom slices (floor.hpp); FloorMode::none skips it;
//   pass 2: slab by slab, binarize, drop the tube wall and beyond (mask_tube, with margin tube_margin_vox) and the
//   floor slab and below (mask_floor, margin floor_margin_vox), and feed the streaming Eroder; eroded slices go
//   into the core mask;
//   then label the core into runs (RunLabels) and drop components below the speck size.
// Memory: the core mask (1 byte/voxel) + one input slab + the eroder's window + the runs; no label volume (paint one
// per particle box from the runs, or label_volume() when a whole one is wanted).
#pragma once
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "ct/arm_cylinders.hpp"
#include "ct/arms.hpp"
#include "ct/candidates.hpp"
#include "ct/contacts.hpp"
#include "ct/distance.hpp"
#include "ct/edge_profile.hpp"
#include "ct/floor.hpp"
#include "ct/io/reader.hpp"
#include "ct/label.hpp"
#include "ct/noise.hpp"
#include "ct/report.hpp"
#include "ct/scan_analyses.hpp"
#include "ct/skeleton.hpp"
#include "ct/template_match.hpp"
#include "ct/threshold.hpp"
#include "ct/tube.hpp"
#include "ct/volume.hpp"

namespace ct {

enum class ThresholdMode { otsu_global, otsu_per_slice, manual };
// How a container part (the tube, the floor) is looked for. none: no detection (a scene without one);
// auto_detect: find it, go on without one if none is found; required: InputError naming the file when none is found.
enum class DetectMode { none, auto_detect, required };
using TubeMode = DetectMode;
using FloorMode = DetectMode;
std::string_view detect_mode_name(DetectMode m);  // "none", "auto", "required"
// ParameterError for an unknown name, naming `what` ("tube", "floor")
DetectMode parse_detect_mode(std::string_view s, std::string_view what);
inline std::string_view tube_mode_name(TubeMode m) { return detect_mode_name(m); }
inline TubeMode parse_tube_mode(std::string_view s) { return parse_detect_mode(s, "tube"); }
std::string_view threshold_mode_name(ThresholdMode m);  // "otsu", "otsu-per-slice", "manual"
ThresholdMode parse_threshold_mode(std::string_view s);  // ParameterError for an unknown name

struct SegmentParams {
  // Particle geometry, for the erosion radius and the speck size.
  double d_mm = 3.0;   // arm diameter
  double L_mm = 30.0;  // tip-to-tip span (L = d for spheres)
  // Threshold.
  ThresholdMode threshold_mode = ThresholdMode::otsu_global;
  std::uint16_t manual_threshold = 0;         // foreground = value > t, with ThresholdMode::manual
  PerSliceOtsuOptions per_slice{};
  // Erosion: voxels closer than r to the background are dropped. r = erosion_fraction × d unless
  // erosion_radius_vox is given (then in voxels, spacing ignored).
  double erosion_fraction = 1.0 / 3.0;
  std::optional<double> erosion_radius_vox;
  // Tube.
  TubeMode tube = TubeMode::none;
  TubeOptions tube_options{};
  double tube_margin_vox = 1.0;  // voxels this close to the inner wall are dropped with it
  // Floor (floor.hpp): found in the bottom slices after the tube (its bore is the disc looked at), then masked
  // with the voxels up to floor_margin_vox above its top surface.
  FloorMode floor = FloorMode::none;
  FloorOptions floor_options{};
  double floor_margin_vox = 1.0;
  // The scan's noise (noise.hpp), measured from the first pass: below min_cnr nothing is measured (a scan of noise
  // gives an empty result, not random particles); below denoise_below_cnr the segmentation stages (histogram, tube,
  // floor, bore threshold, binarize) run on the scan smoothed by a Gaussian of denoise_sigma_vox (denoise.hpp) —
  // the fits after them keep the raw grey. denoise_below_cnr = 0: never, +inf: always. Both compare the measured CNR
  // (estimate_noise: it runs 20–50 % under the true interior contrast over the air's σ on renders, the more the
  // thinner the particles); 3.5 was chosen on the tuning scenes of bench/validation: measured 2.0–2.8 at a true CNR
  // of 2.5–4 (smoothing rescues every particle where none or few are found without it), 4.85 for α = 10 at d = 8 and
  // a true CNR of 10, 6.6–6.8 at a true 8 (smoothing merges touching spheres there).
  double min_cnr = 1.5;
  double denoise_below_cnr = 3.5;
  double denoise_sigma_vox = 1.0;
  // Labelling.
  Connectivity connectivity = Connectivity::c26;
  // Components smaller than this fraction of one particle's expected eroded core are specks, dropped.
  double min_component_fraction = 0.1;
  std::optional<index_t> min_component_voxels;  // overrides the fraction when given
  // Streaming. Each stage streams the scan from the file in slabs of slab_slices (histogram, binarize + erode, the
  // crops' passes, the contacts: one read each) unless memory_limit_bytes is given and the scan plus the streamed
  // run's working set (streamed_working_set_bytes) fit in it: then the scan is read once into memory and every
  // stage runs on that copy. The results are the same either way. Streaming is the default because it measured
  // faster (1500³, bench/RESULTS.md "One read"): a scan that fits in memory stays in the page cache, so the re-reads
  // run at memory speed, while an own copy is 6.75 GB of fresh memory to fault in (4–20 s on the 2-core VM). Hold
  // it where re-reads are slow: a network file system, or a page cache that other work evicts.
  std::optional<std::uint64_t> memory_limit_bytes;
  index_t slab_slices = 32;
  bool keep_core = false;  // keep the eroded mask in the result (else freed after labelling)

  void validate() const;  // ParameterError naming the parameter
};

struct Segmentation {
  io::VolumeInfo input;
  std::uint16_t threshold = 0;                 // the global (or manual) threshold
  std::uint16_t lower_threshold = 0;           // the three-class Otsu's lower one (air | container | particles),
                                               // ≤ threshold; = threshold in manual mode
  std::vector<std::uint16_t> slice_thresholds; // per-slice mode: one per z-slice
  Radius erosion_radius{};                     // as used
  double erosion_radius_mm = 0.0;              // the same in mm (x spacing for a voxel radius)
  NoiseEstimate noise;                         // of the raw scan (Otsu modes; zero in manual mode)
  bool denoised = false;                       // the segmentation stages ran on the smoothed scan
  std::string not_measured;                    // why nothing was measured (a scan of noise); empty otherwise
  std::optional<TubeFit> tube;                 // found (TubeMode auto / required)
  std::optional<FloorFit> floor;               // found (FloorMode auto / required)
  index_t foreground_voxels = 0;               // after binarization (and tube masking)
  index_t core_voxels = 0;                     // after erosion
  index_t min_component_voxels = 0;            // speck size used
  index_t specks_removed = 0;
  index_t speck_voxels = 0;                    // their core voxels
  RunLabels components;                        // the particle candidates, numbered 1..N in raster order
  std::optional<Mask> core;                    // with keep_core
};

// The fraction of the core voxels that lay in the dropped specks (0 for an empty core).
inline double speck_fraction(const Segmentation& s) {
  return s.core_voxels > 0 ? double(s.speck_voxels) / double(s.core_voxels) : 0.0;
}

// Runs the chain on a volume file (or a MemoryReader). The input must hold 8- or 16-bit integers (InputError
// otherwise, naming the file); the voxel size must be known (from the file or set on the reader) unless
// erosion_radius_vox is given (ParameterError otherwise).
Segmentation segment(io::SlabReader& reader, const SegmentParams& params, RunReport& report);

// What a streamed run holds besides the slabs it reads, a heuristic from one scan (1500³, 240 α = 10 hexapods): 1.2
// byte per voxel (the eroded core mask and the runs) and 512 MiB (slabs, windows, tables). A scan is held in memory
// when its bytes and this fit the budget.
std::uint64_t streamed_working_set_bytes(const io::VolumeInfo& info);

// The expected eroded core of one particle, in voxels (the speck size is a fraction of it).
double expected_core_voxels(const SegmentParams& p, const Spacing& spacing);

// analyze(): segment() → candidates (flag / split merged components, truncation) → one more streamed pass cutting
// each particle's crop (crops.hpp) → per particle, in parallel: initial pose from the core (pose.hpp), template
// matching on the grey crop with the neighbours masked (template_match.hpp; spheres: fit_sphere) → for hexapods,
// by default a second pass over the crops: each pose re-refined and each arm's blurred cylinder fitted to the grey
// image with the neighbours at their first-pass poses in the model (template_match.hpp, arm_cylinders.hpp); or, asked for, line fits (arms.hpp) through
// the arm points (grey-level, core, or the Lee skeleton) in the first pass → the 12 bend angles; the Lee skeleton of
// each hexapod's core when the arm points or the outputs (skeletons) need it. Stages nobody asked for do not run
// (bends = false: no arm points, no fits; spheres: no arms, no skeleton),
// and the report says so. Results are in candidate order (label order, split pieces in place of their component)
// and do not depend on the thread count.
enum class ArmPoints { cylinder, grey, core, skeleton };
// "cylinder" (arm_cylinders.hpp: each arm's blurred cylinder fitted to the grey image), or the points fit_arms
// draws its lines through: "grey" (partial-volume weighted voxels), "core" (eroded core), "skeleton" (Lee)
std::string_view arm_points_name(ArmPoints a);
ArmPoints parse_arm_points(std::string_view s);  // ParameterError for an unknown name

// Hexapods: the size each particle's model takes (its body in the contacts, its arms' cylinders, its neighbours'
// model). "nominal": the given d and L. "fitted": each particle's own d and L, fitted with its pose
// (refine_pose_with_neighbours with the size free). "auto": fitted, and used when the scan's fitted sizes say the
// particles are not the nominal ones (AnalyzeParams::size_spread_ratio).
enum class ParticleSize { nominal, fitted, automatic };
std::string_view particle_size_name(ParticleSize s);  // "nominal", "fitted", "auto"
ParticleSize parse_particle_size(std::string_view s);  // ParameterError for an unknown name

struct AnalyzeParams {
  SegmentParams segment = [] {
    SegmentParams s;
    s.tube = TubeMode::auto_detect;  // a scan without a tube costs a few slice reads
    s.floor = FloorMode::auto_detect;  // without a floor: the bottom max(16, nz / 10) slices read
    return s;
  }();
  double multi_volume_ratio = 1.5;  // candidates: a core this many times a particle's is several particles
  bool split = true;                // split such components
  // Spheres of several sizes: the nominal erosion (d/3) leaves the smallest spheres of a ±25 % packing (d ≈ 0.75–0.8
  // of the nominal) a core under a voxel, and they are lost. When the fitted diameters' 10th percentile lies below
  // polydisperse_p10_ratio × their median (at least 5 spheres fitted), the analysis runs once more with the erosion
  // at polydisperse_erosion_fraction × d, whose result is kept when it fits more spheres than the first (else the
  // first is; Analysis::polydisperse_rerun / _rejected); the run report records it (stage "polydisperse spheres"). Only with the
  // default erosion (a user's own --erosion-fraction / --erosion-vox is kept). 0: never. Chosen on the validation
  // matrix's tuning set (bench/RESULTS.md): d/4 brings its polydisperse scenes t2 / t7 from recall 0.95 / 0.725 to
  // 0.975 / 0.975 but costs the monodisperse ones (t1 contact F1 0.967 → 0.938, t18 recall 1.00 → 0.87), whose
  // fitted diameters' p10 / median is 0.96–0.99, against 0.78–0.82 for t2 / t7. The line: with the spheres refitted
  // with their neighbours modelled (sphere_passes) the monodisperse tuning scenes measure 0.984–0.996 (t18 the
  // lowest) and t2 / t7 0.816 / 0.809; 0.95 lies twice the lowest one's distance from 1 below 1, and the spread
  // must also exceed 3 × the fits' σ (t3's scatter, 0.58, fails that).
  // Cores broken by noise: a CNR above denoise_below_cnr can still leave holes in a sharp scan's thin arms (a
  // sharp PSF keeps the voxel noise at its full σ), and the erosion turns each hole into a gap in the core; the
  // pieces under min_component_fraction are dropped as specks and their particles lost. When the segmentation ran on
  // the raw scan and more than fragmented_core_fraction of the core voxels lay in specks, the analysis runs once more
  // with the segmentation on the smoothed scan (as below denoise_below_cnr), whose result is kept when it fits more
  // particles (Analysis::fragmented_rerun / _rejected; report stage "fragmented cores"). 0: never; nor with a
  // manual threshold or denoise_below_cnr = 0. Chosen on the validation matrix's tuning set (bench/RESULTS.md): the
  // scenes segmented on the raw scan hold 0–0.6 % of their core voxels in specks, t22 (a Lorentzian PSF of σ 0.7
  // at a CNR of 4.5) 77 %, where 1 of its 24 hexapods was fitted (24 after the rerun). The line lies low because a
  // rerun that fits no more is dropped: a needless one costs a second analysis, not accuracy.
  double fragmented_core_fraction = 0.02;
  double polydisperse_erosion_fraction = 0.25;      // the second analysis runs with this set to 0 (no third)
  double polydisperse_p10_ratio = 0.95;
  // Spheres: after the first fits, one more pass over the crops looks for spheres the segmentation lost (too small
  // or too faint to leave a core of their own) in the grey the fitted spheres leave unexplained (missed_spheres.hpp)
  // and fits a sphere from each seed with the spheres around it and the container in the model; a fit is kept when
  // it converged within d/2 of its seed, has a radius within [0.6, 1.4] × d/2 and is no duplicate (centres farther
  // apart than 0.75 × the radii's sum). Candidates flagged residual_seed.
  bool missed_spheres = true;
  // Hexapods: a split piece whose fit failed and whose core holds at least multi_volume_ratio × the fitted
  // particles' median core is fitted again from junction seeds (junction_seeds.hpp: where the arms meet, the axes
  // from the core around it, the template match from there); candidates flagged junction_seed. Only with the arms
  // fitted in the second pass (ArmPoints::cylinder, the default) or no bends.
  bool reseed_multi_pieces = true;
  // Hexapods of several sizes: with ParticleSize::automatic the d and L of about 24 particles and of every failed
  // match are fitted in the first pass (after the pose; every particle's when no second pass refits them), and each
  // particle's own size is used — refitted in the second pass with the neighbours at theirs — when the fitted d or L
  // of at least 5 particles have their 10th percentile below size_spread_ratio × their median, their 90th above
  // the median / that ratio, or their median off the nominal by more than 1 − that ratio (and in each case by more
  // than 3 × the fits' median σ); the report says which (stage "particle size"). Contacts between polydisperse
  // hexapods need it: at the nominal d, t27 / h116 (±25 / ±20 %) had a contact F1 of 0.49 / 0.51.
  ParticleSize particle_size = ParticleSize::automatic;
  double size_spread_ratio = 0.95;
  MatchOptions match{};
  bool bends = true;                // hexapods: fit the arms and give the bend angles
  ArmPoints arm_points = ArmPoints::cylinder;
  bool refine_with_neighbours = true;  // cylinder: first re-refine each pose with the neighbours in the model;
                                       // spheres: refit with the neighbours and the container modelled
  // Spheres: how many sweeps of that refit (each from the last one's fits). Chosen on the validation matrix's tuning
  // set (bench/RESULTS.md): centre error median over its sphere scenes, none → 1 → 2 → 3 sweeps: t1 0.121 → 0.048 →
  // 0.040 → 0.038 voxel, t18 (CNR 3) 0.250 → 0.139 → 0.116 → 0.107; contact F1 the same for 1–3.
  int sphere_passes = 2;
  ArmOptions arms{};
  SkeletonOptions skeleton{};       // with ArmPoints::skeleton or skeletons
  bool skeletons = false;           // hexapods: keep each particle's skeleton for the outputs (skeleton_vox)
  bool contacts = true;             // the local-threshold contact test (one more pass over the input)
  ContactOptions contact{};
  double contact_fraction = kContactFractionScan;  // the contrast threshold of the primary verdict (fraction of Δ)
  bool analyses = true;             // rigid cluster, Z, profile, fabric (needs the bends; Z and fabric the contacts)
  bool edge_width = true;           // measure the scan's edge width on the fitted particles (edge_profile.hpp)
  ScanAnalysesParams analysis{};
  void validate() const;
};

struct ParticleResult {
  int id = 0;                       // 0..n−1 in result order
  Candidate candidate;              // its component (or split piece), flags, core size (mask dropped)
  Pose pose;                        // centre (voxels) and rotation (columns = arm axes, lab frame)
  double radius_vox = 0;            // spheres: the fitted radius
  // The final pose's covariance (pose.hpp; the fit's, for white noise; a sphere's rotation block 0) and a sphere's radius
  // variance (voxels²; 0 for a hexapod, whose d is nominal): the contacts' gap σ. NaN: not measured.
  PoseCovariance pose_cov = unmeasured_pose_covariance();
  double radius_var_vox2 = 0;
  Eigen::Vector3d centre_radius_cov_vox2 = Eigen::Vector3d::Zero();  // a sphere's centre–radius covariance
  double overlap = 0;               // template (or ball) overlap with the binarized image
  MatchResult match;                // hexapods (pose = match.pose); spheres: the fitted levels only
  // Hexapods: the particle's own d and L as fitted (ParticleSize not nominal; unfitted: NaN), and whether its model
  // takes them (own_size; then its flags hold "own_size"); shape() the shape its model takes.
  StarSize size;
  double size_overlap = std::numeric_limits<double>::quiet_NaN();  // the overlap at that size (first pass)
  double size_expected_overlap = std::numeric_limits<double>::quiet_NaN();
  bool own_size = false;
  StarShape shape(const StarShape& nominal) const;
  std::optional<BendResult> bends;  // hexapods with bends
  // hexapods with AnalyzeParams::skeletons: the Lee skeleton of its own eroded core (a split piece's own), as
  // mask_points_vox gives it — (x, y, z) = (k, j, i) voxel coordinates of the volume, integers, raster order; the same
  // voxels ArmPoints::skeleton fits its lines through (computed once). Empty otherwise.
  std::vector<Eigen::Vector3d> skeleton_vox;
  std::string flags;                // '|'-separated, from every stage
  // The fit failed: the flag "failed" among the flags (not "split_failed", a candidate's flag whose particle may
  // well be fitted).
  bool failed() const;
};

// The contact verdicts at the paper's three thresholds (its median = Otsu, the maximum by the support rule, the
// minimum symmetric about the median) and at the contrast threshold, the primary one (contacts.csv's rows).
struct ContactResult {
  std::vector<Contact> contacts;                 // every candidate with its merge level (body index = particle id)
  ThresholdRange range;
  std::vector<std::int64_t> thresholds;          // min, median, max, contrast
  std::vector<std::string> threshold_names;      // "min", "median", "max", "contrast"
  std::size_t primary = 3;                       // index of the contrast threshold
  std::vector<ThresholdStats> sweep;             // contacts and ⟨Z⟩ at each threshold
  index_t bodies = 0;                            // particles taken part (failed fits left out)
  ContrastLevels levels;                         // air, particles (the fits' medians), wall and floor (their stages)
  // ⟨Z⟩ at the primary threshold with its range over the undecidable pairs and its expectation (contacts.hpp
  // contact_number_range): particle–particle, and with the wall and floor contacts
  ContactNumberRange z_range, z_range_with_walls;
  // The fits' white-noise covariances scaled by the scan's noise correlation (noise.hpp
  // correlated_noise_variance_factor of the measured correlation length; 1 in manual mode or for white noise)
  double pose_variance_factor = 1;
  bool wall_on_own_contrast = false, floor_on_own_contrast = false;  // judge_containers_on_own_contrast scaled them
  std::int64_t primary_threshold() const { return thresholds[primary]; }
  // The contacts holding at the primary threshold (contacts.csv's rows), in candidate order.
  std::vector<const Contact*> holding() const {
    std::vector<const Contact*> out;
    for (const Contact& c : contacts)
      if (c.holds(primary_threshold())) out.push_back(&c);
    return out;
  }
};

struct Analysis {
  Segmentation segmentation;
  CandidateSet candidates;
  std::vector<ParticleResult> particles;
  std::optional<ContactResult> contacts;         // when asked for
  std::optional<ScanAnalyses> analyses;          // when asked for and the bends were measured (scan_particles order)
  // The scan's edge width measured on the fitted particles (edge_profile.hpp), against the fits' assumed PSF σ;
  // when asked for and there are particles.
  std::optional<EdgeWidthFit> edge_width;
  // Cores broken into specks by noise: the result is the second analysis's, segmented on the smoothed scan
  // (AnalyzeParams::fragmented_core_fraction; segmentation.denoised is then true and the report holds both).
  bool fragmented_rerun = false;
  // That second analysis ran but fitted no more particles than this first one, which was kept.
  bool fragmented_rerun_rejected = false;
  // Polydisperse spheres: the result is the second analysis's, at AnalyzeParams::polydisperse_erosion_fraction
  // (segmentation.erosion_radius_mm is the one used; the run report holds both analyses' stages).
  bool polydisperse_rerun = false;
  // The second analysis ran but fitted no more spheres than this first one, which was kept (report stage
  // "polydisperse spheres" says so).
  bool polydisperse_rerun_rejected = false;
  // Hexapods: the particles' own sizes are used (AnalyzeParams::particle_size; the report's stage "particle size").
  bool own_sizes = false;
  // What the scan's measured noise correlation does to the fits' white-noise variances (noise.hpp
  // correlated_noise_variance_factor; 1 for white noise or without a measurement): particles.csv's σ columns and the
  // contacts' gap σ carry it.
  double pose_variance_factor = 1;
};

// ParameterError from params.validate(), and naming the file when its voxels are not cubic (|y/x − 1| or |z/x − 1|
// above 10⁻³: every stage after the segmentation works in voxels of one size); segment()'s errors.
Analysis analyze(io::SlabReader& reader, const AnalyzeParams& params, RunReport& report);

// The particles as the analyses take them: id, centre, θ_i = θ sum (NaN without bends or for an unfitted arm).
std::vector<ScanParticle> scan_particles(const Analysis& a);

// particles.csv: id,x,y,z,r00,r01,r02,r10,r11,r12,r20,r21,r22,overlap,bend_0..bend_11,theta_sum,flags, then
// radius_vox,core_voxels,label,bend_sigma_0..bend_sigma_11,contacts,wall_contacts,floor_contacts,centre_sd_vox,
// orientation_sd_deg,radius_sd_vox,d_vox,L_vox,d_sd_vox,L_sd_vox (see README); the last four a hexapod's fitted size
// (empty when not fitted). Bends are empty for spheres and when bends were not asked for;
// contacts (particle–particle contacts at the primary threshold), wall_contacts and floor_contacts are empty when
// contacts did not run. The σ columns: the final fit's covariance times Analysis::pose_variance_factor, per axis
// (√(trace/3) of the translation block; of the rotation block in degrees — |error| of a Gaussian has its median at
// 1.54 σ); radius_sd_vox for spheres; empty when not measured.
std::string particles_csv(const Analysis& a);

// skeletons.csv: id,x,y,z — one row per skeleton voxel (ParticleResult::skeleton_vox), particle by particle in
// particles.csv's order, id as there, (x, y, z) integer voxel coordinates. Only the header without skeletons.
std::string skeletons_csv(const Analysis& a);

}  // namespace ct
