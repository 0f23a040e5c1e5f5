// Particle candidates against the scene truth: isolated particles (data-synthetic single, bent, pairs; a random
// packing) are never flagged and their core centroids are the true centres; particles cut by the volume faces are
// flagged truncated_border; particles cut by the tube mask truncated_tube (decided from the true geometry); two
// hexapods whose overlapping parallel arms survive the standard erosion (d/3) are flagged and split into two
// pieces at the true centres; the pieces partition the component.
#include <gtest/gtest.h>
#include <omp.h>

#include <array>
#include <cmath>
#include <map>
#include <numbers>
#include <random>

#include "ct/candidates.hpp"
#include "ct/distance.hpp"
#include "ct/io/memory_reader.hpp"
#include "ct/io/reader.hpp"
#include "ct/label.hpp"
#include "ct/pipeline.hpp"
#include "ct/missed_spheres.hpp"
#include "ct/synth/random_scene.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/scene.hpp"
#include "ct/threshold.hpp"
#include "ct/tube.hpp"
#include "testutil.hpp"

using namespace ct;
using namespace ct::synth;
using Eigen::Vector3d;

namespace {

std::filesystem::path synthetic(const std::string& name) {
  return std::filesystem::path(CT_SOURCE_DIR) / "data-synthetic" / name;
}

RenderParams noisy() {
  RenderParams r;
  r.blur_sigma_vox = 1.0;
  r.noise_sigma = 2000.0;  // 10 % of the particle contrast
  r.seed = 9;
  return r;
}

SegmentParams params_of(const Scene& s) {
  SegmentParams p;
  p.d_mm = s.shapes.at(0).d_mm;
  p.L_mm = s.shapes.at(0).is_sphere() ? p.d_mm : s.shapes.at(0).L_mm;
  return p;
}

struct Segmented {
  Segmentation seg;
  CandidateParams cp;
};
Segmented segment_volume(const Volume<std::uint16_t>& v, const Scene& s) {
  io::MemoryReader r(v.view(), "test");
  RunReport rep;
  Segmented out{segment(r, params_of(s), rep), {}};
  out.cp = candidate_params(params_of(s), out.seg);
  return out;
}

// The nearest true centre (voxels) and its distance.
std::pair<std::size_t, double> nearest(const Scene& s, const Vector3d& c) {
  std::size_t best = 0;
  double d = INFINITY;
  for (std::size_t i = 0; i < s.particles.size(); ++i) {
    const double e = (s.volume.to_vox(s.particles[i].centre_mm) - c).norm();
    if (e < d) d = e, best = i;
  }
  return {best, d};
}

// Every particle found once, none flagged except the pieces of split components (`pieces` of them: merged touching
// pairs), centroid within tol of its centre.
void expect_clean(const Scene& s, const CandidateSet& cs, double tol, const std::string& what, int pieces = 0) {
  const std::vector<Candidate>& cands = cs.candidates;
  ASSERT_EQ(cands.size(), s.particles.size()) << what;
  std::vector<int> hit(s.particles.size(), 0);
  double worst = 0;
  int split = 0;
  for (const Candidate& c : cands) {
    if (c.flags & candidate_flag::split_piece) {
      ++split;
      EXPECT_EQ(c.flags & ~(candidate_flag::split_piece | candidate_flag::multi), 0u) << what;
    } else {
      EXPECT_EQ(c.flags, 0u) << what << " label " << c.label << ": " << candidate_flags_string(c.flags) << " ratio "
                             << c.core_ratio << " arms " << c.arm_directions;
    }
    const auto [i, d] = nearest(s, c.centroid_vox);
    ++hit[i];
    worst = std::max(worst, d);
    EXPECT_LT(d, tol) << what << " label " << c.label;
    if (c.arm_directions >= 0) {
      EXPECT_EQ(c.arm_directions, 6) << what << " label " << c.label;
    }
    if (cs.reference_components > 0) EXPECT_NEAR(c.core_ratio, 1.0, 0.15) << what << " label " << c.label;
  }
  EXPECT_EQ(split, pieces) << what;
  for (int h : hit) EXPECT_EQ(h, 1) << what;
  std::printf(
      "%s: %zu candidates (%d split pieces), worst centroid error %.3f vox, reference core %.0f voxels (%lld "
      "components)\n",
      what.c_str(), cands.size(), split, worst, cs.reference_core_voxels,
      static_cast<long long>(cs.reference_components));
}

// Two α = 6 hexapods (d = 10, L = 60 voxels) with the same orientation, B displaced by (dx, dy, 0) voxels: A's +x
// arm and B's −x arm run parallel, dy apart, over 2h − dx voxels.
Scene parallel_pair(double dx, double dy) {
  Scene s;
  const double vox = 0.3;
  s.volume.voxel_mm = vox;
  s.volume.shape = {72, 76, 110};
  s.shapes = {StarShape::hexapod(10 * vox, 60 * vox)};
  const Vector3d a(36.3, 35.6, 35.8);
  SceneParticle pa, pb;
  pa.id = 0;
  pa.centre_mm = s.volume.to_mm(a);
  pb.id = 1;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.05, Vector3d(0.3, 0.5, 1).normalized()).toRotationMatrix();
  pb.centre_mm = s.volume.to_mm(a + R * Vector3d(dx, dy, 0.0));  // in the body frame: the arms stay dy apart
  pa.R = R;
  pb.R = R;
  s.particles = {pa, pb};
  return s;
}

}  // namespace

