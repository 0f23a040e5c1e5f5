// Tests of ct::contacts: candidates against brute force all pairs, the local test on rendered pairs with prescribed
// gaps (0, 0.5, 1, 2, 3 voxels), crossing angles, blur and noise against the synthetic truth; a third particle in
// the box; the box at the volume border; parallel arms; a particle at a tube wall; the merge level against the plain
// binarize-and-label reference; threshold range, sweep and contacts.csv.
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <numbers>
#include <random>
#include <sstream>

#include "ct/contacts.hpp"
#include "ct/error.hpp"
#include "ct/geometry/segment_distance.hpp"
#include "ct/io/memory_reader.hpp"
#include "ct/synth/random_scene.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/truth.hpp"
#include "ct/threshold.hpp"
#include "testutil.hpp"

namespace {

using namespace ct;
constexpr double kDeg = std::numbers::pi / 180.0;

using test::random_rotation;
// A rotation whose column `col` is u (the other two turned by a random angle about u).
Eigen::Matrix3d rotation_with_axis(const Eigen::Vector3d& u, int col, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> U(0, 2 * std::numbers::pi);
  const Eigen::Vector3d e1 = u.unitOrthogonal(), e2 = u.cross(e1);
  const double phi = U(rng);
  const Eigen::Vector3d v = std::cos(phi) * e1 + std::sin(phi) * e2, w = u.cross(v);
  Eigen::Matrix3d R;
  R.col(col) = u;
  R.col((col + 1) % 3) = v;
  R.col((col + 2) % 3) = w;
  return R;
}

// Two hexapods (d = 10 voxels of 0.3 mm, α = 6) whose arms 0 (A) and 1 (B) cross at `angle_deg` (0: antiparallel,
// side by side) with surface gap `gap_vox`, the contact 0.6 h from both centres (parallel: overlapping by 0.4 h),
// no other arm pair within 3.5 voxels (the free rotations about the two arms are drawn until the truth shows it).
// The volume is the window of `window` voxels around the contact (the renderer draws what falls inside).
struct PairScene {
  synth::Scene scene;
  synth::Truth truth;
  double d_vox = 10, vox = 0.3;
  Eigen::Vector3d contact_vox;
};
constexpr double kVox = 0.3, kDvox = 10.0;
const StarShape kShape = StarShape::hexapod(kDvox * kVox, 6 * kDvox * kVox);

// A vertical tube about the z axis (radii in voxels of kVox) and its fit as find_tube would give it for scene `s`.
synth::Tube z_tube(double rin_vox, double rout_vox) {
  synth::Tube tube;
  tube.axis_point_mm = Eigen::Vector3d::Zero();
  tube.axis_dir = Eigen::Vector3d::UnitZ();
  tube.inner_radius_mm = rin_vox * kVox;
  tube.outer_radius_mm = rout_vox * kVox;
  return tube;
}
TubeFit z_tube_fit(const synth::Scene& s) {
  TubeFit tf;
  tf.axis_point_vox = s.volume.to_vox(Eigen::Vector3d::Zero());
  tf.axis_dir = Eigen::Vector3d::UnitZ();
  tf.inner_radius_vox = s.tubes.at(0).inner_radius_mm / kVox;
  tf.outer_radius_vox = s.tubes.at(0).outer_radius_mm / kVox;
  tf.spacing = Spacing::isotropic(kVox);
  return tf;
}

PairScene pair_scene(double angle_deg, double gap_vox, std::uint64_t seed, index_t window = 36,
                     Eigen::Vector3d window_shift = Eigen::Vector3d::Zero()) {
  PairScene P;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> U(-0.5, 0.5);
  const double h = kShape.arm_half_length_mm(), d = kShape.d_mm, g = gap_vox * kVox;
  for (int attempt = 0; attempt < 2000; ++attempt) {
    const Eigen::Matrix3d Q = random_rotation(rng);
    const Eigen::Vector3d u = Q.col(0), n = Q.col(1), m = Q.col(2);
    const Eigen::Vector3d v = std::cos(angle_deg * kDeg) * u + std::sin(angle_deg * kDeg) * m;  // B's arm 1 direction
    synth::SceneParticle A, B;
    A.id = 0;
    B.id = 1;
    A.R = rotation_with_axis(u, 0, rng);   // arm 0 = +col 0 = u
    B.R = rotation_with_axis(-v, 0, rng);  // arm 1 = −col 0 = v
    A.centre_mm = Eigen::Vector3d(U(rng), U(rng), U(rng)) * kVox;
    const double sa = 0.8 * h, sb = 0.8 * h;
    const Eigen::Vector3d P0 = A.centre_mm + sa * u, Qb = P0 + (d + g) * n;
    B.centre_mm = Qb - sb * v;
    if (angle_deg == 0) B.centre_mm = P0 + (d + g) * n + sb * u;  // antiparallel: B's arm 1 points back along −u
    if (angle_deg == 0) B.R = rotation_with_axis(u, 0, rng);      // arm 1 = −u
    synth::Scene s;
    s.shapes = {kShape};
    s.volume.voxel_mm = kVox;
    s.particles = {A, B};
    const Eigen::Vector3d c_mm = P0 + 0.5 * (d + g) * n;
    const Eigen::Vector3d half = Eigen::Vector3d::Constant(0.5 * double(window - 1) * kVox);
    s.volume.origin_mm = c_mm - half + window_shift * kVox;
    s.volume.shape = {window, window, window};
    synth::TruthParams tp;
    tp.near_gap_vox = 3.5;
    synth::Truth t = synth::compute_truth(s, tp);
    if (t.pairs.size() != 1 || std::abs(t.pairs[0].gap_vox - gap_vox) > 1e-6) continue;
    const auto& k = t.pairs[0];
    if (!((k.arm_a == 0 && k.arm_b == 1))) continue;
    P.scene = s;
    P.truth = t;
    P.contact_vox = s.volume.to_vox(c_mm);
    return P;
  }
  throw std::runtime_error("pair_scene: no clean configuration");
}

StarShape rod_shape() {
  StarShape rod;
  rod.d_mm = kShape.d_mm;
  rod.L_mm = 10 * kShape.d_mm;
  rod.arms = {Eigen::Vector3d::UnitX(), -Eigen::Vector3d::UnitX()};
  return rod;
}
// Two rods (stars of two opposite arms, d = 10 voxels, 100 long) crossing at `angle_deg` (any angle > 0) through the
// middle of the window, surface gap `gap_vox`: the crossing-angle cases where a hexapod's other arms would be in
// the way at small angles.
PairScene rod_pair_scene(double angle_deg, double gap_vox, std::uint64_t seed, index_t window = 36) {
  PairScene P;
  std::mt19937_64 rng(seed);
  const Eigen::Matrix3d Q = random_rotation(rng);
  const Eigen::Vector3d u = Q.col(0), n = Q.col(1), m = Q.col(2);
  const Eigen::Vector3d v = std::cos(angle_deg * kDeg) * u + std::sin(angle_deg * kDeg) * m;
  const double d = kShape.d_mm, g = gap_vox * kVox;
  synth::SceneParticle A, B;
  A.id = 0, B.id = 1;
  A.R = rotation_with_axis(u, 0, rng);
  B.R = rotation_with_axis(v, 0, rng);
  std::uniform_real_distribution<double> U(-0.5, 0.5);
  A.centre_mm = Eigen::Vector3d(U(rng), U(rng), U(rng)) * kVox;
  B.centre_mm = A.centre_mm + (d + g) * n;
  synth::Scene& s = P.scene;
  s.shapes = {rod_shape()};
  s.volume.voxel_mm = kVox;
  s.particles = {A, B};
  const Eigen::Vector3d c_mm = A.centre_mm + 0.5 * (d + g) * n;
  s.volume.origin_mm = c_mm - Eigen::Vector3d::Constant(0.5 * double(window - 1) * kVox);
  s.volume.shape = {window, window, window};
  synth::TruthParams tp;
  tp.near_gap_vox = 3.5;
  P.truth = synth::compute_truth(s, tp);
  P.contact_vox = s.volume.to_vox(c_mm);
  return P;
}

synth::RenderParams render_params(double blur, double noise_frac, std::uint64_t seed) {
  synth::RenderParams rp;
  rp.blur_sigma_vox = blur;
  rp.noise_sigma = noise_frac * (rp.particle_level - rp.background_level);
  rp.seed = seed;
  return rp;
}
std::uint16_t mid_level(const synth::RenderParams& rp) {
  return static_cast<std::uint16_t>(0.5 * (rp.background_level + rp.particle_level));
}

std::vector<ContactBody> truth_bodies(const synth::Scene& s) {
  std::vector<ContactBody> b;
  for (const auto& p : s.particles) {
    Pose pose;
    pose.centre_vox = s.volume.to_vox(p.centre_mm);
    pose.R = p.R;
    b.push_back(body_from_pose(p.id, pose, s.shapes.at(static_cast<std::size_t>(p.shape)), s.volume.voxel_mm));
  }
  return b;
}

double fraction_of(std::int64_t level, const synth::RenderParams& rp) {
  return (double(level) - rp.background_level) / (rp.particle_level - rp.background_level);
}

// Brute force: every arm pair of every body pair, the same distinct-point rule.
std::vector<ContactCandidate> brute_force_candidates(const std::vector<ContactBody>& B, double factor) {
  std::vector<ContactCandidate> out;
  for (std::size_t i = 0; i < B.size(); ++i)
    for (std::size_t j = i + 1; j < B.size(); ++j) {
      std::vector<ContactCandidate> g;
      for (std::size_t a = 0; a < B[i].arms.size(); ++a)
        for (std::size_t b = 0; b < B[j].arms.size(); ++b) {
          const auto cp = closest_points_segments(B[i].arms[a].p0, B[i].arms[a].p1, B[j].arms[b].p0, B[j].arms[b].p1);
          // the surface gap against (factor − 1) × the thinner d (equal bodies: axis distance < factor × d)
          const double rmin = std::min(B[i].radius_vox, B[j].radius_vox);
          if (!(cp.distance - B[i].radius_vox - B[j].radius_vox < (factor - 1) * 2 * rmin)) continue;
          ContactCandidate c;
          c.a = index_t(i), c.b = index_t(j), c.arm_a = int(a), c.arm_b = int(b);
          c.point_vox = 0.5 * (cp.point_a + cp.point_b);
          c.gap_vox = cp.distance - B[i].radius_vox - B[j].radius_vox;
          g.push_back(c);
        }
      std::stable_sort(g.begin(), g.end(), [](const auto& x, const auto& y) {
        return std::tie(x.gap_vox, x.arm_a, x.arm_b) < std::tie(y.gap_vox, y.arm_a, y.arm_b);
      });
      const std::size_t first = out.size();
      for (const auto& k : g) {
        bool distinct = true;
        for (std::size_t q = first; q < out.size(); ++q)
          distinct =
              distinct && (out[q].point_vox - k.point_vox).norm() > 2 * std::min(B[i].radius_vox, B[j].radius_vox);
        if (distinct) out.push_back(k);
      }
    }
  return out;
}

// --------------------------------------------------------------------------------------------------- candidates ----
TEST(Contacts, CandidatesEqualBruteForceOnRandomScenes) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    // Random poses in a box, overlaps allowed (many close pairs, parallel ones among them: R shared by a few).
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> U(0, 120);
    std::vector<ContactBody> B;
    const StarShape sh = StarShape::hexapod(8.0, 40.0);
    Eigen::Matrix3d Rshared = random_rotation(rng);
    for (int i = 0; i < 80; ++i) {
      Pose p;
      p.centre_vox = Eigen::Vector3d(U(rng), U(rng), U(rng));
      p.R = i % 5 == 0 ? Rshared : random_rotation(rng);
      B.push_back(body_from_pose(100 + i, p, i % 7 == 0 ? StarShape::sphere(12.0) : sh, 1.0));
    }
    // Two exactly parallel arms side by side 1.05 d apart (parallel segments: robust closest points).
    Pose p0, p1;
    p0.centre_vox = {200, 200, 200};
    p1.centre_vox = {200, 200 + 8.4, 200 + 30};  // z arms overlap over z in [214, 216]
    B.push_back(body_from_pose(900, p0, sh, 1.0));
    B.push_back(body_from_pose(901, p1, sh, 1.0));
    for (double factor : {1.1, 1.5}) {
      CandidateSearchOptions o;
      o.max_axis_distance_d = factor;
      const auto got = find_contact_candidates(B, o);
      auto want = brute_force_candidates(B, factor);
      std::sort(want.begin(), want.end(), [](const auto& x, const auto& y) {
        return std::tie(x.a, x.b, x.gap_vox, x.arm_a, x.arm_b) < std::tie(y.a, y.b, y.gap_vox, y.arm_a, y.arm_b);
      });
      ASSERT_EQ(got.size(), want.size()) << "seed " << seed << " factor " << factor;
      EXPECT_GT(got.size(), 20u);
      for (std::size_t k = 0; k < got.size(); ++k) {
        EXPECT_EQ(got[k].a, want[k].a);
        EXPECT_EQ(got[k].b, want[k].b);
        EXPECT_EQ(got[k].arm_a, want[k].arm_a);
        EXPECT_EQ(got[k].arm_b, want[k].arm_b);
        EXPECT_NEAR((got[k].point_vox - want[k].point_vox).norm(), 0, 1e-12);
        EXPECT_NEAR(got[k].normal.norm(), 1, 1e-12);
      }
      // the parallel pair: one candidate, the midpoint of the overlap, gap 0.4 voxels
      const auto it = std::find_if(got.begin(), got.end(), [&](const auto& c) { return B[c.a].id == 900; });
      ASSERT_NE(it, got.end());
      EXPECT_NEAR(it->gap_vox, 0.4, 1e-9);
      EXPECT_NEAR((it->point_vox - Eigen::Vector3d(200, 204.2, 215)).norm(), 0, 1e-9);
      EXPECT_NEAR(it->normal.y(), 1.0, 1e-12);
    }
  }
}

