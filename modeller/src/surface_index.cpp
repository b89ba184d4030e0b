// Closest points on a triangle surface (surface_index.h): a binned-SAH binary tree collapsed into
// flat four-wide nodes, a branch-free point-triangle distance for the search and the closest
// feature (face, edge or vertex) of the winner, and Baerentzen and Aanaes's angle-weighted
// pseudo-normals for the sign.
#include "vasculab/modeller/surface_index.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include "vasculab/common/error.h"

namespace vasculab {

namespace {

constexpr int kLeafSize = 4;     // triangles a leaf holds at most
constexpr int kWidth = 4;        // children a node holds
constexpr int kMaxDepth = 64;    // of the binary tree the nodes are made from
constexpr int kStackSize = 192;  // the query's stack: kWidth - 1 entries a level at most
constexpr int kSahDepth = 32;    // levels split by SAH; deeper ones by the median (31 more at most)
constexpr int kSahBins = 16;     // centroid bins per axis for SAH
constexpr double kInf = std::numeric_limits<double>::infinity();

// where on a triangle the closest point lies
enum Feature : int { kFace = 0, kEdgeAB = 1, kEdgeBC = 2, kEdgeCA = 3, kVertexA = 4, kVertexB = 5, kVertexC = 6 };

// a triangle is degenerate when its height is below this fraction of its longest edge
constexpr double kDegenerateRatio = 1e-12;

Vec3 unit_or_zero(const Vec3& v) {
  const double n = v.norm();
  return n > 0.0 && std::isfinite(n) ? Vec3(v / n) : Vec3(Vec3::Zero());
}

// squared distance from p to triangle abc without branches, for the search: to the projection on
// the face when it falls inside, else to the nearest of the sides' clamped projections. `inv` holds
// 1 / |ab|^2, 1 / |bc|^2, 1 / |ca|^2 and 1 / |ab x ac|^2, each 0 where the side or the area is
// zero, so that a zero-area triangle is its sides and a zero-length side its vertex.
inline double triangle_distance2(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, const double (&inv)[4]) {
  const Vec3 ab = b - a, ac = c - a, bc = c - b, ap = p - a, bp = p - b, cp = p - c;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap), d3 = ab.dot(bp), d4 = ac.dot(bp), d5 = ab.dot(cp), d6 = ac.dot(cp);
  // Ericson's barycentric numerators of the projection (Real-Time Collision Detection 5.1.5)
  const double va = d3 * d6 - d5 * d4, vb = d5 * d2 - d1 * d6, vc = d1 * d4 - d3 * d2;
  const bool inside = (va >= 0.0) & (vb >= 0.0) & (vc >= 0.0) & (inv[3] > 0.0);
  const double face2 = (ap - ab * (vb * inv[3]) - ac * (vc * inv[3])).squaredNorm();
  const Eigen::Array3d s = (Eigen::Array3d(d1, d4 - d3, -d6) * Eigen::Array3d(inv[0], inv[1], inv[2])).max(0.0).min(1.0);
  const double side2 = std::min({(ap - ab * s[0]).squaredNorm(), (bp - bc * s[1]).squaredNorm(), (cp + ac * s[2]).squaredNorm()});
  return inside ? face2 : side2;
}

// squared distance from p to the segment ab, the closest point q, and which part holds it
// (0: a, 1: inside, 2: b)
inline double closest_on_segment(const Vec3& p, const Vec3& a, const Vec3& b, Vec3& q, int& part) {
  const Vec3 ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0.0 ? (p - a).dot(ab) / len2 : 0.0;
  if (t <= 0.0) {
    q = a;
    part = 0;
  } else if (t >= 1.0) {
    q = b;
    part = 2;
  } else {
    q = a + ab * t;
    part = 1;
  }
  return (p - q).squaredNorm();
}

// the nearest point of a zero-area triangle: the nearest of its three sides (first wins ties)
double closest_on_flat(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, Vec3& q, int& feature) {
  const Vec3* v[3] = {&a, &b, &c};
  double best = kInf;
  q = a;
  feature = kVertexA;
  for (int e = 0; e < 3; ++e) {
    Vec3 s;
    int part = 0;
    const double d2 = closest_on_segment(p, *v[e], *v[(e + 1) % 3], s, part);
    if (d2 < best) {
      best = d2;
      q = s;
      feature = part == 1 ? kEdgeAB + e : kVertexA + (part == 0 ? e : (e + 1) % 3);
    }
  }
  return best;
}

// squared distance from p to triangle abc, its closest point q and the feature holding q, for the
// nearest triangle found (Ericson, Real-Time Collision Detection 5.1.5: exact comparisons, so that
// a point on an edge or a vertex gets that feature); inv_area2 = 1 / |ab x ac|^2, 0 for a zero-area
// triangle
inline double closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, double inv_area2, Vec3& q,
                                  int& feature) {
  if (inv_area2 == 0.0) return closest_on_flat(p, a, b, c, q, feature);
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) {
    q = a;
    feature = kVertexA;
    return ap.squaredNorm();
  }
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) {
    q = b;
    feature = kVertexB;
    return bp.squaredNorm();
  }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    q = a + ab * (d1 / (d1 - d3));
    feature = kEdgeAB;
    return (p - q).squaredNorm();
  }
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) {
    q = c;
    feature = kVertexC;
    return cp.squaredNorm();
  }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    q = a + ac * (d2 / (d2 - d6));
    feature = kEdgeCA;
    return (p - q).squaredNorm();
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    q = b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    feature = kEdgeBC;
    return (p - q).squaredNorm();
  }
  q = a + ab * (vb * inv_area2) + ac * (vc * inv_area2);
  feature = kFace;
  return (p - q).squaredNorm();
}

