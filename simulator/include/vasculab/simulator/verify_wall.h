#pragma once
// The wall's verification cases of `vasculab verify physics --case NAME` (patch-test,
// fem-cantilever, lame-cylinder, rigid-rotation) and the structured meshes they and `vasculab bench
// wall` build. Each case builds its scene with make_wall_model and solves it with the wall's own
// solver (solve_wall_static: Newton on the co-rotational equilibrium with the step's CG), and
// returns what it measured; the unit tests compare these to analytic answers. Units: mm, N, kPa
// where the names say so (1 kPa = 1e-3 N/mm^2).
#include <array>

#include "vasculab/modeller/mesh.h"
#include "vasculab/simulator/verify_physics.h"

namespace vasculab {

/// A box [0, size.x] x [0, size.y] x [0, size.z] mm (shifted by origin_mm) of cells[0] x cells[1] x
/// cells[2] hexahedra, each split into 6 positively oriented tetrahedra around its main diagonal
/// (the Kuhn split, conforming across cells); all tetrahedra in the wall region, no tagged faces.
/// Vertex (i, j, k) has index (k * (cells[1] + 1) + j) * (cells[0] + 1) + i. Throws InputError for
/// sizes <= 0 or fewer than one cell along an axis.
TetMesh make_box_tet_mesh(const Vec3& size_mm, const std::array<int, 3>& cells, const Vec3& origin_mm = Vec3::Zero());

/// A thick-walled tube along +z: radii inner_radius_mm..outer_radius_mm, length_mm, over an angle
/// of angle_deg (360: a closed ring) from the +x axis, cut into radial x angular x axial cells of 6
/// tetrahedra each. Wall region; boundary faces tagged kFaceLumenSurface (r = inner),
/// kFaceOuterSurface (r = outer), kFaceOpeningBase (z = 0) and kFaceOpeningBase + 1 (z = length);
/// the cut faces of a partial ring are untagged. Vertex (radial ir, angular ia, axial iz) has index
/// (iz * A + ia) * (radial + 1) + ir with A = angular (closed) or angular + 1 (partial).
struct TubeMeshSpec {
  double inner_radius_mm = 3.0, outer_radius_mm = 4.0, length_mm = 20.0, angle_deg = 360.0;
  int radial = 2, angular = 32, axial = 28;
};
TetMesh make_tube_tet_mesh(const TubeMeshSpec& spec);

/// patch-test: a cube of cells^3 cells (size_mm a side, interior vertices moved by up to jitter of
/// a cell, seeded) whose boundary vertices are held at X + G X for a fixed general (not
/// symmetric) G of magnitude `strain`; the interior vertices start at rest and are solved for.
/// Reports max_error_mm (the largest distance of a vertex from X + G X) and relative_error (that
/// over the largest displacement).
struct PatchTestCase {
  int cells = 3;
  double size_mm = 3.0, jitter = 0.25, strain = 1e-3, youngs_kPa = 700.0, poisson = 0.45;
};
VerifyResult verify_patch_test(const PatchTestCase& c = {});

/// fem-cantilever: a beam of square section width_mm x width_mm along +x, length_mm long,
/// `resolution` cells across the section and resolution * length / width along it, clamped at
/// x = 0, a dead load tip_force_N along +y spread over the end face (consistent with a uniform
/// traction). Reports tip_deflection_mm (the mean y displacement of the end face), euler_bernoulli_mm
/// (F L^3 / (3 E I), I = W^4 / 12), tets and nodes.
struct FemCantileverCase {
  double length_mm = 50.0, width_mm = 5.0, youngs_kPa = 500.0, poisson = 0.3, tip_force_N = 1e-4;
  int resolution = 8;
};
VerifyResult verify_fem_cantilever(const FemCantileverCase& c);

/// lame-cylinder: a long thick-walled tube under internal pressure, ends held axially (plane
/// strain): a quarter of a ring slice one cell thick, symmetry planes x = 0 and y = 0, every
/// vertex held in z, the pressure as consistent nodal forces on the inner surface. Reports
/// inner_displacement_mm (the mean radial displacement at r = a) and lame_mm, the plane-strain Lame
/// answer (1 + nu) a p ((1 - 2 nu) a^2 + b^2) / (E (b^2 - a^2)).
struct LameCase {
  double inner_radius_mm = 4.0, outer_radius_mm = 6.0, youngs_kPa = 700.0, poisson = 0.45, pressure_kPa = 2.0;
  int radial = 6, angular = 24;   ///< cells through the wall and over the quarter ring
};
VerifyResult verify_lame_cylinder(const LameCase& c);

/// rigid-rotation: a jittered block rotated rigidly by angle_deg about `axis` (and translated).
/// Reports relative_force: the elastic force's norm over that of a unit strain (a 1% stretch's
/// force divided by 0.01), and drift_mm: the largest displacement from the rotated rest shape after
/// 20 real steps (step_wall) from there.
struct RigidRotationCase {
  double angle_deg = 90.0;
  Vec3 axis{1.0, 2.0, 3.0};
};
VerifyResult verify_rigid_rotation(const RigidRotationCase& c = {});

}  // namespace vasculab
