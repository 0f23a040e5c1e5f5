// HDF5 volumes: round trips (chunked, deflate), streaming writes of uneven slabs, files written by h5py and ours
// read by h5py, and every rejection of issue 2.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <malloc.h>

#include "ct/io/hdf5.hpp"
#include "test_io_util.hpp"

using namespace ct;
using namespace ct::io;
using namespace ct::test;

// libhdf5 1.10 loses memory on two failures these tests provoke on purpose, both inside libhdf5 (no libct frame):
// the chunk buffer of a chunk write that fails (WriterFailureLeavesNothing) and the root group's object header of an
// H5Fopen that fails on a corrupt file (FuzzRegressions' hdf5_open_leak.h5). LeakSanitizer ignores what is
// allocated during exactly those two calls (LeaksIgnoredHere, a ScopedDisabler); any other leak fails the test.
// HDF5's free lists would hand an earlier block to those calls (allocated outside the scope, so reported), so they
// are switched off under the sanitizers (HdfFreeListsOff below).
// A corrupt length makes libhdf5 ask malloc for exabytes (tests/data/io/hdf5_huge_alloc.h5); it handles NULL.
extern "C" const char* __asan_default_options() { return "allocator_may_return_null=1"; }

#if defined(__SANITIZE_ADDRESS__)
#define CT_UNDER_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define CT_UNDER_ASAN 1
#endif
#endif

#ifdef CT_UNDER_ASAN
#include <sanitizer/lsan_interface.h>
#endif

namespace {

#ifdef CT_UNDER_ASAN
using LeaksIgnoredHere = __lsan::ScopedDisabler;
// H5set_free_list_limits(0, …): every block HDF5 frees goes back to malloc at once (see above).
// Only under the sanitizers: elsewhere nothing checks leaks, and the use-after-free test below depends on the
// process's malloc history.
struct HdfFreeListsOff : ::testing::Environment {
  void SetUp() override { ASSERT_GE(H5set_free_list_limits(0, 0, 0, 0, 0, 0), 0); }
};
const auto* const kHdfFreeListsOff = ::testing::AddGlobalTestEnvironment(new HdfFreeListsOff);
#else
struct LeaksIgnoredHere {
  LeaksIgnoredHere() {}  // nothing to disable without LeakSanitizer
};
#endif

const Spacing kAniso{0.08, 0.05, 0.03};

template <class T>
void round_trip() {
  TempDir tmp;
  auto v = random_volume<T>({5, 7, 9}, kAniso, 31);
  write_hdf5(tmp / "v.h5", v);
  EXPECT_EQ(names_in(tmp.path), std::set<std::string>{"v.h5"});
  auto r = open_volume(tmp / "v.h5");
  EXPECT_EQ(r->info().format, Format::hdf5);
  EXPECT_EQ(r->info().shape, v.shape());
  EXPECT_EQ(r->info().dtype, dtype_of<T>::value);
  EXPECT_TRUE(r->info().spacing_known);
  EXPECT_EQ(r->info().spacing, kAniso);
  EXPECT_TRUE(same_volume(std::get<Volume<T>>(r->read_all()), v));
}

void peer(const std::string& code, const fs::path& dir) {
  ASSERT_TRUE(peers_available()) << "python3 with numpy/scipy/skimage is required (setup.sh installs it)";
  std::string out;
  const int rc = run_python("import sys, numpy as np, h5py\nd = sys.argv[1]\n" + code, {dir.string()}, &out);
  ASSERT_EQ(rc, 0) << out;
}

}  // namespace

TEST(IoHdf5, RoundTripU8) { round_trip<std::uint8_t>(); }
TEST(IoHdf5, RoundTripU16) { round_trip<std::uint16_t>(); }
TEST(IoHdf5, RoundTripU32) { round_trip<std::uint32_t>(); }
TEST(IoHdf5, RoundTripF32) { round_trip<float>(); }

TEST(IoHdf5, StridedCropOtherDatasetAndLevels) {
  TempDir tmp;
  auto v = random_volume<std::uint16_t>({12, 40, 33}, kAniso, 4);
  auto crop = v.crop({2, 3, 4}, {7, 30, 21});
  for (int level : {0, 1, 9}) {
    WriteOptions o;
    o.dataset = "/scan/recon/volume";
    o.deflate_level = level;
    const fs::path f = tmp / ("c" + std::to_string(level) + ".hdf5");
    write_hdf5(f, crop, o);
    OpenOptions oo;
    oo.dataset = "/scan/recon/volume";
    auto r = open_volume(f, oo);
    EXPECT_EQ(r->info().detail.find("deflate") != std::string::npos, level > 0) << r->info().detail;
    EXPECT_TRUE(same_volume(std::get<Volume<std::uint16_t>>(r->read_all()), Volume<std::uint16_t>::copy_of(crop)));
    // The default dataset is not there: the message lists what is.
    EXPECT_TRUE(throws_with<InputError>([&] { open_volume(f); }, {f.filename().string(), "/volume", "scan"}));
  }
  WriteOptions bad;
  bad.deflate_level = 10;
  EXPECT_THROW(write_hdf5(tmp / "x.h5", v, bad), ParameterError);
  EXPECT_EQ(names_in(tmp.path).count("x.h5"), 0u);
}

