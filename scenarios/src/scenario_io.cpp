// Scenario folders: scenario.json parsed with every problem collected (JSON Pointer, value, what
// is accepted), the paths resolved inside the folder, the geometric checks against the patient's
// vessel, the bundle built through the modeller's cache, and the file written back.
#include "vasculab/scenarios/scenario_io.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/common/hash.h"
#include "vasculab/common/progress.h"
#include "vasculab/common/strings.h"
#include "vasculab/modeller/bundle.h"
#include "vasculab/modeller/recipe.h"
#include "vasculab/simulator/instrument.h"

#ifndef VASCULAB_SCENARIOS_SOURCE_DIR
#define VASCULAB_SCENARIOS_SOURCE_DIR ""
#endif

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;
using Eigen::Vector3d;

namespace vasculab {

namespace {

const std::vector<std::string> kTopKeys = {"format",       "format_version", "id",          "title",  "description",
                                           "difficulty",   "patient",        "instruments", "access", "targets",
                                           "carm_presets", "task",           "scoring"};
const std::vector<std::string> kDifficulties = {"beginner", "intermediate", "advanced"};
constexpr const char* kDataVariable = "${VASCULAB_DATA}";

std::string num(double v) { return format_number(v, 10); }

std::string type_of(const Json& v) {
  switch (v.type()) {
    case Json::value_t::object:
      return "an object";
    case Json::value_t::array:
      return "an array";
    case Json::value_t::string:
      return "a string";
    case Json::value_t::boolean:
      return "a boolean";
    case Json::value_t::null:
      return "null";
    default:
      return "a number";
  }
}

// the value as JSON text, shortened for a report line
std::string value_text(const Json& v) {
  std::string s = v.dump();
  if (s.size() > 200) s = s.substr(0, 197) + "...";
  return s;
}

std::string backticked(const std::string& s) { return "`" + s + "`"; }

// the document as nlohmann's dump(2) writes it, except that an array of numbers, strings and
// literals stays on one line ("point_mm": [1.5, -2, 30]), so that an instructor reading or
// editing scenario.json sees a point as one line, not five
void pretty(const Json& j, int indent, std::string& out) {
  const auto scalar = [](const Json& v) { return !v.is_object() && !v.is_array(); };
  const std::string pad(static_cast<size_t>(indent + 2), ' ');
  if (j.is_array()) {
    if (j.empty() || std::all_of(j.begin(), j.end(), scalar)) {
      out += '[';
      for (size_t i = 0; i < j.size(); ++i) out += (i ? ", " : "") + j[i].dump();
      out += ']';
      return;
    }
    out += "[\n";
    for (size_t i = 0; i < j.size(); ++i) {
      out += pad;
      pretty(j[i], indent + 2, out);
      out += i + 1 < j.size() ? ",\n" : "\n";
    }
    out += std::string(static_cast<size_t>(indent), ' ') + ']';
  } else if (j.is_object()) {
    if (j.empty()) {
      out += "{}";
      return;
    }
    out += "{\n";
    size_t i = 0;
    for (auto it = j.begin(); it != j.end(); ++it, ++i) {
      out += pad + Json(it.key()).dump() + ": ";
      pretty(it.value(), indent + 2, out);
      out += i + 1 < j.size() ? ",\n" : "\n";
    }
    out += std::string(static_cast<size_t>(indent), ' ') + '}';
  } else {
    out += j.dump();
  }
}

// "; did you mean `x`?" when the closest candidate is plausibly a typo
std::string did_you_mean(const std::string& given, const std::vector<std::string>& candidates) {
  size_t d = 0;
  const std::string best = closest_name(given, candidates, &d);
  if (best.empty() || d > std::max<size_t>(3, given.size() / 2)) return "";
  return "; did you mean " + backticked(best) + "?";
}

// collects issues of one file; every helper reports and returns false instead of throwing
class Checker {
 public:
  Checker(std::string file, std::vector<ScenarioIssue>& out) : file_(std::move(file)), out_(out) {}

  void add(const std::string& pointer, const std::string& value, const std::string& message) {
    out_.push_back({file_, pointer.empty() ? "/" : pointer, value, message});
  }
  void add(const std::string& pointer, const Json& value, const std::string& message) {
    add(pointer, value_text(value), message);
  }
  const std::string& file() const { return file_; }

  // refuses keys outside `allowed`, naming the closest one
  bool object(const Json& obj, const std::string& ptr, const std::vector<std::string>& allowed) {
    if (!obj.is_object()) {
      add(ptr, obj, "must be an object, got " + type_of(obj));
      return false;
    }
    for (const auto& [key, value] : obj.items())
      if (std::find(allowed.begin(), allowed.end(), key) == allowed.end())
        add(ptr + "/" + key, value,
            "unknown key; did you mean " + backticked(closest_name(key, allowed)) + "? (accepted: " + join(allowed) + ")");
    return true;
  }
  const Json* required(const Json& obj, const std::string& ptr, const std::string& key) {
    const auto it = obj.find(key);
    if (it == obj.end()) {
      add(ptr + "/" + key, std::string(), "is required");
      return nullptr;
    }
    return &*it;
  }
  const Json* optional(const Json& obj, const std::string& key) {
    const auto it = obj.find(key);
    return it == obj.end() ? nullptr : &*it;
  }
  bool string(const Json& v, const std::string& ptr, std::string& out, bool non_empty = true) {
    if (!v.is_string()) {
      add(ptr, v, "must be a string, got " + type_of(v));
      return false;
    }
    out = v.get<std::string>();
    if (non_empty && out.empty()) {
      add(ptr, v, "must not be empty");
      return false;
    }
    return true;
  }
  bool number(const Json& v, const std::string& ptr, double& out) {
    if (!v.is_number()) {
      add(ptr, v, "must be a number, got " + type_of(v));
      return false;
    }
    out = v.get<double>();
    if (!std::isfinite(out)) {
      add(ptr, v, "must be finite");
      return false;
    }
    return true;
  }
  // a number in [lo, hi] (open ends when asked); `what` says the unit
  bool in_range(const Json& v, const std::string& ptr, double& out, double lo, double hi, bool lo_open, bool hi_open,
                const std::string& unit) {
    double d = 0;
    if (!number(v, ptr, d)) return false;
    const bool lo_ok = lo_open ? d > lo : d >= lo;
    const bool hi_ok = hi_open ? d < hi : d <= hi;
    if (lo_ok && hi_ok) {
      out = d;
      return true;
    }
    std::string accepted;
    if (std::isinf(hi))
      accepted = std::string(lo_open ? "> " : ">= ") + num(lo);
    else
      accepted = std::string("in ") + (lo_open ? "(" : "[") + num(lo) + ", " + num(hi) + (hi_open ? ")" : "]");
    add(ptr, v, "must be " + accepted + (unit.empty() ? "" : " " + unit) + ", got " + num(d));
    return false;
  }
  bool vec3(const Json& v, const std::string& ptr, Vector3d& out) {
    if (!v.is_array() || v.size() != 3) {
      add(ptr, v,
          "must be [x, y, z] (three numbers, LPS), got " +
              (v.is_array() ? std::to_string(v.size()) + " values" : type_of(v)));
      return false;
    }
    bool ok = true;
    for (int a = 0; a < 3; ++a) ok = number(v[a], ptr + "/" + std::to_string(a), out[a]) && ok;
    return ok;
  }

