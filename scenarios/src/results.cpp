#include "vasculab/scenarios/results.h"

#include <sqlite3.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <nlohmann/json.hpp>
#include <random>
#include <set>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"

namespace vasculab {

namespace {

// the migrations, one per schema version: migration[v - 1] takes version v - 1 to v. Plain SQL
// (no SQLite-only types): TEXT, VARCHAR, INTEGER, BIGINT, DOUBLE PRECISION; booleans as 0/1.
const char* const kMigrations[] = {
    // version 1
    R"sql(
CREATE TABLE schema_version (version INTEGER NOT NULL);
CREATE TABLE trainees (
  id VARCHAR(64) PRIMARY KEY,
  first_seen_at VARCHAR(20) NOT NULL);
CREATE TABLE scenarios (
  id VARCHAR(64) NOT NULL,
  version_hash VARCHAR(128) NOT NULL,
  title TEXT NOT NULL,
  PRIMARY KEY (id, version_hash));
CREATE TABLE sessions (
  id VARCHAR(128) PRIMARY KEY,
  trainee_id VARCHAR(64) NOT NULL REFERENCES trainees (id),
  scenario_id VARCHAR(64) NOT NULL,
  scenario_version VARCHAR(128) NOT NULL,
  started_at VARCHAR(20) NOT NULL,
  duration_s DOUBLE PRECISION NOT NULL,
  seed BIGINT NOT NULL,
  build_id TEXT NOT NULL,
  score DOUBLE PRECISION NOT NULL,
  all_targets_reached INTEGER NOT NULL CHECK (all_targets_reached IN (0, 1)),
  journal_path TEXT NOT NULL,
  metrics_json TEXT NOT NULL,
  FOREIGN KEY (scenario_id, scenario_version) REFERENCES scenarios (id, version_hash));
CREATE INDEX sessions_by_trainee ON sessions (trainee_id, started_at);
CREATE INDEX sessions_by_scenario ON sessions (scenario_id, started_at);
CREATE TABLE session_criteria (
  session_id VARCHAR(128) NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
  ordinal INTEGER NOT NULL,
  criterion VARCHAR(64) NOT NULL,
  value DOUBLE PRECISION NOT NULL,
  threshold DOUBLE PRECISION NOT NULL,
  passed INTEGER NOT NULL CHECK (passed IN (0, 1)),
  weight DOUBLE PRECISION NOT NULL,
  PRIMARY KEY (session_id, criterion));
CREATE TABLE session_targets (
  session_id VARCHAR(128) NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
  ordinal INTEGER NOT NULL,
  target VARCHAR(64) NOT NULL,
  reached INTEGER NOT NULL CHECK (reached IN (0, 1)),
  time_s DOUBLE PRECISION,
  PRIMARY KEY (session_id, target));
)sql",
};
constexpr int kMigrationCount = static_cast<int>(sizeof kMigrations / sizeof kMigrations[0]);
static_assert(kMigrationCount == kResultsSchemaVersion, "one migration per schema version");

std::string where(const std::filesystem::path& path) { return "results database " + path.string(); }

[[noreturn]] void sqlite_failed(sqlite3* db, const std::filesystem::path& path, const std::string& doing) {
  const int code = sqlite3_errcode(db);
  const std::string msg = sqlite3_errmsg(db);
  if (code == SQLITE_NOTADB)
    throw InputError(path.string(), "is not a results database (SQLite: " + msg + ")");
  throw RuntimeError(where(path) + ": " + doing + ": SQLite: " + msg);
}

// one prepared statement
class Stmt {
 public:
  Stmt(sqlite3* db, const std::filesystem::path& path, const char* sql) : db_(db), path_(path) {
    if (sqlite3_prepare_v2(db, sql, -1, &s_, nullptr) != SQLITE_OK) sqlite_failed(db, path, "preparing a query");
  }
  ~Stmt() { sqlite3_finalize(s_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  void bind(int i, const std::string& v) { check(sqlite3_bind_text(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT)); }
  void bind(int i, double v) { check(sqlite3_bind_double(s_, i, v)); }
  void bind(int i, int64_t v) { check(sqlite3_bind_int64(s_, i, v)); }
  void bind(int i, const std::optional<std::string>& v) {
    if (v) bind(i, *v);
    else check(sqlite3_bind_null(s_, i));
  }
  void bind_null(int i) { check(sqlite3_bind_null(s_, i)); }
  /// true: a row; false: done
  bool step() {
    const int rc = sqlite3_step(s_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    sqlite_failed(db_, path_, "running a query");
  }
  void reset() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }
  std::string text(int c) const {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s_, c));
    return p ? std::string(p, static_cast<size_t>(sqlite3_column_bytes(s_, c))) : std::string();
  }
  double real(int c) const { return sqlite3_column_double(s_, c); }
  int64_t integer(int c) const { return sqlite3_column_int64(s_, c); }
  bool is_null(int c) const { return sqlite3_column_type(s_, c) == SQLITE_NULL; }

