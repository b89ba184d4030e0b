// centreline_graph.cpp: the kd-tree Borůvka tree against the O(n^2) Prim and a Kruskal over all
// pairs written here (random, clustered, tie-heavy lattice sets); the centreline graph on synthetic
// thick skeletons whose topology is known by construction (a tube, a Y, side branches 4 mm apart,
// hairs, separate parts, a ring), also over 20 noise seeds; merging radii against the analytic
// formulas; and the failure paths.
#include <gtest/gtest.h>

#include "expect_input_error.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "vasculab/common/error.h"
#include "vasculab/modeller/centreline_graph.h"

namespace {

using namespace vasculab;

struct Spheres {
  std::vector<Vec3> c;
  std::vector<double> r;
};

// ---- reference: Kruskal over all pairs ----------------------------------------------------------

double kruskal_total(const Spheres& s) {
  const int n = static_cast<int>(s.c.size());
  struct E {
    double w;
    int a, b;
  };
  std::vector<E> all;
  all.reserve(static_cast<size_t>(n) * (n - 1) / 2);
  for (int a = 0; a < n; ++a)
    for (int b = a + 1; b < n; ++b) all.push_back({(s.c[a] - s.c[b]).norm() - s.r[a] - s.r[b], a, b});
  std::sort(all.begin(), all.end(), [](const E& x, const E& y) { return x.w < y.w; });
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  double total = 0.0;
  int used = 0;
  for (const E& e : all) {
    const int x = find(e.a), y = find(e.b);
    if (x == y) continue;
    parent[x] = y;
    total += e.w;
    if (++used == n - 1) break;
  }
  return total;
}

void expect_same_tree(const Spheres& s, bool with_kruskal) {
  const std::vector<GapEdge> fast = sphere_gap_mst(s.c, s.r);
  const std::vector<GapEdge> slow = sphere_gap_mst_quadratic(s.c, s.r);
  ASSERT_EQ(fast.size(), s.c.size() - 1);
  ASSERT_EQ(slow.size(), s.c.size() - 1);
  double tf = 0.0, ts = 0.0;
  for (size_t k = 0; k < fast.size(); ++k) {
    EXPECT_LT(fast[k].a, fast[k].b);
    ASSERT_EQ(fast[k].a, slow[k].a) << "edge " << k;
    ASSERT_EQ(fast[k].b, slow[k].b) << "edge " << k;
    EXPECT_EQ(fast[k].gap_mm, slow[k].gap_mm);
    tf += fast[k].gap_mm, ts += slow[k].gap_mm;
  }
  EXPECT_EQ(tf, ts);
  if (with_kruskal) {
    EXPECT_NEAR(tf, kruskal_total(s), 1e-9 * (1.0 + std::abs(tf)));
  }
}

TEST(SphereGapMst, UniformCubeMatchesPrimAndKruskal) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> pos(0.0, 100.0), rad(0.2, 4.0);
  for (int n : {2, 3, 17, 500, 3000}) {
    Spheres s;
    for (int i = 0; i < n; ++i) s.c.emplace_back(pos(rng), pos(rng), pos(rng)), s.r.push_back(rad(rng));
    expect_same_tree(s, true);
  }
}

TEST(SphereGapMst, ClusteredMatchesPrimAndKruskal) {
  std::mt19937 rng(12);
  std::uniform_real_distribution<double> pos(0.0, 200.0), rad(0.5, 6.0);
  std::normal_distribution<double> jitter(0.0, 2.0);
  Spheres s;
  for (int k = 0; k < 30; ++k) {
    const Vec3 centre(pos(rng), pos(rng), pos(rng));
    for (int i = 0; i < 100; ++i)
      s.c.push_back(centre + Vec3(jitter(rng), jitter(rng), jitter(rng))), s.r.push_back(rad(rng));
  }
  expect_same_tree(s, true);
}

