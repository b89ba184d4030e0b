// Branch structure of a centreline graph: chains between junctions and ends, roots, depth-first
// numbering from each root and parent links (centreline_graph.h).
#include <algorithm>
#include <limits>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

#include "vasculab/common/error.h"
#include "vasculab/modeller/centreline_graph.h"

namespace vasculab {

std::vector<int> node_degrees(const CentrelineGraph& graph) {
  std::vector<int> degree(graph.nodes.size(), 0);
  for (const auto& e : graph.edges) {
    VASCULAB_DEMAND(e[0] >= 0 && static_cast<size_t>(e[0]) < graph.nodes.size() && e[1] >= 0 &&
                        static_cast<size_t>(e[1]) < graph.nodes.size(),
                    "graph edge index out of range");
    ++degree[e[0]];
    ++degree[e[1]];
  }
  return degree;
}

Centreline centreline_from_graph(const CentrelineGraph& graph, int32_t root_node) {
  const int32_t n = static_cast<int32_t>(graph.nodes.size());
  if (root_node < -1 || root_node >= n)
    throw InputError("--root", "node " + std::to_string(root_node) + " is out of range; the graph has " +
                                   std::to_string(n) + " nodes (0.." + std::to_string(n - 1) + ")");
  const std::vector<int> degree = node_degrees(graph);

  // adjacency as edge ids (a self-loop appears twice at its node, matching its degree of 2)
  std::vector<std::vector<int32_t>> adj(n);
  for (size_t e = 0; e < graph.edges.size(); ++e) {
    adj[graph.edges[e][0]].push_back(static_cast<int32_t>(e));
    adj[graph.edges[e][1]].push_back(static_cast<int32_t>(e));
  }
  auto other = [&](int32_t e, int32_t from) {
    const auto& ed = graph.edges[e];
    return ed[0] == from ? ed[1] : ed[0];
  };
  auto edge_length = [&](int32_t e) {
    return (graph.nodes[graph.edges[e][0]].position_mm - graph.nodes[graph.edges[e][1]].position_mm).norm();
  };

  // connected parts (nodes with at least one edge), their total length and their root
  struct Part {
    int32_t first_node = 0;
    double length_mm = 0.0;
    int32_t root = -1;
  };
  std::vector<int32_t> part_of(n, -1);
  std::vector<Part> parts;
  std::vector<int32_t> stack;
  for (int32_t s = 0; s < n; ++s) {
    if (part_of[s] >= 0 || adj[s].empty()) continue;
    const int32_t id = static_cast<int32_t>(parts.size());
    Part part;
    part.first_node = s;
    int32_t best_end = -1, best_any = -1;
    double length2 = 0.0;  // every edge is seen from both ends
    part_of[s] = id;
    stack.assign(1, s);
    while (!stack.empty()) {
      const int32_t u = stack.back();
      stack.pop_back();
      const double r = graph.nodes[u].radius_mm;
      // ties go to the lowest index
      auto better = [&](int32_t cur) {
        return cur < 0 || r > graph.nodes[cur].radius_mm || (r == graph.nodes[cur].radius_mm && u < cur);
      };
      if (degree[u] == 1 && better(best_end)) best_end = u;
      if (better(best_any)) best_any = u;
      for (int32_t e : adj[u]) {
        length2 += edge_length(e);
        const int32_t v = other(e, u);
        if (part_of[v] < 0) {
          part_of[v] = id;
          stack.push_back(v);
        }
      }
    }
    part.length_mm = length2 / 2.0;
    part.root = best_end >= 0 ? best_end : best_any;
    parts.push_back(part);
  }
  if (root_node >= 0 && part_of[root_node] >= 0) parts[part_of[root_node]].root = root_node;
  std::vector<size_t> order(parts.size());
  std::iota(order.begin(), order.end(), size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return parts[a].length_mm > parts[b].length_mm; });

  Centreline c;
  c.nodes = graph.nodes;
  c.edges = graph.edges;
  std::vector<char> edge_used(graph.edges.size(), 0), node_seen(n, 0);

  // a chain ends at a junction, an end, a root or a node already on an earlier branch (a loop)
  struct Frame {
    int32_t node;
    int32_t parent_branch;
    size_t next = 0;
  };
  for (size_t p : order) {
    const int32_t root = parts[p].root;
    auto is_stop = [&](int32_t v) { return degree[v] != 2 || v == root || node_seen[v]; };
    node_seen[root] = 1;
    std::vector<Frame> frames{{root, -1, 0}};
    while (!frames.empty()) {
      Frame& f = frames.back();
      while (f.next < adj[f.node].size() && edge_used[adj[f.node][f.next]]) ++f.next;
      if (f.next == adj[f.node].size()) {
        frames.pop_back();
        continue;
      }
      int32_t e = adj[f.node][f.next];
      const int32_t start = f.node, parent = f.parent_branch;
      std::vector<int32_t> chain{start};
      int32_t cur = start;
      bool reached_new = false;
      for (;;) {
        edge_used[e] = 1;
        const int32_t v = other(e, cur);
        chain.push_back(v);
        if (is_stop(v)) {
          reached_new = !node_seen[v];
          node_seen[v] = 1;
          break;
        }
        node_seen[v] = 1;
        int32_t next_edge = -1;
        for (int32_t g : adj[v])
          if (!edge_used[g]) {
            next_edge = g;
            break;
          }
        if (next_edge < 0) break;  // cannot happen for a degree-2 node not yet seen
        e = next_edge;
        cur = v;
      }
      const int32_t id = static_cast<int32_t>(c.branches.size());
      const int32_t end = chain.back();
      c.branches.push_back({"branch_" + std::to_string(id), std::move(chain), parent});
      // `f` may dangle after push_back: use the copies above
      if (reached_new) frames.push_back({end, id, 0});
    }
  }
  return c;
}

CentrelineGraph graph_of(const Centreline& centreline) {
  CentrelineGraph g;
  g.nodes = centreline.nodes;
  const size_t n = centreline.nodes.size();
  std::vector<std::pair<int32_t, int32_t>> seen;
  auto add = [&](int32_t a, int32_t b) {
    VASCULAB_DEMAND(a >= 0 && b >= 0 && static_cast<size_t>(a) < n && static_cast<size_t>(b) < n,
                    "centreline edge index out of range");
    if (a == b) return;
    seen.emplace_back(std::min(a, b), std::max(a, b));
  };
  for (const auto& e : centreline.edges) add(e[0], e[1]);
  for (const auto& b : centreline.branches)
    for (size_t i = 1; i < b.nodes.size(); ++i) add(b.nodes[i - 1], b.nodes[i]);
  // keep the first occurrence of each edge, in order
  std::vector<size_t> idx(seen.size());
  std::iota(idx.begin(), idx.end(), size_t{0});
  std::stable_sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return seen[a] < seen[b]; });
  std::vector<char> keep(seen.size(), 0);
  for (size_t k = 0; k < idx.size(); ++k)
    if (k == 0 || seen[idx[k]] != seen[idx[k - 1]]) keep[idx[k]] = 1;
  for (size_t k = 0; k < seen.size(); ++k)
    if (keep[k]) g.edges.push_back({seen[k].first, seen[k].second});
  return g;
}

int32_t nearest_node(const Centreline& centreline, const Vec3& p_mm) {
  int32_t best = -1;
  double best_d2 = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < centreline.nodes.size(); ++i) {
    const double d2 = (centreline.nodes[i].position_mm - p_mm).squaredNorm();
    if (d2 < best_d2) {
      best_d2 = d2;
      best = static_cast<int32_t>(i);
    }
  }
  return best;
}

}  // namespace vasculab
