// TIFF volumes: multi-page classic and BigTIFF, strips and tiles, folders of numbered slices; round trips,
// files written by the peer (python3-tifffile) and our files read by it, and every rejection of issue 2.
#include <gtest/gtest.h>

#include "ct/io/raw_json.hpp"
#include "ct/io/tiff.hpp"
#include "test_io_util.hpp"

using namespace ct;
using namespace ct::io;
using namespace ct::test;

namespace {

const Spacing kAniso{0.08, 0.05, 0.03};

template <class T>
void round_trip() {
  TempDir tmp;
  auto v = random_volume<T>({5, 7, 9}, kAniso, 21);
  write_tiff(tmp / "v.tif", v);
  EXPECT_EQ(names_in(tmp.path), std::set<std::string>{"v.tif"});
  auto r = open_volume(tmp / "v.tif");
  EXPECT_EQ(r->info().format, Format::tiff);
  EXPECT_EQ(r->info().shape, v.shape());
  EXPECT_EQ(r->info().dtype, dtype_of<T>::value);
  EXPECT_TRUE(r->info().spacing_known);  // from the JSON ImageDescription
  EXPECT_EQ(r->info().spacing, kAniso);
  auto back = std::get<Volume<T>>(r->read_all());
  EXPECT_TRUE(same_volume(back, v));
}

// The peer writes TIFFs from .npy files in `dir`, or reads ours; FAILS the test when python/tifffile is missing.
void peer(const std::string& code, const fs::path& dir) {
  ASSERT_TRUE(peers_available()) << "python3 with numpy/scipy/skimage is required (setup.sh installs it)";
  std::string out;
  const int rc = run_python("import sys, numpy as np, tifffile\nd = sys.argv[1]\n" + code, {dir.string()}, &out);
  ASSERT_EQ(rc, 0) << out;
}

}  // namespace

TEST(IoTiff, RoundTripU8) { round_trip<std::uint8_t>(); }
TEST(IoTiff, RoundTripU16) { round_trip<std::uint16_t>(); }
TEST(IoTiff, RoundTripU32) { round_trip<std::uint32_t>(); }
TEST(IoTiff, RoundTripF32) { round_trip<float>(); }

TEST(IoTiff, StridedCropAndSlabReads) {
  TempDir tmp;
  auto v = random_volume<std::uint16_t>({12, 40, 33}, kAniso, 4);
  auto crop = v.crop({2, 3, 4}, {7, 30, 21});
  write_tiff(tmp / "c.tif", crop);
  auto r = open_volume(tmp / "c.tif");
  auto full = r->read_slab<std::uint16_t>(0, 7);
  EXPECT_TRUE(same_volume(full, Volume<std::uint16_t>::copy_of(crop)));
  for (index_t z0 = 0; z0 < 7; ++z0)
    for (index_t n = 1; z0 + n <= 7; n += 3)
      EXPECT_TRUE(same_volume(r->read_slab<std::uint16_t>(z0, n), Volume<std::uint16_t>::copy_of(full.view().slab(z0, n))));
  // Pages read in any order (random access by directory offset).
  EXPECT_TRUE(same_volume(r->read_slab<std::uint16_t>(6, 1), Volume<std::uint16_t>::copy_of(full.view().slab(6, 1))));
  EXPECT_TRUE(same_volume(r->read_slab<std::uint16_t>(0, 1), Volume<std::uint16_t>::copy_of(full.view().slab(0, 1))));
}

TEST(IoTiff, BigTiffOnRequestAndStreaming) {
  TempDir tmp;
  auto v = random_volume<float>({6, 5, 4}, kAniso, 7);
  WriteOptions o;
  o.bigtiff = true;
  auto w = open_writer(tmp / "b.tiff", v.shape(), DType::f32, kAniso, o);
  w->write(v.view().slab(0, 2));
  w->write(v.view().slab(2, 4));
  w->commit();
  const std::string head = read_bytes(tmp / "b.tiff").substr(0, 4);
  EXPECT_EQ(head, std::string("II+\0", 4));  // BigTIFF magic 43
  auto r = open_volume(tmp / "b.tiff");
  EXPECT_NE(r->info().detail.find("BigTIFF"), std::string::npos);
  EXPECT_TRUE(same_volume(std::get<Volume<float>>(r->read_all()), v));
}

