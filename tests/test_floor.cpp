// Floor detection against the scene's truth (a rendered slab under a tube with particles resting on it, an empty
// tube, no tube; blur 0–1.5 voxel, noise 0–10 %), no floor where there is none (a tube without floor, the
// data-synthetic scans), mask_floor, the parameters refused, and the segmentation with the floor masked (resting
// particles stay separate components; FloorMode none skips it, required refuses a scan without one).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "ct/error.hpp"
#include "ct/floor.hpp"
#include "ct/io/memory_reader.hpp"
#include "ct/io/reader.hpp"
#include "ct/pipeline.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/scene.hpp"
#include "ct/threshold.hpp"
#include "ct/tube.hpp"
#include "testutil.hpp"

using namespace ct;
using Eigen::Vector3d;

namespace {

constexpr double kVox = 0.3;

// A volume (nz, n, n) of 0.3 mm voxels; optionally a tube (inner / outer radius 26 / 30 voxels) about the centre,
// a floor whose top surface lies `floor_z_vox` above the bottom voxel (the slab reaching below the volume), and
// resting on it three spheres (d = 10 voxels) and a hexapod (d = 6, L = 24 voxels, one arm down), touching it.
synth::Scene floor_scene(index_t nz, index_t n, bool tube, double floor_z_vox, bool floor, int particles) {
  synth::Scene s;
  s.volume.shape = {nz, n, n};
  s.volume.voxel_mm = kVox;
  const double c = 0.5 * double(n - 1) * kVox;
  s.volume.origin_mm = Vector3d(-c, -c, -floor_z_vox * kVox);  // the floor's top at z = 0 mm
  s.shapes = {StarShape::sphere(10 * kVox), StarShape::hexapod(6 * kVox, 24 * kVox)};
  if (tube) {
    synth::Tube t;
    t.axis_point_mm = Vector3d::Zero();
    t.inner_radius_mm = 26 * kVox;
    t.outer_radius_mm = 30 * kVox;
    s.tubes = {t};
  }
  if (floor) s.floor = synth::Floor{0.0, 30.0};
  const Vector3d spots[] = {{-12, -8, 0}, {6, 5, 0}, {-4, 14, 0}, {-14, 6, 0}};
  for (int q = 0; q < std::min(particles, 4); ++q) {
    synth::SceneParticle p;
    p.id = q;
    p.shape = q == 1 ? 1 : 0;
    const double lift = p.shape == 0 ? 5.0 : 12.0;  // sphere: r; hexapod: h + r = 9 + 3 (arm 5 down)
    p.centre_mm = (spots[q] + Vector3d(0, 0, lift)) * kVox;
    s.particles.push_back(p);
  }
  return s;
}

synth::RenderParams render_params(double blur, double noise, std::uint64_t seed = 3) {
  synth::RenderParams rp;
  rp.blur_sigma_vox = blur;
  rp.noise_sigma = noise * (rp.particle_level - rp.background_level);
  rp.seed = seed;
  return rp;
}

struct Found {
  std::optional<TubeFit> tube;
  std::optional<FloorFit> floor;
};
Found find_both(const Volume<std::uint16_t>& grey, const FloorOptions& fo = {}) {
  io::MemoryReader r(grey.view());
  const std::uint16_t t = otsu_threshold(grey.view());
  Found f;
  f.tube = find_tube(r, t);
  f.floor = find_floor(r, t, f.tube ? &*f.tube : nullptr, fo);
  return f;
}

// The segmentation of floor_scene's particles (d = 6 voxels, erosion 1.5 voxel), looking for the tube.
SegmentParams scene_segment_params() {
  SegmentParams p;
  p.d_mm = 6 * kVox;
  p.L_mm = 30 * kVox;
  p.erosion_radius_vox = 1.5;
  p.min_component_voxels = 20;
  p.tube = TubeMode::auto_detect;
  return p;
}

}  // namespace