TEST(SphereGapMst, EqualRadiiAndLatticeTies) {
  // equal radii on a lattice: thousands of exactly equal gaps, so the tie order decides the tree
  Spheres lattice;
  for (int i = 0; i < 14; ++i)
    for (int j = 0; j < 14; ++j)
      for (int k = 0; k < 14; ++k) lattice.c.emplace_back(0.5 * i, 0.5 * j, 0.5 * k), lattice.r.push_back(1.0);
  expect_same_tree(lattice, true);
  // every lattice tree edge joins nearest neighbours (gap 0.5 - 2)
  for (const GapEdge& e : sphere_gap_mst(lattice.c, lattice.r)) EXPECT_EQ(e.gap_mm, 0.5 - 1.0 - 1.0);

  // equal radii, random integer positions (repeated distances and even repeated points)
  std::mt19937 rng(13);
  std::uniform_int_distribution<int> cell(0, 12);
  Spheres ties;
  for (int i = 0; i < 2000; ++i) ties.c.emplace_back(cell(rng), cell(rng), cell(rng)), ties.r.push_back(0.75);
  expect_same_tree(ties, true);
}

TEST(SphereGapMst, SmallCases) {
  EXPECT_TRUE(sphere_gap_mst({}, {}).empty());
  EXPECT_TRUE(sphere_gap_mst({Vec3(1, 2, 3)}, {1.0}).empty());
  const auto two = sphere_gap_mst({Vec3(0, 0, 0), Vec3(3, 4, 0)}, {1.0, 0.5});
  ASSERT_EQ(two.size(), 1u);
  EXPECT_EQ(two[0].a, 0);
  EXPECT_EQ(two[0].b, 1);
  EXPECT_DOUBLE_EQ(two[0].gap_mm, 3.5);
}

// ---- thick skeletons ----------------------------------------------------------------------------

struct Tube {
  std::vector<Vec3> axis;  // polyline, mm
  double radius_mm;
};

double segment_distance(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
  return (p - (a + t * ab)).norm();
}

// points of a 0.5 mm lattice within 0.7 mm of the tubes' axes; radius = that of the nearest tube,
// plus seeded noise
Spheres thick_skeleton(const std::vector<Tube>& tubes, unsigned seed, double noise_mm = 0.05) {
  const double h = 0.5, reach = 0.7;
  std::map<std::tuple<int, int, int>, std::pair<double, double>> cells;  // distance, radius
  for (const Tube& t : tubes) {
    for (size_t s = 0; s + 1 < t.axis.size(); ++s) {
      const Vec3 a = t.axis[s], b = t.axis[s + 1];
      const Vec3 lo = a.cwiseMin(b).array() - reach, hi = a.cwiseMax(b).array() + reach;
      for (int i = static_cast<int>(std::floor(lo.x() / h)); i <= static_cast<int>(std::ceil(hi.x() / h)); ++i)
        for (int j = static_cast<int>(std::floor(lo.y() / h)); j <= static_cast<int>(std::ceil(hi.y() / h)); ++j)
          for (int k = static_cast<int>(std::floor(lo.z() / h)); k <= static_cast<int>(std::ceil(hi.z() / h)); ++k) {
            const double d = segment_distance(Vec3(i * h, j * h, k * h), a, b);
            if (d > reach) continue;
            auto it = cells.find({i, j, k});
            if (it == cells.end() || d < it->second.first) cells[{i, j, k}] = {d, t.radius_mm};
          }
    }
  }
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> jitter(-noise_mm, noise_mm);
  Spheres s;
  for (const auto& [key, v] : cells) {
    s.c.emplace_back(std::get<0>(key) * h, std::get<1>(key) * h, std::get<2>(key) * h);
    s.r.push_back(v.second + jitter(rng));
  }
  return s;
}

std::vector<Vec3> line(const Vec3& a, const Vec3& b) { return {a, b}; }

struct Topology {
  size_t branches = 0, bifurcations = 0, ends = 0, parts = 0, nodes = 0, edges = 0;
};

Topology topology_of(const CentrelineGraph& g, const CentrelineGraphStats& st) {
  Topology t;
  const std::vector<int> deg = node_degrees(g);
  for (int d : deg) t.bifurcations += d >= 3, t.ends += d == 1;
  t.branches = centreline_from_graph(g).branches.size();
  t.parts = st.parts;
  t.nodes = g.nodes.size();
  t.edges = g.edges.size();
  return t;
}