 private:
  std::string file_;
  std::vector<ScenarioIssue>& out_;
};

bool valid_id(const std::string& s) {
  return !s.empty() && s.find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789-_.") == std::string::npos;
}

// the executable's own path ("" when it cannot be found)
fs::path self_executable() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  return ec ? fs::path() : p;
}

// the folder ${VASCULAB_DATA} names: the variable, else ../shared/data or shared/data from the
// current folder (as recipes expand it); "" when none
fs::path data_folder() {
  if (const char* v = std::getenv("VASCULAB_DATA"); v && *v) return fs::absolute(v).lexically_normal();
  for (const char* d : {"../shared/data", "shared/data"})
    if (fs::is_directory(d)) return fs::absolute(d).lexically_normal();
  return {};
}

// true when `p` (absolute, normalised) lies inside `root` (absolute, normalised)
bool is_within(const fs::path& p, const fs::path& root) {
  auto pi = p.begin();
  for (auto ri = root.begin(); ri != root.end(); ++ri, ++pi) {
    if (ri->empty()) continue;  // a trailing separator
    if (pi == p.end() || *pi != *ri) return false;
  }
  return true;
}

// true when a component of `p` is `..` (refused even when it would stay inside: the schema's rule)
bool has_dotdot(const fs::path& p) {
  for (const auto& part : p)
    if (part == "..") return true;
  return false;
}

// a relative path inside `folder`: refused when absolute, when `..` leaves it, or when a symlink
// on the way leads out. On success `resolved` is the absolute path (symlinks resolved).
bool inside_folder(Checker& c, const std::string& ptr, const std::string& given, const fs::path& folder,
                   fs::path& resolved, const std::string& what) {
  const fs::path p(given);
  if (p.is_absolute()) {
    c.add(ptr, Json(given),
          "an absolute path is not accepted: give " + what + " as a path relative to the scenario folder");
    return false;
  }
  const fs::path lexical = p.lexically_normal();
  if (has_dotdot(p)) {
    c.add(ptr, Json(given),
          "leaves the scenario folder (`..`): give " + what + " as a path inside the scenario folder");
    return false;
  }
  std::error_code ec;
  const fs::path root = fs::weakly_canonical(folder, ec);
  const fs::path real = fs::weakly_canonical(folder / lexical, ec);
  if (ec || !is_within(real, root)) {
    c.add(ptr, Json(given),
          "leads out of the scenario folder through a symbolic link (to " + real.string() + "): give " + what +
              " as a path inside the scenario folder");
    return false;
  }
  resolved = real;
  return true;
}

struct Context {
  const fs::path folder;
  const ValidateOptions& options;
  fs::path catalogue_dir, recipes_dir;
  std::map<std::string, InstrumentSpec> catalogue;
  bool catalogue_ok = false;
  std::vector<std::string> recipe_names;
  bool patient_ok = true;  // the patient's model can be built or loaded
};

std::vector<std::string> shipped_recipe_names(const fs::path& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  if (dir.empty() || !fs::is_directory(dir, ec)) return names;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.is_regular_file() && e.path().extension() == ".json") names.push_back(e.path().stem().string());
  std::sort(names.begin(), names.end());
  return names;
}

// the recipe's text with the scenario's image in place of its own (absolute), so that it parses
// and builds against the scenario's patient
std::string recipe_text_for(const ScenarioPatient& patient) {
  std::ifstream in(patient.recipe_file, std::ios::binary);
  if (!in) throw InputError(patient.recipe_file.string(), "cannot be read");
  std::stringstream ss;
  ss << in.rdbuf();
  const auto image = patient.image_files.find("image");
  if (image == patient.image_files.end()) return ss.str();
  Json doc;
  try {
    doc = Json::parse(ss.str());
  } catch (const Json::parse_error& e) {
    throw InputError(patient.recipe_file.string(), std::string("/: not valid JSON: ") + e.what());
  }
  if (!doc.is_object()) throw InputError(patient.recipe_file.string(), "/: a recipe is a JSON object");
  doc["image"] = image->second.string();
  return doc.dump(2);
}

// the recipe's own problems as issues of the recipe file ("<pointer>: <what>" per line)
void recipe_issues(const InputError& e, const std::string& file, std::vector<ScenarioIssue>& out) {
  std::istringstream lines(e.detail());
  std::string line;
  while (std::getline(lines, line)) {
    line.erase(0, line.find_first_not_of(" \t"));
    if (line.empty() || (line.find(" in the recipe:") != std::string::npos && line[0] != '/')) continue;
    const size_t colon = line.find(": ");
    if (!line.empty() && line[0] == '/' && colon != std::string::npos)
      out.push_back({file, line.substr(0, colon), "", "recipe: " + line.substr(colon + 2)});
    else
      out.push_back({file, "/", "", "recipe: " + line});
  }
}

