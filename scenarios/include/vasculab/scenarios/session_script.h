#pragma once
// The engineers' session script (issue 11, `vasculab run --script FILE`): a timeline of steps,
// each setting instrument motions (which persist until a later step changes them) and session
// actions (fluoroscopy, contrast, C-arm, instrument selection), then waiting until a condition
// holds. Format "vasculab-session-script" version 1 (scenarios/SCRIPT.md):
//
//   {"format": "vasculab-session-script", "format_version": 1,
//    "steps": [
//      {"note": "push both up the iliac",
//       "move": {"wire": {"speed_mm_per_s": 40}, "catheter": {"speed_mm_per_s": 40}},
//       "until": {"tip": "wire", "superior_of": "left_renal_ostium", "by_mm": 12}, "timeout_s": 20},
//      {"move": {"wire": {"speed_mm_per_s": 0, "aim": "left_renal_ostium"}, "catheter": {"speed_mm_per_s": 0}},
//       "until": {"tip": "wire", "faces": "left_renal_ostium", "within_deg": 15, "for_s": 0.1}},
//      {"fluoro": true, "inject": {"ml": 5, "ml_per_s": 3}, "carm": "LAO30"},
//      {"until": {"after_s": 2}}]}
//
// Motions per role: "speed_mm_per_s" (velocity; negative retracts), or "to_depth_mm" (moves
// there at |speed_mm_per_s|, default 20 mm/s, then holds), "by_mm" (relative to the depth when the
// step starts); roll by "roll_speed_rad_per_s", "to_roll_rad", "by_rad" (at |roll_speed|, default
// 1 rad/s) or "aim": a named point (the roll is steered so the tip faces it across the vessel's
// axis); "stop": true stops both. Conditions: "after_s" (since the step began); for a role's tip:
// "within_mm" + "of" POINT, "superior_of" / "inferior_of" POINT + "by_mm", "in_branch" NAME
// (within the branch's radius of its centreline, 2 mm clear of every other branch's), "faces" POINT +
// "within_deg"; "depth" ROLE with "at_least_mm" / "at_most_mm"; "reached" TARGET (a goal met);
// "all" / "any" of a list; any condition may add "for_s" (held that long). A step without "until"
// ends at once. A step that times out ("timeout_s", default 60) ends the script as failed. A step
// may go back when it ends: "retry": {"if": CONDITION, "goto": STEP, "max": N} (default 5 times;
// the step a miss should start again from, e.g. turning the tip once more).
// Points are the scenario's targets and the bundle's landmarks; branches the centreline's names.
#include <Eigen/Dense>

#include <cstdint>
#include <string>
#include <vector>

