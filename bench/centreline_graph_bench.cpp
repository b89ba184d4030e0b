// Skeletal points to a centreline graph: ~10^5 points of a synthetic vessel tree (0.5 mm lattice
// points within 0.7 mm of the branches' axes, radius of the branch, fixed seed), through the whole
// build_centreline_graph with defaults, the kd-tree Borůvka MST alone, and the thesis's O(n^2)
// Prim once on the same points (so one run gives the ratio).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <unordered_map>
#include <vector>

#include "vasculab/modeller/centreline.h"
#include "vasculab/modeller/centreline_graph.h"

namespace {

using namespace vasculab;

struct Spheres {
  std::vector<Vec3> c;
  std::vector<double> r;
};

double segment_distance(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
  return (p - (a + t * ab)).norm();
}

Vec3 any_perpendicular(const Vec3& d) {
  const Vec3 t = std::abs(d.x()) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
  return d.cross(t).normalized();
}

// a binary vessel tree: each branch a bent polyline; children leave its end at ~35 degrees
Spheres vessel_tree() {
  std::mt19937 rng(2024);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  struct Seg {
    Vec3 a, b;
    double r;
  };
  std::vector<Seg> segs;
  struct Todo {
    Vec3 start, dir;
    double length, radius;
    int depth;
  };
  std::vector<Todo> todo = {{Vec3(0, 0, 0), Vec3(0, 0, 1), 170.0, 12.0, 0}};
  while (!todo.empty()) {
    const Todo t = todo.back();
    todo.pop_back();
    Vec3 p = t.start, d = t.dir;
    const int pieces = 10;
    for (int k = 0; k < pieces; ++k) {
      const Vec3 q = p + d * (t.length / pieces);
      segs.push_back({p, q, t.radius});
      p = q;
      d = (d + 0.15 * Vec3(uni(rng), uni(rng), uni(rng))).normalized();
    }
    if (t.depth == 7) continue;
    const Vec3 side = any_perpendicular(d);
    const double spin = M_PI * uni(rng);
    const Vec3 axis = (std::cos(spin) * side + std::sin(spin) * d.cross(side)).normalized();
    for (double sign : {-1.0, 1.0}) {
      const double a = sign * 0.6;
      const Vec3 cd = (std::cos(a) * d + std::sin(a) * axis).normalized();
      todo.push_back({p, cd, t.length * 0.75, t.radius * 0.72, t.depth + 1});
    }
  }
  // lattice points near the axes, each given the radius of its nearest segment
  const double h = 0.5, reach = 0.7;
  struct Cell {
    double d, r;
  };
  std::unordered_map<int64_t, Cell> cells;
  auto key = [](int64_t i, int64_t j, int64_t k) { return ((i + 1048576) << 42) | ((j + 1048576) << 21) | (k + 1048576); };
  for (const Seg& s : segs) {
    const Vec3 lo = s.a.cwiseMin(s.b).array() - reach, hi = s.a.cwiseMax(s.b).array() + reach;
    for (int64_t i = static_cast<int64_t>(std::floor(lo.x() / h)); i <= static_cast<int64_t>(std::ceil(hi.x() / h)); ++i)
      for (int64_t j = static_cast<int64_t>(std::floor(lo.y() / h)); j <= static_cast<int64_t>(std::ceil(hi.y() / h)); ++j)
        for (int64_t k = static_cast<int64_t>(std::floor(lo.z() / h)); k <= static_cast<int64_t>(std::ceil(hi.z() / h)); ++k) {
          const double d = segment_distance(Vec3(i * h, j * h, k * h), s.a, s.b);
          if (d > reach) continue;
          auto [it, fresh] = cells.try_emplace(key(i, j, k), Cell{d, s.r});
          if (!fresh && d < it->second.d) it->second = Cell{d, s.r};
        }
  }
  std::vector<std::pair<int64_t, Cell>> sorted(cells.begin(), cells.end());
  std::sort(sorted.begin(), sorted.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
  std::uniform_real_distribution<double> noise(-0.05, 0.05);
  Spheres out;
  for (const auto& [k, cell] : sorted) {
    const int64_t i = (k >> 42) - 1048576, j = ((k >> 21) & ((1 << 21) - 1)) - 1048576, m = (k & ((1 << 21) - 1)) - 1048576;
    out.c.emplace_back(i * h, j * h, m * h);
    out.r.push_back(cell.r + noise(rng));
  }
  return out;
}

const Spheres& points() {
  static const Spheres s = vessel_tree();
  return s;
}

/// the whole pipeline with defaults: MST, overlap filter, pruning, merging, small parts
void BM_CentrelineGraph100k(benchmark::State& state) {
  const Spheres& s = points();
  CentrelineGraphStats st;
  size_t nodes_out = 0;
  for (auto _ : state) {
    CentrelineGraph g = build_centreline_graph(s.c, s.r, {}, &st);
    benchmark::DoNotOptimize(g.nodes.data());
    nodes_out = g.nodes.size();
  }
  state.counters["points"] = static_cast<double>(s.c.size());
  state.counters["nodes_out"] = static_cast<double>(nodes_out);
  state.counters["merged"] = static_cast<double>(st.merged_points);
  state.counters["parts"] = static_cast<double>(st.parts);
}
BENCHMARK(BM_CentrelineGraph100k)->Unit(benchmark::kMillisecond);

/// the same points all the way to a centreline: graph, branches from the root, resampled and
/// smoothed branches (no mask: no recentring)
void BM_CentrelineFromPoints100k(benchmark::State& state) {
  const Spheres& s = points();
  SkeletalPoints sk;
  sk.points_mm = s.c;
  sk.radius_mm = s.r;
  CentrelineOptions o;
  o.spacing_mm = 0.5;
  size_t branches = 0;
  for (auto _ : state) {
    const Centreline c = centreline_from_points(sk, o);
    branches = c.branches.size();
    benchmark::DoNotOptimize(c.nodes.data());
  }
  state.counters["points"] = static_cast<double>(s.c.size());
  state.counters["branches"] = static_cast<double>(branches);
}
BENCHMARK(BM_CentrelineFromPoints100k)->Unit(benchmark::kMillisecond);

/// the kd-tree Borůvka minimum spanning tree alone
void BM_SphereGapMst100k(benchmark::State& state) {
  const Spheres& s = points();
  for (auto _ : state) {
    auto t = sphere_gap_mst(s.c, s.r);
    benchmark::DoNotOptimize(t.data());
  }
  state.counters["points"] = static_cast<double>(s.c.size());
}
BENCHMARK(BM_SphereGapMst100k)->Unit(benchmark::kMillisecond);

/// the thesis's plain Prim on the same points, once (tens of seconds)
void BM_SphereGapMstQuadratic100k(benchmark::State& state) {
  const Spheres& s = points();
  for (auto _ : state) {
    auto t = sphere_gap_mst_quadratic(s.c, s.r);
    benchmark::DoNotOptimize(t.data());
  }
  state.counters["points"] = static_cast<double>(s.c.size());
}
BENCHMARK(BM_SphereGapMstQuadratic100k)->Iterations(1)->Unit(benchmark::kMillisecond);

}  // namespace
