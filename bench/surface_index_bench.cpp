// SurfaceIndex on a contoured winding tube of about 70k triangles (radius 3 mm, 100 mm long, the
// axis y = 6 sin(2 pi x / 80)): building the index; one closest-point query an iteration at seeded
// random points within 1 mm of the wall (unbounded /0 and bounded at 1 mm /1: each query meets a
// new part of the tree, the worst case for caches and branch prediction) and at far points (5 to
// 20 mm outside the tube's box, unbounded); and a wire's 256 nodes near the wall an iteration,
// drifting a little from one iteration to the next, as a contact pass queries them each step.
// The real-time bar is well under 1 us a query near the wall.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "vasculab/modeller/contour.h"
#include "vasculab/modeller/surface_index.h"

namespace {

using namespace vasculab;

constexpr double kLength = 100.0, kAmplitude = 6.0, kWavelength = 80.0, kRadius = 3.0;

// the tube's mask at `spacing_mm`: distance to the axis (Newton on the nearest axis parameter)
Image<uint8_t> tube_mask(double spacing_mm) {
  const double pad = kRadius + 2.0, k = 2.0 * M_PI / kWavelength;
  ImageGeometry g;
  g.origin_mm = Vec3(-pad, -kAmplitude - pad, -pad);
  const Vec3 hi(kLength + pad, kAmplitude + pad, pad);
  for (int a = 0; a < 3; ++a) g.size[a] = static_cast<int64_t>(std::ceil((hi[a] - g.origin_mm[a]) / spacing_mm)) + 1;
  g.spacing_mm = Vec3::Constant(spacing_mm);
  Image<uint8_t> mask(g, 0);
  for (int64_t i = 0; i < g.size[0]; ++i) {
    const double x = g.origin_mm.x() + spacing_mm * double(i);
    for (int64_t j = 0; j < g.size[1]; ++j) {
      const double y = g.origin_mm.y() + spacing_mm * double(j);
      double t = std::clamp(x, 0.0, kLength);
      for (int it = 0; it < 8; ++it) {
        const double s = kAmplitude * std::sin(k * t), ds = kAmplitude * k * std::cos(k * t), dds = -k * k * s;
        const double f = (t - x) + (s - y) * ds, df = 1.0 + ds * ds + (s - y) * dds;
        t = std::clamp(t - f / std::max(df, 0.1), 0.0, kLength);
      }
      const double dxy = std::hypot(t - x, kAmplitude * std::sin(k * t) - y);
      for (int64_t kk = 0; kk < g.size[2]; ++kk)
        mask.at(i, j, kk) = std::hypot(dxy, g.origin_mm.z() + spacing_mm * double(kk)) < kRadius ? 1 : 0;
    }
  }
  return mask;
}

// the tube's surface with at least 70k triangles, made once
const SurfaceMesh& tube() {
  static const SurfaceMesh s = [] {
    SurfaceMesh m;
    for (double spacing = 0.4; spacing > 0.05; spacing *= 0.95) {
      m = contour_mask(tube_mask(spacing), true);
      if (m.triangles.size() >= 70000) break;
    }
    return m;
  }();
  return s;
}

const SurfaceIndex& tube_index() {
  static const SurfaceIndex index(tube());
  return index;
}

double uniform(std::mt19937_64& gen, double lo, double hi) { return lo + (hi - lo) * double(gen() >> 11) * 0x1p-53; }

// 4096 points within 1 mm of the wall: a random point of a random triangle moved along its normal
const std::vector<Vec3>& near_points() {
  static const std::vector<Vec3> pts = [] {
    const SurfaceMesh& s = tube();
    std::mt19937_64 gen(1);
    std::vector<Vec3> p;
    for (int n = 0; n < 4096; ++n) {
      const auto& t = s.triangles[static_cast<size_t>(uniform(gen, 0.0, double(s.triangles.size()) - 1e-9))];
      const Vec3 &a = s.vertices_mm[size_t(t[0])], &b = s.vertices_mm[size_t(t[1])], &c = s.vertices_mm[size_t(t[2])];
      double u = uniform(gen, 0, 1), v = uniform(gen, 0, 1);
      if (u + v > 1) u = 1 - u, v = 1 - v;
      p.push_back(a + u * (b - a) + v * (c - a) + uniform(gen, -1.0, 1.0) * (b - a).cross(c - a).normalized());
    }
    return p;
  }();
  return pts;
}

// 4096 points 5 to 20 mm beyond one side of the tube's box
const std::vector<Vec3>& far_points() {
  static const std::vector<Vec3> pts = [] {
    std::mt19937_64 gen(2);
    const Vec3 lo(-kRadius, -kAmplitude - kRadius, -kRadius), hi(kLength + kRadius, kAmplitude + kRadius, kRadius);
    std::vector<Vec3> p;
    for (int n = 0; n < 4096; ++n) {
      Vec3 q(uniform(gen, lo.x(), hi.x()), uniform(gen, lo.y(), hi.y()), uniform(gen, lo.z(), hi.z()));
      const int axis = static_cast<int>(uniform(gen, 0, 3 - 1e-9));
      q[axis] = uniform(gen, 0, 1) < 0.5 ? lo[axis] - uniform(gen, 5, 20) : hi[axis] + uniform(gen, 5, 20);
      p.push_back(q);
    }
    return p;
  }();
  return pts;
}

// a wire's 256 nodes 0.35 mm apart along the tube from x = 10 mm, winding around inside it 0.1 to
// 0.7 mm from the wall, in 64 poses each drifted 0.01 mm on (a contact pass per simulation step)
const std::vector<Vec3>& wire_points() {
  static const std::vector<Vec3> pts = [] {
    const double k = 2.0 * M_PI / kWavelength;
    std::vector<Vec3> p;
    for (int pose = 0; pose < 64; ++pose)
      for (int i = 0; i < 256; ++i) {
        const double x = 10.0 + 0.35 * i + 0.01 * pose;
        // the axis point and the plane normal to the axis there
        const Vec3 c(x, kAmplitude * std::sin(k * x), 0.0);
        const Vec3 tangent = Vec3(1.0, kAmplitude * k * std::cos(k * x), 0.0).normalized();
        const Vec3 side = Vec3::UnitZ().cross(tangent);
        const double angle = 0.3 * i + 0.004 * pose, r = kRadius - 0.4 - 0.3 * std::sin(0.1 * i + 0.01 * pose);
        p.push_back(c + r * (std::cos(angle) * side + std::sin(angle) * Vec3::UnitZ()));
      }
    return p;
  }();
  return pts;
}

void BM_SurfaceIndexBuild(benchmark::State& state) {
  const SurfaceMesh& s = tube();
  for (auto _ : state) {
    const SurfaceIndex index(s);
    benchmark::DoNotOptimize(index.triangle_count());
  }
  state.counters["triangles"] = static_cast<double>(s.triangles.size());
}
BENCHMARK(BM_SurfaceIndexBuild)->Unit(benchmark::kMillisecond);

// one query an iteration; arg 0: unbounded, arg 1: bounded at 1 mm
void BM_SurfaceIndexNearWall(benchmark::State& state) {
  const SurfaceIndex& index = tube_index();
  const std::vector<Vec3>& pts = near_points();
  const double bound = state.range(0) ? 1.0 : std::numeric_limits<double>::infinity();
  size_t n = 0, found = 0;
  for (auto _ : state) {
    SurfaceHit hit;
    found += index.closest(pts[n++ & 4095], bound, hit);
    benchmark::DoNotOptimize(hit);
  }
  state.counters["found"] = double(found) / double(std::max<size_t>(n, 1));
  state.counters["triangles"] = static_cast<double>(index.triangle_count());
}
BENCHMARK(BM_SurfaceIndexNearWall)->Arg(0)->Arg(1);

// all 256 nodes of one pose an iteration, bounded at 1 mm; per_query (seconds) is the figure
void BM_SurfaceIndexWirePass(benchmark::State& state) {
  const SurfaceIndex& index = tube_index();
  const std::vector<Vec3>& pts = wire_points();
  size_t pose = 0;
  for (auto _ : state) {
    const Vec3* p = &pts[256 * (pose++ & 63)];
    for (int i = 0; i < 256; ++i) {
      SurfaceHit hit;
      index.closest(p[i], 1.0, hit);
      benchmark::DoNotOptimize(hit);
    }
  }
  state.counters["per_query"] = benchmark::Counter(256.0, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_SurfaceIndexWirePass);

void BM_SurfaceIndexFarPoint(benchmark::State& state) {
  const SurfaceIndex& index = tube_index();
  const std::vector<Vec3>& pts = far_points();
  size_t n = 0;
  for (auto _ : state) {
    SurfaceHit hit;
    index.closest(pts[n++ & 4095], std::numeric_limits<double>::infinity(), hit);
    benchmark::DoNotOptimize(hit);
  }
}
BENCHMARK(BM_SurfaceIndexFarPoint);

}  // namespace