TEST(Candidates, SeparateParticlesAreNeverFlagged) {
  for (const char* name : {"single", "bent", "pairs"}) {
    const Scene s = read_scene(synthetic(name) / "scene.json");
    auto r = io::open_volume(synthetic(name) / "volume.raw");
    RunReport rep;
    const Segmentation seg = segment(*r, params_of(s), rep);
    const CandidateParams cp = candidate_params(params_of(s), seg);
    const CandidateSet cs = find_candidates(seg.components, cp);
    // pairs: the pair at surface gap 0 stays one component after the standard erosion; it is split.
    expect_clean(s, cs, 0.5, name, std::string(name) == "pairs" ? 2 : 0);
  }
  // A random packing (gaps ≥ 1 voxel), arms at any orientation.
  RandomPackingParams rp;
  rp.volume_shape = {70, 80, 80};
  rp.voxel_mm = 0.3;
  rp.shape = StarShape::hexapod(3.0, 12.0);  // d = 10, L = 40 voxels
  rp.count = 4;
  rp.min_gap_mm = 0.3;
  rp.margin_mm = 0.6;
  rp.seed = 4;
  const Scene s = random_packing(rp);
  const auto v = render_slab(s, noisy(), 0, rp.volume_shape.nz);
  const Segmented sg = segment_volume(v, s);
  expect_clean(s, find_candidates(sg.seg.components, sg.cp), 0.5, "random");
}

TEST(Candidates, ParticlesCutByTheVolumeFaces) {
  RandomPackingParams rp;
  rp.volume_shape = {60, 66, 70};
  rp.voxel_mm = 0.3;
  rp.shape = StarShape::hexapod(3.0, 12.0);
  rp.count = 6;
  rp.min_gap_mm = 0.3;
  rp.margin_mm = -2.4;  // centres up to 8 voxels beyond the particle's reach from a face: many are cut
  rp.seed = 11;
  const Scene s = random_packing(rp);
  const auto v = render_slab(s, noisy(), 0, rp.volume_shape.nz);
  const Segmented sg = segment_volume(v, s);
  const auto cands = classify_components(sg.seg.components, sg.cp).candidates;
  // Truth: how far the particle's solid reaches beyond the faces (voxels), from its arm caps.
  int cut = 0, whole = 0;
  for (const Candidate& c : cands) {
    const auto [i, d] = nearest(s, c.centroid_vox);
    const SceneParticle& p = s.particles[i];
    const Vector3d centre = s.volume.to_vox(p.centre_mm);
    double beyond = -INFINITY;  // > 0: cut
    for (int a = 0; a < 6; ++a) {
      const Vector3d tip = centre + arm_dir_lab(s, p, a) * (15.0);  // cap centre at h = 15 voxels
      for (int ax = 0; ax < 3; ++ax) {
        const double n = ax == 0 ? 70 : ax == 1 ? 66 : 60;
        beyond = std::max({beyond, -0.5 - (tip[ax] - 5.0), tip[ax] + 5.0 - (n - 0.5)});
      }
    }
    const bool flagged = c.flags & candidate_flag::truncated_border;
    if (beyond > 2.0) {  // the core reaches the face once the cut section is wider than 2r (≈ 1.3 voxels deep)
      EXPECT_TRUE(flagged) << "particle " << i << " cut by " << beyond << " voxels";
      ++cut;
    } else if (beyond < -0.5) {
      EXPECT_FALSE(flagged) << "particle " << i << " clear of the faces by " << -beyond << " voxels";
      ++whole;
    }
    EXPECT_FALSE(c.flags & candidate_flag::multi_volume) << "particle " << i;
    EXPECT_EQ(c.arm_directions < 0, flagged);  // the arm rule is not evaluated for cut particles
  }
  EXPECT_GE(cut, 3);
  EXPECT_GE(whole, 1);
  // A margin: components within 2 voxels of a face are flagged too (superset).
  CandidateParams wide = sg.cp;
  wide.border_margin_vox = 2;
  const auto cw = classify_components(sg.seg.components, wide).candidates;
  for (std::size_t i = 0; i < cands.size(); ++i)
    if (cands[i].flags & candidate_flag::truncated_border) EXPECT_TRUE(cw[i].flags & candidate_flag::truncated_border);
}

