// POINTS, LINES, SPLINES and seed files: round trips, the tolerated variations of FORMATS.md and
// one test per error, each naming FILE:LINE.
#include "vasculab/modeller/thesis_formats.h"

#include <gtest/gtest.h>

#include "expect_input_error.h"

#include <fstream>

#include "test_support.h"
#include "vasculab/common/error.h"

using namespace vasculab;

namespace {

// expects an InputError with subject `subject` whose detail contains `part`
using vasculab::test::expect_input_error;

}  // namespace

TEST(ThesisFormats, PointsRoundTripBitForBit) {
  const std::vector<Vec3> pts{{1.5, -2.25, 3.0}, {0.1, 1e-300, -123456.789}, {1.0 / 3.0, 2.0 / 7.0, -0.0}};
  const auto dir = test::scratch_dir();
  write_points_file(dir / "p.txt", pts);
  const auto back = read_points_file(dir / "p.txt");
  ASSERT_EQ(back.size(), pts.size());
  for (size_t i = 0; i < pts.size(); ++i) EXPECT_EQ(back[i], pts[i]);
  EXPECT_EQ(format_points(pts).substr(0, 9), "POINTS\n3\n");
}

TEST(ThesisFormats, PointsToleratesCommentsBlankLinesCommasAndCrlf) {
  const std::string text = "# exported\r\n\nPOINTS 2   # two points\r\n 1, 2, 3\r\n\n\t4 5 6e0\r\n# end\n";
  const auto p = parse_points_text(text, "f");
  ASSERT_EQ(p.size(), 2u);
  EXPECT_EQ(p[0], Vec3(1, 2, 3));
  EXPECT_EQ(p[1], Vec3(4, 5, 6));
  EXPECT_EQ(parse_points_text("POINTS\n0\n", "f").size(), 0u);
}

TEST(ThesisFormats, PointsErrorsNameTheLine) {
  expect_input_error([] { parse_points_text("", "f"); }, "f:1", "empty");
  expect_input_error([] { parse_points_text("PONTS\n1\n1 2 3\n", "f"); }, "f:1", "header 'POINTS'");
  expect_input_error([] { parse_points_text("POINTS\n-1\n", "f"); }, "f:2", "whole number");
  expect_input_error([] { parse_points_text("POINTS\n2 3\n", "f"); }, "f:2", "alone");
  expect_input_error([] { parse_points_text("POINTS\n2\n1 2 3\n\n1 2\n", "f"); }, "f:5", "2 numbers");
  expect_input_error([] { parse_points_text("POINTS\n1\n1 2 x\n", "f"); }, "f:3", "'x' is not a finite number");
  expect_input_error([] { parse_points_text("POINTS\n1\n1 2 nan\n", "f"); }, "f:3", "finite");
  expect_input_error([] { parse_points_text("POINTS\n3\n1 2 3\n4 5 6\n", "f"); }, "f:4", "ends early");
  expect_input_error([] { parse_points_text("POINTS 1\n1 2 3\n4 5 6\n", "f"); }, "f:3", "more records");
  expect_input_error([] { read_points_file("/nonexistent/p.txt"); }, "/nonexistent/p.txt", "cannot open");
}

TEST(ThesisFormats, PointsWithRadiiRoundTripBitForBit) {
  PointsWithRadii p;
  p.points_mm = {{1.5, -2.25, 3.0}, {0.1, 1e-300, -123456.789}};
  p.radius_mm = {1.0 / 3.0, 7.25};
  const auto dir = test::scratch_dir();
  write_points_with_radii_file(dir / "r.txt", p);
  const PointsWithRadii back = read_points_with_radii_file(dir / "r.txt");
  EXPECT_EQ(back.points_mm, p.points_mm);
  EXPECT_EQ(back.radius_mm, p.radius_mm);
  // the 3-field readers take the positions of a 4-field file
  EXPECT_EQ(read_points_file(dir / "r.txt"), p.points_mm);
  // a 3-field file reads with no radii; format without radii is the plain POINTS format
  const PointsWithRadii plain = parse_points_with_radii_text("POINTS 2\n1 2 3\n4,5,6\n", "f");
  EXPECT_EQ(plain.points_mm.size(), 2u);
  EXPECT_TRUE(plain.radius_mm.empty());
  EXPECT_EQ(format_points_with_radii(plain), format_points(plain.points_mm));
  EXPECT_EQ(parse_points_with_radii_text("POINTS\n1\n1 2 3 0.5 # a sphere\n", "f").radius_mm,
            std::vector<double>{0.5});
}

