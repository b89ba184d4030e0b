// The session report: base64 against RFC 4648's vectors; the page carries every criterion with
// its result, the plots and the pictures inline, and fetches nothing.
#include "vasculab/scenarios/report.h"

#include <gtest/gtest.h>

namespace vasculab {
namespace {

std::vector<uint8_t> bytes(const std::string& s) { return std::vector<uint8_t>(s.begin(), s.end()); }

TEST(Report, Base64FollowsRfc4648) {
  EXPECT_EQ(base64(bytes("")), "");
  EXPECT_EQ(base64(bytes("f")), "Zg==");
  EXPECT_EQ(base64(bytes("fo")), "Zm8=");
  EXPECT_EQ(base64(bytes("foo")), "Zm9v");
  EXPECT_EQ(base64(bytes("foob")), "Zm9vYg==");
  EXPECT_EQ(base64(bytes("fooba")), "Zm9vYmE=");
  EXPECT_EQ(base64(bytes("foobar")), "Zm9vYmFy");
}

TEST(Report, ThePageHoldsTheCriteriaPlotsAndPicturesAndFetchesNothing) {
  ReportInputs in;
  in.title = "Phantom <renal>";
  in.scenario_id = "phantom-renal";
  in.trainee = "t01";
  in.roles = {"catheter", "wire"};
  in.assessment_json = R"({"score": 71.4, "all_targets_reached": true, "unsafe_force_N": 0.5,
    "targets": [{"name": "left_renal", "reached": true, "time_s": 16.2}],
    "criteria": [{"criterion": "targets_reached", "value": 1, "threshold": 1, "weight": 1, "passed": true},
                 {"criterion": "max_wall_force", "value": 2.5, "threshold": 2, "weight": 1, "passed": false}],
    "metrics": {"procedure_time_s": 16.2, "tip_paths": [{"instrument": "wire", "tip_path_mm": 300}]}})";
  for (int k = 0; k < 100; ++k) {
    SessionSample s;
    s.time_s = 0.01f * static_cast<float>(k);
    s.max_wall_force_N = 0.01f * static_cast<float>(k);
    s.depth_mm = {20.0f + static_cast<float>(k), 25.0f + static_cast<float>(k), 0.0f};
    s.fluoro = k > 50;
    in.samples.push_back(s);
  }
  in.fluoro_png = bytes("\x89PNG fake");
  in.fluoro_width = in.fluoro_height = 64;
  in.tip_path_px = {{{1.0, 2.0}}, {{3.0, 4.0}}};
  in.view3d_png = bytes("\x89PNG fake 3d");
  in.events.push_back(SessionEvent{SessionEvent::Kind::kGoalReached, 16.2, 0, 16.2});
  const std::string html = session_report_html(in);
  EXPECT_NE(html.find("<!DOCTYPE html>"), std::string::npos);
  EXPECT_NE(html.find("Phantom &lt;renal&gt;"), std::string::npos);  // escaped
  EXPECT_NE(html.find("targets_reached</td><td>1</td><td>1</td><td>1</td><td class='pass'>pass"), std::string::npos);
  EXPECT_NE(html.find("max_wall_force</td><td>2.5</td><td>2</td><td>1</td><td class='fail'>fail"), std::string::npos);
  EXPECT_NE(html.find("left_renal</td><td class='pass'>yes</td><td>16.2"), std::string::npos);
  EXPECT_NE(html.find("Largest wall contact force"), std::string::npos);
  EXPECT_NE(html.find("Insertion depth"), std::string::npos);
  EXPECT_NE(html.find("data:image/png;base64," + base64(in.fluoro_png)), std::string::npos);
  EXPECT_NE(html.find("data:image/png;base64," + base64(in.view3d_png)), std::string::npos);
  EXPECT_NE(html.find("goal-reached"), std::string::npos);
  // no external resource: the only URLs are SVG's namespace
  size_t at = 0;
  while ((at = html.find("http", at)) != std::string::npos) {
    EXPECT_EQ(html.compare(at, 26, "http://www.w3.org/2000/svg"), 0) << html.substr(at, 40);
    at += 4;
  }
  EXPECT_EQ(html.find("<script"), std::string::npos);
}

}  // namespace
}  // namespace vasculab