TEST(IoTiff, BigTiffChosenAutomaticallyBeyond4GiB) {
  // Only the decision: the writers are dropped before writing, so nothing of the 4 GiB is written.
  TempDir tmp;
  EXPECT_EQ(open_writer(tmp / "a.tif", {1100, 1400, 1400}, DType::u16, {})->info().detail, "BigTIFF");  // 4.3 GB
  EXPECT_EQ(open_writer(tmp / "b.tif", {1000, 1000, 1000}, DType::u16, {})->info().detail, "TIFF");     // 2.0 GB
  EXPECT_EQ(open_writer(tmp / "c.tif", {1024, 1024, 1024}, DType::u32, {})->info().detail, "BigTIFF");  // 4.29 GB
  EXPECT_TRUE(names_in(tmp.path).empty());
}

TEST(IoTiff, ReadsPeerWrittenFiles) {
  TempDir tmp;
  auto u16 = random_volume<std::uint16_t>({4, 20, 30}, {}, 1);
  auto f32 = random_volume<float>({3, 20, 30}, {}, 2);
  auto u8 = random_volume<std::uint8_t>({5, 33, 40}, {}, 3);
  auto u32 = random_volume<std::uint32_t>({2, 7, 5}, {}, 4);
  write_npy(tmp / "u16.npy", u16);
  write_npy(tmp / "f32.npy", f32);
  write_npy(tmp / "u8.npy", u8);
  write_npy(tmp / "u32.npy", u32);
  peer(R"(
u16 = np.load(d + '/u16.npy'); f32 = np.load(d + '/f32.npy'); u8 = np.load(d + '/u8.npy'); u32 = np.load(d + '/u32.npy')
tifffile.imwrite(d + '/classic.tif', u16, photometric='minisblack')
tifffile.imwrite(d + '/big.tif', u16, bigtiff=True, photometric='minisblack')
tifffile.imwrite(d + '/tiled.tif', f32, tile=(16, 16), photometric='minisblack')
tifffile.imwrite(d + '/tiled_zlib_be.tif', u8, tile=(16, 32), compression='zlib', byteorder='>', photometric='minisblack')
tifffile.imwrite(d + '/strips_pred.tif', u16, compression='zlib', predictor=True, rowsperstrip=3, photometric='minisblack')
tifffile.imwrite(d + '/be32.tif', u32, byteorder='>', bigtiff=True, photometric='minisblack')
tifffile.imwrite(d + '/single.tif', u16[0], photometric='minisblack', rowsperstrip=4)
tifffile.imwrite(d + '/single_tiled.tif', f32[0], photometric='minisblack', tile=(16, 16))
)", tmp.path);
  auto check = [&](const char* name, const auto& expect, bool big, bool tiled) {
    using T = typename std::decay_t<decltype(expect)>::value_type;
    SCOPED_TRACE(name);
    auto r = open_volume(tmp / name);
    EXPECT_EQ(r->info().shape, expect.shape());
    EXPECT_EQ(r->info().detail.find("BigTIFF") != std::string::npos, big) << r->info().detail;
    EXPECT_EQ(r->info().detail.find("tiles") != std::string::npos, tiled) << r->info().detail;
    EXPECT_FALSE(r->info().spacing_known);  // tifffile's description has no voxel size
    EXPECT_TRUE(same_volume(std::get<Volume<T>>(r->read_all()), expect));
    const index_t z = expect.nz() - 1;
    EXPECT_TRUE(same_volume(r->read_slab<T>(z, 1), Volume<T>::copy_of(expect.view().slab(z, 1))));
  };
  check("classic.tif", u16, false, false);
  check("big.tif", u16, true, false);
  check("tiled.tif", f32, false, true);
  check("tiled_zlib_be.tif", u8, false, true);
  check("strips_pred.tif", u16, false, false);
  check("be32.tif", u32, true, false);

  // tifffile puts a single page's directory before its pixel data: a cut at the end leaves the directory intact
  // and strips (tiles) pointing beyond the end of the file, which open_volume reports before any stage runs.
  check("single.tif", Volume<std::uint16_t>::copy_of(u16.view().slab(0, 1)), false, false);
  truncate_to(tmp / "single.tif", fs::file_size(tmp / "single.tif") - 10);
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "single.tif"); },
                                      {"single.tif", "page 0", "truncated", "strip 4"}));
  truncate_to(tmp / "single_tiled.tif", fs::file_size(tmp / "single_tiled.tif") - 10);
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "single_tiled.tif"); },
                                      {"single_tiled.tif", "truncated", "tile 3"}));
  // Multi-page: tifffile writes the later directories at the end, so a cut loses them.
  truncate_to(tmp / "classic.tif", fs::file_size(tmp / "classic.tif") - 30);  // (the last 16 bytes are padding)
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "classic.tif"); }, {"classic.tif", "page 3"}));
}

