#pragma once
// The thesis's plain-text geometry files: POINTS (optionally with radii), LINES, SPLINES and seed
// (marks) files. Every coordinate is LPS mm, every radius mm. The exact grammar (comments,
// separators, blank lines, counts) is in modeller/FORMATS.md. Readers throw InputError whose
// subject is "FILE:LINE" for a bad line and "FILE" for a file that cannot be opened; writers go
// through write_text_file (atomic).
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "vasculab/modeller/image.h"

namespace vasculab {

/// One line (LINES) or spline (SPLINES): points in LPS mm, optional per-point values (LINES only:
/// empty, or one per point) and, for splines, whether the curve is closed.
struct ThesisCurve {
  std::vector<Vec3> points_mm;
  std::vector<double> values;  ///< empty, or points_mm.size() values (drawn intensities)
  bool closed = false;         ///< SPLINES: trailing flag 1; LINES: always false
  int source_line = 0;         ///< 1-based line of the file the record came from (0: not read)
};

/// A POINTS file's records: positions (LPS mm) and, when every record is `x y z r`, one radius
/// per point (mm, finite, > 0; skeletal points). `radius_mm` is empty for `x y z` records.
struct PointsWithRadii {
  std::vector<Vec3> points_mm;
  std::vector<double> radius_mm;  ///< empty, or points_mm.size() radii
};

/// One view of a seed file: the marks placed in one 2-D slice (axis 0 = sagittal/i, 1 = coronal/j,
/// 2 = axial/k, with slice index `slice`) or, with axis -1, anywhere in the volume ("3d").
struct SeedView {
  int axis = -1;                  ///< -1 (3d), 0 sagittal (i), 1 coronal (j), 2 axial (k)
  int64_t slice = 0;              ///< slice index along `axis`; unused for 3d
  std::vector<Vec3> points_mm;    ///< LPS mm
  std::vector<uint8_t> interior;  ///< one per point: 1 interior mark, 0 exterior mark
  std::vector<int> source_lines;  ///< 1-based line of each point in the file (empty when built in memory)
  int source_line = 0;            ///< line of the VIEW record
};

/// A whole seed file: its views in file order.
struct SeedFile {
  std::vector<SeedView> views;
};

/// The name of an index axis as used in seed files and on the command line: "sagittal" (0),
/// "coronal" (1), "axial" (2), "3d" (-1).
const char* view_axis_name(int axis);

// ---- parsing from text; `source` names the file in error subjects ("source:LINE") ---------------
/// Positions of a POINTS file, with or without radii (radii are then ignored).
std::vector<Vec3> parse_points_text(const std::string& text, const std::string& source);
/// A POINTS file whose records are all `x y z` or all `x y z r` (mixing is refused naming the line).
PointsWithRadii parse_points_with_radii_text(const std::string& text, const std::string& source);
std::vector<ThesisCurve> parse_lines_text(const std::string& text, const std::string& source);
std::vector<ThesisCurve> parse_splines_text(const std::string& text, const std::string& source);
SeedFile parse_seed_text(const std::string& text, const std::string& source);

// ---- formatting (exact inverse of parsing, %.17g numbers so values round-trip bit for bit) -----
std::string format_points(const std::vector<Vec3>& points_mm);
/// `x y z r` records (or `x y z` when radius_mm is empty). Throws InputError for a radius count
/// that is neither 0 nor the point count, or a radius that is not finite and > 0.
std::string format_points_with_radii(const PointsWithRadii& points);
/// Throws InputError when a curve has fewer than 2 points or a value count that is neither 0 nor
/// the point count.
std::string format_lines(const std::vector<ThesisCurve>& lines);
/// Throws InputError for a spline with fewer than 2 points (open) or 3 points (closed).
std::string format_splines(const std::vector<ThesisCurve>& splines);
/// Throws InputError for a flag count that differs from the point count or a bad axis.
std::string format_seeds(const SeedFile& seeds);

// ---- files ------------------------------------------------------------------------------------
std::vector<Vec3> read_points_file(const std::filesystem::path& path);
PointsWithRadii read_points_with_radii_file(const std::filesystem::path& path);
std::vector<ThesisCurve> read_lines_file(const std::filesystem::path& path);
std::vector<ThesisCurve> read_splines_file(const std::filesystem::path& path);
SeedFile read_seed_file(const std::filesystem::path& path);
void write_points_file(const std::filesystem::path& path, const std::vector<Vec3>& points_mm);
void write_points_with_radii_file(const std::filesystem::path& path, const PointsWithRadii& points);
void write_lines_file(const std::filesystem::path& path, const std::vector<ThesisCurve>& lines);
void write_splines_file(const std::filesystem::path& path, const std::vector<ThesisCurve>& splines);
void write_seed_file(const std::filesystem::path& path, const SeedFile& seeds);

}  // namespace vasculab
