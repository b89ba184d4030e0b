// `vasculab run SCENARIO` and `vasculab replay JOURNAL` (issue 11, "Sessions").
#include <CLI/CLI.hpp>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <unistd.h>

#include "cli_run.h"
#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/common/hash.h"
#include "vasculab/common/strings.h"
#include "vasculab/modeller/bundle.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/scenarios/report.h"
#include "vasculab/haptics/builtin_devices.h"
#include "vasculab/scenarios/session_device.h"
#include "vasculab/scenarios/session_fluoro.h"
#include "vasculab/scenarios/session_window.h"
#include "vasculab/modeller/png_io.h"
#include "vasculab/modeller/snapshot.h"
#include "vasculab/scenarios/results.h"
#include "vasculab/scenarios/scenario_io.h"
#include "vasculab/scenarios/session.h"
#include "vasculab/scenarios/session_journal.h"
#include "vasculab/simulator/instrument.h"

namespace vasculab {

namespace {

using Json = nlohmann::json;

std::string read_text(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  if (!f) throw InputError(p.string(), "cannot be read");
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

// the scenario's session model: the scenario, its bundle (built through the cache), its catalogue entries
struct Loaded {
  Scenario scenario;
  std::filesystem::path bundle;
  SessionModel model;
  std::string scenario_sha256, manifest_sha256;
};

Loaded load_session(const std::filesystem::path& dir, const std::filesystem::path& cache, bool quiet) {
  Loaded l;
  ValidateOptions vo;
  vo.cache_dir = cache;
  l.scenario = load_scenario(dir, vo);
  if (!quiet) std::fprintf(stderr, "run: building or loading the patient model of '%s' ...\n", l.scenario.id.c_str());
  l.bundle = scenario_bundle(l.scenario, cache);
  const VesselModel vessel = load_bundle(l.bundle);
  const std::filesystem::path catalogue = default_catalogue_dir();
  std::vector<InstrumentSpec> specs;
  for (const ScenarioInstrument& i : l.scenario.instruments) specs.push_back(read_instrument(catalogue / (i.id + ".json")));
  l.model = make_session_model(l.scenario, vessel, specs);
  l.scenario_sha256 = sha256_hex(read_text(l.scenario.folder / "scenario.json"));
  l.manifest_sha256 = sha256_hex(read_text(l.bundle / "manifest.json"));
  return l;
}

// the patient's CT for the fluoroscopy background: the scenario's image, else its recipe's image,
// else (a phantom recipe) the phantom its recipe generates
AnyImage scenario_ct(const Scenario& scn) {
  if (!scn.patient.image_files.empty()) return read_image(scn.patient.image_files.begin()->second);
  if (scn.patient.recipe_file.empty())
    throw InputError("--frames", "the scenario's patient is a bundle without a CT image; fluoroscopy needs one (patient.images)");
  const Json r = Json::parse(read_text(scn.patient.recipe_file));
  if (r.contains("image") && r.at("image").is_string()) {
    std::string path = r.at("image").get<std::string>();
    const std::string var = "${VASCULAB_DATA}";
    if (path.rfind(var, 0) == 0) {
      const char* d = std::getenv("VASCULAB_DATA");
      std::filesystem::path base = d && *d ? std::filesystem::path(d) : std::filesystem::path("../shared/data");
      if (!(d && *d) && !std::filesystem::exists(base)) base = "shared/data";
      path = (base / path.substr(var.size() + (path.size() > var.size() && path[var.size()] == '/' ? 1 : 0))).string();
    } else if (std::filesystem::path(path).is_relative()) {
      path = (scn.patient.recipe_file.parent_path() / path).string();
    }
    return read_image(path);
  }
  for (const Json& step : r.value("steps", Json::array()))
    if (step.value("tool", "") == "phantom") {
      PhantomOptions po;
      const Json params = step.value("params", Json::object());
      po.anatomy = params.value("anatomy", po.anatomy);
      po.noise_hu = params.value("noise", po.noise_hu);
      po.seed = params.value("seed", po.seed);
      return AnyImage(make_phantom(po).ct);
    }
  throw InputError(scn.patient.recipe_file.string(), "names no image and makes no phantom: fluoroscopy needs the patient's CT");
}

// the C-arm's isocentre for a session: halfway between the access and the targets' centre
Eigen::Vector3d fluoro_isocentre(const Scenario& scn) {
  if (scn.targets.empty()) return scn.access.point_mm;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const ScenarioTarget& t : scn.targets) c += t.point_mm;
  return 0.5 * (c / static_cast<double>(scn.targets.size()) + scn.access.point_mm);
}

Json metrics_json(const SessionModel& m, const SessionState& s) {
  const SessionMetrics& mt = s.metrics;
  Json tips = Json::array();
  for (size_t r = 0; r < m.roles.size(); ++r) tips.push_back({{"instrument", m.roles[r]}, {"tip_path_mm", mt.tip_path_mm[r]}});
  return {{"procedure_time_s", mt.procedure_time_s},
          {"fluoro_time_s", mt.fluoro_time_s},
          {"fluoro_frames", mt.fluoro_frames},
          {"dose_units", mt.dose_units},
          {"contrast_ml", mt.contrast_ml},
          {"instrument_exchanges", mt.instrument_exchanges},
          {"carm_changes", mt.carm_changes},
          {"tip_paths", tips},
          {"max_wall_force_N", mt.max_wall_force_N},
          {"mean_wall_force_N", mt.mean_wall_force_N()},
          {"p95_wall_force_N", mt.wall_force_percentile_N(95.0, m.wall_force_bin_N)},
          {"unsafe_contacts", mt.unsafe_contacts},
          {"unsafe_contact_time_s", mt.unsafe_contact_time_s},
          {"perforation_risk_events", mt.perforation_events},
          {"solver_failures", mt.solver_failures},
          {"unconverged_steps", mt.unconverged_steps}};
}

// targets, criteria and score: what metrics.json and every --json summary carry
Json assessment_json(const SessionModel& m, const SessionState& s, std::vector<CriterionResult>& criteria, std::vector<TargetResult>& targets,
                     double& score) {
  criteria = score_session(m, s, score);
  targets.clear();
  Json tj = Json::array();
  bool all = true;
  for (size_t g = 0; g < m.goal_target.size(); ++g) {
    const std::string& name = m.scenario.targets[static_cast<size_t>(m.goal_target[g])].name;
    targets.push_back(TargetResult{name, s.goal_reached[g], s.goal_reached[g] ? s.goal_time_s[g] : 0.0});
    tj.push_back({{"name", name}, {"reached", static_cast<bool>(s.goal_reached[g])}, {"time_s", s.goal_reached[g] ? Json(s.goal_time_s[g]) : Json(nullptr)}});
    all = all && s.goal_reached[g];
  }
  Json cj = Json::array();
  for (const CriterionResult& c : criteria)
    cj.push_back({{"criterion", c.criterion}, {"value", c.value}, {"threshold", c.threshold}, {"passed", c.passed}, {"weight", c.weight}});
  return {{"scenario", m.scenario.id},
          {"unsafe_force_N", m.scenario.scoring.unsafe_force_N},
          {"perforation_force_N", m.scenario.scoring.perforation_force_N},
          {"targets", tj},
          {"all_targets_reached", all},
          {"metrics", metrics_json(m, s)},
          {"criteria", cj},
          {"score", score}};
}

struct RunArgs {
  std::string scenario, script, device, record, frames, metrics, trainee = "anonymous", db, cache;
  bool headless = false, realtime = false, json = false, no_db = false;
  double duration_s = 0.0, fps = 0.0;
  int frame_pixels = 256;
  uint64_t seed = 1;
};

void register_run(CLI::App& app) {
  auto a = std::make_shared<RunArgs>();
  CLI::App* sub = app.add_subcommand("run", "Run a session of a scenario: the instruments at 1 kHz in the patient's vessel, driven by a script "
                                            "(--script) or a device (--device), scored, recorded (--record) and stored in the results database.");
  sub->add_option("scenario", a->scenario, "the scenario folder")->required();
  sub->add_flag("--headless", a->headless,
                "run without a window (default: a window shows the live fluoroscopy, and the session runs in real time; closing it ends "
                "the session)");
  sub->add_flag("--realtime", a->realtime, "pace a headless session to the wall clock (default: as fast as possible)");
  sub->add_option("--script", a->script, "an engineers' timeline of actions (vasculab-session-script, scenarios/SCRIPT.md)");
  sub->add_option("--device", a->device,
                  "drive the instruments from a device (see `vasculab devices`), in real time: channel c moves instrument c, pedal 0 is "
                  "fluoroscopy, the syringe injects, button 1 selects the next instrument; forces go back through the haptic loop");
  sub->add_option("--duration", a->duration_s, "simulated seconds at most (default: the task's time limit)")->check(CLI::Range(0.001, 86400.0));
  sub->add_option("--seed", a->seed, "the session's seed (noise of the fluoroscopy frames)");
  sub->add_option("--trainee", a->trainee, "a pseudonymous trainee id (A-Z a-z 0-9 . _ -)");
  sub->add_option("--record", a->record, "write the session's journal to FILE (replay it with `vasculab replay FILE`)");
  sub->add_option("--frames", a->frames, "write fluoroscopy frames as PNG into DIR");
  sub->add_option("--fps", a->fps, "frames per second written with --frames (default: every fluoroscopy pulse)")->check(CLI::Range(0.1, 60.0));
  sub->add_option("--frame-pixels", a->frame_pixels, "the frames' width and height in pixels (default 256)")->check(CLI::Range(32, 2048));
  sub->add_option("--metrics", a->metrics, "write metrics.json (targets, metrics, criteria, score) to FILE");
  sub->add_option("--db", a->db, "the results database (default: " + default_results_db_path().string() + ")");
  sub->add_flag("--no-db", a->no_db, "do not store the session in the results database");
  sub->add_option("--cache", a->cache, "the build cache for the scenario's bundle");
  sub->add_flag("--json", a->json, "print a JSON summary");
  sub->callback([a] {
    if (a->script.empty() == a->device.empty())
      throw InputError("--script", "give exactly one of --script FILE and --device SPEC");
    // what would be refused after the run is refused before it
    const bool id_ok = !a->trainee.empty() && a->trainee.size() <= 64 &&
                       a->trainee.find_first_not_of("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789._-") == std::string::npos;
    if (!id_ok) throw InputError("--trainee", "'" + a->trainee + "' is not a pseudonymous id; accepted: 1 to 64 of A-Z a-z 0-9 . _ -");
    for (const auto& [option, path] : {std::pair<const char*, std::string>{"--metrics", a->metrics}, {"--record", a->record}}) {
      const std::filesystem::path parent = std::filesystem::path(path).parent_path();
      if (!path.empty() && !parent.empty() && !std::filesystem::is_directory(parent))
        throw InputError(option, "the folder of '" + path + "' does not exist");
    }
    Loaded l = load_session(a->scenario, a->cache, a->json);
    // a script's names are checked before anything runs; a device is opened before the run too
    SessionScript script;
    std::unique_ptr<HapticDevice> device;
    if (!a->script.empty()) script = load_session_script(a->script, script_names(l.model));
    else device = open_device(a->device);
    const double duration = a->duration_s > 0.0 ? a->duration_s : l.scenario.task.time_limit_s;
    SessionState state = start_session(l.model, duration);
    std::unique_ptr<SessionRecorder> recorder;
    if (!a->record.empty()) {
      SessionJournalHeader h;
      h.scenario_dir = std::filesystem::absolute(l.scenario.folder).string();
      h.scenario_id = l.scenario.id;
      h.scenario_sha256 = l.scenario_sha256;
      h.bundle_manifest_sha256 = l.manifest_sha256;
      h.build = vasculab_build_id();
      h.trainee = a->trainee;
      h.driver = a->script.empty() ? "device " + a->device : "script " + a->script;
      h.seed = a->seed;
      h.dt_s = l.model.instruments.solver.dt_s;
      recorder = std::make_unique<SessionRecorder>(a->record, h);
    }
    std::unique_ptr<SessionFluoro> fluoro;
    if (!a->frames.empty() || !a->headless) {
      SessionFluoroOptions fo;
      fo.frames_dir = a->frames;
      fo.fps = a->fps;
      fo.view.detector.width = fo.view.detector.height = a->frame_pixels;
      fo.view.detector.seed = a->seed;
      const AnyImage ct = scenario_ct(l.scenario);
      fo.view.carm.detector_mm = {400.0, 400.0};
      fo.view.carm.isocentre_mm = fluoro_isocentre(l.scenario);
      fluoro = std::make_unique<SessionFluoro>(l.model, ct, fo);
    }
    // the window (unless headless) shows the live fluoroscopy: it needs a display
    std::unique_ptr<SessionWindow> window;
    if (!a->headless) {
      try {
        window = std::make_unique<SessionWindow>(*fluoro, l.scenario.title.empty() ? l.scenario.id : l.scenario.title, 512);
      } catch (const RuntimeError& e) {
        throw RuntimeError(std::string("run: no window can be opened here (") + e.what() + "); run with --headless for a session without one");
      }
    }
    TeeObserver journal_and_frames(recorder.get(), fluoro.get());
    TeeObserver both(&journal_and_frames, window.get());  // the journal, the frames and the window see every step
    SessionRunOptions o;
    o.duration_s = a->duration_s;
    o.realtime = a->realtime || window;  // a person watches in real time
    const std::string started_at = utc_now_iso8601();
    SessionRunResult res;
    Json device_json;
    if (device) {
      DeviceSessionOptions dopt;
      dopt.duration_s = a->duration_s;
      const DeviceSessionResult dr = run_device_session(l.model, *device, dopt, state, &both);
      res.stopped_because = dr.stopped_because;
      res.wall_s = dr.wall_s;
      device_json = {{"spec", a->device},
                     {"late_steps", dr.late_steps},
                     {"max_force_N", dr.max_force_N},
                     {"device_fault_ticks", dr.device_fault_ticks},
                     {"realtime", dr.realtime},
                     {"realtime_note", dr.realtime_note}};
    } else {
      res = run_script_session(l.model, script, o, state, &both);
    }
    std::vector<CriterionResult> criteria;
    std::vector<TargetResult> targets;
    double score = 0.0;
    Json summary = assessment_json(l.model, state, criteria, targets, score);
    const Json assessment = summary;
    summary["trainee"] = a->trainee;
    summary["stopped_because"] = res.stopped_because;
    summary["script_failed"] = res.script_failed;
    if (res.script_failed) summary["failure"] = res.failure;
    summary["time_s"] = state.time_s;
    summary["steps"] = state.steps;
    summary["wall_s"] = res.wall_s;
    summary["realtime_factor"] = res.wall_s > 0 ? state.time_s / res.wall_s : 0.0;
    summary["journal"] = a->record.empty() ? Json(nullptr) : Json(a->record);
    summary["frames_written"] = fluoro ? fluoro->frames_written() : 0;
    summary["window_frames_shown"] = window ? window->frames_shown() : 0;
    if (device) summary["device"] = device_json;
    if (recorder && !recorder->finish(state, summary.dump()))
      throw RuntimeError("run: the journal failed: " + recorder->error());
    if (!a->metrics.empty()) write_text_file(a->metrics, assessment.dump(2) + "\n");
    if (!a->no_db) {
      const std::filesystem::path db = a->db.empty() ? default_results_db_path() : std::filesystem::path(a->db);
      if (!db.parent_path().empty()) std::filesystem::create_directories(db.parent_path());
      ResultsDb rdb = ResultsDb::open(db);
      SessionRecord rec;
      rec.trainee = a->trainee;
      rec.scenario_id = l.scenario.id;
      rec.scenario_title = l.scenario.title;
      rec.scenario_version = l.scenario_sha256.substr(0, 16);
      rec.started_at = started_at;
      rec.duration_s = state.metrics.procedure_time_s;
      rec.seed = a->seed;
      rec.build_id = vasculab_build_id();
      rec.score = score;
      rec.all_targets_reached = assessment["all_targets_reached"].get<bool>();
      rec.journal_path = a->record.empty() ? "" : std::filesystem::absolute(a->record).string();
      rec.metrics_json = assessment.dump();
      rec.criteria = criteria;
      rec.targets = targets;
      summary["session_id"] = rdb.record_session(rec);
      summary["db"] = db.string();
    }
    if (a->json) {
      std::cout << summary.dump(2) << "\n";
    } else {
      std::printf("%s: %s after %.2f s simulated (%.1f s wall); score %.0f; targets:", l.scenario.id.c_str(), res.stopped_because.c_str(),
                  state.time_s, res.wall_s, score);
      for (const TargetResult& t : targets) std::printf(" %s %s", t.name.c_str(), t.reached ? ("reached at " + format_number(t.time_s, 4) + " s").c_str() : "not reached");
      std::printf("\n");
      if (res.script_failed) std::printf("the script failed: %s\n", res.failure.c_str());
    }
    if (res.script_failed) throw RuntimeError("run: the script failed: " + res.failure);
  });
}

struct ReplayArgs {
  std::string journal, cache;
  bool json = false;
};

void register_replay(CLI::App& app) {
  auto a = std::make_shared<ReplayArgs>();
  CLI::App* sub = app.add_subcommand("replay", "Rerun a session journal from its recorded inputs and check every recorded state hash "
                                               "(exit 0 when all reproduced up to the last sound record, 1 when any differs).");
  sub->add_option("journal", a->journal, "the journal (from `vasculab run --record`)")->required();
  sub->add_option("--cache", a->cache, "the build cache for the scenario's bundle");
  sub->add_flag("--json", a->json, "print JSON");
  sub->callback([a] {
    const JournalReadResult j = read_journal(a->journal);
    if (j.records.empty()) throw InputError(a->journal, "holds no sound record: " + j.message);
    const SessionJournalHeader h = parse_session_header(j.records.front().payload_string(), a->journal);
    Loaded l = load_session(h.scenario_dir, a->cache, true);
    Json j_out = {{"journal", a->journal}, {"scenario", h.scenario_id}};
    if (l.scenario_sha256 != h.scenario_sha256) j_out["warning"] = "the scenario's file changed since the recording";
    if (h.build != vasculab_build_id()) j_out["build_note"] = "recorded by '" + h.build + "'; replayed by '" + vasculab_build_id() + "'";
    SessionState state = start_session(l.model, 0.0);
    const ReplayResult r = replay_session(l.model, j, state);
    const bool reproduced = r.first_mismatch_step < 0;
    j_out["stopped"] = r.journal_stop;
    j_out["stop_detail"] = r.journal_message;
    j_out["journal_clean"] = r.journal_clean;
    j_out["ended"] = r.ended;
    j_out["steps"] = r.steps;
    j_out["time_s"] = r.time_s;
    j_out["hashes_checked"] = r.hashes_checked;
    j_out["hashes_matched"] = r.hashes_matched;
    j_out["first_mismatch_step"] = r.first_mismatch_step < 0 ? Json(nullptr) : Json(r.first_mismatch_step);
    j_out["reproduced"] = reproduced;
    std::vector<CriterionResult> criteria;
    std::vector<TargetResult> targets;
    double score = 0;
    const Json as = assessment_json(l.model, state, criteria, targets, score);
    j_out["targets"] = as["targets"];
    j_out["all_targets_reached"] = as["all_targets_reached"];
    j_out["score"] = score;
    if (a->json) {
      std::cout << j_out.dump(2) << "\n";
    } else {
      std::printf("%s: %lld steps (%.3f s) replayed; %lld of %lld state hashes reproduced; the journal %s (%s)\n", a->journal.c_str(),
                  static_cast<long long>(r.steps), r.time_s, static_cast<long long>(r.hashes_matched), static_cast<long long>(r.hashes_checked),
                  r.ended ? "ended properly" : "stopped early", r.journal_message.c_str());
    }
    if (!reproduced) throw RuntimeError("replay: the state differs from the recording at step " + std::to_string(r.first_mismatch_step));
  });
}

// the largest wall force felt near each vertex of the lumen surface over a replay
class WallForceMap final : public SessionObserver {
 public:
  explicit WallForceMap(const VesselModel& v) : v_(v), force_(v.surface().vertices_mm.size(), 0.0) {}
  void on_step(const SessionModel& /*m*/, const SessionControls& /*c*/, const SessionState& s) override {
    if (!v_.has_surface()) return;
    for (int k = 0; k < s.sim.contact_count; ++k) {
      const RodContact& c = s.sim.contacts[static_cast<size_t>(k)];
      if (c.with != -1 || c.normal_force_N <= 0.0) continue;
      SurfaceHit hit;
      if (!v_.closest_on_surface(c.point_mm, 5.0, hit)) continue;
      for (int32_t vi : v_.surface().triangles[static_cast<size_t>(hit.triangle)]) {
        double& f = force_[static_cast<size_t>(vi)];
        f = std::max(f, c.normal_force_N);
      }
    }
  }
  const std::vector<double>& force() const { return force_; }

