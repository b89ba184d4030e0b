// Voxelising points, polylines, splines, closed meshes and primitives; filling closed splines.
#include "vasculab/modeller/draw.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"

namespace vasculab {

namespace {

double min_spacing(const ImageGeometry& g) { return g.spacing_mm.minCoeff(); }

bool nearest_voxel(const ImageGeometry& g, const Vec3& p, std::array<int64_t, 3>& ijk) {
  const Vec3 q = g.physical_to_index(p);
  for (int a = 0; a < 3; ++a) {
    ijk[a] = static_cast<int64_t>(std::llround(q[a]));
    if (ijk[a] < 0 || ijk[a] >= g.size[a]) return false;
  }
  return true;
}

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// one centripetal Catmull-Rom span from p1 to p2 (p0, p3 the neighbours), at u in [0, 1]
Vec3 catmull_rom(const Vec3& p0, const Vec3& p1, const Vec3& p2, const Vec3& p3, double u) {
  const auto knot = [](const Vec3& a, const Vec3& b) { return std::max(std::sqrt((b - a).norm()), 1e-9); };
  const double t0 = 0.0, t1 = t0 + knot(p0, p1), t2 = t1 + knot(p1, p2), t3 = t2 + knot(p2, p3);
  const double t = t1 + u * (t2 - t1);
  const Vec3 a1 = (t1 - t) / (t1 - t0) * p0 + (t - t0) / (t1 - t0) * p1;
  const Vec3 a2 = (t2 - t) / (t2 - t1) * p1 + (t - t1) / (t2 - t1) * p2;
  const Vec3 a3 = (t3 - t) / (t3 - t2) * p2 + (t - t2) / (t3 - t2) * p3;
  const Vec3 b1 = (t2 - t) / (t2 - t0) * a1 + (t - t0) / (t2 - t0) * a2;
  const Vec3 b2 = (t3 - t) / (t3 - t1) * a2 + (t - t1) / (t3 - t1) * a3;
  return (t2 - t) / (t2 - t1) * b1 + (t - t1) / (t2 - t1) * b2;
}

// face-neighbour outline of a 0/1 mask: inside voxels with an in-grid neighbour outside
Image<uint8_t> outline_of(const Image<uint8_t>& m) {
  const ImageGeometry& g = m.geometry;
  Image<uint8_t> out(g);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        if (!m.at(i, j, k)) continue;
        const int64_t c[3] = {i, j, k};
        bool edge = false;
        for (int a = 0; a < 3 && !edge; ++a)
          for (int d = -1; d <= 1 && !edge; d += 2) {
            int64_t n[3] = {c[0], c[1], c[2]};
            n[a] += d;
            if (n[a] < 0 || n[a] >= g.size[a]) continue;
            if (!m.at(n[0], n[1], n[2])) edge = true;
          }
        out.at(i, j, k) = edge ? 1 : 0;
      }
  return out;
}

// index-space bounds (clipped to the grid) of the physical box [lo, hi]; false when empty
bool index_bounds(const ImageGeometry& g, const Vec3& lo, const Vec3& hi, std::array<int64_t, 3>& first,
                  std::array<int64_t, 3>& last) {
  Vec3 qmin = Vec3::Constant(INFINITY), qmax = Vec3::Constant(-INFINITY);
  for (int c = 0; c < 8; ++c) {
    const Vec3 p((c & 1) ? hi.x() : lo.x(), (c & 2) ? hi.y() : lo.y(), (c & 4) ? hi.z() : lo.z());
    const Vec3 q = g.physical_to_index(p);
    qmin = qmin.cwiseMin(q);
    qmax = qmax.cwiseMax(q);
  }
  for (int a = 0; a < 3; ++a) {
    first[a] = std::max<int64_t>(0, static_cast<int64_t>(std::floor(qmin[a])) - 1);
    last[a] = std::min<int64_t>(g.size[a] - 1, static_cast<int64_t>(std::ceil(qmax[a])) + 1);
    if (first[a] > last[a]) return false;
  }
  return true;
}

// mask of voxel centres p inside [first, last] index bounds with inside(p)
template <class F>
Image<uint8_t> mask_where(const ImageGeometry& g, const std::array<int64_t, 3>& first, const std::array<int64_t, 3>& last,
                          F&& inside) {
  Image<uint8_t> m(g);
  const Mat3 M = g.index_to_physical_matrix();
  for (int64_t k = first[2]; k <= last[2]; ++k)
    for (int64_t j = first[1]; j <= last[1]; ++j) {
      Vec3 p = g.origin_mm + M * Vec3(static_cast<double>(first[0]), static_cast<double>(j), static_cast<double>(k));
      for (int64_t i = first[0]; i <= last[0]; ++i, p += M.col(0))
        if (inside(p)) m.at(i, j, k) = 1;
    }
  return m;
}

}  // namespace

