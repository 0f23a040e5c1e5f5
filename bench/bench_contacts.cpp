// Benchmark of ct::contacts (candidates + the local box test) against the synthetic truth: contact precision,
// recall and F1 against the surface gap, blur, noise, box size and the decision rule (local box or global labelling;
// the median threshold or the contrast threshold), with the time per candidate; then the data-synthetic DEM
// packings with the true poses and with the poses ct::analyze finds, at the paper's three thresholds.
//
// Pairs: two rods (d = 10 voxels, 100 long; the contact region of two hexapod arms) crossing at 90°, 45°, 20° or
// side by side (0°, overlapping over 5.5 d) with a prescribed surface gap, random orientation and sub-voxel
// position, rendered (synth::render_slab: blur σ, Gaussian noise as a fraction of the contrast) on a 36³ window;
// bodies from the true poses. Truth: contact iff gap ≤ 0.
//
//   bench_contacts                     everything (pairs, box sizes, packings, paper-scale timing)
//   bench_contacts --pairs-csv FILE    also write one row per rendered pair and rule (for plot_contacts.py)
//   bench_contacts --quick             fewer seeds
//   bench_contacts --data DIR          the data-synthetic folder (default ./data-synthetic: run from the repository)
#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "bench_common.hpp"
#include "ct/contacts.hpp"
#include "ct/geometry/segment_distance.hpp"
#include "ct/io/reader.hpp"
#include "ct/pipeline.hpp"
#include "ct/score.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/truth.hpp"
#include "ct/threshold.hpp"

using namespace ct;