 private:
  void check(int rc) {
    if (rc != SQLITE_OK) sqlite_failed(db_, path_, "binding a value");
  }
  sqlite3* db_;
  const std::filesystem::path& path_;
  sqlite3_stmt* s_ = nullptr;
};

void exec(sqlite3* db, const std::filesystem::path& path, const char* sql, const std::string& doing) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    sqlite3_free(err);
    sqlite_failed(db, path, doing);
  }
}

// rolls back unless committed
class Transaction {
 public:
  Transaction(sqlite3* db, const std::filesystem::path& path) : db_(db), path_(path) {
    exec(db, path, "BEGIN IMMEDIATE", "starting a transaction");
  }
  ~Transaction() {
    if (!done_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  void commit() {
    exec(db_, path_, "COMMIT", "committing");
    done_ = true;
  }

 private:
  sqlite3* db_;
  const std::filesystem::path& path_;
  bool done_ = false;
};

bool plain_id(const std::string& s, size_t max) {
  if (s.empty() || s.size() > max) return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' || c == '-';
  });
}

// "YYYY-MM-DDTHH:MM:SSZ" with fields in range (so that text order is time order)
bool iso_utc(const std::string& s) {
  if (s.size() != 20) return false;
  const char* pat = "dddd-dd-ddTdd:dd:ddZ";
  for (size_t i = 0; i < 20; ++i)
    if (pat[i] == 'd' ? !(s[i] >= '0' && s[i] <= '9') : s[i] != pat[i]) return false;
  auto num = [&](size_t at, size_t n) { return std::atoi(s.substr(at, n).c_str()); };
  return num(5, 2) >= 1 && num(5, 2) <= 12 && num(8, 2) >= 1 && num(8, 2) <= 31 && num(11, 2) <= 23 &&
         num(14, 2) <= 59 && num(17, 2) <= 60;
}

