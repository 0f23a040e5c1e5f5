// The whole per-particle pipeline (ct::analyze) on the data-synthetic scenes, scored against their ground truth:
// every particle found, no false one, centre / orientation / bend-angle errors under issue 4's targets
// (centre median ≤ 0.2 voxel, p95 ≤ 0.5; orientation median ≤ 0.1°, p95 ≤ 0.3°; bends median ≤ 0.15°, p95 ≤ 0.4°;
// overlap ≥ 0.95 for straight particles), the tube found where there is one, spheres without arms.
#include <gtest/gtest.h>

#include <map>
#include <random>
#include <set>
#include <sstream>

#include <omp.h>

#include <filesystem>

#include "ct/geometry/segment_distance.hpp"
#include "ct/io/memory_reader.hpp"
#include "ct/io/reader.hpp"
#include "ct/pipeline.hpp"
#include "ct/pose.hpp"
#include "ct/label.hpp"
#include "ct/skeleton.hpp"
#include "ct/arms.hpp"
#include "ct/score.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/truth.hpp"
#include "testutil.hpp"

using namespace ct;
namespace fs = std::filesystem;

namespace {

fs::path scene_dir(const std::string& name) { return fs::path(CT_SOURCE_DIR) / "data-synthetic" / name; }

struct Scored {
  Analysis a;
  synth::Scene scene;
  synth::Truth truth;
  CentreMatch m;
  std::vector<double> orientation_deg, bend_err_deg;
  double min_overlap = 1;
  RunReport report;
};

Scored run(const std::string& name, AnalyzeParams p = {}) {
  Scored s;
  s.scene = synth::read_scene(scene_dir(name) / "scene.json");
  s.truth = synth::compute_truth(s.scene);
  const StarShape& shape = s.scene.shapes.at(0);
  p.segment.d_mm = shape.d_mm;
  p.segment.L_mm = shape.L_mm;
  auto reader = io::open_volume(scene_dir(name) / "volume.raw");
  s.a = analyze(*reader, p, s.report);
  std::vector<Eigen::Vector3d> truth, found;
  for (const auto& t : s.truth.particles) truth.push_back(t.centre_vox);
  for (const auto& r : s.a.particles) found.push_back(r.pose.centre_vox);
  s.m = match_centres(truth, found, 0.5 * shape.d_mm / s.scene.volume.voxel_mm);
  for (const auto& [ti, fi] : s.m.pairs) {
    const auto& t = s.truth.particles[ti];
    const auto& r = s.a.particles[fi];
    s.min_overlap = std::min(s.min_overlap, r.overlap);
    if (shape.is_sphere()) continue;
    s.orientation_deg.push_back(orientation_error_deg(r.pose.R, t.R));
    if (r.bends) {
      const auto b = bends_in_true_order(r.bends->bend_deg, hexapod_arm_map(r.pose.R, t.R));
      for (int q = 0; q < 12; ++q) s.bend_err_deg.push_back(std::abs(b[q] - t.bend_deg[q]));
    }
  }
  return s;
}

// ct::analyze of a volume held in memory.
Analysis analyze_volume(const Volume<std::uint16_t>& v, const AnalyzeParams& p, const char* name) {
  io::MemoryReader r(v.view(), name);
  RunReport rep;
  return analyze(r, p, rep);
}

void expect_all_found(const Scored& s) {
  EXPECT_EQ(s.m.missed.size(), 0u) << "missed particles";
  EXPECT_EQ(s.m.spurious.size(), 0u) << "false particles";
  EXPECT_EQ(s.a.particles.size(), s.truth.particles.size());
}

}  // namespace

TEST(Analyze, SingleStraightHexapod) {
  const Scored s = run("single");
  expect_all_found(s);
  ASSERT_EQ(s.m.pairs.size(), 1u);
  EXPECT_LE(s.m.error[0], 0.2);
  EXPECT_LE(s.orientation_deg[0], 0.1);
  EXPECT_GE(s.min_overlap, 0.95);
  ASSERT_EQ(s.bend_err_deg.size(), 12u);
  const Percentiles b = percentiles(s.bend_err_deg);
  // α = 3.3 at d = 10 voxels: each arm's cylinder fitted to the grey image (the default) meets the target
  // (measured 0.066° / p95 0.12°; the grey-point line fits gave 0.71° / 1.5°).
  EXPECT_LE(b.median, 0.15);
  EXPECT_LE(b.p95, 0.4);
  EXPECT_FALSE(s.a.segmentation.tube) << "no tube in this scene";
}

TEST(Analyze, BentHexapodsGiveTheirBendAngles) {
  const Scored s = run("bent");
  expect_all_found(s);
  ASSERT_EQ(s.bend_err_deg.size(), 36u);
  const Percentiles b = percentiles(s.bend_err_deg);
  EXPECT_LE(b.median, 0.15);
  EXPECT_LE(b.p95, 0.4);
  // The bends are real: the truth holds angles of several degrees, which a zero answer would miss.
  double max_true = 0;
  for (const auto& t : s.truth.particles)
    for (double v : t.bend_deg) max_true = std::max(max_true, std::abs(v));
  EXPECT_GT(max_true, 2.0);
}

