// ct::track_particles against brute force (every partial one-to-one assignment) on small random cases and on a
// shifted chain where the greedy nearest-first matching is not optimal; ct::series_analysis on a hand-built series
// with known identities, bends, losses and arrivals.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <random>

#include "ct/error.hpp"
#include "ct/series.hpp"
#include "testutil.hpp"

using namespace ct;

namespace {

FoundParticle at(std::int64_t id, double x, double y = 0, double z = 0) {
  FoundParticle f;
  f.id = id;
  f.centre_vox = {x, y, z};
  f.bend_deg = std::array<double, 12>{};
  return f;
}

// The optimum of Σ d over matched pairs + max/2 per unmatched particle (either side), pairs only when d < max.
double brute(const std::vector<FoundParticle>& a, const std::vector<FoundParticle>& b, double max) {
  std::vector<char> used(b.size(), 0);
  std::function<double(std::size_t)> rec = [&](std::size_t i) -> double {
    if (i == a.size()) {
      double c = 0;
      for (char u : used) c += u ? 0 : 0.5 * max;
      return c;
    }
    double best = 0.5 * max + rec(i + 1);
    for (std::size_t j = 0; j < b.size(); ++j) {
      const double d = (a[i].centre_vox - b[j].centre_vox).norm();
      if (used[j] || d >= max) continue;
      used[j] = 1;
      best = std::min(best, d + rec(i + 1));
      used[j] = 0;
    }
    return best;
  };
  return rec(0);
}

double cost_of(const Tracking& t, const std::vector<FoundParticle>& a, const std::vector<FoundParticle>& b, double max) {
  double c = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    c += t.next_of_prev[i] < 0 ? 0.5 * max : (a[i].centre_vox - b[std::size_t(t.next_of_prev[i])].centre_vox).norm();
  for (int p : t.prev_of_next) c += p < 0 ? 0.5 * max : 0;
  return c;
}

}  // namespace

TEST(Series, TrackingIsTheOptimalAssignment) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> U(0, 6);
  std::uniform_int_distribution<int> N(0, 5);
  for (int trial = 0; trial < 300; ++trial) {
    std::vector<FoundParticle> a, b;
    const int na = N(rng), nb = N(rng);
    for (int i = 0; i < na; ++i) a.push_back(at(i, U(rng), U(rng), U(rng)));
    for (int j = 0; j < nb; ++j) b.push_back(at(j, U(rng), U(rng), U(rng)));
    const double max = 1.0 + 0.5 * (trial % 5);
    const Tracking t = track_particles(a, b, max);
    ASSERT_EQ(t.next_of_prev.size(), a.size());
    ASSERT_EQ(t.prev_of_next.size(), b.size());
    for (std::size_t i = 0; i < a.size(); ++i)  // consistent, one-to-one, within the limit
      if (t.next_of_prev[i] >= 0) {
        EXPECT_EQ(t.prev_of_next[std::size_t(t.next_of_prev[i])], int(i));
        EXPECT_LT((a[i].centre_vox - b[std::size_t(t.next_of_prev[i])].centre_vox).norm(), max);
      }
    EXPECT_NEAR(cost_of(t, a, b, max), brute(a, b, max), 1e-9) << "trial " << trial;
  }
}

TEST(Series, TrackingBeatsNearestFirstOnAShiftedChain) {
  // every particle moved by +0.9: nearest-first would pair 1.0 ↔ 0.9 (0.1) and leave 0.0 ↔ 1.9 (1.9)
  const std::vector<FoundParticle> a{at(0, 0.0), at(1, 1.0)}, b{at(0, 0.9), at(1, 1.9)};
  const Tracking t = track_particles(a, b, 2.0);
  EXPECT_EQ(t.next_of_prev, (std::vector<int>{0, 1}));
  EXPECT_NEAR(t.total_move_vox, 1.8, 1e-12);
  EXPECT_THROW(track_particles(a, b, 0.0), ParameterError);
  EXPECT_TRUE(track_particles({}, b, 1.0).prev_of_next == (std::vector<int>{-1, -1}));
}

