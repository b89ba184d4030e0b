#include "vasculab/modeller/mesh_stats.h"

#include <algorithm>
#include <numeric>
#include <unordered_map>

namespace vasculab {

namespace {

uint64_t edge_key(int32_t a, int32_t b) {
  if (a > b) std::swap(a, b);
  return (static_cast<uint64_t>(static_cast<uint32_t>(a)) << 32) | static_cast<uint32_t>(b);
}

int32_t find_root(std::vector<int32_t>& parent, int32_t x) {
  while (parent[x] != x) x = parent[x] = parent[parent[x]];
  return x;
}

}  // namespace

SurfaceStats surface_stats(const SurfaceMesh& mesh) {
  SurfaceStats s;
  s.points = mesh.vertices_mm.size();
  s.triangles = mesh.triangles.size();
  if (!mesh.vertices_mm.empty()) {
    Vec3 lo = mesh.vertices_mm.front(), hi = lo;
    for (const Vec3& v : mesh.vertices_mm) {
      lo = lo.cwiseMin(v);
      hi = hi.cwiseMax(v);
    }
    s.bounds_mm = {lo.x(), hi.x(), lo.y(), hi.y(), lo.z(), hi.z()};
  }
  // edge use counts
  std::unordered_map<uint64_t, int> edge_uses;
  edge_uses.reserve(mesh.triangles.size() * 2);
  for (const auto& t : mesh.triangles) {
    const Vec3& a = mesh.vertices_mm[t[0]];
    const Vec3& b = mesh.vertices_mm[t[1]];
    const Vec3& c = mesh.vertices_mm[t[2]];
    s.area_mm2 += 0.5 * (b - a).cross(c - a).norm();
    s.volume_mm3 += a.dot(b.cross(c)) / 6.0;
    for (int e = 0; e < 3; ++e) ++edge_uses[edge_key(t[e], t[(e + 1) % 3])];
  }
  for (const auto& [key, uses] : edge_uses) {
    if (uses == 1) ++s.boundary_edges;
    if (uses > 2) ++s.nonmanifold_edges;
  }
  // a vertex is pinched when its triangles form more than one fan (joined through shared edges)
  std::vector<std::vector<int32_t>> vertex_tris(mesh.vertices_mm.size());
  for (size_t t = 0; t < mesh.triangles.size(); ++t)
    for (int32_t v : mesh.triangles[t]) vertex_tris[v].push_back(static_cast<int32_t>(t));
  std::vector<int32_t> parent;
  for (size_t v = 0; v < vertex_tris.size(); ++v) {
    const auto& tris = vertex_tris[v];
    if (tris.size() < 2) continue;
    parent.resize(tris.size());
    std::iota(parent.begin(), parent.end(), 0);
    // triangles around v sharing another vertex share an edge through v
    std::unordered_map<int32_t, int32_t> first_with;
    for (size_t i = 0; i < tris.size(); ++i)
      for (int32_t w : mesh.triangles[tris[i]]) {
        if (w == static_cast<int32_t>(v)) continue;
        auto [it, inserted] = first_with.emplace(w, static_cast<int32_t>(i));
        if (!inserted) parent[find_root(parent, static_cast<int32_t>(i))] = find_root(parent, it->second);
      }
    int fans = 0;
    for (size_t i = 0; i < tris.size(); ++i) fans += find_root(parent, static_cast<int32_t>(i)) == static_cast<int32_t>(i);
    if (fans > 1) ++s.nonmanifold_vertices;
  }
  s.closed = s.triangles > 0 && s.boundary_edges == 0 && s.nonmanifold_edges == 0;
  s.manifold = s.triangles > 0 && s.nonmanifold_edges == 0 && s.nonmanifold_vertices == 0;
  return s;
}

}  // namespace vasculab
