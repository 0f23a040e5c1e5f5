// Slice pictures (ct/slices.hpp) of a rendered scene of two hexapods: picture sizes per plane and scale, the
// particles' colours at their centres and inside their arms (and not beyond the arm's tip or beside it), grey far
// from them, the contact colours at the contact points (z up in the xz and yz pictures), the grey window on the
// background and particle levels, the grey pixels against the volume's voxels, the slabs read (each slice once;
// only one slice for the xy picture alone), bad parameters. Then `ct analyze` + `ct slices` on data-synthetic/single:
// the PNGs decode at the expected size, and bad input names the culprit and writes nothing.
#include <gtest/gtest.h>

#include <algorithm>
#include <numbers>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

#include "ct/io/memory_reader.hpp"
#include "ct/slices.hpp"
#include "ct/synth/render.hpp"
#include "ct/synth/scene.hpp"
#include "testutil.hpp"

using namespace ct;
using Eigen::Vector3d;

namespace {

namespace fs = std::filesystem;

constexpr double kVox = 0.3, kD = 3.0, kL = 9.9;  // d = 10, L = 33 voxels: r = 5, h = 11.5 voxels
constexpr double kR = 5.0, kH = 11.5;

const Vector3d kA(20, 25, 22), kB(58, 30, 30);  // centres (voxels) of particles 7 and 12
const Eigen::Matrix3d kRA = Eigen::AngleAxisd(20 * std::numbers::pi / 180, Vector3d::UnitZ()).toRotationMatrix();
const Eigen::Matrix3d kRB = Eigen::AngleAxisd(35 * std::numbers::pi / 180, Vector3d::UnitZ()).toRotationMatrix();

synth::Scene two_hexapods() {
  synth::Scene s;
  s.volume.voxel_mm = kVox;
  s.volume.shape = {50, 60, 80};
  s.shapes = {StarShape::hexapod(kD, kL)};
  synth::SceneParticle a, b;
  a.id = 7, a.centre_mm = s.volume.to_mm(kA), a.R = kRA;
  b.id = 12, b.centre_mm = s.volume.to_mm(kB), b.R = kRB;
  s.particles = {a, b};
  return s;
}

std::vector<FoundParticle> found(const synth::Scene& s) {
  std::vector<FoundParticle> f;
  for (const auto& p : s.particles) {
    FoundParticle q;
    q.id = p.id;
    q.centre_vox = s.volume.to_vox(p.centre_mm);
    q.R = p.R;
    f.push_back(q);
  }
  return f;
}

FoundContact contact(Vector3d p, std::int64_t a, std::int64_t b) {
  FoundContact c;
  c.id_a = a, c.id_b = b, c.point_vox = p;
  return c;
}
// A particle–particle contact near the xy plane only, one high up in the xz plane, a wall contact low in it.
const Vector3d kNearXY(40, 50, 24), kHighXZ(40, 30, 45), kWallXZ(75, 30, 5);
std::vector<FoundContact> contacts() {
  return {contact(kNearXY, 7, 12), contact(kHighXZ, 7, 12), contact(kWallXZ, 12, kContactWall)};
}

// Counts the slabs read through it.
class CountingReader final : public io::SlabReader {
 public:
  explicit CountingReader(io::SlabReader& inner) : SlabReader(inner.info()), inner_(inner) {}
  std::vector<std::pair<index_t, index_t>> reads;

 protected:
  void read_impl(index_t z0, index_t n, void* dst) override {
    reads.emplace_back(z0, n);
    inner_.read(z0, n, dst);
  }