TEST(Contacts, CandidatesHoldEveryTrueNearPairOfAPacking) {
  synth::RandomPackingParams pp;
  pp.volume_shape = {140, 140, 140};
  pp.voxel_mm = 0.3;
  pp.shape = kShape;
  pp.count = 16;
  pp.seed = 4;
  const synth::Scene s = synth::random_packing(pp);
  const synth::Truth t = synth::compute_truth(s);
  const auto B = truth_bodies(s);
  CandidateSearchOptions o;
  o.max_axis_distance_d = 1.3;  // gap < 3 voxels: every near pair of the truth
  const auto c = find_contact_candidates(B, o);
  int n = 0;
  for (const auto& k : t.pairs) {
    if (k.b < 0) continue;
    ++n;
    const auto it = std::find_if(c.begin(), c.end(), [&](const auto& q) {
      return B[q.a].id == k.a && B[q.b].id == k.b && q.arm_a == k.arm_a && q.arm_b == k.arm_b;
    });
    ASSERT_NE(it, c.end()) << k.a << "-" << k.b;
    EXPECT_NEAR(it->gap_vox, k.gap_vox, 1e-6);
    // the truth's point is the midpoint of the surface points: for equal radii = the axes' midpoint
    EXPECT_NEAR((it->point_vox - k.point_vox).norm(), 0, 1e-6);
    EXPECT_NEAR((it->normal - k.normal).norm(), 0, 1e-6);
  }
  EXPECT_GT(n, 3);
}

// ------------------------------------------------------------------------------------------ verdicts vs truth ----
// Gap 0, 0.5, 1, 2, 3 voxels; crossing at 90°, 50° and side by side (parallel); blur 0.5, 1, 1.5; noise 0 and 10 %.
// At the contrast threshold (0.75, smoothed box): no contact at gap ≥ 1 for blur ≤ 1 (and 1.5), every touching pair
// found; the median (mid-level, Otsu's place) calls gap 1 a contact — the over-detection the contrast rule removes;
// without the smoothing 10 % noise lifts some 1-voxel gaps above 0.75.
TEST(Contacts, VerdictsAgainstTruthOnRenderedPairs) {
  int checked = 0, median_gap1_contacts = 0, gap1_blur_le1 = 0;
  for (double angle : {90.0, 0.0, 45.0, 20.0})  // hexapods at 90° and side by side; rods at 45° and 20°
    for (double gap : {0.0, 0.5, 1.0, 2.0, 3.0}) {
      const PairScene P = (angle == 90.0 || angle == 0.0) ? pair_scene(angle, gap, 11 + std::uint64_t(gap * 10))
                                                          : rod_pair_scene(angle, gap, 11 + std::uint64_t(gap * 10));
      ASSERT_EQ(P.truth.pairs.size(), 1u);
      const auto bodies = truth_bodies(P.scene);
      CandidateSearchOptions so;
      so.max_axis_distance_d = 1.34;
      const auto cand = find_contact_candidates(bodies, so);
      ASSERT_EQ(cand.size(), 1u);
      EXPECT_NEAR(cand[0].gap_vox, gap, 1e-6);
      EXPECT_NEAR((cand[0].point_vox - P.truth.pairs[0].point_vox).norm(), 0, 1e-6);
      std::printf("angle %3.0f gap %.1f  merge level / contrast:", angle, gap);
      for (double blur : {0.5, 1.0, 1.5})
        for (double noise : {0.0, 0.1}) {
          const auto rp = render_params(blur, noise, 3 + std::uint64_t(angle));
          const auto grey = synth::render_slab(P.scene, rp, 0, P.scene.volume.shape.nz);
          const MergeLevel m = merge_level(grey.view(), bodies, cand[0], {}, kDvox);
          EXPECT_GT(m.seeds_a, 0);
          EXPECT_GT(m.seeds_b, 0);
          EXPECT_FALSE(m.clipped);
          std::printf(" %.3f", fraction_of(m.level, rp));
          const std::int64_t tc = contrast_threshold(rp.background_level, rp.particle_level);
          const bool contact = m.level > tc;
          if (gap == 0.0) EXPECT_TRUE(contact) << "touching, angle " << angle << " blur " << blur << " noise " << noise;
          if (gap >= 1.0)
            EXPECT_FALSE(contact) << "gap " << gap << " angle " << angle << " blur " << blur << " noise " << noise;
          if (gap == 1.0 && blur <= 1.0) ++gap1_blur_le1, median_gap1_contacts += m.level > mid_level(rp);
          ++checked;
        }
      std::printf("\n");
    }
  EXPECT_EQ(checked, 120);
  EXPECT_EQ(median_gap1_contacts, gap1_blur_le1);  // the global median merges every 1-voxel gap (documented)
}

