// Skeletal points: the distance map against brute force and analytic boxes, the border options on
// a cylinder cut by the image, thinness against a brute-force local-maximum scan, and the
// phantom's ground-truth centreline and radii.
#include "vasculab/modeller/skeleton.h"

#include <gtest/gtest.h>

#include "expect_input_error.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <set>

#include "vasculab/common/error.h"
#include "vasculab/modeller/phantom.h"

using namespace vasculab;

namespace {

using vasculab::test::expect_input_error;

ImageGeometry grid(std::array<int64_t, 3> size, Vec3 spacing) {
  ImageGeometry g;
  g.size = size;
  g.spacing_mm = spacing;
  g.origin_mm = Vec3(-3.0, 7.5, 100.0);
  return g;
}

// brute force: min distance (mm) from each inside voxel centre to a background voxel centre, with
// the one-voxel frame outside the image as background when `frame`
std::vector<double> brute_distance(const Image<uint8_t>& m, bool frame) {
  const ImageGeometry& g = m.geometry;
  const Vec3 s = g.spacing_mm;
  std::vector<std::array<int64_t, 3>> bg;
  for (int64_t k = -1; k <= g.size[2]; ++k)
    for (int64_t j = -1; j <= g.size[1]; ++j)
      for (int64_t i = -1; i <= g.size[0]; ++i) {
        const bool in_image = g.contains(i, j, k);
        if (in_image ? m.at(i, j, k) == 0 : frame) bg.push_back({i, j, k});
      }
  std::vector<double> d(g.voxel_count(), 0.0);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        if (!m.at(i, j, k)) continue;
        double best = INFINITY;
        for (const auto& b : bg)
          best = std::min(best, std::hypot((b[0] - i) * s.x(), (b[1] - j) * s.y(), (b[2] - k) * s.z()));
        d[g.offset(i, j, k)] = best;
      }
  return d;
}

// brute force: inside voxels >= every in-image 26-neighbour, kept when r - thinness >= mean
std::set<std::array<int64_t, 3>> brute_skeleton(const Image<float>& d, double thinness) {
  const ImageGeometry& g = d.geometry;
  std::set<std::array<int64_t, 3>> out;
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const double r = d.at(i, j, k);
        if (r <= 0) continue;
        bool max = true;
        double sum = 0;
        int n = 0;
        for (int dk = -1; dk <= 1; ++dk)
          for (int dj = -1; dj <= 1; ++dj)
            for (int di = -1; di <= 1; ++di) {
              if (!di && !dj && !dk) continue;
              if (!g.contains(i + di, j + dj, k + dk)) continue;
              const double v = d.at(i + di, j + dj, k + dk);
              max = max && v <= r;
              sum += v;
              ++n;
            }
        if (max && !(r - thinness < sum / n)) out.insert({i, j, k});
      }
  return out;
}

std::set<std::array<int64_t, 3>> as_set(const SkeletalPoints& sp) {
  return std::set<std::array<int64_t, 3>>(sp.index.begin(), sp.index.end());
}

// a few overlapping capsules (segments swept by a ball) of random ends and radius: ridges
Image<uint8_t> blobs(const ImageGeometry& g, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.15, 0.85), ur(2.0, 5.0);
  Image<uint8_t> m(g);
  const auto phys = [&](double i, double j, double k) {
    return Vec3(i * g.spacing_mm.x(), j * g.spacing_mm.y(), k * g.spacing_mm.z());
  };
  for (int b = 0; b < 4; ++b) {
    const double a0 = u(rng), a1 = u(rng), a2 = u(rng), b0 = u(rng), b1 = u(rng), b2 = u(rng);
    const Vec3 a = phys(a0 * g.size[0], a1 * g.size[1], a2 * g.size[2]);
    const Vec3 e = phys(b0 * g.size[0], b1 * g.size[1], b2 * g.size[2]);
    const double r = ur(rng);
    for (int64_t k = 0; k < g.size[2]; ++k)
      for (int64_t j = 0; j < g.size[1]; ++j)
        for (int64_t i = 0; i < g.size[0]; ++i) {
          const Vec3 p = phys(double(i), double(j), double(k));
          const double t = std::clamp((p - a).dot(e - a) / (e - a).squaredNorm(), 0.0, 1.0);
          if ((p - (a + t * (e - a))).norm() < r) m.at(i, j, k) = 1;
        }
  }
  return m;
}

