// `vasculab image roi|resample|window|morph|measure` and `vasculab compare` as a user runs them.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "test_support.h"
#include "vasculab/modeller/image_io.h"

namespace fs = std::filesystem;
using nlohmann::json;
using namespace vasculab;
using vasculab::test::run_vasculab;
using vasculab::test::shell_quote;

namespace {

std::string q(const fs::path& p) { return shell_quote(p.string()); }

ImageGeometry oblique() {
  ImageGeometry g;
  g.size = {12, 10, 8};
  g.spacing_mm = Vec3(0.5, 0.75, 2.0);
  g.origin_mm = Vec3(-10.0, 20.0, 5.0);
  const double c = std::cos(M_PI / 6), s = std::sin(M_PI / 6);
  g.direction << c, -s, 0, s, c, 0, 0, 0, -1;
  return g;
}

fs::path write_coded(const fs::path& dir) {
  Image<float> im(oblique());
  for (int64_t k = 0; k < 8; ++k)
    for (int64_t j = 0; j < 10; ++j)
      for (int64_t i = 0; i < 12; ++i) im.at(i, j, k) = float(i + 100 * j + 10000 * k);
  const fs::path p = dir / "coded.mha";
  write_image(im, p);
  return p;
}

Image<uint8_t> cube_mask(const ImageGeometry& g, int64_t lo, int64_t hi, int64_t shift = 0) {
  Image<uint8_t> m(g);
  for (int64_t k = lo; k <= hi; ++k)
    for (int64_t j = lo; j <= hi; ++j)
      for (int64_t i = lo + shift; i <= hi + shift; ++i) m.at(i, j, k) = 1;
  return m;
}

bool has(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

}  // namespace

TEST(CliImage, RoiByIndexAndBounds) {
  const fs::path dir = test::scratch_dir(), in = write_coded(dir), out = dir / "roi.mha";
  auto r = run_vasculab("image roi -i " + q(in) + " -o " + q(out) + " --index 2,3,1,9,6,5 -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto roi = std::get<Image<float>>(read_image(out));
  const ImageGeometry g = oblique();
  EXPECT_EQ(roi.geometry.size, (std::array<int64_t, 3>{8, 4, 5}));
  EXPECT_EQ(roi.at(0, 0, 0), 2 + 300 + 10000);
  EXPECT_LT((roi.geometry.origin_mm - g.index_to_physical(Vec3(2, 3, 1))).norm(), 1e-4);
  // bounds partly outside: clipped with a note
  r = run_vasculab("image roi -i " + q(in) + " -o " + q(out) + " --bounds -1000,-1000,-1000,1000,1000,1000");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(has(r.err, "clipped")) << r.err;
  EXPECT_EQ(std::get<Image<float>>(read_image(out)).geometry.size, g.size);
  // a box missing the image
  r = run_vasculab("image roi -i " + q(in) + " -o " + q(out) + " --index 20,0,0,30,2,2");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "vasculab: error: --index: the box")) << r.err;
  r = run_vasculab("image roi -i " + q(in) + " -o " + q(out));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "exactly one")) << r.err;
}

TEST(CliImage, ResampleBySpacingAndSize) {
  const fs::path dir = test::scratch_dir(), in = write_coded(dir), out = dir / "rs.nii.gz";
  auto r = run_vasculab("image resample -i " + q(in) + " -o " + q(out) + " --spacing 0.25 --interp bspline -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const AnyImage a = read_image(out);
  EXPECT_EQ(geometry_of(a).size, (std::array<int64_t, 3>{24, 30, 64}));
  EXPECT_EQ(pixel_type_of(a), PixelType::Float32);
  r = run_vasculab("image resample -i " + q(in) + " -o " + q(out) + " --size 6,5,4 -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NEAR(geometry_of(read_image(out)).spacing_mm.z(), 4.0, 1e-5);
  r = run_vasculab("image resample -i " + q(in) + " -o " + q(out) + " --spacing 1 --interp cubic");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "--interp: unknown interpolation 'cubic'; accepted: nearest, linear, bspline")) << r.err;
  r = run_vasculab("image resample -i " + q(in) + " -o " + q(out) + " --spacing -1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "--spacing")) << r.err;
}

TEST(CliImage, WindowMapsThroughTheCurve) {
  const fs::path dir = test::scratch_dir(), in = write_coded(dir), out = dir / "w.mha";
  auto r = run_vasculab("image window -i " + q(in) + " -o " + q(out) + " --curve 0:0,10:1 -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto w = std::get<Image<float>>(read_image(out));
  EXPECT_FLOAT_EQ(w.at(0, 0, 0), 0.0f);
  EXPECT_FLOAT_EQ(w.at(5, 0, 0), 0.5f);
  EXPECT_FLOAT_EQ(w.at(11, 0, 0), 1.0f);
  r = run_vasculab("image window -i " + q(in) + " -o " + q(out) + " --curve 0:0,10:100 --type uint8 -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(pixel_type_of(read_image(out)), PixelType::UInt8);
  r = run_vasculab("image window -i " + q(in) + " -o " + q(out) + " --curve 10:0,5:1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "vasculab: error: --curve:")) << r.err;
  EXPECT_TRUE(has(r.err, "strictly increasing")) << r.err;
}

TEST(CliImage, MorphDilatesAndRefusesBadRadii) {
  const fs::path dir = test::scratch_dir(), in = dir / "dot.mha", out = dir / "m.mha";
  ImageGeometry g;
  g.size = {11, 11, 11};
  Image<uint8_t> dot(g);
  dot.at(5, 5, 5) = 1;
  write_image(dot, in);
  auto r = run_vasculab("image morph -i " + q(in) + " -o " + q(out) + " --op dilate --radius 1 --value 7 -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto m = std::get<Image<uint8_t>>(read_image(out));
  int n = 0;
  for (uint8_t v : m.voxels) n += v == 7;
  EXPECT_EQ(n, 7);  // the centre and its six face neighbours
  r = run_vasculab("image morph -i " + q(in) + " -o " + q(out) + " --op fill-holes --slice-wise axial -q");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  for (const char* bad : {"--op erode --radius 0", "--op erode --radius -2", "--op open"}) {
    r = run_vasculab("image morph -i " + q(in) + " -o " + q(out) + " " + bad);
    EXPECT_EQ(r.exit_code, 2) << bad;
    EXPECT_TRUE(has(r.err, "vasculab: error: --radius:")) << bad << ": " << r.err;
  }
  r = run_vasculab("image morph -i " + q(in) + " -o " + q(out) + " --op fill-holes --slice-wise diagonal");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "accepted: axial, coronal, sagittal")) << r.err;
}

TEST(CliImage, MeasurePathLengths) {
  auto r = run_vasculab("image measure --point 1,1,1 --point 4,1,1 --point 4,5,1 --point 1,1,1 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_DOUBLE_EQ(j["total_mm"].get<double>(), 12.0);
  EXPECT_EQ(j["segments_mm"], json::parse("[3.0,4.0,5.0]"));
  r = run_vasculab("image measure --point-ras -1,-1,0 --point-ras -4,-5,0");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(has(r.out, "total: 5 mm")) << r.out;
  r = run_vasculab("image measure --point-index 0,0,0 --point-index 3,4,0");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "--point-index: voxel indices need an image")) << r.err;
  const fs::path dir = test::scratch_dir(), in = write_coded(dir);
  r = run_vasculab("image measure -i " + q(in) + " --point-index 0,0,0 --point-index 0,4,0 -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(has(r.out, "total: 3 mm")) << r.out;  // 4 voxels at 0.75 mm
  r = run_vasculab("image measure -i " + q(in) + " --point-index 0,0,0 --point-index 0,40,0 -q");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "lies outside the image")) << r.err;
  r = run_vasculab("image measure --point 0,0,0");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "at least two points")) << r.err;
}

