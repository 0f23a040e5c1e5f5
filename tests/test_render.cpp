// Tests of the scene file (synth/scene) and the renderer (synth/render).
#include <gtest/gtest.h>

#include <omp.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <numbers>
#include <set>
#include <random>

#include "ct/error.hpp"
#include "ct/particle.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/scene.hpp"
#include "testutil.hpp"

namespace {

using namespace ct;
using namespace ct::synth;
constexpr double kPi = std::numbers::pi;

Eigen::Matrix3d random_rotation(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n;
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

// One particle of `shape` at the middle of a cube volume just large enough, voxel 0.3 mm.
Scene single(const StarShape& shape, double voxel_mm, std::uint64_t seed) {
  Scene s;
  s.shapes = {shape};
  const index_t n = static_cast<index_t>(std::ceil(bounding_radius_mm(shape) * 2 / voxel_mm)) + 6;
  s.volume.shape = {n, n, n};
  s.volume.voxel_mm = voxel_mm;
  s.volume.origin_mm = Eigen::Vector3d(-0.5 * (n - 1) * voxel_mm, -0.5 * (n - 1) * voxel_mm, -0.5 * (n - 1) * voxel_mm);
  SceneParticle p;
  p.id = 0;
  p.shape = 0;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  p.centre_mm = Eigen::Vector3d(u(rng), u(rng), u(rng)) * voxel_mm;  // off-grid
  p.R = random_rotation(seed);
  if (seed == 0) {  // the lattice-aligned worst case: arms along the voxel axes, centre on a voxel centre
    p.R.setIdentity();
    p.centre_mm = s.volume.to_mm(Eigen::Vector3d::Constant(double(n / 2)));
  }
  s.particles = {p};
  return s;
}

double sum(const Volume<float>& v) {
  double s = 0;
  for (float x : v) s += x;
  return s;
}

// ---------------------------------------------------------------------------------------------- scene file ----

Scene rich_scene() {
  Scene s;
  s.volume.shape = {40, 50, 60};
  s.volume.voxel_mm = 0.25;
  s.volume.origin_mm = {-7.0, -6.0, 1.5};
  s.shapes = {StarShape::hexapod(3, 10), StarShape::sphere(4)};
  ct::StarShape cross;
  cross.d_mm = 1;
  cross.L_mm = 5;
  cross.arms = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}};
  s.shapes.push_back(cross);
  SceneParticle a;
  a.id = 3;
  a.shape = 0;
  a.centre_mm = {0.1, 0.2, 5.3};
  a.R = random_rotation(1);
  a.bends.assign(6, ArmBend{});
  a.bends[2] = {7.5, {0, 0, 1}, 0.5};
  a.bends[5] = {-3.0, {1, 0, 0}, 0.0};
  SceneParticle b;
  b.id = 9;
  b.shape = 1;
  b.centre_mm = {2, -1, 4};
  s.particles = {a, b};
  Tube t;
  t.axis_point_mm = {0.05, -0.1, 0};
  t.inner_radius_mm = 5.5;
  t.outer_radius_mm = 6.0;
  t.extent_mm = std::make_pair(-1.0, 20.0);
  s.tubes = {t};
  s.floor = Floor{1.0, 0.5};
  SceneContact c;
  c.a = 3;
  c.b = 9;
  c.arm_a = 1;
  c.arm_b = -1;
  c.point_mm = {1, 2, 3};
  c.normal = {0, 0, 1};
  c.force_n = {0.1, 0.2, -3};
  c.overlap_mm = 0.01;
  SceneContact w = c;
  w.b = kWallId;
  w.arm_b = 0;
  s.contacts = {c, w};
  s.meta = {{"generator", "test"}, {"strain", 0.25}};
  return s;
}

