// Contrast transport along a centreline graph (contrast.h): the model (orientation, flows, cells,
// segments) and the allocation-free finite-volume step. The law is in CONTRAST.md.
#include "vasculab/simulator/contrast.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <queue>
#include <string>
#include <tuple>
#include <utility>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"
#include "vasculab/modeller/centreline_graph.h"

namespace vasculab {

namespace {

constexpr double kMm3PerMl = 1000.0;
constexpr double kPi = 3.14159265358979323846;

void check_options(const ContrastOptions& o) {
  auto bad = [](const char* name, double v, const char* accepted) {
    throw InputError(name, format_number(v) + " is out of range; accepted: " + accepted);
  };
  if (!std::isfinite(o.total_flow_ml_per_s) || o.total_flow_ml_per_s <= 0.0)
    bad("--total-flow", o.total_flow_ml_per_s, "a finite flow > 0 ml/s");
  if (!std::isfinite(o.murray_exponent) || o.murray_exponent < 0.0 || o.murray_exponent > 10.0)
    bad("--murray-exponent", o.murray_exponent, "0..10 (3 is Murray's law)");
  if (!std::isfinite(o.cell_mm) || o.cell_mm <= 0.0) bad("--cell-mm", o.cell_mm, "a finite length > 0 mm");
  if (!std::isfinite(o.dispersion_mm2_per_s) || o.dispersion_mm2_per_s < 0.0)
    bad("--dispersion", o.dispersion_mm2_per_s, "a finite value >= 0 mm^2/s");
  if (!std::isfinite(o.segment_mm) || o.segment_mm < 0.0)
    bad("--segment-mm", o.segment_mm, "a finite length >= 0 mm (0: one segment per branch)");
  if (!std::isfinite(o.max_courant) || o.max_courant <= 0.0 || o.max_courant > 1.0)
    bad("--max-courant", o.max_courant, "0 < value <= 1");
  if (o.max_substeps < 1) bad("--max-substeps", o.max_substeps, "an integer >= 1");
  if (o.root_mm && !o.root_mm->allFinite())
    throw InputError("--root", "the root point must be finite (LPS mm)");
  for (const auto& [name, w] : o.flow_weights)
    if (!std::isfinite(w) || w <= 0.0)
      throw InputError("--flow-weight", name + "=" + format_number(w) + " is out of range; accepted: a finite weight > 0");
}

// a branch's polyline with arc lengths and the radii used for its cells
struct BranchLine {
  std::vector<Vec3> p;
  std::vector<double> r, s;

