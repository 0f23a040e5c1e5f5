// Raw volumes: JSON sidecar and headerless (layout from options). Round trips, slab reads, byte order, header
// offsets, every rejection named in issue 2, atomic writing, NaN rejection.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "ct/io/raw_json.hpp"
#include "test_io_util.hpp"

using namespace ct;
using namespace ct::io;
using namespace ct::test;

namespace {

const Spacing kAniso{0.08, 0.05, 0.03};

template <class T>
void round_trip() {
  TempDir tmp;
  auto v = random_volume<T>({5, 7, 9}, kAniso, 11);
  const fs::path f = tmp / "vol.raw";
  write_raw_json(f, v);
  EXPECT_EQ(names_in(tmp.path), (std::set<std::string>{"vol.raw", "vol.raw.json"}));
  EXPECT_EQ(fs::file_size(f), v.bytes());
  auto j = nlohmann::json::parse(read_bytes(tmp / "vol.raw.json"));
  EXPECT_EQ(j["shape"], nlohmann::json({5, 7, 9}));
  EXPECT_EQ(j["dtype"], std::string(dtype_name(dtype_of<T>::value)));
  EXPECT_EQ(j["voxel_size_mm"], nlohmann::json({0.08, 0.05, 0.03}));
  EXPECT_EQ(j["byte_order"], "little");
  auto r = open_volume(f);
  EXPECT_EQ(r->info().shape, v.shape());
  EXPECT_EQ(r->info().dtype, dtype_of<T>::value);
  EXPECT_TRUE(r->info().spacing_known);
  EXPECT_EQ(r->info().spacing, kAniso);
  EXPECT_EQ(r->info().format, Format::raw);
  auto back = std::get<Volume<T>>(read_volume(f));
  EXPECT_TRUE(same_volume(back, v));
  EXPECT_EQ(back.spacing(), kAniso);
  // Opening through the sidecar itself gives the same.
  EXPECT_TRUE(same_volume(std::get<Volume<T>>(read_volume(tmp / "vol.raw.json")), v));
}

}  // namespace

TEST(IoRaw, RoundTripU8) { round_trip<std::uint8_t>(); }
TEST(IoRaw, RoundTripU16) { round_trip<std::uint16_t>(); }
TEST(IoRaw, RoundTripU32) { round_trip<std::uint32_t>(); }
TEST(IoRaw, RoundTripF32) { round_trip<float>(); }

TEST(IoRaw, StridedCropWritesOnlyTheCrop) {
  TempDir tmp;
  auto v = random_volume<std::uint16_t>({10, 12, 14}, kAniso, 3);
  auto crop = v.crop({1, 2, 3}, {5, 6, 7});
  ASSERT_FALSE(crop.contiguous());
  write_raw_json(tmp / "c.raw", crop);
  auto back = std::get<Volume<std::uint16_t>>(read_volume(tmp / "c.raw"));
  EXPECT_TRUE(same_volume(back, Volume<std::uint16_t>::copy_of(crop)));
  EXPECT_EQ(back(2, 3, 4), v(3, 5, 7));
}

TEST(IoRaw, SlabReadsEqualSlicesOfTheFullRead) {
  TempDir tmp;
  auto v = random_volume<float>({9, 4, 6}, kAniso, 5);
  write_raw_json(tmp / "v.raw", v);
  auto r = open_volume(tmp / "v.raw");
  for (index_t z0 = 0; z0 < 9; ++z0)
    for (index_t n = 0; z0 + n <= 9; n += 2) {
      auto s = r->read_slab<float>(z0, n);
      EXPECT_EQ(s.offset(), (Offset{z0, 0, 0}));
      EXPECT_EQ(s.spacing(), kAniso);
      EXPECT_TRUE(same_volume(s, Volume<float>::copy_of(v.view().slab(z0, n))));
    }
  // The untyped read fills exactly n*ny*nx elements.
  std::vector<float> buf(3 * 4 * 6 + 1, -7.f);
  r->read(6, 3, buf.data());
  EXPECT_EQ(buf.back(), -7.f);
  EXPECT_EQ(buf[0], v(6, 0, 0));
  EXPECT_EQ(buf[3 * 4 * 6 - 1], v(8, 3, 5));
  EXPECT_THROW(r->read_slab<float>(8, 2), ParameterError);
  EXPECT_THROW(r->read_slab<float>(-1, 1), ParameterError);
  EXPECT_TRUE(throws_with<InputError>([&] { r->read_slab<std::uint16_t>(0, 1); }, {"v.raw", "float32", "uint16"}));
}