TEST(Scene, RoundTrip) {
  test::TempDir tmp;
  Scene s = rich_scene();
  write_scene(tmp / "scene.json", s);
  EXPECT_FALSE(std::filesystem::exists(tmp / "scene.json.tmp"));
  Scene r = read_scene(tmp / "scene.json");
  EXPECT_EQ(r.volume.shape, s.volume.shape);
  EXPECT_EQ(r.volume.voxel_mm, s.volume.voxel_mm);
  EXPECT_EQ(r.volume.origin_mm, s.volume.origin_mm);
  ASSERT_EQ(r.shapes.size(), 3u);
  EXPECT_EQ(r.shapes[0].n_arms(), 6);
  EXPECT_TRUE(r.shapes[1].is_sphere());
  EXPECT_EQ(r.shapes[2].n_arms(), 4);
  EXPECT_EQ(r.shapes[2].arms[3], Eigen::Vector3d(0, -1, 0));
  ASSERT_EQ(r.particles.size(), 2u);
  EXPECT_EQ(r.particles[0].id, 3);
  EXPECT_EQ(r.particles[0].centre_mm, s.particles[0].centre_mm);
  EXPECT_LT((r.particles[0].R - s.particles[0].R).cwiseAbs().maxCoeff(), 1e-15);
  ASSERT_EQ(r.particles[0].bends.size(), 6u);
  EXPECT_EQ(r.particles[0].bends[2].tip_angle_deg, 7.5);
  EXPECT_EQ(r.particles[0].bends[2].start_mm, 0.5);
  EXPECT_EQ(r.particles[0].bends[5].bend_dir_body, Eigen::Vector3d(1, 0, 0));
  EXPECT_TRUE(r.particles[0].bends[0].straight());
  EXPECT_TRUE(r.particles[1].bends.empty());
  ASSERT_EQ(r.tubes.size(), 1u);
  ASSERT_TRUE(r.tubes[0].extent_mm.has_value());
  EXPECT_EQ(r.tubes[0].extent_mm->second, 20.0);
  ASSERT_TRUE(r.floor.has_value());
  EXPECT_EQ(r.floor->thickness_mm, 0.5);
  ASSERT_EQ(r.contacts.size(), 2u);
  EXPECT_EQ(r.contacts[1].b, kWallId);
  EXPECT_EQ(r.contacts[0].force_n, s.contacts[0].force_n);
  EXPECT_EQ(r.meta["strain"], 0.25);
  // a second write of what was read is byte-identical
  write_scene(tmp / "again.json", r);
  std::ifstream f1(tmp / "scene.json"), f2(tmp / "again.json");
  std::string t1((std::istreambuf_iterator<char>(f1)), {}), t2((std::istreambuf_iterator<char>(f2)), {});
  EXPECT_EQ(t1, t2);
}

TEST(Scene, BadFilesNameFileAndKey) {
  test::TempDir tmp;
  auto expect_error = [&](const std::string& text, const std::string& key) {
    std::ofstream(tmp / "bad.json") << text;
    try {
      read_scene(tmp / "bad.json");
      ADD_FAILURE() << "no error for " << key;
    } catch (const InputError& e) {
      std::string m = e.what();
      EXPECT_NE(m.find("bad.json"), std::string::npos) << m;
      EXPECT_NE(m.find(key), std::string::npos) << m;
    }
  };
  nlohmann::json good = scene_to_json(rich_scene());
  expect_error("{ not json", "bad.json");
  {
    auto j = good;
    j.erase("volume");
    expect_error(j.dump(), "volume");
  }
  {
    auto j = good;
    j["particles"][0]["rotation"][0][0] = 2.0;
    expect_error(j.dump(), "particles[0].rotation");
  }
  {
    auto j = good;
    j["particles"][1]["shape"] = 7;
    expect_error(j.dump(), "particles[1].shape");
  }
  {
    auto j = good;
    j["particles"][0]["bends"][0]["bend_dir_body"] = {0, 1, 0};  // arm 2 is ±y: not perpendicular
    expect_error(j.dump(), "particles[0].bends[0].bend_dir_body");
  }
  {
    auto j = good;
    j["shapes"][0]["L_mm"] = 1.0;
    expect_error(j.dump(), "shapes[0].L_mm");
  }
  {
    auto j = good;
    j["tubes"][0]["outer_radius_mm"] = 1.0;
    expect_error(j.dump(), "tubes[0]");
  }
  {
    auto j = good;
    j["contacts"][0]["b"] = 1234;
    expect_error(j.dump(), "contacts[0].b");
  }
  {
    auto j = good;
    j["volume"]["voxel_mm"] = "x";
    expect_error(j.dump(), "volume.voxel_mm");
  }
  {
    auto j = good;
    j["particles"][1]["id"] = 3;
    expect_error(j.dump(), "particles[1].id");
  }
  EXPECT_THROW(read_scene(tmp / "missing.json"), InputError);
}

TEST(Scene, VoxelMapping) {
  Scene s = rich_scene();
  Eigen::Vector3d v = s.volume.to_vox({-7.0 + 0.25 * 3, -6.0 + 0.25 * 2, 1.5 + 0.25 * 1});
  EXPECT_NEAR((v - Eigen::Vector3d(3, 2, 1)).norm(), 0, 1e-12);
  EXPECT_NEAR((s.volume.to_mm(v) - Eigen::Vector3d(-6.25, -5.5, 1.75)).norm(), 0, 1e-12);
}

