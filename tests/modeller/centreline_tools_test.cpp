// Summaries, joining, seeds and resampling (centreline_tools.cpp).
#include "vasculab/modeller/centreline_tools.h"

#include <gtest/gtest.h>

#include "expect_input_error.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "vasculab/common/error.h"
#include "vasculab/modeller/centreline_graph.h"

using namespace vasculab;

namespace {

// a straight chain along z from z0 to z1 (inclusive) every `step` mm, radius r
Centreline chain(double z0, double z1, double step, double r, double x = 0) {
  CentrelineGraph g;
  const int n = static_cast<int>(std::lround(std::abs(z1 - z0) / step)) + 1;
  for (int i = 0; i < n; ++i) g.nodes.push_back({Vec3(x, 0, z0 + (z1 - z0) * i / (n - 1)), r});
  for (int i = 1; i < n; ++i) g.edges.push_back({i - 1, i});
  return centreline_from_graph(g);
}

// a Y: trunk along z from 0 down to -20 (radius 5), arms to (+-10, 0, -30) (radius 3)
CentrelineGraph y_graph(int arm_points = 11) {
  CentrelineGraph g;
  for (int i = 0; i <= 20; ++i) g.nodes.push_back({Vec3(0, 0, -i), 5});
  for (int side : {1, -1}) {
    int32_t prev = 20;
    for (int k = 1; k < arm_points; ++k) {
      const double t = static_cast<double>(k) / (arm_points - 1);
      g.nodes.push_back({Vec3(side * 10 * t, 0, -20 - 10 * t), 3});
      const int32_t cur = static_cast<int32_t>(g.nodes.size() - 1);
      g.edges.push_back({prev, cur});
      prev = cur;
    }
  }
  for (int i = 1; i <= 20; ++i) g.edges.push_back({i - 1, i});
  return g;
}


}  // namespace

TEST(CentrelineTools, SummaryOfAY) {
  const Centreline c = centreline_from_graph(y_graph());
  const CentrelineSummary s = summarize_centreline(c);
  EXPECT_EQ(s.branches, 3u);
  EXPECT_EQ(s.bifurcations, 1u);
  EXPECT_EQ(s.endpoints, 3u);
  EXPECT_EQ(s.loops, 0u);
  EXPECT_EQ(s.parts, 1u);
  EXPECT_EQ(s.nodes, 41u);
  const double arm = std::sqrt(200.0);
  EXPECT_NEAR(s.total_length_mm, 20 + 2 * arm, 1e-9);
  ASSERT_EQ(s.per_branch.size(), 3u);
  EXPECT_NEAR(s.per_branch[0].length_mm, 20, 1e-12);
  EXPECT_NEAR(s.per_branch[1].length_mm, arm, 1e-9);
  EXPECT_EQ(s.per_branch[1].parent, 0);
  EXPECT_EQ(s.per_branch[1].points, 11u);
  // the arm's first point is the junction (radius 5), then ten of radius 3
  EXPECT_DOUBLE_EQ(s.per_branch[1].radius_min_mm, 3);
  EXPECT_DOUBLE_EQ(s.per_branch[1].radius_max_mm, 5);
  EXPECT_NEAR(s.per_branch[1].radius_mean_mm, (5 + 10 * 3) / 11.0, 1e-12);

  const std::string text = format_summary_text(s);
  EXPECT_NE(text.find("branches: 3"), std::string::npos);
  EXPECT_NE(text.find("bifurcations: 1"), std::string::npos);
  EXPECT_NE(text.find("total length: 48.284 mm"), std::string::npos) << text;
  const auto j = nlohmann::json::parse(format_summary_json(s));
  EXPECT_EQ(j["branches"], 3);
  EXPECT_EQ(j["per_branch"].size(), 3u);
  EXPECT_DOUBLE_EQ(j["per_branch"][0]["length_mm"].get<double>(), s.per_branch[0].length_mm);
  EXPECT_DOUBLE_EQ(j["total_length_mm"].get<double>(), s.total_length_mm);
}