TEST(IoHdf5, StreamingUnevenSlabsAndSlabReads) {
  TempDir tmp;
  // 37 slices: two whole chunk layers of 16 and a partial one; slabs of 5, 20 (straddling layers), 12.
  auto v = random_volume<float>({37, 19, 23}, kAniso, 5);
  auto w = open_writer(tmp / "s.h5", v.shape(), DType::f32, kAniso);
  w->write(v.view().slab(0, 5));
  w->write(v.view().slab(5, 20));
  w->write(v.crop({25, 0, 0}, {12, 19, 23}));
  w->commit();
  auto r = open_volume(tmp / "s.h5");
  auto full = std::get<Volume<float>>(r->read_all());
  EXPECT_TRUE(same_volume(full, v));
  for (index_t z0 : {0, 3, 15, 16, 30, 36})
    for (index_t n : {1, 2, 7})
      if (z0 + n <= 37)
        EXPECT_TRUE(same_volume(r->read_slab<float>(z0, n), Volume<float>::copy_of(v.view().slab(z0, n))));
  // Compression works, and the space reserved while writing is given back: zeros shrink to a small file.
  Volume<std::uint16_t> zeros({40, 64, 64}, kAniso);
  write_hdf5(tmp / "z.h5", zeros);
  EXPECT_LT(fs::file_size(tmp / "z.h5"), zeros.bytes() / 10);
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint16_t>>(read_volume(tmp / "z.h5")), zeros));
  WriteOptions plain;
  plain.deflate_level = 0;
  write_hdf5(tmp / "p.h5", zeros, plain);
  EXPECT_GE(fs::file_size(tmp / "p.h5"), zeros.bytes());
  EXPECT_LT(fs::file_size(tmp / "p.h5"), 48 * 64 * 64 * 2 + 65536);  // 3 whole chunk layers of 16, as h5py's
  // A contiguous whole volume goes straight through.
  auto u = random_volume<std::uint8_t>({33, 5, 4}, kAniso, 6);
  write_hdf5(tmp / "u.h5", u);
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint8_t>>(read_volume(tmp / "u.h5")), u));
}

TEST(IoHdf5, ReadsH5pyFilesAndH5pyReadsOurs) {
  TempDir tmp;
  auto u16 = random_volume<std::uint16_t>({6, 20, 30}, {}, 1);
  auto f32 = random_volume<float>({3, 10, 12}, {}, 2);
  write_npy(tmp / "u16.npy", u16);
  write_npy(tmp / "f32.npy", f32);
  write_hdf5(tmp / "ours.h5", random_volume<std::uint16_t>({6, 20, 30}, kAniso, 1));
  peer(R"(
u16 = np.load(d + '/u16.npy'); f32 = np.load(d + '/f32.npy')
with h5py.File(d + '/a.h5', 'w') as f:
    ds = f.create_dataset('volume', data=u16, chunks=(2, 8, 8), compression='gzip', compression_opts=4, shuffle=True)
    ds.attrs['voxel_size_mm'] = np.array([0.1, 0.2, 0.3], np.float32)
with h5py.File(d + '/b.h5', 'w') as f:
    ds = f.create_dataset('scan/data', data=f32.astype('>f4'))
    ds.attrs['voxel_size_mm'] = 0.025
with h5py.File(d + '/ours.h5', 'r') as f:
    ds = f['volume']
    assert np.array_equal(ds[...], u16), 'data'
    assert ds.dtype == np.uint16 and ds.chunks is not None and ds.compression == 'gzip', (ds.dtype, ds.chunks, ds.compression)
    assert list(ds.attrs['voxel_size_mm']) == [0.08, 0.05, 0.03], ds.attrs['voxel_size_mm']
)", tmp.path);
  auto r = open_volume(tmp / "a.h5");
  EXPECT_EQ(r->info().shape, u16.shape());
  EXPECT_NEAR(r->info().spacing.z_mm, 0.1, 1e-7);
  EXPECT_NEAR(r->info().spacing.y_mm, 0.2, 1e-7);
  EXPECT_NEAR(r->info().spacing.x_mm, 0.3, 1e-7);
  EXPECT_NE(r->info().detail.find("chunks (2, 8, 8)"), std::string::npos) << r->info().detail;
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint16_t>>(r->read_all()), u16));
  EXPECT_TRUE(same_volume(r->read_slab<std::uint16_t>(3, 2), Volume<std::uint16_t>::copy_of(u16.view().slab(3, 2))));
  OpenOptions o;
  o.dataset = "scan/data";
  auto rb = open_volume(tmp / "b.h5", o);
  EXPECT_EQ(rb->info().spacing, Spacing::isotropic(0.025));
  EXPECT_TRUE(same_volume(std::get<Volume<float>>(rb->read_all()), f32));  // big-endian converted
}

