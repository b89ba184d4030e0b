// Drawing into volumes on an oblique, anisotropic grid: analytic positions, volumes and areas.
#include "vasculab/modeller/draw.h"

#include <gtest/gtest.h>

#include <cmath>

#include "vasculab/common/error.h"

using namespace vasculab;

namespace {

// a rotated (30 degrees about (1,1,1)), anisotropic grid around the origin
ImageGeometry oblique_grid() {
  ImageGeometry g;
  g.size = {{50, 46, 40}};
  g.spacing_mm = Vec3(0.8, 1.0, 1.3);
  g.direction = Eigen::AngleAxisd(M_PI / 6.0, Vec3(1, 1, 1).normalized()).toRotationMatrix();
  g.origin_mm = -g.direction * (g.spacing_mm.cwiseProduct(Vec3(24.5, 22.5, 19.5)));
  return g;
}

double voxel_volume(const ImageGeometry& g) { return g.spacing_mm.prod(); }

size_t count(const Image<uint8_t>& m) {
  size_t n = 0;
  for (auto v : m.voxels) n += v != 0;
  return n;
}

SurfaceMesh uv_sphere(const Vec3& c, double r, int slices = 48, int stacks = 24) {
  SurfaceMesh m;
  m.vertices_mm.push_back(c + Vec3(0, 0, r));
  for (int s = 1; s < stacks; ++s)
    for (int l = 0; l < slices; ++l) {
      const double th = M_PI * s / stacks, ph = 2 * M_PI * l / slices;
      m.vertices_mm.push_back(c + r * Vec3(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)));
    }
  m.vertices_mm.push_back(c - Vec3(0, 0, r));
  const int south = static_cast<int>(m.vertices_mm.size()) - 1;
  auto ring = [&](int s, int l) { return 1 + (s - 1) * slices + (l % slices); };
  for (int l = 0; l < slices; ++l) m.triangles.push_back({0, ring(1, l), ring(1, l + 1)});
  for (int s = 1; s + 1 < stacks; ++s)
    for (int l = 0; l < slices; ++l) {
      m.triangles.push_back({ring(s, l), ring(s + 1, l), ring(s + 1, l + 1)});
      m.triangles.push_back({ring(s, l), ring(s + 1, l + 1), ring(s, l + 1)});
    }
  for (int l = 0; l < slices; ++l) m.triangles.push_back({south, ring(stacks - 1, l + 1), ring(stacks - 1, l)});
  return m;
}

}  // namespace

TEST(Draw, PointsLandOnTheirVoxelThroughTheDirectionMatrix) {
  const ImageGeometry g = oblique_grid();
  Image<float> img(g, 0.0f);
  const Vec3 p = g.index_to_physical(Vec3(3.2, 40.8, 7.4));
  EXPECT_EQ(draw_points(img, {p, Vec3(1000, 0, 0)}, 7.0), 1u);
  EXPECT_EQ(img.at(3, 41, 7), 7.0f);
  double sum = 0;
  for (float v : img.voxels) sum += v;
  EXPECT_EQ(sum, 7.0);
}

TEST(Draw, PolylineIsGaplessAndInterpolatesValues) {
  const ImageGeometry g = oblique_grid();
  Image<float> img(g, -1.0f);
  // along index axis i from i=5 to i=45 at j=10, k=12: values 0 -> 40 map to value == i - 5
  draw_polyline(img, {g.index_to_physical(Vec3(5, 10, 12)), g.index_to_physical(Vec3(45, 10, 12))}, {0.0, 40.0}, 0.0);
  for (int64_t i = 5; i <= 45; ++i) EXPECT_NEAR(img.at(i, 10, 12), static_cast<double>(i - 5), 0.51) << i;
  // a diagonal in physical space: every voxel touched is face/edge/corner connected to the next
  Image<float> d(g, 0.0f);
  const Vec3 a(-15, -12, -9), b(14, 10, 11);
  draw_polyline(d, {a, b}, {}, 3.0);
  size_t on = 0;
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        if (d.at(i, j, k) != 3.0f) continue;
        ++on;
        // every drawn voxel centre lies within a voxel diagonal of the segment
        const Vec3 p = g.index_to_physical(Vec3(i, j, k));
        const double t = std::clamp((p - a).dot(b - a) / (b - a).squaredNorm(), 0.0, 1.0);
        EXPECT_LE((p - (a + t * (b - a))).norm(), 0.5 * g.spacing_mm.norm() + 1e-9);
      }
  // at least one voxel per smallest-spacing step along the segment
  EXPECT_GE(static_cast<double>(on), (b - a).norm() / g.spacing_mm.maxCoeff());
  EXPECT_THROW(draw_polyline(d, {a, b}, {1.0}, 0.0), InputError);
}

