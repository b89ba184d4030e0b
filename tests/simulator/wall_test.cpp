// The deformable wall's step: invariance, damping, inversion, determinism, allocation, bad input.
#include "vasculab/simulator/wall.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstring>
#include <random>

#include "malloc_count.h"
#include "vasculab/common/error.h"
#include "vasculab/simulator/verify_wall.h"

namespace vasculab {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;

// a 1 mm cube of 2^3 cells with its interior vertex moved off-centre (an irregular patch)
TetMesh small_block() {
  TetMesh mesh = make_box_tet_mesh(Vec3(2.0, 2.0, 2.0), {2, 2, 2});
  mesh.vertices_mm[13] += Vec3(0.1, -0.07, 0.05);  // the centre vertex (1, 1, 1)
  return mesh;
}

double norm(const std::vector<Vector3d>& f) {
  double s = 0.0;
  for (const Vector3d& v : f) s += v.squaredNorm();
  return std::sqrt(s);
}

// pushes the lumen of a tube with a few seeded moving loads for `steps` steps
void run_tube(const WallModel& m, WallState& s, int steps, uint32_t seed) {
  std::mt19937 gen(seed);
  std::array<size_t, 3> tri;  // no allocation: the step's allocations are counted around this
  for (size_t& t : tri) t = gen() % m.lumen_triangles.size();
  for (int k = 0; k < steps; ++k) {
    for (size_t c = 0; c < tri.size(); ++c) {
      if (k % 10 == 0) tri[c] = (tri[c] + 1 + gen() % 3) % m.lumen_triangles.size();
      const auto& t = m.lumen_triangles[tri[c]];
      const Vector3d p = wall_point_mm(s, t, Vector3d::Constant(1.0 / 3.0));
      const Vector3d radial(p.x(), p.y(), 0.0);
      apply_wall_force(m, s, t, Vector3d(0.2, 0.3, 0.5), 0.05 * radial.normalized());
    }
    step_wall(m, s);
  }
}

TEST(Wall, RotatingAPrestretchedMeshRotatesItsForces) {
  const WallModel m = make_wall_model(small_block(), WallModelOptions{});
  WallState s = init_wall_state(m);
  Matrix3d G;
  G << 0.02, 0.005, 0.0, -0.01, 0.01, 0.003, 0.002, 0.0, -0.015;
  std::vector<Vector3d> x(m.rest_mm.size()), f0, f1;
  for (size_t i = 0; i < x.size(); ++i) x[i] = m.rest_mm[i] + G * m.rest_mm[i] + Vector3d(0.0, 0.0, 0.01 * m.rest_mm[i].x() * m.rest_mm[i].y());
  set_wall_positions(m, s, x);
  wall_forces(m, s, f0);
  ASSERT_GT(norm(f0), 0.0);
  const Matrix3d Q = Eigen::AngleAxisd(M_PI / 2.0, Vector3d(1, -1, 2).normalized()).toRotationMatrix();
  for (Vector3d& p : x) p = Q * p + Vector3d(5.0, 0.0, -3.0);
  set_wall_positions(m, s, x);
  wall_forces(m, s, f1);
  double err = 0.0;
  for (size_t i = 0; i < f0.size(); ++i) err += (f1[i] - Q * f0[i]).squaredNorm();
  EXPECT_LT(std::sqrt(err) / norm(f0), 1e-9);
}

// uniform stretch of the mass-spring network: with k = E sum(V) / L^2 every tetrahedron of the
// 6-tet (Kuhn) split contributes E V (sum over its edges of cos^4 to x) = E V (1 + 1/3 + 1/9) on
// average, so the energy of a uniform strain e_xx = eps is 1/2 (13/9) E eps^2 V_total
TEST(Wall, MassSpringStiffnessGivesTheLatticeModulus) {
  WallModelOptions o;
  o.kind = WallModelKind::kMassSpring;
  const WallModel m = make_wall_model(make_box_tet_mesh(Vec3(3.0, 2.0, 2.0), {3, 2, 2}), o);
  WallState s = init_wall_state(m);
  const double eps = 1e-6;
  std::vector<Vector3d> x = m.rest_mm;
  for (Vector3d& p : x) p.x() *= 1.0 + eps;
  set_wall_positions(m, s, x);
  const double expected = 0.5 * 13.0 / 9.0 * o.material.youngs_N_per_mm2 * eps * eps * 12.0;
  EXPECT_NEAR(wall_energy_Nmm(m, s) / expected, 1.0, 1e-5);
}

class WallDamping : public ::testing::TestWithParam<WallModelKind> {};

// free vibration of a 6 x 2 x 2 mm cantilever (E 0.7 MPa: first bending mode near 1450 rad/s)
// released from a bent, stretched shape, 10 us steps (h omega ~ 0.015) over ~2 periods; the
// energy after each step
std::vector<double> free_vibration(WallModelKind kind, double alpha_per_s, double beta_s) {
  WallModelOptions o;
  o.kind = kind;
  o.material.rayleigh_alpha_per_s = alpha_per_s;
  o.material.rayleigh_beta_s = beta_s;
  o.dt_s = 1e-5;
  o.cg_tolerance = 1e-10;
  o.cg_max_iterations = 1000;
  const TetMesh mesh = make_box_tet_mesh(Vec3(6.0, 2.0, 2.0), {6, 2, 2});
  for (int k = 0; k <= 2; ++k)
    for (int j = 0; j <= 2; ++j) o.fixed_vertices.push_back((k * 3 + j) * 7);
  const WallModel m = make_wall_model(mesh, o);
  WallState s = init_wall_state(m);
  std::vector<Vector3d> x = m.rest_mm;
  for (Vector3d& p : x) p += Vector3d(0.01 * p.x(), 0.02 * p.x() * p.x() / 6.0, 0.0);
  set_wall_positions(m, s, x);
  std::vector<double> e = {wall_energy_Nmm(m, s)};
  for (int k = 0; k < 1000; ++k) {
    step_wall(m, s);
    e.push_back(wall_energy_Nmm(m, s));
  }
  EXPECT_EQ(s.stats.inverted_element_steps, 0);
  EXPECT_EQ(s.stats.cg_unconverged_steps, 0);
  return e;
}

TEST_P(WallDamping, EnergyDecaysMonotonicallyWithRayleighDampingAndNeverGrowsWithout) {
  const std::vector<double> damped = free_vibration(GetParam(), 50.0, 2e-5), free = free_vibration(GetParam(), 0.0, 0.0);
  ASSERT_GT(damped[0], 0.0);
  EXPECT_EQ(damped[0], free[0]);
  for (size_t k = 1; k < damped.size(); ++k) {
    ASSERT_LT(damped[k], damped[k - 1]) << "step " << k;
    ASSERT_LE(free[k], free[k - 1] * (1.0 + 1e-12)) << "step " << k;
  }
  // mass damping alone takes exp(-alpha t) = exp(-0.5) of the energy over 10 ms
  EXPECT_LT(damped.back(), std::exp(-0.5) * free.back());
}

INSTANTIATE_TEST_SUITE_P(Models, WallDamping, ::testing::Values(WallModelKind::kFem, WallModelKind::kMassSpring));

TEST(Wall, AnInvertedElementIsDetectedCountedAndPushedBack) {
  WallModelOptions o;
  const TetMesh mesh = make_box_tet_mesh(Vec3(2.0, 2.0, 2.0), {2, 2, 2});
  for (int v = 0; v < 27; ++v)
    if (v != 13) o.fixed_vertices.push_back(v);
  const WallModel m = make_wall_model(mesh, o);
  WallState s = init_wall_state(m);
  std::vector<Vector3d> x = m.rest_mm;
  x[m.vertex_node[13]] += Vector3d(1.6, 0.0, 0.0);  // past the faces of the x = 2 side's tetrahedra
  set_wall_positions(m, s, x);
  step_wall(m, s);
  EXPECT_GT(s.stats.inverted_elements, 0);
  EXPECT_EQ(s.stats.inverted_element_steps, s.stats.inverted_elements);
  for (int k = 0; k < 400; ++k) step_wall(m, s);
  for (const Vector3d& p : s.x_mm) ASSERT_TRUE(p.allFinite());
  EXPECT_EQ(s.stats.inverted_elements, 0);  // restored
  EXPECT_LT((s.x_mm[m.vertex_node[13]] - m.rest_mm[m.vertex_node[13]]).norm(), 0.1);
}

TEST(Wall, TwoRunsAreBitIdentical) {
  TubeMeshSpec spec;
  spec.axial = 8;
  const WallModel m = make_wall_model(make_tube_tet_mesh(spec), WallModelOptions{});
  WallState a = init_wall_state(m), b = init_wall_state(m);
  run_tube(m, a, 60, 7u);
  run_tube(m, b, 60, 7u);
  ASSERT_GT(a.stats.max_displacement_mm, 0.0);
  EXPECT_EQ(std::memcmp(a.x_mm.data(), b.x_mm.data(), a.x_mm.size() * sizeof(Vector3d)), 0);
  EXPECT_EQ(std::memcmp(a.v_mm_per_s.data(), b.v_mm_per_s.data(), a.v_mm_per_s.size() * sizeof(Vector3d)), 0);
  EXPECT_EQ(a.stats.cg_iterations_total, b.stats.cg_iterations_total);
}

// The default CG tolerance (a loose 1e-2 relative residual, chosen for speed) must not change the
// motion: the force is recomputed from the positions every step, so the solve's error acts like a
// slightly different tangent and does not accumulate. Compared with a 1e-10 solve of the same loads.
TEST(Wall, TheDefaultCgToleranceFollowsATightSolve) {
  TubeMeshSpec spec;
  spec.axial = 8;
  WallModelOptions loose_options, tight_options;
  tight_options.cg_tolerance = 1e-10;
  tight_options.cg_max_iterations = 2000;
  ASSERT_GE(loose_options.cg_tolerance, 1e-3);  // the point of the test: the default is loose
  const WallModel loose = make_wall_model(make_tube_tet_mesh(spec), loose_options);
  const WallModel tight = make_wall_model(make_tube_tet_mesh(spec), tight_options);
  WallState a = init_wall_state(loose), b = init_wall_state(tight);
  double worst = 0.0, largest = 0.0;
  for (int chunk = 0; chunk < 30; ++chunk) {  // 300 steps, compared every 10
    run_tube(loose, a, 10, 11u + chunk);
    run_tube(tight, b, 10, 11u + chunk);
    for (size_t i = 0; i < a.x_mm.size(); ++i) {
      worst = std::max(worst, (a.x_mm[i] - b.x_mm[i]).norm());
      largest = std::max(largest, (b.x_mm[i] - tight.rest_mm[i]).norm());
    }
  }
  ASSERT_GT(largest, 0.05);  // the loads dent the tube by tenths of a millimetre
  EXPECT_LT(worst, 1e-3 * largest) << "worst " << worst << " mm of " << largest << " mm";
  EXPECT_LT(a.stats.cg_iterations_total, b.stats.cg_iterations_total);
}

TEST(Wall, StepAllocatesNothing) {
  if (!test::malloc_counting_available()) GTEST_SKIP() << "allocations are not counted under a sanitizer";
  TubeMeshSpec spec;
  spec.axial = 6;
  for (WallModelKind kind : {WallModelKind::kFem, WallModelKind::kMassSpring}) {
    WallModelOptions o;
    o.kind = kind;
    o.tissue_support_N_per_mm3 = 1e-3;
    const WallModel m = make_wall_model(make_tube_tet_mesh(spec), o);
    WallState s = init_wall_state(m);
    std::vector<Vector3d> x = m.rest_mm;
    x[m.vertex_node[(3 * 32 + 0) * 3 + 1]] -= Vector3d(0.8, 0.0, 0.0);  // through the inner layer: inverts elements
    set_wall_positions(m, s, x);
    test::start_counting_mallocs();
    run_tube(m, s, 50, 3u);
    const long allocations = test::stop_counting_mallocs();
    EXPECT_EQ(allocations, 0);
    EXPECT_GT(s.stats.cg_iterations_total, 0);
    if (kind == WallModelKind::kFem) {
      EXPECT_GT(s.stats.inverted_element_steps, 0);
    }
  }
}

TEST(Wall, ForcesAtABarycentricPointAreSplitByItsWeights) {
  TubeMeshSpec spec;
  spec.axial = 4;
  const WallModel m = make_wall_model(make_tube_tet_mesh(spec), WallModelOptions{});
  WallState s = init_wall_state(m);
  ASSERT_FALSE(m.lumen_triangles.empty());
  const auto& t = m.lumen_triangles[5];
  apply_wall_force(m, s, t, Vector3d(0.2, 0.3, 0.5), Vector3d(1.0, 2.0, 3.0));
  EXPECT_LT((s.external_force_N[t[0]] - Vector3d(0.2, 0.4, 0.6)).norm(), 1e-15);
  EXPECT_LT((s.external_force_N[t[2]] - Vector3d(0.5, 1.0, 1.5)).norm(), 1e-15);
  const Vector3d p = wall_point_mm(s, t, Vector3d(1.0, 0.0, 0.0));
  EXPECT_EQ(p, m.rest_mm[t[0]]);
  // the lumen faces lie on r = inner radius and the step moves the pushed point outward
  for (int32_t n : t) EXPECT_NEAR(std::hypot(m.rest_mm[n].x(), m.rest_mm[n].y()), spec.inner_radius_mm, 1e-12);
  const Vector3d c0 = wall_point_mm(s, t, Vector3d::Constant(1.0 / 3.0));
  for (int k = 0; k < 20; ++k) {
    apply_wall_force(m, s, t, Vector3d::Constant(1.0 / 3.0), 0.05 * Vector3d(c0.x(), c0.y(), 0.0).normalized());
    step_wall(m, s);
  }
  const Vector3d c1 = wall_point_mm(s, t, Vector3d::Constant(1.0 / 3.0));
  EXPECT_GT(std::hypot(c1.x(), c1.y()), std::hypot(c0.x(), c0.y()));
  EXPECT_GT(s.stats.max_contact_pressure_N_per_mm2, 0.0);
  EXPECT_GT(s.stats.max_von_mises_N_per_mm2, 0.0);
  EXPECT_NEAR(wall_max_displacement_mm(m, s), s.stats.max_displacement_mm, 1e-12);
}

TEST(Wall, DisplacementEventsAreRaisedOnTheUpwardCrossing) {
  TubeMeshSpec spec;
  spec.axial = 4;
  WallModelOptions o;
  o.thresholds.displacement_mm = 1e-3;
  const WallModel m = make_wall_model(make_tube_tet_mesh(spec), o);
  WallState s = init_wall_state(m);
  int raised = 0;
  for (int k = 0; k < 30; ++k) {
    apply_wall_force(m, s, m.lumen_triangles[40], Vector3d::Constant(1.0 / 3.0), Vector3d(0.0, 0.0, 0.05));
    step_wall(m, s);
    if (s.events & kWallEventDisplacement) ++raised;
  }
  EXPECT_GE(s.stats.max_displacement_mm, 1e-3);
  EXPECT_EQ(raised, 1);
}

template <class F>
void expect_input_error(F&& f, const std::string& subject, const std::string& in_message) {
  try {
    f();
    ADD_FAILURE() << "no InputError for " << subject;
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), subject) << e.what();
    EXPECT_NE(std::string(e.what()).find(in_message), std::string::npos) << e.what();
  }
}