void parse_patient(Checker& c, Context& ctx, const Json& j, ScenarioPatient& patient,
                   std::vector<ScenarioIssue>& issues) {
  const std::string p = "/patient";
  if (!c.object(j, p, {"recipe", "bundle", "images"})) {
    ctx.patient_ok = false;
    return;
  }
  const Json* recipe = c.optional(j, "recipe");
  const Json* bundle = c.optional(j, "bundle");
  if ((recipe != nullptr) == (bundle != nullptr)) {
    c.add(p, j,
          recipe
              ? "has both `recipe` and `bundle`: give exactly one (a recipe to build, or a bundle folder inside the "
                "scenario folder)"
              : "needs exactly one of `recipe` (a recipe file in the scenario folder, or the name of a shipped recipe) "
                "and `bundle` (a bundle folder inside the scenario folder)");
    ctx.patient_ok = false;
  }
  // images: the recipe's image input
  if (const Json* images = c.optional(j, "images")) {
    if (!c.object(*images, p + "/images", {"image"})) {
      ctx.patient_ok = false;
    } else {
      if (bundle && !recipe) c.add(p + "/images", *images, "applies to a recipe only: a bundle has its model already");
      for (const auto& [key, value] : images->items()) {
        const std::string ip = p + "/images/" + key;
        if (key != "image") {
          ctx.patient_ok = false;
          continue;
        }
        std::string given;
        if (!c.string(value, ip, given)) {
          ctx.patient_ok = false;
          continue;
        }
        patient.images[key] = given;
        fs::path resolved;
        if (given.rfind(kDataVariable, 0) == 0) {
          std::string rest = given.substr(std::string(kDataVariable).size());
          while (!rest.empty() && rest[0] == '/') rest.erase(0, 1);
          const fs::path rel = fs::path(rest).lexically_normal();
          const fs::path data = data_folder();
          if (rest.empty() || has_dotdot(fs::path(rest))) {
            c.add(ip, value, "must name a file or folder inside ${VASCULAB_DATA} (no `..`)");
            ctx.patient_ok = false;
            continue;
          }
          if (data.empty()) {
            c.add(ip, value,
                  "${VASCULAB_DATA} is not set (set it to the data folder; ../shared/data is used when present)");
            ctx.patient_ok = false;
            continue;
          }
          resolved = (data / rel).lexically_normal();
        } else if (given.find("${") != std::string::npos) {
          c.add(ip, value, "the only variable accepted is ${VASCULAB_DATA}, at the start");
          ctx.patient_ok = false;
          continue;
        } else if (!inside_folder(c, ip, given, ctx.folder, resolved, "the image")) {
          ctx.patient_ok = false;
          continue;
        }
        std::error_code ec;
        if (!fs::exists(resolved, ec)) {
          c.add(ip, value, "does not exist (" + resolved.string() + "): an image file or a DICOM folder is accepted");
          ctx.patient_ok = false;
          continue;
        }
        patient.image_files[key] = resolved;
      }
    }
  }
  if (recipe) {
    std::string given;
    if (!c.string(*recipe, p + "/recipe", given)) {
      ctx.patient_ok = false;
    } else {
      patient.recipe = given;
      const fs::path gp(given);
      const std::string shipped =
          ctx.recipe_names.empty() ? "(no shipped recipe folder found)" : join(ctx.recipe_names);
      fs::path resolved;
      std::error_code ec;
      if (gp.is_absolute()) {
        c.add(
            p + "/recipe", *recipe,
            "an absolute path is not accepted: give a recipe file inside the scenario folder or the name of a shipped "
            "recipe (shipped: " +
                shipped + ")");
        ctx.patient_ok = false;
      } else if (has_dotdot(gp)) {
        c.add(
            p + "/recipe", *recipe,
            "leaves the scenario folder (`..`): give a recipe file inside the scenario folder or the name of a shipped "
            "recipe (shipped: " +
                shipped + ")");
        ctx.patient_ok = false;
      } else if (fs::exists(ctx.folder / gp, ec) || fs::is_symlink(ctx.folder / gp, ec)) {
        if (!inside_folder(c, p + "/recipe", given, ctx.folder, resolved, "the recipe")) {
          ctx.patient_ok = false;
        } else if (!fs::is_regular_file(resolved, ec)) {
          c.add(p + "/recipe", *recipe, "is not a file: a recipe is a JSON file (format: modeller/RECIPES.md)");
          ctx.patient_ok = false;
        }
      } else {
        const std::string name = gp.extension() == ".json" && gp.parent_path().empty() ? gp.stem().string() : given;
        if (std::find(ctx.recipe_names.begin(), ctx.recipe_names.end(), name) != ctx.recipe_names.end()) {
          resolved = fs::weakly_canonical(ctx.recipes_dir / (name + ".json"), ec);
        } else {
          c.add(p + "/recipe", *recipe,
                "is neither a file in the scenario folder nor the name of a shipped recipe" +
                    did_you_mean(name, ctx.recipe_names) + " (shipped: " + shipped + ")");
          ctx.patient_ok = false;
        }
      }
      if (!resolved.empty()) {
        patient.recipe_file = resolved;
        // the recipe's own problems, with the scenario's image in place
        try {
          (void)parse_recipe(recipe_text_for(patient), patient.recipe_file);
        } catch (const InputError& e) {
          recipe_issues(e, patient.recipe_file.string(), issues);
          ctx.patient_ok = false;
        }
      }
    }
  }
  if (bundle) {
    std::string given;
    fs::path resolved;
    std::error_code ec;
    if (!c.string(*bundle, p + "/bundle", given)) {
      ctx.patient_ok = false;
    } else if (patient.bundle = given; !inside_folder(c, p + "/bundle", given, ctx.folder, resolved, "the bundle")) {
      ctx.patient_ok = false;
    } else if (!fs::is_directory(resolved, ec) || !fs::is_regular_file(resolved / "manifest.json", ec)) {
      c.add(p + "/bundle", *bundle,
            "is not a bundle folder (" + resolved.string() +
                " has no manifest.json): give the folder `vasculab build` wrote, inside the scenario folder");
      ctx.patient_ok = false;
    } else {
      patient.bundle_dir = resolved;
    }
  }
}