TEST(Analyze, PouredPackingInATube) {
  const Scored s = run("pour-a3.3");
  expect_all_found(s);
  ASSERT_TRUE(s.a.segmentation.tube);
  const double r_true = s.scene.tubes.at(0).inner_radius_mm / s.scene.volume.voxel_mm;
  EXPECT_NEAR(s.a.segmentation.tube->inner_radius_vox, r_true, 0.3);
  const Percentiles c = s.m.error_stats, o = percentiles(s.orientation_deg);
  EXPECT_LE(c.median, 0.2);
  EXPECT_LE(c.p95, 0.5);
  // Orientation: the target (median 0.1°, p95 0.3°) on this α = 3.3, d = 10 voxel packing — met since the
  // second pass re-refines each pose with the neighbours in the model (measured 0.084° / 0.157°; 0.18° / 0.43° with
  // the neighbours masked).
  EXPECT_LE(o.median, 0.1);
  EXPECT_LE(o.p95, 0.3);
  EXPECT_GE(s.min_overlap, 0.95);  // the straight-particle target (measured 0.998: overlap at the local mid level)
  // Bends (the truth: straight arms): the target (median 0.15°, p95 0.4°), measured 0.094° / 0.30° / max
  // 1.4° (2026-12-15; the grey-point line fits with masked neighbours gave 6.6° / 19.5°).
  ASSERT_EQ(s.bend_err_deg.size(), 12u * 30u);
  const Percentiles bb = percentiles(s.bend_err_deg);
  std::cout << "pour-a3.3 bends: median " << bb.median << " p95 " << bb.p95 << " max " << bb.max << " deg\n";
  EXPECT_LE(bb.median, 0.15);
  EXPECT_LE(bb.p95, 0.4);
  EXPECT_LE(bb.max, 2.0);
  // Contacts at the primary (contrast) threshold, per particle pair, against the truth's gaps: touching pairs
  // found, pairs a voxel or more apart (or not near at all) not called; 0 < gap < 1 voxel is below what any
  // threshold resolves (bench/results/contacts.md) and not scored.
  ASSERT_TRUE(s.a.contacts);
  const ContactResult& cr = *s.a.contacts;
  std::map<std::int64_t, std::int64_t> to_truth;  // found id → truth id
  for (const auto& [ti, fi] : s.m.pairs) to_truth[s.a.particles[fi].id] = s.truth.particles[ti].id;
  using Key = std::pair<std::int64_t, std::int64_t>;
  std::map<Key, double> gap;  // truth pair (wall = kWallId) → smallest gap
  for (const auto& c : s.truth.pairs) {
    const Key key = c.b < 0 ? Key{c.a, c.b} : Key{std::min(c.a, c.b), std::max(c.a, c.b)};
    gap[key] = gap.count(key) ? std::min(gap[key], c.gap_vox) : c.gap_vox;
  }
  std::set<Key> called;
  for (const Contact& k : cr.contacts) {
    if (!k.holds(cr.thresholds[cr.primary])) continue;
    const std::int64_t a = to_truth.at(k.id_a);
    if (k.id_b == kContactWall) {
      called.insert(Key{a, synth::kWallId});
    } else {
      const std::int64_t b = to_truth.at(k.id_b);
      called.insert(Key{std::min(a, b), std::max(a, b)});
    }
  }
  int touching = 0, found = 0, false_far = 0, wall_touching = 0, wall_found = 0;
  for (const auto& [key, g] : gap) {
    if (g > 0 || key.second == synth::kFloorId) continue;  // no floor contacts measured
    const bool wall = key.second == synth::kWallId;
    (wall ? wall_touching : touching) += 1;
    (wall ? wall_found : found) += called.count(key) > 0;
  }
  for (const auto& key : called) false_far += !gap.count(key) || gap.at(key) >= 1.0;
  // Per called contact (arm pair or wall), the truth's contact of the same pair nearest its point: none at a true gap
  // of 0.35 voxel or more — the box test alone calls three such here (particles 0.40, wall 0.44 and 0.60 voxel),
  // the fitted poses' gap (≤ 0.3 voxel) does not.
  int called_subvoxel = 0;
  for (const Contact& k : cr.contacts) {
    if (!k.holds(cr.thresholds[cr.primary])) continue;
    const bool wall = k.id_b == kContactWall;
    const std::int64_t a = to_truth.at(k.id_a), b = wall ? synth::kWallId : to_truth.at(k.id_b);
    double g = 1e9, best = 1e9;
    for (const auto& t : s.truth.pairs) {
      const bool same = wall ? t.a == a && t.b == synth::kWallId
                             : t.b >= 0 && std::min(t.a, t.b) == std::min(a, b) && std::max(t.a, t.b) == std::max(a, b);
      if (same && (t.point_vox - k.point_vox).norm() < best) best = (t.point_vox - k.point_vox).norm(), g = t.gap_vox;
    }
    called_subvoxel += g >= 0.35;
  }
  EXPECT_EQ(called_subvoxel, 0);
  std::cout << "pour-a3.3 contacts: " << found << " of " << touching << " touching pairs, " << wall_found << " of "
            << wall_touching << " wall contacts, " << false_far << " called at gap >= 1 voxel, of " << called.size()
            << " called\n";
  // particles.csv's contacts / wall_contacts: each particle's rows of the primary contacts.
  {
    std::map<std::int64_t, int> zz, zw;
    for (const Contact& k : cr.contacts) {
      if (!k.holds(cr.thresholds[cr.primary])) continue;
      if (k.id_b == kContactWall) {
        ++zw[k.id_a];
      } else {
        ++zz[k.id_a];
        ++zz[k.id_b];
      }
    }
    std::istringstream csv(particles_csv(s.a));
    std::string line;
    std::getline(csv, line);
    ASSERT_NE(line.find(",contacts,wall_contacts,floor_contacts"), std::string::npos);
    // one column per name: a reader that keys columns by name (csv.DictReader, pandas) must see the centre's z
    auto split = [](const std::string& l) {
      std::vector<std::string> out;
      std::istringstream h(l);
      for (std::string col; std::getline(h, col, ',');) out.push_back(col);
      if (!l.empty() && l.back() == ',') out.emplace_back();
      return out;
    };
    std::map<std::string, std::size_t> column;
    for (const std::string& col : split(line)) EXPECT_TRUE(column.emplace(col, column.size()).second) << "column " << col << " twice";
    int rows = 0, total = 0;
    while (std::getline(csv, line)) {
      const std::vector<std::string> f = split(line);
      ASSERT_EQ(f.size(), column.size()) << line;
      const std::int64_t id = std::stoll(f[0]);
      EXPECT_EQ(std::stoi(f[column.at("contacts")]), zz[id]) << "particle " << id;
      EXPECT_EQ(std::stoi(f[column.at("wall_contacts")]), zw[id]) << "particle " << id;
      EXPECT_EQ(std::stoi(f[column.at("floor_contacts")]), 0) << "particle " << id;  // no floor found in this scan
      // the fit's σ: a hexapod's centre and orientation measured, no radius
      EXPECT_GT(std::stod(f[column.at("centre_sd_vox")]), 0.0);
      EXPECT_LT(std::stod(f[column.at("centre_sd_vox")]), 0.05);
      EXPECT_GT(std::stod(f[column.at("orientation_sd_deg")]), 0.0);
      EXPECT_TRUE(f[column.at("radius_sd_vox")].empty());
      total += zz[id];
      ++rows;
    }
    EXPECT_EQ(rows, 30);
    EXPECT_GT(total, 2 * 40);  // a packing: every particle touches a few others
  }
  // The scan's analyses (issue 5) against a recount here: Z = distinct touching particles, C = the top 14 % by θ sum.
  {
    ASSERT_TRUE(s.a.analyses);
    const ScanAnalyses& an = *s.a.analyses;
    std::map<std::int64_t, std::set<std::int64_t>> nb;
    for (const Contact& k : cr.contacts)
      if (k.holds(cr.thresholds[cr.primary]) && k.id_b != kContactWall) {
        nb[k.id_a].insert(k.id_b);
        nb[k.id_b].insert(k.id_a);
      }
    ASSERT_EQ(an.z.size(), 30u);
    double zsum = 0;
    for (std::size_t i = 0; i < 30; ++i) {
      EXPECT_EQ(an.z[i], int(nb[s.a.particles[i].id].size())) << "particle " << i;
      zsum += an.z[i];
    }
    ASSERT_EQ(an.clusters.size(), 3u);
    const ClusterAtCut& c14 = an.clusters[0];
    EXPECT_EQ(c14.q_percent, 14.0);
    EXPECT_EQ(c14.stats.n_cluster, 4u);  // floor(0.14 · 30 + ½)
    EXPECT_EQ(c14.stats.n_other, 26u);
    EXPECT_NEAR(c14.stats.mean_z, zsum / 30, 1e-12);
    double min_c = 1e9, max_o = -1e9;
    for (std::size_t i = 0; i < 30; ++i) {
      const double th = s.a.particles[i].bends->theta_sum_deg;
      if (c14.member[i] == Member::cluster)
        min_c = std::min(min_c, th);
      else
        max_o = std::max(max_o, th);
    }
    EXPECT_GE(min_c, max_o);
    ASSERT_TRUE(c14.shape);
    EXPECT_EQ(c14.shape->n, 4u);
    ASSERT_TRUE(an.fabric);
    EXPECT_NEAR(an.fabric->tensor.trace(), 1.0, 1e-12);
    std::size_t binned = 0;
    for (const ProfileBin& b : an.profile) binned += b.count;
    EXPECT_GE(binned, 30u);  // overlapping windows (step L/4, width L/2): each particle in about two
  }
  ASSERT_GT(touching, 10);
  EXPECT_GE(found, 0.95 * touching);
  EXPECT_GE(wall_found, 0.9 * wall_touching);
  EXPECT_LE(false_far, 0.05 * double(called.size()));
  std::cout << "pour-a3.3: centre median " << c.median << " p95 " << c.p95 << " max " << c.max
            << " vox; orientation median " << o.median << " p95 " << o.p95 << " deg; min overlap " << s.min_overlap
            << "\n"
            << s.report.table();
}