// distance (mm) from p to the polyline segments of a centreline, and the radius of its nearest node
struct Nearest {
  double distance_mm = INFINITY;
  double radius_mm = 0;
};
Nearest nearest_on(const Centreline& c, const Vec3& p) {
  Nearest best;
  for (const auto& e : c.edges) {
    const Vec3 a = c.nodes[e[0]].position_mm, b = c.nodes[e[1]].position_mm;
    const double t = std::clamp((p - a).dot(b - a) / std::max((b - a).squaredNorm(), 1e-12), 0.0, 1.0);
    const double d = (p - (a + t * (b - a))).norm();
    if (d < best.distance_mm) {
      best.distance_mm = d;
      best.radius_mm = t < 0.5 ? c.nodes[e[0]].radius_mm : c.nodes[e[1]].radius_mm;
    }
  }
  return best;
}

}  // namespace

TEST(DistanceMap, MatchesBruteForceOnARandomAnisotropicMask) {
  const ImageGeometry g = grid({9, 7, 6}, Vec3(0.7, 1.3, 2.1));
  std::mt19937 rng(7);
  Image<uint8_t> m(g);
  for (auto& v : m.voxels) v = (rng() % 10) < 7 ? 1 : 0;
  for (bool frame : {false, true}) {
    const Image<float> d = distance_map_mm(m, frame);
    EXPECT_TRUE(d.geometry.same_grid(g));
    const std::vector<double> ref = brute_distance(m, frame);
    for (size_t n = 0; n < ref.size(); ++n) ASSERT_NEAR(d.voxels[n], ref[n], 1e-5 * (1 + ref[n])) << n << " " << frame;
  }
}

TEST(DistanceMap, BoxHasTheDistanceToItsNearestFace) {
  const Vec3 s(0.5, 1.0, 1.5);
  const ImageGeometry g = grid({14, 12, 10}, s);
  Image<uint8_t> m(g);
  const std::array<int64_t, 3> lo{2, 3, 1}, hi{11, 9, 8};
  for (int64_t k = lo[2]; k <= hi[2]; ++k)
    for (int64_t j = lo[1]; j <= hi[1]; ++j)
      for (int64_t i = lo[0]; i <= hi[0]; ++i) m.at(i, j, k) = 1;
  const Image<float> d = distance_map_mm(m);
  for (int64_t k = 0; k < 10; ++k)
    for (int64_t j = 0; j < 12; ++j)
      for (int64_t i = 0; i < 14; ++i) {
        const int64_t ijk[3] = {i, j, k};
        double want = INFINITY;
        for (int a = 0; a < 3; ++a)
          want = std::min({want, (ijk[a] - lo[a] + 1) * s[a], (hi[a] - ijk[a] + 1) * s[a]});
        if (!m.at(i, j, k)) want = 0;
        ASSERT_NEAR(d.at(i, j, k), want, 1e-5) << i << "," << j << "," << k;
      }
  // a mask filling the whole image: only the frame is background
  Image<uint8_t> full(g, 1);
  const Image<float> df = distance_map_mm(full, true);
  EXPECT_NEAR(df.at(0, 5, 5), 0.5, 1e-6);
  EXPECT_NEAR(df.at(6, 5, 4), std::min({7 * 0.5, 6.0, 5 * 1.5}), 1e-6);
}

TEST(DistanceMap, ErrorsNameTheMask) {
  const ImageGeometry g = grid({4, 4, 4}, Vec3(1, 1, 1));
  expect_input_error([&] { distance_map_mm(Image<uint8_t>(g, 0)); }, "mask", "no inside");
  expect_input_error([&] { distance_map_mm(Image<uint8_t>(g, 1)); }, "mask", "no background");
  expect_input_error([&] { skeletal_points(Image<uint8_t>(g, 0)); }, "mask", "no inside");
  SkeletonOptions o;
  o.thinness_mm = -0.5;
  Image<uint8_t> m(g, 0);
  m.at(1, 1, 1) = 1;
  expect_input_error([&] { skeletal_points(m, o); }, "--thinness", ">= 0");
  o.thinness_mm = NAN;
  expect_input_error([&] { skeletal_points(m, o); }, "--thinness", "finite");
}

