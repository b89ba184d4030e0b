// catheter.cpp: insertion and removal at the sheath, roll sign, friction against a flat wall
// (mu N exactly, stick below the static limit), energy in undamped free motion, determinism and
// exact save/restore, a soft tip pushed into a blind end (inside the lumen; the trust step),
// exact-surface contact and a jump in the wall's gap, and refusals. The verification scenes are
// in verify_physics_test.cpp.
#include "vasculab/simulator/catheter.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>
#include <cstring>

#include "malloc_count.h"
#include "test_support.h"
#include "test_scenes.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/bundle.h"
#include "vasculab/simulator/verify_physics.h"

namespace vasculab {
namespace {

using Eigen::Vector3d;
constexpr double kPi = 3.14159265358979323846;

InstrumentModel free_model(const InstrumentSpec& spec, double element = 1.0) {
  InstrumentModel m;
  Sheath sh;
  sh.point_mm = Vector3d(10, -20, 30);
  sh.direction = Vector3d(1, 0, 0);
  sh.bend_towards = Vector3d(0, 1, 0);
  RodDiscretisation d;
  d.tip_element_mm = element;
  d.fine_length_mm = 120.0;
  d.proximal_element_mm = 2.0 * element;
  m.rods.push_back(make_rod_model(spec, sh, d));
  m.contact.enabled = false;
  return m;
}

TEST(Catheter, InsertionAddsNodesAtTheSheathAndTheTipAdvancesByTheDepth) {
  const InstrumentModel m = free_model(uniform_instrument(300, 20, 15));
  SimState st = init_state(m, {5.0});
  const int n0 = st.rods[0].n;
  Inputs in;
  in.instruments.resize(1);
  in.instruments[0].depth_mode = InstrumentInput::Mode::kVelocity;
  in.instruments[0].depth_speed_mm_per_s = 100.0;
  for (int s = 0; s < 800; ++s) step(m, VesselModel(), in, st);  // 0.8 s: 80 mm more
  const RodState& rs = st.rods[0];
  EXPECT_NEAR(rs.depth_mm, 85.0, 1e-9);
  // 60 mm at 1 mm, then 2 mm elements; the sheath and ghost nodes besides
  EXPECT_GT(rs.n, n0 + 60);
  EXPECT_EQ(rs.node_s_mm[rs.n - 2], rs.depth_mm);
  for (int i = 0; i + 3 < rs.n; ++i) EXPECT_GT(rs.node_s_mm[i + 1], rs.node_s_mm[i]);
  // a straight instrument stays on the insertion axis, its tip at the depth
  const Vector3d tip_expected = m.rods[0].sheath.point_mm + 85.0 * Vector3d(1, 0, 0);
  EXPECT_NEAR((rs.tip_mm - tip_expected).norm(), 0.0, 1e-3);
  EXPECT_NEAR(rs.tip_direction.dot(Vector3d(1, 0, 0)), 1.0, 1e-9);
  // pulled back: the nodes leave again
  in.instruments[0].depth_speed_mm_per_s = -100.0;
  for (int s = 0; s < 700; ++s) step(m, VesselModel(), in, st);
  EXPECT_NEAR(st.rods[0].depth_mm, 15.0, 1e-9);
  EXPECT_LT(st.rods[0].n, n0 + 15);
  EXPECT_NEAR((st.rods[0].tip_mm - (m.rods[0].sheath.point_mm + 15.0 * Vector3d(1, 0, 0))).norm(), 0.0, 1e-3);
  EXPECT_EQ(st.stats.solver_failures, 0);
}

TEST(Catheter, PositiveRollTurnsTheBentTipClockwiseSeenFromTheOperator) {
  // an angled tip bends towards +y at roll 0; seen by the operator looking along +x, a clockwise
  // (right-handed about +x) quarter turn takes +y to +z
  const InstrumentModel m = free_model(uniform_instrument(300, 5, 4, 0.9, 2e-3, 1e-6, "none", 60.0, 10.0));
  SimState st = init_state(m, {40.0});
  Inputs in;
  in.instruments.resize(1);
  in.instruments[0].depth_mm = 40.0;
  for (int s = 0; s < 50; ++s) step(m, VesselModel(), in, st);
  const Vector3d off0 = st.rods[0].tip_mm - m.rods[0].sheath.point_mm;
  // the 60 degree arc over the distal 10 mm puts the tip R (1 - cos 60) to the side
  const double R = 10.0 / (kPi / 3.0);
  EXPECT_NEAR(off0.y(), R * (1.0 - std::cos(kPi / 3.0)), 0.05);
  EXPECT_NEAR(off0.z(), 0.0, 1e-6);
  in.instruments[0].roll_rad = kPi / 2;
  for (int s = 0; s < 400; ++s) step(m, VesselModel(), in, st);
  const Vector3d off1 = st.rods[0].tip_mm - m.rods[0].sheath.point_mm;
  EXPECT_NEAR(off1.y(), 0.0, 0.05 * off0.y());
  EXPECT_NEAR(off1.z(), off0.y(), 0.05 * off0.y());
  EXPECT_NEAR(st.rods[0].roll_rad, kPi / 2, 1e-12);
}

TEST(Catheter, SlidingOnAFlatWallCostsMuTimesTheNormalForceAndBelowTheStaticLimitItSticks) {
  const VesselModel floor = test::floor_at_minus_one();
  InstrumentModel m;
  Sheath sh;
  sh.direction = Vector3d(1, 0, 0);
  sh.bend_towards = Vector3d(0, 1, 0);
  RodDiscretisation d;
  d.fine_length_mm = 100;
  m.rods.push_back(make_rod_model(uniform_instrument(100, 2.0, 2.0, 0.5, 1e-3, 1e-6, "ptfe"), sh, d));
  const int ptfe = static_cast<int>(Coating::kPtfe);
  m.contact.mu_static[ptfe] = 0.3;
  m.contact.mu_kinetic[ptfe] = 0.2;
  m.solver.quasi_static = true;
  m.solver.max_newton_iterations = 20;
  m.solver.force_tolerance_N = 1e-8;
  SimState st = init_state(m, {20.0});
  Inputs in;
  in.instruments.resize(1);
  in.instruments[0].depth_mm = 20.0;
  in.instruments[0].tip_force_N = Vector3d(0, 0, -0.1);  // presses the tip on the floor
  for (int s = 0; s < 100; ++s) step(m, floor, in, st);
  ASSERT_GE(st.contact_count, 1);
  EXPECT_NEAR(st.rods[0].tip_mm.z(), -1.0 + 0.25, 1e-3);  // resting on the floor (radius 0.25)
  // sliding both ways: the proximal force is mu_k times the wall's normal force, and resists
  in.instruments[0].depth_mode = InstrumentInput::Mode::kVelocity;
  for (double v : {-20.0, 20.0}) {
    in.instruments[0].depth_speed_mm_per_s = v;
    for (int s = 0; s < 200; ++s) step(m, floor, in, st);
    double normal = 0.0, friction_x = 0.0;
    for (int c = 0; c < st.contact_count; ++c) {
      normal += st.contacts[c].normal_force_N;
      friction_x += st.contacts[c].friction_force_N.x();
      EXPECT_TRUE(st.contacts[c].sliding);
    }
    EXPECT_NEAR(normal, 0.1, 0.005);
    EXPECT_NEAR(st.rods[0].axial_force_N, std::copysign(0.2 * normal, v), 1e-3 * normal);
    EXPECT_NEAR(friction_x, -std::copysign(0.2 * normal, v), 1e-3 * normal);
  }
  // stopped, then pushed sideways below the static limit: the contacts stick where they are
  in.instruments[0].depth_speed_mm_per_s = 0.0;
  for (int s = 0; s < 20; ++s) step(m, floor, in, st);
  std::vector<Vector3d> before;
  for (int c = 0; c < st.contact_count; ++c) before.push_back(st.contacts[c].point_mm);
  // with the 0.02 N axial friction it was left holding: |(0.02, 0.015)| = 0.025 < 0.3 * 0.1
  in.instruments[0].tip_force_N = Vector3d(0, 0.015, -0.1);
  for (int s = 0; s < 50; ++s) step(m, floor, in, st);
  ASSERT_EQ(static_cast<size_t>(st.contact_count), before.size());
  for (int c = 0; c < st.contact_count; ++c) {
    EXPECT_FALSE(st.contacts[c].sliding);
    EXPECT_LT((st.contacts[c].point_mm - before[c]).norm(), 1e-3);
  }
  // above it (and above 0.2 * 0.1 kinetic), the contacts slide away sideways
  // (until the rod's own bending takes the load and it sticks again)
  in.instruments[0].tip_force_N = Vector3d(0, 0.05, -0.1);
  bool any_sliding = false;
  for (int s = 0; s < 50; ++s) {
    step(m, floor, in, st);
    for (int c = 0; c < st.contact_count; ++c) any_sliding |= st.contacts[c].sliding;
  }
  EXPECT_TRUE(any_sliding);
  EXPECT_GT(st.rods[0].tip_mm.y() - before[0].y(), 0.5);
}

// a 100 mm cantilever (EI 10 N mm^2, 0.01 g/mm, no fluid drag) for free-vibration tests: BDF2,
// full Newton steps; each section's internal damping tau_s
InstrumentModel vibration_model(double tau_s) {
  InstrumentSpec spec = uniform_instrument(300, 10.0, 8.0, 0.9, 0.01, 0.0);
  for (InstrumentSection& sec : spec.sections) sec.internal_damping_s = tau_s;
  InstrumentModel m = free_model(spec, 1.0);
  m.solver.integrator = Integrator::kBdf2;
  m.solver.reuse_factorisation = false;
  m.solver.max_newton_iterations = 20;
  m.solver.force_tolerance_N = 1e-8;
  return m;
}

// its state bent at rest by a 1 mN tip load (quasi-static steps), and inputs that release it
SimState bent_and_released(const InstrumentModel& m, Inputs& in) {
  SimState st = init_state(m, {100.0});
  in.instruments.assign(1, InstrumentInput{});
  in.instruments[0].depth_mm = 100.0;
  in.instruments[0].tip_force_N = Vector3d(0, 0.001, 0);
  InstrumentModel qs = m;
  qs.solver.quasi_static = true;
  for (int s = 0; s < 10; ++s) step(qs, VesselModel(), in, st);
  in.instruments[0].tip_force_N.setZero();
  return st;
}

TEST(Catheter, UndampedFreeMotionKeepsItsEnergy) {
  // a cantilever bent by a tip load, released: BDF2 steps, no drag
  InstrumentModel m = vibration_model(0.0);
  m.solver.damping = false;
  Inputs in;
  SimState st = bent_and_released(m, in);
  const double e0 = rod_mechanical_energy(m, st, 0);
  ASSERT_GT(e0, 1e-4);
  double worst = 0.0, last = 0.0;
  for (int s = 0; s < 10000; ++s) {  // 10 s
    step(m, VesselModel(), in, st);
    last = rod_mechanical_energy(m, st, 0);
    worst = std::max(worst, std::abs(last - e0) / e0);
  }
  EXPECT_LT(worst, 0.01) << "energy drift over 10 s";
  EXPECT_LE(last, e0 * 1.01);
  EXPECT_EQ(st.stats.solver_failures, 0);
}

// the damping ratio of a released cantilever's free vibration (BDF2, no fluid drag), from the
// decay of its tip's successive peaks, and the angular frequency from their spacing
std::pair<double, double> free_vibration(double tau_s) {
  const InstrumentModel m = vibration_model(tau_s);
  Inputs in;
  SimState st = bent_and_released(m, in);
  const double y0 = m.rods[0].sheath.point_mm.y(), st0_y = st.rods[0].tip_mm.y() - y0;
  std::vector<double> y;
  for (int s = 0; s < 1300; ++s) {  // 2.3 periods
    step(m, VesselModel(), in, st);
    y.push_back(st.rods[0].tip_mm.y() - y0);
  }
  // released at rest from its largest deflection: the first peak is the start
  std::vector<std::pair<int, double>> peaks{{-1, st0_y}};
  for (size_t k = 1; k + 1 < y.size(); ++k)
    if (y[k] > 0.0 && y[k] > y[k - 1] && y[k] >= y[k + 1]) peaks.push_back({static_cast<int>(k), y[k]});
  EXPECT_GE(peaks.size(), 3u);
  if (peaks.size() < 3) return {0.0, 0.0};
  const double delta = std::log(peaks[0].second / peaks[2].second) / 2.0;
  const double period_s = (peaks[2].first - peaks[0].first) * m.solver.dt_s / 2.0;
  return {delta / std::sqrt(4.0 * kPi * kPi + delta * delta), 2.0 * kPi / period_s};
}

TEST(Catheter, InternalDampingGivesTheKelvinVoigtDampingRatio) {
  // stiffness-proportional damping tau K: mode 1 decays with zeta = omega tau / 2
  const auto [zeta0, omega0] = free_vibration(0.0);
  EXPECT_LT(zeta0, 0.003);  // the integrator's own damping
  EXPECT_NEAR(omega0, 3.516 * std::sqrt(10.0 / (1e-8 * std::pow(100.0, 4))), 0.03 * omega0);  // the cantilever's first mode
  const double tau = 0.009;
  const auto [zeta, omega] = free_vibration(tau);
  std::printf("free vibration: omega %.3f rad/s, zeta %.5f undamped, %.5f with tau %.3f s (omega tau / 2 = %.5f)\n", omega0, zeta0, zeta, tau,
              omega * tau / 2.0);
  // less the integrator's own share
  EXPECT_NEAR(zeta - zeta0, omega * tau / 2.0, 0.05 * omega * tau / 2.0) << "omega " << omega;
}

TEST(Catheter, SameInputsGiveBitIdenticalStatesAndACopyRestoresExactly) {
  const VesselModel floor = test::floor_at_minus_one();
  InstrumentModel m;
  Sheath sh;
  sh.direction = Vector3d(1, 0, -0.1);
  sh.bend_towards = Vector3d(0, 1, 0);
  m.rods.push_back(make_rod_model(uniform_instrument(300, 5, 4, 0.9, 2e-3, 1e-6, "hydrophilic", 45.0, 6.0), sh, {}));
  auto run = [&](SimState& st, int from, int to, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int s = 0; s < from; ++s) u(rng), u(rng);
    Inputs in;
    in.instruments.resize(1);
    in.instruments[0].depth_mode = InstrumentInput::Mode::kVelocity;
    in.instruments[0].roll_mode = InstrumentInput::Mode::kVelocity;
    for (int s = from; s < to; ++s) {
      in.instruments[0].depth_speed_mm_per_s = 30.0 * u(rng) + 10.0;
      in.instruments[0].roll_speed_rad_per_s = 5.0 * u(rng);
      step(m, floor, in, st);
    }
  };
  SimState a = init_state(m, {10.0}), b = init_state(m, {10.0});
  run(a, 0, 300, 42);
  const SimState saved = a;
  run(a, 300, 600, 42);
  run(b, 0, 600, 42);
  const int size = 4 * a.rods[0].n - 1;
  ASSERT_EQ(a.rods[0].n, b.rods[0].n);
  EXPECT_EQ(0, std::memcmp(a.rods[0].q.data(), b.rods[0].q.data(), sizeof(double) * size));
  EXPECT_GT(a.stats.contacts + a.stats.max_wall_force_N, -1.0);
  SimState c = saved;
  run(c, 300, 600, 42);
  EXPECT_EQ(0, std::memcmp(a.rods[0].q.data(), c.rods[0].q.data(), sizeof(double) * size));
  EXPECT_EQ(a.rods[0].axial_force_N, c.rods[0].axial_force_N);
}

// a closed straight tube (a capsule from x = -10 to x = 60, radius 2.5 mm) on a 0.25 mm grid
VesselModel blind_tube() {
  ImageGeometry g;
  g.size = {320, 32, 32};
  g.spacing_mm = Vector3d::Constant(0.25);
  g.origin_mm = Vector3d(-14, -3.875, -3.875);
  Image<float> sdf(g, 0.f);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const Vector3d p = g.origin_mm + 0.25 * Vector3d(double(i), double(j), double(k));
        const Vector3d a(std::clamp(p.x(), -10.0, 60.0), 0, 0);
        sdf.at(i, j, k) = float((p - a).norm() - 2.5);
      }
  return vessel_model_from_sdf(sdf);
}

