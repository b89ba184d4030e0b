// Coaxial instruments (catheter.cpp's run_inside and the block Gauss-Seidel coupling): a wire in
// a catheter stays inside its lumen, a stiff wire straightens the catheter's curve as a composite
// beam predicts, the curve comes back when the wire is pulled out of it, the catheter advances over
// a wire held still, friction between them is Coulomb's and resists, and the coupled step is
// deterministic, allocation-free and restores exactly.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "malloc_count.h"
#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/bundle.h"
#include "vasculab/simulator/catheter.h"
#include "vasculab/simulator/sim_state_io.h"
#include "vasculab/simulator/verify_physics.h"

namespace vasculab {
namespace {

using Eigen::Vector3d;
constexpr double kPi = 3.14159265358979323846;
constexpr double kWireOd = 0.889;

// a uniform catheter (rod 0, an angled curve of angle_deg over its distal curve_mm) holding a wire
// (rod 1) in free space, entering along +x
InstrumentModel pair_model(double cath_ei, double wire_ei, double angle_deg, double curve_mm, double wire_angle_deg = 0.0,
                           double wire_curve_mm = 0.0) {
  InstrumentModel m;
  Sheath sh;
  sh.point_mm = Vector3d(5, -3, 2);
  sh.direction = Vector3d(1, 0, 0);
  sh.bend_towards = Vector3d(0, 1, 0);
  RodDiscretisation d;
  d.tip_element_mm = 1.0;
  d.fine_length_mm = 80.0;
  d.proximal_element_mm = 2.0;
  m.rods.push_back(make_rod_model(
      uniform_instrument(400, cath_ei, 0.8 * cath_ei, 1.667, 2e-3, 1e-6, "none", angle_deg, curve_mm, 0.965), sh, d));
  m.rods.push_back(make_rod_model(uniform_instrument(500, wire_ei, 0.8 * wire_ei, kWireOd, 2e-3, 1e-6, "none", wire_angle_deg, wire_curve_mm),
                                  Sheath{Vector3d(0, 0, 0), Vector3d(0, 0, 1), Vector3d(1, 0, 0)}, d));
  run_inside(m, 1, 0);
  m.contact.enabled = false;
  return m;
}

double distance_to_polyline(const Vector3d& p, const std::vector<Vector3d>& line) {
  double best = std::numeric_limits<double>::infinity();
  for (size_t k = 0; k + 1 < line.size(); ++k) {
    const Vector3d a = line[k], d = line[k + 1] - a;
    const double t = std::clamp((p - a).dot(d) / d.squaredNorm(), 0.0, 1.0);
    best = std::min(best, (a + t * d - p).norm());
  }
  return best;
}

// the largest distance of a wire node that lies within the catheter's inserted length from the
// catheter's axis (brute force over all its edges)
double worst_wire_offset(const SimState& st) {
  const std::vector<Vector3d> cath = rod_positions(st, 0), wire = rod_positions(st, 1);
  const RodState& w = st.rods[1];
  double worst = 0.0;
  for (int i = 0; i + 1 < w.n - 1; ++i)
    if (w.depth_mm - w.node_s_mm[i] < st.rods[0].depth_mm - 1.0) worst = std::max(worst, distance_to_polyline(wire[i], cath));
  return worst;
}

double tip_angle_deg(const SimState& st, int r) {
  return std::acos(std::clamp(st.rods[r].tip_direction.dot(Vector3d(1, 0, 0)), -1.0, 1.0)) * 180.0 / kPi;
}

Inputs depths(double cath, double wire) {
  Inputs in;
  in.instruments.resize(2);
  in.instruments[0].depth_mm = cath;
  in.instruments[1].depth_mm = wire;
  return in;
}

TEST(Coaxial, RunInsideRefusesWhatCannotNest) {
  InstrumentModel m = pair_model(100, 900, 60, 30);
  const auto message = [](auto&& f) { return test::input_error_of(f); };
  // the wire took the catheter's sheath
  EXPECT_EQ((m.rods[1].sheath.point_mm - m.rods[0].sheath.point_mm).norm(), 0.0);
  EXPECT_EQ(m.rods[1].inside, 0);
  EXPECT_NE(message([&] { run_inside(m, 0, 0); }).find("cannot run inside itself"), std::string::npos);
  EXPECT_NE(message([&] { run_inside(m, 1, 5); }).find("the scene has 2 instruments"), std::string::npos);
  // a catheter inside the wire: the wire has no lumen (and the catheter would hold the wire)
  InstrumentModel two = m;
  two.rods[1].inside = -1;
  EXPECT_NE(message([&] { run_inside(two, 0, 1); }).find("has no lumen"), std::string::npos);
  // a wire too thick for the lumen
  InstrumentModel fat = m;
  fat.rods[1].inside = -1;
  fat.rods[1].spec.sections[0].outer_diameter_mm = 1.2;
  const std::string fit = message([&] { run_inside(fat, 1, 0); });
  EXPECT_NE(fit.find("does not fit"), std::string::npos) << fit;
  EXPECT_NE(fit.find("1.2 mm"), std::string::npos) << fit;
  // a third instrument inside the wire, or a second inside the catheter
  InstrumentModel three = m;
  three.rods.push_back(three.rods[0]);
  three.rods[2].inside = -1;
  EXPECT_NE(message([&] { run_inside(three, 2, 1); }).find("one level"), std::string::npos);
  three.rods[2] = three.rods[1];
  three.rods[2].inside = -1;
  EXPECT_NE(message([&] { run_inside(three, 2, 0); }).find("already holds"), std::string::npos);
  // set by hand with another sheath: init_state refuses it
  InstrumentModel moved = m;
  moved.rods[1].sheath.point_mm += Vector3d(0, 0, 1);
  EXPECT_NE(message([&] { init_state(moved, {100, 50}); }).find("another sheath"), std::string::npos);
  SolverOptions bad;
  bad.coaxial_sweeps = 0;
  EXPECT_NE(message([&] { validate_options(ContactOptions{}, bad); }).find("coaxial_sweeps"), std::string::npos);
}

TEST(Coaxial, AStiffWireStraightensTheCurveAsTheCompositeBeamPredicts) {
  // both on one line over the curve: EI_c (kappa - kappa_rest) + EI_w kappa = 0, so the curve's
  // turning angle becomes A EI_c / (EI_c + EI_w)
  for (const double wire_ei : {900.0, 100.0}) {
    CoaxialStraightenCase c;
    c.catheter_ei_Nmm2 = 100.0;
    c.wire_ei_Nmm2 = wire_ei;
    c.angle_deg = 60.0;
    c.curve_length_mm = 30.0;
    const VerifyResult r = verify_coaxial_straighten(c);
    EXPECT_TRUE(r.settled) << wire_ei;
    const double composite = c.angle_deg * c.catheter_ei_Nmm2 / (c.catheter_ei_Nmm2 + wire_ei);
    EXPECT_NEAR(r.value("tip_angle_before_deg"), 60.0, 0.5) << wire_ei;
    // the wire leaves the tip straight, along the composite's end
    EXPECT_NEAR(r.value("tip_angle_after_deg"), composite, 0.1 * composite) << wire_ei;
    EXPECT_NEAR(r.value("wire_tip_angle_after_deg"), composite, 0.1 * composite) << wire_ei;
    if (wire_ei > c.catheter_ei_Nmm2) {
      EXPECT_LT(r.value("tip_angle_after_deg"), 0.5 * r.value("tip_angle_before_deg")) << wire_ei;
    }
  }
}

TEST(Coaxial, TheCurveComesBackWhenTheWireIsPulledOutOfIt) {
  const InstrumentModel m = pair_model(100, 900, 60, 30);
  SimState st = init_state(m, {100, 40});
  Inputs in = depths(100, 40);
  for (int s = 0; s < 400; ++s) step(m, VesselModel(), in, st);
  const double rest = tip_angle_deg(st, 0);
  EXPECT_NEAR(rest, 60.0, 1.5);
  // the wire out past the tip, then back into the straight shaft
  in.instruments[1].depth_mm = 115;
  for (int s = 0; s < 600; ++s) step(m, VesselModel(), in, st);
  const double straightened = tip_angle_deg(st, 0);
  EXPECT_LT(straightened, 0.5 * rest);
  EXPECT_LT(worst_wire_offset(st), 0.05);
  in.instruments[1].depth_mm = 40;
  for (int s = 0; s < 800; ++s) step(m, VesselModel(), in, st);
  EXPECT_NEAR(tip_angle_deg(st, 0), rest, 1.0);
  EXPECT_LT(worst_wire_offset(st), 0.05);
  EXPECT_EQ(st.stats.solver_failures, 0);
}

TEST(Coaxial, TheCatheterAdvancesOverAWireHeldStill) {
  // a soft-tipped curved wire out past a straight, stiffer catheter; the catheter is pushed
  // 60 mm further over it while the wire's depth is held: the wire's tip stays (inextensible,
  // held at the sheath), and the catheter's tip ends on the wire's path
  InstrumentModel m = pair_model(300, 20, 0, 0, 60.0, 20.0);
  m.solver.quasi_static = true;  // each step at equilibrium: what moves the wire is the catheter alone
  m.solver.max_newton_iterations = 10;
  SimState st = init_state(m, {50, 140});
  Inputs in = depths(50, 140);
  for (int s = 0; s < 500; ++s) step(m, VesselModel(), in, st);
  const Vector3d wire_tip_before = st.rods[1].tip_mm;
  EXPECT_NEAR(tip_angle_deg(st, 1), 60.0, 2.0);
  in.instruments[0].depth_mode = InstrumentInput::Mode::kVelocity;
  in.instruments[0].depth_speed_mm_per_s = 50.0;
  for (int s = 0; s < 1200; ++s) step(m, VesselModel(), in, st);  // 60 mm
  in.instruments[0].depth_mode = InstrumentInput::Mode::kPosition;
  in.instruments[0].depth_mm = st.rods[0].depth_mm;
  for (int s = 0; s < 300; ++s) step(m, VesselModel(), in, st);
  EXPECT_NEAR(st.rods[0].depth_mm, 110.0, 1e-6);
  EXPECT_EQ(st.stats.solver_failures, 0);
  // the wire's straight part (now inside the catheter) is unchanged, so the catheter's tip is on
  // the insertion axis 110 mm in
  EXPECT_NEAR((st.rods[0].tip_mm - (m.rods[0].sheath.point_mm + Vector3d(110, 0, 0))).norm(), 0.0, 0.3);
  EXPECT_LT(worst_wire_offset(st), 0.05);
  // the wire's curve (its distal 20 mm, from 120 mm in) is still outside: its tip barely moved
  EXPECT_LT((st.rods[1].tip_mm - wire_tip_before).norm(), 1.0);
}

TEST(Coaxial, FrictionBetweenThemIsCoulombAndResistsPullingTheWireBack) {
  // a wire pulled back at 20 mm/s through a catheter whose 90-degree curve it bends against:
  // friction adds to the pull, and no contact holds more than mu_s times its normal force
  auto pull = [](double mu) {
    InstrumentModel m = pair_model(200, 30, 90, 30);
    m.contact.coaxial_mu_static = mu;
    m.contact.coaxial_mu_kinetic = mu;
    SimState st = init_state(m, {100, 130});
    Inputs in = depths(100, 130);
    for (int s = 0; s < 500; ++s) step(m, VesselModel(), in, st);
    in.instruments[1].depth_mode = InstrumentInput::Mode::kVelocity;
    in.instruments[1].depth_speed_mm_per_s = -20.0;
    double sum = 0.0, friction = 0.0, normal = 0.0;
    int count = 0;
    for (int s = 0; s < 600; ++s) {
      step(m, VesselModel(), in, st);
      if (s < 200) continue;
      sum += -st.rods[1].axial_force_N, ++count;
      for (int c = 0; c < st.contact_count; ++c) {
        const RodContact& k = st.contacts[c];
        if (k.with != 0) continue;
        EXPECT_EQ(k.rod, 1);
        friction += k.friction_force_N.norm();
        normal += k.normal_force_N;
      }
    }
    EXPECT_EQ(st.stats.solver_failures, 0);
    EXPECT_GT(st.stats.coaxial_contacts, 0);
    return std::make_pair(sum / count, normal > 0.0 ? friction / normal : 0.0);
  };
  const auto [free_pull, free_ratio] = pull(0.0);
  const auto [rough_pull, rough_ratio] = pull(0.3);
  EXPECT_EQ(free_ratio, 0.0);
  EXPECT_GT(rough_pull, free_pull + 0.01) << free_pull << " " << rough_pull;
  // summed over the sliding contacts and steps: mu_k N (friction takes the last step's normal
  // force, so single contacts that are letting go can exceed it; the sums cannot by much)
  EXPECT_LE(rough_ratio, 0.3 * 1.05);
  EXPECT_GT(rough_ratio, 0.3 * 0.8);
}

TEST(Coaxial, ABandTooWideFallsBackToGaussSeidelSweepsAndCountsThem) {
  // the pair system of two 1 mm rods needs a band of about 22: allowed 12, every step falls back
  InstrumentModel m = pair_model(100, 300, 60, 30);
  m.solver.coaxial_max_bandwidth = 12;
  SimState st = init_state(m, {80, 40});
  Inputs in = depths(80, 40);
  in.instruments[1].depth_mode = InstrumentInput::Mode::kVelocity;
  in.instruments[1].depth_speed_mm_per_s = 50.0;
  for (int s = 0; s < 1000; ++s) step(m, VesselModel(), in, st);  // the wire out past the tip
  EXPECT_EQ(st.stats.coaxial_fallback_steps, 1000);
  EXPECT_EQ(st.stats.solver_failures, 0);
  EXPECT_GT(st.rods[1].depth_mm, 85.0);
  EXPECT_LT(worst_wire_offset(st), 0.05);
}

TEST(Coaxial, TheCoupledStepIsDeterministicAllocationFreeAndRestoresExactly) {
  const InstrumentModel m = pair_model(100, 300, 60, 30);
  SimState st = init_state(m, {60, 20});
  // insertion of both, the wire coming out of the catheter's tip, and roll
  Inputs in = depths(60, 20);
  in.instruments[0].depth_mode = in.instruments[1].depth_mode = InstrumentInput::Mode::kVelocity;
  in.instruments[0].depth_speed_mm_per_s = 20.0;
  in.instruments[1].depth_speed_mm_per_s = 100.0;
  in.instruments[1].roll_mode = InstrumentInput::Mode::kVelocity;
  in.instruments[1].roll_speed_rad_per_s = 3.0;
  SimState saved = st;
  const VesselModel space;
  const bool counting = test::malloc_counting_available();
  if (counting) test::start_counting_mallocs();
  for (int s = 0; s < 700; ++s) step(m, space, in, st);
  if (counting) {
    EXPECT_EQ(test::stop_counting_mallocs(), 0);
  }
  EXPECT_GT(st.rods[1].depth_mm, st.rods[0].depth_mm + 10.0);  // the wire is out past the tip
  const std::string bytes = save_state(st);
  for (int s = 0; s < 100; ++s) step(m, VesselModel(), in, st);
  // the same from the start
  SimState again = init_state(m, {60, 20});
  again = saved;
  for (int s = 0; s < 800; ++s) step(m, VesselModel(), in, again);
  // and from the saved bytes
  SimState restored = init_state(m, {60, 20});
  restore_state(m, bytes, restored);
  for (int s = 0; s < 100; ++s) step(m, VesselModel(), in, restored);
  for (int r = 0; r < 2; ++r) {
    const int size = 4 * st.rods[r].n - 1;
    ASSERT_EQ(again.rods[r].n, st.rods[r].n);
    ASSERT_EQ(restored.rods[r].n, st.rods[r].n);
    EXPECT_EQ(std::memcmp(again.rods[r].q.data(), st.rods[r].q.data(), sizeof(double) * size), 0) << r;
    EXPECT_EQ(std::memcmp(restored.rods[r].q.data(), st.rods[r].q.data(), sizeof(double) * size), 0) << r;
  }
  EXPECT_EQ(st.stats.solver_failures, 0);
}

}  // namespace
}  // namespace vasculab
