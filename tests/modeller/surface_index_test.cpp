// surface_index.cpp: closest points against a brute force over every triangle on an icosphere and
// a contoured winding tube, the sign against plane tests (convex) and ray parity (the tube), exact
// values on a cube, the distance bound, zero-area triangles, refusals and concurrent queries.
#include <gtest/gtest.h>

#include <cstdio>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <thread>
#include <utility>
#include <vector>

#include "expect_input_error.h"
#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/contour.h"
#include "vasculab/modeller/surface_index.h"

namespace vasculab {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// ---- fixtures --------------------------------------------------------------------------------------

// uniform in [lo, hi) from the top 53 bits (the same numbers on every standard library)
struct Random {
  std::mt19937_64 gen;
  explicit Random(uint64_t seed) : gen(seed) {}
  double uniform(double lo = 0.0, double hi = 1.0) { return lo + (hi - lo) * double(gen() >> 11) * 0x1p-53; }
  Vec3 in_box(const Vec3& lo, const Vec3& hi) { return Vec3(uniform(lo.x(), hi.x()), uniform(lo.y(), hi.y()), uniform(lo.z(), hi.z())); }
  Vec3 direction() {
    for (;;) {
      const Vec3 v(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1));
      if (v.squaredNorm() > 1e-4 && v.squaredNorm() <= 1.0) return v.normalized();
    }
  }
  size_t index(size_t n) { return std::min(n - 1, static_cast<size_t>(uniform() * double(n))); }
};

// an icosahedron subdivided `levels` times, on a sphere of radius r about the origin, outward
SurfaceMesh icosphere(double r, int levels) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  SurfaceMesh s;
  for (const Vec3& v : {Vec3(-1, t, 0), Vec3(1, t, 0), Vec3(-1, -t, 0), Vec3(1, -t, 0), Vec3(0, -1, t), Vec3(0, 1, t),
                        Vec3(0, -1, -t), Vec3(0, 1, -t), Vec3(t, 0, -1), Vec3(t, 0, 1), Vec3(-t, 0, -1), Vec3(-t, 0, 1)})
    s.vertices_mm.push_back(v.normalized());
  s.triangles = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                 {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                 {3, 8, 9},  {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int32_t, int32_t>, int32_t> mid;
    auto middle = [&](int32_t a, int32_t b) {
      const auto key = std::minmax(a, b);
      const auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      s.vertices_mm.push_back((s.vertices_mm[size_t(a)] + s.vertices_mm[size_t(b)]).normalized());
      return mid[key] = static_cast<int32_t>(s.vertices_mm.size() - 1);
    };
    std::vector<std::array<int32_t, 3>> finer;
    for (const auto& f : s.triangles) {
      const int32_t ab = middle(f[0], f[1]), bc = middle(f[1], f[2]), ca = middle(f[2], f[0]);
      finer.push_back({f[0], ab, ca});
      finer.push_back({f[1], bc, ab});
      finer.push_back({f[2], ca, bc});
      finer.push_back({ab, bc, ca});
    }
    s.triangles = std::move(finer);
  }
  for (Vec3& v : s.vertices_mm) v *= r;
  return s;
}

// the cube [0, 2]^3, two triangles a face, outward; with `sliver`, the top face's front edge is
// split at (1, 0, 2) and the T-junction closed by a zero-area triangle
SurfaceMesh cube(bool sliver = false) {
  SurfaceMesh s;
  for (int i = 0; i < 8; ++i) s.vertices_mm.emplace_back(2.0 * (i & 1), 2.0 * ((i >> 1) & 1), 2.0 * ((i >> 2) & 1));
  auto quad = [&](int32_t a, int32_t b, int32_t c, int32_t d) {
    s.triangles.push_back({a, b, c});
    s.triangles.push_back({a, c, d});
  };
  quad(0, 2, 3, 1);  // z = 0
  quad(0, 1, 5, 4);  // y = 0
  quad(2, 6, 7, 3);  // y = 2
  quad(0, 4, 6, 2);  // x = 0
  quad(1, 3, 7, 5);  // x = 2
  if (!sliver) {
    quad(4, 5, 7, 6);  // z = 2
  } else {
    s.vertices_mm.emplace_back(1.0, 0.0, 2.0);
    s.triangles.push_back({4, 8, 7});
    s.triangles.push_back({8, 5, 7});
    s.triangles.push_back({4, 7, 6});
    s.triangles.push_back({4, 5, 8});  // zero area: 8 lies on the edge 4-5
  }
  return s;
}