TEST(ThesisFormats, PointsWithRadiiErrorsNameTheLine) {
  expect_input_error([] { parse_points_with_radii_text("POINTS 2\n1 2 3 4\n# c\n1 2 3\n", "f"); }, "f:4",
               "first point (line 2) has 4");
  expect_input_error([] { parse_points_with_radii_text("POINTS 2\n1 2 3\n1 2 3 4\n", "f"); }, "f:3",
               "all points of a file are x y z or all are x y z radius");
  expect_input_error([] { parse_points_text("POINTS 2\n1 2 3\n1 2 3 4\n", "f"); }, "f:3", "has 3");
  expect_input_error([] { parse_points_with_radii_text("POINTS 1\n1 2 3 0\n", "f"); }, "f:2", "must be > 0");
  expect_input_error([] { parse_points_with_radii_text("POINTS 1\n1 2 3 -2\n", "f"); }, "f:2", "must be > 0");
  expect_input_error([] { parse_points_with_radii_text("POINTS 1\n1 2 3 inf\n", "f"); }, "f:2", "finite");
  expect_input_error([] { parse_points_with_radii_text("POINTS 1\n1 2 3 4 5\n", "f"); }, "f:2", "x y z radius");
  PointsWithRadii bad;
  bad.points_mm = {{0, 0, 0}, {1, 1, 1}};
  bad.radius_mm = {1};
  expect_input_error([&] { format_points_with_radii(bad); }, "points", "none or one per point");
  bad.radius_mm = {1, 0};
  expect_input_error([&] { format_points_with_radii(bad); }, "point 2", "finite and > 0");
}

TEST(ThesisFormats, LinesRoundTripWithAndWithoutValues) {
  std::vector<ThesisCurve> lines(2);
  lines[0].points_mm = {{0, 0, 0}, {1.25, 2, 3}, {-4, 5.5, 6}};
  lines[1].points_mm = {{1, 1, 1}, {2, 2, 2}};
  lines[1].values = {10.0, 20.5};
  const auto back = parse_lines_text(format_lines(lines), "f");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].points_mm, lines[0].points_mm);
  EXPECT_TRUE(back[0].values.empty());
  EXPECT_EQ(back[1].points_mm, lines[1].points_mm);
  EXPECT_EQ(back[1].values, lines[1].values);
  EXPECT_EQ(back[1].source_line, 4);
  const auto dir = test::scratch_dir();
  write_lines_file(dir / "l.txt", lines);
  EXPECT_EQ(read_lines_file(dir / "l.txt")[0].points_mm, lines[0].points_mm);
}

TEST(ThesisFormats, LinesErrors) {
  expect_input_error([] { parse_lines_text("LINES\n1\n1 0 0 0\n", "f"); }, "f:3", ">= 2");
  expect_input_error([] { parse_lines_text("LINES\n1\n2 0 0 0 1 1\n", "f"); }, "f:3", "3 per point");
  expect_input_error([] { parse_lines_text("LINES\n2\n2 0 0 0 1 1 1\n", "f"); }, "f:3", "ends early");
  expect_input_error([] { parse_lines_text("LINES\n1\n2 0 0 0 1 1 1\n2 0 0 0 1 1 1\n", "f"); }, "f:4", "more records");
  expect_input_error([] { parse_lines_text("SPLINES\n0\n", "f"); }, "f:1", "'LINES'");
  ThesisCurve bad;
  bad.points_mm = {{0, 0, 0}, {1, 1, 1}};
  bad.values = {1};
  expect_input_error([&] { format_lines({bad}); }, "line 1", "one per point");
}

TEST(ThesisFormats, SplinesRoundTripKeepsTheClosedFlag) {
  std::vector<ThesisCurve> s(2);
  s[0].points_mm = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}};
  s[0].closed = true;
  s[1].points_mm = {{0, 0, 1}, {1, 0.5, 1}};
  const auto back = parse_splines_text(format_splines(s), "f");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_TRUE(back[0].closed);
  EXPECT_FALSE(back[1].closed);
  EXPECT_EQ(back[0].points_mm, s[0].points_mm);
  EXPECT_EQ(back[1].points_mm, s[1].points_mm);
}

TEST(ThesisFormats, SplinesErrors) {
  expect_input_error([] { parse_splines_text("SPLINES\n1\n2 0 0 0 1 1 1\n", "f"); }, "f:3", "closed flag");
  expect_input_error([] { parse_splines_text("SPLINES\n1\n2 0 0 0 1 1 1 2\n", "f"); }, "f:3", "accepted: 1 (closed) or 0");
  expect_input_error([] { parse_splines_text("SPLINES\n1\n2 0 0 0 1 1 1 1\n", "f"); }, "f:3", "at least 3 points");
  ThesisCurve one;
  one.points_mm = {{0, 0, 0}};
  expect_input_error([&] { format_splines({one}); }, "spline 1", "at least 2");
}

