// `ct stress` end to end: analytic stress states written as a tiny hand-made scene (the paper's cross, a hydrostatic
// particle) come back in the CSVs to 1e-9; a real DEM shear's snapshots give consistent tables (torque balance,
// compression, the region counts, Σ V_i σ_i = V σ of the packing, the φ counts); bad input is refused with nothing
// written.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include <nlohmann/json.hpp>

#include "ct/particle.hpp"
#include "ct/synth/scene.hpp"
#include "testutil.hpp"

using namespace ct;
namespace fs = std::filesystem;

namespace {
using test::ct_cli;
using Row = std::map<std::string, std::string>;

// The rows of a CSV as column → cell maps; the header's names in *header.
std::vector<Row> read_csv(const fs::path& file, std::vector<std::string>* header = nullptr) {
  std::istringstream in(test::slurp(file));
  std::string line;
  std::vector<std::string> names;
  auto split = [](const std::string& s) {
    std::vector<std::string> out;
    std::stringstream ss(s);
    std::string c;
    while (std::getline(ss, c, ',')) out.push_back(c);
    if (!s.empty() && s.back() == ',') out.emplace_back();
    return out;
  };
  std::vector<Row> rows;
  if (!std::getline(in, line)) return rows;
  names = split(line);
  while (std::getline(in, line)) {
    const auto cells = split(line);
    EXPECT_EQ(cells.size(), names.size()) << file << ": " << line;
    Row r;
    for (std::size_t k = 0; k < names.size() && k < cells.size(); ++k) r[names[k]] = cells[k];
    rows.push_back(r);
  }
  if (header) *header = names;
  return rows;
}
double num(const Row& r, const std::string& col) {
  const auto it = r.find(col);
  if (it == r.end()) ADD_FAILURE() << "no column " << col;
  return it == r.end() || it->second.empty() ? NAN : std::stod(it->second);
}
const Row& row_where(const std::vector<Row>& rows, const std::string& col, const std::string& value) {
  for (const auto& r : rows)
    if (r.at(col) == value) return r;
  throw std::runtime_error("no row with " + col + " = " + value);
}
Eigen::Matrix3d sigma_of(const Row& r) {
  Eigen::Matrix3d m;
  const char* ax = "xyz";
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) m(a, b) = num(r, std::string("sigma_") + ax[a] + ax[b] + "_pa");
  return m;
}
nlohmann::json vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// The paper's cross (id 0, arms along the diagonals of the x–z plane at lever a, four equal forces at φ = 90°) and
// a hydrostatic particle (id 1, six inward radial forces); every force from a wall so it acts on that particle only
// (scene convention: force_n is on the wall by the particle, the particle feels −force_n). Tube R = 50 mm at the
// origin, the shear plane at z = 100 mm in the meta; the cross in top_back, the hydrostatic one in bottom_front.
constexpr double kA_mm = 10.0, kF_n = 3.0, kP_mm = 4.0, kFh_n = 2.0;
const Eigen::Vector3d kCross(-5, 0, 105), kHydro(5, 0, 95);
nlohmann::json analytic_scene() {
  nlohmann::json contacts = nlohmann::json::array();
  auto wall = [&](const Eigen::Vector3d& point_mm, const Eigen::Vector3d& force_on_particle) {
    contacts.push_back({{"a", 0}, {"b", synth::kWallId}, {"arm_a", 0}, {"arm_b", 0}, {"point_mm", vec(point_mm)},
                        {"normal", {1, 0, 0}}, {"force_n", vec(-force_on_particle)}, {"overlap_mm", 0.0}});
  };
  const Eigen::Vector3d u1 = Eigen::Vector3d(1, 0, 1).normalized(), u2 = Eigen::Vector3d(-1, 0, 1).normalized();
  wall(kCross + kA_mm * u1, kF_n * u2);
  wall(kCross - kA_mm * u1, -kF_n * u2);
  wall(kCross + kA_mm * u2, kF_n * u1);
  wall(kCross - kA_mm * u2, -kF_n * u1);
  for (int k = 0; k < 3; ++k)
    for (int sg : {-1, 1}) {
      Eigen::Vector3d u = Eigen::Vector3d::Zero();
      u[k] = sg;
      wall(kHydro + kP_mm * u, -kFh_n * u);
      contacts.back()["a"] = 1;
    }
  const nlohmann::json eye = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  return {{"format", "ct-scene"},
          {"version", 1},
          {"volume", {{"shape", {10, 10, 10}}, {"voxel_mm", 1.0}, {"origin_mm", {0, 0, 0}}}},
          {"shapes", {{{"kind", "hexapod"}, {"d_mm", 3.0}, {"L_mm", 30.0}}}},
          {"particles",
           {{{"id", 0}, {"shape", 0}, {"centre_mm", vec(kCross)}, {"rotation", eye}},
            {{"id", 1}, {"shape", 0}, {"centre_mm", vec(kHydro)}, {"rotation", eye}}}},
          {"tubes",
           {{{"axis_point_mm", {0, 0, 0}}, {"axis_dir", {0, 0, 1}}, {"inner_radius_mm", 50.0}, {"outer_radius_mm", 53.0}}}},
          {"contacts", contacts},
          {"meta", {{"shear_plane_mm", 100.0}}}};
}
void write_json(const fs::path& f, const nlohmann::json& j) { std::ofstream(f) << j.dump(1); }
}  // namespace

