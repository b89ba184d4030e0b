// `vasculab results` as a user runs it: sessions stored through ResultsDb, the JSON and the table
// checked against them, the filters, the default path under $XDG_DATA_HOME, and refusals.
#include <gtest/gtest.h>
#include <stdlib.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "test_support.h"
#include "vasculab/scenarios/results.h"

namespace vasculab {
namespace {

namespace fs = std::filesystem;
using test::run_vasculab;
using test::shell_quote;

SessionRecord session(const std::string& trainee, const std::string& scenario, const std::string& when, double score,
                      bool reached) {
  SessionRecord s;
  s.trainee = trainee;
  s.scenario_id = scenario;
  s.scenario_title = scenario + " title";
  s.scenario_version = "v1hash";
  s.started_at = when;
  s.duration_s = 100 + score;
  s.seed = 3;
  s.build_id = "test";
  s.score = score;
  s.all_targets_reached = reached;
  s.targets = {{"left_renal", reached, 42.5}};
  s.criteria = {{"procedure_time_s", 100 + score, 600, true, 1.0}};
  return s;
}

fs::path make_db(const std::string& name) {
  const fs::path path = test::scratch_dir() / name;
  auto db = ResultsDb::open(path);
  db.record_session(session("anna", "phantom-renal", "2025-03-02T10:00:00Z", 70, true));
  db.record_session(session("anna", "phantom-renal", "2025-03-01T10:00:00Z", 40, false));
  db.record_session(session("anna", "phantom-arch", "2025-03-03T10:00:00Z", 55, true));
  db.record_session(session("ben", "phantom-renal", "2025-03-01T12:00:00Z", 80, true));
  return path;
}

TEST(CliResults, JsonListsEachTraineesSessionsInTimeOrderWithTheTrend) {
  const fs::path db = make_db("cli.sqlite");
  const auto r = run_vasculab("results --db " + shell_quote(db.string()) + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["db"], db.string());
  ASSERT_EQ(j["trainees"].size(), 2u);
  const auto& anna = j["trainees"][0];
  EXPECT_EQ(anna["trainee"], "anna");
  ASSERT_EQ(anna["sessions"].size(), 3u);
  EXPECT_EQ(anna["sessions"][0]["started_at"], "2025-03-01T10:00:00Z");
  EXPECT_EQ(anna["sessions"][0]["score"], 40.0);
  EXPECT_EQ(anna["sessions"][0]["targets_reached"], 0);
  EXPECT_EQ(anna["sessions"][0]["targets"][0]["time_s"], nullptr);
  EXPECT_EQ(anna["sessions"][1]["targets_reached"], 1);
  EXPECT_EQ(anna["sessions"][1]["targets"][0]["time_s"], 42.5);
  EXPECT_EQ(anna["sessions"][1]["all_targets_reached"], true);
  EXPECT_EQ(anna["sessions"][2]["scenario_id"], "phantom-arch");
  EXPECT_EQ(anna["trend"]["first_score"], 40.0);
  EXPECT_EQ(anna["trend"]["last_score"], 55.0);
  EXPECT_EQ(anna["trend"]["change"], 15.0);
  EXPECT_EQ(anna["trend"]["best_score"], 70.0);
  EXPECT_EQ(anna["trend"]["best_session"], anna["sessions"][1]["id"]);
  EXPECT_EQ(j["trainees"][1]["trainee"], "ben");
}

TEST(CliResults, FiltersByTraineeAndScenario) {
  const fs::path db = make_db("filters.sqlite");
  auto r = run_vasculab("results --db " + shell_quote(db.string()) + " --trainee anna --scenario phantom-renal --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["trainees"].size(), 1u);
  EXPECT_EQ(j["trainees"][0]["sessions"].size(), 2u);
  EXPECT_EQ(j["trainees"][0]["trend"]["last_score"], 70.0);
  r = run_vasculab("results --db " + shell_quote(db.string()) + " --scenario phantom-arch --json");
  j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["trainees"].size(), 1u);  // ben has no arch session
  EXPECT_EQ(j["trainees"][0]["trainee"], "anna");
  r = run_vasculab("results --db " + shell_quote(db.string()) + " --trainee nobody --json");
  j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["trainees"].size(), 1u);
  EXPECT_TRUE(j["trainees"][0]["sessions"].empty());
  EXPECT_EQ(j["trainees"][0]["trend"], nullptr);
}

TEST(CliResults, TheTableShowsDateScenarioScoreTargetsAndTime) {
  const fs::path db = make_db("table.sqlite");
  const auto r = run_vasculab("results --db " + shell_quote(db.string()) + " --trainee anna");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("trainee anna: 3 sessions, score first 40, last 55 (+15), best 70"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("date"), std::string::npos);
  EXPECT_NE(r.out.find("2025-03-01T10:00:00Z  phantom-renal          40.0  0/1"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("140.0"), std::string::npos) << r.out;  // 100 + 40 s
}

TEST(CliResults, TheDefaultDatabaseIsUnderXdgDataHome) {
  const fs::path home = test::scratch_dir() / "xdg";
  fs::create_directories(home / "vasculab");
  {
    auto db = ResultsDb::open(home / "vasculab" / "results.sqlite");
    db.record_session(session("cara", "phantom-renal", "2025-03-05T10:00:00Z", 65, true));
  }
  const char* old = std::getenv("XDG_DATA_HOME");
  const std::string saved = old ? old : "";
  ::setenv("XDG_DATA_HOME", home.c_str(), 1);
  const auto r = run_vasculab("results --json");
  const fs::path empty = test::scratch_dir() / "xdg-empty";
  fs::create_directories(empty);
  ::setenv("XDG_DATA_HOME", empty.c_str(), 1);
  const auto none = run_vasculab("results");
  if (old) ::setenv("XDG_DATA_HOME", saved.c_str(), 1);
  else ::unsetenv("XDG_DATA_HOME");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["db"], (home / "vasculab" / "results.sqlite").string());
  ASSERT_EQ(j["trainees"].size(), 1u);
  EXPECT_EQ(j["trainees"][0]["trainee"], "cara");
  EXPECT_EQ(none.exit_code, 0) << none.err;
  EXPECT_NE(none.out.find("no results yet"), std::string::npos) << none.out;
  EXPECT_FALSE(fs::exists(empty / "vasculab" / "results.sqlite"));  // reading creates nothing
}

TEST(CliResults, AMissingOrForeignDatabaseIsRefusedByName) {
  auto r = run_vasculab("results --db " + shell_quote((test::scratch_dir() / "none.sqlite").string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--db"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("does not exist"), std::string::npos) << r.err;
  const fs::path text = test::scratch_dir() / "text.sqlite";
  std::ofstream(text) << "not a database but long enough text for SQLite to look at its header bytes";
  r = run_vasculab("results --db " + shell_quote(text.string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("not a results database"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace vasculab
