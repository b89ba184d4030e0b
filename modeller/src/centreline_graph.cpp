// From skeletal spheres to a centreline graph (centreline_graph.h): the exact minimum spanning tree
// of the sphere gaps by a kd-tree Borůvka (and the thesis's O(n^2) Prim as the reference), then
// overlap filtering, spur pruning, merging around bifurcations, small-part removal and loops.
#include <algorithm>
#include <cmath>
#include <limits>
#include <queue>
#include <string>
#include <utility>
#include <vector>

#include "vasculab/common/error.h"
#include "vasculab/modeller/centreline_graph.h"

namespace vasculab {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// the gap between spheres i and j, computed the same way whatever the order of the arguments
// (the subtraction order follows the indices) so every caller sees bit-identical weights (ISO
// -std=c++17 means no fused multiply-add contraction that could differ between call sites).
inline double gap_of(double xi, double yi, double zi, double ri, int32_t i, double xj, double yj, double zj,
                     double rj, int32_t j) {
  const double dx = xi - xj, dy = yi - yj, dz = zi - zj;
  const double d = std::sqrt(dx * dx + dy * dy + dz * dz);
  return i < j ? (d - ri) - rj : (d - rj) - ri;
}

// an edge under the total order (gap, min index, max index); a < b
struct EdgeKey {
  double w = kInf;
  int32_t a = std::numeric_limits<int32_t>::max();
  int32_t b = std::numeric_limits<int32_t>::max();
};

inline bool key_less(double w1, int32_t a1, int32_t b1, double w2, int32_t a2, int32_t b2) {
  if (w1 != w2) return w1 < w2;
  if (a1 != a2) return a1 < a2;
  return b1 < b2;
}
inline bool key_less(const EdgeKey& x, const EdgeKey& y) { return key_less(x.w, x.a, x.b, y.w, y.a, y.b); }
inline EdgeKey make_key(double w, int32_t i, int32_t j) { return i < j ? EdgeKey{w, i, j} : EdgeKey{w, j, i}; }

void check_spheres(const std::vector<Vec3>& centres_mm, const std::vector<double>& radii_mm) {
  if (centres_mm.size() != radii_mm.size())
    throw InputError("points", std::to_string(centres_mm.size()) + " centres but " +
                                   std::to_string(radii_mm.size()) + " radii; one radius per point is needed");
  if (centres_mm.size() > static_cast<size_t>(std::numeric_limits<int32_t>::max() / 2))
    throw InputError("points", std::to_string(centres_mm.size()) + " points; at most 1073741823 are accepted");
  for (size_t i = 0; i < radii_mm.size(); ++i) {
    if (!(std::isfinite(radii_mm[i]) && radii_mm[i] > 0.0))
      throw InputError("points", "radius " + std::to_string(radii_mm[i]) + " mm at point " + std::to_string(i) +
                                     "; radii must be finite and > 0");
    if (!centres_mm[i].allFinite())
      throw InputError("points", "point " + std::to_string(i) + " has a non-finite coordinate");
  }
}

// ---- kd-tree over spheres -------------------------------------------------------------------

// nodes in preorder (children after their parent), points stored in tree order (SoA).
struct SphereTree {
  struct Node {
    double lo[3], hi[3];
    double max_r;
    int32_t begin, end;  // tree-order point range
    int32_t left, right; // children, -1 at a leaf
  };
  std::vector<int32_t> order;  // tree position -> point index
  std::vector<double> x, y, z, r;
  std::vector<Node> nodes;
  std::vector<int32_t> leaf_of;  // tree position -> its leaf
  int32_t depth = 0;             // levels below the root

  static constexpr int32_t kLeaf = 8;

  void build(const std::vector<Vec3>& c, const std::vector<double>& rad) {
    const int32_t n = static_cast<int32_t>(c.size());
    order.resize(n);
    for (int32_t i = 0; i < n; ++i) order[i] = i;
    nodes.clear();
    nodes.reserve(n > 0 ? 2 * (n / kLeaf + 1) : 1);
    depth = 0;
    if (n > 0) build_node(c, rad, 0, n, 0);
    leaf_of.resize(n);
    for (int32_t id = 0; id < static_cast<int32_t>(nodes.size()); ++id)
      if (nodes[id].left < 0)
        for (int32_t k = nodes[id].begin; k < nodes[id].end; ++k) leaf_of[k] = id;
    x.resize(n), y.resize(n), z.resize(n), r.resize(n);
    for (int32_t k = 0; k < n; ++k) {
      const Vec3& p = c[order[k]];
      x[k] = p.x(), y[k] = p.y(), z[k] = p.z(), r[k] = rad[order[k]];
    }
  }