size_t draw_points(Image<float>& image, const std::vector<Vec3>& points_mm, double value) {
  size_t n = 0;
  for (const Vec3& p : points_mm) {
    std::array<int64_t, 3> ijk;
    if (!nearest_voxel(image.geometry, p, ijk)) continue;
    image.at(ijk[0], ijk[1], ijk[2]) = static_cast<float>(value);
    ++n;
  }
  return n;
}

void draw_polyline(Image<float>& image, const std::vector<Vec3>& points_mm, const std::vector<double>& values,
                   double value, bool closed) {
  if (!values.empty() && values.size() != points_mm.size())
    throw InputError("values", std::to_string(values.size()) + " values for " + std::to_string(points_mm.size()) +
                                   " points; give none or one per point");
  const size_t n = points_mm.size();
  if (n == 0) return;
  const double step = 0.5 * min_spacing(image.geometry);
  const auto val = [&](size_t i) { return values.empty() ? value : values[i]; };
  draw_points(image, {points_mm[0]}, val(0));
  const size_t segments = closed && n > 2 ? n : n - 1;
  for (size_t s = 0; s < segments; ++s) {
    const size_t a = s, b = (s + 1) % n;
    const Vec3 pa = points_mm[a], pb = points_mm[b];
    const int steps = std::max(1, static_cast<int>(std::ceil((pb - pa).norm() / step)));
    for (int t = 1; t <= steps; ++t) {
      const double f = static_cast<double>(t) / steps;
      std::array<int64_t, 3> ijk;
      if (!nearest_voxel(image.geometry, pa + f * (pb - pa), ijk)) continue;
      image.at(ijk[0], ijk[1], ijk[2]) = static_cast<float>((1.0 - f) * val(a) + f * val(b));
    }
  }
}

std::vector<Vec3> sample_spline(const std::vector<Vec3>& c, bool closed, const SplineSampling& sampling) {
  const size_t n = c.size();
  if (n < (closed ? 3u : 2u))
    throw InputError("spline", "has " + std::to_string(n) + " control points; at least " + (closed ? "3 (closed)" : "2") +
                                   " are needed");
  if (sampling.segment_count < 0 || (sampling.segment_count == 0 && !(sampling.segment_length_mm > 0.0)))
    throw InputError("spline", "subdivide by a segment length > 0 mm or a segment count > 0");
  // control point with reflected ends (open) or wrap-around (closed)
  const auto ctrl = [&](int64_t i) -> Vec3 {
    const int64_t m = static_cast<int64_t>(n);
    if (closed) return c[static_cast<size_t>(((i % m) + m) % m)];
    if (i < 0) return 2.0 * c[0] - c[1];
    if (i >= m) return 2.0 * c[n - 1] - c[n - 2];
    return c[static_cast<size_t>(i)];
  };
  const int64_t spans = static_cast<int64_t>(closed ? n : n - 1);
  const auto eval = [&](double s) {  // s in [0, spans]
    int64_t span = std::min<int64_t>(static_cast<int64_t>(std::floor(s)), spans - 1);
    return catmull_rom(ctrl(span - 1), ctrl(span), ctrl(span + 1), ctrl(span + 2), s - static_cast<double>(span));
  };
  // dense table of parameter -> arc length
  constexpr int kDense = 64;
  std::vector<double> param, arc;
  Vec3 prev = eval(0.0);
  param.push_back(0.0);
  arc.push_back(0.0);
  for (int64_t s = 0; s < spans; ++s)
    for (int d = 1; d <= kDense; ++d) {
      const double u = static_cast<double>(s) + static_cast<double>(d) / kDense;
      const Vec3 p = eval(u);
      param.push_back(u);
      arc.push_back(arc.back() + (p - prev).norm());
      prev = p;
    }
  const double length = arc.back();
  const int segments = sampling.segment_count > 0
                           ? sampling.segment_count
                           : std::max(1, static_cast<int>(std::ceil(length / sampling.segment_length_mm - 1e-9)));
  std::vector<Vec3> out;
  const int count = closed ? segments : segments + 1;
  size_t k = 0;
  for (int i = 0; i < count; ++i) {
    const double target = length * static_cast<double>(i) / segments;
    while (k + 1 < arc.size() - 1 && arc[k + 1] < target) ++k;
    const double span = arc[k + 1] - arc[k];
    const double f = span > 0 ? std::clamp((target - arc[k]) / span, 0.0, 1.0) : 0.0;
    out.push_back(eval(param[k] + f * (param[k + 1] - param[k])));
  }
  if (!closed) out.back() = c.back();
  out.front() = c.front();
  return out;
}

