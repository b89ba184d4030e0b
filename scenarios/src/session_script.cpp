// The session script: parsing with JSON Pointers in every error, and the step machine
// (session_script.h).
#include "vasculab/scenarios/session_script.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"

namespace vasculab {

namespace {

using Json = nlohmann::json;

class Parser {
 public:
  Parser(std::string source, const ScriptNames& names, SessionScript& out) : source_(std::move(source)), names_(names), out_(out) {}

  [[noreturn]] void fail(const std::string& ptr, const std::string& what) const {
    throw InputError(source_, (ptr.empty() ? std::string("/") : ptr) + ": " + what);
  }

  void keys(const Json& j, const std::string& ptr, const std::vector<std::string>& allowed) const {
    if (!j.is_object()) fail(ptr, "must be an object, got " + std::string(j.type_name()));
    for (const auto& [key, v] : j.items()) {
      (void)v;
      if (std::find(allowed.begin(), allowed.end(), key) == allowed.end())
        fail(ptr + "/" + key, "unknown key; did you mean `" + closest_name(key, allowed) + "`? (accepted: " + join(allowed) + ")");
    }
  }

  double number(const Json& j, const std::string& ptr, double lo, double hi, const char* accepted) const {
    if (!j.is_number()) fail(ptr, "must be a number (" + std::string(accepted) + "), got " + j.dump());
    const double v = j.get<double>();
    if (!std::isfinite(v) || v < lo || v > hi) fail(ptr, "is " + format_number(v) + "; accepted: " + accepted);
    return v;
  }

  int name(const Json& j, const std::string& ptr, const std::vector<std::string>& from, const char* what) const {
    if (!j.is_string()) fail(ptr, std::string("must be the name of a ") + what + ", got " + j.dump());
    const std::string s = j.get<std::string>();
    const auto it = std::find(from.begin(), from.end(), s);
    if (it == from.end()) {
      if (from.empty()) fail(ptr, std::string("'") + s + "' is not a " + what + " of this session: it has none");
      fail(ptr, std::string("'") + s + "' is not a " + what + " of this session; did you mean '" + closest_name(s, from) +
                    "'? (accepted: " + join(from) + ")");
    }
    return static_cast<int>(it - from.begin());
  }