TEST(Wall, BadInputIsRefusedByName) {
  const TetMesh good = small_block();
  WallModelOptions o;
  o.material.youngs_N_per_mm2 = -1.0;
  expect_input_error([&] { make_wall_model(good, o); }, "material.youngs_N_per_mm2", "accepted");
  o = WallModelOptions{};
  o.material.poisson = 0.5;
  expect_input_error([&] { make_wall_model(good, o); }, "material.poisson", "< 0.5");
  o = WallModelOptions{};
  o.region_materials[2].density_t_per_mm3 = 0.0;
  expect_input_error([&] { make_wall_model(good, o); }, "region_materials[2].density_t_per_mm3", "accepted");
  expect_input_error([&] { make_wall_model(TetMesh{}, WallModelOptions{}); }, "mesh", "non-empty");
  TetMesh bad = good;
  bad.tetrahedra[3][2] = 27;
  expect_input_error([&] { make_wall_model(bad, WallModelOptions{}); }, "mesh.tetrahedra[3]", "out of range");
  bad = good;
  std::swap(bad.tetrahedra[4][0], bad.tetrahedra[4][1]);
  expect_input_error([&] { make_wall_model(bad, WallModelOptions{}); }, "mesh.tetrahedra[4]", "inverted");
  bad = good;
  bad.region.assign(bad.tetrahedra.size(), kRegionLumen);
  expect_input_error([&] { make_wall_model(bad, WallModelOptions{}); }, "mesh.region", "simulated region");
  o = WallModelOptions{};
  o.fixed_vertices = {99};
  expect_input_error([&] { make_wall_model(good, o); }, "fixed_vertices[0]", "out of range");
  o = WallModelOptions{};
  o.dt_s = 0.0;
  expect_input_error([&] { make_wall_model(good, o); }, "dt_s", "accepted");
  const WallModel m = make_wall_model(good, WallModelOptions{});
  WallState s = init_wall_state(m);
  expect_input_error([&] { set_wall_positions(m, s, {}); }, "positions_mm", "one per node");
}