// The exact distance to a bent arm against dense sampling of its centreline.
TEST(Scene, BentArmDistanceAgainstSampling) {
  StarShape sh = StarShape::hexapod(2, 22);  // h = 10
  ArmBend b{35.0, Eigen::Vector3d(0, 0.6, 0.8), 2.0};
  ArmCurve c = arm_curve(sh, 0, &b);
  // the tip tangent is turned by exactly the tip angle, the length kept
  EXPECT_NEAR(std::acos(c.tangent(10).dot(Eigen::Vector3d(1, 0, 0))) * 180 / kPi, 35.0, 1e-12);
  EXPECT_NEAR(c.tangent(10).dot(Eigen::Vector3d(0, 0.6, 0.8)), std::sin(35 * kPi / 180), 1e-12);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-12, 12);
  const int m = 100000;
  std::vector<Eigen::Vector3d> pts(m + 1);
  for (int i = 0; i <= m; ++i) pts[i] = c.point(10.0 * i / m);
  double worst = 0;
  for (int t = 0; t < 120; ++t) {
    Eigen::Vector3d p(u(rng), u(rng), u(rng));
    double best = 1e300;
    for (const auto& q : pts) best = std::min(best, (p - q).squaredNorm());
    worst = std::max(worst, std::abs(std::sqrt(best) - c.distance_mm(p)));
    EXPECT_LE(c.distance_mm(p), std::sqrt(best) + 1e-12);  // exact ≤ any sample
  }
  EXPECT_LT(worst, 1e-7);  // sampling spacing 1e-4 mm: the sampled minimum exceeds the true one by ≈ spacing²/(8·distance)
  // straight arms: signed_distance_bent_mm equals the unbent model
  std::vector<ArmBend> none(6);
  for (int t = 0; t < 100; ++t) {
    Eigen::Vector3d p(u(rng), u(rng), u(rng));
    EXPECT_DOUBLE_EQ(signed_distance_bent_mm(sh, none, p), signed_distance_mm(sh, p));
  }
}

// Cantilever bends from contact forces: a point load F⊥ at a from the clamp turns the tip by F⊥ a² / (2 E I).
TEST(Scene, CantileverBendsFromForces) {
  Scene s;
  s.volume.shape = {10, 10, 10};
  s.shapes = {StarShape::hexapod(3, 30)};  // h = 13.5, clamp d/2 = 1.5
  SceneParticle p;
  p.id = 4;
  p.R = random_rotation(17);
  p.centre_mm = {1, 2, 3};
  s.particles = {p};
  SceneContact c;
  c.a = 4;
  c.b = kWallId;
  c.arm_a = 0;
  const Eigen::Vector3d ax = p.R.col(0), side = p.R.col(1), up = p.R.col(2);
  c.point_mm = p.centre_mm + 10.0 * ax + 1.5 * up;      // 10 mm out along arm 0 (projection 10)
  c.force_n = -(2.0 * side + 5.0 * ax);                 // on the wall; the particle feels +2 N along +y_body, 5 N axial
  s.contacts = {c};
  const double E = 1.5e9, I = kPi * 81.0 / 64.0, a = 10.0 - 1.5;
  const double phi_deg = 2.0 * a * a / (2.0 * E * 1e-6 * I) * 180 / kPi;
  Scene b = with_cantilever_bends(s, E);
  ASSERT_EQ(b.particles[0].bends.size(), 6u);
  EXPECT_NEAR(b.particles[0].bends[0].tip_angle_deg, phi_deg, 1e-12);
  EXPECT_NEAR((b.particles[0].bends[0].bend_dir_body - Eigen::Vector3d(0, 1, 0)).norm(), 0, 1e-12);
  EXPECT_DOUBLE_EQ(b.particles[0].bends[0].start_mm, 1.5);
  for (int k = 1; k < 6; ++k) EXPECT_TRUE(b.particles[0].bends[k].straight());
  EXPECT_EQ(b.meta["cantilever_capped_arms"], 0);
  // a huge force is capped
  s.contacts[0].force_n *= 1e4;
  Scene big = with_cantilever_bends(s, E);
  EXPECT_DOUBLE_EQ(big.particles[0].bends[0].tip_angle_deg, 60.0);
  EXPECT_EQ(big.meta["cantilever_capped_arms"], 1);
  EXPECT_THROW(with_cantilever_bends(s, 0.0), ParameterError);
  // the bent scene is valid and survives the file
  test::TempDir tmp;
  write_scene(tmp / "b.json", b);
  EXPECT_NEAR(read_scene(tmp / "b.json").particles[0].bends[0].tip_angle_deg, phi_deg, 1e-12);
}