class SplitWith : public ::testing::TestWithParam<bool> {};
TEST_P(SplitWith, OverlappingParallelArmsAreFlaggedAndSplit) {
  // dx = 36: B's −y arm clears A's +x cap by 1 voxel; the +x / −x arms overlap over 14 voxels at 6 voxels apart
  // (the binary neck is 8 voxels wide: wider than the 2r = 6.7 the standard erosion removes).
  const Scene s = parallel_pair(36.0, 7.0);
  const auto v = render_slab(s, noisy(), 0, s.volume.shape.nz);
  const Segmented sg = segment_volume(v, s);
  ASSERT_EQ(sg.seg.components.n_components, 1) << "the standard erosion must not separate them for this test";
  const auto whole = classify_components(sg.seg.components, sg.cp).candidates;
  ASSERT_EQ(whole.size(), 1u);
  EXPECT_TRUE(whole[0].flags & candidate_flag::multi_volume) << whole[0].core_ratio;
  EXPECT_GT(whole[0].core_ratio, 2.0);  // against expected_core_voxels (one component: no median)
  std::printf("merged pair: core ratio %.2f, %d arm directions on the shell\n", whole[0].core_ratio,
              whole[0].arm_directions);
  const Mask fg = binarize(v.view(), sg.seg.threshold);
  const bool with_fg = GetParam();
  const auto cands = find_candidates(sg.seg.components, sg.cp, std::nullopt, with_fg ? &fg : nullptr).candidates;
  ASSERT_EQ(cands.size(), 2u);
  // The oracle: the core voxels of each particle by the true labels (voxel centre inside the particle). Their
  // centroids are off the true centres too: the union of the overlapping arms is fatter than either arm, so each
  // core gains voxels on the neighbour's side.
  const Volume<std::uint32_t> truth = render_labels(s, 0, s.volume.shape.nz);
  const Mask core = component_mask(sg.seg.components, 1);
  std::array<Vector3d, 2> oracle_sum{Vector3d::Zero(), Vector3d::Zero()};
  std::array<index_t, 2> oracle_n{0, 0};
  for (index_t i = 0; i < core.nz(); ++i)
    for (index_t j = 0; j < core.ny(); ++j)
      for (index_t k = 0; k < core.nx(); ++k) {
        const Offset o = core.offset();
        const std::uint32_t t = truth(i + o.z, j + o.y, k + o.x);
        if (!core(i, j, k) || t == 0) continue;
        oracle_sum[t - 1] += Vector3d(double(k + o.x), double(j + o.y), double(i + o.z));
        ++oracle_n[t - 1];
      }
  index_t total = 0;
  std::array<int, 2> hit{0, 0};
  for (std::size_t q = 0; q < 2; ++q) {
    const Candidate& c = cands[q];
    EXPECT_EQ(c.piece, int(q));
    EXPECT_EQ(c.label, 1u);
    EXPECT_TRUE(c.flags & candidate_flag::split_piece);
    EXPECT_TRUE(c.flags & candidate_flag::multi_volume);  // inherited from the component
    EXPECT_FALSE(c.flags & candidate_flag::split_failed);
    EXPECT_FALSE(c.flags & candidate_flag::truncated);
    ASSERT_TRUE(c.mask.has_value());
    const auto [i, d] = nearest(s, c.centroid_vox);
    ++hit[i];
    // The piece holds (almost) exactly its particle's core voxels.
    index_t own = 0;
    for (index_t a = 0; a < c.mask->nz(); ++a)
      for (index_t b = 0; b < c.mask->ny(); ++b)
        for (index_t e = 0; e < c.mask->nx(); ++e)
          own += (*c.mask)(a, b, e) && truth(a + c.box_lo.z, b + c.box_lo.y, e + c.box_lo.x) == i + 1;
    EXPECT_GT(double(own), 0.97 * double(c.voxels)) << "piece " << q;
    EXPECT_GT(double(own), 0.97 * double(oracle_n[i])) << "piece " << q;
    const Vector3d centre = s.volume.to_vox(s.particles[i].centre_mm);
    const double oracle = (oracle_sum[i] / double(oracle_n[i]) - centre).norm();
    EXPECT_LT(d, oracle + 0.3) << "piece " << q;
    EXPECT_LT(d, 1.5) << "piece " << q;
    std::printf(
        "piece %zu (particle %zu): %lld voxels, %.1f %% its own, centroid error %.3f vox (oracle %.3f), "
        "arms %d\n",
        q, i, static_cast<long long>(c.voxels), 100.0 * double(own) / double(c.voxels), d, oracle, c.arm_directions);
    total += c.voxels;
  }
  EXPECT_EQ(hit[0], 1);
  EXPECT_EQ(hit[1], 1);
  // The pieces partition the component's core.
  EXPECT_EQ(total, whole[0].voxels);
  Mask sum(core.shape(), core.spacing(), core.offset());
  for (const Candidate& c : cands) {
    const Mask m = candidate_mask(sg.seg.components, c);
    EXPECT_EQ(m.offset(), c.box_lo);
    for (index_t i = 0; i < m.nz(); ++i)
      for (index_t j = 0; j < m.ny(); ++j)
        for (index_t k = 0; k < m.nx(); ++k)
          sum(i + m.offset().z - core.offset().z, j + m.offset().y - core.offset().y,
              k + m.offset().x - core.offset().x) += m(i, j, k);
  }
  EXPECT_TRUE(std::equal(sum.begin(), sum.end(), core.begin()));
  // A padded piece mask keeps its voxels and adds background.
  const Mask padded = candidate_mask(sg.seg.components, cands[0], 2);
  index_t n = 0;
  for (auto x : padded) n += x;
  EXPECT_EQ(n, cands[0].voxels);
}
INSTANTIATE_TEST_SUITE_P(Candidates, SplitWith, ::testing::Values(false, true),
                         [](const auto& info) { return info.param ? "Foreground" : "CoreOnly"; });