void parse_instruments(Checker& c, Context& ctx, const Json& j, std::vector<ScenarioInstrument>& out) {
  if (!j.is_array() || j.empty()) {
    c.add("/instruments", j,
          "must be a non-empty array of instruments ({\"id\", \"role\", \"inside\", \"initial_depth_mm\"})");
    return;
  }
  std::vector<std::string> ids;
  for (const auto& [id, spec] : ctx.catalogue) ids.push_back(id);
  std::map<std::string, size_t> role_at;
  std::vector<bool> has_inside(j.size(), false);
  for (size_t k = 0; k < j.size(); ++k) {
    const std::string p = "/instruments/" + std::to_string(k);
    ScenarioInstrument ins;
    if (!c.object(j[k], p, {"id", "role", "inside", "initial_depth_mm"})) {
      out.push_back(ins);
      continue;
    }
    if (const Json* v = c.required(j[k], p, "id"); v && c.string(*v, p + "/id", ins.id)) {
      if (ctx.catalogue_ok && !ctx.catalogue.count(ins.id))
        c.add(p + "/id", *v,
              "is not in the instrument catalogue (" + ctx.catalogue_dir.string() + ")" + did_you_mean(ins.id, ids) +
                  " (accepted: " + join(ids) + ")");
    }
    if (const Json* v = c.required(j[k], p, "role"); v && c.string(*v, p + "/role", ins.role)) {
      const auto [it, fresh] = role_at.emplace(ins.role, k);
      if (!fresh)
        c.add(p + "/role", *v,
              "duplicate role " + backticked(ins.role) + " (also /instruments/" + std::to_string(it->second) +
                  "/role): every instrument needs its own role");
    }
    if (const Json* v = c.optional(j[k], "inside")) has_inside[k] = c.string(*v, p + "/inside", ins.inside);
    if (const Json* v = c.optional(j[k], "initial_depth_mm")) {
      double d = 0;
      if (c.in_range(*v, p + "/initial_depth_mm", d, 0.0, HUGE_VAL, true, true, "mm")) {
        ins.initial_depth_mm = d;
        const auto spec = ctx.catalogue.find(ins.id);
        if (spec != ctx.catalogue.end() && d >= spec->second.total_length_mm)
          c.add(p + "/initial_depth_mm", *v,
                "must be shorter than the instrument (" + num(spec->second.total_length_mm) + " mm), got " + num(d));
      }
    }
    out.push_back(ins);
  }
  // `inside` names another role; no cycles
  std::vector<std::string> roles;
  for (const auto& [r, k] : role_at) roles.push_back(r);
  for (size_t k = 0; k < out.size(); ++k) {
    if (!has_inside[k] || out[k].inside.empty()) continue;
    const std::string p = "/instruments/" + std::to_string(k) + "/inside";
    if (out[k].inside == out[k].role) {
      c.add(p, Json(out[k].inside), "names the instrument itself: give the role of the instrument it runs inside");
    } else if (!role_at.count(out[k].inside)) {
      c.add(p, Json(out[k].inside),
            "is not the role of an instrument of this scenario" + did_you_mean(out[k].inside, roles) +
                " (roles: " + join(roles) + ")");
    } else {
      std::vector<std::string> chain = {out[k].role};
      std::set<std::string> seen = {out[k].role};
      std::string at = out[k].inside;
      while (!at.empty() && role_at.count(at)) {
        chain.push_back(at);
        if (at == out[k].role) {
          c.add(p, Json(out[k].inside), "makes a cycle: " + join(chain, " inside ") + " (coaxial instruments nest)");
          break;
        }
        if (!seen.insert(at).second) break;  // a cycle that does not pass through k: reported at its own members
        at = out[role_at[at]].inside;
      }
    }
  }
}

void parse_access(Checker& c, const Json& j, ScenarioAccess& a) {
  const std::string p = "/access";
  if (!c.object(j, p, {"name", "point_mm", "direction", "bend_towards"})) return;
  if (const Json* v = c.required(j, p, "name")) c.string(*v, p + "/name", a.name);
  if (const Json* v = c.required(j, p, "point_mm")) c.vec3(*v, p + "/point_mm", a.point_mm);
  if (const Json* v = c.required(j, p, "direction"); v && c.vec3(*v, p + "/direction", a.direction)) {
    if (!(a.direction.norm() > 1e-9))
      c.add(p + "/direction", *v, "must be a non-zero vector (the direction instruments enter along)");
    else
      a.direction.normalize();
  }
  if (const Json* v = c.optional(j, "bend_towards"); v && c.vec3(*v, p + "/bend_towards", a.bend_towards)) {
    if (a.bend_towards.norm() > 0 && a.direction.norm() > 0) {
      const Vector3d perp = a.bend_towards - a.bend_towards.dot(a.direction) * a.direction;
      if (!(perp.norm() > 1e-6 * a.bend_towards.norm()))
        c.add(p + "/bend_towards", *v, "is parallel to `direction`: give a direction across it, or [0, 0, 0] for any");
      else
        a.bend_towards = perp.normalized();
    }
  }
}

void parse_targets(Checker& c, const Json& j, std::vector<ScenarioTarget>& out) {
  if (!j.is_array() || j.empty()) {
    c.add("/targets", j, "must be a non-empty array of targets ({\"name\", \"point_mm\", \"radius_mm\", \"branch\"})");
    return;
  }
  std::map<std::string, size_t> name_at;
  for (size_t k = 0; k < j.size(); ++k) {
    const std::string p = "/targets/" + std::to_string(k);
    ScenarioTarget t;
    if (c.object(j[k], p, {"name", "point_mm", "radius_mm", "branch"})) {
      if (const Json* v = c.required(j[k], p, "name"); v && c.string(*v, p + "/name", t.name)) {
        const auto [it, fresh] = name_at.emplace(t.name, k);
        if (!fresh)
          c.add(p + "/name", *v,
                "duplicate target name " + backticked(t.name) + " (also /targets/" + std::to_string(it->second) + "/name)");
      }
      if (const Json* v = c.required(j[k], p, "point_mm")) c.vec3(*v, p + "/point_mm", t.point_mm);
      if (const Json* v = c.optional(j[k], "radius_mm"))
        c.in_range(*v, p + "/radius_mm", t.radius_mm, 0.0, 100.0, true, false, "mm");
      if (const Json* v = c.optional(j[k], "branch")) c.string(*v, p + "/branch", t.branch, false);
    }
    out.push_back(t);
  }
}