// a wire with a 20 mm tip 10,000 times softer than its shaft (EI 0.02 against 200 N mm^2)
InstrumentSpec two_stiffness_wire() {
  const std::string json = R"({"format": "vasculab-instrument", "format_version": 1, "id": "two-stiffness",
    "name": "soft tip, stiff shaft", "kind": "guidewire", "total_length_mm": 400,
    "sections": [
      {"length_mm": 20, "ei_Nmm2": 0.02, "gj_Nmm2": 0.015, "mass_per_length_g_per_mm": 0.002, "internal_damping_s": 0,
       "fluid_drag_Ns_per_mm2": 1e-8, "outer_diameter_mm": 0.9, "inner_diameter_mm": 0, "radio_opaque": true, "coating": "none"},
      {"length_mm": 380, "ei_Nmm2": 200, "gj_Nmm2": 150, "mass_per_length_g_per_mm": 0.002, "internal_damping_s": 0,
       "fluid_drag_Ns_per_mm2": 1e-8, "outer_diameter_mm": 0.9, "inner_diameter_mm": 0, "radio_opaque": true, "coating": "none"}],
    "rest_shape": {"kind": "straight"}, "marker_bands": [], "axial": {"model": "inextensible"}, "source_notes": "test"})";
  return parse_instrument(json, "two-stiffness");
}