 private:
  const VesselModel& v_;
  std::vector<double> force_;
};

std::vector<uint8_t> file_bytes(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

struct ReportArgs {
  std::string journal, out, cache;
  bool json = false, no_3d = false;
  int frame_pixels = 256;
};

void register_report(CLI::App& app) {
  auto a = std::make_shared<ReportArgs>();
  CLI::App* sub = app.add_subcommand("report", "Write a session's report as one self-contained HTML page: metrics with pass/fail, plots of wall "
                                               "force, insertion depth and fluoroscopy over time, a fluoroscopy snapshot with the tip's path and a "
                                               "3-D view coloured by wall force (the session is replayed from its journal).");
  sub->add_option("journal", a->journal, "the session's journal (from `vasculab run --record`)")->required();
  sub->add_option("-o,--output", a->out, "the HTML file to write")->required();
  sub->add_option("--cache", a->cache, "the build cache for the scenario's bundle");
  sub->add_option("--frame-pixels", a->frame_pixels, "the fluoroscopy snapshot's size in pixels (default 256)")->check(CLI::Range(32, 2048));
  sub->add_flag("--no-3d", a->no_3d, "leave out the 3-D view (it needs an X display or Xvfb)");
  sub->add_flag("--json", a->json, "print the report's figures as JSON");
  sub->callback([a] {
    if (!std::filesystem::path(a->out).parent_path().empty() && !std::filesystem::is_directory(std::filesystem::path(a->out).parent_path()))
      throw InputError("--output", "the folder of '" + a->out + "' does not exist");
    const JournalReadResult j = read_journal(a->journal);
    if (j.records.empty()) throw InputError(a->journal, "holds no sound record: " + j.message);
    const SessionJournalHeader h = parse_session_header(j.records.front().payload_string(), a->journal);
    Loaded l = load_session(h.scenario_dir, a->cache, true);
    SessionState state = start_session(l.model, 3600.0);
    WallForceMap forces(l.model.vessel);
    SessionFluoroOptions fo;
    fo.view.detector.width = fo.view.detector.height = a->frame_pixels;
    fo.view.detector.seed = h.seed;
    fo.view.carm.detector_mm = {400.0, 400.0};
    fo.view.carm.isocentre_mm = fluoro_isocentre(l.scenario);
    std::unique_ptr<SessionFluoro> fluoro;
    try {
      fluoro = std::make_unique<SessionFluoro>(l.model, scenario_ct(l.scenario), fo);
    } catch (const InputError&) {
      fluoro.reset();  // no CT: no fluoroscopy picture
    }
    TeeObserver both(&forces, fluoro.get());
    const ReplayResult r = replay_session(l.model, j, state, &both);
    std::vector<CriterionResult> criteria;
    std::vector<TargetResult> targets;
    double score = 0;
    const Json as = assessment_json(l.model, state, criteria, targets, score);
    ReportInputs in;
    in.title = l.scenario.title.empty() ? l.scenario.id : l.scenario.title;
    in.scenario_id = l.scenario.id;
    in.trainee = h.trainee;
    in.journal = a->journal;
    in.build = h.build;
    in.assessment_json = as.dump();
    in.roles = l.model.roles;
    in.samples = state.samples;
    in.events = state.events;
    const std::filesystem::path tmp = std::filesystem::temp_directory_path() / ("vasculab-report-" + std::to_string(::getpid()));
    std::filesystem::create_directories(tmp);
    if (fluoro && (!fluoro->peak_contrast_frame().empty() || !fluoro->last_frame().empty())) {
      const std::vector<uint8_t>& img = fluoro->peak_contrast_frame().empty() ? fluoro->last_frame() : fluoro->peak_contrast_frame();
      write_png_gray8(img, fluoro->width(), fluoro->height(), tmp / "fluoro.png");
      in.fluoro_png = file_bytes(tmp / "fluoro.png");
      in.fluoro_width = fluoro->width();
      in.fluoro_height = fluoro->height();
      for (const SessionSample& s : state.samples) {
        const DetectorPoint q = project_point(fluoro->view().frame(), Eigen::Vector3d(s.tip_mm[0], s.tip_mm[1], s.tip_mm[2]));
        in.tip_path_px.push_back({q.u_px, q.v_px});
      }
    }
    if (!a->no_3d && l.model.vessel.has_surface()) {
      SnapshotScene scene;
      SurfaceMesh surf = l.model.vessel.surface();
      // clipped at twice the perforation threshold, so that one spike does not wash the scale out
      std::vector<double> f = forces.force();
      const double clip = 2.0 * l.scenario.scoring.perforation_force_N;
      for (double& x : f) x = std::min(x, clip);
      surf.point_data["wall_force_N"] = DataArray{1, f};
      in.view3d_clip_N = clip;
      scene.surfaces.push_back(std::move(surf));
      SnapshotOptions so;
      so.view = SnapshotView::Front;
      so.width = 800;
      so.height = 800;
      so.color_by = "wall_force_N";
      write_png(render_snapshot(scene, so), tmp / "view3d.png");
      in.view3d_png = file_bytes(tmp / "view3d.png");
    }
    std::filesystem::remove_all(tmp);
    write_text_file(a->out, session_report_html(in));
    Json out = as;
    out["report"] = a->out;
    out["replayed_steps"] = r.steps;
    out["reproduced"] = r.first_mismatch_step < 0;
    if (a->json) std::cout << out.dump(2) << "\n";
    else std::printf("report: %s (score %.0f, %s)\n", a->out.c_str(), score, as["all_targets_reached"].get<bool>() ? "every target reached" : "not every target reached");
  });
}

}  // namespace

void register_session_commands(CLI::App& app) {
  register_run(app);
  register_replay(app);
  register_report(app);
}

}  // namespace vasculab