TEST(Analyze, SpheresHaveCentreAndRadiusOnly) {
  AnalyzeParams p;
  p.skeletons = true;  // asked for, but a sphere has no skeleton
  const Scored s = run("spheres", p);
  expect_all_found(s);
  const Percentiles c = s.m.error_stats;
  EXPECT_LE(c.median, 0.2);
  EXPECT_LE(c.p95, 0.5);
  // the refit with the neighbours and the container in the model (AnalyzeParams::sphere_passes): 24 touching spheres
  // of d = 19 voxels at CNR 10, centre median 0.092 voxel with the neighbours masked, 0.019 with them modelled
  EXPECT_LE(c.median, 0.04);
  EXPECT_LE(c.p95, 0.06);
  {
    AnalyzeParams q = p;
    q.sphere_passes = 0;
    EXPECT_GT(run("spheres", q).m.error_stats.median, 0.06);
  }
  const double r_true = 0.5 * s.scene.shapes.at(0).d_mm / s.scene.volume.voxel_mm;
  for (const auto& r : s.a.particles) {
    EXPECT_NEAR(r.radius_vox, r_true, 0.2);
    EXPECT_FALSE(r.bends);
    EXPECT_TRUE(r.skeleton_vox.empty());
  }
  // Nothing arm-related ran.
  bool skeleton_skipped = false, bends_skipped = false;
  for (const auto& st : s.report.stages()) {
    skeleton_skipped |= st.name == "skeleton" && !st.ran && st.note.find("spheres") != std::string::npos;
    bends_skipped |= st.name == "bends" && !st.ran;
  }
  EXPECT_TRUE(skeleton_skipped);
  EXPECT_TRUE(bends_skipped);
  EXPECT_FALSE(s.a.analyses);  // no bend angles to rank
  bool analyses_skipped = false, rerun = false;
  for (const auto& st : s.report.stages()) {
    analyses_skipped |= st.name == "analyses" && !st.ran;
    rerun |= st.name == "polydisperse spheres" && st.ran;
  }
  EXPECT_TRUE(analyses_skipped);
  EXPECT_FALSE(rerun);  // equal spheres: no second analysis at the polydisperse erosion
}

