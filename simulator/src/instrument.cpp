// Instrument catalogue: JSON parsing with pointer-named errors, and the O(log n) look-ups.
#include "vasculab/simulator/instrument.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

namespace vasculab {

namespace {

constexpr double kPi = 3.14159265358979323846;

std::string num(double v) { return format_number(v, 10); }

std::string type_of(const Json& v) {
  switch (v.type()) {
    case Json::value_t::object: return "an object";
    case Json::value_t::array: return "an array";
    case Json::value_t::string: return "a string";
    case Json::value_t::boolean: return "a boolean";
    case Json::value_t::null: return "null";
    default: return "a number";
  }
}

// reads one JSON document, every error naming the source and the JSON pointer
class Reader {
 public:
  explicit Reader(std::string source) : source_(std::move(source)) {}

  [[noreturn]] void fail(const std::string& pointer, const std::string& what) const {
    throw InputError(source_, (pointer.empty() ? std::string("/") : pointer) + ": " + what);
  }

  // refuses keys outside `allowed`, naming the closest one
  void keys(const Json& obj, const std::string& ptr, const std::vector<std::string>& allowed) const {
    if (!obj.is_object()) fail(ptr, "must be an object, got " + type_of(obj));
    for (const auto& [key, value] : obj.items()) {
      if (std::find(allowed.begin(), allowed.end(), key) != allowed.end()) continue;
      fail(ptr + "/" + key,
           "unknown key; did you mean `" + closest_name(key, allowed) + "`? (accepted: " + join(allowed) + ")");
    }
  }

  const Json& required(const Json& obj, const std::string& ptr, const std::string& key) const {
    const auto it = obj.find(key);
    if (it == obj.end()) fail(ptr + "/" + key, "is required");
    return *it;
  }

  double number(const Json& v, const std::string& ptr) const {
    if (!v.is_number()) fail(ptr, "must be a number, got " + type_of(v));
    const double d = v.get<double>();
    if (!std::isfinite(d)) fail(ptr, "must be finite");
    return d;
  }
  double positive(const Json& obj, const std::string& ptr, const std::string& key) const {
    const double d = number(required(obj, ptr, key), ptr + "/" + key);
    if (!(d > 0)) fail(ptr + "/" + key, "must be > 0, got " + num(d));
    return d;
  }
  double non_negative(const Json& obj, const std::string& ptr, const std::string& key, double fallback) const {
    const auto it = obj.find(key);
    if (it == obj.end()) return fallback;
    const double d = number(*it, ptr + "/" + key);
    if (d < 0) fail(ptr + "/" + key, "must be >= 0, got " + num(d));
    return d;
  }
  std::string string(const Json& v, const std::string& ptr) const {
    if (!v.is_string()) fail(ptr, "must be a string, got " + type_of(v));
    return v.get<std::string>();
  }
  std::string choice(const Json& v, const std::string& ptr, const std::vector<std::string>& accepted) const {
    const std::string s = string(v, ptr);
    if (std::find(accepted.begin(), accepted.end(), s) != accepted.end()) return s;
    std::string list;
    for (const auto& c : accepted) list += (list.empty() ? "" : ", ") + c;
    fail(ptr, "`" + s + "` is not accepted; accepted: " + list);
  }
  bool boolean(const Json& obj, const std::string& ptr, const std::string& key, bool fallback) const {
    const auto it = obj.find(key);
    if (it == obj.end()) return fallback;
    if (!it->is_boolean()) fail(ptr + "/" + key, "must be true or false, got " + type_of(*it));
    return it->get<bool>();
  }