TEST(AppStress, AnalyticCrossAndHydrostaticInTheCsv) {
  test::TempDir tmp;
  write_json(tmp / "cross.json", analytic_scene());
  std::string log;
  ASSERT_EQ(ct_cli("stress " + (tmp / "cross.json").string() + " --out " + (tmp / "o").string(), &log), 0) << log;
  const double V = 1e-9 * volume_mm3(StarShape::hexapod(3.0, 30.0));  // m³
  const double s0 = 2 * kF_n * 1e-3 * kA_mm / V, P = 2 * kFh_n * 1e-3 * kP_mm / V;
  auto rel = [](double tol, double scale) { return tol * scale; };
  const auto parts = read_csv(tmp / "o" / "stress_particles.csv");
  ASSERT_EQ(parts.size(), 2u);
  const Row& c = row_where(parts, "id", "0");
  Eigen::Matrix3d want = Eigen::Matrix3d::Zero();
  want(0, 0) = -s0;
  want(2, 2) = s0;
  EXPECT_LT((sigma_of(c) - want).norm(), rel(1e-9, s0)) << sigma_of(c);
  EXPECT_NEAR(num(c, "volume_m3"), V, 1e-9 * V);
  EXPECT_NEAR(num(c, "sigma1_pa"), -s0, rel(1e-9, s0));
  EXPECT_NEAR(num(c, "sigma2_pa"), 0, rel(1e-9, s0));
  EXPECT_NEAR(num(c, "sigma3_pa"), s0, rel(1e-9, s0));
  EXPECT_NEAR(num(c, "p_pa"), 0, rel(1e-9, s0));
  EXPECT_NEAR(num(c, "q_von_mises_pa"), std::sqrt(3.0) * s0, rel(1e-9, s0));
  EXPECT_NEAR(num(c, "q_paper_pa"), 1.5 * std::sqrt(2.0) * s0, rel(1e-9, s0));
  EXPECT_NEAR(num(c, "sigma3_over_sigma1"), -1, 1e-9);
  EXPECT_EQ(c.at("wall_contacts"), "4");
  EXPECT_EQ(c.at("contacts"), "0");
  EXPECT_NEAR(num(c, "x_mm"), kCross.x(), 1e-9);
  const Row& h = row_where(parts, "id", "1");
  for (const char* k : {"sigma1_pa", "sigma2_pa", "sigma3_pa", "p_pa"}) EXPECT_NEAR(num(h, k), -P, rel(1e-9, P)) << k;
  EXPECT_NEAR(num(h, "q_paper_pa"), 0, rel(1e-9, P));
  EXPECT_NEAR(num(h, "q_von_mises_pa"), 0, rel(1e-9, P));
  EXPECT_NEAR(num(h, "sigma_xy_pa"), 0, rel(1e-9, P));
  // Regions: the cross alone in top_back, the hydrostatic particle alone in bottom_front, both in the window and all.
  const auto regs = read_csv(tmp / "o" / "stress_regions.csv");
  ASSERT_EQ(regs.size(), 6u);
  const double R = 0.05, L = 0.03, half = M_PI * R * R * L / 2;
  const Row& tb = row_where(regs, "region", "top_back");
  EXPECT_EQ(tb.at("particles"), "1");
  EXPECT_NEAR(num(tb, "volume_m3"), half, 1e-10 * half);
  EXPECT_LT((sigma_of(tb) - want * V / half).norm(), rel(1e-9, s0 * V / half));
  EXPECT_NEAR(num(tb, "sigma3_over_sigma1"), -1, 1e-9);
  EXPECT_NEAR(std::abs(num(tb, "axis3_z")), 1, 1e-9);  // tension vertical
  EXPECT_NEAR(std::abs(num(tb, "axis1_x")), 1, 1e-9);  // compression horizontal
  const Row& bf = row_where(regs, "region", "bottom_front");
  EXPECT_NEAR(num(bf, "p_pa"), -P * V / half, rel(1e-9, P * V / half));
  EXPECT_NEAR(num(bf, "q_von_mises_pa"), 0, rel(1e-9, P * V / half));
  EXPECT_EQ(row_where(regs, "region", "top_front").at("particles"), "0");
  EXPECT_EQ(row_where(regs, "region", "window4L").at("particles"), "2");
  const Row& all = row_where(regs, "region", "all");
  EXPECT_NEAR(num(all, "volume_m3"), 2 * V, 1e-9 * V);
  Eigen::Matrix3d mean = 0.5 * want;
  mean.diagonal() -= Eigen::Vector3d::Constant(0.5 * P);
  EXPECT_LT((sigma_of(all) - mean).norm(), rel(1e-9, s0 + P));
  // φ: the cross's four at 90° (last bin), the hydrostatic six at 0° (first bin); the decomposition of top_back is 0
  // until φ_th reaches 90°, then σ3/σ1 = −1 in both forms.
  const auto phi = read_csv(tmp / "o" / "stress_phi.csv");
  ASSERT_EQ(phi.size(), 6u * 18u);
  std::int64_t total = 0;
  for (const auto& r : phi)
    if (r.at("region") == "all") total += std::stoll(r.at("count"));
  EXPECT_EQ(total, 10);
  EXPECT_EQ(phi[0].at("count"), "6");
  EXPECT_EQ(phi[17].at("count"), "4");
  const auto tb_phi = [&](int bin) -> const Row& { return phi[3 * 18 + static_cast<std::size_t>(bin)]; };
  EXPECT_EQ(tb_phi(0).at("region"), "top_back");
  EXPECT_NEAR(num(tb_phi(16), "sigma3_proj_over_sigma1"), 0, 1e-12);
  EXPECT_NEAR(num(tb_phi(17), "phi_th_deg"), 90, 0);
  EXPECT_NEAR(num(tb_phi(17), "sigma3_proj_over_sigma1"), -1, 1e-9);
  EXPECT_NEAR(num(tb_phi(17), "sigma3_eigen_over_sigma1"), -1, 1e-9);
  // --no-walls: every force here is a wall's, so nothing is left
  ASSERT_EQ(ct_cli("stress " + (tmp / "cross.json").string() + " --no-walls --out " + (tmp / "nw").string(), &log), 0)
      << log;
  const auto nw = read_csv(tmp / "nw" / "stress_particles.csv");
  EXPECT_EQ(num(nw[0], "sigma_xx_pa"), 0.0);
  EXPECT_EQ(nw[0].at("wall_contacts"), "0");
  // report.json: the parameters with units, the scene's summary
  const nlohmann::json rep = nlohmann::json::parse(test::slurp(tmp / "o" / "report.json"));
  EXPECT_EQ(rep["scenes"].size(), 1u);
  EXPECT_EQ(rep["scenes"][0]["shear_plane_mm"].get<double>(), 100.0);
  EXPECT_EQ(rep["scenes"][0]["L_mm"].get<double>(), 30.0);
  EXPECT_TRUE(rep["parameters"].contains("units"));
}

