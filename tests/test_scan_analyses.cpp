// ct::scan_analyses on hand-built scans with answers counted by hand: distinct-neighbour Z against arm-pair counts,
// wall and per-arm counts, contacts below the threshold ignored, the cluster cut and ties, the profile's plane and
// windows, the fabric of the holding normals, NaN θ unranked, the CSV columns, bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <sstream>

#include "ct/error.hpp"
#include "ct/scan_analyses.hpp"

using namespace ct;

namespace {

// Ten particles, ids 10..19, θ = 0..9 degrees, centres at z = 2 i (i = 0..9).
std::vector<ScanParticle> ten() {
  std::vector<ScanParticle> p;
  for (int i = 0; i < 10; ++i) p.push_back({10 + i, Eigen::Vector3d(1.0 * i, 0.0, 2.0 * i), double(i)});
  return p;
}

Contact contact(std::int64_t a, std::int64_t b, int arm_a, int arm_b, Eigen::Vector3d n, std::int64_t level) {
  Contact c;
  c.id_a = a;
  c.id_b = b;
  c.arm_a = arm_a;
  c.arm_b = arm_b;
  c.normal = n;
  c.level = level;
  return c;
}

}  // namespace

TEST(ScanAnalyses, ContactNumbersClusterProfileFabric) {
  const auto p = ten();
  // threshold 100: holds iff level > 100
  const std::vector<Contact> c = {
      contact(18, 19, 0, 2, Eigen::Vector3d::UnitZ(), 200),   // 18–19 at two arm pairs: Z counts once
      contact(18, 19, 1, 3, Eigen::Vector3d::UnitZ(), 150),
      contact(19, 17, 4, 4, Eigen::Vector3d::UnitX(), 300),   // 19–17
      contact(10, 11, 0, 0, Eigen::Vector3d::UnitY(), 100),   // does not hold at 100
      contact(19, kContactWall, 5, -1, Eigen::Vector3d::UnitX(), 500),  // wall: not in Z or the fabric
  };
  const ScanAnalyses a = scan_analyses(p, c, true, 100, 8.0);
  ASSERT_EQ(a.z.size(), 10u);
  EXPECT_EQ(a.z[9], 2);  // 19: 18 and 17
  EXPECT_EQ(a.z[8], 1);
  EXPECT_EQ(a.z[7], 1);
  EXPECT_EQ(a.z[0], 0);  // 10–11 below the threshold
  EXPECT_EQ(a.z_arm_pairs[9], 3);
  EXPECT_EQ(a.z_arm_pairs[8], 2);
  EXPECT_EQ(a.z_wall[9], 1);
  EXPECT_EQ(a.arm_contacts[9][2], 1);
  EXPECT_EQ(a.arm_contacts[9][3], 1);
  EXPECT_EQ(a.arm_contacts[9][4], 1);
  EXPECT_EQ(a.arm_contacts[9][5], 1);  // the wall contact's arm
  EXPECT_EQ(a.arm_contacts[8][0], 1);
  EXPECT_EQ(a.arm_contacts[8][1], 1);
  // cuts 14 %, 10 %, 20 % of 10: floor(1.4 + ½) = 1, 1, 2 — the largest θ (id 19), then 18
  ASSERT_EQ(a.clusters.size(), 3u);
  EXPECT_EQ(a.clusters[0].stats.n_cluster, 1u);
  EXPECT_EQ(a.clusters[0].member[9], Member::cluster);
  EXPECT_EQ(a.clusters[0].member[8], Member::other);
  EXPECT_EQ(a.clusters[2].stats.n_cluster, 2u);
  EXPECT_EQ(a.clusters[2].member[8], Member::cluster);
  EXPECT_DOUBLE_EQ(a.clusters[0].stats.mean_z, 4.0 / 10.0);
  EXPECT_DOUBLE_EQ(a.clusters[0].stats.mean_z_cluster, 2.0);
  EXPECT_DOUBLE_EQ(a.clusters[0].stats.mean_z_other, 2.0 / 9.0);
  EXPECT_DOUBLE_EQ(a.clusters[0].stats.theta_sum_cluster_deg, 9.0);
  EXPECT_DOUBLE_EQ(a.clusters[0].stats.theta_total_deg, 45.0);
  ASSERT_TRUE(a.clusters[2].shape);
  // two unit masses at (8, 0, 16) and (9, 0, 18): |r|² = 1.25 each about the midpoint, along (1, 0, 2)/√5
  EXPECT_NEAR(a.clusters[2].shape->moments[0], 2.5, 1e-12);
  EXPECT_NEAR(a.clusters[2].shape->moments[2], 0.0, 1e-12);
  EXPECT_NEAR(std::abs(a.clusters[2].shape->axes.col(2).dot(Eigen::Vector3d(1, 0, 2).normalized())), 1.0, 1e-12);
  // fabric: normals z, z, x (the holding particle–particle ones)
  ASSERT_TRUE(a.fabric);
  EXPECT_EQ(a.fabric->n, 3u);
  EXPECT_NEAR(a.fabric->tensor(2, 2), 2.0 / 3.0, 1e-12);
  EXPECT_NEAR(a.fabric->tensor(0, 0), 1.0 / 3.0, 1e-12);
  EXPECT_NEAR(a.fabric->tensor(1, 1), 0.0, 1e-12);
  // profile: plane at (0 + 18)/2 = 9, windows 0.5 L = 4 voxels every 0.25 L = 2 out to ±10
  EXPECT_DOUBLE_EQ(a.shear_plane_z_vox, 9.0);
  EXPECT_DOUBLE_EQ(a.profile_window_vox, 4.0);
  ASSERT_EQ(a.profile.size(), 11u);  // −10, −8, …, 10
  EXPECT_DOUBLE_EQ(a.profile.front().z_centre, -10.0);
  // the window centred at 0: [−2, 2) about 9, z = 8 and 10 → θ 4 and 5
  EXPECT_EQ(a.profile[5].count, 2u);
  EXPECT_DOUBLE_EQ(a.profile[5].mean, 4.5);
  // CSVs
  const std::string cl = clusters_csv(p, a);
  EXPECT_EQ(cl.substr(0, cl.find('\n')),
            "id,theta_deg,z,z_arm_pairs,z_wall,arm_contacts_0,arm_contacts_1,arm_contacts_2,arm_contacts_3,"
            "arm_contacts_4,arm_contacts_5,c14,c10,c20");
  EXPECT_NE(cl.find("\n19,9.000000,2,3,1,0,0,1,1,1,1,1,1,1\n"), std::string::npos) << cl;
  const std::string pr = profile_csv(a);
  EXPECT_NE(pr.find("\n0.0000,9.0000,2,4.500000\n"), std::string::npos) << pr;
  const nlohmann::json j = scan_analyses_json(a);
  EXPECT_EQ(j["clusters"][0]["n_cluster"], 1);
  EXPECT_EQ(j["fabric"]["n"], 3);
}

