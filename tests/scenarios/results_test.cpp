// The results database: a session's round trip, query filters and the trend, schema versions
// (newer refused, the file untouched), two connections at once, refused fields, and no column
// for patient data. Expected values come from the sessions the tests store.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <stdlib.h>

#include <algorithm>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/scenarios/results.h"

namespace vasculab {
namespace {

namespace fs = std::filesystem;

SessionRecord sample(const std::string& trainee, const std::string& scenario, const std::string& started_at, double score) {
  SessionRecord s;
  s.trainee = trainee;
  s.scenario_id = scenario;
  s.scenario_title = "Title of " + scenario;
  s.scenario_version = "sha256:0123abcd";
  s.started_at = started_at;
  s.duration_s = 123.25;
  s.seed = 42;
  s.build_id = "vasculab 0.1.0 (test)";
  s.score = score;
  s.all_targets_reached = score >= 50;
  s.journal_path = "/tmp/" + trainee + "-" + started_at + ".vlj";
  s.metrics_json = R"({"procedure_time_s":123.25,"fluoro_time_s":40})";
  s.criteria = {{"procedure_time_s", 123.25, 600, true, 2.0}, {"max_wall_force_N", 0.7, 0.5, false, 1.0}};
  s.targets = {{"left_renal", score >= 50, 80.5}, {"sma", false, 0.0}};
  return s;
}

int64_t sql_int(const fs::path& path, const std::string& sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
  int64_t v = -1;
  if (sqlite3_step(st) == SQLITE_ROW) v = sqlite3_column_int64(st, 0);
  sqlite3_finalize(st);
  sqlite3_close(db);
  return v;
}

void sql_exec(const fs::path& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* err = nullptr;
  ASSERT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err), SQLITE_OK) << (err ? err : "");
  sqlite3_close(db);
}

TEST(ResultsDb, ASessionComesBackFieldForField) {
  const fs::path path = test::scratch_dir() / "round.sqlite";
  auto db = ResultsDb::open(path);
  EXPECT_EQ(db.schema_version(), kResultsSchemaVersion);
  SessionRecord s = sample("t-001", "phantom-renal", "2025-03-01T09:30:00Z", 75.5);
  s.seed = (1ull << 62) + 3;  // a large seed survives BIGINT
  const std::string id = db.record_session(s);
  EXPECT_FALSE(id.empty());
  const auto got = db.query_sessions();
  ASSERT_EQ(got.size(), 1u);
  const auto& g = got[0];
  EXPECT_EQ(g.id, id);
  EXPECT_EQ(g.trainee, s.trainee);
  EXPECT_EQ(g.scenario_id, s.scenario_id);
  EXPECT_EQ(g.scenario_title, s.scenario_title);
  EXPECT_EQ(g.scenario_version, s.scenario_version);
  EXPECT_EQ(g.started_at, s.started_at);
  EXPECT_EQ(g.duration_s, s.duration_s);
  EXPECT_EQ(g.seed, s.seed);
  EXPECT_EQ(g.build_id, s.build_id);
  EXPECT_EQ(g.score, s.score);
  EXPECT_EQ(g.all_targets_reached, s.all_targets_reached);
  EXPECT_EQ(g.journal_path, s.journal_path);
  EXPECT_EQ(g.metrics_json, s.metrics_json);
  ASSERT_EQ(g.criteria.size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(g.criteria[i].criterion, s.criteria[i].criterion);
    EXPECT_EQ(g.criteria[i].value, s.criteria[i].value);
    EXPECT_EQ(g.criteria[i].threshold, s.criteria[i].threshold);
    EXPECT_EQ(g.criteria[i].passed, s.criteria[i].passed);
    EXPECT_EQ(g.criteria[i].weight, s.criteria[i].weight);
  }
  ASSERT_EQ(g.targets.size(), 2u);
  EXPECT_EQ(g.targets[0].name, "left_renal");
  EXPECT_TRUE(g.targets[0].reached);
  EXPECT_EQ(g.targets[0].time_s, 80.5);
  EXPECT_FALSE(g.targets[1].reached);
  // an id given is kept; the same id twice is refused and stores nothing
  s.id = "fixed-id";
  EXPECT_EQ(db.record_session(s), "fixed-id");
  EXPECT_THROW(db.record_session(s), RuntimeError);
  EXPECT_EQ(db.query_sessions().size(), 2u);
  EXPECT_EQ(sql_int(path, "SELECT count(*) FROM session_criteria"), 4);
  // an empty started_at is now, in the stored format
  SessionRecord now = sample("t-001", "phantom-renal", "", 10);
  db.record_session(now);
  const auto all = db.query_sessions();
  ASSERT_EQ(all.size(), 3u);
  EXPECT_EQ(all.back().started_at.size(), 20u);
  EXPECT_EQ(all.back().started_at.back(), 'Z');
}

