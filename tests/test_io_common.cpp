// The common I/O layer: format detection (extension, then magic bytes), open/read/write dispatch, AnyView, and the
// atomic temp-file-then-rename helper every writer relies on.
#include <gtest/gtest.h>

#include "ct/io/atomic_file.hpp"
#include "ct/io/hdf5.hpp"
#include "ct/io/memory_reader.hpp"
#include "ct/io/raw_json.hpp"
#include "ct/io/tiff.hpp"
#include "test_io_util.hpp"

using namespace ct;
using namespace ct::io;
using namespace ct::test;

TEST(IoCommon, DetectsFormatsByExtensionThenMagic) {
  TempDir tmp;
  auto v = random_volume<std::uint8_t>({2, 3, 4}, {}, 1);
  write_tiff(tmp / "a.tif", v);
  write_hdf5(tmp / "a.h5", v);
  fs::create_directory(tmp / "slices");
  EXPECT_EQ(detect_format(tmp / "a.tif"), Format::tiff);
  EXPECT_EQ(detect_format(tmp / "a.h5"), Format::hdf5);
  EXPECT_EQ(detect_format(tmp / "slices"), Format::tiff_stack);
  fs::copy_file(tmp / "a.tif", tmp / "tiff.dat");
  fs::copy_file(tmp / "a.h5", tmp / "hdf.dat");
  write_bytes(tmp / "plain.dat", "0123456789");
  for (const char* n : {"x.raw", "x.RAW", "x.bin", "x.json", "x.TIFF", "x.hdf5", "x.vol", "x.xtekVolume", "x.vgi"})
    write_bytes(tmp / n, "?");
  EXPECT_EQ(detect_format(tmp / "tiff.dat"), Format::tiff);
  EXPECT_EQ(detect_format(tmp / "hdf.dat"), Format::hdf5);
  EXPECT_EQ(detect_format(tmp / "plain.dat"), Format::raw);
  EXPECT_EQ(detect_format(tmp / "x.raw"), Format::raw);
  EXPECT_EQ(detect_format(tmp / "x.RAW"), Format::raw);
  EXPECT_EQ(detect_format(tmp / "x.bin"), Format::raw);
  EXPECT_EQ(detect_format(tmp / "x.json"), Format::raw);
  EXPECT_EQ(detect_format(tmp / "x.TIFF"), Format::tiff);
  EXPECT_EQ(detect_format(tmp / "x.hdf5"), Format::hdf5);
  EXPECT_EQ(detect_format(tmp / "x.vol"), Format::nikon);
  EXPECT_EQ(detect_format(tmp / "x.xtekVolume"), Format::nikon);
  EXPECT_EQ(detect_format(tmp / "x.vgi"), Format::nikon);
  EXPECT_TRUE(throws_with<InputError>([&] { detect_format(tmp / "none.tif"); }, {"none.tif", "does not exist"}));
  // Content that contradicts the extension: the format's own check names the file.
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "x.TIFF"); }, {"x.TIFF", "not a TIFF"}));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "x.hdf5"); }, {"x.hdf5", "not an HDF5"}));
  // Magic-detected files open through open_volume; a forced format overrides detection.
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint8_t>>(read_volume(tmp / "tiff.dat")), v));
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint8_t>>(read_volume(tmp / "hdf.dat")), v));
  OpenOptions o;
  o.format = Format::raw;
  o.shape = Shape{1, 1, 10};
  o.dtype = DType::u8;
  EXPECT_EQ(std::get<Volume<std::uint8_t>>(read_volume(tmp / "plain.dat", o))(0, 0, 9), '9');
}

TEST(IoCommon, SidecarOfATiffOpensTheTiff) {
  TempDir tmp;
  auto v = random_volume<std::uint16_t>({2, 3, 4}, {}, 1);
  write_tiff(tmp / "a.tif", v);
  write_bytes(tmp / "a.tif.json", R"({"voxel_size_mm": 0.25})");
  auto r = open_volume(tmp / "a.tif.json");
  EXPECT_EQ(r->info().format, Format::tiff);
  EXPECT_EQ(r->info().spacing, Spacing::isotropic(0.25));
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint16_t>>(r->read_all()), v));
}

TEST(IoCommon, WriteVolumeDispatchesOnExtension) {
  TempDir tmp;
  AnyVolume any = random_volume<std::uint32_t>({3, 4, 5}, {0.5, 0.25, 0.125}, 2);
  for (const char* n : {"v.raw", "v.tif", "v.tiff", "v.h5", "v.hdf5"}) {
    SCOPED_TRACE(n);
    write_volume(tmp / n, any);
    auto back = read_volume(tmp / n);
    EXPECT_EQ(dtype_of_any(back), DType::u32);
    EXPECT_TRUE(same_volume(std::get<Volume<std::uint32_t>>(back), std::get<Volume<std::uint32_t>>(any)));
    EXPECT_EQ(std::get<Volume<std::uint32_t>>(back).spacing(), (Spacing{0.5, 0.25, 0.125}));
  }
  EXPECT_TRUE(throws_with<ParameterError>([&] { write_volume(tmp / "v.png", any); }, {"v.png", ".raw"}));
  EXPECT_EQ(names_in(tmp.path).count("v.png"), 0u);
}