// a float no greater (round_down) or no smaller (round_up) than x
float round_down(double x) {
  float f = static_cast<float>(x);
  if (double(f) > x) f = std::nextafter(f, -std::numeric_limits<float>::infinity());
  return f;
}
float round_up(double x) {
  float f = static_cast<float>(x);
  if (double(f) < x) f = std::nextafter(f, std::numeric_limits<float>::infinity());
  return f;
}

double half_area(const Vec3& lo, const Vec3& hi) {
  const Vec3 e = (hi - lo).cwiseMax(0.0);
  return e.x() * e.y() + e.y() * e.z() + e.z() * e.x();
}

// splits order[begin, end) at the median centroid along the centroids' longest extent (ties by
// triangle index, so that a mesh always gives the same tree); returns the middle
int32_t median_split(std::vector<int32_t>& order, int32_t begin, int32_t end, const std::vector<Vec3>& centroid, const Vec3& clo,
                     const Vec3& chi) {
  int axis = 0;
  (chi - clo).maxCoeff(&axis);
  const int32_t mid = begin + (end - begin) / 2;
  std::nth_element(order.begin() + begin, order.begin() + mid, order.begin() + end, [&](int32_t x, int32_t y) {
    const double cx = centroid[static_cast<size_t>(x)][axis], cy = centroid[static_cast<size_t>(y)][axis];
    return cx < cy || (cx == cy && x < y);
  });
  return mid;
}

