// Navigation in the aorto-iliac phantom (issue 7, "Navigation (test)" and the random-input soak):
// the shipped angled glidewire, entering at the right femoral access, is steered into the left
// renal artery by depth and roll alone (and, pushed without turning, passes it), and a seeded
// random operator pushes, pulls and twists it for a minute (VASCULAB_SOAK_SECONDS; `make soak`
// runs 600 s) without any node leaving the lumen by more than 0.2 mm; a 5F catheter follows the wire
// into the renal artery, and a wire-in-catheter pair takes a random soak too. Set VASCULAB_NAV_TRACE=1
// to print the controller's progress.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "test_support.h"
#include "vasculab/modeller/bundle.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/simulator/catheter.h"
#include "vasculab/simulator/instrument.h"

namespace vasculab {
namespace {

using Eigen::Vector3d;
constexpr double kMaxOutsideMm = 0.2;  // the bound on a node's distance outside the lumen

bool tracing() {
  const char* t = std::getenv("VASCULAB_NAV_TRACE");
  return t && *t && std::string(t) != "0";
}

// a polyline's point and unit tangent at arc length s (clamped to its ends)
struct PolyPoint {
  Vector3d p, t;
};
PolyPoint along(const std::vector<Vector3d>& line, double s) {
  s = std::max(0.0, s);
  for (size_t k = 0; k + 1 < line.size(); ++k) {
    const Vector3d e = line[k + 1] - line[k];
    const double len = e.norm();
    if (s <= len || k + 2 == line.size()) return {line[k] + std::min(s, len) / len * e, e / len};
    s -= len;
  }
  return {line.back(), Vector3d(0, 0, 1)};
}
double length_of(const std::vector<Vector3d>& line) {
  double l = 0;
  for (size_t k = 0; k + 1 < line.size(); ++k) l += (line[k + 1] - line[k]).norm();
  return l;
}
// the point of a polyline nearest p, its distance and the unit tangent of its segment
struct Nearest {
  Vector3d point, tangent;
  double distance_mm;
};
Nearest nearest_on(const std::vector<Vector3d>& line, const Vector3d& p) {
  Nearest best{line.front(), Vector3d(0, 0, 1), std::numeric_limits<double>::infinity()};
  for (size_t k = 0; k + 1 < line.size(); ++k) {
    const Vector3d e = line[k + 1] - line[k];
    const Vector3d q = line[k] + std::clamp((p - line[k]).dot(e) / e.squaredNorm(), 0.0, 1.0) * e;
    if ((q - p).norm() < best.distance_mm) best = {q, e.normalized(), (q - p).norm()};
  }
  return best;
}

// the phantom's lumen as a VesselModel, the centreline paths the scripts read, and the sheath
struct Scene {
  Phantom phantom;
  VesselModel vessel;
  std::vector<Vector3d> iliac;  // right common iliac, from the femoral end towards the aorta
  std::vector<Vector3d> aorta;  // abdominal aorta, from the bifurcation up to the hiatus
  std::vector<Vector3d> left_renal;
  Sheath sheath;
  double sheath_to_aortic_inlet_mm = 0;  // along the centreline
  double build_s = 0;

