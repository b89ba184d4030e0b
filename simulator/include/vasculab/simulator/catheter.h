#pragma once
// Guidewires and catheters pushed and twisted through a rigid lumen at haptic rate: the const
// model (instruments, sheath, contact and solver settings), the mutable state, and `step`
// (simulator/PHYSICS.md gives the design and its reasons).
//
// Frames and units: positions in mm in the LPS patient frame, forces in N, torques in N mm, time
// in s, angles in rad. Each instrument is a discrete elastic rod (rod_energy.h) whose nodes are
// ordered from the distal tip (node 0) to the sheath; two fixed nodes close it: the sheath node
// at the access point and a "ghost" node 1 mm behind it, which clamp the direction, and the
// ghost edge's material angle, which carries the roll. Only the inserted length is simulated:
// nodes are material points at fixed arc lengths from the tip, and they enter (or leave) at the
// sheath as the insertion depth grows (or shrinks); the edge into the sheath has a rest length
// that follows the depth. Signs: depth grows as the instrument goes in; roll is positive
// clockwise seen from the operator looking along the instrument (a right-handed turn about the
// insertion direction); the proximal axial force is positive when it resists insertion, the
// proximal torque positive when it resists positive roll.
#include <Eigen/Dense>
#include <cstdint>
#include <string>
#include <vector>

#include "vasculab/simulator/banded.h"
#include "vasculab/simulator/instrument.h"
#include "vasculab/simulator/rod_energy.h"