TEST(IoRaw, StemSidecarBigEndianAndHeaderBytes) {
  TempDir tmp;
  // 2 x 2 x 3 uint16, big endian, after a 5-byte header, described by "scan.json" (stem name).
  std::string bytes = "HEAD!";
  std::vector<std::uint16_t> values(12);
  for (int i = 0; i < 12; ++i) {
    values[i] = static_cast<std::uint16_t>(0x0102 * (i + 1) + 7 * i);
    bytes.push_back(static_cast<char>(values[i] >> 8));
    bytes.push_back(static_cast<char>(values[i] & 0xff));
  }
  write_bytes(tmp / "scan.raw", bytes);
  write_bytes(tmp / "scan.json",
              R"({"shape": [2, 2, 3], "dtype": "u16", "voxel_size_mm": 0.5, "byte_order": "big", "header_bytes": 5,
                  "comment": "ignored"})");
  auto r = open_volume(tmp / "scan.raw");
  EXPECT_EQ(r->info().spacing, Spacing::isotropic(0.5));
  auto v = r->read_slab<std::uint16_t>(0, 2);
  for (int i = 0; i < 12; ++i) EXPECT_EQ(v[i], values[i]) << i;
  auto last = r->read_slab<std::uint16_t>(1, 1);
  EXPECT_EQ(last[5], values[11]);
}

TEST(IoRaw, HeaderlessWithOptions) {
  TempDir tmp;
  auto v = random_volume<std::uint32_t>({3, 4, 5}, {}, 9);
  std::string bytes(16, 'x');
  bytes.append(reinterpret_cast<const char*>(v.data()), v.bytes());
  write_bytes(tmp / "plain.bin", bytes);
  OpenOptions o;
  o.shape = Shape{3, 4, 5};
  o.dtype = DType::u32;
  o.header_bytes = 16;
  o.spacing = Spacing{1, 2, 3};
  auto r = open_volume(tmp / "plain.bin", o);
  EXPECT_EQ(r->info().spacing, (Spacing{1, 2, 3}));
  EXPECT_TRUE(same_volume(r->read_slab<std::uint32_t>(0, 3), v));
  // Without the header offset the 16 extra bytes make it oversized, and the message says by how much.
  o.header_bytes = 0;
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "plain.bin", o); },
                                      {"plain.bin", "oversized", "expected 240 bytes", "found 256", "16 too many"}));
  // Big-endian option.
  std::string be;
  for (index_t n = 0; n < v.size(); ++n)
    for (int b = 3; b >= 0; --b) be.push_back(static_cast<char>((v[n] >> (8 * b)) & 0xff));
  write_bytes(tmp / "be.raw", be);
  OpenOptions ob;
  ob.shape = Shape{3, 4, 5};
  ob.dtype = DType::u32;
  ob.byte_order = ByteOrder::big;
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint32_t>>(read_volume(tmp / "be.raw", ob)), v));
  EXPECT_FALSE(open_volume(tmp / "be.raw", ob)->info().spacing_known);
}