TEST(IoTiff, PeerReadsOurFiles) {
  TempDir tmp;
  auto u16 = random_volume<std::uint16_t>({4, 9, 11}, kAniso, 5);
  auto f32 = random_volume<float>({3, 8, 6}, kAniso, 6);
  write_npy(tmp / "u16.npy", u16);
  write_npy(tmp / "f32.npy", f32);
  write_tiff(tmp / "u16.tif", u16);
  WriteOptions big;
  big.bigtiff = true;
  write_tiff(tmp / "f32.tif", f32, big);
  peer(R"(
import json
for name, big in (('u16', False), ('f32', True)):
    a = np.load(d + '/' + name + '.npy')
    with tifffile.TiffFile(d + '/' + name + '.tif') as t:
        assert t.is_bigtiff == big, name
        b = np.stack([p.asarray() for p in t.pages])
        assert b.shape == a.shape, (b.shape, a.shape)
        assert b.dtype == a.dtype, (b.dtype, a.dtype)
        assert np.array_equal(a, b), name
        # ImageJ's hyperstack calibration, as Fiji reads it
        assert t.is_imagej, name
        meta = t.imagej_metadata
        assert meta['unit'] == 'mm' and abs(meta['spacing'] - 0.08) < 1e-12, meta
        xres = t.pages[0].tags['XResolution'].value
        yres = t.pages[0].tags['YResolution'].value
        assert abs(xres[0] / xres[1] - 1 / 0.03) < 1e-4 and abs(yres[0] / yres[1] - 1 / 0.05) < 1e-4, (xres, yres)
        assert t.pages[0].tags['ResolutionUnit'].value == 1, 'resolution unit none'
)", tmp.path);
}

TEST(IoTiff, FolderOfNumberedSlicesInNaturalOrder) {
  TempDir tmp;
  auto v = random_volume<std::uint16_t>({4, 20, 30}, {}, 8);
  write_npy(tmp / "v.npy", v);
  fs::create_directory(tmp / "stack");
  peer(R"(
v = np.load(d + '/v.npy')
for k, n in enumerate((9, 10, 11, 100)):
    tifffile.imwrite(d + '/stack/slice_%d.tif' % n, v[k])
open(d + '/stack/notes.txt', 'w').write('ignored')
open(d + '/stack/.hidden.tif', 'w').write('ignored')
)", tmp.path);
  auto r = open_volume(tmp / "stack");
  EXPECT_EQ(r->info().format, Format::tiff_stack);
  EXPECT_EQ(r->info().shape, v.shape());
  EXPECT_FALSE(r->info().spacing_known);
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint16_t>>(r->read_all()), v));
  EXPECT_TRUE(same_volume(r->read_slab<std::uint16_t>(2, 2), Volume<std::uint16_t>::copy_of(v.view().slab(2, 2))));

  // A sidecar beside the folder gives the voxel size; its shape must agree.
  write_bytes(tmp / "stack.json", R"({"voxel_size_mm": [0.1, 0.02, 0.03], "shape": [4, 20, 30]})");
  EXPECT_EQ(open_volume(tmp / "stack")->info().spacing, (Spacing{0.1, 0.02, 0.03}));
  write_bytes(tmp / "stack.json", R"({"voxel_size_mm": 0.1, "shape": [5, 20, 30]})");
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "stack"); }, {"stack.json", "(5, 20, 30)", "(4, 20, 30)"}));
  fs::remove(tmp / "stack.json");

  // Our own single-slice writer makes a folder the reader accepts too.
  fs::create_directory(tmp / "own");
  for (index_t z = 0; z < 4; ++z) write_tiff(tmp / "own" / ("img" + std::to_string(z + 1) + ".tiff"), v.view().slab(z, 1));
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint16_t>>(read_volume(tmp / "own")), v));

  // A slice of another size, or another type, or garbage: InputError naming the first offending slice.
  auto odd = random_volume<std::uint16_t>({1, 20, 31}, {}, 1);
  write_tiff(tmp / "own" / "img3.tiff", odd);
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "own"); }, {"img3.tiff", "width 31 height 20", "img1.tiff", "width 30 height 20"}));
  auto f = random_volume<float>({1, 20, 30}, {}, 1);
  write_tiff(tmp / "own" / "img3.tiff", f);
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "own"); }, {"img3.tiff", "float32"}));
  write_bytes(tmp / "own" / "img3.tiff", garbage(500, 3));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "own"); }, {"img3.tiff", "not a TIFF"}));
  write_bytes(tmp / "own" / "img3.tiff", "");
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "own"); }, {"img3.tiff", "empty"}));
  write_tiff(tmp / "own" / "img3.tiff", v.view().slab(2, 2));  // two pages in one slice file
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "own"); }, {"img3.tiff", "more than one page"}));
  fs::create_directory(tmp / "empty");
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "empty"); }, {"empty", "no .tif"}));
}

