#include <gtest/gtest.h>

#include <fstream>

#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/mesh_io.h"
#include "vasculab/modeller/mesh_stats.h"

namespace fs = std::filesystem;
using namespace vasculab;

namespace {
// a regular octahedron of circumradius r centred at c: closed, 6 points, 8 outward triangles
SurfaceMesh octahedron(double r, const Vec3& c) {
  SurfaceMesh m;
  m.vertices_mm = {c + Vec3(r, 0, 0), c + Vec3(-r, 0, 0), c + Vec3(0, r, 0),
                   c + Vec3(0, -r, 0), c + Vec3(0, 0, r), c + Vec3(0, 0, -r)};
  m.triangles = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4}, {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  DataArray id;
  id.values = {0, 1, 2, 3, 4, 5};
  m.point_data["Id"] = id;
  return m;
}
}  // namespace

class SurfaceRoundTrip : public ::testing::TestWithParam<std::string> {};

TEST_P(SurfaceRoundTrip, PointsAndTrianglesSurvive) {
  const SurfaceMesh want = octahedron(2.0, Vec3(10, -20, 30));
  const fs::path p = test::scratch_dir() / ("o" + GetParam());
  write_surface(want, p);
  const SurfaceMesh got = read_surface(p);
  const SurfaceStats s = surface_stats(got);
  EXPECT_EQ(s.points, 6u);
  EXPECT_EQ(s.triangles, 8u);
  EXPECT_TRUE(s.closed);
  EXPECT_TRUE(s.manifold);
  // analytic: octahedron volume 4/3 r^3, area 4 sqrt(3) r^2
  EXPECT_NEAR(s.volume_mm3, 4.0 / 3.0 * 8.0, 1e-4);
  EXPECT_NEAR(s.area_mm2, 4.0 * std::sqrt(3.0) * 4.0, 1e-4);
  EXPECT_NEAR(s.bounds_mm[0], 8.0, 1e-5);
  EXPECT_NEAR(s.bounds_mm[5], 32.0, 1e-5);
}

INSTANTIATE_TEST_SUITE_P(Formats, SurfaceRoundTrip, ::testing::Values(".stl", ".obj", ".ply", ".vtp", ".vtk"),
                         [](const auto& info) { return info.param.substr(1); });

TEST(VtkIo, FromRasNegatesXAndY) {
  const fs::path p = test::scratch_dir() / "o.vtp";
  write_surface(octahedron(1.0, Vec3(5, 6, 7)), p);
  MeshReadOptions o;
  o.from_ras = true;
  o.scale_to_mm = 10.0;
  const SurfaceStats s = surface_stats(read_surface(p, o));
  EXPECT_NEAR(s.bounds_mm[0], -60.0, 1e-9);  // x in [-60,-40]
  EXPECT_NEAR(s.bounds_mm[2], -70.0, 1e-9);
  EXPECT_NEAR(s.bounds_mm[4], 60.0, 1e-9);
  EXPECT_GT(s.volume_mm3, 0.0);  // negating two axes keeps the orientation
}

TEST(VtkIo, CentrelineRoundTrip) {
  Centreline c;
  const int32_t a = c.add_node(Vec3(0, 0, 0), 10);
  const int32_t j = c.add_node(Vec3(0, 0, -10), 9);
  const int32_t l = c.add_node(Vec3(6, 0, -18), 5);
  const int32_t r = c.add_node(Vec3(-6, 0, -18), 4.5);
  c.add_branch("aorta", {a, j});
  c.add_branch("left_common_iliac", {j, l});
  c.add_branch("right_common_iliac", {j, r});
  const fs::path p = test::scratch_dir() / "c.vtp";
  write_centreline(c, p);
  const Centreline got = read_centreline(p);
  ASSERT_EQ(got.nodes.size(), 4u);
  ASSERT_EQ(got.branches.size(), 3u);
  EXPECT_EQ(got.branches[1].name, "left_common_iliac");
  EXPECT_EQ(got.branches[2].nodes, (std::vector<int32_t>{j, r}));
  EXPECT_DOUBLE_EQ(got.nodes[r].radius_mm, 4.5);
  EXPECT_DOUBLE_EQ(got.branch_length_mm(0), 10.0);
}

TEST(VtkIo, RealVmtkSurfaceIsClosed) {
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta-surface.stl");
  const SurfaceMesh m = read_surface(test::data_dir() / "vmtk-aorta/aorta-surface.stl");
  const SurfaceStats s = surface_stats(m);
  EXPECT_EQ(s.triangles, 12932u);
  EXPECT_TRUE(s.closed);
  EXPECT_GT(std::abs(s.volume_mm3), 1000.0);
}

TEST(VtkIo, ErrorsNameTheFile) {
  const fs::path dir = test::scratch_dir();
  try {
    read_surface(dir / "m.xyz");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("no such file"), std::string::npos) << e.what();
  }
  std::ofstream(dir / "m.xyz") << "x";
  try {
    read_surface(dir / "m.xyz");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("accepted: .stl"), std::string::npos) << e.what();
  }
  std::ofstream(dir / "bad.vtp") << "<VTKFile";
  EXPECT_THROW(read_surface(dir / "bad.vtp"), InputError);
}
