#pragma once
// The deformable vessel wall (issue 8): co-rotational linear finite elements on the wall's
// tetrahedra, or a mass-spring network on their edges (or on a surface's edges), stepped by one
// linearised implicit Euler step per call with a warm-started, block-Jacobi preconditioned
// conjugate gradient solve. A const WallModel (rest geometry, materials, the sparse pattern) and a
// mutable WallState (positions, velocities, rotations, solver scratch) as everywhere in the
// simulator; step_wall() never throws and allocates nothing. Units: mm, N, s; stresses and
// Young's moduli in N/mm^2 (= MPa), densities in t/mm^3, masses in t. Positions in the LPS frame.
// The formulation is written down in WALL.md.
#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <map>
#include <vector>

#include "vasculab/modeller/mesh.h"

namespace vasculab {

/// An isotropic linear elastic material with Rayleigh damping. Defaults: a healthy arterial wall.
struct WallMaterial {
  /// Young's modulus, N/mm^2 (MPa). Incremental moduli of healthy arteries at physiological
  /// pressure lie around 0.4-1.0 MPa (Bergel 1961, "The static elastic properties of the arterial
  /// wall", J Physiol 156:445); 0.7 MPa is in the middle.
  double youngs_N_per_mm2 = 0.7;
  /// Poisson's ratio. The arterial wall is nearly incompressible, 0.45-0.5 (Carew, Vaishnav & Patel
  /// 1968, "Compressibility of the arterial wall", Circ Res 23:61); 0.45 because linear
  /// tetrahedra lock as it nears 0.5.
  double poisson = 0.45;
  /// Density, t/mm^3: 1060 kg/m^3, that of soft tissue and blood (Duck 1990, "Physical
  /// properties of tissue").
  double density_t_per_mm3 = 1.06e-9;
  /// Rayleigh damping C = alpha M + beta K: the mass-proportional part, 1/s, and the
  /// stiffness-proportional part, s. Not measured values: chosen so that the wall comes to rest
  /// within a few tens of ms after a push, as a perfused wall does.
  double rayleigh_alpha_per_s = 10.0;
  double rayleigh_beta_s = 1e-3;
};

enum class WallModelKind { kFem, kMassSpring };
enum class WallMassKind { kLumped, kConsistent };
/// What holds the vessel's openings (TetMesh faces tagged kFaceOpeningBase + k).
enum class OpeningCondition { kFixed, kAnchored, kFree };

/// The step's CG preconditioner: the 3x3 diagonal blocks of the current matrix, or the sparse
/// Cholesky factor of the rest system matrix (M(1 + h alpha) + h (h + beta) K0, computed once by
/// make_wall_model), which stays an excellent preconditioner while the elements' rotations are small.
enum class WallPreconditioner { kBlockJacobi, kRestCholesky };

/// An isotropic spring of stiffness_N_per_mm pulling a mesh vertex back to its rest position.
struct WallAnchor {
  int32_t vertex = 0;
  double stiffness_N_per_mm = 0.0;
};

/// Levels whose upward crossing raises an event bit in WallState::events.
struct WallThresholds {
  double displacement_mm = 2.0;
  double contact_pressure_N_per_mm2 = 0.02;   ///< 20 kPa
  double von_mises_N_per_mm2 = 0.3;           ///< 300 kPa
};
enum WallEvent : uint32_t { kWallEventDisplacement = 1u, kWallEventPressure = 2u, kWallEventStress = 4u };

/// How to build a WallModel. Vertex indices are the mesh's (TetMesh or SurfaceMesh).
struct WallModelOptions {
  WallModelKind kind = WallModelKind::kFem;
  WallMaterial material;                                ///< for regions not in region_materials
  std::map<int32_t, WallMaterial> region_materials;     ///< by TetMesh::region label
  /// Tetrahedra with these region labels are simulated (all when the mesh has no labels).
  std::vector<int32_t> simulated_regions = {kRegionWall};
  WallMassKind mass = WallMassKind::kLumped;            ///< consistent mass: FEM on tetrahedra only
  OpeningCondition openings = OpeningCondition::kFixed;
  double opening_anchor_N_per_mm3 = 1.0;                ///< kAnchored: stiffness per opening area, N/mm per mm^2
  /// Surrounding tissue as a distributed spring support on the outer surface (faces tagged
  /// kFaceOuterSurface; every triangle in surface mode), N/mm per mm^2; 0: none. No sourced
  /// default exists: it is a scene parameter.
  double tissue_support_N_per_mm3 = 0.0;
  std::vector<int32_t> fixed_vertices;                  ///< Dirichlet: held at their initial positions
  std::vector<std::array<int32_t, 2>> fixed_dofs;       ///< Dirichlet on one axis: (vertex, axis 0..2)
  std::vector<WallAnchor> anchors;                      ///< elastic anchors to rest positions
  double dt_s = 1e-3;                                   ///< step length, s
  double cg_tolerance = 1e-2;                           ///< CG stops when |r| <= tolerance |b|
  int cg_max_iterations = 200;
  int polar_iterations = 3;                             ///< warm-started rotation updates per element and step
  WallPreconditioner preconditioner = WallPreconditioner::kRestCholesky;
  WallThresholds thresholds;
  /// The active set (WALL.md "Active set"; FEM only). 0: the whole wall steps every time. > 0: the
  /// wall is covered by overlapping windows of this radius (mm) around nodes sampled so that every
  /// node lies within 0.7 of a radius of a centre, each window with its own factorised rest system
  /// (nodes outside it held). A step simulates only the windows of the nodes with a contact force
  /// (each node's nearest centre's) and those still coming back to rest, every other node held at rest; its CG is preconditioned by the
  /// active windows' factors added up (additive Schwarz). Needs kRestCholesky.
  double active_window_radius_mm = 0.0;
  /// a window leaves the active set when it has had no contact force for active_hold_s (s) and
  /// each of its nodes lies within active_release_mm of rest and moves less than that per step;
  /// its nodes (those in no other active window) are then put at rest exactly
  double active_hold_s = 0.05;
  double active_release_mm = 1e-3;
};

/// A sparse Cholesky factor P A P^T = L L^T in 3x3 node blocks over some of a model's nodes:
/// `nodes` (model node of each local node), `perm` (y[perm[i]] = b[i] over the 3 local unknowns
/// per node), per local node column J the lower triangle of its diagonal block (diag, 9 per node,
/// row-major) and the blocks col_start[J] .. col_start[J + 1] below it, each with its local row
/// node (row) and 9 values (value, row-major, single precision: the solves are memory-bound and
/// it is a preconditioner).
struct WallBlockFactor {
  std::vector<int32_t> nodes, perm, col_start, row;
  std::vector<double> diag;
  std::vector<float> value;
  int size() const { return static_cast<int>(nodes.size()); }
};

/// The const part of a wall simulation. Nodes are the mesh vertices the simulated elements use,
/// numbered in mesh order; `node_vertex`/`vertex_node` translate. Built by make_wall_model; read
/// only by the step.
struct WallModel {
  WallModelKind kind = WallModelKind::kFem;
  double dt_s = 1e-3, cg_tolerance = 1e-2;
  int cg_max_iterations = 200, polar_iterations = 3;
  WallPreconditioner preconditioner = WallPreconditioner::kRestCholesky;
  WallThresholds thresholds;