TEST(Catheter, AStiffShaftWithA10000TimesSofterTipPushedIntoABlindEndStaysStableAndInside) {
  const InstrumentSpec spec = two_stiffness_wire();
  const VesselModel tube = blind_tube();
  InstrumentModel m;
  Sheath sh;
  sh.point_mm = Vector3d(0, 0.3, 0);
  sh.direction = Vector3d(1, -0.01, 0.005);  // a little off the axis, as a real sheath is
  sh.bend_towards = Vector3d(0, 1, 0);
  m.rods.push_back(make_rod_model(spec, sh, {}));
  SimState st = init_state(m, {30.0});
  Inputs in;
  in.instruments.resize(1);
  in.instruments[0].depth_mode = InstrumentInput::Mode::kVelocity;
  in.instruments[0].depth_speed_mm_per_s = 50.0;
  double worst_outside = -1e9, largest_push = 0.0;
  for (int s = 0; s < 1400; ++s) {  // 30 mm to the end, then 40 mm more against it
    step(m, tube, in, st);
    const RodState& rs = st.rods[0];
    for (int i = 0; i + 2 < rs.n; ++i) worst_outside = std::max(worst_outside, tube.sdf_mm(rs.q.segment<3>(4 * i)));
    largest_push = std::max(largest_push, rs.axial_force_N);
  }
  EXPECT_EQ(st.stats.solver_failures, 0);
  EXPECT_LE(worst_outside, 0.2) << "a node left the lumen by " << worst_outside << " mm";
  std::printf("blind end: deepest node %.3f mm beyond the wall, largest push %.3f N, wall force %.3f N\n", worst_outside, largest_push,
              st.stats.max_wall_force_N);
  // the tip folds against the end and the stiff shaft buckles: the wire resists being pushed
  EXPECT_GT(largest_push, 0.05);
  EXPECT_GT(st.stats.max_wall_force_N, 0.0);
  EXPECT_LT((st.rods[0].tip_mm - Vector3d(60, 0, 0)).norm(), 60.0);
}

