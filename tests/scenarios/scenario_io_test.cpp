// scenario.json: a valid file read back field by field, one purpose-broken file per refusal (each
// checked by its JSON Pointer and message), every error at once, the geometric checks on an
// analytic tube, the centreline's inward direction on straight branches, and the round trip.
#include "vasculab/scenarios/scenario_io.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "expect_input_error.h"
#include "test_support.h"
#include "vasculab/modeller/bundle.h"

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;
using Eigen::Vector3d;

namespace vasculab {
namespace {

// a valid scenario on the shipped phantom recipe, for an analytic tube along z (radius 5 mm)
Json good() {
  return Json::parse(R"({
    "format": "vasculab-scenario", "format_version": 1,
    "id": "tube-test", "title": "Tube", "description": "a straight tube", "difficulty": "beginner",
    "patient": {"recipe": "phantom"},
    "instruments": [
      {"id": "glidewire-035-angled", "role": "wire", "inside": "catheter", "initial_depth_mm": 30},
      {"id": "cobra-c2-5f", "role": "catheter"}],
    "access": {"name": "bottom", "point_mm": [0, 0, -40], "direction": [0, 0, 2], "bend_towards": [1, 0, 1]},
    "targets": [{"name": "upper", "point_mm": [1, 0, 30], "radius_mm": 4, "branch": "tube"},
                {"name": "middle", "point_mm": [0, 1, 0]}],
    "carm_presets": [{"name": "AP"}, {"name": "LAO 30", "lao_deg": 30, "cranial_deg": -10, "zoom": 1.5}],
    "task": {"goals": [{"target": "middle"}, {"target": "upper", "instrument": "catheter"}],
             "time_limit_s": 120, "fluoro_budget_s": 60, "contrast_budget_ml": 20},
    "scoring": {"unsafe_force_N": 0.4, "perforation_force_N": 1.5, "weights": {"targets_reached": 3, "time_limit": 1}}
  })");
}

ValidateOptions opts() {
  ValidateOptions o;
  o.catalogue_dir = test::source_dir() / "scenarios" / "instruments";
  o.recipes_dir = test::source_dir() / "scenarios" / "recipes";
  o.build = false;
  return o;
}

fs::path write_dir(const Json& j) {
  const fs::path dir = test::scratch_dir() / "scenario";
  fs::create_directories(dir);
  std::ofstream(dir / "scenario.json") << j.dump(2);
  return dir;
}

std::vector<ScenarioIssue> issues_of(const Json& j, const ValidateOptions& o = opts()) {
  return validate_scenario(write_dir(j), o);
}

std::string all(const std::vector<ScenarioIssue>& issues) {
  std::string s;
  for (const auto& i : issues) s += format_issue(i) + "\n";
  return s;
}

// the issue at `pointer`, whose message holds `part`
void expect_issue(const std::vector<ScenarioIssue>& issues, const std::string& pointer, const std::string& part) {
  for (const auto& i : issues)
    if (i.pointer == pointer && i.message.find(part) != std::string::npos) return;
  ADD_FAILURE() << "no issue at " << pointer << " with \"" << part << "\"; got:\n" << all(issues);
}

// the one issue of `j`: at `pointer`, with `part` in its message
void expect_only(const Json& j, const std::string& pointer, const std::string& part) {
  const auto issues = issues_of(j);
  EXPECT_EQ(issues.size(), 1u) << all(issues);
  expect_issue(issues, pointer, part);
}

// signed distance of a tube of radius 5 mm along z: sqrt(x^2 + y^2) - 5, on 1 mm voxels
VesselModel tube() {
  ImageGeometry g;
  g.size = {{31, 31, 121}};
  g.origin_mm = Vector3d(-15, -15, -60);
  Image<float> sdf(g);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const Vector3d p = g.index_to_physical(Vector3d(double(i), double(j), double(k)));
        sdf.at(i, j, k) = static_cast<float>(std::hypot(p.x(), p.y()) - 5.0);
      }
  return vessel_model_from_sdf(sdf);
}