TEST(IoRaw, RejectsBadInputsNamingTheFile) {
  TempDir tmp;
  auto v = random_volume<std::uint16_t>({4, 5, 6}, kAniso, 1);
  const fs::path f = tmp / "v.raw", side = tmp / "v.raw.json";
  auto fresh = [&] { write_raw_json(f, v); };
  auto open = [&] { open_volume(f); };

  fresh();
  truncate_to(f, v.bytes() - 1);
  EXPECT_TRUE(throws_with<InputError>(open, {"v.raw", "truncated", "expected 240 bytes", "found 239"}));
  fresh();
  append_bytes(f, "x");
  EXPECT_TRUE(throws_with<InputError>(open, {"v.raw", "oversized", "expected 240", "found 241"}));
  fresh();
  truncate_to(f, 0);
  EXPECT_TRUE(throws_with<InputError>(open, {"v.raw", "empty", "240"}));
  fresh();
  fs::remove(f);
  EXPECT_TRUE(throws_with<InputError>(open, {"v.raw", "does not exist"}));
  fresh();
  fs::remove(side);
  EXPECT_TRUE(throws_with<InputError>(open, {"v.raw", "no sidecar", "v.raw.json"}));

  // The sidecar is wrong: each message names the sidecar (or the data file when the size does not fit).
  auto with_side = [&](const std::string& json, std::vector<std::string> parts) {
    fresh();
    write_bytes(side, json);
    return throws_with<InputError>(open, parts);
  };
  EXPECT_TRUE(with_side(R"({"shape": [4, 5, 6], "dtype": "int16"})", {"v.raw.json", "int16", "not supported"}));
  EXPECT_TRUE(with_side(R"({"shape": [4, 5, 6], "dtype": 16})", {"v.raw.json", "dtype"}));
  EXPECT_TRUE(with_side(R"({"shape": [4, 5, 6], "dtype": "uint32"})", {"v.raw", "truncated", "480"}));
  EXPECT_TRUE(with_side(R"({"shape": [4, 5, 6], "dtype": "uint8"})", {"v.raw", "oversized", "120"}));
  EXPECT_TRUE(with_side(R"({"shape": [5, 5, 6], "dtype": "uint16"})", {"v.raw", "truncated", "expected 300", "found 240"}));
  EXPECT_TRUE(with_side(R"({"shape": [3, 5, 6], "dtype": "uint16"})", {"v.raw", "oversized", "expected 180", "found 240"}));
  EXPECT_TRUE(with_side(R"({"shape": [4, 30], "dtype": "uint16"})", {"v.raw.json", "shape must be [nz, ny, nx]"}));
  EXPECT_TRUE(with_side(R"({"shape": [4, -5, 6], "dtype": "uint16"})", {"v.raw.json", "positive integer"}));
  EXPECT_TRUE(with_side(R"({"shape": [4, 5.5, 6], "dtype": "uint16"})", {"v.raw.json", "positive integer"}));
  EXPECT_TRUE(with_side(R"({"shape": [4, 0, 6], "dtype": "uint16"})", {"v.raw.json", "positive integer"}));
  EXPECT_TRUE(with_side(R"({"shape": [1099511627776, 1099511627776, 6], "dtype": "uint16"})", {"v.raw.json"}));
  EXPECT_TRUE(with_side(R"({"dtype": "uint16"})", {"v.raw.json", "no shape"}));
  EXPECT_TRUE(with_side(R"({"shape": [4, 5, 6]})", {"v.raw.json", "no dtype"}));
  EXPECT_TRUE(with_side(R"({"shape": [4, 5, 6], "dtype": "uint16", "voxel_size_mm": -1})", {"v.raw.json", "voxel_size_mm"}));
  EXPECT_TRUE(with_side(R"({"shape": [4, 5, 6], "dtype": "uint16", "voxel_size_mm": [1, 2]})", {"v.raw.json", "voxel_size_mm"}));
  EXPECT_TRUE(with_side(R"({"shape": [4, 5, 6], "dtype": "uint16", "byte_order": "middle"})", {"v.raw.json", "byte_order"}));
  EXPECT_TRUE(with_side(R"({"shape": [4, 5, 6], "dtype": "uint16", "header_bytes": -3})", {"v.raw.json", "header_bytes"}));
  EXPECT_TRUE(with_side(R"([4, 5, 6])", {"v.raw.json", "not a JSON object"}));
  EXPECT_TRUE(with_side(R"({"shape": [4, 5, 6], "dtype": "uint16")", {"v.raw.json", "not valid JSON"}));
  EXPECT_TRUE(with_side(garbage(300, 2), {"v.raw.json", "not valid JSON"}));
  EXPECT_TRUE(with_side("", {"v.raw.json", "not valid JSON"}));

  // Garbage data of the right size is data (raw has no magic); of the wrong size it is rejected.
  fresh();
  write_bytes(f, garbage(240, 4));
  EXPECT_NO_THROW(open());
  write_bytes(f, garbage(1000, 4));
  EXPECT_TRUE(throws_with<InputError>(open, {"v.raw", "oversized"}));

  // Options that contradict the sidecar.
  fresh();
  OpenOptions o;
  o.shape = Shape{4, 6, 5};
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(f, o); }, {"v.raw.json", "(4, 5, 6)", "(4, 6, 5)"}));
  o = {};
  o.dtype = DType::f32;
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(f, o); }, {"v.raw.json", "uint16", "float32"}));
}