  Vector3d landmark(const std::string& name) const {
    for (const Landmark& l : phantom.landmarks)
      if (l.name == name) return l.position_mm;
    ADD_FAILURE() << "no landmark " << name;
    return Vector3d::Zero();
  }
  std::vector<Vector3d> branch(const std::string& name) const {
    std::vector<Vector3d> out;
    for (const Centreline::Branch& b : phantom.centreline.branches)
      if (b.name == name)
        for (int32_t id : b.nodes) out.push_back(phantom.centreline.nodes[static_cast<size_t>(id)].position_mm);
    return out;
  }
};

// the aorto-iliac phantom at 1 mm on a box just holding the vessels (140 x 80 x 300 voxels,
// centred on the body like the full 200 x 200 x 300 grid), its signed distance and the sheath
// 8 mm in from the right femoral end, along the iliac centreline towards the aorta
const Scene& scene() {
  static const Scene s = [] {
    const auto t0 = std::chrono::steady_clock::now();
    Scene sc;
    PhantomOptions po;
    po.anatomy = "aorto-iliac";
    po.size = {140, 80, 300};
    po.spacing_mm = Vector3d(1.0, 1.0, 1.0);
    po.noise_hu = 0.0;
    sc.phantom = make_phantom(po);
    sc.vessel = vessel_model_from_sdf(lumen_signed_distance_mm(sc.phantom.lumen));
    sc.iliac = sc.branch("right_common_iliac");
    std::reverse(sc.iliac.begin(), sc.iliac.end());
    // the aorta's runs between its junctions all carry its name; it descends monotonically from
    // the hiatus, so its nodes ordered by height join the runs from the bifurcation upwards
    std::vector<Vector3d> aorta = sc.branch("aorta");
    std::sort(aorta.begin(), aorta.end(), [](const Vector3d& a, const Vector3d& b) { return a.z() < b.z(); });
    aorta.erase(std::unique(aorta.begin(), aorta.end()), aorta.end());
    sc.aorta = aorta;
    sc.left_renal = sc.branch("left_renal");
    const double in_mm = 8.0;
    const PolyPoint at = along(sc.iliac, in_mm);
    sc.sheath.point_mm = at.p;
    // the direction of the centreline's chord over the next 10 mm
    sc.sheath.direction = (along(sc.iliac, in_mm + 10.0).p - at.p).normalized();
    // roll 0: the tip bends posteriorly, where no branch leaves the aorta, so the wire passes
    // the renal arteries until it is turned towards one
    sc.sheath.bend_towards = Vector3d(0, 1, 0);
    sc.sheath_to_aortic_inlet_mm = length_of(sc.iliac) - in_mm + length_of(sc.aorta);
    sc.build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return sc;
  }();
  return s;
}

// the shipped 5F Cobra (rod 0) holding the glidewire (rod 1), both cut as glidewire_model's
InstrumentModel cobra_over_glidewire_model(const Scene& sc) {
  const InstrumentSpec wire = read_instrument(test::source_dir() / "scenarios" / "instruments" / "glidewire-035-angled.json");
  const InstrumentSpec cobra = read_instrument(test::source_dir() / "scenarios" / "instruments" / "cobra-c2-5f.json");
  InstrumentModel m;
  RodDiscretisation d;
  d.fine_length_mm = 60.0;
  d.proximal_element_mm = 3.0;
  d.max_nodes = 250;
  m.rods.push_back(make_rod_model(cobra, sc.sheath, d));
  m.rods.push_back(make_rod_model(wire, sc.sheath, d));
  run_inside(m, 1, 0);
  return m;
}

InstrumentModel glidewire_model(const Scene& sc) {
  const InstrumentSpec wire =
      read_instrument(test::source_dir() / "scenarios" / "instruments" / "glidewire-035-angled.json");
  InstrumentModel m;
  RodDiscretisation d;  // 1 mm over the distal 60 mm, 3 mm beyond
  d.fine_length_mm = 60.0;
  d.proximal_element_mm = 3.0;
  d.max_nodes = 250;  // up to about 620 mm inserted
  m.rods.push_back(make_rod_model(wire, sc.sheath, d));
  return m;
}

// the largest signed distance (mm, > 0 outside) of any simulated node of rod r; no allocation
double worst_outside_mm(const VesselModel& vessel, const SimState& st, int r = 0) {
  const RodState& rs = st.rods[static_cast<size_t>(r)];
  double worst = -std::numeric_limits<double>::infinity();
  for (int i = 0; i + 1 < rs.n; ++i) worst = std::max(worst, vessel.sdf_mm(rs.q.segment<3>(4 * i)));
  return worst;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// a soak's simulated seconds: VASCULAB_SOAK_SECONDS when set (make soak: 600), else `fallback`
double soak_seconds(double fallback) {
  const char* e = std::getenv("VASCULAB_SOAK_SECONDS");
  return e ? std::atof(e) : fallback;
}

// the p-th percentile (0..100) of the values (sorted in place)
double percentile(std::vector<double>& v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p / 100.0 * static_cast<double>(v.size())))];
}