TEST(ScenarioIo, AValidFileReadsBackEveryField) {
  const fs::path dir = write_dir(good());
  const auto issues = validate_scenario(dir, opts());
  EXPECT_TRUE(issues.empty()) << all(issues);
  const Scenario s = load_scenario(dir, opts());
  EXPECT_EQ(s.format_version, 1);
  EXPECT_EQ(s.id, "tube-test");
  EXPECT_EQ(s.title, "Tube");
  EXPECT_EQ(s.description, "a straight tube");
  EXPECT_EQ(s.difficulty, "beginner");
  EXPECT_EQ(s.patient.recipe, "phantom");
  EXPECT_EQ(s.patient.recipe_file, fs::weakly_canonical(test::source_dir() / "scenarios" / "recipes" / "phantom.json"));
  EXPECT_TRUE(s.patient.bundle.empty());
  ASSERT_EQ(s.instruments.size(), 2u);
  EXPECT_EQ(s.instruments[0].id, "glidewire-035-angled");
  EXPECT_EQ(s.instruments[0].role, "wire");
  EXPECT_EQ(s.instruments[0].inside, "catheter");
  EXPECT_EQ(s.instruments[0].initial_depth_mm, 30.0);
  EXPECT_EQ(s.instruments[1].initial_depth_mm, 20.0);  // the default
  EXPECT_EQ(s.access.name, "bottom");
  EXPECT_EQ(s.access.point_mm, Vector3d(0, 0, -40));
  EXPECT_EQ(s.access.direction, Vector3d(0, 0, 1));  // normalised
  // bend_towards: projected perpendicular to the direction, then normalised
  EXPECT_NEAR((s.access.bend_towards - Vector3d(1, 0, 0)).norm(), 0.0, 1e-12);
  ASSERT_EQ(s.targets.size(), 2u);
  EXPECT_EQ(s.targets[0].radius_mm, 4.0);
  EXPECT_EQ(s.targets[0].branch, "tube");
  EXPECT_EQ(s.targets[1].radius_mm, 5.0);
  ASSERT_EQ(s.carm_presets.size(), 2u);
  EXPECT_EQ(s.carm_presets[0].zoom, 1.0);
  EXPECT_EQ(s.carm_presets[1].lao_deg, 30.0);
  EXPECT_EQ(s.carm_presets[1].cranial_deg, -10.0);
  EXPECT_EQ(s.carm_presets[1].zoom, 1.5);
  ASSERT_EQ(s.task.goals.size(), 2u);
  EXPECT_EQ(s.task.goals[0].target, "middle");
  EXPECT_EQ(s.task.goals[0].instrument, "");
  EXPECT_EQ(s.task.goals[1].instrument, "catheter");
  EXPECT_EQ(s.task.time_limit_s, 120.0);
  EXPECT_EQ(s.task.fluoro_budget_s, 60.0);
  EXPECT_EQ(s.task.contrast_budget_ml, 20.0);
  EXPECT_EQ(s.scoring.unsafe_force_N, 0.4);
  EXPECT_EQ(s.scoring.perforation_force_N, 1.5);
  EXPECT_EQ(s.scoring.weights, (std::map<std::string, double>{{"targets_reached", 3.0}, {"time_limit", 1.0}}));
  EXPECT_EQ(s.folder, fs::absolute(dir).lexically_normal());
}

TEST(ScenarioIo, DefaultsFillWhatIsLeftOut) {
  Json j = good();
  j.erase("scoring");
  j.erase("carm_presets");
  j.erase("difficulty");
  j["task"] = Json::parse(R"({"goals": [{"target": "upper"}]})");
  const Scenario s = load_scenario(write_dir(j), opts());
  EXPECT_EQ(s.difficulty, "intermediate");
  EXPECT_TRUE(s.carm_presets.empty());
  EXPECT_EQ(s.task.time_limit_s, 600.0);
  EXPECT_EQ(s.task.fluoro_budget_s, 300.0);
  EXPECT_EQ(s.task.contrast_budget_ml, 50.0);
  EXPECT_EQ(s.scoring.unsafe_force_N, 0.5);
  EXPECT_EQ(s.scoring.perforation_force_N, 2.0);
  EXPECT_EQ(s.scoring.weights.size(), scoring_criteria().size());
  for (const auto& name : scoring_criteria()) EXPECT_EQ(s.scoring.weights.at(name), 1.0) << name;
}