 private:
  std::string source_;
};

InstrumentSection parse_section(const Reader& r, const Json& j, const std::string& p) {
  r.keys(j, p,
         {"length_mm", "ei_Nmm2", "gj_Nmm2", "mass_per_length_g_per_mm", "internal_damping_s",
          "fluid_drag_Ns_per_mm2", "outer_diameter_mm", "inner_diameter_mm", "radio_opaque", "coating", "note"});
  InstrumentSection s;
  s.length_mm = r.positive(j, p, "length_mm");
  s.ei_Nmm2 = r.positive(j, p, "ei_Nmm2");
  s.gj_Nmm2 = r.positive(j, p, "gj_Nmm2");
  s.mass_per_length_g_per_mm = r.positive(j, p, "mass_per_length_g_per_mm");
  s.internal_damping_s = r.non_negative(j, p, "internal_damping_s", 0.0);
  s.fluid_drag_Ns_per_mm2 = r.non_negative(j, p, "fluid_drag_Ns_per_mm2", 0.0);
  s.outer_diameter_mm = r.positive(j, p, "outer_diameter_mm");
  s.inner_diameter_mm = r.non_negative(j, p, "inner_diameter_mm", 0.0);
  if (s.inner_diameter_mm >= s.outer_diameter_mm)
    r.fail(p + "/inner_diameter_mm", "must be < outer_diameter_mm (" + num(s.outer_diameter_mm) + "), got " +
                                         num(s.inner_diameter_mm));
  s.radio_opaque = r.boolean(j, p, "radio_opaque", false);
  if (const auto it = j.find("coating"); it != j.end()) {
    const std::string c = r.choice(*it, p + "/coating", {"none", "hydrophilic", "ptfe", "silicone"});
    s.coating = c == "hydrophilic" ? Coating::kHydrophilic
                : c == "ptfe"      ? Coating::kPtfe
                : c == "silicone"  ? Coating::kSilicone
                                   : Coating::kNone;
  }
  if (const auto it = j.find("note"); it != j.end()) r.string(*it, p + "/note");
  return s;
}

double angle_deg(const Reader& r, const Json& j, const std::string& p) {
  const double a = r.positive(j, p, "angle_deg");
  if (a > 360) r.fail(p + "/angle_deg", "must be in (0, 360], got " + num(a));
  return a;
}

RestShape parse_rest_shape(const Reader& r, const Json& j, const std::string& p) {
  if (!j.is_object()) r.fail(p, "must be an object, got " + type_of(j));
  const std::string kind = r.choice(r.required(j, p, "kind"), p + "/kind", {"straight", "angled", "j", "profile"});
  RestShape rs;
  if (kind == "straight") {
    r.keys(j, p, {"kind", "note"});
  } else if (kind == "angled") {
    r.keys(j, p, {"kind", "angle_deg", "length_mm", "note"});
    rs.kind = RestShape::Kind::kAngled;
    rs.angle_deg = angle_deg(r, j, p);
    rs.length_mm = r.positive(j, p, "length_mm");
    const double k = rs.angle_deg * kPi / 180.0 / rs.length_mm;
    rs.profile = {{0.0, k}, {rs.length_mm, k}};
  } else if (kind == "j") {
    r.keys(j, p, {"kind", "radius_mm", "angle_deg", "note"});
    rs.kind = RestShape::Kind::kJ;
    rs.radius_mm = r.positive(j, p, "radius_mm");
    rs.angle_deg = angle_deg(r, j, p);
    const double k = 1.0 / rs.radius_mm;
    rs.profile = {{0.0, k}, {rs.radius_mm * rs.angle_deg * kPi / 180.0, k}};
  } else {
    r.keys(j, p, {"kind", "points", "note"});
    rs.kind = RestShape::Kind::kProfile;
    const Json& pts = r.required(j, p, "points");
    const std::string pp = p + "/points";
    if (!pts.is_array() || pts.size() < 2)
      r.fail(pp, "must be an array of at least 2 {\"s_mm\", \"kappa_per_mm\"} points, got " +
                     (pts.is_array() ? std::to_string(pts.size()) + " points" : type_of(pts)));
    for (size_t i = 0; i < pts.size(); ++i) {
      const std::string ip = pp + "/" + std::to_string(i);
      r.keys(pts[i], ip, {"s_mm", "kappa_per_mm"});
      CurvaturePoint c;
      c.s_mm = r.number(r.required(pts[i], ip, "s_mm"), ip + "/s_mm");
      c.kappa_per_mm = r.number(r.required(pts[i], ip, "kappa_per_mm"), ip + "/kappa_per_mm");
      if (c.s_mm < 0) r.fail(ip + "/s_mm", "must be >= 0 (mm from the tip), got " + num(c.s_mm));
      if (i > 0 && c.s_mm < rs.profile.back().s_mm)
        r.fail(ip + "/s_mm", "must not decrease (previous " + num(rs.profile.back().s_mm) + "), got " + num(c.s_mm));
      if (std::abs(c.kappa_per_mm) > 10.0)
        r.fail(ip + "/kappa_per_mm", "|κ| must be <= 10 per mm (a radius of 0.1 mm), got " + num(c.kappa_per_mm));
      rs.profile.push_back(c);
    }
  }
  if (const auto it = j.find("note"); it != j.end()) r.string(*it, p + "/note");
  return rs;
}

}  // namespace

const char* to_string(InstrumentKind kind) {
  switch (kind) {
    case InstrumentKind::kGuidewire: return "guidewire";
    case InstrumentKind::kCatheter: return "catheter";
    case InstrumentKind::kMicrocatheter: return "microcatheter";
  }
  return "?";
}

InstrumentSpec parse_instrument(const std::string& json_text, const std::string& source) {
  const Reader r(source);
  Json doc;
  try {
    doc = Json::parse(json_text);
  } catch (const Json::parse_error& e) {
    throw InputError(source, std::string("not valid JSON: ") + e.what());
  }
  if (!doc.is_object()) r.fail("", "an instrument is a JSON object, got " + type_of(doc));
  r.keys(doc, "",
         {"format", "format_version", "id", "name", "kind", "total_length_mm", "sections", "rest_shape",
          "marker_bands", "axial", "source_notes"});
  if (r.string(r.required(doc, "", "format"), "/format") != "vasculab-instrument")
    r.fail("/format", "must be \"vasculab-instrument\", got \"" + doc["format"].get<std::string>() + "\"");
  if (const Json& v = r.required(doc, "", "format_version"); !v.is_number_integer() || v.get<long long>() != 1)
    r.fail("/format_version", "must be 1, got " + v.dump());

  InstrumentSpec spec;
  spec.source = source;
  spec.id = r.string(r.required(doc, "", "id"), "/id");
  if (spec.id.empty() || spec.id.find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789-_.") != std::string::npos)
    r.fail("/id", "must be non-empty lower-case letters, digits, '-', '_' or '.', got \"" + spec.id + "\"");
  spec.name = r.string(r.required(doc, "", "name"), "/name");
  const std::string kind = r.choice(r.required(doc, "", "kind"), "/kind", {"guidewire", "catheter", "microcatheter"});
  spec.kind = kind == "guidewire" ? InstrumentKind::kGuidewire
              : kind == "catheter" ? InstrumentKind::kCatheter
                                   : InstrumentKind::kMicrocatheter;
  spec.total_length_mm = r.positive(doc, "", "total_length_mm");

  // sections: distal tip first, tiling the length
  const Json& secs = r.required(doc, "", "sections");
  if (!secs.is_array() || secs.empty())
    r.fail("/sections", "must be a non-empty array of sections (distal tip first), got " + type_of(secs));
  double start = 0;
  for (size_t i = 0; i < secs.size(); ++i) {
    spec.sections.push_back(parse_section(r, secs[i], "/sections/" + std::to_string(i)));
    spec.section_start_mm.push_back(start);
    start += spec.sections.back().length_mm;
  }
  if (std::abs(start - spec.total_length_mm) > 1e-6 * std::max(1.0, spec.total_length_mm))
    r.fail("/sections", "section lengths sum to " + num(start) + " mm, not total_length_mm " +
                            num(spec.total_length_mm));

  if (const auto it = doc.find("rest_shape"); it != doc.end()) spec.rest_shape = parse_rest_shape(r, *it, "/rest_shape");
  if (!spec.rest_shape.profile.empty() && spec.rest_shape.profile.back().s_mm > spec.total_length_mm)
    r.fail("/rest_shape", "reaches " + num(spec.rest_shape.profile.back().s_mm) + " mm from the tip, beyond total_length_mm " +
                              num(spec.total_length_mm));

  if (const auto it = doc.find("marker_bands"); it != doc.end()) {
    if (!it->is_array()) r.fail("/marker_bands", "must be an array, got " + type_of(*it));
    for (size_t i = 0; i < it->size(); ++i) {
      const std::string p = "/marker_bands/" + std::to_string(i);
      const Json& m = (*it)[i];
      r.keys(m, p, {"from_tip_mm", "length_mm"});
      MarkerBand b;
      b.from_tip_mm = r.non_negative(m, p, "from_tip_mm", -1.0);
      if (b.from_tip_mm < 0) r.fail(p + "/from_tip_mm", "is required");
      b.length_mm = r.positive(m, p, "length_mm");
      if (b.from_tip_mm + b.length_mm > spec.total_length_mm)
        r.fail(p + "/from_tip_mm", "the band ends beyond total_length_mm " + num(spec.total_length_mm));
      spec.marker_bands.push_back(b);
    }
    std::sort(spec.marker_bands.begin(), spec.marker_bands.end(),
              [](const MarkerBand& a, const MarkerBand& b) { return a.from_tip_mm < b.from_tip_mm; });
  }

  if (const auto it = doc.find("axial"); it != doc.end()) {
    if (!it->is_object()) r.fail("/axial", "must be an object, got " + type_of(*it));
    const std::string model = r.choice(r.required(*it, "/axial", "model"), "/axial/model", {"inextensible", "stiff"});
    if (model == "inextensible") {
      if (it->contains("ea_N")) r.fail("/axial/ea_N", "is only for \"model\": \"stiff\"; an inextensible rod has no EA");
      r.keys(*it, "/axial", {"model"});
    } else {
      r.keys(*it, "/axial", {"model", "ea_N"});
      spec.axial.kind = AxialModel::Kind::kStiff;
      spec.axial.ea_N = r.positive(*it, "/axial", "ea_N");
    }
  }
  if (const auto it = doc.find("source_notes"); it != doc.end()) spec.source_notes = r.string(*it, "/source_notes");
  return spec;
}

InstrumentSpec read_instrument(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), "cannot read the instrument file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_instrument(ss.str(), path.string());
}

std::vector<InstrumentSpec> read_instrument_catalogue(const fs::path& folder) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw InputError(folder.string(), "is not a folder of instrument .json files");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(folder))
    if (e.is_regular_file() && e.path().extension() == ".json") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  if (files.empty()) throw InputError(folder.string(), "holds no instrument .json file");
  std::vector<InstrumentSpec> out;
  std::map<std::string, std::string> seen;
  for (const auto& f : files) {
    out.push_back(read_instrument(f));
    const auto [it, fresh] = seen.emplace(out.back().id, f.filename().string());
    if (!fresh) throw InputError(f.string(), "/id: \"" + out.back().id + "\" is already the id of " + it->second);
  }
  return out;
}