TEST(Candidates, ParticlesAtTheTubeWall) {
  // The pours: hexapods or spheres in a tube. Chain by hand: binarize, mask the tube (margin 1 voxel), erode, label.
  // (Not pour-a10: d = 6 voxels there, below the d ≥ 10 this is validated for; the standard erosion d/3 leaves a
  // 2-voxel core that merges 15 particles into 4 components, of which the split recovers 12.)
  for (const char* name : {"pour-a3.3", "spheres"}) {
    const Scene s = read_scene(synthetic(name) / "scene.json");
    auto r = io::open_volume(synthetic(name) / "volume.raw");
    const auto v = std::get<Volume<std::uint16_t>>(r->read_all());
    const std::uint16_t t = otsu_threshold(v.view());
    const auto tube = find_tube(*r, t);
    ASSERT_TRUE(tube.has_value()) << name;
    const double margin = 1.0;
    Mask bin = binarize(v.view(), t);
    mask_tube(*tube, margin, bin.view(), 0);
    const SegmentParams sp = params_of(s);
    const double r_vox = sp.d_mm / 3 / s.volume.voxel_mm;
    const Mask core = erode(bin.view(), Radius::vox(r_vox));
    Segmentation seg;
    seg.input = r->info();
    seg.erosion_radius = Radius::vox(r_vox);
    seg.erosion_radius_mm = r_vox * s.volume.voxel_mm;
    const CandidateParams cp = candidate_params(sp, seg, margin);
    seg.components = remove_small_components(label_runs(core.view()), index_t(0.1 * cp.expected_core_voxels));
    const CandidateSet cs = find_candidates(seg.components, cp, tube);
    const auto& cands = cs.candidates;
    std::printf("%s: %lld components -> %zu candidates for %zu particles\n", name,
                static_cast<long long>(seg.components.n_components), cands.size(), s.particles.size());
    ASSERT_EQ(cands.size(), s.particles.size()) << name;
    // The same with one thread.
    const int threads = omp_get_max_threads();
    omp_set_num_threads(1);
    const CandidateSet one = find_candidates(seg.components, cp, tube);
    omp_set_num_threads(threads);
    ASSERT_EQ(one.candidates.size(), cands.size());
    for (std::size_t q = 0; q < cands.size(); ++q) {
      EXPECT_EQ(one.candidates[q].flags, cands[q].flags);
      EXPECT_EQ(one.candidates[q].centroid_vox, cands[q].centroid_vox);
      EXPECT_EQ(one.candidates[q].max_radial_vox, cands[q].max_radial_vox);
    }
    // Truth: the particle's largest distance from the true axis (arm caps or the sphere), vs the mask band.
    const Tube& tt = s.tubes[0];
    const Vector3d a0 = s.volume.to_vox(tt.axis_point_mm), u = tt.axis_dir.normalized();
    const bool sphere = s.shapes[0].is_sphere();
    const double band = tube->inner_radius_vox - margin, rad = 0.5 * sp.d_mm / s.volume.voxel_mm;
    const double h = sphere ? 0.0 : 0.5 * (sp.L_mm - sp.d_mm) / s.volume.voxel_mm;
    int cut = 0, clear = 0;
    double worst_clear = 0;
    std::vector<double> unflagged_d;
    for (const Candidate& c : cands) {
      const auto [i, d] = nearest(s, c.centroid_vox);
      const SceneParticle& p = s.particles[i];
      const Vector3d centre = s.volume.to_vox(p.centre_mm);
      double reach = 0;
      for (int a = 0; a < (sphere ? 1 : 6); ++a) {
        const Vector3d q = centre + (sphere ? Vector3d::Zero() : Vector3d(arm_dir_lab(s, p, a) * h)) - a0;
        reach = std::max(reach, (q - q.dot(u) * u).norm() + rad);
      }
      const bool flagged = c.flags & candidate_flag::truncated_tube;
      if (reach > band + 0.5) {
        EXPECT_TRUE(flagged) << name << " particle " << i << " reaches " << reach - band << " voxels into the band";
        ++cut;
      } else if (reach < band - 2.0) {
        EXPECT_FALSE(flagged) << name << " particle " << i << " clear of the band by " << band - reach;
        ++clear;
      }
      EXPECT_FALSE(c.multi()) << name << " particle " << i << " " << candidate_flags_string(c.flags);
      EXPECT_TRUE(std::isfinite(c.max_radial_vox));
      EXPECT_EQ(c.arm_directions >= 0, !sphere && !(c.flags & candidate_flag::truncated_border)) << name;
      if (!flagged && !(c.flags & candidate_flag::truncated_border)) {
        // The core's centroid: pulled by the union's neck where the particle touches others (pour-a3.3 particle
        // 23, four touching neighbours and three more within 0.3 voxel: 1.16 voxels, 2026-12-15), so a loose
        // bound per particle and a tight one on the median; the matcher refines it (test_analyze).
        EXPECT_LT(d, 1.5) << name << " particle " << i;
        unflagged_d.push_back(d);
        worst_clear = std::max(worst_clear, d);
      }
    }
    ASSERT_GE(unflagged_d.size(), 5u) << name;
    std::nth_element(unflagged_d.begin(), unflagged_d.begin() + unflagged_d.size() / 2, unflagged_d.end());
    EXPECT_LT(unflagged_d[unflagged_d.size() / 2], 0.5) << name << ": median centroid error of the unflagged";
    std::printf(
        "%s: %d cut by the tube mask, %d clear of it; worst centroid error of the unflagged %.3f vox; "
        "reference core %.0f voxels\n",
        name, cut, clear, worst_clear, cs.reference_core_voxels);
    EXPECT_GE(clear, 3) << name;
  }
}

