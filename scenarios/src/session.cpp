// A training session's model, step and metrics (session.h).
#include "vasculab/scenarios/session.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <thread>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"

namespace vasculab {

using Eigen::Vector3d;

const char* to_string(SessionEvent::Kind k) {
  using K = SessionEvent::Kind;
  switch (k) {
    case K::kFluoroOn: return "fluoro-on";
    case K::kFluoroOff: return "fluoro-off";
    case K::kInjectStart: return "inject-start";
    case K::kInjectEnd: return "inject-end";
    case K::kCArm: return "carm";
    case K::kSelect: return "select";
    case K::kGoalReached: return "goal-reached";
    case K::kUnsafeContactStart: return "unsafe-contact-start";
    case K::kUnsafeContactEnd: return "unsafe-contact-end";
    case K::kPerforationRisk: return "perforation-risk";
    case K::kScriptStep: return "script-step";
    case K::kScriptFailed: return "script-failed";
    case K::kSolverFailure: return "solver-failure";
  }
  return "?";
}

double SessionMetrics::wall_force_percentile_N(double p, double bin_N) const {
  if (contact_steps == 0 || wall_force_histogram.empty()) return 0.0;
  const auto rank = static_cast<int64_t>(std::ceil(std::clamp(p, 0.0, 100.0) / 100.0 * static_cast<double>(contact_steps)));
  int64_t seen = 0;
  for (size_t b = 0; b < wall_force_histogram.size(); ++b) {
    seen += wall_force_histogram[b];
    if (seen >= std::max<int64_t>(rank, 1)) return (static_cast<double>(b) + 0.5) * bin_N;
  }
  return (static_cast<double>(wall_force_histogram.size()) - 0.5) * bin_N;
}

SessionModel make_session_model(const Scenario& scenario, const VesselModel& vessel, const std::vector<InstrumentSpec>& specs,
                                const Centreline* centreline, const std::vector<Landmark>* landmarks) {
  SessionModel m;
  m.scenario = scenario;
  m.vessel = vessel;
  m.specs = specs;
  if (specs.size() != scenario.instruments.size())
    throw InputError("instruments", std::to_string(specs.size()) + " catalogue entries for " + std::to_string(scenario.instruments.size()) +
                                        " scenario instruments");
  if (scenario.instruments.empty()) throw InputError("/instruments", "the scenario has no instrument; accepted: 1 to 3");
  if (vessel.has_lumen() && !(vessel.sdf_mm(scenario.access.point_mm) < 0.0))
    throw InputError("/access/point_mm", "lies outside the lumen (signed distance " + format_number(vessel.sdf_mm(scenario.access.point_mm)) +
                                             " mm); accepted: a point inside the vessel");
  Sheath sheath;
  sheath.point_mm = scenario.access.point_mm;
  sheath.direction = scenario.access.direction.normalized();
  Vector3d bend = scenario.access.bend_towards;
  bend -= bend.dot(sheath.direction) * sheath.direction;
  if (bend.norm() < 1e-6) bend = sheath.direction.unitOrthogonal();
  sheath.bend_towards = bend.normalized();
  RodDiscretisation d;  // the navigation scenes' cut: 1 mm over the distal 60 mm, 3 mm beyond
  d.fine_length_mm = 60.0;
  d.proximal_element_mm = 3.0;
  d.max_nodes = 250;
  for (size_t i = 0; i < specs.size(); ++i) {
    m.instruments.rods.push_back(make_rod_model(specs[i], sheath, d));
    m.roles.push_back(scenario.instruments[i].role.empty() ? specs[i].id : scenario.instruments[i].role);
    m.initial_depth_mm.push_back(scenario.instruments[i].initial_depth_mm);
  }
  for (size_t i = 0; i < specs.size(); ++i) {
    const std::string& outer = scenario.instruments[i].inside;
    if (outer.empty()) continue;
    const auto it = std::find(m.roles.begin(), m.roles.end(), outer);
    if (it == m.roles.end())
      throw InputError("/instruments/" + std::to_string(i) + "/inside", "'" + outer + "' is no instrument role; accepted: " + join(m.roles));
    run_inside(m.instruments, static_cast<int>(i), static_cast<int>(it - m.roles.begin()));
  }
  m.instruments.contact.event_force_N = scenario.scoring.perforation_force_N;
  // named points: targets, then the bundle's landmarks (a landmark named like a target is skipped)
  for (const ScenarioTarget& t : scenario.targets) {
    m.point_names.push_back(t.name);
    m.points_mm.push_back(t.point_mm);
  }
  for (const Landmark& l : landmarks ? *landmarks : vessel.landmarks()) {
    if (std::find(m.point_names.begin(), m.point_names.end(), l.name) != m.point_names.end()) continue;
    m.point_names.push_back(l.name);
    m.points_mm.push_back(l.position_mm);
  }
  m.centreline = centreline ? *centreline : vessel.centreline();
  const Centreline& c = m.centreline;
  for (const Centreline::Branch& b : c.branches) {
    if (b.name.empty()) continue;
    // a named vessel may run over several branches (between junctions): join them under one name
    auto it = std::find_if(m.branches.begin(), m.branches.end(), [&](const SessionBranch& x) { return x.name == b.name; });
    if (it == m.branches.end()) {
      m.branches.push_back(SessionBranch{b.name, {}, {}});
      it = m.branches.end() - 1;
    }
    for (int32_t id : b.nodes) {
      it->points_mm.push_back(c.nodes[static_cast<size_t>(id)].position_mm);
      it->radii_mm.push_back(c.nodes[static_cast<size_t>(id)].radius_mm);
    }
  }
  for (size_t g = 0; g < scenario.task.goals.size(); ++g) {
    const ScenarioGoal& goal = scenario.task.goals[g];
    int t = -1;
    for (size_t k = 0; k < scenario.targets.size(); ++k)
      if (scenario.targets[k].name == goal.target) t = static_cast<int>(k);
    if (t < 0) throw InputError("/task/goals/" + std::to_string(g) + "/target", "'" + goal.target + "' is no target of the scenario");
    int r = -1;
    if (!goal.instrument.empty()) {
      const auto it = std::find(m.roles.begin(), m.roles.end(), goal.instrument);
      if (it == m.roles.end())
        throw InputError("/task/goals/" + std::to_string(g) + "/instrument", "'" + goal.instrument + "' is no instrument role; accepted: " + join(m.roles));
      r = static_cast<int>(it - m.roles.begin());
    }
    m.goal_target.push_back(t);
    m.goal_rod.push_back(r);
  }
  return m;
}

ScriptNames script_names(const SessionModel& m) {
  ScriptNames n;
  n.roles = m.roles;
  n.points = m.point_names;
  for (const SessionBranch& b : m.branches) n.branches.push_back(b.name);
  for (const ScenarioTarget& t : m.scenario.targets) n.targets.push_back(t.name);
  n.carm_presets.push_back("AP");
  for (const CArmPreset& p : m.scenario.carm_presets)
    if (p.name != "AP") n.carm_presets.push_back(p.name);
  return n;
}

SessionState start_session(const SessionModel& m, double duration_s) {
  SessionState s;
  s.sim = init_state(m.instruments, m.initial_depth_mm);
  s.inputs.instruments.resize(m.instruments.rods.size());
  for (size_t r = 0; r < s.inputs.instruments.size(); ++r) {
    s.inputs.instruments[r].depth_mm = m.initial_depth_mm[r];
    s.inputs.instruments[r].roll_rad = 0.0;
  }
  s.goal_reached.assign(m.goal_target.size(), false);
  s.goal_time_s.assign(m.goal_target.size(), -1.0);
  s.metrics.tip_path_mm.assign(m.instruments.rods.size(), 0.0);
  s.metrics.wall_force_histogram.assign(static_cast<size_t>(m.wall_force_bins), 0);
  for (const RodState& r : s.sim.rods) s.last_tip_mm.push_back(r.tip_mm);
  s.events.reserve(4096);
  s.samples.reserve(static_cast<size_t>(std::max(0.0, duration_s) * 100.0) + 16);
  return s;
}

namespace {

void push_event(SessionState& s, SessionEvent::Kind k, int index, double value) {
  if (s.events.size() == s.events.capacity()) {
    ++s.dropped_events;
    return;
  }
  s.events.push_back(SessionEvent{k, s.time_s, index, value});
}

// the rod whose tip is farthest in (the largest depth beyond the sheath, the inner one on ties)
int deepest_rod(const SessionState& s) {
  int best = 0;
  for (size_t r = 1; r < s.sim.rods.size(); ++r)
    if (s.sim.rods[r].depth_mm >= s.sim.rods[static_cast<size_t>(best)].depth_mm) best = static_cast<int>(r);
  return best;
}

Vector3d nearest_on_polyline(const std::vector<Vector3d>& line, const Vector3d& p, size_t& segment, double& t) {
  double best = std::numeric_limits<double>::infinity();
  Vector3d q_best = line.empty() ? p : line.front();
  segment = 0;
  t = 0.0;
  for (size_t k = 0; k + 1 < line.size(); ++k) {
    const Vector3d e = line[k + 1] - line[k];
    const double l2 = e.squaredNorm();
    const double u = l2 > 0 ? std::clamp((p - line[k]).dot(e) / l2, 0.0, 1.0) : 0.0;
    const Vector3d q = line[k] + u * e;
    const double d = (q - p).squaredNorm();
    if (d < best) best = d, q_best = q, segment = k, t = u;
  }
  return q_best;
}

}  // namespace

const Centreline& session_centreline(const SessionModel& m) { return m.centreline; }

Vector3d vessel_axis_at(const SessionModel& m, const Vector3d& p, Vector3d* on_axis_mm) {
  // the vessel the point is in: of the branches whose tube holds it, the widest (near an ostium
  // both the trunk and the side branch hold it, and the trunk is the vessel it travels in); of
  // none, the nearest
  double best_key = std::numeric_limits<double>::infinity();
  Vector3d axis = Vector3d::Zero();
  if (on_axis_mm) *on_axis_mm = p;
  for (const SessionBranch& b : m.branches) {
    if (b.points_mm.size() < 2) continue;
    size_t seg = 0;
    double t = 0.0;
    const Vector3d q = nearest_on_polyline(b.points_mm, p, seg, t);
    const double d = (q - p).norm();
    const double r = (1.0 - t) * b.radii_mm[seg] + t * b.radii_mm[std::min(seg + 1, b.radii_mm.size() - 1)];
    // inside: rank by -radius (widest first, all below any outside key); outside: by distance
    const double key = d <= r ? -1e6 - r : d;
    const Vector3d e = b.points_mm[seg + 1] - b.points_mm[seg];
    if (key < best_key && e.squaredNorm() > 0) {
      best_key = key;
      axis = e.normalized();
      if (on_axis_mm) *on_axis_mm = q;
    }
  }
  return axis;
}

Vector3d SessionWorld::tip_mm(int role) const { return s_.sim.rods[static_cast<size_t>(role)].tip_mm; }
Vector3d SessionWorld::tip_direction(int role) const { return s_.sim.rods[static_cast<size_t>(role)].tip_direction; }
double SessionWorld::depth_mm(int role) const { return s_.sim.rods[static_cast<size_t>(role)].depth_mm; }
Vector3d SessionWorld::point_mm(int point) const { return m_.points_mm[static_cast<size_t>(point)]; }
bool SessionWorld::reached(int target) const {
  for (size_t g = 0; g < m_.goal_target.size(); ++g)
    if (m_.goal_target[g] == target && s_.goal_reached[g]) return true;
  return false;
}

bool SessionWorld::in_branch(int branch, const Vector3d& p) const {
  // inside the branch's tube (within its radius of its centreline) and 2 mm clear of every other
  // branch's: a tip in the parent vessel beside the opening, or in the opening, is not in the
  // branch yet
  for (size_t k = 0; k < m_.branches.size(); ++k) {
    const SessionBranch& b = m_.branches[k];
    if (b.points_mm.size() < 2) continue;
    size_t seg = 0;
    double t = 0.0;
    const double d = (nearest_on_polyline(b.points_mm, p, seg, t) - p).norm();
    const double r = (1.0 - t) * b.radii_mm[seg] + t * b.radii_mm[std::min(seg + 1, b.radii_mm.size() - 1)];
    if (static_cast<int>(k) == branch ? d > r : d <= r + 2.0) return false;
  }
  return true;
}

double SessionWorld::facing_error_rad(int role, int point) const {
  const RodState& rs = s_.sim.rods[static_cast<size_t>(role)];
  const Vector3d dir = rs.tip_direction;
  Vector3d centre = rs.tip_mm;
  Vector3d axis = vessel_axis_at(m_, rs.tip_mm, &centre);
  if (axis.squaredNorm() == 0.0) axis = m_.instruments.rods[static_cast<size_t>(role)].sheath.direction.normalized();
  if (axis.dot(dir) < 0) axis = -axis;  // along the tip's travel
  // the side of the vessel the point lies on, seen from its axis at the tip
  const Vector3d to = point_mm(point) - centre;
  const Vector3d side = dir - dir.dot(axis) * axis, want = to - to.dot(axis) * axis;
  if (side.norm() < 1e-9 || want.norm() < 1e-9) return M_PI;  // a straight tip, or the point on the axis: it cannot face it
  return std::atan2(side.cross(want).dot(axis), side.dot(want));
}

double SessionWorld::tip_off_axis(int role) const {
  const RodState& rs = s_.sim.rods[static_cast<size_t>(role)];
  Vector3d axis = vessel_axis_at(m_, rs.tip_mm);
  if (axis.squaredNorm() == 0.0) axis = m_.instruments.rods[static_cast<size_t>(role)].sheath.direction.normalized();
  return rs.tip_direction.cross(axis).norm();
}

void apply_session_actions(const SessionModel& m, const ScriptActions& a, SessionState& s) {
  if (a.fluoro == 1 && !s.fluoro_on) {
    s.fluoro_on = true;
    s.next_pulse_s = s.time_s;  // the first pulse at once
    push_event(s, SessionEvent::Kind::kFluoroOn, 0, 0.0);
  } else if (a.fluoro == 0 && s.fluoro_on) {
    s.fluoro_on = false;
    push_event(s, SessionEvent::Kind::kFluoroOff, 0, 0.0);
  }
  if (a.inject_ml > 0.0) {
    s.inject_left_ml += a.inject_ml;
    s.inject_rate_ml_per_s = a.inject_ml_per_s;
    push_event(s, SessionEvent::Kind::kInjectStart, s.active_rod, a.inject_ml);
  }
  if (!a.carm.empty() || a.carm_angles) {
    double lao = a.carm_lao_deg, cra = a.carm_cranial_deg;
    int preset = -1;
    if (!a.carm.empty()) {
      lao = cra = 0.0;
      for (size_t p = 0; p < m.scenario.carm_presets.size(); ++p)
        if (m.scenario.carm_presets[p].name == a.carm) {
          lao = m.scenario.carm_presets[p].lao_deg;
          cra = m.scenario.carm_presets[p].cranial_deg;
          preset = static_cast<int>(p);
        }
    }
    if (lao != s.carm_lao_deg || cra != s.carm_cranial_deg) {
      ++s.metrics.carm_changes;
      s.carm_lao_deg = lao;
      s.carm_cranial_deg = cra;
      push_event(s, SessionEvent::Kind::kCArm, preset, lao);
    }
  }
  if (a.select >= 0 && a.select != s.active_rod) {
    s.active_rod = a.select;
    ++s.metrics.instrument_exchanges;
    push_event(s, SessionEvent::Kind::kSelect, a.select, 0.0);
  }
}

void compute_session_inputs(const SessionModel& m, const SessionControls& c, SessionState& s) {
  const double dt = m.instruments.solver.dt_s;
  const SessionWorld world(m, s);
  for (size_t r = 0; r < s.inputs.instruments.size(); ++r) {
    InstrumentInput& u = s.inputs.instruments[r];
    const RodState& rs = s.sim.rods[r];
    const bool device_depth = r < c.device_depth_mm.size() && std::isfinite(c.device_depth_mm[r]);
    const bool device_roll = r < c.device_roll_rad.size() && std::isfinite(c.device_roll_rad[r]);
    const ScriptMotion mo = r < c.motion.size() ? c.motion[r] : ScriptMotion{};
    if (device_depth) {
      u.depth_mode = InstrumentInput::Mode::kPosition;
      u.depth_mm = c.device_depth_mm[r];
    } else {
      switch (mo.depth) {
        case ScriptMotion::Depth::kKeep:
          break;
        case ScriptMotion::Depth::kSpeed:
          u.depth_mode = InstrumentInput::Mode::kVelocity;
          u.depth_speed_mm_per_s = mo.depth_value;
          break;
        case ScriptMotion::Depth::kTo:
        case ScriptMotion::Depth::kBy: {
          const double origin = r < c.origin_depth_mm.size() ? c.origin_depth_mm[r] : rs.depth_mm;
          const double goal = mo.depth == ScriptMotion::Depth::kTo ? mo.depth_value : origin + mo.depth_value;
          const double gap = goal - rs.depth_mm;
          if (std::abs(gap) <= mo.depth_speed_mm_per_s * dt) {
            u.depth_mode = InstrumentInput::Mode::kPosition;
            u.depth_mm = goal;
          } else {
            u.depth_mode = InstrumentInput::Mode::kVelocity;
            u.depth_speed_mm_per_s = std::copysign(mo.depth_speed_mm_per_s, gap);
          }
          break;
        }
      }
    }
    if (device_roll) {
      u.roll_mode = InstrumentInput::Mode::kPosition;
      u.roll_rad = c.device_roll_rad[r];
    } else {
      switch (mo.roll) {
        case ScriptMotion::Roll::kKeep:
          break;
        case ScriptMotion::Roll::kSpeed:
          u.roll_mode = InstrumentInput::Mode::kVelocity;
          u.roll_speed_rad_per_s = mo.roll_value;
          break;
        case ScriptMotion::Roll::kTo:
        case ScriptMotion::Roll::kBy: {
          const double origin = r < c.origin_roll_rad.size() ? c.origin_roll_rad[r] : rs.roll_rad;
          const double goal = mo.roll == ScriptMotion::Roll::kTo ? mo.roll_value : origin + mo.roll_value;
          const double gap = goal - rs.roll_rad;
          if (std::abs(gap) <= mo.roll_speed_rad_per_s * dt) {
            u.roll_mode = InstrumentInput::Mode::kPosition;
            u.roll_rad = goal;
          } else {
            u.roll_mode = InstrumentInput::Mode::kVelocity;
            u.roll_speed_rad_per_s = std::copysign(mo.roll_speed_rad_per_s, gap);
          }
          break;
        }
        case ScriptMotion::Roll::kAim: {
          // hold the tip's side on the point's: a roll rate proportional to the angle left
          const double err = world.facing_error_rad(static_cast<int>(r), mo.aim_point);
          u.roll_mode = InstrumentInput::Mode::kVelocity;
          u.roll_speed_rad_per_s = std::abs(err) >= M_PI ? 0.0 : std::clamp(4.0 * err, -3.0, 3.0);
          break;
        }
      }
    }
  }
}

void advance_session(const SessionModel& m, SessionState& s) {
  const double dt = m.instruments.solver.dt_s;
  const int64_t failures_before = s.sim.stats.solver_failures;
  step(m.instruments, m.vessel, s.inputs, s.sim);
  s.time_s += dt;
  ++s.steps;
  if (s.sim.stats.solver_failures > failures_before) push_event(s, SessionEvent::Kind::kSolverFailure, 0, 0.0);
  SessionMetrics& mt = s.metrics;
  mt.solver_failures = s.sim.stats.solver_failures;
  mt.unconverged_steps = s.sim.stats.unconverged_steps;
  // ---- fluoroscopy and contrast
  s.pulse_this_step = false;
  if (s.fluoro_on) {
    mt.fluoro_time_s += dt;
    // the step covers [t - dt, t): a pulse at p falls in it when p < t (the one at exactly t
    // belongs to the next step), so a pedal held for 1 s gives 15 pulses at 15/s
    if (s.next_pulse_s < s.time_s - 1e-9) {
      s.pulse_this_step = true;
      ++mt.fluoro_frames;
      mt.dose_units += m.dose_per_pulse;
      s.next_pulse_s += 1.0 / m.pulse_rate_hz;
    }
  }
  if (s.inject_left_ml > 0.0) {
    const double ml = std::min(s.inject_left_ml, s.inject_rate_ml_per_s * dt);
    s.inject_left_ml -= ml;
    mt.contrast_ml += ml;
    if (s.inject_left_ml <= 1e-12) {
      s.inject_left_ml = 0.0;
      push_event(s, SessionEvent::Kind::kInjectEnd, 0, mt.contrast_ml);
    }
  }
  // ---- tips and goals
  for (size_t r = 0; r < s.sim.rods.size(); ++r) {
    mt.tip_path_mm[r] += (s.sim.rods[r].tip_mm - s.last_tip_mm[r]).norm();
    s.last_tip_mm[r] = s.sim.rods[r].tip_mm;
  }
  if (s.goals_done < static_cast<int>(m.goal_target.size())) {
    const size_t g = static_cast<size_t>(s.goals_done);
    const ScenarioTarget& t = m.scenario.targets[static_cast<size_t>(m.goal_target[g])];
    const int rod = m.goal_rod[g] >= 0 ? m.goal_rod[g] : deepest_rod(s);
    if ((s.sim.rods[static_cast<size_t>(rod)].tip_mm - t.point_mm).norm() <= t.radius_mm) {
      s.goal_reached[g] = true;
      s.goal_time_s[g] = s.time_s;
      ++s.goals_done;
      push_event(s, SessionEvent::Kind::kGoalReached, static_cast<int>(g), s.time_s);
    }
  }
  // the procedure runs until its last goal is met (a task without goals: the whole session)
  const bool open_goals = s.goals_done < static_cast<int>(m.goal_target.size());
  if (open_goals || m.goal_target.empty() || s.goal_time_s.back() == s.time_s) mt.procedure_time_s = s.time_s;
  // ---- wall force
  const double f = s.sim.stats.max_wall_force_N;
  if (s.sim.stats.contacts > 0 && f > 0.0) {
    ++mt.contact_steps;
    mt.sum_wall_force_N += f;
    const auto bin = static_cast<size_t>(std::min<double>(f / m.wall_force_bin_N, static_cast<double>(m.wall_force_bins - 1)));
    ++mt.wall_force_histogram[bin];
  }
  mt.max_wall_force_N = std::max(mt.max_wall_force_N, f);
  const ScenarioScoring& sc = m.scenario.scoring;
  if (f > sc.unsafe_force_N) {
    if (!s.in_unsafe) {
      s.in_unsafe = true;
      s.unsafe_since_s = s.time_s;
      push_event(s, SessionEvent::Kind::kUnsafeContactStart, 0, f);
    }
    mt.unsafe_contact_time_s += dt;
  } else if (s.in_unsafe) {
    s.in_unsafe = false;
    if (s.time_s - s.unsafe_since_s >= 0.1 - 1e-9) ++mt.unsafe_contacts;
    push_event(s, SessionEvent::Kind::kUnsafeContactEnd, 0, s.time_s - s.unsafe_since_s);
  }
  if (f > sc.perforation_force_N) {
    if (!s.in_perforation) {
      s.in_perforation = true;
      ++mt.perforation_events;
      push_event(s, SessionEvent::Kind::kPerforationRisk, 0, f);
    }
  } else {
    s.in_perforation = false;
  }
  // ---- a sample every 10 ms
  if (s.steps % 10 == 0 && s.samples.size() < s.samples.capacity()) {
    SessionSample x;
    x.time_s = static_cast<float>(s.time_s);
    x.max_wall_force_N = static_cast<float>(f);
    for (size_t r = 0; r < std::min<size_t>(3, s.sim.rods.size()); ++r) x.depth_mm[r] = static_cast<float>(s.sim.rods[r].depth_mm);
    x.fluoro = s.fluoro_on;
    const Vector3d tip = s.sim.rods[static_cast<size_t>(deepest_rod(s))].tip_mm;
    x.tip_mm = {static_cast<float>(tip.x()), static_cast<float>(tip.y()), static_cast<float>(tip.z())};
    s.samples.push_back(x);
  }
}

void session_step(const SessionModel& m, const SessionControls& c, SessionState& s) {
  apply_session_actions(m, c.actions, s);
  compute_session_inputs(m, c, s);
  advance_session(m, s);
}

std::vector<CriterionResult> score_session(const SessionModel& m, const SessionState& s, double& score) {
  const ScenarioTask& task = m.scenario.task;
  const ScenarioScoring& sc = m.scenario.scoring;
  // an unsafe contact still going on at the end counts when it has lasted 0.1 s
  int unsafe = s.metrics.unsafe_contacts;
  if (s.in_unsafe && s.time_s - s.unsafe_since_s >= 0.1 - 1e-9) ++unsafe;
  const bool all = s.goals_done == static_cast<int>(m.goal_target.size());
  std::vector<CriterionResult> out = {
      {"targets_reached", static_cast<double>(s.goals_done), static_cast<double>(m.goal_target.size()), all, 1.0},
      {"time_limit", s.metrics.procedure_time_s, task.time_limit_s, all && s.metrics.procedure_time_s <= task.time_limit_s, 1.0},
      {"fluoro_budget", s.metrics.fluoro_time_s, task.fluoro_budget_s, s.metrics.fluoro_time_s <= task.fluoro_budget_s, 1.0},
      {"contrast_budget", s.metrics.contrast_ml, task.contrast_budget_ml, s.metrics.contrast_ml <= task.contrast_budget_ml + 1e-9, 1.0},
      {"unsafe_contacts", static_cast<double>(unsafe), 0.0, unsafe == 0, 1.0},
      {"perforation_risk", static_cast<double>(s.metrics.perforation_events), 0.0, s.metrics.perforation_events == 0, 1.0},
      {"max_wall_force", s.metrics.max_wall_force_N, sc.perforation_force_N, s.metrics.max_wall_force_N <= sc.perforation_force_N, 1.0},
  };
  double total = 0.0, got = 0.0;
  for (CriterionResult& c : out) {
    const auto it = sc.weights.find(c.criterion);
    c.weight = it != sc.weights.end() ? it->second : 1.0;  // unlisted criteria weigh 1
    total += c.weight;
    if (c.passed) got += c.weight;
  }
  score = total > 0.0 ? 100.0 * got / total : 0.0;
  return out;
}

}  // namespace vasculab

