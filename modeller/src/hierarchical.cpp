// Hierarchical segmentation by constrained mutual-minimum region merging (rule in hierarchical.h).
#include "vasculab/modeller/hierarchical.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"

namespace vasculab {

namespace {

constexpr uint32_t kNone = std::numeric_limits<uint32_t>::max();

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// nearest voxel of a mark, or InputError naming its source
std::array<int64_t, 3> mark_voxel(const ImageGeometry& g, const Mark& m) {
  const Vec3 q = g.physical_to_index(m.position_mm);
  std::array<int64_t, 3> ijk;
  for (int a = 0; a < 3; ++a) {
    ijk[a] = static_cast<int64_t>(std::llround(q[a]));
    if (ijk[a] < 0 || ijk[a] >= g.size[a])
      throw InputError(m.source.empty() ? "--marks" : m.source,
                       "mark " + num(m.position_mm.x()) + "," + num(m.position_mm.y()) + "," + num(m.position_mm.z()) +
                           " (LPS mm) lies outside the image (voxel index " + num(q.x()) + "," + num(q.y()) + "," +
                           num(q.z()) + ")");
  }
  return ijk;
}

// sets a mark in a per-voxel array; conflicting kinds on one voxel are refused
void put_mark(std::vector<uint8_t>& marks, size_t at, const Mark& m) {
  const uint8_t kind = m.interior ? 1 : 2;
  if (marks[at] && marks[at] != kind)
    throw InputError(m.source.empty() ? "--marks" : m.source,
                     "an interior and an exterior mark fall on the same voxel; move one of them");
  marks[at] = kind;
}

void require_both(const std::vector<uint8_t>& marks, const std::string& subject, const std::string& where) {
  bool in = false, out = false;
  for (uint8_t m : marks) in |= m == 1, out |= m == 2;
  if (!in || !out)
    throw InputError(subject, where + " holds " + (in ? "only interior" : out ? "only exterior" : "no") +
                                  " marks; at least one interior (flag 1) and one exterior (flag 0) mark are needed");
}

// the in-plane axes (u, w) of a slice along `axis`
std::array<int, 2> plane_axes(int axis) {
  if (axis == 0) return {1, 2};
  if (axis == 1) return {0, 2};
  return {0, 1};
}

// values of one slice as a 2-D box (u fastest), with the in-plane spacing
std::vector<float> slice_values(const Image<float>& image, int axis, int64_t slice) {
  const ImageGeometry& g = image.geometry;
  const auto [u, w] = plane_axes(axis);
  std::vector<float> out(static_cast<size_t>(g.size[u] * g.size[w]));
  std::array<int64_t, 3> ijk{};
  ijk[axis] = slice;
  size_t n = 0;
  for (int64_t b = 0; b < g.size[w]; ++b)
    for (int64_t a = 0; a < g.size[u]; ++a) {
      ijk[u] = a;
      ijk[w] = b;
      out[n++] = image.at(ijk[0], ijk[1], ijk[2]);
    }
  return out;
}

void check_slice(const ImageGeometry& g, int axis, int64_t slice) {
  if (axis < 0 || axis > 2) throw InputError("--axis", "axis " + std::to_string(axis) + "; accepted: axial, coronal, sagittal");
  if (slice < 0 || slice >= g.size[axis])
    throw InputError("--slice", std::to_string(slice) + " is outside the image; " + view_axis_name(axis) + " slices run 0.." +
                                    std::to_string(g.size[axis] - 1));
}

}  // namespace

namespace {

// atan(x / y) for x, y >= 0, in [0, pi/2]: Abramowitz-Stegun 4.4.49 polynomial on [0, 1] (error
// below 1e-5 rad) with the reflection atan(t) = pi/2 - atan(1/t); (0, 0) gives 0
inline double atan_ratio(double x, double y) {
  if (x <= 0.0) return 0.0;
  const bool swap = x > y;
  const double t = swap ? y / x : x / y, t2 = t * t;
  const double a = t * (0.9998660 + t2 * (-0.3302995 + t2 * (0.1801410 + t2 * (-0.0851330 + t2 * 0.0208351))));
  return swap ? 1.57079632679489662 - a : a;
}

// a region's mean intensity and mean Laplacian, side by side for locality
struct Means {
  double mean, laplacian;
  uint8_t marks;  ///< bit 0 interior, bit 1 exterior
};

// strict order of edges of region r: (strength, lower id, higher id)
inline bool weaker(double s1, uint32_t r, uint32_t n1, double s2, uint32_t n2) {
  if (s1 != s2) return s1 < s2;
  if (n2 == kNone) return true;
  const uint32_t lo1 = std::min(r, n1), hi1 = std::max(r, n1), lo2 = std::min(r, n2), hi2 = std::max(r, n2);
  return lo1 != lo2 ? lo1 < lo2 : hi1 < hi2;
}

}  // namespace

std::vector<uint8_t> hierarchical_merge(const std::array<int64_t, 3>& size, const Vec3& spacing_mm,
                                        const std::vector<float>& values, const std::vector<uint8_t>& marks) {
  const int64_t nx = size[0], ny = size[1], nz = size[2];
  const size_t n = static_cast<size_t>(nx * ny * nz);
  VASCULAB_DEMAND(values.size() == n && marks.size() == n, "hierarchical_merge: array sizes differ");
  VASCULAB_DEMAND(n < kNone, "hierarchical_merge: too many voxels");
  const int64_t stride[3] = {1, nx, nx * ny};
  constexpr double kInf = std::numeric_limits<double>::infinity();

  // region statistics: intensity sum, Laplacian sum (replicated borders), voxel count, marks
  // (bit 0 interior, bit 1 exterior), and the means side by side
  std::vector<double> sum(n), lap(n);
  std::vector<Means> ms(n);
  std::vector<uint32_t> cnt(n, 1);
  std::vector<uint8_t> mk(marks);
  std::vector<uint32_t> ea, eb;  // face-neighbour edges, a < b, no duplicates
  ea.reserve(3 * n);
  eb.reserve(3 * n);
  for (int64_t k = 0; k < nz; ++k)
    for (int64_t j = 0; j < ny; ++j)
      for (int64_t i = 0; i < nx; ++i) {
        const int64_t c[3] = {i, j, k};
        const size_t at = static_cast<size_t>(i + nx * (j + ny * k));
        const double v = values[at];
        double l = 0.0;
        for (int d = 0; d < 3; ++d) {
          if (size[d] < 2) continue;
          const double lo = c[d] > 0 ? values[at - static_cast<size_t>(stride[d])] : v;
          const double hi = c[d] + 1 < size[d] ? values[at + static_cast<size_t>(stride[d])] : v;
          l += (lo - 2.0 * v + hi) / (spacing_mm[d] * spacing_mm[d]);
          if (c[d] + 1 < size[d]) ea.push_back(static_cast<uint32_t>(at)), eb.push_back(static_cast<uint32_t>(at + stride[d]));
        }
        sum[at] = v;
        lap[at] = l;
        ms[at] = {v, l, marks[at]};
      }
  const auto strength = [&](uint32_t a, uint32_t b) {
    const Means &x = ms[a], &y = ms[b];
    const double di = std::abs(x.mean - y.mean);
    return di * atan_ratio(di, std::abs(0.5 * (x.laplacian + y.laplacian)));
  };
  std::vector<std::vector<uint32_t>> maps;  // phase 1: region -> region of the next round
  std::vector<uint32_t> best;
  std::vector<double> best_s;

  // phase 1, while most regions merge every round: whole-graph rounds over flat arrays; regions
  // are renumbered densely each round (in the order of their lowest old number)
  size_t regions = n;
  bool done = false;
  {
    std::vector<uint32_t> map, start, bucket, cursor, stamp, ncnt;
    std::vector<double> nsum, nlap;
    std::vector<uint8_t> nmk;
    while (regions > 4096 && regions * 8 > n) {
      best.assign(regions, kNone);
      best_s.assign(regions, kInf);
      const size_t edges = ea.size();
      for (size_t e = 0; e < edges; ++e) {
        const uint32_t a = ea[e], b = eb[e];
        if ((ms[a].marks | ms[b].marks) == 3) continue;
        const double s = strength(a, b);
        if (weaker(s, a, b, best_s[a], best[a])) best_s[a] = s, best[a] = b;
        if (weaker(s, b, a, best_s[b], best[b])) best_s[b] = s, best[b] = a;
      }
      map.assign(regions, kNone);
      uint32_t next = 0;
      size_t merges = 0;
      for (uint32_t r = 0; r < regions; ++r) {
        if (map[r] != kNone) continue;
        map[r] = next;
        const uint32_t m = best[r];
        if (m != kNone && best[m] == r) map[m] = next, ++merges;
        ++next;
      }
      if (merges == 0) {
        done = true;
        break;
      }
      const size_t nr = next;
      nsum.assign(nr, 0.0);
      nlap.assign(nr, 0.0);
      ncnt.assign(nr, 0);
      nmk.assign(nr, 0);
      for (size_t r = 0; r < regions; ++r) {
        const uint32_t t = map[r];
        nsum[t] += sum[r];
        nlap[t] += lap[r];
        ncnt[t] += cnt[r];
        nmk[t] |= mk[r];
      }
      sum.swap(nsum);
      lap.swap(nlap);
      cnt.swap(ncnt);
      mk.swap(nmk);
      ms.resize(nr);
      for (size_t r = 0; r < nr; ++r) ms[r] = {sum[r] / cnt[r], lap[r] / cnt[r], mk[r]};
      // relabel edges, drop self-loops, deduplicate: bucket by the lower end, stamp the upper
      start.assign(nr + 1, 0);
      size_t kept = 0;
      for (size_t e = 0; e < edges; ++e) {
        uint32_t a = map[ea[e]], b = map[eb[e]];
        if (a == b) continue;
        if (a > b) std::swap(a, b);
        ea[kept] = a;
        eb[kept] = b;
        ++kept;
        ++start[a + 1];
      }
      for (size_t r = 0; r < nr; ++r) start[r + 1] += start[r];
      bucket.resize(kept);
      cursor.assign(start.begin(), start.end() - 1);
      for (size_t e = 0; e < kept; ++e) bucket[cursor[ea[e]]++] = eb[e];
      stamp.assign(nr, kNone);
      size_t out = 0;
      for (uint32_t a = 0; a < nr; ++a)
        for (uint32_t p = start[a]; p < start[a + 1]; ++p) {
          const uint32_t b = bucket[p];
          if (stamp[b] == a) continue;
          stamp[b] = a;
          ea[out] = a;
          eb[out] = b;
          ++out;
        }
      ea.resize(out);
      eb.resize(out);
      maps.push_back(map);
      regions = nr;
    }
  }

  // phase 2, when few regions change per round: neighbour lists, and each round recomputes only
  // the bests that the round's merges can have changed
  std::vector<uint32_t> parent(regions);
  for (uint32_t r = 0; r < regions; ++r) parent[r] = r;
  const auto root = [&](uint32_t r) {
    uint32_t top = r;
    while (parent[top] != top) top = parent[top];
    while (parent[r] != top) {
      const uint32_t next = parent[r];
      parent[r] = top;
      r = next;
    }
    return top;
  };
  if (!done) {
    std::vector<std::vector<uint32_t>> adj(regions);
    {
      std::vector<uint32_t> deg(regions, 0);
      for (size_t e = 0; e < ea.size(); ++e) ++deg[ea[e]], ++deg[eb[e]];
      for (size_t r = 0; r < regions; ++r) adj[r].reserve(deg[r]);
      for (size_t e = 0; e < ea.size(); ++e) adj[ea[e]].push_back(eb[e]), adj[eb[e]].push_back(ea[e]);
      std::vector<uint32_t>().swap(ea);
      std::vector<uint32_t>().swap(eb);
    }
    best.assign(regions, kNone);
    best_s.assign(regions, kInf);
    const auto full = [&](uint32_t r) {
      best[r] = kNone;
      best_s[r] = kInf;
      const auto& a = adj[r];
      if (a.size() == 1) {  // a single neighbour is the best whatever its strength
        if ((mk[r] | mk[a[0]]) != 3) best[r] = a[0];  // best_s is never compared for a leaf
        return;
      }
      const Means mr = ms[r];
      for (uint32_t m : a) {
        const Means& mm = ms[m];
        if ((mr.marks | mm.marks) == 3) continue;
        const double di = std::abs(mr.mean - mm.mean);
        const double s = di * atan_ratio(di, std::abs(0.5 * (mr.laplacian + mm.laplacian)));
        if (weaker(s, r, m, best_s[r], best[r])) best_s[r] = s, best[r] = m;
      }
    };
    std::vector<uint32_t> changed;  // regions whose best was recomputed: where mutual minima may appear
    changed.reserve(regions);
    for (uint32_t r = 0; r < regions; ++r) full(r), changed.push_back(r);
    std::vector<std::array<uint32_t, 2>> pairs;
    std::vector<uint8_t> flag(regions, 0);  // 1 in a pair, 5 survivor, 2 needs a full recompute, 3 done
    std::vector<std::pair<uint32_t, uint32_t>> partial;  // (c, survivor): one new edge to compare
    std::vector<uint32_t> touched;
    for (;;) {
      // merge along mutual minima, every pair decided on the statistics at the round's start
      pairs.clear();
      for (uint32_t r : changed) {
        const uint32_t m = best[r];
        if (m == kNone || best[m] != r || flag[r] == 1 || flag[m] == 1) continue;
        flag[r] = flag[m] = 1;
        pairs.push_back({r, m});
      }
      if (pairs.empty()) break;
      touched.clear();
      partial.clear();
      for (auto [a, b] : pairs) {
        if (adj[a].size() < adj[b].size()) std::swap(a, b);  // a survives: the longer neighbour list
        parent[b] = a;
        sum[a] += sum[b];
        lap[a] += lap[b];
        cnt[a] += cnt[b];
        mk[a] |= mk[b];
        ms[a] = {sum[a] / cnt[a], lap[a] / cnt[a], mk[a]};
        // b's neighbours become a's
        for (uint32_t c : adj[b]) {
          if (c == a) continue;
          auto& ac = adj[c];
          size_t pb = ac.size();
          bool has_a = false;
          for (size_t p = 0; p < ac.size(); ++p) {
            if (ac[p] == b) pb = p;
            if (ac[p] == a) has_a = true;
          }
          if (has_a) {
            ac[pb] = ac.back();
            ac.pop_back();
          } else {
            ac[pb] = a;
            adj[a].push_back(c);
          }
        }
        auto& aa = adj[a];
        aa.erase(std::find(aa.begin(), aa.end(), b));
        std::vector<uint32_t>().swap(adj[b]);
        touched.push_back(a);
        touched.push_back(b);
      }
      // which bests to recompute: survivors fully; a neighbour fully when its best was merged or
      // it has one neighbour left, otherwise only its edge to the survivor can have become weaker
      changed.clear();
      for (size_t t = 0; t < touched.size(); t += 2) {
        const uint32_t a = touched[t], b = touched[t + 1];
        flag[b] = 0;
        flag[a] = 5;
        for (uint32_t c : adj[a]) {
          if (flag[c] == 2 || flag[c] == 5) continue;
          if (best[c] == a || best[c] == b || adj[c].size() == 1 || flag[c] == 1)
            flag[c] = 2;
          else
            partial.emplace_back(c, a);
        }
      }
      for (size_t t = 0; t < touched.size(); t += 2) {
        const uint32_t a = touched[t];
        full(a), changed.push_back(a), flag[a] = 3;
        for (uint32_t c : adj[a])
          if (flag[c] == 2) full(c), changed.push_back(c), flag[c] = 3;
      }
      for (const auto& [c, a] : partial) {
        if (flag[c] == 3) continue;
        if ((mk[c] | mk[a]) == 3) continue;
        const double s = strength(c, a);
        if (weaker(s, c, a, best_s[c], best[c])) best_s[c] = s, best[c] = a, changed.push_back(c);
      }
      for (uint32_t r : changed) flag[r] = 0;
    }
  }

  // foreground: voxels whose region holds an interior mark
  std::vector<uint8_t> fg(regions);
  for (uint32_t r = 0; r < regions; ++r) fg[r] = (mk[root(r)] & 1) ? 1 : 0;
  for (size_t t = maps.size(); t-- > 0;) {  // back through phase 1's renumberings to the voxels
    std::vector<uint8_t> prev(maps[t].size());
    for (size_t r = 0; r < prev.size(); ++r) prev[r] = fg[maps[t][r]];
    fg.swap(prev);
  }
  return fg;
}

std::vector<Mark> marks_from_seeds(const SeedFile& seeds, const std::string& source) {
  std::vector<Mark> out;
  for (const SeedView& v : seeds.views)
    for (size_t p = 0; p < v.points_mm.size(); ++p)
      out.push_back({v.points_mm[p], v.interior[p] != 0,
                     source + (p < v.source_lines.size() ? ":" + std::to_string(v.source_lines[p]) : std::string())});
  return out;
}

std::vector<Mark> marks_from_points(const std::vector<Vec3>& points_mm, bool interior, const std::string& source) {
  std::vector<Mark> out;
  for (size_t p = 0; p < points_mm.size(); ++p)
    out.push_back({points_mm[p], interior, source + " point " + std::to_string(p + 1)});
  return out;
}

namespace {

// segments one slice from per-slice marks; writes foreground into `out` (value += add)
void segment_slice(const Image<float>& image, int axis, int64_t slice, const std::vector<uint8_t>& marks,
                   Image<uint8_t>& out, uint8_t add) {
  const ImageGeometry& g = image.geometry;
  const auto [u, w] = plane_axes(axis);
  const std::array<int64_t, 3> size{{g.size[u], g.size[w], 1}};
  const Vec3 spacing(g.spacing_mm[u], g.spacing_mm[w], 1.0);
  const std::vector<uint8_t> fg = hierarchical_merge(size, spacing, slice_values(image, axis, slice), marks);
  std::array<int64_t, 3> ijk{};
  ijk[axis] = slice;
  size_t n = 0;
  for (int64_t b = 0; b < g.size[w]; ++b)
    for (int64_t a = 0; a < g.size[u]; ++a, ++n) {
      if (!fg[n]) continue;
      ijk[u] = a;
      ijk[w] = b;
      out.at(ijk[0], ijk[1], ijk[2]) = static_cast<uint8_t>(out.at(ijk[0], ijk[1], ijk[2]) + add);
    }
}

// per-slice mark array of the marks whose nearest voxel lies in the slice
std::vector<uint8_t> slice_marks(const ImageGeometry& g, int axis, int64_t slice, const std::vector<Mark>& marks) {
  const auto [u, w] = plane_axes(axis);
  std::vector<uint8_t> m(static_cast<size_t>(g.size[u] * g.size[w]), 0);
  for (const Mark& mark : marks) {
    const auto ijk = mark_voxel(g, mark);
    if (ijk[axis] != slice) continue;
    put_mark(m, static_cast<size_t>(ijk[u] + g.size[u] * ijk[w]), mark);
  }
  return m;
}

}  // namespace

Image<uint8_t> hierarchical_segment_2d(const Image<float>& image, int axis, int64_t slice, const std::vector<Mark>& marks) {
  const ImageGeometry& g = image.geometry;
  check_slice(g, axis, slice);
  const std::vector<uint8_t> m = slice_marks(g, axis, slice, marks);
  require_both(m, "--marks", std::string(view_axis_name(axis)) + " slice " + std::to_string(slice));
  Image<uint8_t> out(g);
  segment_slice(image, axis, slice, m, out, 1);
  return out;
}

Image<uint8_t> hierarchical_segment_3d(const Image<float>& image, const std::vector<Mark>& marks, Progress* progress) {
  const ImageGeometry& g = image.geometry;
  Progress& prog = progress ? *progress : Progress::none();
  std::vector<uint8_t> m(g.voxel_count(), 0);
  for (const Mark& mark : marks) {
    const auto ijk = mark_voxel(g, mark);
    put_mark(m, g.offset(ijk[0], ijk[1], ijk[2]), mark);
  }
  require_both(m, "--marks", "the volume");
  prog.begin("hierarchical segmentation (3-D)");
  Image<uint8_t> out(g);
  out.voxels = hierarchical_merge(g.size, g.spacing_mm, image.voxels, m);
  prog.end();
  return out;
}

std::array<bool, 3> default_extension_axes(const SeedFile& seeds, std::array<bool, 3> axes) {
  if (axes[0] || axes[1] || axes[2]) return axes;
  std::array<bool, 3> used{{false, false, false}};
  for (const SeedView& v : seeds.views)
    if (v.axis >= 0) used[static_cast<size_t>(v.axis)] = true;
  std::array<bool, 3> out{{!used[0], !used[1], !used[2]}};
  if (!out[0] && !out[1] && !out[2]) out = {{true, true, true}};
  return out;
}

Image<uint8_t> hierarchical_segment_25d(const Image<float>& image, const SeedFile& seeds, const std::string& source,
                                        const std::vector<Mark>& extra, std::array<bool, 3> axes, Progress* progress) {
  const ImageGeometry& g = image.geometry;
  Progress& prog = progress ? *progress : Progress::none();
  axes = default_extension_axes(seeds, axes);
  for (const Mark& m : extra) (void)mark_voxel(g, m);  // every extra mark inside the image
  // 1. the user's slice views, each from its own marks plus the extra marks in its slice
  Image<uint8_t> user_marks(g);  // 0 none, 1 interior, 2 exterior, 3 disputed
  size_t views = 0;
  prog.begin("hierarchical segmentation: views");
  for (size_t v = 0; v < seeds.views.size(); ++v) {
    const SeedView& view = seeds.views[v];
    if (view.axis < 0) continue;
    ++views;
    const std::string subject = source + ":" + std::to_string(view.source_line);
    const std::string name = "view " + std::to_string(v + 1) + " (" + view_axis_name(view.axis) + " slice " +
                             std::to_string(view.slice) + ")";
    if (view.slice >= g.size[view.axis])
      throw InputError(subject, name + " lies outside the image; " + view_axis_name(view.axis) + " slices run 0.." +
                                    std::to_string(g.size[view.axis] - 1));
    std::vector<Mark> own;
    for (size_t p = 0; p < view.points_mm.size(); ++p) {
      Mark m{view.points_mm[p], view.interior[p] != 0,
             source + (p < view.source_lines.size() ? ":" + std::to_string(view.source_lines[p]) : std::string())};
      const auto ijk = mark_voxel(g, m);
      if (ijk[view.axis] != view.slice)
        throw InputError(m.source, "the mark lies on " + std::string(view_axis_name(view.axis)) + " slice " +
                                       std::to_string(ijk[view.axis]) + ", not on its " + name);
      own.push_back(std::move(m));
    }
    own.insert(own.end(), extra.begin(), extra.end());
    const std::vector<uint8_t> m = slice_marks(g, view.axis, view.slice, own);
    require_both(m, subject, name);
    Image<uint8_t> one(g);
    segment_slice(image, view.axis, view.slice, m, one, 1);
    // the whole slice becomes marks
    const auto [u, w] = plane_axes(view.axis);
    std::array<int64_t, 3> ijk{};
    ijk[view.axis] = view.slice;
    for (int64_t b = 0; b < g.size[w]; ++b)
      for (int64_t a = 0; a < g.size[u]; ++a) {
        ijk[u] = a;
        ijk[w] = b;
        const uint8_t kind = one.at(ijk[0], ijk[1], ijk[2]) ? 1 : 2;
        uint8_t& cell = user_marks.at(ijk[0], ijk[1], ijk[2]);
        cell = cell == 0 ? kind : (cell == kind ? kind : 3);
      }
    prog.update(static_cast<double>(v + 1) / static_cast<double>(seeds.views.size()));
  }
  prog.end();
  if (views == 0) throw InputError("--marks", "holds no slice view (VIEW axial|coronal|sagittal); 2.5d extends slice views");
  // 2. every slice along each chosen axis, from the marks it crosses
  Image<uint8_t> out(g);
  int64_t total = 0, done = 0;
  for (int a = 0; a < 3; ++a)
    if (axes[static_cast<size_t>(a)]) total += g.size[a];
  prog.begin("hierarchical segmentation: extending to 3-D");
  for (int axis = 0; axis < 3; ++axis) {
    if (!axes[static_cast<size_t>(axis)]) continue;
    const auto [u, w] = plane_axes(axis);
    for (int64_t s = 0; s < g.size[axis]; ++s) {
      std::vector<uint8_t> m(static_cast<size_t>(g.size[u] * g.size[w]), 0);
      std::array<int64_t, 3> ijk{};
      ijk[axis] = s;
      bool in = false, ex = false;
      size_t n = 0;
      for (int64_t b = 0; b < g.size[w]; ++b)
        for (int64_t c = 0; c < g.size[u]; ++c, ++n) {
          ijk[u] = c;
          ijk[w] = b;
          const uint8_t cell = user_marks.at(ijk[0], ijk[1], ijk[2]);
          if (cell == 1 || cell == 2) m[n] = cell;
        }
      for (const Mark& mark : extra) {
        const auto q = mark_voxel(g, mark);
        if (q[axis] == s) {
          const size_t at = static_cast<size_t>(q[u] + g.size[u] * q[w]);
          if (m[at] == 0) m[at] = mark.interior ? 1 : 2;  // the views' results win on a shared voxel
        }
      }
      for (uint8_t c : m) in |= c == 1, ex |= c == 2;
      if (in && ex) segment_slice(image, axis, s, m, out, 1);
      prog.update(static_cast<double>(++done) / static_cast<double>(total));
    }
  }
  prog.end();
  return out;
}

}  // namespace vasculab
