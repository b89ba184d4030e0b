// Sessions on the aorto-iliac phantom: a script steers the angled wire into the left renal
// artery by depth and roll alone (the same manoeuvre tests/simulator/navigation_test.cpp makes
// with its own controller), goals are met in order, metrics and the score follow from what
// happened, and two runs are bit-identical.
#include "vasculab/scenarios/session.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/simulator/sim_state_io.h"

namespace vasculab {
namespace {

using Eigen::Vector3d;

struct PhantomScene {
  Phantom phantom;
  VesselModel vessel;
  Vector3d landmark(const std::string& name) const {
    for (const Landmark& l : phantom.landmarks)
      if (l.name == name) return l.position_mm;
    ADD_FAILURE() << "no landmark " << name;
    return Vector3d::Zero();
  }
};

// the phantom at 1 mm on a box just holding the vessels, as the navigation tests build it
const PhantomScene& phantom_scene() {
  static const PhantomScene s = [] {
    PhantomScene sc;
    PhantomOptions po;
    po.size = {140, 80, 300};
    po.noise_hu = 0.0;
    sc.phantom = make_phantom(po);
    sc.vessel = vessel_model_from_sdf(lumen_signed_distance_mm(sc.phantom.lumen));
    return sc;
  }();
  return s;
}

// the sheath 8 mm up the right common iliac from the femoral end, pointing up it
ScenarioAccess femoral_access(const PhantomScene& sc) {
  std::vector<Vector3d> iliac;
  for (const Centreline::Branch& b : sc.phantom.centreline.branches)
    if (b.name == "right_common_iliac")
      for (int32_t id : b.nodes) iliac.push_back(sc.phantom.centreline.nodes[static_cast<size_t>(id)].position_mm);
  std::reverse(iliac.begin(), iliac.end());
  auto along = [&](double s) {
    for (size_t k = 0; k + 1 < iliac.size(); ++k) {
      const double l = (iliac[k + 1] - iliac[k]).norm();
      if (s <= l) return Vector3d(iliac[k] + s / l * (iliac[k + 1] - iliac[k]));
      s -= l;
    }
    return iliac.back();
  };
  ScenarioAccess a;
  a.name = "right_femoral";
  a.point_mm = along(8.0);
  a.direction = (along(18.0) - a.point_mm).normalized();
  a.bend_towards = Vector3d(0, 1, 0);  // roll 0: the tip bends posteriorly, away from the renal arteries
  return a;
}

Scenario wire_scenario(const PhantomScene& sc) {
  Scenario s;
  s.id = "test-wire-renal";
  s.instruments.push_back(ScenarioInstrument{"glidewire-035-angled", "wire", "", 20.0});
  s.access = femoral_access(sc);
  s.targets.push_back(ScenarioTarget{"left_renal", sc.landmark("left_renal_target"), 3.0, "left_renal"});
  s.task.goals.push_back(ScenarioGoal{"left_renal", "wire"});
  s.task.time_limit_s = 60.0;
  return s;
}

const char* kWireScript = R"js({"format": "vasculab-session-script", "format_version": 1, "steps": [
  {"note": "up the aorta, the tip turned away", "move": {"wire": {"speed_mm_per_s": 40}},
   "until": {"tip": "wire", "superior_of": "left_renal_ostium", "by_mm": 12}, "timeout_s": 20},
  {"note": "turn the tip towards the ostium", "move": {"wire": {"speed_mm_per_s": 0, "aim": "left_renal_ostium"}},
   "until": {"tip": "wire", "faces": "left_renal_ostium", "within_deg": 17, "for_s": 0.1}, "timeout_s": 10},
  {"note": "pull back below the ostium, holding the aim", "move": {"wire": {"speed_mm_per_s": -10}},
   "until": {"any": [{"tip": "wire", "in_branch": "left_renal"}, {"tip": "wire", "inferior_of": "left_renal_ostium", "by_mm": 8}]}},
  {"note": "advance, still aiming, until the tip enters the artery (or passes it: turn again)", "move": {"wire": {"speed_mm_per_s": 20}},
   "until": {"any": [{"tip": "wire", "in_branch": "left_renal"}, {"tip": "wire", "superior_of": "left_renal_ostium", "by_mm": 12}]},
   "retry": {"if": {"tip": "wire", "superior_of": "left_renal_ostium", "by_mm": 12}, "goto": 1}, "timeout_s": 20},
  {"note": "on to the target, the roll held", "move": {"wire": {"speed_mm_per_s": 20, "roll_speed_rad_per_s": 0}},
   "until": {"reached": "left_renal"}, "timeout_s": 20}]})js";

std::vector<InstrumentSpec> specs_for(const Scenario& s) {
  std::vector<InstrumentSpec> out;
  for (const ScenarioInstrument& i : s.instruments)
    out.push_back(read_instrument(test::source_dir() / "scenarios" / "instruments" / (i.id + ".json")));
  return out;
}