Image<uint8_t> mesh_mask(const ImageGeometry& g, const SurfaceMesh& mesh, const MeshDrawOptions& options,
                         Progress* progress) {
  const int naxes = options.ray_axes[0] + options.ray_axes[1] + options.ray_axes[2];
  if (naxes == 0) throw InputError("--ray-axes", "no axis chosen; give one or more of x, y, z (index axes i, j, k)");
  if (mesh.triangles.empty()) throw InputError("mesh", "has no triangles");
  Progress& prog = progress ? *progress : Progress::none();
  prog.begin("voxelising mesh");
  std::vector<Vec3> q(mesh.vertices_mm.size());
  for (size_t v = 0; v < q.size(); ++v) q[v] = g.physical_to_index(mesh.vertices_mm[v]);
  Image<uint8_t> votes(g);
  // a tiny fixed offset keeps rays off edges and vertices lying exactly on the lattice
  constexpr double kDu = 1.0e-7 * 3.14159265358979, kDv = 1.0e-7 * 2.71828182845905;
  int done = 0;
  for (int a = 0; a < 3; ++a) {
    if (!options.ray_axes[a]) continue;
    const int u = (a + 1) % 3, w = (a + 2) % 3;
    const int64_t nu = g.size[u], nw = g.size[w], na = g.size[a];
    // crossings as (ray, position along a)
    std::vector<std::pair<int64_t, double>> hits;
    for (const auto& tri : mesh.triangles) {
      const Vec3 &A = q[static_cast<size_t>(tri[0])], &B = q[static_cast<size_t>(tri[1])], &C = q[static_cast<size_t>(tri[2])];
      const int64_t u0 = std::max<int64_t>(0, static_cast<int64_t>(std::ceil(std::min({A[u], B[u], C[u]}) - kDu)));
      const int64_t u1 = std::min<int64_t>(nu - 1, static_cast<int64_t>(std::floor(std::max({A[u], B[u], C[u]}) - kDu)));
      const int64_t w0 = std::max<int64_t>(0, static_cast<int64_t>(std::ceil(std::min({A[w], B[w], C[w]}) - kDv)));
      const int64_t w1 = std::min<int64_t>(nw - 1, static_cast<int64_t>(std::floor(std::max({A[w], B[w], C[w]}) - kDv)));
      if (u0 > u1 || w0 > w1) continue;
      const double det = (B[u] - A[u]) * (C[w] - A[w]) - (C[u] - A[u]) * (B[w] - A[w]);
      if (det == 0.0) continue;  // parallel to the rays: other axes see it
      for (int64_t iw = w0; iw <= w1; ++iw)
        for (int64_t iu = u0; iu <= u1; ++iu) {
          const double pu = static_cast<double>(iu) + kDu, pw = static_cast<double>(iw) + kDv;
          const double l1 = ((pu - A[u]) * (C[w] - A[w]) - (C[u] - A[u]) * (pw - A[w])) / det;
          const double l2 = ((B[u] - A[u]) * (pw - A[w]) - (pu - A[u]) * (B[w] - A[w])) / det;
          const double l0 = 1.0 - l1 - l2;
          if (l0 < 0 || l1 < 0 || l2 < 0) continue;
          hits.emplace_back(iu + nu * iw, l0 * A[a] + l1 * B[a] + l2 * C[a]);
        }
    }
    std::sort(hits.begin(), hits.end());
    std::array<int64_t, 3> idx{};
    auto voxel = [&](int64_t ray, int64_t c) -> uint8_t& {
      idx[u] = ray % nu;
      idx[w] = ray / nu;
      idx[a] = c;
      return votes.at(idx[0], idx[1], idx[2]);
    };
    for (size_t h = 0; h < hits.size();) {
      size_t e = h;
      while (e < hits.size() && hits[e].first == hits[h].first) ++e;
      const int64_t ray = hits[h].first;
      if (options.fill) {
        // parity: inside between crossings 2m and 2m+1 (to the grid's end for an odd count)
        for (size_t m = h; m < e; m += 2) {
          const double t0 = hits[m].second, t1 = m + 1 < e ? hits[m + 1].second : INFINITY;
          const int64_t c0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(t0)) + 1);
          const int64_t c1 = std::min<int64_t>(na - 1, std::isinf(t1) ? na - 1 : static_cast<int64_t>(std::ceil(t1)) - 1);
          for (int64_t cc = c0; cc <= c1; ++cc)
            if (static_cast<double>(cc) > t0 && static_cast<double>(cc) < t1) ++voxel(ray, cc);
        }
      } else {
        for (size_t m = h; m < e; ++m) {
          const int64_t cc = static_cast<int64_t>(std::llround(hits[m].second));
          if (cc >= 0 && cc < na) voxel(ray, cc) = 1;
        }
      }
      h = e;
    }
    prog.update(static_cast<double>(++done) / naxes);
  }
  prog.end();
  if (options.fill)
    for (auto& v : votes.voxels) v = 2 * v > naxes ? 1 : 0;
  return votes;
}