// ------------------------------------------------------------------------------------------------ renderer ----

RenderParams plain() {
  RenderParams p;
  p.background_level = 1000;
  p.particle_level = 21000;
  p.wall_level = 31000;
  return p;
}

// Validation: the rendered particle volume (sum of coverage) against the exact union volume, d ≈ 10 voxels.
TEST(Render, CoverageVolumeMatchesAnalytic) {
  struct Case {
    StarShape shape;
    const char* name;
  };
  const double vox = 0.3;  // d = 3 mm → 10 voxels
  for (const auto& cs : {Case{StarShape::hexapod(3, 9.9), "hexapod alpha 3.3"}, Case{StarShape::hexapod(3, 30), "hexapod alpha 10"},
                         Case{StarShape::sphere(3), "sphere d 10 vox"}, Case{StarShape::hexapod(3, 4.5), "hexapod alpha 1.5"}}) {
    for (std::uint64_t seed : {0u, 1u, 2u}) {
      Scene s = single(cs.shape, vox, seed);
      const double exact = volume_mm3(cs.shape) / (vox * vox * vox);
      RenderParams p = plain();
      const double v4 = sum(render_coverage(s, p, 0, s.volume.shape.nz));
      p.coverage_subsamples = 1;
      const double v1 = sum(render_coverage(s, p, 0, s.volume.shape.nz));
      std::printf("%-18s seed %d: exact %.2f vox, k=4 %.2f (%+.3f %%), k=1 %.2f (%+.3f %%)\n", cs.name, int(seed), exact, v4,
                  100 * (v4 / exact - 1), v1, 100 * (v1 / exact - 1));
      EXPECT_NEAR(v4 / exact, 1.0, 0.005) << cs.name;
      EXPECT_NEAR(v4 / exact, 1.0, 0.002) << cs.name << " (the stated k = 4 error)";
    }
  }
}

TEST(Render, BentHexapodKeepsItsVolume) {
  // Bends starting beyond the core keep the union volume (Pappus: tube around an arc, curvature radius ≫ r).
  const double vox = 0.3;
  Scene s = single(StarShape::hexapod(3, 20), vox, 5);
  s.particles[0].bends.assign(6, ArmBend{});
  s.particles[0].bends[0] = {20.0, {0, 1, 0}, 3.0};
  s.particles[0].bends[3] = {-12.0, {0, 0, 1}, 4.0};
  s.particles[0].bends[4] = {8.0, {0.6, 0.8, 0}, 2.5};
  const double exact = volume_mm3(s.shapes[0]) / (vox * vox * vox);
  const double v = sum(render_coverage(s, plain(), 0, s.volume.shape.nz));
  std::printf("bent hexapod alpha 6.7: exact %.2f vox, k=4 %.2f (%+.3f %%)\n", exact, v, 100 * (v / exact - 1));
  EXPECT_NEAR(v / exact, 1.0, 0.005);
  // and the bend is really there: the straight render differs
  Scene st = s;
  st.particles[0].bends.clear();
  auto a = render_coverage(s, plain(), 0, s.volume.shape.nz), b = render_coverage(st, plain(), 0, s.volume.shape.nz);
  double diff = 0;
  for (index_t q = 0; q < a.size(); ++q) diff += std::abs(a[q] - b[q]);
  EXPECT_GT(diff, 100.0);
}