TEST(ResultsDb, QueriesFilterByTraineeAndScenarioAndProgressHasTheTrend) {
  const fs::path path = test::scratch_dir() / "filters.sqlite";
  auto db = ResultsDb::open(path);
  // stored out of time order on purpose
  db.record_session(sample("anna", "phantom-renal", "2025-03-03T10:00:00Z", 60));
  db.record_session(sample("anna", "phantom-renal", "2025-03-01T10:00:00Z", 30));
  db.record_session(sample("anna", "phantom-arch", "2025-03-02T10:00:00Z", 90));
  db.record_session(sample("ben", "phantom-renal", "2025-03-02T11:00:00Z", 45));
  db.record_session(sample("anna", "phantom-renal", "2025-03-04T10:00:00Z", 55));
  EXPECT_EQ(db.query_sessions().size(), 5u);
  const auto anna = db.query_sessions(std::string("anna"));
  ASSERT_EQ(anna.size(), 4u);
  EXPECT_TRUE(std::is_sorted(anna.begin(), anna.end(),
                             [](const SessionRecord& a, const SessionRecord& b) { return a.started_at < b.started_at; }));
  EXPECT_EQ(db.query_sessions(std::nullopt, std::string("phantom-renal")).size(), 4u);
  EXPECT_EQ(db.query_sessions(std::string("anna"), std::string("phantom-arch")).size(), 1u);
  EXPECT_TRUE(db.query_sessions(std::string("nobody")).empty());
  EXPECT_EQ(db.trainees(), (std::vector<std::string>{"anna", "ben"}));

  const TraineeProgress p = db.trainee_progress("anna");
  ASSERT_EQ(p.sessions.size(), 4u);
  EXPECT_EQ(p.first_score, 30);  // 1 March
  EXPECT_EQ(p.last_score, 55);   // 4 March
  EXPECT_EQ(p.best_score, 90);   // the arch, 2 March
  EXPECT_EQ(p.best_session, p.sessions[1].id);
  const TraineeProgress renal = db.trainee_progress("anna", std::string("phantom-renal"));
  ASSERT_EQ(renal.sessions.size(), 3u);
  EXPECT_EQ(renal.best_score, 60);
  const TraineeProgress none = db.trainee_progress("nobody");
  EXPECT_TRUE(none.sessions.empty());
  EXPECT_EQ(none.best_score, 0);
}

TEST(ResultsDb, ANewerSchemaIsRefusedAndLeftUntouched) {
  const fs::path path = test::scratch_dir() / "newer.sqlite";
  { ResultsDb::open(path).record_session(sample("anna", "phantom-renal", "2025-03-01T10:00:00Z", 50)); }
  sql_exec(path, "UPDATE schema_version SET version = " + std::to_string(kResultsSchemaVersion + 1));
  const std::string e = test::input_error_of([&] { ResultsDb::open(path); });
  EXPECT_NE(e.find(path.string()), std::string::npos) << e;
  EXPECT_NE(e.find("schema version " + std::to_string(kResultsSchemaVersion + 1)), std::string::npos) << e;
  EXPECT_NE(e.find("newer"), std::string::npos) << e;
  EXPECT_EQ(sql_int(path, "SELECT version FROM schema_version"), kResultsSchemaVersion + 1);
  EXPECT_EQ(sql_int(path, "SELECT count(*) FROM sessions"), 1);
}

TEST(ResultsDb, FilesThatAreNotResultsDatabasesAreRefusedByName) {
  const fs::path text = test::scratch_dir() / "text.sqlite";
  std::ofstream(text) << "this is not a database, just some text that is long enough to have a header";
  std::string e = test::input_error_of([&] { ResultsDb::open(text); });
  EXPECT_NE(e.find(text.string()), std::string::npos) << e;
  EXPECT_NE(e.find("not a results database"), std::string::npos) << e;
  const fs::path other = test::scratch_dir() / "other.sqlite";
  sql_exec(other, "CREATE TABLE foo (x INTEGER)");
  e = test::input_error_of([&] { ResultsDb::open(other); });
  EXPECT_NE(e.find("not a vasculab results database"), std::string::npos) << e;
  e = test::input_error_of([&] { ResultsDb::open(test::scratch_dir() / "no" / "db.sqlite"); });
  EXPECT_NE(e.find("does not exist"), std::string::npos) << e;
}