// Sub-voxel gaps: the box test merges a 0.5-voxel gap like a contact (its level lies above the contrast threshold),
// the model gap from poses off by up to 0.05 voxel (twice the p95 of ct::analyze's on pour-a3.3) does not; touching
// pairs keep their contact with the same pose errors; +inf restores the box test alone.
TEST(Contacts, ModelGapSeparatesSubVoxelGapsTheBoxCannot) {
  int box_called_half = 0, n_half = 0;
  for (double angle : {90.0, 45.0, 20.0})
    for (double gap : {0.0, 0.5})
      for (std::uint64_t seed = 0; seed < 3; ++seed) {
        const PairScene P = angle == 90.0 ? pair_scene(angle, gap, 31 + seed) : rod_pair_scene(angle, gap, 31 + seed);
        auto bodies = truth_bodies(P.scene);
        std::mt19937_64 rng(seed + 7);
        std::normal_distribution<double> N(0, 1);
        for (auto& b : bodies) {  // the pose errors: a shift of 0.025 voxel
          const Eigen::Vector3d e = 0.025 * Eigen::Vector3d(N(rng), N(rng), N(rng)).normalized();
          b.centre_vox += e;
          for (auto& s : b.arms) s.p0 += e, s.p1 += e;
        }
        const auto rp = render_params(1.0, 0.1, 5 + seed);
        const auto grey = synth::render_slab(P.scene, rp, 0, P.scene.volume.shape.nz);
        const std::int64_t tc = contrast_threshold(rp.background_level, rp.particle_level);
        ContactOptions o;
        o.search.max_axis_distance_d = 1.34;
        const auto C = detect_contacts(grey.view(), bodies, kDvox, std::nullopt, o);
        ASSERT_EQ(C.size(), 1u);
        EXPECT_NEAR(C[0].gap_vox, gap, 0.06);
        if (gap == 0.0) {
          EXPECT_TRUE(C[0].holds(tc)) << "touching, angle " << angle << " seed " << seed;
          continue;
        }
        ++n_half;
        EXPECT_FALSE(C[0].holds(tc)) << "gap 0.5, angle " << angle << " seed " << seed;
        EXPECT_EQ(C[0].level, -1);
        box_called_half += C[0].box_level > tc;
        o.max_model_gap_vox = std::numeric_limits<double>::infinity();
        o.model_gap_sigmas = std::numeric_limits<double>::infinity();
        const auto Cbox = detect_contacts(grey.view(), bodies, kDvox, std::nullopt, o);
        EXPECT_EQ(Cbox[0].level, C[0].box_level);
      }
  EXPECT_EQ(n_half, 9);
  EXPECT_GE(box_called_half, 8);  // the box alone calls (nearly) every 0.5-voxel gap a contact
  ContactOptions bad;
  bad.max_model_gap_vox = -1;
  EXPECT_THROW(bad.validate(), ParameterError);
  bad.max_model_gap_vox = std::nan("");
  EXPECT_THROW(bad.validate(), ParameterError);
  bad = ContactOptions{};
  bad.model_gap_sigmas = -1;
  EXPECT_THROW(bad.validate(), ParameterError);
  bad = ContactOptions{};
  bad.model_gap_bias_vox = std::nan("");
  EXPECT_THROW(bad.validate(), ParameterError);
  // the σ tolerance (3σ + 0.1 voxel by default) within the fixed one (0.3)
  const ContactOptions o;
  EXPECT_TRUE(o.model_gap_passes(0.2, 0.05));     // 0.2 ≤ 0.25
  EXPECT_FALSE(o.model_gap_passes(0.26, 0.047));  // 0.26 > 0.241: a pair 0.26 voxel apart, fitted at CNR 8
  EXPECT_TRUE(o.model_gap_passes(0.26, std::nan("")));  // σ unknown: the fixed tolerance alone
  EXPECT_FALSE(o.model_gap_passes(0.31, 1.0));    // beyond the fixed tolerance whatever the σ
  EXPECT_TRUE(o.model_gap_passes(-2.0, 0.01));    // overlapping
}

// The merge level is the plain binarize-and-label verdict at every threshold; 6-connectivity never joins more
// than 26 does.
TEST(Contacts, MergeLevelEqualsBinarizeAndLabel) {
  for (double gap : {0.0, 1.0, 2.0}) {
    const PairScene P = pair_scene(90.0, gap, 5);
    const auto rp = render_params(1.0, 0.1, 9);
    const auto grey = synth::render_slab(P.scene, rp, 0, P.scene.volume.shape.nz);
    const auto bodies = truth_bodies(P.scene);
    CandidateSearchOptions so;
    so.max_axis_distance_d = 1.3;
    const auto cand = find_contact_candidates(bodies, so);
    ASSERT_EQ(cand.size(), 1u);
    std::int64_t level26 = 0;
    for (Connectivity conn : {Connectivity::c26, Connectivity::c6}) {
      LocalTestOptions lo;
      lo.connectivity = conn;
      const MergeLevel m = merge_level(grey.view(), bodies, cand[0], {}, kDvox, lo);
      ASSERT_GT(m.level, 0);
      if (conn == Connectivity::c26) level26 = m.level;
      EXPECT_LE(m.level, level26);
      EXPECT_TRUE(test_contact_at(grey.view(), bodies, cand[0], {}, kDvox, std::uint16_t(m.level - 1), lo));
      EXPECT_FALSE(test_contact_at(grey.view(), bodies, cand[0], {}, kDvox, std::uint16_t(m.level), lo));
      for (int t = 8000; t < 30000; t += 997)
        EXPECT_EQ(test_contact_at(grey.view(), bodies, cand[0], {}, kDvox, std::uint16_t(t), lo), m.level > t) << t;
    }
  }
}

// ------------------------------------------------------------------------------------------ third particle ----
// A's arm along x (axis z = 0), B's along y (axis z = d + gap); C vertical at (x, y) = (d, d): it touches A at
// (d, d/2, 0) and B at (d/2, d, d + gap). With a box of 2 d around the A–B candidate, C's domain links A and B
// when C's voxels are not set apart; with C as a neighbour the verdict is A–B's own.
struct Triple {
  synth::Scene scene;
  std::vector<ContactBody> bodies;
  ContactCandidate ab;
};
Triple triple_scene(double gap_vox) {
  Triple T;
  const double v = kVox, d = kShape.d_mm;
  synth::SceneParticle A, B, C;
  A.id = 0, B.id = 1, C.id = 2;
  // rods: A along x through the origin, B along y at height d + gap, C along z through (d, d)
  A.R = Eigen::Matrix3d::Identity();
  B.R << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  C.R << 0, 0, 1, 0, 1, 0, -1, 0, 0;
  B.centre_mm = Eigen::Vector3d(0, 0, d + gap_vox * v);
  C.centre_mm = Eigen::Vector3d(d, d, 0.5 * (d + gap_vox * v));
  T.scene.shapes = {rod_shape()};
  T.scene.volume.voxel_mm = v;
  T.scene.particles = {A, B, C};
  const index_t n = 48;
  const Eigen::Vector3d mid = Eigen::Vector3d(0.5 * d, 0.5 * d, 0.5 * (d + gap_vox * v));
  T.scene.volume.origin_mm = mid - Eigen::Vector3d::Constant(0.5 * double(n - 1) * v);
  T.scene.volume.shape = {n, n, n};
  T.bodies = truth_bodies(T.scene);
  CandidateSearchOptions so;
  so.max_axis_distance_d = 1.34;
  for (const auto& c : find_contact_candidates(T.bodies, so))
    if (c.a == 0 && c.b == 1) T.ab = c;
  return T;
}