void parse_carm(Checker& c, const Json& j, std::vector<CArmPreset>& out) {
  if (!j.is_array()) {
    c.add("/carm_presets", j, "must be an array of presets ({\"name\", \"lao_deg\", \"cranial_deg\", \"zoom\"})");
    return;
  }
  std::map<std::string, size_t> name_at;
  for (size_t k = 0; k < j.size(); ++k) {
    const std::string p = "/carm_presets/" + std::to_string(k);
    CArmPreset pr;
    if (c.object(j[k], p, {"name", "lao_deg", "cranial_deg", "zoom"})) {
      if (const Json* v = c.required(j[k], p, "name"); v && c.string(*v, p + "/name", pr.name)) {
        const auto [it, fresh] = name_at.emplace(pr.name, k);
        if (!fresh)
          c.add(p + "/name", *v,
                "duplicate preset name " + backticked(pr.name) + " (also /carm_presets/" + std::to_string(it->second) +
                    "/name)");
      }
      if (const Json* v = c.optional(j[k], "lao_deg"))
        c.in_range(*v, p + "/lao_deg", pr.lao_deg, -180, 180, false, false, "degrees (+ LAO, - RAO)");
      if (const Json* v = c.optional(j[k], "cranial_deg"))
        c.in_range(*v, p + "/cranial_deg", pr.cranial_deg, -90, 90, false, false, "degrees (+ cranial, - caudal)");
      if (const Json* v = c.optional(j[k], "zoom")) c.in_range(*v, p + "/zoom", pr.zoom, 1, 10, false, false, "");
    }
    out.push_back(pr);
  }
}

void parse_task(Checker& c, const Json& j, const Scenario& s, ScenarioTask& task) {
  const std::string p = "/task";
  if (!c.object(j, p, {"goals", "time_limit_s", "fluoro_budget_s", "contrast_budget_ml"})) return;
  if (const Json* v = c.optional(j, "time_limit_s"))
    c.in_range(*v, p + "/time_limit_s", task.time_limit_s, 0, 86400, true, false, "s");
  if (const Json* v = c.optional(j, "fluoro_budget_s"))
    c.in_range(*v, p + "/fluoro_budget_s", task.fluoro_budget_s, 0, 86400, false, false, "s");
  if (const Json* v = c.optional(j, "contrast_budget_ml"))
    c.in_range(*v, p + "/contrast_budget_ml", task.contrast_budget_ml, 0, 1000, false, false, "ml");
  const Json* goals = c.required(j, p, "goals");
  if (!goals) return;
  if (!goals->is_array() || goals->empty()) {
    c.add(p + "/goals", *goals, "must be a non-empty array of goals ({\"target\", \"instrument\"}), in order");
    return;
  }
  std::vector<std::string> targets, roles;
  for (const auto& t : s.targets)
    if (!t.name.empty()) targets.push_back(t.name);
  for (const auto& i : s.instruments)
    if (!i.role.empty()) roles.push_back(i.role);
  for (size_t k = 0; k < goals->size(); ++k) {
    const std::string gp = p + "/goals/" + std::to_string(k);
    const Json& g = (*goals)[k];
    ScenarioGoal goal;
    if (c.object(g, gp, {"target", "instrument"})) {
      if (const Json* v = c.required(g, gp, "target"); v && c.string(*v, gp + "/target", goal.target)) {
        if (std::find(targets.begin(), targets.end(), goal.target) == targets.end())
          c.add(gp + "/target", *v,
                "is not the name of a target of this scenario" + did_you_mean(goal.target, targets) +
                    " (targets: " + join(targets) + ")");
      }
      if (const Json* v = c.optional(g, "instrument"); v && c.string(*v, gp + "/instrument", goal.instrument, false)) {
        if (!goal.instrument.empty() && std::find(roles.begin(), roles.end(), goal.instrument) == roles.end())
          c.add(gp + "/instrument", *v,
                "is not the role of an instrument of this scenario" + did_you_mean(goal.instrument, roles) +
                    " (roles: " + join(roles) + "; or leave it out for the innermost-distal tip)");
      }
    }
    task.goals.push_back(goal);
  }
}

void parse_scoring(Checker& c, const Json& j, ScenarioScoring& sc) {
  const std::string p = "/scoring";
  if (!c.object(j, p, {"unsafe_force_N", "perforation_force_N", "weights"})) return;
  bool unsafe_ok = true;
  if (const Json* v = c.optional(j, "unsafe_force_N"))
    unsafe_ok = c.in_range(*v, p + "/unsafe_force_N", sc.unsafe_force_N, 0, 100, true, false, "N");
  if (const Json* v = c.optional(j, "perforation_force_N")) {
    double d = 0;
    if (c.in_range(*v, p + "/perforation_force_N", d, 0, 100, true, false, "N")) {
      if (unsafe_ok && !(d > sc.unsafe_force_N))
        c.add(p + "/perforation_force_N", *v,
              "must be > unsafe_force_N (" + num(sc.unsafe_force_N) + " N), got " + num(d));
      else
        sc.perforation_force_N = d;
    }
  } else if (const Json* u = c.optional(j, "unsafe_force_N");
             u && unsafe_ok && !(sc.perforation_force_N > sc.unsafe_force_N)) {
    c.add(p + "/unsafe_force_N", *u, "must be < perforation_force_N (default " + num(sc.perforation_force_N) + " N)");
  }
  if (const Json* w = c.optional(j, "weights")) {
    const auto& names = scoring_criteria();
    if (c.object(*w, p + "/weights", names)) {
      sc.weights.clear();
      double total = 0;
      for (const auto& [key, value] : w->items()) {
        if (std::find(names.begin(), names.end(), key) == names.end()) continue;
        double d = 0;
        if (c.in_range(value, p + "/weights/" + key, d, 0, HUGE_VAL, false, true, "")) {
          sc.weights[key] = d;
          total += d;
        }
      }
      if (!w->empty() && !(total > 0) && sc.weights.size() == w->size())
        c.add(p + "/weights", *w, "the weights sum to 0: give at least one criterion a weight > 0");
      if (w->empty())
        c.add(p + "/weights", *w, "is empty: name the criteria to score (" + join(names) + ") or leave it out");
    }
  }
}