TEST(IoTiff, NaturalOrder) {
  EXPECT_TRUE(natural_less("slice_2.tif", "slice_10.tif"));
  EXPECT_FALSE(natural_less("slice_10.tif", "slice_2.tif"));
  EXPECT_TRUE(natural_less("a9b", "a10a"));
  EXPECT_TRUE(natural_less("a0010", "a11"));
  EXPECT_TRUE(natural_less("x1y2", "x1y10"));
  EXPECT_TRUE(natural_less("abc", "abd"));
  EXPECT_TRUE(natural_less("ab", "abc"));
  EXPECT_TRUE(natural_less("a01", "a1") != natural_less("a1", "a01"));  // total order on equal numbers
  EXPECT_FALSE(natural_less("a1", "a1"));
  EXPECT_TRUE(natural_less("s_99999999999999999999998", "s_99999999999999999999999"));  // no overflow
}

TEST(IoTiff, RejectsBadInputsNamingTheFile) {
  TempDir tmp;
  auto v = random_volume<std::uint16_t>({4, 20, 30}, kAniso, 9);
  const fs::path f = tmp / "v.tif";
  write_tiff(f, v);
  const auto size = fs::file_size(f);
  auto open = [&] { open_volume(f); };

  truncate_to(f, size / 2);
  EXPECT_TRUE(throws_with<InputError>(open, {"v.tif"}));
  write_tiff(f, v);
  truncate_to(f, 4);
  EXPECT_TRUE(throws_with<InputError>(open, {"v.tif"}));
  write_bytes(f, "");
  EXPECT_TRUE(throws_with<InputError>(open, {"v.tif", "empty"}));
  fs::remove(f);
  EXPECT_TRUE(throws_with<InputError>(open, {"v.tif", "does not exist"}));
  write_bytes(f, garbage(4000, 1));
  EXPECT_TRUE(throws_with<InputError>(open, {"v.tif", "not a TIFF file"}));
  write_bytes(f, std::string("II*\0", 4) + garbage(4000, 2));  // the right magic, garbage after it
  EXPECT_TRUE(throws_with<InputError>(open, {"v.tif"}));

  // Sidecar or options that disagree with the file: wrong shape (more pages than said: oversized), wrong dtype.
  write_tiff(f, v);
  write_bytes(tmp / "v.tif.json", R"({"shape": [3, 20, 30]})");
  EXPECT_TRUE(throws_with<InputError>(open, {"v.tif.json", "(3, 20, 30)", "(4, 20, 30)"}));
  write_bytes(tmp / "v.tif.json", R"({"dtype": "uint8"})");
  EXPECT_TRUE(throws_with<InputError>(open, {"v.tif.json", "uint8", "uint16"}));
  write_bytes(tmp / "v.tif.json", R"({"voxel_size_mm": [1, 2, 3]})");
  EXPECT_EQ(open_volume(f)->info().spacing, (Spacing{1, 2, 3}));  // the sidecar wins over the description
  fs::remove(tmp / "v.tif.json");
  OpenOptions o;
  o.shape = Shape{4, 30, 20};
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(f, o); }, {"v.tif", "(4, 20, 30)", "(4, 30, 20)"}));
  o = {};
  o.spacing = Spacing{2, 2, 2};
  EXPECT_EQ(open_volume(f, o)->info().spacing, Spacing::isotropic(2));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(f)->read_slab<float>(0, 1); }, {"v.tif", "uint16", "float32"}));

  // Wrong sample types and layouts, written by the peer.
  peer(R"(
a = np.arange(2 * 6 * 7).reshape(2, 6, 7)
tifffile.imwrite(d + '/i16.tif', a.astype(np.int16), photometric='minisblack')
tifffile.imwrite(d + '/f64.tif', a.astype(np.float64), photometric='minisblack')
tifffile.imwrite(d + '/rgb.tif', np.zeros((6, 7, 3), np.uint8), photometric='rgb')
with tifffile.TiffWriter(d + '/mixed.tif') as w:
    w.write(a[0].astype(np.uint16)); w.write(a[1, :5].astype(np.uint16))
with tifffile.TiffWriter(d + '/mixedtype.tif') as w:
    w.write(a[0].astype(np.uint16)); w.write(a[1].astype(np.float32))
)", tmp.path);
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "i16.tif"); }, {"i16.tif", "16-bit signed integer"}));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "f64.tif"); }, {"f64.tif", "64-bit float"}));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "rgb.tif"); }, {"rgb.tif", "3 samples per pixel"}));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "mixed.tif"); }, {"mixed.tif", "page 1", "width 7 height 5", "width 7 height 6"}));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "mixedtype.tif"); }, {"mixedtype.tif", "page 1", "float32"}));
}