TEST(Navigation, ThePhantomSceneHasTheSheathInsideTheIliacPointingUpIt) {
  const Scene& sc = scene();
  ASSERT_TRUE(sc.vessel.has_lumen());
  ASSERT_GE(sc.iliac.size(), 2u);
  ASSERT_GE(sc.aorta.size(), 2u);
  // the landmark is the iliac's end; the sheath sits inside, well away from the wall
  EXPECT_NEAR((sc.iliac.front() - sc.landmark("right_femoral_access")).norm(), 0.0, 1e-9);
  EXPECT_LT(sc.vessel.sdf_mm(sc.sheath.point_mm), -3.0);
  // pointing up the iliac (cranially, towards the midline)
  EXPECT_GT(sc.sheath.direction.z(), 0.9);
  EXPECT_GT(sc.sheath.direction.x(), 0.0);
  // a straight 20 mm of wire from the sheath stays inside
  for (double s = 0; s <= 20.0; s += 1.0) EXPECT_LT(sc.vessel.sdf_mm(sc.sheath.point_mm + s * sc.sheath.direction), -2.0);
  if (tracing()) std::printf("scene built in %.2f s; sheath to aortic inlet %.1f mm\n", sc.build_s, sc.sheath_to_aortic_inlet_mm);
}

TEST(Navigation, AngledWireReachesTheLeftRenalTargetByRotation) {
  const Scene& sc = scene();
  const InstrumentModel m = glidewire_model(sc);
  SimState st = init_state(m, {20.0});
  const Vector3d ostium = sc.landmark("left_renal_ostium"), target = sc.landmark("left_renal_target");
  Inputs in;
  in.instruments.resize(1);
  InstrumentInput& u = in.instruments[0];
  u.depth_mode = InstrumentInput::Mode::kVelocity;
  u.roll_mode = InstrumentInput::Mode::kVelocity;

  // the script: what a trainee does watching the tip. Advance with the tip turned away
  // (posteriorly) past the renal arteries; turn it towards the left renal ostium; pull back
  // below the ostium holding that direction, then advance holding it until the tip enters the
  // artery, and on until it reaches the target. A miss (the tip back above the ostium without
  // entering) starts the turn again.
  enum class Phase { kAdvance, kRotate, kPullBack, kSelect, kDone };
  const char* names[] = {"advance", "rotate", "pullback", "select", "done"};
  Phase phase = Phase::kAdvance;
  const double time_limit_s = 40.0;
  const int max_steps = static_cast<int>(time_limit_s / m.solver.dt_s);
  double worst = -1e9, reached_s = -1, entered_s = -1, max_residual_N = 0;
  int attempts = 0;
  const auto t0 = std::chrono::steady_clock::now();
  int aligned_steps = 0;
  // from the angiogram: the side of the aorta the ostium opens on (from the aortic axis at the
  // ostium's height) and the renal artery's initial direction
  const Vector3d towards = (ostium - nearest_on(sc.aorta, ostium).point).normalized();
  const Vector3d renal_dir = (target - ostium).normalized();
  auto in_renal = [&](const Vector3d& p) { return (p - ostium).dot(renal_dir) > 2.0 && nearest_on(sc.left_renal, p).distance_mm < 2.5; };
  for (int k = 0; k < max_steps && phase != Phase::kDone; ++k) {
    const RodState& rs = st.rods[0];
    const Vector3d tip = rs.tip_mm, dir = rs.tip_direction;
    // the tip's side seen down the aorta: its direction less the aortic axis' component
    const Vector3d axis = nearest_on(sc.aorta, tip).tangent;
    const Vector3d side = dir - dir.dot(axis) * axis, want = towards - towards.dot(axis) * axis;
    const double err = std::atan2(side.cross(want).dot(axis), side.dot(want));  // > 0: turn right-handed about the axis
    const Phase before = phase;
    // hold the tip's side on the ostium's: a roll rate proportional to the angle left
    const double hold = std::clamp(4.0 * err, -3.0, 3.0);
    switch (phase) {
      case Phase::kAdvance:
        u.depth_speed_mm_per_s = 40.0;
        u.roll_speed_rad_per_s = 0.0;
        if (tip.z() > ostium.z() + 12.0) phase = Phase::kRotate;
        break;
      case Phase::kRotate:
        u.depth_speed_mm_per_s = 0.0;
        u.roll_speed_rad_per_s = hold;
        aligned_steps = std::abs(err) < 0.3 && side.norm() > 0.3 ? aligned_steps + 1 : 0;
        if (aligned_steps > 100) phase = Phase::kPullBack, ++attempts;
        break;
      case Phase::kPullBack:
        u.depth_speed_mm_per_s = -10.0;
        u.roll_speed_rad_per_s = hold;
        if (in_renal(tip)) phase = Phase::kSelect;
        if (tip.z() < ostium.z() - 8.0) phase = Phase::kSelect;
        break;
      case Phase::kSelect:
        u.depth_speed_mm_per_s = 20.0;
        if (in_renal(tip)) {
          if (entered_s < 0) entered_s = st.time_s;
          u.roll_speed_rad_per_s = 0.0;
        } else {
          u.roll_speed_rad_per_s = hold;
        }
        if ((tip - target).norm() < 3.0) phase = Phase::kDone, reached_s = st.time_s;
        if (tip.z() > ostium.z() + 12.0) phase = Phase::kRotate, entered_s = -1;  // missed: turn again
        break;
      case Phase::kDone: break;
    }
    if (tracing() && (phase != before || k % 500 == 0))
      std::printf("t %6.3f %-7s depth %6.1f roll %6.2f tip (%6.1f %6.1f %6.1f) dir (%5.2f %5.2f %5.2f) err %5.2f outside %5.2f contacts %d fail %lld\n",
                  st.time_s, names[static_cast<int>(phase)], rs.depth_mm, rs.roll_rad, tip.x(), tip.y(), tip.z(), dir.x(),
                  dir.y(), dir.z(), err, worst, st.stats.contacts, static_cast<long long>(st.stats.solver_failures));
    if (phase == Phase::kDone) break;
    step(m, sc.vessel, in, st);
    worst = std::max(worst, worst_outside_mm(sc.vessel, st));
    max_residual_N = std::max(max_residual_N, st.stats.residual_N);
  }
  const double wall_s = seconds_since(t0);
  std::printf("navigation: reached %s at t = %.3f s (simulated; entered the renal at %.3f s, %d attempt(s)), depth %.1f mm, "
              "%lld steps in %.1f s, worst node outside %.3f mm, unconverged steps %lld (largest residual %.3g N)\n",
              phase == Phase::kDone ? "the target" : "NOT the target", reached_s, entered_s, attempts, st.rods[0].depth_mm,
              static_cast<long long>(st.steps), wall_s, worst, static_cast<long long>(st.stats.unconverged_steps),
              max_residual_N);
  EXPECT_EQ(phase, Phase::kDone) << "stopped in phase " << names[static_cast<int>(phase)] << " after " << time_limit_s << " s";
  // selected by rotation: the wire was turned well away from its posterior start
  EXPECT_GE(attempts, 1);
  EXPECT_GT(std::abs(st.rods[0].roll_rad), 0.5);
  EXPECT_LT((st.rods[0].tip_mm - target).norm(), 3.0);
  EXPECT_EQ(st.stats.solver_failures, 0);
  EXPECT_LE(worst, kMaxOutsideMm);
}