TEST(Render, TubeWallCoverageMatchesAnnulus) {
  Scene s;
  s.volume.shape = {6, 64, 64};
  s.volume.voxel_mm = 1.0;
  Tube t;
  t.axis_point_mm = {31.3, 32.1, 0};
  t.inner_radius_mm = 20;
  t.outer_radius_mm = 26;
  s.tubes = {t};
  const double exact = kPi * (26.0 * 26 - 20.0 * 20) * 6;
  const double v = sum(render_wall_coverage(s, plain(), 0, 6));
  EXPECT_NEAR(v / exact, 1.0, 1e-3);
  // the floor slab: a plane-bounded slab has exact ramp coverage (thickness 2.3 vox over 64 × 64)
  {
    Scene f;
    f.volume.shape = {8, 64, 64};
    f.floor = Floor{3.37, 2.3};
    EXPECT_NEAR(sum(render_wall_coverage(f, plain(), 0, 8)), 64.0 * 64 * 2.3, 1e-6 * 64 * 64 * 2.3);
    f.floor->thickness_mm = 0;  // thickness 0: geometry for the truth only, not drawn
    EXPECT_EQ(sum(render_wall_coverage(f, plain(), 0, 8)), 0.0);
  }
  // a particle inside the wall takes precedence: coverages never add up beyond 1
  s.shapes = {StarShape::sphere(8)};
  SceneParticle p;
  p.centre_mm = {31.3 + 23, 32.1, 3};
  s.particles = {p};
  auto fp = render_coverage(s, plain(), 0, 6), fw = render_wall_coverage(s, plain(), 0, 6);
  for (index_t q = 0; q < fp.size(); ++q) ASSERT_LE(fp[q] + fw[q], 1.0f + 1e-6f);
}

Scene packing_scene() {
  Scene s;
  s.volume.shape = {30, 36, 40};
  s.volume.voxel_mm = 0.5;
  s.volume.origin_mm = {-10, -9, -1};
  s.shapes = {StarShape::hexapod(2, 8), StarShape::sphere(3)};
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> ux(-9, 9), uy(-8, 8), uz(0, 14);
  for (int i = 0; i < 12; ++i) {
    SceneParticle p;
    p.id = i;
    p.shape = i % 4 == 3 ? 1 : 0;
    p.centre_mm = {ux(rng), uy(rng), uz(rng)};
    p.R = random_rotation(100 + i);
    if (i % 3 == 0 && p.shape == 0) {
      p.bends.assign(6, ArmBend{});
      p.bends[1] = {15.0, {0, 0, 1}, 0.5};
    }
    s.particles.push_back(p);
  }
  Tube t;
  t.axis_point_mm = {0.2, 0.1, 0};
  t.inner_radius_mm = 8.5;
  t.outer_radius_mm = 9.5;
  s.tubes = {t};
  return s;
}

RenderParams all_imperfections() {
  RenderParams p = plain();
  p.blur_sigma_vox = 1.1;
  p.noise_sigma = 300;
  p.photons_per_level = 0.05;
  p.cupping_amplitude = 500;
  p.background_gradient = {3, -2, 5};
  p.ring_amplitude = 200;
  p.ring_fraction = 0.3;
  p.seed = 42;
  return p;
}

TEST(Render, SlabsEqualWholeRenderBitForBit) {
  Scene s = packing_scene();
  RenderParams p = all_imperfections();
  auto whole = render_slab_f32(s, p, 0, 30);
  for (index_t slab : {1, 7, 13}) {
    for (index_t z0 = 0; z0 < 30; z0 += (slab == 1 ? 9 : slab)) {  // single slices: a few only (each has its halo)
      const index_t n = std::min<index_t>(slab, 30 - z0);
      auto part = render_slab_f32(s, p, z0, n);
      EXPECT_EQ(part.offset().z, z0);
      for (index_t i = 0; i < n; ++i)
        for (index_t j = 0; j < 36; ++j)
          for (index_t k = 0; k < 40; ++k)
            ASSERT_EQ(part(i, j, k), whole(z0 + i, j, k)) << "slab " << slab << " at " << z0 + i << "," << j << "," << k;
    }
  }
  // streaming
  auto w16 = render_slab(s, p, 0, 30);
  index_t z = 0;
  render_volume(s, p, 8, [&](const Volume<std::uint16_t>& v) {
    for (index_t q = 0; q < v.size(); ++q) ASSERT_EQ(v[q], w16[z * 36 * 40 + q]);
    z += v.nz();
  });
  EXPECT_EQ(z, 30);
}

TEST(Render, ThreadCountDoesNotChangeTheResult) {
  Scene s = packing_scene();
  RenderParams p = all_imperfections();
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  auto one = render_slab_f32(s, p, 3, 20);
  auto lab1 = render_labels(s, 0, 30);
  omp_set_num_threads(3);
  auto three = render_slab_f32(s, p, 3, 20);
  auto lab3 = render_labels(s, 0, 30);
  omp_set_num_threads(saved);
  for (index_t q = 0; q < one.size(); ++q) ASSERT_EQ(one[q], three[q]);
  for (index_t q = 0; q < lab1.size(); ++q) ASSERT_EQ(lab1[q], lab3[q]);
}