TEST(IoCommon, AnyViewOfEveryKind) {
  auto v = random_volume<float>({4, 5, 6}, {1, 2, 3}, 3);
  AnyView a = v;
  EXPECT_EQ(a.dtype(), DType::f32);
  EXPECT_TRUE(a.contiguous());
  EXPECT_EQ(a.spacing(), (Spacing{1, 2, 3}));
  AnyView c = v.crop({1, 1, 1}, {2, 3, 4});
  EXPECT_FALSE(c.contiguous());
  EXPECT_EQ(c.shape(), (Shape{2, 3, 4}));
  EXPECT_EQ(*static_cast<const float*>(c.row(1, 2)), v(2, 3, 1));
  AnyView s = c.slab(1, 1);
  EXPECT_EQ(*static_cast<const float*>(s.row(0, 0)), v(2, 1, 1));
  EXPECT_THROW(c.slab(1, 2), ParameterError);
  VolumeView<float> mut = v.view();
  AnyView m = mut;
  EXPECT_EQ(m.data(), v.data());
}

TEST(IoCommon, AtomicFileCommitsOrLeavesNothing) {
  TempDir tmp;
  const fs::path f = tmp / "out.txt";
  {
    AtomicFile a(f);
    EXPECT_EQ(a.temp_path().parent_path(), tmp.path);
    EXPECT_NE(a.temp_path(), f);
    a.write_all("hello", 5);
    EXPECT_FALSE(fs::exists(f));
    EXPECT_TRUE(fs::exists(a.temp_path()));
    a.commit();
    EXPECT_TRUE(a.committed());
  }
  EXPECT_EQ(read_bytes(f), "hello");
  EXPECT_EQ(names_in(tmp.path), std::set<std::string>{"out.txt"});
  // Replacing: the old content stays until commit; abort and destruction leave the old file alone.
  {
    AtomicFile a(f);
    a.write_all("new", 3);
    EXPECT_EQ(read_bytes(f), "hello");
  }
  EXPECT_EQ(read_bytes(f), "hello");
  {
    AtomicFile a(f);
    a.write_all("new", 3);
    a.abort();
    EXPECT_FALSE(fs::exists(a.temp_path()));
    EXPECT_THROW(a.commit(), ResourceError);
  }
  {
    AtomicFile a(f);
    a.write_all("newer", 5);
    a.close();  // a library would reopen temp_path() here
    a.commit(/*sync=*/true);
  }
  EXPECT_EQ(read_bytes(f), "newer");
  EXPECT_EQ(names_in(tmp.path), std::set<std::string>{"out.txt"});
  // Moved-from objects do not remove the file twice; the moved-to one owns it.
  {
    AtomicFile a(tmp / "m.txt");
    AtomicFile b(std::move(a));
    b.write_all("m", 1);
    b.commit(false);
  }
  EXPECT_EQ(read_bytes(tmp / "m.txt"), "m");
  // Unwritable places.
  EXPECT_TRUE(throws_with<ResourceError>([&] { AtomicFile x(tmp / "no" / "dir" / "f"); }, {"f", "does not exist"}));
  EXPECT_TRUE(throws_with<ResourceError>([&] { AtomicFile x(tmp.path); }, {"folder"}));
  EXPECT_THROW(AtomicFile x(""), ResourceError);
  // Mode: the final file gets the usual permissions (0666 & ~umask), not mkstemp's 0600.
  const auto perms = fs::status(f).permissions();
  EXPECT_NE(perms & fs::perms::group_read, fs::perms::none);
}

TEST(IoCommon, ReadAllKeepsSpacingAndOffsetZero) {
  TempDir tmp;
  auto v = random_volume<std::uint16_t>({3, 4, 5}, {0.1, 0.2, 0.3}, 4);
  write_volume(tmp / "v.tif", v);
  auto r = open_volume(tmp / "v.tif");
  auto all = std::get<Volume<std::uint16_t>>(r->read_all());
  EXPECT_EQ(all.offset(), (Offset{0, 0, 0}));
  EXPECT_EQ(all.spacing(), (Spacing{0.1, 0.2, 0.3}));
  r->set_spacing({1, 1, 1});
  EXPECT_EQ(r->read_slab<std::uint16_t>(0, 1).spacing(), Spacing::isotropic(1));
  EXPECT_THROW(r->set_spacing({0, 1, 1}), ParameterError);
  EXPECT_EQ(format_name(r->info().format), "tiff");
}

// MemoryReader::read_whole: each dtype held whole, the source's info kept, any slab it serves equal to the file's.
template <class T>
void expect_read_whole_equals_file(const char* name) {
  TempDir tmp;
  auto v = random_volume<T>({10, 7, 6}, {0.1, 0.2, 0.3}, 5);
  write_volume(tmp / name, v);
  auto file = open_volume(tmp / name);
  const auto held = MemoryReader::read_whole(*file);
  EXPECT_EQ(held->info().source, file->info().source);
  EXPECT_EQ(held->info().shape, v.shape());
  EXPECT_EQ(held->info().spacing, v.spacing());
  EXPECT_EQ(held->info().spacing_known, file->info().spacing_known);
  const auto all = held->read_slab<T>(0, 10);
  EXPECT_TRUE(std::equal(all.begin(), all.end(), v.begin())) << name;
  const auto part = held->read_slab<T>(8, 2), want = file->read_slab<T>(8, 2);
  EXPECT_TRUE(std::equal(part.begin(), part.end(), want.begin())) << name;
  EXPECT_EQ(part.offset(), (Offset{8, 0, 0}));
}

TEST(IoCommon, ReadWholeHoldsTheFile) {
  expect_read_whole_equals_file<std::uint8_t>("a.raw");
  expect_read_whole_equals_file<std::uint16_t>("b.tif");
  expect_read_whole_equals_file<float>("c.h5");
}