TEST(IoHdf5, RejectsBadInputsNamingTheFile) {
  TempDir tmp;
  auto v = random_volume<std::uint16_t>({4, 20, 30}, kAniso, 9);
  const fs::path f = tmp / "v.h5";
  write_hdf5(f, v);
  const auto size = fs::file_size(f);
  auto open = [&] { open_volume(f); };

  truncate_to(f, size - 100);
  EXPECT_TRUE(throws_with<InputError>(open, {"v.h5", "truncated", std::to_string(size - 100), std::to_string(size)}));
  truncate_to(f, size / 2);
  EXPECT_TRUE(throws_with<InputError>(open, {"v.h5", "truncated"}));
  write_hdf5(f, v);
  append_bytes(f, garbage(64, 1));
  EXPECT_TRUE(throws_with<InputError>(open, {"v.h5", "oversized", std::to_string(size), "64 bytes"}));
  write_bytes(f, "");
  EXPECT_TRUE(throws_with<InputError>(open, {"v.h5", "empty"}));
  fs::remove(f);
  EXPECT_TRUE(throws_with<InputError>(open, {"v.h5", "does not exist"}));
  write_bytes(f, garbage(5000, 2));
  EXPECT_TRUE(throws_with<InputError>(open, {"v.h5", "not an HDF5 file"}));
  // The signature followed by garbage.
  write_bytes(f, std::string("\x89HDF\r\n\x1a\n", 8) + garbage(5000, 3));
  EXPECT_TRUE(throws_with<InputError>(open, {"v.h5"}));

  // Sidecar and options that disagree.
  write_hdf5(f, v);
  write_bytes(tmp / "v.h5.json", R"({"shape": [4, 20, 31]})");
  EXPECT_TRUE(throws_with<InputError>(open, {"v.h5.json", "(4, 20, 31)", "(4, 20, 30)"}));
  write_bytes(tmp / "v.h5.json", R"({"dtype": "float32"})");
  EXPECT_TRUE(throws_with<InputError>(open, {"v.h5.json", "float32", "uint16"}));
  fs::remove(tmp / "v.h5.json");
  OpenOptions o;
  o.dtype = DType::u8;
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(f, o); }, {"v.h5", "uint16", "uint8"}));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(f)->read_slab<std::uint32_t>(0, 1); }, {"v.h5", "uint32"}));

  // Wrong types, rank and attributes, written by the peer.
  peer(R"(
a = np.arange(2 * 6 * 7).reshape(2, 6, 7)
for name, data in (('i16', a.astype(np.int16)), ('f64', a.astype(np.float64)), ('rank2', a[0].astype(np.uint8)),
                   ('rank4', a.reshape(1, 2, 6, 7).astype(np.uint8))):
    with h5py.File(d + '/' + name + '.h5', 'w') as f:
        f['volume'] = data
with h5py.File(d + '/neg.h5', 'w') as f:
    f['volume'] = a.astype(np.uint8); f['volume'].attrs['voxel_size_mm'] = [0.1, -0.2, 0.3]
with h5py.File(d + '/two.h5', 'w') as f:
    f['volume'] = a.astype(np.uint8); f['volume'].attrs['voxel_size_mm'] = [0.1, 0.2]
with h5py.File(d + '/text.h5', 'w') as f:
    f['volume'] = a.astype(np.uint8); f['volume'].attrs['voxel_size_mm'] = 'small'
with h5py.File(d + '/group.h5', 'w') as f:
    f.create_group('volume')
)", tmp.path);
  auto bad = [&](const char* name, std::vector<std::string> parts) {
    parts.insert(parts.begin(), name);
    return throws_with<InputError>([&] { open_volume(tmp / name); }, parts);
  };
  EXPECT_TRUE(bad("i16.h5", {"int16", "expected uint8"}));
  EXPECT_TRUE(bad("f64.h5", {"float64"}));
  EXPECT_TRUE(bad("rank2.h5", {"rank 2"}));
  EXPECT_TRUE(bad("rank4.h5", {"rank 4"}));
  EXPECT_TRUE(bad("neg.h5", {"voxel_size_mm", "positive"}));
  EXPECT_TRUE(bad("two.h5", {"voxel_size_mm", "2 value"}));
  EXPECT_TRUE(bad("text.h5", {"voxel_size_mm", "string"}));
  EXPECT_TRUE(bad("group.h5", {"not a readable dataset"}));
}

