// Tube detection against the scene's ground truth (rendered tubes: straight,
// tilted, anisotropic voxels, a wall at the particles' grey level, the
// data-synthetic pours), no tube where there is none (the data-synthetic scenes
// without one, empty / constant / saturated volumes), mask_tube against the
// brute-force radial test, and particles touching the wall separated by
// mask_tube + erosion + labelling.
#include <gtest/gtest.h>

#include <random>

#include <cmath>
#include <numbers>

#include "ct/distance.hpp"
#include "ct/io/memory_reader.hpp"
#include "ct/io/reader.hpp"
#include "ct/label.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/scene.hpp"
#include "ct/threshold.hpp"
#include "ct/tube.hpp"
#include "testutil.hpp"

using namespace ct;
using namespace ct::synth;
using Eigen::Vector3d;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// Columns: c0 = the given unit vector, c1, c2 completing a right-handed frame,
// turned by `spin` about c0.
Eigen::Matrix3d frame_with_first_axis(const Vector3d &c0, double spin) {
  const Vector3d h = std::abs(c0.z()) < 0.9 ? Vector3d::UnitZ() : Vector3d::UnitX();
  const Vector3d e1 = (h - h.dot(c0) * c0).normalized(), e2 = c0.cross(e1);
  Eigen::Matrix3d R;
  R.col(0) = c0;
  R.col(1) = std::cos(spin) * e1 + std::sin(spin) * e2;
  R.col(2) = c0.cross(R.col(1));
  return R;
}

// A tube of inner / outer radius (voxels) around an axis through `axis_vox` (at
// voxel z = 0) along `dir`, in a volume (nz, n, n) of 0.3 mm voxels, with
// hexapods d = 10, L = 33 voxels inside: three with an arm tip pressed `press`
// voxels into the inner wall (radial arms) and one with two arm tips at ±45°
// pressed into it.
Scene tube_scene(index_t nz, index_t n, Vector3d axis_vox, Vector3d dir, double r_in, double r_out,
                 bool particles = true, double press = 0.4) {
  const double vox = 0.3;
  Scene s;
  s.volume.shape = {nz, n, n};
  s.volume.voxel_mm = vox;
  s.shapes = {StarShape::hexapod(10 * vox, 33 * vox)};
  Tube t;
  t.axis_point_mm = s.volume.to_mm(axis_vox);
  t.axis_dir = dir.normalized();
  t.inner_radius_mm = r_in * vox;
  t.outer_radius_mm = r_out * vox;
  s.tubes = {t};
  if (!particles) return s;
  const Vector3d u = t.axis_dir;
  const Vector3d e1 = (Vector3d::UnitX() - u.x() * u).normalized(), e2 = u.cross(e1);
  const double zc = 0.5 * double(nz - 1);
  auto on_axis = [&](double z) { return axis_vox + (z - axis_vox.z()) / u.z() * u; };
  std::int64_t id = 0;
  for (int q = 0; q < 3; ++q) {  // radial arms: tip (cap) pressed 0.4 voxel into the wall
    const double phi = 2 * std::numbers::pi * q / 3 + 0.3;
    const Vector3d radial = std::cos(phi) * e1 + std::sin(phi) * e2;
    const Vector3d c = on_axis(zc + (q - 1) * 3.0) + (r_in - 16.5 + press) * radial;
    SceneParticle p;
    p.id = id++;
    p.centre_mm = s.volume.to_mm(c);
    p.R = frame_with_first_axis(radial, 0.4 + q);
    s.particles.push_back(p);
  }
  {  // two arm tips at ±45° from the radial direction, both pressed 0.4 voxel
    // into the wall
    const double phi = 0.3 + std::numbers::pi / 3;
    const Vector3d radial = std::cos(phi) * e1 + std::sin(phi) * e2, tangent = u.cross(radial);
    const double a = 11.5 / std::sqrt(2.0), reach = r_in + press - 5.0;
    const Vector3d c = on_axis(zc - 8.0) + (std::sqrt(reach * reach - a * a) - a) * radial;
    SceneParticle p;
    p.id = id++;
    p.centre_mm = s.volume.to_mm(c);
    p.R.col(0) = (radial + tangent) / std::sqrt(2.0);
    p.R.col(1) = (radial - tangent) / std::sqrt(2.0);
    p.R.col(2) = p.R.col(0).cross(p.R.col(1));
    s.particles.push_back(p);
  }
  return s;
}