TEST(Render, ZeroParametersSkipTheStep) {
  Scene s = packing_scene();
  RenderParams p = plain();
  auto fp = render_coverage(s, p, 0, 30), fw = render_wall_coverage(s, p, 0, 30);
  auto v = render_slab_f32(s, p, 0, 30);
  for (index_t q = 0; q < v.size(); ++q) {
    const float expect = 1000.0f + 20000.0f * fp[q] + 30000.0f * fw[q];
    ASSERT_EQ(v[q], expect);  // blur 0, noise 0, ... : exactly the levels of the unblurred coverage
  }
  // the seed has no effect when there is no random step; and each random step alone changes the image
  RenderParams q = p;
  q.seed = 77;
  auto v2 = render_slab_f32(s, q, 0, 30);
  for (index_t i = 0; i < v.size(); ++i) ASSERT_EQ(v[i], v2[i]);
  auto changed = [&](RenderParams r) {
    auto w = render_slab_f32(s, r, 0, 30);
    index_t n = 0;
    for (index_t i = 0; i < v.size(); ++i) n += w[i] != v[i];
    return n;
  };
  RenderParams r = p;
  r.noise_sigma = 10;
  EXPECT_GT(changed(r), v.size() * 9 / 10);
  r = p;
  r.photons_per_level = 1;
  EXPECT_GT(changed(r), v.size() / 2);
  r = p;
  r.blur_sigma_vox = 0.7;
  EXPECT_GT(changed(r), 1000);
  r = p;
  r.cupping_amplitude = 100;
  EXPECT_GT(changed(r), v.size() * 9 / 10);
  r = p;
  r.ring_amplitude = 100;
  r.ring_fraction = 0.5;
  EXPECT_GT(changed(r), 1000);
  EXPECT_THROW(render_slab(s, p, 25, 10), ParameterError);
  r = p;
  r.blur_sigma_vox = -1;
  EXPECT_THROW(render_slab(s, r, 0, 1), ParameterError);
  r = p;
  r.ring_fraction = 1.5;  // a fraction of the bins
  EXPECT_THROW(render_slab(s, r, 0, 1), ParameterError);
  r.ring_fraction = 1.0;
  EXPECT_NO_THROW(render_slab(s, r, 0, 1));
}

TEST(Render, NoiseStatistics) {
  // Gaussian: a blank scene with σ = 50 → sample mean and σ; Poisson: variance = mean / N in grey units.
  Scene s;
  s.volume.shape = {20, 50, 50};
  RenderParams p = plain();
  p.noise_sigma = 50;
  p.seed = 5;
  auto v = render_slab_f32(s, p, 0, 20);
  double m = 0, m2 = 0;
  for (float x : v) m += x;
  m /= v.size();
  for (float x : v) m2 += (x - m) * (x - m);
  const double sd = std::sqrt(m2 / (v.size() - 1));
  EXPECT_NEAR(m, 1000, 4 * 50 / std::sqrt(double(v.size())));
  EXPECT_NEAR(sd, 50, 50 * 4 / std::sqrt(2.0 * v.size()));
  for (double lam : {0.7, 4.0, 30.0, 2500.0}) {
    const int n = 200000;
    double a = 0, a2 = 0;
    for (int i = 0; i < n; ++i) {
      double k = double(counter_poisson(lam, 9, 2, std::uint64_t(i)));
      a += k;
      a2 += k * k;
    }
    a /= n;
    const double var = a2 / n - a * a;
    EXPECT_NEAR(a, lam, 5 * std::sqrt(lam / n)) << lam;
    EXPECT_NEAR(var / lam, 1.0, 5 * std::sqrt(2.0 / n) + 5.0 / n) << lam;
  }
  // P(k = 0) for λ = 4 (the PTRS branch is exercised by the λ ≥ 10 cases above; its mean/variance were checked)
  int zeros = 0;
  for (int i = 0; i < 100000; ++i) zeros += counter_poisson(4.0, 1, 2, std::uint64_t(i)) == 0;
  EXPECT_NEAR(zeros / 1e5, std::exp(-4.0), 5 * std::sqrt(std::exp(-4.0) / 1e5));
}

