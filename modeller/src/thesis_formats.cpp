// POINTS (optionally with radii), LINES, SPLINES and seed files (grammar in modeller/FORMATS.md).
#include "vasculab/modeller/thesis_formats.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "text_records.h"

namespace vasculab {

namespace {

using text::fmt;
using text::number;
using text::Reader;
using text::Record;
using text::tokenize;
using text::whole;

// "KEYWORD [count]" or "KEYWORD" then "count" on the next meaningful line; returns the count
int64_t header(Reader& r, const std::string& keyword, const char* what) {
  if (r.done()) r.fail(r.last_line, "the file is empty; expected the header '" + keyword + "'");
  const Record& h = r.take(keyword);
  if (h.tokens[0] != keyword)
    r.fail(h.line, "expected the header '" + keyword + "', found '" + h.tokens[0] + "'");
  if (h.tokens.size() > 2) r.fail(h.line, "the header holds '" + keyword + "' and at most a count");
  if (h.tokens.size() == 2) return whole(r, h, h.tokens[1], what, 0);
  const Record& c = r.take(std::string("the ") + what);
  if (c.tokens.size() != 1) r.fail(c.line, std::string("expected the ") + what + " alone on this line");
  return whole(r, c, c.tokens[0], what, 0);
}

void no_trailing(const Reader& r, int64_t count, const char* what) {
  if (!r.done())
    r.fail(r.records[r.next].line, "more records than the header's count of " + std::to_string(count) + " " + what);
}

std::string fmt_point(const Vec3& p) { return fmt(p.x()) + " " + fmt(p.y()) + " " + fmt(p.z()); }

// LINES and SPLINES records: "n x y z ... [flag]"; values allowed for LINES
std::vector<ThesisCurve> parse_curves(const std::string& text, const std::string& source, bool splines) {
  Reader r = tokenize(text, source);
  const char* keyword = splines ? "SPLINES" : "LINES";
  const int64_t count = header(r, keyword, splines ? "spline count" : "line count");
  std::vector<ThesisCurve> out;
  for (int64_t c = 0; c < count; ++c) {
    const Record& rec = r.take(std::string("record ") + std::to_string(c + 1) + " of " + std::to_string(count));
    const int64_t n = whole(r, rec, rec.tokens[0], "point count", 2);
    const size_t have = rec.tokens.size() - 1;
    ThesisCurve curve;
    curve.source_line = rec.line;
    size_t per = 3;
    if (splines) {
      if (have != static_cast<size_t>(3 * n + 1))
        r.fail(rec.line, std::to_string(have) + " numbers after the point count " + std::to_string(n) +
                             "; a spline holds 3 per point (x y z) and the closed flag: " + std::to_string(3 * n + 1));
    } else if (have == static_cast<size_t>(4 * n)) {
      per = 4;
    } else if (have != static_cast<size_t>(3 * n)) {
      r.fail(rec.line, std::to_string(have) + " numbers after the point count " + std::to_string(n) +
                           "; a line holds 3 per point (x y z: " + std::to_string(3 * n) + ") or 4 (x y z value: " +
                           std::to_string(4 * n) + ")");
    }
    for (int64_t p = 0; p < n; ++p) {
      const size_t b = 1 + static_cast<size_t>(p) * per;
      curve.points_mm.emplace_back(number(r, rec, rec.tokens[b], "x, mm"), number(r, rec, rec.tokens[b + 1], "y, mm"),
                                   number(r, rec, rec.tokens[b + 2], "z, mm"));
      if (per == 4) curve.values.push_back(number(r, rec, rec.tokens[b + 3], "value"));
    }
    if (splines) {
      const std::string& f = rec.tokens.back();
      if (f != "0" && f != "1") r.fail(rec.line, "the closed flag is '" + f + "'; accepted: 1 (closed) or 0 (open)");
      curve.closed = f == "1";
      if (curve.closed && n < 3) r.fail(rec.line, "a closed spline needs at least 3 points; got " + std::to_string(n));
    }
    out.push_back(std::move(curve));
  }
  no_trailing(r, count, splines ? "splines" : "lines");
  return out;
}

std::string format_curves(const std::vector<ThesisCurve>& curves, bool splines) {
  std::string s = std::string(splines ? "SPLINES" : "LINES") + "\n" + std::to_string(curves.size()) + "\n";
  for (size_t c = 0; c < curves.size(); ++c) {
    const ThesisCurve& k = curves[c];
    const std::string which = std::string(splines ? "spline " : "line ") + std::to_string(c + 1);
    if (k.points_mm.size() < (splines && k.closed ? 3u : 2u))
      throw InputError(which, "has " + std::to_string(k.points_mm.size()) + " points; at least " +
                                  (splines && k.closed ? "3 (closed)" : "2") + " are needed");
    const bool values = !splines && !k.values.empty();
    if (values && k.values.size() != k.points_mm.size())
      throw InputError(which, std::to_string(k.values.size()) + " values for " + std::to_string(k.points_mm.size()) +
                                  " points; give none or one per point");
    s += std::to_string(k.points_mm.size());
    for (size_t p = 0; p < k.points_mm.size(); ++p) {
      s += " " + fmt_point(k.points_mm[p]);
      if (values) s += " " + fmt(k.values[p]);
    }
    if (splines) s += k.closed ? " 1" : " 0";
    s += "\n";
  }
  return s;
}

std::string slurp(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), "cannot open the file for reading");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

int parse_axis(const std::string& name) {
  if (name == "sagittal") return 0;
  if (name == "coronal") return 1;
  if (name == "axial") return 2;
  if (name == "3d") return -1;
  return -2;
}

}  // namespace