TEST(Floor, FoundWithinATenthOfAVoxelWithBlurAndNoise) {
  double worst = 0;
  for (bool tube : {true, false})
    for (int particles : {4, 0})
      for (double blur : {0.0, 0.7, 1.0, 1.5})
        for (double noise : {0.0, 0.1}) {
          const double z_true = 9.37 + 0.21 * blur;  // not on a voxel centre nor a voxel face
          const synth::Scene s = floor_scene(40, 72, tube, z_true, true, particles);
          const auto grey = synth::render_slab(s, render_params(blur, noise), 0, s.volume.shape.nz);
          const Found f = find_both(grey);
          ASSERT_EQ(f.tube.has_value(), tube) << "blur " << blur << " noise " << noise;
          ASSERT_TRUE(f.floor) << "tube " << tube << " particles " << particles << " blur " << blur;
          const double err = f.floor->z_vox - z_true;
          worst = std::max(worst, std::abs(err));
          EXPECT_LT(std::abs(err), 0.1) << "tube " << tube << " particles " << particles << " blur " << blur
                                         << " noise " << noise;
          EXPECT_EQ(f.floor->bottom_slice, 0);
          EXPECT_NEAR(double(f.floor->top_slice), z_true, 2.0);
          const synth::RenderParams rp;
          EXPECT_NEAR(f.floor->floor_level, rp.wall_level, 0.1 * (rp.wall_level - rp.background_level));
          EXPECT_NEAR(f.floor->background_level, rp.background_level, 0.1 * (rp.wall_level - rp.background_level));
        }
  std::printf("floor: largest |z_found - z_true| = %.4f voxel\n", worst);
}

TEST(Floor, NoFloorWhereThereIsNone) {
  for (int particles : {4, 0}) {  // a tube without floor: particles at the bottom, or nothing
    const synth::Scene s = floor_scene(40, 72, true, 9.0, false, particles);
    const auto grey = synth::render_slab(s, render_params(1.0, 0.1), 0, s.volume.shape.nz);
    const Found f = find_both(grey);
    EXPECT_TRUE(f.tube);
    EXPECT_FALSE(f.floor) << particles;
  }
  // the committed scans: no floor drawn, none found
  for (const char* scan : {"pour-a3.3", "pour-a10", "spheres", "single", "pairs", "bent"}) {
    auto r = io::open_volume(std::filesystem::path(CT_SOURCE_DIR) / "data-synthetic" / scan / "volume.raw");
    const Volume<std::uint16_t> g = io::read_slab_u16(*r, 0, r->info().shape.nz);
    EXPECT_FALSE(find_both(g).floor) << scan;
  }
  // a slab starting above the bottom slices searched is not a floor; searched higher up, it is
  synth::Scene s = floor_scene(60, 40, false, 30.0, true, 0);
  s.floor->thickness_mm = 10 * kVox;  // the slab: 20..30 voxels above the bottom, background below
  const auto grey = synth::render_slab(s, render_params(0.5, 0.0), 0, s.volume.shape.nz);
  FloorOptions o;
  o.search_slices = 16;
  EXPECT_FALSE(find_both(grey, o).floor);
  o.search_slices = 30;
  const auto f = find_both(grey, o).floor;
  ASSERT_TRUE(f);
  EXPECT_NEAR(f->z_vox, 30.0, 0.25);
  EXPECT_NEAR(double(f->bottom_slice), 20.0, 1.0);
}

TEST(Floor, MaskAndParameters) {
  FloorFit f;
  f.z_vox = 5.4;
  Mask m(Shape{12, 3, 4});
  std::fill_n(m.data(), m.size(), std::uint8_t{1});
  mask_floor(f, 1.0, m.view(), 2);  // slices 2..13 of the volume: z ≤ 6.4 dropped = slices 2..6 = rows 0..4
  for (index_t i = 0; i < m.nz(); ++i) EXPECT_EQ(m.view()(i, 1, 2), i <= 4 ? 0 : 1) << i;
  EXPECT_THROW(mask_floor(f, -1.0, m.view(), 0), ParameterError);
  EXPECT_THROW(mask_floor(f, std::nan(""), m.view(), 0), ParameterError);
  const Volume<std::uint16_t> g(Shape{20, 16, 16});
  io::MemoryReader r(g.view());
  for (auto bad : {+[](FloorOptions& o) { o.percentile = 0; }, +[](FloorOptions& o) { o.percentile = 0.7; },
                   +[](FloorOptions& o) { o.disc_margin_vox = -1; }, +[](FloorOptions& o) { o.edge_window_vox = 0; },
                   +[](FloorOptions& o) { o.search_slices = -2; }, +[](FloorOptions& o) { o.min_disc_voxels = 0; }}) {
    FloorOptions o;
    bad(o);
    EXPECT_THROW(find_floor(r, 100, nullptr, o), ParameterError);
  }
  TubeFit small;
  small.inner_radius_vox = 1.5;
  EXPECT_THROW(find_floor(r, 100, &small, {}), ParameterError);  // the disc margin (2) swallows the bore
  EXPECT_FALSE(find_floor(r, 100, nullptr, {}));                 // an empty volume
  SegmentParams p;
  p.floor_margin_vox = -0.5;
  EXPECT_THROW(p.validate(), ParameterError);
  EXPECT_THROW(parse_detect_mode("yes", "floor"), ParameterError);
  EXPECT_EQ(parse_detect_mode("required", "floor"), FloorMode::required);
}

