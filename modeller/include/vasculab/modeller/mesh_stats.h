#pragma once
#include <array>
#include <cstddef>

#include "vasculab/modeller/mesh.h"

namespace vasculab {

/// Whole-surface measurements, in mm, mm^2 and mm^3.
struct SurfaceStats {
  size_t points = 0;
  size_t triangles = 0;
  std::array<double, 6> bounds_mm{{0, 0, 0, 0, 0, 0}};  ///< xmin,xmax,ymin,ymax,zmin,zmax
  bool closed = false;          ///< no boundary edge (every edge has two triangles)
  bool manifold = false;        ///< no edge with more than two triangles, no pinched vertex
  size_t boundary_edges = 0;
  size_t nonmanifold_edges = 0;
  size_t nonmanifold_vertices = 0;
  double area_mm2 = 0.0;
  /// Enclosed volume by the divergence theorem: positive for an outward-oriented closed surface;
  /// meaningful only when closed.
  double volume_mm3 = 0.0;
};

/// Measures a triangle surface. Linear in its size.
SurfaceStats surface_stats(const SurfaceMesh& mesh);

}  // namespace vasculab