TEST(CentrelineTools, SummaryCountsLoopsAndParts) {
  CentrelineGraph g;
  // a square loop and a separate segment
  for (const Vec3& p : {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(1, 1, 0), Vec3(0, 1, 0), Vec3(5, 5, 5), Vec3(6, 5, 5)})
    g.nodes.push_back({p, 1});
  g.edges = {{0, 1}, {1, 2}, {2, 3}, {3, 0}, {4, 5}};
  const CentrelineSummary s = summarize_centreline(centreline_from_graph(g));
  EXPECT_EQ(s.loops, 1u);
  EXPECT_EQ(s.parts, 2u);
  EXPECT_EQ(s.endpoints, 2u);
  EXPECT_EQ(s.bifurcations, 0u);
  EXPECT_DOUBLE_EQ(s.total_length_mm, 5.0);
}

TEST(CentrelineTools, OneBranchProfile) {
  const Centreline c = chain(0, 10, 2.5, 2);
  const std::string text = format_branch_text(c, 0);
  EXPECT_NE(text.find("5 points, length 10.000 mm"), std::string::npos) << text;
  const auto j = nlohmann::json::parse(format_branch_json(c, 0));
  ASSERT_EQ(j["points"].size(), 5u);
  EXPECT_DOUBLE_EQ(j["points"][2]["arc_length_mm"].get<double>(), 5.0);
  EXPECT_DOUBLE_EQ(j["points"][4]["position_mm"][2].get<double>(), 10.0);
  EXPECT_DOUBLE_EQ(j["length_mm"].get<double>(), 10.0);
  std::string d;
  EXPECT_EQ(test::input_error_subject([&] { format_branch_text(c, 1); }, &d), "--branch");
  EXPECT_NE(d.find("(0..0)"), std::string::npos) << d;
  EXPECT_EQ(test::input_error_subject([&] { format_branch_json(c, -1); }), "--branch");
}

TEST(CentrelineTools, StraightLineSplitInTwoJoinsBackIntoOneBranch) {
  // z 0..9 and 10..20, 1 mm apart across the cut: one branch of the full length
  const Centreline a = chain(0, 9, 1, 2), b = chain(10, 20, 1, 2);
  const Centreline j = join_centrelines({a, b});
  ASSERT_EQ(j.branches.size(), 1u);
  EXPECT_NEAR(j.branch_length_mm(0), 20.0, 1e-12);
  EXPECT_EQ(j.nodes.size(), 21u);
  // rooted at the node nearest a given point
  const Vec3 root(0, 0, 20.2);
  const Centreline r = join_centrelines({b, a}, 0.0, &root);
  ASSERT_EQ(r.branches.size(), 1u);
  EXPECT_EQ(r.nodes[r.branches[0].nodes.front()].position_mm, Vec3(0, 0, 20));
  EXPECT_EQ(r.nodes[r.branches[0].nodes.back()].position_mm, Vec3(0, 0, 0));
}

TEST(CentrelineTools, CoincidentEndsAreWelded) {
  const Centreline a = chain(0, 10, 1, 2), b = chain(10, 20, 1, 2);
  const Centreline j = join_centrelines({a, b});
  ASSERT_EQ(j.branches.size(), 1u);
  EXPECT_EQ(j.nodes.size(), 21u);  // the shared end is one node
  EXPECT_NEAR(j.branch_length_mm(0), 20.0, 1e-12);
}

TEST(CentrelineTools, YSplitBelowTheJunction) {
  // cut the Y's arms between their 5th and 6th points: the top piece holds the trunk and the
  // arm stubs, the bottom piece the two arm ends
  const CentrelineGraph y = y_graph();
  const Centreline whole = centreline_from_graph(y);
  CentrelineGraph top, bottom;
  top.nodes = bottom.nodes = y.nodes;
  for (const auto& e : y.edges) {
    const double za = y.nodes[e[0]].position_mm.z(), zb = y.nodes[e[1]].position_mm.z();
    const double cut = -25.2;
    if (za > cut && zb > cut) top.edges.push_back(e);
    else if (za < cut && zb < cut) bottom.edges.push_back(e);
  }
  const Centreline j = join_centrelines({centreline_from_graph(top), centreline_from_graph(bottom)});
  const CentrelineSummary s = summarize_centreline(j);
  EXPECT_EQ(s.branches, 3u);
  EXPECT_EQ(s.bifurcations, 1u);
  EXPECT_EQ(s.parts, 1u);
  EXPECT_NEAR(s.total_length_mm, summarize_centreline(whole).total_length_mm, 1e-9);
  ASSERT_EQ(j.branches.size(), whole.branches.size());
  for (size_t b = 0; b < j.branches.size(); ++b) EXPECT_NEAR(j.branch_length_mm(b), whole.branch_length_mm(b), 1e-9);
}

