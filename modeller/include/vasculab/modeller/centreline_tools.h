#pragma once
// Inspecting, joining and seeding from centrelines: `vasculab centreline info|join|seeds`.
#include <string>
#include <vector>

#include "vasculab/modeller/image.h"
#include "vasculab/modeller/mesh.h"

namespace vasculab {

/// Length (mm) and radius statistics (mm) of one branch.
struct BranchSummary {
  int32_t id = 0;
  int32_t parent = -1;
  std::string name;
  size_t points = 0;
  double length_mm = 0.0;
  double radius_min_mm = 0.0, radius_mean_mm = 0.0, radius_max_mm = 0.0;  ///< mean over points
};

struct CentrelineSummary {
  size_t branches = 0;
  size_t bifurcations = 0;   ///< nodes of degree >= 3
  size_t endpoints = 0;      ///< nodes of degree 1
  size_t nodes = 0;
  size_t loops = 0;          ///< independent cycles: edges - nodes + parts
  size_t parts = 0;          ///< connected components
  double total_length_mm = 0.0;
  std::vector<BranchSummary> per_branch;
};

/// Counts and statistics of a centreline.
CentrelineSummary summarize_centreline(const Centreline& centreline);
/// Human-readable report (one line per branch) and its JSON form.
std::string format_summary_text(const CentrelineSummary& summary);
std::string format_summary_json(const CentrelineSummary& summary);
/// One branch: its points (mm), radii (mm) and arc length (mm) at each point, as text or JSON.
/// Throws InputError("--branch") naming the valid range for a bad index.
std::string format_branch_text(const Centreline& centreline, int branch);
std::string format_branch_json(const Centreline& centreline, int branch);

/// Joins centrelines extracted from pieces of one volume (e.g. the two halves of a mask cut at a
/// slice): all nodes on an edge and all edges are put together and coincident nodes (within
/// 1e-6 mm) are welded. Then, nearest pairs first, each end node (degree 1) is linked by a new
/// edge to the nearest end node of another piece when they are mutual nearest ends and at most
/// `tolerance_mm` apart (<= 0: r1 + r2, their spheres overlap); a link that would close a loop is
/// kept only when the graph's path between the two ends is longer than 3 (d + r1 + r2) (a ring cut
/// in two), not for hairs next to a vessel's link. An end still unlinked after that (a cut through
/// a junction leaves one end facing the middle of a chain) is linked to the nearest node of another
/// piece within the tolerance (<= 0: the two radii's sum) when that joins two parts. A link longer
/// than the pieces' median edge gets nodes inserted along it (position and radius linear), so
/// spacing stays even. Branches are rebuilt through the links (centreline_from_graph, so named "branch_<id>"), rooted
/// at the node nearest `root_mm` when given, else at the end with the largest radius. Throws
/// InputError for fewer than two inputs (subject "inputs") or a negative or non-finite tolerance
/// ("--tolerance"). Time: O(ends^2 + ends x nodes).
Centreline join_centrelines(const std::vector<Centreline>& pieces, double tolerance_mm = 0.0,
                            const Vec3* root_mm = nullptr);

/// Seed points for segmentation along a centreline: points every `spacing_mm` (> 0) of arc length
/// along each branch (or only branch `branch` when >= 0), skipping `inset_mm` at each branch end
/// (>= 0 mm; negative: each end node's own radius). A branch shorter than its two insets gives
/// its midpoint. Positions are interpolated linearly between nodes (LPS mm); a junction shared by
/// branches may appear once per branch. Throws InputError("--spacing") / InputError("--branch")
/// naming the valid range / InputError("--inset") for a non-finite inset.
std::vector<Vec3> centreline_seed_points(const Centreline& centreline, double spacing_mm, int branch = -1,
                                         double inset_mm = 0.0);

/// Exterior marks for segmentation beside a centreline: at the same places as
/// centreline_seed_points, up to four points (in two perpendicular directions across the vessel,
/// both ways) at distance r + margin from the centreline, r the local radius; margin_mm < 0 means
/// the local radius (marks at twice the radius). A candidate is kept only when it lies outside
/// every node's sphere grown by half the margin, so marks never fall in another vessel. LPS mm.
/// Throws like centreline_seed_points. Time: O(marks x nodes).
std::vector<Vec3> centreline_exterior_points(const Centreline& centreline, double spacing_mm, int branch = -1,
                                             double inset_mm = 0.0, double margin_mm = -1.0);

/// Points every `spacing_mm` (> 0) of arc length along a polyline given by node indices of
/// `centreline` (positions and radii interpolated linearly, mm); the first and last node are always
/// included, so the last gap may be shorter. Replaces the contents of points_mm and radii_mm.
/// Throws InputError("--spacing") for a spacing that is not finite and > 0.
void resample_branch(const Centreline& centreline, const std::vector<int32_t>& nodes, double spacing_mm,
                     std::vector<Vec3>& points_mm, std::vector<double>& radii_mm);

}  // namespace vasculab
