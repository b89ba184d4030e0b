#pragma once
// A session's journal (issue 11 "Recording"): what the session writes into the journal file
// (journal.h) so that `vasculab replay` can rerun it bit for bit: a header naming the scenario
// and the run, every step's instrument inputs, the session actions, the events, and a hash of the
// simulation state every 100 ms. Record types (journal type numbers >= 16) and payloads are
// documented in scenarios/JOURNAL.md, "Session records".
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "vasculab/scenarios/journal.h"
#include "vasculab/scenarios/session.h"

namespace vasculab {

/// The session's record types.
enum SessionRecordType : uint8_t {
  kRecordInputs = 16,    ///< one step's instrument inputs (per rod: modes, targets, speeds)
  kRecordActions = 17,   ///< the session actions issued before a step
  kRecordStateHash = 18, ///< SHA-256 of the simulation state after a step, with the step number
  kRecordEvent = 19,     ///< a session event (kind, index, value), for people and reports
};

/// What the header record says (JSON text in the journal).
struct SessionJournalHeader {
  std::string scenario_dir;       ///< absolute
  std::string scenario_id;
  std::string scenario_sha256;    ///< of scenario.json's bytes
  std::string bundle_manifest_sha256;  ///< of the bundle's manifest.json (the patient model)
  std::string build;              ///< the program's build id (replay on the same build is bit-identical)
  std::string trainee;
  std::string driver;             ///< "script FILE" or "device SPEC"
  uint64_t seed = 0;
  double dt_s = 1e-3;
  int hash_every_steps = 100;
};
std::string session_header_json(const SessionJournalHeader& h);
/// Parses the header's JSON; InputError(source, ...) naming the field otherwise.
SessionJournalHeader parse_session_header(const std::string& json_text, const std::string& source);

/// The program's build id: the compiler, the build type and the source revision when known.
std::string vasculab_build_id();

/// Writes a session into a journal as it runs (a SessionObserver): inputs every step, actions
/// and events when they happen, a state hash every hash_every_steps steps. No allocation per step
/// besides the hash's serialisation every 100 ms.
class SessionRecorder final : public SessionObserver {
 public:
  /// Opens `path` (refusing an existing file) with the header; starts the journal's flusher.
  SessionRecorder(const std::filesystem::path& path, const SessionJournalHeader& header);
  void on_step(const SessionModel& model, const SessionControls& controls, const SessionState& state) override;
  /// Writes the end record (its payload `summary_json`) and closes; false when the journal failed
  /// (error() says why).
  bool finish(const SessionState& state, const std::string& summary_json);
  bool ok() const { return journal_.ok(); }
  std::string error() const { return journal_.error(); }

 private:
  JournalWriter journal_;
  int hash_every_ = 100;
  size_t events_seen_ = 0;
  std::vector<uint8_t> buf_;
};

/// SHA-256 of a state's simulation part (save_state's bytes).
std::array<uint8_t, 32> session_state_hash(const SessionState& state);

/// What a replay found.
struct ReplayResult {
  SessionJournalHeader header;
  std::string journal_stop;        ///< why reading stopped ("end record", "torn tail", ...)
  std::string journal_message;
  bool journal_clean = false;      ///< no corrupt record
  int64_t steps = 0;               ///< steps replayed
  int64_t hashes_checked = 0, hashes_matched = 0;
  int64_t first_mismatch_step = -1;
  double time_s = 0.0;             ///< simulated time reached
  bool ended = false;              ///< the journal had its end record
  std::string end_summary;         ///< the end record's payload
};

/// Reruns a journal from its inputs on `model` (the session model rebuilt from the header's
/// scenario): each recorded step's actions and inputs are applied and every recorded state hash
/// is compared. `state` ends as the replayed session's. Stops at the last sound record.
/// `observer` (may be null) sees every replayed step (its controls carry the step's actions).
ReplayResult replay_session(const SessionModel& model, const JournalReadResult& journal, SessionState& state,
                            SessionObserver* observer = nullptr);

}  // namespace vasculab
