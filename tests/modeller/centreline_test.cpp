// Centreline extraction against the synthetic phantom's ground truth, the shared VMTK aorta, and
// itself on split volumes. Distances are measured here, independently, point to polyline.
#include "vasculab/modeller/centreline.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/centreline_tools.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/mesh_io.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/modeller/reconstruct.h"

namespace vasculab {
namespace {

/// distance from p to segment ab, and the parameter of the nearest point
double segment_distance(const Vec3& p, const Vec3& a, const Vec3& b, double* t_out = nullptr) {
  const Vec3 ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0.0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  if (t_out) *t_out = t;
  return (a + t * ab - p).norm();
}

struct Nearest {
  double distance = 1e300;
  double radius = 0.0;  ///< the reference radius interpolated at the nearest point
};

/// nearest point of any edge of `c` to p
Nearest nearest_on(const Centreline& c, const Vec3& p) {
  Nearest best;
  for (const auto& e : c.edges) {
    const auto& a = c.nodes[static_cast<size_t>(e[0])];
    const auto& b = c.nodes[static_cast<size_t>(e[1])];
    double t = 0.0;
    const double d = segment_distance(p, a.position_mm, b.position_mm, &t);
    if (d < best.distance) best = {d, a.radius_mm + t * (b.radius_mm - a.radius_mm)};
  }
  return best;
}

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(std::min<double>(static_cast<double>(v.size()) - 1, q * static_cast<double>(v.size())))];
}

double mean(const std::vector<double>& v) {
  double s = 0.0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}

bool inside(const Image<uint8_t>& mask, const Vec3& p) {
  const Vec3 c = mask.geometry.physical_to_index(p);
  const int64_t i = std::llround(c[0]), j = std::llround(c[1]), k = std::llround(c[2]);
  return mask.geometry.contains(i, j, k) && mask.at(i, j, k) != 0;
}

const Phantom& phantom_1mm() {
  static const Phantom ph = [] {
    PhantomOptions o;
    o.size = {150, 130, 300};
    o.spacing_mm = Vec3(1.0, 1.0, 1.0);
    return make_phantom(o);
  }();
  return ph;
}

struct Accuracy {
  double mean_mm = 0, p95_mm = 0, radius_bad_fraction = 0, radius_median_rel = 0;
  size_t points = 0;
};

/// our points against the truth: distance, and radius error relative to max(10%, 0.5 voxel)
Accuracy accuracy(const Centreline& ours, const Centreline& truth, double voxel_mm) {
  std::vector<double> d, rel;
  size_t bad = 0;
  for (const auto& n : ours.nodes) {
    const Nearest t = nearest_on(truth, n.position_mm);
    d.push_back(t.distance);
    const double err = std::abs(n.radius_mm - t.radius);
    if (err > std::max(0.1 * t.radius, 0.5 * voxel_mm)) ++bad;
    rel.push_back(err / t.radius);
  }
  Accuracy a;
  a.points = d.size();
  a.mean_mm = mean(d);
  a.p95_mm = percentile(d, 0.95);
  a.radius_bad_fraction = static_cast<double>(bad) / static_cast<double>(d.size());
  a.radius_median_rel = percentile(rel, 0.5);
  return a;
}

std::vector<int> degrees(const Centreline& c) {
  std::vector<int> deg(c.nodes.size(), 0);
  for (const auto& e : c.edges) {
    ++deg[static_cast<size_t>(e[0])];
    ++deg[static_cast<size_t>(e[1])];
  }
  return deg;
}