// a 4 x 4 x 2 mm block with a sharp V notch cut from its top side down to the line x = 2, y = 1
// (the walls meet at about 7.6 degrees): the polygon below extruded along z, outward
const std::vector<Vec3>& notch_polygon() {
  static const std::vector<Vec3> v = {{0, 0, 0}, {4, 0, 0}, {4, 4, 0}, {2.2, 4, 0}, {2, 1, 0}, {1.8, 4, 0}, {0, 4, 0}};
  return v;
}

SurfaceMesh notched_block() {
  const auto& poly = notch_polygon();
  const auto n = static_cast<int32_t>(poly.size());
  SurfaceMesh s;
  for (const Vec3& v : poly) s.vertices_mm.push_back(v);
  for (const Vec3& v : poly) s.vertices_mm.push_back(v + Vec3(0, 0, 2));
  for (int32_t i = 0; i < n; ++i) {
    const int32_t j = (i + 1) % n;
    s.triangles.push_back({i, j, j + n});
    s.triangles.push_back({i, j + n, i + n});
  }
  // both caps as fans from the notch's tip (vertex 4), which sees the whole polygon
  for (int32_t i = 5; i != 3; i = (i + 1) % n) {
    const int32_t j = (i + 1) % n;
    s.triangles.push_back({4 + n, i + n, j + n});
    s.triangles.push_back({4, j, i});
  }
  return s;
}

// inside the notched block: inside the polygon (crossing count) and 0 < z < 2
bool inside_notched_block(const Vec3& p) {
  if (!(p.z() > 0 && p.z() < 2)) return false;
  const auto& v = notch_polygon();
  bool in = false;
  for (size_t i = 0, j = v.size() - 1; i < v.size(); j = i++)
    if ((v[i].y() > p.y()) != (v[j].y() > p.y()) &&
        p.x() < v[j].x() + (p.y() - v[j].y()) * (v[i].x() - v[j].x()) / (v[i].y() - v[j].y()))
      in = !in;
  return in;
}

// a tube of radius 2 mm about the axis y = 3 sin(2 pi x / 25), 0 <= x <= 30 mm, round-ended: the
// marching cubes of its mask at `spacing_mm`
SurfaceMesh winding_tube(double spacing_mm) {
  std::vector<Vec3> axis;
  for (int k = 0; k <= 600; ++k) {
    const double x = 30.0 * k / 600;
    axis.emplace_back(x, 3.0 * std::sin(2.0 * M_PI * x / 25.0), 0.0);
  }
  ImageGeometry g;
  g.origin_mm = Vec3(-3.0, -6.0, -3.0);
  g.spacing_mm = Vec3::Constant(spacing_mm);
  const Vec3 hi(33.0, 6.0, 3.0);
  for (int a = 0; a < 3; ++a) g.size[a] = static_cast<int64_t>(std::ceil((hi[a] - g.origin_mm[a]) / spacing_mm)) + 1;
  Image<uint8_t> mask(g, 0);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 p = g.index_to_physical(Vec3(double(i), double(j), double(k)));
        double d2 = kInf;
        for (size_t s = 0; s + 1 < axis.size(); ++s) {
          const Vec3 ab = axis[s + 1] - axis[s];
          const double t = std::clamp((p - axis[s]).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
          d2 = std::min(d2, (p - axis[s] - t * ab).squaredNorm());
        }
        mask.at(i, j, k) = d2 < 4.0 ? 1 : 0;
      }
  return contour_mask(mask, true);
}

// ---- independent answers -------------------------------------------------------------------------

double segment_distance(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (p - (a + t * ab)).norm();
}

