// Reconstruction of a lumen: union of skeletal spheres, or of round cones along a centreline,
// drawn into a grid. Positions go through the grid's full index->physical map (any direction).
#include "vasculab/modeller/reconstruct.h"

#include <algorithm>
#include <cmath>
#include <thread>

#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"

namespace vasculab {

namespace {

// relative tolerance on r^2 for sphere membership: radii rounded to float (distance maps) must
// still leave out the background voxel centre at exactly distance r
constexpr double kSphereRelTol = 1e-6;

void check_spheres(const std::vector<Vec3>& centres_mm, const std::vector<double>& radii_mm) {
  if (centres_mm.size() != radii_mm.size())
    throw InputError("points", std::to_string(centres_mm.size()) + " centres for " + std::to_string(radii_mm.size()) +
                                   " radii; give one radius per sphere");
  for (size_t n = 0; n < radii_mm.size(); ++n) {
    if (!std::isfinite(radii_mm[n]) || !(radii_mm[n] > 0))
      throw InputError("points", "sphere " + std::to_string(n) + " has radius " + std::to_string(radii_mm[n]) +
                                     "; radii must be finite and > 0 mm");
    if (!centres_mm[n].allFinite())
      throw InputError("points", "sphere " + std::to_string(n) + " has a centre that is not finite");
  }
}

// index-space bounding box (inclusive, clipped to the grid) of a ball: for x = o + M i the ball
// |x - c| <= r maps to an ellipsoid whose half-extent along index axis a is r * |row a of M^-1|
struct Box {
  int64_t lo[3], hi[3];
  bool empty() const { return hi[0] < lo[0] || hi[1] < lo[1] || hi[2] < lo[2]; }
};

Box ball_box(const ImageGeometry& g, const Mat3& inv, const Vec3& c, double r) {
  const Vec3 ci = inv * (c - g.origin_mm);
  Box b;
  for (int a = 0; a < 3; ++a) {
    const double h = r * inv.row(a).norm();
    b.lo[a] = std::max<int64_t>(0, static_cast<int64_t>(std::floor(ci[a] - h)));
    b.hi[a] = std::min<int64_t>(g.size[a] - 1, static_cast<int64_t>(std::ceil(ci[a] + h)));
  }
  return b;
}

Box merge(const Box& a, const Box& b) {
  Box m;
  for (int x = 0; x < 3; ++x) {
    m.lo[x] = std::min(a.lo[x], b.lo[x]);
    m.hi[x] = std::max(a.hi[x], b.hi[x]);
  }
  return m;
}

int thread_count(int64_t slices) {
  const int64_t hw = std::max<int64_t>(1, static_cast<int64_t>(std::thread::hardware_concurrency()));
  return static_cast<int>(std::clamp<int64_t>(std::min<int64_t>(hw, slices), 1, 16));
}

// runs fn(k0, k1, part) on contiguous k ranges, one thread each; each writes only its own slices
template <class Fn>
void parallel_slabs(int64_t nz, Fn&& fn) {
  const int parts = thread_count(nz);
  if (parts <= 1) {
    fn(int64_t{0}, nz, 0);
    return;
  }
  std::vector<std::thread> pool;
  for (int p = 1; p < parts; ++p) pool.emplace_back([&, p] { fn(nz * p / parts, nz * (p + 1) / parts, p); });
  fn(int64_t{0}, nz / parts, 0);
  for (auto& t : pool) t.join();
}

// the convex hull of spheres (a, ra) and (b, rb): x is inside when |x - c(l)| < r(l) for some l in
// [0,1] with c, r linear in l. |x - c(l)| - r(l) is convex in l; its stationary point is at
// l* = (t - q tan(theta)) / L (t axial, q radial offset from a, sin(theta) = (ra - rb) / L)
struct RoundCone {
  Vec3 a, b, u;
  double ra = 0, rb = 0, len = 0, tan_theta = 0;
  bool nested = false;  // one sphere holds the other: the larger alone
  Vec3 big_c;
  double big_r = 0;

