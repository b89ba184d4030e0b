// Dice, Jaccard, volume difference and surface distances on boxes and spheres with known answers,
// and the VMTK level set compared with itself.
#include "vasculab/modeller/compare.h"

#include <gtest/gtest.h>

#include <cmath>

#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/image_io.h"

using namespace vasculab;

namespace {

ImageGeometry grid(int64_t n, double spacing) {
  ImageGeometry g;
  g.size = {n, n, n};
  g.spacing_mm = Vec3::Constant(spacing);
  g.origin_mm = Vec3(-3, 7, 1);
  return g;
}

Image<uint8_t> box(const ImageGeometry& g, std::array<int64_t, 3> lo, std::array<int64_t, 3> hi) {
  Image<uint8_t> m(g);
  for (int64_t k = lo[2]; k <= hi[2]; ++k)
    for (int64_t j = lo[1]; j <= hi[1]; ++j)
      for (int64_t i = lo[0]; i <= hi[0]; ++i) m.at(i, j, k) = 1;
  return m;
}

Image<uint8_t> sphere(const ImageGeometry& g, const Vec3& centre_index, double radius_mm) {
  Image<uint8_t> m(g);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 d = (Vec3(double(i), double(j), double(k)) - centre_index).cwiseProduct(g.spacing_mm);
        m.at(i, j, k) = d.norm() <= radius_mm;
      }
  return m;
}

}  // namespace

TEST(Compare, IdenticalMasksGiveDiceOneAndZeroDistances) {
  const ImageGeometry g = grid(20, 0.8);
  const Image<uint8_t> a = sphere(g, Vec3(10, 9, 11), 5.0);
  const CompareResult r = compare_masks(a, a);
  EXPECT_DOUBLE_EQ(r.dice, 1.0);
  EXPECT_DOUBLE_EQ(r.jaccard, 1.0);
  EXPECT_DOUBLE_EQ(r.volume_difference_percent, 0.0);
  EXPECT_DOUBLE_EQ(r.mean_surface_distance_mm, 0.0);
  EXPECT_DOUBLE_EQ(r.hd95_mm, 0.0);
  EXPECT_DOUBLE_EQ(r.hausdorff_mm, 0.0);
  EXPECT_GT(r.surface_voxels_a, 0);
  EXPECT_EQ(r.surface_voxels_a, r.surface_voxels_b);
}

TEST(Compare, OffsetBoxesHaveAnalyticOverlapAndHausdorff) {
  const ImageGeometry g = grid(20, 0.5);
  const Image<uint8_t> a = box(g, {2, 2, 2}, {11, 11, 11});  // 10^3 voxels
  const Image<uint8_t> b = box(g, {5, 2, 2}, {14, 11, 11});  // shifted 3 voxels (1.5 mm) along i
  const CompareResult r = compare_masks(a, b);
  EXPECT_EQ(r.voxels_a, 1000);
  EXPECT_EQ(r.voxels_b, 1000);
  EXPECT_EQ(r.voxels_both, 700);
  EXPECT_DOUBLE_EQ(r.dice, 2.0 * 700 / 2000);
  EXPECT_DOUBLE_EQ(r.jaccard, 700.0 / 1300.0);
  EXPECT_DOUBLE_EQ(r.volume_difference_percent, 0.0);
  EXPECT_DOUBLE_EQ(r.volume_a_mm3, 1000 * 0.125);
  // every surface voxel of either box is at most 3 voxels from the other's surface, and the
  // i-faces are exactly that far
  EXPECT_NEAR(r.hausdorff_mm, 1.5, 1e-12);
  EXPECT_LE(r.hd95_mm, r.hausdorff_mm);
  EXPECT_GT(r.mean_surface_distance_mm, 0.0);
  EXPECT_LT(r.mean_surface_distance_mm, 1.5);
  // surface voxels of a 10^3 box: 10^3 - 8^3
  EXPECT_EQ(r.surface_voxels_a, 1000 - 512);
}

TEST(Compare, VolumeDifferenceIsRelativeToA) {
  const ImageGeometry g = grid(12, 1.0);
  const Image<uint8_t> a = box(g, {1, 1, 1}, {4, 4, 4});  // 64
  const Image<uint8_t> b = box(g, {1, 1, 1}, {4, 4, 8});  // 128, contains a
  const CompareResult r = compare_masks(a, b);
  EXPECT_DOUBLE_EQ(r.volume_difference_percent, 100.0);
  EXPECT_DOUBLE_EQ(compare_masks(b, a).volume_difference_percent, -50.0);
  EXPECT_DOUBLE_EQ(r.dice, 2.0 * 64 / 192);
  EXPECT_NEAR(r.hausdorff_mm, 4.0, 1e-12);  // b's top face at k=8 to a's at k=4
}

TEST(Compare, OffsetSpheresApproachTheLensVolume) {
  ImageGeometry g = grid(48, 0.5);
  const double radius = 8.0, shift = 4.0;
  const Image<uint8_t> a = sphere(g, Vec3(20, 24, 24), radius);
  const Image<uint8_t> b = sphere(g, Vec3(20 + shift / 0.5, 24, 24), radius);
  const CompareResult r = compare_masks(a, b);
  // two spheres of radius R whose centres are d apart: lens volume pi (4R+d)(2R-d)^2 / 12
  const double ball = 4.0 / 3.0 * M_PI * radius * radius * radius;
  const double lens = M_PI * (4 * radius + shift) * (2 * radius - shift) * (2 * radius - shift) / 12.0;
  EXPECT_NEAR(r.dice, lens / ball, 0.01);
  EXPECT_NEAR(r.jaccard, lens / (2 * ball - lens), 0.01);
  EXPECT_NEAR(r.hausdorff_mm, shift, 0.5);
}

