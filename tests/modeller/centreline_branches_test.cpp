// Branch structure of small hand-made graphs (centreline_branches.cpp).
#include <gtest/gtest.h>

#include <algorithm>

#include "vasculab/common/error.h"
#include "vasculab/modeller/centreline_graph.h"

using namespace vasculab;

namespace {

using Nodes = std::vector<int32_t>;

CentrelineGraph make_graph(const std::vector<Vec3>& p, const std::vector<double>& r,
                           const std::vector<std::array<int32_t, 2>>& edges) {
  CentrelineGraph g;
  for (size_t i = 0; i < p.size(); ++i) g.nodes.push_back({p[i], r[i]});
  g.edges = edges;
  return g;
}

// a Y: 0-1-2 (the trunk, node 0 the widest end), 2-3-4 and 2-5 (the arms)
CentrelineGraph y_graph() {
  return make_graph({Vec3(0, 0, 0), Vec3(0, 0, -5), Vec3(0, 0, -10), Vec3(3, 0, -14), Vec3(6, 0, -18),
                     Vec3(-3, 0, -14)},
                    {10, 9, 8, 5, 4, 3}, {{0, 1}, {1, 2}, {2, 3}, {3, 4}, {2, 5}});
}

}  // namespace

TEST(CentrelineBranches, NodeDegrees) {
  EXPECT_EQ(node_degrees(y_graph()), (std::vector<int>{1, 2, 3, 2, 1, 1}));
}

TEST(CentrelineBranches, YRootedAtTheWidestEnd) {
  const Centreline c = centreline_from_graph(y_graph());
  ASSERT_EQ(c.branches.size(), 3u);
  EXPECT_EQ(c.branches[0].nodes, (Nodes{0, 1, 2}));
  EXPECT_EQ(c.branches[0].parent, -1);
  EXPECT_EQ(c.branches[1].nodes, (Nodes{2, 3, 4}));
  EXPECT_EQ(c.branches[1].parent, 0);
  EXPECT_EQ(c.branches[2].nodes, (Nodes{2, 5}));
  EXPECT_EQ(c.branches[2].parent, 0);
  EXPECT_EQ(c.branches[1].name, "branch_1");
  EXPECT_EQ(c.nodes.size(), 6u);
  EXPECT_EQ(c.edges, y_graph().edges);
}

TEST(CentrelineBranches, YRootedAtAnArmEnd) {
  const Centreline c = centreline_from_graph(y_graph(), 4);
  ASSERT_EQ(c.branches.size(), 3u);
  EXPECT_EQ(c.branches[0].nodes, (Nodes{4, 3, 2}));
  EXPECT_EQ(c.branches[0].parent, -1);
  // both others leave from the junction
  EXPECT_EQ(c.branches[1].parent, 0);
  EXPECT_EQ(c.branches[2].parent, 0);
  EXPECT_EQ(c.branches[1].nodes.front(), 2);
  EXPECT_EQ(c.branches[2].nodes.front(), 2);
}

TEST(CentrelineBranches, DepthFirstNumbering) {
  // 0-1 trunk, junction 1 -> 2 and 3; junction 2 -> 4 and 5: depth first gives 1-2 then 2's
  // children before the sibling 1-3
  const CentrelineGraph g = make_graph({Vec3(0, 0, 0), Vec3(0, 0, 1), Vec3(1, 0, 2), Vec3(-1, 0, 2),
                                        Vec3(2, 0, 3), Vec3(1, 0, 3)},
                                       {5, 4, 3, 3, 1, 1}, {{0, 1}, {1, 2}, {1, 3}, {2, 4}, {2, 5}});
  const Centreline c = centreline_from_graph(g);
  ASSERT_EQ(c.branches.size(), 5u);
  EXPECT_EQ(c.branches[0].nodes, (Nodes{0, 1}));
  EXPECT_EQ(c.branches[1].nodes, (Nodes{1, 2}));
  EXPECT_EQ(c.branches[2].nodes, (Nodes{2, 4}));
  EXPECT_EQ(c.branches[3].nodes, (Nodes{2, 5}));
  EXPECT_EQ(c.branches[4].nodes, (Nodes{1, 3}));
  EXPECT_EQ(c.branches[2].parent, 1);
  EXPECT_EQ(c.branches[3].parent, 1);
  EXPECT_EQ(c.branches[4].parent, 0);
}

TEST(CentrelineBranches, RootInTheMiddleSplitsTheChain) {
  const CentrelineGraph g = make_graph({Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(2, 0, 0), Vec3(3, 0, 0), Vec3(4, 0, 0)},
                                       {1, 1, 1, 1, 1}, {{0, 1}, {1, 2}, {2, 3}, {3, 4}});
  const Centreline c = centreline_from_graph(g, 2);
  ASSERT_EQ(c.branches.size(), 2u);
  EXPECT_EQ(c.branches[0].nodes, (Nodes{2, 1, 0}));
  EXPECT_EQ(c.branches[1].nodes, (Nodes{2, 3, 4}));
  EXPECT_EQ(c.branches[0].parent, -1);
  EXPECT_EQ(c.branches[1].parent, -1);
  // without a root: one branch from the widest end (equal radii: the lowest index)
  const Centreline whole = centreline_from_graph(g);
  ASSERT_EQ(whole.branches.size(), 1u);
  EXPECT_EQ(whole.branches[0].nodes, (Nodes{0, 1, 2, 3, 4}));
}