  int32_t build_node(const std::vector<Vec3>& c, const std::vector<double>& rad, int32_t begin, int32_t end,
                     int32_t level) {
    const int32_t id = static_cast<int32_t>(nodes.size());
    depth = std::max(depth, level);
    nodes.push_back(Node{});
    Node nd;
    nd.begin = begin, nd.end = end, nd.left = nd.right = -1;
    nd.max_r = 0.0;
    for (int a = 0; a < 3; ++a) nd.lo[a] = kInf, nd.hi[a] = -kInf;
    for (int32_t k = begin; k < end; ++k) {
      const Vec3& p = c[order[k]];
      for (int a = 0; a < 3; ++a) nd.lo[a] = std::min(nd.lo[a], p[a]), nd.hi[a] = std::max(nd.hi[a], p[a]);
      nd.max_r = std::max(nd.max_r, rad[order[k]]);
    }
    if (end - begin > kLeaf) {
      int axis = 0;
      for (int a = 1; a < 3; ++a)
        if (nd.hi[a] - nd.lo[a] > nd.hi[axis] - nd.lo[axis]) axis = a;
      const int32_t mid = begin + (end - begin) / 2;
      std::nth_element(order.begin() + begin, order.begin() + mid, order.begin() + end,
                       [&](int32_t i, int32_t j) { return c[i][axis] < c[j][axis]; });
      nd.left = build_node(c, rad, begin, mid, level + 1);
      nd.right = build_node(c, rad, mid, end, level + 1);
    }
    nodes[id] = nd;
    return id;
  }

  // squared distance from (px,py,pz) to a node's box; rounding is monotone, so it is never more
  // than the squared distance to any point inside as gap_of computes it
  static double box_distance2(const Node& nd, double px, double py, double pz) {
    const double dx = std::max(std::max(nd.lo[0] - px, px - nd.hi[0]), 0.0);
    const double dy = std::max(std::max(nd.lo[1] - py, py - nd.hi[1]), 0.0);
    const double dz = std::max(std::max(nd.lo[2] - pz, pz - nd.hi[2]), 0.0);
    return dx * dx + dy * dy + dz * dz;
  }
  static double box_distance(const Node& nd, double px, double py, double pz) {
    return std::sqrt(box_distance2(nd, px, py, pz));
  }
  // a margin over the rounding of gap differences: gaps are sums of distances within the data's
  // extent and radii, so 1e-12 of that is thousands of ulps
  double margin() const {
    if (nodes.empty()) return 0.0;
    const Node& root = nodes[0];
    const double diag = std::sqrt((root.hi[0] - root.lo[0]) * (root.hi[0] - root.lo[0]) +
                                  (root.hi[1] - root.lo[1]) * (root.hi[1] - root.lo[1]) +
                                  (root.hi[2] - root.lo[2]) * (root.hi[2] - root.lo[2]));
    return 1e-12 * (diag + 2.0 * root.max_r + 1.0);
  }
};

// true when no sphere of a node (squared box distance s2, largest radius max_r) can have a gap to
// sphere (p, rp) at or below `bound`: sqrt(s2) - rp - max_r > bound, with the margin
inline bool beyond(double s2, double rp, double max_r, double bound, double margin) {
  const double t = bound + rp + max_r + margin;
  return t < 0.0 || s2 > t * t;
}

struct UnionFind {
  std::vector<int32_t> parent;
  explicit UnionFind(int32_t n) : parent(n) {
    for (int32_t i = 0; i < n; ++i) parent[i] = i;
  }
  int32_t find(int32_t i) {
    while (parent[i] != i) {
      parent[i] = parent[parent[i]];
      i = parent[i];
    }
    return i;
  }
};

}  // namespace

// ---- minimum spanning trees -------------------------------------------------------------------