// ---- the active set -----------------------------------------------------------------------------

// a tube of `length` mm (16 cells around, 1 mm cells along), openings held, in tissue (a support
// of 0.05 N/mm^3 on its outer surface: 1.25 N/mm per mm of tube, so a point load's dent dies out
// over about (4 EI / k)^(1/4) = 4 mm, EI = 96 N mm^2); a free tube would bend as a whole beam
WallModel long_tube(double length_mm, double window_mm) {
  TubeMeshSpec spec;
  spec.angular = 16;
  spec.length_mm = length_mm;
  spec.axial = static_cast<int>(length_mm);
  WallModelOptions o;
  o.tissue_support_N_per_mm3 = 0.05;
  o.active_window_radius_mm = window_mm;
  return make_wall_model(make_tube_tet_mesh(spec), o);
}

// presses the lumen outward at height z with 50 mN over a triangle for `steps` steps
void press_at(const WallModel& m, WallState& s, double z, int steps) {
  size_t best = 0;
  double d = 1e300;
  for (size_t t = 0; t < m.lumen_triangles.size(); ++t) {
    const auto& tri = m.lumen_triangles[t];
    const Vector3d c = (m.rest_mm[tri[0]] + m.rest_mm[tri[1]] + m.rest_mm[tri[2]]) / 3.0;
    const double e = std::abs(c.z() - z) + std::abs(std::atan2(c.y(), c.x()));
    if (e < d) {
      d = e;
      best = t;
    }
  }
  for (int k = 0; k < steps; ++k) {
    apply_wall_force(m, s, m.lumen_triangles[best], Vector3d::Constant(1.0 / 3.0), Vector3d(0.05, 0.0, 0.0));
    step_wall(m, s);
  }
}