TEST(Session, AScriptSteersTheWireIntoTheLeftRenalByDepthAndRoll) {
  const PhantomScene& sc = phantom_scene();
  const Scenario scn = wire_scenario(sc);
  const SessionModel m = make_session_model(scn, sc.vessel, specs_for(scn), &sc.phantom.centreline, &sc.phantom.landmarks);
  const SessionScript script = parse_session_script(kWireScript, "wire.json", script_names(m));
  SessionState st = start_session(m, 60.0);
  const SessionRunResult r = run_script_session(m, script, SessionRunOptions{}, st, nullptr);
  std::printf("session: %s after %.3f s simulated (%.1f s wall); wire depth %.1f mm, roll %.2f rad; goal at %.3f s\n",
              r.stopped_because.c_str(), st.time_s, r.wall_s, st.sim.rods[0].depth_mm, st.sim.rods[0].roll_rad, st.goal_time_s[0]);
  for (const SessionEvent& e : st.events)
    if (e.kind == SessionEvent::Kind::kScriptStep || e.kind == SessionEvent::Kind::kGoalReached)
      std::printf("  %8.3f s %s %d\n", e.time_s, to_string(e.kind), e.index);
  ASSERT_FALSE(r.script_failed) << r.failure;
  EXPECT_EQ(r.stopped_because, "script done");
  ASSERT_TRUE(st.goal_reached[0]);
  EXPECT_LT((st.sim.rods[0].tip_mm - sc.landmark("left_renal_target")).norm(), 3.0);
  EXPECT_GT(std::abs(st.sim.rods[0].roll_rad), 0.5);  // selected by turning the wire
  EXPECT_NEAR(st.goal_time_s[0], st.metrics.procedure_time_s, 1e-9);
  // the tip travelled at least as far as the straight line from the sheath to the target
  EXPECT_GT(st.metrics.tip_path_mm[0], (sc.landmark("left_renal_target") - scn.access.point_mm).norm());
  double score = 0;
  const std::vector<CriterionResult> crit = score_session(m, st, score);
  EXPECT_TRUE(crit[0].passed);  // targets_reached
  EXPECT_EQ(st.metrics.fluoro_frames, 0);
  EXPECT_EQ(st.metrics.contrast_ml, 0.0);
}

// the demo's manoeuvre: the angled wire leads out of the Cobra parked at the sheath, is turned
// into the left renal artery and on deep into it; then the catheter is advanced over the wire
// into the artery
const char* kPairScript = R"js({"format": "vasculab-session-script", "format_version": 1, "steps": [
  {"note": "the wire up the aorta, its tip turned away", "move": {"wire": {"speed_mm_per_s": 40}},
   "until": {"tip": "wire", "superior_of": "left_renal_ostium", "by_mm": 12}, "timeout_s": 20},
  {"note": "turn the wire's tip towards the ostium", "move": {"wire": {"speed_mm_per_s": 0, "aim": "left_renal_ostium"}},
   "until": {"tip": "wire", "faces": "left_renal_ostium", "within_deg": 17, "for_s": 0.1}, "timeout_s": 10},
  {"note": "pull back below the ostium, holding the aim", "move": {"wire": {"speed_mm_per_s": -10}},
   "until": {"any": [{"tip": "wire", "in_branch": "left_renal"}, {"tip": "wire", "inferior_of": "left_renal_ostium", "by_mm": 8}]}},
  {"note": "advance, aiming, until the wire enters the artery (or passes it: turn again)", "move": {"wire": {"speed_mm_per_s": 20}},
   "until": {"any": [{"tip": "wire", "in_branch": "left_renal"}, {"tip": "wire", "superior_of": "left_renal_ostium", "by_mm": 12}]},
   "retry": {"if": {"tip": "wire", "superior_of": "left_renal_ostium", "by_mm": 12}, "goto": 1}, "timeout_s": 20},
  {"note": "the wire deep into the artery, its roll held", "move": {"wire": {"speed_mm_per_s": 20, "roll_speed_rad_per_s": 0}},
   "until": {"tip": "wire", "within_mm": 3, "of": "left_renal_wire"}, "timeout_s": 20},
  {"note": "the catheter over the wire into the artery", "move": {"wire": {"stop": true}, "catheter": {"speed_mm_per_s": 40}},
   "until": {"reached": "left_renal"}, "timeout_s": 30}]})js";