// the trust step (SolverOptions::trust_step_mm) in the blind end: the soft tip folds against the
// end while the shaft buckles, a soft mode whose Newton step is millimetres long; cut by the
// clearance of the points off the wall, such steps ended far out of balance. Re-solved with the
// shift, the steps' residual (the largest free force: the wall force left unbalanced) has a
// 95th percentile under a quarter of that without (measured: 51 N against 535 N at 50 mm/s)
TEST(Catheter, TheTrustStepKeepsASoftModeFromLeavingStepsOutOfBalance) {
  const InstrumentSpec spec = two_stiffness_wire();
  const VesselModel tube = blind_tube();
  auto residual_p95 = [&](double trust_step_mm) {
    InstrumentModel m;
    Sheath sh;
    sh.point_mm = Vector3d(0, 0.3, 0);
    sh.direction = Vector3d(1, -0.01, 0.005);
    sh.bend_towards = Vector3d(0, 1, 0);
    m.rods.push_back(make_rod_model(spec, sh, {}));
    m.solver.trust_step_mm = trust_step_mm;
    SimState st = init_state(m, {30.0});
    Inputs in;
    in.instruments.resize(1);
    in.instruments[0].depth_mode = InstrumentInput::Mode::kVelocity;
    in.instruments[0].depth_speed_mm_per_s = 50.0;
    std::vector<double> residuals;
    for (int s = 0; s < 1400; ++s) {
      step(m, tube, in, st);
      residuals.push_back(st.stats.residual_N);
    }
    EXPECT_EQ(st.stats.solver_failures, 0);
    std::sort(residuals.begin(), residuals.end());
    return residuals[residuals.size() * 95 / 100];
  };
  const double with = residual_p95(SolverOptions{}.trust_step_mm), without = residual_p95(0.0);
  std::printf("blind end, residual p95: %.3g N with the trust step, %.3g N without\n", with, without);
  EXPECT_LT(with, 0.25 * without);
}