TEST(Series, IdentitiesThetaAndClusterAcrossThreeScans) {
  // scan 0: ten straight particles, ids 0..9 along x (spacing 20), z = 10·i
  std::vector<FoundParticle> s0;
  for (int i = 0; i < 10; ++i) s0.push_back(at(i, 20.0 * i, 0, 10.0 * i));
  // scan 1: the same particles moved by (0.5, 0.3, −0.2), listed in reverse with new ids 100 + …, particle 7 lost,
  // particles 2 and 5 bent (θ sums 3° and 1.2°: one pair each)
  std::vector<FoundParticle> s1;
  for (int i = 9; i >= 0; --i) {
    if (i == 7) continue;
    FoundParticle f = at(100 + i, 20.0 * i + 0.5, 0.3, 10.0 * i - 0.2);
    if (i == 2) (*f.bend_deg)[0] = 3.0;
    if (i == 5) (*f.bend_deg)[4] = -1.2;
    s1.push_back(f);
  }
  // scan 2: as scan 1 plus a new particle far from everything, particle 5 straightened again
  std::vector<FoundParticle> s2 = s1;
  for (auto& f : s2)
    if (f.id == 105) (*f.bend_deg)[4] = 0;
  s2.push_back(at(500, 1000, 0, 0));
  std::vector<SeriesScan> scans{{"a", 0.0, s0, {}}, {"b", 0.1, s1, {}}, {"c", 0.2, s2, {}}};
  ScanAnalysesParams p;
  p.cluster_percents = {20.0};  // 2 of 10 (then of 9, 10 ranked)
  const Series s = series_analysis(scans, 5.0, 30.0, p);
  ASSERT_EQ(s.steps.size(), 3u);
  // step 1: tracks are the first scan's ids
  for (std::size_t j = 0; j < s1.size(); ++j) EXPECT_EQ(s.steps[1].track[j], s1[j].id - 100);
  EXPECT_EQ(s.steps[1].matched, 9u);
  EXPECT_EQ(s.steps[1].lost, 1u);
  EXPECT_EQ(s.steps[1].appeared, 0u);
  EXPECT_EQ(s.steps[2].appeared, 1u);
  EXPECT_EQ(s.steps[2].track.back(), 10);  // a fresh track id after the first scan's 0..9
  EXPECT_TRUE(std::isnan(s.steps[2].analyses.theta_deg.back()));  // no reference
  // θ_i = |Σ|θ| − Σ|θ_ref||: 3 for particle 2, 1.2 for 5 at step 1; θ_total 4.2, then 3
  EXPECT_NEAR(s.steps[1].theta_total_deg, 4.2, 1e-12);
  EXPECT_NEAR(s.steps[2].theta_total_deg, 3.0, 1e-12);
  // the cluster (20 %): step 1 = {2, 5}; step 2: {2, and the lowest id among the θ = 0 ties: 0} → half changed
  EXPECT_TRUE(std::isnan(s.steps[0].cluster_changed));
  EXPECT_NEAR(s.steps[2].cluster_changed, 0.5, 1e-12);
  // the profile plane is the first scan's mid-height (45) at every step
  EXPECT_DOUBLE_EQ(s.steps[2].analyses.shear_plane_z_vox, 45.0);
  const std::string csv = series_csv(scans, s);
  EXPECT_NE(csv.find("step,name,strain,particles,matched,lost,new,theta_total_deg,mean_z,n_c20"), std::string::npos);
  EXPECT_NE(csv.find("\n1,b,0.1,9,9,1,0,4.2,"), std::string::npos) << csv;
  const std::string tr = tracks_csv(scans, s);
  EXPECT_NE(tr.find("\n1,102,2,3,1\n"), std::string::npos) << tr;
  EXPECT_THROW(series_analysis({}, 5.0, 30.0), ParameterError);
}

// The report.json reader shared by ct series and ct slices: the values, and every broken report named with its key.
TEST(Series, AnalysisGeometryIsReadAndBrokenReportsAreNamed) {
  test::TempDir tmp;
  const auto write = [&](const std::string& text) {
    std::ofstream(tmp / "report.json") << text;
    return tmp / "report.json";
  };
  const AnalysisGeometry g = read_analysis_geometry(write(
      R"({"parameters": {"d_mm": 3, "L_mm": 9.9}, "input": {"voxel_mm_zyx": [0.4, 0.35, 0.3], "shape_zyx": [5, 6, 7]}})"));
  EXPECT_EQ(g.d_mm, 3.0);
  EXPECT_EQ(g.L_mm, 9.9);
  EXPECT_EQ(g.voxel_mm_zyx[0], 0.4);
  EXPECT_EQ(g.voxel_mm_zyx[2], 0.3);
  EXPECT_TRUE(g.shape == (Shape{5, 6, 7}));
  const auto refused = [&](const std::string& text, const std::string& word) {
    try {
      read_analysis_geometry(write(text));
      ADD_FAILURE() << text;
    } catch (const InputError& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("report.json"), std::string::npos) << m;
      EXPECT_NE(m.find(word), std::string::npos) << m;
    }
  };
  refused("{not json", "not JSON");
  refused(R"({"input": {"voxel_mm_zyx": [1, 1, 1], "shape_zyx": [1, 1, 1]}})", "parameters.d_mm");
  refused(R"({"parameters": {"d_mm": 3, "L_mm": 0}, "input": {"voxel_mm_zyx": [1, 1, 1], "shape_zyx": [1, 1, 1]}})",
          "parameters.L_mm");
  refused(R"({"parameters": {"d_mm": 3, "L_mm": 9}, "input": {"voxel_mm_zyx": [1, 1], "shape_zyx": [1, 1, 1]}})",
          "input.voxel_mm_zyx");
  refused(R"({"parameters": {"d_mm": 3, "L_mm": 9}, "input": {"voxel_mm_zyx": [1, -1, 1], "shape_zyx": [1, 1, 1]}})",
          "input.voxel_mm_zyx");
  refused(R"({"parameters": {"d_mm": 3, "L_mm": 9}, "input": {"voxel_mm_zyx": [1, 1, 1], "shape_zyx": [1, 0, 1]}})",
          "input.shape_zyx");
  refused(R"({"parameters": {"d_mm": 3, "L_mm": 9}, "input": {"voxel_mm_zyx": [1, 1, 1]}})", "input.shape_zyx");
  EXPECT_THROW(read_analysis_geometry(tmp / "none" / "report.json"), InputError);
}
