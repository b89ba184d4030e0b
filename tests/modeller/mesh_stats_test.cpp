#include "vasculab/modeller/mesh_stats.h"

#include <gtest/gtest.h>

using namespace vasculab;

namespace {
// unit cube [0,a]^3, 12 outward triangles
SurfaceMesh cube(double a) {
  SurfaceMesh m;
  for (int i = 0; i < 8; ++i) m.vertices_mm.emplace_back(a * (i & 1), a * ((i >> 1) & 1), a * ((i >> 2) & 1));
  m.triangles = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                 {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  return m;
}
}  // namespace

TEST(MeshStats, ClosedCubeHasAnalyticAreaAndVolume) {
  const SurfaceStats s = surface_stats(cube(2.0));
  EXPECT_EQ(s.points, 8u);
  EXPECT_EQ(s.triangles, 12u);
  EXPECT_TRUE(s.closed);
  EXPECT_TRUE(s.manifold);
  EXPECT_DOUBLE_EQ(s.area_mm2, 24.0);
  EXPECT_NEAR(s.volume_mm3, 8.0, 1e-12);  // positive: outward orientation
  EXPECT_EQ(s.bounds_mm[1], 2.0);
  EXPECT_EQ(s.bounds_mm[4], 0.0);
}

TEST(MeshStats, OpenSurfaceIsNotClosed) {
  SurfaceMesh m = cube(1.0);
  m.triangles.pop_back();
  const SurfaceStats s = surface_stats(m);
  EXPECT_FALSE(s.closed);
  EXPECT_TRUE(s.manifold);
  EXPECT_EQ(s.boundary_edges, 3u);
}

TEST(MeshStats, EdgeWithThreeTrianglesIsNonManifold) {
  SurfaceMesh m = cube(1.0);
  m.vertices_mm.emplace_back(0.5, -1.0, 0.5);
  m.triangles.push_back({0, 1, 8});  // a fin on edge 0-1
  const SurfaceStats s = surface_stats(m);
  EXPECT_FALSE(s.manifold);
  EXPECT_EQ(s.nonmanifold_edges, 1u);
}

TEST(MeshStats, TwoCubesTouchingAtAVertexArePinched) {
  SurfaceMesh a = cube(1.0);
  const SurfaceMesh b = cube(1.0);
  // second cube shares vertex 7 of the first at its vertex 0
  const int32_t base = static_cast<int32_t>(a.vertices_mm.size());
  std::vector<int32_t> map(8);
  for (int i = 0; i < 8; ++i) {
    if (i == 0) {
      map[i] = 7;
      continue;
    }
    a.vertices_mm.push_back(b.vertices_mm[i] + Vec3(1, 1, 1));
    map[i] = base + i - 1;
  }
  for (const auto& t : b.triangles) a.triangles.push_back({map[t[0]], map[t[1]], map[t[2]]});
  const SurfaceStats s = surface_stats(a);
  EXPECT_TRUE(s.closed);
  EXPECT_FALSE(s.manifold);
  EXPECT_EQ(s.nonmanifold_vertices, 1u);
  EXPECT_NEAR(s.volume_mm3, 2.0, 1e-12);
}