namespace {

bool stage_ran(const RunReport& r, const std::string& name) {
  for (const auto& st : r.stages())
    if (st.name == name) return st.ran;
  ADD_FAILURE() << "no stage " << name;
  return false;
}

}  // namespace

// With skeletons asked for, each hexapod's skeleton is skeletonize() of its own eroded core (a split piece's own
// core, the whole component's otherwise), in volume coordinates; the arm lines through the skeleton are the same
// whether the skeletons are kept or not; without them nothing is kept and the skeleton stage is skipped.
TEST(Analyze, SkeletonsAreTheLeeSkeletonsOfTheOwnCores) {
  AnalyzeParams p;
  p.skeletons = true;
  p.skeleton.preserve_thin = true;  // as ct analyze
  const Scored s = run("pairs", p);
  expect_all_found(s);
  EXPECT_TRUE(stage_ran(s.report, "skeleton"));
  EXPECT_TRUE(stage_ran(s.report, "pose+skeleton+bends"));  // computed in the per-particle stage
  const Segmentation& seg = s.a.segmentation;
  int pieces = 0;
  for (const ParticleResult& r : s.a.particles) {
    const Candidate& c = s.a.candidates.candidates[std::size_t(r.id)];
    ASSERT_EQ(c.label, r.candidate.label);
    Mask core(Shape{c.box_hi.z - c.box_lo.z, c.box_hi.y - c.box_lo.y, c.box_hi.x - c.box_lo.x}, seg.input.spacing,
              c.box_lo);
    if (c.mask) {
      core = Mask::copy_of(c.mask->view());
      ++pieces;
    } else {
      paint_component(seg.components, c.label, core.view(), c.box_lo);
    }
    const std::vector<Eigen::Vector3d> expected = mask_points_vox(skeletonize(core.view(), p.skeleton).view());
    ASSERT_FALSE(expected.empty()) << r.id;
    EXPECT_EQ(r.skeleton_vox, expected) << "particle " << r.id;
  }
  EXPECT_GE(pieces, 2);  // pairs holds a split component: the pieces' own cores are used
  // the arm points through the skeleton: the same bends with the skeletons kept or not
  p.arm_points = ArmPoints::skeleton;
  const Scored kept = run("pairs", p);
  p.skeletons = false;
  const Scored fitted = run("pairs", p);
  EXPECT_TRUE(stage_ran(fitted.report, "skeleton"));
  ASSERT_EQ(kept.a.particles.size(), fitted.a.particles.size());
  for (std::size_t i = 0; i < kept.a.particles.size(); ++i) {
    EXPECT_EQ(kept.a.particles[i].skeleton_vox, s.a.particles[i].skeleton_vox);
    EXPECT_TRUE(fitted.a.particles[i].skeleton_vox.empty());
    ASSERT_TRUE(kept.a.particles[i].bends && fitted.a.particles[i].bends);
    EXPECT_EQ(kept.a.particles[i].bends->bend_deg, fitted.a.particles[i].bends->bend_deg);
  }
  EXPECT_EQ(particles_csv(kept.a), particles_csv(fitted.a));
  // nothing asked for: nothing kept, the stage skipped
  const Scored none = run("pairs");
  EXPECT_FALSE(stage_ran(none.report, "skeleton"));
  for (const ParticleResult& r : none.a.particles) EXPECT_TRUE(r.skeleton_vox.empty());
  EXPECT_EQ(skeletons_csv(none.a), "id,x,y,z\n");
}