TEST(CentrelineBranches, PartsOrderedByLengthLongestFirst) {
  // part A: 0-1 (1 mm); part B: 2-3-4 (20 mm), node 4 the widest end; node 5 isolated
  const CentrelineGraph g = make_graph({Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 10, 0), Vec3(0, 20, 0), Vec3(0, 30, 0),
                                        Vec3(9, 9, 9)},
                                       {5, 4, 1, 2, 3, 9}, {{0, 1}, {2, 3}, {3, 4}});
  const Centreline c = centreline_from_graph(g);
  ASSERT_EQ(c.branches.size(), 2u);
  EXPECT_EQ(c.branches[0].nodes, (Nodes{4, 3, 2}));
  EXPECT_EQ(c.branches[1].nodes, (Nodes{0, 1}));
  EXPECT_EQ(c.branches[0].parent, -1);
  EXPECT_EQ(c.branches[1].parent, -1);
  // a root in the shorter part roots that part only; the order stays by length
  const Centreline r = centreline_from_graph(g, 1);
  EXPECT_EQ(r.branches[0].nodes, (Nodes{4, 3, 2}));
  EXPECT_EQ(r.branches[1].nodes, (Nodes{1, 0}));
}

TEST(CentrelineBranches, PureCycleIsOneClosedBranch) {
  // a square loop, node 2 the widest
  const CentrelineGraph g = make_graph({Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(1, 1, 0), Vec3(0, 1, 0)}, {1, 1, 3, 2},
                                       {{0, 1}, {1, 2}, {2, 3}, {3, 0}});
  const Centreline c = centreline_from_graph(g);
  ASSERT_EQ(c.branches.size(), 1u);
  EXPECT_EQ(c.branches[0].nodes.size(), 5u);
  EXPECT_EQ(c.branches[0].nodes.front(), 2);
  EXPECT_EQ(c.branches[0].nodes.back(), 2);
  EXPECT_DOUBLE_EQ(c.branch_length_mm(0), 4.0);
}

TEST(CentrelineBranches, CycleWithAStem) {
  // stem 0-1 into the loop 1-2-3-1
  const CentrelineGraph g = make_graph({Vec3(0, 0, -5), Vec3(0, 0, 0), Vec3(1, 0, 1), Vec3(-1, 0, 1)}, {4, 3, 2, 2},
                                       {{0, 1}, {1, 2}, {2, 3}, {3, 1}});
  const Centreline c = centreline_from_graph(g);
  ASSERT_EQ(c.branches.size(), 2u);
  EXPECT_EQ(c.branches[0].nodes, (Nodes{0, 1}));
  EXPECT_EQ(c.branches[1].nodes, (Nodes{1, 2, 3, 1}));
  EXPECT_EQ(c.branches[1].parent, 0);
}

TEST(CentrelineBranches, LoopBetweenTwoJunctions) {
  // 0-1, then two paths 1-2-4 and 1-3-4, then 4-5: every edge lands in exactly one branch
  const CentrelineGraph g = make_graph({Vec3(0, 0, 0), Vec3(0, 0, 1), Vec3(1, 0, 2), Vec3(-1, 0, 2), Vec3(0, 0, 3),
                                        Vec3(0, 0, 4)},
                                       {5, 4, 3, 3, 3, 2}, {{0, 1}, {1, 2}, {1, 3}, {2, 4}, {3, 4}, {4, 5}});
  const Centreline c = centreline_from_graph(g);
  size_t edges = 0;
  for (const auto& b : c.branches) edges += b.nodes.size() - 1;
  EXPECT_EQ(edges, g.edges.size());
  ASSERT_EQ(c.branches.size(), 4u);
  EXPECT_EQ(c.branches[0].nodes, (Nodes{0, 1}));
  EXPECT_EQ(c.branches[1].nodes, (Nodes{1, 2, 4}));
  EXPECT_EQ(c.branches[2].nodes, (Nodes{4, 3, 1}));  // closes the loop back to junction 1
  EXPECT_EQ(c.branches[3].nodes, (Nodes{4, 5}));
  EXPECT_EQ(c.branches[2].parent, 1);
  EXPECT_EQ(c.branches[3].parent, 1);
}

TEST(CentrelineBranches, RootOutOfRange) {
  try {
    centreline_from_graph(y_graph(), 6);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "--root");
    EXPECT_NE(std::string(e.what()).find("0..5"), std::string::npos);
  }
  EXPECT_THROW(centreline_from_graph(y_graph(), -2), InputError);
}

TEST(CentrelineBranches, GraphOfRemovesDuplicates) {
  Centreline c;
  for (int i = 0; i < 3; ++i) c.add_node(Vec3(i, 0, 0), 1);
  c.add_branch("a", {0, 1, 2});
  c.edges.push_back({1, 0});  // a duplicate, reversed
  const CentrelineGraph g = graph_of(c);
  EXPECT_EQ(g.nodes.size(), 3u);
  ASSERT_EQ(g.edges.size(), 2u);
  EXPECT_EQ(g.edges[0], (std::array<int32_t, 2>{0, 1}));
  EXPECT_EQ(g.edges[1], (std::array<int32_t, 2>{1, 2}));
  // and back: one branch
  EXPECT_EQ(centreline_from_graph(g).branches.size(), 1u);
}

TEST(CentrelineBranches, NearestNode) {
  const Centreline c = centreline_from_graph(y_graph());
  EXPECT_EQ(nearest_node(c, Vec3(5.5, 0, -17)), 4);
  EXPECT_EQ(nearest_node(c, Vec3(0, 0, 1)), 0);
  EXPECT_EQ(nearest_node(Centreline{}, Vec3(0, 0, 0)), -1);
}