TEST(Contacts, ThirdParticleCannotFakeOrHideAContact) {
  for (double gap : {3.0, 0.0}) {
    const Triple T = triple_scene(gap);
    synth::TruthParams tp;
    tp.near_gap_vox = 3.5;
    const synth::Truth truth = synth::compute_truth(T.scene, tp);
    // the truth: C touches A and B (gap ≤ 0.05), A–B at `gap`
    double gac = 1e9, gbc = 1e9, gab = 1e9;
    for (const auto& k : truth.pairs) {
      if (k.a == 0 && k.b == 2) gac = std::min(gac, k.gap_vox);
      if (k.a == 1 && k.b == 2) gbc = std::min(gbc, k.gap_vox);
      if (k.a == 0 && k.b == 1) gab = std::min(gab, k.gap_vox);
    }
    ASSERT_LT(std::abs(gac), 0.05);
    ASSERT_LT(std::abs(gbc), 0.05);
    ASSERT_NEAR(gab, gap, 1e-6);
    ASSERT_NEAR(T.ab.gap_vox, gap, 1e-6);
    const auto rp = render_params(1.0, 0.05, 21);
    const auto grey = synth::render_slab(T.scene, rp, 0, T.scene.volume.shape.nz);
    const std::int64_t tc = contrast_threshold(rp.background_level, rp.particle_level);
    LocalTestOptions lo;
    lo.box_d = 2.0;
    const auto nb = contact_neighbours(T.bodies, T.ab, kDvox, lo);
    ASSERT_EQ(nb, std::vector<index_t>{2});
    const MergeLevel with_c = merge_level(grey.view(), T.bodies, T.ab, nb, kDvox, lo);
    EXPECT_EQ(with_c.level > tc, gap == 0.0) << "gap " << gap;
    // Control: C's voxels left to a and b (no neighbour list, nothing dropped as unowned) — C then links them.
    LocalTestOptions blind = lo;
    blind.max_unowned_vox = 100;
    const MergeLevel without = merge_level(grey.view(), T.bodies, T.ab, {}, kDvox, blind);
    EXPECT_GT(without.level, tc) << "the control must see the bridge through C";
    // the paper's box (0.6 d) with C known: the same verdict
    const MergeLevel small = merge_level(grey.view(), T.bodies, T.ab, contact_neighbours(T.bodies, T.ab, kDvox), kDvox);
    EXPECT_EQ(small.level > tc, gap == 0.0);
  }
}

// ------------------------------------------------------------------------------------------ volume border ----
TEST(Contacts, BoxAtTheVolumeBorderIsClippedNotAnError) {
  for (double gap : {0.0, 2.0}) {
    const PairScene inner = pair_scene(90.0, gap, 7);
    const auto rp = render_params(1.0, 0.0, 4);
    const std::int64_t tc = contrast_threshold(rp.background_level, rp.particle_level);
    CandidateSearchOptions so;
    so.max_axis_distance_d = 1.3;
    const auto bodies = truth_bodies(inner.scene);
    const auto cand = find_contact_candidates(bodies, so);
    ASSERT_EQ(cand.size(), 1u);
    const auto grey = synth::render_slab(inner.scene, rp, 0, inner.scene.volume.shape.nz);
    const MergeLevel full = merge_level(grey.view(), bodies, cand[0], {}, kDvox);
    EXPECT_EQ(full.level > tc, gap == 0.0);
    // crops of the same volume whose faces pass 1 voxel beyond the candidate point, on each side in x, y and z
    const Eigen::Vector3d p = cand[0].point_vox;
    const index_t n = grey.nz();
    for (int axis = 0; axis < 3; ++axis)
      for (int side = 0; side < 2; ++side) {
        const index_t c = std::llround(p[axis]);
        index_t lo[3] = {0, 0, 0}, len[3] = {n, n, n};  // (x, y, z)
        if (side == 0)
          lo[axis] = c - 1, len[axis] = n - (c - 1);
        else
          len[axis] = c + 2;
        const auto view = grey.view().crop({lo[2], lo[1], lo[0]}, {len[2], len[1], len[0]});
        const MergeLevel m = merge_level(view, bodies, cand[0], {}, kDvox);
        EXPECT_TRUE(m.clipped);
        EXPECT_LT(m.box_voxels, full.box_voxels);
        EXPECT_EQ(m.level > tc, gap == 0.0) << "axis " << axis << " side " << side;
      }
    // a view that does not hold the box at all: no contact, no exception
    const auto far = grey.view().crop({0, 0, 0}, {3, 3, 3});
    EXPECT_EQ(merge_level(far, bodies, cand[0], {}, kDvox).level, -1);
  }
}

// -------------------------------------------------------------------------------------------------- wall ----
TEST(Contacts, ParticleAtTheTubeWallTouchingOrOneVoxelAway) {
  for (double gap : {0.0, 1.0, 0.0, 1.0}) {
    static int round = 0;
    const bool tilted = round++ >= 2;
    synth::Scene s;
    s.shapes = {kShape};
    s.volume.voxel_mm = kVox;
    const double rin = 60 * kVox, rout = 64 * kVox, h = kShape.arm_half_length_mm(), r = kShape.radius_mm();
    s.tubes = {z_tube(rin / kVox, rout / kVox)};
    synth::SceneParticle p;
    // arm 0 radial (+x), its cap touching the wall (or gap voxels short); tilted: the arm at 30° to the radius
    const Eigen::Vector3d u = tilted ? Eigen::Vector3d(std::cos(0.5), 0, std::sin(0.5)) : Eigen::Vector3d::UnitX();
    std::mt19937_64 rng(5);
    p.R = rotation_with_axis(u, 0, rng);
    // centre such that the cap centre is at radius rin − r − gap
    p.centre_mm = Eigen::Vector3d(rin - r - gap * kVox, 0, 0) - h * u;
    s.particles = {p};
    const index_t n = 40;
    const Eigen::Vector3d c_mm(rin - 0.5 * gap * kVox, 0, (h * u).z() + p.centre_mm.z());
    s.volume.origin_mm = c_mm - Eigen::Vector3d::Constant(0.5 * double(n - 1) * kVox);
    s.volume.shape = {n, n, n};
    const synth::Truth truth = synth::compute_truth(s);
    double gw = 1e9;
    for (const auto& k : truth.pairs)
      if (k.b == synth::kWallId) gw = std::min(gw, k.gap_vox);
    ASSERT_NEAR(gw, gap, 1e-6);
    const TubeFit tf = z_tube_fit(s);
    const auto bodies = truth_bodies(s);
    CandidateSearchOptions so;
    so.max_axis_distance_d = 1.3;
    const auto wc = find_wall_candidates(bodies, tf, so);
    ASSERT_EQ(wc.size(), 1u);
    EXPECT_EQ(wc[0].b, kContactWall);
    EXPECT_EQ(wc[0].arm_a, 0);
    EXPECT_NEAR(wc[0].gap_vox, gap, 1e-6);
    EXPECT_NEAR((wc[0].point_vox - s.volume.to_vox(c_mm)).norm(), 0, 1e-6);
    for (double blur : {0.5, 1.0}) {
      const auto rp = render_params(blur, 0.1, 8);
      const auto grey = synth::render_slab(s, rp, 0, n);
      const std::int64_t tc = contrast_threshold(rp.background_level, rp.particle_level);
      const MergeLevel m = merge_level(grey.view(), bodies, wc[0], {}, kDvox, {}, &tf);
      EXPECT_GT(m.seeds_b, 0);
      EXPECT_EQ(m.level > tc, gap == 0.0)
          << "gap " << gap << " blur " << blur << " tilted " << tilted << " level " << fraction_of(m.level, rp);
      ContactOptions co;
      co.search = so;
      const auto all = detect_contacts(grey.view(), bodies, kDvox, tf, co);
      ASSERT_EQ(all.size(), 1u);
      EXPECT_EQ(all[0].id_b, kContactWall);
      EXPECT_EQ(all[0].box_level, m.level);
      EXPECT_EQ(all[0].level, gap <= co.max_model_gap_vox ? m.level : -1);  // the 1-voxel clearance fails the model
    }
  }
  // a wall candidate without the tube is a parameter error
  ContactCandidate w;
  w.b = kContactWall;
  std::vector<ContactBody> one{ContactBody{0, {0, 0, 0}, 5, {ArmSegment{}}}};
  const Volume<std::uint16_t> g(Shape{8, 8, 8});
  EXPECT_THROW(merge_level(g.view(), one, w, {}, 10.0), ParameterError);
}