namespace vasculab {

/// One condition node; composite nodes list their children's indices in `children`.
struct ScriptCondition {
  enum class Kind { kAfter, kWithin, kSuperiorOf, kInferiorOf, kInBranch, kFaces, kDepthAtLeast, kDepthAtMost, kReached, kAll, kAny };
  Kind kind = Kind::kAfter;
  int role = -1;        ///< the instrument (index into the script's roles)
  int point = -1;       ///< a named point (index into the script's points)
  int branch = -1;      ///< a branch (index into the script's branches)
  int target = -1;      ///< a goal target (index into the script's targets)
  double value = 0.0;   ///< s, mm or degrees as the kind says
  double hold_s = 0.0;  ///< must hold this long ("for_s")
  std::vector<int> children;
};

/// What a step does to one instrument's depth and roll.
struct ScriptMotion {
  enum class Depth { kKeep, kSpeed, kTo, kBy };
  enum class Roll { kKeep, kSpeed, kTo, kBy, kAim };
  Depth depth = Depth::kKeep;
  double depth_value = 0.0;           ///< mm/s for kSpeed, mm for kTo and kBy
  double depth_speed_mm_per_s = 20.0; ///< for kTo and kBy (> 0)
  Roll roll = Roll::kKeep;
  double roll_value = 0.0;            ///< rad/s for kSpeed, rad for kTo and kBy
  double roll_speed_rad_per_s = 1.0;  ///< for kTo and kBy (> 0)
  int aim_point = -1;                 ///< for kAim
};

struct ScriptStep {
  std::string note;
  std::vector<ScriptMotion> motion;  ///< one per role (kKeep where the step says nothing)
  int fluoro = -1;                   ///< -1 unchanged, 0 off, 1 on
  double inject_ml = 0.0, inject_ml_per_s = 0.0;  ///< an injection started by this step (ml > 0)
  std::string carm;                  ///< a C-arm preset name (empty: unchanged)
  bool carm_angles = false;          ///< or explicit angles
  double carm_lao_deg = 0.0, carm_cranial_deg = 0.0;
  int select = -1;                   ///< the role made active (-1 unchanged)
  int until = -1;                    ///< root condition (-1: none, the step ends at once)
  double timeout_s = 60.0;
  int retry_if = -1;                 ///< when the step ends and this holds, go back to step retry_goto
  int retry_goto = -1;
  int retry_max = 5;                 ///< at most this many times
};

/// A parsed script, its names resolved against a session's roles, points, branches and targets.
struct SessionScript {
  std::vector<std::string> roles, points, branches, targets;  ///< the names the indices refer to
  std::vector<ScriptStep> steps;
  std::vector<ScriptCondition> conditions;
  std::string source;
};

/// The names a script may use (from the scenario and its bundle).
struct ScriptNames {
  std::vector<std::string> roles;     ///< instrument roles, in the session's rod order
  std::vector<std::string> points;    ///< targets and landmarks
  std::vector<std::string> branches;  ///< centreline branch names
  std::vector<std::string> targets;   ///< goal targets
  std::vector<std::string> carm_presets;
};

/// Parses a script and resolves its names. InputError(source, "<JSON pointer>: <what>") for
/// anything malformed, out of range or naming an unknown role, point, branch, target or preset
/// (with the accepted names).
SessionScript parse_session_script(const std::string& json_text, const std::string& source, const ScriptNames& names);
SessionScript load_session_script(const std::string& path, const ScriptNames& names);

/// What a condition is evaluated against: the session's view at this tick.
class ScriptWorld {
 public:
  virtual ~ScriptWorld() = default;
  virtual Eigen::Vector3d tip_mm(int role) const = 0;
  virtual Eigen::Vector3d tip_direction(int role) const = 0;
  virtual double depth_mm(int role) const = 0;
  virtual Eigen::Vector3d point_mm(int point) const = 0;
  /// True when p lies within the branch's radius of its centreline and more than 2 mm beyond
  /// every other branch's radius of theirs (past the opening).
  virtual bool in_branch(int branch, const Eigen::Vector3d& p_mm) const = 0;
  /// The signed angle (rad) from the tip's direction to the side of the vessel the point lies on
  /// (from the vessel's axis at the tip), both taken across that axis (> 0: a right-handed turn about the axis, oriented along the tip); pi when
  /// either has no component across the axis.
  virtual double facing_error_rad(int role, int point) const = 0;
  /// The sine of the angle between the tip's direction and the vessel's axis at the tip (how far
  /// a shaped tip points sideways; "faces" needs at least 0.3, about 17 degrees).
  virtual double tip_off_axis(int role) const = 0;
  virtual bool reached(int target) const = 0;
};

/// Where the script is. Plain value; sized by start_script.
struct ScriptState {
  int step = 0;               ///< the step running (== steps.size(): finished)
  double step_start_s = 0.0;
  bool started = false;       ///< the current step's actions were issued
  bool failed = false;        ///< a step timed out
  std::string failure;        ///< why (set once)
  std::vector<double> held_since_s;   ///< per condition: when it began to hold (-1: not holding)
  std::vector<int> retries;           ///< per step: how often its retry went back
  std::vector<ScriptMotion> motion;   ///< per role: the latched motion
  std::vector<double> motion_origin_depth_mm, motion_origin_roll_rad;  ///< depth/roll when the motion began (kBy)
};

ScriptState start_script(const SessionScript& script);

/// What the session does this tick besides moving the instruments.
struct ScriptActions {
  int fluoro = -1;
  double inject_ml = 0.0, inject_ml_per_s = 0.0;
  std::string carm;
  bool carm_angles = false;
  double carm_lao_deg = 0.0, carm_cranial_deg = 0.0;
  int select = -1;
  int step_started = -1;  ///< the step whose actions these are (-1: none this tick)
};

/// Advances the script to time t_s: ends the current step when its condition holds (then starts
/// the next, issuing its actions into `actions` and latching its motions), or fails it on timeout.
/// At most one step starts per tick. `depth_mm` / `roll_rad` per role: the instruments now (for
/// relative motions). Allocation-free after start_script (the note and carm strings aside).
void advance_script(const SessionScript& script, const ScriptWorld& world, double t_s, const std::vector<double>& depth_mm,
                    const std::vector<double>& roll_rad, ScriptState& state, ScriptActions& actions);

/// True when the script has run all its steps or failed.
inline bool script_done(const SessionScript& script, const ScriptState& s) {
  return s.failed || s.step >= static_cast<int>(script.steps.size());
}

}  // namespace vasculab