TEST(Analyze, SameForOneAndTwoThreads) {
  AnalyzeParams p;
  p.skeletons = true;
  omp_set_num_threads(1);
  const Scored one = run("pour-a3.3", p);
  omp_set_num_threads(2);
  const Scored two = run("pour-a3.3", p);
  EXPECT_EQ(particles_csv(one.a), particles_csv(two.a));
  EXPECT_EQ(skeletons_csv(one.a), skeletons_csv(two.a));
  EXPECT_GT(skeletons_csv(one.a).size(), 30u * 20);  // thirty skeletons
  ASSERT_TRUE(one.a.analyses && two.a.analyses);
  EXPECT_EQ(clusters_csv(scan_particles(one.a), *one.a.analyses), clusters_csv(scan_particles(two.a), *two.a.analyses));
  EXPECT_EQ(profile_csv(*one.a.analyses), profile_csv(*two.a.analyses));
  ASSERT_TRUE(one.a.edge_width && two.a.edge_width && one.a.edge_width->measured());
  EXPECT_EQ(one.a.edge_width->edge_sigma_vox, two.a.edge_width->edge_sigma_vox);  // bit for bit
  EXPECT_EQ(one.a.edge_width->samples, two.a.edge_width->samples);
  // spheres: the refit's Jacobi sweeps (each sphere from the sweep before's neighbours)
  AnalyzeParams q;
  omp_set_num_threads(1);
  const Scored s1 = run("spheres", q);
  omp_set_num_threads(2);
  const Scored s2 = run("spheres", q);
  EXPECT_EQ(particles_csv(s1.a), particles_csv(s2.a));
  ASSERT_TRUE(s1.a.edge_width && s2.a.edge_width && s1.a.edge_width->measured());
  EXPECT_EQ(s1.a.edge_width->edge_sigma_vox, s2.a.edge_width->edge_sigma_vox);
  ASSERT_TRUE(s1.a.contacts && s2.a.contacts);
  EXPECT_EQ(s1.a.contacts->contacts.size(), s2.a.contacts->contacts.size());
}

// The scan read once into memory (a budget that holds it) and streamed from the file (the default, or a budget one
// byte short of scan + working set) give the same particles and contacts bit for bit; the report says which ran,
// and the budget's edges (0 and one byte short: stream; exactly scan + working set: held) hold.
TEST(Analyze, HeldInMemoryOrStreamedTheSame) {
  const auto read_stage = [](const RunReport& r) {
    for (const StageRecord& s : r.stages())
      if (s.name == "read into memory") return s;
    ADD_FAILURE() << "no 'read into memory' record";
    return StageRecord{};
  };
  auto reader = io::open_volume(scene_dir("pour-a3.3") / "volume.raw");
  const std::uint64_t need = io::checked_volume_bytes(reader->info().shape, reader->info().dtype, "pour-a3.3") +
                             streamed_working_set_bytes(reader->info());
  AnalyzeParams hp;
  hp.segment.memory_limit_bytes = std::uint64_t{16} << 30;
  const Scored held = run("pour-a3.3", hp);
  const StageRecord h = read_stage(held.report);
  EXPECT_TRUE(h.ran) << h.note;
  EXPECT_NE(h.note.find("read once"), std::string::npos) << h.note;
  EXPECT_NE(h.note.find("memory limit 16.0 GiB (17179869184 B)"), std::string::npos) << h.note;

  const Scored streamed = run("pour-a3.3");  // the default
  const StageRecord s = read_stage(streamed.report);
  EXPECT_FALSE(s.ran) << s.note;
  EXPECT_NE(s.note.find("no memory limit given"), std::string::npos) << s.note;
  EXPECT_EQ(particles_csv(held.a), particles_csv(streamed.a));
  ASSERT_TRUE(held.a.contacts && streamed.a.contacts);
  ASSERT_EQ(held.a.contacts->contacts.size(), streamed.a.contacts->contacts.size());
  EXPECT_GT(held.a.contacts->contacts.size(), 20u);
  const ContactResult &ch = *held.a.contacts, &cs = *streamed.a.contacts;
  EXPECT_EQ(contacts_csv(ch.contacts, ch.thresholds, ch.primary, true),
            contacts_csv(cs.contacts, cs.thresholds, cs.primary, true));  // every candidate, grey-level verdicts too
  // the edges, on the segmentation alone (analyze's segmentation parameters)
  SegmentParams q = AnalyzeParams{}.segment;
  q.d_mm = held.scene.shapes.at(0).d_mm;
  q.L_mm = held.scene.shapes.at(0).L_mm;
  for (const std::uint64_t limit : {std::uint64_t{0}, need - 1, need}) {
    q.memory_limit_bytes = limit;
    RunReport r;
    const Segmentation seg = segment(*reader, q, r);
    const StageRecord st = read_stage(r);
    EXPECT_EQ(st.ran, limit == need) << limit;
    if (limit != need) EXPECT_NE(st.note.find("exceed the memory limit"), std::string::npos) << st.note;
    EXPECT_EQ(seg.components.n_components, held.a.segmentation.components.n_components);
  }
}