TEST(Centreline, PhantomMatchesGroundTruth) {
  const Phantom& ph = phantom_1mm();
  const Centreline c = centreline_from_mask(ph.lumen);
  const double h = ph.lumen.geometry.spacing_mm.maxCoeff();
  const Accuracy a = accuracy(c, ph.centreline, h);
  std::printf("phantom 1 mm: %zu points, mean %.3f mm, p95 %.3f mm, radius outside tolerance %.1f%%, median %.1f%%\n",
              a.points, a.mean_mm, a.p95_mm, 100 * a.radius_bad_fraction, 100 * a.radius_median_rel);
  EXPECT_LE(a.mean_mm, 0.5 * h);
  EXPECT_LE(a.p95_mm, 1.0 * h);
  EXPECT_LE(a.radius_bad_fraction, 0.05);
  EXPECT_LE(a.radius_median_rel, 0.10);

  // the same topology as the truth
  const CentrelineSummary ours = summarize_centreline(c);
  const CentrelineSummary truth = summarize_centreline(ph.centreline);
  EXPECT_EQ(ours.branches, truth.branches);
  EXPECT_EQ(ours.bifurcations, truth.bifurcations);
  EXPECT_EQ(ours.endpoints, truth.endpoints);
  EXPECT_EQ(ours.loops, 0u);

  // no spur: every end of ours lies near an end of the truth (within its radius + 2 mm)
  const std::vector<int> deg = degrees(c), tdeg = degrees(ph.centreline);
  for (size_t i = 0; i < c.nodes.size(); ++i) {
    if (deg[i] != 1) continue;
    double best = 1e300;
    for (size_t t = 0; t < ph.centreline.nodes.size(); ++t)
      if (tdeg[t] == 1) {
        const auto& tn = ph.centreline.nodes[t];
        best = std::min(best, (tn.position_mm - c.nodes[i].position_mm).norm() - tn.radius_mm);
      }
    EXPECT_LE(best, 2.0) << "an end at " << c.nodes[i].position_mm.transpose() << " is not near a true end";
  }
  // every point inside the lumen
  for (const auto& n : c.nodes) EXPECT_TRUE(inside(ph.lumen, n.position_mm)) << n.position_mm.transpose();
  // the truth is covered: every true point away from the ends is near ours
  std::vector<double> back;
  for (size_t t = 0; t < ph.centreline.nodes.size(); ++t) back.push_back(nearest_on(c, ph.centreline.nodes[t].position_mm).distance);
  std::printf("truth to ours: mean %.3f mm, p95 %.3f mm\n", mean(back), percentile(back, 0.95));
  EXPECT_LE(percentile(back, 0.90), 1.0 * h);
}

TEST(Centreline, PhantomAtCoarserGrids) {
  // the same anatomy sampled at 1.5 and 2 mm: topology and accuracy in voxels hold
  for (double h : {1.5, 2.0}) {
    PhantomOptions o;
    o.size = {static_cast<int64_t>(150 / h), static_cast<int64_t>(130 / h), static_cast<int64_t>(300 / h)};
    o.spacing_mm = Vec3::Constant(h);
    const Phantom ph = make_phantom(o);
    const Centreline c = centreline_from_mask(ph.lumen);
    const Accuracy a = accuracy(c, ph.centreline, h);
    std::printf("phantom %.1f mm: mean %.3f mm, p95 %.3f mm, radius outside tolerance %.1f%%\n", h, a.mean_mm, a.p95_mm,
                100 * a.radius_bad_fraction);
    EXPECT_LE(a.mean_mm, 0.5 * h) << h;
    EXPECT_LE(a.p95_mm, 1.0 * h) << h;
    EXPECT_LE(a.radius_bad_fraction, 0.05) << h;
    const CentrelineSummary ours = summarize_centreline(c), truth = summarize_centreline(ph.centreline);
    EXPECT_EQ(ours.branches, truth.branches) << h;
    EXPECT_EQ(ours.bifurcations, truth.bifurcations) << h;
    for (const auto& n : c.nodes) EXPECT_TRUE(inside(ph.lumen, n.position_mm)) << h << ": " << n.position_mm.transpose();
  }
}

TEST(Centreline, RoughWallKeepsTopologyAndAccuracy) {
  // 5% of the lumen's boundary voxels flipped (bumps outside, dents inside), seeded. The dents
  // shrink the inscribed spheres, so radii are not compared with the smooth truth here
  const Phantom& ph = phantom_1mm();
  const ImageGeometry& g = ph.lumen.geometry;
  Image<uint8_t> rough = ph.lumen;
  std::mt19937 rng(12);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int64_t k = 1; k + 1 < g.size[2]; ++k)
    for (int64_t j = 1; j + 1 < g.size[1]; ++j)
      for (int64_t i = 1; i + 1 < g.size[0]; ++i) {
        const uint8_t v = ph.lumen.at(i, j, k);
        const bool boundary = ph.lumen.at(i - 1, j, k) != v || ph.lumen.at(i + 1, j, k) != v ||
                              ph.lumen.at(i, j - 1, k) != v || ph.lumen.at(i, j + 1, k) != v ||
                              ph.lumen.at(i, j, k - 1) != v || ph.lumen.at(i, j, k + 1) != v;
        if (boundary && u(rng) < 0.05) rough.at(i, j, k) = v ? 0 : 1;
      }
  const Centreline c = centreline_from_mask(rough);
  const Accuracy a = accuracy(c, ph.centreline, 1.0);
  std::printf("rough wall: mean %.3f mm, p95 %.3f mm, radius outside tolerance %.1f%%\n", a.mean_mm, a.p95_mm,
              100 * a.radius_bad_fraction);
  EXPECT_LE(a.mean_mm, 0.5);
  EXPECT_LE(a.p95_mm, 1.0);
  const CentrelineSummary ours = summarize_centreline(c), truth = summarize_centreline(ph.centreline);
  EXPECT_EQ(ours.branches, truth.branches);
  EXPECT_EQ(ours.bifurcations, truth.bifurcations);
  EXPECT_EQ(ours.parts, 1u);
  for (const auto& n : c.nodes) EXPECT_TRUE(inside(rough, n.position_mm)) << n.position_mm.transpose();
}