// A sphere (d = 10 voxels) and a hexapod's arm (pointing down, upright or tilted 30°) resting on a drawn floor
// (the wall's grey, 34000), touching it or 1, 2, 3 voxels above it: the floor candidate (id_b = floor, normal into
// the floor, the gap of the model), the box test's verdict at the contrast threshold (contact iff touching, blur
// σ ≤ 1 voxel, noise 10 %), detect_contacts with the floor, and the floor in the sweep and contacts.csv.
TEST(Contacts, SphereAndArmOnTheFloorTouchingOrApart) {
  const StarShape sphere = StarShape::sphere(kDvox * kVox);
  for (int kind = 0; kind < 3; ++kind)
    for (double gap : {0.0, 1.0, 2.0, 3.0}) {
      synth::Scene s;
      s.shapes = {kind == 0 ? sphere : kShape};
      s.volume.voxel_mm = kVox;
      s.floor = synth::Floor{0.0, 12 * kVox};
      synth::SceneParticle p;
      const double r = kShape.radius_mm(), h = kShape.arm_half_length_mm();
      Eigen::Vector3d low_mm;  // the lowest point of the solid
      if (kind == 0) {
        p.centre_mm = Eigen::Vector3d(0.1, -0.2, r + gap * kVox);
        low_mm = p.centre_mm - Eigen::Vector3d(0, 0, r);
      } else {  // arm 1 (−column 0) down, upright or tilted by 30°
        const double tilt = kind == 1 ? 0.0 : 30.0 * kDeg;
        const Eigen::Vector3d down(std::sin(tilt), 0.0, -std::cos(tilt));
        std::mt19937_64 rng(11);
        p.R = rotation_with_axis(-down, 0, rng);
        p.centre_mm = Eigen::Vector3d(0.1, -0.2, r + gap * kVox) - h * down;
        low_mm = p.centre_mm + h * down - Eigen::Vector3d(0, 0, r);
      }
      s.particles = {p};
      const index_t n = 36;
      s.volume.shape = {n, n, n};
      s.volume.origin_mm = Eigen::Vector3d(low_mm.x(), low_mm.y(), 0.0) - Eigen::Vector3d::Constant(17.3 * kVox);
      synth::TruthParams tp;
      tp.near_gap_vox = 4;
      const synth::Truth truth = synth::compute_truth(s, tp);
      double gf = 1e9;
      for (const auto& k : truth.pairs)
        if (k.b == synth::kFloorId) gf = std::min(gf, k.gap_vox);
      ASSERT_NEAR(gf, gap, 1e-6);
      FloorFit ff;
      ff.z_vox = s.volume.to_vox(Eigen::Vector3d::Zero()).z();
      const auto bodies = truth_bodies(s);
      CandidateSearchOptions so;
      so.max_axis_distance_d = 1.4;  // 3 voxels = 0.3 d: still a candidate
      const auto fc = find_floor_candidates(bodies, ff, so);
      ASSERT_EQ(fc.size(), 1u) << kind << " gap " << gap;
      EXPECT_EQ(fc[0].b, kContactFloor);
      EXPECT_EQ(fc[0].arm_a, kind == 0 ? 0 : 1);
      EXPECT_EQ(fc[0].arm_b, -1);
      EXPECT_NEAR(fc[0].gap_vox, gap, 1e-6);
      EXPECT_NEAR((fc[0].normal - Eigen::Vector3d(0, 0, -1)).norm(), 0, 1e-12);
      const Eigen::Vector3d mid = s.volume.to_vox(low_mm) - Eigen::Vector3d(0, 0, 0.5 * gap);
      EXPECT_NEAR((fc[0].point_vox - mid).norm(), 0, 1e-6);
      if (gap != 1.0) EXPECT_EQ(find_floor_candidates(bodies, ff).empty(), gap > 1.0);  // 1.1 d: within 1 voxel
      for (double blur : {0.5, 1.0}) {
        const auto rp = render_params(blur, 0.1, 8);
        const auto grey = synth::render_slab(s, rp, 0, n);
        const std::int64_t tc = contrast_threshold(rp.background_level, rp.particle_level);
        const MergeLevel m = merge_level(grey.view(), bodies, fc[0], {}, kDvox, {}, nullptr, &ff);
        EXPECT_GT(m.seeds_a, 0);
        EXPECT_GT(m.seeds_b, 0);
        std::printf("floor kind %d gap %.0f blur %.1f: merge level %.3f of the contrast\n", kind, gap, blur,
                    fraction_of(m.level, rp));
        EXPECT_EQ(m.level > tc, gap == 0.0) << "kind " << kind << " gap " << gap << " blur " << blur << " level "
                                            << fraction_of(m.level, rp);
        if (gap == 0.0 || gap == 1.0) {  // the reference test at one threshold agrees
          EXPECT_EQ(test_contact_at(grey.view(), bodies, fc[0], {}, kDvox, std::uint16_t(tc), {}, nullptr, &ff),
                    m.level > tc);
        }
        ContactOptions co;
        co.search = so;
        const auto all = detect_contacts(grey.view(), bodies, kDvox, std::nullopt, co, ff);
        ASSERT_EQ(all.size(), 1u);
        EXPECT_EQ(all[0].id_b, kContactFloor);
        EXPECT_EQ(all[0].box_level, m.level);
        EXPECT_EQ(all[0].level, gap <= co.max_model_gap_vox ? m.level : -1);
        const std::vector<std::int64_t> ts{tc};
        const auto sw = sweep_thresholds(all, 1, ts);
        EXPECT_EQ(sw[0].floor_contacts, gap == 0.0 ? 1 : 0);
        EXPECT_EQ(sw[0].wall_contacts, 0);
        EXPECT_EQ(sw[0].contacts, 0);
        if (gap == 0.0) {
          EXPECT_DOUBLE_EQ(sw[0].mean_z_with_walls, 1.0);
          const std::string csv = contacts_csv(all, ts, 0);
          EXPECT_NE(csv.find("\n0,floor,"), std::string::npos) << csv;
          EXPECT_NE(csv.find(",0.0000,0.0000,-1.0000,"), std::string::npos) << csv;
          EXPECT_EQ(contact_numbers(all, 1, tc), std::vector<int>{1});
          EXPECT_EQ(contact_numbers(all, 1, tc, false), std::vector<int>{0});
        }
      }
    }
  // a floor candidate without the floor is a parameter error
  ContactCandidate f;
  f.b = kContactFloor;
  std::vector<ContactBody> one{ContactBody{0, {0, 0, 0}, 5, {ArmSegment{}}}};
  const Volume<std::uint16_t> g(Shape{8, 8, 8});
  EXPECT_THROW(merge_level(g.view(), one, f, {}, 10.0), ParameterError);
}

// ------------------------------------------------------------------------------------ thresholds and output ----
TEST(Contacts, ThresholdRangeBySupportSweepAndCsv) {
  // Four bodies in a column: 0 at the bottom (resting on the floor), 1 on 0, 2 on 1, 3 beside 2 (held from below by
  // 1 at a lower level); contacts hand-made with merge levels.
  auto body = [](std::int64_t id, double z) {
    ContactBody b;
    b.id = id;
    b.centre_vox = {50, 50, z};
    b.radius_vox = 5;
    b.arms = {ArmSegment{b.centre_vox, b.centre_vox + Eigen::Vector3d(0, 0, -20)},
              ArmSegment{b.centre_vox, b.centre_vox + Eigen::Vector3d(0, 0, 20)}};
    return b;
  };
  std::vector<ContactBody> B{body(10, 22), body(11, 60), body(12, 100), body(13, 101)};
  auto contact = [](index_t a, index_t b, double z, std::int64_t level) {
    Contact c;
    c.a = a, c.b = b, c.id_a = 10 + a, c.id_b = b == kContactWall ? kContactWall : 10 + b;
    c.point_vox = {50, 50, z};
    c.normal = {0, 0, 1};
    c.level = level;
    return c;
  };
  std::vector<Contact> C{contact(0, 1, 41, 24000), contact(1, 2, 80, 22000), contact(1, 3, 82, 19000),
                         contact(2, 3, 100.5, 25000),  // beside: not below 3's centre by the margin? 100.5 < 101
                         contact(0, kContactWall, 30, 23000)};
  SupportRule rule;
  rule.floor_z_vox = 0;
  // 0 is not eligible (its lowest point, 22 − 20 − 5 = −3, is within d of the floor); 1: 24000 (from 0, below);
  // 2: 22000; 3: max(19000, 25000) = 25000 (100.5 lies below 101). t_max = min − 1 = 21999.
  const ThresholdRange r = contact_threshold_range(C, B, 10.0, 16000, rule);
  EXPECT_EQ(r.eligible, 3);
  EXPECT_EQ(r.max, 21999);
  EXPECT_EQ(r.min, 2 * 16000 - 21999);
  // a margin of 1 voxel: contact 2–3 no longer supports 3: its support is 19000
  rule.support_margin_vox = 1.0;
  EXPECT_EQ(contact_threshold_range(C, B, 10.0, 16000, rule).max, 18999);
  // 2 of 3 eligible bodies need to keep support: the second-smallest support level − 1
  rule.support_fraction = 2.0 / 3.0;
  EXPECT_EQ(contact_threshold_range(C, B, 10.0, 16000, rule).max, 21999);
  // never below the median
  EXPECT_EQ(contact_threshold_range(C, B, 10.0, 23000, SupportRule{}).max, 23000);
  // sweep
  const std::vector<std::int64_t> ts{r.min, 16000, 21999, 24000};
  const auto sw = sweep_thresholds(C, 4, ts);
  ASSERT_EQ(sw.size(), 4u);
  EXPECT_EQ(sw[1].contacts, 4);
  EXPECT_EQ(sw[1].wall_contacts, 1);
  EXPECT_DOUBLE_EQ(sw[1].mean_z, 2.0);
  EXPECT_DOUBLE_EQ(sw[1].mean_z_with_walls, 9.0 / 4);
  EXPECT_EQ(sw[2].contacts, 3);  // 1–3 (19000) lost
  EXPECT_EQ(sw[3].contacts, 1);  // only 2–3 (25000)
  EXPECT_EQ(sw[3].wall_contacts, 0);
  EXPECT_EQ(contact_numbers(C, 4, 21999), (std::vector<int>{2, 2, 2, 1}));  // 0: 1 + the wall
  EXPECT_EQ(contact_numbers(C, 4, 21999, false), (std::vector<int>{1, 2, 2, 1}));
  // csv: rows holding at the primary threshold (21999), holds_at lists the thresholds
  const std::string csv = contacts_csv(C, ts, 2);
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "id_a,id_b,x,y,z,nx,ny,nz,arm_a,arm_b,gap_vox,level,holds_at,box_level,gap_sd_vox,p_touch");
  std::vector<std::string> rows;
  while (std::getline(in, line)) rows.push_back(line);
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_EQ(rows[0], "10,11,50.0000,50.0000,41.0000,0.0000,0.0000,1.0000,-1,-1,0.0000,24000," + std::to_string(r.min) +
                         "|16000|21999,-1,nan,nan");  // hand-built: σ and p not measured
  EXPECT_EQ(rows[3].substr(0, 8), "10,wall,");
  const std::string every = contacts_csv(C, ts, 3, true);  // every candidate, whatever the primary
  EXPECT_EQ(std::count(every.begin(), every.end(), '\n'), 6);
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 5);
  test::TempDir dir;
  write_contacts_csv(dir / "contacts.csv", C, ts, 2);
  std::ifstream f(dir / "contacts.csv");
  std::stringstream all;
  all << f.rdbuf();
  EXPECT_EQ(all.str(), csv);
  EXPECT_THROW(write_contacts_csv(dir / "no_such_dir" / "contacts.csv", C, ts, 2), ResourceError);
  EXPECT_THROW(contacts_csv(C, ts, 9), ParameterError);
  EXPECT_THROW(contrast_threshold(100, 50), ParameterError);
  EXPECT_EQ(contrast_threshold(6000, 26000), 21000);
  EXPECT_EQ(contrast_threshold(6000, 26000, 0.5), 16000);
}