TEST(ScenarioIo, TheShippedCatalogueAndRecipesAreFoundBesideTheProgram) {
  const fs::path cat = default_catalogue_dir();
  ASSERT_FALSE(cat.empty());
  EXPECT_TRUE(fs::is_regular_file(cat / "cobra-c2-5f.json")) << cat;
  EXPECT_TRUE(fs::is_regular_file(default_recipes_dir() / "phantom.json")) << default_recipes_dir();
  ValidateOptions o;
  o.build = false;
  const auto issues = validate_scenario(write_dir(good()), o);
  EXPECT_TRUE(issues.empty()) << all(issues);
}

// ---- one refusal each --------------------------------------------------------------------------

TEST(ScenarioIoRefuses, UnknownKeysNamingTheClosest) {
  Json j = good();
  j["titel"] = "x";
  expect_only(j, "/titel", "unknown key; did you mean `title`?");
  j = good();
  j["instruments"][1]["rol"] = j["instruments"][1]["role"];
  j["instruments"][1].erase("role");
  const auto issues = issues_of(j);
  expect_issue(issues, "/instruments/1/rol", "did you mean `role`?");
  expect_issue(issues, "/instruments/1/role", "is required");
  j = good();
  j["task"]["time_limit"] = 10;
  expect_only(j, "/task/time_limit", "did you mean `time_limit_s`?");
}

TEST(ScenarioIoRefuses, AbsolutePaths) {
  Json j = good();
  j["patient"] = {{"recipe", (test::source_dir() / "scenarios" / "recipes" / "phantom.json").string()}};
  expect_only(j, "/patient/recipe", "an absolute path is not accepted");
  j["patient"] = {{"bundle", "/tmp"}};
  expect_only(j, "/patient/bundle", "an absolute path is not accepted");
}

TEST(ScenarioIoRefuses, PathsLeavingTheFolder) {
  Json j = good();
  j["patient"] = {{"bundle", "../elsewhere"}};
  expect_only(j, "/patient/bundle", "leaves the scenario folder");
  j["patient"] = {{"recipe", "sub/../../phantom.json"}};
  expect_only(j, "/patient/recipe", "leaves the scenario folder");
  j["patient"] = {{"recipe", "phantom"}, {"images", {{"image", "../ct.mha"}}}};
  expect_only(j, "/patient/images/image", "leaves the scenario folder");
}

TEST(ScenarioIoRefuses, SymlinksLeadingOut) {
  const fs::path root = test::scratch_dir();
  const fs::path outside = root / "outside";
  fs::create_directories(outside);
  fs::copy_file(test::source_dir() / "scenarios" / "recipes" / "phantom.json", outside / "recipe.json");
  Json j = good();
  j["patient"] = {{"recipe", "link/recipe.json"}};
  const fs::path dir = root / "scenario";
  fs::create_directories(dir);
  std::ofstream(dir / "scenario.json") << j.dump(2);
  fs::create_directory_symlink(outside, dir / "link");
  const auto issues = validate_scenario(dir, opts());
  ASSERT_EQ(issues.size(), 1u) << all(issues);
  expect_issue(issues, "/patient/recipe", "leads out of the scenario folder through a symbolic link");
  // a symlink that stays inside is fine
  fs::remove(dir / "link");
  fs::create_directories(dir / "real");
  fs::copy_file(outside / "recipe.json", dir / "real" / "recipe.json");
  fs::create_directory_symlink("real", dir / "link");
  EXPECT_TRUE(validate_scenario(dir, opts()).empty()) << all(validate_scenario(dir, opts()));
}

TEST(ScenarioIoRefuses, AnUnknownInstrument) {
  Json j = good();
  j["instruments"][0]["id"] = "glidwire-035-angled";
  expect_only(j, "/instruments/0/id", "is not in the instrument catalogue");
  const auto issues = issues_of(j);
  EXPECT_NE(issues[0].message.find("did you mean `glidewire-035-angled`?"), std::string::npos) << all(issues);
  EXPECT_NE(issues[0].message.find("cobra-c2-5f"), std::string::npos) << all(issues);  // the accepted ids
  EXPECT_EQ(issues[0].value, "\"glidwire-035-angled\"");
}