TEST(Floor, DrawnInTheScene) {
  synth::Scene s = floor_scene(40, 32, false, 9.37, false, 1);  // no floor; the bottom 9.37 voxels below z = 0
  const synth::Scene d = synth::with_floor_drawn(s, 15 * kVox);  // a floor at z = 0 mm, 15 voxels thick
  ASSERT_TRUE(d.floor);
  EXPECT_EQ(d.floor->z_mm, 0.0);
  EXPECT_EQ(d.floor->thickness_mm, 15 * kVox);
  EXPECT_EQ(d.volume.shape.nz, 40 + 5);  // 5.63 voxels more below: 5 whole slices, the bottom one 0.63 above the base
  EXPECT_NEAR(d.volume.origin_mm.z(), s.volume.origin_mm.z() - 5 * kVox, 1e-12);
  EXPECT_EQ(d.particles.size(), s.particles.size());
  // a thin slab within the volume: the geometry kept
  const synth::Scene t = synth::with_floor_drawn(s, 2 * kVox);
  EXPECT_EQ(t.volume.shape.nz, 40);
  EXPECT_EQ(t.volume.origin_mm, s.volume.origin_mm);
  // the slab rendered: the bottom slice at the wall's grey, the one above the top surface at the background's
  const auto g = synth::render_slab(d, synth::RenderParams{}, 0, d.volume.shape.nz);
  const synth::RenderParams rp;
  EXPECT_NEAR(double(g.view()(0, 28, 28)), rp.wall_level, 1.0);
  EXPECT_NEAR(double(g.view()(5 + 11, 28, 28)), rp.background_level, 1.0);
  EXPECT_THROW(synth::with_floor_drawn(s, 0.0), ParameterError);
  EXPECT_THROW(synth::with_floor_drawn(s, -1.0), ParameterError);
  EXPECT_THROW(synth::with_floor_drawn(s, std::nan("")), ParameterError);
  s.floor = synth::Floor{100.0, 0.0};  // above the volume
  EXPECT_THROW(synth::with_floor_drawn(s, 1.0), ParameterError);
}

TEST(Floor, SegmentationMasksTheFloor) {
  const synth::Scene s = floor_scene(40, 72, true, 9.37, true, 4);
  const auto grey = synth::render_slab(s, render_params(1.0, 0.1), 0, s.volume.shape.nz);
  SegmentParams p = scene_segment_params();
  index_t fg_masked = 0;
  for (FloorMode mode : {FloorMode::auto_detect, FloorMode::required, FloorMode::none}) {
    p.floor = mode;
    io::MemoryReader r(grey.view());
    RunReport rep;
    const Segmentation seg = segment(r, p, rep);
    ASSERT_TRUE(seg.tube);
    const StageRecord* st = nullptr;
    for (const auto& x : rep.stages())
      if (x.name == "floor") st = &x;
    ASSERT_NE(st, nullptr);
    if (mode == FloorMode::none) {
      EXPECT_FALSE(st->ran);
      EXPECT_FALSE(seg.floor);
      // the slab inside the bore stays: several times the particles' foreground, and more than the four components
      EXPECT_GT(seg.foreground_voxels, 3 * fg_masked);
      EXPECT_NE(seg.components.n_components, 4);
    } else {
      fg_masked = seg.foreground_voxels;
      EXPECT_TRUE(st->ran);
      ASSERT_TRUE(seg.floor);
      EXPECT_NEAR(seg.floor->z_vox, 9.37, 0.25);
      EXPECT_EQ(seg.components.n_components, 4);  // the four resting particles, each apart
    }
  }
  // required on a scan without a floor: an input error naming it
  const synth::Scene no = floor_scene(40, 72, true, 9.0, false, 4);
  const auto g2 = synth::render_slab(no, render_params(1.0, 0.1), 0, no.volume.shape.nz);
  io::MemoryReader r2(g2.view(), "nofloor");
  RunReport rep2;
  p.floor = FloorMode::required;
  try {
    (void)segment(r2, p, rep2);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("nofloor"), std::string::npos) << e.what();
  }
}

