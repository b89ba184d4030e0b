// The verification scenes of `vasculab verify physics`: each runs the real step to rest.
#include "vasculab/simulator/verify_physics.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"
#include "vasculab/modeller/bundle.h"
#include "vasculab/simulator/catheter.h"

namespace vasculab {

using Eigen::Vector3d;

namespace {

constexpr double kPi = 3.14159265358979323846;

std::string num(double v) { return format_number(v, 17); }

void require(bool ok, const char* option, const std::string& detail) {
  if (!ok) throw InputError(option, detail);
}

// the elements a clamped rod of `length_mm` is cut into: `elements`, or one per mm when 0;
// 2 to 2000, each at most 5 mm (InputError naming --elements otherwise)
int element_count(double length_mm, int elements) {
  require(elements == 0 || (elements >= 2 && elements <= 2000), "--elements",
          std::to_string(elements) + ": accepted 2 to 2000 (0: one per mm)");
  const int count = elements > 0 ? elements : std::max(2, static_cast<int>(std::lround(length_mm)));
  const double h = length_mm / count;
  require(h <= 5.0, "--elements", std::to_string(count) + " elements of " + num(h) + " mm: at most 5 mm each");
  return count;
}

// steps until the tip and the proximal force stop changing (3 steps in a row) or max_steps
int run_to_rest(const InstrumentModel& model, const VesselModel& vessel, const Inputs& in, SimState& st, int max_steps,
                bool& settled, double tol_mm = 1e-9) {
  int quiet = 0;
  settled = false;
  for (int s = 0; s < max_steps; ++s) {
    const Vector3d before = st.rods[0].q.segment<3>(0);
    const double theta_before = st.rods[0].q[3];
    step(model, vessel, in, st);
    const double moved = (st.rods[0].q.segment<3>(0) - before).norm() + std::abs(st.rods[0].q[3] - theta_before);
    quiet = moved < tol_mm ? quiet + 1 : 0;
    if (quiet >= 3) {
      settled = true;
      return s + 1;
    }
  }
  return max_steps;
}

InstrumentModel free_space_model(const InstrumentSpec& spec, double element_mm, double length_mm) {
  InstrumentModel model;
  Sheath sh;
  sh.point_mm = Vector3d::Zero();
  sh.direction = Vector3d(1, 0, 0);
  sh.bend_towards = Vector3d(0, 1, 0);
  RodDiscretisation d;
  d.tip_element_mm = element_mm;
  d.fine_length_mm = length_mm + 10.0;
  d.proximal_element_mm = element_mm;
  model.rods.push_back(make_rod_model(spec, sh, d));
  model.contact.enabled = false;
  model.solver.max_newton_iterations = 50;
  model.solver.force_tolerance_N = 1e-8;
  model.solver.quasi_static = true;
  return model;
}

// the tip's material rotation relative to the clamp, in the roll sense (about the insertion
// direction): the sum of the material twists over the rod's vertices
double tip_twist(const RodState& rs) {
  double t = rs.q[4 * (rs.n - 2) + 3] - rs.q[3];
  for (double m : rs.frames.twist) t += m;
  return t;
}

}  // namespace

double VerifyResult::value(const std::string& name) const {
  for (const auto& [k, v] : values)
    if (k == name) return v;
  throw InputError("verify " + case_name, "reports no value \"" + name + "\"");
}

InstrumentSpec uniform_instrument(double length_mm, double ei, double gj, double od, double mass, double drag,
                                  const std::string& coating, double tip_angle_deg, double tip_length_mm, double inner_diameter_mm) {
  std::string shape = "{\"kind\": \"straight\"}";
  if (tip_angle_deg != 0.0)
    shape = "{\"kind\": \"angled\", \"angle_deg\": " + num(tip_angle_deg) + ", \"length_mm\": " + num(tip_length_mm) + "}";
  const std::string json = "{\"format\": \"vasculab-instrument\", \"format_version\": 1, \"id\": \"uniform-rod\", "
                           "\"name\": \"uniform test rod\", \"kind\": \"guidewire\", \"total_length_mm\": " +
                           num(length_mm) + ", \"sections\": [{\"length_mm\": " + num(length_mm) + ", \"ei_Nmm2\": " + num(ei) +
                           ", \"gj_Nmm2\": " + num(gj) + ", \"mass_per_length_g_per_mm\": " + num(mass) +
                           ", \"internal_damping_s\": 0, \"fluid_drag_Ns_per_mm2\": " + num(drag) +
                           ", \"outer_diameter_mm\": " + num(od) + ", \"inner_diameter_mm\": " + num(inner_diameter_mm) + ", \"radio_opaque\": true, "
                           "\"coating\": \"" + coating + "\"}], \"rest_shape\": " + shape +
                           ", \"marker_bands\": [], \"axial\": {\"model\": \"inextensible\"}, \"source_notes\": \"test\"}";
  return parse_instrument(json, "uniform instrument");
}

VerifyResult verify_cantilever(const CantileverCase& c) {
  require(c.length_mm > 2.0 && c.length_mm <= 2000.0, "--length-mm", num(c.length_mm) + ": accepted (2, 2000] mm");
  require(c.ei_Nmm2 > 0.0, "--ei", num(c.ei_Nmm2) + ": accepted > 0 N mm^2");
  require(std::isfinite(c.tip_force_N), "--tip-force-N", "must be finite");
  const int elements = element_count(c.length_mm, c.elements);
  const double h = c.length_mm / elements;
  const InstrumentModel model = free_space_model(uniform_instrument(c.length_mm + 20.0, c.ei_Nmm2, c.ei_Nmm2), h, c.length_mm);
  SimState st = init_state(model, {c.length_mm}, {}, InitialShape::kStraight);
  Inputs in;
  in.instruments.resize(1);
  in.instruments[0].depth_mm = c.length_mm;
  in.instruments[0].tip_force_N = Vector3d(0, c.tip_force_N, 0);
  VerifyResult r;
  r.case_name = "cantilever";
  r.steps = run_to_rest(model, VesselModel(), in, st, 2000, r.settled);
  const Vector3d tip = st.rods[0].tip_mm;  // the clamp is at the origin
  r.values = {{"tip_deflection_mm", (tip - Vector3d(c.length_mm, 0, 0)).norm()},
              {"tip_x_mm", tip.x()},
              {"tip_y_mm", tip.y()},
              {"elements", double(elements)}};
  return r;
}

VerifyResult verify_torsion(const TorsionCase& c) {
  require(c.length_mm > 2.0 && c.length_mm <= 2000.0, "--length-mm", num(c.length_mm) + ": accepted (2, 2000] mm");
  require(c.gj_Nmm2 > 0.0, "--gj", num(c.gj_Nmm2) + ": accepted > 0 N mm^2");
  require(std::isfinite(c.torque_Nmm), "--torque-Nmm", "must be finite");
  const int elements = element_count(c.length_mm, c.elements);
  const double h = c.length_mm / elements;
  const InstrumentModel model = free_space_model(uniform_instrument(c.length_mm + 20.0, c.gj_Nmm2, c.gj_Nmm2), h, c.length_mm);
  SimState st = init_state(model, {c.length_mm}, {}, InitialShape::kStraight);
  Inputs in;
  in.instruments.resize(1);
  in.instruments[0].depth_mm = c.length_mm;
  in.instruments[0].tip_torque_Nmm = c.torque_Nmm;
  VerifyResult r;
  r.case_name = "torsion";
  r.steps = run_to_rest(model, VesselModel(), in, st, 2000, r.settled);
  r.values = {{"twist_rad", tip_twist(st.rods[0])}, {"proximal_torque_Nmm", st.rods[0].torque_Nmm}};
  return r;
}

VerifyResult verify_tip_rest(const TipRestCase& c) {
  require(c.shape == "angled", "--shape", "\"" + c.shape + "\": accepted angled");
  require(c.angle_deg > 0.0 && c.angle_deg <= 180.0, "--angle-deg", num(c.angle_deg) + ": accepted (0, 180]");
  require(c.length_mm > 0.0 && c.length_mm <= 100.0, "--length-mm", num(c.length_mm) + ": accepted (0, 100] mm");
  const double h = std::min(1.0, c.length_mm / 10.0);
  const double depth = c.length_mm + 30.0;
  const InstrumentModel model = free_space_model(uniform_instrument(depth + 20.0, 5.0, 4.0, 0.9, 2e-3, 1e-6, "none", c.angle_deg, c.length_mm),
                                                 h, depth);
  SimState st = init_state(model, {depth}, {}, InitialShape::kStraight);
  Inputs in;
  in.instruments.resize(1);
  in.instruments[0].depth_mm = depth;
  VerifyResult r;
  r.case_name = "tip-rest";
  r.steps = run_to_rest(model, VesselModel(), in, st, 2000, r.settled);
  const Vector3d shaft = model.rods[0].sheath.direction;
  const double cosang = std::clamp(st.rods[0].tip_direction.dot(shaft), -1.0, 1.0);
  r.values = {{"tip_angle_deg", std::acos(cosang) * 180.0 / kPi}};
  return r;
}

VerifyResult verify_capstan(const CapstanCase& c) {
  require(c.bend_deg > 0.0 && c.bend_deg <= 270.0, "--bend-deg", num(c.bend_deg) + ": accepted (0, 270]");
  require(c.bend_radius_mm >= 5.0 && c.bend_radius_mm <= 200.0, "--bend-radius-mm", num(c.bend_radius_mm) + ": accepted 5 to 200 mm");
  require(c.mu >= 0.0 && c.mu <= 1.0, "--mu", num(c.mu) + ": accepted 0 to 1");
  require(c.back_tension_N > 0.0 && c.back_tension_N <= 10.0, "--back-tension-N", num(c.back_tension_N) + ": accepted (0, 10] N");
  require(c.tube_radius_mm >= 0.8 && c.tube_radius_mm <= 5.0, "--tube-radius-mm", num(c.tube_radius_mm) + ": accepted 0.8 to 5 mm");
  // the tube: straight along +x from x = -5 to x = a, a bend to +y about (a, R), then straight
  const double a = 40.0, R = c.bend_radius_mm, th = c.bend_deg * kPi / 180.0, b = 40.0;
  const Vector3d centre(a, R, 0.0);
  const Vector3d bend_end = centre + R * Vector3d(std::sin(th), -std::cos(th), 0.0);
  const Vector3d exit_dir(std::cos(th), std::sin(th), 0.0);
  auto axis_distance = [&](const Vector3d& p) {
    double d = std::numeric_limits<double>::infinity();
    // first straight
    const double t1 = std::clamp(p.x(), -5.0, a);
    d = std::min(d, (p - Vector3d(t1, 0, 0)).norm());
    // arc: angle of p about the centre, measured from -y towards +x
    const Vector3d r = p - centre;
    const double ang = std::atan2(r.x(), -r.y());
    if (ang >= 0.0 && ang <= th) {
      const double rho = std::hypot(r.x(), r.y());
      d = std::min(d, std::hypot(rho - R, r.z()));
    }
    d = std::min(d, (p - (centre + R * Vector3d(std::sin(0.0), -1.0, 0.0))).norm());
    d = std::min(d, (p - bend_end).norm());
    // second straight
    const double t2 = std::clamp((p - bend_end).dot(exit_dir), 0.0, b);
    d = std::min(d, (p - (bend_end + t2 * exit_dir)).norm());
    return d;
  };
  // the signed distance sampled on a grid around the tube
  const double sp = 0.25, pad = c.tube_radius_mm + 2.0;
  Vector3d lo(-5.0 - pad, -pad, -pad), hi(a + pad, pad, pad);
  for (double t = 0.0; t <= th + 1e-9; t += th / 64.0) {
    const Vector3d p = centre + R * Vector3d(std::sin(t), -std::cos(t), 0.0);
    lo = lo.cwiseMin(p - Vector3d::Constant(pad));
    hi = hi.cwiseMax(p + Vector3d::Constant(pad));
  }
  lo = lo.cwiseMin(bend_end + b * exit_dir - Vector3d::Constant(pad));
  hi = hi.cwiseMax(bend_end + b * exit_dir + Vector3d::Constant(pad));
  ImageGeometry g;
  for (int k = 0; k < 3; ++k) g.size[k] = static_cast<int64_t>(std::ceil((hi[k] - lo[k]) / sp)) + 1;
  g.spacing_mm = Vector3d::Constant(sp);
  g.origin_mm = lo;
  Image<float> sdf(g, 0.0f);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i)
        sdf.at(i, j, k) = float(axis_distance(lo + sp * Vector3d(double(i), double(j), double(k))) - c.tube_radius_mm);
  const VesselModel vessel = vessel_model_from_sdf(std::move(sdf));
  // a flexible rod (EI small against T R) laid along the tube's axis, tip in the exit straight
  const double depth = a + R * th + 30.0;
  const double ei = 1e-4 * c.back_tension_N * R * R;
  InstrumentModel model;
  Sheath sh;
  sh.direction = Vector3d(1, 0, 0);
  sh.bend_towards = Vector3d(0, 0, 1);
  RodDiscretisation d;
  d.tip_element_mm = 1.0;
  d.fine_length_mm = depth + 50.0;
  d.proximal_element_mm = 1.0;
  model.rods.push_back(make_rod_model(uniform_instrument(depth + 50.0, ei, ei, 0.5, 1e-3, 1e-6), sh, d));
  for (int k = 0; k < 4; ++k) model.contact.mu_static[k] = model.contact.mu_kinetic[k] = c.mu;
  model.contact.wall_stiffness_N_per_mm = 500.0;
  model.contact.friction_stiffness_N_per_mm = 500.0;
  model.solver.max_newton_iterations = 20;
  model.solver.force_tolerance_N = 1e-8;
  model.solver.quasi_static = true;
  SimState st = init_state(model, {depth});
  std::vector<Vector3d> path;
  for (double x = 0.0; x < a; x += 0.25) path.push_back(Vector3d(x, 0, 0));
  for (int k = 0; k <= 400; ++k) {
    const double t = th * k / 400.0;
    path.push_back(centre + R * Vector3d(std::sin(t), -std::cos(t), 0.0));
  }
  for (double t = 0.25; t <= b; t += 0.25) path.push_back(bend_end + t * exit_dir);
  place_rod_along(model, st, 0, path);
  Inputs in;
  in.instruments.resize(1);
  in.instruments[0].depth_mm = depth;
  in.instruments[0].tip_force_N = c.back_tension_N * exit_dir;
  VerifyResult r;
  r.case_name = "capstan";
  // settle against the inner wall, then pull back at 20 mm/s for 0.5 s and average the second half
  bool settled = false;
  r.steps = run_to_rest(model, vessel, in, st, 300, settled, 1e-6);
  in.instruments[0].depth_mode = InstrumentInput::Mode::kVelocity;
  in.instruments[0].depth_speed_mm_per_s = -20.0;
  double sum = 0.0;
  int count = 0;
  for (int s = 0; s < 500; ++s) {
    step(model, vessel, in, st);
    if (s >= 250) {
      sum += -st.rods[0].axial_force_N;
      ++count;
    }
  }
  r.steps += 500;
  r.settled = settled && st.stats.solver_failures == 0;
  r.values = {{"pull_force_N", sum / count}, {"back_tension_N", c.back_tension_N}, {"contacts", double(st.stats.contacts)}};
  return r;
}