// unsigned distance to a triangle: to its plane when the foot lies inside, else to its sides
double triangle_distance(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 n = (b - a).cross(c - a);
  if (n.squaredNorm() > 0) {
    const Vec3 u = n.normalized();
    const double h = (p - a).dot(u);
    const Vec3 f = p - h * u;
    if ((b - a).cross(f - a).dot(n) >= 0 && (c - b).cross(f - b).dot(n) >= 0 && (a - c).cross(f - c).dot(n) >= 0)
      return std::abs(h);
  }
  return std::min({segment_distance(p, a, b), segment_distance(p, b, c), segment_distance(p, c, a)});
}

const Vec3& corner(const SurfaceMesh& s, size_t t, int k) { return s.vertices_mm[size_t(s.triangles[t][size_t(k)])]; }

double brute_distance(const SurfaceMesh& s, const Vec3& p) {
  double best = kInf;
  for (size_t t = 0; t < s.triangles.size(); ++t) best = std::min(best, triangle_distance(p, corner(s, t, 0), corner(s, t, 1), corner(s, t, 2)));
  return best;
}

// inside a closed surface: an odd number of crossings of a ray in a fixed generic direction
// (Moller-Trumbore)
bool inside_by_parity(const SurfaceMesh& s, const Vec3& p) {
  const Vec3 dir = Vec3(0.5287, 0.3127, 0.7891).normalized();
  int crossings = 0;
  for (size_t t = 0; t < s.triangles.size(); ++t) {
    const Vec3 &a = corner(s, t, 0), &b = corner(s, t, 1), &c = corner(s, t, 2);
    const Vec3 e1 = b - a, e2 = c - a, h = dir.cross(e2);
    const double det = e1.dot(h);
    if (std::abs(det) < 1e-14) continue;
    const Vec3 sv = p - a;
    const double u = sv.dot(h) / det;
    if (u < 0 || u > 1) continue;
    const Vec3 q = sv.cross(e1);
    const double v = dir.dot(q) / det;
    if (v < 0 || u + v > 1) continue;
    if (e2.dot(q) / det > 0) ++crossings;
  }
  return crossings % 2 == 1;
}

// a point within `offset` mm of a random triangle (along its normal), and that triangle's vertices
Vec3 near_surface(const SurfaceMesh& s, Random& rnd, double offset) {
  const size_t t = rnd.index(s.triangles.size());
  double u = rnd.uniform(), v = rnd.uniform();
  if (u + v > 1) u = 1 - u, v = 1 - v;
  const Vec3 &a = corner(s, t, 0), &b = corner(s, t, 1), &c = corner(s, t, 2);
  return a + u * (b - a) + v * (c - a) + rnd.uniform(-offset, offset) * (b - a).cross(c - a).normalized();
}

void bounds(const SurfaceMesh& s, Vec3& lo, Vec3& hi) {
  lo = Vec3::Constant(kInf), hi = -lo;
  for (const Vec3& v : s.vertices_mm) lo = lo.cwiseMin(v), hi = hi.cwiseMax(v);
}

// every answer against the brute force: distance, the point on the reported triangle, a unit normal
void expect_like_brute_force(const SurfaceMesh& s, const std::vector<Vec3>& points, bool check_sign_by_parity) {
  const SurfaceIndex index(s);
  ASSERT_EQ(index.triangle_count(), s.triangles.size());
  double worst = 0.0;
  int signs = 0;
  for (const Vec3& p : points) {
    SurfaceHit hit;
    ASSERT_TRUE(index.closest(p, kInf, hit));
    const double exact = brute_distance(s, p);
    worst = std::max(worst, std::abs(std::abs(hit.signed_distance_mm) - exact));
    ASSERT_GE(hit.triangle, 0);
    ASSERT_LT(size_t(hit.triangle), s.triangles.size());
    const size_t t = size_t(hit.triangle);
    EXPECT_NEAR(triangle_distance(hit.point_mm, corner(s, t, 0), corner(s, t, 1), corner(s, t, 2)), 0.0, 1e-12);
    EXPECT_NEAR((p - hit.point_mm).norm(), std::abs(hit.signed_distance_mm), 1e-12);
    EXPECT_NEAR(hit.normal.norm(), 1.0, 1e-12);
    if (check_sign_by_parity && exact > 1e-6) {
      EXPECT_EQ(hit.signed_distance_mm < 0, inside_by_parity(s, p)) << "at " << p.transpose() << " distance " << hit.signed_distance_mm;
      ++signs;
    }
    // bounded at 0.5 mm: found exactly when the brute force is within it (clear of the bound)
    if (std::abs(exact - 0.5) > 1e-9) {
      SurfaceHit bounded;
      EXPECT_EQ(index.closest(p, 0.5, bounded), exact <= 0.5);
      if (exact <= 0.5) {
        EXPECT_EQ(bounded.signed_distance_mm, hit.signed_distance_mm);
      }
    }
  }
  EXPECT_LE(worst, 1e-9) << "largest difference from the brute force, mm";
  if (check_sign_by_parity) {
    EXPECT_GT(signs, int(points.size()) * 9 / 10);
  }
}

