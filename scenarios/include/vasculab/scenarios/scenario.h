#pragma once
// A patient-specific scenario (issue 11): a folder with `scenario.json` ("vasculab-scenario",
// version 1; the format is documented in scenarios/FORMAT.md with a JSON Schema beside it). This
// header is the contract between the files and the session: the parsed value, and its parsing
// and validation. Positions are LPS mm, directions unit vectors in LPS, angles degrees.
#include <Eigen/Dense>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace vasculab {

/// Where the patient's model comes from: exactly one of `recipe` (a path inside the folder, or the
/// name of a recipe shipped in scenarios/recipes/) and `bundle` (a path inside the folder).
/// `images` names the recipe's image inputs: a path inside the folder or "${VASCULAB_DATA}/...".
struct ScenarioPatient {
  std::string recipe;
  std::string bundle;
  std::map<std::string, std::string> images;
  // resolved by load_scenario (absolute, normalised; empty when not given):
  std::filesystem::path recipe_file;   ///< the recipe file (in the folder, or the shipped one)
  std::filesystem::path bundle_dir;    ///< the bundle folder
  std::map<std::string, std::filesystem::path> image_files;  ///< `images`, ${VASCULAB_DATA} expanded
};

/// One instrument of the scenario, from the catalogue (scenarios/instruments/ID.json).
struct ScenarioInstrument {
  std::string id;        ///< catalogue id, e.g. "glidewire-035-angled"
  std::string role;      ///< free name the script uses, e.g. "wire", "catheter" (unique)
  std::string inside;    ///< the role of the instrument it runs inside (coaxial), or empty
  double initial_depth_mm = 20.0;  ///< inserted through the sheath at the start, > 0
};

/// The access site: the sheath's point and the direction instruments enter along.
struct ScenarioAccess {
  std::string name;              ///< e.g. "right_femoral"
  Eigen::Vector3d point_mm{0, 0, 0};
  Eigen::Vector3d direction{0, 0, 1};
  /// The roll-0 bend direction of a pre-shaped tip (perpendicular to `direction` after
  /// projection); zero: any perpendicular.
  Eigen::Vector3d bend_towards{0, 0, 0};
};

/// A named target: reached when the goal's instrument tip is within radius_mm of the point.
struct ScenarioTarget {
  std::string name;
  Eigen::Vector3d point_mm{0, 0, 0};
  double radius_mm = 5.0;  ///< > 0
  std::string branch;      ///< the centreline branch it lies in (informative; may be empty)
};

/// A C-arm preset the trainee can switch to.
struct CArmPreset {
  std::string name;
  double lao_deg = 0.0;      ///< + LAO, - RAO
  double cranial_deg = 0.0;  ///< + cranial, - caudal
  double zoom = 1.0;         ///< field-of-view factor, >= 1
};

/// One goal of the task, in order: the tip of instrument `instrument` (a role; empty: the
/// innermost-distal one, i.e. whichever tip is farthest in) inside target `target`.
struct ScenarioGoal {
  std::string target;
  std::string instrument;
};

struct ScenarioTask {
  std::vector<ScenarioGoal> goals;
  double time_limit_s = 600.0;        ///< > 0
  double fluoro_budget_s = 300.0;     ///< fluoroscopy on-time allowed, >= 0
  double contrast_budget_ml = 50.0;   ///< contrast volume allowed, >= 0
};

/// Scoring weights and thresholds: each criterion passes or fails against its threshold, and the
/// score is 100 x (sum of the weights of the criteria passed) / (sum of all weights).
struct ScenarioScoring {
  double unsafe_force_N = 0.5;        ///< a wall contact above this counts as unsafe, > 0
  double perforation_force_N = 2.0;   ///< above this, a perforation-risk event, > unsafe_force_N
  std::map<std::string, double> weights;  ///< criterion name -> weight >= 0 (names in FORMAT.md)
};

struct Scenario {
  int format_version = 1;
  std::string id, title, description, difficulty;  ///< difficulty: "beginner", "intermediate" or "advanced"
  ScenarioPatient patient;
  std::vector<ScenarioInstrument> instruments;
  ScenarioAccess access;
  std::vector<ScenarioTarget> targets;
  std::vector<CArmPreset> carm_presets;
  ScenarioTask task;
  ScenarioScoring scoring;
  std::filesystem::path folder;  ///< where it was read from (absolute)
};

/// One problem found in a scenario: the file, the JSON Pointer into it (e.g.
/// "/instruments/0/id"), the value found (as JSON text; empty when missing), and what is wrong and
/// what is accepted.
struct ScenarioIssue {
  std::string file;
  std::string pointer;
  std::string value;
  std::string message;
};

}  // namespace vasculab