TEST(ScenarioIoRefuses, AnUnknownRecipe) {
  Json j = good();
  j["patient"] = {{"recipe", "phantm"}};
  expect_only(j, "/patient/recipe",
              "is neither a file in the scenario folder nor the name of a shipped recipe; did you mean `phantom`?");
}

TEST(ScenarioIoRefuses, ARecipeWithItsOwnProblems) {
  Json j = good();
  j["patient"] = {{"recipe", "my-recipe.json"}};
  const fs::path dir = write_dir(j);
  std::ofstream(dir / "my-recipe.json") << R"({"format": "vasculab-recipe", "format_version": 1, "name": "bad",
    "steps": [{"id": "a", "tool": "segment thresold"}], "bundle": {}})";
  const auto issues = validate_scenario(dir, opts());
  ASSERT_FALSE(issues.empty());
  bool found = false;
  for (const auto& i : issues)
    found = found || (i.file == fs::weakly_canonical(dir / "my-recipe.json").string() && i.pointer == "/steps/0/tool" &&
                      i.message.find("segment threshold") != std::string::npos);
  EXPECT_TRUE(found) << all(issues);
}

TEST(ScenarioIoRefuses, BothOrNeitherOfRecipeAndBundle) {
  Json j = good();
  j["patient"] = {{"recipe", "phantom"}, {"bundle", "b"}};
  expect_issue(issues_of(j), "/patient", "has both `recipe` and `bundle`");
  j["patient"] = Json::object();
  expect_only(j, "/patient", "needs exactly one of `recipe`");
}

TEST(ScenarioIoRefuses, ABundleThatIsNoBundle) {
  Json j = good();
  j["patient"] = {{"bundle", "b"}};
  const fs::path dir = write_dir(j);
  fs::create_directories(dir / "b");
  const auto issues = validate_scenario(dir, opts());
  ASSERT_EQ(issues.size(), 1u) << all(issues);
  expect_issue(issues, "/patient/bundle", "has no manifest.json");
}

TEST(ScenarioIoRefuses, DuplicateRolesAndTargetNames) {
  Json j = good();
  j["instruments"][1]["role"] = "wire";
  auto issues = issues_of(j);
  expect_issue(issues, "/instruments/1/role", "duplicate role `wire` (also /instruments/0/role)");
  j = good();
  j["targets"][1]["name"] = "upper";
  issues = issues_of(j);
  expect_issue(issues, "/targets/1/name", "duplicate target name `upper` (also /targets/0/name)");
  j = good();
  j["carm_presets"][1]["name"] = "AP";
  expect_only(j, "/carm_presets/1/name", "duplicate preset name `AP`");
}

TEST(ScenarioIoRefuses, InsideNamingAnUnknownRoleItselfOrACycle) {
  Json j = good();
  j["instruments"][0]["inside"] = "cathter";
  expect_only(j, "/instruments/0/inside",
              "is not the role of an instrument of this scenario; did you mean `catheter`?");
  j["instruments"][0]["inside"] = "wire";
  expect_only(j, "/instruments/0/inside", "names the instrument itself");
  j["instruments"][0]["inside"] = "catheter";
  j["instruments"][1]["inside"] = "wire";
  const auto issues = issues_of(j);
  expect_issue(issues, "/instruments/0/inside", "makes a cycle: wire inside catheter inside wire");
  expect_issue(issues, "/instruments/1/inside", "makes a cycle: catheter inside wire inside catheter");
}

TEST(ScenarioIoRefuses, GoalsNamingAnUnknownTargetOrRole) {
  Json j = good();
  j["task"]["goals"][1]["target"] = "uper";
  expect_only(j, "/task/goals/1/target", "is not the name of a target of this scenario; did you mean `upper`?");
  j = good();
  j["task"]["goals"][1]["instrument"] = "sheath";
  expect_only(j, "/task/goals/1/instrument", "is not the role of an instrument");
  j["task"]["goals"] = Json::array();
  expect_only(j, "/task/goals", "must be a non-empty array");
}