TEST(Skeleton, CylinderCutByTheBorderKeepsItsRadiusUnlessTheBorderIsBackground) {
  // a cylinder of radius 5 voxels along k through every slice, centred on voxel column (10,10)
  const ImageGeometry g = grid({21, 21, 12}, Vec3(1, 1, 1));
  Image<uint8_t> m(g);
  for (int64_t k = 0; k < 12; ++k)
    for (int64_t j = 0; j < 21; ++j)
      for (int64_t i = 0; i < 21; ++i) m.at(i, j, k) = (i - 10) * (i - 10) + (j - 10) * (j - 10) <= 25;
  // nearest background voxel centre to the axis: offset (5,1), sqrt(26)
  const double axis_r = std::sqrt(26.0);
  const SkeletalPoints sp = skeletal_points(m);
  ASSERT_EQ(sp.points_mm.size(), sp.radius_mm.size());
  ASSERT_EQ(sp.points_mm.size(), sp.index.size());
  std::vector<int> on_axis(12, 0);
  for (size_t n = 0; n < sp.index.size(); ++n) {
    EXPECT_LE(sp.radius_mm[n], axis_r + 1e-5);
    EXPECT_LT((sp.points_mm[n] - g.index_to_physical(Vec3(sp.index[n][0], sp.index[n][1], sp.index[n][2]))).norm(),
              1e-9);
    if (sp.index[n][0] == 10 && sp.index[n][1] == 10) {
      ++on_axis[static_cast<size_t>(sp.index[n][2])];
      EXPECT_NEAR(sp.radius_mm[n], axis_r, 1e-5) << "slice " << sp.index[n][2];
    }
  }
  for (int k = 0; k < 12; ++k) EXPECT_EQ(on_axis[static_cast<size_t>(k)], 1) << "no axis point in slice " << k;
  // ordered by voxel offset
  for (size_t n = 1; n < sp.index.size(); ++n)
    EXPECT_LT(g.offset(sp.index[n - 1][0], sp.index[n - 1][1], sp.index[n - 1][2]),
              g.offset(sp.index[n][0], sp.index[n][1], sp.index[n][2]));

  SkeletonOptions o;
  o.border_is_background = true;
  const SkeletalPoints sb = skeletal_points(m, o);
  double max_mid = 0;
  for (size_t n = 0; n < sb.index.size(); ++n) {
    const int64_t k = sb.index[n][2];
    const double frame = std::min(k + 1, 12 - k);  // distance to the frame along k
    EXPECT_LE(sb.radius_mm[n], frame + 1e-5) << "slice " << k;
    if (k == 5 || k == 6) max_mid = std::max(max_mid, sb.radius_mm[n]);
  }
  EXPECT_NEAR(max_mid, axis_r, 1e-5);  // the middle is far enough from the ends to keep the radius
}

TEST(Skeleton, ThinnessZeroIsEveryLocalMaximumAndMoreThinnessASubset) {
  PhantomOptions po;
  po.size = {100, 100, 150};
  po.spacing_mm = Vec3(2, 2, 2);
  po.noise_hu = 0;
  const Image<uint8_t> lumen = make_phantom(po).lumen;
  const Image<uint8_t> capsules = blobs(grid({36, 30, 26}, Vec3(1.0, 0.8, 1.25)), 3);
  for (const Image<uint8_t>* m : {&capsules, &lumen}) {
    const Image<float> d = distance_map_mm(*m);
    std::set<std::array<int64_t, 3>> previous;
    bool first = true;
    for (double t : {0.0, 0.1, 0.25, 0.5, 0.75, 1.0}) {
      SkeletonOptions o;
      o.thinness_mm = t;
      const SkeletalPoints sp = skeletal_points(*m, o);
      const auto got = as_set(sp);
      EXPECT_EQ(got.size(), sp.index.size());
      EXPECT_EQ(got, brute_skeleton(d, t)) << "thinness " << t;
      for (size_t n = 0; n < sp.index.size(); ++n)
        EXPECT_EQ(sp.radius_mm[n], double(d.at(sp.index[n][0], sp.index[n][1], sp.index[n][2])));
      if (!first) {
        EXPECT_TRUE(std::includes(previous.begin(), previous.end(), got.begin(), got.end())) << "thinness " << t;
      } else {
        EXPECT_GT(got.size(), 20u);
      }
      previous = got;
      first = false;
    }
    EXPECT_LT(previous.size(), as_set(skeletal_points(*m)).size());  // thinness 1 mm removes points
    // the distance-map entry point gives the same points
    SkeletonOptions o;
    o.thinness_mm = 0.25;
    EXPECT_EQ(as_set(skeletal_points_from_distance(d, o)), as_set(skeletal_points(*m, o)));
  }
}