TEST(WallActiveSet, ADentMatchesTheWholeWallsAndTheActiveSetDoesNotGrowWithTheWall) {
  const WallModel whole = long_tube(40.0, 0.0), active = long_tube(40.0, 8.0), longer = long_tube(120.0, 8.0);
  ASSERT_FALSE(whole.active_set());
  ASSERT_TRUE(active.active_set());
  WallState a = init_wall_state(whole), b = init_wall_state(active), c = init_wall_state(longer);
  press_at(whole, a, 20.0, 200);
  press_at(active, b, 20.0, 200);
  press_at(longer, c, 60.0, 200);
  // the dent under the load, whole wall vs active set (held at rest beyond the windows)
  double dent = 0.0, off = 0.0;
  for (int i = 0; i < whole.nodes(); ++i) {
    const double u = (a.x_mm[i] - whole.rest_mm[i]).norm();
    if (u > dent) {
      dent = u;
      off = (b.x_mm[i] - a.x_mm[i]).norm();
    }
  }
  ASSERT_GT(dent, 0.02);
  EXPECT_LT(off, 0.05 * dent) << "dent " << dent << " mm";
  EXPECT_NEAR(b.stats.max_displacement_mm, a.stats.max_displacement_mm, 0.05 * dent);
  // only a part of the wall steps, bounded whatever the wall's length: fewer nodes than 30 mm of
  // tube hold (48 a millimetre) on the 40 mm tube and on the 120 mm one
  EXPECT_GT(b.stats.active_windows, 0);
  EXPECT_GT(c.stats.active_windows, 0);
  EXPECT_LT(b.stats.active_nodes, 30 * 48);
  EXPECT_LT(c.stats.active_nodes, 30 * 48);
  EXPECT_LT(c.stats.active_nodes, longer.nodes() / 4);
}

