#pragma once
// From skeletal spheres to a centreline graph (the thesis's Centre Line Tool, made O(n log n)):
// the minimum spanning tree of the sphere gaps, merging around bifurcations, spur pruning,
// optional loops, and the branch structure. Pure geometry: positions LPS mm, radii mm.
#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "vasculab/modeller/image.h"
#include "vasculab/modeller/mesh.h"

namespace vasculab {

/// An edge between points a and b (indices) and its weight, the gap between the two spheres'
/// surfaces |pa - pb| - ra - rb in mm (negative when they overlap).
struct GapEdge {
  int32_t a = 0, b = 0;
  double gap_mm = 0.0;
};

/// Exact minimum spanning tree of the complete graph over spheres (centres mm, radii mm > 0, same
/// sizes) with edge weight = the gap between surfaces. A kd-tree Borůvka: O(n log n) in practice
/// for skeletal points. Ties are broken by (gap, min index, max index), so the tree is unique and
/// identical to sphere_gap_mst_quadratic's. Returns n-1 edges (none for n < 2), a < b in each,
/// sorted by (gap, a, b). Throws InputError("points") for sizes that differ, a radius that is not
/// finite and > 0 or a non-finite centre.
std::vector<GapEdge> sphere_gap_mst(const std::vector<Vec3>& centres_mm, const std::vector<double>& radii_mm);

/// The same tree by the thesis's plain Prim over the complete graph: O(n^2) time, O(n) memory.
/// The reference for tests and the benchmark baseline.
std::vector<GapEdge> sphere_gap_mst_quadratic(const std::vector<Vec3>& centres_mm, const std::vector<double>& radii_mm);

/// Radius given to a point merged into a bifurcation.
enum class MergeRadius {
  Enclosing,  ///< the smallest sphere enclosing both: max(r1, r2, (d + r1 + r2) / 2) (default)
  Thesis,     ///< the thesis's r1 + r2 + d
};

struct CentrelineGraphOptions {
  /// false (thesis default): only overlapping pairs (gap < 0) are linked, so the result may be a
  /// forest. true: the whole tree is kept, linking each part to the nearest sphere outside it.
  bool force_connected = false;
  /// Points around a bifurcation whose distance / (r_bif + r) < merge_ratio are merged into it
  /// (0 disables merging). The test is against the bifurcation as it was before merging, so a
  /// growing merged sphere cannot run away along the vessel; a bifurcation is never merged into
  /// another bifurcation. Position: radius-weighted mean of the merged points.
  double merge_ratio = 0.5;
  MergeRadius merge_radius = MergeRadius::Enclosing;
  /// A terminal branch (end to junction) is a spur, and is removed, when its length (mm) is below
  /// T = max(prune_mm, prune_ratio * the junction's radius before merging (a merged sphere is
  /// inflated)), or below 3 T with its end inside the sphere of a node off it that reaches at least
  /// as far from the junction (a hair running inside the lumen beside the centreline). Repeated
  /// until none is left; when a junction would be left with one branch or none, the spur that
  /// carries the vessel on (end farthest from the remaining branch's far node) is kept, so a
  /// vessel's forked end is trimmed, not eaten. A part with no junction is never pruned. 0 and 0
  /// disable pruning.
  double prune_mm = 2.0;
  double prune_ratio = 1.5;
  /// Parts (connected components) whose total length is below max(prune_mm, prune_ratio * their
  /// largest radius before merging) are dropped (specks, isolated blobs, lone points).
  bool drop_small_parts = true;
  /// false: the result is a tree (forest). true: an end whose sphere overlaps a node of its own part
  /// that the tree reaches only by a path longer than loop_factor * (d + r1 + r2) is joined to the
  /// one of smallest gap, closing a loop (circle of Willis); spurs left by that are pruned again.
  bool allow_loops = false;
  double loop_factor = 3.0;
};

/// A centreline as a plain graph: nodes (position mm, radius mm) and undirected edges.
struct CentrelineGraph {
  std::vector<Centreline::Node> nodes;
  std::vector<std::array<int32_t, 2>> edges;
};

/// What build_centreline_graph did, for logs and tests.
struct CentrelineGraphStats {
  size_t input_points = 0;
  size_t tree_edges_kept = 0;   ///< MST edges kept (all when force_connected)
  size_t merged_points = 0;     ///< points merged into bifurcations
  size_t pruned_points = 0;     ///< points removed with spurs
  size_t dropped_parts = 0;     ///< small parts dropped
  size_t loops_closed = 0;
  size_t parts = 0;             ///< connected components left
};

/// What a caller knows beyond the spheres (from the mask they came from).
struct CentrelineGraphHints {
  /// Empty, or one flag per point: nonzero where the vessel goes on beyond the data (a skeletal
  /// point on the image border, the vessel cut by the field of view or by splitting a volume).
  /// Such a point is never merged into a bifurcation, and a terminal branch ending at one is a spur
  /// only when shorter than prune_mm (or 3 prune_mm and covered, as for any spur): the radius
  /// multiple does not apply, so a vessel cut just beside a bifurcation keeps its stub.
  std::vector<uint8_t> open_end;
  /// When set, an MST edge whose spheres do not overlap is kept anyway if linked(pa_mm, pb_mm)
  /// says the two centres are connected (e.g. the segment between them lies inside the lumen):
  /// a sparse skeleton along a tapering vessel then stays in one piece.
  std::function<bool(const Vec3&, const Vec3&)> linked;
};

/// MST (sphere_gap_mst), the overlap filter unless force_connected, pruning, merging around
/// bifurcations, pruning again, small-part removal and (optionally) loop closing; unused points are
/// dropped and the survivors renumbered (input order kept; edges a < b, sorted). Throws
/// InputError("points") for sizes that differ, a radius that is not finite and > 0, a non-finite
/// centre, or fewer than two points; InputError("--merge-ratio",
/// "--prune-mm", "--prune-ratio", "--loop-factor") for negative or non-finite values.
CentrelineGraph build_centreline_graph(const std::vector<Vec3>& centres_mm, const std::vector<double>& radii_mm,
                                       const CentrelineGraphOptions& options = {},
                                       CentrelineGraphStats* stats = nullptr,
                                       const CentrelineGraphHints* hints = nullptr);

/// Node degrees (number of incident edges) of a graph.
std::vector<int> node_degrees(const CentrelineGraph& graph);

/// Branches of a graph: maximal chains between junctions (degree >= 3) and ends (degree 1), each
/// ordered away from the root; a cycle with no junction becomes one branch that starts and ends at
/// the same node. The root of the part containing `root_node` is that node; when root_node is -1
/// (and for every other part) it is the end node with the largest radius (ties: lowest index;
/// a part with no end uses its largest-radius node). A root that is not an end or junction splits
/// the chain through it. Branches are numbered depth-first from the roots, parts in order of their
/// total length (longest first); Branch::parent is the branch a branch leaves from (-1 at a root)
/// and Branch::name is "branch_<id>". Nodes and edges are copied as they are.
/// Throws InputError("--root") for a root_node out of range.
Centreline centreline_from_graph(const CentrelineGraph& graph, int32_t root_node = -1);

/// The graph of a centreline (its nodes and edges, duplicates removed).
CentrelineGraph graph_of(const Centreline& centreline);

/// Index of the node nearest `p_mm` (-1 for an empty centreline).
int32_t nearest_node(const Centreline& centreline, const Vec3& p_mm);

}  // namespace vasculab