 private:
  io::SlabReader& inner_;
};

synth::RenderParams params() {
  synth::RenderParams r;
  r.blur_sigma_vox = 1.0;
  r.noise_sigma = 500.0;
  r.seed = 3;
  return r;
}

struct Fixture {
  synth::Scene scene = two_hexapods();
  Volume<std::uint16_t> grey = synth::render_slab(scene, params(), 0, scene.volume.shape.nz);
  SliceOptions options(double scale) const {
    SliceOptions o;
    o.shape = scene.shapes[0];
    o.voxel_mm = kVox;
    o.at_vox = Vector3d(kA.x(), kB.y(), kA.z());  // xy through A's centre, xz through B's, yz through A's
    o.scale = scale;
    return o;
  }
};

// The pixel at a volume point (x, y, z) in a picture of the given plane, by the header's conventions.
cv::Point pixel_of(SlicePlane p, const Vector3d& x, const Shape& sh, double s) {
  auto px = [s](double c) { return int(std::lround((c + 0.5) * s - 0.5)); };
  const double zup = double(sh.nz - 1) - x.z();
  switch (p) {
    case SlicePlane::xy: return {px(x.x()), px(x.y())};
    case SlicePlane::xz: return {px(x.x()), px(zup)};
    case SlicePlane::yz: return {px(x.y()), px(zup)};
  }
  return {};
}

// True when the pixel is the colour itself (outline, axis) or some grey blended with it at weight alpha.
bool carries(const cv::Vec3b& px, const cv::Vec3b& c, double alpha = SliceOptions{}.fill_alpha) {
  if (px == c) return true;
  for (int g = 0; g < 256; ++g) {
    bool ok = true;
    for (int ch = 0; ch < 3 && ok; ++ch) ok = std::abs(std::lround((1 - alpha) * g + alpha * c[ch]) - px[ch]) <= 1;
    if (ok) return true;
  }
  return false;
}
bool is_grey(const cv::Vec3b& px) { return px[0] == px[1] && px[1] == px[2]; }

cv::Vec3b at(const SlicePicture& p, cv::Point q) { return p.image.at<cv::Vec3b>(q); }

}  // namespace

TEST(Slices, PictureSizesPerPlaneAndScale) {
  Fixture f;
  io::MemoryReader r(f.grey.view());
  const auto fp = found(f.scene);
  for (double s : {1.0, 3.0}) {
    const auto pics = make_slices(r, fp, contacts(), f.options(s));
    ASSERT_EQ(pics.size(), 3u);
    const int k = int(s);
    EXPECT_EQ(pics[0].plane, SlicePlane::xy);
    EXPECT_EQ(pics[0].image.size(), cv::Size(80 * k, 60 * k));
    EXPECT_EQ(pics[1].plane, SlicePlane::xz);
    EXPECT_EQ(pics[1].image.size(), cv::Size(80 * k, 50 * k));
    EXPECT_EQ(pics[2].plane, SlicePlane::yz);
    EXPECT_EQ(pics[2].image.size(), cv::Size(60 * k, 50 * k));
    for (const auto& p : pics) {
      EXPECT_EQ(p.image.type(), CV_8UC3);
      EXPECT_EQ(p.grey.size(), p.image.size());
    }
    EXPECT_EQ(pics[0].index, 22);  // z of the xy slice
    EXPECT_EQ(pics[1].index, 30);  // y of the xz plane
    EXPECT_EQ(pics[2].index, 20);  // x of the yz plane
  }
}

