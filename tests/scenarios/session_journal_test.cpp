// A recorded session replays bit for bit from its journal; a journal cut short (a killed run)
// replays up to its last sound record; an altered input is caught by the next state hash.
#include "vasculab/scenarios/session_journal.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/simulator/sim_state_io.h"

namespace vasculab {
namespace {

using Eigen::Vector3d;

// a straight tube along z (radius 5 mm, 1 mm voxels) with a wire entering at its bottom
struct TubeScene {
  VesselModel vessel;
  Centreline centreline;
};
const TubeScene& tube() {
  static const TubeScene t = [] {
    TubeScene s;
    ImageGeometry g;
    g.size = {24, 24, 160};
    g.origin_mm = Vector3d(-11.5, -11.5, -5.0);
    Image<float> sdf(g);
    for (int64_t k = 0; k < g.size[2]; ++k)
      for (int64_t j = 0; j < g.size[1]; ++j)
        for (int64_t i = 0; i < g.size[0]; ++i) {
          const Vector3d p = g.index_to_physical(Vector3d(i, j, k));
          sdf.at(i, j, k) = static_cast<float>(std::hypot(p.x(), p.y()) - 5.0);
        }
    s.vessel = vessel_model_from_sdf(sdf);
    std::vector<int32_t> ids;
    for (int z = 0; z <= 150; z += 10) ids.push_back(s.centreline.add_node(Vector3d(0, 0, z), 5.0));
    s.centreline.add_branch("tube", ids);
    return s;
  }();
  return t;
}

SessionModel tube_model() {
  Scenario scn;
  scn.id = "tube";
  scn.instruments.push_back(ScenarioInstrument{"glidewire-035-angled", "wire", "", 20.0});
  scn.access.point_mm = Vector3d(0, 0, 2);
  scn.access.direction = Vector3d(0, 0, 1);
  scn.targets.push_back(ScenarioTarget{"top", Vector3d(0, 0, 100), 3.0, "tube"});
  scn.task.goals.push_back(ScenarioGoal{"top", "wire"});
  const std::vector<InstrumentSpec> specs = {read_instrument(test::source_dir() / "scenarios" / "instruments" / "glidewire-035-angled.json")};
  const std::vector<Landmark> none;
  return make_session_model(scn, tube().vessel, specs, &tube().centreline, &none);
}

const char* kScript = R"({"format": "vasculab-session-script", "format_version": 1, "steps": [
  {"move": {"wire": {"speed_mm_per_s": 40, "roll_speed_rad_per_s": 2}}, "fluoro": true, "until": {"after_s": 0.5}},
  {"inject": {"ml": 2, "ml_per_s": 4}, "move": {"wire": {"roll_speed_rad_per_s": -1}}, "until": {"after_s": 0.4}}]})";

// runs the script for duration_s with a recorder on `path`, the end record's payload `summary`
SessionState record(const SessionModel& m, const SessionScript& script, const std::filesystem::path& path, double duration_s,
                    const std::string& summary);

SessionJournalHeader header() {
  SessionJournalHeader h;
  h.scenario_dir = "/nowhere";
  h.scenario_id = "tube";
  h.build = vasculab_build_id();
  h.driver = "script test";
  return h;
}

SessionState record(const SessionModel& m, const SessionScript& script, const std::filesystem::path& path, double duration_s,
                    const std::string& summary) {
  SessionState live = start_session(m, 2.0);
  SessionRecorder rec(path, header());
  SessionRunOptions o;
  o.duration_s = duration_s;
  o.stop_when_done = false;
  run_script_session(m, script, o, live, &rec);
  EXPECT_TRUE(rec.finish(live, summary)) << rec.error();
  return live;
}

TEST(SessionJournal, ARecordedSessionReplaysBitForBit) {
  const SessionModel m = tube_model();
  const SessionScript script = parse_session_script(kScript, "s.json", script_names(m));
  const std::filesystem::path path = test::scratch_dir() / "session.vjl";
  const SessionState live = record(m, script, path, 1.0, R"({"done": true})");
  EXPECT_EQ(live.steps, 1000);
  // pedal down from the first step for 1 s at 15 pulses/s: 15 pulses, each 2/3 of a dose unit
  EXPECT_EQ(live.metrics.fluoro_frames, 15);
  EXPECT_NEAR(live.metrics.dose_units, 15 * 2.0 / 3.0, 1e-12);
  EXPECT_NEAR(live.metrics.contrast_ml, 2.0, 1e-9);
  const JournalReadResult j = read_journal(path);
  ASSERT_TRUE(j.clean()) << j.message;
  SessionState again = start_session(m, 2.0);
  const ReplayResult r = replay_session(m, j, again);
  EXPECT_TRUE(r.ended);
  EXPECT_EQ(r.end_summary, R"({"done": true})");
  EXPECT_EQ(r.steps, 1000);
  EXPECT_EQ(r.hashes_checked, 10);
  EXPECT_EQ(r.hashes_matched, 10);
  EXPECT_EQ(r.first_mismatch_step, -1);
  EXPECT_EQ(save_state(again.sim), save_state(live.sim));
  EXPECT_EQ(again.metrics.fluoro_frames, live.metrics.fluoro_frames);
  EXPECT_EQ(again.metrics.contrast_ml, live.metrics.contrast_ml);
  EXPECT_EQ(r.header.scenario_id, "tube");
}

TEST(SessionJournal, ACutJournalReplaysToItsLastRecordAndAnAlteredInputIsCaught) {
  const SessionModel m = tube_model();
  const SessionScript script = parse_session_script(kScript, "s.json", script_names(m));
  const std::filesystem::path path = test::scratch_dir() / "cut.vjl";
  record(m, script, path, 0.6, "{}");
  // cut in the middle of a record well before the end: a torn tail
  const auto size = std::filesystem::file_size(path);
  std::filesystem::resize_file(path, size * 2 / 3 + 7);
  JournalReadResult j = read_journal(path);
  EXPECT_TRUE(j.clean()) << j.message;
  EXPECT_EQ(std::string(journal_stop_name(j.stop)), "torn tail");
  SessionState again = start_session(m, 2.0);
  ReplayResult r = replay_session(m, j, again);
  EXPECT_FALSE(r.ended);
  EXPECT_GT(r.steps, 300);
  EXPECT_LT(r.steps, 600);
  EXPECT_GT(r.hashes_checked, 2);
  EXPECT_EQ(r.hashes_matched, r.hashes_checked);
  // alter one input record's depth speed (re-encoded with a valid CRC, as a different build or a
  // doctored file would): the next state hash no longer matches
  j = read_journal(path);
  for (JournalRecord& rec : j.records)
    if (rec.type == kRecordInputs && rec.sequence > 100) {
      double v;
      std::memcpy(&v, rec.payload.data() + 1 + 1 + 8, sizeof v);
      v += 1.0;
      std::memcpy(rec.payload.data() + 1 + 1 + 8, &v, sizeof v);
      break;
    }
  SessionState third = start_session(m, 2.0);
  r = replay_session(m, j, third);
  EXPECT_LT(r.hashes_matched, r.hashes_checked);
  EXPECT_GE(r.first_mismatch_step, 100);
}

}  // namespace
}  // namespace vasculab