Image<uint8_t> box_mask(const ImageGeometry& g, const Vec3& lo, const Vec3& hi, bool outline) {
  for (int a = 0; a < 3; ++a)
    if (!(lo[a] <= hi[a]))
      throw InputError("--box", "lower corner " + num(lo[a]) + " exceeds upper corner " + num(hi[a]) + " along " +
                                    "xyz"[a] + "; give x0,y0,z0,x1,y1,z1 with x0<=x1, y0<=y1, z0<=z1 (LPS mm)");
  std::array<int64_t, 3> f, l;
  if (!index_bounds(g, lo, hi, f, l)) return Image<uint8_t>(g);
  Image<uint8_t> m = mask_where(g, f, l, [&](const Vec3& p) {
    return (p.array() >= lo.array() - 1e-9).all() && (p.array() <= hi.array() + 1e-9).all();
  });
  return outline ? outline_of(m) : m;
}

Image<uint8_t> sphere_mask(const ImageGeometry& g, const Vec3& c, double r, bool outline) {
  if (!(r > 0.0) || !std::isfinite(r)) throw InputError("--sphere", "radius " + num(r) + " mm; accepted: > 0");
  std::array<int64_t, 3> f, l;
  if (!index_bounds(g, c - Vec3::Constant(r), c + Vec3::Constant(r), f, l)) return Image<uint8_t>(g);
  Image<uint8_t> m = mask_where(g, f, l, [&](const Vec3& p) { return (p - c).squaredNorm() <= r * r; });
  return outline ? outline_of(m) : m;
}

Image<uint8_t> half_space_mask(const ImageGeometry& g, const Vec3& point, const Vec3& normal, bool outline) {
  if (!(normal.norm() > 0.0)) throw InputError("--half-space", "the normal is zero; give x,y,z,nx,ny,nz with a non-zero normal");
  const std::array<int64_t, 3> f{{0, 0, 0}}, l{{g.size[0] - 1, g.size[1] - 1, g.size[2] - 1}};
  Image<uint8_t> m = mask_where(g, f, l, [&](const Vec3& p) { return (p - point).dot(normal) >= 0.0; });
  return outline ? outline_of(m) : m;
}