TEST(CentrelineTools, EndsTooFarApartStaySeparate) {
  // a 5 mm gap with radius 2: the default tolerance (2 + 2 mm, the spheres overlap) keeps two
  // parts; 6 mm joins them, the link cut into 1 mm edges like the pieces' (4 nodes inserted)
  const Centreline a = chain(0, 10, 1, 2), b = chain(15, 25, 1, 2);
  EXPECT_EQ(summarize_centreline(join_centrelines({a, b})).parts, 2u);
  EXPECT_EQ(summarize_centreline(join_centrelines({a, b}, 4.9)).parts, 2u);
  const Centreline j = join_centrelines({a, b}, 6.0);
  EXPECT_EQ(summarize_centreline(j).parts, 1u);
  ASSERT_EQ(j.branches.size(), 1u);
  EXPECT_NEAR(j.branch_length_mm(0), 25.0, 1e-12);
  EXPECT_EQ(j.nodes.size(), 26u);
  for (const auto& e : j.edges) EXPECT_NEAR((j.nodes[e[0]].position_mm - j.nodes[e[1]].position_mm).norm(), 1.0, 1e-12);
  // a 3.5 mm gap is within the default 4 mm
  EXPECT_EQ(summarize_centreline(join_centrelines({a, chain(13.5, 20, 0.5, 2)})).parts, 1u);
  // side by side, not facing each other: ends of the same piece are never linked to each other
  const Centreline c = chain(0, 10, 1, 2, 100);
  EXPECT_EQ(summarize_centreline(join_centrelines({a, c})).parts, 2u);
}

TEST(CentrelineTools, MutualNearestEndsFirst) {
  // a ends at (0,0,10); b starts at (0,0,11) on the same axis; c starts at (0.5,0,10.2) and leaves
  // sideways. a's nearest end is c's start and c's is a's (0.54 mm), so a-c is linked first; b's
  // start (its nearest end, c's start, prefers a) is then linked to the nearest node of another
  // piece: c's start again (0.94 mm, nearer than a's end at 1 mm), which becomes a junction
  const Centreline a = chain(0, 10, 1, 3);
  const Centreline b = chain(11, 20, 1, 3);
  CentrelineGraph cg;
  for (int k = 0; k <= 5; ++k) cg.nodes.push_back({Vec3(0.5 + k, 0, 10.2 + 0.4 * k), 3});
  for (int k = 1; k <= 5; ++k) cg.edges.push_back({k - 1, k});
  const Centreline c = centreline_from_graph(cg);
  const CentrelineSummary s = summarize_centreline(join_centrelines({a, b, c}));
  EXPECT_EQ(s.parts, 1u);
  EXPECT_EQ(s.bifurcations, 1u);
  EXPECT_EQ(s.loops, 0u);
  EXPECT_NEAR(s.total_length_mm, 10 + std::hypot(0.5, 0.2) + 5 * std::hypot(1, 0.4) + 9 + std::hypot(0.5, 0.8), 1e-9);
  // tolerances: 0.6 mm links a-c only, 0.4 mm nothing
  EXPECT_EQ(summarize_centreline(join_centrelines({a, b, c}, 0.6)).parts, 2u);
  EXPECT_EQ(summarize_centreline(join_centrelines({a, b, c}, 0.4)).parts, 3u);
}

TEST(CentrelineTools, CutThroughAJunction) {
  // the Y cut just above its junction: the top piece is the trunk down to z=-19, the bottom piece
  // one chain arm end - junction - arm end (no end at the cut): the trunk's end links to the
  // junction, the nearest node of the other piece
  const CentrelineGraph y = y_graph();
  CentrelineGraph top, bottom;
  top.nodes = bottom.nodes = y.nodes;
  for (const auto& e : y.edges) {
    const double za = y.nodes[e[0]].position_mm.z(), zb = y.nodes[e[1]].position_mm.z();
    if (za > -19.5 && zb > -19.5) top.edges.push_back(e);
    else if (za < -19.5 && zb < -19.5) bottom.edges.push_back(e);
  }
  const Centreline j = join_centrelines({centreline_from_graph(top), centreline_from_graph(bottom)});
  const CentrelineSummary s = summarize_centreline(j);
  const Centreline whole = centreline_from_graph(y);
  EXPECT_EQ(s.branches, 3u);
  EXPECT_EQ(s.bifurcations, 1u);
  EXPECT_EQ(s.parts, 1u);
  EXPECT_NEAR(s.total_length_mm, summarize_centreline(whole).total_length_mm, 1e-9);
}