Topology run(const Spheres& s, const CentrelineGraphOptions& o = {}, CentrelineGraph* graph = nullptr) {
  CentrelineGraphStats st;
  CentrelineGraph g = build_centreline_graph(s.c, s.r, o, &st);
  EXPECT_EQ(st.input_points, s.c.size());
  if (graph) *graph = g;
  return topology_of(g, st);
}

TEST(SphereGapMst, ThickSkeletonMatchesPrim) {
  // lattice points (many equal distances) with radii that differ by little: a Y of tubes
  const Spheres s = thick_skeleton({{line({0, 0, 0}, {0, 0, 40}), 6.0},
                                    {line({0, 0, 40}, {20, 0, 70}), 4.0},
                                    {line({0, 0, 40}, {-20, 0, 70}), 4.0}},
                                   9, 0.01);
  ASSERT_GT(s.c.size(), 1000u);
  expect_same_tree(s, true);
}

TEST(CentrelineGraph, StraightTubeIsOneBranch) {
  const Spheres s = thick_skeleton({{line({0, 0, 0}, {0, 0, 60}), 4.0}}, 1);
  CentrelineGraph g;
  const Topology t = run(s, {}, &g);
  EXPECT_EQ(t.branches, 1u);
  EXPECT_EQ(t.bifurcations, 0u);
  EXPECT_EQ(t.ends, 2u);
  EXPECT_EQ(t.parts, 1u);
  EXPECT_EQ(t.edges, t.nodes - 1);
  // the chain runs near the axis over nearly the whole tube
  double zmin = 1e9, zmax = -1e9;
  for (const auto& nd : g.nodes) {
    EXPECT_LE(std::hypot(nd.position_mm.x(), nd.position_mm.y()), 0.75);
    zmin = std::min(zmin, nd.position_mm.z()), zmax = std::max(zmax, nd.position_mm.z());
  }
  EXPECT_LT(zmin, 3.0);
  EXPECT_GT(zmax, 57.0);
}

TEST(CentrelineGraph, YHasThreeBranchesAndOneBifurcation) {
  const Spheres s = thick_skeleton({{line({0, 0, 0}, {0, 0, 60}), 8.0},
                                    {line({0, 0, 60}, {30, 0, 100}), 5.0},
                                    {line({0, 0, 60}, {-30, 0, 100}), 5.0}},
                                   2);
  const Topology t = run(s);
  EXPECT_EQ(t.branches, 3u);
  EXPECT_EQ(t.bifurcations, 1u);
  EXPECT_EQ(t.ends, 3u);
  EXPECT_EQ(t.parts, 1u);
}

TEST(CentrelineGraph, CloseSideBranchesKeepTwoJunctions) {
  // like the phantom's renal arteries: radius 3 side branches on opposite sides, 4 mm apart, of a
  // radius 9 tube; the bifurcations must not be merged into one
  const Spheres s = thick_skeleton({{line({0, 0, 0}, {0, 0, 100}), 9.0},
                                    {line({0, 0, 48}, {40, 0, 48}), 3.0},
                                    {line({0, 0, 52}, {-40, 0, 52}), 3.0}},
                                   3);
  CentrelineGraphStats st;
  const CentrelineGraph g = build_centreline_graph(s.c, s.r, {}, &st);
  const Topology t = topology_of(g, st);
  EXPECT_EQ(t.bifurcations, 2u);
  EXPECT_EQ(t.branches, 5u);
  EXPECT_EQ(t.ends, 4u);
  EXPECT_GT(st.merged_points, 0u);
  // the side branches keep most of their length (their ends near x = +-40)
  double xmin = 0.0, xmax = 0.0;
  for (const auto& nd : g.nodes) xmin = std::min(xmin, nd.position_mm.x()), xmax = std::max(xmax, nd.position_mm.x());
  EXPECT_GT(xmax, 37.0);
  EXPECT_LT(xmin, -37.0);
}