void paint(Image<float>& image, const Image<uint8_t>& mask, double value) {
  VASCULAB_DEMAND(image.geometry.same_grid(mask.geometry), "paint: mask and image grids differ");
  const float v = static_cast<float>(value);
  for (size_t n = 0; n < image.voxels.size(); ++n)
    if (mask.voxels[n]) image.voxels[n] = v;
}

SplineFill fill_closed_splines(const ImageGeometry& g, const std::vector<ThesisCurve>& splines, const std::string& source) {
  SplineFill out;
  out.mask = Image<uint8_t>(g);
  for (size_t s = 0; s < splines.size(); ++s) {
    const ThesisCurve& sp = splines[s];
    const std::string subject = source + ":" + std::to_string(sp.source_line);
    const std::string which = "spline " + std::to_string(s + 1);
    if (!sp.closed) throw InputError(subject, which + " is open; only closed splines (flag 1) can be filled");
    if (sp.points_mm.size() < 3) throw InputError(subject, which + " has fewer than 3 points");
    // the slice: the axis whose index coordinate rounds to one value for every control point
    std::vector<Vec3> q;
    for (const Vec3& p : sp.points_mm) q.push_back(g.physical_to_index(p));
    int axis = -1;
    double best = INFINITY;
    Vec3 lo = Vec3::Constant(INFINITY), hi = Vec3::Constant(-INFINITY);
    for (const Vec3& v : q) lo = lo.cwiseMin(v), hi = hi.cwiseMax(v);
    for (int a = 0; a < 3; ++a) {
      if (std::llround(lo[a]) != std::llround(hi[a])) continue;
      if (hi[a] - lo[a] < best) best = hi[a] - lo[a], axis = a;
    }
    if (axis < 0) {
      std::ostringstream m;
      m << which << " does not lie in one slice: its control points span voxel index " << lo.x() << ".." << hi.x()
        << " (i), " << lo.y() << ".." << hi.y() << " (j), " << lo.z() << ".." << hi.z()
        << " (k); a closed spline must lie in one sagittal (i), coronal (j) or axial (k) slice";
      throw InputError(subject, m.str());
    }
    const int64_t slice = std::llround(lo[axis]);
    if (slice < 0 || slice >= g.size[axis])
      throw InputError(subject, which + " lies on " + view_axis_name(axis) + " slice " + std::to_string(slice) +
                                    ", outside the image (0.." + std::to_string(g.size[axis] - 1) + ")");
    out.slices.push_back({axis, slice});
    // sample finely and fill in the slice's index plane (u, w) by the even-odd rule
    SplineSampling fine;
    fine.segment_length_mm = 0.25 * min_spacing(g);
    const std::vector<Vec3> curve = sample_spline(sp.points_mm, true, fine);
    const int u = axis == 0 ? 1 : 0, w = axis == 2 ? 1 : 2;
    std::vector<std::pair<double, double>> poly;
    for (const Vec3& p : curve) {
      const Vec3 c = g.physical_to_index(p);
      poly.emplace_back(c[u], c[w]);
    }
    std::vector<double> xs;
    for (int64_t iw = 0; iw < g.size[w]; ++iw) {
      const double y = static_cast<double>(iw);
      xs.clear();
      for (size_t e = 0; e < poly.size(); ++e) {
        const auto& [x0, y0] = poly[e];
        const auto& [x1, y1] = poly[(e + 1) % poly.size()];
        if ((y0 <= y) != (y1 <= y)) xs.push_back(x0 + (y - y0) / (y1 - y0) * (x1 - x0));
      }
      std::sort(xs.begin(), xs.end());
      for (size_t m = 0; m + 1 < xs.size(); m += 2) {
        const int64_t a0 = std::max<int64_t>(0, static_cast<int64_t>(std::ceil(xs[m])));
        const int64_t a1 = std::min<int64_t>(g.size[u] - 1, static_cast<int64_t>(std::floor(xs[m + 1])));
        for (int64_t iu = a0; iu <= a1; ++iu) {
          std::array<int64_t, 3> ijk{};
          ijk[axis] = slice;
          ijk[u] = iu;
          ijk[w] = iw;
          out.mask.at(ijk[0], ijk[1], ijk[2]) = 1;
        }
      }
    }
  }
  return out;
}

}  // namespace vasculab