VerifyResult verify_coaxial_straighten(const CoaxialStraightenCase& c) {
  require(c.catheter_ei_Nmm2 > 0.0 && c.catheter_ei_Nmm2 <= 1e5, "--catheter-ei", num(c.catheter_ei_Nmm2) + ": accepted (0, 1e5] N mm^2");
  require(c.wire_ei_Nmm2 > 0.0 && c.wire_ei_Nmm2 <= 1e5, "--wire-ei", num(c.wire_ei_Nmm2) + ": accepted (0, 1e5] N mm^2");
  require(c.angle_deg > 0.0 && c.angle_deg <= 120.0, "--angle-deg", num(c.angle_deg) + ": accepted (0, 120]");
  require(c.curve_length_mm >= 5.0 && c.curve_length_mm <= 60.0, "--curve-length-mm", num(c.curve_length_mm) + ": accepted 5 to 60 mm");
  require(c.catheter_depth_mm >= c.curve_length_mm + 30.0 && c.catheter_depth_mm <= 300.0, "--catheter-depth-mm",
          num(c.catheter_depth_mm) + ": accepted the curve length + 30 mm (" + num(c.curve_length_mm + 30.0) + ") to 300 mm");
  require(c.wire_beyond_mm >= 0.0 && c.wire_beyond_mm <= 50.0, "--wire-beyond-mm", num(c.wire_beyond_mm) + ": accepted 0 to 50 mm");
  const double wire_od = 0.889, extra = 60.0;
  const double cath_len = c.catheter_depth_mm + extra, wire_len = c.catheter_depth_mm + c.wire_beyond_mm + extra;
  InstrumentModel model;
  Sheath sh;
  sh.direction = Vector3d(1, 0, 0);
  sh.bend_towards = Vector3d(0, 1, 0);
  RodDiscretisation d;
  d.tip_element_mm = 1.0;
  d.fine_length_mm = wire_len;
  d.proximal_element_mm = 1.0;
  model.rods.push_back(make_rod_model(uniform_instrument(cath_len, c.catheter_ei_Nmm2, 0.8 * c.catheter_ei_Nmm2, 1.667, 2e-3, 1e-6,
                                                         "none", c.angle_deg, c.curve_length_mm, 0.965),
                                      sh, d));
  model.rods.push_back(make_rod_model(uniform_instrument(wire_len, c.wire_ei_Nmm2, 0.8 * c.wire_ei_Nmm2, wire_od), sh, d));
  run_inside(model, 1, 0);
  model.contact.enabled = false;
  model.solver.quasi_static = true;
  model.solver.max_newton_iterations = 30;
  model.solver.force_tolerance_N = 1e-8;
  model.solver.coaxial_sweeps = 3;
  const double wire_start = c.catheter_depth_mm - c.curve_length_mm - 20.0;
  SimState st = init_state(model, {c.catheter_depth_mm, wire_start});
  Inputs in;
  in.instruments.resize(2);
  in.instruments[0].depth_mm = c.catheter_depth_mm;
  in.instruments[1].depth_mm = wire_start;
  // steps until neither tip moves (3 steps in a row) or max_steps
  auto rest = [&](int max_steps, bool& settled) {
    int quiet = 0;
    settled = false;
    for (int s = 0; s < max_steps; ++s) {
      const Vector3d a = st.rods[0].tip_mm, b = st.rods[1].tip_mm;
      step(model, VesselModel(), in, st);
      const double moved = (st.rods[0].tip_mm - a).norm() + (st.rods[1].tip_mm - b).norm();
      quiet = moved < 1e-7 ? quiet + 1 : 0;
      if (quiet >= 3) {
        settled = true;
        return s + 1;
      }
    }
    return max_steps;
  };
  auto tip_angle_deg = [&](int r) {
    return std::acos(std::clamp(st.rods[r].tip_direction.dot(sh.direction), -1.0, 1.0)) * 180.0 / kPi;
  };
  VerifyResult r;
  r.case_name = "coaxial-straighten";
  bool settled_before = false, settled_after = false;
  r.steps = rest(3000, settled_before);
  const double before = tip_angle_deg(0);
  // advance the wire (1 mm per step at most: the solver's rate limit) and let it settle
  in.instruments[1].depth_mm = c.catheter_depth_mm + c.wire_beyond_mm;
  const int advance = static_cast<int>(std::ceil(in.instruments[1].depth_mm - wire_start)) + 1;
  for (int s = 0; s < advance; ++s) step(model, VesselModel(), in, st);
  r.steps += advance + rest(3000, settled_after);
  r.settled = settled_before && settled_after && st.stats.solver_failures == 0;
  r.values = {{"tip_angle_before_deg", before},
              {"tip_angle_after_deg", tip_angle_deg(0)},
              {"wire_tip_angle_after_deg", tip_angle_deg(1)},
              {"wire_depth_mm", st.rods[1].depth_mm}};
  return r;
}

}  // namespace vasculab