TEST(IoRaw, NaNIsFoundAndRejectedOnRequest) {
  TempDir tmp;
  auto v = random_volume<float>({4, 5, 6}, kAniso, 8);
  v(2, 3, 4) = std::nanf("");
  v(3, 0, 0) = std::nanf("");
  write_raw_json(tmp / "n.raw", v);
  EXPECT_NO_THROW(read_volume(tmp / "n.raw"));
  OpenOptions o;
  o.reject_nan = true;
  auto r = open_volume(tmp / "n.raw", o);
  EXPECT_NO_THROW(r->read_slab<float>(0, 2));
  EXPECT_TRUE(throws_with<InputError>([&] { r->read_slab<float>(1, 3); }, {"n.raw", "NaN", "(2, 3, 4)"}));
  EXPECT_TRUE(throws_with<InputError>([&] { r->read_slab<float>(3, 1); }, {"n.raw", "(3, 0, 0)"}));
  auto p = find_first_nan(v.view());
  ASSERT_TRUE(p);
  EXPECT_EQ(*p, (std::array<index_t, 3>{2, 3, 4}));
  EXPECT_FALSE(find_first_nan(v.crop({0, 0, 0}, {2, 5, 6})));
  // check_no_nan reports coordinates of the parent volume for a crop.
  EXPECT_TRUE(throws_with<InputError>([&] { check_no_nan(v.crop({1, 1, 1}, {3, 4, 5}), "crop"); }, {"crop", "(2, 3, 4)"}));
  // reject_nan on integer data has nothing to reject.
  auto u = random_volume<std::uint16_t>({2, 2, 2}, {}, 1);
  write_raw_json(tmp / "u.raw", u);
  EXPECT_NO_THROW(read_volume(tmp / "u.raw", o));
}