TEST(CentrelineTools, HairsAtTheCutCloseNoLoop) {
  // each piece has a vessel end and a hair end at the cut; the two hairs face each other too, but
  // linking them would close a short loop through the vessel link: refused
  auto piece = [](double z0, double z1, double hair_from_z, double hair_end_z) {
    CentrelineGraph g = graph_of(chain(z0, z1, 1, 2));
    int32_t from = -1;
    for (size_t i = 0; i < g.nodes.size(); ++i)
      if (g.nodes[i].position_mm.z() == hair_from_z) from = static_cast<int32_t>(i);
    g.nodes.push_back({Vec3(1.5, 0, hair_end_z), 1});
    g.edges.push_back({from, static_cast<int32_t>(g.nodes.size() - 1)});
    return centreline_from_graph(g);
  };
  const Centreline a = piece(0, 10, 9, 10), b = piece(11, 20, 12, 11);
  const CentrelineSummary s = summarize_centreline(join_centrelines({a, b}));
  EXPECT_EQ(s.parts, 1u);
  EXPECT_EQ(s.loops, 0u);
}

TEST(CentrelineTools, RingCutInTwoKeepsItsLoop) {
  // a ring of radius 20 mm cut by the plane z = 0: the two arcs' ends face each other twice; the
  // second link closes a loop around the whole ring, which is kept
  Centreline top, bottom;
  const int n = 120;
  std::vector<int32_t> ti, bi;
  for (int k = 0; k < n; ++k) {
    const double t = (k + 0.5) * 2 * M_PI / n;
    const Vec3 p(20 * std::cos(t), 0, 20 * std::sin(t));
    (p.z() > 0 ? ti : bi).push_back((p.z() > 0 ? top : bottom).add_node(p, 2));
  }
  top.add_branch("top", ti);
  bottom.add_branch("bottom", bi);
  const CentrelineSummary s = summarize_centreline(join_centrelines({top, bottom}));
  EXPECT_EQ(s.parts, 1u);
  EXPECT_EQ(s.loops, 1u);
  EXPECT_EQ(s.endpoints, 0u);
  EXPECT_NEAR(s.total_length_mm, n * 2 * 20 * std::sin(M_PI / n), 1e-9);
}

TEST(CentrelineTools, JoinErrors) {
  const Centreline a = chain(0, 10, 1, 2);
  std::string d;
  EXPECT_EQ(test::input_error_subject([&] { join_centrelines({a}); }, &d), "inputs");
  EXPECT_NE(d.find("at least two"), std::string::npos);
  EXPECT_EQ(test::input_error_subject([&] { join_centrelines({a, a}, -1.0); }), "--tolerance");
  EXPECT_EQ(test::input_error_subject([&] { join_centrelines({a, a}, NAN); }), "--tolerance");
}

