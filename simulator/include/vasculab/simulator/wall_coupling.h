#pragma once
// The wall side of the instrument-wall coupling (issue 8): where an instrument's contact point is
// relative to the *deformed* lumen, the wall seen by the instruments interpolated in time between
// its last two states (multi-rate: the wall steps once every K instrument steps), and the contact
// forces accumulated as impulses over the K instrument steps and handed to the wall as their
// average force over its step (so the wall receives exactly the momentum the instruments gave up).
//
// Protocol per instrument step (dt_instrument = model.dt_s / K):
//   ph = coupling.phase(cs);                       // where the instruments are within the wall step
//   coupling.locate(p, reach, wp);                 // rest closest point: lumen triangle + bary
//   n = coupling.outward_normal(model, ws, cs, wp, ph); s = coupling.signed_distance_mm(..., p, ph);
//   ... instrument contact force f_on_instrument ...
//   coupling.add_contact_force(model, cs, wp, -f_on_instrument, dt_instrument);
//   coupling.advance(model, ws, cs);               // every K-th call: steps the wall
// The instruments see the wall up to one wall step late (between the previous and the current state,
// phase = (counter + 1) / K), which is what keeps the seen wall continuous and causal. Explicit
// (staggered) coupling: stable only while the contact stiffness stays below the wall's local
// stiffness (see the energy test). Units mm, N, s.
#include <Eigen/Dense>
#include <array>
#include <vector>

#include "vasculab/modeller/surface_index.h"
#include "vasculab/simulator/wall.h"

namespace vasculab {

/// Which way the model's lumen_triangles face. Tetrahedral models (make_wall_model(TetMesh)) take
/// them from the wall solid's outward boundary, so they face INTO the lumen; a surface-only model
/// (make_wall_model(SurfaceMesh)) has the lumen surface's own orientation, normally OUT of the lumen.
enum class LumenTriangleFacing { kIntoLumen, kOutOfLumen };

/// A point of the lumen wall: a lumen triangle (index into model.lumen_triangles), barycentric
/// coordinates of the closest point at rest, the signed distance of the query at rest (mm,
/// negative inside the lumen, positive inside the wall), and the rest unit normal for contact
/// (smooth, blended vertex normals; outward from the lumen into the wall).
struct WallPoint {
  int lumen_triangle = -1;
  Eigen::Vector3d bary = Eigen::Vector3d::Constant(1.0 / 3.0);
  double rest_signed_mm = 0.0;
  Eigen::Vector3d rest_normal = Eigen::Vector3d::UnitZ();
};

/// The mutable part of the coupling: the wall positions before its last step (for the
/// interpolation), the impulse accumulated per wall node since the last wall step (N s), and the
/// instrument steps counted since then (0..K-1).
struct WallCouplingState {
  std::vector<Eigen::Vector3d> previous_x_mm;
  std::vector<Eigen::Vector3d> impulse_Ns;
  int counter = 0;
};

class WallCoupling {
 public:
  /// Builds the rest lumen SurfaceIndex over model.lumen_triangles (oriented out of the lumen) at
  /// model.rest_mm. InputError("model.lumen_triangles") for a model without lumen triangles,
  /// InputError("instrument_steps_per_wall_step") for K < 1. model.dt_s is the wall step, which
  /// should be K instrument steps.
  WallCoupling(const WallModel& model, int instrument_steps_per_wall_step,
               LumenTriangleFacing facing = LumenTriangleFacing::kIntoLumen);

  int instrument_steps_per_wall_step() const { return k_; }

  /// A coupling state for the wall state `wall` (previous = current positions, nothing accumulated).
  WallCouplingState make_state(const WallModel& model, const WallState& wall) const;

  /// The closest point of the REST lumen surface to p_mm within reach_mm; false (out untouched)
  /// when none is that near. Sign: negative on the lumen side. Allocation-free.
  bool locate(const Eigen::Vector3d& p_mm, double reach_mm, WallPoint& out) const;

