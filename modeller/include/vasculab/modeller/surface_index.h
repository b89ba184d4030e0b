#pragma once
// Exact closest-point queries on a triangle surface (the lumen wall for contact): a bounding-box tree
// over the triangles with each face's, edge's and vertex's angle-weighted pseudo-normal (Baerentzen
// and Aanaes 2005), so that the sign of the distance is exact for a closed, consistently outward,
// manifold surface. Positions in mm, in the mesh's frame (LPS for a bundle's surface).
#include <cstddef>
#include <cstdint>
#include <vector>

#include "vasculab/modeller/image.h"
#include "vasculab/modeller/mesh.h"

namespace vasculab {

/// The closest point of a surface to a query point.
struct SurfaceHit {
  Vec3 point_mm = Vec3::Zero();    ///< the closest point on the surface, mm
  /// Unit outward pseudo-normal of the closest feature: the face's normal inside a face, the
  /// normalised sum of the adjacent faces' normals on an edge, the angle-weighted normal at a vertex.
  Vec3 normal = Vec3::UnitZ();
  /// Unit outward normal for contact: the closest triangle's three angle-weighted vertex normals
  /// blended by point_mm's barycentric coordinates (Phong): continuous over edges and vertices,
  /// where `normal` jumps by the dihedral angle (a contact sliding over a faceted wall would see its
  /// normal flip from facet to facet). `normal` where the blend vanishes or the triangle has no area.
  Vec3 smooth_normal = Vec3::UnitZ();
  double signed_distance_mm = 0.0; ///< |p - point_mm|, negative when (p - point_mm) . normal < 0 (inside)
  int triangle = -1;               ///< index of the closest triangle in the mesh's `triangles`
};

/// A bounding-volume hierarchy over a triangle surface for closest-point queries. Built once (about
/// 50 ms and 320 bytes per triangle for 70k triangles), then immutable: concurrent const queries
/// are safe, a query allocates nothing, and the same mesh always gives the same answers.
class SurfaceIndex {
 public:
  /// An empty index: closest() always returns false.
  SurfaceIndex() = default;
  /// Builds the index of `mesh`'s triangles (binned-SAH tree of axis-aligned boxes, four children a
  /// node, up to 4 triangles a leaf) and each triangle's pseudo-normals. Edges and vertices are
  /// matched by vertex index, so duplicated vertices must be merged first for exact signs.
  /// Zero-area triangles (height below 1e-12 of the longest side) are allowed: they add nothing to
  /// the pseudo-normals, and one nearest to a query answers with its side's or vertex's normal (the
  /// neighbours' sum); where no neighbour has an area either, the normal is the direction from the
  /// surface to the query point (+z on it) and the distance counts as outside. InputError("surface")
  /// naming the triangle and the index for a vertex index out of range, or the vertex for a
  /// non-finite position.
  explicit SurfaceIndex(const SurfaceMesh& mesh);

  /// The point of the triangles nearest `p_mm` (mm) when within `max_distance_mm` (inclusive, to
  /// rounding; pass infinity for no bound), in `hit`; false (hit untouched) when none is, for an
  /// empty index, a negative or NaN bound, or a non-finite `p_mm`. Ties go to the lowest mesh
  /// triangle index. `hint_triangle` (a mesh index, e.g. the last hit's triangle for a point that
  /// moved a little; -1 or out of range: none) is tried first, which bounds the search from the
  /// start: faster, the same answer. Allocation-free, O(log n) near the surface: about 1 us at
  /// random points within 1 mm of a 70k-triangle surface, 0.7 us for a wire's nodes in order
  /// (bench/surface_index_bench.cpp).
  bool closest(const Vec3& p_mm, double max_distance_mm, SurfaceHit& hit, int hint_triangle = -1) const;

  /// Number of triangles indexed (the mesh's triangle count).
  size_t triangle_count() const { return triangles_.size(); }
  /// True when no triangle is indexed.
  bool empty() const { return triangles_.empty(); }

 private:
  // two cache lines: the boxes of four children (floats rounded outward, [axis][child]) and, for
  // each, an inner node's index (count 0) or `count` triangles from `first`; a missing child has
  // count 0, first -1 and an empty box
  struct alignas(64) Node {
    float lo[3][4], hi[3][4];
    int32_t first[4];
    int32_t count[4];
  };
  // what the distance test reads, in leaf order
  struct Triangle {
    Vec3 a, b, c;
    Vec3 n;         // unit normal (0 for a zero-area triangle)
    double inv[4];  // 1 / |ab|^2, 1 / |bc|^2, 1 / |ca|^2, 1 / |ab x ac|^2 (0 where zero)
  };
  // what the hit reads, in leaf order
  struct Normals {
    Vec3 face;
    Vec3 edge[3];    // edges ab, bc, ca
    Vec3 vertex[3];  // vertices a, b, c
    int32_t triangle;
  };
  std::vector<Node> nodes_;
  std::vector<Triangle> triangles_;
  std::vector<Normals> normals_;
  std::vector<int32_t> leaf_of_;  // each mesh triangle's position in leaf order
};

}  // namespace vasculab