TEST(ResultsDb, TwoConnectionsWriteAtOnceAndSeeEachOther) {
  const fs::path path = test::scratch_dir() / "two.sqlite";
  auto a = ResultsDb::open(path);
  auto b = ResultsDb::open(path);
  a.record_session(sample("anna", "phantom-renal", "2025-03-01T10:00:00Z", 50));
  b.record_session(sample("ben", "phantom-renal", "2025-03-01T11:00:00Z", 60));
  EXPECT_EQ(a.query_sessions().size(), 2u);
  EXPECT_EQ(b.query_sessions().size(), 2u);
  // two threads, each with its own connection (a fresh file: both create the schema at once)
  const fs::path fresh = test::scratch_dir() / "threads.sqlite";
  auto writer = [&](const std::string& trainee) {
    auto db = ResultsDb::open(fresh);
    for (int i = 0; i < 10; ++i)
      db.record_session(sample(trainee, "phantom-renal", "2025-03-0" + std::to_string(1 + i % 9) + "T10:00:00Z", 5.0 * i));
  };
  std::thread t1(writer, "anna"), t2(writer, "ben");
  t1.join();
  t2.join();
  EXPECT_EQ(ResultsDb::open(fresh).query_sessions().size(), 20u);
}

TEST(ResultsDb, BadFieldsAreRefusedByNameAndStoreNothing) {
  const fs::path path = test::scratch_dir() / "bad.sqlite";
  auto db = ResultsDb::open(path);
  auto refused = [&](SessionRecord s) { return test::input_error_of([&] { db.record_session(s); }); };
  SessionRecord s = sample("anna", "phantom-renal", "2025-03-01T10:00:00Z", 50);
  s.trainee = "Anna Smith";
  EXPECT_NE(refused(s).find("session trainee: 'Anna Smith'"), std::string::npos) << refused(s);
  s = sample("anna", "phantom-renal", "2025-03-01T10:00:00Z", 120);
  EXPECT_NE(refused(s).find("session score: 120"), std::string::npos);
  s = sample("anna", "phantom-renal", "1 March 2025", 50);
  EXPECT_NE(refused(s).find("session started_at"), std::string::npos);
  s = sample("anna", "phantom-renal", "2025-13-01T10:00:00Z", 50);
  EXPECT_NE(refused(s).find("YYYY-MM-DDTHH:MM:SSZ"), std::string::npos);
  s = sample("anna", "phantom-renal", "2025-03-01T10:00:00Z", 50);
  s.metrics_json = "[1,2";
  EXPECT_NE(refused(s).find("session metrics_json"), std::string::npos);
  s = sample("anna", "phantom-renal", "2025-03-01T10:00:00Z", 50);
  s.criteria.push_back(s.criteria[0]);
  EXPECT_NE(refused(s).find("appears twice"), std::string::npos);
  s = sample("anna", "phantom-renal", "2025-03-01T10:00:00Z", 50);
  s.duration_s = -1;
  EXPECT_NE(refused(s).find("session duration_s"), std::string::npos);
  EXPECT_TRUE(db.query_sessions().empty());
  EXPECT_EQ(sql_int(path, "SELECT count(*) FROM trainees"), 0);
}

TEST(ResultsDb, NoColumnCanHoldPatientData) {
  const fs::path path = test::scratch_dir() / "columns.sqlite";
  { ResultsDb::open(path); }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db,
                               "SELECT m.name, p.name FROM sqlite_master m JOIN pragma_table_info(m.name) p "
                               "WHERE m.type = 'table'",
                               -1, &st, nullptr),
            SQLITE_OK);
  int columns = 0;
  while (sqlite3_step(st) == SQLITE_ROW) {
    const std::string table = reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
    const std::string column = reinterpret_cast<const char*>(sqlite3_column_text(st, 1));
    for (const char* word : {"patient", "name", "birth", "accession", "institution", "mrn", "dob"})
      EXPECT_EQ(column.find(word), std::string::npos) << table << "." << column;
    ++columns;
  }
  sqlite3_finalize(st);
  sqlite3_close(db);
  EXPECT_GT(columns, 20);
}

TEST(ResultsDb, TheDefaultPathFollowsXdgDataHome) {
  const char* old_xdg = std::getenv("XDG_DATA_HOME");
  const std::string saved = old_xdg ? old_xdg : "";
  ::setenv("XDG_DATA_HOME", "/data/home", 1);
  EXPECT_EQ(default_results_db_path(), fs::path("/data/home/vasculab/results.sqlite"));
  ::unsetenv("XDG_DATA_HOME");
  const char* home = std::getenv("HOME");
  EXPECT_EQ(default_results_db_path(), fs::path(home ? home : ".") / ".local/share/vasculab/results.sqlite");
  if (old_xdg) ::setenv("XDG_DATA_HOME", saved.c_str(), 1);
}

}  // namespace
}  // namespace vasculab