TEST(AppStress, DemShearSnapshots) {
  test::TempDir tmp;
  std::string log;
  ASSERT_EQ(ct_cli("dem --shape sphere --d-mm 9.5 --count 12 --per-release 6 --tube-diameter-mm 30 --voxel-mm 0.5 "
                   "--softening 0.01 --max-time-s 3 --seed 5 --shear-plane-mm 10 --shear-mm 2 --shear-speed-mm-s 20 "
                   "--snapshot-mm 1 2 --piston-n 0.5 --out " + (tmp / "s").string(),
                   &log),
            0)
      << log;
  const std::string snaps = (tmp / "s" / "shear_0.json").string() + " " + (tmp / "s" / "shear_1.json").string();
  ASSERT_EQ(ct_cli("stress " + snaps + " --out " + (tmp / "o").string(), &log), 0) << log;
  for (int k = 0; k < 2; ++k) {
    const std::string stem = "shear_" + std::to_string(k);
    const fs::path dir = tmp / "o" / stem;
    const synth::Scene sc = synth::read_scene(tmp / "s" / (stem + ".json"));
    std::size_t ends = 0, pair_ends = 0;
    for (const auto& c : sc.contacts) ends += c.b >= 0 ? 2 : 1, pair_ends += c.b >= 0 ? 2 : 0;
    std::vector<std::string> ph, rh;
    const auto parts = read_csv(dir / "stress_particles.csv", &ph);
    const auto regs = read_csv(dir / "stress_regions.csv", &rh);
    const auto phi = read_csv(dir / "stress_phi.csv");
    for (const char* col : {"id", "x_mm", "y_mm", "z_mm", "volume_m3", "sigma_xz_pa", "sigma1_pa", "sigma3_pa", "p_pa",
                            "q_paper_pa", "q_von_mises_pa", "sigma3_over_sigma1", "theta", "contacts", "wall_contacts"})
      EXPECT_NE(std::find(ph.begin(), ph.end(), col), ph.end()) << col;
    for (const char* col : {"region", "particles", "volume_m3", "sigma_zx_pa", "sigma2_pa", "axis3_z", "p_pa",
                            "q_von_mises_pa", "sigma3_over_sigma1", "antisymmetric_norm_pa"})
      EXPECT_NE(std::find(rh.begin(), rh.end(), col), rh.end()) << col;
    ASSERT_EQ(parts.size(), sc.particles.size());
    ASSERT_EQ(regs.size(), 6u);
    // the window: symmetric to a few % (each particle nearly in torque balance), compressive
    const Row& w = row_where(regs, "region", "window4L");
    const Eigen::Matrix3d sw = sigma_of(w);
    EXPECT_LT(num(w, "antisymmetric_norm_pa"), 0.03 * sw.norm()) << sw;
    EXPECT_LT(num(w, "p_pa"), 0);
    EXPECT_LT(num(w, "sigma1_pa"), 0);
    EXPECT_GT(std::stoul(w.at("particles")), 0u);
    // the four semicircular regions are disjoint parts of the window
    std::size_t in4 = 0;
    for (const char* r : {"top_front", "top_back", "bottom_front", "bottom_back"})
      in4 += std::stoul(row_where(regs, "region", r).at("particles"));
    EXPECT_LE(in4, std::stoul(w.at("particles")));
    EXPECT_LE(std::stoul(w.at("particles")), sc.particles.size());
    // Σ V_i σ_i = V σ of the whole packing (exact identity, up to the CSV's 12 digits)
    const Row& all = row_where(regs, "region", "all");
    EXPECT_EQ(std::stoul(all.at("particles")), sc.particles.size());
    Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
    double vsum = 0, scale = 0;
    std::size_t counted = 0;
    for (const auto& p : parts) {
      sum += num(p, "volume_m3") * sigma_of(p);
      vsum += num(p, "volume_m3");
      scale += num(p, "volume_m3") * sigma_of(p).norm();
      counted += std::stoul(p.at("contacts")) + std::stoul(p.at("wall_contacts"));
    }
    EXPECT_NEAR(num(all, "volume_m3"), vsum, 1e-10 * vsum);
    EXPECT_LT((sum - num(all, "volume_m3") * sigma_of(all)).norm(), 1e-9 * scale);
    EXPECT_EQ(counted, ends);
    EXPECT_EQ(std::stoul(all.at("contact_ends")), ends);
    // φ: the histogram of the whole packing counts every contact end once
    std::size_t hist = 0;
    for (const auto& r : phi)
      if (r.at("region") == "all") hist += std::stoul(r.at("count"));
    EXPECT_EQ(hist, ends);
    EXPECT_NEAR(num(row_where(phi, "phi_th_deg", "90"), "sigma3_proj_over_sigma1"), num(all, "sigma3_over_sigma1"),
                1e-9);
    // --no-walls: only the particle–particle ends are left
    const fs::path nw = tmp / ("nw" + std::to_string(k));
    ASSERT_EQ(ct_cli("stress " + (tmp / "s" / (stem + ".json")).string() + " --no-walls --out " + nw.string(), &log),
              0)
        << log;
    EXPECT_EQ(std::stoul(row_where(read_csv(nw / "stress_regions.csv"), "region", "all").at("contact_ends")),
              pair_ends);
  }
  // one row per scene with the displacement the DEM recorded
  const auto series = read_csv(tmp / "o" / "series_stress.csv");
  ASSERT_EQ(series.size(), 2u);
  EXPECT_EQ(series[0].at("scene"), "shear_0");
  EXPECT_EQ(num(series[0], "displacement_mm"), 1.0);
  EXPECT_EQ(num(series[1], "displacement_mm"), 2.0);
  EXPECT_LT(num(series[1], "window_p_pa"), 0);
  const nlohmann::json rep = nlohmann::json::parse(test::slurp(tmp / "o" / "report.json"));
  ASSERT_EQ(rep["scenes"].size(), 2u);
  EXPECT_EQ(rep["scenes"][1]["shear_plane_mm"].get<double>(), 10.0);  // from the snapshot's meta
  EXPECT_NEAR(rep["scenes"][1]["top_axis_offset_xy_mm"][0].get<double>(), 2.0, 1e-3);  // the top tube moved
  // the pour's scene.json has no shear plane: it must be given
  EXPECT_EQ(ct_cli("stress " + (tmp / "s" / "scene.json").string() + " --out " + (tmp / "pour").string(), &log), 3);
  EXPECT_NE(log.find("--shear-plane-mm"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(tmp / "pour"));
  EXPECT_EQ(ct_cli("stress " + (tmp / "s" / "scene.json").string() + " --shear-plane-mm 10 --out " +
                       (tmp / "pour").string(),
                   &log),
            0)
      << log;
}

TEST(AppStress, BadInputIsRefusedWithNothingWritten) {
  test::TempDir tmp;
  write_json(tmp / "good.json", analytic_scene());
  nlohmann::json nf = analytic_scene();
  nf["contacts"][2].erase("force_n");
  write_json(tmp / "noforce.json", nf);
  nlohmann::json nc = analytic_scene();
  nc.erase("contacts");
  write_json(tmp / "nocontacts.json", nc);
  fs::create_directories(tmp / "other");
  write_json(tmp / "other" / "good.json", analytic_scene());
  const std::string good = (tmp / "good.json").string(), out = " --out " + (tmp / "o").string();
  struct Case {
    std::string args;
    int code;
    std::string says;
  };
  const std::vector<Case> cases{
      {good + " " + (tmp / "missing.json").string(), 2, "missing.json"},
      {(tmp / "noforce.json").string(), 2, "no contact forces"},
      {(tmp / "noforce.json").string(), 2, "contacts[2]"},
      {(tmp / "nocontacts.json").string(), 2, "no contact forces"},
      {good + " --L-mm -1", 3, "--L-mm"},
      {good + " " + (tmp / "other" / "good.json").string(), 2, "same stem"},
      {good + " --frobnicate 3", 109, "frobnicate"},
  };
  for (const auto& c : cases) {
    std::string log;
    EXPECT_EQ(ct_cli("stress " + c.args + out, &log), c.code) << c.args << "\n" << log;
    EXPECT_NE(log.find(c.says), std::string::npos) << c.args << "\n" << log;
    EXPECT_FALSE(fs::exists(tmp / "o")) << c.args;
  }
}