std::vector<GapEdge> sphere_gap_mst(const std::vector<Vec3>& centres_mm, const std::vector<double>& radii_mm) {
  check_spheres(centres_mm, radii_mm);
  const int32_t n = static_cast<int32_t>(centres_mm.size());
  std::vector<GapEdge> out;
  if (n < 2) return out;
  out.reserve(n - 1);

  // everything below is indexed by tree position (locality); keys carry the input indices
  SphereTree tree;
  tree.build(centres_mm, radii_mm);
  const int32_t nn = static_cast<int32_t>(tree.nodes.size());
  const std::vector<int32_t>& order = tree.order;

  struct Best {
    EdgeKey key;
    int32_t from = -1, to = -1;  // tree positions
  };
  UnionFind uf(n);
  std::vector<int32_t> comp(n);         // component (root position) of each position this round
  std::vector<int32_t> label(nn);       // component shared by every point below a node, else -1
  std::vector<int32_t> partner(n, -1);  // best partner when known exactly and still outside
  std::vector<double> lower(n, -kInf);  // a lower bound on each point's best gap (only grows)
  std::vector<Best> best(n);            // per component root: its lightest outgoing edge
  // search stack: a node, its squared box distance and largest radius (depth-first: depth + 1 deep)
  struct Pending {
    int32_t node;
    double s2, max_r;  // squared box distance, largest radius below
  };
  const double margin = tree.margin();
  std::vector<Pending> stack(tree.depth + 2);
  std::vector<int32_t> todo, lead(n);  // positions to search; per component its lowest bound
  todo.reserve(n);

  int32_t components = n;
  while (components > 1) {
    // refresh components and node labels (children follow their parent in preorder)
    for (int32_t k = 0; k < n; ++k) comp[k] = uf.find(k);
    for (int32_t id = nn - 1; id >= 0; --id) {
      const SphereTree::Node& nd = tree.nodes[id];
      if (nd.left < 0) {
        int32_t c = comp[nd.begin];
        for (int32_t k = nd.begin + 1; k < nd.end && c >= 0; ++k)
          if (comp[k] != c) c = -1;
        label[id] = c;
      } else {
        label[id] = label[nd.left] == label[nd.right] ? label[nd.left] : -1;
      }
    }
    for (int32_t k = 0; k < n; ++k)
      if (comp[k] == k) best[k] = Best{};

    // cached partners still outside their point's component are still that point's best
    for (int32_t k = 0; k < n; ++k) {
      const int32_t j = partner[k];
      if (j < 0) continue;
      const int32_t c = comp[k];
      if (comp[j] == c) {
        partner[k] = -1;
        continue;
      }
      const EdgeKey e = make_key(lower[k], order[k], order[j]);
      if (key_less(e, best[c].key)) best[c] = Best{e, k, j};
    }

    // branch and bound for the others, starting from their component's best so far; in each
    // component the point with the lowest bound goes first, so that the others are mostly skipped
    todo.clear();
    for (int32_t k = 0; k < n; ++k)
      if (comp[k] == k) lead[k] = -1;
    for (int32_t k = 0; k < n; ++k) {
      if (partner[k] >= 0) continue;
      int32_t& l = lead[comp[k]];
      if (l < 0 || lower[k] < lower[l]) l = k;
    }
    for (int32_t k = 0; k < n; ++k)
      if (comp[k] == k && lead[k] >= 0) todo.push_back(lead[k]);
    for (int32_t k = 0; k < n; ++k)
      if (partner[k] < 0 && lead[comp[k]] != k) todo.push_back(k);
    for (const int32_t k : todo) {
      const int32_t c = comp[k];
      EdgeKey cur = best[c].key;
      if (lower[k] > cur.w) continue;
      const int32_t i = order[k];
      const double px = tree.x[k], py = tree.y[k], pz = tree.z[k], pr = tree.r[k];
      int32_t found = -1;
      // the least gap that anything cut off could have: when nothing is found, a lower bound on
      // the point's best gap for every later round too (its component only grows)
      double frontier = kInf;
      auto cut = [&](double s2, double max_r) {
        frontier = std::min(frontier, std::sqrt(s2) - pr - max_r - margin);
      };
      auto scan_leaf = [&](const SphereTree::Node& nd) {
        for (int32_t m = nd.begin; m < nd.end; ++m) {
          if (comp[m] == c) continue;
          const int32_t j = order[m];
          const double w = gap_of(px, py, pz, pr, i, tree.x[m], tree.y[m], tree.z[m], tree.r[m], j);
          if (w > cur.w) {
            frontier = std::min(frontier, w);
            continue;
          }
          const EdgeKey e = make_key(w, i, j);
          if (key_less(e, cur)) {
            cur = e, found = m;
          } else {
            frontier = std::min(frontier, w);  // an equal gap that loses the tie
          }
        }
      };
      // the point's own leaf first: a tight bound before the descent
      const int32_t own = tree.leaf_of[k];
      if (label[own] != c) scan_leaf(tree.nodes[own]);
      int32_t top = 0;
      stack[top++] = Pending{0, 0.0, tree.nodes[0].max_r};
      while (top > 0) {
        const Pending pend = stack[--top];
        if (beyond(pend.s2, pr, pend.max_r, cur.w, margin)) {
          cut(pend.s2, pend.max_r);
          continue;
        }
        const int32_t id = pend.node;
        const SphereTree::Node& nd = tree.nodes[id];
        if (nd.left < 0) {
          if (id != own) scan_leaf(nd);
          continue;
        }
        // children outside the point's component and not beyond the bound; nearer one searched first
        const int32_t cl = label[nd.left] == c ? -1 : nd.left;
        const int32_t cr = label[nd.right] == c ? -1 : nd.right;
        double sl = 0.0, sr = 0.0, ml = 0.0, mr = 0.0;
        bool take_l = false, take_r = false;
        if (cl >= 0) {
          const SphereTree::Node& l = tree.nodes[cl];
          sl = SphereTree::box_distance2(l, px, py, pz), ml = l.max_r;
          take_l = !beyond(sl, pr, ml, cur.w, margin);
          if (!take_l) cut(sl, ml);
        }
        if (cr >= 0) {
          const SphereTree::Node& r = tree.nodes[cr];
          sr = SphereTree::box_distance2(r, px, py, pz), mr = r.max_r;
          take_r = !beyond(sr, pr, mr, cur.w, margin);
          if (!take_r) cut(sr, mr);
        }
        // the child with the lower bound on its gaps is searched first
        if (take_l && take_r) {
          if (std::sqrt(sl) - ml <= std::sqrt(sr) - mr) {
            stack[top++] = Pending{cr, sr, mr};
            stack[top++] = Pending{cl, sl, ml};
          } else {
            stack[top++] = Pending{cl, sl, ml};
            stack[top++] = Pending{cr, sr, mr};
          }
        } else if (take_l) {
          stack[top++] = Pending{cl, sl, ml};
        } else if (take_r) {
          stack[top++] = Pending{cr, sr, mr};
        }
      }
      if (found >= 0) {
        partner[k] = found;
        lower[k] = cur.w;
        best[c] = Best{cur, k, found};
      } else {
        lower[k] = std::max({lower[k], cur.w, frontier});  // nothing at or below the component's best
      }
    }

    // join every component along its lightest edge (the total order keeps the choices acyclic)
    for (int32_t k = 0; k < n; ++k) {
      if (comp[k] != k) continue;  // component roots as the round began
      const Best& b = best[k];
      VASCULAB_DEMAND(b.from >= 0, "a component found no outgoing edge");
      const int32_t ra = uf.find(b.from), rb = uf.find(b.to);
      if (ra == rb) continue;
      uf.parent[ra] = rb;
      out.push_back(GapEdge{b.key.a, b.key.b, b.key.w});
      --components;
    }
  }
  std::sort(out.begin(), out.end(),
            [](const GapEdge& x, const GapEdge& y) { return key_less(x.gap_mm, x.a, x.b, y.gap_mm, y.a, y.b); });
  return out;
}

