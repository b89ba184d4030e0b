// Contrast transport (contrast.h) against analytic answers: Murray's flow split on a hand-made Y,
// a front's position against the integral of the mean velocity (a tapered tube and across a
// junction), mass conservation to rounding, the mixing law at the injection cell and where two
// paths merge, downstream-only filling on the phantom's ground-truth centreline (left renal
// injection), no allocation in the step, determinism and refusals by name.
#include "vasculab/simulator/contrast.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "malloc_count.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/phantom.h"

namespace vasculab {
namespace {

constexpr double kPi = 3.14159265358979323846;

// nodes from `from` (an existing node, or -1 to start at a) to b, `count` steps, radius r(t) for t in (0, 1]
template <class Radius>
std::vector<int32_t> add_line(Centreline& cl, int32_t from, const Vec3& a, const Vec3& b, int count, Radius r) {
  std::vector<int32_t> ids;
  if (from >= 0) ids.push_back(from); else ids.push_back(cl.add_node(a, r(0.0)));
  for (int k = 1; k <= count; ++k) {
    const double t = static_cast<double>(k) / count;
    ids.push_back(cl.add_node(a + t * (b - a), r(t)));
  }
  return ids;
}

// a Y: trunk (radius 4) from the root at z = 0 up to a junction at z = 50, child "a" (radius 3)
// and child "b" (radius 2), 40 mm each, 1 mm nodes; the junction node has radius 4
Centreline y_graph() {
  Centreline cl;
  const auto trunk = add_line(cl, -1, Vec3(0, 0, 0), Vec3(0, 0, 50), 50, [](double) { return 4.0; });
  cl.add_branch("trunk", trunk);
  const int32_t j = trunk.back();
  cl.add_branch("a", add_line(cl, j, Vec3(0, 0, 50), Vec3(40 / std::sqrt(2.0), 0, 50 + 40 / std::sqrt(2.0)), 40,
                              [](double) { return 3.0; }), 0);
  cl.add_branch("b", add_line(cl, j, Vec3(0, 0, 50), Vec3(-40 / std::sqrt(2.0), 0, 50 + 40 / std::sqrt(2.0)), 40,
                              [](double) { return 2.0; }), 0);
  return cl;
}

const ContrastBranch& branch(const ContrastModel& m, const std::string& name) {
  for (const auto& b : m.branches)
    if (b.name == name) return b;
  ADD_FAILURE() << "no branch " << name;
  return m.branches.front();
}

// arc position (mm from the branch start) where c first falls below `level`, by linear
// interpolation between cell centres
double front_mm(const ContrastModel& m, const ContrastState& st, const ContrastBranch& b, double level) {
  const double dx = b.cell_length_mm;
  for (int32_t i = 0; i < b.cell_count; ++i) {
    const double c = st.c[static_cast<size_t>(b.first_cell + i)];
    if (c < level) {
      if (i == 0) return 0.0;
      const double c_prev = st.c[static_cast<size_t>(b.first_cell + i - 1)];
      return (i - 0.5 + (c_prev - level) / (c_prev - c)) * dx;
    }
  }
  (void)m;
  return b.length_mm;
}

TEST(Contrast, MurraySplitOnAYIsTheCubeOfTheRadiusRatio) {
  ContrastOptions o;
  o.total_flow_ml_per_s = 10.0;
  const ContrastModel m = make_contrast_model(y_graph(), o);
  ASSERT_EQ(m.branches.size(), 3u);
  EXPECT_EQ(m.root_node, 0);  // the largest end
  const auto &a = branch(m, "a"), &b = branch(m, "b"), &t = branch(m, "trunk");
  EXPECT_NEAR(t.flow_ml_per_s, 10.0, 1e-12);
  EXPECT_NEAR(a.flow_ml_per_s / b.flow_ml_per_s, 27.0 / 8.0, 1e-12);
  EXPECT_NEAR(a.flow_ml_per_s + b.flow_ml_per_s, 10.0, 1e-12);
  EXPECT_NEAR(a.flow_ml_per_s, 10.0 * 27.0 / 35.0, 1e-12);
  // mean velocity Q / (pi r^2) in mm/s
  EXPECT_NEAR(cell_velocity_mm_per_s(m, a.first_cell + 5), 10.0 * 27.0 / 35.0 * 1000.0 / (kPi * 9.0), 1e-9);
  // another exponent
  o.murray_exponent = 2.0;
  const ContrastModel m2 = make_contrast_model(y_graph(), o);
  EXPECT_NEAR(branch(m2, "a").flow_ml_per_s / branch(m2, "b").flow_ml_per_s, 9.0 / 4.0, 1e-12);
}

TEST(Contrast, FlowWeightsScaleABranchsShare) {
  ContrastOptions o;
  o.total_flow_ml_per_s = 10.0;
  o.flow_weights = {{"b", 2.0}};
  const ContrastModel m = make_contrast_model(y_graph(), o);
  EXPECT_NEAR(branch(m, "a").flow_ml_per_s / branch(m, "b").flow_ml_per_s, 27.0 / 16.0, 1e-12);
  EXPECT_NEAR(branch(m, "a").flow_ml_per_s + branch(m, "b").flow_ml_per_s, 10.0, 1e-12);
  o.flow_weights = {{"bb", 2.0}};
  try {
    make_contrast_model(y_graph(), o);
    ADD_FAILURE();
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "--flow-weight");
    EXPECT_NE(std::string(e.what()).find("did you mean 'b'"), std::string::npos) << e.what();
  }
  o.flow_weights = {{"b", 0.0}};
  EXPECT_THROW(make_contrast_model(y_graph(), o), InputError);
}

TEST(Contrast, APartNotConnectedToTheRootCarriesNoFlowButKeepsInjectedMass) {
  Centreline cl = y_graph();
  cl.add_branch("island", add_line(cl, -1, Vec3(100, 0, 0), Vec3(100, 0, 30), 30, [](double) { return 1.0; }));
  ContrastOptions o;
  o.total_flow_ml_per_s = 10.0;
  const ContrastModel m = make_contrast_model(cl, o);
  const auto& island = branch(m, "island");
  EXPECT_EQ(island.flow_ml_per_s, 0.0);
  EXPECT_NEAR(branch(m, "trunk").flow_ml_per_s, 10.0, 1e-12);
  // an injection there pushes its own flow through the island and out of its end
  ContrastState st = make_contrast_state(m);
  ContrastInputs in{true, Vec3(100, 0, 10), 0.5, 1.0};
  for (int frame = 0; frame < 150; ++frame) {
    step_contrast(m, in, st, 1.0 / 30.0);
    ASSERT_NEAR(st.injected_ml, contrast_in_branches_ml(m, st) + st.washed_out_ml, 1e-12);
  }
  EXPECT_NEAR(st.injected_ml, 1.0, 1e-12);
  EXPECT_GT(st.washed_out_ml, 0.5);
  for (const auto& b : m.branches) {
    if (b.name == "island") continue;
    for (int32_t c = b.first_cell; c < b.first_cell + b.cell_count; ++c) EXPECT_EQ(st.c[static_cast<size_t>(c)], 0.0);
  }
}

TEST(Contrast, BranchesAreOrientedDownstreamFromTheRootWhateverTheirStoredOrder) {
  // the Y with every branch stored backwards
  Centreline cl = y_graph();
  for (auto& b : cl.branches) std::reverse(b.nodes.begin(), b.nodes.end());
  const ContrastModel m = make_contrast_model(cl);
  const auto& t = branch(m, "trunk");
  EXPECT_EQ(t.nodes.front(), 0);
  EXPECT_EQ(m.junctions[static_cast<size_t>(t.from_junction)].node, 0);
  EXPECT_EQ(branch(m, "a").from_junction, t.to_junction);
  EXPECT_EQ(branch(m, "b").from_junction, t.to_junction);
  // a root point near child a's end: the flow now enters there and leaves through b and the trunk
  ContrastOptions o;
  o.root_mm = Vec3(29, 0, 79);
  const ContrastModel m2 = make_contrast_model(y_graph(), o);
  const auto& a2 = branch(m2, "a");
  EXPECT_EQ(m2.junctions[static_cast<size_t>(a2.from_junction)].node, m2.root_node);
  EXPECT_NEAR(a2.flow_ml_per_s, o.total_flow_ml_per_s, 1e-12);
  EXPECT_NEAR(branch(m2, "trunk").flow_ml_per_s / branch(m2, "b").flow_ml_per_s, 64.0 / 8.0, 1e-12);
}

TEST(Contrast, FrontInATaperedTubeIsWhereTheSweptVolumeEqualsFlowTimesTime) {
  // radius 5 -> 3 mm over 100 mm; Q = 10 ml/s plus a 2 ml/s injection at the inlet
  Centreline cl;
  cl.add_branch("tube", add_line(cl, -1, Vec3(0, 0, 0), Vec3(100, 0, 0), 100, [](double t) { return 5.0 - 2.0 * t; }));
  ContrastOptions o;
  o.total_flow_ml_per_s = 10.0;
  const ContrastModel m = make_contrast_model(cl, o);
  ContrastState st = make_contrast_state(m);
  ContrastInputs in;
  in.injecting = true;
  in.tip_mm = Vec3(0, 0, 0);
  in.rate_ml_per_s = 2.0;
  in.volume_ml = 100.0;
  const double F = 12000.0;  // mm^3/s downstream of the tip
  const double plateau = 2.0 / 12.0;
  const auto& b = m.branches[0];
  for (int frame = 1; frame <= 12; ++frame) {
    step_contrast(m, in, st, 1.0 / 30.0);
    if (frame % 3) continue;
    // pi * integral_0^s (5 - 0.02 x)^2 dx = pi (125 - (5 - 0.02 s)^3) / 0.06 = F t
    const double t = st.time_s;
    const double s_exact = (5.0 - std::cbrt(125.0 - 0.06 * F * t / kPi)) / 0.02;
    EXPECT_NEAR(front_mm(m, st, b, 0.5 * plateau), s_exact, 2.0) << "t " << t;
  }
  // the injection cell holds the flow-weighted mix q / (Q + q) once steady
  for (int frame = 0; frame < 30; ++frame) step_contrast(m, in, st, 1.0 / 30.0);
  EXPECT_NEAR(st.c[0], plateau, 1e-9);
  EXPECT_NEAR(st.c[static_cast<size_t>(b.cell_count - 1)], plateau, 1e-9);
}

TEST(Contrast, FrontCrossesTheJunctionAtTheChildsVelocity) {
  ContrastOptions o;
  o.total_flow_ml_per_s = 10.0;
  const ContrastModel m = make_contrast_model(y_graph(), o);
  ContrastState st = make_contrast_state(m);
  ContrastInputs in{true, Vec3(0, 0, 0), 2.0, 100.0};
  const auto &t = branch(m, "trunk"), &a = branch(m, "a");
  const double F = 12000.0;
  const double fa = 27.0 / 35.0;  // a's share of the junction's outflow, injection included
  const double v_trunk = kPi * 16.0 * 50.0;
  const double plateau = 2.0 / 12.0;
  int checked = 0;
  for (int frame = 1; frame <= 40; ++frame) {
    step_contrast(m, in, st, 0.01);
    const double time = st.time_s;
    const double into_a = (time - v_trunk / F) * fa * F / (kPi * 9.0);  // mm past the junction
    if (into_a < 5.0 || into_a > 35.0) continue;
    EXPECT_NEAR(front_mm(m, st, a, 0.5 * plateau), into_a, 2.0) << "t " << time;
    ++checked;
  }
  EXPECT_GE(checked, 6);
  EXPECT_GT(st.c[static_cast<size_t>(t.first_cell + t.cell_count - 1)], 0.5 * plateau);
}

TEST(Contrast, InjectedVolumeIsInTheBranchesOrWashedOutToRounding) {
  ContrastOptions o;
  o.total_flow_ml_per_s = 10.0;
  o.dispersion_mm2_per_s = 20.0;
  const ContrastModel m = make_contrast_model(y_graph(), o);
  ContrastState st = make_contrast_state(m);
  ContrastInputs in{true, Vec3(0.3, 0.2, 20.0), 3.0, 5.0};
  for (int frame = 0; frame < 240; ++frame) {
    step_contrast(m, in, st, 1.0 / 30.0);
    const double held = contrast_in_branches_ml(m, st);
    ASSERT_NEAR(st.injected_ml, held + st.washed_out_ml, 1e-11 * (1.0 + st.injected_ml)) << "frame " << frame;
  }
  EXPECT_NEAR(st.injected_ml, 5.0, 1e-12);
  EXPECT_NEAR(st.bolus_delivered_ml, 5.0, 1e-12);
  EXPECT_GT(st.washed_out_ml, 4.0);
  for (double c : st.c) {
    EXPECT_GE(c, 0.0);
    EXPECT_LE(c, 1.0);
  }
  // a second press is a new bolus
  in.injecting = false;
  step_contrast(m, in, st, 0.1);
  in.injecting = true;
  step_contrast(m, in, st, 0.1);
  EXPECT_NEAR(st.bolus_delivered_ml, 0.3, 1e-12);
  EXPECT_NEAR(st.injected_ml, 5.3, 1e-12);
}

TEST(Contrast, MergingPathsMixByFlow) {
  // root -> J1, two paths (radii 3 and 2) -> J2 -> outlet; inject into the wider path only
  Centreline cl;
  const auto in_line = add_line(cl, -1, Vec3(0, 0, 0), Vec3(0, 0, 30), 30, [](double) { return 4.0; });
  cl.add_branch("inlet", in_line);
  const int32_t j1 = in_line.back();
  auto r3 = [](double) { return 3.0; };
  auto r2 = [](double) { return 2.0; };
  std::vector<int32_t> wide_ids = add_line(cl, j1, Vec3(0, 0, 30), Vec3(10, 0, 45), 18, r3);
  const auto wide2 = add_line(cl, wide_ids.back(), Vec3(10, 0, 45), Vec3(0, 0, 60), 18, r3);
  wide_ids.insert(wide_ids.end(), wide2.begin() + 1, wide2.end());
  const int32_t j2 = wide_ids.back();
  cl.add_branch("wide", wide_ids, 0);
  std::vector<int32_t> narrow_ids = add_line(cl, j1, Vec3(0, 0, 30), Vec3(-10, 0, 45), 18, r2);
  const auto narrow2 = add_line(cl, narrow_ids.back(), Vec3(-10, 0, 45), Vec3(0, 0, 60), 18, r2);
  narrow_ids.insert(narrow_ids.end(), narrow2.begin() + 1, narrow2.end() - 1);
  narrow_ids.push_back(j2);  // closes the loop at j2 (narrow2's own last node stays unused)
  cl.add_branch("narrow", narrow_ids, 0);
  cl.add_branch("outlet", add_line(cl, j2, Vec3(0, 0, 60), Vec3(0, 0, 100), 40, [](double) { return 4.0; }), 1);
  ContrastOptions o;
  o.total_flow_ml_per_s = 10.0;
  const ContrastModel m = make_contrast_model(cl, o);
  const auto& out = branch(m, "outlet");
  EXPECT_NEAR(out.flow_ml_per_s, 10.0, 1e-12);
  EXPECT_NEAR(branch(m, "wide").flow_ml_per_s / branch(m, "narrow").flow_ml_per_s, 27.0 / 8.0, 1e-12);
  ContrastState st = make_contrast_state(m);
  const auto& wide = branch(m, "wide");
  const int32_t mid = wide.first_cell + wide.cell_count / 2;
  const Vec3 tip = 0.5 * (m.cell_start_mm[static_cast<size_t>(mid)] + m.cell_end_mm[static_cast<size_t>(mid)]);
  ContrastInputs in{true, tip, 1.5, 1000.0};
  for (int frame = 0; frame < 300; ++frame) step_contrast(m, in, st, 1.0 / 30.0);
  // steady: (q + 0) / (Q + q) everywhere downstream of the merge; the narrow path stays clear
  EXPECT_NEAR(st.c[static_cast<size_t>(out.first_cell + out.cell_count - 1)], 1.5 / 11.5, 1e-9);
  const auto& narrow = branch(m, "narrow");
  for (int32_t c = narrow.first_cell; c < narrow.first_cell + narrow.cell_count; ++c) EXPECT_EQ(st.c[static_cast<size_t>(c)], 0.0);
  EXPECT_NEAR(st.injected_ml, contrast_in_branches_ml(m, st) + st.washed_out_ml, 1e-9);
}

// the aorto-iliac phantom's ground-truth centreline (the grid does not change it)
const Phantom& phantom() {
  static const Phantom ph = [] {
    PhantomOptions po;
    po.size = {8, 8, 8};
    po.noise_hu = 0.0;
    return make_phantom(po);
  }();
  return ph;
}

Vec3 landmark(const std::string& name) {
  for (const auto& l : phantom().landmarks)
    if (l.name == name) return l.position_mm;
  ADD_FAILURE() << "no landmark " << name;
  return Vec3::Zero();
}

TEST(Contrast, PhantomFlowsAddUpAndEnterAtTheAorticInlet) {
  ContrastOptions o;
  o.root_mm = landmark("aortic_inlet");
  const ContrastModel m = make_contrast_model(phantom().centreline, o);
  EXPECT_LT((phantom().centreline.nodes[static_cast<size_t>(m.root_node)].position_mm - landmark("aortic_inlet")).norm(), 1e-9);
  double out = 0.0;
  int outlets = 0;
  for (const auto& b : m.branches)
    if (m.junctions[static_cast<size_t>(b.to_junction)].out.empty()) out += b.flow_ml_per_s, ++outlets;
  EXPECT_EQ(outlets, 6);  // coeliac, sma, two renals, two iliacs
  EXPECT_NEAR(out, o.total_flow_ml_per_s, 1e-9);
  // every junction passes on what it receives
  for (size_t j = 0; j < m.junctions.size(); ++j) {
    const auto& J = m.junctions[j];
    if (J.out.empty()) continue;
    double in = static_cast<int32_t>(j) == m.root_junction ? o.total_flow_ml_per_s : 0.0, leaves = 0.0;
    for (int32_t b : J.in) in += m.branches[static_cast<size_t>(b)].flow_ml_per_s;
    for (int32_t b : J.out) leaves += m.branches[static_cast<size_t>(b)].flow_ml_per_s;
    EXPECT_NEAR(leaves, in, 1e-12) << "junction " << j;
  }
  // every branch is named after the phantom's vessel it runs along
  for (const auto& b : m.branches) EXPECT_EQ(b.name.rfind("branch_", 0), std::string::npos) << b.name;
}

TEST(Contrast, LeftRenalInjectionFillsOnlyTheLeftRenalDownstreamOfTheTip) {
  ContrastOptions o;
  o.root_mm = landmark("aortic_inlet");
  const Centreline& cl = phantom().centreline;
  const ContrastModel m = make_contrast_model(cl, o);
  const ContrastBranch& lr = branch(m, "left_renal");
  const int32_t tip_node = lr.nodes[lr.nodes.size() / 2];
  const Vec3 tip = cl.nodes[static_cast<size_t>(tip_node)].position_mm;
  ContrastState st = make_contrast_state(m);
  ContrastInputs in{true, tip, 4.0, 3.0};
  std::vector<double> node_c(cl.nodes.size());
  double peak_downstream = 0.0;
  for (int frame = 0; frame < 90; ++frame) {
    step_contrast(m, in, st, 1.0 / 30.0);
    node_concentrations(m, st, node_c.data());
    for (const auto& b : m.branches) {
      if (b.name == "left_renal") continue;
      for (int32_t n : b.nodes)
        if (n != lr.nodes.front()) {
          ASSERT_EQ(node_c[static_cast<size_t>(n)], 0.0) << b.name << " node " << n;
        }
      for (int32_t c = b.first_cell; c < b.first_cell + b.cell_count; ++c) ASSERT_EQ(st.c[static_cast<size_t>(c)], 0.0) << b.name;
    }
    // upstream of the tip's cell in the left renal: clear; downstream: filled
    for (int32_t c = lr.first_cell; c < st.injection_cell; ++c) ASSERT_EQ(st.c[static_cast<size_t>(c)], 0.0);
    peak_downstream = std::max(peak_downstream, st.c[static_cast<size_t>(lr.first_cell + lr.cell_count - 1)]);
  }
  EXPECT_EQ(m.cell_branch[static_cast<size_t>(st.injection_cell)], static_cast<int32_t>(&lr - m.branches.data()));
  EXPECT_LT(st.tip_offset_mm, 0.6);
  EXPECT_GT(peak_downstream, 0.3);
  EXPECT_NEAR(st.injected_ml, 3.0, 1e-12);
  EXPECT_NEAR(st.injected_ml, contrast_in_branches_ml(m, st) + st.washed_out_ml, 1e-9);
}

TEST(Contrast, AorticInjectionAboveTheRenalsSparesTheVisceralBranchesAbove) {
  ContrastOptions o;
  o.root_mm = landmark("aortic_inlet");
  const ContrastModel m = make_contrast_model(phantom().centreline, o);
  // 5 mm above the left renal ostium's height on the aorta
  Vec3 tip = landmark("left_renal_ostium");
  tip.z() += 8.0;
  tip.x() = 8.5, tip.y() = 2.5;
  ContrastState st = make_contrast_state(m);
  ContrastInputs in{true, tip, 15.0, 10.0};
  std::vector<double> seg(m.segments.size());
  // the highest segment concentration each vessel reaches while the bolus passes
  double coeliac = 0, sma = 0, renal_l = 0, renal_r = 0, iliac = 0;
  for (int frame = 0; frame < 60; ++frame) {
    step_contrast(m, in, st, 1.0 / 30.0);
    segment_concentrations(m, st, seg.data());
    for (size_t k = 0; k < m.segments.size(); ++k) {
      const std::string& n = m.branches[static_cast<size_t>(m.segments[k].branch)].name;
      if (n == "coeliac") coeliac = std::max(coeliac, seg[k]);
      if (n == "sma") sma = std::max(sma, seg[k]);
      if (n == "left_renal") renal_l = std::max(renal_l, seg[k]);
      if (n == "right_renal") renal_r = std::max(renal_r, seg[k]);
      if (n == "left_common_iliac") iliac = std::max(iliac, seg[k]);
    }
  }
  EXPECT_EQ(m.branches[static_cast<size_t>(m.cell_branch[static_cast<size_t>(st.injection_cell)])].name, "aorta");
  EXPECT_EQ(coeliac, 0.0);
  EXPECT_EQ(sma, 0.0);
  EXPECT_GT(renal_l, 0.05);
  EXPECT_GT(renal_r, 0.05);
  EXPECT_GT(iliac, 0.05);
}

TEST(Contrast, SegmentsPartitionTheCellsAndAverageByVolume) {
  const ContrastModel m = make_contrast_model(phantom().centreline);
  std::vector<int> covered(m.cell_volume_mm3.size(), 0);
  for (const auto& s : m.segments) {
    EXPECT_GE(s.points_mm.size(), 2u);
    EXPECT_EQ(s.points_mm.size(), s.radii_mm.size());
    for (int32_t c = s.first_cell; c < s.first_cell + s.cell_count; ++c) ++covered[static_cast<size_t>(c)];
  }
  for (int c : covered) EXPECT_EQ(c, 1);
  ContrastState st = make_contrast_state(m);
  // c = 1 in the first cell of segment 0 only: its value is that cell's share of the volume
  st.c[static_cast<size_t>(m.segments[0].first_cell)] = 1.0;
  std::vector<double> seg(m.segments.size());
  segment_concentrations(m, st, seg.data());
  double vol = 0.0;
  for (int32_t c = m.segments[0].first_cell; c < m.segments[0].first_cell + m.segments[0].cell_count; ++c)
    vol += m.cell_volume_mm3[static_cast<size_t>(c)];
  EXPECT_NEAR(seg[0], m.cell_volume_mm3[static_cast<size_t>(m.segments[0].first_cell)] / vol, 1e-15);
  for (size_t k = 1; k < seg.size(); ++k) EXPECT_EQ(seg[k], 0.0);
}

TEST(Contrast, StepAllocatesNothingAndIsDeterministic) {
  ContrastOptions o;
  o.root_mm = landmark("aortic_inlet");
  o.dispersion_mm2_per_s = 5.0;
  const ContrastModel m = make_contrast_model(phantom().centreline, o);
  ContrastState a = make_contrast_state(m), b = make_contrast_state(m);
  ContrastInputs in{true, landmark("left_renal_target"), 5.0, 4.0};
  const Vec3 later = landmark("aortic_bifurcation") + Vec3(0, 0, 20);
  std::vector<double> seg(m.segments.size()), node(phantom().centreline.nodes.size());
  const bool counting = test::malloc_counting_available();
  if (counting) test::start_counting_mallocs();
  for (int frame = 0; frame < 60; ++frame) {
    if (frame == 30) in.tip_mm = later;  // the tip moves to another branch
    step_contrast(m, in, a, 1.0 / 30.0);
    segment_concentrations(m, a, seg.data());
    node_concentrations(m, a, node.data());
  }
  if (counting) {
    EXPECT_EQ(test::stop_counting_mallocs(), 0);
  }
  in.tip_mm = landmark("left_renal_target");
  for (int frame = 0; frame < 60; ++frame) {
    if (frame == 30) in.tip_mm = later;
    step_contrast(m, in, b, 1.0 / 30.0);
  }
  EXPECT_EQ(a.c, b.c);
  EXPECT_EQ(a.injected_ml, b.injected_ml);
  EXPECT_EQ(a.washed_out_ml, b.washed_out_ml);
  EXPECT_GT(a.last_substeps, 1);
}

TEST(Contrast, BadStepInputsCountFaultsAndChangeNothing) {
  const ContrastModel m = make_contrast_model(y_graph());
  ContrastState st = make_contrast_state(m);
  step_contrast(m, {}, st, std::nan(""));
  step_contrast(m, {}, st, -1.0);
  EXPECT_EQ(st.faults, 2);
  EXPECT_EQ(st.time_s, 0.0);
  ContrastInputs in{true, Vec3(0, 0, 10), -1.0, 5.0};
  step_contrast(m, in, st, 0.1);
  EXPECT_EQ(st.faults, 3);
  EXPECT_EQ(st.injected_ml, 0.0);
  in.rate_ml_per_s = 1.0;
  in.tip_mm.x() = std::nan("");
  step_contrast(m, in, st, 0.1);
  EXPECT_EQ(st.faults, 4);
  EXPECT_EQ(st.injected_ml, 0.0);
  for (double c : st.c) EXPECT_EQ(c, 0.0);
}

TEST(Contrast, BadOptionsAndCentrelinesAreRefusedByName) {
  const Centreline cl = y_graph();
  auto refuses = [&](const ContrastOptions& o, const std::string& name) {
    try {
      make_contrast_model(cl, o);
      ADD_FAILURE() << "accepted " << name;
    } catch (const InputError& e) {
      EXPECT_EQ(e.subject(), name);
      EXPECT_NE(std::string(e.what()).find("accepted"), std::string::npos) << e.what();
    }
  };
  ContrastOptions o;
  o.total_flow_ml_per_s = 0.0;
  refuses(o, "--total-flow");
  o = {};
  o.murray_exponent = -1.0;
  refuses(o, "--murray-exponent");
  o = {};
  o.cell_mm = std::nan("");
  refuses(o, "--cell-mm");
  o = {};
  o.dispersion_mm2_per_s = -0.1;
  refuses(o, "--dispersion");
  o = {};
  o.segment_mm = -5.0;
  refuses(o, "--segment-mm");
  o = {};
  o.max_courant = 1.5;
  refuses(o, "--max-courant");
  o = {};
  o.max_substeps = 0;
  refuses(o, "--max-substeps");
  Centreline bare;
  bare.add_node(Vec3(0, 0, 0), 1.0);
  EXPECT_THROW(make_contrast_model(bare), InputError);
  Centreline thin = y_graph();
  thin.nodes[3].radius_mm = 0.0;
  try {
    make_contrast_model(thin);
    ADD_FAILURE();
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "centreline");
    EXPECT_NE(std::string(e.what()).find("node 3"), std::string::npos) << e.what();
  }
}

TEST(Contrast, AgentAttenuationIsIodineDensityTimesMassAttenuation) {
  ContrastAgent a;
  a.iodine_mg_per_ml = 300.0;
  a.iodine_mass_attenuation_cm2_per_g = 20.0;
  EXPECT_NEAR(contrast_mu_per_mm(a), 0.3 * 20.0 / 10.0, 1e-15);  // 0.3 g/cm^3 * 20 cm^2/g = 6 /cm
}

}  // namespace
}  // namespace vasculab