RenderParams noisy() {
  RenderParams r;
  r.blur_sigma_vox = 1.0;
  r.noise_sigma = 2000.0;  // 10 % of the particle contrast
  r.seed = 5;
  return r;
}

Volume<std::uint16_t> render(const Scene &s, const RenderParams &r) { return render_slab(s, r, 0, s.volume.shape.nz); }

// The truth in the fit's terms: the axis point in the plane z = z_mid (voxel
// coordinates) and the unit direction.
struct AxisTruth {
  Vector3d point, dir;
  double r_in, r_out;
};
AxisTruth truth_of(const Scene &s, double z_mid, double z_scale = 1.0) {
  const Tube &t = s.tubes.at(0);
  Vector3d p = s.volume.to_vox(t.axis_point_mm);
  const Vector3d u = t.axis_dir.normalized();
  p += (z_mid * z_scale - p.z()) / u.z() * u;  // z_mid in the fit's voxels; z_scale = physical z per voxel
  p.z() /= z_scale;
  return {p, u, t.inner_radius_mm / s.volume.voxel_mm, t.outer_radius_mm / s.volume.voxel_mm};
}

void expect_fit(const TubeFit &f, const AxisTruth &t, double tol_point, double tol_deg, double tol_r,
                const std::string &what) {
  const double angle = std::acos(std::min(1.0, std::abs(f.axis_dir.dot(t.dir)))) / kDeg;
  EXPECT_LT((f.axis_point_vox - t.point).norm(), tol_point)
      << what << ": point " << f.axis_point_vox.transpose() << " truth " << t.point.transpose();
  EXPECT_LT(angle, tol_deg) << what << ": axis " << f.axis_dir.transpose() << " truth " << t.dir.transpose();
  EXPECT_NEAR(f.inner_radius_vox, t.r_in, tol_r) << what;
  EXPECT_NEAR(f.outer_radius_vox, t.r_out, tol_r) << what;
  EXPECT_GT(f.axis_dir.z(), 0.0) << what;
  EXPECT_LT(f.rms_residual_vox, 0.5) << what;
  std::printf(
      "%s: point err %.3f vox, angle err %.4f deg, r_in err %+.3f, "
      "r_out err %+.3f, rms %.3f, %lld slices, "
      "%lld points\n",
      what.c_str(), (f.axis_point_vox - t.point).norm(), angle, f.inner_radius_vox - t.r_in,
      f.outer_radius_vox - t.r_out, f.rms_residual_vox, static_cast<long long>(f.slices_used),
      static_cast<long long>(f.edge_points));
}

std::optional<TubeFit> find_in(const Volume<std::uint16_t> &v, const TubeOptions &o = {}) {
  io::MemoryReader r(v.view(), "test");
  return find_tube(r, otsu_threshold(v.view()), o);
}

std::filesystem::path synthetic(const std::string &name) {
  return std::filesystem::path(CT_SOURCE_DIR) / "data-synthetic" / name;
}

}  // namespace

TEST(Tube, StraightAxisWithParticlesTouchingTheWall) {
  const Scene s = tube_scene(40, 100, {49.37, 50.71, 0.0}, Vector3d::UnitZ(), 38.4, 46.2);
  const auto v = render(s, noisy());
  const auto f = find_in(v);
  ASSERT_TRUE(f.has_value());
  expect_fit(*f, truth_of(s, 19.5), 0.1, 0.1, 0.1, "straight");
  EXPECT_EQ(f->slices_sampled, 16);
  EXPECT_EQ(f->slices_used, 16);
  EXPECT_NEAR(f->inner_radius_mm, 38.4 * 0.3, 0.03);
  EXPECT_NEAR(f->wall_level, 34000, 1500);
  EXPECT_NEAR(f->background_level, 6000, 1000);
}