// a closed box (x from -20 to 80, y from -6 to 6, z from z0 to 6), outward: 12 triangles
SurfaceMesh box_surface(double z0) {
  SurfaceMesh m;
  for (int k = 0; k < 8; ++k) m.vertices_mm.push_back(Vector3d(k & 1 ? 80 : -20, k & 2 ? 6 : -6, k & 4 ? 6 : z0));
  // each face's corners counter-clockwise seen from outside
  const int faces[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : faces) {
    m.triangles.push_back({f[0], f[1], f[2]});
    m.triangles.push_back({f[0], f[2], f[3]});
  }
  return m;
}

// a soft wire (EI 5 N mm^2, 0.9 mm) from a sheath at `sheath_mm` along x, over a floor, and the
// inputs that hold it at `depth_mm` with its tip pushed down by `tip_down_N`
InstrumentModel wire_over_floor(const Vector3d& sheath_mm = Vector3d::Zero()) {
  InstrumentModel m;
  Sheath sh;
  sh.point_mm = sheath_mm;
  sh.direction = Vector3d(1, 0, 0);
  sh.bend_towards = Vector3d(0, 1, 0);
  m.rods.push_back(make_rod_model(uniform_instrument(200, 5, 4, 0.9, 2e-3, 1e-6), sh, {}));
  return m;
}
Inputs tip_pushed_down(double depth_mm, double tip_down_N) {
  Inputs in;
  in.instruments.resize(1);
  in.instruments[0].depth_mm = depth_mm;
  in.instruments[0].tip_force_N = Vector3d(0, 0, -tip_down_N);
  return in;
}

// the wall's surface mesh decides where a contact rests (ContactOptions::exact_surface): the
// floor image puts the wall at z = -1, a box mesh given with it at z = -0.9; a wire pressed on
// the floor by a dead load at its tip rests one radius above the mesh's floor, or above the
// image's without the mesh or with exact_surface off
TEST(Catheter, ExactSurfaceContactRestsOnTheMeshNotTheImage) {
  const VesselModel image_only = test::floor_at_minus_one();
  const VesselModel with_mesh = vessel_model_from_sdf(image_only.lumen_sdf(), box_surface(-0.9));
  ASSERT_TRUE(with_mesh.has_surface());
  // a soft wire from a sheath at the origin along x, its tip pushed down by 0.02 N, to rest
  auto tip_z = [](const VesselModel& vessel, bool exact) {
    InstrumentModel m = wire_over_floor();
    m.contact.exact_surface = exact;
    m.solver.quasi_static = true;
    SimState st = init_state(m, {30.0});
    const Inputs in = tip_pushed_down(30.0, 0.02);
    for (int s = 0; s < 400; ++s) step(m, vessel, in, st);
    EXPECT_EQ(st.stats.solver_failures, 0);
    EXPECT_GT(st.stats.contacts, 0);
    return st.rods[0].tip_mm.z();
  };
  // one radius (0.45 mm) above the floor, less the penalty's give under a fraction of 0.02 N
  // (under 1e-4 mm at 200 N/mm)
  EXPECT_NEAR(tip_z(with_mesh, true), -0.9 + 0.45, 2e-3);
  EXPECT_NEAR(tip_z(with_mesh, false), -1.0 + 0.45, 2e-3);
  EXPECT_NEAR(tip_z(image_only, true), -1.0 + 0.45, 2e-3);
}