TEST(ThesisFormats, SeedsRoundTripPerView) {
  SeedFile f;
  f.views.resize(2);
  f.views[0].axis = 2;
  f.views[0].slice = 17;
  f.views[0].points_mm = {{1, 2, 3}, {4, 5, 3}};
  f.views[0].interior = {1, 0};
  f.views[1].axis = -1;
  f.views[1].points_mm = {{7.5, 8, 9}};
  f.views[1].interior = {1};
  const auto dir = test::scratch_dir();
  write_seed_file(dir / "s.txt", f);
  const SeedFile back = read_seed_file(dir / "s.txt");
  ASSERT_EQ(back.views.size(), 2u);
  EXPECT_EQ(back.views[0].axis, 2);
  EXPECT_EQ(back.views[0].slice, 17);
  EXPECT_EQ(back.views[0].points_mm, f.views[0].points_mm);
  EXPECT_EQ(back.views[0].interior, f.views[0].interior);
  EXPECT_EQ(back.views[0].source_lines, (std::vector<int>{4, 5}));
  EXPECT_EQ(back.views[1].axis, -1);
  EXPECT_EQ(back.views[1].points_mm, f.views[1].points_mm);
  const auto coronal = parse_seed_text("SEEDS 1\nVIEW coronal 3 1\n0 0 0 0\n", "f");
  EXPECT_EQ(coronal.views[0].axis, 1);
  EXPECT_EQ(coronal.views[0].interior[0], 0);
}

TEST(ThesisFormats, SeedErrors) {
  expect_input_error([] { parse_seed_text("SEEDS\n1\nVUE axial 1 0\n", "f"); }, "f:3", "expected 'VIEW'");
  expect_input_error([] { parse_seed_text("SEEDS\n1\nVIEW oblique 1 0\n", "f"); }, "f:3", "unknown view 'oblique'");
  expect_input_error([] { parse_seed_text("SEEDS\n1\nVIEW axial 1\n", "f"); }, "f:3", "SLICE COUNT");
  expect_input_error([] { parse_seed_text("SEEDS\n1\nVIEW 3d 1 1\n", "f"); }, "f:3", "VIEW 3d COUNT");
  expect_input_error([] { parse_seed_text("SEEDS\n1\nVIEW axial -2 0\n", "f"); }, "f:3", "slice index");
  expect_input_error([] { parse_seed_text("SEEDS\n1\nVIEW axial 2 1\n1 2 3\n", "f"); }, "f:4", "x y z FLAG");
  expect_input_error([] { parse_seed_text("SEEDS\n1\nVIEW axial 2 1\n1 2 3 5\n", "f"); }, "f:4", "flag is '5'");
  expect_input_error([] { parse_seed_text("SEEDS\n1\nVIEW axial 2 2\n1 2 3 1\n", "f"); }, "f:4", "ends early");
  SeedView v;
  v.points_mm = {{0, 0, 0}};
  expect_input_error([&] { format_seeds(SeedFile{{v}}); }, "view 1", "one flag per point");
}

TEST(ThesisFormats, TheExamplesInFormatsMdParse) {
  EXPECT_EQ(parse_points_text("POINTS\n3\n12.5 -40 103.25\n13 -41.5 103.25\n14 -43 103.25\n", "f").size(), 3u);
  const auto lines = parse_lines_text(
      "LINES 2\n2  0 0 0   10 0 0              # a 10 mm segment along x\n"
      "3  0 0 5 100  5 0 5 150  5 5 5 200   # with values\n",
      "f");
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_TRUE(lines[0].values.empty());
  EXPECT_EQ(lines[1].values, (std::vector<double>{100, 150, 200}));
  const auto splines = parse_splines_text("SPLINES\n1\n4  -5 0 80  0 5 80  5 0 80  0 -5 80  1\n", "f");
  ASSERT_EQ(splines.size(), 1u);
  EXPECT_TRUE(splines[0].closed);
  const auto seeds = parse_seed_text(
      "SEEDS 2\nVIEW axial 120 2\n8.0 1.0 96.0 1        # interior: in the aorta\n"
      "-30 -25 96.0 0        # exterior: soft tissue\nVIEW 3d 1\n55.0 -10.0 -120.0 1\n",
      "f");
  ASSERT_EQ(seeds.views.size(), 2u);
  EXPECT_EQ(seeds.views[0].slice, 120);
  EXPECT_EQ(seeds.views[0].interior, (std::vector<uint8_t>{1, 0}));
  EXPECT_EQ(seeds.views[1].axis, -1);
}