  int condition(const Json& j, const std::string& ptr) {
    if (!j.is_object()) fail(ptr, "a condition must be an object, got " + j.dump());
    ScriptCondition c;
    if (j.contains("for_s")) c.hold_s = number(j.at("for_s"), ptr + "/for_s", 0.0, 3600.0, "0 to 3600 s");
    auto need = [&](const char* key) -> const Json& {
      if (!j.contains(key)) fail(ptr + "/" + key, "is required with this condition");
      return j.at(key);
    };
    if (j.contains("all") || j.contains("any")) {
      const char* key = j.contains("all") ? "all" : "any";
      keys(j, ptr, {key, "for_s"});
      c.kind = j.contains("all") ? ScriptCondition::Kind::kAll : ScriptCondition::Kind::kAny;
      const Json& list = j.at(key);
      if (!list.is_array() || list.empty()) fail(ptr + "/" + key, "must be a non-empty list of conditions");
      for (size_t i = 0; i < list.size(); ++i) c.children.push_back(condition(list[i], ptr + "/" + key + "/" + std::to_string(i)));
    } else if (j.contains("after_s")) {
      keys(j, ptr, {"after_s", "for_s"});
      c.kind = ScriptCondition::Kind::kAfter;
      c.value = number(j.at("after_s"), ptr + "/after_s", 0.0, 86400.0, "0 to 86400 s");
    } else if (j.contains("reached")) {
      keys(j, ptr, {"reached", "for_s"});
      c.kind = ScriptCondition::Kind::kReached;
      c.target = name(j.at("reached"), ptr + "/reached", names_.targets, "goal target");
    } else if (j.contains("depth")) {
      keys(j, ptr, {"depth", "at_least_mm", "at_most_mm", "for_s"});
      c.role = name(j.at("depth"), ptr + "/depth", names_.roles, "instrument role");
      if (j.contains("at_least_mm") == j.contains("at_most_mm")) fail(ptr, "a depth condition takes one of at_least_mm and at_most_mm");
      const bool least = j.contains("at_least_mm");
      c.kind = least ? ScriptCondition::Kind::kDepthAtLeast : ScriptCondition::Kind::kDepthAtMost;
      c.value = number(j.at(least ? "at_least_mm" : "at_most_mm"), ptr + (least ? "/at_least_mm" : "/at_most_mm"), 0.0, 5000.0, "0 to 5000 mm");
    } else if (j.contains("tip")) {
      c.role = name(j.at("tip"), ptr + "/tip", names_.roles, "instrument role");
      if (j.contains("within_mm")) {
        keys(j, ptr, {"tip", "within_mm", "of", "for_s"});
        c.kind = ScriptCondition::Kind::kWithin;
        c.value = number(j.at("within_mm"), ptr + "/within_mm", 0.0, 1000.0, "0 to 1000 mm");
        c.point = name(need("of"), ptr + "/of", names_.points, "named point");
      } else if (j.contains("superior_of") || j.contains("inferior_of")) {
        const bool sup = j.contains("superior_of");
        keys(j, ptr, {"tip", sup ? "superior_of" : "inferior_of", "by_mm", "for_s"});
        c.kind = sup ? ScriptCondition::Kind::kSuperiorOf : ScriptCondition::Kind::kInferiorOf;
        c.point = name(j.at(sup ? "superior_of" : "inferior_of"), ptr + (sup ? "/superior_of" : "/inferior_of"), names_.points, "named point");
        c.value = j.contains("by_mm") ? number(j.at("by_mm"), ptr + "/by_mm", -1000.0, 1000.0, "-1000 to 1000 mm") : 0.0;
      } else if (j.contains("in_branch")) {
        keys(j, ptr, {"tip", "in_branch", "for_s"});
        c.kind = ScriptCondition::Kind::kInBranch;
        c.branch = name(j.at("in_branch"), ptr + "/in_branch", names_.branches, "centreline branch");
      } else if (j.contains("faces")) {
        keys(j, ptr, {"tip", "faces", "within_deg", "for_s"});
        c.kind = ScriptCondition::Kind::kFaces;
        c.point = name(j.at("faces"), ptr + "/faces", names_.points, "named point");
        c.value = number(need("within_deg"), ptr + "/within_deg", 0.0, 180.0, "0 to 180 degrees");
      } else {
        fail(ptr, "a tip condition needs one of within_mm (with of), superior_of, inferior_of, in_branch, faces");
      }
    } else {
      fail(ptr, "unknown condition; accepted: after_s, reached, depth, tip (within_mm, superior_of, inferior_of, in_branch, faces), all, any");
    }
    out_.conditions.push_back(std::move(c));
    return static_cast<int>(out_.conditions.size() - 1);
  }