// The background and ring artefacts have their documented shape, not just "some change": each is the difference of
// a render with it and one without. The ring axis is a tilted tube's axis, so ρ is recomputed here in mm from the
// scene's tube (to_mm of each voxel centre), independently of the renderer's voxel-space axis.
TEST(Render, ArtefactsHaveTheirPrescribedShape) {
  Scene s;
  s.volume.shape = {12, 48, 52};
  s.volume.voxel_mm = 0.5;
  s.volume.origin_mm = {-13, -12, 0};
  Tube t;
  t.axis_point_mm = {0.4, -0.3, 0};
  t.axis_dir = Eigen::Vector3d(0.05, -0.03, 1).normalized();
  t.inner_radius_mm = 9;
  t.outer_radius_mm = 10;
  s.tubes = {t};
  const RenderParams p = plain();
  const auto base = render_slab_f32(s, p, 0, 12);
  const auto& sh = s.volume.shape;
  auto rho_vox = [&](index_t i, index_t j, index_t k) {
    const Eigen::Vector3d q = s.volume.to_mm(Eigen::Vector3d(double(k), double(j), double(i))) - t.axis_point_mm;
    return (q - q.dot(t.axis_dir) * t.axis_dir).norm() / s.volume.voxel_mm;
  };
  auto diff = [&](const RenderParams& r) {
    auto w = render_slab_f32(s, r, 0, 12);
    for (index_t q = 0; q < w.size(); ++q) w[q] -= base[q];
    return w;
  };
  // cupping: + A (ρ/ρ_max)², ρ_max = the tube's outer radius (20 voxels): 0 on the axis, A on the outer rim
  RenderParams r = p;
  r.cupping_amplitude = 400;
  auto dc = diff(r);
  double worst = 0;
  for (index_t i = 0; i < sh.nz; ++i)
    for (index_t j = 0; j < sh.ny; ++j)
      for (index_t k = 0; k < sh.nx; ++k) {
        const double rr = rho_vox(i, j, k) / 20.0;
        worst = std::max(worst, std::abs(dc(i, j, k) - 400 * rr * rr));
      }
  EXPECT_LT(worst, 0.01);  // float rounding of levels up to 31000
  // gradient: + g · (p − volume centre)
  r = p;
  r.background_gradient = {2.0, -1.0, 3.0};
  auto dg = diff(r);
  worst = 0;
  for (index_t i = 0; i < sh.nz; ++i)
    for (index_t j = 0; j < sh.ny; ++j)
      for (index_t k = 0; k < sh.nx; ++k)
        worst = std::max(worst, std::abs(dg(i, j, k) - (2.0 * (k - 25.5) - 1.0 * (j - 23.5) + 3.0 * (i - 5.5))));
  EXPECT_LT(worst, 0.01);
  // rings: concentric about the tube axis — every voxel of a radial bin (width 1.5 voxels) carries the same offset,
  // 0 or ±A; about ring_fraction of the bins carry one, of both signs; another seed, another pattern
  r = p;
  r.ring_amplitude = 80;
  r.ring_width_vox = 1.5;
  r.ring_fraction = 0.4;
  auto bins_of = [&](const RenderParams& rp) {
    const auto dr = diff(rp);
    std::map<int, std::set<float>> bins;
    for (index_t i = 0; i < sh.nz; ++i)
      for (index_t j = 0; j < sh.ny; ++j)
        for (index_t k = 0; k < sh.nx; ++k) {
          const double rv = rho_vox(i, j, k) / 1.5;
          if (std::abs(rv - std::round(rv)) < 1e-6) continue;  // on a bin edge: rounding may pick either bin
          bins[int(std::floor(rv))].insert(std::round(dr(i, j, k) * 100) / 100);
        }
    return bins;
  };
  const auto bins = bins_of(r);
  ASSERT_GE(bins.size(), 20u);
  int pos = 0, neg = 0;
  for (const auto& [m, vals] : bins) {
    ASSERT_EQ(vals.size(), 1u) << "bin " << m << " is not one ring";
    const float v = *vals.begin();
    EXPECT_TRUE(v == 0 || v == 80 || v == -80) << v;
    pos += v > 0;
    neg += v < 0;
  }
  const double n = double(bins.size()), frac = (pos + neg) / n;
  EXPECT_NEAR(frac, 0.4, 4 * std::sqrt(0.4 * 0.6 / n));
  EXPECT_GT(pos, 0);
  EXPECT_GT(neg, 0);
  r.seed = 99;
  EXPECT_NE(bins_of(r), bins);
}