// ----------------------------------------------------------------------------------------- a poured packing ----
// data-synthetic/pour-a3.3 (30 DEM hexapods in a tube, blur 1, noise 10 %), the TRUE poses: every contact of the
// truth found at the contrast threshold, no false contact at gap ≥ 1 voxel; the streamed pass equals the in-memory,
// one thread equals several.
TEST(Contacts, PouredPackingAgainstItsTruth) {
  const std::filesystem::path dir = std::filesystem::path(CT_SOURCE_DIR) / "data-synthetic" / "pour-a3.3";
  const synth::Scene s = synth::read_scene(dir / "scene.json");
  const synth::Truth truth = synth::compute_truth(s);
  auto reader = io::open_volume(dir / "volume.raw");
  const Volume<std::uint16_t> grey = io::read_slab_u16(*reader, 0, reader->info().shape.nz);
  const auto bodies = truth_bodies(s);
  const double d_vox = s.shapes[0].d_mm / s.volume.voxel_mm;
  TubeFit tf;
  tf.axis_point_vox = s.volume.to_vox(s.tubes[0].axis_point_mm);
  tf.axis_dir = s.tubes[0].axis_dir;
  tf.inner_radius_vox = s.tubes[0].inner_radius_mm / s.volume.voxel_mm;
  tf.outer_radius_vox = s.tubes[0].outer_radius_mm / s.volume.voxel_mm;
  tf.spacing = Spacing::isotropic(s.volume.voxel_mm);
  const ContactOptions opt;  // the global mode (100× the time of the local test) is compared in bench_contacts
  const auto contacts = detect_contacts(grey.view(), bodies, d_vox, tf, opt);
  const auto streamed = detect_contacts(*reader, bodies, d_vox, tf, opt, 8);
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  const auto serial = detect_contacts(grey.view(), bodies, d_vox, tf);
  omp_set_num_threads(threads);
  ASSERT_EQ(serial.size(), contacts.size());
  for (std::size_t i = 0; i < contacts.size(); ++i) EXPECT_EQ(serial[i].level, contacts[i].level) << i;
  ASSERT_EQ(streamed.size(), contacts.size());
  for (std::size_t i = 0; i < contacts.size(); ++i) {
    EXPECT_EQ(streamed[i].level, contacts[i].level) << i;
  }
  const synth::RenderParams rp;  // the default levels, as data-synthetic renders
  const std::int64_t tc = contrast_threshold(rp.background_level, rp.particle_level);
  const std::int64_t median = otsu_threshold(grey.view());
  int tp = 0, fn = 0, fp_far = 0, fp_near = 0, near_median = 0, near_contrast = 0;
  for (const auto& k : truth.pairs) {
    const bool wall = k.b < 0;
    if (k.b == synth::kFloorId) continue;
    const auto it = std::find_if(contacts.begin(), contacts.end(), [&](const Contact& c) {
      return c.id_a == k.a && (wall ? c.id_b == kContactWall : c.id_b == k.b) &&
             (c.point_vox - k.point_vox).norm() < d_vox;
    });
    const bool found = it != contacts.end() && it->holds(tc);
    if (k.gap_vox <= 0) {
      found ? ++tp : ++fn;
      if (!found) std::printf("missed %ld-%ld gap %.3f\n", long(k.a), long(k.b), k.gap_vox);
    } else if (found) {
      (k.gap_vox >= 1.0 ? fp_far : fp_near)++;
      if (k.gap_vox >= 1.0) std::printf("false %ld-%ld gap %.3f\n", long(k.a), long(k.b), k.gap_vox);
    }
    if (it != contacts.end() && k.gap_vox > 0 && k.gap_vox < 1.0) {  // the box test alone at either threshold
      near_median += it->box_level > median;
      near_contrast += it->box_level > tc;
    }
  }
  std::printf("pour-a3.3: %d true contacts found, %d missed; false: %d at gap >= 1, %d at 0 < gap < 1 (the box "
              "test alone: %d at the contrast threshold, %d at the median, Otsu %ld)\n",
              tp, fn, fp_far, fp_near, near_contrast, near_median, long(median));
  EXPECT_GT(near_median, near_contrast);  // the median calls more of the sub-voxel near misses contacts
  EXPECT_LE(fp_near, near_contrast);      // and the model gap removes some of those the contrast threshold calls
  EXPECT_GE(tp, 75);
  EXPECT_EQ(fn, 0);
  EXPECT_EQ(fp_far, 0);
}

}  // namespace

// In the corner where the floor meets the tube wall: a sphere resting on the floor, 2 voxels short of the wall. The
// wall candidate's box (made large enough to hold the floor) must not find the sphere joined to the wall through the
// floor's bright voxels: the floor owns them (left out), so the verdict is "no contact"; touching the wall it is one.
TEST(Contacts, NoWallContactThroughTheFloorInTheCorner) {
  const StarShape sphere = StarShape::sphere(kDvox * kVox);
  for (double gap : {2.0, 0.0}) {
    synth::Scene s;
    s.shapes = {sphere};
    s.volume.voxel_mm = kVox;
    const double rin = 60 * kVox, rout = 64 * kVox, r = sphere.radius_mm();
    s.tubes = {z_tube(rin / kVox, rout / kVox)};
    s.floor = synth::Floor{0.0, 8 * kVox};
    synth::SceneParticle p;
    p.centre_mm = Eigen::Vector3d(rin - r - gap * kVox, 0.1 * kVox, r);  // on the floor
    s.particles = {p};
    const index_t n = 32;
    s.volume.origin_mm = Eigen::Vector3d(rin - 16 * kVox, -16 * kVox, -9.3 * kVox);
    s.volume.shape = {n, n, n};
    const TubeFit tf = z_tube_fit(s);
    FloorFit ff;
    ff.z_vox = s.volume.to_vox(Eigen::Vector3d::Zero()).z();
    const auto bodies = truth_bodies(s);
    CandidateSearchOptions so;
    so.max_axis_distance_d = 1.4;
    const auto wc = find_wall_candidates(bodies, tf, so);
    ASSERT_EQ(wc.size(), 1u);
    LocalTestOptions lo;
    lo.box_d = 1.4;  // the box reaches 7 voxels down from the sphere's centre: into the floor
    const auto rp = render_params(1.0, 0.1, 8);
    const auto grey = synth::render_slab(s, rp, 0, n);
    const std::int64_t tc = contrast_threshold(rp.background_level, rp.particle_level);
    const MergeLevel m = merge_level(grey.view(), bodies, wc[0], {}, kDvox, lo, &tf, &ff);
    EXPECT_GT(m.seeds_a, 0);
    EXPECT_GT(m.seeds_b, 0);
    std::printf("corner: wall gap %.0f, merge level %.3f of the contrast\n", gap, fraction_of(m.level, rp));
    EXPECT_EQ(m.level > tc, gap == 0.0) << "gap " << gap << " level " << fraction_of(m.level, rp);
  }
}