TEST(IoTiff, TruncatedStripIsFoundAtOpen) {
  TempDir tmp;
  auto v = random_volume<std::uint8_t>({3, 64, 64}, kAniso, 9);
  write_tiff(tmp / "t.tif", v);
  // Our writer puts each page's pixel data before its directory: any cut loses a directory or data.
  const std::string full = read_bytes(tmp / "t.tif");
  for (std::size_t cut : {full.size() - 1, full.size() - 200, full.size() / 2, std::size_t(100), std::size_t(9)}) {
    write_bytes(tmp / "t.tif", full.substr(0, cut));
    EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "t.tif")->read_all(); }, {"t.tif"})) << cut;
  }
}

TEST(IoTiff, WriterFailureLeavesNothing) {
  TempDir tmp;
  auto v = random_volume<std::uint16_t>({4, 20, 30}, kAniso, 9);
  EXPECT_TRUE(throws_with<ResourceError>([&] { write_tiff(tmp / "missing" / "v.tif", v); }, {"v.tif"}));
  {
    FileSizeLimit limit(2000);
    EXPECT_TRUE(throws_with<ResourceError>([&] { write_tiff(tmp / "full.tif", v); }, {"full.tif"}));
  }
  {
    auto w = open_writer(tmp / "half.tif", v.shape(), DType::u16, kAniso);
    w->write(v.view().slab(0, 2));
  }
  EXPECT_TRUE(names_in(tmp.path).empty());
}