TEST(CentrelineGraph, TopologyHoldsOverNoiseSeeds) {
  // the lattice's many equal distances make the tree's hairs depend on the radius noise; the
  // topology must not
  for (unsigned seed = 100; seed < 120; ++seed) {
    const Topology tube = run(thick_skeleton({{line({0, 0, 0}, {0, 0, 60}), 4.0}}, seed));
    EXPECT_EQ(tube.branches, 1u) << "seed " << seed;
    EXPECT_EQ(tube.bifurcations, 0u) << "seed " << seed;
    const Topology side = run(thick_skeleton({{line({0, 0, 0}, {0, 0, 100}), 9.0},
                                              {line({0, 0, 48}, {40, 0, 48}), 3.0},
                                              {line({0, 0, 52}, {-40, 0, 52}), 3.0}},
                                             seed));
    EXPECT_EQ(side.branches, 5u) << "seed " << seed;
    EXPECT_EQ(side.bifurcations, 2u) << "seed " << seed;
    const Topology y = run(thick_skeleton({{line({0, 0, 0}, {0, 0, 60}), 8.0},
                                           {line({0, 0, 60}, {30, 0, 100}), 5.0},
                                           {line({0, 0, 60}, {-30, 0, 100}), 5.0}},
                                          seed));
    EXPECT_EQ(y.branches, 3u) << "seed " << seed;
    EXPECT_EQ(y.bifurcations, 1u) << "seed " << seed;
  }
}

TEST(CentrelineGraph, HairsArePruned) {
  Spheres s = thick_skeleton({{line({0, 0, 0}, {0, 0, 60}), 4.0}}, 4);
  // short chains of 3..6 points from the axis towards the wall, radius shrinking towards it
  const Vec3 dirs[] = {{1, 0, 0}, {0, 1, 0}, {-1, 0, 0}, {0, -1, 0}, {1, 0, 0}, {0, 1, 0}, {-1, 0, 0}, {0, -1, 0}};
  for (int h = 0; h < 8; ++h) {
    const int len = 3 + h % 4;
    for (int k = 0; k < len; ++k) {
      const double off = 1.0 + 0.5 * k;
      s.c.push_back(Vec3(0, 0, 6.0 + 6.0 * h) + off * dirs[h]);
      s.r.push_back(4.0 - off);
    }
  }
  CentrelineGraphStats st;
  const CentrelineGraph g = build_centreline_graph(s.c, s.r, {}, &st);
  const Topology t = topology_of(g, st);
  EXPECT_EQ(t.branches, 1u);
  EXPECT_EQ(t.bifurcations, 0u);
  EXPECT_GE(st.pruned_points, 36u);  // all the hair points at least
  for (const auto& nd : g.nodes) EXPECT_LE(std::hypot(nd.position_mm.x(), nd.position_mm.y()), 0.75);
}

TEST(CentrelineGraph, SeparateTubesAndForceConnected) {
  const Spheres s =
      thick_skeleton({{line({0, 0, 0}, {0, 0, 40}), 3.0}, {line({30, 0, 0}, {30, 0, 40}), 3.0}}, 5);
  const Topology apart = run(s);
  EXPECT_EQ(apart.parts, 2u);
  EXPECT_EQ(apart.branches, 2u);
  EXPECT_EQ(apart.edges, apart.nodes - 2);
  CentrelineGraphOptions o;
  o.force_connected = true;
  CentrelineGraphStats st;
  const CentrelineGraph g = build_centreline_graph(s.c, s.r, o, &st);
  EXPECT_EQ(st.parts, 1u);
  EXPECT_EQ(st.tree_edges_kept, s.c.size() - 1);
  EXPECT_EQ(g.edges.size(), g.nodes.size() - 1);
}

