// Nikon reconstructions: .vol with its .xtekVolume and/or VGStudio .vgi header. Field mapping (X fastest, VoxelsZ
// slices), units, header offsets, data type given or inferred, both headers together, and every rejection.
#include <gtest/gtest.h>

#include "ct/io/nikon.hpp"
#include "test_io_util.hpp"

using namespace ct;
using namespace ct::io;
using namespace ct::test;

namespace {

const Spacing kAniso{0.08, 0.05, 0.03};

std::string xtek(const std::string& type_line, int vx = 9, int vy = 7, int vz = 5) {
  return "[XTekCT]\r\nName=hexapods\r\nVoxelsX=" + std::to_string(vx) + "\r\nVoxelsY=" + std::to_string(vy) +
         "\r\nVoxelsZ=" + std::to_string(vz) +
         "\r\nVoxelSizeX=0.03\r\nVoxelSizeY=0.05\r\nVoxelSizeZ=0.08\r\nOffsetX=0\r\nOffsetY=0\r\nOffsetZ=0\r\n"
         "Units=mm\r\n[CTPro]\r\nScaling_Units=InverseMetres\r\n" +
         type_line + "\r\n";
}

std::string vgi(const std::string& name, const std::string& type, int bits, int skip, const std::string& res,
                const std::string& unit, const std::string& size = "9 7 5") {
  return "{volume1}\n[representation]\nsize = " + size + "\ndatatype = " + type + "\ndatarange = 0 65535\n"
         "bitsperelement = " + std::to_string(bits) + "\n[file1]\nSkipHeader = " + std::to_string(skip) +
         "\nFileFormat = raw\nSize = " + size + "\nName = " + name + "\nDatatype = " + type +
         "\ndatarange = 0 65535\nBitsPerElement = " + std::to_string(bits) +
         "\n{volumeprimitive12}\n[geometry]\nstatus = visible\nrelativeposition = 0 0 0\nposition = 0 0 0\n"
         "resolution = " + res + "\nscale = 1 1 1\ncenter = 0 0 0\nrotate = 1 0 0 0 1 0 0 0 1\nunit = " + unit + "\n";
}

template <class T>
std::string bytes_of(const Volume<T>& v, std::size_t header = 0) {
  std::string s(header, 'h');
  s.append(reinterpret_cast<const char*>(v.data()), v.bytes());
  return s;
}

void expect_spacing_near(const Spacing& a, const Spacing& b) {
  EXPECT_NEAR(a.z_mm, b.z_mm, 1e-12);
  EXPECT_NEAR(a.y_mm, b.y_mm, 1e-12);
  EXPECT_NEAR(a.x_mm, b.x_mm, 1e-12);
}

}  // namespace

TEST(IoNikon, XtekVolumeFloat) {
  TempDir tmp;
  auto v = random_volume<float>({5, 7, 9}, kAniso, 1);
  write_bytes(tmp / "scan.vol", bytes_of(v));
  write_bytes(tmp / "scan.xtekVolume", xtek("Scaling_DataTypeVolume=Float"));
  for (const char* open_as : {"scan.vol", "scan.xtekVolume"}) {
    SCOPED_TRACE(open_as);
    auto r = open_volume(tmp / open_as);
    EXPECT_EQ(r->info().format, Format::nikon);
    EXPECT_EQ(r->info().shape, (Shape{5, 7, 9}));  // (VoxelsZ, VoxelsY, VoxelsX)
    EXPECT_EQ(r->info().dtype, DType::f32);
    EXPECT_EQ(r->info().spacing, kAniso);
    EXPECT_EQ(r->info().source, (tmp / "scan.vol").string());
    EXPECT_TRUE(same_volume(std::get<Volume<float>>(r->read_all()), v));
    EXPECT_TRUE(same_volume(r->read_slab<float>(4, 1), Volume<float>::copy_of(v.view().slab(4, 1))));
  }
}