// A split shear cell after shearing: the top tube (z ≥ 30 of 64 slices) offset by (4.3, −1.6) voxels. One coaxial
// fit cannot hold both (no tube at all before the split was modelled); found as two segments, each axis within
// 0.1 voxel, the split within a slice, and the mask and radial distance follow the segment of each height.
TEST(Tube, SplitCellAfterShearing) {
  const double vox = 0.3, r_in = 38.4, r_out = 46.2, z_split = 30.0;
  Scene s = tube_scene(64, 112, {55.2, 55.9, 0.0}, Vector3d::UnitZ(), r_in, r_out, false);
  Tube lower = s.tubes[0], upper = s.tubes[0];  // lower: axis point at voxel z = 0; upper: at z = z_split
  const Vector3d shift(4.3, -1.6, 0.0);
  upper.axis_point_mm = s.volume.to_mm(Vector3d(55.2, 55.9, z_split) + shift);
  upper.extent_mm = std::make_pair(0.0, 1e3);
  lower.extent_mm = std::make_pair(-1e3, z_split * vox);
  s.tubes = {lower, upper};
  const auto v = render(s, noisy());
  const auto f = find_in(v);
  ASSERT_TRUE(f.has_value());
  ASSERT_TRUE(f->upper.has_value());
  EXPECT_NEAR(f->split_z_vox, z_split - 0.5, 1.0);
  const Vector3d lo_truth(55.2, 55.9, 31.5), up_truth = Vector3d(55.2, 55.9, f->split_z_vox) + shift;
  EXPECT_LT((f->axis_point_vox - lo_truth).norm(), 0.1) << f->axis_point_vox.transpose();
  EXPECT_LT((f->upper->axis_point_vox - up_truth).norm(), 0.1) << f->upper->axis_point_vox.transpose();
  EXPECT_NEAR(f->inner_radius_vox, r_in, 0.1);
  EXPECT_NEAR(f->outer_radius_vox, r_out, 0.1);
  // a point just inside the upper bore on the side the tube moved to is inside; the same point below is in the wall
  const Vector3d p_hi(55.2 + shift.x() + r_in - 1.0, 55.9 + shift.y(), 50.0), p_lo(p_hi.x(), p_hi.y(), 10.0);
  EXPECT_NEAR(tube_radial_distance_vox(*f, p_hi), r_in - 1.0, 0.15);
  EXPECT_GT(tube_radial_distance_vox(*f, p_lo), r_in + 2.0);
  Mask m(v.shape());
  std::fill(m.data(), m.data() + m.size(), std::uint8_t{1});
  mask_tube(*f, 0.0, m.view(), 0);
  EXPECT_EQ(m(50, index_t(p_hi.y()), index_t(p_hi.x())), 1);
  EXPECT_EQ(m(10, index_t(p_lo.y()), index_t(p_lo.x())), 0);
  // one straight tube stays one segment
  const Scene one = tube_scene(40, 100, {49.37, 50.71, 0.0}, Vector3d::UnitZ(), 38.4, 46.2);
  const auto g = find_in(render(one, noisy()));
  ASSERT_TRUE(g.has_value());
  EXPECT_FALSE(g->upper.has_value());
}

TEST(Tube, TiltedAxis) {
  const Vector3d dir(std::sin(4 * kDeg) * std::cos(0.7), std::sin(4 * kDeg) * std::sin(0.7), std::cos(4 * kDeg));
  const Scene s = tube_scene(64, 104, {50.2, 51.6, 0.0}, dir, 37.7, 43.9);
  const auto f = find_in(render(s, noisy()));
  ASSERT_TRUE(f.has_value());
  expect_fit(*f, truth_of(s, 31.5), 0.15, 0.1, 0.15, "tilted4deg");
}