// Spheres of other sizes (polydisperse, at their fitted radii): a candidate by the surface gap, whatever the radii.
// Radii 3.75 and 6.25 voxels touching (centre distance 10): the axis distance exceeds 1.1 × the thinner d (8.25),
// the surface gap is within the tolerance (1.1 − 1) × 7.5 = 0.75 voxel (0.74 a candidate, 0.76 not). Equal bodies
// keep the rule they had: axis distance < 1.1 d.
TEST(Contacts, SpheresOfOtherSizesAreCandidatesByTheirSurfaceGap) {
  auto sphere = [](std::int64_t id, Eigen::Vector3d c, double r) {
    return ContactBody{id, c, r, {ArmSegment{c, c}}};
  };
  for (double gap : {0.0, 0.5, 0.74, 0.76, 2.0}) {
    const std::vector<ContactBody> B{sphere(0, {20, 20, 20}, 3.75), sphere(1, {20 + 10 + gap, 20, 20}, 6.25)};
    const auto c = find_contact_candidates(B);
    EXPECT_EQ(c.size(), gap < 0.75 ? 1u : 0u) << "gap " << gap;
    if (!c.empty()) {
      EXPECT_NEAR(c[0].gap_vox, gap, 1e-9);
    }
  }
  for (double dist : {10.9, 11.1}) {
    const std::vector<ContactBody> B{sphere(0, {20, 20, 20}, 5), sphere(1, {20 + dist, 20, 20}, 5)};
    EXPECT_EQ(find_contact_candidates(B).size(), dist < 11 ? 1u : 0u) << "distance " << dist;
  }
}

// The container's own contrast (judge_containers_on_own_contrast): each wall / floor contact's verdict level scaled by
// (q − b) / (min(q, c) − b); particle contacts, contacts failing the model (level −1), containers at least as dense
// as the particles and ones fainter than kMinContainerContrast keep their levels.
TEST(Contacts, ContainerLevelsScaledByTheirOwnContrast) {
  auto contact = [](std::int64_t b, std::int64_t level) {
    Contact c;
    c.b = c.id_b = b;
    c.level = c.box_level = level;
    return c;
  };
  std::vector<Contact> cs{contact(kContactWall, 13000), contact(kContactFloor, 13000), contact(3, 13000),
                          contact(kContactWall, -1)};
  ContrastLevels lv;
  lv.background = 6000;
  lv.particle = 26000;
  lv.wall = 14000;   // 0.4 of the contrast
  lv.floor = 34000;  // denser than the particles
  EXPECT_NEAR(lv.fraction(lv.wall), 0.4, 1e-12);
  const auto [w, f] = judge_containers_on_own_contrast(cs, lv);
  EXPECT_TRUE(w);
  EXPECT_FALSE(f);
  EXPECT_EQ(cs[0].level, 6000 + 7000 * 20000 / 8000);  // 23 500
  EXPECT_EQ(cs[0].box_level, 13000);
  EXPECT_EQ(cs[1].level, 13000);
  EXPECT_EQ(cs[2].level, 13000);
  EXPECT_EQ(cs[3].level, -1);
  // too faint a container (0.1 of the contrast), unknown levels: nothing scaled
  lv.wall = 8000;
  lv.floor = std::numeric_limits<double>::quiet_NaN();
  std::vector<Contact> c2{contact(kContactWall, 7000), contact(kContactFloor, 7000)};
  EXPECT_EQ(judge_containers_on_own_contrast(c2, lv), std::make_pair(false, false));
  EXPECT_EQ(c2[0].level, 7000);
  EXPECT_EQ(c2[1].level, 7000);
}

// A tube LESS dense than the particles (wall grey at 0.3, 0.4, 0.6 of the particle contrast above the air), an arm
// touching it or 1 voxel away (blur σ 0.5 and 1 voxel, noise 10 %): the raw box level of the touching arm lies below
// the contrast threshold (the darker material caps it — the wall contact would never hold); judged on the wall's own
// contrast it holds. The box alone cannot reject the 1-voxel gap here (the brighter particle's blurred edge fills the
// gap to 0.8–0.97 of the wall's contrast, as a 1D blurred two-step profile predicts): the model gap does.
TEST(Contacts, WallLessDenseThanTheParticlesJudgedOnItsOwnContrast) {
  for (double wf : {0.3, 0.4, 0.6})
    for (double gap : {0.0, 1.0}) {
      synth::Scene s;
      s.shapes = {kShape};
      s.volume.voxel_mm = kVox;
      const double rin = 60 * kVox, rout = 64 * kVox, h = kShape.arm_half_length_mm(), r = kShape.radius_mm();
      s.tubes = {z_tube(rin / kVox, rout / kVox)};
      synth::SceneParticle p;
      std::mt19937_64 rng(7);
      p.R = rotation_with_axis(Eigen::Vector3d::UnitX(), 0, rng);
      p.centre_mm = Eigen::Vector3d(rin - r - gap * kVox - h, 0, 0);
      s.particles = {p};
      const index_t n = 40;
      const Eigen::Vector3d c_mm(rin - 0.5 * gap * kVox, 0, 0);
      s.volume.origin_mm = c_mm - Eigen::Vector3d::Constant(0.5 * double(n - 1) * kVox);
      s.volume.shape = {n, n, n};
      const TubeFit tf = z_tube_fit(s);
      const auto bodies = truth_bodies(s);
      for (double blur : {0.5, 1.0}) {
        auto rp = render_params(blur, 0.1, 11);
        rp.wall_level = rp.background_level + wf * (rp.particle_level - rp.background_level);
        const auto grey = synth::render_slab(s, rp, 0, n);
        const std::int64_t tc = contrast_threshold(rp.background_level, rp.particle_level);
        auto all = detect_contacts(grey.view(), bodies, kDvox, tf);
        ASSERT_EQ(all.size(), 1u);
        ASSERT_EQ(all[0].id_b, kContactWall);
        if (gap == 0.0) EXPECT_LE(all[0].box_level, tc) << "wf " << wf << " blur " << blur;
        ContrastLevels lv;
        lv.background = rp.background_level;
        lv.particle = rp.particle_level;
        lv.wall = rp.wall_level;
        EXPECT_TRUE(judge_containers_on_own_contrast(all, lv).first);
        EXPECT_EQ(all[0].holds(tc), gap == 0.0) << "wf " << wf << " gap " << gap << " blur " << blur;
        std::printf("wall at %.1f of the contrast, gap %.0f, blur %.1f: box level %.3f of the wall's contrast\n", wf, gap,
                    blur, (double(all[0].box_level) - rp.background_level) / (rp.wall_level - rp.background_level));
      }
    }
}