// the control: the same wire pushed as deep without turning it passes the renal arteries and
// stays in the aorta, so it is the rotation that selects the branch
TEST(Navigation, WithoutRotationTheAngledWirePassesTheRenalArteries) {
  const Scene& sc = scene();
  const InstrumentModel m = glidewire_model(sc);
  SimState st = init_state(m, {20.0});
  const Vector3d ostium = sc.landmark("left_renal_ostium"), target = sc.landmark("left_renal_target");
  Inputs in;
  in.instruments.resize(1);
  in.instruments[0].depth_mode = InstrumentInput::Mode::kVelocity;
  in.instruments[0].depth_speed_mm_per_s = 40.0;
  in.instruments[0].roll_mode = InstrumentInput::Mode::kPosition;  // roll held at 0
  double worst = -1e9, closest_mm = 1e9;
  while (st.rods[0].depth_mm < 272.0) {
    step(m, sc.vessel, in, st);
    worst = std::max(worst, worst_outside_mm(sc.vessel, st));
    closest_mm = std::min(closest_mm, (st.rods[0].tip_mm - target).norm());
  }
  const Vector3d tip = st.rods[0].tip_mm;
  EXPECT_GT(tip.z(), ostium.z() + 20.0) << "tip at " << tip.transpose();
  EXPECT_LT(nearest_on(sc.aorta, tip).distance_mm, 10.0) << "tip at " << tip.transpose();
  EXPECT_GT(closest_mm, 20.0);
  EXPECT_EQ(st.stats.solver_failures, 0);
  EXPECT_LE(worst, kMaxOutsideMm);
}