TEST(Tube, WallAtTheParticlesGreyLevel) {
  // Real tubes may be as dense as the particles: only the ring shape tells the
  // wall apart.
  const Vector3d dir(std::sin(2 * kDeg), 0.0, std::cos(2 * kDeg));
  const Scene s = tube_scene(48, 100, {48.8, 49.9, 0.0}, dir, 38.0, 44.5);
  RenderParams r = noisy();
  r.wall_level = r.particle_level;
  const auto f = find_in(render(s, r));
  ASSERT_TRUE(f.has_value());
  expect_fit(*f, truth_of(s, 23.5), 0.15, 0.1, 0.15, "wall_at_particle_level");
}

TEST(Tube, AnisotropicVoxels) {
  // Every second slice of an isotropic render: z spacing twice x, y. The tilt
  // is then not the voxel-space tilt.
  const Vector3d dir(std::sin(3 * kDeg) * std::cos(2.0), std::sin(3 * kDeg) * std::sin(2.0), std::cos(3 * kDeg));
  const Scene s = tube_scene(96, 100, {49.6, 50.3, 0.0}, dir, 38.2, 44.8);
  const auto iso = render(s, noisy());
  Volume<std::uint16_t> v({48, 100, 100}, Spacing{0.6, 0.3, 0.3});
  for (index_t i = 0; i < 48; ++i) std::copy_n(iso.row(2 * i, 0), 100 * 100, v.row(i, 0));
  const auto f = find_in(v);
  ASSERT_TRUE(f.has_value());
  expect_fit(*f, truth_of(s, 23.5, 2.0), 0.15, 0.1, 0.15, "anisotropic");
  // The radial distance uses the physical frame: a voxel on the true inner wall
  // is at r_in.
  const AxisTruth t = truth_of(s, 23.5, 2.0);
  const Vector3d e = dir.cross(Vector3d::UnitZ()).normalized();
  const Vector3d p_phys = Vector3d(t.point.x(), t.point.y(), t.point.z() * 2) + t.r_in * e;
  EXPECT_NEAR(tube_radial_distance_vox(*f, Vector3d(p_phys.x(), p_phys.y(), p_phys.z() / 2)), t.r_in, 0.15);
}

TEST(Tube, OuterWallCutByTheVolumeFaces) {
  // The axis off-centre: the outer wall leaves the volume on two sides (its extreme points there are on the faces
  // and ignored; those rays have no outer edge); the inner wall stays inside.
  const Scene s = tube_scene(32, 100, {40.2, 44.0, 0.0}, Vector3d::UnitZ(), 38.4, 46.5, true);
  const auto f = find_in(render(s, noisy()));
  ASSERT_TRUE(f.has_value());
  expect_fit(*f, truth_of(s, 15.5), 0.1, 0.1, 0.15, "cut_by_faces");
}

TEST(Tube, DataSyntheticPours) {
  for (const char *name : {"pour-a3.3", "pour-a10", "spheres"}) {
    const Scene s = read_scene(synthetic(name) / "scene.json");
    auto r = io::open_volume(synthetic(name) / "volume.raw");
    const auto all = std::get<Volume<std::uint16_t>>(r->read_all());
    const auto f = find_tube(*r, otsu_threshold(all.view()));
    ASSERT_TRUE(f.has_value()) << name;
    // The tube starts at the floor (z = 0 mm), a few slices above the volume's
    // bottom: those slices show no ring.
    expect_fit(*f, truth_of(s, 0.5 * double(s.volume.shape.nz - 1)), 0.1, 0.1, 0.1, name);
    // Most of the 16 sampled slices show the ring (11 for the spheres' pour, whose lowest slices have no tube
    // and whose wall is crowded; 14–15 for the others, 2026-12-15).
    EXPECT_GE(f->slices_used, 10) << name;
  }
}

