// Point sets as VTK polydata: round trip of points and arrays through .vtp and legacy .vtk, a
// hand-written legacy file, RAS and unit conversion, and the errors.
#include <gtest/gtest.h>

#include "expect_input_error.h"

#include <fstream>

#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/mesh_io.h"
#include "vasculab/modeller/skeleton.h"

namespace fs = std::filesystem;
using namespace vasculab;

namespace {

using vasculab::test::expect_input_error;

PointSet sample() {
  PointSet p;
  p.points_mm = {{1.5, -2.25, 3.0}, {1.0 / 3.0, 1e-7, -123.456}, {0, 0, 0}};
  p.point_data[kRadiusArrayName] = DataArray{1, {0.5, 1.25, 2.0}};
  p.point_data["Direction"] = DataArray{3, {1, 0, 0, 0, 1, 0, 0, 0, 1}};
  return p;
}

}  // namespace

TEST(VtkPoints, RoundTripKeepsPointsAndArraysExactly) {
  const fs::path dir = test::scratch_dir();
  const PointSet p = sample();
  for (const char* name : {"p.vtp", "p.vtk"}) {
    write_point_set(p, dir / name);
    const PointSet back = read_point_set(dir / name);
    EXPECT_EQ(back.points_mm, p.points_mm) << name;
    ASSERT_EQ(back.point_data.size(), 2u) << name;
    EXPECT_EQ(back.point_data.at(kRadiusArrayName).components, 1);
    EXPECT_EQ(back.point_data.at(kRadiusArrayName).values, p.point_data.at(kRadiusArrayName).values);
    EXPECT_EQ(back.point_data.at("Direction").components, 3);
    EXPECT_EQ(back.point_data.at("Direction").values, p.point_data.at("Direction").values);
  }
  // no temporary file left beside the output
  size_t files = 0;
  for (const auto& e : fs::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 2u);
}

TEST(VtkPoints, ReadsAHandWrittenLegacyFileWithRasAndUnits) {
  const fs::path f = test::scratch_dir() / "vmtk.vtk";
  std::ofstream(f) << "# vtk DataFile Version 3.0\nskeleton\nASCII\nDATASET POLYDATA\nPOINTS 2 double\n"
                      "1 2 3 4 5 6\nVERTICES 2 4\n1 0\n1 1\nPOINT_DATA 2\nSCALARS Radius double 1\n"
                      "LOOKUP_TABLE default\n0.15 0.25\nSCALARS Label double 1\nLOOKUP_TABLE default\n7 8\n";
  const PointSet plain = read_point_set(f);
  ASSERT_EQ(plain.points_mm.size(), 2u);
  EXPECT_EQ(plain.points_mm[1], Vec3(4, 5, 6));
  MeshReadOptions o;
  o.from_ras = true;
  o.scale_to_mm = 10.0;  // cm
  const PointSet p = read_point_set(f, o);
  EXPECT_NEAR((p.points_mm[0] - Vec3(-10, -20, 30)).norm(), 0, 1e-12);
  EXPECT_NEAR((p.points_mm[1] - Vec3(-40, -50, 60)).norm(), 0, 1e-12);
  EXPECT_NEAR(p.point_data.at("Radius").values[0], 1.5, 1e-12);  // radii are lengths: scaled
  EXPECT_NEAR(p.point_data.at("Radius").values[1], 2.5, 1e-12);
  EXPECT_EQ(p.point_data.at("Label").values, (std::vector<double>{7, 8}));  // other arrays are not
  const SkeletalPoints sp = from_point_set(p, f.string());
  EXPECT_NEAR(sp.radius_mm[1], 2.5, 1e-12);
}

TEST(VtkPoints, Errors) {
  const fs::path dir = test::scratch_dir();
  expect_input_error([&] { write_point_set(sample(), dir / "p.stl"); }, (dir / "p.stl").string(), "not '.stl'");
  PointSet bad = sample();
  bad.point_data["Broken"] = DataArray{1, {1.0}};
  expect_input_error([&] { write_point_set(bad, dir / "b.vtp"); }, (dir / "b.vtp").string(), "'Broken'");
  EXPECT_FALSE(fs::exists(dir / "b.vtp"));
  expect_input_error([&] { read_point_set(dir / "missing.vtp"); }, (dir / "missing.vtp").string(), "no such file");
  std::ofstream(dir / "junk.vtp") << "not xml";
  expect_input_error([&] { read_point_set(dir / "junk.vtp"); }, (dir / "junk.vtp").string(), "not a VTK XML polydata");
  std::ofstream(dir / "img.vtk") << "# vtk DataFile Version 3.0\nx\nASCII\nDATASET STRUCTURED_POINTS\n";
  expect_input_error([&] { read_point_set(dir / "img.vtk"); }, (dir / "img.vtk").string(), "not a legacy VTK POLYDATA");
  std::ofstream(dir / "p.txt") << "POINTS 0\n";
  expect_input_error([&] { read_point_set(dir / "p.txt"); }, (dir / "p.txt").string(), ".vtp or .vtk");
  write_point_set(PointSet{}, dir / "empty.vtp");
  expect_input_error([&] { read_point_set(dir / "empty.vtp"); }, (dir / "empty.vtp").string(), "no point");
}