std::vector<GapEdge> sphere_gap_mst_quadratic(const std::vector<Vec3>& centres_mm,
                                              const std::vector<double>& radii_mm) {
  check_spheres(centres_mm, radii_mm);
  const int32_t n = static_cast<int32_t>(centres_mm.size());
  std::vector<GapEdge> out;
  if (n < 2) return out;
  out.reserve(n - 1);

  // the vertices outside the tree, packed: position, radius, id, best gap to the tree and its end
  std::vector<double> x(n), y(n), z(n), r(n), key(n);
  std::vector<int32_t> id(n), from(n);
  for (int32_t i = 0; i < n; ++i) {
    x[i] = centres_mm[i].x(), y[i] = centres_mm[i].y(), z[i] = centres_mm[i].z(), r[i] = radii_mm[i];
    id[i] = i, key[i] = kInf, from[i] = -1;
  }
  // vertex 0 joins first
  int32_t m = n;
  auto remove_at = [&](int32_t k) {
    --m;
    x[k] = x[m], y[k] = y[m], z[k] = z[m], r[k] = r[m], id[k] = id[m], key[k] = key[m], from[k] = from[m];
  };
  double vx = x[0], vy = y[0], vz = z[0], vr = r[0];
  int32_t v = id[0];
  remove_at(0);
  while (m > 0) {
    // relax against the newest tree vertex and find the lightest crossing edge in one sweep
    int32_t bk = -1;
    double bw = kInf;
    int32_t ba = 0, bb = 0;
    for (int32_t k = 0; k < m; ++k) {
      const int32_t u = id[k];
      const double w = gap_of(vx, vy, vz, vr, v, x[k], y[k], z[k], r[k], u);
      if (w <= key[k]) {
        if (w < key[k] || key_less(w, std::min(u, v), std::max(u, v), key[k], std::min(u, from[k]),
                                   std::max(u, from[k]))) {
          key[k] = w;
          from[k] = v;
        }
      }
      if (key[k] <= bw) {
        const int32_t a = std::min(u, from[k]), b = std::max(u, from[k]);
        if (bk < 0 || key_less(key[k], a, b, bw, ba, bb)) bk = k, bw = key[k], ba = a, bb = b;
      }
    }
    out.push_back(GapEdge{ba, bb, bw});
    vx = x[bk], vy = y[bk], vz = z[bk], vr = r[bk], v = id[bk];
    remove_at(bk);
  }
  std::sort(out.begin(), out.end(),
            [](const GapEdge& a, const GapEdge& b) { return key_less(a.gap_mm, a.a, a.b, b.gap_mm, b.a, b.b); });
  return out;
}

// ---- the centreline graph -----------------------------------------------------------------------

namespace {

// a mutable graph over the input points: adjacency lists, liveness, positions and radii
struct WorkGraph {
  std::vector<Vec3> p;
  std::vector<double> r;
  std::vector<double> r0;  // radius before merging: the vessel's size for the pruning thresholds
  std::vector<std::vector<int32_t>> adj;
  std::vector<char> alive;
  std::vector<uint8_t> open;  // empty, or per point: the vessel goes on beyond the data here