TEST(IoNikon, VgiWithHeaderOffsetUnitsAndDataName) {
  TempDir tmp;
  auto v = random_volume<std::uint16_t>({5, 7, 9}, kAniso, 2);
  write_bytes(tmp / "data.vol", bytes_of(v, 32));
  write_bytes(tmp / "scan.vgi", vgi("C:\\scans\\data.vol", "unsigned integer", 16, 32, "30 50 80", "um"));
  auto r = open_volume(tmp / "scan.vgi");
  EXPECT_EQ(r->info().shape, (Shape{5, 7, 9}));
  EXPECT_EQ(r->info().dtype, DType::u16);
  expect_spacing_near(r->info().spacing, kAniso);
  EXPECT_EQ(r->info().source, (tmp / "data.vol").string());
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint16_t>>(r->read_all()), v));
  // Without the 32-byte header offset the file would be oversized.
  write_bytes(tmp / "scan.vgi", vgi("data.vol", "unsigned integer", 16, 0, "0.03 0.05 0.08", "mm"));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "scan.vgi"); }, {"data.vol", "oversized", "32 too many"}));
  // Float and 8-bit and a one-value resolution.
  auto f = random_volume<float>({5, 7, 9}, {}, 3);
  write_bytes(tmp / "f.vol", bytes_of(f));
  write_bytes(tmp / "f.vgi", vgi("f.vol", "float", 32, 0, "0.04", "mm"));
  auto rf = open_volume(tmp / "f.vol");
  EXPECT_EQ(rf->info().spacing, Spacing::isotropic(0.04));
  EXPECT_TRUE(same_volume(std::get<Volume<float>>(rf->read_all()), f));
  auto b = random_volume<std::uint8_t>({5, 7, 9}, {}, 4);
  write_bytes(tmp / "b.vol", bytes_of(b));
  write_bytes(tmp / "b.vol.vgi", vgi("b.vol", "unsigned integer", 8, 0, "1 1 1", "mm"));  // "<file>.vgi" is found too
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint8_t>>(read_volume(tmp / "b.vol")), b));
}

TEST(IoNikon, BothHeadersMustAgree) {
  TempDir tmp;
  auto v = random_volume<std::uint16_t>({5, 7, 9}, kAniso, 5);
  write_bytes(tmp / "s.vol", bytes_of(v));
  // The .xtekVolume lacks the type; the .vgi gives it.
  write_bytes(tmp / "s.xtekVolume", xtek(""));
  write_bytes(tmp / "s.vgi", vgi("s.vol", "unsigned integer", 16, 0, "0.03 0.05 0.08", "mm"));
  auto r = open_volume(tmp / "s.vol");
  EXPECT_EQ(r->info().dtype, DType::u16);
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint16_t>>(r->read_all()), v));
  write_bytes(tmp / "s.vgi", vgi("s.vol", "unsigned integer", 16, 0, "0.03 0.05 0.08", "mm", "9 7 6"));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "s.vol"); }, {"s.xtekVolume", "s.vgi", "(5, 7, 9)", "(6, 7, 9)"}));
  write_bytes(tmp / "s.xtekVolume", xtek("Scaling_DataTypeVolume=Float"));
  write_bytes(tmp / "s.vgi", vgi("s.vol", "unsigned integer", 16, 0, "0.03 0.05 0.08", "mm"));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "s.vol"); }, {"s.xtekVolume", "float32", "s.vgi", "uint16"}));
}

TEST(IoNikon, TypeInferredFromTheFileSize) {
  TempDir tmp;
  write_bytes(tmp / "i.xtekVolume", xtek(""));
  auto u8 = random_volume<std::uint8_t>({5, 7, 9}, {}, 6);
  write_bytes(tmp / "i.vol", bytes_of(u8));
  EXPECT_EQ(open_volume(tmp / "i.vol")->info().dtype, DType::u8);
  auto u16 = random_volume<std::uint16_t>({5, 7, 9}, {}, 7);
  write_bytes(tmp / "i.vol", bytes_of(u16));
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint16_t>>(read_volume(tmp / "i.vol")), u16));
  auto f = random_volume<float>({5, 7, 9}, {}, 8);
  write_bytes(tmp / "i.vol", bytes_of(f));
  EXPECT_EQ(open_volume(tmp / "i.vol")->info().dtype, DType::f32);
  write_bytes(tmp / "i.vol", std::string(315 * 3, 'x'));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(tmp / "i.vol"); }, {"i.vol", "945 bytes", "315", "630", "1260"}));
  // A type given on the command line decides when the headers do not.
  OpenOptions o;
  o.dtype = DType::u32;
  write_bytes(tmp / "i.vol", bytes_of(random_volume<std::uint32_t>({5, 7, 9}, {}, 9)));
  EXPECT_EQ(open_volume(tmp / "i.vol", o)->info().dtype, DType::u32);
}

