#pragma once
// A training session (issue 11, `vasculab run`): a scenario's instruments in its patient's vessel,
// driven by a script or a device, stepped at 1 kHz, with the metrics an assessment reads. The
// model is const and built once; the state is a plain value, preallocated, so session_step
// allocates nothing in steady state. Units: mm, s, N, ml, degrees.
#include <Eigen/Dense>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "vasculab/modeller/bundle.h"
#include "vasculab/scenarios/results.h"
#include "vasculab/scenarios/scenario.h"
#include "vasculab/scenarios/session_script.h"
#include "vasculab/simulator/catheter.h"
#include "vasculab/simulator/instrument.h"

namespace vasculab {

/// A named branch of the patient's centreline, as a polyline with radii.
struct SessionBranch {
  std::string name;
  std::vector<Eigen::Vector3d> points_mm;
  std::vector<double> radii_mm;
};

/// Everything a session reads and never changes.
struct SessionModel {
  Scenario scenario;
  VesselModel vessel;
  InstrumentModel instruments;                 ///< rods in the scenario's instrument order
  std::vector<InstrumentSpec> specs;           ///< the catalogue entries, same order
  std::vector<std::string> roles;              ///< per rod
  std::vector<double> initial_depth_mm;        ///< per rod
  std::vector<std::string> point_names;        ///< targets, then landmarks
  std::vector<Eigen::Vector3d> points_mm;
  std::vector<SessionBranch> branches;
  std::vector<int> goal_target, goal_rod;      ///< per goal: the target's index in scenario.targets, the rod (-1: the deepest tip)
  Centreline centreline;                        ///< the vessel's (or the one given): axis and branches
  double pulse_rate_hz = 15.0;                 ///< fluoroscopy pulses per second
  /// quanta per pixel of a pulse over those of fluoro_modes.h's dose unit (30,000: one full-field
  /// reference frame); each pulse adds this to SessionMetrics::dose_units (the frames' default
  /// 20,000 quanta: 2/3)
  double dose_per_pulse = 20000.0 / 30000.0;
  double wall_force_bin_N = 0.001;             ///< histogram bin of the wall-force distribution
  int wall_force_bins = 20000;                 ///< 0 .. 20 N
};

/// Builds the model: the instruments from `specs` (one per scenario instrument, same order) at
/// the scenario's access, cut for a session (1 mm elements over the distal 60 mm, 3 mm beyond),
/// coaxial pairs from the scenario's `inside`; points, branches and goals from the scenario and
/// `vessel`'s centreline and landmarks. InputError naming the scenario field for an access
/// outside the lumen, an instrument count that differs, or a target/role that is not there.
/// `centreline` and `landmarks`, when given, stand in for the vessel's own (a vessel built
/// directly from a phantom's lumen has neither).
SessionModel make_session_model(const Scenario& scenario, const VesselModel& vessel, const std::vector<InstrumentSpec>& specs,
                                const Centreline* centreline = nullptr, const std::vector<Landmark>* landmarks = nullptr);

/// The centreline the model uses (its own copy: the vessel's, or the one given).
const Centreline& session_centreline(const SessionModel& model);

/// The names a script may use with this model.
ScriptNames script_names(const SessionModel& model);

/// One thing that happened, for the journal, the report and the summary.
struct SessionEvent {
  enum class Kind { kFluoroOn, kFluoroOff, kInjectStart, kInjectEnd, kCArm, kSelect, kGoalReached, kUnsafeContactStart,
                    kUnsafeContactEnd, kPerforationRisk, kScriptStep, kScriptFailed, kSolverFailure };
  Kind kind = Kind::kScriptStep;
  double time_s = 0.0;
  int index = 0;        ///< the goal, role, step or preset as the kind says
  double value = 0.0;   ///< ml, N or degrees as the kind says
};
const char* to_string(SessionEvent::Kind k);

/// A session's running metrics (issue 11 "Metrics").
struct SessionMetrics {
  double procedure_time_s = 0.0;         ///< until every goal was reached (or the end)
  double fluoro_time_s = 0.0;
  int64_t fluoro_frames = 0;
  double dose_units = 0.0;               ///< relative dose: pulses x SessionModel::dose_per_pulse
  double contrast_ml = 0.0;
  int instrument_exchanges = 0;          ///< changes of the active instrument
  int carm_changes = 0;
  std::vector<double> tip_path_mm;       ///< per rod
  double max_wall_force_N = 0.0;
  double sum_wall_force_N = 0.0;         ///< over steps in contact (for the mean)
  int64_t contact_steps = 0;
  std::vector<int64_t> wall_force_histogram;  ///< per bin of SessionModel::wall_force_bin_N, over contact steps
  int unsafe_contacts = 0;               ///< episodes above scoring.unsafe_force_N lasting >= 0.1 s
  double unsafe_contact_time_s = 0.0;
  int perforation_events = 0;            ///< rises above scoring.perforation_force_N
  int64_t solver_failures = 0, unconverged_steps = 0;
  double mean_wall_force_N() const { return contact_steps ? sum_wall_force_N / static_cast<double>(contact_steps) : 0.0; }
  /// The p-th percentile (0..100) of the wall force over contact steps, from the histogram (bin centre).
  double wall_force_percentile_N(double p, double bin_N) const;
};

/// A sample every 10 ms, for the report's plots.
struct SessionSample {
  float time_s = 0, max_wall_force_N = 0;
  std::array<float, 3> depth_mm{};
  bool fluoro = false;
  std::array<float, 3> tip_mm{};  ///< the deepest tip, LPS
};

struct SessionState {
  SimState sim;
  Inputs inputs;
  double time_s = 0.0;
  int64_t steps = 0;
  bool fluoro_on = false;
  double next_pulse_s = 0.0;
  double inject_left_ml = 0.0, inject_rate_ml_per_s = 0.0;
  std::string carm = "AP";
  double carm_lao_deg = 0.0, carm_cranial_deg = 0.0;
  int active_rod = 0;
  std::vector<bool> goal_reached;
  std::vector<double> goal_time_s;       ///< -1 until reached
  int goals_done = 0;                    ///< goals are met in order
  SessionMetrics metrics;
  std::vector<Eigen::Vector3d> last_tip_mm;
  bool in_unsafe = false, in_perforation = false;
  double unsafe_since_s = 0.0;
  std::vector<SessionEvent> events;      ///< reserved; beyond its capacity events are counted, not kept
  int64_t dropped_events = 0;
  std::vector<SessionSample> samples;    ///< reserved for the run's duration
  bool pulse_this_step = false;          ///< a fluoroscopy pulse fell in the last step
};

/// A state at the start: instruments inserted their initial depths along the access direction,
/// buffers reserved for `duration_s` of samples.
SessionState start_session(const SessionModel& model, double duration_s);

/// What drives the instruments this step: a script's latched motions (or a device's readings
/// turned into the same), and the session actions.
struct SessionControls {
  std::vector<ScriptMotion> motion;                  ///< per rod
  std::vector<double> origin_depth_mm, origin_roll_rad;  ///< per rod, where kBy motions count from
  ScriptActions actions;
  /// a device: per rod position targets that override `motion` (NaN: none)
  std::vector<double> device_depth_mm, device_roll_rad;
};

/// Advances the session one instrument step (model.instruments.solver.dt_s): the actions, the
/// instruments' proximal inputs (aim steering included), the physics, and the metrics and events.
/// No allocation in steady state; never throws. The three parts it runs, in order, are below: a
/// replay runs the first and last and sets state.inputs from its record in between.
void session_step(const SessionModel& model, const SessionControls& controls, SessionState& state);
/// Fluoroscopy pedal, contrast injection, C-arm pose and instrument selection.
void apply_session_actions(const SessionModel& model, const ScriptActions& actions, SessionState& state);
/// state.inputs from the controls' motions (or a device's targets).
void compute_session_inputs(const SessionModel& model, const SessionControls& controls, SessionState& state);
/// The physics step under state.inputs, then fluoroscopy pulses, contrast, goals and metrics.
void advance_session(const SessionModel& model, SessionState& state);

/// The world a script sees (tips, points, branches, facing) over a model and a state.
class SessionWorld final : public ScriptWorld {
 public:
  SessionWorld(const SessionModel& m, const SessionState& s) : m_(m), s_(s) {}
  Eigen::Vector3d tip_mm(int role) const override;
  Eigen::Vector3d tip_direction(int role) const override;
  double depth_mm(int role) const override;
  Eigen::Vector3d point_mm(int point) const override;
  bool in_branch(int branch, const Eigen::Vector3d& p_mm) const override;
  double facing_error_rad(int role, int point) const override;
  double tip_off_axis(int role) const override;
  bool reached(int target) const override;