TEST(Session, ACatheterFollowsTheScriptedWireIntoTheLeftRenal) {
  const PhantomScene& sc = phantom_scene();
  Scenario scn = wire_scenario(sc);
  scn.instruments = {ScenarioInstrument{"cobra-c2-5f", "catheter", "", 20.0}, ScenarioInstrument{"glidewire-035-angled", "wire", "catheter", 25.0}};
  const Vector3d ostium = sc.landmark("left_renal_ostium"), target = sc.landmark("left_renal_target");
  // the catheter's goal 15 mm into the artery, the wire's deeper
  scn.targets = {ScenarioTarget{"left_renal", ostium + 15.0 * (target - ostium).normalized(), 5.0, "left_renal"},
                 ScenarioTarget{"left_renal_wire", target, 3.0, "left_renal"}};
  scn.task.goals = {ScenarioGoal{"left_renal", "catheter"}};
  const SessionModel m = make_session_model(scn, sc.vessel, specs_for(scn), &sc.phantom.centreline, &sc.phantom.landmarks);
  const SessionScript script = parse_session_script(kPairScript, "pair.json", script_names(m));
  SessionState st = start_session(m, 60.0);
  const SessionRunResult r = run_script_session(m, script, SessionRunOptions{}, st, nullptr);
  std::printf("coaxial session: %s after %.3f s simulated (%.1f s wall); catheter depth %.1f, wire depth %.1f mm\n", r.stopped_because.c_str(),
              st.time_s, r.wall_s, st.sim.rods[0].depth_mm, st.sim.rods[1].depth_mm);
  for (const SessionEvent& e : st.events)
    if (e.kind == SessionEvent::Kind::kScriptStep || e.kind == SessionEvent::Kind::kGoalReached)
      std::printf("  %8.3f s %s %d\n", e.time_s, to_string(e.kind), e.index);
  ASSERT_FALSE(r.script_failed) << r.failure;
  ASSERT_TRUE(st.goal_reached[0]);
  EXPECT_LT((st.sim.rods[0].tip_mm - scn.targets[0].point_mm).norm(), 5.0);
  EXPECT_EQ(st.metrics.solver_failures, 0);
}

// the same session twice: bit-identical states and metrics
TEST(Session, TwoRunsAreBitIdentical) {
  const PhantomScene& sc = phantom_scene();
  const Scenario scn = wire_scenario(sc);
  const SessionModel m = make_session_model(scn, sc.vessel, specs_for(scn), &sc.phantom.centreline, &sc.phantom.landmarks);
  const SessionScript script = parse_session_script(kWireScript, "wire.json", script_names(m));
  SessionRunOptions o;
  o.duration_s = 1.5;
  SessionState a = start_session(m, 2.0), b = start_session(m, 2.0);
  run_script_session(m, script, o, a, nullptr);
  run_script_session(m, script, o, b, nullptr);
  EXPECT_EQ(a.steps, 1500);
  EXPECT_EQ(save_state(a.sim), save_state(b.sim));
  EXPECT_EQ(a.metrics.tip_path_mm, b.metrics.tip_path_mm);
  EXPECT_EQ(a.metrics.max_wall_force_N, b.metrics.max_wall_force_N);
  // 40 mm/s for 1.5 s from 20 mm
  EXPECT_NEAR(a.sim.rods[0].depth_mm, 20.0 + 40.0 * 1.5, 0.5);
}

TEST(Session, AnAccessOutsideTheLumenIsRefusedByField) {
  const PhantomScene& sc = phantom_scene();
  Scenario scn = wire_scenario(sc);
  scn.access.point_mm = Vector3d(500, 500, 500);
  try {
    make_session_model(scn, sc.vessel, specs_for(scn), &sc.phantom.centreline, &sc.phantom.landmarks);
    FAIL() << "accepted an access outside the lumen";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "/access/point_mm");
    EXPECT_NE(std::string(e.what()).find("outside the lumen"), std::string::npos) << e.what();
  }
}

// the score: every criterion weighs 1 unless the scenario says otherwise; passing is measured
TEST(Session, TheScoreWeighsTheCriteriaPassed) {
  const PhantomScene& sc = phantom_scene();
  Scenario scn = wire_scenario(sc);
  scn.scoring.weights["targets_reached"] = 3.0;
  const SessionModel m = make_session_model(scn, sc.vessel, specs_for(scn), &sc.phantom.centreline, &sc.phantom.landmarks);
  SessionState st = start_session(m, 1.0);
  double score = -1;
  std::vector<CriterionResult> c = score_session(m, st, score);
  ASSERT_EQ(c.size(), 7u);
  // nothing done yet: the goal and the time limit fail (no goal reached), the rest pass: 5 of 3 + 6
  EXPECT_FALSE(c[0].passed);
  EXPECT_FALSE(c[1].passed);
  EXPECT_NEAR(score, 100.0 * 5.0 / 9.0, 1e-9);
  st.goals_done = 1;
  st.goal_reached[0] = true;
  st.metrics.procedure_time_s = 10.0;
  c = score_session(m, st, score);
  EXPECT_NEAR(score, 100.0, 1e-9);
  st.metrics.contrast_ml = scn.task.contrast_budget_ml + 1.0;
  c = score_session(m, st, score);
  EXPECT_FALSE(c[3].passed);
  EXPECT_NEAR(score, 100.0 * 8.0 / 9.0, 1e-9);
}

}  // namespace
}  // namespace vasculab