TEST(Candidates, ArmDirectionsOnTheShell) {
  // Synthetic cores: stars of k capsule arms (diameter 4, reach 24 voxels from the centre) at directions spread
  // over the sphere; a hexapod's six, and eight (two particles sharing a junction would show more than six).
  const double reach = 24.0, rad = 2.0;
  auto star = [&](const std::vector<Vector3d>& dirs) {
    Mask m({60, 60, 60});
    const Vector3d c(29.6, 30.2, 29.9);
    for (index_t i = 0; i < 60; ++i)
      for (index_t j = 0; j < 60; ++j)
        for (index_t k = 0; k < 60; ++k) {
          const Vector3d p = Vector3d(double(k), double(j), double(i)) - c;
          for (const auto& d : dirs) {
            const double t = std::clamp(p.dot(d), 0.0, reach - rad);
            if ((p - t * d).norm() <= rad) m(i, j, k) = 1;
          }
        }
    return m;
  };
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.4, Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  std::vector<Vector3d> six;
  for (int a = 0; a < 6; ++a) six.push_back((a % 2 ? -1.0 : 1.0) * R.col(a / 2));
  std::vector<Vector3d> eight;  // the cube's diagonals
  for (int q = 0; q < 8; ++q)
    eight.push_back(R * Vector3d(q & 1 ? 1 : -1, q & 2 ? 1 : -1, q & 4 ? 1 : -1).normalized());
  CandidateParams p;
  p.core_reach_vox = reach;
  p.core_arm_diameter_vox = 2 * rad;
  p.erosion_radius_vox = 3;
  for (const auto& [dirs, expect] : {std::pair{six, 6}, std::pair{eight, 8}}) {
    const Mask m = star(dirs);
    const RunLabels rl = label_runs(m.view());
    ASSERT_EQ(rl.n_components, 1);
    p.expected_core_voxels = double(rl.stats[0].voxels) * 6.0 / double(dirs.size());  // a hexapod's share
    p.calibrate = false;
    const auto c = classify_components(rl, p).candidates.at(0);
    EXPECT_EQ(c.arm_directions, expect);
    EXPECT_EQ(bool(c.flags & candidate_flag::multi_arms), expect > 6);
    EXPECT_FALSE(c.flags & candidate_flag::multi_volume) << c.core_ratio;  // 8/6 of V: below 1.5 V
  }
}