  /// The interpolation phase in (0, 1] for the instrument step now: (counter + 1) / K, so that the
  /// last instrument step before a wall step sees the current wall (K = 1: always the current
  /// wall, the plain staggered coupling) and the seen wall is continuous, piecewise linear in time.
  double phase(const WallCouplingState& cs) const { return static_cast<double>(cs.counter + 1) / k_; }

  /// The wall point's position (mm) on the time-interpolated wall: (1 - phase) previous + phase current.
  Eigen::Vector3d point_mm(const WallModel& model, const WallState& wall, const WallCouplingState& cs,
                           const WallPoint& wp, double phase) const;
  /// Its displacement from rest, u = point_mm - rest point (mm).
  Eigen::Vector3d displacement_mm(const WallModel& model, const WallState& wall, const WallCouplingState& cs,
                                  const WallPoint& wp, double phase) const;
  /// The unit normal outward from the lumen into the wall on the deformed, time-interpolated
  /// triangle: the rest smooth normal turned by the (minimal) rotation that takes the triangle's
  /// rest face normal to its deformed one (so it stays continuous over edges as at rest).
  Eigen::Vector3d outward_normal(const WallModel& model, const WallState& wall, const WallCouplingState& cs,
                                 const WallPoint& wp, double phase) const;
  /// The deformed triangle's own face normal (outward from the lumen), for reference.
  Eigen::Vector3d face_normal(const WallModel& model, const WallState& wall, const WallCouplingState& cs,
                              const WallPoint& wp, double phase) const;
  /// The signed distance (mm, negative in the lumen) of p_mm from the tangent plane of the
  /// deformed wall at wp: (p - point_mm) . outward_normal. For a query in a face's interior this is
  /// the rest value corrected by the displacement, g_rest - n . u (exactly, when n is unchanged).
  double signed_distance_mm(const WallModel& model, const WallState& wall, const WallCouplingState& cs,
                            const WallPoint& wp, const Eigen::Vector3d& p_mm, double phase) const;

  /// Accumulates the impulse force_on_wall_N * dt_s at wp (split over the lumen triangle's three
  /// nodes by the barycentric weights): the force the instrument exerts on the wall, i.e. minus
  /// the wall's force on the instrument. Allocation-free.
  void add_contact_force(const WallModel& model, WallCouplingState& cs, const WallPoint& wp,
                         const Eigen::Vector3d& force_on_wall_N, double dt_s) const;

  /// Once per instrument step, after its forces were added: counts, and every K-th call adds the
  /// accumulated impulses to wall.external_force_N as average forces (impulse / model.dt_s), keeps
  /// the positions as previous, runs step_wall and clears the accumulator. True when the wall
  /// stepped. Allocation-free.
  bool advance(const WallModel& model, WallState& wall, WallCouplingState& cs) const;

  /// The wall's lumen triangle (model node indices, as in model.lumen_triangles).
  const std::array<int32_t, 3>& triangle(const WallModel& model, const WallPoint& wp) const {
    return model.lumen_triangles[wp.lumen_triangle];
  }

 private:
  Eigen::Vector3d interpolated_face_normal(const WallModel& model, const WallState& wall, const WallCouplingState& cs,
                                           int tri, double phase) const;
  int k_ = 1;
  double sign_ = 1.0;                         // +1: model's lumen triangles face out of the lumen
  SurfaceIndex index_;                        // rest lumen surface, oriented out of the lumen
  std::vector<int32_t> index_to_lumen_;       // SurfaceIndex triangle -> model.lumen_triangles index
  std::vector<Eigen::Vector3d> rest_face_normal_;  // per lumen triangle, out of the lumen (unit)
  std::vector<std::array<Eigen::Vector3d, 3>> rest_triangle_mm_;  // per lumen triangle, its rest nodes (model order)
};

}  // namespace vasculab