TEST(ScenarioIoRefuses, NumbersOutOfRange) {
  struct Case {
    std::string pointer;
    Json value;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"/targets/0/radius_mm", -1, "must be in (0, 100] mm, got -1"},
      {"/instruments/1/initial_depth_mm", 0, "must be > 0 mm, got 0"},
      {"/instruments/1/initial_depth_mm", 700, "must be shorter than the instrument (650 mm), got 700"},
      {"/carm_presets/1/zoom", 0.5, "must be in [1, 10], got 0.5"},
      {"/carm_presets/1/lao_deg", 200, "must be in [-180, 180] degrees (+ LAO, - RAO), got 200"},
      {"/carm_presets/1/cranial_deg", -91, "must be in [-90, 90] degrees (+ cranial, - caudal), got -91"},
      {"/task/time_limit_s", 0, "must be in (0, 86400] s, got 0"},
      {"/task/fluoro_budget_s", -1, "must be in [0, 86400] s, got -1"},
      {"/task/contrast_budget_ml", -0.5, "must be in [0, 1000] ml, got -0.5"},
      {"/scoring/unsafe_force_N", 0, "must be in (0, 100] N, got 0"},
      {"/scoring/perforation_force_N", 0.3, "must be > unsafe_force_N (0.4 N), got 0.3"},
      {"/scoring/weights/time_limit", -2, "must be >= 0, got -2"},
      {"/access/direction", Json::array({0, 0, 0}), "must be a non-zero vector"},
      {"/access/bend_towards", Json::array({0, 0, -3}), "is parallel to `direction`"},
      {"/targets/0/point_mm", Json::array({1, 2}), "must be [x, y, z] (three numbers, LPS), got 2 values"},
      {"/format_version", 2, "must be 1"},
      {"/difficulty", "expert", "`expert` is not accepted"},
      {"/id", "Tube Test", "must be lower-case letters, digits"},
  };
  for (const Case& c : cases) {
    Json j = good();
    j[Json::json_pointer(c.pointer)] = c.value;
    SCOPED_TRACE(c.pointer);
    expect_only(j, c.pointer, c.message);
  }
  Json j = good();
  j["scoring"]["weights"] = {{"max_force", 1}};
  expect_only(j, "/scoring/weights/max_force", "did you mean `max_wall_force`?");
  j["scoring"]["weights"] = {{"time_limit", 0}};
  expect_only(j, "/scoring/weights", "the weights sum to 0");
}

TEST(ScenarioIoRefuses, ImagesNamingNothingOrAnotherVariable) {
  Json j = good();
  j["patient"] = {{"recipe", "phantom"}, {"images", {{"image", "ct.mha"}}}};
  expect_only(j, "/patient/images/image", "does not exist");
  j["patient"]["images"]["image"] = "${HOME}/ct.mha";
  expect_only(j, "/patient/images/image", "the only variable accepted is ${VASCULAB_DATA}");
  j["patient"]["images"] = {{"ct", "ct.mha"}};
  expect_only(j, "/patient/images/ct", "unknown key; did you mean `image`?");
  j["patient"] = {{"bundle", "b"}, {"images", {{"image", "ct.mha"}}}};
  expect_issue(issues_of(j), "/patient/images", "applies to a recipe only");
}

TEST(ScenarioIoRefuses, MissingFilesAndBadJson) {
  const fs::path dir = test::scratch_dir() / "empty";
  fs::create_directories(dir);
  auto issues = validate_scenario(dir, opts());
  ASSERT_EQ(issues.size(), 1u);
  EXPECT_EQ(issues[0].file, (dir / "scenario.json").string());
  EXPECT_NE(issues[0].message.find("is missing"), std::string::npos);
  std::ofstream(dir / "scenario.json") << "{\"format\": ";
  issues = validate_scenario(dir, opts());
  ASSERT_EQ(issues.size(), 1u);
  EXPECT_NE(issues[0].message.find("not valid JSON"), std::string::npos) << issues[0].message;
  issues = validate_scenario(dir / "nowhere", opts());
  ASSERT_EQ(issues.size(), 1u);
  EXPECT_NE(issues[0].message.find("is not a folder"), std::string::npos);
}