TEST(Slices, ParticlesCarryTheirColourAndNothingElseDoes) {
  Fixture f;
  io::MemoryReader r(f.grey.view());
  const Shape sh = f.scene.volume.shape;
  const double s = 3;
  const auto pics = make_slices(r, found(f.scene), contacts(), f.options(s));
  const cv::Vec3b ca = particle_colour(7), cb = particle_colour(12);
  ASSERT_NE(ca, cb);
  EXPECT_FALSE(is_grey(ca));
  const SlicePicture &xy = pics[0], &xz = pics[1], &yz = pics[2];
  // at the centres
  EXPECT_TRUE(carries(at(xy, pixel_of(SlicePlane::xy, kA, sh, s)), ca)) << at(xy, pixel_of(SlicePlane::xy, kA, sh, s));
  EXPECT_FALSE(carries(at(xy, pixel_of(SlicePlane::xy, kA, sh, s)), cb));
  EXPECT_TRUE(carries(at(xz, pixel_of(SlicePlane::xz, kB, sh, s)), cb));
  EXPECT_TRUE(carries(at(yz, pixel_of(SlicePlane::yz, kA, sh, s)), ca));
  // A's +x arm (in the xy plane, turned 20° about z): inside up to the cap, not beyond it, not beside it
  const Vector3d ex = kRA.col(0), ey = kRA.col(1);
  for (const Vector3d& in : {Vector3d(kA + (kH + kR - 1) * ex), Vector3d(kA + 9 * ex + (kR - 1) * ey)})
    EXPECT_TRUE(carries(at(xy, pixel_of(SlicePlane::xy, in, sh, s)), ca)) << in.transpose();
  for (const Vector3d& out : {Vector3d(kA + (kH + kR + 1.5) * ex), Vector3d(kA + 9 * ex + (kR + 1.5) * ey)})
    EXPECT_TRUE(is_grey(at(xy, pixel_of(SlicePlane::xy, out, sh, s)))) << out.transpose();
  // B's +z arm stands up in the xz picture (z up): above B's centre, not below the −z arm's cap
  EXPECT_TRUE(carries(at(xz, pixel_of(SlicePlane::xz, kB + Vector3d(0, 0, kH + 2), sh, s)), cb));
  EXPECT_TRUE(is_grey(at(xz, pixel_of(SlicePlane::xz, kB - Vector3d(0, 0, kH + kR + 2), sh, s))));
  // far from any particle and contact: grey
  for (const Vector3d& far : {Vector3d(2, 2, 22), Vector3d(78, 58, 22), Vector3d(40, 10, 22)})
    EXPECT_TRUE(is_grey(at(xy, pixel_of(SlicePlane::xy, far, sh, s)))) << far.transpose();
  EXPECT_TRUE(is_grey(at(xz, pixel_of(SlicePlane::xz, Vector3d(5, 30, 45), sh, s))));
  EXPECT_TRUE(is_grey(at(yz, pixel_of(SlicePlane::yz, Vector3d(20, 55, 45), sh, s))));
}

TEST(Slices, ContactsAtTheirPointsInTheirColours) {
  Fixture f;
  io::MemoryReader r(f.grey.view());
  const Shape sh = f.scene.volume.shape;
  for (double s : {1.0, 3.0}) {
    const auto pics = make_slices(r, found(f.scene), contacts(), f.options(s));
    const SlicePicture &xy = pics[0], &xz = pics[1];
    EXPECT_EQ(at(xy, pixel_of(SlicePlane::xy, kNearXY, sh, s)), kContactColour) << s;
    EXPECT_EQ(at(xz, pixel_of(SlicePlane::xz, kHighXZ, sh, s)), kContactColour) << s;
    EXPECT_EQ(at(xz, pixel_of(SlicePlane::xz, kWallXZ, sh, s)), kWallContactColour) << s;
    // z is up: the contact high in the volume is near the top row, its mirror image is plain grey
    EXPECT_LT(pixel_of(SlicePlane::xz, kHighXZ, sh, s).y, 6 * s);
    const cv::Point mirror(pixel_of(SlicePlane::xz, kHighXZ, sh, s).x, int(std::lround((kHighXZ.z() + 0.5) * s - 0.5)));
    EXPECT_TRUE(is_grey(at(xz, mirror))) << s;
    // a contact 20 voxels off the plane is not drawn
    EXPECT_TRUE(is_grey(at(xz, pixel_of(SlicePlane::xz, kNearXY, sh, s)))) << s;
  }
}