TEST(Tube, NoTubeGivesNothing) {
  for (const char *name : {"single", "bent", "pairs"}) {
    auto r = io::open_volume(synthetic(name) / "volume.raw");
    const auto all = std::get<Volume<std::uint16_t>>(r->read_all());
    EXPECT_FALSE(find_tube(*r, otsu_threshold(all.view())).has_value()) << name;
  }
  // Particles alone in a tube-sized volume (the same scene without its tube).
  Scene s = tube_scene(40, 100, {49.37, 50.71, 0.0}, Vector3d::UnitZ(), 38.4, 46.2);
  s.tubes.clear();
  EXPECT_FALSE(find_in(render(s, noisy())).has_value());
  // Degenerate volumes: empty, constant, saturated, tiny, a single bright slab.
  for (std::uint16_t fill : {std::uint16_t(0), std::uint16_t(7), std::uint16_t(65535)}) {
    const Volume<std::uint16_t> c({12, 30, 31}, fill);
    io::MemoryReader mr(c.view());
    EXPECT_FALSE(find_tube(mr, 6).has_value()) << fill;
    EXPECT_FALSE(find_tube(mr, 65535).has_value()) << fill;
  }
  const Volume<std::uint16_t> tiny({1, 2, 2}, std::uint16_t(100));
  io::MemoryReader tr(tiny.view());
  EXPECT_FALSE(find_tube(tr, 10).has_value());
  const Volume<std::uint16_t> none({0, 0, 0});
  io::MemoryReader nr(none.view());
  EXPECT_FALSE(find_tube(nr, 10).has_value());
  // A filled disc (a rod) is a circle but not a ring.
  Volume<std::uint16_t> rod({10, 60, 60}, std::uint16_t(1000));
  for (index_t i = 0; i < 10; ++i)
    for (index_t j = 0; j < 60; ++j)
      for (index_t k = 0; k < 60; ++k)
        if (std::hypot(j - 29.3, k - 30.1) < 20) rod(i, j, k) = 30000;
  io::MemoryReader rr(rod.view());
  EXPECT_FALSE(find_tube(rr, 15000).has_value());
}

TEST(Tube, EightBitInputAndRefusals) {
  const Scene s = tube_scene(24, 100, {49.37, 50.71, 0.0}, Vector3d::UnitZ(), 38.4, 46.2, false);
  const auto v16 = render(s, noisy());
  Volume<std::uint8_t> v8(v16.shape());
  for (index_t n = 0; n < v8.size(); ++n) v8[n] = static_cast<std::uint8_t>(v16[n] / 256);
  io::MemoryReader r8(v8.view());
  const auto f = find_tube(r8, otsu_threshold(v8.view()));
  ASSERT_TRUE(f.has_value());
  expect_fit(*f, truth_of(s, 11.5), 0.1, 0.1, 0.15, "uint8");
  const Volume<float> vf({4, 8, 8});
  io::MemoryReader rf(vf.view(), "floats.raw");
  EXPECT_THROW(find_tube(rf, 1), InputError);
  TubeOptions bad;
  bad.sample_slices = 0;
  io::MemoryReader r16(v16.view());
  EXPECT_THROW(find_tube(r16, 100, bad), ParameterError);
}