  std::vector<int32_t> node_vertex;                 ///< mesh vertex of each node
  std::vector<int32_t> vertex_node;                 ///< node of each mesh vertex, -1 if unused
  std::vector<Eigen::Vector3d> rest_mm;             ///< rest position of each node, mm
  std::vector<uint8_t> fixed_axes;                  ///< per node: bit a set = axis a held (Dirichlet)
  std::vector<double> anchor_N_per_mm;              ///< per node: isotropic spring to rest_mm (anchors, tissue, openings)
  std::vector<double> lumped_mass_t;                ///< per node, t

  // FEM elements (kFem): node indices, rest shape-function gradients (1/mm, sum zero), rest volume
  // (mm^3), Lame parameters (N/mm^2), stiffness damping (s), the mesh tetrahedron they came from.
  std::vector<std::array<int32_t, 4>> tets;
  std::vector<std::array<Eigen::Vector3d, 4>> tet_gradient_per_mm;
  std::vector<double> tet_volume_mm3, tet_mu, tet_lambda, tet_beta_s;
  std::vector<int32_t> tet_mesh_index;

  // springs (kMassSpring): end nodes, stiffness (N/mm), rest length (mm), stiffness damping (s)
  std::vector<std::array<int32_t, 2>> springs;
  std::vector<double> spring_k_N_per_mm, spring_rest_mm, spring_beta_s;

  // the system matrix's block-sparse pattern (3x3 blocks, full, rows sorted): row_start has
  // nodes + 1 entries, block_col one per block; diag_block the diagonal block of each row;
  // tet_blocks (16 per tet, row-major over its 4 nodes) and spring_blocks (ii, ij, ji, jj) the
  // blocks each element adds to.
  std::vector<int32_t> row_start, block_col, diag_block;
  std::vector<std::array<int32_t, 16>> tet_blocks;
  std::vector<std::array<int32_t, 4>> spring_blocks;
  std::vector<double> block_mass_t;                 ///< per block: mass (times identity), t (lumped: diagonal only)
  std::vector<double> block_damping_mass_t_per_s;   ///< per block: sum of alpha m, t/s