// a tracked point's gap takes a jump of the wall's geometry gradually, then fully
// (ContactOptions::relinearise_mm): a wire pressed on the mesh's floor at z = -1 by a dead load
// at its tip rests one radius above it; the floor then stands 30 um higher (a second mesh, as a
// sliding point meets the next facet). The first step lifts the tip by at most relinearise_mm
// plus a tenth of the jump (4 um, against all 30 um at once with the option off), and within
// 40 steps it rests one radius above the new floor
TEST(Catheter, AJumpInTheWallsGapEntersGraduallyAndThenFully) {
  const VesselModel image_only = test::floor_at_minus_one();
  const VesselModel lower = vessel_model_from_sdf(image_only.lumen_sdf(), box_surface(-1.0));
  const VesselModel higher = vessel_model_from_sdf(image_only.lumen_sdf(), box_surface(-0.97));
  struct Lift {
    double rest_z, first_step_mm, after_40_z;
  };
  auto lift = [&](double relinearise_mm) {
    InstrumentModel m = wire_over_floor();
    m.contact.relinearise_mm = relinearise_mm;
    m.solver.quasi_static = true;
    SimState st = init_state(m, {30.0});
    const Inputs in = tip_pushed_down(30.0, 0.02);
    for (int s = 0; s < 400; ++s) step(m, lower, in, st);
    Lift out;
    out.rest_z = st.rods[0].tip_mm.z();
    step(m, higher, in, st);
    out.first_step_mm = st.rods[0].tip_mm.z() - out.rest_z;
    for (int s = 1; s < 40; ++s) step(m, higher, in, st);
    out.after_40_z = st.rods[0].tip_mm.z();
    EXPECT_EQ(st.stats.solver_failures, 0);
    return out;
  };
  const double radius = 0.45, give = 2e-4;  // the penalty's give under 0.02 N is under 1e-4 mm
  const Lift gradual = lift(ContactOptions{}.relinearise_mm), at_once = lift(0.0);
  EXPECT_NEAR(gradual.rest_z, -1.0 + radius, give);
  EXPECT_GT(gradual.first_step_mm, 0.5 * (0.001 + 0.1 * 0.03));
  EXPECT_LT(gradual.first_step_mm, 0.001 + 0.1 * 0.03 + give);
  EXPECT_NEAR(gradual.after_40_z, -0.97 + radius, give);
  EXPECT_NEAR(at_once.first_step_mm, 0.03, give);
  EXPECT_NEAR(at_once.after_40_z, -0.97 + radius, give);
}

// contact anticipation (ContactOptions::anticipate_mm): a soft wire's tip, pushed down by a dead
// load, swings onto a flat frictionless floor and rests there. Each step's Newton step would
// carry points just off the floor into it; solved again with those contacts from the floor's
// plane, the steps converge and the wire comes to rest on the floor. (Without, measured: 2990 of
// 3000 steps ended with the load, 0.05 N, unbalanced and no contact force: the line search cut
// every step that reached the floor, and the wire hovered on it.)
TEST(Catheter, AnticipatedContactsLetATipComeToRestOnTheFloor) {
  const VesselModel floor = test::floor_at_minus_one();
  struct Landing {
    double residual_p95 = 0, tip_z = 0, force_N = 0;
    int64_t unconverged = 0;
  };
  auto land = [&](double anticipate_mm) {
    InstrumentModel m = wire_over_floor(Vector3d(0, 0, -0.2));
    m.contact.anticipate_mm = anticipate_mm;
    for (int c = 0; c < 4; ++c) m.contact.mu_static[c] = m.contact.mu_kinetic[c] = 0.0;  // one resting state
    SimState st = init_state(m, {40.0}, {}, InitialShape::kStraight);
    const Inputs in = tip_pushed_down(40.0, 0.05);
    std::vector<double> residuals;
    for (int s = 0; s < 3000; ++s) {
      step(m, floor, in, st);
      if (s < 600) residuals.push_back(st.stats.residual_N);
    }
    EXPECT_EQ(st.stats.solver_failures, 0);
    Landing l;
    l.unconverged = st.stats.unconverged_steps;
    std::sort(residuals.begin(), residuals.end());
    l.residual_p95 = residuals[residuals.size() * 95 / 100];
    l.tip_z = st.rods[0].tip_mm.z();
    for (int c = 0; c < st.contact_count; ++c) l.force_N += st.contacts[c].normal_force_N;
    return l;
  };
  const Landing with = land(ContactOptions{}.anticipate_mm), without = land(0.0);
  std::printf("landing: residual p95 %.3g / %.3g N, unconverged steps %lld / %lld, tip z %.5f / %.5f mm, wall force %.5f / %.5f N (with / without)\n",
              with.residual_p95, without.residual_p95, static_cast<long long>(with.unconverged), static_cast<long long>(without.unconverged),
              with.tip_z, without.tip_z, with.force_N, without.force_N);
  EXPECT_LE(with.unconverged, 30);
  EXPECT_LT(with.residual_p95, ContactOptions{}.event_force_N * 1e-3);
  EXPECT_LE(with.unconverged, without.unconverged);
  // resting on the floor (the wall pushes), the tip no lower than a radius above it
  EXPECT_GT(with.force_N, 0.01);
  EXPECT_GT(with.tip_z, -1.0 + 0.45 - 2e-3);
}