// A container LESS dense than the particles (tube and floor at 0.3, 0.4 and 0.6 of the particle contrast above the
// air; blur 1 voxel, noise 10 %), through segment(): the tube is found (its outer circle on the smoothed slice: the
// raw one put noise voxels outside the tube at 0.3), the floor too (its slices judged against the midpoint of
// the tube's levels: floor_threshold), its top within 0.15 voxel and its median level that of the container; the
// particles' threshold comes from the bore (bore_histogram: equal to the histogram counted voxel by voxel over the
// sampled slices) and is never below the global Otsu; the four resting particles come out apart.
TEST(Floor, ContainerLessDenseThanTheParticles) {
  for (double wf : {0.3, 0.4, 0.6}) {
    const synth::Scene s = floor_scene(40, 72, true, 9.37, true, 4);
    synth::RenderParams rp = render_params(1.0, 0.1);
    rp.wall_level = rp.background_level + wf * (rp.particle_level - rp.background_level);
    const double contrast = rp.particle_level - rp.background_level;
    const auto grey = synth::render_slab(s, rp, 0, s.volume.shape.nz);
    const std::uint16_t t = otsu_threshold(grey.view());
    SegmentParams p = scene_segment_params();
    p.floor = FloorMode::required;
    // this scene's floor outnumbers its four particles above the threshold, so the measured CNR is the floor's (2.3
    // at 0.3): the container's detection on the raw grey is what is tested here
    p.denoise_below_cnr = 0;
    io::MemoryReader r(grey.view());
    RunReport rep;
    const Segmentation seg = segment(r, p, rep);
    ASSERT_TRUE(seg.tube && seg.floor) << "wf " << wf << " t " << t << " lower " << seg.lower_threshold << " "
                                       << rep.table();
    const TubeFit& tube = *seg.tube;
    const FloorFit& floor = *seg.floor;
    // a 4-voxel wall blurred by σ = 1: its level is the blurred peak, a little under the plateau
    EXPECT_NEAR(tube.wall_level, rp.wall_level, 0.1 * contrast) << "wf " << wf;
    EXPECT_NEAR(tube.inner_radius_vox, 26.0, 0.3) << "wf " << wf;
    EXPECT_LE(floor_threshold(t, &tube), t);
    EXPECT_NEAR(floor.z_vox, 9.37, 0.15) << "wf " << wf;
    EXPECT_NEAR(floor.median_level, rp.wall_level, 0.05 * contrast) << "wf " << wf;
    EXPECT_GE(seg.threshold, t);
    EXPECT_EQ(seg.components.n_components, 4) << "wf " << wf;
    // the bore's histogram against a voxel-by-voxel count over the same slices
    const double z_min = floor.z_vox + 1.0;
    const Histogram h = bore_histogram(r, tube, 1.0, z_min, 8);
    Histogram ref;
    ref.counts.assign(65536, 0);
    const index_t z_lo = static_cast<index_t>(std::floor(z_min)) + 1, nz = grey.nz() - z_lo;
    for (index_t q = 0; q < 8; ++q) {
      const index_t z = z_lo + static_cast<index_t>(std::floor((double(q) + 0.5) * double(nz) / 8.0));
      for (index_t j = 0; j < grey.ny(); ++j)
        for (index_t k = 0; k < grey.nx(); ++k)
          if (tube_radial_distance_vox(tube, Vector3d(double(k), double(j), double(z))) < tube.inner_radius_vox - 1.0)
            ++ref.counts[grey(z, j, k)];
    }
    std::int64_t differ = 0;
    for (std::size_t v = 0; v < ref.counts.size(); ++v) differ += std::abs(ref.counts[v] - h.counts[v]);
    EXPECT_LE(differ, 2 * 8) << "wf " << wf;  // a voxel exactly on the mask's rounded boundary may go either way
    EXPECT_GT(h.total(), 8 * 1000);
  }
}