TEST(Candidates, FlagNamesAndRefusals) {
  EXPECT_EQ(candidate_flags_string(0), "");
  EXPECT_EQ(candidate_flags_string(candidate_flag::multi_volume | candidate_flag::truncated_tube),
            "multi_volume|truncated_tube");
  EXPECT_EQ(candidate_flags_string(candidate_flag::split_piece | candidate_flag::split_failed),
            "split_piece|split_failed");
  const Mask m({4, 4, 4});
  const RunLabels rl = label_runs(m.view());
  CandidateParams p;
  EXPECT_THROW(classify_components(rl, p), ParameterError);  // expected_core_voxels = 0
  p.expected_core_voxels = 10;
  EXPECT_TRUE(classify_components(rl, p).candidates.empty());
  EXPECT_THROW(split_component(rl, 1, p), ParameterError);
  p.multi_volume_ratio = 1.0;
  EXPECT_THROW(classify_components(rl, p), ParameterError);
}

// The seeds of spheres the fits missed (missed_spheres.hpp), on a crop rendered with the fits' own model at CNR 5: a
// fitted ball of radius 7 touching an unfitted one of radius 4.4 (a ±25 % packing's smallest beside its largest).
TEST(Candidates, ResidualSeedsFindTheUnfittedSphere) {
  const double b = 10000, delta = 10000, sigma_e = 1.04;
  const Offset lo{100, 200, 300};
  const Vector3d big(315, 220, 120), small(315 + 11.4, 220.3, 119.8);  // (x, y, z), volume coordinates
  auto render = [&](std::initializer_list<FittedBall> balls, std::uint64_t seed) {
    Volume<std::uint16_t> g({40, 40, 44}, Spacing::isotropic(0.1), lo);
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> noise(0, delta / 5);
    for (index_t i = 0; i < g.nz(); ++i)
      for (index_t j = 0; j < g.ny(); ++j)
        for (index_t k = 0; k < g.nx(); ++k) {
          const Vector3d x(double(k + lo.x), double(j + lo.y), double(i + lo.z));
          double f = 0;
          for (const FittedBall& q : balls) f += 0.5 * std::erfc(((x - q.centre_vox).norm() - q.radius_vox) / (sigma_e * std::sqrt(2.0)));
          g(i, j, k) = static_cast<std::uint16_t>(std::clamp(std::round(b + delta * std::min(1.0, f) + noise(rng)), 0.0, 65535.0));
        }
    return g;
  };
  ResidualBlobOptions o;
  o.edge_sigma_vox = sigma_e;
  const std::vector<FittedBall> fitted{{big, 7.0}};
  for (std::uint64_t seed : {1, 2, 3}) {
    const auto g = render({{big, 7.0}, {small, 4.4}}, seed);
    const auto seeds = residual_blobs(g.view(), {}, fitted, b, delta, o);
    ASSERT_EQ(seeds.size(), 1u) << "seed " << seed;
    EXPECT_LT((seeds[0] - small).norm(), 1.0) << "seed " << seed << ": " << seeds[0].transpose();
    // both fitted: nothing left
    const std::vector<FittedBall> both{{big, 7.0}, {small, 4.4}};
    EXPECT_TRUE(residual_blobs(g.view(), {}, both, b, delta, o).empty()) << "seed " << seed;
    // the small one left out (excluded): nothing either
    Mask ex(g.shape(), g.spacing(), lo);
    for (index_t i = 0; i < ex.nz(); ++i)
      for (index_t j = 0; j < ex.ny(); ++j)
        for (index_t k = 0; k < ex.nx(); ++k)
          ex(i, j, k) = (Vector3d(double(k + lo.x), double(j + lo.y), double(i + lo.z)) - small).norm() < 8.0;
    EXPECT_TRUE(residual_blobs(g.view(), ex.view(), fitted, b, delta, o).empty()) << "seed " << seed;
    // one sphere alone, fitted 0.3 voxel small and 0.5 voxel off: its shell is no seed
    const auto one = render({{big, 7.0}}, seed + 10);
    const std::vector<FittedBall> off{{big + Vector3d(0.5, 0, 0), 6.7}};
    EXPECT_TRUE(residual_blobs(one.view(), {}, off, b, delta, o).empty()) << "seed " << seed;
  }
  const auto g = render({{big, 7.0}}, 4);
  EXPECT_THROW(residual_blobs(g.view(), {}, fitted, b, 0.0, o), ParameterError);
  EXPECT_THROW(residual_blobs(g.view(), Mask({3, 3, 3}).view(), fitted, b, delta, o), ParameterError);
  ResidualBlobOptions bad = o;
  bad.smooth_sigma_vox = 0;
  EXPECT_THROW(residual_blobs(g.view(), {}, fitted, b, delta, bad), ParameterError);
  // a piece as a candidate of its component: its own box, its centroid
  Mask piece(g.shape(), g.spacing(), lo);
  piece(5, 6, 7) = piece(5, 6, 8) = 1;
  const RunLabels rl = label_runs(Mask({200, 300, 400}).view());
  CandidateParams p;
  p.expected_core_voxels = 100;
  const Candidate c = candidate_from_mask(piece, rl, 7, p);
  EXPECT_EQ(c.label, 7u);
  EXPECT_EQ(c.voxels, 2);
  ASSERT_TRUE(c.mask.has_value());
  EXPECT_EQ(c.mask->shape(), (Shape{1, 1, 2}));
  EXPECT_EQ(c.box_lo, (Offset{105, 206, 307}));
  EXPECT_NEAR((c.centroid_vox - Vector3d(307.5, 206, 105)).norm(), 0.0, 1e-12);
  EXPECT_EQ(candidate_flags_string(candidate_flag::residual_seed), "residual_seed");
  EXPECT_EQ(candidate_flags_string(candidate_flag::junction_seed | candidate_flag::split_piece), "split_piece|junction_seed");
}