// The voxel size from the metadata that ImageJ / Fiji and OME writers put in a TIFF (written here by tifffile, the
// peer): ImageJ's unit, spacing and resolution in µm and in mm, OME-XML's PhysicalSize* in µm and nm; an unknown unit
// or a non-positive size is an input error naming the file and the field; an uncalibrated ImageJ file has no size.
TEST(IoTiff, VoxelSizeFromImageJAndOmeMetadata) {
  TempDir tmp;
  peer(R"(
a = (np.arange(4 * 6 * 5, dtype=np.uint16).reshape(4, 6, 5) * 7)
tifffile.imwrite(d + '/ij_um.tif', a, imagej=True, resolution=(1 / 30.0, 1 / 50.0), metadata={'spacing': 80.0, 'unit': 'um'})
tifffile.imwrite(d + '/ij_micron.tif', a, imagej=True, resolution=(1 / 30.0, 1 / 50.0), metadata={'spacing': 80.0, 'unit': 'micron'})
tifffile.imwrite(d + '/ij_mm.tif', a, imagej=True, resolution=(1 / 0.03, 1 / 0.05), metadata={'spacing': 0.08, 'unit': 'mm'})
tifffile.imwrite(d + '/ij_pixel.tif', a, imagej=True)
tifffile.imwrite(d + '/ij_escaped_mu.tif', a, imagej=True, resolution=(1 / 30.0, 1 / 50.0), metadata={'spacing': 80.0, 'unit': '\\u00B5m'})
tifffile.imwrite(d + '/ij_furlong.tif', a, imagej=True, resolution=(1, 1), metadata={'spacing': 1.0, 'unit': 'furlong'})
tifffile.imwrite(d + '/ij_negative.tif', a, imagej=True, resolution=(1, 1), metadata={'spacing': -2.0, 'unit': 'mm'})
tifffile.imwrite(d + '/ome_um.ome.tif', a, ome=True, metadata={'axes': 'ZYX', 'PhysicalSizeX': 30.0,
                 'PhysicalSizeY': 50.0, 'PhysicalSizeZ': 80.0, 'PhysicalSizeXUnit': 'µm', 'PhysicalSizeYUnit': 'µm',
                 'PhysicalSizeZUnit': 'µm'})
tifffile.imwrite(d + '/ome_nm.ome.tif', a, ome=True, metadata={'axes': 'ZYX', 'PhysicalSizeX': 30000.0,
                 'PhysicalSizeY': 50000.0, 'PhysicalSizeZ': 80000.0, 'PhysicalSizeXUnit': 'nm',
                 'PhysicalSizeYUnit': 'nm', 'PhysicalSizeZUnit': 'nm'})
tifffile.imwrite(d + '/ome_zero.ome.tif', a, ome=True, metadata={'axes': 'ZYX', 'PhysicalSizeX': 0.0,
                 'PhysicalSizeY': 50.0, 'PhysicalSizeZ': 80.0})
)", tmp.path);
  const Spacing want{0.08, 0.05, 0.03};  // z, y, x
  for (const char* f : {"ij_um.tif", "ij_micron.tif", "ij_mm.tif", "ome_um.ome.tif", "ome_nm.ome.tif"}) {
    auto r = open_volume(tmp / f);
    EXPECT_TRUE(r->info().spacing_known) << f;
    EXPECT_NEAR(r->info().spacing.z_mm, want.z_mm, 1e-9) << f;
    EXPECT_NEAR(r->info().spacing.y_mm, want.y_mm, 1e-9) << f;
    EXPECT_NEAR(r->info().spacing.x_mm, want.x_mm, 1e-9) << f;
    EXPECT_EQ(r->info().shape, (Shape{4, 6, 5})) << f;
  }
  EXPECT_FALSE(open_volume(tmp / "ij_pixel.tif")->info().spacing_known);
  // a resolution is a float rational: 1 / 0.03 comes back as 0.03 exactly (7 significant digits kept)
  EXPECT_EQ(open_volume(tmp / "ij_mm.tif")->info().spacing.x_mm, 0.03);
  EXPECT_EQ(open_volume(tmp / "ij_mm.tif")->info().spacing.y_mm, 0.05);
  EXPECT_NEAR(open_volume(tmp / "ij_escaped_mu.tif")->info().spacing.x_mm, 0.03, 1e-9);  // Fiji's "\u00B5m"
  // a voxel size given otherwise wins over metadata libct cannot read
  OpenOptions given;
  given.spacing = Spacing{0.1, 0.1, 0.1};
  EXPECT_EQ(open_volume(tmp / "ij_furlong.tif", given)->info().spacing.x_mm, 0.1);
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "ij_furlong.tif"); },
                                      {"ij_furlong.tif", "unit", "furlong", "--voxel-mm"}));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "ij_negative.tif"); }, {"ij_negative.tif", "spacing"}));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "ome_zero.ome.tif"); }, {"ome_zero.ome.tif", "PhysicalSizeX"}));
}