// splits order[begin, end) where the surface area heuristic over kSahBins centroid bins per axis
// is least (Wald 2007); returns the first index of the right part, or -1 when no bin boundary
// separates the centroids
int32_t sah_split(std::vector<int32_t>& order, int32_t begin, int32_t end, const std::vector<Vec3>& centroid, const std::vector<Vec3>& tlo,
                  const std::vector<Vec3>& thi, const Vec3& clo, const Vec3& chi) {
  double best_cost = kInf;
  int best_axis = -1, best_bin = 0;
  auto bin_of = [&](size_t t, int axis) {
    const double e = chi[axis] - clo[axis];
    return std::min(kSahBins - 1, static_cast<int>((centroid[t][axis] - clo[axis]) / e * kSahBins));
  };
  for (int axis = 0; axis < 3; ++axis) {
    if (!(chi[axis] - clo[axis] > 0.0)) continue;
    Vec3 blo[kSahBins], bhi[kSahBins];
    int count[kSahBins] = {};
    for (int b = 0; b < kSahBins; ++b) blo[b] = Vec3::Constant(kInf), bhi[b] = -blo[b];
    for (int32_t i = begin; i < end; ++i) {
      const auto t = static_cast<size_t>(order[static_cast<size_t>(i)]);
      const int b = bin_of(t, axis);
      ++count[b];
      blo[b] = blo[b].cwiseMin(tlo[t]), bhi[b] = bhi[b].cwiseMax(thi[t]);
    }
    // cost of cutting before bin b: area x count on either side
    double right_cost[kSahBins] = {};
    Vec3 lo = Vec3::Constant(kInf), hi = -lo;
    int n = 0;
    for (int b = kSahBins - 1; b > 0; --b) {
      lo = lo.cwiseMin(blo[b]), hi = hi.cwiseMax(bhi[b]), n += count[b];
      right_cost[b] = n > 0 ? half_area(lo, hi) * n : kInf;
    }
    lo = Vec3::Constant(kInf), hi = -lo, n = 0;
    for (int b = 1; b < kSahBins; ++b) {
      lo = lo.cwiseMin(blo[b - 1]), hi = hi.cwiseMax(bhi[b - 1]), n += count[b - 1];
      const double cost = n > 0 ? half_area(lo, hi) * n + right_cost[b] : kInf;
      if (cost < best_cost) best_cost = cost, best_axis = axis, best_bin = b;
    }
  }
  if (best_axis < 0) return -1;
  const auto it = std::partition(order.begin() + begin, order.begin() + end,
                                 [&](int32_t t) { return bin_of(static_cast<size_t>(t), best_axis) < best_bin; });
  const auto mid = static_cast<int32_t>(it - order.begin());
  return mid > begin && mid < end ? mid : -1;
}

}  // namespace

