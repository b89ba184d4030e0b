// threshold and connected components against analytic masks.
#include "vasculab/modeller/segment.h"

#include <gtest/gtest.h>

#include "vasculab/common/error.h"

namespace vasculab {
namespace {

ImageGeometry grid(int64_t n, double h = 1.0) {
  ImageGeometry g;
  g.size = {n, n, n};
  g.spacing_mm = Vec3(h, h, h);
  return g;
}

// two spheres of value `v` (radius r voxels) at index centres a and b, background 0
Image<int16_t> two_spheres(const ImageGeometry& g, const Vec3& a, const Vec3& b, double ra, double rb, int16_t va,
                           int16_t vb) {
  Image<int16_t> im(g, 0);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 p(static_cast<double>(i), static_cast<double>(j), static_cast<double>(k));
        if ((p - a).norm() <= ra) im.at(i, j, k) = va;
        if ((p - b).norm() <= rb) im.at(i, j, k) = vb;
      }
  return im;
}

int64_t count(const Image<uint8_t>& m) {
  int64_t n = 0;
  for (uint8_t v : m.voxels) n += v != 0;
  return n;
}

int64_t ball_voxels(double r) {
  int64_t n = 0;
  const int64_t R = static_cast<int64_t>(r) + 1;
  for (int64_t k = -R; k <= R; ++k)
    for (int64_t j = -R; j <= R; ++j)
      for (int64_t i = -R; i <= R; ++i)
        if (std::sqrt(static_cast<double>(i * i + j * j + k * k)) <= r) ++n;
  return n;
}

TEST(Threshold, BinaryMaskIsExactlyTheVoxelsInRange) {
  const auto g = grid(30);
  const auto im = two_spheres(g, Vec3(8, 8, 8), Vec3(20, 20, 20), 5, 4, 100, 300);
  const Image<uint8_t> m = threshold_mask(im, 50, 150);
  EXPECT_EQ(count(m), ball_voxels(5));
  EXPECT_EQ(m.at(8, 8, 8), 1);
  EXPECT_EQ(m.at(20, 20, 20), 0);
  EXPECT_TRUE(m.geometry.same_grid(g));
  // bounds are inclusive
  EXPECT_EQ(count(threshold_mask(im, 100, 300)), ball_voxels(5) + ball_voxels(4));
}

TEST(Threshold, KeepValuesSetsOutsideToMinimumOrBackground) {
  const auto g = grid(20);
  auto im = two_spheres(g, Vec3(5, 5, 5), Vec3(14, 14, 14), 3, 3, 100, 300);
  im.at(0, 0, 0) = -50;  // the minimum
  const auto kept = std::get<Image<int16_t>>(threshold_keep(im, 200, 400));
  EXPECT_EQ(kept.at(14, 14, 14), 300);
  EXPECT_EQ(kept.at(5, 5, 5), -50);
  EXPECT_EQ(kept.at(10, 10, 10), -50);
  const auto bg = std::get<Image<int16_t>>(threshold_keep(im, 200, 400, 7.0));
  EXPECT_EQ(bg.at(5, 5, 5), 7);
  EXPECT_EQ(bg.at(14, 14, 14), 300);
}

TEST(Threshold, LowerAboveUpperIsRefused) {
  const Image<int16_t> im(grid(4), 0);
  try {
    (void)threshold_mask(im, 10, 5);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "--lower");
    EXPECT_NE(std::string(e.what()).find("above the upper bound"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)threshold_keep(im, 1, 0), InputError);
}

TEST(Components, SeedPicksItsSphere) {
  const auto g = grid(30, 0.5);
  const auto im = two_spheres(g, Vec3(8, 8, 8), Vec3(20, 20, 20), 5, 6, 1, 1);
  const Image<uint8_t> mask = threshold_mask(im, 1, 1);
  ComponentsOptions o;
  o.seeds_lps = {g.index_to_physical(Vec3(8, 8, 9))};
  const ComponentsResult r = keep_components(mask, o);
  ASSERT_EQ(r.sizes.size(), 2u);
  EXPECT_EQ(r.sizes[0], ball_voxels(6));
  EXPECT_EQ(r.sizes[1], ball_voxels(5));
  ASSERT_EQ(r.kept_labels.size(), 1u);
  EXPECT_EQ(r.kept_labels[0], 2);  // the smaller one
  EXPECT_EQ(count(r.mask), ball_voxels(5));
  EXPECT_EQ(r.mask.at(8, 8, 8), 1);
  EXPECT_EQ(r.mask.at(20, 20, 20), 0);
}

TEST(Components, LargestN) {
  const auto g = grid(30);
  const auto im = two_spheres(g, Vec3(8, 8, 8), Vec3(20, 20, 20), 5, 6, 1, 1);
  auto mask = threshold_mask(im, 1, 1);
  mask.at(0, 29, 0) = 1;  // a third, single-voxel component
  ComponentsOptions o;
  o.largest = 1;
  auto r = keep_components(mask, o);
  EXPECT_EQ(r.sizes.size(), 3u);
  EXPECT_EQ(count(r.mask), ball_voxels(6));
  o.largest = 2;
  r = keep_components(mask, o);
  EXPECT_EQ(count(r.mask), ball_voxels(6) + ball_voxels(5));
  o.largest = 10;  // more than there are: all
  EXPECT_EQ(count(keep_components(mask, o).mask), ball_voxels(6) + ball_voxels(5) + 1);
}

TEST(Components, ConnectivityDecidesDiagonalNeighbours) {
  Image<uint8_t> m(grid(5), 0);
  m.at(1, 1, 1) = 1;
  m.at(2, 2, 1) = 1;  // edge neighbour
  m.at(3, 3, 2) = 1;  // corner neighbour of (2,2,1)
  std::vector<int64_t> sizes;
  (void)label_components(m, 6, &sizes);
  EXPECT_EQ(sizes.size(), 3u);
  (void)label_components(m, 18, &sizes);
  EXPECT_EQ(sizes.size(), 2u);
  (void)label_components(m, 26, &sizes);
  ASSERT_EQ(sizes.size(), 1u);
  EXPECT_EQ(sizes[0], 3);
  EXPECT_THROW((void)label_components(m, 8, &sizes), InputError);
}

TEST(Components, SeedOffTheMaskOrOutsideIsNamed) {
  const auto g = grid(10);
  Image<uint8_t> m(g, 0);
  m.at(5, 5, 5) = 1;
  ComponentsOptions o;
  o.seeds_lps = {Vec3(5, 5, 5), Vec3(1, 1, 1)};
  try {
    (void)keep_components(m, o);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "--seed");
    EXPECT_NE(std::string(e.what()).find("seed 2"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("not inside the mask"), std::string::npos) << e.what();
  }
  o.seeds_lps = {Vec3(50, 5, 5)};
  try {
    (void)keep_components(m, o);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("seed 1"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("outside the image"), std::string::npos) << e.what();
  }
  o.seeds_lps.clear();
  EXPECT_THROW((void)keep_components(m, o), InputError);  // neither seeds nor --largest
  o.seeds_lps = {Vec3(5, 5, 5)};
  o.largest = 1;
  EXPECT_THROW((void)keep_components(m, o), InputError);  // both
}

}  // namespace
}  // namespace vasculab
