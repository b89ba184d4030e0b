// The wall side of the instrument-wall coupling: rest location and sign, the deformed wall's
// displacement and normal, time interpolation, impulse accumulation (momentum), energy at the
// interface, allocation, bad input.
#include "vasculab/simulator/wall_coupling.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "malloc_count.h"
#include "vasculab/common/error.h"
#include "vasculab/simulator/verify_wall.h"

namespace vasculab {
namespace {

using Eigen::Vector3d;

TubeMeshSpec small_tube() {
  TubeMeshSpec spec;  // r 3..4 mm, 20 mm long, 32 angular cells
  spec.axial = 6;
  return spec;
}

const double kPi = 3.14159265358979323846;

// a point at radius r, at the middle angle of angular cell ia, height z
Vector3d at(double r, int ia, double z, int angular = 32) {
  const double th = (ia + 0.5) * 2.0 * kPi / angular;
  return Vector3d(r * std::cos(th), r * std::sin(th), z);
}

Vector3d radial(const Vector3d& p) { return Vector3d(p.x(), p.y(), 0.0).normalized(); }

TEST(WallCoupling, LocateGivesTheSignedDistanceNegativeInTheLumen) {
  const TubeMeshSpec spec = small_tube();
  const WallModel m = make_wall_model(make_tube_tet_mesh(spec), WallModelOptions{});
  const WallCoupling c(m, 4);
  const double R = spec.inner_radius_mm, facet = R * std::cos(kPi / 32.0), sag = R - facet;
  for (double r : {2.0, 2.5, 2.95, 3.2, 3.4})
    for (int ia : {0, 5, 17, 31})
      for (double z : {5.1, 8.3, 12.7}) {
        const Vector3d p = at(r, ia, z);
        WallPoint wp;
        ASSERT_TRUE(c.locate(p, 2.0, wp));
        // mid-angle: the facet's plane lies at R cos(pi / 32) from the axis
        EXPECT_NEAR(wp.rest_signed_mm, r - facet, 1e-9) << r << " " << ia << " " << z;
        EXPECT_LE(std::abs(wp.rest_signed_mm - (r - R)), sag + 1e-12);
        EXPECT_EQ(wp.rest_signed_mm < 0.0, r < facet);
        EXPECT_GT(wp.rest_normal.dot(radial(p)), 0.999);  // out of the lumen, into the wall
        EXPECT_NEAR(wp.bary.sum(), 1.0, 1e-14);
        EXPECT_GE(wp.bary.minCoeff(), 0.0);
        // the barycentric point is the closest point: p lies off it along the normal
        WallCouplingState cs = c.make_state(m, init_wall_state(m));
        const WallState ws = init_wall_state(m);
        const Vector3d X = c.point_mm(m, ws, cs, wp, 0.0);
        EXPECT_NEAR((p - X).norm(), std::abs(wp.rest_signed_mm), 1e-9);
        EXPECT_NEAR(std::hypot(X.x(), X.y()), facet, 1e-9);
        EXPECT_LT(c.displacement_mm(m, ws, cs, wp, 0.7).norm(), 1e-14);
      }
  // at an arbitrary angle the distance is r - R within the facet sag
  for (double th = 0.013; th < 2.0 * kPi; th += 0.37) {
    WallPoint wp;
    const Vector3d p(2.7 * std::cos(th), 2.7 * std::sin(th), 9.0);
    ASSERT_TRUE(c.locate(p, 1.0, wp));
    EXPECT_LE(std::abs(wp.rest_signed_mm - (2.7 - R)), sag + 1e-12);
    EXPECT_LT(wp.rest_signed_mm, 0.0);
  }
  WallPoint untouched;
  EXPECT_FALSE(c.locate(Vector3d(0.0, 0.0, 10.0), 2.0, untouched));  // the axis is 2.99 mm away
  EXPECT_EQ(untouched.lumen_triangle, -1);
}

// every node moved radially by the factor 1 + e
std::vector<Vector3d> expanded(const WallModel& m, double e) {
  std::vector<Vector3d> x = m.rest_mm;
  for (Vector3d& p : x) p.head<2>() *= 1.0 + e;
  return x;
}

TEST(WallCoupling, UniformExpansionMovesTheWallOutAndOpensTheGap) {
  const TubeMeshSpec spec = small_tube();
  const WallModel m = make_wall_model(make_tube_tet_mesh(spec), WallModelOptions{});
  const WallCoupling c(m, 4);
  WallState ws = init_wall_state(m);
  const WallCouplingState cs = c.make_state(m, ws);  // previous: rest
  const double e = 0.01, R = spec.inner_radius_mm, facet = R * std::cos(kPi / 32.0);
  set_wall_positions(m, ws, expanded(m, e));
  for (int ia : {1, 9, 22})
    for (double r : {2.5, 2.9}) {
      const Vector3d p = at(r, ia, 8.3);
      WallPoint wp;
      ASSERT_TRUE(c.locate(p, 2.0, wp));
      const Vector3d u = c.displacement_mm(m, ws, cs, wp, 1.0), n = c.outward_normal(m, ws, cs, wp, 1.0);
      EXPECT_NEAR(n.norm(), 1.0, 1e-14);
      EXPECT_GT(n.dot(radial(p)), 0.999);
      EXPECT_NEAR(n.dot(u), e * facet, 1e-9);                // exactly e R cos(pi / 32) on the facet
      EXPECT_NEAR(n.dot(u), e * R, e * (R - facet) + 1e-12);  // e R within the facet sag
      // the gap correction: the lumen grew, so the point is deeper inside (more negative)
      const double s = c.signed_distance_mm(m, ws, cs, wp, p, 1.0);
      EXPECT_NEAR(s, wp.rest_signed_mm - n.dot(u), 1e-9);
      EXPECT_NEAR(s, r - (1.0 + e) * facet, 1e-9);
      EXPECT_LT(s, wp.rest_signed_mm);
      // half way through the wall step the instruments see half the displacement
      EXPECT_NEAR(c.signed_distance_mm(m, ws, cs, wp, p, 0.5), r - (1.0 + 0.5 * e) * facet, 1e-9);
      // the face normal of a radially scaled facet is unchanged
      EXPECT_LT((c.face_normal(m, ws, cs, wp, 1.0) - c.face_normal(m, ws, cs, wp, 0.0)).norm(), 1e-12);
    }
}

TEST(WallCoupling, InstrumentsSeeTheWallInterpolatedBetweenItsLastTwoStates) {
  const WallModel m = make_wall_model(make_tube_tet_mesh(small_tube()), WallModelOptions{});
  const WallCoupling c(m, 4);
  WallState ws = init_wall_state(m);
  const WallCouplingState cs = c.make_state(m, ws);
  std::vector<Vector3d> x = expanded(m, 0.02);
  for (size_t i = 0; i < x.size(); ++i) x[i].z() += 0.01 * std::sin(static_cast<double>(i));  // not a uniform map
  set_wall_positions(m, ws, x);
  WallPoint wp;
  ASSERT_TRUE(c.locate(at(2.8, 3, 7.0), 1.0, wp));
  wp.bary = Vector3d(0.2, 0.3, 0.5);
  const auto& t = c.triangle(m, wp);
  const Vector3d x0 = wall_point_mm(init_wall_state(m), t, wp.bary), x1 = wall_point_mm(ws, t, wp.bary);
  ASSERT_GT((x1 - x0).norm(), 0.01);
  EXPECT_LT((c.point_mm(m, ws, cs, wp, 0.0) - x0).norm(), 1e-14);
  EXPECT_LT((c.point_mm(m, ws, cs, wp, 1.0) - x1).norm(), 1e-14);
  EXPECT_LT((c.point_mm(m, ws, cs, wp, 0.5) - 0.5 * (x0 + x1)).norm(), 1e-14);
}

TEST(WallCoupling, AdvanceStepsTheWallEveryKthCallAndKeepsThePreviousState) {
  const WallModel m = make_wall_model(make_tube_tet_mesh(small_tube()), WallModelOptions{});
  const WallCoupling c(m, 4);
  WallState ws = init_wall_state(m);
  WallCouplingState cs = c.make_state(m, ws);
  WallPoint wp;
  ASSERT_TRUE(c.locate(at(2.8, 3, 9.0), 1.0, wp));
  const double dt = m.dt_s / 4.0;
  for (int wall_step = 0; wall_step < 3; ++wall_step)
    for (int i = 0; i < 4; ++i) {
      const double ph = c.phase(cs);
      EXPECT_DOUBLE_EQ(ph, (i + 1) / 4.0);  // the last instrument step before a wall step sees the current wall
      c.add_contact_force(m, cs, wp, 0.05 * wp.rest_normal, dt);
      const std::vector<Vector3d> before = ws.x_mm;
      const bool stepped = c.advance(m, ws, cs);
      EXPECT_EQ(stepped, i == 3);
      if (stepped) {
        EXPECT_EQ(cs.previous_x_mm, before);
        EXPECT_NE(ws.x_mm, before);
        for (const Vector3d& J : cs.impulse_Ns) EXPECT_EQ(J, Vector3d::Zero());
      } else {
        EXPECT_EQ(ws.x_mm, before);
      }
    }
  EXPECT_EQ(ws.stats.steps, 3);
}

TEST(WallCoupling, AccumulatedImpulsesEqualOneAverageForceOverTheWallStep) {
  const WallModel m = make_wall_model(make_tube_tet_mesh(small_tube()), WallModelOptions{});
  const int K = 4;
  const WallCoupling c(m, K);
  WallState a = init_wall_state(m), b = init_wall_state(m);
  WallCouplingState cs = c.make_state(m, a);
  WallPoint wp;
  ASSERT_TRUE(c.locate(at(3.1, 12, 10.5), 1.0, wp));
  const double dt = m.dt_s / K;
  for (int step = 0; step < 5; ++step) {
    Vector3d total_impulse = Vector3d::Zero(), mean_force = Vector3d::Zero();
    for (int i = 0; i < K; ++i) {
      const Vector3d F = (0.04 + 0.01 * i + 0.003 * step) * wp.rest_normal + Vector3d(0.0, 0.0, 0.002 * i);
      c.add_contact_force(m, cs, wp, F, dt);
      total_impulse += F * dt;
      mean_force += F / K;
      if (i == K - 1) {
        // momentum: what the wall is about to receive is what the instruments gave
        Vector3d sum = Vector3d::Zero();
        for (const Vector3d& J : cs.impulse_Ns) sum += J;
        EXPECT_LT((sum - total_impulse).norm(), 1e-15 * total_impulse.norm() + 1e-20);
      }
      c.advance(m, a, cs);
    }
    apply_wall_force(m, b, c.triangle(m, wp), wp.bary, mean_force);
    step_wall(m, b);
  }
  double dx = 0.0, dv = 0.0, vmax = 0.0, xmax = 0.0;
  for (int i = 0; i < m.nodes(); ++i) {
    dx = std::max(dx, (a.x_mm[i] - b.x_mm[i]).norm());
    dv = std::max(dv, (a.v_mm_per_s[i] - b.v_mm_per_s[i]).norm());
    vmax = std::max(vmax, b.v_mm_per_s[i].norm());
    xmax = std::max(xmax, (b.x_mm[i] - m.rest_mm[i]).norm());
  }
  ASSERT_GT(xmax, 0.0);
  EXPECT_LE(dx, 1e-12 * xmax);  // the same up to rounding of F dt / h vs F
  EXPECT_LE(dv, 1e-12 * vmax);
}

// a massless probe driven radially into the wall (1 mm/s for 0.5 s, then held 0.5 s), pushed back
// by a penalty spring k d on the deformed, interpolated wall; the wall gets the opposite force as
// impulses, K = 4 (1 kHz probe, 250 Hz wall). Energy: the driver's work W (trapezoidal in the
// force over each probe step) must account for the wall's energy plus the spring's: created =
// E_wall + E_spring - W must not grow above rounding of the quadrature.
struct EnergyRun {
  double work = 0.0, wall = 0.0, spring = 0.0, max_created = -1e300, final_created = 0.0, max_depth = 0.0;
};
// the penalty stiffness: below the wall's local stiffness at a point load (~0.5 N/mm here), the
// stability limit of the explicit coupling (1 N/mm oscillated and gained energy)
const double kPenalty = 0.1;
EnergyRun press(double alpha, double beta, int K) {
  WallModelOptions o;
  o.material.rayleigh_alpha_per_s = alpha;
  o.material.rayleigh_beta_s = beta;
  o.dt_s = 4e-3;
  o.cg_tolerance = 1e-10;
  o.cg_max_iterations = 2000;
  const WallModel m = make_wall_model(make_tube_tet_mesh(small_tube()), o);
  const WallCoupling c(m, K);
  WallState ws = init_wall_state(m);
  WallCouplingState cs = c.make_state(m, ws);
  const double dt = m.dt_s / K, k = kPenalty;  // N/mm
  const int steps = static_cast<int>(std::lround(1.0 / dt));
  auto probe = [&](int i) {
    const double t = i * dt;
    return at(3.0 - 0.2 + 0.5 * std::min(t / 0.5, 1.0), 6, 8.3);
  };
  // the force on the probe at step i (the wall seen at that step's phase), and the spring energy
  auto force = [&](const Vector3d& p, WallPoint& wp, double& energy) {
    energy = 0.0;
    if (!c.locate(p, 3.0, wp)) return Vector3d(Vector3d::Zero());
    const double ph = c.phase(cs);
    const double d = c.signed_distance_mm(m, ws, cs, wp, p, ph);
    if (d <= 0.0) return Vector3d(Vector3d::Zero());
    energy = 0.5 * k * d * d;
    return Vector3d(-k * d * c.outward_normal(m, ws, cs, wp, ph));
  };
  EnergyRun r;
  WallPoint wp;
  double es = 0.0;
  Vector3d f = force(probe(0), wp, es);
  for (int i = 0; i < steps; ++i) {
    c.add_contact_force(m, cs, wp, -f, dt);  // the probe pushes the wall with -f
    c.advance(m, ws, cs);
    const Vector3d f_next = force(probe(i + 1), wp, es);
    r.work += -0.5 * (f + f_next).dot(probe(i + 1) - probe(i));  // the driver holds the probe against f
    f = f_next;
    r.max_depth = std::max(r.max_depth, f.norm() / kPenalty);
    if (cs.counter == K - 1) {  // the next query sees the current wall (phase 1): energies consistent
      r.wall = wall_energy_Nmm(m, ws);
      r.spring = es;
      r.max_created = std::max(r.max_created, r.wall + r.spring - r.work);
    }
  }
  r.final_created = r.wall + r.spring - r.work;
  return r;
}

TEST(WallCoupling, PressingIntoTheWallCreatesNoEnergyAtTheInterface) {
  for (const auto& [alpha, beta, K] : {std::tuple<double, double, int>{10.0, 1e-3, 4}, {0.0, 0.0, 4}, {0.0, 0.0, 1}}) {
    const EnergyRun r = press(alpha, beta, K);
    std::printf("alpha %g beta %g K %d: work %.6e N mm, wall %.6e, spring %.6e, created at end %.3e, max %.3e, depth %.3f mm\n",
                alpha, beta, K, r.work, r.wall, r.spring, r.final_created, r.max_created, r.max_depth);
    ASSERT_GT(r.work, 0.0);
    ASSERT_GT(r.max_depth, 0.01);
    EXPECT_LE(r.max_created, 1e-3 * r.work);
    EXPECT_LE(r.final_created, 1e-3 * r.work);
  }
}

TEST(WallCoupling, QueriesAndStepsAllocateNothing) {
  if (!test::malloc_counting_available()) GTEST_SKIP() << "allocations are not counted under a sanitizer";
  const WallModel m = make_wall_model(make_tube_tet_mesh(small_tube()), WallModelOptions{});
  const WallCoupling c(m, 4);
  WallState ws = init_wall_state(m);
  WallCouplingState cs = c.make_state(m, ws);
  test::start_counting_mallocs();
  double sink = 0.0;
  for (int i = 0; i < 40; ++i) {
    WallPoint wp;
    const Vector3d p = at(3.05, i % 32, 6.0 + 0.1 * i);
    if (!c.locate(p, 1.0, wp)) continue;
    const double ph = c.phase(cs);
    const double s = c.signed_distance_mm(m, ws, cs, wp, p, ph);
    sink += c.displacement_mm(m, ws, cs, wp, ph).x();
    if (s > 0.0) c.add_contact_force(m, cs, wp, s * c.outward_normal(m, ws, cs, wp, ph), m.dt_s / 4.0);
    c.advance(m, ws, cs);
  }
  const long allocations = test::stop_counting_mallocs();
  EXPECT_EQ(allocations, 0);
  EXPECT_EQ(ws.stats.steps, 10);
  EXPECT_TRUE(std::isfinite(sink));
}

template <class F>
void expect_input_error(F&& f, const std::string& subject) {
  try {
    f();
    ADD_FAILURE() << "no InputError for " << subject;
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), subject) << e.what();
    EXPECT_NE(std::string(e.what()).find(subject), std::string::npos) << e.what();
  }
}

TEST(WallCoupling, RefusesAStepRatioBelowOneAndAModelWithoutLumen) {
  const WallModel tube = make_wall_model(make_tube_tet_mesh(small_tube()), WallModelOptions{});
  expect_input_error([&] { WallCoupling c(tube, 0); }, "instrument_steps_per_wall_step");
  expect_input_error([&] { WallCoupling c(tube, -3); }, "instrument_steps_per_wall_step");
  const WallModel block = make_wall_model(make_box_tet_mesh(Vec3(2.0, 2.0, 2.0), {2, 2, 2}), WallModelOptions{});
  ASSERT_TRUE(block.lumen_triangles.empty());
  expect_input_error([&] { WallCoupling c(block, 4); }, "model.lumen_triangles");
}

}  // namespace
}  // namespace vasculab