const char* view_axis_name(int axis) {
  switch (axis) {
    case 0: return "sagittal";
    case 1: return "coronal";
    case 2: return "axial";
    default: return "3d";
  }
}

PointsWithRadii parse_points_with_radii_text(const std::string& text, const std::string& source) {
  Reader r = tokenize(text, source);
  const int64_t count = header(r, "POINTS", "point count");
  PointsWithRadii out;
  size_t fields = 0;  // 3 or 4, set by the first point
  int first_line = 0;
  for (int64_t c = 0; c < count; ++c) {
    const Record& rec = r.take("point " + std::to_string(c + 1) + " of " + std::to_string(count));
    const size_t n = rec.tokens.size();
    if (n != 3 && n != 4)
      r.fail(rec.line, std::to_string(n) + " numbers; a point is x y z (mm) or x y z radius (mm)");
    if (fields == 0) {
      fields = n;
      first_line = rec.line;
    } else if (n != fields) {
      r.fail(rec.line, std::to_string(n) + " numbers, but the first point (line " + std::to_string(first_line) +
                           ") has " + std::to_string(fields) +
                           "; all points of a file are x y z or all are x y z radius");
    }
    out.points_mm.emplace_back(number(r, rec, rec.tokens[0], "x, mm"), number(r, rec, rec.tokens[1], "y, mm"),
                               number(r, rec, rec.tokens[2], "z, mm"));
    if (n == 4) {
      const double radius = number(r, rec, rec.tokens[3], "radius, mm");
      if (!(radius > 0)) r.fail(rec.line, "radius '" + rec.tokens[3] + "' must be > 0 mm");
      out.radius_mm.push_back(radius);
    }
  }
  no_trailing(r, count, "points");
  return out;
}

std::vector<Vec3> parse_points_text(const std::string& text, const std::string& source) {
  return parse_points_with_radii_text(text, source).points_mm;
}

std::vector<ThesisCurve> parse_lines_text(const std::string& text, const std::string& source) {
  return parse_curves(text, source, false);
}
std::vector<ThesisCurve> parse_splines_text(const std::string& text, const std::string& source) {
  return parse_curves(text, source, true);
}

SeedFile parse_seed_text(const std::string& text, const std::string& source) {
  Reader r = tokenize(text, source);
  const int64_t count = header(r, "SEEDS", "view count");
  SeedFile out;
  for (int64_t v = 0; v < count; ++v) {
    const Record& rec = r.take("view " + std::to_string(v + 1) + " of " + std::to_string(count));
    if (rec.tokens[0] != "VIEW") r.fail(rec.line, "expected 'VIEW', found '" + rec.tokens[0] + "'");
    if (rec.tokens.size() < 2) r.fail(rec.line, "a view is 'VIEW axial|coronal|sagittal SLICE COUNT' or 'VIEW 3d COUNT'");
    SeedView view;
    view.source_line = rec.line;
    view.axis = parse_axis(rec.tokens[1]);
    if (view.axis == -2)
      r.fail(rec.line, "unknown view '" + rec.tokens[1] + "'; accepted: axial, coronal, sagittal, 3d");
    const size_t want = view.axis == -1 ? 3 : 4;
    if (rec.tokens.size() != want)
      r.fail(rec.line, view.axis == -1 ? "a 3d view is 'VIEW 3d COUNT'"
                                       : "a slice view is 'VIEW " + rec.tokens[1] + " SLICE COUNT'");
    if (view.axis >= 0) view.slice = whole(r, rec, rec.tokens[2], "slice index", 0);
    const int64_t n = whole(r, rec, rec.tokens.back(), "mark count", 0);
    for (int64_t p = 0; p < n; ++p) {
      const Record& m = r.take("mark " + std::to_string(p + 1) + " of " + std::to_string(n) + " of view " +
                               std::to_string(v + 1));
      if (m.tokens.size() != 4) r.fail(m.line, std::to_string(m.tokens.size()) + " fields; a mark is x y z FLAG (mm; flag 1 interior, 0 exterior)");
      view.points_mm.emplace_back(number(r, m, m.tokens[0], "x, mm"), number(r, m, m.tokens[1], "y, mm"),
                                  number(r, m, m.tokens[2], "z, mm"));
      if (m.tokens[3] != "0" && m.tokens[3] != "1")
        r.fail(m.line, "the flag is '" + m.tokens[3] + "'; accepted: 1 (interior) or 0 (exterior)");
      view.interior.push_back(m.tokens[3] == "1" ? 1 : 0);
      view.source_lines.push_back(m.line);
    }
    out.views.push_back(std::move(view));
  }
  no_trailing(r, count, "views");
  return out;
}