// everything but the geometry; `issues` receives every problem
Scenario parse_scenario_folder(const fs::path& dir, const ValidateOptions& options, std::vector<ScenarioIssue>& issues,
                               std::vector<std::string>* notes, bool& patient_ok) {
  Scenario s;
  patient_ok = false;
  std::error_code ec;
  const fs::path file = dir / "scenario.json";
  if (!fs::is_directory(dir, ec)) {
    issues.push_back({dir.string(), "/", "", "is not a folder: a scenario is a folder holding scenario.json"});
    return s;
  }
  s.folder = fs::absolute(dir).lexically_normal();
  if (!s.folder.empty() && s.folder.filename().empty()) s.folder = s.folder.parent_path();
  if (!fs::is_regular_file(file, ec)) {
    issues.push_back(
        {file.string(), "/", "", "is missing: a scenario folder holds scenario.json (scenarios/FORMAT.md)"});
    return s;
  }
  Checker c(file.string(), issues);
  Json doc;
  {
    std::ifstream in(file, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    try {
      doc = Json::parse(ss.str());
    } catch (const Json::parse_error& e) {
      c.add("/", std::string(), std::string("not valid JSON: ") + e.what());
      return s;
    }
  }
  Context ctx{s.folder, options, {}, {}, {}, false, {}, true};
  ctx.catalogue_dir = options.catalogue_dir.empty() ? default_catalogue_dir() : options.catalogue_dir;
  ctx.recipes_dir = options.recipes_dir.empty() ? default_recipes_dir() : options.recipes_dir;
  ctx.recipe_names = shipped_recipe_names(ctx.recipes_dir);
  if (ctx.catalogue_dir.empty()) {
    c.add("/instruments", std::string(),
          "the instrument catalogue was not found (give --catalogue DIR: the folder of scenarios/instruments/*.json)");
  } else {
    try {
      for (auto& spec : read_instrument_catalogue(ctx.catalogue_dir)) ctx.catalogue.emplace(spec.id, std::move(spec));
      ctx.catalogue_ok = true;
    } catch (const InputError& e) {
      c.add("/instruments", std::string(), std::string("the instrument catalogue cannot be read: ") + e.what());
    }
  }
  if (!c.object(doc, "", kTopKeys)) return s;

  if (const Json* v = c.required(doc, "", "format"); v && v->is_string() && *v != "vasculab-scenario")
    c.add("/format", *v, "must be \"vasculab-scenario\"");
  else if (v && !v->is_string())
    c.add("/format", *v, "must be the string \"vasculab-scenario\", got " + type_of(*v));
  if (const Json* v = c.required(doc, "", "format_version"); v && !(v->is_number() && v->get<double>() == 1.0))
    c.add("/format_version", *v, "must be 1 (the only scenario format version this program reads)");
  if (const Json* v = c.required(doc, "", "id"); v && c.string(*v, "/id", s.id) && !valid_id(s.id))
    c.add("/id", *v, "must be lower-case letters, digits, '-', '_' or '.'");
  if (const Json* v = c.required(doc, "", "title")) c.string(*v, "/title", s.title);
  if (const Json* v = c.optional(doc, "description")) c.string(*v, "/description", s.description, false);
  s.difficulty = "intermediate";
  if (const Json* v = c.optional(doc, "difficulty"); v && c.string(*v, "/difficulty", s.difficulty)) {
    if (std::find(kDifficulties.begin(), kDifficulties.end(), s.difficulty) == kDifficulties.end())
      c.add("/difficulty", *v,
            backticked(s.difficulty) + " is not accepted" + did_you_mean(s.difficulty, kDifficulties) +
                " (accepted: " + join(kDifficulties) + ")");
  }
  const size_t before_patient = issues.size();
  if (const Json* v = c.required(doc, "", "patient"))
    parse_patient(c, ctx, *v, s.patient, issues);
  else
    ctx.patient_ok = false;
  patient_ok = ctx.patient_ok && issues.size() == before_patient;
  if (const Json* v = c.required(doc, "", "instruments")) parse_instruments(c, ctx, *v, s.instruments);
  if (const Json* v = c.required(doc, "", "access")) parse_access(c, *v, s.access);
  if (const Json* v = c.required(doc, "", "targets")) parse_targets(c, *v, s.targets);
  if (const Json* v = c.optional(doc, "carm_presets")) parse_carm(c, *v, s.carm_presets);
  if (const Json* v = c.required(doc, "", "task")) parse_task(c, *v, s, s.task);
  for (const auto& name : scoring_criteria()) s.scoring.weights[name] = 1.0;
  if (const Json* v = c.optional(doc, "scoring")) parse_scoring(c, *v, s.scoring);
  (void)notes;
  return s;
}

}  // namespace

const std::vector<std::string>& scoring_criteria() {
  static const std::vector<std::string> names = {"targets_reached", "time_limit",      "fluoro_budget",
                                                 "contrast_budget", "unsafe_contacts", "perforation_risk",
                                                 "max_wall_force"};
  return names;
}

fs::path default_scenarios_dir() {
  std::error_code ec;
  const fs::path exe = self_executable();
  auto has_catalogue = [&](const fs::path& d) { return fs::is_directory(d / "instruments", ec); };
  if (!exe.empty()) {
    const fs::path installed = (exe.parent_path() / ".." / "share" / "vasculab" / "scenarios").lexically_normal();
    if (has_catalogue(installed)) return installed;
    for (fs::path d = exe.parent_path(); !d.empty(); d = d.parent_path()) {
      if (has_catalogue(d / "scenarios")) return d / "scenarios";
      if (d == d.root_path()) break;
    }
  }
  const fs::path source = VASCULAB_SCENARIOS_SOURCE_DIR;
  if (!source.empty() && has_catalogue(source)) return source;
  return {};
}

fs::path default_catalogue_dir() {
  const fs::path d = default_scenarios_dir();
  return d.empty() ? d : d / "instruments";
}

