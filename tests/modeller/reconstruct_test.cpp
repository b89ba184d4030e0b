// Reconstruction: single spheres against lattice counts and a brute-force scan on an oblique grid,
// round cones against the swept-sphere definition, the grid around spheres, and the phantom lumen
// rebuilt from its skeletal points and from its ground-truth centreline.
#include "vasculab/modeller/reconstruct.h"

#include <gtest/gtest.h>

#include "expect_input_error.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "vasculab/common/error.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/modeller/skeleton.h"

using namespace vasculab;

namespace {

using vasculab::test::expect_input_error;

ImageGeometry oblique(std::array<int64_t, 3> size, Vec3 spacing) {
  ImageGeometry g;
  g.size = size;
  g.spacing_mm = spacing;
  g.origin_mm = Vec3(-12.0, 4.0, 30.0);
  const Mat3 r = (Eigen::AngleAxisd(0.4, Vec3(1, 2, 3).normalized())).toRotationMatrix();
  g.direction = r;
  return g;
}

size_t count(const Image<uint8_t>& m) {
  size_t n = 0;
  for (uint8_t v : m.voxels) n += v != 0;
  return n;
}

double dice(const Image<uint8_t>& a, const Image<uint8_t>& b) {
  size_t both = 0, na = 0, nb = 0;
  for (size_t n = 0; n < a.voxels.size(); ++n) {
    both += a.voxels[n] && b.voxels[n];
    na += a.voxels[n] != 0;
    nb += b.voxels[n] != 0;
  }
  return 2.0 * double(both) / double(na + nb);
}

// min over l in [0,1] of |x - c(l)| - r(l), the swept-sphere definition of the convex hull of two
// spheres; the function is convex in l, so a ternary search finds the minimum
double swept_gap(const Vec3& x, const Vec3& a, const Vec3& b, double ra, double rb) {
  const auto f = [&](double l) { return (x - (a + l * (b - a))).norm() - (ra + l * (rb - ra)); };
  double lo = 0, hi = 1;
  for (int it = 0; it < 100; ++it) {
    const double m1 = lo + (hi - lo) / 3, m2 = hi - (hi - lo) / 3;
    if (f(m1) < f(m2))
      hi = m2;
    else
      lo = m1;
  }
  return std::min({f(0.0), f(1.0), f(0.5 * (lo + hi))});
}

const Phantom& coarse_phantom() {
  static const Phantom p = [] {
    PhantomOptions o;
    o.size = {100, 100, 150};
    o.spacing_mm = Vec3(2, 2, 2);
    o.noise_hu = 0;
    return make_phantom(o);
  }();
  return p;
}

}  // namespace

TEST(DrawSpheres, SingleSphereHasTheLatticeCountAndExcludesItsSurface) {
  ImageGeometry g;
  g.size = {21, 21, 21};
  const Vec3 c = g.index_to_physical(Vec3(10, 10, 10));
  for (double r : {2.0, 3.5, 5.0}) {
    size_t lattice = 0;  // integer offsets with |o| < r
    for (int z = -10; z <= 10; ++z)
      for (int y = -10; y <= 10; ++y)
        for (int x = -10; x <= 10; ++x) lattice += x * x + y * y + z * z < r * r;
    const Image<uint8_t> m = draw_spheres(g, {c}, {r});
    EXPECT_EQ(count(m), lattice) << r;
  }
  // radius exactly 2: the voxel at distance 2 stays out (strict), the one at sqrt(3) is in
  const Image<uint8_t> m = draw_spheres(g, {c}, {2.0});
  EXPECT_EQ(m.at(12, 10, 10), 0);
  EXPECT_EQ(m.at(11, 11, 11), 1);
  // clipped at the grid: a sphere centred on a corner keeps its inside octant only
  const Image<uint8_t> corner = draw_spheres(g, {g.index_to_physical(Vec3(0, 0, 0))}, {3.5});
  size_t octant = 0;
  for (int z = 0; z <= 3; ++z)
    for (int y = 0; y <= 3; ++y)
      for (int x = 0; x <= 3; ++x) octant += x * x + y * y + z * z < 3.5 * 3.5;
  EXPECT_EQ(count(corner), octant);
}

