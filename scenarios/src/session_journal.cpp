// A session's records in its journal, and the replay that checks them (session_journal.h).
#include "vasculab/scenarios/session_journal.h"

#include <cstring>
#include <nlohmann/json.hpp>

#include "vasculab/common/error.h"
#include "vasculab/common/hash.h"
#include "vasculab/simulator/sim_state_io.h"

namespace vasculab {

namespace {

using Json = nlohmann::json;

// little-endian writers and readers over a byte vector (the host is little-endian: x86-64/arm64)
template <class T>
void put(std::vector<uint8_t>& b, T v) {
  const size_t at = b.size();
  b.resize(at + sizeof(T));
  std::memcpy(b.data() + at, &v, sizeof(T));
}

class Cursor {
 public:
  Cursor(const std::vector<uint8_t>& b, const char* what) : b_(b), what_(what) {}
  template <class T>
  T get() {
    if (at_ + sizeof(T) > b_.size()) throw InputError("journal", std::string("a ") + what_ + " record is shorter than its layout");
    T v;
    std::memcpy(&v, b_.data() + at_, sizeof(T));
    at_ += sizeof(T);
    return v;
  }
  std::string bytes(size_t n) {
    if (at_ + n > b_.size()) throw InputError("journal", std::string("a ") + what_ + " record is shorter than its layout");
    std::string s(reinterpret_cast<const char*>(b_.data() + at_), n);
    at_ += n;
    return s;
  }