// 1000 points in the box around s (2 mm beyond it) and 1000 within 1 mm of it
std::vector<Vec3> test_points(const SurfaceMesh& s, uint64_t seed) {
  Random rnd(seed);
  Vec3 lo, hi;
  bounds(s, lo, hi);
  std::vector<Vec3> pts;
  for (int k = 0; k < 1000; ++k) pts.push_back(rnd.in_box(lo - Vec3::Constant(2.0), hi + Vec3::Constant(2.0)));
  for (int k = 0; k < 1000; ++k) pts.push_back(near_surface(s, rnd, 1.0));
  return pts;
}

// ---- tests -----------------------------------------------------------------------------------------

TEST(SurfaceIndex, MatchesBruteForceOnAnIcosphere) {
  const SurfaceMesh s = icosphere(5.0, 3);
  ASSERT_EQ(s.triangles.size(), 1280u);
  expect_like_brute_force(s, test_points(s, 1), false);
}

TEST(SurfaceIndex, MatchesBruteForceAndRayParityOnAContouredTube) {
  const SurfaceMesh s = winding_tube(0.4);
  ASSERT_GT(s.triangles.size(), 3000u);
  expect_like_brute_force(s, test_points(s, 2), true);
}

TEST(SurfaceIndex, SignIsExactNearVerticesAndEdgesOfASphere) {
  // a convex surface: inside exactly when below every face's plane
  const SurfaceMesh s = icosphere(5.0, 2);
  const SurfaceIndex index(s);
  auto plane_excess = [&](const Vec3& p) {
    double m = -kInf;
    for (size_t t = 0; t < s.triangles.size(); ++t) {
      const Vec3 n = (corner(s, t, 1) - corner(s, t, 0)).cross(corner(s, t, 2) - corner(s, t, 0)).normalized();
      m = std::max(m, (p - corner(s, t, 0)).dot(n));
    }
    return m;
  };
  Random rnd(3);
  int inside = 0, outside = 0;
  for (int k = 0; k < 2000; ++k) {
    // a vertex, an edge's midpoint or a point on an edge, moved by 1e-7 to 1e-2 mm
    const size_t t = rnd.index(s.triangles.size());
    const int e = static_cast<int>(rnd.index(3));
    const Vec3 &a = corner(s, t, e), &b = corner(s, t, (e + 1) % 3);
    const int kind = k % 3;
    const Vec3 base = kind == 0 ? a : kind == 1 ? Vec3(0.5 * (a + b)) : Vec3(a + rnd.uniform() * (b - a));
    const Vec3 p = base + std::pow(10.0, rnd.uniform(-7.0, -2.0)) * rnd.direction();
    const double excess = plane_excess(p);
    if (std::abs(excess) < 1e-12) continue;
    SurfaceHit hit;
    ASSERT_TRUE(index.closest(p, kInf, hit));
    EXPECT_EQ(hit.signed_distance_mm < 0, excess < 0) << "at " << p.transpose() << " kind " << kind;
    EXPECT_NEAR(std::abs(hit.signed_distance_mm), brute_distance(s, p), 1e-12);
    (excess < 0 ? inside : outside) += 1;
  }
  EXPECT_GT(inside, 500);
  EXPECT_GT(outside, 500);
  // deep inside and far outside
  for (int k = 0; k < 200; ++k) {
    const Vec3 d = rnd.direction();
    SurfaceHit in, out;
    ASSERT_TRUE(index.closest(d * rnd.uniform(0.0, 4.5), kInf, in));
    ASSERT_TRUE(index.closest(d * rnd.uniform(5.5, 50.0), kInf, out));
    EXPECT_LT(in.signed_distance_mm, 0.0);
    EXPECT_GT(out.signed_distance_mm, 0.0);
  }
}