// A sphere the segmentation loses (missed_spheres.hpp): a ±25 % packing's smallest sphere (d = 0.7 of the nominal)
// between two of the largest, blurred by σ 1.5 and binarized at Otsu, leaves no core of its own at the nominal
// erosion d/3, so the first pass fits only the large ones; the grey they leave unexplained gives it back, at its
// place and size. Rendered by ct synth (the fits' own model), CNR 10.
TEST(Analyze, ASphereTheSegmentationLostIsFoundInTheResidual) {
  synth::Scene scene;
  scene.volume.voxel_mm = 0.3;
  scene.volume.shape = {36, 40, 64};
  const double d_mm = 3.3;  // nominal: 11 voxels
  scene.shapes = {StarShape::sphere(1.25 * d_mm), StarShape::sphere(0.7 * d_mm)};
  const double r_big = 0.5 * 1.25 * d_mm / 0.3, r_small = 0.5 * 0.7 * d_mm / 0.3;
  const Eigen::Vector3d a(17.3, 20.2, 18.1), c = a + Eigen::Vector3d(r_big + r_small, 0.4, -0.3).normalized() * (r_big + r_small);
  const Eigen::Vector3d b = c + Eigen::Vector3d(r_big + r_small, -0.3, 0.2).normalized() * (r_big + r_small);
  for (const auto& [centre, shape] : {std::pair{a, 0}, std::pair{c, 1}, std::pair{b, 0}}) {
    synth::SceneParticle q;
    q.id = std::int64_t(scene.particles.size());
    q.shape = shape;
    q.centre_mm = scene.volume.to_mm(centre);
    scene.particles.push_back(q);
  }
  synth::RenderParams rp;
  rp.blur_sigma_vox = 1.5;
  rp.noise_sigma = 2000;
  rp.seed = 5;
  const Volume<std::uint16_t> v = synth::render_slab(scene, rp, 0, scene.volume.shape.nz);
  AnalyzeParams p;
  p.segment.d_mm = d_mm;
  p.segment.L_mm = d_mm;
  p.contacts = false;
  auto run = [&](bool missed) {
    AnalyzeParams q = p;
    q.missed_spheres = missed;
    return analyze_volume(v, q, "three spheres");
  };
  auto fitted = [](const Analysis& x) {
    std::vector<const ParticleResult*> out;
    for (const auto& r : x.particles)
      if (!r.failed()) out.push_back(&r);
    return out;
  };
  const Analysis without = run(false), with = run(true);
  // without: the two large ones only
  ASSERT_EQ(fitted(without).size(), 2u);
  for (const auto* r : fitted(without)) EXPECT_GT((r->pose.centre_vox - c).norm(), r_small + r_big - 1.0);
  // with: all three, the small one flagged residual_seed, at its place and size
  const auto f = fitted(with);
  ASSERT_EQ(f.size(), 3u);
  const ParticleResult* small = nullptr;
  for (const auto* r : f)
    if (r->flags.find("residual_seed") != std::string::npos) small = r;
  ASSERT_NE(small, nullptr);
  EXPECT_LT((small->pose.centre_vox - c).norm(), 0.3) << small->pose.centre_vox.transpose();
  EXPECT_NEAR(small->radius_vox, r_small, 0.3);
  for (const auto* r : f)
    if (r != small) EXPECT_TRUE(r->flags.find("residual_seed") == std::string::npos);
}

// Noise holes in a sharp scan's thin arms: at a CNR above the denoising line (3.5) but a PSF σ of 0.5 voxel, every
// voxel keeps the noise's full σ, the erosion turns each hole into a gap in the core and much of the core falls
// apart into specks (AnalyzeParams::fragmented_core_fraction). The analysis runs again on the smoothed scan's
// segmentation and keeps that: more particles found, at the accuracy of the raw grey's fits. The scene: pour-a3.3
// (30 hexapods in a tube) rendered sharp and noisy.
TEST(Analyze, CoresBrokenByNoiseAreSegmentedAgainOnTheSmoothedScan) {
  const synth::Scene scene = synth::read_scene(scene_dir("pour-a3.3") / "scene.json");
  synth::RenderParams rp;
  rp.blur_sigma_vox = 0.5;
  rp.noise_sigma = 4000;  // contrast 20 000: CNR 5
  rp.seed = 11;
  const Volume<std::uint16_t> v = synth::render_slab(scene, rp, 0, scene.volume.shape.nz);
  AnalyzeParams p;
  p.segment.d_mm = scene.shapes.at(0).d_mm;
  p.segment.L_mm = scene.shapes.at(0).L_mm;
  p.contacts = false;
  auto run = [&](double fraction) {
    AnalyzeParams q = p;
    q.fragmented_core_fraction = fraction;
    return analyze_volume(v, q, "pour-a3.3, sharp and noisy");
  };
  const synth::Truth truth = synth::compute_truth(scene);
  std::vector<Eigen::Vector3d> centres;
  for (const auto& t : truth.particles) centres.push_back(t.centre_vox);
  auto matched = [&](const Analysis& a) {  // the fitted particles' centres against the true ones
    std::vector<Eigen::Vector3d> found;
    for (const auto& r : a.particles) found.push_back(r.failed() ? Eigen::Vector3d::Constant(-1e6) : r.pose.centre_vox);
    return match_centres(centres, found, 5.0);
  };
  const Analysis without = run(0.0), with = run(AnalyzeParams{}.fragmented_core_fraction);
  EXPECT_FALSE(without.segmentation.denoised) << "measured CNR " << without.segmentation.noise.cnr;
  EXPECT_GT(speck_fraction(without.segmentation), 0.05)
      << without.segmentation.specks_removed << " specks, " << without.segmentation.components.n_components
      << " components, " << without.segmentation.core_voxels << " core voxels";
  const CentreMatch m0 = matched(without), m = matched(with);
  // measured: the raw segmentation fits none of the 30; the smoothed one all, centre median 0.049 voxel, orientation
  // 0.18° (the fits on the raw grey at a CNR of 5)
  EXPECT_LT(m0.pairs.size(), 15u);
  EXPECT_TRUE(with.fragmented_rerun);
  EXPECT_FALSE(with.fragmented_rerun_rejected);
  EXPECT_TRUE(with.segmentation.denoised);
  ASSERT_EQ(m.pairs.size(), 30u);
  EXPECT_TRUE(m.spurious.empty());
  std::vector<double> ce, oe;
  for (const auto& [ti, fi] : m.pairs) {
    const auto& r = with.particles[fi];
    ce.push_back((r.pose.centre_vox - truth.particles[ti].centre_vox).norm());
    oe.push_back(orientation_error_deg(r.pose.R, truth.particles[ti].R));
  }
  EXPECT_LT(percentiles(ce).median, 0.1);
  EXPECT_LT(percentiles(oe).median, 0.3);
}

