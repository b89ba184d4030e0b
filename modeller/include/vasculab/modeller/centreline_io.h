#pragma once
// Centreline files beyond VTP (mesh_io.h): JSON (nodes, edges, branches) and the thesis's SKELETON
// text format (branches numbered from the root, then points and radii; grammar in
// modeller/FORMATS.md). Coordinates LPS mm, radii mm. Writers are atomic.
#include <filesystem>
#include <string>
#include <vector>

#include "vasculab/modeller/mesh.h"
#include "vasculab/modeller/mesh_io.h"

namespace vasculab {

enum class CentrelineFormat { Vtp, Json, Skeleton };

/// "vtp", "json" or "skeleton"; InputError naming `option` and the accepted names otherwise.
CentrelineFormat parse_centreline_format(const std::string& name, const std::string& option);
/// Format implied by a file name: .vtp/.vtk -> Vtp, .json -> Json, .skel/.skeleton/.txt ->
/// Skeleton; InputError(path) naming the accepted extensions otherwise.
CentrelineFormat centreline_format_of(const std::filesystem::path& path);

/// JSON text: {"frame":"LPS","units":"mm","nodes":[{"id","position_mm":[x,y,z],"radius_mm"}],
/// "edges":[[a,b],...],"branches":[{"id","name","parent","nodes":[...],"length_mm",
/// "radius_mm":{"min","mean","max"}}]}. Numbers round-trip exactly.
std::string format_centreline_json(const Centreline& centreline);
/// Inverse of format_centreline_json; InputError(source) naming the field that is missing or bad.
Centreline parse_centreline_json(const std::string& text, const std::string& source);

/// SKELETON text: nodes renumbered depth-first from the first branch's first node (0 = the root);
/// every branch a record of its point numbers; then each point's x y z radius.
std::string format_skeleton(const Centreline& centreline);
/// Inverse of format_skeleton; InputError("FILE:LINE") for a bad record. Parents are recovered
/// (the earlier branch that contains a branch's first node).
Centreline parse_skeleton(const std::string& text, const std::string& source);

/// Welding of coincident points: for each point (mm), the lowest index of the points it is joined
/// to through chains of points at most `tolerance_mm` apart (itself when none). Hash grid: O(n).
std::vector<int32_t> weld_points(const std::vector<Vec3>& points_mm, double tolerance_mm = 1e-6);

/// Writes in `format` (atomic): Vtp through write_centreline, else the text above.
void write_centreline_as(const Centreline& centreline, const std::filesystem::path& path, CentrelineFormat format);
/// Reads any of the three by extension (.vtp/.vtk, .json, .skel/.skeleton/.txt). VTP files made by
/// VMTK repeat junction points in every branch: points at the same position (within 1e-6 mm) are
/// welded into one node so the graph is connected. `options` converts RAS or units (for JSON and
/// SKELETON files too, though ours are always LPS mm). InputError(path) for an unknown extension or
/// a file that is missing or unreadable.
Centreline read_centreline_file(const std::filesystem::path& path, const MeshReadOptions& options = {});

}  // namespace vasculab