// Photon noise on the rendered image: v ← Poisson(v N)/N has mean v and variance v / N at every level — checked on
// the background and inside a large sphere (levels 1000 and 21000: the variance ratio is 21).
TEST(Render, PhotonNoiseVarianceIsLevelOverPhotons) {
  Scene s;
  s.volume.shape = {40, 40, 40};
  s.shapes = {StarShape::sphere(30)};
  SceneParticle sp;
  sp.centre_mm = {19.5, 19.5, 19.5};
  s.particles = {sp};
  RenderParams p = plain();
  p.photons_per_level = 0.25;
  p.seed = 4;
  const auto v = render_slab_f32(s, p, 0, 40);
  double a[2] = {0, 0}, a2[2] = {0, 0};
  index_t c[2] = {0, 0};
  for (index_t i = 0; i < 40; ++i)
    for (index_t j = 0; j < 40; ++j)
      for (index_t k = 0; k < 40; ++k) {
        const double r = std::sqrt((i - 19.5) * (i - 19.5) + (j - 19.5) * (j - 19.5) + (k - 19.5) * (k - 19.5));
        const int g = r < 13 ? 1 : r > 17 ? 0 : -1;  // well inside / well outside the sphere (radius 15)
        if (g < 0) continue;
        a[g] += v(i, j, k);
        a2[g] += double(v(i, j, k)) * v(i, j, k);
        ++c[g];
      }
  const double level[2] = {1000, 21000};
  for (int g = 0; g < 2; ++g) {
    const double m = a[g] / c[g], var = a2[g] / c[g] - m * m, expect = level[g] / 0.25;
    EXPECT_NEAR(m, level[g], 5 * std::sqrt(expect / c[g])) << g;
    EXPECT_NEAR(var / expect, 1.0, 5 * std::sqrt(2.0 / c[g])) << g;
  }
}

// The PSF blur against scipy.ndimage.gaussian_filter (truncate 3: the same kernel radius ⌈3σ⌉ for σ = 1.0, 1.5)
// on the voxels farther than the kernel radius from the faces (scipy pads at the faces, the renderer renders the
// scene beyond them).
TEST(Render, BlurMatchesScipyGaussianFilter) {
  ASSERT_TRUE(test::peers_available()) << "peer python (numpy/scipy/skimage) missing: broken set-up";
  Scene s = packing_scene();
  for (double sigma : {1.0, 1.5}) {
    RenderParams p = plain();
    auto sharp = render_slab_f32(s, p, 0, 30);
    p.blur_sigma_vox = sigma;
    auto blurred = render_slab_f32(s, p, 0, 30);
    test::TempDir tmp;
    test::write_npy(tmp / "in.npy", sharp);
    std::string out;
    int rc = test::run_python(
        "import sys, numpy as np, scipy.ndimage as nd\n"
        "a = np.load(sys.argv[1]).astype(np.float64)\n"
        "np.save(sys.argv[2], nd.gaussian_filter(a, float(sys.argv[3]), truncate=3.0).astype(np.float32))\n",
        {(tmp / "in.npy").string(), (tmp / "out.npy").string(), std::to_string(sigma)}, &out);
    ASSERT_EQ(rc, 0) << out;
    auto ref = test::read_npy<float>(tmp / "out.npy");
    const index_t R = static_cast<index_t>(std::ceil(3 * sigma));
    double worst = 0;
    for (index_t i = R; i < 30 - R; ++i)
      for (index_t j = R; j < 36 - R; ++j)
        for (index_t k = R; k < 40 - R; ++k) worst = std::max(worst, double(std::abs(blurred(i, j, k) - ref(i, j, k))));
    EXPECT_LT(worst, 0.05) << "sigma " << sigma;  // grey levels span 30000: float rounding only
  }
}

TEST(Render, LabelsMarkTheParticles) {
  Scene s = packing_scene();
  auto lab = render_labels(s, 0, 30);
  auto fp = render_coverage(s, plain(), 0, 30);
  index_t n_lab = 0;
  for (index_t q = 0; q < lab.size(); ++q) {
    n_lab += lab[q] != 0;
    if (lab[q] != 0) ASSERT_GT(fp[q], 0.4f);   // the centre inside ⇒ at least about half the voxel covered
    if (fp[q] == 1.0f) ASSERT_NE(lab[q], 0u);  // fully covered ⇒ labelled
  }
  EXPECT_NEAR(double(n_lab) / sum(fp), 1.0, 0.03);
  // the label value is the particle's index + 1: the centre of particle 0 (if inside the volume) carries 1
  Eigen::Vector3d c = s.volume.to_vox(s.particles[0].centre_mm);
  index_t i = std::lround(c.z()), j = std::lround(c.y()), k = std::lround(c.x());
  if (lab.in_bounds(i, j, k)) EXPECT_EQ(lab(i, j, k), 1u);
}

}  // namespace