  bool is_open(int32_t i) const { return !open.empty() && open[static_cast<size_t>(i)] != 0; }

  int32_t size() const { return static_cast<int32_t>(p.size()); }
  int degree(int32_t i) const { return static_cast<int>(adj[i].size()); }
  double length(int32_t a, int32_t b) const { return (p[a] - p[b]).norm(); }
  void remove_neighbour(int32_t a, int32_t b) {
    auto& v = adj[a];
    v.erase(std::remove(v.begin(), v.end(), b), v.end());
  }
  void kill(int32_t i) {
    alive[i] = 0;
    adj[i].clear();
  }
};

// scratch for prune passes
struct PruneScratch {
  std::vector<char> seen;
  std::vector<int32_t> stamp;
  int32_t token = 0;
  std::vector<std::pair<int32_t, double>> queue;
};

// whether the end e of the terminal chain e..j (length mm) lies inside the sphere (radius before
// merging) of a node off the chain that reaches at least as far from j: a hair running inside the
// lumen beside the vessel's centreline rather than a vessel's end. Searched through the graph from
// j up to length + 2 r(j).
bool end_covered(const WorkGraph& g, int32_t e, int32_t j, double length, PruneScratch& ps) {
  const int32_t token = ++ps.token;
  for (int32_t prev = -1, cur = e; cur != j;) {  // mark the chain
    ps.stamp[cur] = token;
    const int32_t next = g.adj[cur][0] != prev ? g.adj[cur][0] : g.adj[cur][1];
    prev = cur, cur = next;
  }
  const Vec3 pe = g.p[e];
  const double reach2 = (pe - g.p[j]).squaredNorm();
  const double limit = length + 2.0 * g.r0[j];
  ps.queue.assign(1, {j, 0.0});
  ps.stamp[j] = token;
  for (size_t qi = 0; qi < ps.queue.size(); ++qi) {
    const auto [u, du] = ps.queue[qi];
    if ((g.p[u] - pe).squaredNorm() < g.r0[u] * g.r0[u] && (g.p[u] - g.p[j]).squaredNorm() >= reach2) return true;
    for (const int32_t v : g.adj[u]) {
      if (ps.stamp[v] == token) continue;
      const double dv = du + g.length(u, v);
      if (dv > limit) continue;
      ps.stamp[v] = token;
      ps.queue.push_back({v, dv});
    }
  }
  return false;
}

// one pass of spur removal; returns the number of points removed
size_t prune_pass(WorkGraph& g, double prune_mm, double prune_ratio, PruneScratch& ps) {
  struct Chain {
    int32_t end, junction, last;  // last: the chain's node next to the junction
    double length;
  };
  const int32_t n = g.size();
  std::vector<char>& seen = ps.seen;
  std::vector<Chain> chains;
  std::fill(seen.begin(), seen.end(), 0);
  for (int32_t e = 0; e < n; ++e) {
    if (!g.alive[e] || g.degree(e) != 1 || seen[e]) continue;
    // walk from the end to the first node of degree != 2
    int32_t prev = e, cur = g.adj[e][0];
    double len = g.length(e, cur);
    while (g.degree(cur) == 2) {
      const int32_t next = g.adj[cur][0] == prev ? g.adj[cur][1] : g.adj[cur][0];
      len += g.length(cur, next);
      prev = cur, cur = next;
    }
    if (g.degree(cur) == 1) {  // a pure chain: the whole vessel, never a spur
      seen[cur] = 1;
      continue;
    }
    chains.push_back(Chain{e, cur, prev, len});
  }
  if (chains.empty()) return 0;
  // group by junction
  std::sort(chains.begin(), chains.end(), [](const Chain& a, const Chain& b) {
    return a.junction != b.junction ? a.junction < b.junction : a.end < b.end;
  });
  size_t removed = 0;
  std::vector<int32_t> doomed;
  for (size_t s = 0; s < chains.size();) {
    size_t t = s;
    while (t < chains.size() && chains[t].junction == chains[s].junction) ++t;
    const int32_t j = chains[s].junction;
    const double junction_threshold = std::max(prune_mm, prune_ratio * g.r0[j]);
    doomed.clear();
    for (size_t c = s; c < t; ++c) {
      // a vessel cut by the data's border is no spur however near the junction the cut is
      const double threshold = g.is_open(chains[c].end) ? prune_mm : junction_threshold;
      // short, or not much longer and ending inside the lumen beside the vessel's centreline
      const bool spur = chains[c].length < threshold ||
                        (chains[c].length < 3.0 * threshold && end_covered(g, chains[c].end, j, chains[c].length, ps));
      if (spur) doomed.push_back(static_cast<int32_t>(c));
    }
    // when the junction would be left with one branch or none, keep the spur that carries the
    // vessel on: the one whose end is farthest from where the remaining branch comes from (from
    // the junction when none remains)
    const int left = g.degree(j) - static_cast<int>(doomed.size());
    int32_t keep = -1;
    if (left <= 1 && !doomed.empty()) {
      Vec3 origin = g.p[j];
      if (left == 1) {
        int32_t next = -1;
        for (const int32_t v : g.adj[j]) {
          bool on_spur = false;
          for (const int32_t c : doomed) on_spur = on_spur || chains[c].last == v;
          if (!on_spur) next = v;
        }
        VASCULAB_DEMAND(next >= 0, "a junction's remaining branch was not found");
        int32_t prev = j, cur = next;
        while (g.degree(cur) == 2) {
          const int32_t nx = g.adj[cur][0] == prev ? g.adj[cur][1] : g.adj[cur][0];
          prev = cur, cur = nx;
        }
        origin = g.p[cur];
      }
      double far = -1.0;
      for (const int32_t c : doomed) {
        const double d = (g.p[chains[c].end] - origin).squaredNorm();
        if (d > far) far = d, keep = c;
      }
    }
    for (int32_t c : doomed) {
      if (c == keep) continue;
      int32_t prev = -1, cur = chains[c].end;
      while (cur != j) {
        const int32_t next = g.adj[cur][0] != prev ? g.adj[cur][0] : g.adj[cur][1];
        if (next == j) g.remove_neighbour(j, cur);
        g.kill(cur);
        ++removed;
        prev = cur, cur = next;
      }
    }
    s = t;
  }
  return removed;
}

size_t prune(WorkGraph& g, double prune_mm, double prune_ratio) {
  if (!(prune_mm > 0.0 || prune_ratio > 0.0)) return 0;
  PruneScratch ps;
  ps.seen.resize(g.size());
  ps.stamp.assign(g.size(), 0);
  size_t total = 0;
  for (;;) {
    const size_t removed = prune_pass(g, prune_mm, prune_ratio, ps);
    if (removed == 0) break;
    total += removed;
  }
  return total;
}

// merges points around each bifurcation into it; returns the number of points merged
size_t merge_bifurcations(WorkGraph& g, double ratio, MergeRadius mode) {
  if (!(ratio > 0.0)) return 0;
  const int32_t n = g.size();
  std::vector<int32_t> bifs;
  std::vector<char> is_bif(n, 0), merged(n, 0);
  for (int32_t i = 0; i < n; ++i)
    if (g.alive[i] && g.degree(i) >= 3) bifs.push_back(i), is_bif[i] = 1;
  std::sort(bifs.begin(), bifs.end(), [&](int32_t a, int32_t b) { return g.r[a] != g.r[b] ? g.r[a] > g.r[b] : a < b; });

  std::vector<int32_t> stamp(n, -1), group, queue, rewired;
  size_t count = 0;
  for (const int32_t b : bifs) {
    const Vec3 pb = g.p[b];
    const double rb = g.r[b];
    // breadth-first through merged points, the test always against b as it was
    group.clear();
    queue.assign(1, b);
    stamp[b] = b;
    for (size_t qi = 0; qi < queue.size(); ++qi) {
      for (const int32_t q : g.adj[queue[qi]]) {
        if (stamp[q] == b) continue;
        stamp[q] = b;
        if (is_bif[q] || merged[q] || g.is_open(q)) continue;
        if ((g.p[q] - pb).norm() < ratio * (rb + g.r[q])) {
          merged[q] = 1;
          group.push_back(q);
          queue.push_back(q);
        }
      }
    }
    if (group.empty()) continue;
    count += group.size();

    // new sphere: radius-weighted mean position; radius accumulated pairwise in merge order
    Vec3 weighted = rb * pb;
    double weight = rb;
    Vec3 centre = pb;  // Enclosing: centre of the enclosing sphere so far; Thesis: the mean so far
    double radius = rb;
    for (const int32_t q : group) {
      const double rq = g.r[q];
      const double d = (g.p[q] - centre).norm();
      if (mode == MergeRadius::Thesis) {
        radius = radius + rq + d;
        weighted += rq * g.p[q];
        weight += rq;
        centre = weighted / weight;
      } else {
        weighted += rq * g.p[q];
        weight += rq;
        if (radius >= d + rq) continue;  // already inside
        if (rq >= d + radius) {
          centre = g.p[q], radius = rq;
          continue;
        }
        const double nr = 0.5 * (d + radius + rq);
        centre = centre + (g.p[q] - centre) * ((nr - radius) / d);
        radius = nr;
      }
    }
    g.p[b] = weighted / weight;
    g.r[b] = radius;

    // contract: b takes every edge of the group that leaves it
    for (const int32_t q : group) stamp[q] = -2 - b;  // group marker
    auto in_group = [&](int32_t t) { return t == b || stamp[t] == -2 - b; };
    rewired.clear();
    for (const int32_t t : g.adj[b])
      if (!in_group(t)) rewired.push_back(t);
    for (const int32_t q : group)
      for (const int32_t t : g.adj[q])
        if (!in_group(t)) rewired.push_back(t);
    std::sort(rewired.begin(), rewired.end());
    rewired.erase(std::unique(rewired.begin(), rewired.end()), rewired.end());
    for (const int32_t t : rewired) {
      auto& v = g.adj[t];
      v.erase(std::remove_if(v.begin(), v.end(), in_group), v.end());
      v.push_back(b);
    }
    g.adj[b] = rewired;
    for (const int32_t q : group) {
      g.kill(q);
      stamp[q] = b;
    }
  }
  return count;
}

// connected parts of the live nodes: part id per node (-1 when dead), and the number of parts
int32_t label_parts(const WorkGraph& g, std::vector<int32_t>& part) {
  const int32_t n = g.size();
  part.assign(n, -1);
  int32_t parts = 0;
  std::vector<int32_t> stack;
  for (int32_t s = 0; s < n; ++s) {
    if (!g.alive[s] || part[s] >= 0) continue;
    part[s] = parts;
    stack.assign(1, s);
    while (!stack.empty()) {
      const int32_t u = stack.back();
      stack.pop_back();
      for (const int32_t v : g.adj[u])
        if (part[v] < 0) part[v] = parts, stack.push_back(v);
    }
    ++parts;
  }
  return parts;
}

size_t drop_small_parts(WorkGraph& g, double prune_mm, double prune_ratio) {
  std::vector<int32_t> part;
  const int32_t parts = label_parts(g, part);
  std::vector<double> length(parts, 0.0), max_r(parts, 0.0);
  std::vector<char> has_edge(parts, 0);
  for (int32_t i = 0; i < g.size(); ++i) {
    if (part[i] < 0) continue;
    max_r[part[i]] = std::max(max_r[part[i]], g.r0[i]);
    for (const int32_t j : g.adj[i]) {
      has_edge[part[i]] = 1;
      if (j > i) length[part[i]] += g.length(i, j);
    }
  }
  std::vector<char> drop(parts, 0);
  size_t dropped = 0;
  for (int32_t c = 0; c < parts; ++c) {
    if (!has_edge[c] || length[c] < std::max(prune_mm, prune_ratio * max_r[c])) drop[c] = 1, ++dropped;
  }
  for (int32_t i = 0; i < g.size(); ++i)
    if (part[i] >= 0 && drop[part[i]]) g.kill(i);
  return dropped;
}

// joins ends to overlapping nodes that the graph reaches only the long way round
size_t close_loops(WorkGraph& g, double loop_factor) {
  const int32_t n = g.size();
  std::vector<int32_t> live;
  std::vector<Vec3> c;
  std::vector<double> rad;
  for (int32_t i = 0; i < n; ++i)
    if (g.alive[i]) live.push_back(i), c.push_back(g.p[i]), rad.push_back(g.r[i]);
  if (live.size() < 3) return 0;
  SphereTree tree;
  tree.build(c, rad);

  struct Candidate {
    double gap;
    int32_t node;
    double need;  // the path must be longer than this
  };
  std::vector<Candidate> cands;
  std::vector<double> dist(n, kInf);
  std::vector<int32_t> touched, stack;
  using Item = std::pair<double, int32_t>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> heap;
  std::vector<int32_t> part;
  label_parts(g, part);
  size_t closed = 0;
  for (int32_t e = 0; e < n; ++e) {
    if (!g.alive[e] || g.degree(e) != 1) continue;
    const Vec3 pe = g.p[e];
    const double re = g.r[e];
    // overlapping spheres, not e and not its neighbour
    cands.clear();
    stack.assign(1, 0);
    while (!stack.empty()) {
      const SphereTree::Node& nd = tree.nodes[stack.back()];
      stack.pop_back();
      if (tree.box_distance(nd, pe.x(), pe.y(), pe.z()) >= re + nd.max_r) continue;
      if (nd.left >= 0) {
        stack.push_back(nd.left), stack.push_back(nd.right);
        continue;
      }
      for (int32_t k = nd.begin; k < nd.end; ++k) {
        const int32_t j = live[tree.order[k]];
        if (j == e || j == g.adj[e][0] || part[j] != part[e]) continue;  // loops, not bridges
        const double d = (g.p[j] - pe).norm();
        if (d < re + g.r[j]) cands.push_back(Candidate{d - re - g.r[j], j, loop_factor * (d + re + g.r[j])});
      }
    }
    if (cands.empty()) continue;
    double cutoff = 0.0;
    for (const Candidate& cd : cands) cutoff = std::max(cutoff, cd.need);
    // graph distances from e up to the cutoff
    dist[e] = 0.0;
    touched.assign(1, e);
    heap.push({0.0, e});
    while (!heap.empty()) {
      const auto [du, u] = heap.top();
      heap.pop();
      if (du > dist[u]) continue;
      for (const int32_t v : g.adj[u]) {
        const double dv = du + g.length(u, v);
        if (dv < dist[v] && dv <= cutoff) {
          if (dist[v] == kInf) touched.push_back(v);
          dist[v] = dv;
          heap.push({dv, v});
        }
      }
    }
    int32_t pick = -1;
    double pick_gap = kInf;
    for (const Candidate& cd : cands) {
      if (!(dist[cd.node] > cd.need)) continue;
      if (pick < 0 || cd.gap < pick_gap || (cd.gap == pick_gap && cd.node < pick)) pick = cd.node, pick_gap = cd.gap;
    }
    for (const int32_t t : touched) dist[t] = kInf;
    if (pick < 0) continue;
    g.adj[e].push_back(pick);
    g.adj[pick].push_back(e);
    ++closed;
  }
  return closed;
}

void check_option(const char* name, double value) {
  if (!(std::isfinite(value) && value >= 0.0))
    throw InputError(name, std::to_string(value) + " is not accepted; a finite value >= 0 is needed");
}

}  // namespace