TEST(CentrelineGraph, RingClosesOneLoopOnlyWhenAllowed) {
  std::vector<Vec3> ring;
  for (int k = 0; k <= 72; ++k) {
    const double a = 2.0 * M_PI * k / 72.0;
    ring.emplace_back(20.0 * std::cos(a), 20.0 * std::sin(a), 0.0);
  }
  const Spheres s = thick_skeleton({{ring, 3.0}, {line({20, 0, 0}, {50, 0, 0}), 3.0}}, 6);
  CentrelineGraphStats st;
  const CentrelineGraph tree = build_centreline_graph(s.c, s.r, {}, &st);
  EXPECT_EQ(st.parts, 1u);
  EXPECT_EQ(st.loops_closed, 0u);
  EXPECT_EQ(tree.edges.size() + st.parts, tree.nodes.size());

  CentrelineGraphOptions o;
  o.allow_loops = true;
  const CentrelineGraph loop = build_centreline_graph(s.c, s.r, o, &st);
  EXPECT_EQ(st.parts, 1u);
  EXPECT_EQ(st.loops_closed, 1u);
  EXPECT_EQ(static_cast<long>(loop.edges.size()) - static_cast<long>(loop.nodes.size()) + static_cast<long>(st.parts), 1);
  // one end left (the stem's); the ring has no end
  const std::vector<int> deg = node_degrees(loop);
  EXPECT_EQ(std::count(deg.begin(), deg.end(), 1), 1);
}

// ---- merging ------------------------------------------------------------------------------------

// b at the origin (radius 2) with three arms of spheres 3 mm apart, plus q close to b
Spheres star_with(const Vec3& q, double rq) {
  Spheres s;
  s.c.emplace_back(0, 0, 0), s.r.push_back(2.0);
  for (int arm = 0; arm < 3; ++arm) {
    const double a = 2.0 * M_PI * arm / 3.0;
    for (int k = 1; k <= 10; ++k) s.c.push_back(3.0 * k * Vec3(std::cos(a), std::sin(a), 0)), s.r.push_back(2.0);
  }
  s.c.push_back(q), s.r.push_back(rq);
  return s;
}

const Centreline::Node* node_near(const CentrelineGraph& g, const Vec3& p, double tol) {
  for (const auto& nd : g.nodes)
    if ((nd.position_mm - p).norm() < tol) return &nd;
  return nullptr;
}

TEST(CentrelineGraph, MergeRadiusFormulas) {
  const Spheres s = star_with(Vec3(0, 0, 1), 1.5);  // d / (r1 + r2) = 1 / 3.5 < 0.5; arms 3 / 4
  CentrelineGraphOptions o;
  o.prune_mm = 0.0, o.prune_ratio = 0.0;  // keep q
  CentrelineGraphStats st;
  const Vec3 mean = (2.0 * Vec3(0, 0, 0) + 1.5 * Vec3(0, 0, 1)) / 3.5;

  const CentrelineGraph enclosing = build_centreline_graph(s.c, s.r, o, &st);
  EXPECT_EQ(st.merged_points, 1u);
  EXPECT_EQ(enclosing.nodes.size(), s.c.size() - 1);
  const Centreline::Node* b = node_near(enclosing, mean, 1e-9);
  ASSERT_NE(b, nullptr);
  EXPECT_DOUBLE_EQ(b->radius_mm, std::max({2.0, 1.5, (1.0 + 2.0 + 1.5) / 2.0}));

  o.merge_radius = MergeRadius::Thesis;
  const CentrelineGraph thesis = build_centreline_graph(s.c, s.r, o, &st);
  b = node_near(thesis, mean, 1e-9);
  ASSERT_NE(b, nullptr);
  EXPECT_DOUBLE_EQ(b->radius_mm, 2.0 + 1.5 + 1.0);

  // a sphere inside b's leaves the radius alone
  const Spheres inner = star_with(Vec3(0, 0, 0.5), 0.5);
  o.merge_radius = MergeRadius::Enclosing;
  const CentrelineGraph in = build_centreline_graph(inner.c, inner.r, o, &st);
  b = node_near(in, (2.0 * Vec3(0, 0, 0) + 0.5 * Vec3(0, 0, 0.5)) / 2.5, 1e-9);
  ASSERT_NE(b, nullptr);
  EXPECT_DOUBLE_EQ(b->radius_mm, 2.0);

  // merge ratio 0 merges nothing: every point survives, b unchanged
  o.merge_ratio = 0.0;
  const CentrelineGraph none = build_centreline_graph(s.c, s.r, o, &st);
  EXPECT_EQ(st.merged_points, 0u);
  EXPECT_EQ(none.nodes.size(), s.c.size());
  b = node_near(none, Vec3(0, 0, 0), 1e-12);
  ASSERT_NE(b, nullptr);
  EXPECT_EQ(b->radius_mm, 2.0);
  EXPECT_EQ(none.edges.size(), s.c.size() - 1);
}

