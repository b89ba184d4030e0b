// The session script: parsing (every refusal names its JSON Pointer and what is accepted) and the
// step machine against a scripted world (conditions, holds, timeouts, retries, latched motions).
#include "vasculab/scenarios/session_script.h"

#include <gtest/gtest.h>

#include "vasculab/common/error.h"

namespace vasculab {
namespace {

ScriptNames names() {
  ScriptNames n;
  n.roles = {"wire", "catheter"};
  n.points = {"left_renal", "left_renal_ostium"};
  n.branches = {"aorta", "left_renal"};
  n.targets = {"left_renal"};
  n.carm_presets = {"AP", "LAO30"};
  return n;
}

std::string wrap(const std::string& steps) {
  return R"({"format": "vasculab-session-script", "format_version": 1, "steps": )" + steps + "}";
}

void expect_refused(const std::string& steps, const std::string& pointer, const std::string& words) {
  try {
    parse_session_script(wrap(steps), "s.json", names());
    ADD_FAILURE() << "accepted " << steps;
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "s.json");
    const std::string w = e.what();
    EXPECT_NE(w.find(pointer + ":"), std::string::npos) << w;
    EXPECT_NE(w.find(words), std::string::npos) << w;
  }
}

TEST(SessionScript, RefusalsNameThePointerAndWhatIsAccepted) {
  expect_refused(R"([{"move": {"wier": {"speed_mm_per_s": 1}}}])", "/steps/0/move/wier", "did you mean 'wire'");
  expect_refused(R"([{"move": {"wire": {"sped_mm_per_s": 1}}}])", "/steps/0/move/wire/sped_mm_per_s", "did you mean `speed_mm_per_s`");
  expect_refused(R"([{"move": {"wire": {"speed_mm_per_s": 900}}}])", "/steps/0/move/wire/speed_mm_per_s", "-500 to 500 mm/s");
  expect_refused(R"([{"until": {"tip": "wire", "within_mm": 5, "of": "right_renal"}}])", "/steps/0/until/of", "accepted: left_renal, left_renal_ostium");
  expect_refused(R"([{"until": {"tip": "wire", "in_branch": "renal"}}])", "/steps/0/until/in_branch", "not a centreline branch");
  expect_refused(R"([{"until": {"reached": "x"}}])", "/steps/0/until/reached", "goal target");
  expect_refused(R"([{"until": {"when": 1}}])", "/steps/0/until", "unknown condition");
  expect_refused(R"([{"carm": "RAO30"}])", "/steps/0/carm", "accepted: AP, LAO30");
  expect_refused(R"([{"inject": {"ml": 500}}])", "/steps/0/inject/ml", "0.1 to 100 ml");
  expect_refused(R"([{"until": {"after_s": 1}}, {"retry": {"if": {"after_s": 1}, "goto": 3}}])", "/steps/1/retry/goto", "a step before or at this one");
  expect_refused(R"([{"move": {"wire": {"to_depth_mm": 5, "by_mm": 1}}}])", "/steps/0/move/wire", "at most one of to_depth_mm and by_mm");
  expect_refused(R"([])", "/steps", "non-empty");
  try {
    parse_session_script(R"({"format": "x", "format_version": 1, "steps": [{}]})", "s.json", names());
    ADD_FAILURE();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("/format: must be \"vasculab-session-script\""), std::string::npos) << e.what();
  }
}

// a world whose tip, depth and reached flags the test sets
class FakeWorld final : public ScriptWorld {
 public:
  Eigen::Vector3d tip{0, 0, 0};
  double depth = 0, facing = 0, off_axis = 1;
  bool reached_flag = false, branch = false;
  Eigen::Vector3d tip_mm(int) const override { return tip; }
  Eigen::Vector3d tip_direction(int) const override { return {0, 0, 1}; }
  double depth_mm(int) const override { return depth; }
  Eigen::Vector3d point_mm(int p) const override { return p == 0 ? Eigen::Vector3d(10, 0, 0) : Eigen::Vector3d(0, 0, 50); }
  bool in_branch(int, const Eigen::Vector3d&) const override { return branch; }
  double facing_error_rad(int, int) const override { return facing; }
  double tip_off_axis(int) const override { return off_axis; }
  bool reached(int) const override { return reached_flag; }
};

