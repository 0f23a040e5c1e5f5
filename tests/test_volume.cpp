#include <gtest/gtest.h>

#include "ct/volume.hpp"

using namespace ct;

TEST(Volume, LayoutIsXFastest) {
  Volume<std::uint16_t> v(Shape{3, 4, 5});
  v(1, 2, 3) = 7;
  EXPECT_EQ(v[(1 * 4 + 2) * 5 + 3], 7);
  EXPECT_EQ(v.size(), 60);
  EXPECT_EQ(v.bytes(), 120u);
}

TEST(Volume, CropIsAViewWithOffset) {
  Volume<float> v(Shape{4, 5, 6});
  for (index_t n = 0; n < v.size(); ++n) v[n] = float(n);
  auto c = v.crop({1, 2, 3}, {2, 2, 2});
  EXPECT_FALSE(c.contiguous());
  EXPECT_EQ(c(0, 0, 0), v(1, 2, 3));
  EXPECT_EQ(c(1, 1, 1), v(2, 3, 4));
  EXPECT_EQ(c.offset(), (Offset{1, 2, 3}));
  auto cc = c.crop({1, 1, 1}, {1, 1, 1});
  EXPECT_EQ(cc.offset(), (Offset{2, 3, 4}));
  EXPECT_EQ(cc(0, 0, 0), v(2, 3, 4));
  c(0, 0, 0) = -1;  // a view writes through
  EXPECT_EQ(v(1, 2, 3), -1);
  auto copy = Volume<float>::copy_of(c);
  EXPECT_TRUE(copy.view().contiguous());
  EXPECT_EQ(copy.offset(), (Offset{1, 2, 3}));
  EXPECT_EQ(copy(1, 1, 1), v(2, 3, 4));
}

TEST(Volume, CropOutsideThrowsNamingTheShape) {
  Volume<std::uint8_t> v(Shape{2, 2, 2});
  try {
    (void)v.crop({1, 0, 0}, {2, 2, 2});
    FAIL();
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("(2, 2, 2)"), std::string::npos);
  }
}

TEST(Volume, SixtyFourBitIndexing) {
  // Index arithmetic beyond 2^31 without allocating: a view over a fake pointer is never dereferenced.
  Shape s{1500, 1500, 1500};
  EXPECT_EQ(s.size(), 3375000000LL);
  VolumeView<const std::uint8_t> fake(nullptr, s, s.nx, s.nx * s.ny);
  const Offset o{1499, 1499, 1499};
  EXPECT_EQ(o.z * fake.stride_z() + o.y * fake.stride_y() + o.x, 3374999999LL);
  EXPECT_GT(o.z * fake.stride_z(), std::int64_t(1) << 31);
}

TEST(Volume, DTypeNames) {
  EXPECT_EQ(parse_dtype("uint16"), DType::u16);
  EXPECT_EQ(dtype_name(DType::f32), "float32");
  EXPECT_THROW(parse_dtype("int7"), ParameterError);
}