// Two interlocked α = 10 hexapods at d = 8 voxels (closest arms 8.5 voxels apart axis to axis, half a voxel of gap):
// the split of their one component finds no two markers (the junctions' few core voxels never form a level set of
// their own before the arms join), so one fit lands between them and fails. With reseed_multi_pieces the failed
// piece is fitted again from its junction seeds: both particles found.
TEST(Analyze, InterlockedLongHexapodsTheSplitMissesAreFittedFromJunctionSeeds) {
  std::mt19937_64 rng(1);
  for (int t = 0; t < 558; ++t) test::random_rotation(rng), test::random_rotation(rng);  // the pair drawn 559th
  const Eigen::Matrix3d R1 = test::random_rotation(rng), R2 = test::random_rotation(rng);
  const StarShape s = StarShape::hexapod(2.4, 24.0);  // voxel 0.3 mm: d = 8, L = 80 voxels
  const Eigen::Vector3d c1(50.3, 50.6, 50.2), c2 = c1 + Eigen::Vector3d(4.3, -13.9, 23.2);
  double gap = 1e9;
  const double h = s.arm_half_length_mm() / 0.3;
  for (const auto& a : s.arms)
    for (const auto& b : s.arms)
      gap = std::min(gap, closest_points_segments(c1, c1 + h * (R1 * a), c2, c2 + h * (R2 * b)).distance - 8.0);
  ASSERT_GT(gap, 0.3) << "the two particles do not overlap";
  ASSERT_LT(gap, 1.0) << "and interlock closely";
  synth::Scene scene;
  scene.volume.voxel_mm = 0.3;
  scene.volume.shape = {150, 120, 110};
  scene.shapes = {s};
  for (int q = 0; q < 2; ++q) {
    synth::SceneParticle p;
    p.id = q;
    p.centre_mm = scene.volume.to_mm(q ? c2 : c1);
    p.R = q ? R2 : R1;
    scene.particles.push_back(p);
  }
  synth::RenderParams rp;
  rp.blur_sigma_vox = 1.0;
  rp.noise_sigma = 2000;  // 10 % of the contrast
  rp.seed = 3;
  const Volume<std::uint16_t> v = synth::render_slab(scene, rp, 0, scene.volume.shape.nz);
  auto run = [&](bool reseed) {
    AnalyzeParams p;
    p.segment.d_mm = 2.4;
    p.segment.L_mm = 24.0;
    p.contacts = false;
    p.reseed_multi_pieces = reseed;
    return analyze_volume(v, p, "two interlocked hexapods");
  };
  const Analysis without = run(false), with = run(true);
  ASSERT_EQ(without.segmentation.components.n_components, 1);
  ASSERT_EQ(without.particles.size(), 1u);
  EXPECT_TRUE(without.particles[0].failed()) << "the split fails and one fit lands between them";
  ASSERT_EQ(with.particles.size(), 2u);
  const Eigen::Vector3d c[2] = {c1, c2};
  const Eigen::Matrix3d R[2] = {R1, R2};
  for (const ParticleResult& r : with.particles) {
    EXPECT_FALSE(r.failed()) << r.flags;
    EXPECT_NE(r.flags.find("junction_seed"), std::string::npos) << r.flags;
    const int q = (r.pose.centre_vox - c[0]).norm() < (r.pose.centre_vox - c[1]).norm() ? 0 : 1;
    EXPECT_LT((r.pose.centre_vox - c[q]).norm(), 0.2) << q;
    EXPECT_LT(orientation_error_deg(r.pose.R, R[q]), 0.2) << q;
  }
  EXPECT_GT((with.particles[0].pose.centre_vox - with.particles[1].pose.centre_vox).norm(), 20.0) << "one each";
}