TEST(DrawSpheres, ObliqueAnisotropicGridMatchesABruteForceScan) {
  const ImageGeometry g = oblique({30, 26, 18}, Vec3(0.6, 0.9, 1.7));
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> ui(0, 1), ur(0.8, 4.0);
  std::vector<Vec3> c;
  std::vector<double> r;
  for (int s = 0; s < 12; ++s) {
    c.push_back(g.index_to_physical(Vec3(ui(rng) * 30 - 2, ui(rng) * 26 - 2, ui(rng) * 18 - 1)));
    r.push_back(ur(rng));
  }
  const Image<uint8_t> m = draw_spheres(g, c, r);
  ASSERT_TRUE(m.geometry.same_grid(g));
  size_t inside = 0;
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 x = g.index_to_physical(Vec3(double(i), double(j), double(k)));
        bool in = false;
        double margin = INFINITY;
        for (size_t s = 0; s < c.size(); ++s) {
          const double d = (x - c[s]).norm() - r[s];
          in = in || d < 0;
          margin = std::min(margin, std::abs(d));
        }
        if (margin < 1e-6) continue;  // on a surface: either answer is rounding
        ASSERT_EQ(m.at(i, j, k), in ? 1 : 0) << i << "," << j << "," << k;
        inside += in;
      }
  EXPECT_GT(inside, 200u);
}

TEST(DrawSpheres, Errors) {
  ImageGeometry g;
  g.size = {4, 4, 4};
  expect_input_error([&] { draw_spheres(g, {Vec3(0, 0, 0)}, {}); }, "points", "one radius per sphere");
  expect_input_error([&] { draw_spheres(g, {Vec3(0, 0, 0)}, {0.0}); }, "points", "> 0");
  expect_input_error([&] { draw_spheres(g, {Vec3(0, 0, 0)}, {-1.0}); }, "points", "> 0");
  expect_input_error([&] { draw_spheres(g, {Vec3(NAN, 0, 0)}, {1.0}); }, "points", "not finite");
  // a sphere wholly outside the grid draws nothing
  EXPECT_EQ(count(draw_spheres(g, {Vec3(100, 0, 0)}, {2.0})), 0u);
}

TEST(GridAroundSpheres, CoversEverySphereWithTheMargin) {
  const std::vector<Vec3> c{{0, 0, 0}, {10, -5, 3}};
  const std::vector<double> r{2.0, 1.0};
  const Vec3 s(0.5, 0.75, 1.0);
  const ImageGeometry g = grid_around_spheres(c, r, s, 1.5);
  EXPECT_EQ(g.spacing_mm, s);
  EXPECT_TRUE(g.direction.isIdentity());
  const Vec3 first = g.origin_mm, last = g.index_to_physical(Vec3(g.size[0] - 1, g.size[1] - 1, g.size[2] - 1));
  const Vec3 lo(-3.5, -7.5, -3.5), hi(12.5, 3.5, 5.5);  // box of the spheres, plus 1.5
  for (int a = 0; a < 3; ++a) {
    EXPECT_LE(first[a], lo[a] + 1e-9);
    EXPECT_GE(last[a], hi[a] - 1e-9);
    EXPECT_LT(last[a] - first[a], hi[a] - lo[a] + s[a] + 1e-9);  // no more than one extra voxel
  }
  // nothing is clipped: each sphere keeps every voxel of the grid's lattice, extended beyond it
  for (size_t n = 0; n < c.size(); ++n) {
    size_t lattice = 0;
    for (int64_t k = -10; k < g.size[2] + 10; ++k)
      for (int64_t j = -10; j < g.size[1] + 10; ++j)
        for (int64_t i = -10; i < g.size[0] + 10; ++i)
          lattice += (g.index_to_physical(Vec3(double(i), double(j), double(k))) - c[n]).squaredNorm() < r[n] * r[n];
    EXPECT_EQ(count(draw_spheres(g, {c[n]}, {r[n]})), lattice) << n;
  }

  expect_input_error([&] { grid_around_spheres(c, r, Vec3(0, 1, 1), 0); }, "--spacing", "> 0");
  expect_input_error([&] { grid_around_spheres(c, r, Vec3(1, 1, NAN), 0); }, "--spacing", "finite");
  expect_input_error([&] { grid_around_spheres(c, r, s, -1); }, "--margin", ">= 0");
  expect_input_error([&] { grid_around_spheres({}, {}, s, 0); }, "points", "no sphere");
  expect_input_error([&] { grid_around_spheres({Vec3(0, 0, 0)}, {1e5}, Vec3(0.1, 0.1, 0.1), 0); }, "points", "2^31");
}