TEST(SurfaceIndex, SignIsExactAroundASharpNotch) {
  // inside points beyond a sharp reflex edge are where one face's normal gives the wrong sign
  const SurfaceMesh s = notched_block();
  const SurfaceIndex index(s);
  Random rnd(4);
  int inside = 0, outside = 0;
  for (int k = 0; k < 3000; ++k) {
    const Vec3 p = k % 3 == 0 ? rnd.in_box(Vec3(-0.5, -0.5, -0.5), Vec3(4.5, 4.5, 2.5))
                 : k % 3 == 1 ? rnd.in_box(Vec3(1.7, 0.6, -0.3), Vec3(2.3, 1.4, 2.3))
                              : Vec3(2.0, 1.0, k % 2 ? 0.0 : 2.0) + std::pow(10.0, rnd.uniform(-6.0, -0.5)) * rnd.direction();
    const double exact = brute_distance(s, p);
    if (exact < 1e-9) continue;
    SurfaceHit hit;
    ASSERT_TRUE(index.closest(p, kInf, hit));
    EXPECT_NEAR(std::abs(hit.signed_distance_mm), exact, 1e-12);
    const bool in = inside_notched_block(p);
    EXPECT_EQ(hit.signed_distance_mm < 0, in) << "at " << p.transpose() << " distance " << hit.signed_distance_mm;
    (in ? inside : outside) += 1;
  }
  EXPECT_GT(inside, 800);
  EXPECT_GT(outside, 800);
}

TEST(SurfaceIndex, ExactDistancesAndNormalsOnACube) {
  const SurfaceIndex index(cube());
  struct Case {
    Vec3 p, point, normal;
    double distance;
  };
  const double r2 = 1.0 / std::sqrt(2.0), r3 = 1.0 / std::sqrt(3.0);
  const Case cases[] = {
      {{0.5, 1.2, 2.75}, {0.5, 1.2, 2.0}, {0, 0, 1}, 0.75},                  // over the top face
      {{0.5, 1.2, 1.9}, {0.5, 1.2, 2.0}, {0, 0, 1}, -0.1},                   // under it, inside
      {{1.3, 1.3, 2.5}, {1.3, 1.3, 2.0}, {0, 0, 1}, 0.5},                    // over the face's diagonal
      {{2.3, 1.0, 2.4}, {2.0, 1.0, 2.0}, {r2, 0, r2}, 0.5},                  // beyond the edge x = z = 2
      {{2.1, 2.2, 2.2}, {2.0, 2.0, 2.0}, {r3, r3, r3}, 0.3},                 // beyond the corner (2, 2, 2)
      {{-0.2, -0.1, -0.2}, {0.0, 0.0, 0.0}, {-r3, -r3, -r3}, 0.3},           // beyond the corner (0, 0, 0)
      {{2.0, 1.0, 2.0}, {2.0, 1.0, 2.0}, {r2, 0, r2}, 0.0},                  // on the edge
      {{2.0, 2.0, 2.0}, {2.0, 2.0, 2.0}, {r3, r3, r3}, 0.0},                 // on the corner
      {{0.25, 0.0, 1.5}, {0.25, 0.0, 1.5}, {0, -1, 0}, 0.0},                 // on a face
  };
  for (const Case& c : cases) {
    SurfaceHit hit;
    ASSERT_TRUE(index.closest(c.p, kInf, hit)) << c.p.transpose();
    EXPECT_NEAR(hit.signed_distance_mm, c.distance, 1e-14) << c.p.transpose();
    EXPECT_LT((hit.point_mm - c.point).norm(), 1e-14) << c.p.transpose() << " got " << hit.point_mm.transpose();
    EXPECT_LT((hit.normal - c.normal).norm(), 1e-14) << c.p.transpose() << " got " << hit.normal.transpose();
  }
  // the centre, 1 mm from all six faces: one of them
  SurfaceHit hit;
  ASSERT_TRUE(index.closest(Vec3(1, 1, 1), kInf, hit));
  EXPECT_EQ(hit.signed_distance_mm, -1.0);
  EXPECT_EQ(hit.normal.cwiseAbs().sum(), 1.0) << hit.normal.transpose();
  EXPECT_LT((hit.point_mm - Vec3(1, 1, 1) - hit.normal).norm(), 1e-14);
}