TEST(IoRaw, StreamingWriterAndFailuresLeaveNothing) {
  TempDir tmp;
  auto v = random_volume<std::uint16_t>({8, 3, 4}, kAniso, 2);
  {
    auto w = open_writer(tmp / "s.raw", v.shape(), DType::u16, kAniso);
    w->write(v.view().slab(0, 3));
    w->write(v.view().slab(3, 1));
    EXPECT_TRUE(names_in(tmp.path).count("s.raw") == 0);  // nothing visible before commit
    w->write(v.view().slab(4, 4));
    EXPECT_EQ(w->next_z(), 8);
    w->commit();
  }
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint16_t>>(read_volume(tmp / "s.raw")), v));
  fs::remove(tmp / "s.raw");
  fs::remove(tmp / "s.raw.json");

  // Destroyed without commit, committed early, fed a wrong slab: no file left.
  {
    auto w = open_writer(tmp / "a.raw", v.shape(), DType::u16, kAniso);
    w->write(v.view().slab(0, 5));
  }
  {
    auto w = open_writer(tmp / "b.raw", v.shape(), DType::u16, kAniso);
    w->write(v.view().slab(0, 5));
    EXPECT_TRUE(throws_with<ParameterError>([&] { w->commit(); }, {"b.raw", "5 of 8"}));
    EXPECT_THROW(w->write(v.view().slab(0, 4)), ParameterError);  // 5 + 4 > 8
    auto f = random_volume<float>({1, 3, 4}, kAniso, 1);
    EXPECT_THROW(w->write(f), ParameterError);
    auto wide = random_volume<std::uint16_t>({1, 3, 5}, kAniso, 1);
    EXPECT_THROW(w->write(wide), ParameterError);
  }
  EXPECT_TRUE(names_in(tmp.path).empty());

  // An unwritable destination: a folder that does not exist, or one whose name is a file.
  EXPECT_TRUE(throws_with<ResourceError>([&] { write_raw_json(tmp / "no" / "x.raw", v); }, {"x.raw", "does not exist"}));
  write_bytes(tmp / "file", "x");
  EXPECT_THROW(write_raw_json(tmp / "file" / "x.raw", v), ResourceError);
  EXPECT_EQ(names_in(tmp.path), std::set<std::string>{"file"});

  // A disk too small: the space is reserved up front, so this fails at once; neither data nor sidecar remains.
  {
    FileSizeLimit limit(100);
    EXPECT_TRUE(throws_with<ResourceError>([&] { write_raw_json(tmp / "full.raw", v); }, {"full.raw", "reserve"}));
  }
  EXPECT_EQ(names_in(tmp.path), std::set<std::string>{"file"});
  // The disk refuses halfway (the limit comes after the reservation).
  {
    auto w = open_writer(tmp / "late.raw", v.shape(), DType::u16, kAniso);
    w->write(v.view().slab(0, 1));
    {
      FileSizeLimit limit(100);
      EXPECT_TRUE(throws_with<ResourceError>([&] { w->write(v.view().slab(1, 7)); }, {"late.raw"}));
    }
    EXPECT_THROW(w->commit(), ResourceError);
  }
  EXPECT_EQ(names_in(tmp.path), std::set<std::string>{"file"});

  // Writing over an existing volume replaces it only on commit.
  write_raw_json(tmp / "o.raw", v);
  {
    auto w = open_writer(tmp / "o.raw", {1, 1, 1}, DType::u8, kAniso);
    std::uint8_t one = 1;
    w->write(VolumeView<const std::uint8_t>(&one, {1, 1, 1}, 1, 1));
    EXPECT_TRUE(same_volume(std::get<Volume<std::uint16_t>>(read_volume(tmp / "o.raw")), v));
  }
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint16_t>>(read_volume(tmp / "o.raw")), v));
}

TEST(IoRaw, WriterRejectsEmptyShapeAndBadSpacing) {
  TempDir tmp;
  EXPECT_THROW(open_writer(tmp / "e.raw", {0, 3, 3}, DType::u8, {}), ParameterError);
  EXPECT_THROW(open_writer(tmp / "e.raw", {1, 3, 3}, DType::u8, {0, 1, 1}), ParameterError);
  EXPECT_THROW(open_writer(tmp / "e.raw", {1, 3, 3}, DType::u8, {NAN, 1, 1}), ParameterError);
  EXPECT_THROW(open_writer(tmp / "e.xyz", {1, 3, 3}, DType::u8, {}), ParameterError);
  EXPECT_TRUE(names_in(tmp.path).empty());
}

TEST(IoRaw, OffsetsBeyond4GiB) {
  // A sparse 4.5 GiB file: the last slice lies beyond 2^32 bytes, so 32-bit offsets would read the wrong bytes.
  TempDir tmp;
  const Shape s{4608, 1024, 1024};  // uint8, 4.5 GiB
  const fs::path f = tmp / "big.raw";
  {
    std::ofstream o(f, std::ios::binary);
  }
  fs::resize_file(f, std::uintmax_t(s.size()));
  std::string marker(1024, '\0');
  for (int k = 0; k < 1024; ++k) marker[k] = static_cast<char>(k * 7 + 1);
  {
    std::fstream io(f, std::ios::binary | std::ios::in | std::ios::out);
    io.seekp(std::streamoff(s.size() - 1024 * 1024 + 3 * 1024));  // row 3 of the last slice
    io.write(marker.data(), 1024);
  }
  write_bytes(tmp / "big.raw.json", R"({"shape": [4608, 1024, 1024], "dtype": "uint8"})");
  auto r = open_volume(f);
  EXPECT_EQ(r->info().bytes(), std::uint64_t(s.size()));
  auto last = r->read_slab<std::uint8_t>(4607, 1);
  for (int k = 0; k < 1024; ++k) ASSERT_EQ(last(0, 3, k), static_cast<std::uint8_t>(k * 7 + 1)) << k;
  EXPECT_EQ(last(0, 2, 1023), 0);
  EXPECT_EQ(last(0, 4, 0), 0);
}