TEST(WallActiveSet, WindowsLeaveOnceTheWallIsBackAtRestAndPutItAtRestExactly) {
  const WallModel m = long_tube(40.0, 8.0);
  WallState s = init_wall_state(m);
  press_at(m, s, 20.0, 100);
  ASSERT_GT(s.stats.active_windows, 0);
  const long long activations = s.stats.window_activations;
  EXPECT_GT(activations, 0);
  for (int k = 0; k < 2000 && s.stats.active_windows > 0; ++k) step_wall(m, s);  // released: it springs back
  EXPECT_EQ(s.stats.active_windows, 0);
  EXPECT_EQ(s.stats.active_nodes, 0);
  for (int i = 0; i < m.nodes(); ++i) {
    EXPECT_EQ(s.x_mm[i], m.rest_mm[i]) << i;
    EXPECT_EQ(s.v_mm_per_s[i], Vector3d::Zero()) << i;
  }
  // pressed again elsewhere: back in
  press_at(m, s, 10.0, 10);
  EXPECT_GT(s.stats.active_windows, 0);
  EXPECT_GT(s.stats.window_activations, activations);
}

TEST(WallActiveSet, TheActiveStepAllocatesNothingAsWindowsComeAndGo) {
  if (!test::malloc_counting_available()) GTEST_SKIP() << "allocations are not counted under a sanitizer";
  WallModelOptions o;
  o.active_window_radius_mm = 6.0;
  o.active_hold_s = 0.005;
  o.active_release_mm = 0.01;
  TubeMeshSpec spec;
  spec.angular = 16;
  spec.axial = 20;
  const WallModel m = make_wall_model(make_tube_tet_mesh(spec), o);
  WallState s = init_wall_state(m);
  test::start_counting_mallocs();
  for (int k = 0; k < 6; ++k) press_at(m, s, 3.0 + 3.0 * k, 30);  // a load walking along the tube
  for (int k = 0; k < 300; ++k) step_wall(m, s);
  const long allocations = test::stop_counting_mallocs();
  EXPECT_EQ(allocations, 0);
  EXPECT_GT(s.stats.window_activations, 2);
}