TEST(ScenarioIo, EveryErrorAtOnce) {
  Json j = good();
  j["titel"] = "x";
  j["instruments"][0]["id"] = "nope";
  j["carm_presets"][1]["name"] = "AP";
  j["targets"][0]["radius_mm"] = 0;
  j["task"]["goals"][0]["target"] = "lower";
  j["scoring"]["unsafe_force_N"] = "high";
  j["patient"] = {{"recipe", "/abs.json"}};
  const auto issues = issues_of(j);
  EXPECT_EQ(issues.size(), 7u) << all(issues);
  for (const char* p : {"/titel", "/instruments/0/id", "/carm_presets/1/name", "/targets/0/radius_mm",
                        "/task/goals/0/target", "/scoring/unsafe_force_N", "/patient/recipe"})
    expect_issue(issues, p, "");
  // load_scenario throws the first, naming the file and the pointer
  const fs::path dir = write_dir(j);
  test::expect_input_error([&] { load_scenario(dir, opts()); }, (dir / "scenario.json").string(),
                           "/titel: unknown key");
}

// ---- geometry --------------------------------------------------------------------------------

TEST(ScenarioIoGeometry, TargetsAndAccessInsideATubePass) {
  const VesselModel v = tube();
  ValidateOptions o = opts();
  o.vessel = &v;
  const auto issues = issues_of(good(), o);
  EXPECT_TRUE(issues.empty()) << all(issues);
}

TEST(ScenarioIoGeometry, ATargetOutsideTheLumen) {
  const VesselModel v = tube();
  ValidateOptions o = opts();
  o.vessel = &v;
  Json j = good();
  j["targets"][1]["point_mm"] = {8, 0, 0};  // 3 mm outside the 5 mm tube
  const auto issues = issues_of(j, o);
  ASSERT_EQ(issues.size(), 1u) << all(issues);
  expect_issue(issues, "/targets/1/point_mm", "lies outside the lumen, 3 mm from its wall");
  EXPECT_EQ(issues[0].value, "[8.0,0.0,0.0]");
}

TEST(ScenarioIoGeometry, TheAccessPointOutsideOrItsDirectionLeadingOut) {
  const VesselModel v = tube();
  ValidateOptions o = opts();
  o.vessel = &v;
  Json j = good();
  j["access"]["point_mm"] = {0, 7, -40};
  auto issues = issues_of(j, o);
  ASSERT_EQ(issues.size(), 1u) << all(issues);
  expect_issue(issues, "/access/point_mm", "lies outside the lumen, 2 mm from its wall");
  // across the tube from its axis: out after 5 mm (at the wall); 45 degrees: out after 5 sqrt(2) > 5 mm
  j = good();
  j["access"]["direction"] = {1, 0, 0};
  j["access"].erase("bend_towards");
  issues = issues_of(j, o);
  ASSERT_EQ(issues.size(), 1u) << all(issues);
  expect_issue(issues, "/access/direction", "leads straight out of the lumen: 5 mm along it");
  j["access"]["point_mm"] = {2, 0, -40};  // 3 mm from the wall: out after 3 mm
  issues = issues_of(j, o);
  expect_issue(issues, "/access/direction", "leads straight out of the lumen: 3 mm along it");
  j["access"]["point_mm"] = {0, 0, -40};
  j["access"]["direction"] = {1, 0, 1};
  EXPECT_TRUE(issues_of(j, o).empty()) << all(issues_of(j, o));
}

TEST(ScenarioIoGeometry, NoBuildSaysTheChecksWereSkipped) {
  std::vector<std::string> notes;
  const auto issues = validate_scenario(write_dir(good()), opts(), &notes);
  EXPECT_TRUE(issues.empty()) << all(issues);
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_NE(notes[0].find("geometric checks skipped (--no-build)"), std::string::npos) << notes[0];
}

// ---- the centreline's inward direction ---------------------------------------------------------