namespace vasculab {

void script_controls(const ScriptState& ss, const ScriptActions& actions, SessionControls& c) {
  c.motion = ss.motion;  // same size every tick: no allocation after the first
  c.origin_depth_mm = ss.motion_origin_depth_mm;
  c.origin_roll_rad = ss.motion_origin_roll_rad;
  c.actions = actions;
}

SessionRunResult run_script_session(const SessionModel& m, const SessionScript& script, const SessionRunOptions& o, SessionState& s,
                                    SessionObserver* observer) {
  SessionRunResult res;
  const double limit_s = o.duration_s > 0.0 ? o.duration_s : m.scenario.task.time_limit_s;
  ScriptState ss = start_script(script);
  SessionControls controls;
  ScriptActions actions;
  std::vector<double> depth(s.sim.rods.size()), roll(s.sim.rods.size());
  const auto t0 = std::chrono::steady_clock::now();
  const double dt = m.instruments.solver.dt_s;
  for (;;) {
    for (size_t r = 0; r < s.sim.rods.size(); ++r) depth[r] = s.sim.rods[r].depth_mm, roll[r] = s.sim.rods[r].roll_rad;
    const bool was_done = script_done(script, ss);
    advance_script(script, SessionWorld(m, s), s.time_s, depth, roll, ss, actions);
    if (actions.step_started >= 0) push_event(s, SessionEvent::Kind::kScriptStep, actions.step_started, 0.0);
    if (ss.failed && !res.script_failed) {
      res.script_failed = true;
      res.failure = ss.failure;
      push_event(s, SessionEvent::Kind::kScriptFailed, ss.step, 0.0);
      res.stopped_because = "script failed";
      break;
    }
    const bool all_goals = s.goals_done == static_cast<int>(m.goal_target.size());
    if (script_done(script, ss) && was_done && o.stop_when_done && all_goals) {
      res.stopped_because = "script done";
      break;
    }
    if (s.time_s >= limit_s - 1e-9) {
      res.stopped_because = o.duration_s > 0.0 ? "duration" : "time limit";
      break;
    }
    script_controls(ss, actions, controls);
    session_step(m, controls, s);
    if (observer) observer->on_step(m, controls, s);
    if (observer && observer->wants_stop()) {
      res.stopped_because = "window closed";
      break;
    }
    if (o.realtime) std::this_thread::sleep_until(t0 + std::chrono::duration<double>(static_cast<double>(s.steps) * dt));
  }
  res.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace vasculab