TEST(IoNikon, Utf16HeaderAndLooseSyntax) {
  TempDir tmp;
  const std::string text = xtek("Scaling_DataTypeVolume=UnsignedShort");
  std::string u16 = "\xff\xfe";
  for (char c : text) {
    u16.push_back(c);
    u16.push_back('\0');
  }
  write_bytes(tmp / "w.xtekvolume", u16);  // lower-case extension, found case-insensitively from the .vol
  auto v = random_volume<std::uint16_t>({5, 7, 9}, {}, 10);
  write_bytes(tmp / "w.vol", bytes_of(v));
  auto r = open_volume(tmp / "w.vol");
  EXPECT_EQ(r->info().dtype, DType::u16);
  EXPECT_EQ(r->info().spacing, kAniso);
  EXPECT_TRUE(same_volume(std::get<Volume<std::uint16_t>>(r->read_all()), v));

  auto h = parse_xtek_volume("; comment\n  voxelsx = 10 \n VOXELSY=20\nVoxelsZ=30.0\nvoxelsizex = 5\nUnits = um\n"
                             "BitsPerVoxel=8\n", "h");
  ASSERT_TRUE(h.shape);
  EXPECT_EQ(*h.shape, (Shape{30, 20, 10}));
  ASSERT_TRUE(h.spacing);
  EXPECT_NEAR(h.spacing->x_mm, 0.005, 1e-15);
  EXPECT_EQ(h.spacing->z_mm, h.spacing->x_mm);
  EXPECT_EQ(h.dtype, DType::u8);
  for (auto [text2, expect] : std::vector<std::pair<std::string, DType>>{{"DataType=UInt16", DType::u16},
                                                                         {"DataType=unsigned char", DType::u8},
                                                                         {"DataType=Float32", DType::f32},
                                                                         {"DataType=16 bit", DType::u16},
                                                                         {"DataType=UnsignedInt32", DType::u32},
                                                                         {"Scaling_DataTypeVolume=Short", DType::u16}}) {
    auto hh = parse_xtek_volume(text2, "t");
    ASSERT_TRUE(hh.dtype) << text2;
    EXPECT_EQ(*hh.dtype, expect) << text2;
  }
  auto g = parse_vgi(vgi("x.vol", "unsigned integer", 32, 7, "2 3 4", "cm"), "g");
  EXPECT_EQ(g.dtype, DType::u32);
  EXPECT_EQ(g.header_bytes, 7u);
  EXPECT_EQ(g.data_file, "x.vol");
  ASSERT_TRUE(g.spacing);
  EXPECT_EQ(*g.spacing, (Spacing{40, 30, 20}));
}