// the centreline path from the sheath up the right iliac and the aorta to the left renal ostium's
// height, then out along the left renal artery to its target; `ostium_at_mm` returns the arc
// length at which it leaves the aorta
std::vector<Vector3d> path_to_left_renal(const Scene& sc, double& ostium_at_mm) {
  std::vector<Vector3d> path{sc.sheath.point_mm};
  double s = 0.0;
  for (const Vector3d& p : sc.iliac)
    if ((p - sc.iliac.front()).norm() > 8.0 + 1.0 && (p - sc.sheath.point_mm).dot(sc.sheath.direction) > 0.0) path.push_back(p);
  const Vector3d ostium = sc.landmark("left_renal_ostium");
  const Vector3d renal_root = nearest_on(sc.aorta, ostium).point;
  for (const Vector3d& p : sc.aorta)
    if (p.z() > path.back().z() + 0.5 && p.z() < renal_root.z()) path.push_back(p);
  path.push_back(renal_root);
  for (size_t k = 1; k < path.size(); ++k) s += (path[k] - path[k - 1]).norm();
  ostium_at_mm = s;
  std::vector<Vector3d> renal = sc.left_renal;
  if ((renal.front() - ostium).norm() > (renal.back() - ostium).norm()) std::reverse(renal.begin(), renal.end());
  const Vector3d target = sc.landmark("left_renal_target");
  for (const Vector3d& p : renal) {
    if ((p - renal_root).norm() < 1.0) continue;
    path.push_back(p);
    if ((p - target).norm() < 1.0) break;
  }
  return path;
}