fs::path default_recipes_dir() {
  const fs::path d = default_scenarios_dir();
  return d.empty() ? d : d / "recipes";
}

std::vector<ScenarioIssue> check_scenario_geometry(const Scenario& s, const VesselModel& vessel,
                                                   const std::string& file) {
  std::vector<ScenarioIssue> issues;
  Checker c(file, issues);
  auto vec = [](const Vector3d& v) { return Json::array({v.x(), v.y(), v.z()}); };
  std::vector<std::string> branches;
  for (const auto& b : vessel.centreline().branches)
    if (!b.name.empty()) branches.push_back(b.name);
  for (size_t k = 0; k < s.targets.size(); ++k) {
    const ScenarioTarget& t = s.targets[k];
    const std::string p = "/targets/" + std::to_string(k);
    const double d = vessel.sdf_mm(t.point_mm);
    if (!(d < 0))
      c.add(p + "/point_mm", vec(t.point_mm),
            "lies outside the lumen, " + format_number(d, 3) + " mm from its wall: a target must be inside the vessel");
    if (!t.branch.empty() && !branches.empty() &&
        std::find(branches.begin(), branches.end(), t.branch) == branches.end())
      c.add(p + "/branch", Json(t.branch),
            "is not a branch of the bundle's centreline" + did_you_mean(t.branch, branches) +
                " (branches: " + join(branches) + ")");
  }
  const double d = vessel.sdf_mm(s.access.point_mm);
  if (!(d < 0)) {
    c.add("/access/point_mm", vec(s.access.point_mm),
          "lies outside the lumen, " + format_number(d, 3) +
              " mm from its wall: the access point must be inside the vessel");
  } else if (s.access.direction.norm() > 0) {
    const Vector3d u = s.access.direction.normalized();
    for (double t = 0.5; t <= kAccessProbeMm + 1e-9; t += 0.5) {
      const double dt = vessel.sdf_mm(s.access.point_mm + t * u);
      if (dt >= 0) {
        c.add("/access/direction", vec(s.access.direction),
              "leads straight out of the lumen: " + format_number(t, 3) + " mm along it the point is " +
                  format_number(dt, 3) + " mm outside the wall (it must stay inside for " +
                  format_number(kAccessProbeMm, 3) + " mm: point it along the vessel, inwards)");
        break;
      }
    }
  }
  return issues;
}

std::vector<ScenarioIssue> validate_scenario(const fs::path& dir, const ValidateOptions& options,
                                             std::vector<std::string>* notes) {
  std::vector<ScenarioIssue> issues;
  bool patient_ok = false;
  const Scenario s = parse_scenario_folder(dir, options, issues, notes, patient_ok);
  const std::string file = (dir / "scenario.json").string();
  auto note = [&](const std::string& n) {
    if (notes) notes->push_back(n);
  };
  if (options.vessel) {
    const auto g = check_scenario_geometry(s, *options.vessel, file);
    issues.insert(issues.end(), g.begin(), g.end());
    return issues;
  }
  if (!patient_ok) {
    note("geometric checks skipped: the patient's model has problems (above)");
    return issues;
  }
  if (s.patient.bundle_dir.empty() && !options.build) {
    note("geometric checks skipped (--no-build): targets and the access site were not checked against the lumen");
    return issues;
  }
  fs::path bundle = s.patient.bundle_dir;
  if (bundle.empty()) {
    const auto t0 = std::chrono::steady_clock::now();
    try {
      bundle = scenario_bundle(s, options.cache_dir, options.progress, options.executable);
    } catch (const InputError& e) {
      issues.push_back({file, "/patient/recipe", Json(s.patient.recipe).dump(),
                        std::string("the recipe's bundle could not be built: ") + e.what()});
      return issues;
    } catch (const RuntimeError& e) {
      issues.push_back({file, "/patient/recipe", Json(s.patient.recipe).dump(),
                        std::string("the recipe's bundle could not be built: ") + e.what()});
      return issues;
    }
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    note("bundle of recipe " + s.patient.recipe_file.string() + ": " + bundle.string() + " (" + format_number(sec, 3) +
         " s)");
  }
  VesselModel vessel;
  try {
    vessel = load_bundle(bundle);
  } catch (const InputError& e) {
    issues.push_back({file, s.patient.bundle_dir.empty() ? "/patient/recipe" : "/patient/bundle",
                      Json(s.patient.bundle_dir.empty() ? s.patient.recipe : s.patient.bundle).dump(),
                      std::string("the bundle cannot be loaded: ") + e.what()});
    return issues;
  }
  const auto g = check_scenario_geometry(s, vessel, file);
  issues.insert(issues.end(), g.begin(), g.end());
  return issues;
}

Scenario load_scenario(const fs::path& dir, const ValidateOptions& options) {
  std::vector<ScenarioIssue> issues;
  bool patient_ok = false;
  Scenario s = parse_scenario_folder(dir, options, issues, nullptr, patient_ok);
  if (!issues.empty()) {
    const ScenarioIssue& i = issues.front();
    throw InputError(i.file, i.pointer + ": " + i.message + (i.value.empty() ? "" : "; value " + i.value));
  }
  return s;
}

fs::path scenario_bundle(const Scenario& scenario, const fs::path& cache_dir, Progress* progress,
                         const fs::path& executable) {
  ScenarioPatient patient = scenario.patient;
  if (patient.bundle_dir.empty() && !patient.bundle.empty()) patient.bundle_dir = scenario.folder / patient.bundle;
  if (!patient.bundle_dir.empty()) return patient.bundle_dir;
  if (patient.recipe_file.empty())
    throw InputError(scenario.folder.string(),
                     "/patient: the scenario has no resolved recipe (load it with load_scenario)");
  const std::string text = recipe_text_for(patient);
  const Recipe recipe = parse_recipe(text, patient.recipe_file);
  BuildOptions o;
  o.cache_dir = cache_dir;
  o.executable = executable;
  o.quiet = progress == nullptr || progress->quiet();
  const fs::path cache = resolve_cache_dir(o);
  o.cache_dir = cache;
  const std::string key = sha256_hex(patient.recipe_file.string() + "\n" + text).substr(0, 16);
  const fs::path out = cache / "scenario-bundles" / (recipe.name + "-" + key);
  std::error_code ec;
  fs::create_directories(out.parent_path(), ec);
  if (ec) throw InputError("--cache", "cannot create " + out.parent_path().string() + ": " + ec.message());
  build_recipe(recipe, out, o, progress);
  return out;
}