TEST(Draw, ClosedSplineThroughCirclePointsStaysOnTheCircle) {
  std::vector<Vec3> c;
  for (int i = 0; i < 8; ++i) c.emplace_back(10 * std::cos(i * M_PI / 4), 10 * std::sin(i * M_PI / 4), 5.0);
  SplineSampling by_count;
  by_count.segment_count = 100;
  const auto pts = sample_spline(c, true, by_count);
  ASSERT_EQ(pts.size(), 100u);
  for (const Vec3& p : pts) {
    EXPECT_NEAR(Vec3(p.x(), p.y(), 0).norm(), 10.0, 0.15);
    EXPECT_NEAR(p.z(), 5.0, 1e-12);
  }
  // equal arc-length steps: 2*pi*10/100
  for (size_t i = 0; i < pts.size(); ++i) EXPECT_NEAR((pts[(i + 1) % 100] - pts[i]).norm(), 0.628, 0.02);
  SplineSampling by_length;
  by_length.segment_length_mm = 2.0;
  EXPECT_EQ(sample_spline(c, true, by_length).size(), 32u);  // ceil(62.8 / 2)
  // an open spline through collinear points is the segment, ends exact
  const auto line = sample_spline({{0, 0, 0}, {3, 0, 0}, {10, 0, 0}}, false, by_length);
  ASSERT_EQ(line.size(), 6u);
  EXPECT_EQ(line.front(), Vec3(0, 0, 0));
  EXPECT_EQ(line.back(), Vec3(10, 0, 0));
  for (const Vec3& p : line) EXPECT_NEAR(p.y(), 0.0, 1e-9);
  EXPECT_THROW(sample_spline({{0, 0, 0}, {1, 0, 0}}, true, by_length), InputError);
  SplineSampling bad;
  bad.segment_length_mm = 0;
  EXPECT_THROW(sample_spline(c, false, bad), InputError);
}

TEST(Draw, SphereAndBoxVolumesOnAnObliqueGrid) {
  const ImageGeometry g = oblique_grid();
  const double r = 12.0;
  const Image<uint8_t> s = sphere_mask(g, Vec3(1, -2, 3), r, false);
  EXPECT_NEAR(count(s) * voxel_volume(g), 4.0 / 3.0 * M_PI * r * r * r, 0.02 * 4.0 / 3.0 * M_PI * r * r * r);
  const Image<uint8_t> so = sphere_mask(g, Vec3(1, -2, 3), r, true);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i)
        if (so.at(i, j, k)) {
          const double d = (g.index_to_physical(Vec3(i, j, k)) - Vec3(1, -2, 3)).norm();
          EXPECT_LE(d, r + 1e-9);
          EXPECT_GE(d, r - g.spacing_mm.maxCoeff() - 1e-9);
        }
  // box: brute force over every voxel centre
  const Vec3 lo(-8, -5, -3), hi(6, 9, 4);
  const Image<uint8_t> b = box_mask(g, lo, hi, false);
  size_t expect = 0;
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 p = g.index_to_physical(Vec3(i, j, k));
        const bool in = (p.array() >= lo.array()).all() && (p.array() <= hi.array()).all();
        expect += in;
        EXPECT_EQ(b.at(i, j, k) != 0, in);
      }
  EXPECT_NEAR(expect * voxel_volume(g), 14.0 * 14.0 * 7.0, 0.05 * 14 * 14 * 7);
  EXPECT_LT(count(box_mask(g, lo, hi, true)), expect);
  EXPECT_THROW(box_mask(g, hi, lo, false), InputError);
  EXPECT_THROW(sphere_mask(g, lo, 0.0, false), InputError);
}

