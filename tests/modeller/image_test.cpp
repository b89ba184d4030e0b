#include "vasculab/modeller/image.h"

#include <gtest/gtest.h>

#include <cmath>

#include "vasculab/common/error.h"

using namespace vasculab;

namespace {
// an oblique geometry: rotation about z by 30 degrees, then an axis flip, anisotropic spacing
ImageGeometry oblique() {
  ImageGeometry g;
  g.size = {4, 5, 6};
  g.spacing_mm = Vec3(0.5, 0.75, 2.0);
  g.origin_mm = Vec3(-10.0, 20.0, 5.0);
  const double c = std::cos(M_PI / 6), s = std::sin(M_PI / 6);
  g.direction << c, -s, 0, s, c, 0, 0, 0, -1;
  return g;
}
}  // namespace

TEST(Image, IndexToPhysicalFollowsTheDirectionColumns) {
  const ImageGeometry g = oblique();
  // one step along i moves by spacing[0] along column 0 of the direction matrix
  const Vec3 p0 = g.index_to_physical(Vec3(0, 0, 0));
  const Vec3 pi = g.index_to_physical(Vec3(1, 0, 0));
  const Vec3 pk = g.index_to_physical(Vec3(0, 0, 1));
  EXPECT_TRUE(p0.isApprox(g.origin_mm));
  EXPECT_NEAR((pi - p0).x(), 0.5 * std::cos(M_PI / 6), 1e-12);
  EXPECT_NEAR((pi - p0).y(), 0.5 * std::sin(M_PI / 6), 1e-12);
  EXPECT_NEAR((pk - p0).z(), -2.0, 1e-12);
  // hand-computed: index (2,3,1) -> origin + 2*0.5*(c,s,0) + 3*0.75*(-s,c,0) + 1*2*(0,0,-1)
  const double c = std::cos(M_PI / 6), s = std::sin(M_PI / 6);
  const Vec3 expect(-10.0 + 1.0 * c - 2.25 * s, 20.0 + 1.0 * s + 2.25 * c, 5.0 - 2.0);
  EXPECT_LT((g.index_to_physical(Vec3(2, 3, 1)) - expect).norm(), 1e-12);
}

TEST(Image, PhysicalToIndexInvertsIndexToPhysical) {
  const ImageGeometry g = oblique();
  for (const Vec3& ijk : {Vec3(0, 0, 0), Vec3(3, 4, 5), Vec3(1.25, -0.5, 2.75)}) {
    EXPECT_LT((g.physical_to_index(g.index_to_physical(ijk)) - ijk).norm(), 1e-12);
  }
}

TEST(Image, OffsetIsXFastest) {
  Image<int16_t> im(oblique(), 7);
  EXPECT_EQ(im.voxels.size(), 120u);
  im.at(1, 2, 3) = -5;
  EXPECT_EQ(im.voxels[1 + 4 * (2 + 5 * 3)], -5);
  EXPECT_TRUE(im.geometry.contains(3, 4, 5));
  EXPECT_FALSE(im.geometry.contains(4, 0, 0));
}

TEST(Image, RangeTypeAndConversion) {
  Image<float> f(oblique(), 0.0f);
  f.voxels[3] = -1.6f;
  f.voxels[7] = 300.4f;
  AnyImage any = f;
  EXPECT_EQ(pixel_type_of(any), PixelType::Float32);
  const auto r = value_range(any);
  EXPECT_FLOAT_EQ(static_cast<float>(r[0]), -1.6f);
  EXPECT_FLOAT_EQ(static_cast<float>(r[1]), 300.4f);
  // rounding to nearest, clamping to the target range
  const AnyImage u8 = convert_pixels(any, PixelType::UInt8);
  const auto& im = std::get<Image<uint8_t>>(u8);
  EXPECT_EQ(im.voxels[3], 0);
  EXPECT_EQ(im.voxels[7], 255);
  const AnyImage as16 = convert_pixels(any, PixelType::Int16);
  const auto& s16 = std::get<Image<int16_t>>(as16);
  EXPECT_EQ(s16.voxels[3], -2);
  EXPECT_EQ(s16.voxels[7], 300);
  EXPECT_TRUE(geometry_of(u8).same_grid(f.geometry));
}

TEST(Image, PixelTypeNames) {
  EXPECT_STREQ(pixel_type_name(PixelType::Int16), "int16");
  EXPECT_EQ(parse_pixel_type("float32", "--type"), PixelType::Float32);
  try {
    parse_pixel_type("short", "--type");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "--type");
    EXPECT_NE(std::string(e.what()).find("accepted: uint8"), std::string::npos);
  }
}