TEST(Centreline, SplitVolumeJoinsToTheWhole) {
  const Phantom& ph = phantom_1mm();
  const ImageGeometry& g = ph.lumen.geometry;
  const int64_t mid = g.size[2] / 2;
  auto half = [&](int64_t k0, int64_t k1) {
    ImageGeometry hg = g;
    hg.size[2] = k1 - k0;
    hg.origin_mm = g.index_to_physical(Vec3(0, 0, static_cast<double>(k0)));
    Image<uint8_t> m(hg, 0);
    for (int64_t k = k0; k < k1; ++k)
      for (int64_t j = 0; j < g.size[1]; ++j)
        for (int64_t i = 0; i < g.size[0]; ++i) m.at(i, j, k - k0) = ph.lumen.at(i, j, k);
    return m;
  };
  const Centreline whole = centreline_from_mask(ph.lumen);
  const Centreline a = centreline_from_mask(half(0, mid));
  const Centreline b = centreline_from_mask(half(mid, g.size[2]));
  const Centreline joined = join_centrelines({a, b});
  const double h = g.spacing_mm.maxCoeff();
  std::vector<double> d;
  for (const auto& n : joined.nodes) d.push_back(nearest_on(whole, n.position_mm).distance);
  std::vector<double> back;
  for (const auto& n : whole.nodes) back.push_back(nearest_on(joined, n.position_mm).distance);
  std::printf("split/join vs whole: max %.3f mm, p99 %.3f, back max %.3f\n", percentile(d, 1.0), percentile(d, 0.99),
              percentile(back, 1.0));
  EXPECT_LE(percentile(d, 1.0), 0.5 * h);
  EXPECT_LE(percentile(back, 1.0), 0.5 * h);
  const CentrelineSummary sj = summarize_centreline(joined), sw = summarize_centreline(whole);
  EXPECT_EQ(sj.branches, sw.branches);
  EXPECT_EQ(sj.bifurcations, sw.bifurcations);
  EXPECT_EQ(sj.parts, 1u);
}

TEST(Centreline, VmtkAortaMaskGivesThreeBranches) {
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta-final-levelset.mha");
  const AnyImage level = read_image(test::data_dir() / "vmtk-aorta/aorta-final-levelset.mha");
  const auto& f = std::get<Image<float>>(level);
  Image<uint8_t> mask(f.geometry, 0);
  for (size_t n = 0; n < mask.voxels.size(); ++n) mask.voxels[n] = f.voxels[n] < 0.0f ? 1 : 0;
  const Centreline c = centreline_from_mask(mask);
  const CentrelineSummary s = summarize_centreline(c);
  EXPECT_EQ(s.branches, 3u);
  EXPECT_EQ(s.bifurcations, 1u);
  EXPECT_EQ(s.endpoints, 3u);
  for (const auto& n : c.nodes) EXPECT_TRUE(inside(mask, n.position_mm));
}

TEST(Centreline, RootOptionPicksTheNearestEnd) {
  const Phantom& ph = phantom_1mm();
  // root at the right femoral end: the first branch starts there
  Vec3 femoral = Vec3::Zero();
  for (const auto& l : ph.landmarks)
    if (l.name == "right_femoral_access") femoral = l.position_mm;
  CentrelineOptions o;
  o.root_mm = femoral;
  const Centreline c = centreline_from_mask(ph.lumen, o);
  ASSERT_FALSE(c.branches.empty());
  EXPECT_LT((c.nodes[static_cast<size_t>(c.branches[0].nodes.front())].position_mm - femoral).norm(), 10.0);
  EXPECT_EQ(c.branches[0].parent, -1);
  for (size_t b = 1; b < c.branches.size(); ++b) EXPECT_GE(c.branches[b].parent, 0);
}

constexpr double kPi = 3.14159265358979323846;

/// a ring of tube radius 3 mm (centre radius 20 mm, in the z = 0 plane) with a stem along +x,
/// drawn from its own centreline as round cones
Image<uint8_t> ring_with_stem() {
  Centreline c;
  std::vector<int32_t> ring;
  for (int k = 0; k < 64; ++k) {
    const double a = 2 * kPi * k / 64;
    ring.push_back(c.add_node(Vec3(20 * std::cos(a), 20 * std::sin(a), 0), 3.0));
  }
  ring.push_back(ring.front());
  c.add_branch("ring", ring);
  c.add_branch("stem", {ring.front(), c.add_node(Vec3(50, 0, 0), 3.0)});
  ImageGeometry g;
  g.size = {80, 56, 16};
  g.origin_mm = Vec3(-27.5, -27.5, -7.5);
  return draw_centreline_tubes(g, c);
}