TEST(SurfaceIndex, SmoothNormalsAreContinuousAcrossEdgesAndNearTheSphere) {
  // icosphere of radius 5 mm, level 3 (facets about 0.6 mm): just inside the surface on either side
  // of an edge the face normals differ by the dihedral angle, the smooth ones hardly; everywhere
  // the smooth normal is closer to the sphere's own (the radial direction) than the facet's is
  const SurfaceMesh s = icosphere(5.0, 3);
  const SurfaceIndex index(s);
  Random rnd(8);
  double worst_jump_smooth = 0.0, largest_jump_face = 0.0, worst_radial = 0.0, worst_radial_face = 0.0;
  for (int k = 0; k < 500; ++k) {
    const size_t t = rnd.index(s.triangles.size());
    const int e = static_cast<int>(rnd.index(3));
    const Vec3 &a = corner(s, t, e), &b = corner(s, t, (e + 1) % 3);
    const Vec3 on_edge = a + rnd.uniform(0.2, 0.8) * (b - a);
    // across the edge, tangentially, 1e-4 mm either way, and 0.05 mm inside
    const Vec3 radial = on_edge.normalized(), across = radial.cross((b - a).normalized());
    SurfaceHit h1, h2;
    ASSERT_TRUE(index.closest(on_edge - 0.05 * radial + 1e-4 * across, kInf, h1));
    ASSERT_TRUE(index.closest(on_edge - 0.05 * radial - 1e-4 * across, kInf, h2));
    worst_jump_smooth = std::max(worst_jump_smooth, (h1.smooth_normal - h2.smooth_normal).norm());
    largest_jump_face = std::max(largest_jump_face, (h1.normal - h2.normal).norm());
    for (const SurfaceHit* h : {&h1, &h2}) {
      EXPECT_NEAR(h->smooth_normal.norm(), 1.0, 1e-12);
      worst_radial = std::max(worst_radial, (h->smooth_normal - h->point_mm.normalized()).norm());
      worst_radial_face = std::max(worst_radial_face, (h->normal - h->point_mm.normalized()).norm());
    }
  }
  // the facets meet at about 0.12 rad: where the closest facet changes across the edge their
  // normals jump by that; the blend moves by the curvature over 2e-4 mm (4e-5) and a little more
  // where the closest triangle changes
  EXPECT_GT(largest_jump_face, 0.05);
  EXPECT_LT(worst_jump_smooth, 1e-2);
  EXPECT_LT(worst_radial, 0.5 * worst_radial_face);
  std::printf("smooth normal: jump across edges <= %.2e (faces up to %.3f), off the radial <= %.4f (faces %.4f)\n", worst_jump_smooth,
              largest_jump_face, worst_radial, worst_radial_face);
}

TEST(SurfaceIndex, MaxDistanceBoundsTheSearch) {
  const SurfaceIndex index(cube());
  SurfaceHit hit;
  hit.triangle = 99;
  // (1, 1, 3) is exactly 1 mm above the top face
  EXPECT_FALSE(index.closest(Vec3(1, 1, 3), 0.999999, hit));
  EXPECT_EQ(hit.triangle, 99) << "a miss leaves the hit alone";
  ASSERT_TRUE(index.closest(Vec3(1, 1, 3), 1.0, hit));
  EXPECT_EQ(hit.signed_distance_mm, 1.0);
  EXPECT_TRUE(index.closest(Vec3(1, 1, 3), 1.000001, hit));
  // nothing is within any distance of a far point but the real one
  EXPECT_FALSE(index.closest(Vec3(100, 1, 1), 97.9, hit));
  ASSERT_TRUE(index.closest(Vec3(100, 1, 1), 98.0, hit));
  EXPECT_EQ(hit.signed_distance_mm, 98.0);
  // a negative or NaN bound, a non-finite point
  EXPECT_FALSE(index.closest(Vec3(1, 1, 2), -1.0, hit));
  EXPECT_FALSE(index.closest(Vec3(1, 1, 2), std::nan(""), hit));
  EXPECT_FALSE(index.closest(Vec3(std::nan(""), 1, 2), kInf, hit));
  EXPECT_FALSE(index.closest(Vec3(kInf, 1, 2), kInf, hit));
  // zero: only a point on the surface
  EXPECT_TRUE(index.closest(Vec3(1, 1, 2), 0.0, hit));
  EXPECT_EQ(hit.signed_distance_mm, 0.0);
  EXPECT_FALSE(index.closest(Vec3(1, 1, 2.001), 0.0, hit));
}