TEST(CentrelineTools, SeedPointsAlongBranches) {
  const Centreline c = chain(0, 20, 1, 2);
  // every 5 mm with no inset: 0 5 10 15 20
  std::vector<Vec3> s = centreline_seed_points(c, 5.0);
  ASSERT_EQ(s.size(), 5u);
  for (size_t i = 0; i < s.size(); ++i) EXPECT_NEAR(s[i].z(), 5.0 * i, 1e-12);
  // inset 2.5: 2.5 7.5 12.5 17.5
  s = centreline_seed_points(c, 5.0, -1, 2.5);
  ASSERT_EQ(s.size(), 4u);
  EXPECT_NEAR(s[0].z(), 2.5, 1e-12);
  EXPECT_NEAR(s[3].z(), 17.5, 1e-12);
  // negative inset: each end's radius (2 mm): 2 7 12 17
  s = centreline_seed_points(c, 5.0, 0, -1.0);
  ASSERT_EQ(s.size(), 4u);
  EXPECT_NEAR(s[0].z(), 2.0, 1e-12);
  EXPECT_NEAR(s[3].z(), 17.0, 1e-12);
  // too short for its inset: the middle
  s = centreline_seed_points(c, 5.0, 0, 15.0);
  ASSERT_EQ(s.size(), 1u);
  EXPECT_NEAR(s[0].z(), 10.0, 1e-12);
  // one branch of a Y
  const Centreline y = centreline_from_graph(y_graph());
  s = centreline_seed_points(y, 100.0, 1);
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(s[0], Vec3(0, 0, -20));
  std::string d;
  EXPECT_EQ(test::input_error_subject([&] { centreline_seed_points(c, 0.0); }), "--spacing");
  EXPECT_EQ(test::input_error_subject([&] { centreline_seed_points(c, 1.0, 3); }, &d), "--branch");
  EXPECT_NE(d.find("1 branches (0..0)"), std::string::npos) << d;
  EXPECT_EQ(test::input_error_subject([&] { centreline_seed_points(c, 1.0, -2); }), "--branch");
  EXPECT_EQ(test::input_error_subject([&] { centreline_seed_points(c, 1.0, -1, INFINITY); }), "--inset");
}

TEST(CentrelineTools, ExteriorMarksBesideTheVessel) {
  // a straight vessel along z, radius 2: four marks per seed place, at 2 + margin from the axis,
  // in the seed's cross-section
  const Centreline c = chain(0, 20, 1, 2);
  std::vector<Vec3> m = centreline_exterior_points(c, 5.0);
  ASSERT_EQ(m.size(), 4u * 5u);
  for (size_t i = 0; i < m.size(); ++i) {
    EXPECT_NEAR(std::hypot(m[i].x(), m[i].y()), 4.0, 1e-12);  // margin: the radius
    EXPECT_NEAR(m[i].z(), 5.0 * (i / 4), 1e-12);
  }
  m = centreline_exterior_points(c, 5.0, 0, 0.0, 1.0);
  EXPECT_NEAR(std::hypot(m[0].x(), m[0].y()), 3.0, 1e-12);
  // beside a second vessel 6 mm away, the marks pointing at it (2 mm from its axis) are dropped
  CentrelineGraph g = graph_of(c);
  const int32_t off = static_cast<int32_t>(g.nodes.size());
  for (const auto& n : c.nodes) g.nodes.push_back({n.position_mm + Vec3(6, 0, 0), 2});
  for (const auto& e : c.edges) g.edges.push_back({e[0] + off, e[1] + off});
  const Centreline two = centreline_from_graph(g);
  m = centreline_exterior_points(two, 5.0);
  EXPECT_EQ(m.size(), 2u * 3u * 5u);
  for (const Vec3& p : m)
    for (const auto& n : two.nodes) EXPECT_GT((p - n.position_mm).norm(), n.radius_mm + 1.0 - 1e-9);
  EXPECT_EQ(test::input_error_subject([&] { centreline_exterior_points(c, 5.0, 0, 0.0, NAN); }), "--exterior-margin");
  EXPECT_EQ(test::input_error_subject([&] { centreline_exterior_points(c, -1.0); }), "--spacing");
}

TEST(CentrelineTools, ResampleBranch) {
  Centreline c;
  c.add_node(Vec3(0, 0, 0), 1);
  c.add_node(Vec3(10, 0, 0), 3);
  c.add_node(Vec3(10, 5, 0), 3);
  std::vector<Vec3> p;
  std::vector<double> r;
  resample_branch(c, {0, 1, 2}, 4.0, p, r);
  // arc 0 4 8 12, then the end at 15
  ASSERT_EQ(p.size(), 5u);
  EXPECT_EQ(p[1], Vec3(4, 0, 0));
  EXPECT_NEAR(r[1], 1.8, 1e-12);
  EXPECT_EQ(p[3], Vec3(10, 2, 0));
  EXPECT_EQ(p[4], Vec3(10, 5, 0));
  EXPECT_DOUBLE_EQ(r[4], 3);
  // an exact multiple does not repeat the end
  resample_branch(c, {0, 1}, 5.0, p, r);
  ASSERT_EQ(p.size(), 3u);
  EXPECT_EQ(p[2], Vec3(10, 0, 0));
  EXPECT_EQ(test::input_error_subject([&] { resample_branch(c, {0, 1}, 0.0, p, r); }), "--spacing");
}