TEST(Draw, HalfSpaceIsTheSideTheNormalPointsTo) {
  const ImageGeometry g = oblique_grid();
  const Vec3 p0(2, 1, 0), n(0.3, -1, 0.5);
  const Image<uint8_t> h = half_space_mask(g, p0, n, false);
  const Image<uint8_t> o = half_space_mask(g, p0, n, true);
  size_t in = 0;
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const double d = (g.index_to_physical(Vec3(i, j, k)) - p0).dot(n.normalized());
        EXPECT_EQ(h.at(i, j, k) != 0, d >= 0);
        in += d >= 0;
        if (o.at(i, j, k)) {
          EXPECT_LE(d, g.spacing_mm.maxCoeff() + 1e-9);
        }
      }
  EXPECT_GT(in, 0u);
  EXPECT_GT(count(o), 0u);
  EXPECT_THROW(half_space_mask(g, p0, Vec3::Zero(), false), InputError);
}

TEST(Draw, MeshFillMatchesTheAnalyticBallForEveryAxisChoice) {
  const ImageGeometry g = oblique_grid();
  const Vec3 c(0.5, -1, 2);
  const double r = 13.0;
  const SurfaceMesh mesh = uv_sphere(c, r);
  const Image<uint8_t> ball = sphere_mask(g, c, r, false);
  for (int axes = 1; axes < 8; ++axes) {
    MeshDrawOptions o;
    o.ray_axes = {{(axes & 1) != 0, (axes & 2) != 0, (axes & 4) != 0}};
    const Image<uint8_t> m = mesh_mask(g, mesh, o);
    size_t both = 0, a = 0, b = 0;
    for (size_t n = 0; n < m.voxels.size(); ++n) {
      both += m.voxels[n] && ball.voxels[n];
      a += m.voxels[n] != 0;
      b += ball.voxels[n] != 0;
    }
    EXPECT_GT(2.0 * both / (a + b), 0.97) << "axes " << axes;
  }
  MeshDrawOptions surf;
  surf.fill = false;
  const Image<uint8_t> shell = mesh_mask(g, mesh, surf);
  EXPECT_GT(count(shell), 1000u);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i)
        if (shell.at(i, j, k)) {
          EXPECT_NEAR((g.index_to_physical(Vec3(i, j, k)) - c).norm(), r, g.spacing_mm.norm());
        }
  MeshDrawOptions none;
  none.ray_axes = {{false, false, false}};
  EXPECT_THROW(mesh_mask(g, mesh, none), InputError);
  EXPECT_THROW(mesh_mask(g, SurfaceMesh{}, MeshDrawOptions{}), InputError);
}

TEST(Draw, ClosedSplineFillsItsSliceWithTheCircleArea) {
  const ImageGeometry g = oblique_grid();
  // a circle of radius 9 mm in the plane of index slice k = 20 (an oblique plane in LPS)
  const Vec3 centre = g.index_to_physical(Vec3(24, 23, 20));
  const Vec3 eu = g.direction.col(0), ev = g.direction.col(1);
  ThesisCurve s;
  s.closed = true;
  s.source_line = 3;
  for (int i = 0; i < 12; ++i) s.points_mm.push_back(centre + 9.0 * (std::cos(i * M_PI / 6) * eu + std::sin(i * M_PI / 6) * ev));
  const SplineFill f = fill_closed_splines(g, {s}, "s.txt");
  ASSERT_EQ(f.slices.size(), 1u);
  EXPECT_EQ(f.slices[0][0], 2);
  EXPECT_EQ(f.slices[0][1], 20);
  size_t in_slice = 0, elsewhere = 0;
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) (k == 20 ? in_slice : elsewhere) += f.mask.at(i, j, k);
  EXPECT_EQ(elsewhere, 0u);
  EXPECT_NEAR(in_slice * g.spacing_mm.x() * g.spacing_mm.y(), M_PI * 81, 0.04 * M_PI * 81);
  // tilted out of the slice: refused, naming the file's line
  ThesisCurve tilted = s;
  tilted.points_mm[3] += 3.0 * g.direction.col(2);
  try {
    fill_closed_splines(g, {tilted}, "s.txt");
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "s.txt:3");
    EXPECT_NE(e.detail().find("does not lie in one slice"), std::string::npos) << e.what();
  }
  ThesisCurve open = s;
  open.closed = false;
  EXPECT_THROW(fill_closed_splines(g, {open}, "s.txt"), InputError);
}