std::string format_points(const std::vector<Vec3>& points_mm) {
  std::string s = "POINTS\n" + std::to_string(points_mm.size()) + "\n";
  for (const Vec3& p : points_mm) s += fmt_point(p) + "\n";
  return s;
}

std::string format_points_with_radii(const PointsWithRadii& points) {
  if (points.radius_mm.empty()) return format_points(points.points_mm);
  if (points.radius_mm.size() != points.points_mm.size())
    throw InputError("points", std::to_string(points.radius_mm.size()) + " radii for " +
                                   std::to_string(points.points_mm.size()) + " points; give none or one per point");
  std::string s = "POINTS\n" + std::to_string(points.points_mm.size()) + "\n";
  for (size_t n = 0; n < points.points_mm.size(); ++n) {
    const double r = points.radius_mm[n];
    if (!std::isfinite(r) || !(r > 0))
      throw InputError("point " + std::to_string(n + 1), "radius " + fmt(r) + "; radii must be finite and > 0 mm");
    s += fmt_point(points.points_mm[n]) + " " + fmt(r) + "\n";
  }
  return s;
}

std::string format_lines(const std::vector<ThesisCurve>& lines) { return format_curves(lines, false); }
std::string format_splines(const std::vector<ThesisCurve>& splines) { return format_curves(splines, true); }

std::string format_seeds(const SeedFile& seeds) {
  std::string s = "SEEDS\n" + std::to_string(seeds.views.size()) + "\n";
  for (size_t v = 0; v < seeds.views.size(); ++v) {
    const SeedView& view = seeds.views[v];
    const std::string which = "view " + std::to_string(v + 1);
    if (view.axis < -1 || view.axis > 2) throw InputError(which, "axis " + std::to_string(view.axis) + "; accepted: -1 (3d), 0, 1, 2");
    if (view.axis >= 0 && view.slice < 0) throw InputError(which, "slice index " + std::to_string(view.slice) + " is negative");
    if (view.interior.size() != view.points_mm.size())
      throw InputError(which, std::to_string(view.interior.size()) + " flags for " +
                                  std::to_string(view.points_mm.size()) + " points; give one flag per point");
    s += std::string("VIEW ") + view_axis_name(view.axis);
    if (view.axis >= 0) s += " " + std::to_string(view.slice);
    s += " " + std::to_string(view.points_mm.size()) + "\n";
    for (size_t p = 0; p < view.points_mm.size(); ++p)
      s += fmt_point(view.points_mm[p]) + (view.interior[p] ? " 1\n" : " 0\n");
  }
  return s;
}

std::vector<Vec3> read_points_file(const std::filesystem::path& path) { return parse_points_text(slurp(path), path.string()); }
PointsWithRadii read_points_with_radii_file(const std::filesystem::path& path) {
  return parse_points_with_radii_text(slurp(path), path.string());
}
std::vector<ThesisCurve> read_lines_file(const std::filesystem::path& path) { return parse_lines_text(slurp(path), path.string()); }
std::vector<ThesisCurve> read_splines_file(const std::filesystem::path& path) {
  return parse_splines_text(slurp(path), path.string());
}
SeedFile read_seed_file(const std::filesystem::path& path) { return parse_seed_text(slurp(path), path.string()); }

void write_points_file(const std::filesystem::path& path, const std::vector<Vec3>& points_mm) {
  write_text_file(path, format_points(points_mm));
}
void write_points_with_radii_file(const std::filesystem::path& path, const PointsWithRadii& points) {
  write_text_file(path, format_points_with_radii(points));
}
void write_lines_file(const std::filesystem::path& path, const std::vector<ThesisCurve>& lines) {
  write_text_file(path, format_lines(lines));
}
void write_splines_file(const std::filesystem::path& path, const std::vector<ThesisCurve>& splines) {
  write_text_file(path, format_splines(splines));
}
void write_seed_file(const std::filesystem::path& path, const SeedFile& seeds) { write_text_file(path, format_seeds(seeds)); }

}  // namespace vasculab