TEST(ScanAnalyses, WithoutContactsAndWithUnmeasuredTheta) {
  auto p = ten();
  p[9].theta_deg = std::numeric_limits<double>::quiet_NaN();  // unranked: the top is now id 18
  ScanAnalysesParams o;
  o.cluster_percents = {20.0};
  o.shear_plane_z_vox = 0.0;
  const ScanAnalyses a = scan_analyses(p, {}, false, 0, 8.0, o);
  EXPECT_TRUE(a.z.empty());
  EXPECT_FALSE(a.fabric);
  ASSERT_EQ(a.clusters.size(), 1u);
  EXPECT_EQ(a.clusters[0].member[9], Member::unranked);
  EXPECT_EQ(a.clusters[0].stats.n_cluster, 2u);  // floor(0.2 · 9 + ½)
  EXPECT_EQ(a.clusters[0].member[8], Member::cluster);
  EXPECT_EQ(a.clusters[0].member[7], Member::cluster);
  EXPECT_TRUE(std::isnan(a.clusters[0].stats.mean_z));
  EXPECT_DOUBLE_EQ(a.shear_plane_z_vox, 0.0);
  const std::string cl = clusters_csv(p, a);
  EXPECT_NE(cl.find("\n19,,,,,,,,,,,\n"), std::string::npos) << cl;  // no θ, no contacts, unranked
  EXPECT_NE(cl.find("\n18,8.000000,,,,,,,,,,1\n"), std::string::npos) << cl;
  const nlohmann::json j = scan_analyses_json(a);
  EXPECT_TRUE(j["clusters"][0]["mean_z"].is_null());
}