// the later Newton iterations of a step reuse the elastic Hessian of its first iterate
// (SolverOptions::reuse_elastic_hessian): a quasi-Newton step that stops at the same tolerance.
// Against a reference converged a thousand times tighter, its motion is as close as that of fresh
// Hessians at the default tolerance
TEST(Catheter, ReusingTheElasticHessianWithinAStepGivesTheSameMotion) {
  const VesselModel tube = blind_tube();
  InstrumentModel reused;
  Sheath sh;
  sh.point_mm = Vector3d(0, 0.3, 0);
  sh.direction = Vector3d(1, -0.12, 0.05);  // off the axis: it reaches the wall and slides along it
  sh.bend_towards = Vector3d(0, 1, 0);
  reused.rods.push_back(make_rod_model(uniform_instrument(400, 98, 74, 0.89, 2e-3, 1e-8, "hydrophilic", 45.0, 3.0), sh, {}));
  // frictionless, so no stick/slip decision parts nearly equal states; even so, resting in the
  // round tube the wire may roll around it with little resistance, and runs a tolerance apart end
  // about a tenth of a mm apart: hence the comparison with fresh Hessians at the same tolerance
  for (int c = 0; c < 4; ++c) reused.contact.mu_static[c] = reused.contact.mu_kinetic[c] = 0.0;
  InstrumentModel fresh = reused, reference = reused;
  fresh.solver.reuse_elastic_hessian = false;
  reference.solver.reuse_elastic_hessian = false;
  reference.solver.force_tolerance_N = 1e-7;
  reference.solver.max_newton_iterations = 30;
  SimState a = init_state(reused, {20.0}), b = init_state(fresh, {20.0}), c = init_state(reference, {20.0});
  Inputs in;
  in.instruments.resize(1);
  in.instruments[0].depth_mode = InstrumentInput::Mode::kVelocity;
  in.instruments[0].roll_mode = InstrumentInput::Mode::kVelocity;
  int64_t iterations_a = 0, iterations_b = 0;
  double off_a = 0.0, off_b = 0.0, force_a = 0.0, force_b = 0.0;
  int most_contacts = 0;
  for (int s = 0; s < 600; ++s) {
    in.instruments[0].depth_speed_mm_per_s = 40.0 * std::sin(2.0 * M_PI * s / 600.0);
    in.instruments[0].roll_speed_rad_per_s = 3.0;
    step(reused, tube, in, a);
    step(fresh, tube, in, b);
    step(reference, tube, in, c);
    iterations_a += a.stats.newton_iterations;
    iterations_b += b.stats.newton_iterations;
    ASSERT_EQ(a.rods[0].n, c.rods[0].n);
    ASSERT_EQ(b.rods[0].n, c.rods[0].n);
    for (int i = 0; i + 2 < c.rods[0].n; ++i) {
      off_a = std::max(off_a, (a.rods[0].q.segment<3>(4 * i) - c.rods[0].q.segment<3>(4 * i)).norm());
      off_b = std::max(off_b, (b.rods[0].q.segment<3>(4 * i) - c.rods[0].q.segment<3>(4 * i)).norm());
    }
    force_a = std::max(force_a, std::abs(a.rods[0].axial_force_N - c.rods[0].axial_force_N));
    force_b = std::max(force_b, std::abs(b.rods[0].axial_force_N - c.rods[0].axial_force_N));
    most_contacts = std::max(most_contacts, c.stats.contacts);
  }
  std::printf("from the reference: reused elastic Hessians %.2e mm and %.2e N, fresh ones %.2e mm and %.2e N; Newton "
              "iterations %lld vs %lld; up to %d contacts\n", off_a, force_a, off_b, force_b, static_cast<long long>(iterations_a),
              static_cast<long long>(iterations_b), most_contacts);
  EXPECT_EQ(a.stats.solver_failures, 0);
  EXPECT_GE(most_contacts, 2);
  // (the rolling makes the two runs' distances from the reference vary by 2x from one solver
  // change to the next, both about a tenth of a mm: a quarter of a mm bounds either)
  EXPECT_LE(off_a, std::max(2.0 * off_b, 0.25));
  EXPECT_LE(force_a, 2.0 * force_b);
}

TEST(Catheter, StepAllocatesNothingWhileInsertingRollingAndTouchingTheWall) {
  if (!test::malloc_counting_available()) GTEST_SKIP() << "allocations are not counted under a sanitizer";
  const VesselModel floor = test::floor_at_minus_one();
  InstrumentModel m;
  Sheath sh;
  sh.direction = Vector3d(1, 0, -0.08);
  sh.bend_towards = Vector3d(0, 1, 0);
  m.rods.push_back(make_rod_model(uniform_instrument(300, 5, 4, 0.9, 2e-3, 1e-6, "hydrophilic", 45.0, 6.0), sh, {}));
  SimState st = init_state(m, {10.0});
  Inputs in;
  in.instruments.resize(1);
  in.instruments[0].depth_mode = InstrumentInput::Mode::kVelocity;
  in.instruments[0].roll_mode = InstrumentInput::Mode::kVelocity;
  in.instruments[0].depth_speed_mm_per_s = 40.0;
  in.instruments[0].roll_speed_rad_per_s = 2.0;
  const int n0 = st.rods[0].n;
  test::start_counting_mallocs();
  for (int s = 0; s < 400; ++s) {
    if (s == 300) in.instruments[0].depth_speed_mm_per_s = -40.0;  // and nodes leave again
    step(m, floor, in, st);
  }
  const long allocations = test::stop_counting_mallocs();
  EXPECT_EQ(allocations, 0);
  EXPECT_GT(st.rods[0].n, n0 + 5);   // nodes were added from the pool
  EXPECT_GT(st.stats.max_wall_force_N + st.contact_count, 0.0);
}