// a coaxial pair in the phantom: the glidewire lies along the centreline into the left renal
// artery (placed there, as after the navigation above), and the 5F Cobra catheter is advanced over
// it from the sheath into the artery, the wire held; the catheter follows the wire into the branch,
// neither leaves the lumen, and the wire stays where it is
TEST(Navigation, ACatheterAdvancedOverTheWireFollowsItIntoTheLeftRenal) {
  const Scene& sc = scene();
  const InstrumentModel m = cobra_over_glidewire_model(sc);
  double ostium_at = 0.0;
  const std::vector<Vector3d> path = path_to_left_renal(sc, ostium_at);
  const double wire_depth = length_of(path) - 0.5;
  SimState st = init_state(m, {20.0, wire_depth});
  place_rod_along(m, st, 0, path);
  place_rod_along(m, st, 1, path);
  const Vector3d ostium = sc.landmark("left_renal_ostium"), target = sc.landmark("left_renal_target");
  const Vector3d renal_dir = (target - ostium).normalized();
  Inputs in;
  in.instruments.resize(2);
  in.instruments[0].depth_mm = 20.0;
  in.instruments[1].depth_mm = wire_depth;
  double worst = -1e9;
  for (int k = 0; k < 300; ++k) step(m, sc.vessel, in, st);
  const Vector3d wire_tip = st.rods[1].tip_mm;
  // advance the catheter at 30 mm/s until its tip is 15 mm into the artery
  in.instruments[0].depth_mode = InstrumentInput::Mode::kVelocity;
  in.instruments[0].depth_speed_mm_per_s = 30.0;
  const auto t0 = std::chrono::steady_clock::now();
  int64_t k = 0;
  std::vector<double> residuals;
  residuals.reserve(20000);
  for (; st.rods[0].depth_mm < ostium_at + 15.0 && k < 20000; ++k) {
    step(m, sc.vessel, in, st);
    residuals.push_back(st.stats.residual_N);
    if (k % 10 == 0) {
      const double w0 = worst_outside_mm(sc.vessel, st, 0), w1 = worst_outside_mm(sc.vessel, st, 1);
      if (tracing() && (std::max(w0, w1) > worst + 0.05 || k % 500 == 0))
        std::printf("t %.3f cath depth %.1f w0 %.3f w1 %.3f resid %.3g its %d wall contacts %d coax %d\n", st.time_s, st.rods[0].depth_mm, w0, w1,
                    st.stats.residual_N, st.stats.newton_iterations, st.stats.contacts, st.stats.coaxial_contacts);
      worst = std::max({worst, w0, w1});
    }
    ASSERT_EQ(st.stats.solver_failures, 0) << "at t = " << st.time_s << " s";
  }
  const Vector3d tip = st.rods[0].tip_mm;
  std::printf("catheter over wire: %lld steps in %.1f s, catheter depth %.1f mm (ostium at %.1f), tip %.1f mm into the artery, "
              "%.2f mm from its centreline; wire tip moved %.2f mm; worst node outside %.3f mm; unconverged rod-steps %lld "
              "(residual median %.3g, p99 %.3g N)\n",
              static_cast<long long>(k), seconds_since(t0), st.rods[0].depth_mm, ostium_at, (tip - ostium).dot(renal_dir),
              nearest_on(sc.left_renal, tip).distance_mm, (st.rods[1].tip_mm - wire_tip).norm(), worst,
              static_cast<long long>(st.stats.unconverged_steps), percentile(residuals, 50), percentile(residuals, 99));
  EXPECT_GT((tip - ostium).dot(renal_dir), 5.0);
  EXPECT_LT(nearest_on(sc.left_renal, tip).distance_mm, 2.5);
  EXPECT_LT((st.rods[1].tip_mm - wire_tip).norm(), 3.0);
  EXPECT_LE(worst, kMaxOutsideMm);
}

