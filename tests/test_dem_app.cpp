// `ct dem --shear-mm` end to end: a small sphere bed poured, then sheared in the split tube under a piston; a scene
// is written at each requested displacement, with the top tube moved by exactly that displacement (the commanded
// one, to the last time step) and every particle inside the tube part it sits in.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "ct/synth/scene.hpp"
#include "testutil.hpp"

using namespace ct;

namespace {
using test::ct_cli;
}  // namespace

TEST(DemApp, ShearSnapshotsAsScenes) {
  test::TempDir tmp;
  const std::string base = "dem --shape sphere --d-mm 9.5 --count 12 --per-release 6 --tube-diameter-mm 30 "
                           "--voxel-mm 0.5 --softening 0.01 --max-time-s 3 --seed 5 --shear-plane-mm 10 ";
  std::string log;
  ASSERT_EQ(ct_cli(base + "--shear-mm 2 --shear-speed-mm-s 20 --snapshot-mm 1 2 --piston-n 0.5 --out " +
                       (tmp / "s").string(),
                   &log),
            0)
      << log;
  std::ifstream rf(tmp / "s" / "report.json");
  const nlohmann::json rep = nlohmann::json::parse(rf);
  ASSERT_EQ(rep["shear"]["snapshots"].size(), 2u);
  EXPECT_GE(rep["shear"]["force_curve_mm_n"].size(), 20u);
  // I = v √(ρ A / (G_above + piston)) at 20 mm/s: between all 12 spheres above the plane with the 0.5 N piston
  // (0.0245) and the piston alone (0.0259) — far from quasi-static, and said so.
  const double I = rep["shear"]["inertial_number"].get<double>();
  EXPECT_GE(I, 0.0244);
  EXPECT_LE(I, 0.0260);
  EXPECT_FALSE(rep["shear"]["quasi_static"].get<bool>());
  const double R = 15.0, plane = 10.0, r = 4.75;
  for (int k = 0; k < 2; ++k) {
    const double s_mm = k + 1.0;
    EXPECT_EQ(rep["shear"]["snapshots"][k]["displacement_mm"].get<double>(), s_mm);
    const synth::Scene sc = synth::read_scene(tmp / "s" / ("shear_" + std::to_string(k) + ".json"));
    ASSERT_EQ(sc.particles.size(), 12u);
    EXPECT_EQ(sc.meta.value("modulus_softening", -1.0), 0.01);  // the poses depend on it: recorded with them
    EXPECT_EQ(sc.meta.value("shear_plane_mm", -1.0), plane);      // what ct stress needs for the regions
    EXPECT_EQ(sc.meta.value("shear_displacement_mm", -1.0), s_mm);
    EXPECT_EQ(sc.meta["shear_direction_xy"], nlohmann::json::array({1.0, 0.0}));
    ASSERT_EQ(sc.tubes.size(), 2u);  // bottom and top tube
    EXPECT_NEAR(sc.tubes[0].axis_point_mm.x(), 0.0, 1e-12);
    EXPECT_NEAR(sc.tubes[1].axis_point_mm.x(), s_mm, 1e-3) << k;
    EXPECT_GT(sc.contacts.size(), 10u);
    // one volume geometry for the whole series (a rendered series has one shape), covering the top tube's travel
    const synth::Scene first = synth::read_scene(tmp / "s" / "shear_0.json");
    EXPECT_EQ(sc.volume.shape, first.volume.shape);
    EXPECT_EQ(sc.volume.origin_mm, first.volume.origin_mm);
    EXPECT_GE(sc.volume.origin_mm.x() + double(sc.volume.shape.nx) * sc.volume.voxel_mm,
              sc.tubes[1].axis_point_mm.x() + sc.tubes[1].outer_radius_mm);
    for (const auto& p : sc.particles) {
      const Eigen::Vector3d c = p.centre_mm;
      const double cx = c.z() > plane ? s_mm : 0.0;  // the tube part holding the centre
      EXPECT_LT(std::hypot(c.x() - cx, c.y()), R - r + 0.2) << "snapshot " << k << " particle " << p.id;
    }
  }
  EXPECT_EQ(ct_cli(base + "--shear-mm 2 --snapshot-mm 3 --out " + (tmp / "bad").string()), 3);  // snapshot > shear
  const synth::Scene poured = synth::read_scene(tmp / "s" / "scene.json");
  EXPECT_EQ(poured.meta.value("modulus_softening", -1.0), 0.01);
}

TEST(DemApp, SphereDefaultsAreThePapers) {
  // --shape sphere without --d-mm: the paper's 9.5 mm acrylic spheres; the release batch defaults by shape.
  test::TempDir tmp;
  ASSERT_EQ(ct_cli("dem --shape sphere --count 2 --tube-diameter-mm 30 --softening 0.01 --max-time-s 0.2 "
                   "--tube-frictionless --out " + (tmp / "s").string()),
            0);
  const synth::Scene sc = synth::read_scene(tmp / "s" / "scene.json");
  ASSERT_EQ(sc.shapes.size(), 1u);
  EXPECT_TRUE(sc.shapes[0].is_sphere());
  EXPECT_DOUBLE_EQ(sc.shapes[0].d_mm, 9.5);
}
