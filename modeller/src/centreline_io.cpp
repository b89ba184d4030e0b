// Centreline files beyond VTP: JSON and the thesis's SKELETON text format (grammar in
// modeller/FORMATS.md), and the by-extension dispatch.
#include "vasculab/modeller/centreline_io.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <unordered_map>

#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "text_records.h"

namespace fs = std::filesystem;

namespace vasculab {

namespace {

using json = nlohmann::ordered_json;

std::string slurp(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(path.string(), "no such file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), "cannot open the file for reading");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// ---- SKELETON lexer: the same rules as the other thesis formats (FORMATS.md) -------------------

using text::fmt;
using text::number;
using text::Reader;
using text::Record;
using text::tokenize;

// point numbers and counts fit the int32 node indices
int64_t whole32(const Reader& r, const Record& rec, const std::string& tok, const char* what, int64_t min) {
  return text::whole(r, rec, tok, what, min, INT32_MAX);
}

// "KEYWORD [count]" or "KEYWORD" then the count alone on the next record
int64_t header(Reader& r, const std::string& keyword, const char* what) {
  const Record& h = r.take("the header '" + keyword + "'");
  if (h.tokens[0] != keyword) {
    if (keyword == "POINTS" && h.tokens[0] != "SKELETON" && h.tokens[0] != "BRANCHES")
      r.fail(h.line, "more records than the header's count of branches, or a missing 'POINTS' header; found '" +
                         h.tokens[0] + "'");
    r.fail(h.line, "expected the header '" + keyword + "', found '" + h.tokens[0] + "'");
  }
  if (h.tokens.size() > 2) r.fail(h.line, "the header holds '" + keyword + "' and at most a count");
  if (h.tokens.size() == 2) return whole32(r, h, h.tokens[1], what, 0);
  const Record& c = r.take(std::string("the ") + what);
  if (c.tokens.size() != 1) r.fail(c.line, std::string("expected the ") + what + " alone on this line");
  return whole32(r, c, c.tokens[0], what, 0);
}

// parents recovered from the branch order: the earlier branch holding a branch's first node
void recover_parents(Centreline& c) {
  for (size_t b = 0; b < c.branches.size(); ++b) {
    c.branches[b].parent = -1;
    const int32_t first = c.branches[b].nodes.front();
    for (size_t e = 0; e < b && c.branches[b].parent < 0; ++e)
      if (std::find(c.branches[e].nodes.begin(), c.branches[e].nodes.end(), first) != c.branches[e].nodes.end())
        c.branches[b].parent = static_cast<int32_t>(e);
  }
}

double branch_radius_stat(const Centreline& c, size_t b, int which) {
  const auto& ids = c.branches[b].nodes;
  double lo = INFINITY, hi = -INFINITY, sum = 0.0;
  for (int32_t n : ids) {
    lo = std::min(lo, c.nodes[n].radius_mm);
    hi = std::max(hi, c.nodes[n].radius_mm);
    sum += c.nodes[n].radius_mm;
  }
  if (ids.empty()) return 0.0;
  return which == 0 ? lo : which == 1 ? sum / static_cast<double>(ids.size()) : hi;
}

// JSON field access with errors naming the field
[[noreturn]] void bad(const std::string& source, const std::string& field, const std::string& detail) {
  throw InputError(source, "field '" + field + "' " + detail);
}

const json& field(const json& obj, const char* key, const std::string& where, const std::string& source) {
  auto it = obj.find(key);
  if (it == obj.end()) bad(source, where + key, "is missing");
  return *it;
}

double json_number(const json& v, const std::string& name, const std::string& source) {
  if (!v.is_number()) bad(source, name, "must be a number");
  const double d = v.get<double>();
  if (!std::isfinite(d)) bad(source, name, "must be finite");
  return d;
}

int64_t json_int(const json& v, const std::string& name, const std::string& source) {
  if (!v.is_number_integer()) bad(source, name, "must be a whole number");
  return v.get<int64_t>();
}

}  // namespace

CentrelineFormat parse_centreline_format(const std::string& name, const std::string& option) {
  if (name == "vtp") return CentrelineFormat::Vtp;
  if (name == "json") return CentrelineFormat::Json;
  if (name == "skeleton") return CentrelineFormat::Skeleton;
  throw InputError(option, "unknown centreline format '" + name + "'; accepted: vtp, json, skeleton");
}

CentrelineFormat centreline_format_of(const fs::path& path) {
  const std::string ext = lower_extension(path);
  if (ext == ".vtp" || ext == ".vtk") return CentrelineFormat::Vtp;
  if (ext == ".json") return CentrelineFormat::Json;
  if (ext == ".skel" || ext == ".skeleton" || ext == ".txt") return CentrelineFormat::Skeleton;
  throw InputError(path.string(), "cannot tell the centreline format from the extension '" + ext +
                                      "'; accepted: .vtp, .vtk, .json, .skel, .skeleton, .txt");
}

// ---- JSON ---------------------------------------------------------------------------------------

std::string format_centreline_json(const Centreline& c) {
  json nodes = json::array();
  for (size_t i = 0; i < c.nodes.size(); ++i) {
    const Vec3& p = c.nodes[i].position_mm;
    nodes.push_back({{"id", i}, {"position_mm", {p.x(), p.y(), p.z()}}, {"radius_mm", c.nodes[i].radius_mm}});
  }
  json edges = json::array();
  for (const auto& e : c.edges) edges.push_back({e[0], e[1]});
  json branches = json::array();
  for (size_t b = 0; b < c.branches.size(); ++b) {
    const auto& br = c.branches[b];
    branches.push_back({{"id", b},
                        {"name", br.name},
                        {"parent", br.parent},
                        {"nodes", br.nodes},
                        {"length_mm", c.branch_length_mm(b)},
                        {"radius_mm",
                         {{"min", branch_radius_stat(c, b, 0)},
                          {"mean", branch_radius_stat(c, b, 1)},
                          {"max", branch_radius_stat(c, b, 2)}}}});
  }
  json doc = {{"frame", "LPS"}, {"units", "mm"}, {"nodes", nodes}, {"edges", edges}, {"branches", branches}};
  return doc.dump(1) + "\n";
}

Centreline parse_centreline_json(const std::string& text, const std::string& source) {
  json doc;
  try {
    doc = json::parse(text);
  } catch (const json::parse_error& e) {
    throw InputError(source, std::string("is not valid JSON: ") + e.what());
  }
  if (!doc.is_object()) throw InputError(source, "the JSON document must be an object with nodes, edges, branches");
  if (doc.contains("frame") && doc["frame"] != "LPS")
    bad(source, "frame", "is " + doc["frame"].dump() + "; only \"LPS\" is accepted");
  if (doc.contains("units") && doc["units"] != "mm")
    bad(source, "units", "is " + doc["units"].dump() + "; only \"mm\" is accepted");
  Centreline c;
  const json& nodes = field(doc, "nodes", "", source);
  if (!nodes.is_array()) bad(source, "nodes", "must be an array");
  for (size_t i = 0; i < nodes.size(); ++i) {
    const std::string w = "nodes[" + std::to_string(i) + "].";
    const json& n = nodes[i];
    if (!n.is_object()) bad(source, "nodes[" + std::to_string(i) + "]", "must be an object");
    if (n.contains("id") && json_int(n["id"], w + "id", source) != static_cast<int64_t>(i))
      bad(source, w + "id", "is " + n["id"].dump() + "; nodes must be listed in id order from 0 (expected " +
                                std::to_string(i) + ")");
    const json& p = field(n, "position_mm", w, source);
    if (!p.is_array() || p.size() != 3) bad(source, w + "position_mm", "must be an array of 3 numbers [x, y, z]");
    const Vec3 pos(json_number(p[0], w + "position_mm", source), json_number(p[1], w + "position_mm", source),
                   json_number(p[2], w + "position_mm", source));
    const double r = json_number(field(n, "radius_mm", w, source), w + "radius_mm", source);
    if (r < 0) bad(source, w + "radius_mm", "must be >= 0");
    c.add_node(pos, r);
  }
  const int64_t nn = static_cast<int64_t>(c.nodes.size());
  auto node_index = [&](const json& v, const std::string& name) {
    const int64_t k = json_int(v, name, source);
    if (k < 0 || k >= nn)
      bad(source, name, "is " + std::to_string(k) + "; node ids run from 0 to " + std::to_string(nn - 1));
    return static_cast<int32_t>(k);
  };
  const json& branches = field(doc, "branches", "", source);
  if (!branches.is_array()) bad(source, "branches", "must be an array");
  for (size_t b = 0; b < branches.size(); ++b) {
    const std::string w = "branches[" + std::to_string(b) + "].";
    const json& br = branches[b];
    if (!br.is_object()) bad(source, "branches[" + std::to_string(b) + "]", "must be an object");
    Centreline::Branch out;
    out.name = "branch_" + std::to_string(b);
    if (br.contains("name")) {
      if (!br["name"].is_string()) bad(source, w + "name", "must be a string");
      out.name = br["name"].get<std::string>();
    }
    if (br.contains("parent")) {
      const int64_t p = json_int(br["parent"], w + "parent", source);
      if (p < -1 || p >= static_cast<int64_t>(branches.size()) || p == static_cast<int64_t>(b))
        bad(source, w + "parent", "is " + std::to_string(p) + "; accepted: -1 (a root) or another branch id 0.." +
                                      std::to_string(branches.size() - 1));
      out.parent = static_cast<int32_t>(p);
    }
    const json& ids = field(br, "nodes", w, source);
    if (!ids.is_array() || ids.size() < 2) bad(source, w + "nodes", "must be an array of at least 2 node ids");
    for (size_t k = 0; k < ids.size(); ++k) out.nodes.push_back(node_index(ids[k], w + "nodes[" + std::to_string(k) + "]"));
    c.branches.push_back(std::move(out));
  }
  if (doc.contains("edges")) {
    const json& edges = doc["edges"];
    if (!edges.is_array()) bad(source, "edges", "must be an array of [a, b] pairs");
    for (size_t e = 0; e < edges.size(); ++e) {
      const std::string w = "edges[" + std::to_string(e) + "]";
      if (!edges[e].is_array() || edges[e].size() != 2) bad(source, w, "must be a pair [a, b] of node ids");
      c.edges.push_back({node_index(edges[e][0], w), node_index(edges[e][1], w)});
    }
  } else {
    // no edges listed: those of the branches
    for (const auto& br : c.branches)
      for (size_t i = 1; i < br.nodes.size(); ++i) c.edges.push_back({br.nodes[i - 1], br.nodes[i]});
  }
  return c;
}

// ---- SKELETON -------------------------------------------------------------------------------------

std::string format_skeleton(const Centreline& c) {
  // number the nodes in order of first appearance along the branches (0 = the first branch's
  // first node, the root when the branches come from centreline_from_graph)
  std::vector<int32_t> number(c.nodes.size(), -1);
  std::vector<int32_t> order;
  for (const auto& b : c.branches)
    for (int32_t n : b.nodes)
      if (number[n] < 0) {
        number[n] = static_cast<int32_t>(order.size());
        order.push_back(n);
      }
  std::string s = "SKELETON\nBRANCHES\n" + std::to_string(c.branches.size()) + "\n";
  for (const auto& b : c.branches) {
    s += std::to_string(b.nodes.size());
    for (int32_t n : b.nodes) s += " " + std::to_string(number[n]);
    s += "\n";
  }
  s += "POINTS\n" + std::to_string(order.size()) + "\n";
  for (int32_t n : order) {
    const auto& node = c.nodes[n];
    s += fmt(node.position_mm.x()) + " " + fmt(node.position_mm.y()) + " " + fmt(node.position_mm.z()) + " " +
         fmt(node.radius_mm) + "\n";
  }
  return s;
}

Centreline parse_skeleton(const std::string& text, const std::string& source) {
  Reader r = tokenize(text, source);
  if (r.done()) r.fail(r.last_line, "the file is empty; expected the header 'SKELETON'");
  {
    const Record& h = r.take("the header 'SKELETON'");
    if (h.tokens[0] != "SKELETON") r.fail(h.line, "expected the header 'SKELETON', found '" + h.tokens[0] + "'");
    if (h.tokens.size() != 1) r.fail(h.line, "the 'SKELETON' header stands alone on its line");
  }
  const int64_t nb = header(r, "BRANCHES", "branch count");
  struct RawBranch {
    int line;
    std::vector<int64_t> ids;
  };
  std::vector<RawBranch> raw;
  for (int64_t b = 0; b < nb; ++b) {
    const Record& rec = r.take("branch record " + std::to_string(b + 1) + " of " + std::to_string(nb));
    if (rec.tokens[0] == "POINTS")
      r.fail(rec.line, "'POINTS' after " + std::to_string(b) + " branch records; the header's count is " +
                           std::to_string(nb));
    const int64_t n = whole32(r, rec, rec.tokens[0], "point count of the branch", 2);
    if (rec.tokens.size() - 1 != static_cast<size_t>(n))
      r.fail(rec.line, std::to_string(rec.tokens.size() - 1) + " point numbers after the count " + std::to_string(n) +
                           "; a branch record holds exactly its count of point numbers");
    RawBranch rb{rec.line, {}};
    for (int64_t k = 0; k < n; ++k) rb.ids.push_back(whole32(r, rec, rec.tokens[1 + k], "point number", 0));
    raw.push_back(std::move(rb));
  }
  const int64_t np = header(r, "POINTS", "point count");
  Centreline c;
  for (int64_t p = 0; p < np; ++p) {
    const Record& rec = r.take("point record " + std::to_string(p + 1) + " of " + std::to_string(np));
    if (rec.tokens.size() != 4)
      r.fail(rec.line, std::to_string(rec.tokens.size()) + " fields; a point record is x y z radius (mm)");
    const Vec3 pos(number(r, rec, rec.tokens[0], "x, mm"), number(r, rec, rec.tokens[1], "y, mm"),
                   number(r, rec, rec.tokens[2], "z, mm"));
    const double rad = number(r, rec, rec.tokens[3], "radius, mm");
    if (rad < 0) r.fail(rec.line, "the radius is " + rec.tokens[3] + "; it must be >= 0 mm");
    c.add_node(pos, rad);
  }
  if (!r.done())
    r.fail(r.records[r.next].line, "more records than the header's count of " + std::to_string(np) + " points");
  for (size_t b = 0; b < raw.size(); ++b) {
    std::vector<int32_t> ids;
    for (int64_t k : raw[b].ids) {
      if (k >= np)
        r.fail(raw[b].line, "point number " + std::to_string(k) + " is out of range; the file has " +
                                std::to_string(np) + " points" +
                                (np > 0 ? " (0.." + std::to_string(np - 1) + ")" : std::string()));
      ids.push_back(static_cast<int32_t>(k));
    }
    c.add_branch("branch_" + std::to_string(b), std::move(ids));
  }
  // two records through the same pair of points give that edge once
  {
    std::set<std::pair<int32_t, int32_t>> seen;
    std::vector<std::array<int32_t, 2>> unique;
    for (const auto& e : c.edges)
      if (seen.emplace(std::min(e[0], e[1]), std::max(e[0], e[1])).second) unique.push_back(e);
    c.edges = std::move(unique);
  }
  recover_parents(c);
  return c;
}

// ---- welding --------------------------------------------------------------------------------------

std::vector<int32_t> weld_points(const std::vector<Vec3>& p, double tol) {
  VASCULAB_DEMAND(tol > 0, "weld tolerance must be positive");
  const size_t n = p.size();
  std::vector<int32_t> rep(n);
  for (size_t i = 0; i < n; ++i) rep[i] = static_cast<int32_t>(i);
  auto find = [&](int32_t a) {
    while (rep[a] != a) a = rep[a] = rep[rep[a]];
    return a;
  };
  // cells of size tol: points within tol lie in the same or neighbouring cells
  struct Key {
    int64_t i, j, k;
    bool operator==(const Key& o) const { return i == o.i && j == o.j && k == o.k; }
  };
  struct Hash {
    size_t operator()(const Key& k) const {
      return static_cast<size_t>(k.i * 73856093LL ^ k.j * 19349663LL ^ k.k * 83492791LL);
    }
  };
  std::unordered_map<Key, std::vector<int32_t>, Hash> grid;
  grid.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    const Key c{static_cast<int64_t>(std::floor(p[i].x() / tol)), static_cast<int64_t>(std::floor(p[i].y() / tol)),
                static_cast<int64_t>(std::floor(p[i].z() / tol))};
    for (int64_t di = -1; di <= 1; ++di)
      for (int64_t dj = -1; dj <= 1; ++dj)
        for (int64_t dk = -1; dk <= 1; ++dk) {
          auto it = grid.find({c.i + di, c.j + dj, c.k + dk});
          if (it == grid.end()) continue;
          for (int32_t j : it->second)
            if ((p[j] - p[i]).norm() <= tol) {
              const int32_t a = find(j), b = find(static_cast<int32_t>(i));
              if (a != b) rep[std::max(a, b)] = std::min(a, b);
            }
        }
    grid[c].push_back(static_cast<int32_t>(i));
  }
  for (size_t i = 0; i < n; ++i) rep[i] = find(static_cast<int32_t>(i));
  return rep;
}

// ---- files ----------------------------------------------------------------------------------------

void write_centreline_as(const Centreline& c, const fs::path& path, CentrelineFormat format) {
  switch (format) {
    case CentrelineFormat::Vtp: write_centreline(c, path); return;
    case CentrelineFormat::Json: write_text_file(path, format_centreline_json(c)); return;
    case CentrelineFormat::Skeleton: write_text_file(path, format_skeleton(c)); return;
  }
}

Centreline read_centreline_file(const fs::path& path, const MeshReadOptions& options) {
  const CentrelineFormat f = centreline_format_of(path);
  if (f == CentrelineFormat::Vtp) return read_centreline(path, options);
  Centreline c = f == CentrelineFormat::Json ? parse_centreline_json(slurp(path), path.string())
                                             : parse_skeleton(slurp(path), path.string());
  // text files are LPS mm; RAS and units apply to them too when asked
  if (options.from_ras || options.scale_to_mm != 1.0) {
    for (auto& n : c.nodes) {
      if (options.from_ras) n.position_mm = Vec3(-n.position_mm.x(), -n.position_mm.y(), n.position_mm.z());
      n.position_mm *= options.scale_to_mm;
      n.radius_mm *= options.scale_to_mm;
    }
  }
  return c;
}

}  // namespace vasculab
