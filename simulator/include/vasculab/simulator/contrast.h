#pragma once
// Contrast transport along a centreline graph (issue 10): the branches oriented downstream from
// an inflow root, the total flow split at every junction by a power of the child radii (Murray's
// law), and a 1-D finite-volume upwind transport of the contrast volume fraction along each
// branch's arc length, with flow-weighted mixing at junctions, washout at the outlets and a
// catheter injection that adds its own flow. A const ContrastModel (cells, flows, topology) built
// once and a mutable ContrastState (cell concentrations, counters, scratch) as everywhere in the
// simulator; step_contrast() never throws and allocates nothing. Units: mm, s, ml (= 1000 mm^3);
// positions LPS mm. The law and its sources are written down in CONTRAST.md.
#include <cstdint>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "vasculab/modeller/mesh.h"

namespace vasculab {

/// How to build a ContrastModel.
struct ContrastOptions {
  /// Blood flow entering at the root, ml/s. 75 ml/s (4.5 l/min) is a resting infrarenal-to-
  /// suprarenal abdominal aortic flow (a resting cardiac output of ~5-6 l/min less the arch
  /// branches; see CONTRAST.md for the sources).
  double total_flow_ml_per_s = 75.0;
  /// A junction's outflow is split among its child branches in proportion to radius^exponent:
  /// 3 is Murray's law (Murray 1926, "The physiological principle of minimum work", PNAS 12:207).
  double murray_exponent = 3.0;
  /// Target cell length along a branch, mm (> 0); a branch of length L gets max(1, round(L / cell_mm))
  /// equal cells.
  double cell_mm = 1.0;
  /// Added axial dispersion inside branches, mm^2/s (>= 0). The upwind scheme adds its own
  /// numerical dispersion of v dx (1 - CFL) / 2, so 0 already smears a front over a few cells.
  double dispersion_mm2_per_s = 0.0;
  /// Renderer segments: each branch is cut into max(1, round(L / segment_mm)) runs of whole cells
  /// (0: one segment per branch). segment_concentrations() gives one value per segment.
  double segment_mm = 20.0;
  /// Substeps are taken so that every cell's Courant number (outflow dt / volume plus the
  /// dispersion term) stays at or below this (0 < max_courant <= 1).
  double max_courant = 0.9;
  /// Upper bound on substeps per step_contrast() call (>= 1); a call needing more takes this many
  /// and counts ContrastState::substep_limit_hits.
  int max_substeps = 10000;
  /// Inflow root: the end node (degree 1) nearest this point (LPS mm); unset: the end node with the
  /// largest radius.
  std::optional<Vec3> root_mm;
  /// Per-branch weights on the split, by centreline branch name (> 0; 1 when absent): a branch's
  /// share of its junction's outflow is w r^n / sum(w r^n). For beds Murray's law misjudges, e.g.
  /// the kidneys' low resistance (see CONTRAST.md).
  std::map<std::string, double> flow_weights;
};

/// One branch, oriented downstream (from the root's side to the outlet's).
struct ContrastBranch {
  std::string name;                 ///< the name of the centreline branch it runs along
  std::vector<int32_t> nodes;       ///< centreline node indices, upstream to downstream
  int32_t from_junction = -1;       ///< ContrastModel::junctions index at the upstream end
  int32_t to_junction = -1;         ///< and at the downstream end
  double length_mm = 0.0;
  double radius_mm = 0.0;           ///< the radius its flow share is computed from (mean of its non-junction nodes)
  double flow_weight = 1.0;         ///< from ContrastOptions::flow_weights
  double flow_ml_per_s = 0.0;       ///< blood flow without an injection
  double split_fraction = 0.0;      ///< its share of its upstream junction's outflow
  int32_t first_cell = 0, cell_count = 0;
  double cell_length_mm = 0.0;
};

/// A node where branches meet (or the root, or an outlet). Flows mix here without volume.
struct ContrastJunction {
  int32_t node = -1;                ///< centreline node index
  std::vector<int32_t> in, out;     ///< branches arriving and leaving
};

/// A run of whole cells of one branch, with its lumen polyline: what a renderer makes one
/// path-length image of and weights by the segment's concentration.
struct ContrastSegment {
  int32_t branch = 0, first_cell = 0, cell_count = 0;
  double start_mm = 0.0, end_mm = 0.0;  ///< arc length along the branch
  std::vector<Vec3> points_mm;          ///< the centreline from start_mm to end_mm, LPS mm
  std::vector<double> radii_mm;         ///< lumen radius at each point, mm
};

struct ContrastModel {
  ContrastOptions options;
  int32_t root_node = -1;                 ///< centreline node where the flow enters
  int32_t root_junction = -1;
  std::vector<ContrastBranch> branches;   ///< every branch after the branches feeding it
  std::vector<ContrastJunction> junctions;
  std::vector<ContrastSegment> segments;
  // cells, all branches end to end (branch b's are first_cell .. first_cell + cell_count - 1)
  std::vector<int32_t> cell_branch;
  std::vector<double> cell_volume_mm3;    ///< pi r^2 dx
  std::vector<double> cell_area_mm2;      ///< pi r^2 at the cell centre
  std::vector<Vec3> cell_start_mm, cell_end_mm;  ///< the cell's ends on the centreline, LPS mm
  std::vector<int32_t> node_cell;         ///< per centreline node: the cell holding it (-1: none)
  std::vector<double> branch_min_volume_mm3;  ///< per branch: its smallest cell volume (sets the substeps)
};

/// Builds the model of `centreline` (nodes in LPS mm with radii mm > 0; its edges define the
/// graph, its branches only lend their names). Branches run between junctions and ends, oriented by
/// increasing path distance from the root; parts not connected to the root carry no flow.
/// Throws InputError naming the option ("--total-flow", "--murray-exponent", "--cell-mm",
/// "--dispersion", "--segment-mm", "--max-courant", "--max-substeps", "--flow-weight": also for a
/// name no branch has) for a value out of range, and
/// InputError("centreline") for one without edges or with a node radius that is not finite and > 0.
ContrastModel make_contrast_model(const Centreline& centreline, const ContrastOptions& options = {});

/// What drives one step: the syringe or pump. A bolus starts when `injecting` turns true and is
/// delivered at rate_ml_per_s until volume_ml has gone in or `injecting` turns false. The tip is
/// mapped every step to the nearest cell (its distance is in ContrastState::tip_offset_mm).
struct ContrastInputs {
  bool injecting = false;
  Vec3 tip_mm = Vec3::Zero();        ///< catheter tip, LPS mm
  double rate_ml_per_s = 0.0;        ///< > 0
  double volume_ml = 0.0;            ///< bolus volume, > 0
};

struct ContrastState {
  std::vector<double> c;             ///< per cell: volume fraction of contrast medium, 0..1
  double time_s = 0.0;
  double injected_ml = 0.0;          ///< contrast medium injected so far (all boluses)
  double washed_out_ml = 0.0;        ///< contrast medium that has left through the outlets
  double bolus_delivered_ml = 0.0;   ///< of the current (or last) bolus
  bool was_injecting = false;
  int32_t injection_cell = -1;       ///< the cell the tip maps to (-1: none yet)
  double tip_offset_mm = 0.0;        ///< distance from the tip to that cell's centreline piece
  int32_t last_substeps = 0;
  int64_t substep_limit_hits = 0;
  int64_t faults = 0;                ///< refused inputs (non-finite or non-positive dt, rate, volume, tip)
  // scratch, sized by make_contrast_state
  std::vector<double> junction_c;    ///< per junction: mixed concentration of its inflow
  std::vector<double> share;         ///< per branch: fraction of the injection flow through it
  int32_t share_branch = -1;         ///< the branch `share` was computed for
  Vec3 mapped_tip_mm = Vec3::Constant(std::numeric_limits<double>::quiet_NaN());  ///< tip of injection_cell
};

/// A state of `model` with no contrast anywhere, all buffers allocated.
ContrastState make_contrast_state(const ContrastModel& model);

/// Advances the transport by dt_s seconds (>= 0) in substeps that keep every Courant number at or
/// below options.max_courant; injects per `inputs`. Never throws and never allocates: refused
/// inputs count ContrastState::faults (a bad dt: nothing happens; a bad injection: none).
void step_contrast(const ContrastModel& model, const ContrastInputs& inputs, ContrastState& state, double dt_s);

/// The cell nearest `p_mm` (LPS) by distance to its centreline piece, and that distance (mm) in
/// `distance_mm` when not null. -1 for a model without cells. O(cells), no allocation.
int32_t nearest_cell(const ContrastModel& model, const Vec3& p_mm, double* distance_mm = nullptr);

/// Blood flow through cell `cell` without an injection, ml/s, and its mean velocity
/// Q / (pi r^2), mm/s.
double cell_flow_ml_per_s(const ContrastModel& model, int32_t cell);
double cell_velocity_mm_per_s(const ContrastModel& model, int32_t cell);

/// Writes one concentration per segment (model.segments.size() values, volume fraction 0..1,
/// the volume-weighted mean of its cells) into `out`. No allocation.
void segment_concentrations(const ContrastModel& model, const ContrastState& state, double* out);

/// Writes one concentration per centreline node (volume fraction 0..1: the cell holding the node;
/// a junction node takes its upstream branch's last cell; 0 for nodes in no branch) into `out`,
/// which must hold as many values as the centreline has nodes. No allocation.
void node_concentrations(const ContrastModel& model, const ContrastState& state, double* out);

/// Contrast medium now inside the branches, ml (sum of c times cell volume).
double contrast_in_branches_ml(const ContrastModel& model, const ContrastState& state);

/// An iodinated contrast agent, for the renderer's weight per unit path length and concentration.
struct ContrastAgent {
  /// Iodine content of the undiluted medium, mg I/ml (iohexol / iopamidol are sold at 300-370).
  double iodine_mg_per_ml = 350.0;
  /// Mass attenuation coefficient of iodine at the beam's effective energy, cm^2/g. About 12.3 at
  /// 50 keV, 22 at 40 keV (NIST XCOM); a 70-80 kVp, copper-filtered fluoroscopy beam has an
  /// effective energy near 45-50 keV.
  double iodine_mass_attenuation_cm2_per_g = 12.3;
};

/// Linear attenuation of the undiluted agent in excess of the blood it replaces, 1/mm
/// (iodine density g/cm^3 times mass attenuation cm^2/g, over 10): the weight of a segment's
/// path-length image (mm) is this times the segment's concentration. 0.43/mm with the defaults.
double contrast_mu_per_mm(const ContrastAgent& agent);

}  // namespace vasculab
