#include "vasculab/modeller/mesh.h"

#include <gtest/gtest.h>

using namespace vasculab;

TEST(Mesh, PolylineLength) {
  Polyline p;
  p.points_mm = {Vec3(0, 0, 0), Vec3(3, 4, 0), Vec3(3, 4, 12)};
  EXPECT_DOUBLE_EQ(p.length_mm(), 17.0);
}

TEST(Mesh, CentrelineBranchesShareJunctionNodes) {
  Centreline c;
  const int32_t a = c.add_node(Vec3(0, 0, 0), 10);
  const int32_t j = c.add_node(Vec3(0, 0, -10), 9);
  const int32_t l = c.add_node(Vec3(6, 0, -18), 5);
  const int32_t r = c.add_node(Vec3(-6, 0, -18), 5);
  c.add_branch("aorta", {a, j});
  c.add_branch("left", {j, l});
  c.add_branch("right", {j, r});
  EXPECT_EQ(c.edges.size(), 3u);
  EXPECT_DOUBLE_EQ(c.branch_length_mm(0), 10.0);
  EXPECT_DOUBLE_EQ(c.branch_length_mm(1), 10.0);
  EXPECT_EQ(c.branches[2].nodes.front(), j);
}