TEST(Navigation, RandomInputSoakStaysInsideTheLumen) {
  const Scene& sc = scene();
  const double seconds = soak_seconds(60.0);
  ASSERT_GT(seconds, 0.0) << "VASCULAB_SOAK_SECONDS must be a positive number of seconds";
  const InstrumentModel m = glidewire_model(sc);
  const double min_depth = 20.0;
  // keep the tip 20 mm short of the aorta's top
  const double max_depth = sc.sheath_to_aortic_inlet_mm - 20.0;
  SimState st = init_state(m, {min_depth});
  Inputs in;
  in.instruments.resize(1);
  InstrumentInput& u = in.instruments[0];
  u.depth_mode = InstrumentInput::Mode::kVelocity;
  u.roll_mode = InstrumentInput::Mode::kVelocity;
  // the operator: heads for a random depth in [min, max] at a random speed (up to 50 mm/s, in
  // velocity mode), picking the next when it gets there, and twists at a random rate (up to
  // 6 rad/s either way) changed every 50 to 500 ms
  std::mt19937_64 rng(20261214);
  std::uniform_real_distribution<double> goal(min_depth, max_depth), speed(2.0, 50.0), roll_rate(-6.0, 6.0), hold(0.05, 0.5);
  const int64_t steps = static_cast<int64_t>(std::llround(seconds / m.solver.dt_s));
  double goal_mm = goal(rng), speed_mm_per_s = speed(rng), next_twist_s = 0;
  double worst = -1e9, worst_at_s = 0, max_depth_seen = 0, max_residual_N = 0;
  int64_t checks = 0, goals = 0;
  std::vector<double> residuals;
  residuals.reserve(static_cast<size_t>(steps));
  const auto t0 = std::chrono::steady_clock::now();
  for (int64_t k = 0; k < steps; ++k) {
    const double depth = st.rods[0].depth_mm;
    if (std::abs(depth - goal_mm) < 1.0) goal_mm = goal(rng), speed_mm_per_s = speed(rng), ++goals;
    u.depth_speed_mm_per_s = std::copysign(speed_mm_per_s, goal_mm - depth);
    if (st.time_s >= next_twist_s) u.roll_speed_rad_per_s = roll_rate(rng), next_twist_s = st.time_s + hold(rng);
    step(m, sc.vessel, in, st);
    max_depth_seen = std::max(max_depth_seen, st.rods[0].depth_mm);
    max_residual_N = std::max(max_residual_N, st.stats.residual_N);
    residuals.push_back(st.stats.residual_N);
    if (k % 10 == 0) {
      const double w = worst_outside_mm(sc.vessel, st);
      ++checks;
      if (w > worst) worst = w, worst_at_s = st.time_s;
      ASSERT_LE(w, kMaxOutsideMm) << "at t = " << st.time_s << " s, depth " << st.rods[0].depth_mm << " mm, roll "
                                  << st.rods[0].roll_rad << " rad";
      ASSERT_EQ(st.stats.solver_failures, 0) << "at t = " << st.time_s << " s";
    }
    if (tracing() && k % 5000 == 0)
      std::printf("t %7.2f depth %6.1f roll %7.2f tip (%6.1f %6.1f %6.1f) worst %5.2f contacts %d unconverged %lld\n",
                  st.time_s, st.rods[0].depth_mm, st.rods[0].roll_rad, st.rods[0].tip_mm.x(), st.rods[0].tip_mm.y(),
                  st.rods[0].tip_mm.z(), worst, st.stats.contacts, static_cast<long long>(st.stats.unconverged_steps));
  }
  std::printf("soak: %.0f s simulated (%lld steps) in %.1f s, %lld checks, worst node outside %.3f mm at t = %.2f s, "
              "%lld depth goals reached, deepest %.1f mm (limit %.1f), unconverged steps %lld (residual median %.3g, p99 %.3g, "
              "largest %.3g N), rate-limited %lld\n",
              seconds, static_cast<long long>(steps), seconds_since(t0), static_cast<long long>(checks), worst, worst_at_s,
              static_cast<long long>(goals), max_depth_seen, max_depth, static_cast<long long>(st.stats.unconverged_steps),
              percentile(residuals, 50), percentile(residuals, 99), max_residual_N, static_cast<long long>(st.stats.rate_limited_steps));
  EXPECT_EQ(st.stats.solver_failures, 0);
  EXPECT_EQ(st.stats.pool_full_steps, 0);
  EXPECT_LE(worst, kMaxOutsideMm);
}