TEST(Slices, GreyWindowSeparatesBackgroundAndParticles) {
  Fixture f;
  io::MemoryReader r(f.grey.view());
  const Shape sh = f.scene.volume.shape;
  const double s = 2;
  const auto pics = make_slices(r, found(f.scene), {}, f.options(s));
  const SlicePicture& xz = pics[1];
  // the window: the 0.5 % and 99.5 % of the plane's voxels, computed here from the volume
  std::vector<double> v;
  for (index_t i = 0; i < sh.nz; ++i)
    for (index_t k = 0; k < sh.nx; ++k) v.push_back(f.grey(i, 30, k));
  std::sort(v.begin(), v.end());
  auto q = [&](double p) {
    const double rk = p / 100 * double(v.size() - 1);
    const auto lo = std::size_t(rk);
    return v[lo] + (rk - double(lo)) * (v[std::min(lo + 1, v.size() - 1)] - v[lo]);
  };
  EXPECT_NEAR(xz.window_low, q(0.5), 1e-6);
  EXPECT_NEAR(xz.window_high, q(99.5), 1e-6);
  EXPECT_LT(xz.window_low, 6000);   // background 6000, noise σ 500
  EXPECT_GT(xz.window_high, 26000);  // particles 26000
  // every pixel is its voxel's windowed value (z up)
  int wrong = 0;
  for (index_t i = 0; i < sh.nz; ++i)
    for (index_t k = 0; k < sh.nx; ++k) {
      const cv::Point p = pixel_of(SlicePlane::xz, Vector3d(double(k), 30, double(i)), sh, s);
      const double g = std::clamp((f.grey(i, 30, k) - xz.window_low) / (xz.window_high - xz.window_low) * 255, 0.0, 255.0);
      wrong += std::abs(xz.grey.at<std::uint8_t>(p) - std::lround(g)) > 0;
    }
  EXPECT_EQ(wrong, 0);
  // background low, particle interior high: distinct ranges
  const int bg = xz.grey.at<std::uint8_t>(pixel_of(SlicePlane::xz, Vector3d(5, 30, 45), sh, s));
  const int fg = xz.grey.at<std::uint8_t>(pixel_of(SlicePlane::xz, kB + Vector3d(0, 0, 6), sh, s));
  EXPECT_LT(bg, 50);
  EXPECT_GT(fg, 200);
}

TEST(Slices, ReadsEachSliceOnceAndOnlyTheOneForXyAlone) {
  Fixture f;
  io::MemoryReader mem(f.grey.view());
  const auto fp = found(f.scene);
  {
    CountingReader r(mem);
    SliceOptions o = f.options(1);
    o.planes = {true, false, false};
    const auto pics = make_slices(r, fp, contacts(), o);
    ASSERT_EQ(pics.size(), 1u);
    EXPECT_EQ(r.reads, (std::vector<std::pair<index_t, index_t>>{{22, 1}}));
  }
  CountingReader r(mem);
  SliceOptions o = f.options(1);
  o.slab_slices = 7;
  const auto sliced = make_slices(r, fp, contacts(), o);
  std::vector<int> times(std::size_t(f.scene.volume.shape.nz), 0);
  for (auto [z0, n] : r.reads) {
    EXPECT_LE(n, 7);
    for (index_t z = z0; z < z0 + n; ++z) ++times[std::size_t(z)];
  }
  EXPECT_EQ(times, std::vector<int>(times.size(), 1));
  // the same pictures as from one big slab
  o.slab_slices = 64;
  const auto whole = make_slices(mem, fp, contacts(), o);
  for (std::size_t q = 0; q < 3; ++q) EXPECT_EQ(cv::norm(sliced[q].image, whole[q].image, cv::NORM_INF), 0) << q;
}

TEST(Slices, BadParametersAreRefused) {
  Fixture f;
  io::MemoryReader r(f.grey.view());
  const auto fp = found(f.scene);
  auto refused = [&](SliceOptions o, const std::string& word) {
    try {
      make_slices(r, fp, {}, o);
      ADD_FAILURE() << "accepted: " << word;
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find(word), std::string::npos) << e.what();
    }
  };
  SliceOptions o = f.options(1);
  o.at_vox = Vector3d(80, 10, 10);  // x index 80 of 0..79
  refused(o, "outside the volume");
  o.at_vox = Vector3d(10, 10, -0.6);
  refused(o, "outside the volume");
  o = f.options(std::numeric_limits<double>::quiet_NaN());
  refused(o, "scale");
  o = f.options(-2);
  refused(o, "scale");
  o = f.options(200);  // 80 × 80 voxels → 16000 × 16000 pixels: 2.6e8 pixels, over the 2^26 limit
  refused(o, "lower the scale");
  o = f.options(1);
  o.slab_slices = 0;
  refused(o, "slab_slices");
  o = f.options(1);
  o.low_percentile = 99.9;
  refused(o, "percentiles");
  o = f.options(1);
  o.at_vox = Vector3d(79.4, 59.4, 49.4);  // the last voxels: accepted
  EXPECT_NO_THROW(make_slices(r, fp, {}, o));
}