// Hexapods of four sizes (0.76, 0.8, 1.0, 1.2 × d = 10 voxels, α = 3.3 kept; 10 % noise): three touching pairs — two
// large, two small, a nominal and the smallest (the small ones fail the nominal template: overlap 0.77–0.78). With
// AnalyzeParams::particle_size auto the fitted sizes spread, so each particle's own size is used: every d within 0.05
// voxel, L within 0.15, every touching pair called with a model gap within 0.1 voxel of 0. At the nominal size the
// large pair's model gap is 2 voxels (its arms 1 voxel thicker each): missed.
TEST(Analyze, PolydisperseHexapodsTakeTheirOwnSizes) {
  std::mt19937_64 rng(5);
  const double vox = 0.1, d = 1.0, alpha = 3.3;
  const double scale[6] = {1.2, 1.2, 0.8, 0.8, 1.0, 0.76};
  synth::Scene scene;
  scene.volume.voxel_mm = vox;
  scene.volume.shape = {120, 100, 170};
  for (double k : {1.0, 1.2, 0.8, 0.76}) scene.shapes.push_back(StarShape::hexapod(k * d, k * alpha * d));
  auto shape_index = [](double k) { return k == 1.0 ? 0 : k == 1.2 ? 1 : k == 0.8 ? 2 : 3; };
  std::vector<Eigen::Vector3d> c(6);
  std::vector<Eigen::Matrix3d> R(6);
  for (auto& q : R) q = test::random_rotation(rng);
  // the surface gap (voxels) between particles i and j at their centres and rotations
  auto gap = [&](int i, int j) {
    double g = 1e9;
    const StarShape &si = scene.shapes[shape_index(scale[i])], &sj = scene.shapes[shape_index(scale[j])];
    for (const auto& a : si.arms)
      for (const auto& b : sj.arms)
        g = std::min(g, closest_points_segments(c[i], c[i] + si.arm_half_length_mm() / vox * (R[i] * a), c[j],
                                                c[j] + sj.arm_half_length_mm() / vox * (R[j] * b)).distance -
                            (si.radius_mm() + sj.radius_mm()) / vox);
    return g;
  };
  // each pair: the second particle brought along x towards the first until they touch (bisection to 10⁻⁶ voxel)
  auto touch = [&](int i, int j) {
    double far = 60, near = 60;
    c[j] = c[i] + Eigen::Vector3d(far, 0, 0);
    while (gap(i, j) > 0 && near > 0) near -= 0.5, c[j] = c[i] + Eigen::Vector3d(near, 0, 0);
    ASSERT_GT(near, 0.0);
    far = near + 0.5;
    for (int it = 0; it < 60; ++it) {
      const double mid = 0.5 * (near + far);
      c[j] = c[i] + Eigen::Vector3d(mid, 0, 0);
      (gap(i, j) > 0 ? far : near) = mid;
    }
    c[j] = c[i] + Eigen::Vector3d(far, 0, 0);
  };
  c[0] = {30.3, 30.6, 30.2};
  touch(0, 1);
  c[2] = {30.4, 30.3, 88.7};
  touch(2, 3);
  c[4] = {112.2, 50.4, 60.1};
  touch(4, 5);
  ASSERT_NEAR(gap(0, 1), 0.0, 1e-4);
  ASSERT_NEAR(gap(2, 3), 0.0, 1e-4);
  for (int i = 0; i < 6; ++i)
    for (int j = i + 1; j < 6; ++j)
      if (!((i == 0 && j == 1) || (i == 2 && j == 3) || (i == 4 && j == 5))) ASSERT_GT(gap(i, j), 3.0) << i << " " << j;
  for (int i = 0; i < 6; ++i) {
    synth::SceneParticle p;
    p.id = i;
    p.shape = shape_index(scale[i]);
    p.centre_mm = scene.volume.to_mm(c[i]);
    p.R = R[i];
    scene.particles.push_back(p);
  }
  synth::RenderParams rp;
  rp.blur_sigma_vox = 1.0;
  rp.noise_sigma = 2000;  // 10 % of the contrast
  rp.seed = 8;
  const Volume<std::uint16_t> v = synth::render_slab(scene, rp, 0, scene.volume.shape.nz);
  auto run = [&](ParticleSize size) {
    AnalyzeParams p;
    p.segment.d_mm = d;
    p.segment.L_mm = alpha * d;
    p.particle_size = size;
    p.analyses = false;
    return analyze_volume(v, p, "hexapods of three sizes");
  };
  // the found particle nearest each true one, and whether the pair (i, j) is called
  auto nearest = [&](const Analysis& a, int i) {
    std::size_t best = 0;
    for (std::size_t q = 1; q < a.particles.size(); ++q)
      if ((a.particles[q].pose.centre_vox - c[i]).norm() < (a.particles[best].pose.centre_vox - c[i]).norm()) best = q;
    return best;
  };
  auto called = [&](const Analysis& a, int i, int j, double* gap_vox) -> bool {
    const auto fi = a.particles[nearest(a, i)].id, fj = a.particles[nearest(a, j)].id;
    for (const Contact* k : a.contacts->holding())
      if ((k->id_a == fi && k->id_b == fj) || (k->id_a == fj && k->id_b == fi)) return *gap_vox = k->gap_vox, true;
    return false;
  };
  const Analysis own = run(ParticleSize::automatic), nominal = run(ParticleSize::nominal);
  for (const ParticleResult& r : own.particles)
    std::printf("particle %d: d %.3f L %.3f voxel, overlap %.3f, %s\n", r.id, r.size.d_mm / vox, r.size.L_mm / vox,
                r.overlap, r.flags.c_str());
  ASSERT_EQ(own.particles.size(), 6u);
  EXPECT_TRUE(own.own_sizes);
  for (int i = 0; i < 6; ++i) {
    const ParticleResult& r = own.particles[nearest(own, i)];
    EXPECT_LT((r.pose.centre_vox - c[i]).norm(), 0.2) << i;
    EXPECT_LT(orientation_error_deg(r.pose.R, R[i]), 0.2) << i;
    ASSERT_TRUE(r.own_size) << i << " " << r.flags;
    EXPECT_NEAR(r.size.d_mm / vox, scale[i] * d / vox, 0.05) << i;
    EXPECT_NEAR(r.size.L_mm / vox, scale[i] * alpha * d / vox, 0.15) << i;
    EXPECT_NE(r.flags.find("own_size"), std::string::npos) << r.flags;
  }
  double g = 0;
  EXPECT_TRUE(called(own, 0, 1, &g)) << "the large pair";
  EXPECT_NEAR(g, 0.0, 0.1);
  EXPECT_TRUE(called(own, 2, 3, &g)) << "the small pair";
  EXPECT_NEAR(g, 0.0, 0.1);
  EXPECT_TRUE(called(own, 4, 5, &g)) << "the nominal one and the smallest";
  EXPECT_NEAR(g, 0.0, 0.1);
  EXPECT_FALSE(nominal.own_sizes);
  EXPECT_FALSE(called(nominal, 0, 1, &g)) << "at the nominal size the large pair's model gap is " << g;
}
