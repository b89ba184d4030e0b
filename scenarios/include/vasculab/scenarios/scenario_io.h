#pragma once
// Reading, checking and writing scenario folders (scenario.h; the format: scenarios/FORMAT.md and
// scenarios/scenario.schema.json), building or loading the patient's bundle through the
// modeller's cache, and packing a folder into a shareable ustar archive with no patient data.
// Positions LPS mm, directions unit vectors in LPS, times s, forces N, volumes ml.
#include <Eigen/Dense>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "vasculab/scenarios/scenario.h"

namespace vasculab {

class Progress;
class VesselModel;
struct Centreline;

/// The scoring criteria a scenario's `scoring.weights` may name, in the order FORMAT.md lists
/// them: targets_reached, time_limit, fluoro_budget, contrast_budget, unsafe_contacts,
/// perforation_risk, max_wall_force.
const std::vector<std::string>& scoring_criteria();

/// Where the shipped files are and how the checks run.
struct ValidateOptions {
  /// The instrument catalogue folder (ID.json files). Empty: default_catalogue_dir().
  std::filesystem::path catalogue_dir;
  /// The shipped recipes folder (NAME.json files). Empty: default_recipes_dir().
  std::filesystem::path recipes_dir;
  /// The build cache for a recipe's bundle. Empty: the modeller's default ($VASCULAB_CACHE, else
  /// $XDG_CACHE_HOME/vasculab, else ~/.cache/vasculab).
  std::filesystem::path cache_dir;
  /// The `vasculab` program the recipe's steps run. Empty: this process's own executable.
  std::filesystem::path executable;
  /// Geometric checks (targets and access inside the lumen, the access direction leading in,
  /// target branches): with a recipe they build its bundle through the cache; false skips them
  /// for a recipe (a scenario's own bundle is still loaded and checked: that is no build).
  bool build = true;
  /// When set, the geometric checks use this vessel instead of the scenario's bundle (nothing is
  /// built or loaded): for analytic test scenes and for a session that has the model already.
  const VesselModel* vessel = nullptr;
  Progress* progress = nullptr;  ///< build progress (null: none)
};

/// The folder holding the shipped `instruments/` and `recipes/`: the first of
/// <executable's folder>/../share/vasculab/scenarios (an installed program), the first
/// `scenarios/` with an `instruments/` folder found walking up from the executable's folder (a
/// build tree inside the checkout), and the source tree this program was built from. Empty when
/// none exists.
std::filesystem::path default_scenarios_dir();
/// default_scenarios_dir()/instruments ("" when there is none).
std::filesystem::path default_catalogue_dir();
/// default_scenarios_dir()/recipes ("" when there is none).
std::filesystem::path default_recipes_dir();

/// Checks the scenario folder `dir` and returns EVERY problem found (empty: valid), each with its
/// file, JSON Pointer, the value found and what is accepted: the JSON structure (unknown keys with
/// the closest valid one, types, required keys, numbers out of range), paths (absolute, leaving
/// the folder through `..` or a symlink, missing), the recipe (a file in the folder or a shipped
/// name, and the recipe's own problems) or bundle, exactly one of them, instruments against the
/// catalogue, unique roles and target names, `inside` chains, goals, C-arm presets and scoring;
/// then the geometric checks of check_scenario_geometry unless options say otherwise. `notes`
/// (when not null) receives one sentence per check skipped or bundle built. Never throws for a
/// bad scenario; RuntimeError only for a failing I/O or build machinery.
std::vector<ScenarioIssue> validate_scenario(const std::filesystem::path& dir, const ValidateOptions& options = {},
                                             std::vector<std::string>* notes = nullptr);

/// Reads and checks `dir`/scenario.json with every check of validate_scenario except the
/// geometric ones (nothing is built or loaded), resolving the recipe, bundle and image paths
/// (ScenarioPatient's resolved fields) and normalising the directions. Throws InputError(file,
/// "<pointer>: <what>; value <value>") for the first problem found.
Scenario load_scenario(const std::filesystem::path& dir, const ValidateOptions& options = {});

/// The geometric checks alone, against `vessel` (its sdf_mm, and its centreline's branch names
/// when it has one): each target point inside the lumen (signed distance < 0), the access point
/// inside, and the access direction staying inside over the first kAccessProbeMm mm. `file`
/// names scenario.json in the issues.
std::vector<ScenarioIssue> check_scenario_geometry(const Scenario& scenario, const VesselModel& vessel,
                                                   const std::string& file);
/// How far along the access direction (mm) the lumen must go on for the direction to count as
/// leading in (a vessel's radius is a few mm: a direction across it leaves within that).
constexpr double kAccessProbeMm = 5.0;

/// The bundle folder of `scenario` (as load_scenario returns it): its own bundle, or its recipe
/// (with the scenario's image in place of the recipe's) built into
/// `cache_dir`/scenario-bundles/<recipe name>-<first 16 hex digits of the SHA-256 of the recipe
/// and image>/ through the modeller's step cache in `cache_dir` (empty: the default cache). A
/// second call with nothing changed runs no step (well under a second plus the bundle's copy).
/// `executable`: the vasculab program the steps run (empty: this process). Throws InputError for
/// a recipe that does not parse, RuntimeError for a failing step.
std::filesystem::path scenario_bundle(const Scenario& scenario, const std::filesystem::path& cache_dir = {},
                                      Progress* progress = nullptr, const std::filesystem::path& executable = {});

/// The scenario as scenario.json text (format "vasculab-scenario", version 1; numbers
/// round-trip exactly; unset optional fields are written with their values).
std::string scenario_json(const Scenario& scenario);
/// Writes scenario_json(scenario) to `dir`/scenario.json atomically (`dir` must exist).
void write_scenario(const Scenario& scenario, const std::filesystem::path& dir);

/// "FILE POINTER: MESSAGE (value VALUE)", the value left out when empty: one line of a report.
std::string format_issue(const ScenarioIssue& issue);

/// The unit direction in which the centreline runs inwards from `p_mm` (LPS mm): from the node
/// nearest `p_mm` along its branch, away from the nearer free end (a node of degree one), to the
/// point up to 10 mm further on (the branch's other end when shorter). InputError("centreline")
/// when the centreline has no branch of two distinct nodes.
Eigen::Vector3d centreline_inward_direction(const Centreline& centreline, const Eigen::Vector3d& p_mm);

// ---- packing ------------------------------------------------------------------------------

/// The patient-identifying DICOM data found in one file, as the names of what was found (never
/// the values): "DICOM file" for the "DICM" magic at byte 128, else each of PatientName,
/// PatientID, PatientBirthDate, AccessionNumber and InstitutionName whose name or tag number
/// ("(0010,0010)", "0010|0010", "0010,0010"; any (0010,xxxx), (0008,0050) and (0008,0080)) occurs
/// in its bytes; a gzip file's content is searched too. Empty when none. InputError(path) when the
/// file cannot be read.
std::vector<std::string> patient_data_in_file(const std::filesystem::path& path);

struct PackReport {
  std::vector<std::string> files;  ///< archive member names, in the archive's order
  uint64_t bytes = 0;              ///< the archive's size
};

/// Packs the scenario folder `dir` into the ustar archive `tar_path` (written atomically): every
/// regular file under it, sorted by path, as "<folder name>/<relative path>" (mode 0644, or 0755
/// when executable by its owner; owner 0:0; the file's mtime), then the two zero blocks. Refuses
/// with InputError(file, ...) a file holding patient data (patient_data_in_file), a symlink or
/// special file, and a name that ustar cannot hold (over 255 bytes, or no split into a 155-byte
/// prefix and a 100-byte name); InputError(dir) when `dir` has no scenario.json. Nothing is
/// written when it refuses.
PackReport pack_scenario(const std::filesystem::path& dir, const std::filesystem::path& tar_path);

}  // namespace vasculab
