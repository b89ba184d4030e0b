// `vasculab scenario new|validate|show|pack`: authoring, checking, describing and sharing
// scenario folders (scenario_io.h; the format: scenarios/FORMAT.md).
#include "cli_scenario.h"

#include <CLI/CLI.hpp>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"
#include "vasculab/common/strings.h"
#include "vasculab/modeller/bundle.h"
#include "vasculab/scenarios/scenario_io.h"
#include "vasculab/simulator/instrument.h"

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;
using Eigen::Vector3d;

namespace vasculab {

namespace {

Progress::Style style(bool quiet) { return quiet ? Progress::Style::Quiet : Progress::Style::Auto; }

// "x,y,z" -> three finite numbers; InputError naming `option`
Vector3d parse_point(const std::string& text, const std::string& option) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string part;
  while (std::getline(ss, part, ',')) {
    char* end = nullptr;
    const double d = std::strtod(part.c_str(), &end);
    if (part.empty() || end == part.c_str() || *end != '\0' || !std::isfinite(d))
      throw InputError(option, "`" + text + "` must be three numbers x,y,z (LPS mm)");
    v.push_back(d);
  }
  if (v.size() != 3 || (!text.empty() && text.back() == ','))
    throw InputError(option, "`" + text + "` must be three numbers x,y,z (LPS mm)");
  return {v[0], v[1], v[2]};
}

// "NAME=x,y,z" -> name and point
std::pair<std::string, Vector3d> parse_named_point(const std::string& text, const std::string& option) {
  const size_t eq = text.find('=');
  if (eq == std::string::npos || eq == 0)
    throw InputError(option, "`" + text + "` must be NAME=x,y,z (a name, then the point in LPS mm)");
  return {text.substr(0, eq), parse_point(text.substr(eq + 1), option)};
}

// the issues as lines, or as JSON
void print_issues(const std::vector<ScenarioIssue>& issues, const std::vector<std::string>& notes, bool as_json,
                  const fs::path& dir) {
  if (as_json) {
    json arr = json::array();
    for (const auto& i : issues)
      arr.push_back({{"file", i.file}, {"pointer", i.pointer}, {"value", i.value}, {"message", i.message}});
    std::cout << json{{"scenario", dir.string()}, {"valid", issues.empty()}, {"issues", arr}, {"notes", notes}}.dump(2)
              << "\n";
    return;
  }
  for (const auto& i : issues) std::cout << format_issue(i) << "\n";
  for (const auto& n : notes) std::cerr << "vasculab: note: " << n << "\n";
}

[[noreturn]] void refuse_issues(const fs::path& dir, size_t n) {
  throw InputError(dir.string(), "is not a valid scenario: " + std::to_string(n) + (n == 1 ? " problem" : " problems") +
                                     " (listed on stdout)");
}

// the folder a user names, with a shipped recipe folder and catalogue
struct Common {
  std::string catalogue, cache;
  bool no_build = false, as_json = false, quiet = false;
};

void add_common(CLI::App* sub, Common& c, bool build_options) {
  sub->add_option("--catalogue", c.catalogue,
                  "instrument catalogue folder (default: the shipped scenarios/instruments/, found beside the program "
                  "or in its source tree)");
  if (build_options) {
    sub->add_option("--cache", c.cache,
                    "build cache for the recipe's bundle (default $VASCULAB_CACHE, else $XDG_CACHE_HOME/vasculab, else "
                    "~/.cache/vasculab)");
    sub->add_flag(
        "--no-build", c.no_build,
        "do not build the recipe's bundle: the geometric checks (targets and access in the lumen) are skipped "
        "and the note says so");
  }
  sub->add_flag("-q,--quiet", c.quiet, "no progress on stderr");
}

ValidateOptions options_of(const Common& c) {
  ValidateOptions o;
  o.catalogue_dir = c.catalogue;
  o.cache_dir = c.cache;
  o.build = !c.no_build;
  return o;
}

// ---- new -------------------------------------------------------------------------------------

struct NewArgs {
  Common common;
  std::string image, bundle, recipe, access, access_direction, out, id, title, description, difficulty = "intermediate",
                                                                                            goal_instrument;
  std::vector<std::string> targets, instruments;
  double target_radius_mm = 5.0, initial_depth_mm = 20.0;
  bool force = false;
};

fs::path data_folder() {
  if (const char* v = std::getenv("VASCULAB_DATA"); v && *v) return fs::absolute(v).lexically_normal();
  for (const char* d : {"../shared/data", "shared/data"})
    if (fs::is_directory(d)) return fs::absolute(d).lexically_normal();
  return {};
}

// `p` relative to `root` when inside it ("" otherwise); both made absolute with symlinks resolved
std::string relative_inside(const fs::path& p, const fs::path& root) {
  std::error_code ec;
  const fs::path a = fs::weakly_canonical(fs::absolute(p), ec), r = fs::weakly_canonical(fs::absolute(root), ec);
  const fs::path rel = a.lexically_relative(r);
  if (rel.empty() || *rel.begin() == "..") return "";
  return rel.generic_string();
}

std::string id_from(const fs::path& out) {
  fs::path o = fs::absolute(out).lexically_normal();
  if (o.filename().empty()) o = o.parent_path();
  std::string id;
  for (char ch : o.filename().string()) {
    const char c = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    id += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.') ? c : '-';
  }
  return id.empty() ? "scenario" : id;
}

void run_new(const NewArgs& a) {
  ValidateOptions vo = options_of(a.common);
  if (a.recipe.empty() == a.bundle.empty())
    throw InputError(
        "--recipe", "give exactly one of --recipe R (with --image CT when the recipe reads an image) and --bundle DIR");
  if (!a.image.empty() && a.recipe.empty())
    throw InputError("--image", "applies with --recipe only (a bundle has its model already)");
  if (a.targets.empty()) throw InputError("--target", "give at least one target, NAME=x,y,z (LPS mm)");
  if (a.access.empty()) throw InputError("--access", "give the access site, NAME=x,y,z (LPS mm)");
  if (!(a.target_radius_mm > 0))
    throw InputError("--target-radius", "must be > 0 mm, got " + format_number(a.target_radius_mm));
  const fs::path out = a.out;
  std::error_code ec;
  if (fs::exists(out / "scenario.json", ec) && !a.force)
    throw InputError("-o", (out / "scenario.json").string() + " exists: give --force to replace it");
  fs::create_directories(out, ec);
  if (!fs::is_directory(out, ec)) throw InputError("-o", "cannot create the folder " + out.string());
  const fs::path folder = fs::weakly_canonical(fs::absolute(out), ec);
  std::vector<fs::path> created;  // removed again when the scenario turns out invalid
  auto undo = [&] {
    for (const auto& p : created) fs::remove_all(p, ec);
  };
  try {
    Scenario s;
    s.folder = folder;
    s.id = a.id.empty() ? id_from(out) : a.id;
    s.title = a.title.empty() ? s.id : a.title;
    s.description = a.description;
    s.difficulty = a.difficulty;

    // the patient: references inside the folder, shipped names and ${VASCULAB_DATA} as they are,
    // anything else copied in
    const fs::path recipes_dir = default_recipes_dir();
    if (!a.recipe.empty()) {
      const fs::path r(a.recipe);
      const std::string stem = r.extension() == ".json" ? r.stem().string() : r.filename().string();
      const bool shipped_name = r.parent_path().empty() && !recipes_dir.empty() && !fs::exists(r, ec) &&
                                fs::is_regular_file(recipes_dir / (stem + ".json"), ec);
      if (shipped_name) {
        s.patient.recipe = stem;
        s.patient.recipe_file = recipes_dir / (stem + ".json");
      } else if (!fs::is_regular_file(r, ec)) {
        throw InputError("--recipe", "`" + a.recipe +
                                         "` is neither a recipe file nor the name of a shipped recipe (in " +
                                         recipes_dir.string() + ")");
      } else if (const std::string inside = relative_inside(r, folder); !inside.empty()) {
        s.patient.recipe = inside;
        s.patient.recipe_file = folder / inside;
      } else if (!recipes_dir.empty() && relative_inside(r, recipes_dir) == r.filename().string()) {
        s.patient.recipe = r.stem().string();  // a shipped recipe named by its path
        s.patient.recipe_file = fs::weakly_canonical(r, ec);
      } else {
        fs::copy_file(r, folder / "recipe.json", fs::copy_options::overwrite_existing);
        created.push_back(folder / "recipe.json");
        s.patient.recipe = "recipe.json";
        s.patient.recipe_file = folder / "recipe.json";
      }
      if (!a.image.empty()) {
        const fs::path im(a.image);
        if (!fs::exists(im, ec))
          throw InputError("--image", a.image + " does not exist (an image file or a DICOM folder)");
        const fs::path data = data_folder();
        std::string rel;
        if (!(rel = relative_inside(im, folder)).empty()) {
          s.patient.images["image"] = rel;
        } else if (!data.empty() && !(rel = relative_inside(im, data)).empty()) {
          s.patient.images["image"] = "${VASCULAB_DATA}/" + rel;
        } else {
          fs::path name = fs::absolute(im).lexically_normal();
          if (name.filename().empty()) name = name.parent_path();
          const fs::path dest = folder / "images" / name.filename();
          fs::create_directories(dest.parent_path());
          fs::copy(im, dest, fs::copy_options::recursive | fs::copy_options::overwrite_existing);
          created.push_back(dest);
          rel = relative_inside(dest, folder);
          s.patient.images["image"] = rel;
        }
        const std::string& written = s.patient.images["image"];
        s.patient.image_files["image"] = written.rfind("${VASCULAB_DATA}/", 0) == 0
                                             ? data / written.substr(std::string("${VASCULAB_DATA}/").size())
                                             : folder / written;
      }
    } else {
      const fs::path b(a.bundle);
      if (!fs::is_regular_file(b / "manifest.json", ec))
        throw InputError("--bundle",
                         a.bundle + " is not a bundle folder (no manifest.json): give what `vasculab build` wrote");
      if (const std::string inside = relative_inside(b, folder); !inside.empty()) {
        s.patient.bundle = inside;
      } else {
        if (fs::exists(folder / "bundle", ec))
          throw InputError("--bundle",
                           (folder / "bundle").string() + " exists: give a bundle inside the folder or remove it");
        fs::copy(b, folder / "bundle", fs::copy_options::recursive);
        created.push_back(folder / "bundle");
        s.patient.bundle = "bundle";
      }
      s.patient.bundle_dir = folder / s.patient.bundle;
    }
    // instruments: ID[:ROLE[:INSIDE]]; by default the angled glidewire inside the 5F Cobra
    std::vector<std::string> given = a.instruments;
    if (given.empty()) given = {"glidewire-035-angled:wire:catheter", "cobra-c2-5f:catheter"};
    for (const auto& text : given) {
      std::vector<std::string> parts;
      std::stringstream ss(text);
      std::string part;
      while (std::getline(ss, part, ':')) parts.push_back(part);
      if (parts.empty() || parts.size() > 3 || parts[0].empty())
        throw InputError("--instrument", "`" + text + "` must be ID[:ROLE[:INSIDE]]");
      ScenarioInstrument ins;
      ins.id = parts[0];
      ins.role = parts.size() > 1 && !parts[1].empty() ? parts[1] : parts[0];
      if (parts.size() > 2) ins.inside = parts[2];
      ins.initial_depth_mm = a.initial_depth_mm;
      s.instruments.push_back(ins);
    }
    // access and targets
    const auto [access_name, access_point] = parse_named_point(a.access, "--access");
    s.access.name = access_name;
    s.access.point_mm = access_point;
    for (const auto& t : a.targets) {
      const auto [name, point] = parse_named_point(t, "--target");
      ScenarioTarget target;
      target.name = name;
      target.point_mm = point;
      target.radius_mm = a.target_radius_mm;
      s.targets.push_back(target);
      s.task.goals.push_back({name, a.goal_instrument});
    }
    for (const auto& name : scoring_criteria()) s.scoring.weights[name] = 1.0;
    s.carm_presets = {{"AP", 0.0, 0.0, 1.0}};

    // the vessel: the bundle given, or the recipe's built through the cache
    Progress progress(style(a.common.quiet));
    VesselModel vessel;
    bool have_vessel = false;
    if (!s.patient.bundle_dir.empty() || !a.common.no_build) {
      const fs::path bundle = scenario_bundle(s, a.common.cache, &progress);
      vessel = load_bundle(bundle);
      have_vessel = true;
    }
    if (!a.access_direction.empty()) {
      s.access.direction = parse_point(a.access_direction, "--access-direction");
      if (!(s.access.direction.norm() > 0)) throw InputError("--access-direction", "must be a non-zero vector");
      s.access.direction.normalize();
    } else if (have_vessel && !vessel.centreline().branches.empty()) {
      s.access.direction = centreline_inward_direction(vessel.centreline(), s.access.point_mm);
    } else {
      throw InputError("--access-direction",
                       have_vessel
                           ? "is required: the bundle has no centreline to take the direction from"
                           : "is required with --no-build (without the bundle there is no centreline to follow)");
    }
    // each target's branch: the centreline branch nearest it
    if (have_vessel) {
      const Centreline& c = vessel.centreline();
      for (auto& t : s.targets) {
        double best = HUGE_VAL;
        for (const auto& b : c.branches)
          for (int32_t n : b.nodes) {
            const double d = (c.nodes[static_cast<size_t>(n)].position_mm - t.point_mm).squaredNorm();
            if (d < best) best = d, t.branch = b.name;
          }
      }
    }
    write_scenario(s, folder);
    created.push_back(folder / "scenario.json");
    std::vector<std::string> notes;
    vo.progress = &progress;
    vo.vessel = have_vessel ? &vessel : nullptr;
    const auto issues = validate_scenario(folder, vo, &notes);
    if (!issues.empty()) {
      print_issues(issues, notes, a.common.as_json, folder);
      undo();
      refuse_issues(folder, issues.size());
    }
    if (a.common.as_json) {
      std::cout << json{{"scenario", folder.string()}, {"valid", true}, {"json", json::parse(scenario_json(s))}}.dump(2)
                << "\n";
    } else {
      for (const auto& n : notes) std::cerr << "vasculab: note: " << n << "\n";
      std::cout << "wrote " << (folder / "scenario.json").string() << " (valid"
                << (have_vessel ? "" : ", geometry not checked") << "): access " << s.access.name << " direction "
                << format_number(s.access.direction.x(), 4) << "," << format_number(s.access.direction.y(), 4) << ","
                << format_number(s.access.direction.z(), 4) << ", " << s.targets.size()
                << (s.targets.size() == 1 ? " target" : " targets") << "\n";
    }
  } catch (...) {
    undo();
    throw;
  }
}

void register_new(CLI::App& group) {
  auto a = std::make_shared<NewArgs>();
  CLI::App* sub = group.add_subcommand(
      "new",
      "Author a scenario folder: writes DIR/scenario.json (atomically) and checks it as `scenario validate` does; an "
      "invalid result is removed again. The patient: --recipe R (a shipped recipe name, a recipe file inside DIR, or "
      "any other recipe file, copied in as recipe.json) with --image CT when the recipe reads an image (inside DIR or "
      "under $VASCULAB_DATA it is referenced, written as ${VASCULAB_DATA}/...; otherwise copied into DIR/images/), or "
      "--bundle B (inside DIR it is referenced, otherwise copied to DIR/bundle). The recipe's bundle is built through "
      "the cache to check the geometry and to take the access direction along the centreline, inwards from the "
      "access point, when --access-direction is not given. Points are LPS mm.");
  sub->add_option("--image", a->image, "the CT/MR the recipe reads (file or DICOM folder)");
  sub->add_option("--bundle", a->bundle, "a bundle folder (what `vasculab build` wrote)");
  sub->add_option("--recipe", a->recipe, "a shipped recipe name (e.g. phantom) or a recipe file");
  sub->add_option("--access", a->access, "the access site, NAME=x,y,z (LPS mm)")->required();
  sub->add_option("--access-direction", a->access_direction,
                  "x,y,z: the direction instruments enter along (default: along the centreline, inwards)");
  sub->add_option("--target", a->targets, "a target, NAME=x,y,z (LPS mm); repeat for several (goals in this order)")
      ->required();
  sub->add_option("--target-radius", a->target_radius_mm, "radius of every target, mm (default 5)");
  sub->add_option("--instrument", a->instruments,
                  "ID[:ROLE[:INSIDE]] from the catalogue; repeat (default: glidewire-035-angled:wire:catheter and "
                  "cobra-c2-5f:catheter)");
  sub->add_option("--initial-depth", a->initial_depth_mm, "every instrument's initial insertion, mm (default 20)");
  sub->add_option("--goal-instrument", a->goal_instrument,
                  "the role whose tip must reach each target (default: the innermost-distal tip)");
  sub->add_option("--id", a->id, "scenario id (default: the folder's name)");
  sub->add_option("--title", a->title, "title (default: the id)");
  sub->add_option("--description", a->description, "description");
  sub->add_option("--difficulty", a->difficulty, "beginner, intermediate (default) or advanced");
  sub->add_option("-o,--output", a->out, "the scenario folder (created when missing)")->required();
  sub->add_flag("--force", a->force, "replace an existing scenario.json");
  sub->add_flag("--json", a->common.as_json, "print the result as JSON");
  add_common(sub, a->common, true);
  sub->callback([a] { run_new(*a); });
}

// ---- validate --------------------------------------------------------------------------------

void register_validate(CLI::App& group) {
  struct Args {
    std::string dir;
    Common common;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = group.add_subcommand(
      "validate",
      "Check a scenario folder and list EVERY problem at once, one per line: FILE POINTER: what is wrong and what is "
      "accepted (value found). The JSON structure (unknown keys with the closest valid one, types, ranges), paths "
      "(absolute or leaving the folder refused), the recipe or bundle, instruments against the catalogue, roles, "
      "targets, goals, C-arm presets, scoring; then the geometry (targets and the access point inside the lumen, the "
      "access direction leading in), on the bundle, built from the recipe through the cache unless --no-build. Exit 0 "
      "when valid, 2 otherwise.");
  sub->add_option("dir", a->dir, "scenario folder")->required();
  sub->add_flag(
      "--json", a->common.as_json,
      "print {\"valid\", \"issues\": [{\"file\", \"pointer\", \"value\", \"message\"}], \"notes\"} on stdout");
  add_common(sub, a->common, true);
  sub->callback([a] {
    const fs::path dir = a->dir;
    Progress progress(style(a->common.quiet || a->common.as_json));
    ValidateOptions o = options_of(a->common);
    o.progress = &progress;
    std::vector<std::string> notes;
    const auto issues = validate_scenario(dir, o, &notes);
    print_issues(issues, notes, a->common.as_json, dir);
    if (!issues.empty()) refuse_issues(dir, issues.size());
    if (!a->common.as_json) std::cout << "scenario " << dir.string() << " is valid\n";
  });
}

// ---- show ------------------------------------------------------------------------------------

std::string vec_text(const Vector3d& v) {
  return "(" + format_number(v.x(), 6) + ", " + format_number(v.y(), 6) + ", " + format_number(v.z(), 6) + ")";
}

void register_show(CLI::App& group) {
  struct Args {
    std::string dir;
    Common common;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = group.add_subcommand(
      "show",
      "Describe a scenario (it must pass the checks of `scenario validate --no-build`): title, patient, instruments "
      "with their catalogue names, access (LPS mm, direction), targets (LPS mm, radius mm, branch), C-arm presets "
      "(degrees), task (s, ml) and scoring (N, weights).");
  sub->add_option("dir", a->dir, "scenario folder")->required();
  sub->add_flag("--json", a->common.as_json,
                "print the scenario as scenario.json holds it (defaults filled in) with its resolved paths");
  add_common(sub, a->common, false);
  sub->callback([a] {
    const ValidateOptions o = options_of(a->common);
    const Scenario s = load_scenario(a->dir, o);
    if (a->common.as_json) {
      json j = json::parse(scenario_json(s));
      json images = json::object();
      for (const auto& [k, v] : s.patient.image_files) images[k] = v.string();
      j["resolved"] = {{"folder", s.folder.string()},
                       {"recipe_file", s.patient.recipe_file.string()},
                       {"bundle_dir", s.patient.bundle_dir.string()},
                       {"images", images}};
      std::cout << j.dump(2) << "\n";
      return;
    }
    const fs::path catalogue = o.catalogue_dir.empty() ? default_catalogue_dir() : o.catalogue_dir;
    std::cout << s.title << " [" << s.id << ", " << s.difficulty << "]\n";
    if (!s.description.empty()) std::cout << s.description << "\n";
    std::cout << "folder: " << s.folder.string() << "\n";
    if (!s.patient.recipe.empty()) {
      std::cout << "patient: recipe " << s.patient.recipe << " (" << s.patient.recipe_file.string() << ")\n";
      for (const auto& [k, v] : s.patient.images) std::cout << "  " << k << ": " << v << "\n";
    } else {
      std::cout << "patient: bundle " << s.patient.bundle << " (" << s.patient.bundle_dir.string() << ")\n";
    }
    for (const auto& i : s.instruments) {
      std::string name;
      try {
        name = read_instrument(catalogue / (i.id + ".json")).name;
      } catch (const InputError&) {
      }
      std::cout << "instrument " << i.role << ": " << i.id << (name.empty() ? "" : " (" + name + ")")
                << (i.inside.empty() ? "" : ", inside " + i.inside) << ", initially "
                << format_number(i.initial_depth_mm) << " mm in\n";
    }
    std::cout << "access " << s.access.name << ": " << vec_text(s.access.point_mm) << " mm, direction "
              << vec_text(s.access.direction) << "\n";
    for (const auto& t : s.targets)
      std::cout << "target " << t.name << ": " << vec_text(t.point_mm) << " mm, radius " << format_number(t.radius_mm)
                << " mm" << (t.branch.empty() ? "" : ", branch " + t.branch) << "\n";
    for (const auto& p : s.carm_presets)
      std::cout << "C-arm " << p.name << ": " << format_number(std::abs(p.lao_deg)) << " deg "
                << (p.lao_deg < 0 ? "RAO" : "LAO") << ", " << format_number(std::abs(p.cranial_deg)) << " deg "
                << (p.cranial_deg < 0 ? "caudal" : "cranial") << ", zoom " << format_number(p.zoom) << "\n";
    for (size_t k = 0; k < s.task.goals.size(); ++k)
      std::cout << "goal " << k + 1 << ": "
                << (s.task.goals[k].instrument.empty() ? "the innermost-distal tip"
                                                       : "the " + s.task.goals[k].instrument + " tip")
                << " in " << s.task.goals[k].target << "\n";
    std::cout << "time limit " << format_number(s.task.time_limit_s) << " s, fluoroscopy "
              << format_number(s.task.fluoro_budget_s) << " s, contrast " << format_number(s.task.contrast_budget_ml)
              << " ml\n";
    std::cout << "unsafe contact above " << format_number(s.scoring.unsafe_force_N) << " N, perforation risk above "
              << format_number(s.scoring.perforation_force_N) << " N\n";
    std::vector<std::string> w;
    for (const auto& name : scoring_criteria())
      if (const auto it = s.scoring.weights.find(name); it != s.scoring.weights.end())
        w.push_back(name + " " + format_number(it->second));
    std::cout << "weights: " << join(w) << "\n";
  });
}

// ---- pack ------------------------------------------------------------------------------------

void register_pack(CLI::App& group) {
  struct Args {
    std::string dir, out;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = group.add_subcommand(
      "pack",
      "Pack a scenario folder into a shareable ustar archive (every regular file under it, sorted, as "
      "FOLDER/PATH; written atomically). Refused, exit 2, naming each file, when any file holds patient-identifying "
      "data: a DICOM file (\"DICM\" at byte 128), or one whose bytes (a gzip file's content too) carry the DICOM "
      "tags PatientName, PatientID, PatientBirthDate, AccessionNumber, InstitutionName or their numbers "
      "((0010,xxxx), (0008,0050), (0008,0080)); also refused: symbolic links and special files.");
  sub->add_option("dir", a->dir, "scenario folder")->required();
  sub->add_option("-o,--output", a->out, "the archive (.tar)")->required();
  sub->add_flag("--json", a->json, "print {\"archive\", \"files\", \"bytes\"} on stdout");
  sub->callback([a] {
    const PackReport r = pack_scenario(a->dir, a->out);
    if (a->json)
      std::cout << json{{"archive", a->out}, {"files", r.files}, {"bytes", r.bytes}}.dump(2) << "\n";
    else
      std::cout << "packed " << r.files.size() << (r.files.size() == 1 ? " file" : " files") << " (" << r.bytes
                << " bytes) into " << a->out << "\n";
  });
}

}  // namespace

void register_scenario_commands(CLI::App& app) {
  CLI::App* group = app.add_subcommand(
      "scenario", "Scenario folders (scenario.json, scenarios/FORMAT.md): new, validate, show, pack.");
  group->require_subcommand(1);
  register_new(*group);
  register_validate(*group);
  register_show(*group);
  register_pack(*group);
}

}  // namespace vasculab