TEST(Catheter, BadModelsAndStatesAreRefusedByName) {
  const InstrumentSpec spec = uniform_instrument(300, 5, 4);
  Sheath sh;
  const auto message = [](auto&& f) { return test::input_error_of(f); };
  RodDiscretisation d;
  d.tip_element_mm = 0.0;
  EXPECT_NE(message([&] { make_rod_model(spec, sh, d); }).find("tip_element_mm"), std::string::npos);
  sh.direction = Vector3d::Zero();
  EXPECT_NE(message([&] { make_rod_model(spec, sh, {}); }).find("direction"), std::string::npos);
  sh.direction = Vector3d(0, 0, 1);
  sh.bend_towards = Vector3d(0, 0, 2);
  EXPECT_NE(message([&] { make_rod_model(spec, sh, {}); }).find("bend_towards"), std::string::npos);
  sh.bend_towards = Vector3d(1, 0, 0);
  InstrumentModel m;
  m.rods.push_back(make_rod_model(spec, sh, {}));
  EXPECT_NE(message([&] { init_state(m, {400.0}); }).find("out of range"), std::string::npos);
  EXPECT_NE(message([&] { init_state(m, {10.0, 20.0}); }).find("one each"), std::string::npos);
  m.solver.dt_s = 0.5;
  EXPECT_NE(message([&] { init_state(m, {10.0}); }).find("dt_s"), std::string::npos);
  m.solver.dt_s = 1e-3;
  m.contact.mu_static[0] = 0.01;  // below kinetic
  EXPECT_NE(message([&] { init_state(m, {10.0}); }).find("mu_static"), std::string::npos);
  m.contact = ContactOptions{};
  m.contact.relinearise_mm = -0.001;
  EXPECT_NE(message([&] { init_state(m, {10.0}); }).find("relinearise_mm: -0.001 must be >= 0"), std::string::npos);
  m.contact = ContactOptions{};
  m.contact.anticipate_mm = -1.0;
  EXPECT_NE(message([&] { init_state(m, {10.0}); }).find("anticipate_mm"), std::string::npos);
  m.contact = ContactOptions{};
  m.solver.trust_step_mm = std::nan("");
  EXPECT_NE(message([&] { init_state(m, {10.0}); }).find("trust_step_mm"), std::string::npos);
  m.solver = SolverOptions{};
  m.solver.rescue_iterations = 21;
  EXPECT_NE(message([&] { init_state(m, {10.0}); }).find("rescue_iterations: 21: accepted 0 to 20"), std::string::npos);
  m.solver = SolverOptions{};
  m.solver.rescue_force_N = 0.0;
  EXPECT_NE(message([&] { init_state(m, {10.0}); }).find("rescue_force_N"), std::string::npos);
  m.solver = SolverOptions{};
  SimState st = init_state(m, {10.0});
  EXPECT_NE(message([&] { place_rod_along(m, st, 0, {Vector3d(5, 5, 5), Vector3d(5, 5, 50)}); }).find("sheath"), std::string::npos);
  EXPECT_NE(message([&] { place_rod_along(m, st, 0, {Vector3d::Zero(), Vector3d(0, 0, 3)}); }).find("long"), std::string::npos);
}

TEST(Catheter, NonFiniteInputsAreCountedAndIgnored) {
  const InstrumentModel m = free_model(uniform_instrument(300, 20, 15));
  SimState st = init_state(m, {20.0});
  Inputs in;
  in.instruments.resize(1);
  in.instruments[0].depth_mm = std::nan("");
  in.instruments[0].roll_rad = INFINITY;
  step(m, VesselModel(), in, st);
  EXPECT_EQ(st.rods[0].depth_mm, 20.0);
  EXPECT_EQ(st.rods[0].roll_rad, 0.0);
  EXPECT_EQ(st.stats.rate_limited_steps, 1);
  // a jump in the target is followed at the speed limit
  in.instruments[0].depth_mm = 120.0;
  in.instruments[0].roll_rad = 0.0;
  step(m, VesselModel(), in, st);
  EXPECT_NEAR(st.rods[0].depth_mm, 20.0 + m.solver.max_insertion_speed_mm_per_s * m.solver.dt_s, 1e-12);
  EXPECT_EQ(st.stats.rate_limited_steps, 2);
}

}  // namespace
}  // namespace vasculab