  ScriptMotion motion(const Json& j, const std::string& ptr) {
    keys(j, ptr, {"speed_mm_per_s", "to_depth_mm", "by_mm", "roll_speed_rad_per_s", "to_roll_rad", "by_rad", "aim", "stop"});
    ScriptMotion m;
    const int depth_keys = static_cast<int>(j.contains("to_depth_mm")) + static_cast<int>(j.contains("by_mm"));
    if (depth_keys > 1) fail(ptr, "takes at most one of to_depth_mm and by_mm");
    if (j.contains("stop")) {
      if (!j.at("stop").is_boolean() || !j.at("stop").get<bool>()) fail(ptr + "/stop", "must be true when given");
      if (j.size() > 1) fail(ptr, "stop takes no other key");
      m.depth = ScriptMotion::Depth::kSpeed;
      m.roll = ScriptMotion::Roll::kSpeed;
      return m;
    }
    if (j.contains("speed_mm_per_s")) {
      const double v = number(j.at("speed_mm_per_s"), ptr + "/speed_mm_per_s", -500.0, 500.0, "-500 to 500 mm/s");
      if (depth_keys == 0) {
        m.depth = ScriptMotion::Depth::kSpeed;
        m.depth_value = v;
      } else {
        if (v == 0.0) fail(ptr + "/speed_mm_per_s", "is 0 with a target depth; accepted: a speed other than 0");
        m.depth_speed_mm_per_s = std::abs(v);
      }
    }
    if (j.contains("to_depth_mm")) {
      m.depth = ScriptMotion::Depth::kTo;
      m.depth_value = number(j.at("to_depth_mm"), ptr + "/to_depth_mm", 0.0, 5000.0, "0 to 5000 mm");
    }
    if (j.contains("by_mm")) {
      m.depth = ScriptMotion::Depth::kBy;
      m.depth_value = number(j.at("by_mm"), ptr + "/by_mm", -5000.0, 5000.0, "-5000 to 5000 mm");
    }
    const int roll_keys = static_cast<int>(j.contains("to_roll_rad")) + static_cast<int>(j.contains("by_rad")) +
                          static_cast<int>(j.contains("aim"));
    if (roll_keys > 1) fail(ptr, "takes at most one of to_roll_rad, by_rad and aim");
    if (j.contains("roll_speed_rad_per_s")) {
      const double w = number(j.at("roll_speed_rad_per_s"), ptr + "/roll_speed_rad_per_s", -50.0, 50.0, "-50 to 50 rad/s");
      if (roll_keys == 0) {
        m.roll = ScriptMotion::Roll::kSpeed;
        m.roll_value = w;
      } else {
        if (w == 0.0) fail(ptr + "/roll_speed_rad_per_s", "is 0 with a target roll; accepted: a speed other than 0");
        m.roll_speed_rad_per_s = std::abs(w);
      }
    }
    if (j.contains("to_roll_rad")) {
      m.roll = ScriptMotion::Roll::kTo;
      m.roll_value = number(j.at("to_roll_rad"), ptr + "/to_roll_rad", -1000.0, 1000.0, "-1000 to 1000 rad");
    }
    if (j.contains("by_rad")) {
      m.roll = ScriptMotion::Roll::kBy;
      m.roll_value = number(j.at("by_rad"), ptr + "/by_rad", -1000.0, 1000.0, "-1000 to 1000 rad");
    }
    if (j.contains("aim")) {
      m.roll = ScriptMotion::Roll::kAim;
      m.aim_point = name(j.at("aim"), ptr + "/aim", names_.points, "named point");
    }
    if (j.empty()) fail(ptr, "moves nothing; accepted keys: speed_mm_per_s, to_depth_mm, by_mm, roll_speed_rad_per_s, to_roll_rad, by_rad, aim, stop");
    return m;
  }

  void step(const Json& j, const std::string& ptr, int index) {
    index_ = index;
    keys(j, ptr, {"note", "move", "fluoro", "inject", "carm", "select", "until", "timeout_s", "retry"});
    ScriptStep s;
    s.motion.resize(names_.roles.size());
    if (j.contains("note")) {
      if (!j.at("note").is_string()) fail(ptr + "/note", "must be text");
      s.note = j.at("note").get<std::string>();
    }
    if (j.contains("move")) {
      const Json& mv = j.at("move");
      if (!mv.is_object() || mv.empty()) fail(ptr + "/move", "must be an object of instrument roles to motions");
      for (const auto& [role, m] : mv.items()) {
        const int r = name(Json(role), ptr + "/move/" + role, names_.roles, "instrument role");
        s.motion[static_cast<size_t>(r)] = motion(m, ptr + "/move/" + role);
      }
    }
    if (j.contains("fluoro")) {
      if (!j.at("fluoro").is_boolean()) fail(ptr + "/fluoro", "must be true (pedal down) or false (released)");
      s.fluoro = j.at("fluoro").get<bool>() ? 1 : 0;
    }
    if (j.contains("inject")) {
      const Json& in = j.at("inject");
      keys(in, ptr + "/inject", {"ml", "ml_per_s"});
      if (!in.contains("ml")) fail(ptr + "/inject/ml", "is required");
      s.inject_ml = number(in.at("ml"), ptr + "/inject/ml", 0.1, 100.0, "0.1 to 100 ml");
      s.inject_ml_per_s = in.contains("ml_per_s") ? number(in.at("ml_per_s"), ptr + "/inject/ml_per_s", 0.1, 30.0, "0.1 to 30 ml/s") : 3.0;
    }
    if (j.contains("carm")) {
      const Json& c = j.at("carm");
      if (c.is_string()) {
        const int p = name(c, ptr + "/carm", names_.carm_presets, "C-arm preset");
        s.carm = names_.carm_presets[static_cast<size_t>(p)];
      } else {
        keys(c, ptr + "/carm", {"lao_deg", "cranial_deg"});
        s.carm_angles = true;
        s.carm_lao_deg = c.contains("lao_deg") ? number(c.at("lao_deg"), ptr + "/carm/lao_deg", -120.0, 120.0, "-120 to 120 degrees") : 0.0;
        s.carm_cranial_deg = c.contains("cranial_deg") ? number(c.at("cranial_deg"), ptr + "/carm/cranial_deg", -60.0, 60.0, "-60 to 60 degrees") : 0.0;
      }
    }
    if (j.contains("select")) s.select = name(j.at("select"), ptr + "/select", names_.roles, "instrument role");
    if (j.contains("until")) s.until = condition(j.at("until"), ptr + "/until");
    if (j.contains("timeout_s")) s.timeout_s = number(j.at("timeout_s"), ptr + "/timeout_s", 0.001, 86400.0, "0.001 to 86400 s");
    if (j.contains("retry")) {
      const Json& r = j.at("retry");
      keys(r, ptr + "/retry", {"if", "goto", "max"});
      if (!r.contains("if")) fail(ptr + "/retry/if", "is required");
      if (!r.contains("goto")) fail(ptr + "/retry/goto", "is required");
      s.retry_if = condition(r.at("if"), ptr + "/retry/if");
      const double g = number(r.at("goto"), ptr + "/retry/goto", 0.0, static_cast<double>(index_), "a step before or at this one (0 to this step's index)");
      if (g != std::floor(g)) fail(ptr + "/retry/goto", "must be a whole step index");
      s.retry_goto = static_cast<int>(g);
      if (r.contains("max")) s.retry_max = static_cast<int>(number(r.at("max"), ptr + "/retry/max", 1.0, 1000.0, "1 to 1000"));
    }
    out_.steps.push_back(std::move(s));
  }