TEST(CentrelineGraph, PruningDisabledKeepsEveryPoint) {
  const Spheres s = thick_skeleton({{line({0, 0, 0}, {0, 0, 20}), 3.0}}, 7);
  CentrelineGraphOptions o;
  o.prune_mm = 0.0, o.prune_ratio = 0.0, o.merge_ratio = 0.0;
  CentrelineGraphStats st;
  const CentrelineGraph g = build_centreline_graph(s.c, s.r, o, &st);
  EXPECT_EQ(g.nodes.size(), s.c.size());
  EXPECT_EQ(st.pruned_points, 0u);
  EXPECT_EQ(g.edges.size(), s.c.size() - 1);
}

TEST(CentrelineGraph, SmallPartsDropped) {
  Spheres s = thick_skeleton({{line({0, 0, 0}, {0, 0, 40}), 3.0}}, 8);
  // a speck far away: two overlapping spheres 1 mm apart, and a lone sphere
  s.c.emplace_back(100, 0, 0), s.r.push_back(1.0);
  s.c.emplace_back(101, 0, 0), s.r.push_back(1.0);
  s.c.emplace_back(0, 100, 0), s.r.push_back(1.0);
  CentrelineGraphStats st;
  build_centreline_graph(s.c, s.r, {}, &st);
  EXPECT_EQ(st.dropped_parts, 2u);
  EXPECT_EQ(st.parts, 1u);
  CentrelineGraphOptions o;
  o.drop_small_parts = false;
  build_centreline_graph(s.c, s.r, o, &st);
  EXPECT_EQ(st.parts, 3u);
}

// ---- failure paths ------------------------------------------------------------------------------

using vasculab::test::expect_input_error;

TEST(CentrelineGraph, BadInput) {
  const std::vector<Vec3> two = {Vec3(0, 0, 0), Vec3(1, 0, 0)};
  expect_input_error([&] { build_centreline_graph(two, {1.0}); }, "points", "2 centres but 1 radii");
  expect_input_error([&] { sphere_gap_mst(two, {1.0}); }, "points", "one radius per point");
  expect_input_error([&] { sphere_gap_mst_quadratic(two, {1.0, 2.0, 3.0}); }, "points", "2 centres but 3 radii");
  expect_input_error([&] { build_centreline_graph(two, {1.0, 0.0}); }, "points", "finite and > 0");
  expect_input_error([&] { build_centreline_graph(two, {-1.0, 1.0}); }, "points", "at point 0");
  expect_input_error([&] { sphere_gap_mst(two, {1.0, std::nan("")}); }, "points", "finite and > 0");
  expect_input_error([&] { build_centreline_graph({Vec3(0, 0, 0), Vec3(NAN, 0, 0)}, {1.0, 1.0}); }, "points",
                     "non-finite coordinate");
  expect_input_error([&] { build_centreline_graph({Vec3(0, 0, 0)}, {1.0}); }, "points", "at least 2");
  expect_input_error([&] { build_centreline_graph({}, {}); }, "points", "at least 2");

  const std::vector<double> r = {1.0, 1.0};
  struct Bad {
    const char* subject;
    void (*set)(CentrelineGraphOptions&, double);
  };
  const Bad bad[] = {
      {"--merge-ratio", [](CentrelineGraphOptions& o, double v) { o.merge_ratio = v; }},
      {"--prune-mm", [](CentrelineGraphOptions& o, double v) { o.prune_mm = v; }},
      {"--prune-ratio", [](CentrelineGraphOptions& o, double v) { o.prune_ratio = v; }},
      {"--loop-factor", [](CentrelineGraphOptions& o, double v) { o.loop_factor = v; }},
  };
  for (const Bad& b : bad) {
    for (double v : {-0.5, std::nan(""), std::numeric_limits<double>::infinity()}) {
      CentrelineGraphOptions o;
      b.set(o, v);
      expect_input_error([&] { build_centreline_graph(two, r, o); }, b.subject, ">= 0");
    }
  }
}

}  // namespace