namespace {

std::filesystem::path g_data = "data-synthetic";
double g_smooth_fraction = 0.75;
double g_candidates_per_particle = 0;

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

struct Counts {
  int tp = 0, fp = 0, fn = 0, tn = 0;
  void add(bool truth, bool found) { truth ? (found ? ++tp : ++fn) : (found ? ++fp : ++tn); }
  double precision() const { return tp + fp ? double(tp) / (tp + fp) : 1.0; }
  double recall() const { return tp + fn ? double(tp) / (tp + fn) : 1.0; }
  double f1() const {
    const double p = precision(), r = recall();
    return p + r > 0 ? 2 * p * r / (p + r) : 0.0;
  }
};

// ---- rendered rod pairs -----------------------------------------------------------------------------------------
struct Pair {
  synth::Scene scene;
  std::vector<ContactBody> bodies;
  ContactCandidate cand;
};

Pair rod_pair(double angle_deg, double gap_vox, double d_vox, std::uint64_t seed, index_t window) {
  const double vox = 0.3, d = d_vox * vox, g = gap_vox * vox;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> nd;
  std::uniform_real_distribution<double> U(-0.5, 0.5);
  const Eigen::Matrix3d Q = Eigen::Quaterniond(nd(rng), nd(rng), nd(rng), nd(rng)).normalized().toRotationMatrix();
  const Eigen::Vector3d u = Q.col(0), n = Q.col(1), m = Q.col(2);
  const double a = angle_deg * std::numbers::pi / 180;
  const Eigen::Vector3d v = std::cos(a) * u + std::sin(a) * m;
  StarShape rod;
  rod.d_mm = d;
  rod.L_mm = 10 * d;
  rod.arms = {Eigen::Vector3d::UnitX(), -Eigen::Vector3d::UnitX()};
  auto frame = [](const Eigen::Vector3d& x) {
    Eigen::Matrix3d R;
    R.col(0) = x;
    R.col(1) = x.unitOrthogonal();
    R.col(2) = x.cross(R.col(1));
    return R;
  };
  synth::SceneParticle A, B;
  A.id = 0, B.id = 1;
  A.R = frame(u), B.R = frame(v);
  A.centre_mm = Eigen::Vector3d(U(rng), U(rng), U(rng)) * vox;
  // side by side: B shifted by 3.5 d along the axis (overlap [−d, 4.5 d] of A's axis, midpoint 1.75 d)
  B.centre_mm = A.centre_mm + (d + g) * n + (angle_deg == 0 ? 3.5 * d : 0.0) * u;
  Pair P;
  synth::Scene& s = P.scene;
  s.shapes = {rod};
  s.volume.voxel_mm = vox;
  s.particles = {A, B};
  const Eigen::Vector3d c_mm = A.centre_mm + 0.5 * (d + g) * n + (angle_deg == 0 ? 1.75 * d : 0.0) * u;
  s.volume.origin_mm = c_mm - Eigen::Vector3d::Constant(0.5 * double(window - 1) * vox);
  s.volume.shape = {window, window, window};
  for (const auto& p : s.particles) {
    Pose pose;
    pose.centre_vox = s.volume.to_vox(p.centre_mm);
    pose.R = p.R;
    P.bodies.push_back(body_from_pose(p.id, pose, rod, vox));
  }
  CandidateSearchOptions so;
  so.max_axis_distance_d = 1.0 + (gap_vox + 0.5) / d_vox;
  // side by side the line contact gives several distinct candidates along the overlap: the one at the window centre
  const auto c = find_contact_candidates(P.bodies, so);
  if (c.empty()) throw std::runtime_error("rod_pair: no candidate");
  const Eigen::Vector3d mid = s.volume.to_vox(c_mm);
  P.cand = *std::min_element(c.begin(), c.end(), [&](const auto& x, const auto& y) {
    return (x.point_vox - mid).norm() < (y.point_vox - mid).norm();
  });
  return P;
}

struct PairRow {
  double angle, gap, blur, noise, box_d;
  std::int64_t local, global;  // merge levels
  double t_local, t_global;    // seconds per candidate
  double model_gap;            // the candidate's gap with both bodies shifted by kPoseError (the fitted poses' error)
};

// The pose error the model gap is given: each body shifted by this much (voxels) in a random direction — twice the
// p95 of the gaps from ct::analyze's poses on data-synthetic pour-a3.3 (0.042 voxel; median 0.009, max 0.097).
constexpr double kPoseError = 0.05;
double perturbed_gap(const Pair& P, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> nd;
  std::array<Eigen::Vector3d, 2> e;
  for (auto& v : e) v = kPoseError * Eigen::Vector3d(nd(rng), nd(rng), nd(rng)).normalized();
  const ArmSegment& a = P.bodies[std::size_t(P.cand.a)].arms[std::size_t(P.cand.arm_a)];
  const ArmSegment& b = P.bodies[std::size_t(P.cand.b)].arms[std::size_t(P.cand.arm_b)];
  return closest_points_segments(a.p0 + e[0], a.p1 + e[0], b.p0 + e[1], b.p1 + e[1]).distance -
         P.bodies[std::size_t(P.cand.a)].radius_vox - P.bodies[std::size_t(P.cand.b)].radius_vox;
}

void pairs_sweep(int seeds, FILE* csv) {
  const synth::RenderParams base;
  const double bg = base.background_level, pk = base.particle_level;
  const std::int64_t median = std::int64_t(0.5 * (bg + pk));  // Otsu's place on a packing (17919 on pour-a3.3)
  const std::int64_t tc = contrast_threshold(bg, pk);
  std::vector<PairRow> rows;
  const std::vector<double> gaps{0.0, 0.25, 0.5, 1.0, 2.0, 3.0};
  for (double angle : {90.0, 45.0, 20.0, 0.0})
    for (double gap : gaps)
      for (double blur : {0.5, 1.0, 1.5})
        for (double noise : {0.0, 0.05, 0.1})
          for (int sd = 0; sd < seeds; ++sd) {
            const std::uint64_t seed = 1000 * std::uint64_t(angle) + 100 * std::uint64_t(gap * 4) + std::uint64_t(sd);
            const Pair P = rod_pair(angle, gap, 10.0, seed, 36);
            synth::RenderParams rp = base;
            rp.blur_sigma_vox = blur;
            rp.noise_sigma = noise * (pk - bg);
            rp.seed = seed;
            const auto grey = synth::render_slab(P.scene, rp, 0, 36);
            for (double box : {0.6, -0.3, -0.6, -1.0, -1.5}) {  // negative: that box side with the smoothing
              if (std::abs(box) != 0.6 && (noise != 0.1 || blur != 1.0)) continue;  // box sizes at blur 1, noise 10 %
              LocalTestOptions lo;
              lo.box_d = std::abs(box);
              lo.smooth = box < 0;
              PairRow r{angle, gap, blur, noise, box, -1, -1, 0, 0, perturbed_gap(P, seed + 17)};
              const int reps = 5;
              double t0 = now_s();
              for (int q = 0; q < reps; ++q) r.local = merge_level(grey.view(), P.bodies, P.cand, {}, 10.0, lo).level;
              r.t_local = (now_s() - t0) / reps;
              if (box == 0.6) {
                t0 = now_s();
                for (int q = 0; q < reps; ++q)
                  r.global = global_merge_level(grey.view(), P.bodies, P.cand, {}, 10.0, lo).level;
                r.t_global = (now_s() - t0) / reps;
              }
              rows.push_back(r);
              if (csv)
                std::fprintf(csv, "%g,%g,%g,%g,%g,%.4f,%.4f,%.3e,%.3e\n", angle, gap, blur, noise, box,
                             (double(r.local) - bg) / (pk - bg), (double(r.global) - bg) / (pk - bg), r.t_local,
                             r.t_global);
            }
          }
  auto verdicts = [&](auto&& select, auto&& decide) {
    Counts c;
    for (const auto& r : rows)
      if (select(r)) c.add(r.gap <= 0, decide(r));
    return c;
  };
  struct Rule {
    const char* name;
    std::function<bool(const PairRow&)> f;
    double box = 0.6;  // which rows (−0.6: the smoothed box)
  };
  const std::int64_t tc_s = contrast_threshold(bg, pk, g_smooth_fraction);
  const std::vector<Rule> rules{
      {"local box, contrast 0.75", [&](const PairRow& r) { return r.local > tc; }},
      {"local box, median", [&](const PairRow& r) { return r.local > median; }},
      {"global, contrast 0.75", [&](const PairRow& r) { return r.global > tc; }},
      {"global, median", [&](const PairRow& r) { return r.global > median; }},
      {"local box smoothed, contrast 0.75", [&](const PairRow& r) { return r.local > tc_s; }, -0.6},
      {"local box smoothed, median", [&](const PairRow& r) { return r.local > median; }, -0.6},
      {"local box smoothed, contrast 0.75, model gap ≤ 0.3 (default; poses off by 0.05 voxel)",
       [&](const PairRow& r) { return r.local > tc_s && r.model_gap <= 0.3; }, -0.6}};
  std::printf(
      "\n### Rendered pairs (d = 10 voxels; %d seeds × 4 angles × 3 blurs × 3 noise levels per gap; box 0.6 d; "
      "\"local box\" raw grey, \"smoothed\" the default 3×3×3 binomial; \"global\" raw grey)\n\n",
      seeds);
  std::printf("Fraction of pairs called in contact, per gap (truth: contact iff gap ≤ 0):\n\n| rule |");
  for (double g : gaps) std::printf(" gap %.2f |", g);
  std::printf(" F1 (gaps 0, 1, 2, 3) | F1 (issue 5's gaps 0, 0.5, 1, 2, 3) | F1 (all gaps) |\n|---|");
  for (std::size_t i = 0; i < gaps.size(); ++i) std::printf("---|");
  std::printf("---|---|---|\n");
  for (const auto& rule : rules) {
    std::printf("| %s |", rule.name);
    for (double g : gaps) {
      const Counts c = verdicts([&](const PairRow& r) { return r.box_d == rule.box && r.gap == g; }, rule.f);
      std::printf(" %.3f |", double(c.tp + c.fp) / double(c.tp + c.fp + c.tn + c.fn));
    }
    const Counts dec =
        verdicts([&](const PairRow& r) { return r.box_d == rule.box && (r.gap == 0 || r.gap >= 1); }, rule.f);
    const Counts issue =
        verdicts([&](const PairRow& r) { return r.box_d == rule.box && r.gap != 0.25; }, rule.f);
    const Counts all = verdicts([&](const PairRow& r) { return r.box_d == rule.box; }, rule.f);
    std::printf(" %.3f | %.3f | %.3f |\n", dec.f1(), issue.f1(), all.f1());
  }
  for (int q : {0, 4, 6}) {
    const bool half = q == 6;  // the model-gap rule: scored with the 0.5-voxel gaps too (issue 5's set)
    std::printf(
        "\n%s, per blur and noise (P / R / F1 over gaps 0, %s1, 2, 3; false contacts at gap ≥ %s; missed "
        "touching pairs):\n\n| blur σ | noise | precision | recall | F1 | false at gap ≥ %s | missed at gap 0 |\n"
        "|---|---|---|---|---|---|---|\n",
        rules[std::size_t(q)].name, half ? "0.5, " : "", half ? "0.5" : "1", half ? "0.5" : "1");
    for (double blur : {0.5, 1.0, 1.5})
      for (double noise : {0.0, 0.05, 0.1}) {
        const Counts c = verdicts(
            [&](const PairRow& r) {
              return r.box_d == rules[std::size_t(q)].box && r.blur == blur && r.noise == noise &&
                     (r.gap == 0 || r.gap >= (half ? 0.5 : 1.0));
            },
            rules[std::size_t(q)].f);
        std::printf("| %.1f | %.2f | %.3f | %.3f | %.3f | %d | %d |\n", blur, noise, c.precision(), c.recall(), c.f1(),
                    c.fp, c.fn);
      }
  }
  std::printf(
      "\nThe contrast fraction (F1 over gaps 0, 1, 2, 3 / false at gap ≥ 1 with blur ≤ 1 / missed at gap 0):\n\n"
      "| fraction | raw box | smoothed box |\n|---|---|---|\n");
  for (double f : {0.65, 0.7, 0.75, 0.8, 0.85}) {
    const std::int64_t t = contrast_threshold(bg, pk, f);
    std::printf("| %.2f |", f);
    for (double box : {0.6, -0.6}) {
      const Counts c = verdicts([&](const PairRow& r) { return r.box_d == box && (r.gap == 0 || r.gap >= 1); },
                                [&](const PairRow& r) { return r.local > t; });
      const Counts b1 = verdicts([&](const PairRow& r) { return r.box_d == box && r.gap >= 1 && r.blur <= 1; },
                                 [&](const PairRow& r) { return r.local > t; });
      std::printf(" %.3f / %d / %d |", c.f1(), b1.fp, c.fn);
    }
    std::printf("\n");
  }
  std::printf(
      "\nBox size (smoothed; blur 1, noise 10 %%, contrast 0.75; time per candidate, this machine under load):\n\n"
      "| box side / d | F1 (gaps 0, 1, 2, 3) | false at gap ≥ 1 | missed at gap 0 | median time per candidate |\n"
      "|---|---|---|---|---|\n");
  for (double box : {-0.3, -0.6, -1.0, -1.5}) {
    const Counts c = verdicts(
        [&](const PairRow& r) {
          return r.box_d == box && r.blur == 1.0 && r.noise == 0.1 && (r.gap == 0 || r.gap >= 1);
        },
        rules[4].f);
    std::vector<double> t;
    for (const auto& r : rows)
      if (r.box_d == box && r.blur == 1.0 && r.noise == 0.1) t.push_back(r.t_local);
    std::printf("| %.1f | %.3f | %d | %d | %.0f µs |\n", -box, c.f1(), c.fp, c.fn, 1e6 * percentiles(t).median);
  }
  std::vector<double> tl, ts, tg;
  for (const auto& r : rows) {
    if (r.box_d == 0.6) tl.push_back(r.t_local), tg.push_back(r.t_global);
    if (r.box_d == -0.6) ts.push_back(r.t_local);
  }
  std::printf(
      "\nTime per candidate (box 0.6 d = 7³ voxels at d = 10, one thread): local %.0f µs median (smoothed %.0f µs), "
      "global mode %.0f µs median.\n",
      1e6 * percentiles(tl).median, 1e6 * percentiles(ts).median, 1e6 * percentiles(tg).median);
}

// ---- the DEM packings -------------------------------------------------------------------------------------------
struct PackResult {
  std::string name;
  std::vector<Contact> contacts;
  double seconds = 0;
};

TubeFit tube_of(const synth::Scene& s) {
  TubeFit tf;
  tf.axis_point_vox = s.volume.to_vox(s.tubes.at(0).axis_point_mm);
  tf.axis_dir = s.tubes[0].axis_dir;
  tf.inner_radius_vox = s.tubes[0].inner_radius_mm / s.volume.voxel_mm;
  tf.outer_radius_vox = s.tubes[0].outer_radius_mm / s.volume.voxel_mm;
  tf.spacing = Spacing::isotropic(s.volume.voxel_mm);
  return tf;
}

void packing(const std::string& name) {
  const std::filesystem::path dir = g_data / name;
  const synth::Scene s = synth::read_scene(dir / "scene.json");
  const synth::Truth truth = synth::compute_truth(s);
  auto reader = io::open_volume(dir / "volume.raw");
  const Volume<std::uint16_t> grey = io::read_slab_u16(*reader, 0, reader->info().shape.nz);
  const StarShape& shape = s.shapes.at(0);
  const double d_vox = shape.d_mm / s.volume.voxel_mm;
  const std::int64_t median = otsu_threshold(grey.view());
  const synth::RenderParams rp;
  const std::int64_t tc = contrast_threshold(rp.background_level, rp.particle_level);

  // bodies: the truth, and the poses + arm fits that ct::analyze finds (matched to the truth by centre)
  std::vector<ContactBody> tb;
  for (const auto& p : s.particles) {
    Pose pose;
    pose.centre_vox = s.volume.to_vox(p.centre_mm);
    pose.R = p.R;
    tb.push_back(body_from_pose(p.id, pose, shape, s.volume.voxel_mm));
  }
  AnalyzeParams ap;
  ap.segment.d_mm = shape.d_mm;
  ap.segment.L_mm = shape.L_mm;
  RunReport report;
  double t0 = now_s();
  const Analysis an = analyze(*reader, ap, report);
  const double t_analyze = now_s() - t0;
  std::vector<Eigen::Vector3d> tc_, fc_;
  for (const auto& b : tb) tc_.push_back(b.centre_vox);
  for (const auto& r : an.particles) fc_.push_back(r.pose.centre_vox);
  const CentreMatch cm = match_centres(tc_, fc_, 0.5 * d_vox);
  std::vector<ContactBody> fb, fp;
  for (const auto& [ti, fi] : cm.pairs) {
    const auto& r = an.particles[std::size_t(fi)];
    fp.push_back(body_from_pose(tb[std::size_t(ti)].id, r.pose, shape, s.volume.voxel_mm));
    fb.push_back(r.bends ? body_from_fit(tb[std::size_t(ti)].id, r.pose, *r.bends, shape, s.volume.voxel_mm)
                         : fp.back());
  }
  std::printf(
      "\n### %s (%zu hexapods, α = %.1f, d = %.1f voxels, blur 1, noise 10 %%; Otsu %ld, contrast 0.75 → %ld)\n\n",
      name.c_str(), s.particles.size(), shape.aspect_ratio(), d_vox, long(median), long(tc));
  std::printf(
      "ct::analyze found %zu of %zu (%.1f s); contacts below use the true poses, then the found ones (arm "
      "tips from the fits).\n\n",
      cm.pairs.size(), s.particles.size(), t_analyze);
  const TubeFit tf = tube_of(s);
  for (int which = 0; which < 3; ++which) {
    const auto& bodies = which == 0 ? tb : which == 1 ? fp : fb;
    ContactOptions opt;
    t0 = now_s();
    const std::size_t n_local = detect_contacts(grey.view(), bodies, d_vox, tf, opt).size();
    const double dt = now_s() - t0;
    opt.global_mode = true;
    t0 = now_s();
    const auto contacts = detect_contacts(grey.view(), bodies, d_vox, tf, opt);
    const double dt_global = now_s() - t0 - dt;
    const ThresholdRange range = contact_threshold_range(contacts, bodies, d_vox, median);
    if (which == 0 && shape.aspect_ratio() > 9)
      g_candidates_per_particle = double(contacts.size()) / double(bodies.size());
    std::printf(
        "%s poses: %zu candidates, all contacts in %.3f s (%.0f µs per candidate, 2 threads; the global mode "
        "%.0f µs more). Support rule: %s (%ld eligible).\n\n",
        which == 0   ? "True"
        : which == 1 ? "Found (straight at the pose)"
                     : "Found (arm tips on the fitted lines)",
        n_local, dt, 1e6 * dt / double(std::max<std::size_t>(1, n_local)),
        1e6 * dt_global / double(std::max<std::size_t>(1, n_local)), range.rule.c_str(), long(range.eligible));
    std::printf(
        "| rule | threshold | contacts (+ wall) | ⟨Z⟩ | P | R | F1 | F1 without 0 < gap < 1 | false at gap ≥ 1 "
        "| called at 0 < gap < 1 |\n|---|---|---|---|---|---|---|---|---|---|\n");
    struct R {
      const char* name;
      std::int64_t t;
      bool global;
    };
    for (const R& rr : {R{"local, min", range.min, false}, R{"local, median (Otsu)", median, false},
                        R{"local, max (support)", range.max, false}, R{"local, contrast 0.75", tc, false},
                        R{"global, median (Otsu)", median, true}, R{"global, contrast 0.75", tc, true}}) {
      Counts all, dec;
      int far = 0, near = 0;
      std::vector<char> used(contacts.size(), 0);
      for (const auto& k : truth.pairs) {
        if (k.b == synth::kFloorId) continue;
        const bool wall = k.b < 0;
        std::size_t hit = contacts.size();
        for (std::size_t i = 0; i < contacts.size(); ++i) {
          const Contact& c = contacts[i];
          const bool same = wall ? (c.id_a == k.a && c.id_b == kContactWall)
                                 : ((c.id_a == k.a && c.id_b == k.b) || (c.id_a == k.b && c.id_b == k.a));
          if (same && !used[i] && (c.point_vox - k.point_vox).norm() < d_vox) {
            hit = i;
            break;
          }
        }
        bool found = false;
        if (hit < contacts.size()) {
          used[hit] = 1;
          found = rr.global ? contacts[hit].global_level > rr.t : contacts[hit].holds(rr.t);
        }
        all.add(k.gap_vox <= 0, found);
        if (k.gap_vox <= 0 || k.gap_vox >= 1) dec.add(k.gap_vox <= 0, found);
        if (found && k.gap_vox >= 1) ++far;
        if (found && k.gap_vox > 0 && k.gap_vox < 1) ++near;
      }
      // candidates holding that match no truth pair (a gap ≥ 3 voxels: not in the truth's list) are false too
      int extra = 0;
      for (std::size_t i = 0; i < contacts.size(); ++i)
        if (!used[i] && (rr.global ? contacts[i].global_level > rr.t : contacts[i].holds(rr.t))) ++extra;
      all.fp += extra, dec.fp += extra, far += extra;
      index_t npp = 0, nw = 0;
      for (const auto& c : contacts)
        if (rr.global ? c.global_level > rr.t : c.holds(rr.t)) ++(c.b == kContactWall ? nw : npp);
      std::printf("| %s | %ld | %ld (+%ld) | %.2f | %.3f | %.3f | %.3f | %.3f | %d | %d |\n", rr.name, long(rr.t),
                  long(npp), long(nw), 2.0 * double(npp) / double(bodies.size()), all.precision(), all.recall(),
                  all.f1(), dec.f1(), far, near);
    }
    int t_pp = 0, t_w = 0, t_near = 0;
    for (const auto& k : truth.pairs) {
      if (k.b == synth::kFloorId) continue;
      if (k.gap_vox <= 0)
        ++(k.b < 0 ? t_w : t_pp);
      else if (k.gap_vox < 1)
        ++t_near;
    }
    std::printf("\nTruth: %d particle contacts + %d wall contacts (⟨Z⟩ = %.2f), %d pairs at 0 < gap < 1 voxel.\n\n",
                t_pp, t_w, 2.0 * t_pp / double(s.particles.size()), t_near);
  }
}

// ---- the paper's scale: time per candidate at d = 37 voxels (box 21³) --------------------------------------------
void paper_scale_timing() {
  const double d_vox = 37;
  double total = 0;
  int n = 0;
  for (double gap : {0.0, 1.0, 2.0}) {
    const Pair P = rod_pair(90.0, gap, d_vox, 77 + std::uint64_t(gap), 48);
    synth::RenderParams rp;
    rp.blur_sigma_vox = 1.0;
    rp.noise_sigma = 0.1 * (rp.particle_level - rp.background_level);
    const auto grey = synth::render_slab(P.scene, rp, 0, 48);
    const double t0 = now_s();
    for (int q = 0; q < 20; ++q) merge_level(grey.view(), P.bodies, P.cand, {}, d_vox);
    total += (now_s() - t0) / 20;
    ++n;
  }
  std::printf(
      "\n### Paper scale\n\nd = 37 voxels (box 21³ = 9261 voxels): %.2f ms per candidate (single thread, "
      "under load); a 250-particle α = 10 scan with %.0f candidates (%.2f per particle as in pour-a10, true poses) → "
      "%.1f s "
      "on one core.\n",
      1e3 * total / n, 250 * g_candidates_per_particle, g_candidates_per_particle,
      total / n * 250 * g_candidates_per_particle);
}

}  // namespace

int main(int argc, char** argv) {
  int seeds = 4;
  FILE* csv = nullptr;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--quick"))
      seeds = 1;
    else if (!std::strcmp(argv[i], "--data") && i + 1 < argc)
      g_data = argv[++i];
    else if (!std::strcmp(argv[i], "--pairs-csv") && i + 1 < argc) {
      csv = std::fopen(argv[++i], "w");
      if (csv) std::fprintf(csv, "angle,gap,blur,noise,box_d,local_fraction,global_fraction,t_local_s,t_global_s\n");
    } else {
      std::fprintf(stderr, "usage: bench_contacts [--quick] [--data DATA_SYNTHETIC_DIR] [--pairs-csv FILE]\n");
      return 2;
    }
  }
  pairs_sweep(seeds, csv);
  if (csv) std::fclose(csv);
  packing("pour-a3.3");
  packing("pour-a10");
  paper_scale_timing();
  std::printf("\npeak RSS %.0f MB\n", bench::peak_rss_bytes() / 1e6);
  return 0;
}