 private:
  std::string source_;
  const ScriptNames& names_;
  SessionScript& out_;
  int index_ = 0;
};

}  // namespace

SessionScript parse_session_script(const std::string& json_text, const std::string& source, const ScriptNames& names) {
  Json j;
  try {
    j = Json::parse(json_text);
  } catch (const Json::parse_error& e) {
    throw InputError(source, std::string("not JSON: ") + e.what());
  }
  SessionScript s;
  s.roles = names.roles;
  s.points = names.points;
  s.branches = names.branches;
  s.targets = names.targets;
  s.source = source;
  Parser p(source, names, s);
  p.keys(j, "", {"format", "format_version", "description", "steps"});
  if (!j.contains("format") || j.at("format") != "vasculab-session-script")
    p.fail("/format", "must be \"vasculab-session-script\"" + std::string(j.contains("format") ? ", got " + j.at("format").dump() : ""));
  if (!j.contains("format_version") || j.at("format_version") != 1)
    p.fail("/format_version", "must be 1" + std::string(j.contains("format_version") ? ", got " + j.at("format_version").dump() : ""));
  if (!j.contains("steps") || !j.at("steps").is_array() || j.at("steps").empty()) p.fail("/steps", "must be a non-empty list of steps");
  const Json& steps = j.at("steps");
  for (size_t i = 0; i < steps.size(); ++i) p.step(steps[i], "/steps/" + std::to_string(i), static_cast<int>(i));
  return s;
}

SessionScript load_session_script(const std::string& path, const ScriptNames& names) {
  std::ifstream f(path);
  if (!f) throw InputError(path, "cannot be read");
  std::stringstream text;
  text << f.rdbuf();
  return parse_session_script(text.str(), path, names);
}

ScriptState start_script(const SessionScript& script) {
  ScriptState s;
  s.held_since_s.assign(script.conditions.size(), -1.0);
  s.retries.assign(script.steps.size(), 0);
  s.motion.assign(script.roles.size(), ScriptMotion{});
  s.motion_origin_depth_mm.assign(script.roles.size(), 0.0);
  s.motion_origin_roll_rad.assign(script.roles.size(), 0.0);
  return s;
}

namespace {

// evaluates condition c at t (every child too, so their hold timers stay right)
bool holds(const SessionScript& script, const ScriptWorld& w, int c, double t_s, double step_start_s, ScriptState& s) {
  const ScriptCondition& k = script.conditions[static_cast<size_t>(c)];
  bool raw = false;
  using K = ScriptCondition::Kind;
  switch (k.kind) {
    case K::kAfter: raw = t_s - step_start_s >= k.value - 1e-9; break;
    case K::kWithin: raw = (w.tip_mm(k.role) - w.point_mm(k.point)).norm() <= k.value; break;
    case K::kSuperiorOf: raw = w.tip_mm(k.role).z() >= w.point_mm(k.point).z() + k.value; break;  // LPS: +z is superior
    case K::kInferiorOf: raw = w.tip_mm(k.role).z() <= w.point_mm(k.point).z() - k.value; break;
    case K::kInBranch: raw = w.in_branch(k.branch, w.tip_mm(k.role)); break;
    case K::kFaces: raw = w.tip_off_axis(k.role) >= 0.3 && std::abs(w.facing_error_rad(k.role, k.point)) <= k.value * M_PI / 180.0; break;
    case K::kDepthAtLeast: raw = w.depth_mm(k.role) >= k.value; break;
    case K::kDepthAtMost: raw = w.depth_mm(k.role) <= k.value; break;
    case K::kReached: raw = w.reached(k.target); break;
    case K::kAll:
    case K::kAny: {
      bool all = true, any = false;
      for (int child : k.children) {
        const bool h = holds(script, w, child, t_s, step_start_s, s);
        all = all && h;
        any = any || h;
      }
      raw = k.kind == K::kAll ? all : any;
      break;
    }
  }
  double& since = s.held_since_s[static_cast<size_t>(c)];
  if (!raw) {
    since = -1.0;
    return false;
  }
  if (since < 0.0) since = t_s;
  return t_s - since >= k.hold_s - 1e-9;
}

}  // namespace

void advance_script(const SessionScript& script, const ScriptWorld& world, double t_s, const std::vector<double>& depth_mm,
                    const std::vector<double>& roll_rad, ScriptState& s, ScriptActions& actions) {
  actions = ScriptActions{};
  if (script_done(script, s)) return;
  if (s.started) {
    const ScriptStep& cur = script.steps[static_cast<size_t>(s.step)];
    const bool done = cur.until < 0 || holds(script, world, cur.until, t_s, s.step_start_s, s);
    if (!done) {
      if (t_s - s.step_start_s > cur.timeout_s) {
        s.failed = true;
        s.failure = "step " + std::to_string(s.step) + (cur.note.empty() ? "" : " (" + cur.note + ")") + " timed out after " +
                    format_number(cur.timeout_s) + " s";
      }
      return;
    }
    const size_t here = static_cast<size_t>(s.step);
    if (cur.retry_if >= 0 && s.retries[here] < cur.retry_max && holds(script, world, cur.retry_if, t_s, s.step_start_s, s)) {
      ++s.retries[here];
      s.step = cur.retry_goto;
    } else {
      ++s.step;
    }
    s.started = false;
    if (script_done(script, s)) return;
  }
  // start the next step: its actions now, its motions latched
  const ScriptStep& st = script.steps[static_cast<size_t>(s.step)];
  s.started = true;
  s.step_start_s = t_s;
  std::fill(s.held_since_s.begin(), s.held_since_s.end(), -1.0);
  for (size_t r = 0; r < st.motion.size(); ++r) {
    const ScriptMotion& m = st.motion[r];
    ScriptMotion& latched = s.motion[r];
    if (m.depth != ScriptMotion::Depth::kKeep) {
      latched.depth = m.depth;
      latched.depth_value = m.depth_value;
      latched.depth_speed_mm_per_s = m.depth_speed_mm_per_s;
      s.motion_origin_depth_mm[r] = depth_mm[r];
    }
    if (m.roll != ScriptMotion::Roll::kKeep) {
      latched.roll = m.roll;
      latched.roll_value = m.roll_value;
      latched.roll_speed_rad_per_s = m.roll_speed_rad_per_s;
      latched.aim_point = m.aim_point;
      s.motion_origin_roll_rad[r] = roll_rad[r];
    }
  }
  actions.step_started = s.step;
  actions.fluoro = st.fluoro;
  actions.inject_ml = st.inject_ml;
  actions.inject_ml_per_s = st.inject_ml_per_s;
  actions.carm = st.carm;
  actions.carm_angles = st.carm_angles;
  actions.carm_lao_deg = st.carm_lao_deg;
  actions.carm_cranial_deg = st.carm_cranial_deg;
  actions.select = st.select;
}

}  // namespace vasculab
