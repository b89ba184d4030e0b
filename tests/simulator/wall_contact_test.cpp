// Instruments on a deformable wall (wall_contact.cpp and the catheter step's wall overload): a
// wire pushed against a tube wall dents it as the wall's own static solve under the same forces
// does and rests on the dent; the interface creates no energy over 60 s of contact (wall at the
// instruments' rate and at a quarter of it); two runs are identical; the step allocates nothing;
// bad options are refused by name.
#include "vasculab/simulator/wall_contact.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "malloc_count.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/bundle.h"
#include "vasculab/simulator/catheter.h"
#include "vasculab/simulator/verify_physics.h"
#include "vasculab/simulator/verify_wall.h"

namespace vasculab {
namespace {

using Eigen::Vector3d;

// the wall: a tube r 3..4 mm along z from 0 to 20 mm, ends held, 16 cells around, 10 along
TetMesh tube_wall() {
  TubeMeshSpec spec;
  spec.angular = 16;
  spec.axial = 10;
  return make_tube_tet_mesh(spec);
}

// the rigid lumen around it: the same radius-3 cylinder, from z = -12 to 26 (beyond the wall mesh
// the instruments touch this), on a 0.25 mm grid
VesselModel cylinder() {
  ImageGeometry g;
  g.size = {37, 37, 153};
  g.spacing_mm = Vector3d::Constant(0.25);
  g.origin_mm = Vector3d(-4.5, -4.5, -12.0);
  Image<float> sdf(g, 0.f);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const Vector3d p = g.origin_mm + 0.25 * Vector3d(double(i), double(j), double(k));
        sdf.at(i, j, k) = float(std::hypot(p.x(), p.y()) - 3.0);
      }
  return vessel_model_from_sdf(sdf);
}

// a 0.9 mm wire with a 45-degree, 6 mm tip entering at z = -4 slanted towards +x: it meets the
// wall near z = 9
InstrumentModel wire_model() {
  InstrumentModel m;
  Sheath sh;
  sh.point_mm = Vector3d(-2.0, 0.0, 1.0);
  sh.direction = Vector3d(0.6, 0.0, 1.0);
  sh.bend_towards = Vector3d(1.0, 0.0, 0.0);
  RodDiscretisation d;
  d.tip_element_mm = 1.0;
  m.rods.push_back(make_rod_model(uniform_instrument(200, 20.0, 16.0, 0.9, 2e-3, 1e-6, "hydrophilic", 45.0, 6.0), sh, d));
  return m;
}

struct Scene {
  WallModel wall;
  WallContactModel contact;
  WallContactState ws;
  VesselModel vessel = cylinder();
  InstrumentModel model = wire_model();
  SimState st;
  Inputs in;
  Scene(int k) : wall(make_wall(k)), contact(make_wall_contact_model(wall, options(k))),
                 ws(init_wall_contact_state(contact)) {
    st = init_state(model, {4.0});
    in.instruments.resize(1);
  }
  static WallModel make_wall(int k) {
    WallModelOptions o;
    o.dt_s = k * 1e-3;
    return make_wall_model(tube_wall(), o);
  }
  static WallContactOptions options(int k) {
    WallContactOptions o;
    o.instrument_steps_per_wall_step = k;
    return o;
  }
  void run(int steps) {
    for (int s = 0; s < steps; ++s) step(model, vessel, in, st, contact, ws);
  }
  // pushes in at 20 mm/s to `depth`, then holds the proximal end
  void push_to(double depth) {
    in.instruments[0].depth_mode = InstrumentInput::Mode::kVelocity;
    in.instruments[0].depth_speed_mm_per_s = 20.0;
    while (st.rods[0].depth_mm < depth) run(1);
    in.instruments[0].depth_mode = InstrumentInput::Mode::kPosition;
    in.instruments[0].depth_mm = st.rods[0].depth_mm;
  }
  int wall_contacts() const {
    int c = 0;
    for (const ContactSlot& s : st.rods[0].slots) c += s.active && s.wall_triangle >= 0 && s.normal_force_N > 0.0;
    return c;
  }
  // everything stored: the rod's elastic and kinetic energy, the wall's, and the contact springs'
  // (normal penalty and friction stick springs, from their forces: linear springs)
  double energy_Nmm() const {
    double e = rod_mechanical_energy(model, st, 0) + wall_energy_Nmm(wall, ws.wall);
    const double kw = model.contact.wall_stiffness_N_per_mm, kt = model.contact.friction_stiffness_N_per_mm;
    for (const ContactSlot& s : st.rods[0].slots)
      if (s.active) e += 0.5 * s.normal_force_N * s.normal_force_N / kw + 0.5 * s.friction_force_N.squaredNorm() / kt;
    return e;
  }
};

TEST(WallContact, TheCompliancePerPointIsPositiveAndThePatchsExceedsAPointsAlone) {
  const WallModel wall = make_wall_model(tube_wall(), WallModelOptions{});
  double point = 0.0;
  const double c = estimate_contact_compliance(wall, WallContactOptions{}, &point);
  EXPECT_GT(point, 0.0);
  EXPECT_GT(c, point);
  // a point pressed alone by 1 N over one step: no more than the static compliance of that point
  // (the step's inertia only stiffens it), and a thin wall at 1 ms is close to static
  WallState s = init_wall_state(wall);
  int probe = -1;
  for (const auto& t : wall.lumen_triangles)
    for (int v : t)
      if (wall.fixed_axes[v] == 0 && std::abs(wall.rest_mm[v].z() - 10.0) < 1.01) probe = v;
  ASSERT_GE(probe, 0);
  const Vector3d out = Vector3d(wall.rest_mm[probe].x(), wall.rest_mm[probe].y(), 0).normalized();
  s.external_force_N[probe] = out;  // 1 N out of the lumen, into the wall
  const WallStaticResult r = solve_wall_static(wall, s);
  ASSERT_TRUE(r.converged);
  const double static_c = out.dot(s.x_mm[probe] - wall.rest_mm[probe]);
  EXPECT_GT(static_c, 0.0);
  EXPECT_LT(point, 1.5 * static_c);  // the median probe vs this one: same wall, same order
  EXPECT_GT(point, 0.2 * static_c);
}

TEST(WallContact, AWirePushedOnTheWallDentsItAsTheWallsStaticSolveDoesAndRestsOnTheDent) {
  Scene sc(1);
  check_wall_contact(sc.model, sc.contact);
  sc.push_to(16.0);
  sc.run(1500);  // settle
  ASSERT_GT(sc.wall_contacts(), 0);
  ASSERT_GT(sc.ws.wall.stats.max_displacement_mm, 0.01);
  EXPECT_EQ(sc.st.stats.solver_failures, 0);
  // the wall in equilibrium under the contacts' forces: its own static solve under the same loads
  // (the forces the rod feels, reversed, at the same barycentric points) gives the same dent
  WallState stat = init_wall_state(sc.wall);
  double total_N = 0.0;
  for (const ContactSlot& s : sc.st.rods[0].slots) {
    if (!s.active || s.wall_triangle < 0 || !(s.normal_force_N > 0.0)) continue;
    apply_wall_force(sc.wall, stat, sc.wall.lumen_triangles[s.wall_triangle], s.wall_bary,
                     -(s.normal_force_N * s.normal + s.friction_force_N));
    total_N += s.normal_force_N;
  }
  ASSERT_GT(total_N, 0.01);
  const WallStaticResult r = solve_wall_static(sc.wall, stat);
  ASSERT_TRUE(r.converged);
  double worst = 0.0, largest = 0.0;
  for (int i = 0; i < sc.wall.nodes(); ++i) {
    worst = std::max(worst, (sc.ws.wall.x_mm[i] - stat.x_mm[i]).norm());
    largest = std::max(largest, (stat.x_mm[i] - sc.wall.rest_mm[i]).norm());
  }
  EXPECT_LT(worst, 0.05 * largest) << "dent " << largest << " mm, off by " << worst << " mm";
  // the wire rests on the dented wall: each contact's penetration of the deformed wall is its
  // force over the contact stiffness (the geometric distance to the deformed face's plane)
  const WallCoupling& wc = sc.contact.coupling;
  int checked = 0;
  for (int sl = 0; sl < 2 * (sc.st.rods[0].n - 2); ++sl) {
    const ContactSlot& s = sc.st.rods[0].slots[sl];
    if (!s.active || s.wall_triangle < 0 || !(s.normal_force_N > 0.02)) continue;
    WallPoint wp;
    const Vector3d p = sl % 2 == 0 ? Vector3d(sc.st.rods[0].q.segment<3>(4 * (sl / 2)))
                                   : Vector3d(0.5 * (sc.st.rods[0].q.segment<3>(4 * (sl / 2)) + sc.st.rods[0].q.segment<3>(4 * (sl / 2 + 1))));
    ASSERT_TRUE(wc.locate(p, 2.0, wp));
    const double pen = wc.signed_distance_mm(sc.wall, sc.ws.wall, sc.ws.coupling, wp, p, 1.0) + 0.45;
    // (the contact takes the gap along the rest normal: off the deformed face's plane by the
    // dent's slope times its depth, a few hundredths of it)
    const double spring_mm = s.normal_force_N / sc.model.contact.wall_stiffness_N_per_mm;
    EXPECT_NEAR(pen, spring_mm, 0.05 * largest) << sl;
    // and along the rest normal, the series law's equilibrium is the rigid law against the moved
    // wall: the force is the contact spring's alone (the wall's compliance adds nothing at rest)
    const Vector3d u = wc.displacement_mm(sc.wall, sc.ws.wall, sc.ws.coupling, wp, 1.0);
    const double along_rest = wp.rest_signed_mm - wp.rest_normal.dot(u) + 0.45;
    EXPECT_NEAR(along_rest, spring_mm, 0.02 * spring_mm + 1e-5) << sl;
    ++checked;
  }
  EXPECT_GT(checked, 0);
}

class WallContactEnergy : public ::testing::TestWithParam<int> {};

// the interface creates no energy: after the push, with the proximal end held, the stored energy
// of rod, wall and contact springs never rises above where it started over 60 s of contact, and
// falls from each second to the next. Within a second it may tick up by a little: the contact
// springs' energy is counted from their forces and the wall takes the instruments' impulses only
// at its steps, so the books lag by up to a wall step (largest 10 ms rise: 1.3e-4 of the energy
// at the instruments' rate, 2e-3 at a quarter of it)
TEST_P(WallContactEnergy, NoEnergyIsGainedOver60SecondsOfContact) {
  const int k = GetParam();
  Scene sc(k);
  sc.push_to(12.0);
  ASSERT_GT(sc.wall_contacts(), 0);
  const double e0 = sc.energy_Nmm();
  double highest = e0, second_before = e0, largest_rise = 0.0, last = e0;
  int rising_seconds = 0;
  for (int t = 1; t <= 6000; ++t) {
    sc.run(10);
    const double e = sc.energy_Nmm();
    highest = std::max(highest, e);
    largest_rise = std::max(largest_rise, e - last);
    last = e;
    if (t % 100 == 0) {
      if (e > second_before * (1.0 + 1e-9)) ++rising_seconds;
      second_before = e;
    }
  }
  EXPECT_GT(sc.wall_contacts(), 0);  // still touching, the wall still dented
  EXPECT_GT(sc.ws.wall.stats.max_displacement_mm, 0.1);
  EXPECT_LE(highest, e0 * (1.0 + 1e-9)) << "e0 " << e0 << " N mm";
  EXPECT_EQ(rising_seconds, 0);
  EXPECT_LT(last, e0);
  EXPECT_LT(largest_rise, 5e-3 * e0);
  EXPECT_EQ(sc.st.stats.solver_failures, 0);
  EXPECT_EQ(sc.ws.wall.stats.nonfinite_resets, 0);
}

INSTANTIATE_TEST_SUITE_P(WallRate, WallContactEnergy, ::testing::Values(1, 4),
                         [](const auto& info) { return "instrument_steps_per_wall_step_" + std::to_string(info.param); });

TEST(WallContact, TwoRunsAreBitIdentical) {
  Scene a(2), b(2);
  a.push_to(12.0);
  b.push_to(12.0);
  a.run(200);
  b.run(200);
  ASSERT_GT(a.wall_contacts(), 0);
  const RodState &ra = a.st.rods[0], &rb = b.st.rods[0];
  ASSERT_EQ(ra.n, rb.n);
  EXPECT_EQ(std::memcmp(ra.q.data(), rb.q.data(), sizeof(double) * (4 * ra.n - 1)), 0);
  EXPECT_EQ(std::memcmp(a.ws.wall.x_mm.data(), b.ws.wall.x_mm.data(), sizeof(Vector3d) * a.ws.wall.x_mm.size()), 0);
  EXPECT_EQ(std::memcmp(a.ws.wall.v_mm_per_s.data(), b.ws.wall.v_mm_per_s.data(), sizeof(Vector3d) * a.ws.wall.x_mm.size()), 0);
}

TEST(WallContact, TheCoupledStepAllocatesNothing) {
  if (!test::malloc_counting_available()) GTEST_SKIP() << "allocations are not counted under a sanitizer";
  Scene sc(2);
  sc.push_to(10.0);
  sc.in.instruments[0].depth_mode = InstrumentInput::Mode::kVelocity;
  sc.in.instruments[0].depth_speed_mm_per_s = 20.0;
  sc.in.instruments[0].roll_mode = InstrumentInput::Mode::kVelocity;
  sc.in.instruments[0].roll_speed_rad_per_s = 2.0;
  test::start_counting_mallocs();
  sc.run(300);
  const long allocations = test::stop_counting_mallocs();
  EXPECT_EQ(allocations, 0);
  EXPECT_GT(sc.wall_contacts(), 0);
}

template <class F>
std::string message(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(WallContact, BadOptionsAreRefusedByName) {
  const WallModel wall = make_wall_model(tube_wall(), WallModelOptions{});
  WallContactOptions o;
  o.patch_radius_mm = 0.0;
  EXPECT_NE(message([&] { make_wall_contact_model(wall, o); }).find("patch_radius_mm"), std::string::npos);
  o = {};
  o.point_spacing_mm = -1.0;
  EXPECT_NE(message([&] { estimate_contact_compliance(wall, o); }).find("point_spacing_mm"), std::string::npos);
  o = {};
  o.probes = 0;
  EXPECT_NE(message([&] { make_wall_contact_model(wall, o); }).find("probes"), std::string::npos);
  o = {};
  o.instrument_steps_per_wall_step = 0;
  EXPECT_NE(message([&] { make_wall_contact_model(wall, o); }).find("instrument_steps_per_wall_step"), std::string::npos);
  o = {};
  o.instrument_steps_per_wall_step = 4;  // the wall steps every 1 ms, the instruments too: not 4 to 1
  const WallContactModel c = make_wall_contact_model(wall, o);
  const std::string m = message([&] { check_wall_contact(wire_model(), c); });
  EXPECT_NE(m.find("wall.dt_s"), std::string::npos) << m;
  EXPECT_NE(m.find("0.004"), std::string::npos) << m;
}

}  // namespace
}  // namespace vasculab