  // kRestCholesky without an active set: the factor of the rest step matrix A0 = (1 + h alpha) M
  // + h (h + beta) K0 over all nodes (held unknowns as identity rows), in the node order of AMD on
  // the node graph
  WallBlockFactor rest_factor;

  // the active set (options.active_window_radius_mm > 0): each window's factor (its nodes' rest
  // matrix, the nodes outside held), each node's window (that of the nearest centre: node_core_start
  // has nodes + 1 entries into node_core), the tetrahedra of each node (node_tet_start, node_tet), and the
  // release rule
  std::vector<WallBlockFactor> windows;
  std::vector<int32_t> node_core_start, node_core, node_tet_start, node_tet;
  double active_hold_s = 0.05, active_release_mm = 1e-3;
  bool active_set() const { return !windows.empty(); }

  std::vector<std::array<int32_t, 3>> boundary_triangles;  ///< node indices, outward (all boundary faces)
  std::vector<std::array<int32_t, 3>> lumen_triangles;     ///< node indices of faces tagged kFaceLumenSurface
  std::vector<double> node_area_mm2;                        ///< boundary area lumped on each node (a third per triangle)

  int nodes() const { return static_cast<int>(rest_mm.size()); }
};

/// Running counters of a wall simulation; the per-step ones are overwritten by each step.
struct WallStats {
  long long steps = 0;
  int cg_iterations = 0;                  ///< last step
  double cg_relative_residual = 0.0;      ///< last step, |r| / |b|
  long long cg_iterations_total = 0;
  long long cg_unconverged_steps = 0;     ///< steps whose CG hit cg_max_iterations
  int inverted_elements = 0;              ///< last step: elements with det F <= 0 (handled, see WALL.md)
  long long inverted_element_steps = 0;   ///< sum of inverted_elements over all steps
  long long nonfinite_resets = 0;         ///< steps whose solution was not finite and were dropped
  double max_displacement_mm = 0.0;       ///< last step
  double max_contact_pressure_N_per_mm2 = 0.0;
  double max_von_mises_N_per_mm2 = 0.0;
  int active_windows = 0;                 ///< last step (active set): windows simulated
  int active_nodes = 0;                   ///< last step: nodes simulated (all without an active set)
  long long window_activations = 0;       ///< windows that entered the active set
};

/// The mutable part: per node position (mm), velocity (mm/s) and the external force accumulator
/// (N, cleared by each step); per tet the rotation of its polar decomposition, the von Mises
/// stress (N/mm^2); per node the contact pressure (N/mm^2); the solver's preallocated scratch.
struct WallState {
  std::vector<Eigen::Vector3d> x_mm, v_mm_per_s, external_force_N;
  std::vector<Eigen::Quaterniond> rotation;
  std::vector<double> von_mises_N_per_mm2, contact_pressure_N_per_mm2;
  uint32_t events = 0;                    ///< WallEvent bits raised by the last step (upward crossings)
  WallStats stats;
  // scratch, sized by init_wall_state: block values (9 per block), CG vectors (3 per node), the
  // block-Jacobi preconditioner (9 per node), the last step's velocity change (warm start)
  std::vector<double> lhs, rhs, dv, r, z, p, q, precond, chol_work;
  // the active set (model.active_set()): per window whether it is active and the step it last had
  // a contact force; per node and tet whether the step simulates it; the lists of active nodes,
  // active tets and the nodes of active tets (whose rows the assembly clears). Without an active
  // set the lists hold every node and tet.
  std::vector<uint8_t> window_active, node_active, tet_active, node_touched;
  std::vector<long long> window_last_force;
  std::vector<int32_t> active_nodes, active_tets, touched_nodes;
};

/// The faces that belong to one tetrahedron only (the boundary of a positively oriented tet
/// mesh), each oriented outward, in the order first met going through `tets` (vertex indices as
/// given). O(faces log faces).
std::vector<std::array<int32_t, 3>> tet_boundary_faces(const std::vector<std::array<int32_t, 4>>& tets);

/// Builds the model of the wall tetrahedra of `mesh` (those whose region is in
/// options.simulated_regions) with FEM elements or springs on their edges (options.kind); the
/// boundary conditions come from the tagged faces (openings, outer surface) and the explicit
/// vertex lists. Throws InputError naming the field and the accepted values for an empty mesh,
/// indices out of range, an inverted or flat rest tetrahedron, or a material or option out of range.
WallModel make_wall_model(const TetMesh& mesh, const WallModelOptions& options);

/// Surface-only mass-spring model of a triangle surface of thickness `thickness_mm` (springs on
/// the triangle edges, mass rho t A / 3 per vertex, lumped). Openings are not tagged on a
/// SurfaceMesh: hold them with options.fixed_vertices or anchors; tissue support acts on every
/// triangle. Throws InputError like the tetrahedral overload (and for thickness <= 0).
WallModel make_wall_model(const SurfaceMesh& surface, double thickness_mm, const WallModelOptions& options);

/// The state at rest (positions = rest, zero velocities, identity rotations) with every buffer
/// the step needs allocated.
WallState init_wall_state(const WallModel& model);

/// One linearised implicit Euler step of model.dt_s: assembles (M + h C + h^2 K) dv = h (f - C v
/// - h K v) with the co-rotated stiffness, solves it by warm-started CG, updates v and x, clears
/// external_force_N and updates the stress, pressure, displacement and event outputs. With an
/// active set only the active windows' nodes step (see WallModelOptions::active_window_radius_mm).
/// Never throws, allocates nothing; faults are counted in stats.
void step_wall(const WallModel& model, WallState& state);

/// Adds `force_N` (N, LPS) at the point with barycentric coordinates `bary` (summing to 1) of the
/// triangle of model nodes `tri` (e.g. one of model.lumen_triangles) to the next step's external
/// forces, split over the three nodes by the barycentric weights. Allocates nothing.
void apply_wall_force(const WallModel& model, WallState& state, const std::array<int32_t, 3>& tri,
                      const Eigen::Vector3d& bary, const Eigen::Vector3d& force_N);

/// The current (deformed) position in mm of the point with barycentric coordinates `bary` of the
/// triangle of model nodes `tri`.
Eigen::Vector3d wall_point_mm(const WallState& state, const std::array<int32_t, 3>& tri, const Eigen::Vector3d& bary);

/// Displacement x - X of node `node`, mm.
Eigen::Vector3d wall_displacement_mm(const WallModel& model, const WallState& state, int node);

/// Largest nodal displacement magnitude, mm.
double wall_max_displacement_mm(const WallModel& model, const WallState& state);

/// Moves the nodes to `positions_mm` (one per node, mm), zeroes the velocities and converges every
/// element's rotation for the new shape (so that a step starts from the exact co-rotated state).
/// Throws InputError("positions_mm", ...) on a size mismatch. Not for the real-time loop.
void set_wall_positions(const WallModel& model, WallState& state, const std::vector<Eigen::Vector3d>& positions_mm);

/// The elastic and anchor forces (N, one per node) at the current positions, with each element's
/// rotation converged (iterated to machine precision); fills the von Mises stresses. Sizes
/// `force_N`; not for the real-time loop.
void wall_forces(const WallModel& model, WallState& state, std::vector<Eigen::Vector3d>& force_N);

/// Options of the quasi-static solve.
struct WallStaticOptions {
  int max_newton_iterations = 30;
  double force_tolerance = 1e-9;   ///< stop when |f| <= tolerance (|f_external| + |f_elastic at start|)
  double cg_tolerance = 1e-12;     ///< relative residual of each CG solve
  int cg_max_iterations = 20000;   ///< each static CG solve is preconditioned by the blocks of K (block Jacobi)
};
struct WallStaticResult {
  int newton_iterations = 0;
  long long cg_iterations = 0;
  double residual_N = 0.0;         ///< |f| at the end, N
  bool converged = false;
};

/// Quasi-static equilibrium under the dead loads in state.external_force_N (kept, not cleared):
/// Newton on the co-rotational equilibrium f_elastic(x) + f_anchor(x) + f_ext = 0 with the
/// co-rotated stiffness as tangent, each step solved by the step's CG; Dirichlet nodes keep their
/// current positions. Leaves velocities zero and the stresses filled.
WallStaticResult solve_wall_static(const WallModel& model, WallState& state, const WallStaticOptions& options = {});

/// Total energy in N mm (= mJ): kinetic 1/2 v^T M v (lumped or consistent) plus the
/// co-rotational elastic energy (each element's rotation converged for the current shape, on a
/// copy) plus the springs' and anchors' energy. Not for the real-time loop.
double wall_energy_Nmm(const WallModel& model, const WallState& state);

}  // namespace vasculab
