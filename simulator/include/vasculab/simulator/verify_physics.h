#pragma once
// The physics verification cases of `vasculab verify physics --case NAME`: each builds its own
// scene from the given parameters, runs it to rest with the real `step`, and returns what it
// measured (never a pass/fail of its own). The unit tests compare these to analytic answers.
// Units: mm, N, N mm, N mm^2, rad or degrees as the names say.
#include <string>
#include <utility>
#include <vector>

#include "vasculab/simulator/instrument.h"

namespace vasculab {

/// Measured quantities by name, in the order the case reports them, plus how it ran.
struct VerifyResult {
  std::string case_name;
  std::vector<std::pair<std::string, double>> values;
  int steps = 0;          ///< steps run
  bool settled = false;   ///< reached rest before the step limit
  double value(const std::string& name) const;  ///< InputError when absent
};

/// A straight uniform rod as an instrument spec (parsed from JSON like the catalogue, so it is
/// exactly what a file would give): length (mm), EI and GJ (N mm^2), outer diameter (mm), mass
/// per length (g/mm), fluid drag (N s/mm^2), coating, optionally an angled tip and a lumen (inner
/// diameter, mm; a catheter).
InstrumentSpec uniform_instrument(double length_mm, double ei_Nmm2, double gj_Nmm2, double outer_diameter_mm = 0.9,
                                  double mass_g_per_mm = 2e-3, double drag_Ns_per_mm2 = 1e-6,
                                  const std::string& coating = "none", double tip_angle_deg = 0.0,
                                  double tip_length_mm = 0.0, double inner_diameter_mm = 0.0);

/// cantilever: clamped at the base along +x, a dead tip load F along +y. Reports
/// tip_deflection_mm (|tip - straight tip|), tip_x_mm and tip_y_mm from the clamp.
struct CantileverCase {
  double length_mm = 100.0, ei_Nmm2 = 10.0, tip_force_N = 0.001;
  int elements = 0;  ///< 0: one per mm
};
VerifyResult verify_cantilever(const CantileverCase& c);

/// torsion: a straight rod clamped at the base, a dead torque T about its axis at the tip.
/// Reports twist_rad (the tip's material rotation relative to the clamp).
struct TorsionCase {
  double length_mm = 100.0, gj_Nmm2 = 10.0, torque_Nmm = 1.0;
  int elements = 0;
};
VerifyResult verify_torsion(const TorsionCase& c);

/// capstan: a flexible rod (EI tiny against tension times radius) lies through a rigid tube with
/// a bend of `bend_deg` at radius `bend_radius_mm` between two straight lengths, a dead back
/// tension T on its tip, and is pulled back at constant speed. Reports pull_force_N (the mean
/// proximal pull while sliding) and back_tension_N.
struct CapstanCase {
  double bend_deg = 90.0, bend_radius_mm = 20.0, mu = 0.2, back_tension_N = 0.5;
  double tube_radius_mm = 1.5;
};
VerifyResult verify_capstan(const CapstanCase& c);

/// tip-rest: an instrument with a shaped tip, started straight in free space, at rest. Reports
/// tip_angle_deg (angle between the tip's direction and the shaft's).
struct TipRestCase {
  std::string shape = "angled";
  double angle_deg = 45.0, length_mm = 10.0;
};
VerifyResult verify_tip_rest(const TipRestCase& c);

/// coaxial-straighten: in free space a catheter (uniform, bending stiffness catheter_ei, an angled
/// tip turning angle_deg over its distal curve_length_mm) holds a straight wire (wire_ei) whose tip
/// starts 20 mm short of the curve; at rest, then the wire is advanced until its tip is
/// wire_beyond_mm past the catheter's tip, and the scene comes to rest again. Reports
/// tip_angle_before_deg and tip_angle_after_deg (the catheter tip's angle from the insertion
/// direction) and the wire's wire_tip_angle_after_deg. Both lie on one line (the lumen's play is
/// neglected), so the composite beam gives the curve's turning angle_deg * catheter_ei /
/// (catheter_ei + wire_ei).
struct CoaxialStraightenCase {
  double catheter_ei_Nmm2 = 100.0, wire_ei_Nmm2 = 900.0;
  double angle_deg = 60.0, curve_length_mm = 30.0;
  double catheter_depth_mm = 100.0, wire_beyond_mm = 10.0;
};
VerifyResult verify_coaxial_straighten(const CoaxialStraightenCase& c);

}  // namespace vasculab