TEST(Tube, MaskEqualsTheRadialTest) {
  TubeFit f;
  f.axis_point_vox = {20.3, 17.8, 6.0};
  f.axis_dir = Vector3d(0.12, -0.07, 1.0).normalized();
  f.inner_radius_vox = 13.6;
  f.outer_radius_vox = 16.0;
  f.spacing = {0.5, 0.25, 0.25};  // z twice x: the physical frame matters
  Mask m({14, 36, 41}, std::uint8_t(1));
  const index_t z0 = 3;
  Mask slab = Mask::copy_of(m.crop({z0, 0, 0}, {9, 36, 41}));
  mask_tube(f, 1.25, slab.view(), z0);
  index_t kept = 0, wrong = 0;
  for (index_t i = 0; i < slab.nz(); ++i)
    for (index_t j = 0; j < slab.ny(); ++j)
      for (index_t k = 0; k < slab.nx(); ++k) {
        // independent: distance of the physical point from the physical axis
        const Vector3d p(double(k), double(j), 2.0 * double(i + z0));
        const Vector3d a(f.axis_point_vox.x(), f.axis_point_vox.y(), 2.0 * f.axis_point_vox.z());
        const double rho = (p - a).cross(f.axis_dir).norm();
        const bool keep = rho < 13.6 - 1.25;
        wrong += keep != (slab(i, j, k) == 1);
        kept += keep;
        EXPECT_EQ(slab(i, j, k) == 1, tube_radial_distance_vox(f, Vector3d(double(k), double(j), double(i + z0))) <
                                          f.inner_radius_vox - 1.25);
      }
  EXPECT_EQ(wrong, 0);
  EXPECT_GT(kept, 1000);
  EXPECT_LT(kept, slab.size() / 2);
  // An axis along x (every row entirely in or out) and a margin too large.
  f.axis_dir = Vector3d::UnitX();
  Mask row({5, 36, 41}, std::uint8_t(1));
  mask_tube(f, 0.0, row.view(), 4);
  for (index_t i = 0; i < 5; ++i)
    for (index_t j = 0; j < 36; ++j) {
      const bool keep = std::hypot(double(j) - 17.8, 2.0 * (double(i + 4) - 6.0)) < 13.6;
      for (index_t k = 0; k < 41; ++k) ASSERT_EQ(row(i, j, k) == 1, keep) << i << " " << j << " " << k;
    }
  EXPECT_THROW(mask_tube(f, 13.6, row.view(), 0), ParameterError);
  EXPECT_THROW(mask_tube(f, NAN, row.view(), 0), ParameterError);
}

TEST(Tube, Coordinates) {
  TubeFit f;
  f.axis_point_vox = {10, 10, 5};
  f.axis_dir = Vector3d::UnitZ();
  f.inner_radius_vox = 8;
  f.spacing = Spacing::isotropic(0.1);
  const auto c = tube_coordinates(f, {13, 14, 9});
  EXPECT_DOUBLE_EQ(c.radial_vox, 5.0);
  EXPECT_DOUBLE_EQ(c.axial_vox, 4.0);
  EXPECT_NEAR(c.outward.x(), 0.6, 1e-15);
  EXPECT_NEAR(c.outward.y(), 0.8, 1e-15);
  EXPECT_DOUBLE_EQ(tube_wall_clearance_vox(f, {13, 14, 9}), 3.0);
  const auto on = tube_coordinates(f, {10, 10, 0});
  EXPECT_DOUBLE_EQ(on.radial_vox, 0.0);
  EXPECT_NEAR(on.outward.norm(), 1.0, 1e-15);
  EXPECT_NEAR(on.outward.z(), 0.0, 1e-15);
}