void validate(const SessionRecord& s) {
  const std::string alphabet = "1-64 characters of A-Z a-z 0-9 . _ - (a pseudonymous id, never a name)";
  if (!plain_id(s.trainee, 64)) throw InputError("session trainee", "'" + s.trainee + "'; accepted: " + alphabet);
  if (!plain_id(s.scenario_id, 64))
    throw InputError("session scenario_id", "'" + s.scenario_id + "'; accepted: 1-64 characters of A-Z a-z 0-9 . _ -");
  if (!s.id.empty() && !plain_id(s.id, 128))
    throw InputError("session id", "'" + s.id + "'; accepted: empty (made up) or 1-128 characters of A-Z a-z 0-9 . _ -");
  if (s.scenario_version.empty() || s.scenario_version.size() > 128)
    throw InputError("session scenario_version", "'" + s.scenario_version + "'; accepted: 1-128 characters (a content hash)");
  if (!s.started_at.empty() && !iso_utc(s.started_at))
    throw InputError("session started_at", "'" + s.started_at + "'; accepted: UTC as YYYY-MM-DDTHH:MM:SSZ, or empty (now)");
  if (!std::isfinite(s.duration_s) || s.duration_s < 0)
    throw InputError("session duration_s", format_number(s.duration_s) + "; accepted: a finite number >= 0");
  if (!std::isfinite(s.score) || s.score < 0 || s.score > 100)
    throw InputError("session score", format_number(s.score) + "; accepted: 0 to 100");
  if (s.seed > static_cast<uint64_t>(INT64_MAX))
    throw InputError("session seed", std::to_string(s.seed) + "; accepted: below 2^63");
  const auto metrics = nlohmann::json::parse(s.metrics_json, nullptr, false);
  if (metrics.is_discarded() || !metrics.is_object())
    throw InputError("session metrics_json", "not a JSON object; accepted: the text of metrics.json, or {}");
  std::set<std::string> seen;
  for (size_t i = 0; i < s.criteria.size(); ++i) {
    const auto& c = s.criteria[i];
    const std::string field = "session criteria/" + std::to_string(i);
    if (!plain_id(c.criterion, 64)) throw InputError(field + "/criterion", "'" + c.criterion + "'; accepted: 1-64 of A-Z a-z 0-9 . _ -");
    if (!seen.insert(c.criterion).second) throw InputError(field + "/criterion", "'" + c.criterion + "' appears twice");
    if (!std::isfinite(c.value) || !std::isfinite(c.threshold) || !std::isfinite(c.weight) || c.weight < 0)
      throw InputError(field, "value " + format_number(c.value) + ", threshold " + format_number(c.threshold) + ", weight " +
                                  format_number(c.weight) + "; accepted: finite numbers, weight >= 0");
  }
  seen.clear();
  for (size_t i = 0; i < s.targets.size(); ++i) {
    const auto& t = s.targets[i];
    const std::string field = "session targets/" + std::to_string(i);
    if (t.name.empty() || t.name.size() > 64) throw InputError(field + "/name", "'" + t.name + "'; accepted: 1-64 characters");
    if (!seen.insert(t.name).second) throw InputError(field + "/name", "'" + t.name + "' appears twice");
    if (t.reached && (!std::isfinite(t.time_s) || t.time_s < 0))
      throw InputError(field + "/time_s", format_number(t.time_s) + "; accepted: a finite time >= 0 when reached");
  }
}

std::string make_session_id(const SessionRecord& s, const std::string& started_at) {
  // 20250102T030405Z-<seed>-<4 random hex digits>
  std::string compact;
  for (char c : started_at)
    if (c != '-' && c != ':') compact.push_back(c);
  std::random_device rd;
  char tail[16];
  std::snprintf(tail, sizeof tail, "%04x", static_cast<unsigned>(rd() & 0xffffu));
  return compact + "-" + std::to_string(s.seed) + "-" + tail;
}

}  // namespace

std::filesystem::path default_results_db_path() {
  const char* xdg = std::getenv("XDG_DATA_HOME");
  if (xdg && *xdg && std::filesystem::path(xdg).is_absolute())
    return std::filesystem::path(xdg) / "vasculab" / "results.sqlite";
  const char* home = std::getenv("HOME");
  return std::filesystem::path(home && *home ? home : ".") / ".local" / "share" / "vasculab" / "results.sqlite";
}

std::string utc_now_iso8601() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char b[32];
  std::strftime(b, sizeof b, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return b;
}