TEST(SessionScript, StepsEndOnTheirConditionsHoldsTimeOutAndRetry) {
  const SessionScript s = parse_session_script(wrap(R"([
    {"move": {"wire": {"speed_mm_per_s": 40}}, "fluoro": true, "until": {"tip": "wire", "superior_of": "left_renal_ostium", "by_mm": 10}},
    {"move": {"wire": {"speed_mm_per_s": 0, "aim": "left_renal"}}, "until": {"tip": "wire", "faces": "left_renal", "within_deg": 10, "for_s": 0.1}},
    {"move": {"catheter": {"by_mm": 5}}, "until": {"any": [{"tip": "wire", "in_branch": "left_renal"}, {"after_s": 1}]},
     "retry": {"if": {"after_s": 1}, "goto": 1, "max": 1}},
    {"until": {"reached": "left_renal"}, "timeout_s": 2}])"), "s.json", names());
  FakeWorld w;
  ScriptState st = start_script(s);
  ScriptActions a;
  std::vector<double> depth = {20, 10}, roll = {0, 0};
  double t = 0;
  advance_script(s, w, t, depth, roll, st, a);
  EXPECT_EQ(a.step_started, 0);
  EXPECT_EQ(a.fluoro, 1);
  EXPECT_EQ(st.motion[0].depth, ScriptMotion::Depth::kSpeed);
  EXPECT_EQ(st.motion[0].depth_value, 40.0);
  // not yet superior: z must reach 50 + 10
  w.tip.z() = 59;
  advance_script(s, w, t += 0.001, depth, roll, st, a);
  EXPECT_EQ(st.step, 0);
  w.tip.z() = 60;
  advance_script(s, w, t += 0.001, depth, roll, st, a);
  EXPECT_EQ(st.step, 1);
  EXPECT_EQ(a.step_started, 1);
  EXPECT_EQ(st.motion[0].roll, ScriptMotion::Roll::kAim);
  EXPECT_EQ(st.motion[0].depth_value, 0.0);
  // facing within 10 degrees must hold 0.1 s
  w.facing = 0.1;  // 5.7 degrees
  const double t_face = t += 0.001;
  advance_script(s, w, t, depth, roll, st, a);
  while (st.step == 1 && t < t_face + 0.2) advance_script(s, w, t += 0.001, depth, roll, st, a);
  EXPECT_EQ(st.step, 2);
  EXPECT_NEAR(t - t_face, 0.1, 0.0015);
  // the catheter's relative move counts from its depth when the step began
  EXPECT_EQ(st.motion[1].depth, ScriptMotion::Depth::kBy);
  EXPECT_EQ(st.motion_origin_depth_mm[1], 10.0);
  // after 1 s without entering: back to step 1, once
  const double t2 = t;
  while (st.step == 2) advance_script(s, w, t += 0.001, depth, roll, st, a);
  EXPECT_EQ(st.step, 1);
  EXPECT_NEAR(t - t2, 1.0, 0.0015);
  while (st.step == 1) advance_script(s, w, t += 0.001, depth, roll, st, a);
  const double t3 = t;
  while (st.step == 2) advance_script(s, w, t += 0.001, depth, roll, st, a);
  EXPECT_EQ(st.step, 3);  // the retry is spent
  EXPECT_NEAR(t - t3, 1.0, 0.0015);
  // the last step times out
  while (!script_done(s, st)) advance_script(s, w, t += 0.001, depth, roll, st, a);
  EXPECT_TRUE(st.failed);
  EXPECT_NE(st.failure.find("step 3 timed out after 2 s"), std::string::npos) << st.failure;
}

}  // namespace
}  // namespace vasculab