TEST(Tube, ParticlesTouchingTheWallSeparateAfterMasking) {
  // A 10-voxel wall (it survives the erosion) and tips pressed 1.5 voxels into
  // it (a DEM overlap blurred: the contact necks are wider than the 2r = 6.7
  // voxels the erosion removes).
  const Scene s = tube_scene(40, 100, {49.37, 50.71, 0.0}, Vector3d::UnitZ(), 38.4, 48.4, true, 1.5);
  const auto v = render(s, noisy());
  const std::uint16_t t = otsu_threshold(v.view());
  const auto f = find_in(v);
  ASSERT_TRUE(f.has_value());
  const Mask bin = binarize(v.view(), t);
  const Radius r = Radius::vox(10.0 / 3.0);
  auto count = [&](const Mask &m) {
    const RunLabels rl = remove_small_components(label_runs(erode(m.view(), r).view()), 50);
    return rl.n_components;
  };
  // Without the mask the (eroded) wall survives and holds the particles
  // touching it.
  EXPECT_LT(count(bin), static_cast<index_t>(s.particles.size()) + 1);
  Mask masked = bin;
  mask_tube(*f, 1.0, masked.view(), 0);
  std::printf("components: %lld without the tube mask, %lld with it (%zu particles)\n",
              static_cast<long long>(count(bin)), static_cast<long long>(count(masked)), s.particles.size());
  EXPECT_EQ(count(masked), static_cast<index_t>(s.particles.size()));
  // Streamed in slabs (as segment() would): the same mask.
  Mask streamed = bin;
  for (index_t z0 = 0; z0 < 40; z0 += 7) {
    const index_t n = std::min<index_t>(7, 40 - z0);
    Mask slab = Mask::copy_of(bin.crop({z0, 0, 0}, {n, 100, 100}));
    slab.set_offset({});
    mask_tube(*f, 1.0, slab.view(), z0);
    std::copy_n(slab.data(), slab.size(), streamed.row(z0, 0));
  }
  EXPECT_TRUE(std::equal(streamed.begin(), streamed.end(), masked.begin()));
}

// A faint wall (0.3 and 0.4 of the particle contrast above the air, noise 10 % of the particle contrast: a wall CNR of
// 3–4) with particles touching it: found (at a threshold between the air and the wall when the global Otsu misses
// it), with both radii within 0.08 voxel of the truth either way (measured +0.004 / −0.013 at 0.3, −0.010 / −0.006 at
// 0.4). The edge crossings alone lay 0.31 / 0.12 voxel inside the wall; the fit of the median radial profile
// (tube.cpp, step 6) takes their place, and its edge σ is the render's blur widened by the partial volume.
TEST(Tube, FaintWallRadiiUnderNoise) {
  for (double wf : {0.3, 0.4}) {
    const Scene s = tube_scene(40, 100, {49.37, 50.71, 0.0}, Vector3d::UnitZ(), 38.4, 46.2);
    RenderParams rp = noisy();
    rp.wall_level = rp.background_level + wf * (rp.particle_level - rp.background_level);
    const auto v = render(s, rp);
    const auto f = find_in(v, {});
    const std::uint16_t t_low = static_cast<std::uint16_t>(rp.background_level + 0.5 * (rp.wall_level - rp.background_level));
    io::MemoryReader r(v.view());
    const auto g = f ? f : find_tube(r, t_low);
    ASSERT_TRUE(g.has_value()) << "wf " << wf;
    std::printf("wall %.1f: r_in err %+.3f, r_out err %+.3f, edge sigma %.3f\n", wf, g->inner_radius_vox - 38.4,
                g->outer_radius_vox - 46.2, g->edge_sigma_vox);
    EXPECT_NEAR(g->inner_radius_vox, 38.4, 0.08) << "wf " << wf;
    EXPECT_NEAR(g->outer_radius_vox, 46.2, 0.08) << "wf " << wf;
    EXPECT_NEAR(g->edge_sigma_vox, 1.05, 0.1) << "the profile fit was kept";
  }
}