 private:
  const SessionModel& m_;
  const SessionState& s_;
};

/// The unit tangent of the axis of the vessel `p_mm` is in (zero when the model has no named
/// branch), and in *on_axis_mm (when given) the nearest point of that axis: of the named branches
/// whose tube (radius) holds the point, the widest (at an ostium the trunk, not the side branch);
/// when none holds it, the nearest.
Eigen::Vector3d vessel_axis_at(const SessionModel& model, const Eigen::Vector3d& p_mm, Eigen::Vector3d* on_axis_mm = nullptr);

/// Watches a running session (the journal, fluoroscopy frames, a progress line).
class SessionObserver {
 public:
  virtual ~SessionObserver() = default;
  /// After every step, with the controls that drove it.
  virtual void on_step(const SessionModel& model, const SessionControls& controls, const SessionState& state) = 0;
  /// True when the session should end now (a window closed by its user).
  virtual bool wants_stop() const { return false; }
};

/// Hands every step to two observers (either may be null), in order.
class TeeObserver final : public SessionObserver {
 public:
  TeeObserver(SessionObserver* first, SessionObserver* second) : a_(first), b_(second) {}
  void on_step(const SessionModel& model, const SessionControls& controls, const SessionState& state) override {
    if (a_) a_->on_step(model, controls, state);
    if (b_) b_->on_step(model, controls, state);
  }
  bool wants_stop() const override { return (a_ && a_->wants_stop()) || (b_ && b_->wants_stop()); }

