// A strain series: the scans of one shear run in strain order, each a measurement (particles with poses and bends,
// contacts), tracked and analysed as the paper does across strain (issue 6, "Series").
//
// Tracking (track_particles): consecutive scans are matched one-to-one by the particles' centres — the assignment
// that minimises the total centre displacement among pairs closer than max_move_vox (Hungarian algorithm, O(n³), on
// the square matrix padded with "unmatched" at cost max_move_vox, so a particle is left unmatched rather than paired
// farther than that); ties are broken by the lower index. Unmatched particles of the earlier scan are "lost", of
// the later one "new"; a new particle gets a fresh track id (after every id used so far). Track ids are the first
// scan's particle ids.
// Per step (series_analysis), with ids = track ids: θ_i against the first scan (theta_against_reference_deg, the
// paper's |Σ|θ| − Σ|θ_ref||; particles new since the first scan have no reference: NaN, ranked in no set), then
// scan_analyses (rigid cluster at each cut, ⟨Z⟩, ⟨Z⟩_C, ⟨Z⟩_O, C's inertia, ⟨θ_i⟩(z) profile, fabric), and the
// fraction of the first cut's cluster that changed since the previous step: |C_k \ C_{k−1}| / |C_k| (the paper: "the
// set of strongly deformed particles in C changes by less than 10 %"; NaN at the first step or for an empty C_k).
// The shear plane of every step's profile is the FIRST scan's (params.shear_plane_z_vox, or its particles'
// mid-height), so profiles stay comparable.
#pragma once
#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "ct/scan_analyses.hpp"
#include "ct/score_analysis.hpp"

namespace ct {

struct Tracking {
  std::vector<int> next_of_prev;  // per particle of the earlier scan: index in the later one, −1 = lost
  std::vector<int> prev_of_next;  // per particle of the later scan: index in the earlier one, −1 = new
  double total_move_vox = 0;      // Σ displacement over the matched pairs
};
// ParameterError unless max_move_vox is finite and > 0. A pair is matched only when its distance is < max_move_vox.
Tracking track_particles(std::span<const FoundParticle> earlier, std::span<const FoundParticle> later,
                         double max_move_vox);

struct SeriesScan {
  std::string name;                              // for the tables (e.g. the folder)
  double strain = 0;                             // as given (e.g. γ or the shear displacement)
  std::vector<FoundParticle> particles;
  std::optional<std::vector<FoundContact>> contacts;  // at the primary threshold; none: not measured
};
struct SeriesStep {
  std::vector<std::int64_t> track;  // per particle of this scan
  std::size_t matched = 0, lost = 0, appeared = 0;  // against the previous scan (step 0: all "matched" to itself)
  ScanAnalyses analyses;            // with θ_i against the first scan, ids = track ids
  double cluster_changed = 0;       // fraction of C (first cut) not in the previous step's C; NaN at step 0
  double theta_total_deg = 0;       // Σ θ_i over the particles with a reference
};
struct Series {
  std::vector<SeriesStep> steps;
};
// `max_move_vox`: the tracking's limit; `L_vox` the particle span (profiles). ParameterError on no scan or bad
// parameters (as track_particles, scan_analyses); InputError when a scan's contact names a particle id that is not
// among its particles. Particles without bend angles get θ_i = NaN.
Series series_analysis(std::span<const SeriesScan> scans, double max_move_vox, double L_vox,
                       const ScanAnalysesParams& params = {});

// series.csv: step,name,strain,particles,matched,lost,new,theta_total_deg,mean_z, then per cut q: n_c<q>,
// mean_z_c<q>, mean_z_o<q>, i2_over_i1_c<q>, i3_over_i1_c<q>, and cluster_changed (first cut), then mean_z_min,
// mean_z_max and per cut mean_z_c<q>_min, _max, mean_z_o<q>_min, _max (the range the poses allow, scan_analyses.hpp;
// from contacts.csv's gap_vox and gap_sd_vox: the file holds the contacts that hold, so an undecidable pair beyond
// the verdict's model gap — only when 2σ exceeds max_model_gap_vox — is not counted in _max). Non-finite → empty.
std::string series_csv(std::span<const SeriesScan> scans, const Series& s);
// tracks.csv: step,id,track,theta_deg,in_cluster (first cut: 1, 0, empty = unranked).
std::string tracks_csv(std::span<const SeriesScan> scans, const Series& s);
// profiles.csv: step,strain,z_rel_vox,count,mean_theta_deg.
std::string profiles_csv(std::span<const SeriesScan> scans, const Series& s);

// What a ct analyze report.json says of the scan's geometry: parameters.d_mm, parameters.L_mm (> 0),
// input.voxel_mm_zyx (3 numbers > 0) and input.shape_zyx (3 integers ≥ 1). InputError naming the file and the key
// when it cannot be opened, is not JSON, or a key is missing or out of range.
struct AnalysisGeometry {
  double d_mm = 0, L_mm = 0;
  double voxel_mm_zyx[3] = {0, 0, 0};
  Shape shape;
};
AnalysisGeometry read_analysis_geometry(const std::filesystem::path& report_json);

// ct analyze output folders as the scans of a series, in the order given: particles.csv, contacts.csv when there,
// and from report.json the particle size and the voxel size, which every scan must share with the first (with the
// volume shape). `strain`: one value per folder, or empty for 0, 1, 2, …. InputError naming the file or folder;
// ParameterError when the strain count differs; a report.json lacking parameters.d_mm / L_mm, input.voxel_mm_zyx or
// input.shape_zyx (or with non-positive values) is an InputError naming it. d_vox, L_vox use the x voxel size.
struct SeriesInput {
  std::vector<SeriesScan> scans;
  double d_vox = 0, L_vox = 0;  // from the first scan
  std::string geometry;         // "d = … mm, L = … mm, voxel … mm, volume […]"
};
SeriesInput read_series_scans(std::span<const std::filesystem::path> dirs, std::span<const double> strain = {});

// series.csv, tracks.csv, profiles.csv written into `dir` (which must exist), each atomically (write_text_file:
// ResourceError naming the file).
void write_series_tables(const std::filesystem::path& dir, std::span<const SeriesScan> scans, const Series& s);

}  // namespace ct