// the random operator for a coaxial pair: the 5F Cobra and the glidewire inside it from the
// femoral sheath, each heading for random depths (the wire's within 30 mm behind to 60 mm ahead
// of the catheter's tip) at random speeds, both twisted at random rates; for 20 s
// (VASCULAB_SOAK_SECONDS, as the wire's soak) no node of either leaves the lumen by more than 0.2 mm
TEST(Navigation, CoaxialRandomInputSoakStaysInsideTheLumen) {
  const Scene& sc = scene();
  const double seconds = soak_seconds(20.0);
  ASSERT_GT(seconds, 0.0) << "VASCULAB_SOAK_SECONDS must be a positive number of seconds";
  const InstrumentModel m = cobra_over_glidewire_model(sc);
  const double min_depth = 20.0, max_depth = sc.sheath_to_aortic_inlet_mm - 20.0;
  SimState st = init_state(m, {min_depth, min_depth + 10.0});
  // both start along the iliac's centreline (the Cobra's rest curve would cross the iliac's wall)
  double ostium_at = 0.0;
  const std::vector<Vector3d> path = path_to_left_renal(sc, ostium_at);
  place_rod_along(m, st, 0, path);
  place_rod_along(m, st, 1, path);
  Inputs in;
  in.instruments.resize(2);
  for (InstrumentInput& u : in.instruments) u.depth_mode = u.roll_mode = InstrumentInput::Mode::kVelocity;
  std::mt19937_64 rng(20261222);
  std::uniform_real_distribution<double> unit(0.0, 1.0), speed(2.0, 40.0), roll_rate(-6.0, 6.0), hold(0.05, 0.5);
  const int64_t steps = static_cast<int64_t>(std::llround(seconds / m.solver.dt_s));
  double goal[2] = {min_depth, min_depth}, v[2] = {10.0, 10.0}, next_twist_s = 0.0;
  auto pick = [&](int r) {
    const double cath = st.rods[0].depth_mm;
    goal[r] = r == 0 ? min_depth + unit(rng) * (max_depth - 60.0 - min_depth)
                     : std::clamp(cath - 30.0 + unit(rng) * 90.0, min_depth, max_depth);
    v[r] = speed(rng);
  };
  pick(0);
  pick(1);
  double worst = -1e9, max_residual_N = 0.0;
  int64_t goals = 0;
  std::vector<double> residuals;
  residuals.reserve(static_cast<size_t>(steps));
  const auto t0 = std::chrono::steady_clock::now();
  for (int64_t k = 0; k < steps; ++k) {
    for (int r = 0; r < 2; ++r) {
      const double depth = st.rods[r].depth_mm;
      if (std::abs(depth - goal[r]) < 1.0) pick(r), ++goals;
      in.instruments[r].depth_speed_mm_per_s = std::copysign(v[r], goal[r] - depth);
    }
    if (st.time_s >= next_twist_s) {
      in.instruments[1].roll_speed_rad_per_s = roll_rate(rng);
      in.instruments[0].roll_speed_rad_per_s = 0.5 * roll_rate(rng);
      next_twist_s = st.time_s + hold(rng);
    }
    step(m, sc.vessel, in, st);
    max_residual_N = std::max(max_residual_N, st.stats.residual_N);
    residuals.push_back(st.stats.residual_N);
    if (k % 10 == 0) {
      const double w = std::max(worst_outside_mm(sc.vessel, st, 0), worst_outside_mm(sc.vessel, st, 1));
      worst = std::max(worst, w);
      ASSERT_LE(w, kMaxOutsideMm) << "at t = " << st.time_s << " s, depths " << st.rods[0].depth_mm << " and " << st.rods[1].depth_mm << " mm";
      ASSERT_EQ(st.stats.solver_failures, 0) << "at t = " << st.time_s << " s";
    }
  }
  std::printf("coaxial soak: %.0f s simulated (%lld steps) in %.1f s, worst node outside %.3f mm, %lld depth goals reached, "
              "unconverged rod-steps %lld (residual median %.3g, p99 %.3g, largest %.3g N), Gauss-Seidel fallback steps %lld\n",
              seconds, static_cast<long long>(steps), seconds_since(t0), worst, static_cast<long long>(goals),
              static_cast<long long>(st.stats.unconverged_steps), percentile(residuals, 50), percentile(residuals, 99), max_residual_N,
              static_cast<long long>(st.stats.coaxial_fallback_steps));
  EXPECT_EQ(st.stats.solver_failures, 0);
  EXPECT_LE(worst, kMaxOutsideMm);
  EXPECT_GT(goals, 4);
}

}  // namespace
}  // namespace vasculab