double rest_curvature_per_mm(const InstrumentSpec& spec, double s) {
  const auto& pts = spec.rest_shape.profile;
  if (pts.empty() || !(s >= pts.front().s_mm) || s > pts.back().s_mm) return 0.0;
  // first point strictly beyond s; the segment is [hi-1, hi] with s[hi-1] <= s < s[hi]
  const auto hi = std::upper_bound(pts.begin(), pts.end(), s,
                                   [](double v, const CurvaturePoint& c) { return v < c.s_mm; });
  if (hi == pts.end()) return pts.back().kappa_per_mm;  // s == last s
  const CurvaturePoint& a = *(hi - 1);
  const CurvaturePoint& b = *hi;
  const double t = (s - a.s_mm) / (b.s_mm - a.s_mm);
  return a.kappa_per_mm + t * (b.kappa_per_mm - a.kappa_per_mm);
}

double rest_turning_angle_rad(const InstrumentSpec& spec, double s_end) {
  const auto& pts = spec.rest_shape.profile;
  double total = 0;
  // trapezoids of each linear piece, the last one cut at s_end
  for (size_t i = 1; i < pts.size(); ++i) {
    const double a = pts[i - 1].s_mm, b = pts[i].s_mm;
    if (b <= a || s_end <= a) continue;
    const double e = std::min(b, s_end);
    const double ke = pts[i - 1].kappa_per_mm + (e - a) / (b - a) * (pts[i].kappa_per_mm - pts[i - 1].kappa_per_mm);
    total += 0.5 * (pts[i - 1].kappa_per_mm + ke) * (e - a);
  }
  return total;
}

const InstrumentSection& section_at(const InstrumentSpec& spec, double s) {
  VASCULAB_DEMAND(!spec.sections.empty() && spec.section_start_mm.size() == spec.sections.size(),
                  "section_at on an InstrumentSpec that was not parsed");
  if (!(s > 0)) return spec.sections.front();  // s <= 0 and NaN: the tip section
  const auto& starts = spec.section_start_mm;
  // last section whose start is <= s
  const auto it = std::upper_bound(starts.begin(), starts.end(), s);
  const size_t i = it == starts.begin() ? 0 : static_cast<size_t>(it - starts.begin()) - 1;
  return spec.sections[i];
}

}  // namespace vasculab