TEST(CliImage, CompareTwoBoxes) {
  const fs::path dir = test::scratch_dir(), a = dir / "a.mha", b = dir / "b.nrrd", c = dir / "c.mha";
  ImageGeometry g;
  g.size = {16, 16, 16};
  g.spacing_mm = Vec3(0.5, 0.5, 0.5);
  write_image(cube_mask(g, 2, 11), a);
  write_image(cube_mask(g, 2, 11, 3), b);
  auto r = run_vasculab("compare " + q(a) + " " + q(b) + " --json -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_DOUBLE_EQ(j["dice"].get<double>(), 0.7);
  EXPECT_DOUBLE_EQ(j["jaccard"].get<double>(), 7.0 / 13.0);
  EXPECT_DOUBLE_EQ(j["volume_difference_percent"].get<double>(), 0.0);
  EXPECT_NEAR(j["hausdorff_mm"].get<double>(), 1.5, 1e-9);
  for (const char* key : {"mean_surface_distance_mm", "hd95_mm"}) EXPECT_TRUE(j[key].is_number()) << key;
  // a different grid: refused with both files named, or resampled on request
  ImageGeometry h = g;
  h.spacing_mm = Vec3(1.0, 1.0, 1.0);
  h.size = {8, 8, 8};
  write_image(cube_mask(h, 1, 5), c);
  r = run_vasculab("compare " + q(a) + " " + q(c) + " -q");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "vasculab: error: " + c.string() + ": not on the grid of " + a.string())) << r.err;
  EXPECT_TRUE(has(r.err, "spacing differs: 0.5,0.5,0.5 mm vs 1,1,1 mm")) << r.err;
  r = run_vasculab("compare " + q(a) + " " + q(c) + " --resample --json -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // a-voxel n (at 0.5n mm) takes c-voxel floor(0.5n+0.5): c's cube 1..5 becomes a's 1..10, which
  // overlaps a's cube 2..11 in 9^3 voxels
  EXPECT_DOUBLE_EQ(json::parse(r.out)["dice"].get<double>(), 2.0 * 729 / 2000);
  r = run_vasculab("compare " + q(a) + " " + q(b) + " --inside inward");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "--inside")) << r.err;
}

TEST(CliImage, CompareTheVmtkLevelSetWithItself) {
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta-final-levelset.mha");
  const fs::path ls = test::data_dir() / "vmtk-aorta/aorta-final-levelset.mha";
  const auto r = run_vasculab("compare " + q(ls) + " " + q(ls) +
                              " --level-a 0 --level 0 --inside negative --box 56,84,9,94,178,23 --json -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_DOUBLE_EQ(j["dice"].get<double>(), 1.0);
  EXPECT_EQ(j["voxels_a"].get<int64_t>(), 11590);
  EXPECT_DOUBLE_EQ(j["hausdorff_mm"].get<double>(), 0.0);
}

TEST(CliImage, HelpSaysUnitsAndDefaults) {
  for (const char* sub : {"image roi", "image resample", "image morph", "image measure", "compare"}) {
    const auto r = run_vasculab(std::string(sub) + " --help");
    EXPECT_EQ(r.exit_code, 0) << sub;
    EXPECT_TRUE(has(r.out, "mm")) << sub;
  }
  EXPECT_TRUE(has(run_vasculab("image morph --help").out, "default 1"));
  EXPECT_TRUE(has(run_vasculab("image window --help").out, "default float32"));
}