SurfaceIndex::SurfaceIndex(const SurfaceMesh& mesh) {
  const auto& V = mesh.vertices_mm;
  const auto& F = mesh.triangles;
  const size_t nv = V.size(), nt = F.size();
  if (nt > static_cast<size_t>(std::numeric_limits<int32_t>::max() / 3))
    throw InputError("surface", "has " + std::to_string(nt) + " triangles: accepted at most " +
                                    std::to_string(std::numeric_limits<int32_t>::max() / 3));
  // input checks: indices in range, referenced vertices finite
  std::vector<char> used(nv, 0);
  for (size_t t = 0; t < nt; ++t)
    for (int k = 0; k < 3; ++k) {
      const int32_t v = F[t][static_cast<size_t>(k)];
      if (v < 0 || static_cast<size_t>(v) >= nv)
        throw InputError("surface", "triangle " + std::to_string(t) + " has vertex index " + std::to_string(v) +
                                        (nv == 0 ? std::string(": the surface has no vertices")
                                                 : ": accepted 0 to " + std::to_string(nv - 1) + " (the surface has " +
                                                       std::to_string(nv) + " vertices)"));
      used[static_cast<size_t>(v)] = 1;
    }
  for (size_t v = 0; v < nv; ++v)
    if (used[v] && !V[v].allFinite())
      throw InputError("surface", "vertex " + std::to_string(v) + " is not finite: accepted finite positions in mm");
  if (nt == 0) return;

  auto vert = [&](size_t t, int k) -> const Vec3& { return V[static_cast<size_t>(F[t][static_cast<size_t>(k)])]; };

  // face normals; zero-area triangles get none (inv_area2 0) and add nothing to the pseudo-normals
  std::vector<Vec3> face(nt, Vec3::Zero());
  std::vector<double> inv_area2(nt, 0.0);
  for (size_t t = 0; t < nt; ++t) {
    const Vec3 ab = vert(t, 1) - vert(t, 0), ac = vert(t, 2) - vert(t, 0), bc = vert(t, 2) - vert(t, 1);
    const Vec3 n = ab.cross(ac);
    const double area2 = n.squaredNorm();
    const double longest2 = std::max({ab.squaredNorm(), ac.squaredNorm(), bc.squaredNorm()});
    // twice the area = height * longest edge
    if (!(area2 > kDegenerateRatio * kDegenerateRatio * longest2 * longest2) || !(1.0 / area2 < kInf)) continue;
    face[t] = n / std::sqrt(area2);
    inv_area2[t] = 1.0 / area2;
  }

  // vertex pseudo-normals: the incident faces' normals weighted by their angle at the vertex
  std::vector<Vec3> vertex(nv, Vec3::Zero());
  for (size_t t = 0; t < nt; ++t) {
    if (inv_area2[t] == 0.0) continue;
    for (int k = 0; k < 3; ++k) {
      const Vec3 u = vert(t, (k + 1) % 3) - vert(t, k), w = vert(t, (k + 2) % 3) - vert(t, k);
      const double angle = std::atan2(u.cross(w).norm(), u.dot(w));
      vertex[static_cast<size_t>(F[t][static_cast<size_t>(k)])] += angle * face[t];
    }
  }
  for (Vec3& n : vertex) n = unit_or_zero(n);

  // edge pseudo-normals: the sum of the faces sharing the edge (matched by vertex indices, sorted
  // so that the result does not depend on hashing); an edge with no non-degenerate face takes the
  // sum of its ends' normals
  std::vector<std::pair<uint64_t, uint32_t>> half(3 * nt);
  for (size_t t = 0; t < nt; ++t)
    for (int k = 0; k < 3; ++k) {
      const auto u = static_cast<uint32_t>(F[t][static_cast<size_t>(k)]);
      const auto w = static_cast<uint32_t>(F[t][static_cast<size_t>((k + 1) % 3)]);
      half[3 * t + static_cast<size_t>(k)] = {(uint64_t(std::min(u, w)) << 32) | std::max(u, w), static_cast<uint32_t>(3 * t + k)};
    }
  std::sort(half.begin(), half.end());
  std::vector<Vec3> edge(3 * nt, Vec3::Zero());
  for (size_t g = 0; g < half.size();) {
    size_t h = g;
    Vec3 sum = Vec3::Zero();
    for (; h < half.size() && half[h].first == half[g].first; ++h) sum += face[half[h].second / 3];
    Vec3 n = unit_or_zero(sum);
    if (n.squaredNorm() == 0.0) {
      const uint64_t key = half[g].first;
      n = unit_or_zero(vertex[static_cast<size_t>(key >> 32)] + vertex[static_cast<size_t>(key & 0xffffffffu)]);
    }
    for (; g < h; ++g) edge[half[g].second] = n;
  }

  // a binary tree first: depth-first nodes (left child next), binned SAH splits
  std::vector<Vec3> centroid(nt), tlo(nt), thi(nt);
  for (size_t t = 0; t < nt; ++t) {
    centroid[t] = (vert(t, 0) + vert(t, 1) + vert(t, 2)) / 3.0;
    tlo[t] = vert(t, 0).cwiseMin(vert(t, 1)).cwiseMin(vert(t, 2));
    thi[t] = vert(t, 0).cwiseMax(vert(t, 1)).cwiseMax(vert(t, 2));
  }
  std::vector<int32_t> order(nt);
  for (size_t t = 0; t < nt; ++t) order[t] = static_cast<int32_t>(t);
  struct Binary {
    Vec3 lo, hi;
    int32_t right = -1, begin = 0, count = 0;  // count 0: an inner node
  };
  std::vector<Binary> tree;
  tree.reserve(nt);
  struct Task {
    int32_t parent, begin, end, depth;  // parent < 0: the root or a left child
  };
  std::vector<Task> tasks{{-1, 0, static_cast<int32_t>(nt), 0}};
  while (!tasks.empty()) {
    const Task task = tasks.back();
    tasks.pop_back();
    const auto at = static_cast<int32_t>(tree.size());
    if (task.parent >= 0) tree[static_cast<size_t>(task.parent)].right = at;
    Binary node;
    node.lo = Vec3::Constant(kInf), node.hi = -node.lo;
    Vec3 clo = node.lo, chi = node.hi;
    for (int32_t i = task.begin; i < task.end; ++i) {
      const auto t = static_cast<size_t>(order[static_cast<size_t>(i)]);
      node.lo = node.lo.cwiseMin(tlo[t]), node.hi = node.hi.cwiseMax(thi[t]);
      clo = clo.cwiseMin(centroid[t]), chi = chi.cwiseMax(centroid[t]);
    }
    const int32_t n = task.end - task.begin;
    VASCULAB_DEMAND(task.depth < kMaxDepth, "surface index deeper than its query stack");
    if (n <= kLeafSize) {
      node.begin = task.begin;
      node.count = n;
      tree.push_back(node);
      continue;
    }
    tree.push_back(node);
    // SAH near the root, medians deeper down: at most kSahDepth + 31 levels
    int32_t mid = task.depth < kSahDepth ? sah_split(order, task.begin, task.end, centroid, tlo, thi, clo, chi) : -1;
    if (mid < 0) mid = median_split(order, task.begin, task.end, centroid, clo, chi);
    tasks.push_back({at, mid, task.end, task.depth + 1});
    tasks.push_back({-1, task.begin, mid, task.depth + 1});
  }

  // then the query's nodes, four children each: a binary node's children, the largest inner one
  // replaced by its own two while there is room (depth-first, so that a subtree stays together)
  struct Collapse {
    int32_t binary, parent, slot, depth;
  };
  std::vector<Collapse> todo{{0, -1, 0, 0}};
  nodes_.reserve(tree.size() / 2 + 1);
  while (!todo.empty()) {
    const Collapse job = todo.back();
    todo.pop_back();
    const auto at = static_cast<int32_t>(nodes_.size());
    VASCULAB_DEMAND(3 * (job.depth + 1) <= kStackSize, "surface index deeper than its query stack");
    if (job.parent >= 0) nodes_[static_cast<size_t>(job.parent)].first[job.slot] = at;
    int32_t kids[kWidth];
    int n = 0;
    const Binary& b = tree[static_cast<size_t>(job.binary)];
    if (b.count > 0) {
      kids[n++] = job.binary;  // a single leaf: the root holds it
    } else {
      kids[n++] = job.binary + 1;
      kids[n++] = b.right;
      while (n < kWidth) {
        int widest = -1;
        double area = -1.0;
        for (int k = 0; k < n; ++k) {
          const Binary& c = tree[static_cast<size_t>(kids[k])];
          if (c.count == 0 && half_area(c.lo, c.hi) > area) area = half_area(c.lo, c.hi), widest = k;
        }
        if (widest < 0) break;
        const int32_t w = kids[widest];
        kids[widest] = w + 1;
        kids[n++] = tree[static_cast<size_t>(w)].right;
      }
    }
    Node node;
    for (int k = 0; k < kWidth; ++k) {
      const Binary* c = k < n ? &tree[static_cast<size_t>(kids[k])] : nullptr;
      for (int a = 0; a < 3; ++a) {
        node.lo[a][k] = c ? round_down(c->lo[a]) : std::numeric_limits<float>::infinity();
        node.hi[a][k] = c ? round_up(c->hi[a]) : -std::numeric_limits<float>::infinity();
      }
      node.first[k] = c && c->count > 0 ? c->begin : -1;  // an inner child's index is set when it is made
      node.count[k] = c ? c->count : 0;
    }
    nodes_.push_back(node);
    for (int k = n - 1; k >= 0; --k)
      if (tree[static_cast<size_t>(kids[k])].count == 0) todo.push_back({kids[k], at, k, job.depth + 1});
  }

  // triangles and their normals in leaf order
  triangles_.resize(nt);
  normals_.resize(nt);
  for (size_t i = 0; i < nt; ++i) {
    const auto t = static_cast<size_t>(order[i]);
    Triangle& tri = triangles_[i];
    tri.a = vert(t, 0), tri.b = vert(t, 1), tri.c = vert(t, 2);
    for (int k = 0; k < 3; ++k) {
      const double len2 = (vert(t, (k + 1) % 3) - vert(t, k)).squaredNorm();
      tri.inv[k] = len2 > 0.0 && 1.0 / len2 < kInf ? 1.0 / len2 : 0.0;
    }
    tri.inv[3] = inv_area2[t];
    tri.n = face[t];  // zero for a zero-area triangle, whose face is never the closest feature
    Normals& nm = normals_[i];
    nm.face = face[t];
    for (int k = 0; k < 3; ++k) {
      nm.edge[k] = edge[3 * t + static_cast<size_t>(k)];
      nm.vertex[k] = vertex[static_cast<size_t>(F[t][static_cast<size_t>(k)])];
    }
    nm.triangle = static_cast<int32_t>(t);
  }
  leaf_of_.assign(nt, 0);
  for (size_t i = 0; i < nt; ++i) leaf_of_[static_cast<size_t>(order[i])] = static_cast<int32_t>(i);
}