TEST(ScenarioIo, InwardDirectionRunsAwayFromTheNearerFreeEnd) {
  Centreline c;
  std::vector<int32_t> ids;
  for (int k = 0; k <= 100; ++k) ids.push_back(c.add_node(Vector3d(0, 0, k), 3.0));
  c.add_branch("straight", ids);
  EXPECT_NEAR((centreline_inward_direction(c, Vector3d(0.5, 0, 2)) - Vector3d(0, 0, 1)).norm(), 0, 1e-12);
  EXPECT_NEAR((centreline_inward_direction(c, Vector3d(0, 0.5, 97)) - Vector3d(0, 0, -1)).norm(), 0, 1e-12);

  // a Y: a trunk from z = 100 down to the junction at z = 50, then two straight legs
  Centreline y;
  std::vector<int32_t> trunk, left = {}, right = {};
  for (int k = 0; k <= 50; ++k) trunk.push_back(y.add_node(Vector3d(0, 0, 100 - k), 5.0));
  left.push_back(trunk.back());
  right.push_back(trunk.back());
  for (int k = 1; k <= 20; ++k) {
    left.push_back(y.add_node(Vector3d(1.5 * k, 0, 50 - 2.5 * k), 3.0));
    right.push_back(y.add_node(Vector3d(-1.5 * k, 0, 50 - 2.5 * k), 3.0));
  }
  y.add_branch("trunk", trunk);
  y.add_branch("left", left, 0);
  y.add_branch("right", right, 0);
  // at the right leg's free end: up the leg, towards the junction
  const Vector3d up_leg = Vector3d(1.5, 0, 2.5).normalized();
  EXPECT_NEAR((centreline_inward_direction(y, Vector3d(-30, 0, 0)) - up_leg).norm(), 0, 1e-12);
  // at the trunk's free top: down
  EXPECT_NEAR((centreline_inward_direction(y, Vector3d(0, 0, 100)) - Vector3d(0, 0, -1)).norm(), 0, 1e-12);
  test::expect_input_error([&] { centreline_inward_direction(Centreline{}, Vector3d::Zero()); }, "centreline",
                           "has no branch of two nodes");
}

// ---- round trip ---------------------------------------------------------------------------------

TEST(ScenarioIo, WrittenAndReadBackIsTheSame) {
  const Scenario a = load_scenario(write_dir(good()), opts());
  // (write_dir empties the test's scratch folder: the copy lives beside it)
  const fs::path dir = fs::path(test::scratch_dir().string() + "-copy");
  fs::remove_all(dir);
  fs::create_directories(dir);
  write_scenario(a, dir);
  const Scenario b = load_scenario(dir, opts());
  EXPECT_EQ(scenario_json(a), scenario_json(b));
  // the same document as nlohmann's own indented dump, with each point on one line
  const std::string text = scenario_json(a);
  EXPECT_EQ(Json::parse(text), Json::parse(Json::parse(text).dump(2)));
  int points = 0;
  for (size_t at = text.find("\"point_mm\": ["); at != std::string::npos; at = text.find("\"point_mm\": [", at + 1)) {
    ++points;
    EXPECT_LT(text.find(']', at), text.find('\n', at)) << text.substr(at, 80);
  }
  EXPECT_EQ(points, 1 + static_cast<int>(a.targets.size()));
  EXPECT_NE(text.find("\n  \"instruments\": [\n    {\n"), std::string::npos) << text;  // objects still one key a line
  EXPECT_EQ(b.access.direction, a.access.direction);
  EXPECT_EQ(b.targets[1].point_mm, a.targets[1].point_mm);
  EXPECT_EQ(b.scoring.weights, a.scoring.weights);
  EXPECT_EQ(b.task.goals[1].instrument, "catheter");
  // every number round-trips exactly
  Json j = good();
  j["targets"][0]["point_mm"] = {0.1, 1.0 / 3.0, -2.0e-7};
  const Scenario c = load_scenario(write_dir(j), opts());
  write_scenario(c, dir);
  EXPECT_EQ(load_scenario(dir, opts()).targets[0].point_mm, Vector3d(0.1, 1.0 / 3.0, -2.0e-7));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace vasculab