TEST(Centreline, LoopsOnlyWhenAllowed) {
  const Image<uint8_t> mask = ring_with_stem();
  const CentrelineSummary tree = summarize_centreline(centreline_from_mask(mask));
  EXPECT_EQ(tree.loops, 0u);
  CentrelineOptions o;
  o.graph.allow_loops = true;
  const Centreline c = centreline_from_mask(mask, o);
  const CentrelineSummary loop = summarize_centreline(c);
  EXPECT_EQ(loop.loops, 1u);
  EXPECT_EQ(loop.bifurcations, 1u);
  EXPECT_EQ(loop.endpoints, 1u);
  // the loop follows the ring: every point within 0.6 voxel of the circle or the stem (the
  // junction node, placed by the skeleton, is the least exact)
  for (const auto& n : c.nodes) {
    const Vec3& p = n.position_mm;
    const double to_ring = std::hypot(std::hypot(p.x(), p.y()) - 20.0, p.z());
    const double to_stem = p.x() >= 20 ? std::hypot(p.y(), p.z()) : 1e9;
    EXPECT_LT(std::min(to_ring, to_stem), 0.6) << p.transpose();
  }
}

/// a closed 64-sided tube of radius r along z from z0 to z1
SurfaceMesh tube_surface(double r, double z0, double z1) {
  SurfaceMesh m;
  const int seg = 64, rings = 30;
  for (int ring = 0; ring <= rings; ++ring)
    for (int s = 0; s < seg; ++s) {
      const double a = 2 * kPi * s / seg;
      m.vertices_mm.emplace_back(r * std::cos(a), r * std::sin(a), z0 + (z1 - z0) * ring / rings);
    }
  const int32_t bottom = static_cast<int32_t>(m.vertices_mm.size());
  m.vertices_mm.emplace_back(0, 0, z0);
  m.vertices_mm.emplace_back(0, 0, z1);
  auto v = [&](int ring, int s) { return static_cast<int32_t>(ring * seg + (s % seg)); };
  for (int ring = 0; ring < rings; ++ring)
    for (int s = 0; s < seg; ++s) {
      m.triangles.push_back({v(ring, s), v(ring, s + 1), v(ring + 1, s + 1)});
      m.triangles.push_back({v(ring, s), v(ring + 1, s + 1), v(ring + 1, s)});
    }
  for (int s = 0; s < seg; ++s) {
    m.triangles.push_back({bottom, v(0, s + 1), v(0, s)});
    m.triangles.push_back({bottom + 1, v(rings, s), v(rings, s + 1)});
  }
  return m;
}

TEST(Centreline, SurfaceGivesExactRadiiDistanceMapCloseOnes) {
  const double r = 4.0;
  const SurfaceMesh tube = tube_surface(r, -20, 20);
  ImageGeometry g;
  g.size = {24, 24, 50};
  g.spacing_mm = Vec3(0.5, 0.5, 1.0);
  g.origin_mm = Vec3(-5.75, -5.75, -24.5);
  const Image<uint8_t> mask = voxelise_surface(tube, g);
  const double inradius = r * std::cos(kPi / 64);  // the polygon's, the exact answer
  const Centreline exact = centreline_from_mask(mask, {}, &tube);
  const Centreline dt = centreline_from_mask(mask);
  size_t checked = 0;
  for (const Centreline* c : {&exact, &dt})
    for (const auto& n : c->nodes) {
      if (std::abs(n.position_mm.z()) > 20 - 2 * r) continue;
      ++checked;
      EXPECT_LT(std::hypot(n.position_mm.x(), n.position_mm.y()), 0.25);
      if (c == &exact) {
        // distance to the facets from a point within 0.25 mm of the axis
        EXPECT_NEAR(n.radius_mm, inradius, 0.26);
        EXPECT_NEAR(n.radius_mm, inradius - std::hypot(n.position_mm.x(), n.position_mm.y()), 0.02);
      } else {
        EXPECT_NEAR(n.radius_mm, r, 0.5 * 0.5);  // half the in-plane voxel
      }
    }
  EXPECT_GT(checked, 20u);
}

TEST(Centreline, BadOptionsAreNamed) {
  Image<uint8_t> m(ImageGeometry{{{10, 10, 10}}, Vec3::Ones(), Vec3::Zero(), Mat3::Identity()}, 0);
  for (int k = 2; k < 8; ++k) m.at(5, 5, k) = 1;
  CentrelineOptions o;
  o.spacing_mm = -1;
  try {
    centreline_from_mask(m, o);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("--spacing"), std::string::npos) << e.what();
  }
  o = {};
  o.smooth_iterations = -2;
  EXPECT_THROW(centreline_from_mask(m, o), InputError);
  const Image<uint8_t> empty(m.geometry, 0);
  EXPECT_THROW(centreline_from_mask(empty), InputError);
}

}  // namespace
}  // namespace vasculab
