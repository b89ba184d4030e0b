// Inspecting, joining and seeding from centrelines (centreline_tools.h).
#include "vasculab/modeller/centreline_tools.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <numeric>
#include <set>

#include "vasculab/common/error.h"
#include "vasculab/modeller/centreline_graph.h"
#include "vasculab/modeller/centreline_io.h"

namespace vasculab {

namespace {

using json = nlohmann::ordered_json;

std::string fixed(double v, int decimals = 3) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

void check_branch(const Centreline& c, int branch) {
  if (branch < 0 || static_cast<size_t>(branch) >= c.branches.size())
    throw InputError("--branch", "branch " + std::to_string(branch) + " does not exist; the centreline has " +
                                     std::to_string(c.branches.size()) + " branches" +
                                     (c.branches.empty() ? std::string()
                                                         : " (0.." + std::to_string(c.branches.size() - 1) + ")"));
}

// arc length (mm) at each node of a polyline of node ids
std::vector<double> arc_lengths(const Centreline& c, const std::vector<int32_t>& ids) {
  std::vector<double> s(ids.size(), 0.0);
  for (size_t i = 1; i < ids.size(); ++i)
    s[i] = s[i - 1] + (c.nodes[ids[i]].position_mm - c.nodes[ids[i - 1]].position_mm).norm();
  return s;
}

// position and radius at arc length `t` along a polyline (clamped to its ends)
void point_at(const Centreline& c, const std::vector<int32_t>& ids, const std::vector<double>& s, double t, Vec3& p,
              double& r) {
  if (t <= 0.0 || ids.size() == 1) {
    p = c.nodes[ids.front()].position_mm;
    r = c.nodes[ids.front()].radius_mm;
    return;
  }
  if (t >= s.back()) {
    p = c.nodes[ids.back()].position_mm;
    r = c.nodes[ids.back()].radius_mm;
    return;
  }
  const size_t k = static_cast<size_t>(std::upper_bound(s.begin(), s.end(), t) - s.begin());  // s[k-1] <= t < s[k]
  const double seg = s[k] - s[k - 1];
  const double u = seg > 0 ? (t - s[k - 1]) / seg : 0.0;
  const auto& a = c.nodes[ids[k - 1]];
  const auto& b = c.nodes[ids[k]];
  p = a.position_mm + u * (b.position_mm - a.position_mm);
  r = a.radius_mm + u * (b.radius_mm - a.radius_mm);
}

// union-find over node indices (connected parts)
struct DisjointSets {
  std::vector<int32_t> rep;
  explicit DisjointSets(size_t n) : rep(n) { std::iota(rep.begin(), rep.end(), 0); }
  int32_t find(int32_t a) {
    while (rep[a] != a) a = rep[a] = rep[rep[a]];
    return a;
  }
  void unite(int32_t a, int32_t b) {
    a = find(a);
    b = find(b);
    if (a != b) rep[std::max(a, b)] = std::min(a, b);
  }
};

}  // namespace

// ---- summary ------------------------------------------------------------------------------------

CentrelineSummary summarize_centreline(const Centreline& c) {
  CentrelineSummary s;
  const CentrelineGraph g = graph_of(c);
  const std::vector<int> degree = node_degrees(g);
  s.nodes = c.nodes.size();
  s.branches = c.branches.size();
  DisjointSets parts(c.nodes.size());
  for (const auto& e : g.edges) {
    parts.unite(e[0], e[1]);
    s.total_length_mm += (c.nodes[e[0]].position_mm - c.nodes[e[1]].position_mm).norm();
  }
  size_t used = 0;
  for (size_t i = 0; i < c.nodes.size(); ++i) {
    if (degree[i] >= 3) ++s.bifurcations;
    if (degree[i] == 1) ++s.endpoints;
    if (degree[i] > 0) {
      ++used;
      if (parts.find(static_cast<int32_t>(i)) == static_cast<int32_t>(i)) ++s.parts;
    }
  }
  s.loops = g.edges.size() + s.parts - used;
  for (size_t b = 0; b < c.branches.size(); ++b) {
    const auto& br = c.branches[b];
    BranchSummary bs;
    bs.id = static_cast<int32_t>(b);
    bs.parent = br.parent;
    bs.name = br.name;
    bs.points = br.nodes.size();
    bs.length_mm = c.branch_length_mm(b);
    if (!br.nodes.empty()) {
      bs.radius_min_mm = std::numeric_limits<double>::infinity();
      bs.radius_max_mm = -std::numeric_limits<double>::infinity();
      double sum = 0.0;
      for (int32_t n : br.nodes) {
        const double r = c.nodes[n].radius_mm;
        bs.radius_min_mm = std::min(bs.radius_min_mm, r);
        bs.radius_max_mm = std::max(bs.radius_max_mm, r);
        sum += r;
      }
      bs.radius_mean_mm = sum / static_cast<double>(br.nodes.size());
    }
    s.per_branch.push_back(bs);
  }
  return s;
}

std::string format_summary_text(const CentrelineSummary& s) {
  std::string t;
  t += "branches: " + std::to_string(s.branches) + "\n";
  t += "bifurcations: " + std::to_string(s.bifurcations) + "\n";
  t += "endpoints: " + std::to_string(s.endpoints) + "\n";
  t += "loops: " + std::to_string(s.loops) + "\n";
  t += "parts: " + std::to_string(s.parts) + "\n";
  t += "nodes: " + std::to_string(s.nodes) + "\n";
  t += "total length: " + fixed(s.total_length_mm) + " mm\n";
  if (!s.per_branch.empty()) {
    char line[256];
    std::snprintf(line, sizeof line, "%6s %6s %7s %11s %10s %10s %10s  %s\n", "branch", "parent", "points",
                  "length_mm", "r_min_mm", "r_mean_mm", "r_max_mm", "name");
    t += line;
    for (const auto& b : s.per_branch) {
      std::snprintf(line, sizeof line, "%6d %6d %7zu %11.3f %10.3f %10.3f %10.3f  ", b.id, b.parent, b.points,
                    b.length_mm, b.radius_min_mm, b.radius_mean_mm, b.radius_max_mm);
      t += line + b.name + "\n";
    }
  }
  return t;
}

std::string format_summary_json(const CentrelineSummary& s) {
  json j;
  j["frame"] = "LPS";
  j["units"] = "mm";
  j["branches"] = s.branches;
  j["bifurcations"] = s.bifurcations;
  j["endpoints"] = s.endpoints;
  j["loops"] = s.loops;
  j["parts"] = s.parts;
  j["nodes"] = s.nodes;
  j["total_length_mm"] = s.total_length_mm;
  json per = json::array();
  for (const auto& b : s.per_branch)
    per.push_back({{"id", b.id},
                   {"parent", b.parent},
                   {"name", b.name},
                   {"points", b.points},
                   {"length_mm", b.length_mm},
                   {"radius_mm", {{"min", b.radius_min_mm}, {"mean", b.radius_mean_mm}, {"max", b.radius_max_mm}}}});
  j["per_branch"] = per;
  return j.dump(2) + "\n";
}

std::string format_branch_text(const Centreline& c, int branch) {
  check_branch(c, branch);
  const auto& br = c.branches[branch];
  const std::vector<double> s = arc_lengths(c, br.nodes);
  std::string t = "branch " + std::to_string(branch) + " (" + br.name + "), parent " + std::to_string(br.parent) +
                  ", " + std::to_string(br.nodes.size()) + " points, length " + fixed(s.back()) + " mm\n";
  char line[256];
  std::snprintf(line, sizeof line, "%6s %7s %12s %12s %12s %10s %10s\n", "point", "node", "x_mm", "y_mm", "z_mm",
                "radius_mm", "arc_mm");
  t += line;
  for (size_t i = 0; i < br.nodes.size(); ++i) {
    const auto& n = c.nodes[br.nodes[i]];
    std::snprintf(line, sizeof line, "%6zu %7d %12.4f %12.4f %12.4f %10.4f %10.4f\n", i, br.nodes[i],
                  n.position_mm.x(), n.position_mm.y(), n.position_mm.z(), n.radius_mm, s[i]);
    t += line;
  }
  return t;
}

std::string format_branch_json(const Centreline& c, int branch) {
  check_branch(c, branch);
  const auto& br = c.branches[branch];
  const std::vector<double> s = arc_lengths(c, br.nodes);
  json pts = json::array();
  for (size_t i = 0; i < br.nodes.size(); ++i) {
    const auto& n = c.nodes[br.nodes[i]];
    pts.push_back({{"node", br.nodes[i]},
                   {"position_mm", {n.position_mm.x(), n.position_mm.y(), n.position_mm.z()}},
                   {"radius_mm", n.radius_mm},
                   {"arc_length_mm", s[i]}});
  }
  json j;
  j["frame"] = "LPS";
  j["units"] = "mm";
  j["id"] = branch;
  j["name"] = br.name;
  j["parent"] = br.parent;
  j["length_mm"] = s.back();
  j["points"] = pts;
  return j.dump(2) + "\n";
}

// ---- join ---------------------------------------------------------------------------------------

Centreline join_centrelines(const std::vector<Centreline>& pieces, double tolerance_mm, const Vec3* root_mm) {
  if (pieces.size() < 2)
    throw InputError("inputs", "joining needs at least two centrelines; got " + std::to_string(pieces.size()));
  if (!std::isfinite(tolerance_mm) || tolerance_mm < 0)
    throw InputError("--tolerance", "the tolerance must be a finite distance >= 0 mm (0: the sum of the two radii)");

  // everything together; piece_of remembers where each node came from
  CentrelineGraph all;
  std::vector<int32_t> piece_of;
  for (size_t p = 0; p < pieces.size(); ++p) {
    // nodes on no edge are left out: they carry no branch, and a stray copy must not weld an end
    // of another piece into this one
    const CentrelineGraph g = graph_of(pieces[p]);
    const std::vector<int> deg = node_degrees(g);
    std::vector<int32_t> index(g.nodes.size(), -1);
    for (size_t i = 0; i < g.nodes.size(); ++i)
      if (deg[i] > 0) {
        index[i] = static_cast<int32_t>(all.nodes.size());
        all.nodes.push_back(g.nodes[i]);
        piece_of.push_back(static_cast<int32_t>(p));
      }
    for (const auto& e : g.edges) all.edges.push_back({index[e[0]], index[e[1]]});
  }
  const size_t n = all.nodes.size();

  // weld coincident nodes (within 1e-6 mm)
  std::vector<Vec3> positions(n);
  for (size_t i = 0; i < n; ++i) positions[i] = all.nodes[i].position_mm;
  const std::vector<int32_t> rep = weld_points(positions, 1e-6);
  CentrelineGraph g;
  std::vector<int32_t> node_of(n, -1), piece_of_node;
  for (size_t i = 0; i < n; ++i) {
    const int32_t r = rep[i];
    if (node_of[r] < 0) {
      node_of[r] = static_cast<int32_t>(g.nodes.size());
      g.nodes.push_back(all.nodes[r]);
      piece_of_node.push_back(piece_of[r]);
    }
    node_of[i] = node_of[r];
  }
  std::set<std::pair<int32_t, int32_t>> seen;
  auto add_edge = [&](int32_t a, int32_t b) {
    if (a == b) return;
    if (seen.emplace(std::min(a, b), std::max(a, b)).second) g.edges.push_back({a, b});
  };
  for (const auto& e : all.edges) add_edge(node_of[e[0]], node_of[e[1]]);

  // adjacency and connected parts, kept up to date as links are added
  std::vector<std::vector<std::pair<int32_t, double>>> adj(g.nodes.size());
  DisjointSets part(g.nodes.size());
  auto gap = [&](int32_t a, int32_t b) { return (g.nodes[a].position_mm - g.nodes[b].position_mm).norm(); };
  for (const auto& e : g.edges) {
    adj[e[0]].push_back({e[1], gap(e[0], e[1])});
    adj[e[1]].push_back({e[0], gap(e[0], e[1])});
    part.unite(e[0], e[1]);
  }
  std::vector<std::pair<int32_t, int32_t>> links;
  auto link = [&](int32_t a, int32_t b) {
    links.emplace_back(a, b);
    adj[a].push_back({b, gap(a, b)});
    adj[b].push_back({a, gap(a, b)});
    part.unite(a, b);
  };
  // true when the graph has no path from a to b of length <= limit (bounded Dijkstra)
  auto farther_than = [&](int32_t a, int32_t b, double limit) {
    std::vector<std::pair<double, int32_t>> heap{{0.0, a}};
    std::map<int32_t, double> dist{{a, 0.0}};
    auto cmp = [](const auto& x, const auto& y) { return x.first > y.first; };
    while (!heap.empty()) {
      std::pop_heap(heap.begin(), heap.end(), cmp);
      const auto [d, u] = heap.back();
      heap.pop_back();
      if (u == b) return false;
      if (d > dist[u]) continue;
      for (const auto& [v, w] : adj[u]) {
        const double dv = d + w;
        if (dv > limit) continue;
        auto it = dist.find(v);
        if (it == dist.end() || dv < it->second) {
          dist[v] = dv;
          heap.push_back({dv, v});
          std::push_heap(heap.begin(), heap.end(), cmp);
        }
      }
    }
    return true;
  };
  auto tolerance = [&](int32_t a, int32_t b) {
    return tolerance_mm > 0 ? tolerance_mm : g.nodes[a].radius_mm + g.nodes[b].radius_mm;
  };
  struct Candidate {
    int32_t a, b;
    double d;
  };
  auto by_gap = [](const Candidate& x, const Candidate& y) {
    return x.d < y.d || (x.d == y.d && (x.a < y.a || (x.a == y.a && x.b < y.b)));
  };

  // ends, each linked to its mutual nearest end of another piece when close enough, nearest pairs
  // first; a link that closes a loop is kept only when the loop is long (a vessel ring cut in
  // two), not when the two ends are already joined nearby (hairs at the cut)
  const std::vector<int> degree = node_degrees(g);
  std::vector<int32_t> ends;
  for (size_t i = 0; i < g.nodes.size(); ++i)
    if (degree[i] == 1) ends.push_back(static_cast<int32_t>(i));
  std::vector<int32_t> nearest(ends.size(), -1);
  std::vector<double> nearest_d(ends.size(), std::numeric_limits<double>::infinity());
  for (size_t a = 0; a < ends.size(); ++a)
    for (size_t b = 0; b < ends.size(); ++b) {
      if (piece_of_node[ends[a]] == piece_of_node[ends[b]]) continue;
      const double d = gap(ends[a], ends[b]);
      if (d < nearest_d[a]) {
        nearest_d[a] = d;
        nearest[a] = static_cast<int32_t>(b);
      }
    }
  std::vector<Candidate> pairs;
  for (size_t a = 0; a < ends.size(); ++a) {
    const int32_t b = nearest[a];
    if (b < 0 || static_cast<size_t>(b) <= a || nearest[b] != static_cast<int32_t>(a)) continue;
    if (nearest_d[a] <= tolerance(ends[a], ends[b])) pairs.push_back({ends[a], ends[b], nearest_d[a]});
  }
  std::sort(pairs.begin(), pairs.end(), by_gap);
  std::vector<char> linked(g.nodes.size(), 0);
  constexpr double loop_factor = 3.0;  // as CentrelineGraphOptions::loop_factor
  for (const Candidate& c : pairs) {
    if (part.find(c.a) == part.find(c.b) &&
        !farther_than(c.a, c.b, loop_factor * (c.d + g.nodes[c.a].radius_mm + g.nodes[c.b].radius_mm)))
      continue;
    link(c.a, c.b);
    linked[c.a] = linked[c.b] = 1;
  }
  // an end left over (a cut through a junction leaves one end facing the middle of a chain) is
  // linked to the nearest node of another piece within the tolerance, nearest first, when that
  // joins two parts
  std::vector<Candidate> rest;
  for (int32_t e : ends) {
    if (linked[e]) continue;
    int32_t best = -1;
    double best_d = std::numeric_limits<double>::infinity();
    for (size_t v = 0; v < g.nodes.size(); ++v) {
      if (piece_of_node[v] == piece_of_node[e] || degree[v] == 0) continue;
      const double d = gap(e, static_cast<int32_t>(v));
      if (d < best_d) {
        best_d = d;
        best = static_cast<int32_t>(v);
      }
    }
    if (best >= 0 && best_d <= tolerance(e, best)) rest.push_back({e, best, best_d});
  }
  std::sort(rest.begin(), rest.end(), by_gap);
  for (const Candidate& c : rest)
    if (part.find(c.a) != part.find(c.b)) link(c.a, c.b);

  // the links, with nodes inserted (position and radius linear) so that none is longer than the
  // pieces' median edge
  std::vector<double> lengths;
  for (const auto& e : g.edges) lengths.push_back(gap(e[0], e[1]));
  double step = std::numeric_limits<double>::infinity();
  if (!lengths.empty()) {
    std::nth_element(lengths.begin(), lengths.begin() + lengths.size() / 2, lengths.end());
    if (lengths[lengths.size() / 2] > 0) step = lengths[lengths.size() / 2];
  }
  for (const auto& [a, b] : links) {
    const double d = gap(a, b);
    const int segments = std::isfinite(step) ? std::max(1, static_cast<int>(std::ceil(d / step - 1e-9))) : 1;
    int32_t prev = a;
    const Centreline::Node na = g.nodes[a], nb = g.nodes[b];  // copies: g.nodes grows below
    for (int k = 1; k < segments; ++k) {
      const double t = static_cast<double>(k) / segments;
      g.nodes.push_back({na.position_mm + t * (nb.position_mm - na.position_mm),
                         na.radius_mm + t * (nb.radius_mm - na.radius_mm)});
      const int32_t cur = static_cast<int32_t>(g.nodes.size() - 1);
      add_edge(prev, cur);
      prev = cur;
    }
    add_edge(prev, b);
  }

  // branches through the links
  int32_t root = -1;
  if (root_mm) {
    Centreline tmp;
    tmp.nodes = g.nodes;
    root = nearest_node(tmp, *root_mm);
  }
  return centreline_from_graph(g, root);
}

// ---- seeds and resampling ---------------------------------------------------------------------------

void resample_branch(const Centreline& c, const std::vector<int32_t>& nodes, double spacing_mm,
                     std::vector<Vec3>& points_mm, std::vector<double>& radii_mm) {
  if (!(spacing_mm > 0) || !std::isfinite(spacing_mm))
    throw InputError("--spacing", "the spacing must be a finite distance > 0 mm");
  points_mm.clear();
  radii_mm.clear();
  if (nodes.empty()) return;
  for (int32_t id : nodes) VASCULAB_DEMAND(id >= 0 && static_cast<size_t>(id) < c.nodes.size(), "node index out of range");
  const std::vector<double> s = arc_lengths(c, nodes);
  const double length = s.back();
  // samples at 0, spacing, 2 spacing, ... before the end, then the last node
  const double eps = 1e-9 * std::max(1.0, length);
  for (size_t k = 0;; ++k) {
    const double t = static_cast<double>(k) * spacing_mm;
    if (k > 0 && t >= length - eps) break;
    Vec3 p;
    double r;
    point_at(c, nodes, s, t, p, r);
    points_mm.push_back(p);
    radii_mm.push_back(r);
    if (length <= eps) return;  // a single point
  }
  points_mm.push_back(c.nodes[nodes.back()].position_mm);
  radii_mm.push_back(c.nodes[nodes.back()].radius_mm);
}

namespace {

struct Sample {
  Vec3 p;
  double r;
  Vec3 tangent;  // unit, along the branch (zero for a branch of one point)
};

// the places centreline_seed_points uses, with the local radius and direction
std::vector<Sample> seed_samples(const Centreline& c, double spacing_mm, int branch, double inset_mm) {
  if (!(spacing_mm > 0) || !std::isfinite(spacing_mm))
    throw InputError("--spacing", "the seed spacing must be a finite distance > 0 mm");
  if (!std::isfinite(inset_mm)) throw InputError("--inset", "the inset must be a finite distance, mm");
  if (branch != -1) check_branch(c, branch);
  std::vector<Sample> out;
  for (size_t b = 0; b < c.branches.size(); ++b) {
    if (branch >= 0 && static_cast<size_t>(branch) != b) continue;
    const auto& ids = c.branches[b].nodes;
    if (ids.empty()) continue;
    const std::vector<double> s = arc_lengths(c, ids);
    const double length = s.back();
    auto sample = [&](double t) {
      Sample x;
      point_at(c, ids, s, t, x.p, x.r);
      // direction of the segment holding t
      size_t k = static_cast<size_t>(std::upper_bound(s.begin(), s.end(), t) - s.begin());
      k = std::clamp<size_t>(k, 1, std::max<size_t>(ids.size() - 1, 1));
      x.tangent = Vec3::Zero();
      if (ids.size() > 1) {
        const Vec3 d = c.nodes[ids[k]].position_mm - c.nodes[ids[k - 1]].position_mm;
        if (d.norm() > 0) x.tangent = d.normalized();
      }
      out.push_back(x);
    };
    // skip the inset at each end: a fixed distance, or (negative) each end's radius
    const double lo = inset_mm >= 0 ? inset_mm : c.nodes[ids.front()].radius_mm;
    const double hi = length - (inset_mm >= 0 ? inset_mm : c.nodes[ids.back()].radius_mm);
    if (hi < lo) {
      sample(0.5 * length);  // too short for the inset: its middle
      continue;
    }
    const double eps = 1e-9 * std::max(1.0, length);
    for (size_t k = 0;; ++k) {
      const double t = lo + static_cast<double>(k) * spacing_mm;
      if (t > hi + eps) break;
      sample(std::min(t, hi));
    }
  }
  return out;
}

}  // namespace

std::vector<Vec3> centreline_seed_points(const Centreline& c, double spacing_mm, int branch, double inset_mm) {
  std::vector<Vec3> out;
  for (const Sample& x : seed_samples(c, spacing_mm, branch, inset_mm)) out.push_back(x.p);
  return out;
}

std::vector<Vec3> centreline_exterior_points(const Centreline& c, double spacing_mm, int branch, double inset_mm,
                                             double margin_mm) {
  if (std::isnan(margin_mm) || std::isinf(margin_mm))
    throw InputError("--exterior-margin", "the margin must be a finite distance, mm");
  std::vector<Vec3> out;
  for (const Sample& x : seed_samples(c, spacing_mm, branch, inset_mm)) {
    // two directions across the vessel: perpendicular to the tangent (any pair for a point)
    Vec3 t = x.tangent.norm() > 0 ? x.tangent : Vec3::UnitZ();
    Eigen::Index axis;
    t.cwiseAbs().minCoeff(&axis);
    const Vec3 u = t.cross(Vec3::Unit(axis)).normalized();
    const Vec3 v = t.cross(u).normalized();
    const double margin = margin_mm >= 0 ? margin_mm : x.r;
    for (const Vec3& dir : {u, Vec3(-u), v, Vec3(-v)}) {
      const Vec3 p = x.p + (x.r + margin) * dir;
      bool clear = true;
      for (const auto& n : c.nodes)
        if ((n.position_mm - p).norm() <= n.radius_mm + 0.5 * margin) {
          clear = false;
          break;
        }
      if (clear) out.push_back(p);
    }
  }
  return out;
}

}  // namespace vasculab