  RoundCone(const Vec3& a_, const Vec3& b_, double ra_, double rb_) : a(a_), b(b_), ra(ra_), rb(rb_) {
    len = (b - a).norm();
    if (len <= std::abs(ra - rb)) {
      nested = true;
      big_c = ra >= rb ? a : b;
      big_r = std::max(ra, rb);
      return;
    }
    u = (b - a) / len;
    const double s = (ra - rb) / len;
    tan_theta = s / std::sqrt(1.0 - s * s);
  }
  bool inside(const Vec3& x) const {
    if (nested) return (x - big_c).squaredNorm() < big_r * big_r;
    const Vec3 w = x - a;
    const double t = w.dot(u);
    const double q = std::sqrt(std::max(0.0, w.squaredNorm() - t * t));
    const double l = std::clamp((t - q * tan_theta) / len, 0.0, 1.0);
    const double r = ra + l * (rb - ra);
    return (w - l * len * u).squaredNorm() < r * r;
  }
};

}  // namespace

ImageGeometry grid_around_spheres(const std::vector<Vec3>& centres_mm, const std::vector<double>& radii_mm,
                                  const Vec3& spacing_mm, double margin_mm) {
  for (int a = 0; a < 3; ++a)
    if (!std::isfinite(spacing_mm[a]) || !(spacing_mm[a] > 0))
      throw InputError("--spacing", "spacing " + std::to_string(spacing_mm[a]) + " along axis " + std::to_string(a) +
                                        "; each spacing must be finite and > 0 mm");
  if (!std::isfinite(margin_mm) || margin_mm < 0)
    throw InputError("--margin", "is " + std::to_string(margin_mm) + "; give a finite margin >= 0 mm");
  if (centres_mm.empty()) throw InputError("points", "no sphere to place a grid around");
  check_spheres(centres_mm, radii_mm);
  Vec3 lo = Vec3::Constant(INFINITY), hi = Vec3::Constant(-INFINITY);
  for (size_t n = 0; n < centres_mm.size(); ++n) {
    lo = lo.cwiseMin(centres_mm[n] - Vec3::Constant(radii_mm[n]));
    hi = hi.cwiseMax(centres_mm[n] + Vec3::Constant(radii_mm[n]));
  }
  lo -= Vec3::Constant(margin_mm);
  hi += Vec3::Constant(margin_mm);
  ImageGeometry g;
  double total = 1.0;
  for (int a = 0; a < 3; ++a) {
    const double n = std::ceil((hi[a] - lo[a]) / spacing_mm[a] - 1e-9) + 1.0;
    total *= n;
    if (!(total <= 2147483648.0))
      throw InputError("points", "the spheres with this spacing need a grid of over 2^31 voxels; use a coarser "
                                 "--spacing or fewer, smaller spheres");
    g.size[a] = static_cast<int64_t>(n);
  }
  g.spacing_mm = spacing_mm;
  // centre the grid on the box
  for (int a = 0; a < 3; ++a)
    g.origin_mm[a] = 0.5 * (lo[a] + hi[a]) - 0.5 * static_cast<double>(g.size[a] - 1) * spacing_mm[a];
  g.direction = Mat3::Identity();
  return g;
}

Image<uint8_t> draw_spheres(const ImageGeometry& g, const std::vector<Vec3>& centres_mm,
                            const std::vector<double>& radii_mm, Progress* progress) {
  check_spheres(centres_mm, radii_mm);
  Image<uint8_t> out(g, 0);
  const Mat3 m = g.index_to_physical_matrix();
  const Mat3 inv = m.inverse();
  std::vector<Box> boxes(centres_mm.size());
  for (size_t n = 0; n < boxes.size(); ++n) boxes[n] = ball_box(g, inv, centres_mm[n], radii_mm[n]);
  if (progress) progress->begin("drawing spheres");
  parallel_slabs(g.size[2], [&](int64_t k0, int64_t k1, int part) {
    for (size_t n = 0; n < boxes.size(); ++n) {
      if (progress && part == 0 && (n & 1023) == 0) progress->update(double(n) / double(boxes.size()));
      const Box& b = boxes[n];
      const int64_t klo = std::max(b.lo[2], k0), khi = std::min(b.hi[2], k1 - 1);
      if (b.empty() || klo > khi) continue;
      const Vec3& c = centres_mm[n];
      const double r2 = radii_mm[n] * radii_mm[n] * (1.0 - kSphereRelTol);
      for (int64_t k = klo; k <= khi; ++k)
        for (int64_t j = b.lo[1]; j <= b.hi[1]; ++j) {
          // x - c = base + i * m0 along the row
          const Vec3 base = g.origin_mm + m.col(1) * double(j) + m.col(2) * double(k) - c;
          uint8_t* row = out.voxels.data() + g.offset(0, j, k);
          for (int64_t i = b.lo[0]; i <= b.hi[0]; ++i)
            if ((base + m.col(0) * double(i)).squaredNorm() < r2) row[i] = 1;
        }
    }
  });
  if (progress) progress->end();
  return out;
}

Image<uint8_t> draw_centreline_tubes(const ImageGeometry& g, const Centreline& centreline, Progress* progress) {
  for (size_t n = 0; n < centreline.nodes.size(); ++n) {
    const auto& node = centreline.nodes[n];
    if (!std::isfinite(node.radius_mm) || node.radius_mm < 0 || !node.position_mm.allFinite())
      throw InputError("centreline", "node " + std::to_string(n) + " has radius " + std::to_string(node.radius_mm) +
                                         " or a position that is not finite; radii must be finite and >= 0 mm");
  }
  std::vector<int> degree(centreline.nodes.size(), 0);
  std::vector<RoundCone> cones;
  for (const auto& e : centreline.edges) {
    for (int32_t v : e)
      if (v < 0 || static_cast<size_t>(v) >= centreline.nodes.size())
        throw InputError("centreline", "edge node " + std::to_string(v) + " out of range (" +
                                           std::to_string(centreline.nodes.size()) + " nodes)");
    const auto& p = centreline.nodes[static_cast<size_t>(e[0])];
    const auto& q = centreline.nodes[static_cast<size_t>(e[1])];
    cones.emplace_back(p.position_mm, q.position_mm, p.radius_mm, q.radius_mm);
    ++degree[static_cast<size_t>(e[0])];
    ++degree[static_cast<size_t>(e[1])];
  }
  // isolated nodes are drawn as their spheres
  for (size_t n = 0; n < degree.size(); ++n)
    if (degree[n] == 0 && centreline.nodes[n].radius_mm > 0)
      cones.emplace_back(centreline.nodes[n].position_mm, centreline.nodes[n].position_mm,
                         centreline.nodes[n].radius_mm, centreline.nodes[n].radius_mm);
  if (cones.empty()) throw InputError("centreline", "has no node or edge to draw");

  Image<uint8_t> out(g, 0);
  const Mat3 m = g.index_to_physical_matrix();
  const Mat3 inv = m.inverse();
  std::vector<Box> boxes(cones.size());
  for (size_t n = 0; n < cones.size(); ++n)
    boxes[n] = merge(ball_box(g, inv, cones[n].a, cones[n].ra), ball_box(g, inv, cones[n].b, cones[n].rb));
  if (progress) progress->begin("drawing tubes");
  parallel_slabs(g.size[2], [&](int64_t k0, int64_t k1, int part) {
    for (size_t n = 0; n < cones.size(); ++n) {
      if (progress && part == 0 && (n & 255) == 0) progress->update(double(n) / double(cones.size()));
      const Box& b = boxes[n];
      const int64_t klo = std::max(b.lo[2], k0), khi = std::min(b.hi[2], k1 - 1);
      if (b.empty() || klo > khi) continue;
      const RoundCone& cone = cones[n];
      for (int64_t k = klo; k <= khi; ++k)
        for (int64_t j = b.lo[1]; j <= b.hi[1]; ++j) {
          const Vec3 base = g.origin_mm + m.col(1) * double(j) + m.col(2) * double(k);
          uint8_t* row = out.voxels.data() + g.offset(0, j, k);
          for (int64_t i = b.lo[0]; i <= b.hi[0]; ++i)
            if (!row[i] && cone.inside(base + m.col(0) * double(i))) row[i] = 1;
        }
    }
  });
  if (progress) progress->end();
  return out;
}

}  // namespace vasculab