TEST(IoNikon, RejectsBadInputsNamingTheFile) {
  TempDir tmp;
  auto v = random_volume<float>({5, 7, 9}, kAniso, 11);
  const fs::path vol = tmp / "n.vol", hdr = tmp / "n.xtekVolume";
  auto fresh = [&] {
    write_bytes(vol, bytes_of(v));
    write_bytes(hdr, xtek("Scaling_DataTypeVolume=Float"));
  };
  auto open = [&] { open_volume(vol); };
  fresh();
  truncate_to(vol, v.bytes() - 4);
  EXPECT_TRUE(throws_with<InputError>(open, {"n.vol", "truncated", "expected 1260", "found 1256"}));
  fresh();
  append_bytes(vol, "abcd");
  EXPECT_TRUE(throws_with<InputError>(open, {"n.vol", "oversized", "expected 1260", "found 1264"}));
  fresh();
  truncate_to(vol, 0);
  EXPECT_TRUE(throws_with<InputError>(open, {"n.vol", "empty"}));
  fresh();
  fs::remove(vol);
  EXPECT_TRUE(throws_with<InputError>(open, {"n.vol", "does not exist"}));
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(hdr); }, {"n.vol", "does not exist", "n.xtekVolume"}));
  fresh();
  fs::remove(hdr);
  EXPECT_TRUE(throws_with<InputError>(open, {"n.vol", "no header", "n.xtekVolume", "n.vgi"}));

  auto with_header = [&](const std::string& text, std::vector<std::string> parts) {
    fresh();
    write_bytes(hdr, text);
    return throws_with<InputError>(open, parts);
  };
  EXPECT_TRUE(with_header("", {"n.xtekVolume", "empty"}));
  EXPECT_TRUE(with_header(garbage(2000, 5), {"n.xtekVolume", "no volume size"}));
  EXPECT_TRUE(with_header(xtek("Scaling_DataTypeVolume=Double"), {"n.xtekVolume", "Double", "64-bit"}));
  EXPECT_TRUE(with_header(xtek("DataType=SignedShort"), {"n.xtekVolume", "SignedShort", "signed"}));
  EXPECT_TRUE(with_header(xtek("DataType=Int16"), {"n.xtekVolume", "Int16", "signed"}));
  EXPECT_TRUE(with_header(xtek("DataType=UnsignedShort"), {"n.vol", "oversized"}));  // wrong dtype: size mismatch
  EXPECT_TRUE(with_header(xtek("DataType=Float", 9, 7, 6), {"n.vol", "truncated"}));   // wrong shape
  EXPECT_TRUE(with_header(xtek("DataType=Float", 9, 7, 4), {"n.vol", "oversized"}));
  EXPECT_TRUE(with_header(xtek("BitsPerVoxel=64"), {"n.xtekVolume", "64"}));
  EXPECT_TRUE(with_header(xtek("BitsPerVoxel=12"), {"n.xtekVolume", "12"}));
  EXPECT_TRUE(with_header("[XTekCT]\nVoxelsX=9\nVoxelsY=7\n", {"n.xtekVolume", "VoxelsZ"}));
  EXPECT_TRUE(with_header("[XTekCT]\nVoxelsX=nine\nVoxelsY=7\nVoxelsZ=5\n", {"n.xtekVolume", "voxelsx", "nine"}));
  EXPECT_TRUE(with_header("[XTekCT]\nVoxelsX=-9\nVoxelsY=7\nVoxelsZ=5\n", {"n.xtekVolume", "voxelsx", "-9"}));
  EXPECT_TRUE(with_header("[XTekCT]\nVoxelsX=9e99\nVoxelsY=7\nVoxelsZ=5\n", {"n.xtekVolume", "voxelsx"}));
  fresh();  // a repeated key: the first occurrence wins
  write_bytes(hdr, xtek("DataType=Float") + "VoxelSizeX=-1\n");
  EXPECT_EQ(open_volume(vol)->info().spacing.x_mm, 0.03);
  EXPECT_TRUE(with_header("[XTekCT]\nVoxelsX=9\nVoxelsY=7\nVoxelsZ=5\nVoxelSizeX=0\n", {"n.xtekVolume", "voxel size"}));
  EXPECT_TRUE(with_header("[XTekCT]\nVoxelsX=9\nVoxelsY=7\nVoxelsZ=5\nVoxelSizeX=1\nVoxelSizeY=1\n",
                          {"n.xtekVolume", "VoxelSizeZ"}));
  EXPECT_TRUE(with_header("[XTekCT]\nVoxelsX=9\nVoxelsY=7\nVoxelsZ=5\nUnits=furlong\n", {"n.xtekVolume", "furlong"}));

  // .vgi problems.
  fresh();
  fs::remove(hdr);
  const fs::path g = tmp / "n.vgi";
  auto with_vgi = [&](const std::string& text, std::vector<std::string> parts) {
    write_bytes(g, text);
    return throws_with<InputError>(open, parts);
  };
  EXPECT_TRUE(with_vgi(vgi("n.vol", "signed integer", 16, 0, "1 1 1", "mm"), {"n.vgi", "signed"}));
  EXPECT_TRUE(with_vgi(vgi("n.vol", "float", 64, 0, "1 1 1", "mm"), {"n.vgi", "64"}));
  EXPECT_TRUE(with_vgi(vgi("n.vol", "float", 32, 0, "1 1 1", "mm", "9 7"), {"n.vgi", "three integers"}));
  EXPECT_TRUE(with_vgi(vgi("n.vol", "float", 32, -4, "1 1 1", "mm"), {"n.vgi", "SkipHeader"}));
  EXPECT_TRUE(with_vgi(vgi("n.vol", "float", 32, 0, "1 1", "mm"), {"n.vgi", "resolution"}));
  EXPECT_TRUE(with_vgi(vgi("n.vol", "float", 32, 0, "1 1 1", "parsec"), {"n.vgi", "parsec"}));
  write_bytes(g, vgi("other.vol", "float", 32, 0, "1 1 1", "mm"));  // opened as the .vgi, its Name is the data
  EXPECT_TRUE(throws_with<InputError>([&] { open_volume(g); }, {"other.vol", "does not exist", "n.vgi"}));
  EXPECT_NO_THROW(open_volume(vol));  // opened as the .vol, that file is the data
  EXPECT_TRUE(with_vgi(vgi("n.vol", "float", 32, 8, "1 1 1", "mm"), {"n.vol", "truncated", "8 header bytes"}));
}