std::string scenario_json(const Scenario& s) {
  auto vec = [](const Vector3d& v) { return Json::array({v.x(), v.y(), v.z()}); };
  Json j;
  j["format"] = "vasculab-scenario";
  j["format_version"] = 1;
  j["id"] = s.id;
  j["title"] = s.title;
  j["description"] = s.description;
  j["difficulty"] = s.difficulty.empty() ? "intermediate" : s.difficulty;
  Json patient = Json::object();
  if (!s.patient.recipe.empty()) patient["recipe"] = s.patient.recipe;
  if (!s.patient.bundle.empty()) patient["bundle"] = s.patient.bundle;
  if (!s.patient.images.empty()) {
    Json im = Json::object();
    for (const auto& [k, v] : s.patient.images) im[k] = v;
    patient["images"] = im;
  }
  j["patient"] = patient;
  Json ins = Json::array();
  for (const auto& i : s.instruments) {
    Json e = {{"id", i.id}, {"role", i.role}};
    if (!i.inside.empty()) e["inside"] = i.inside;
    e["initial_depth_mm"] = i.initial_depth_mm;
    ins.push_back(e);
  }
  j["instruments"] = ins;
  Json access = {{"name", s.access.name}, {"point_mm", vec(s.access.point_mm)}, {"direction", vec(s.access.direction)}};
  if (s.access.bend_towards.norm() > 0) access["bend_towards"] = vec(s.access.bend_towards);
  j["access"] = access;
  Json targets = Json::array();
  for (const auto& t : s.targets) {
    Json e = {{"name", t.name}, {"point_mm", vec(t.point_mm)}, {"radius_mm", t.radius_mm}};
    if (!t.branch.empty()) e["branch"] = t.branch;
    targets.push_back(e);
  }
  j["targets"] = targets;
  Json presets = Json::array();
  for (const auto& p : s.carm_presets)
    presets.push_back({{"name", p.name}, {"lao_deg", p.lao_deg}, {"cranial_deg", p.cranial_deg}, {"zoom", p.zoom}});
  j["carm_presets"] = presets;
  Json goals = Json::array();
  for (const auto& g : s.task.goals) {
    Json e = {{"target", g.target}};
    if (!g.instrument.empty()) e["instrument"] = g.instrument;
    goals.push_back(e);
  }
  j["task"] = {{"goals", goals},
               {"time_limit_s", s.task.time_limit_s},
               {"fluoro_budget_s", s.task.fluoro_budget_s},
               {"contrast_budget_ml", s.task.contrast_budget_ml}};
  Json weights = Json::object();
  for (const auto& name : scoring_criteria())
    if (const auto it = s.scoring.weights.find(name); it != s.scoring.weights.end()) weights[name] = it->second;
  j["scoring"] = {{"unsafe_force_N", s.scoring.unsafe_force_N},
                  {"perforation_force_N", s.scoring.perforation_force_N},
                  {"weights", weights}};
  std::string out;
  pretty(j, 0, out);
  return out + "\n";
}

void write_scenario(const Scenario& scenario, const fs::path& dir) {
  write_text_file(dir / "scenario.json", scenario_json(scenario));
}

std::string format_issue(const ScenarioIssue& i) {
  return i.file + " " + i.pointer + ": " + i.message + (i.value.empty() ? "" : " (value " + i.value + ")");
}

Vector3d centreline_inward_direction(const Centreline& c, const Vector3d& p) {
  // node degrees: a free end has one edge
  std::vector<int> degree(c.nodes.size(), 0);
  for (const auto& e : c.edges) ++degree[static_cast<size_t>(e[0])], ++degree[static_cast<size_t>(e[1])];
  double best = HUGE_VAL;
  size_t best_b = 0, best_i = 0;
  bool found = false;
  for (size_t b = 0; b < c.branches.size(); ++b) {
    const auto& nodes = c.branches[b].nodes;
    if (nodes.size() < 2) continue;
    for (size_t i = 0; i < nodes.size(); ++i) {
      const double d = (c.nodes[static_cast<size_t>(nodes[i])].position_mm - p).squaredNorm();
      if (d < best) best = d, best_b = b, best_i = i, found = true;
    }
  }
  if (!found) throw InputError("centreline", "has no branch of two nodes: give the access direction");
  const auto& nodes = c.branches[best_b].nodes;
  auto pos = [&](size_t i) { return c.nodes[static_cast<size_t>(nodes[i])].position_mm; };
  // arc length from the nearest node to each end of its branch
  double to_first = 0, to_last = 0;
  for (size_t i = 0; i < best_i; ++i) to_first += (pos(i + 1) - pos(i)).norm();
  for (size_t i = best_i; i + 1 < nodes.size(); ++i) to_last += (pos(i + 1) - pos(i)).norm();
  const bool first_free = degree[static_cast<size_t>(nodes.front())] == 1;
  const bool last_free = degree[static_cast<size_t>(nodes.back())] == 1;
  // run away from the nearer free end (towards the larger index when it is the first node)
  bool forward = true;
  if (first_free && last_free)
    forward = to_first <= to_last;
  else if (last_free)
    forward = false;
  else if (first_free)
    forward = true;
  else
    forward = to_first <= to_last;
  constexpr double kAlongMm = 10.0;
  size_t i = best_i;
  double run = 0;
  Vector3d dir = Vector3d::Zero();
  while (forward ? i + 1 < nodes.size() : i > 0) {
    const size_t j = forward ? i + 1 : i - 1;
    run += (pos(j) - pos(i)).norm();
    i = j;
    dir = pos(i) - pos(best_i);
    if (run >= kAlongMm) break;
  }
  if (!(dir.norm() > 0)) {
    // at the far end already: the other way, reversed
    throw InputError("centreline",
                     "its nearest branch gives no direction at the access point: give the access direction");
  }
  return dir.normalized();
}

}  // namespace vasculab