TEST(WallActiveSet, BadOptionsAreRefusedByName) {
  const TetMesh mesh = make_tube_tet_mesh(TubeMeshSpec{});
  WallModelOptions o;
  o.active_window_radius_mm = -1.0;
  expect_input_error([&] { make_wall_model(mesh, o); }, "active_window_radius_mm", "accepted");
  o.active_window_radius_mm = 5.0;
  o.kind = WallModelKind::kMassSpring;
  expect_input_error([&] { make_wall_model(mesh, o); }, "active_window_radius_mm", "FEM");
  o.kind = WallModelKind::kFem;
  o.preconditioner = WallPreconditioner::kBlockJacobi;
  expect_input_error([&] { make_wall_model(mesh, o); }, "active_window_radius_mm", "kRestCholesky");
  o.preconditioner = WallPreconditioner::kRestCholesky;
  o.active_release_mm = 0.0;
  expect_input_error([&] { make_wall_model(mesh, o); }, "active_release_mm", "> 0");
}

TEST(Wall, LumenTetrahedraAreIgnored) {
  TetMesh mesh = small_block();
  for (size_t t = 0; t < 24; ++t) mesh.region[t] = kRegionLumen;  // the x < 1 half... whichever: 24 of 48
  const WallModel m = make_wall_model(mesh, WallModelOptions{});
  EXPECT_EQ(m.tets.size(), mesh.tetrahedra.size() - 24);
  double volume = 0.0;
  for (double v : m.tet_volume_mm3) volume += v;
  EXPECT_LT(volume, 8.0);
}

}  // namespace
}  // namespace vasculab
