// `ct synth` end to end: the volume it writes is the renderer's, the truth files list the scene's particles, and a
// re-run from the written scene reproduces the volume bit for bit.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <sstream>

#include "ct/io/reader.hpp"
#include "ct/synth/render.hpp"
#include "testutil.hpp"

using namespace ct;

namespace {
using test::ct_cli;
}  // namespace

TEST(AppSynth, RandomSceneVolumeAndTruth) {
  test::TempDir tmp;
  std::string log;
  ASSERT_EQ(ct_cli("synth --random 3 --size 80 --d-mm 1 --L-mm 3 --voxel-mm 0.1 --blur-vox 1 --noise 0.1 --seed 9 --out " +
                       (tmp / "a").string(),
                   &log),
            0)
      << log;
  const auto scene = synth::read_scene(tmp / "a" / "scene.json");
  ASSERT_EQ(scene.particles.size(), 3u);
  const auto vol = std::get<Volume<std::uint16_t>>(io::read_volume(tmp / "a" / "volume.raw"));
  synth::RenderParams rp;
  rp.blur_sigma_vox = 1;
  rp.noise_sigma = 0.1 * (rp.particle_level - rp.background_level);
  rp.seed = 9;
  const auto expect = synth::render_slab(scene, rp, 0, 80);
  ASSERT_EQ(vol.shape(), expect.shape());
  EXPECT_TRUE(std::equal(vol.begin(), vol.end(), expect.begin()));
  EXPECT_DOUBLE_EQ(vol.spacing().x_mm, 0.1);

  std::ifstream csv(tmp / "a" / "particles.csv");
  std::string line;
  int rows = -1;
  while (std::getline(csv, line)) ++rows;
  EXPECT_EQ(rows, 3);

  ASSERT_EQ(ct_cli("synth " + (tmp / "a" / "scene.json").string() +
                       " --blur-vox 1 --noise 0.1 --seed 9 --volume-name v.tif --out " + (tmp / "b").string(),
                   &log),
            0)
      << log;
  const auto again = std::get<Volume<std::uint16_t>>(io::read_volume(tmp / "b" / "v.tif"));
  EXPECT_TRUE(std::equal(again.begin(), again.end(), vol.begin()));
}

// --bend-modulus-pa: the arms bent by the scene's contact forces (synth::with_cantilever_bends) — the truth's bend
// angles are zero without it, grow as 1/E with it; a negative modulus is refused.
TEST(AppSynth, BendsFromTheContactForces) {
  test::TempDir tmp;
  const std::string scene = std::string(CT_SOURCE_DIR) + "/data-synthetic/pour-a3.3/scene.json";
  std::string log;
  auto split = [](const std::string& line) {
    std::vector<std::string> c;
    std::istringstream l(line);
    for (std::string x; std::getline(l, x, ',');) c.push_back(x);
    return c;
  };
  auto theta = [&](const std::string& dir) {  // the truth's theta_sum column
    std::istringstream in(test::slurp(tmp / dir / "particles.csv"));
    std::string line;
    std::getline(in, line);
    const auto h = split(line);
    const std::size_t col = std::size_t(std::find(h.begin(), h.end(), "theta_sum") - h.begin());
    std::vector<double> t;
    while (std::getline(in, line)) t.push_back(std::stod(split(line).at(col)));
    return t;
  };
  ASSERT_EQ(ct_cli("synth " + scene + " --out " + (tmp / "a").string(), &log), 0) << log;
  ASSERT_EQ(ct_cli("synth " + scene + " --out " + (tmp / "b").string() + " --bend-modulus-pa 2e4", &log), 0) << log;
  ASSERT_EQ(ct_cli("synth " + scene + " --out " + (tmp / "c").string() + " --bend-modulus-pa 4e4", &log), 0) << log;
  const auto a = theta("a"), b = theta("b"), c = theta("c");
  ASSERT_EQ(a.size(), 30u);
  ASSERT_EQ(b.size(), 30u);
  double sa = 0, sb = 0, sc = 0;
  for (std::size_t i = 0; i < 30; ++i) sa += a[i], sb += b[i], sc += c[i];
  EXPECT_LT(sa, 1e-6);
  EXPECT_GT(sb, 30 * 1.0);               // degrees of bending in a packing under gravity at E = 20 kPa
  EXPECT_NEAR(sc / sb, 0.5, 0.05);       // linear theory: half the bend at twice the modulus
  EXPECT_NE(ct_cli("synth " + scene + " --out " + (tmp / "d").string() + " --bend-modulus-pa -1", &log), 0);
  EXPECT_NE(log.find("--bend-modulus-pa"), std::string::npos) << log;
}

TEST(AppSynth, BadArgumentsExitNonZeroNamingThem) {
  test::TempDir tmp;
  std::string log;
  EXPECT_EQ(ct_cli("synth --out " + (tmp / "x").string(), &log), 3);
  EXPECT_NE(log.find("scene"), std::string::npos) << log;
  EXPECT_EQ(ct_cli("synth " + (tmp / "none.json").string() + " --out " + (tmp / "x").string(), &log), 2);
  EXPECT_NE(log.find("none.json"), std::string::npos) << log;
  EXPECT_EQ(ct_cli("synth --random 2 --size 64 --d-mm 1 --L-mm 3 --voxel-mm 0.1 --blur-vox -1 --out " +
                       (tmp / "x").string(),
                   &log),
            3);
  EXPECT_FALSE(test::fs::exists(tmp / "x" / "volume.raw"));
}

// --wall-fraction puts the tube and floor at that fraction of the particle contrast above the background (a container
// less dense than the particles): the volume is the renderer's with that wall level, report.json records the levels;
// a negative or non-finite fraction is refused naming the option, nothing written.
TEST(AppSynth, WallFractionSetsTheContainersGrey) {
  test::TempDir tmp;
  std::string log;
  const std::string scene = std::string(CT_SOURCE_DIR) + "/data-synthetic/pour-a3.3/scene.json";
  ASSERT_EQ(ct_cli("synth " + scene + " --wall-fraction 0.4 --blur-vox 1 --seed 2 --out " + (tmp / "a").string(), &log),
            0)
      << log;
  const auto vol = std::get<Volume<std::uint16_t>>(io::read_volume(tmp / "a" / "volume.raw"));
  synth::RenderParams rp;
  rp.blur_sigma_vox = 1;
  rp.seed = 2;
  rp.wall_level = rp.background_level + 0.4 * (rp.particle_level - rp.background_level);
  const auto sc = synth::read_scene(scene);
  const auto expect = synth::render_slab(sc, rp, 0, sc.volume.shape.nz);
  ASSERT_EQ(vol.shape(), expect.shape());
  EXPECT_TRUE(std::equal(vol.begin(), vol.end(), expect.begin()));
  std::ifstream rj(tmp / "a" / "report.json");
  std::stringstream ss;
  ss << rj.rdbuf();
  EXPECT_NE(ss.str().find("\"wall_level\": " + std::to_string(int(rp.wall_level))), std::string::npos) << ss.str();
  for (const char* bad : {"-0.5", "nan"}) {
    EXPECT_EQ(ct_cli("synth " + scene + " --wall-fraction " + bad + " --out " + (tmp / "b").string(), &log), 3) << bad;
    EXPECT_NE(log.find("--wall-fraction"), std::string::npos) << log;
    EXPECT_FALSE(test::fs::exists(tmp / "b" / "volume.raw"));
  }
}