namespace {

// squared distances from p to a node's child boxes (0 inside; infinity for a missing child), all
// at once and without branches
inline Eigen::Array4d child_distances2(const float (&lo)[3][4], const float (&hi)[3][4], const Vec3& p) {
  Eigen::Array4d s = Eigen::Array4d::Zero();
  for (int a = 0; a < 3; ++a) {
    const Eigen::Array4d l = Eigen::Map<const Eigen::Array4f>(lo[a]).cast<double>();
    const Eigen::Array4d h = Eigen::Map<const Eigen::Array4f>(hi[a]).cast<double>();
    const Eigen::Array4d e = (l - p[a]).max(p[a] - h).max(0.0);
    s += e * e;
  }
  return s;
}

}  // namespace

bool SurfaceIndex::closest(const Vec3& p_mm, double max_distance_mm, SurfaceHit& hit, int hint_triangle) const {
  if (triangles_.empty() || !(max_distance_mm >= 0.0) || !p_mm.allFinite()) return false;
  double best2 = max_distance_mm * max_distance_mm;
  bool found = false;
  int32_t best = -1;
  // a hint (the last query's triangle) bounds the search from the start; ties go to the lowest
  // mesh index, so the answer does not depend on the hint or the visiting order
  auto consider = [&](int32_t i, double d2) {
    const bool better = d2 < best2 || (d2 == best2 && (!found || normals_[static_cast<size_t>(i)].triangle <
                                                                      normals_[static_cast<size_t>(best)].triangle));
    best = better ? i : best;
    best2 = better ? d2 : best2;
    found = found || better;
  };
  if (hint_triangle >= 0 && static_cast<size_t>(hint_triangle) < leaf_of_.size()) {
    const int32_t i = leaf_of_[static_cast<size_t>(hint_triangle)];
    const Triangle& t = triangles_[static_cast<size_t>(i)];
    consider(i, triangle_distance2(p_mm, t.a, t.b, t.c, t.inv));
  }
  // inner nodes still to visit, with their box distances
  struct Entry {
    int32_t node;
    double d2;
  };
  Entry stack[kStackSize];
  int top = 0;
  int32_t at = 0;
  for (;;) {
    const Node& node = nodes_[static_cast<size_t>(at)];
    const Eigen::Array4d d = child_distances2(node.lo, node.hi, p_mm);
    // the children in reach, nearest first
    int near[kWidth];
    int n = 0;
    for (int c = 0; c < kWidth; ++c) {
      if (!(d[c] <= best2)) continue;
      int k = n++;
      for (; k > 0 && d[near[k - 1]] > d[c]; --k) near[k] = near[k - 1];
      near[k] = c;
    }
    // leaves' triangles at once; the nearest inner child next, the others later (nearest on top)
    int32_t next = -1;
    int pushed = top;
    for (int k = 0; k < n; ++k) {
      const int c = near[k];
      if (node.count[c] == 0) {
        if (node.first[c] < 0 || !(d[c] <= best2)) continue;  // missing, or out of reach now
        if (next < 0) {
          next = node.first[c];
        } else {
          stack[top++] = {node.first[c], d[c]};
        }
        continue;
      }
      if (!(d[c] <= best2)) continue;
      for (int32_t i = node.first[c], end = node.first[c] + node.count[c]; i < end; ++i) {
        const Triangle& t = triangles_[static_cast<size_t>(i)];
        // no nearer than its plane
        const double h = (p_mm - t.a).dot(t.n);
        if (h * h > best2) continue;
        // the first within the bound counts even at the bound; later ones must be nearer, or as
        // near with a lower mesh index
        consider(i, triangle_distance2(p_mm, t.a, t.b, t.c, t.inv));
      }
    }
    // the entries just pushed came nearest first: reverse them so that the nearest pops first
    std::reverse(stack + pushed, stack + top);
    if (next >= 0) {
      at = next;
      continue;
    }
    // the next node still in reach
    while (top > 0 && !(stack[top - 1].d2 <= best2)) --top;
    if (top == 0) break;
    at = stack[--top].node;
  }
  if (!found) return false;

  // the nearest triangle's closest point and feature
  const Triangle& t = triangles_[static_cast<size_t>(best)];
  Vec3 best_q;
  int best_feature = kFace;
  closest_on_triangle(p_mm, t.a, t.b, t.c, t.inv[3], best_q, best_feature);
  const Normals& nm = normals_[static_cast<size_t>(best)];
  Vec3 n = best_feature == kFace ? nm.face : best_feature <= kEdgeCA ? nm.edge[best_feature - kEdgeAB] : nm.vertex[best_feature - kVertexA];
  const Vec3 d = p_mm - best_q;
  const double dist = d.norm();
  // a feature with no non-degenerate face around it: the direction to p (distance positive)
  if (n.squaredNorm() == 0.0) n = dist > 0.0 ? Vec3(d / dist) : Vec3(Vec3::UnitZ());
  hit.point_mm = best_q;
  hit.normal = n;
  // Phong: the vertex normals blended by the closest point's barycentric coordinates (sub-triangle
  // areas against the face normal; the closest point lies in the triangle, so all are >= 0)
  hit.smooth_normal = n;
  const double area2 = (t.b - t.a).cross(t.c - t.a).dot(t.n);
  if (area2 > 0.0) {
    const double la = (t.b - best_q).cross(t.c - best_q).dot(t.n) / area2;
    const double lb = (t.c - best_q).cross(t.a - best_q).dot(t.n) / area2;
    const Vec3 blend = la * nm.vertex[0] + lb * nm.vertex[1] + (1.0 - la - lb) * nm.vertex[2];
    if (blend.squaredNorm() > 1e-12) hit.smooth_normal = blend.normalized();
  }
  hit.signed_distance_mm = d.dot(n) < 0.0 ? -dist : dist;
  hit.triangle = nm.triangle;
  return true;
}

}  // namespace vasculab