// gap_sd_vox's first-order propagation against a Monte Carlo: poses drawn from their covariances, the candidate's gap
// recomputed from the moved bodies (find_contact_candidates, then the same arm pair), its spread compared.
TEST(ContactUncertainty, GapSigmaMatchesSampledPoses) {
  std::mt19937_64 rng(11);
  const StarShape shape = StarShape::hexapod(1.0, 3.3);
  Pose pa, pb;
  pa.centre_vox = {20, 20, 20};
  pa.R = test::random_rotation(rng);
  pb.R = test::random_rotation(rng);
  // b placed so that one of its arms comes near one of a's: its centre along a random direction, then pushed until
  // the smallest surface gap is 0.05 voxel
  const Eigen::Vector3d u = Eigen::Vector3d(0.3, 0.8, 0.5).normalized();
  auto gap_at = [&](double s) {
    pb.centre_vox = pa.centre_vox + s * u;
    const ContactBody a = body_from_pose(0, pa, shape, 0.1), b = body_from_pose(1, pb, shape, 0.1);
    const ContactBody both[2] = {a, b};
    double g = 1e9;
    for (const auto& c : find_contact_candidates(both)) g = std::min(g, c.gap_vox);
    return g;
  };
  double lo = 5, hi = 40;
  for (int i = 0; i < 60; ++i) (gap_at(0.5 * (lo + hi)) < 0.05 ? lo : hi) = 0.5 * (lo + hi);
  ASSERT_NEAR(gap_at(hi), 0.05, 1e-3);
  // covariances: any positive definite ones (translations ~0.05 voxel, rotations ~0.2°, correlated)
  auto random_cov = [&](double st, double sw) {
    Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Random();
    Eigen::Matrix<double, 6, 1> s;
    s << st, st, st, sw, sw, sw;
    const Eigen::Matrix<double, 6, 6> M = s.asDiagonal() * A;
    return PoseCovariance(M * M.transpose() / 6.0);
  };
  ContactBody a = body_from_pose(0, pa, shape, 0.1), b = body_from_pose(1, pb, shape, 0.1);
  a.pose_cov = random_cov(0.05, 0.2 * M_PI / 180);
  b.pose_cov = random_cov(0.03, 0.3 * M_PI / 180);
  const ContactBody both[2] = {a, b};
  const auto cands = find_contact_candidates(both);
  ASSERT_FALSE(cands.empty());
  const ContactCandidate c0 = *std::min_element(cands.begin(), cands.end(), [](const auto& x, const auto& y) {
    return x.gap_vox < y.gap_vox;
  });
  ASSERT_GT(c0.gap_sd_vox, 0.01);
  // Monte Carlo: t, ω ~ N(0, C) per body; the body moved rigidly about its centre; the same arm pair's gap
  const Eigen::LLT<Eigen::Matrix<double, 6, 6>> La(a.pose_cov), Lb(b.pose_cov);
  std::normal_distribution<double> n01;
  auto moved = [&](const ContactBody& k, const Eigen::LLT<Eigen::Matrix<double, 6, 6>>& L) {
    Eigen::Matrix<double, 6, 1> z;
    for (int i = 0; i < 6; ++i) z[i] = n01(rng);
    const Eigen::Matrix<double, 6, 1> x = L.matrixL() * z;
    const Eigen::Vector3d w = x.tail<3>();
    const Eigen::Matrix3d R = w.norm() > 0 ? Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix()
                                           : Eigen::Matrix3d::Identity();
    ContactBody m = k;
    for (ArmSegment& s : m.arms) {
      s.p0 = k.centre_vox + x.head<3>() + R * (s.p0 - k.centre_vox);
      s.p1 = k.centre_vox + x.head<3>() + R * (s.p1 - k.centre_vox);
    }
    return m;
  };
  double sum = 0, sum2 = 0;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    const ContactBody ma = moved(a, La), mb = moved(b, Lb);
    const ArmSegment& sa = ma.arms[std::size_t(c0.arm_a)];
    const ArmSegment& sb = mb.arms[std::size_t(c0.arm_b)];
    const double g = closest_points_segments(sa.p0, sa.p1, sb.p0, sb.p1).distance - ma.radius_vox - mb.radius_vox;
    sum += g, sum2 += g * g;
  }
  const double mc = std::sqrt(sum2 / n - (sum / n) * (sum / n));
  std::printf("gap σ: first order %.5f, Monte Carlo %.5f voxel (gap %.3f)\n", c0.gap_sd_vox, mc, c0.gap_vox);
  EXPECT_NEAR(c0.gap_sd_vox / mc, 1.0, 0.06);  // 4000 samples: ±2.2 % standard error of σ
  // a sphere's radius variance adds as it should: two spheres, centres exact, radii σ 0.1 and 0.2
  ContactBody s1, s2;
  s1.id = 0, s2.id = 1;
  s1.centre_vox = {0, 0, 0}, s2.centre_vox = {10.05, 0, 0};
  s1.radius_vox = s2.radius_vox = 5;
  s1.arms = {ArmSegment{s1.centre_vox, s1.centre_vox}};
  s2.arms = {ArmSegment{s2.centre_vox, s2.centre_vox}};
  s1.radius_var_vox2 = 0.01, s2.radius_var_vox2 = 0.04;
  s1.pose_cov.topLeftCorner<3, 3>() = 0.0025 * Eigen::Matrix3d::Identity();
  const ContactBody spheres[2] = {s1, s2};
  const auto sc = find_contact_candidates(spheres);
  ASSERT_EQ(sc.size(), 1u);
  EXPECT_NEAR(sc[0].gap_sd_vox, std::sqrt(0.01 + 0.04 + 0.0025), 1e-12);
  // a centre–radius covariance: δg = −n·δc_a − δr_a for a (n = +x), so + 2 Cov(c_x, r); for b − 2 Cov
  ContactBody t1 = s1, t2 = s2;
  t1.centre_radius_cov_vox2 = {0.001, 0.5, 0.5};  // only the component along n counts
  t2.centre_radius_cov_vox2 = {0.003, 0.0, 0.0};
  t2.pose_cov.topLeftCorner<3, 3>() = 0.0025 * Eigen::Matrix3d::Identity();
  const ContactBody spheres2[2] = {t1, t2};
  const auto sc2 = find_contact_candidates(spheres2);
  ASSERT_EQ(sc2.size(), 1u);
  EXPECT_NEAR(sc2[0].gap_sd_vox, std::sqrt(0.01 + 0.04 + 0.0025 + 0.0025 + 2 * 0.001 - 2 * 0.003), 1e-12);
}

TEST(ContactUncertainty, TouchProbability) {
  // σ = 0: the sign of the gap
  EXPECT_EQ(touch_probability(-0.01, 0, 1), 1.0);
  EXPECT_EQ(touch_probability(0.01, 0, 1), 0.0);
  EXPECT_TRUE(std::isnan(touch_probability(0.0, std::numeric_limits<double>::quiet_NaN(), 1)));
  // by hand: g = 0, σ = 0.05, G = 1: N = 1/(√(2π) 0.05) = 7.9788; apart = (Φ(20) − Φ(0)) / 1 = 0.5
  EXPECT_NEAR(touch_probability(0.0, 0.05, 1.0), 7.978845608 / (7.978845608 + 0.5), 1e-8);
  // g = 0.1 (2σ): N = 7.9788 e^{−2} = 1.07982; apart = Φ(18) − Φ(−2) = 0.97725
  EXPECT_NEAR(touch_probability(0.1, 0.05, 1.0), 1.0798193 / (1.0798193 + 0.9772499), 1e-6);
  // monotone in the gap, symmetric limits
  double last = 1.0;
  for (double g = -0.3; g <= 0.3; g += 0.01) {
    const double p = touch_probability(g, 0.05, 1.0);
    EXPECT_LE(p, last + 1e-15);
    last = p;
  }
  EXPECT_GT(touch_probability(-0.3, 0.05, 1.0), 0.99);  // 6σ inside: both hypotheses unlikely, touching 100× more
  EXPECT_LT(touch_probability(0.3, 0.05, 1.0), 1e-6);
}

TEST(ContactUncertainty, ContactNumberRangeOverTheUndecidablePairs) {
  // four bodies; six candidates at threshold t = 100 (σ 0.05: undecidable for |g| ≤ 0.1)
  auto k = [](index_t a, index_t b, double g, std::int64_t image, double sd = 0.05) {
    Contact c;
    c.a = a, c.b = b, c.id_a = a, c.id_b = b;
    c.gap_vox = g, c.gap_sd_vox = sd;
    c.image_level = image;
    c.level = g <= 0.3 ? image : -1;  // the verdict's model gap
    c.p_touch = touch_probability(g, sd, 1.0);
    return c;
  };
  const std::vector<Contact> cs = {
      k(0, 1, -0.2, 200),          // sure: holds, 4σ inside
      k(0, 2, 0.05, 200),          // undecidable, holds
      k(1, 2, 0.2, 200),           // holds by the verdict, the poses place it apart
      k(1, 3, 0.05, 50),           // the image rules it out
      k(2, 3, 0.5, 200),           // apart and not held (gap > 0.3)
      k(0, kContactWall, -0.01, 200),  // a wall contact, undecidable
  };
  EXPECT_TRUE(cs[0].sure(100));
  EXPECT_TRUE(cs[1].undecidable(100) && cs[1].possible(100) && !cs[1].sure(100));
  EXPECT_TRUE(cs[2].holds(100) && !cs[2].possible(100));
  EXPECT_FALSE(cs[3].possible(100));
  const ContactNumberRange r = contact_number_range(cs, 4, 100);
  EXPECT_DOUBLE_EQ(r.mean_z, 2.0 * 3 / 4);       // three particle pairs hold
  EXPECT_DOUBLE_EQ(r.mean_z_min, 2.0 * 1 / 4);   // one sure
  EXPECT_DOUBLE_EQ(r.mean_z_max, 2.0 * 2 / 4);   // sure + undecidable
  EXPECT_EQ(r.undecidable, 1);
  const double e = 2.0 * (cs[0].p_touch + cs[1].p_touch + cs[2].p_touch + cs[4].p_touch) / 4;
  EXPECT_NEAR(r.mean_z_expected, e, 1e-12);
  const ContactNumberRange w = contact_number_range(cs, 4, 100, true);
  EXPECT_DOUBLE_EQ(w.mean_z, (2.0 * 3 + 1) / 4);
  EXPECT_DOUBLE_EQ(w.mean_z_min, 2.0 / 4);
  EXPECT_DOUBLE_EQ(w.mean_z_max, (2.0 * 2 + 1) / 4);
  EXPECT_EQ(w.undecidable, 2);
  // σ unknown: the verdict in every reading
  std::vector<Contact> u = cs;
  for (Contact& c : u) c.gap_sd_vox = std::numeric_limits<double>::quiet_NaN(), c.p_touch = NAN;
  const ContactNumberRange ru = contact_number_range(u, 4, 100);
  EXPECT_DOUBLE_EQ(ru.mean_z_min, ru.mean_z);
  EXPECT_DOUBLE_EQ(ru.mean_z_max, ru.mean_z);
  EXPECT_EQ(ru.unknown_sd, 4);  // the image holds for four of the five particle pairs
}