TEST(DrawTubes, RoundConesMatchTheSweptSphereOnAnObliqueGrid) {
  const ImageGeometry g = oblique({34, 30, 22}, Vec3(0.5, 0.7, 1.1));
  Centreline c;
  const Vec3 mid = g.index_to_physical(Vec3(17, 15, 11));
  const int32_t a = c.add_node(mid + Vec3(-7, -3, -5), 1.0);
  const int32_t b = c.add_node(mid, 3.5);
  const int32_t d = c.add_node(mid + Vec3(6, 6, 2), 2.0);
  const int32_t e = c.add_node(mid + Vec3(1, -6, 4), 0.0);  // a cone to a point
  const int32_t f = c.add_node(mid + Vec3(0.3, 0.2, 0), 1.0);  // nested in b's sphere
  c.add_branch("a", {a, b, d});
  c.add_branch("b", {b, e});
  c.add_branch("c", {b, f});
  const Image<uint8_t> m = draw_centreline_tubes(g, c);
  size_t inside = 0, checked = 0;
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 x = g.index_to_physical(Vec3(double(i), double(j), double(k)));
        double gap = INFINITY;
        for (const auto& ed : c.edges)
          gap = std::min(gap, swept_gap(x, c.nodes[ed[0]].position_mm, c.nodes[ed[1]].position_mm,
                                        c.nodes[ed[0]].radius_mm, c.nodes[ed[1]].radius_mm));
        if (std::abs(gap) < 1e-6) continue;  // on a surface: either answer is rounding
        ++checked;
        ASSERT_EQ(m.at(i, j, k), gap < 0 ? 1 : 0) << i << "," << j << "," << k << " gap " << gap;
        inside += gap < 0;
      }
  EXPECT_GT(inside, 500u);
  EXPECT_GT(checked, g.voxel_count() * 9 / 10);
}

TEST(DrawTubes, IsolatedNodeIsASphereAndErrors) {
  ImageGeometry g;
  g.size = {21, 21, 21};
  Centreline c;
  c.add_node(g.index_to_physical(Vec3(10, 10, 10)), 3.5);
  EXPECT_EQ(count(draw_centreline_tubes(g, c)), count(draw_spheres(g, {c.nodes[0].position_mm}, {3.5})));
  c.nodes[0].radius_mm = -1;
  expect_input_error([&] { draw_centreline_tubes(g, c); }, "centreline", ">= 0");
  expect_input_error([&] { draw_centreline_tubes(g, Centreline{}); }, "centreline", "no node");
  Centreline bad;
  bad.add_node(Vec3(0, 0, 0), 1.0);
  bad.edges.push_back({0, 5});
  expect_input_error([&] { draw_centreline_tubes(g, bad); }, "centreline", "out of range");
}

TEST(Reconstruct, PhantomSpheresOfTheSkeletonAreInsideTheLumenWithHighDice) {
  const Phantom& ph = coarse_phantom();
  const SkeletalPoints sp = skeletal_points(ph.lumen);
  const Image<uint8_t> m = draw_spheres(ph.lumen.geometry, sp.points_mm, sp.radius_mm);
  size_t outside = 0;
  for (size_t n = 0; n < m.voxels.size(); ++n) outside += m.voxels[n] && !ph.lumen.voxels[n];
  EXPECT_EQ(outside, 0u) << "spheres of radius = distance to the background must not cover background";
  const double dsc = dice(m, ph.lumen);
  EXPECT_GE(dsc, 0.9) << dsc;
}

TEST(Reconstruct, PhantomCentrelineTubesMatchTheLumen) {
  const Phantom& ph = coarse_phantom();
  const Image<uint8_t> m = draw_centreline_tubes(ph.lumen.geometry, ph.centreline);
  const double dsc = dice(m, ph.lumen);
  EXPECT_GE(dsc, 0.95) << dsc;
}
