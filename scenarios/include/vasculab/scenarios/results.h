#pragma once
// The results database (issue 11, "Results"): every finished session, its trainee, scenario,
// score, per-criterion and per-target results, in SQLite. The schema (scenarios/RESULTS.md) uses
// plain SQL types only, so that it can move to PostgreSQL; it has no column for patient data, and
// trainees are pseudonymous ids. Times are UTC ISO-8601 text, durations seconds.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

struct sqlite3;

namespace vasculab {

/// The schema version this build creates and reads (RESULTS.md lists each version's migration).
inline constexpr int kResultsSchemaVersion = 1;

/// One scoring criterion of a session: its measured value against the scenario's threshold.
struct CriterionResult {
  std::string criterion;   ///< e.g. "procedure_time_s", "max_wall_force_N" (names from FORMAT.md)
  double value = 0.0;      ///< the measured value, in the criterion's unit
  double threshold = 0.0;  ///< the scenario's threshold, same unit
  bool passed = false;
  double weight = 1.0;     ///< the criterion's weight in the score, >= 0
};

/// One named target of a session.
struct TargetResult {
  std::string name;
  bool reached = false;
  double time_s = 0.0;  ///< time to reach it from the session's start, s (ignored when not reached)
};

/// A finished session as stored (record_session) and read back (query_sessions).
struct SessionRecord {
  std::string id;               ///< unique; empty: record_session makes one from started_at and the seed
  std::string trainee;          ///< pseudonymous trainee id: 1-64 of A-Z a-z 0-9 . _ -
  std::string scenario_id;      ///< the scenario's id (same alphabet)
  std::string scenario_title;   ///< its title (free text)
  std::string scenario_version; ///< a hash of the scenario's content (any non-empty text)
  std::string started_at;       ///< UTC, "YYYY-MM-DDTHH:MM:SSZ" (whole seconds: text order is time order); empty: now
  double duration_s = 0.0;      ///< simulated procedure time, s, >= 0
  uint64_t seed = 0;            ///< the session's seed, < 2^63
  std::string build_id;         ///< the vasculab build that ran it (version, git hash)
  double score = 0.0;           ///< 0..100
  bool all_targets_reached = false;
  std::string journal_path;     ///< the session's journal (may be empty)
  std::string metrics_json = "{}";  ///< the session's metrics.json text (a JSON object)
  std::vector<CriterionResult> criteria;
  std::vector<TargetResult> targets;
};

/// A trainee's sessions in time order and the trend over them.
struct TraineeProgress {
  std::string trainee;
  std::vector<SessionRecord> sessions;  ///< oldest first
  double first_score = 0.0, last_score = 0.0, best_score = 0.0;  ///< 0 when there are none
  std::string best_session;  ///< id of the (first) best-scoring session
};

/// An open results database. Safe for several processes at once (SQLite's write-ahead log and a
/// 5 s busy timeout); one object is for one thread.
class ResultsDb {
 public:
  /// Opens `path`, creating it with the current schema when missing (its folder must exist) and
  /// migrating an older schema in one transaction. Throws InputError naming the file when its
  /// schema version is newer than kResultsSchemaVersion or it is not a results database;
  /// RuntimeError naming it when SQLite fails.
  static ResultsDb open(const std::filesystem::path& path);
  ResultsDb(ResultsDb&& other) noexcept;
  ResultsDb& operator=(ResultsDb&& other) noexcept;
  ~ResultsDb();

  /// Stores `session` (its trainee and scenario rows too) in one transaction and returns its id.
  /// Throws InputError naming the field when a field is out of range (a bad id, time, score,
  /// JSON), and RuntimeError when SQLite fails (an existing id included); nothing is stored then.
  std::string record_session(const SessionRecord& session);

  /// The sessions of `trainee` and/or `scenario_id` (all when both are empty), oldest first, with
  /// their criteria and targets.
  std::vector<SessionRecord> query_sessions(const std::optional<std::string>& trainee = std::nullopt,
                                            const std::optional<std::string>& scenario_id = std::nullopt) const;

  /// `trainee`'s sessions (of `scenario_id` only, when given) and the trend: first, last and best
  /// score.
  TraineeProgress trainee_progress(const std::string& trainee,
                                   const std::optional<std::string>& scenario_id = std::nullopt) const;

  /// The trainee ids with at least one session, sorted.
  std::vector<std::string> trainees() const;

  /// The schema version stored in the file.
  int schema_version() const;
  const std::filesystem::path& path() const { return path_; }

 private:
  ResultsDb(std::filesystem::path path, sqlite3* db) : path_(std::move(path)), db_(db) {}
  std::filesystem::path path_;
  sqlite3* db_ = nullptr;
};

/// The default database: $XDG_DATA_HOME/vasculab/results.sqlite, else
/// $HOME/.local/share/vasculab/results.sqlite. Only computes the path; creates nothing.
std::filesystem::path default_results_db_path();

/// The current UTC time as "YYYY-MM-DDTHH:MM:SSZ".
std::string utc_now_iso8601();

}  // namespace vasculab