// A thin wall under a wide blur (2 voxels, PSF σ 1.5): its blurred profile is a bump whose width and height trade off.
// The edge crossings at the half level of that bump, which stays below the wall's grey, lie outside the wall (−0.84 /
// +0.77 voxel, measured with step 6 switched off); the profile fit, kept by its gate here, widens the wall and lowers
// its grey less (−0.44 / +0.40). Asserted: no radius more than 0.5 voxel off.
TEST(Tube, ThinWallUnderAWideBlurKeepsSaneRadii) {
  const Scene s = tube_scene(40, 100, {49.37, 50.71, 0.0}, Vector3d::UnitZ(), 40.2, 42.2);
  RenderParams rp = noisy();
  rp.blur_sigma_vox = 1.5;
  const auto v = render(s, rp);
  const auto f = find_in(v);
  ASSERT_TRUE(f.has_value());
  std::printf("thin wall: r_in err %+.3f, r_out err %+.3f, radii from the %s (edge sigma %.3f)\n",
              f->inner_radius_vox - 40.2, f->outer_radius_vox - 42.2,
              f->edge_sigma_vox > 0 ? "wall profile" : "edge crossings", f->edge_sigma_vox);
  EXPECT_NEAR(f->inner_radius_vox, 40.2, 0.5);
  EXPECT_NEAR(f->outer_radius_vox, 42.2, 0.5);
  EXPECT_GT(f->outer_radius_vox - f->inner_radius_vox, 1.0);
}

// Correlated noise at a low CNR (step 7): a single ray's crossings scatter by about a voxel, and the coaxial fit's rms
// lies above max_rms_vox. With each ray averaged along the wall the tube is found, and its radii hold. The noise: a
// white Gaussian field smoothed by a Gaussian of σ 1.2 voxel (separable, here), scaled to σ 8000 per voxel (the wall's contrast 28 000: CNR 3.5).
TEST(Tube, CorrelatedNoiseAtLowContrastIsAveragedAlongTheWall) {
  const Scene s = tube_scene(40, 100, {49.37, 50.71, 0.0}, Vector3d::UnitZ(), 40.4, 44.9);
  RenderParams rp;
  rp.blur_sigma_vox = 1.3;
  Volume<std::uint16_t> v = render(s, rp);
  const Shape sh = v.shape();
  std::vector<double> n(static_cast<std::size_t>(sh.size()));
  std::mt19937_64 rng(25);
  std::normal_distribution<double> g(0.0, 1.0);
  for (double& x : n) x = g(rng);
  const double sc = 1.2;
  std::vector<double> k;
  for (int q = -4; q <= 4; ++q) k.push_back(std::exp(-0.5 * q * q / (sc * sc)));
  const index_t stride[3] = {1, sh.nx, sh.nx * sh.ny}, len[3] = {sh.nx, sh.ny, sh.nz};
  for (int axis = 0; axis < 3; ++axis) {
    std::vector<double> out(n.size(), 0.0);
    for (index_t i = 0; i < sh.size(); ++i) {
      const index_t pos = (i / stride[axis]) % len[axis];
      for (int q = -4; q <= 4; ++q)
        if (pos + q >= 0 && pos + q < len[axis]) out[std::size_t(i)] += k[std::size_t(q + 4)] * n[std::size_t(i + q * stride[axis])];
    }
    n.swap(out);
  }
  double ss = 0;
  for (double x : n) ss += x * x;
  const double scale = 8000.0 / std::sqrt(ss / double(n.size()));
  for (index_t i = 0; i < sh.size(); ++i)
    v.data()[i] = static_cast<std::uint16_t>(std::clamp(double(v.data()[i]) + scale * n[std::size_t(i)], 0.0, 65535.0));
  TubeOptions once;
  once.noisy_ray_average = 0;
  EXPECT_FALSE(find_in(v, once).has_value()) << "the single rays' crossings alone do not find it";
  const auto f = find_in(v);
  ASSERT_TRUE(f.has_value());
  // measured: rms 0.50 voxel, r_in +0.009, r_out −0.082
  EXPECT_EQ(f->ray_average, TubeOptions{}.noisy_ray_average);
  EXPECT_LE(f->rms_residual_vox, TubeOptions{}.max_rms_vox);
  EXPECT_NEAR(f->inner_radius_vox, 40.4, 0.25);
  EXPECT_NEAR(f->outer_radius_vox, 44.9, 0.25);
  EXPECT_NEAR(f->axis_point_vox.x(), 49.37, 0.25);
  EXPECT_NEAR(f->axis_point_vox.y(), 50.71, 0.25);
}