TEST(Skeleton, PhantomPointsLieInTheLumenWithTheTrueRadius) {
  PhantomOptions po;
  po.size = {100, 100, 150};
  po.spacing_mm = Vec3(2, 2, 2);
  po.noise_hu = 0;
  const Phantom ph = make_phantom(po);
  const SkeletalPoints sp = skeletal_points(ph.lumen);
  ASSERT_GT(sp.points_mm.size(), 100u);
  const double voxel = 2.0;
  size_t near = 0, good = 0;
  double worst = 0;
  for (size_t n = 0; n < sp.points_mm.size(); ++n) {
    const Vec3 idx = ph.lumen.geometry.physical_to_index(sp.points_mm[n]);
    const int64_t i = std::llround(idx.x()), j = std::llround(idx.y()), k = std::llround(idx.z());
    ASSERT_TRUE(ph.lumen.geometry.contains(i, j, k));
    ASSERT_EQ(ph.lumen.at(i, j, k), 1) << "point " << n << " outside the lumen";
    const Nearest t = nearest_on(ph.centreline, sp.points_mm[n]);
    if (t.distance_mm > voxel) continue;
    ++near;
    const double err = std::abs(sp.radius_mm[n] - t.radius_mm);
    worst = std::max(worst, err);
    good += err <= voxel;
  }
  ASSERT_GT(near, 50u);
  // the radius is the distance to the nearest background voxel centre: within about a voxel of the
  // true inscribed radius for points within a voxel of the true centreline
  EXPECT_GE(double(good), 0.95 * double(near)) << good << " of " << near << " within a voxel; worst " << worst;
  EXPECT_LE(worst, voxel);
}

TEST(SkeletonPointSet, RoundTripAndErrors) {
  SkeletalPoints sp;
  sp.points_mm = {{1, 2, 3}, {4, 5, 6}};
  sp.radius_mm = {1.5, 2.5};
  PointSet ps = to_point_set(sp);
  ASSERT_EQ(ps.point_data.count(kRadiusArrayName), 1u);
  EXPECT_EQ(ps.point_data[kRadiusArrayName].values, sp.radius_mm);
  const SkeletalPoints back = from_point_set(ps, "f.vtp");
  EXPECT_EQ(back.points_mm, sp.points_mm);
  EXPECT_EQ(back.radius_mm, sp.radius_mm);
  EXPECT_TRUE(back.index.empty());

  PointSet vmtk;  // VMTK's other name
  vmtk.points_mm = sp.points_mm;
  vmtk.point_data["Radius"] = DataArray{1, {3.0, 4.0}};
  EXPECT_EQ(from_point_set(vmtk, "f").radius_mm, (std::vector<double>{3.0, 4.0}));

  expect_input_error([] { from_point_set(PointSet{}, "f.vtp"); }, "f.vtp", "no point");
  PointSet none;
  none.points_mm = sp.points_mm;
  expect_input_error([&] { from_point_set(none, "f.vtp"); }, "f.vtp", "no radius point array");
  PointSet bad = ps;
  bad.point_data[kRadiusArrayName].values[1] = 0.0;
  expect_input_error([&] { from_point_set(bad, "f.vtp"); }, "f.vtp", "finite and > 0");
  bad.point_data[kRadiusArrayName].values[1] = NAN;
  expect_input_error([&] { from_point_set(bad, "f.vtp"); }, "f.vtp", "finite and > 0");
  bad.point_data[kRadiusArrayName] = DataArray{3, {1, 1, 1, 1, 1, 1}};
  expect_input_error([&] { from_point_set(bad, "f.vtp"); }, "f.vtp", "one component");
}