CentrelineGraph build_centreline_graph(const std::vector<Vec3>& centres_mm, const std::vector<double>& radii_mm,
                                       const CentrelineGraphOptions& options, CentrelineGraphStats* stats,
                                       const CentrelineGraphHints* hints) {
  check_spheres(centres_mm, radii_mm);
  if (centres_mm.size() < 2)
    throw InputError("points", std::to_string(centres_mm.size()) + " points; at least 2 are needed for a centreline");
  check_option("--merge-ratio", options.merge_ratio);
  check_option("--prune-mm", options.prune_mm);
  check_option("--prune-ratio", options.prune_ratio);
  check_option("--loop-factor", options.loop_factor);

  CentrelineGraphStats st;
  st.input_points = centres_mm.size();
  const int32_t n = static_cast<int32_t>(centres_mm.size());

  WorkGraph g;
  g.p = centres_mm;
  g.r = radii_mm;
  g.r0 = radii_mm;
  g.adj.resize(n);
  g.alive.assign(n, 1);
  const std::vector<GapEdge> tree = sphere_gap_mst(centres_mm, radii_mm);
  if (hints && !hints->open_end.empty()) {
    if (hints->open_end.size() != centres_mm.size())
      throw InputError("points", "open-end flags: " + std::to_string(hints->open_end.size()) + " for " +
                                     std::to_string(centres_mm.size()) + " points");
    g.open = hints->open_end;
  }
  const bool use_links = hints && hints->linked;
  auto kept = [&](const GapEdge& e) {
    return options.force_connected || e.gap_mm < 0.0 ||
           (use_links && hints->linked(centres_mm[static_cast<size_t>(e.a)], centres_mm[static_cast<size_t>(e.b)]));
  };
  // the predicate may be costly: ask it once per edge
  std::vector<char> keep_edge(tree.size());
  for (size_t k = 0; k < tree.size(); ++k) keep_edge[k] = kept(tree[k]) ? 1 : 0;
  {
    std::vector<int32_t> degree(n, 0);
    for (size_t k = 0; k < tree.size(); ++k)
      if (keep_edge[k]) ++degree[tree[k].a], ++degree[tree[k].b];
    for (int32_t i = 0; i < n; ++i) g.adj[i].reserve(degree[i]);
  }
  for (size_t k = 0; k < tree.size(); ++k) {
    if (!keep_edge[k]) continue;
    const GapEdge& e = tree[k];
    g.adj[e.a].push_back(e.b);
    g.adj[e.b].push_back(e.a);
    ++st.tree_edges_kept;
  }

  st.pruned_points += prune(g, options.prune_mm, options.prune_ratio);
  st.merged_points = merge_bifurcations(g, options.merge_ratio, options.merge_radius);
  st.pruned_points += prune(g, options.prune_mm, options.prune_ratio);
  if (options.drop_small_parts) st.dropped_parts = drop_small_parts(g, options.prune_mm, options.prune_ratio);
  if (options.allow_loops) {
    st.loops_closed = close_loops(g, options.loop_factor);
    // the end left facing a closed loop is now a spur of the node it was joined to
    if (st.loops_closed > 0) st.pruned_points += prune(g, options.prune_mm, options.prune_ratio);
  }

  // survivors in input order
  CentrelineGraph out;
  std::vector<int32_t> renum(n, -1);
  for (int32_t i = 0; i < n; ++i) {
    if (!g.alive[i]) continue;
    renum[i] = static_cast<int32_t>(out.nodes.size());
    out.nodes.push_back(Centreline::Node{g.p[i], g.r[i]});
  }
  for (int32_t i = 0; i < n; ++i) {
    if (!g.alive[i]) continue;
    std::sort(g.adj[i].begin(), g.adj[i].end());
    for (const int32_t j : g.adj[i])
      if (j > i) out.edges.push_back({renum[i], renum[j]});
  }
  std::vector<int32_t> part;
  st.parts = static_cast<size_t>(label_parts(g, part));
  if (stats) *stats = st;
  return out;
}

}  // namespace vasculab