 private:
  SessionObserver* a_;
  SessionObserver* b_;
};

struct SessionRunOptions {
  double duration_s = 0.0;       ///< simulated seconds at most (0: the task's time limit)
  bool stop_when_done = true;    ///< end once the script has finished and every goal is reached (false: run the whole duration)
  bool realtime = false;         ///< pace the steps to the wall clock
};

struct SessionRunResult {
  bool script_failed = false;
  std::string failure;           ///< why the script failed
  std::string stopped_because;   ///< "script done", "duration", "time limit", "window closed"
  double wall_s = 0.0;           ///< wall-clock time of the run
};

/// Runs a session under `script` from `state` (start_session's) until the script is done (and,
/// with stop_when_done, every goal reached), the duration or the task's time limit. `observer`
/// (may be null) sees every step.
SessionRunResult run_script_session(const SessionModel& model, const SessionScript& script, const SessionRunOptions& options,
                                    SessionState& state, SessionObserver* observer);

/// The controls a script's state gives (its latched motions, this tick's actions).
void script_controls(const ScriptState& script_state, const ScriptActions& actions, SessionControls& controls);

/// The criteria of issue 11 (FORMAT.md: targets_reached, time_limit, fluoro_budget,
/// contrast_budget, unsafe_contacts, perforation_risk, max_wall_force) scored against the
/// scenario's thresholds and weights (a criterion the weights do not name weighs 1), and the
/// score 0..100: 100 x the passed criteria's weight over all the weight.
std::vector<CriterionResult> score_session(const SessionModel& model, const SessionState& state, double& score);

}  // namespace vasculab