TEST(Slices, PngWrittenAndDecodedIntact) {
  Fixture f;
  io::MemoryReader r(f.grey.view());
  test::TempDir tmp;
  const auto pics = make_slices(r, found(f.scene), contacts(), f.options(2));
  const auto files = write_slices(tmp.path, pics);
  ASSERT_EQ(files.size(), 3u);
  for (std::size_t q = 0; q < 3; ++q) {
    EXPECT_EQ(files[q].filename(), slice_file_name(pics[q].plane));
    const cv::Mat back = cv::imread(files[q].string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(back.empty()) << files[q];
    EXPECT_EQ(cv::norm(back, pics[q].composed(), cv::NORM_INF), 0) << files[q];
  }
  for (const auto& e : fs::directory_iterator(tmp.path))  // no temporary file left
    EXPECT_EQ(e.path().filename().string().rfind(".", 0), std::string::npos) << e.path();
  EXPECT_THROW(write_png(tmp / "no_folder" / "x.png", pics[0].image), ResourceError);
}

TEST(AppSlices, AnalyzeThenSlicesOfTheSingleHexapod) {
  test::TempDir tmp;
  const fs::path src = CT_SOURCE_DIR, volume = src / "data-synthetic/single/volume.raw";
  const std::string a = (tmp / "a").string(), pics = (tmp / "pics").string();
  std::string log;
  ASSERT_EQ(test::ct_cli("analyze " + volume.string() + " --out " + a + " --d-mm 3 --L-mm 9.9", &log), 0) << log;
  const auto particles = read_found_particles(tmp / "a" / "particles.csv");
  ASSERT_EQ(particles.size(), 1u);
  const Vector3d c = particles[0].centre_vox;
  ASSERT_EQ(test::ct_cli(fmt::format("slices {} {} --out {} --scale 2 --at {} {} {}", volume.string(), a, pics, c.x(),
                                     c.y(), c.z()),
                         &log),
            0)
      << log;
  const cv::Vec3b colour = particle_colour(particles[0].id);
  for (const char* name : {"slice_xy.png", "slice_xz.png", "slice_yz.png"}) {
    const cv::Mat m = cv::imread((tmp / "pics" / name).string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(m.empty()) << name;
    // 48³ × 2, with the legend strip below (as wide as its text needs)
    EXPECT_EQ(m.size(), cv::Size(kLegendMinWidth, 96 + kLegendHeight)) << name;
  }
  const cv::Mat xy = cv::imread((tmp / "pics" / "slice_xy.png").string(), cv::IMREAD_COLOR);
  const cv::Point pc(int(std::lround((c.x() + 0.5) * 2 - 0.5)), int(std::lround((c.y() + 0.5) * 2 - 0.5)));
  EXPECT_TRUE(carries(xy.at<cv::Vec3b>(pc), colour)) << xy.at<cv::Vec3b>(pc);
  EXPECT_TRUE(is_grey(xy.at<cv::Vec3b>(1, 1)));
  // default: into the analysis folder, through the volume centre
  ASSERT_EQ(test::ct_cli("slices " + volume.string() + " " + a, &log), 0) << log;
  const cv::Mat yz = cv::imread((tmp / "a" / "slice_yz.png").string(), cv::IMREAD_COLOR);
  EXPECT_EQ(yz.size(), cv::Size(816, 816 + kLegendHeight));  // automatic: ⌈800 / 48⌉ = 17 pixels per voxel

  // bad input: the message names it, the exit is non-zero, nothing is written
  const std::string bad = (tmp / "bad").string();
  auto refused = [&](const std::string& args, const std::string& word) {
    EXPECT_NE(test::ct_cli("slices " + args + " --out " + bad, &log), 0) << args;
    EXPECT_NE(log.find(word), std::string::npos) << args << "\n" << log;
    EXPECT_FALSE(fs::exists(tmp / "bad" / "slice_xy.png")) << args;
  };
  fs::create_directories(tmp / "empty");
  refused(volume.string() + " " + (tmp / "empty").string(), "particles.csv");
  fs::create_directories(tmp / "noreport");
  fs::copy_file(tmp / "a" / "particles.csv", tmp / "noreport" / "particles.csv");
  refused(volume.string() + " " + (tmp / "noreport").string(), "report.json");
  refused((tmp / "no_volume.raw").string() + " " + a, "no_volume.raw");
  refused(volume.string() + " " + a + " --at 10 10 48", "outside the volume");
  refused(volume.string() + " " + a + " --at -1 10 10", "outside the volume");
  refused(volume.string() + " " + a + " --scale 0", "--scale");
  refused(volume.string() + " " + a + " --scale -2", "--scale");
  refused((src / "data-synthetic/pairs/volume.raw").string() + " " + a, "measured a volume");
  EXPECT_FALSE(fs::exists(tmp / "bad"));
}

// The default scale gives a picture a person reads, and the written strip carries a scale bar of a round length in mm
// whose pixels match the scale.
TEST(Slices, AutomaticScaleAndLegend) {
  EXPECT_EQ(auto_slice_scale(Shape{224, 224, 224}), 4.0);  // 896 pixels
  EXPECT_EQ(auto_slice_scale(Shape{1500, 1500, 1500}), 1.0);
  EXPECT_EQ(auto_slice_scale(Shape{10, 800, 20}), 1.0);
  EXPECT_EQ(auto_slice_scale(Shape{10, 799, 20}), 2.0);
  Fixture f;
  io::MemoryReader r(f.grey.view());
  SliceOptions o = f.options(0);  // automatic
  const auto pics = make_slices(r, found(f.scene), contacts(), o);
  const double s = auto_slice_scale(f.grey.shape());
  int longest = 0;  // over the three pictures: the volume's longest axis at ≥ 800 pixels
  for (const SlicePicture& p : pics) longest = std::max({longest, p.image.cols, p.image.rows});
  EXPECT_GE(longest, kReadablePictureSide);
  for (const SlicePicture& p : pics) {
    EXPECT_EQ(p.scale, s);
    ASSERT_EQ(p.legend.rows, kLegendHeight);
    // a round length: 1, 2 or 5 × 10^k mm, within a quarter of the strip, drawn scale_bar_mm / voxel_mm × s long
    const double e = std::pow(10.0, std::floor(std::log10(p.scale_bar_mm)));
    const double m = p.scale_bar_mm / e;
    EXPECT_TRUE(std::abs(m - 1) < 1e-9 || std::abs(m - 2) < 1e-9 || std::abs(m - 5) < 1e-9) << p.scale_bar_mm;
    EXPECT_EQ(p.scale_bar_px, int(std::lround(p.scale_bar_mm / o.voxel_mm * s)));
    EXPECT_LE(p.scale_bar_px, 0.25 * p.legend.cols);
    EXPECT_GT(p.scale_bar_px, 0.25 * p.legend.cols / 2.5);  // the longest round length that fits
    // the bar's pixels are white on the strip's middle row, the strip black just past its end
    const int y = kLegendHeight / 2;
    EXPECT_EQ(p.legend.at<cv::Vec3b>(y, 8 + p.scale_bar_px / 2), cv::Vec3b(255, 255, 255));
    EXPECT_EQ(p.legend.at<cv::Vec3b>(y - 4, 8 + p.scale_bar_px / 2), cv::Vec3b(0, 0, 0));
    const cv::Mat c = p.composed();
    EXPECT_EQ(c.rows, p.image.rows + kLegendHeight);
    EXPECT_EQ(cv::norm(c(cv::Rect(0, 0, p.image.cols, p.image.rows)), p.image, cv::NORM_INF), 0);
  }
  o.legend = false;
  for (const SlicePicture& p : make_slices(r, found(f.scene), contacts(), o)) {
    EXPECT_TRUE(p.legend.empty());
    EXPECT_EQ(p.composed().size(), p.image.size());
  }
}