TEST(ScanAnalyses, EmptyScanAndBadInput) {
  const ScanAnalyses e = scan_analyses({}, {}, true, 0, 8.0);
  EXPECT_TRUE(e.profile.empty());
  EXPECT_EQ(e.clusters.at(0).stats.n_cluster, 0u);
  EXPECT_FALSE(e.clusters.at(0).shape);
  const auto p = ten();
  const std::vector<Contact> stranger = {contact(10, 99, 0, 0, Eigen::Vector3d::UnitX(), 10)};
  EXPECT_THROW(scan_analyses(p, stranger, true, 0, 8.0), ParameterError);
  EXPECT_NO_THROW(scan_analyses(p, stranger, false, 0, 8.0));  // contacts not measured: ignored
  auto dup = p;
  dup[1].id = dup[0].id;
  EXPECT_THROW(scan_analyses(dup, {}, false, 0, 8.0), ParameterError);
  EXPECT_THROW(scan_analyses(p, {}, false, 0, 0.0), ParameterError);
  ScanAnalysesParams o;
  o.cluster_percents = {120};
  EXPECT_THROW(scan_analyses(p, {}, false, 0, 8.0, o), ParameterError);
  o = {};
  o.profile_window_L = -1;
  EXPECT_THROW(scan_analyses(p, {}, false, 0, 8.0, o), ParameterError);
  o = {};
  o.shear_plane_z_vox = std::numeric_limits<double>::infinity();
  EXPECT_THROW(scan_analyses(p, {}, false, 0, 8.0, o), ParameterError);
}

// The distinct-neighbour Z by the poses (z_min: a sure arm-pair contact, z_max: a sure or undecidable one) and the
// cluster means over them, counted by hand. σ = 0.05 voxel: undecidable for |gap| ≤ 0.1.
TEST(ScanAnalyses, ContactNumberRangeByThePoses) {
  const auto p = ten();
  auto k = [](std::int64_t a, std::int64_t b, double gap, std::int64_t image, double sd = 0.05) {
    Contact c = contact(a, b, 0, 0, Eigen::Vector3d::UnitZ(), gap <= 0.3 ? image : -1);
    c.image_level = image;
    c.gap_vox = gap;
    c.gap_sd_vox = sd;
    return c;
  };
  const std::vector<Contact> c = {
      k(18, 19, -0.2, 200),  // 18–19 sure (and again undecidable at another arm pair: still sure)
      k(18, 19, 0.0, 200),
      k(19, 17, 0.05, 200),  // 19–17 undecidable
      k(17, 16, 0.2, 200),   // 17–16 held by the verdict, apart by the poses
      k(16, 15, 0.5, 200),   // 16–15 apart, not held
      k(15, 14, -0.2, 50),   // the image rules it out
      k(14, 13, -0.3, 200, std::numeric_limits<double>::quiet_NaN()),  // σ unknown: its verdict (holds)
  };
  const ScanAnalyses a = scan_analyses(p, c, true, 100, 8.0);
  const std::vector<int> z = {0, 0, 0, 1, 1, 0, 1, 2, 1, 2};      // 18–19, 19–17, 17–16, 14–13
  const std::vector<int> zmin = {0, 0, 0, 1, 1, 0, 0, 0, 1, 1};   // 18–19, 14–13
  const std::vector<int> zmax = {0, 0, 0, 1, 1, 0, 0, 1, 1, 2};   // + 19–17
  EXPECT_EQ(a.z, z);
  EXPECT_EQ(a.z_min, zmin);
  EXPECT_EQ(a.z_max, zmax);
  // the 14 % cut of ten particles: the top one by θ (id 19) is C
  const ClusterAtCut& cut = a.clusters.front();
  EXPECT_DOUBLE_EQ(cut.stats.mean_z_cluster, 2.0);
  EXPECT_DOUBLE_EQ(cut.mean_z_cluster_range[0], 1.0);
  EXPECT_DOUBLE_EQ(cut.mean_z_cluster_range[1], 2.0);
  EXPECT_DOUBLE_EQ(cut.mean_z_other_range[0], 3.0 / 9);
  EXPECT_DOUBLE_EQ(cut.mean_z_other_range[1], 4.0 / 9);
  EXPECT_DOUBLE_EQ(cut.mean_z_range[0], 4.0 / 10);
  EXPECT_DOUBLE_EQ(cut.mean_z_range[1], 6.0 / 10);
}