ResultsDb ResultsDb::open(const std::filesystem::path& path) {
  const std::filesystem::path folder = path.parent_path().empty() ? std::filesystem::path(".") : path.parent_path();
  std::error_code ec;
  if (!std::filesystem::is_directory(folder, ec))
    throw InputError(path.string(), "cannot open the results database: the folder " + folder.string() + " does not exist");
  if (std::filesystem::is_directory(path, ec)) throw InputError(path.string(), "is a folder, not a results database");
  sqlite3* raw = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &raw, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr);
  ResultsDb db(path, raw);  // closes raw on any throw below
  if (rc != SQLITE_OK) sqlite_failed(raw, path, "opening");
  sqlite3_busy_timeout(raw, 5000);
  exec(raw, path, "PRAGMA foreign_keys = ON", "enabling foreign keys");
  // write-ahead log: readers and a writer in other processes do not block each other
  exec(raw, path, "PRAGMA journal_mode = WAL", "setting the journal mode");
  Transaction tx(raw, db.path_);
  int version = 0;
  {
    Stmt has(raw, db.path_, "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = 'schema_version'");
    has.step();
    if (has.integer(0) == 1) {
      Stmt v(raw, db.path_, "SELECT max(version) FROM schema_version");
      v.step();
      version = static_cast<int>(v.integer(0));
    } else {
      Stmt any(raw, db.path_, "SELECT count(*) FROM sqlite_master");
      any.step();
      if (any.integer(0) != 0)
        throw InputError(path.string(), "is an SQLite database but not a vasculab results database (no schema_version table)");
    }
  }
  if (version > kResultsSchemaVersion)
    throw InputError(path.string(), "results database schema version " + std::to_string(version) +
                                        " is newer than this build's (" + std::to_string(kResultsSchemaVersion) +
                                        "); update vasculab to use it (the file is left untouched)");
  if (version < kResultsSchemaVersion) {
    for (int v = version + 1; v <= kResultsSchemaVersion; ++v)
      exec(raw, path, kMigrations[v - 1], "migrating to schema version " + std::to_string(v));
    exec(raw, path, "DELETE FROM schema_version", "updating schema_version");
    Stmt set(raw, db.path_, "INSERT INTO schema_version (version) VALUES (?1)");
    set.bind(1, int64_t{kResultsSchemaVersion});
    set.step();
  }
  tx.commit();
  return db;
}

ResultsDb::ResultsDb(ResultsDb&& other) noexcept : path_(std::move(other.path_)), db_(other.db_) { other.db_ = nullptr; }

ResultsDb& ResultsDb::operator=(ResultsDb&& other) noexcept {
  if (this != &other) {
    if (db_) sqlite3_close_v2(db_);
    path_ = std::move(other.path_);
    db_ = other.db_;
    other.db_ = nullptr;
  }
  return *this;
}

ResultsDb::~ResultsDb() {
  if (db_) sqlite3_close_v2(db_);
}

int ResultsDb::schema_version() const {
  Stmt v(db_, path_, "SELECT max(version) FROM schema_version");
  v.step();
  return static_cast<int>(v.integer(0));
}

std::string ResultsDb::record_session(const SessionRecord& session) {
  validate(session);
  const std::string started = session.started_at.empty() ? utc_now_iso8601() : session.started_at;
  const std::string id = session.id.empty() ? make_session_id(session, started) : session.id;
  Transaction tx(db_, path_);
  {
    Stmt t(db_, path_, "INSERT INTO trainees (id, first_seen_at) VALUES (?1, ?2) ON CONFLICT (id) DO NOTHING");
    t.bind(1, session.trainee);
    t.bind(2, started);
    t.step();
  }
  {
    Stmt s(db_, path_,
           "INSERT INTO scenarios (id, version_hash, title) VALUES (?1, ?2, ?3) "
           "ON CONFLICT (id, version_hash) DO UPDATE SET title = excluded.title");
    s.bind(1, session.scenario_id);
    s.bind(2, session.scenario_version);
    s.bind(3, session.scenario_title);
    s.step();
  }
  {
    Stmt s(db_, path_,
           "INSERT INTO sessions (id, trainee_id, scenario_id, scenario_version, started_at, duration_s, seed, build_id, "
           "score, all_targets_reached, journal_path, metrics_json) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)");
    s.bind(1, id);
    s.bind(2, session.trainee);
    s.bind(3, session.scenario_id);
    s.bind(4, session.scenario_version);
    s.bind(5, started);
    s.bind(6, session.duration_s);
    s.bind(7, static_cast<int64_t>(session.seed));
    s.bind(8, session.build_id);
    s.bind(9, session.score);
    s.bind(10, int64_t{session.all_targets_reached ? 1 : 0});
    s.bind(11, session.journal_path);
    s.bind(12, session.metrics_json);
    s.step();
  }
  {
    Stmt c(db_, path_,
           "INSERT INTO session_criteria (session_id, ordinal, criterion, value, threshold, passed, weight) "
           "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)");
    for (size_t i = 0; i < session.criteria.size(); ++i) {
      const auto& k = session.criteria[i];
      c.reset();
      c.bind(1, id);
      c.bind(2, static_cast<int64_t>(i));
      c.bind(3, k.criterion);
      c.bind(4, k.value);
      c.bind(5, k.threshold);
      c.bind(6, int64_t{k.passed ? 1 : 0});
      c.bind(7, k.weight);
      c.step();
    }
  }
  {
    Stmt t(db_, path_,
           "INSERT INTO session_targets (session_id, ordinal, target, reached, time_s) VALUES (?1, ?2, ?3, ?4, ?5)");
    for (size_t i = 0; i < session.targets.size(); ++i) {
      const auto& k = session.targets[i];
      t.reset();
      t.bind(1, id);
      t.bind(2, static_cast<int64_t>(i));
      t.bind(3, k.name);
      t.bind(4, int64_t{k.reached ? 1 : 0});
      if (k.reached) t.bind(5, k.time_s);
      else t.bind_null(5);
      t.step();
    }
  }
  tx.commit();
  return id;
}