TEST(IoHdf5, WriterFailureLeavesNothing) {
  TempDir tmp;
  auto v = random_volume<std::uint16_t>({40, 64, 64}, kAniso, 9);
  EXPECT_TRUE(throws_with<ResourceError>([&] { write_hdf5(tmp / "missing" / "v.h5", v); }, {"v.h5"}));
  {  // A disk too small: the space is reserved first, so this fails before HDF5 writes anything.
    FileSizeLimit limit(20000);
    WriteOptions o;
    o.deflate_level = 0;
    EXPECT_TRUE(throws_with<ResourceError>([&] { write_hdf5(tmp / "full.h5", v, o); }, {"full.h5", "reserve"}));
  }
  {  // A write that fails halfway (the limit comes after the reservation), then the writer is dropped.
    WriteOptions o;
    o.deflate_level = 0;
    auto big = random_volume<std::uint16_t>({64, 128, 128}, kAniso, 9);  // 2 MiB: more than HDF5's chunk cache
    auto w = open_writer(tmp / "late.h5", big.shape(), DType::u16, kAniso, o);
    {
      FileSizeLimit limit(20000);
      EXPECT_TRUE(throws_with<ResourceError>([&] {
        const LeaksIgnoredHere libhdf5_loses_the_chunk_buffer;
        w->write(big);
      }, {"late.h5"}));
    }
    EXPECT_THROW(w->commit(), ResourceError);
  }
  {
    auto w = open_writer(tmp / "half.h5", v.shape(), DType::u16, kAniso);
    w->write(v.view().slab(0, 20));
  }
  EXPECT_TRUE(names_in(tmp.path).empty());
}

// Inputs found by fuzz_hdf5 (tests/fuzz, tests/data/io/README.md): each must give InputError naming the file.
TEST(IoHdf5, FuzzRegressions) {
  const fs::path dir = fs::path(CT_TEST_SOURCE_DIR) / "data" / "io";
  auto refused = [&](const char* name, std::vector<std::string> parts) {
    parts.insert(parts.begin(), name);
    return throws_with<InputError>([&] { open_volume(dir / name)->read_all(); }, parts);
  };
  // libhdf5 leaked memory inside a failing H5Fopen (suppressed above); the reader must still just refuse it.
  {
    const LeaksIgnoredHere libhdf5_loses_the_root_group_header;
    EXPECT_TRUE(refused("hdf5_open_leak.h5", {"cannot be opened as HDF5"}));
  }
  // Chunks larger than the fixed extent: libhdf5 read past its chunk buffer; now refused before any read.
  EXPECT_TRUE(refused("hdf5_chunk_beyond_extent.h5", {"corrupt", "chunks (1, 117440516, 4)", "(2, 8, 520)"}));
  EXPECT_TRUE(refused("hdf5_chunk_beyond_extent2.h5", {"corrupt", "chunks (1, 53, 4)", "(2, 8, 8)"}));
  // A length field of 5e18: libhdf5 asks malloc for it and fails cleanly.
  EXPECT_TRUE(refused("hdf5_huge_alloc.h5", {}));
}

// libhdf5 1.10.8 reads freed memory inside H5Aexists on this corrupt object header (an upstream bug of the
// H5O attribute decoder; no libct frame). AddressSanitizer aborts on it, so under ASan the test cannot run; in
// a normal build the reader must refuse the file.
TEST(IoHdf5, FuzzRegressionAttributeUseAfterFreeInLibhdf5) {
#ifdef CT_UNDER_ASAN
  GTEST_SKIP() << "libhdf5 itself reads freed memory on this input (not instrumented, but ASan sees its memcpy)";
#else
  // as ct does at start (ct/io/hdf5.hpp): the freed block stays mapped, so libhdf5 fails on garbage instead of
  // faulting; without it the outcome depends on the process's malloc history (this test alone segfaulted)
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 64 << 20);
  const fs::path f = fs::path(CT_TEST_SOURCE_DIR) / "data" / "io" / "hdf5_attr_use_after_free.h5";
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(f)->read_all(); }, {"hdf5_attr_use_after_free.h5"}));
#endif
}
