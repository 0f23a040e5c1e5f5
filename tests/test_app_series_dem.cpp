// Issue 6's series validation, end to end through the command line: a DEM shear run (20 α = 3.3 hexapods poured
// into a 30 mm split cell, the top tube driven 1.5 mm at 0.5 mm/s) rendered at three strain steps with the arms bent
// by the contact forces (ct synth --bend-modulus-pa), each scan measured by ct analyze, the three processed by
// ct series. Checked against the truth of each rendered snapshot (ct synth's particles.csv: ids are the DEM's, the
// same particle in every snapshot): every particle found at every step, every track following one particle (no
// identity swap), and θ_i = |Σ|θ|_k − Σ|θ|_0| per particle against the true one. Measured when written: all 20
// tracked with their identities; θ_i at the last step median error 0.58°, correlation 0.81 with the truth (true θ_i
// up to 5°; the error is the sum of 24 bend measurements' noise).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <sstream>

#include "ct/score_analysis.hpp"
#include "testutil.hpp"

using namespace ct;

namespace {

namespace fs = std::filesystem;

double theta_sum(const FoundParticle& p) {
  double s = 0;
  for (double b : p.bend_deg.value()) s += std::abs(b);
  return s;
}

// The truth particle nearest to `c` (its index).
std::size_t nearest(const std::vector<FoundParticle>& truth, const Eigen::Vector3d& c) {
  std::size_t best = 0;
  for (std::size_t i = 1; i < truth.size(); ++i)
    if ((truth[i].centre_vox - c).norm() < (truth[best].centre_vox - c).norm()) best = i;
  return best;
}

}  // namespace

TEST(AppSeries, DemShearRunRenderedAtThreeStrainsKeepsIdentitiesAndTheta) {
  test::TempDir tmp;
  std::string log;
  ASSERT_EQ(test::ct_cli("dem --L-mm 9.9 --count 20 --per-release 10 --tube-diameter-mm 30 --voxel-mm 0.3 "
                         "--softening 0.01 --max-time-s 4 --seed 3 --shear-mm 1.5 --shear-speed-mm-s 0.5 "
                         "--shear-plane-mm 8 --snapshot-mm 0.5 1 1.5 --out " + (tmp / "dem").string(),
                         &log),
            0)
      << log;
  std::vector<std::vector<FoundParticle>> truth(3), found(3);
  std::string scans;
  for (int k = 0; k < 3; ++k) {
    const std::string s = (tmp / ("s" + std::to_string(k))).string(), a = (tmp / ("a" + std::to_string(k))).string();
    ASSERT_EQ(test::ct_cli("synth " + (tmp / "dem" / ("shear_" + std::to_string(k) + ".json")).string() + " --out " + s +
                               " --bend-modulus-pa 3e4 --blur-vox 1 --noise 0.1",
                           &log),
              0)
        << log;
    ASSERT_EQ(test::ct_cli("analyze " + s + "/volume.raw --out " + a + " --d-mm 3 --L-mm 9.9", &log), 0) << log;
    truth[k] = read_found_particles(fs::path(s) / "particles.csv");
    found[k] = read_found_particles(fs::path(a) / "particles.csv");
    ASSERT_EQ(truth[k].size(), 20u);
    ASSERT_EQ(found[k].size(), 20u) << "step " << k;
    scans += " " + a;
  }
  ASSERT_EQ(test::ct_cli("series" + scans + " --strain 0.5 1 1.5 --out " + (tmp / "ser").string(), &log), 0) << log;
  // tracks.csv: step,id,track,theta_deg,in_cluster
  std::istringstream in(test::slurp(tmp / "ser" / "tracks.csv"));
  std::string line;
  std::getline(in, line);
  ASSERT_EQ(line, "step,id,track,theta_deg,in_cluster");
  std::map<std::string, std::set<std::int64_t>> truth_of_track;
  std::vector<double> err, meas, tru;
  int rows = 0;
  while (std::getline(in, line)) {
    std::vector<std::string> c;
    std::istringstream l(line);
    for (std::string x; std::getline(l, x, ',');) c.push_back(x);
    ASSERT_GE(c.size(), 4u) << line;
    const int k = std::stoi(c[0]);
    const std::int64_t id = std::stoll(c[1]);
    const FoundParticle* f = nullptr;
    for (const auto& p : found[k]) f = p.id == id ? &p : f;
    ASSERT_NE(f, nullptr) << line;
    const std::size_t t = nearest(truth[k], f->centre_vox);
    ASSERT_LT((truth[k][t].centre_vox - f->centre_vox).norm(), 0.5) << line;  // found where the truth is
    truth_of_track[c[2]].insert(truth[k][t].id);
    ++rows;
    if (k != 2) continue;
    const FoundParticle* ref = nullptr;  // the same particle in the first snapshot (ids are the DEM's)
    for (const auto& p : truth[0]) ref = p.id == truth[k][t].id ? &p : ref;
    ASSERT_NE(ref, nullptr);
    const double th = std::abs(theta_sum(truth[k][t]) - theta_sum(*ref));
    meas.push_back(std::stod(c[3]));
    tru.push_back(th);
    err.push_back(std::abs(meas.back() - th));
  }
  EXPECT_EQ(rows, 60);
  EXPECT_EQ(truth_of_track.size(), 20u);
  for (const auto& [track, ids] : truth_of_track) EXPECT_EQ(ids.size(), 1u) << "track " << track << " swaps particles";
  ASSERT_EQ(err.size(), 20u);
  std::vector<double> e = err;
  std::sort(e.begin(), e.end());
  EXPECT_LT(e[10], 1.0) << "median θ_i error";
  double mx = 0, my = 0, sxy = 0, sxx = 0, syy = 0, max_true = 0;
  for (std::size_t i = 0; i < tru.size(); ++i) mx += tru[i] / 20, my += meas[i] / 20, max_true = std::max(max_true, tru[i]);
  for (std::size_t i = 0; i < tru.size(); ++i)
    sxy += (tru[i] - mx) * (meas[i] - my), sxx += (tru[i] - mx) * (tru[i] - mx), syy += (meas[i] - my) * (meas[i] - my);
  EXPECT_GT(max_true, 2.0);                          // the forces bent the packing visibly
  EXPECT_GT(sxy / std::sqrt(sxx * syy), 0.6);        // measured θ_i follows the true one
}