namespace vasculab {

class VesselModel;
struct WallContactModel;
struct WallContactState;

/// The access sheath: where and in which direction every instrument enters.
struct Sheath {
  Eigen::Vector3d point_mm = Eigen::Vector3d::Zero();        ///< LPS, mm: the sheath's tip, inside the lumen
  Eigen::Vector3d direction = Eigen::Vector3d(0, 0, 1);       ///< unit insertion direction (normalised on use)
  Eigen::Vector3d bend_towards = Eigen::Vector3d(1, 0, 0);    ///< at roll 0 a shaped tip bends towards this side
};

/// How one instrument is cut into elements.
struct RodDiscretisation {
  double tip_element_mm = 1.0;       ///< element length over the distal `fine_length_mm`, (0, 5]
  double fine_length_mm = 100.0;     ///< length from the tip cut at tip_element_mm, >= 0
  double proximal_element_mm = 2.0;  ///< element length beyond, >= tip_element_mm, <= 10
  int max_nodes = 0;                 ///< node pool (simulated nodes + 2); 0: enough for the whole length
};

/// Wall contact and friction (SDF penalty with stick anchors; PHYSICS.md "Contact").
struct ContactOptions {
  double wall_stiffness_N_per_mm = 200.0;      ///< normal penalty per contact point, > 0
  double friction_stiffness_N_per_mm = 200.0;  ///< tangential stick spring per contact point, > 0
  double margin_mm = 0.5;                      ///< points this close to the wall are tracked, >= 0
  double event_force_N = 0.5;                  ///< a contact above this normal force is a wall-force event, > 0
  /// Coulomb coefficients against the vessel wall per coating (index Coating): static and kinetic,
  /// static >= kinetic >= 0. Estimates, not measurements (PHYSICS.md "Friction coefficients").
  double mu_static[4] = {0.25, 0.05, 0.12, 0.15};
  double mu_kinetic[4] = {0.18, 0.03, 0.08, 0.10};
  bool enabled = true;  ///< false: no wall at all (instruments in free space)
  /// near the wall, take each contact's gap from the vessel's surface mesh (its exact distance,
  /// VesselModel::closest_on_surface) where the vessel has one, the normal from the signed-distance
  /// image's smoothed gradient; false, or a vessel without a surface: both from the image
  /// (PHYSICS.md "Contact")
  bool exact_surface = true;
  /// when a point tracked on the wall is queried again at a step's start, its gap moves from
  /// what its last tangent plane gives there towards the new query's by at most this (mm) plus a
  /// tenth of the difference, >= 0 (0: the new query as it is). The wall's geometric noise (the
  /// signed-distance image's trilinear kinks, the surface mesh's facets) jumps a sliding point's
  /// gap by 5-40 um from one query to the next, each um about 0.2 N at the default stiffness:
  /// taken at once, it started steps several newtons out of balance (PHYSICS.md "Contact")
  double relinearise_mm = 0.001;
  /// when a full Newton step fails its line search's first test and would carry points tracked
  /// within this distance off the wall (mm, >= 0; 0: off) into it, it is solved again with each
  /// such point's contact as the quadratic penalty from the wall's plane (a semi-smooth Newton
  /// step, by rank-one updates, up to 8 points); points that model leaves off the wall are
  /// dropped. The step's matrix knew nothing of them, so the line search cut the whole step
  /// (PHYSICS.md "In a session")
  double anticipate_mm = 0.1;
  /// coaxial instruments: the spring holding each held point of the inner one (its nodes, and
  /// the midpoints of its edges on the outer's two distal edges) on the outer's axis (across the
  /// axis; its force is the normal force for their friction), > 0
  double coaxial_stiffness_N_per_mm = 400.0;
  /// Coulomb coefficients between an inner instrument and the lumen of the outer one, static >=
  /// kinetic >= 0 (estimates for a wire in a catheter's polymer lumen, PHYSICS.md "Friction coefficients")
  double coaxial_mu_static = 0.10;
  double coaxial_mu_kinetic = 0.07;
};

enum class Integrator {
  kBackwardEuler,  ///< L-stable, dissipative: sessions
  kBdf2,           ///< second-order backward differences: L-stable, damps only unresolved (stiff) modes
};

struct SolverOptions {
  double dt_s = 1e-3;                     ///< fixed step, (0, 0.05]
  Integrator integrator = Integrator::kBackwardEuler;
  int max_newton_iterations = 4;          ///< per step, >= 1
  /// a step whose residual is still above rescue_force_N after max_newton_iterations may take up
  /// to this many more (0 to 20): those steps left their contact forces out of balance by as much,
  /// and the session reported that as wall force (PHYSICS.md "In a session")
  int rescue_iterations = 2;
  double rescue_force_N = 0.5;            ///< > 0
  double force_tolerance_N = 1e-4;        ///< stop when every free generalised force (N, N mm) is below this (0.1 mN: under what a haptic device resolves)
  bool damping = true;                    ///< false: no fluid drag and no internal damping (undamped free motion)
  /// true: no inertia and no drag, each step is the equilibrium under this step's inputs
  /// (verification scenes run to rest this way; friction keeps its stick anchors)
  bool quasi_static = false;
  /// the rod's exact Hessian (indefinite away from rest: shifted until it factorises) instead of
  /// its positive semi-definite Gauss-Newton part (rod_hessian.h)
  bool exact_hessian = true;
  /// after a full Newton step, take the next one with the same factorised matrix (a chord step):
  /// cheaper per iteration, but off by default: in wall contact it left the stiff axial mode
  /// unconverged (the wire soak's residual p99 147 N against 0.64 N with full steps)
  bool reuse_factorisation = false;
  /// later Newton iterations of a step reuse the elastic Hessian of its first iterate (the costly
  /// part: inertia, damping, contact and links stay exact) while the iteration before was a full
  /// step; a fresh one whenever the last step did not cut the residual a hundredfold
  bool reuse_elastic_hessian = true;
  /// a Newton step that the clearance of the points away from the wall would cut to under half
  /// is solved again with a diagonal shift (the largest free force over this length, N/mm; then
  /// four times that, up to three tries), so a soft mode cannot take the whole step (mm, >= 0;
  /// 0: off; PHYSICS.md "In a session")
  double trust_step_mm = 0.1;
  /// coaxial instruments are solved together, as one banded system whose band follows from how
  /// their nodes interleave; when that band would exceed `coaxial_max_bandwidth` (very unequal
  /// element lengths) the step falls back to this many block Gauss-Seidel sweeps (each a Newton
  /// solve of one instrument with the other held), counted in StepStats::coaxial_fallback_steps
  int coaxial_sweeps = 3;
  int coaxial_max_bandwidth = 48;  ///< 12 to 200
  double max_insertion_speed_mm_per_s = 1000.0;  ///< inputs asking for more are rate-limited (flagged)
  double max_roll_speed_rad_per_s = 60.0;
};

/// One instrument of the scene, with everything `step` reads and never changes.
struct RodModel {
  InstrumentSpec spec;
  RodDiscretisation discretisation;
  Sheath sheath;
  std::vector<double> grid_s_mm;  ///< material arc length of each possible node from the tip, increasing
  double ghost_length_mm = 0.1;   ///< rest length of the sheath-to-ghost edge (a tenth of the tip element)
  double ea_N = 0;                ///< axial stiffness used (inextensible: 1e5 N)
  /// Kelvin-Voigt retardation time applied (s): the sections' internal_damping_s averaged over the
  /// instrument's length (the catalogue's instruments have one value each), as stiffness-
  /// proportional damping of the whole rod (PHYSICS.md "Damping")
  double damping_s = 0;
  int capacity_nodes = 0;         ///< node pool, including the sheath and ghost nodes
  int inside = -1;                ///< the instrument this one runs inside (a wire in a catheter), or -1: set by run_inside
};

/// The const model of a scene: its instruments, contact and solver settings.
struct InstrumentModel {
  std::vector<RodModel> rods;
  ContactOptions contact;
  SolverOptions solver;
};

/// Builds one instrument's model: the element grid from `disc` (InputError("discretisation", ...)
/// naming the bad field), the sheath (InputError("sheath", ...) for a zero direction or a
/// bend_towards parallel to it) and the pool size.
RodModel make_rod_model(const InstrumentSpec& spec, const Sheath& sheath, const RodDiscretisation& disc = {});

/// Makes instrument `inner` run inside instrument `outer` (a guidewire inside a catheter): it takes
/// the outer's sheath, and the part of it within the outer's inserted length is held on the
/// outer's axis (by ContactOptions::coaxial_stiffness_N_per_mm across the axis; the lumen's play,
/// a few hundredths of a mm, is neglected) with friction along it between the two, each keeping
/// its own nodes; the pair is solved as one system. One level only: the outer must not itself run inside another, and an
/// instrument holds at most one inner (a microcatheter in a catheter takes no wire here).
/// InputError("coaxial", ...) for an index out of range, an instrument inside itself, a chain,
/// an outer without a lumen or an inner that does not fit its lumen.
void run_inside(InstrumentModel& model, int inner, int outer);

/// Checks contact and solver options; InputError("contact" / "solver", "<field>: ...") otherwise.
void validate_options(const ContactOptions& contact, const SolverOptions& solver);

/// What drives one instrument at the proximal end this step.
struct InstrumentInput {
  enum class Mode { kPosition, kVelocity };
  Mode depth_mode = Mode::kPosition;
  double depth_mm = 0;               ///< position target (mm inserted past the sheath)
  double depth_speed_mm_per_s = 0;   ///< velocity target
  Mode roll_mode = Mode::kPosition;
  double roll_rad = 0;               ///< position target
  double roll_speed_rad_per_s = 0;   ///< velocity target
  Eigen::Vector3d tip_force_N = Eigen::Vector3d::Zero();  ///< dead load on the tip node (verification scenes)
  double tip_torque_Nmm = 0;         ///< dead torque about the tip edge, right-handed towards the tip
};

struct Inputs {
  std::vector<InstrumentInput> instruments;  ///< one per rod of the model
};

/// A contact of one step (output).
struct RodContact {
  int rod = 0;
  int with = -1;                    ///< -1: the vessel wall; else the instrument whose lumen holds this point
  double s_mm = 0;                  ///< material arc length from the tip
  Eigen::Vector3d point_mm;         ///< on the rod's axis
  Eigen::Vector3d normal;           ///< unit, from the wall into the lumen
  double normal_force_N = 0;        ///< wall on rod, >= 0
  Eigen::Vector3d friction_force_N; ///< wall on rod, tangential
  bool sliding = false;
};

/// One contact point's persistent friction state (a stick anchor).
struct ContactSlot {
  bool active = false, sliding = false;
  Eigen::Vector3d anchor_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  ///< wall normal at the step's start
  double normal_force_N = 0;                         ///< from the previous step (friction is lagged)
  // a free point: its distance to the wall (less the margin) when last queried, and where it was
  // then; a Newton step never moves it further than that without querying it again
  double clearance_mm = 0;
  Eigen::Vector3d queried_at_mm = Eigen::Vector3d::Zero();
  /// an active point: the wall as its tangent plane where the point was queried, for the whole
  /// step (smooth in the Newton loop): gap(x) = gap_mm - normal . (x - queried_at_mm) penetrates when > 0
  double gap_mm = 0;
  Eigen::Vector3d friction_force_N = Eigen::Vector3d::Zero();  ///< wall on rod in the last step
  /// the surface mesh's triangle nearest the point at its last query: where the next one starts
  /// looking (a hint: the answer does not depend on it, so states need not carry it)
  int surface_triangle = -1;
  /// on a deformable wall (the step overload with a WallContactModel): the wall's lumen triangle
  /// under the point at its query (-1: the rigid vessel's wall), the barycentric point on it, and
  /// the normal force the wall had already been given there (the last step's), N. Set by every
  /// query of an active point, so states need not carry them.
  int wall_triangle = -1;
  Eigen::Vector3d wall_bary = Eigen::Vector3d::Zero();
  double wall_force_ref_N = 0;
  /// the wall's displacement at the point at that query (mm), so the next query moves the stick
  /// anchor with the wall's material
  Eigen::Vector3d wall_u_mm = Eigen::Vector3d::Zero();
};

/// One contact point's coupling to the outer instrument it runs inside (coaxial), parallel to the
/// contact slots. The point is held on the outer's axis by a spring across it; friction acts along
/// the axis through a stick anchor fixed in the outer's material.
struct CoaxialLink {
  bool inside = false;            ///< this step the point lies within the outer's inserted length
  int edge = 0;                   ///< where the point projects on the outer's axis (this sweep): edge
  double t = 0;                   ///<   and fraction along it
  Eigen::Vector3d axis = Eigen::Vector3d::Zero();  ///< the outer's unit tangent there, towards its proximal end
  bool anchored = false;          ///< a stick anchor is set
  double anchor_s_mm = 0;         ///< the anchor: material arc length on the outer (from its tip)
  int anchor_edge = 0;            ///< the anchor's edge and fraction on the outer (this step)
  double anchor_t = 0;
  bool sliding = false;
  double normal_force_N = 0;      ///< outer on this point, across the axis, from the previous step (friction is lagged)
  double friction_force_N = 0;    ///< outer on this point along `axis`, last step
};

/// The mutable state of one instrument. Buffers are sized once by init_state to the rod's pool.
struct RodState {
  int n = 0;                     ///< active nodes, including the sheath and ghost nodes (>= 3)
  double depth_mm = 0, roll_rad = 0;
  Eigen::VectorXd q, q_prev, v;     ///< rod state (layout of rod_energy.h), the previous one, rates; active head 4n - 1
  Eigen::VectorXd q_old, v_old;     ///< the state and rate one step before q_prev (BDF2's history)
  bool has_history = false;         ///< q_old, v_old hold a step (else BDF2 takes a backward Euler step)
  RodFrames frames;
  RodRest rest;
  std::vector<double> node_s_mm;    ///< material arc length of each active node from the tip
  std::vector<double> node_mass;    ///< lumped mass per node, N s^2 / mm (tonnes)
  std::vector<double> angle_inertia;///< rotational inertia per edge about its axis, N mm s^2
  std::vector<double> node_drag;    ///< fluid drag per node, N s / mm
  std::vector<ContactSlot> slots;   ///< 2 per node: the node (2 i) and the midpoint of edge i (2 i + 1)
  std::vector<CoaxialLink> links;   ///< parallel to slots: the coupling to the outer instrument (RodModel::inside)
  // outputs of the last step
  double axial_force_N = 0, torque_Nmm = 0;
  Eigen::Vector3d tip_mm = Eigen::Vector3d::Zero(), tip_direction = Eigen::Vector3d::Zero();
  // work space (not part of the physical state)
  BandedLdlt hessian{1, 0};         ///< the assembled Hessian
  BandedLdlt factor{1, 0};          ///< its factorised copy (with the Levenberg-Marquardt shift)
  /// the elastic energy's Hessian at the step's first Newton iterate: later iterations of the step
  /// reuse it while they converge fast (inertia, damping, contact and links recomputed exactly)
  BandedLdlt elastic_hessian{1, 0};
  double lm_shift = 0;              ///< the last shift that factorised, relative to the largest diagonal entry
  Eigen::VectorXd grad, dq, q_trial, q_hat;
  Eigen::VectorXd grad_prev;        ///< the elastic energy's gradient at q_damp_ref (internal damping)
  Eigen::VectorXd q_damp_ref;       ///< the step's starting iterate (internal damping's reference)
  double energy_prev = 0;           ///< the elastic energy at q_damp_ref
  // a coaxial pair is solved as one banded system (in the outer's state): both rods' free
  // unknowns, node blocks ordered by distance from the sheath; pair_block: this rod's blocks there
  BandedLdlt pair_hessian{1, 0};
  Eigen::VectorXd pair_grad;
  /// contact anticipation's work space: solves of the factorised system, one column per point
  Eigen::MatrixXd low_rank;
  std::vector<int> pair_block;
  std::vector<int> pair_map;        ///< each free unknown's index in the pair system
  bool step_failed = false;         ///< this step's solve failed (rolled back at its end)
  double step_residual_N = 0;       ///< this step's last solve ended with this free force
};

/// Counters a session reads; `step` never throws, it counts.
struct StepStats {
  int newton_iterations = 0;       ///< last step, summed over rods
  double residual_N = 0;           ///< last step: largest free generalised force left
  int64_t unconverged_steps = 0;   ///< steps whose Newton loop ended above the tolerance
  int64_t solver_failures = 0;     ///< steps that failed (degenerate rod) and were rolled back
  int64_t rate_limited_steps = 0;  ///< steps where an input asked for more than the speed limits
  int64_t pool_full_steps = 0;     ///< steps where insertion stopped at the node pool's end
  int64_t coaxial_fallback_steps = 0;  ///< steps a coaxial pair was solved by Gauss-Seidel sweeps, not together
  int contacts = 0;                ///< last step
  int coaxial_contacts = 0;        ///< last step: points of inner instruments pressing on an outer one's lumen (above force_tolerance_N)
  int wall_events = 0;             ///< last step: wall contacts above ContactOptions::event_force_N
  double max_wall_force_N = 0;     ///< last step
};

/// A state is a plain value: copying it saves it exactly and copy-assigning it back restores it
/// (assign into a state made by init_state: that keeps its buffers' reserved capacity, which a
/// copy-constructed state lacks, so step keeps allocating nothing). sim_state_io.h gives bytes.
struct SimState {
  double time_s = 0;
  int64_t steps = 0;
  std::vector<RodState> rods;
  std::vector<RodContact> contacts;  ///< the last step's (wall, then coaxial), capacity preallocated; `contact_count` valid
  int contact_count = 0;
  StepStats stats;
};

enum class InitialShape { kRest, kStraight };

/// A state for `model` with each rod inserted `depth_mm[r]` (> 0, at most the instrument's length
/// less 1 mm) and rolled `roll_rad[r]`, lying from the sheath in its rest shape (or straight along
/// the insertion direction). Allocates every buffer step needs. InputError("initial depth", ...)
/// for a depth out of range or beyond the pool.
SimState init_state(const InstrumentModel& model, const std::vector<double>& depth_mm,
                    const std::vector<double>& roll_rad = {}, InitialShape shape = InitialShape::kRest);

/// Lays rod r's inserted length along `path_mm` (LPS mm, a polyline starting at the sheath point,
/// at least as long as the depth), untwisted and at rest: for scenes that start with an
/// instrument already in place. InputError("path", ...) otherwise.
void place_rod_along(const InstrumentModel& model, SimState& state, int r, const std::vector<Eigen::Vector3d>& path_mm);

/// Advances `state` by model.solver.dt_s under `inputs` (one entry per rod): moves the proximal
/// ends, inserts or removes nodes at the sheath, solves the implicit step with wall contact and
/// friction (when vessel.has_lumen() and contact is enabled), and fills the outputs. Allocates
/// nothing and never throws: a failed solve rolls the step back and is counted in stats.
void step(const InstrumentModel& model, const VesselModel& vessel, const Inputs& inputs, SimState& state);

/// As above, with a deformable vessel wall (wall_contact.h, WALL.md "Coupling to the
/// instruments"): contact points that lie on the wall's lumen touch the wall as it has deformed
/// (interpolated in time between its last two states), through the contact spring in series with
/// the wall's compliance there; their forces (normal and friction) go to the wall as impulses,
/// and every K-th call steps the wall (K = its instrument_steps_per_wall_step). Points elsewhere
/// touch `vessel` as in the rigid step. The wall's model.dt_s should be K times
/// model.solver.dt_s (check_wall_contact). Allocates nothing and never throws.
void step(const InstrumentModel& model, const VesselModel& vessel, const Inputs& inputs, SimState& state,
          const WallContactModel& wall, WallContactState& wall_state);

/// InputError("wall.dt_s", ...) unless the wall steps once every K instrument steps (its dt_s
/// equals K times model.solver.dt_s, to 1e-9 relative).
void check_wall_contact(const InstrumentModel& model, const WallContactModel& wall);

/// Positions of rod r's active nodes from the tip to the sheath (without the ghost), mm.
std::vector<Eigen::Vector3d> rod_positions(const SimState& state, int r);

/// Total mechanical energy of rod r (elastic + kinetic, N mm), for the energy tests.
double rod_mechanical_energy(const InstrumentModel& model, const SimState& state, int r);

}  // namespace vasculab
