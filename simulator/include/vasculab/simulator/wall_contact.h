#pragma once
// Instruments in contact with a deformable vessel wall (issue 8): the wall's model and coupling
// that a scene keeps constant, the wall's mutable state, and the compliance the instruments'
// implicit step gives each contact point so that the staggered exchange stays stable (WALL.md
// "Coupling to the instruments").
//
// The catheter step (catheter.h, the overload taking a WallContactModel) reads the deformed,
// time-interpolated wall for every contact point that lies on the wall's lumen, solves the
// instruments with a contact spring in series with the wall's compliance at the point, hands the
// contact forces (normal and friction) to the wall as impulses, and steps the wall every K-th
// instrument step. Units mm, N, s.
#include "vasculab/simulator/wall.h"
#include "vasculab/simulator/wall_coupling.h"

namespace vasculab {

/// How the contact compliance is estimated (estimate_contact_compliance).
struct WallContactOptions {
  /// the instruments take K steps per wall step (model.dt_s = K x the instruments' dt_s), >= 1
  int instrument_steps_per_wall_step = 1;
  LumenTriangleFacing facing = LumenTriangleFacing::kIntoLumen;
  /// the contact patch: a uniform pressure on the lumen within this radius of a probe node, mm, > 0
  double patch_radius_mm = 2.0;
  /// the wall area one contact point presses, taken as the square of this spacing (the contact
  /// points' spacing along the instruments: half the tip element), mm, > 0
  double point_spacing_mm = 0.5;
  /// probe nodes on the lumen (farthest-point sampled); the largest compliance found is used, >= 1
  int probes = 16;
};

/// The constant part of a deformable-wall scene. `wall` is not owned: it must outlive this.
struct WallContactModel {
  const WallModel* wall = nullptr;
  WallCoupling coupling;
  /// normal compliance of the wall at a contact point over one wall step, mm/N: how far the wall
  /// gives under one more newton at a point while its neighbours within the patch press alike
  double compliance_mm_per_N = 0.0;
  /// the largest compliance of one point pressed alone (the probes' median), mm/N, for reference
  double point_compliance_mm_per_N = 0.0;
};

/// The mutable part: the wall's state and the coupling's (previous positions, impulses, phase).
struct WallContactState {
  WallState wall;
  WallCouplingState coupling;
};

/// The wall's normal compliance per contact point over one step of model.dt_s (mm/N), from
/// `options.probes` solves of the wall's implicit step from rest under a uniform pressure on the
/// lumen within options.patch_radius_mm of a probe node: the probe's displacement into the wall
/// over the force one contact point carries (the pressure times point_spacing_mm^2), the largest
/// over the probes. Over-estimating it only slows how fast a contact settles; under-estimating it
/// by more than half makes the coupling unstable (WALL.md). `point_compliance_mm_per_N`, when
/// given, receives the median compliance of a probe node pressed alone. Not for the real-time loop
/// (each probe is one wall step). InputError naming the field for options out of range.
double estimate_contact_compliance(const WallModel& model, const WallContactOptions& options,
                                   double* point_compliance_mm_per_N = nullptr);

/// The scene's wall: its coupling (InputError as WallCoupling's) and its compliance
/// (estimate_contact_compliance). `wall` must outlive the result.
WallContactModel make_wall_contact_model(const WallModel& wall, const WallContactOptions& options = {});

/// The wall at rest with every buffer allocated.
WallContactState init_wall_contact_state(const WallContactModel& model);

}  // namespace vasculab