std::vector<SessionRecord> ResultsDb::query_sessions(const std::optional<std::string>& trainee,
                                                     const std::optional<std::string>& scenario_id) const {
  std::vector<SessionRecord> out;
  Stmt q(db_, path_,
         "SELECT s.id, s.trainee_id, s.scenario_id, sc.title, s.scenario_version, s.started_at, s.duration_s, s.seed, "
         "s.build_id, s.score, s.all_targets_reached, s.journal_path, s.metrics_json FROM sessions s "
         "JOIN scenarios sc ON sc.id = s.scenario_id AND sc.version_hash = s.scenario_version "
         "WHERE (?1 IS NULL OR s.trainee_id = ?1) AND (?2 IS NULL OR s.scenario_id = ?2) ORDER BY s.started_at, s.id");
  q.bind(1, trainee);
  q.bind(2, scenario_id);
  while (q.step()) {
    SessionRecord r;
    r.id = q.text(0);
    r.trainee = q.text(1);
    r.scenario_id = q.text(2);
    r.scenario_title = q.text(3);
    r.scenario_version = q.text(4);
    r.started_at = q.text(5);
    r.duration_s = q.real(6);
    r.seed = static_cast<uint64_t>(q.integer(7));
    r.build_id = q.text(8);
    r.score = q.real(9);
    r.all_targets_reached = q.integer(10) != 0;
    r.journal_path = q.text(11);
    r.metrics_json = q.text(12);
    out.push_back(std::move(r));
  }
  Stmt c(db_, path_,
         "SELECT criterion, value, threshold, passed, weight FROM session_criteria WHERE session_id = ?1 ORDER BY ordinal");
  Stmt t(db_, path_, "SELECT target, reached, time_s FROM session_targets WHERE session_id = ?1 ORDER BY ordinal");
  for (auto& r : out) {
    c.reset();
    c.bind(1, r.id);
    while (c.step()) r.criteria.push_back({c.text(0), c.real(1), c.real(2), c.integer(3) != 0, c.real(4)});
    t.reset();
    t.bind(1, r.id);
    while (t.step()) r.targets.push_back({t.text(0), t.integer(1) != 0, t.is_null(2) ? 0.0 : t.real(2)});
  }
  return out;
}

TraineeProgress ResultsDb::trainee_progress(const std::string& trainee, const std::optional<std::string>& scenario_id) const {
  TraineeProgress p;
  p.trainee = trainee;
  p.sessions = query_sessions(trainee, scenario_id);
  if (p.sessions.empty()) return p;
  p.first_score = p.sessions.front().score;
  p.last_score = p.sessions.back().score;
  p.best_score = p.sessions.front().score;
  p.best_session = p.sessions.front().id;
  for (const auto& s : p.sessions)
    if (s.score > p.best_score) {
      p.best_score = s.score;
      p.best_session = s.id;
    }
  return p;
}

std::vector<std::string> ResultsDb::trainees() const {
  std::vector<std::string> out;
  Stmt q(db_, path_, "SELECT DISTINCT trainee_id FROM sessions ORDER BY trainee_id");
  while (q.step()) out.push_back(q.text(0));
  return out;
}

}  // namespace vasculab