TEST(Compare, ConcentricSpheresHaveTheRadiusDifferenceAsHausdorff) {
  for (double spacing : {1.0, 0.6}) {
    const ImageGeometry g = grid(int64_t(std::ceil(26 / spacing)), spacing);
    const Vec3 c = Vec3::Constant(double(g.size[0] / 2) + 0.3);
    const Image<uint8_t> a = sphere(g, c, 10.0), b = sphere(g, c, 6.5);
    const CompareResult r = compare_masks(a, b);
    EXPECT_NEAR(r.hausdorff_mm, 3.5, spacing) << spacing;
    EXPECT_NEAR(r.mean_surface_distance_mm, 3.5, spacing) << spacing;
    EXPECT_LE(r.hd95_mm, r.hausdorff_mm);
    EXPECT_GE(r.hd95_mm, r.mean_surface_distance_mm - spacing);
  }
}

TEST(Compare, BoxRestrictsTheRegion) {
  const ImageGeometry g = grid(20, 1.0);
  Image<uint8_t> a = box(g, {2, 2, 2}, {8, 8, 8});
  Image<uint8_t> b = a;
  b.at(15, 15, 15) = 1;  // a stray blob outside the box
  CompareOptions o;
  IndexBox region;
  region.lo = {0, 0, 0};
  region.hi = {10, 10, 10};
  o.box = region;
  const CompareResult r = compare_masks(a, b, o);
  EXPECT_DOUBLE_EQ(r.dice, 1.0);
  EXPECT_DOUBLE_EQ(r.hausdorff_mm, 0.0);
  EXPECT_LT(compare_masks(a, b).dice, 1.0);
  region.lo = {30, 30, 30};
  region.hi = {40, 40, 40};
  o.box = region;
  try {
    compare_masks(a, b, o);
    ADD_FAILURE() << "no throw";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "--box");
  }
}

TEST(Compare, EmptyMasks) {
  const ImageGeometry g = grid(6, 1.0);
  const Image<uint8_t> empty(g), one = box(g, {2, 2, 2}, {3, 3, 3});
  const CompareResult both = compare_masks(empty, empty);
  EXPECT_DOUBLE_EQ(both.dice, 1.0);
  EXPECT_DOUBLE_EQ(both.hausdorff_mm, 0.0);
  const CompareResult r = compare_masks(empty, one);
  EXPECT_DOUBLE_EQ(r.dice, 0.0);
  EXPECT_TRUE(std::isnan(r.volume_difference_percent));
  EXPECT_TRUE(std::isinf(r.hausdorff_mm));
}

TEST(Compare, GridsMustMatch) {
  const ImageGeometry g = grid(10, 1.0);
  ImageGeometry h = g;
  h.spacing_mm.x() = 0.5;
  h.origin_mm.z() += 1.0;
  const std::string d = grid_difference(g, h);
  EXPECT_NE(d.find("spacing differs: 1,1,1 mm vs 0.5,1,1 mm"), std::string::npos) << d;
  EXPECT_NE(d.find("origin differs"), std::string::npos) << d;
  EXPECT_EQ(d.find("size"), std::string::npos) << d;
  EXPECT_TRUE(grid_difference(g, g).empty());
  ImageGeometry close = g;
  close.origin_mm.x() += 5e-5;  // within 1e-4
  EXPECT_TRUE(grid_difference(g, close).empty());
  EXPECT_THROW(compare_masks(Image<uint8_t>(g), Image<uint8_t>(h)), InputError);
}

TEST(Compare, LevelSetsBecomeMasks) {
  ImageGeometry g;
  g.size = {4, 1, 1};
  Image<float> ls(g);
  ls.voxels = {-2.0f, -0.1f, 0.0f, 3.0f};
  EXPECT_EQ(mask_from_level(ls, 0.0, true).voxels, (std::vector<uint8_t>{1, 1, 0, 0}));
  EXPECT_EQ(mask_from_level(ls, 0.0, false).voxels, (std::vector<uint8_t>{0, 0, 0, 1}));
  EXPECT_EQ(mask_from_level(ls, 1.0, true).voxels, (std::vector<uint8_t>{1, 1, 1, 0}));
}

TEST(Compare, VmtkLevelSetWithItself) {
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta-final-levelset.mha");
  const AnyImage ls = read_image(test::data_dir() / "vmtk-aorta/aorta-final-levelset.mha");
  const Image<uint8_t> m = mask_from_level(ls, 0.0, true);
  const CompareResult r = compare_masks(m, m);
  EXPECT_EQ(r.voxels_a, 11590);  // as ../shared/data/README.md states
  EXPECT_DOUBLE_EQ(r.dice, 1.0);
  EXPECT_DOUBLE_EQ(r.hausdorff_mm, 0.0);
  // the README's bounding box holds all of it
  CompareOptions o;
  o.box = parse_index_box("56,84,9,94,178,23", "--box");
  EXPECT_EQ(compare_masks(m, m, o).voxels_a, 11590);
}