TEST(SurfaceIndex, EmptyIndexFindsNothing) {
  SurfaceHit hit;
  const SurfaceIndex none;
  EXPECT_TRUE(none.empty());
  EXPECT_EQ(none.triangle_count(), 0u);
  EXPECT_FALSE(none.closest(Vec3::Zero(), kInf, hit));
  SurfaceMesh points_only;
  points_only.vertices_mm = {Vec3(0, 0, 0), Vec3(1, 0, 0)};
  const SurfaceIndex from_points(points_only);
  EXPECT_TRUE(from_points.empty());
  EXPECT_FALSE(from_points.closest(Vec3::Zero(), kInf, hit));
  EXPECT_FALSE(SurfaceIndex(cube()).empty());
}

TEST(SurfaceIndex, BadTrianglesAreRefused) {
  SurfaceMesh s = cube();
  s.triangles[5][1] = 8;
  test::expect_input_error([&] { SurfaceIndex index(s); }, "surface", "triangle 5 has vertex index 8: accepted 0 to 7");
  s.triangles[5][1] = -1;
  const std::string message = test::input_error_of([&] { SurfaceIndex index(s); });
  EXPECT_NE(message.find("surface: triangle 5 has vertex index -1"), std::string::npos) << message;
  s = cube();
  s.vertices_mm[3].y() = std::nan("");
  test::expect_input_error([&] { SurfaceIndex index(s); }, "surface", "vertex 3 is not finite");
  SurfaceMesh no_vertices;
  no_vertices.triangles = {{0, 1, 2}};
  test::expect_input_error([&] { SurfaceIndex index(no_vertices); }, "surface", "the surface has no vertices");
}

TEST(SurfaceIndex, ZeroAreaTrianglesGiveFiniteNormalsAndRightSigns) {
  // a cube whose top front edge holds a T-junction closed by a zero-area triangle
  const SurfaceMesh s = cube(true);
  const SurfaceIndex index(s);
  Random rnd(5);
  for (int k = 0; k < 2000; ++k) {
    // around the split edge (x in [0, 2], y = 0, z = 2), inside and outside
    const Vec3 p(rnd.uniform(-0.5, 2.5), rnd.uniform(-0.5, 0.5), rnd.uniform(1.5, 2.5));
    const bool inside = (p.array() > 0.0).all() && (p.array() < 2.0).all();
    const bool outside = (p.array() < 0.0).any() || (p.array() > 2.0).any();
    if (!inside && !outside) continue;
    SurfaceHit hit;
    ASSERT_TRUE(index.closest(p, kInf, hit));
    ASSERT_TRUE(hit.normal.allFinite());
    EXPECT_NEAR(hit.normal.norm(), 1.0, 1e-12);
    EXPECT_NEAR(std::abs(hit.signed_distance_mm), brute_distance(s, p), 1e-12);
    EXPECT_EQ(hit.signed_distance_mm < 0, inside) << "at " << p.transpose();
  }
  // on the split point and on the edge
  SurfaceHit hit;
  ASSERT_TRUE(index.closest(Vec3(1, 0, 2), kInf, hit));
  EXPECT_EQ(hit.signed_distance_mm, 0.0);
  EXPECT_TRUE(hit.normal.allFinite());
  // a lone zero-area triangle and a triangle shrunk to a point: the direction to the query point
  SurfaceMesh flat;
  flat.vertices_mm = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(3, 0, 0), Vec3(5, 5, 5)};
  flat.triangles = {{0, 1, 2}, {3, 3, 3}};
  const SurfaceIndex flat_index(flat);
  ASSERT_TRUE(flat_index.closest(Vec3(2, 0, -4), kInf, hit));
  EXPECT_EQ(hit.triangle, 0);
  EXPECT_NEAR(hit.signed_distance_mm, 4.0, 1e-14);
  EXPECT_LT((hit.normal - Vec3(0, 0, -1)).norm(), 1e-14);
  ASSERT_TRUE(flat_index.closest(Vec3(5, 5, 7), kInf, hit));
  EXPECT_EQ(hit.triangle, 1);
  EXPECT_NEAR(hit.signed_distance_mm, 2.0, 1e-14);
  ASSERT_TRUE(flat_index.closest(Vec3(5, 5, 5), kInf, hit));
  EXPECT_EQ(hit.signed_distance_mm, 0.0);
  EXPECT_NEAR(hit.normal.norm(), 1.0, 1e-14);
}