 private:
  const std::vector<uint8_t>& b_;
  const char* what_;
  size_t at_ = 0;
};

int64_t micros(double t_s) { return static_cast<int64_t>(std::llround(t_s * 1e6)); }

void encode_inputs(const Inputs& in, std::vector<uint8_t>& b) {
  b.clear();
  put<uint8_t>(b, static_cast<uint8_t>(in.instruments.size()));
  for (const InstrumentInput& u : in.instruments) {
    put<uint8_t>(b, static_cast<uint8_t>(u.depth_mode));
    put<double>(b, u.depth_mm);
    put<double>(b, u.depth_speed_mm_per_s);
    put<uint8_t>(b, static_cast<uint8_t>(u.roll_mode));
    put<double>(b, u.roll_rad);
    put<double>(b, u.roll_speed_rad_per_s);
  }
}

void decode_inputs(const std::vector<uint8_t>& b, Inputs& in) {
  Cursor c(b, "inputs");
  const size_t n = c.get<uint8_t>();
  if (n != in.instruments.size())
    throw InputError("journal", "an inputs record for " + std::to_string(n) + " instruments; the scenario has " + std::to_string(in.instruments.size()));
  for (InstrumentInput& u : in.instruments) {
    u.depth_mode = static_cast<InstrumentInput::Mode>(c.get<uint8_t>());
    u.depth_mm = c.get<double>();
    u.depth_speed_mm_per_s = c.get<double>();
    u.roll_mode = static_cast<InstrumentInput::Mode>(c.get<uint8_t>());
    u.roll_rad = c.get<double>();
    u.roll_speed_rad_per_s = c.get<double>();
  }
}

bool has_actions(const ScriptActions& a) {
  return a.fluoro >= 0 || a.inject_ml > 0.0 || !a.carm.empty() || a.carm_angles || a.select >= 0;
}

void encode_actions(const ScriptActions& a, std::vector<uint8_t>& b) {
  b.clear();
  put<int8_t>(b, static_cast<int8_t>(a.fluoro));
  put<double>(b, a.inject_ml);
  put<double>(b, a.inject_ml_per_s);
  put<uint8_t>(b, a.carm_angles ? 1 : 0);
  put<double>(b, a.carm_lao_deg);
  put<double>(b, a.carm_cranial_deg);
  put<int32_t>(b, a.select);
  put<uint16_t>(b, static_cast<uint16_t>(a.carm.size()));
  b.insert(b.end(), a.carm.begin(), a.carm.end());
}

void decode_actions(const std::vector<uint8_t>& b, ScriptActions& a) {
  Cursor c(b, "actions");
  a = ScriptActions{};
  a.fluoro = c.get<int8_t>();
  a.inject_ml = c.get<double>();
  a.inject_ml_per_s = c.get<double>();
  a.carm_angles = c.get<uint8_t>() != 0;
  a.carm_lao_deg = c.get<double>();
  a.carm_cranial_deg = c.get<double>();
  a.select = c.get<int32_t>();
  a.carm = c.bytes(c.get<uint16_t>());
}

}  // namespace

std::string session_header_json(const SessionJournalHeader& h) {
  const Json j = {{"format", "vasculab-session-journal"},
                  {"format_version", 1},
                  {"scenario_dir", h.scenario_dir},
                  {"scenario_id", h.scenario_id},
                  {"scenario_sha256", h.scenario_sha256},
                  {"bundle_manifest_sha256", h.bundle_manifest_sha256},
                  {"build", h.build},
                  {"trainee", h.trainee},
                  {"driver", h.driver},
                  {"seed", h.seed},
                  {"dt_s", h.dt_s},
                  {"hash_every_steps", h.hash_every_steps}};
  return j.dump();
}

SessionJournalHeader parse_session_header(const std::string& text, const std::string& source) {
  Json j;
  try {
    j = Json::parse(text);
  } catch (const Json::parse_error& e) {
    throw InputError(source, std::string("the header record is not JSON: ") + e.what());
  }
  if (!j.is_object() || j.value("format", "") != "vasculab-session-journal")
    throw InputError(source, "the header record is not a vasculab-session-journal header");
  if (j.value("format_version", 0) != 1)
    throw InputError(source, "header format_version " + j.value("format_version", Json()).dump() + "; accepted: 1");
  SessionJournalHeader h;
  try {
    h.scenario_dir = j.at("scenario_dir").get<std::string>();
    h.scenario_id = j.at("scenario_id").get<std::string>();
    h.scenario_sha256 = j.at("scenario_sha256").get<std::string>();
    h.bundle_manifest_sha256 = j.at("bundle_manifest_sha256").get<std::string>();
    h.build = j.at("build").get<std::string>();
    h.trainee = j.at("trainee").get<std::string>();
    h.driver = j.at("driver").get<std::string>();
    h.seed = j.at("seed").get<uint64_t>();
    h.dt_s = j.at("dt_s").get<double>();
    h.hash_every_steps = j.at("hash_every_steps").get<int>();
  } catch (const Json::exception& e) {
    throw InputError(source, std::string("the header record lacks a field or has a wrong type: ") + e.what());
  }
  if (h.hash_every_steps < 1) throw InputError(source, "header hash_every_steps must be >= 1");
  return h;
}

std::string vasculab_build_id() {
  std::string id = "vasculab";
#ifdef VASCULAB_SOURCE_REVISION
  id += " " VASCULAB_SOURCE_REVISION;
#endif
#if defined(__clang__)
  id += " clang " __clang_version__;
#elif defined(__GNUC__)
  id += " gcc " __VERSION__;
#endif
#ifdef NDEBUG
  id += " release";
#else
  id += " debug";
#endif
  id += " " __DATE__;
  return id;
}

std::array<uint8_t, 32> session_state_hash(const SessionState& state) {
  const std::string bytes = save_state(state.sim);
  return sha256_digest(bytes.data(), bytes.size());
}

SessionRecorder::SessionRecorder(const std::filesystem::path& path, const SessionJournalHeader& header)
    : hash_every_(header.hash_every_steps) {
  journal_.open(path, session_header_json(header));
  journal_.start_flusher();
  buf_.reserve(1024);
}

void SessionRecorder::on_step(const SessionModel& /*model*/, const SessionControls& controls, const SessionState& s) {
  // the step just taken ran at time (s.time_s - dt): actions first, then its inputs
  const int64_t t = micros(s.time_s);
  if (has_actions(controls.actions)) {
    encode_actions(controls.actions, buf_);
    journal_.append(kRecordActions, t, buf_.data(), buf_.size());
  }
  encode_inputs(s.inputs, buf_);
  journal_.append(kRecordInputs, t, buf_.data(), buf_.size());
  for (; events_seen_ < s.events.size(); ++events_seen_) {
    const SessionEvent& e = s.events[events_seen_];
    buf_.clear();
    put<uint8_t>(buf_, static_cast<uint8_t>(e.kind));
    put<int32_t>(buf_, e.index);
    put<double>(buf_, e.value);
    journal_.append(kRecordEvent, micros(e.time_s), buf_.data(), buf_.size());
  }
  if (s.steps % hash_every_ == 0) {
    const std::array<uint8_t, 32> h = session_state_hash(s);
    buf_.clear();
    put<int64_t>(buf_, s.steps);
    buf_.insert(buf_.end(), h.begin(), h.end());
    journal_.append(kRecordStateHash, t, buf_.data(), buf_.size());
  }
}

bool SessionRecorder::finish(const SessionState& state, const std::string& summary_json) {
  return journal_.close(micros(state.time_s), summary_json.data(), summary_json.size());
}

ReplayResult replay_session(const SessionModel& m, const JournalReadResult& journal, SessionState& s, SessionObserver* observer) {
  SessionControls seen;
  ReplayResult r;
  r.journal_stop = journal_stop_name(journal.stop);
  r.journal_message = journal.message;
  r.journal_clean = journal.clean();
  if (journal.records.empty() || journal.records.front().type != kJournalHeader)
    throw InputError("journal", "has no header record");
  r.header = parse_session_header(journal.records.front().payload_string(), "journal header");
  ScriptActions pending;
  bool have_actions = false;
  for (size_t i = 1; i < journal.records.size(); ++i) {
    const JournalRecord& rec = journal.records[i];
    switch (rec.type) {
      case kRecordActions:
        decode_actions(rec.payload, pending);
        have_actions = true;
        break;
      case kRecordInputs: {
        seen.actions = have_actions ? pending : ScriptActions{};
        apply_session_actions(m, seen.actions, s);
        have_actions = false;
        decode_inputs(rec.payload, s.inputs);
        advance_session(m, s);
        ++r.steps;
        if (observer) observer->on_step(m, seen, s);
        break;
      }
      case kRecordStateHash: {
        Cursor c(rec.payload, "state hash");
        const int64_t step = c.get<int64_t>();
        const std::string want = c.bytes(32);
        if (step != s.steps) break;  // a hash the replay has not reached (a torn run): not checked
        const std::array<uint8_t, 32> got = session_state_hash(s);
        ++r.hashes_checked;
        if (std::memcmp(got.data(), want.data(), 32) == 0) {
          ++r.hashes_matched;
        } else if (r.first_mismatch_step < 0) {
          r.first_mismatch_step = step;
        }
        break;
      }
      case kJournalEnd:
        r.ended = true;
        r.end_summary = rec.payload_string();
        break;
      default:
        break;  // events: for people
    }
  }
  r.time_s = s.time_s;
  return r;
}

}  // namespace vasculab