  Vec3 point_at(double at) const {
    if (at <= 0.0) return p.front();
    if (at >= s.back()) return p.back();
    const size_t k = static_cast<size_t>(std::upper_bound(s.begin(), s.end(), at) - s.begin());
    const double t = (at - s[k - 1]) / (s[k] - s[k - 1]);
    return p[k - 1] + t * (p[k] - p[k - 1]);
  }
  double radius_at(double at) const {
    if (at <= 0.0) return r.front();
    if (at >= s.back()) return r.back();
    const size_t k = static_cast<size_t>(std::upper_bound(s.begin(), s.end(), at) - s.begin());
    const double t = (at - s[k - 1]) / (s[k] - s[k - 1]);
    return r[k - 1] + t * (r[k] - r[k - 1]);
  }
};

double point_segment_distance(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 ab = b - a;
  const double l2 = ab.squaredNorm();
  const double t = l2 > 0.0 ? std::clamp((p - a).dot(ab) / l2, 0.0, 1.0) : 0.0;
  return (p - (a + t * ab)).norm();
}

}  // namespace

ContrastModel make_contrast_model(const Centreline& centreline, const ContrastOptions& options) {
  check_options(options);
  const int32_t n_nodes = static_cast<int32_t>(centreline.nodes.size());
  for (int32_t i = 0; i < n_nodes; ++i) {
    const auto& nd = centreline.nodes[static_cast<size_t>(i)];
    if (!nd.position_mm.allFinite() || !std::isfinite(nd.radius_mm) || nd.radius_mm <= 0.0)
      throw InputError("centreline", "node " + std::to_string(i) + " has radius " + format_number(nd.radius_mm) +
                                         " mm or a non-finite position; accepted: finite positions, radii > 0 mm");
  }
  const CentrelineGraph graph = graph_of(centreline);
  if (graph.edges.empty()) throw InputError("centreline", "it has no edges; the transport needs at least one branch");
  const std::vector<int> degree = node_degrees(graph);

  // root: the end node nearest the given point, else the largest end
  int32_t root = -1;
  {
    double best = std::numeric_limits<double>::infinity();
    for (int32_t i = 0; i < n_nodes; ++i) {
      if (degree[static_cast<size_t>(i)] != 1) continue;
      const auto& nd = centreline.nodes[static_cast<size_t>(i)];
      const double key = options.root_mm ? (nd.position_mm - *options.root_mm).squaredNorm() : -nd.radius_mm;
      if (key < best) best = key, root = i;
    }
    if (root < 0) {  // no end at all (a bare loop): the nearest or largest node
      for (int32_t i = 0; i < n_nodes; ++i) {
        if (degree[static_cast<size_t>(i)] == 0) continue;
        const auto& nd = centreline.nodes[static_cast<size_t>(i)];
        const double key = options.root_mm ? (nd.position_mm - *options.root_mm).squaredNorm() : -nd.radius_mm;
        if (key < best) best = key, root = i;
      }
    }
  }
  const Centreline chains = centreline_from_graph(graph, root);
  if (!options.flow_weights.empty()) {
    std::vector<std::string> names;
    for (const auto& b : centreline.branches) names.push_back(b.name);
    for (const auto& [name, w] : options.flow_weights)
      if (std::find(names.begin(), names.end(), name) == names.end()) {
        const std::string near = closest_name(name, names);
        throw InputError("--flow-weight", "no branch is named '" + name + "'" +
                                              (near.empty() ? std::string() : "; did you mean '" + near + "'?") +
                                              " accepted: the centreline's branch names");
      }
  }

  // names: the source branch holding each edge
  std::vector<std::pair<std::pair<int32_t, int32_t>, int32_t>> edge_name;
  for (size_t b = 0; b < centreline.branches.size(); ++b) {
    const auto& nodes = centreline.branches[b].nodes;
    for (size_t i = 1; i < nodes.size(); ++i)
      edge_name.push_back({{std::min(nodes[i - 1], nodes[i]), std::max(nodes[i - 1], nodes[i])}, static_cast<int32_t>(b)});
  }
  std::sort(edge_name.begin(), edge_name.end());
  auto name_of = [&](int32_t a, int32_t b, size_t chain) -> std::string {
    const std::pair<int32_t, int32_t> key{std::min(a, b), std::max(a, b)};
    auto it = std::lower_bound(edge_name.begin(), edge_name.end(), std::make_pair(key, int32_t{-1}));
    if (it != edge_name.end() && it->first == key) return centreline.branches[static_cast<size_t>(it->second)].name;
    return "branch_" + std::to_string(chain);
  };

  // junctions: every chain end
  ContrastModel m;
  m.options = options;
  m.root_node = root;
  std::vector<int32_t> junction_of(static_cast<size_t>(n_nodes), -1);
  auto junction = [&](int32_t node) {
    int32_t& j = junction_of[static_cast<size_t>(node)];
    if (j < 0) {
      j = static_cast<int32_t>(m.junctions.size());
      m.junctions.push_back({node, {}, {}});
    }
    return j;
  };
  const size_t nc = chains.branches.size();
  std::vector<double> chain_length(nc, 0.0);
  for (size_t b = 0; b < nc; ++b) {
    const auto& nodes = chains.branches[b].nodes;
    junction(nodes.front());
    junction(nodes.back());
    for (size_t i = 1; i < nodes.size(); ++i)
      chain_length[b] += (centreline.nodes[static_cast<size_t>(nodes[i])].position_mm -
                          centreline.nodes[static_cast<size_t>(nodes[i - 1])].position_mm).norm();
    if (!(chain_length[b] > 0.0))
      throw InputError("centreline", "the branch from node " + std::to_string(nodes.front()) + " to node " +
                                         std::to_string(nodes.back()) + " has zero length; accepted: distinct node positions");
  }
  m.root_junction = junction_of[static_cast<size_t>(root)];
  const size_t nj = m.junctions.size();

  // path distance from the root (and, for parts not connected to it, from their own first
  // junction, in a later "part"): branches are oriented by increasing (part, distance, node)
  std::vector<std::vector<std::pair<int32_t, double>>> adj(nj);
  for (size_t b = 0; b < nc; ++b) {
    const int32_t a = junction_of[static_cast<size_t>(chains.branches[b].nodes.front())];
    const int32_t z = junction_of[static_cast<size_t>(chains.branches[b].nodes.back())];
    adj[static_cast<size_t>(a)].push_back({z, chain_length[b]});
    adj[static_cast<size_t>(z)].push_back({a, chain_length[b]});
  }
  std::vector<double> dist(nj, std::numeric_limits<double>::infinity());
  std::vector<int32_t> part(nj, -1);
  int32_t parts = 0;
  auto dijkstra = [&](int32_t src) {
    using Item = std::pair<double, int32_t>;
    std::priority_queue<Item, std::vector<Item>, std::greater<Item>> pq;
    dist[static_cast<size_t>(src)] = 0.0;
    pq.push({0.0, src});
    while (!pq.empty()) {
      const auto [d, u] = pq.top();
      pq.pop();
      if (d > dist[static_cast<size_t>(u)]) continue;
      part[static_cast<size_t>(u)] = parts;
      for (const auto& [v, w] : adj[static_cast<size_t>(u)])
        if (d + w < dist[static_cast<size_t>(v)]) {
          dist[static_cast<size_t>(v)] = d + w;
          pq.push({d + w, v});
        }
    }
    ++parts;
  };
  dijkstra(m.root_junction);
  for (size_t b = 0; b < nc; ++b) {
    const int32_t a = junction_of[static_cast<size_t>(chains.branches[b].nodes.front())];
    if (part[static_cast<size_t>(a)] < 0) dijkstra(a);
  }
  auto key = [&](int32_t j) {
    return std::make_tuple(part[static_cast<size_t>(j)], dist[static_cast<size_t>(j)], m.junctions[static_cast<size_t>(j)].node);
  };

  // orient and order the branches: every branch after those ending at its upstream junction
  struct Oriented {
    std::vector<int32_t> nodes;
    size_t chain;
  };
  std::vector<Oriented> oriented;
  for (size_t b = 0; b < nc; ++b) {
    std::vector<int32_t> nodes = chains.branches[b].nodes;
    const int32_t a = junction_of[static_cast<size_t>(nodes.front())];
    const int32_t z = junction_of[static_cast<size_t>(nodes.back())];
    if (key(z) < key(a)) std::reverse(nodes.begin(), nodes.end());
    oriented.push_back({std::move(nodes), b});
  }
  std::stable_sort(oriented.begin(), oriented.end(), [&](const Oriented& x, const Oriented& y) {
    return key(junction_of[static_cast<size_t>(x.nodes.front())]) < key(junction_of[static_cast<size_t>(y.nodes.front())]);
  });

  // branches, junction lists, cells
  const double exponent = options.murray_exponent;
  std::vector<BranchLine> lines;
  for (size_t bi = 0; bi < oriented.size(); ++bi) {
    const auto& nodes = oriented[bi].nodes;
    ContrastBranch br;
    br.name = name_of(nodes[0], nodes[1], oriented[bi].chain);
    br.nodes = nodes;
    br.from_junction = junction_of[static_cast<size_t>(nodes.front())];
    br.to_junction = junction_of[static_cast<size_t>(nodes.back())];
    br.length_mm = chain_length[oriented[bi].chain];
    if (auto w = options.flow_weights.find(br.name); w != options.flow_weights.end()) br.flow_weight = w->second;
    // a junction node's radius is the inscribed sphere of the union: take the neighbour's
    BranchLine pl;
    double arc = 0.0;
    for (size_t i = 0; i < nodes.size(); ++i) {
      const auto& nd = centreline.nodes[static_cast<size_t>(nodes[i])];
      if (i > 0) arc += (nd.position_mm - pl.p.back()).norm();
      pl.p.push_back(nd.position_mm);
      pl.r.push_back(nd.radius_mm);
      pl.s.push_back(arc);
    }
    const size_t last = nodes.size() - 1;
    if (last >= 2) {
      if (degree[static_cast<size_t>(nodes.front())] >= 3) pl.r.front() = pl.r[1];
      if (degree[static_cast<size_t>(nodes.back())] >= 3) pl.r.back() = pl.r[last - 1];
    }
    double rsum = 0.0;
    size_t rcount = 0;
    for (size_t i = (last >= 2 ? 1 : 0); i <= (last >= 2 ? last - 1 : last); ++i) rsum += pl.r[i], ++rcount;
    br.radius_mm = rsum / static_cast<double>(rcount);
    const int32_t cells = std::max(1, static_cast<int32_t>(std::lround(br.length_mm / options.cell_mm)));
    br.first_cell = static_cast<int32_t>(m.cell_volume_mm3.size());
    br.cell_count = cells;
    br.cell_length_mm = br.length_mm / cells;
    for (int32_t c = 0; c < cells; ++c) {
      const double s0 = c * br.cell_length_mm, s1 = (c + 1) * br.cell_length_mm;
      const double r = pl.radius_at(0.5 * (s0 + s1));
      m.cell_branch.push_back(static_cast<int32_t>(bi));
      m.cell_area_mm2.push_back(kPi * r * r);
      m.cell_volume_mm3.push_back(kPi * r * r * br.cell_length_mm);
      m.cell_start_mm.push_back(pl.point_at(s0));
      m.cell_end_mm.push_back(pl.point_at(s1));
    }
    // a branch closing on its own upstream junction (a bare loop) is an outlet that takes no flow
    const bool self_loop = br.from_junction == br.to_junction;
    if (!self_loop) {
      m.junctions[static_cast<size_t>(br.from_junction)].out.push_back(static_cast<int32_t>(bi));
      m.junctions[static_cast<size_t>(br.to_junction)].in.push_back(static_cast<int32_t>(bi));
    }
    m.branches.push_back(std::move(br));
    lines.push_back(std::move(pl));
  }

  // flows: the root's inflow, then each junction's outflow split by radius^exponent
  for (auto& br : m.branches) {
    const auto& j = m.junctions[static_cast<size_t>(br.from_junction)];
    const bool takes_flow = br.from_junction != br.to_junction;
    double denom = 0.0;
    for (int32_t o : j.out) {
      const auto& c = m.branches[static_cast<size_t>(o)];
      denom += c.flow_weight * std::pow(c.radius_mm, exponent);
    }
    br.split_fraction = takes_flow && denom > 0.0 ? br.flow_weight * std::pow(br.radius_mm, exponent) / denom : 0.0;
  }
  for (auto& br : m.branches) {
    const auto& j = m.junctions[static_cast<size_t>(br.from_junction)];
    double inflow = br.from_junction == m.root_junction ? options.total_flow_ml_per_s : 0.0;
    for (int32_t p : j.in) inflow += m.branches[static_cast<size_t>(p)].flow_ml_per_s;
    br.flow_ml_per_s = br.split_fraction * inflow;
  }
  for (const auto& br : m.branches) {
    double min_volume = std::numeric_limits<double>::infinity();
    for (int32_t c = br.first_cell; c < br.first_cell + br.cell_count; ++c)
      min_volume = std::min(min_volume, m.cell_volume_mm3[static_cast<size_t>(c)]);
    m.branch_min_volume_mm3.push_back(min_volume);
  }

  // the cell holding each node: downstream nodes of each branch first, then branch starts (the root)
  m.node_cell.assign(static_cast<size_t>(n_nodes), -1);
  for (int pass = 0; pass < 2; ++pass)
    for (size_t bi = 0; bi < m.branches.size(); ++bi) {
      const auto& br = m.branches[bi];
      for (size_t i = (pass == 0 ? 1 : 0); i < (pass == 0 ? br.nodes.size() : 1); ++i) {
        int32_t& cell = m.node_cell[static_cast<size_t>(br.nodes[i])];
        if (cell >= 0) continue;
        const int32_t k = std::min(br.cell_count - 1, static_cast<int32_t>(lines[bi].s[i] / br.cell_length_mm));
        cell = br.first_cell + k;
      }
    }

  // renderer segments: runs of whole cells, with the centreline between their ends
  for (size_t bi = 0; bi < m.branches.size(); ++bi) {
    const auto& br = m.branches[bi];
    const BranchLine& pl = lines[bi];
    int32_t ns = options.segment_mm > 0.0 ? std::max(1, static_cast<int32_t>(std::lround(br.length_mm / options.segment_mm))) : 1;
    ns = std::min(ns, br.cell_count);
    for (int32_t k = 0; k < ns; ++k) {
      const int32_t c0 = static_cast<int32_t>(std::lround(static_cast<double>(k) * br.cell_count / ns));
      const int32_t c1 = static_cast<int32_t>(std::lround(static_cast<double>(k + 1) * br.cell_count / ns));
      ContrastSegment seg;
      seg.branch = static_cast<int32_t>(bi);
      seg.first_cell = br.first_cell + c0;
      seg.cell_count = c1 - c0;
      seg.start_mm = c0 * br.cell_length_mm;
      seg.end_mm = c1 == br.cell_count ? br.length_mm : c1 * br.cell_length_mm;
      seg.points_mm.push_back(pl.point_at(seg.start_mm));
      seg.radii_mm.push_back(pl.radius_at(seg.start_mm));
      for (size_t i = 0; i < pl.p.size(); ++i)
        if (pl.s[i] > seg.start_mm + 1e-9 && pl.s[i] < seg.end_mm - 1e-9) {
          seg.points_mm.push_back(pl.p[i]);
          seg.radii_mm.push_back(pl.r[i]);
        }
      seg.points_mm.push_back(pl.point_at(seg.end_mm));
      seg.radii_mm.push_back(pl.radius_at(seg.end_mm));
      m.segments.push_back(std::move(seg));
    }
  }
  return m;
}

ContrastState make_contrast_state(const ContrastModel& model) {
  ContrastState s;
  s.c.assign(model.cell_volume_mm3.size(), 0.0);
  s.junction_c.assign(model.junctions.size(), 0.0);
  s.share.assign(model.branches.size(), 0.0);
  return s;
}

int32_t nearest_cell(const ContrastModel& model, const Vec3& p_mm, double* distance_mm) {
  int32_t best = -1;
  double best_d = std::numeric_limits<double>::infinity();
  for (size_t c = 0; c < model.cell_start_mm.size(); ++c) {
    const double d = point_segment_distance(p_mm, model.cell_start_mm[c], model.cell_end_mm[c]);
    if (d < best_d) best_d = d, best = static_cast<int32_t>(c);
  }
  if (distance_mm) *distance_mm = best_d;
  return best;
}

double cell_flow_ml_per_s(const ContrastModel& model, int32_t cell) {
  return model.branches[static_cast<size_t>(model.cell_branch[static_cast<size_t>(cell)])].flow_ml_per_s;
}

double cell_velocity_mm_per_s(const ContrastModel& model, int32_t cell) {
  return cell_flow_ml_per_s(model, cell) * kMm3PerMl / model.cell_area_mm2[static_cast<size_t>(cell)];
}

namespace {

// the fraction of an injection into branch k that flows through each branch: 1 in k, then each
// junction's inflow share split as the blood is
void compute_share(const ContrastModel& m, int32_t k, std::vector<double>& share) {
  std::fill(share.begin(), share.end(), 0.0);
  share[static_cast<size_t>(k)] = 1.0;
  for (size_t b = static_cast<size_t>(k) + 1; b < m.branches.size(); ++b) {
    const auto& br = m.branches[b];
    double in = 0.0;
    for (int32_t p : m.junctions[static_cast<size_t>(br.from_junction)].in) in += share[static_cast<size_t>(p)];
    share[b] = br.split_fraction * in;
  }
}

// one explicit upwind substep of length h with injection flow q (mm^3/s) into cell inj
void substep(const ContrastModel& m, ContrastState& st, double h, double q, int32_t inj) {
  const double D = m.options.dispersion_mm2_per_s;
  const int32_t inj_branch = inj >= 0 ? m.cell_branch[static_cast<size_t>(inj)] : -1;
  auto outflow = [&](size_t b) {  // mm^3/s leaving branch b's last cell
    return m.branches[b].flow_ml_per_s * kMm3PerMl + (q > 0.0 ? q * st.share[b] : 0.0);
  };
  // junction mixing from the old concentrations
  for (size_t j = 0; j < m.junctions.size(); ++j) {
    double num = 0.0, den = 0.0;
    for (int32_t p : m.junctions[j].in) {
      const auto& br = m.branches[static_cast<size_t>(p)];
      const double f = outflow(static_cast<size_t>(p));
      num += f * st.c[static_cast<size_t>(br.first_cell + br.cell_count - 1)];
      den += f;
    }
    st.junction_c[j] = den > 0.0 ? num / den : 0.0;
  }
  // each branch from its outlet backwards, so that c[i - 1] is still the old value
  for (size_t b = 0; b < m.branches.size(); ++b) {
    const auto& br = m.branches[b];
    const double base = br.flow_ml_per_s * kMm3PerMl;
    const double extra = q > 0.0 ? q * st.share[b] : 0.0;
    const int32_t jloc = static_cast<int32_t>(b) == inj_branch ? inj - br.first_cell : -1;
    const double dx = br.cell_length_mm;
    double* c = st.c.data() + br.first_cell;
    const double* vol = m.cell_volume_mm3.data() + br.first_cell;
    const double* area = m.cell_area_mm2.data() + br.first_cell;
    const int32_t n = br.cell_count;
    const bool outlet = m.junctions[static_cast<size_t>(br.to_junction)].out.empty() || br.from_junction == br.to_junction;
    if (outlet) st.washed_out_ml += h * outflow(b) * c[n - 1] / kMm3PerMl;
    const double c_in = br.from_junction == br.to_junction ? 0.0 : st.junction_c[static_cast<size_t>(br.from_junction)];
    double next_old = 0.0;
    for (int32_t i = n - 1; i >= 0; --i) {
      double f_in = base, f_out = base, src = 0.0;
      if (jloc >= 0) {
        if (i > jloc) f_in += q;
        if (i >= jloc) f_out += q;
        if (i == jloc) src = q;
      } else {
        f_in += extra;
        f_out += extra;
      }
      const double up = i > 0 ? c[i - 1] : c_in;
      const double old = c[i];
      double flux = f_in * up - f_out * old + src;
      if (D > 0.0) {
        if (i > 0) flux += D * std::min(area[i - 1], area[i]) * (c[i - 1] - old) / dx;
        if (i < n - 1) flux += D * std::min(area[i], area[i + 1]) * (next_old - old) / dx;
      }
      c[i] = old + h * flux / vol[i];
      next_old = old;
    }
  }
}

}  // namespace

void step_contrast(const ContrastModel& m, const ContrastInputs& in, ContrastState& st, double dt_s) {
  if (!std::isfinite(dt_s) || dt_s < 0.0) {
    ++st.faults;
    return;
  }
  // the injection: a new bolus when the syringe is pressed again
  double q = 0.0, remaining = 0.0;
  int32_t inj = -1;
  if (in.injecting) {
    if (!st.was_injecting) st.bolus_delivered_ml = 0.0;
    const bool valid = std::isfinite(in.rate_ml_per_s) && in.rate_ml_per_s > 0.0 && std::isfinite(in.volume_ml) &&
                       in.volume_ml > 0.0 && in.tip_mm.allFinite();
    if (!valid) {
      ++st.faults;
    } else if (st.bolus_delivered_ml < in.volume_ml) {
      // the nearest cell, searched again only when the tip has moved
      if (st.injection_cell >= 0 && in.tip_mm == st.mapped_tip_mm) {
        inj = st.injection_cell;
      } else {
        inj = nearest_cell(m, in.tip_mm, &st.tip_offset_mm);
        st.mapped_tip_mm = in.tip_mm;
      }
      if (inj >= 0) {
        st.injection_cell = inj;
        q = in.rate_ml_per_s * kMm3PerMl;
        remaining = (in.volume_ml - st.bolus_delivered_ml) * kMm3PerMl;
        const int32_t b = m.cell_branch[static_cast<size_t>(inj)];
        if (st.share_branch != b) {
          compute_share(m, b, st.share);
          st.share_branch = b;
        }
      }
    }
  }
  st.was_injecting = in.injecting;
  if (dt_s == 0.0) return;

  // substeps: every cell's Courant number (outflow h / volume + dispersion) <= max_courant
  double rate = 0.0;
  for (size_t b = 0; b < m.branches.size(); ++b) {
    const auto& br = m.branches[b];
    const double f = br.flow_ml_per_s * kMm3PerMl + (q > 0.0 ? q * st.share[b] : 0.0);
    const double dx = br.cell_length_mm;
    rate = std::max(rate, f / m.branch_min_volume_mm3[b] + 2.0 * m.options.dispersion_mm2_per_s / (dx * dx));
  }
  double wanted = std::ceil(dt_s * rate / m.options.max_courant);
  int32_t n = 1;
  if (wanted > m.options.max_substeps) {
    n = m.options.max_substeps;
    ++st.substep_limit_hits;
  } else if (wanted > 1.0) {
    n = static_cast<int32_t>(wanted);
  }
  st.last_substeps = n;
  const double h = dt_s / n;
  for (int32_t k = 0; k < n; ++k) {
    double q_eff = 0.0;
    if (q > 0.0 && remaining > 0.0) {
      q_eff = q;
      if (q * h >= remaining) {  // the bolus ends inside this substep
        q_eff = remaining / h;
        remaining = 0.0;
      } else {
        remaining -= q * h;
      }
      st.injected_ml += q_eff * h / kMm3PerMl;
      st.bolus_delivered_ml += q_eff * h / kMm3PerMl;
    }
    substep(m, st, h, q_eff, q_eff > 0.0 ? inj : -1);
  }
  st.time_s += dt_s;
}

void segment_concentrations(const ContrastModel& m, const ContrastState& st, double* out) {
  for (size_t k = 0; k < m.segments.size(); ++k) {
    const auto& seg = m.segments[k];
    double num = 0.0, den = 0.0;
    for (int32_t c = seg.first_cell; c < seg.first_cell + seg.cell_count; ++c) {
      num += st.c[static_cast<size_t>(c)] * m.cell_volume_mm3[static_cast<size_t>(c)];
      den += m.cell_volume_mm3[static_cast<size_t>(c)];
    }
    out[k] = den > 0.0 ? num / den : 0.0;
  }
}

void node_concentrations(const ContrastModel& m, const ContrastState& st, double* out) {
  for (size_t i = 0; i < m.node_cell.size(); ++i) out[i] = m.node_cell[i] >= 0 ? st.c[static_cast<size_t>(m.node_cell[i])] : 0.0;
}

double contrast_in_branches_ml(const ContrastModel& m, const ContrastState& st) {
  double v = 0.0;
  for (size_t c = 0; c < st.c.size(); ++c) v += st.c[c] * m.cell_volume_mm3[c];
  return v / kMm3PerMl;
}

double contrast_mu_per_mm(const ContrastAgent& agent) {
  // mg/ml -> g/cm^3 (x 1e-3), times cm^2/g gives 1/cm, over 10 gives 1/mm
  return agent.iodine_mg_per_ml * 1e-3 * agent.iodine_mass_attenuation_cm2_per_g / 10.0;
}

}  // namespace vasculab