// a hint only bounds the search: with the right triangle, a wrong one, one far away or an invalid
// index the answer is the same, bit for bit
TEST(SurfaceIndex, AHintGivesTheSameAnswer) {
  const SurfaceMesh s = icosphere(5.0, 4);
  const SurfaceIndex index(s);
  const std::vector<Vec3> pts = test_points(s, 6);
  Random rnd(12);
  for (size_t k = 0; k < pts.size(); ++k) {
    SurfaceHit plain;
    ASSERT_TRUE(index.closest(pts[k], kInf, plain));
    const int hints[] = {plain.triangle, static_cast<int>(rnd.index(s.triangles.size())), -1,
                         static_cast<int>(s.triangles.size()) + 5, (plain.triangle + 1) % static_cast<int>(s.triangles.size())};
    for (const int h : hints) {
      SurfaceHit hinted;
      ASSERT_TRUE(index.closest(pts[k], kInf, hinted, h));
      ASSERT_EQ(hinted.triangle, plain.triangle) << "hint " << h;
      ASSERT_EQ(hinted.signed_distance_mm, plain.signed_distance_mm);
      ASSERT_EQ(hinted.point_mm, plain.point_mm);
      ASSERT_EQ(hinted.normal, plain.normal);
    }
    // a bound the hint's triangle lies outside of still finds nothing nearer than it can
    SurfaceHit bounded;
    EXPECT_EQ(index.closest(pts[k], 0.5 * std::abs(plain.signed_distance_mm), bounded, plain.triangle),
              std::abs(plain.signed_distance_mm) == 0.0);
  }
}

TEST(SurfaceIndex, ConcurrentQueriesMatchSerialOnesAndRepeat) {
  const SurfaceMesh s = icosphere(5.0, 4);
  const SurfaceIndex index(s), again(s);
  const std::vector<Vec3> pts = test_points(s, 6);
  std::vector<SurfaceHit> serial(pts.size());
  for (size_t k = 0; k < pts.size(); ++k) ASSERT_TRUE(index.closest(pts[k], kInf, serial[k]));
  std::vector<std::vector<SurfaceHit>> hits(4, std::vector<SurfaceHit>(pts.size()));
  std::vector<std::thread> threads;
  for (size_t w = 0; w < hits.size(); ++w)
    threads.emplace_back([&, w] {
      for (size_t k = 0; k < pts.size(); ++k) (w % 2 ? again : index).closest(pts[k], kInf, hits[w][k]);
    });
  for (std::thread& t : threads) t.join();
  for (const auto& h : hits)
    for (size_t k = 0; k < pts.size(); ++k) {
      ASSERT_EQ(h[k].triangle, serial[k].triangle);
      ASSERT_EQ(h[k].signed_distance_mm, serial[k].signed_distance_mm);
      ASSERT_EQ(h[k].point_mm, serial[k].point_mm);
      ASSERT_EQ(h[k].normal, serial[k].normal);
    }
}

}  // namespace
}  // namespace vasculab
