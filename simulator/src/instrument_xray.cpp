// Analytic instrument line integrals (instrument_xray.h): cylinder chords between two cut planes,
// the mitred pieces of a polyline instrument with its bands, and their accumulation along rays.
#include "vasculab/simulator/instrument_xray.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"

namespace vasculab {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// a joint bent by more than 120 degrees gets flat caps: a mitre would reach far beyond it
constexpr double kMinMitreCos = 0.5;

// the ray's chord through the wall of a piece, from values precomputed for the ray's origin o:
// w the unit axis, m_perp the part of o - a across the axis, ma = (o - a).n_a, mb = (o - b).n_b
inline double wall_chord(const Vec3& d, const Vec3& w, const Vec3& m_perp, double m_perp2, double ma, double mb,
                         const Vec3& n_a, const Vec3& n_b, double r_outer, double r_inner) {
  double lo = 0.0, hi = kInf;
  // the two cut planes
  const double da = d.dot(n_a);
  if (std::abs(da) < 1e-15) {
    if (ma < 0.0) return 0.0;
  } else {
    const double t = -ma / da;
    if (da > 0.0) lo = std::max(lo, t); else hi = std::min(hi, t);
  }
  // a ray lying in a cut plane belongs to the piece that starts there (half-open pieces)
  const double db = d.dot(n_b);
  if (std::abs(db) < 1e-15) {
    if (mb >= 0.0) return 0.0;
  } else {
    const double t = -mb / db;
    if (db > 0.0) hi = std::min(hi, t); else lo = std::max(lo, t);
  }
  if (!(hi > lo)) return 0.0;
  // the cylinders: A t^2 + 2 B t + C <= 0 with A = |d_perp|^2, B = m_perp.d, C = |m_perp|^2 - r^2
  const double dw = d.dot(w);
  const double A = std::max(0.0, 1.0 - dw * dw);
  const double B = m_perp.dot(d);
  auto inside = [&](double r) {
    const double C = m_perp2 - r * r;
    if (A < 1e-12) return C <= 0.0 && std::isfinite(hi) ? hi - lo : 0.0;  // along the axis
    const double disc = B * B - A * C;
    if (disc <= 0.0) return 0.0;
    const double sq = std::sqrt(disc);
    const double t1 = (-B - sq) / A, t2 = (-B + sq) / A;
    return std::max(0.0, std::min(hi, t2) - std::max(lo, t1));
  };
  double chord = inside(r_outer);
  if (r_inner > 0.0 && chord > 0.0) chord -= inside(r_inner);
  return std::max(0.0, chord);
}

// one piece of an instrument: a straight run between two cut planes, one material
struct Piece {
  Vec3 a, b, w, n_a, n_b;
  double r_outer, r_inner, mu;
  double reach_mm;  // every point of the piece lies within reach_mm of segment ab
};

inline double piece_chord(const Piece& p, const Vec3& o, const Vec3& d) {
  const Vec3 m = o - p.a;
  const Vec3 m_perp = m - m.dot(p.w) * p.w;
  return wall_chord(d, p.w, m_perp, m_perp.squaredNorm(), m.dot(p.n_a), (o - p.b).dot(p.n_b), p.n_a, p.n_b, p.r_outer,
                    p.r_inner);
}

// calls visit(piece) for each piece of the instrument, proximal to distal: segments cut at the
// bands' ends, joints mitred along the bisecting plane
template <class Visit>
void for_each_piece(const InstrumentXray& x, const Vec3* nodes, size_t n, Visit&& visit) {
  if (n < 2) return;
  double total = 0.0;
  for (size_t i = 1; i < n; ++i) total += (nodes[i] - nodes[i - 1]).norm();
  // unit direction of segment i (zero for a degenerate one)
  auto dir = [&](size_t i) -> Vec3 {
    const Vec3 e = nodes[i + 1] - nodes[i];
    const double l = e.norm();
    return l > 1e-12 ? Vec3(e / l) : Vec3::Zero();
  };
  // the cut plane's normal at node k (1..n-2) for segment `seg` (k - 1 or k), and the cut's cosine
  auto joint = [&](size_t k, const Vec3& own, double& cos_half) -> Vec3 {
    cos_half = 1.0;
    if (k == 0 || k + 1 >= n) return own;
    const Vec3 d0 = dir(k - 1), d1 = dir(k);
    const Vec3 s = d0 + d1;
    const double c = 0.5 * s.norm();
    if (d0.isZero() || d1.isZero() || c < kMinMitreCos) return own;
    cos_half = c;
    return s / s.norm();
  };
  double s0 = 0.0;
  // bands are sorted from the tip back: walking proximal to distal visits them last to first
  std::ptrdiff_t band = static_cast<std::ptrdiff_t>(x.bands.size()) - 1;
  for (size_t i = 0; i + 1 < n; ++i) {
    const Vec3 w = dir(i);
    const double len = (nodes[i + 1] - nodes[i]).norm();
    const double s1 = s0 + len;
    if (w.isZero()) {
      s0 = s1;
      continue;
    }
    double cos_a = 1.0, cos_b = 1.0;
    const Vec3 n_start = joint(i, w, cos_a), n_end = joint(i + 1, w, cos_b);
    // walk the segment's arc [s0, s1] through the bands (in proximal arc: total - from_tip)
    double at = s0;
    while (at < s1 - 1e-12) {
      while (band >= 0 && total - x.bands[static_cast<size_t>(band)].from_tip_start_mm <= at + 1e-12) --band;
      double next = s1, mu = x.mu_per_mm, r_inner = x.inner_radius_mm;
      if (band >= 0) {
        const InstrumentBand& bd = x.bands[static_cast<size_t>(band)];
        const double b_lo = total - bd.from_tip_end_mm, b_hi = total - bd.from_tip_start_mm;
        if (b_lo <= at + 1e-12) {  // inside this band
          next = std::min(s1, b_hi);
          mu = bd.mu_per_mm;
          if (bd.solid) r_inner = 0.0;
        } else {
          next = std::min(s1, b_lo);
        }
      }
      if (mu > 0.0) {
        Piece p;
        p.a = nodes[i] + (at - s0) * w;
        p.b = nodes[i] + (next - s0) * w;
        p.w = w;
        const bool at_start = at <= s0 + 1e-12, at_end = next >= s1 - 1e-12;
        p.n_a = at_start ? n_start : w;
        p.n_b = at_end ? n_end : w;
        p.r_outer = x.outer_radius_mm;
        p.r_inner = r_inner;
        p.mu = mu;
        // a mitre's ellipse reaches r / cos(half the bend) from the joint
        p.reach_mm = x.outer_radius_mm / std::min(at_start ? cos_a : 1.0, at_end ? cos_b : 1.0);
        visit(p);
      }
      at = next;
    }
    s0 = s1;
  }
}

}  // namespace

double cylinder_chord_mm(const Vec3& o, const Vec3& d, const Vec3& a, const Vec3& b, double radius_mm, const Vec3& n_a,
                         const Vec3& n_b) {
  const Vec3 e = b - a;
  const double l = e.norm();
  if (!(l > 0.0) || !(radius_mm > 0.0)) return 0.0;
  const Vec3 w = e / l;
  const Vec3 m = o - a;
  const Vec3 m_perp = m - m.dot(w) * w;
  return wall_chord(d, w, m_perp, m_perp.squaredNorm(), m.dot(n_a), (o - b).dot(n_b), n_a, n_b, radius_mm, 0.0);
}

double cylinder_chord_mm(const Vec3& o, const Vec3& d, const Vec3& a, const Vec3& b, double radius_mm) {
  const Vec3 e = b - a;
  const double l = e.norm();
  if (!(l > 0.0)) return 0.0;
  const Vec3 w = e / l;
  return cylinder_chord_mm(o, d, a, b, radius_mm, w, w);
}

double tube_wall_chord_mm(const Vec3& o, const Vec3& d, const Vec3& a, const Vec3& b, double outer_radius_mm,
                          double inner_radius_mm) {
  const Vec3 e = b - a;
  const double l = e.norm();
  if (!(l > 0.0) || !(outer_radius_mm > 0.0)) return 0.0;
  const Vec3 w = e / l;
  const Vec3 m = o - a;
  const Vec3 m_perp = m - m.dot(w) * w;
  return wall_chord(d, w, m_perp, m_perp.squaredNorm(), m.dot(w), (o - b).dot(w), w, w, outer_radius_mm,
                    std::max(0.0, inner_radius_mm));
}

void validate_instrument_xray(const InstrumentXray& x) {
  if (!std::isfinite(x.outer_radius_mm) || x.outer_radius_mm <= 0.0)
    throw InputError("instrument", "outer_radius_mm " + format_number(x.outer_radius_mm) + " is out of range; accepted: > 0 mm");
  if (!std::isfinite(x.inner_radius_mm) || x.inner_radius_mm < 0.0 || x.inner_radius_mm >= x.outer_radius_mm)
    throw InputError("instrument", "inner_radius_mm " + format_number(x.inner_radius_mm) +
                                       " is out of range; accepted: 0 <= inner < outer_radius_mm (" +
                                       format_number(x.outer_radius_mm) + ")");
  if (!std::isfinite(x.mu_per_mm) || x.mu_per_mm < 0.0)
    throw InputError("instrument", "mu_per_mm " + format_number(x.mu_per_mm) + " is out of range; accepted: finite, >= 0 per mm");
  double prev_end = 0.0;
  for (size_t k = 0; k < x.bands.size(); ++k) {
    const InstrumentBand& b = x.bands[k];
    const std::string at = "bands[" + std::to_string(k) + "]";
    if (!std::isfinite(b.from_tip_start_mm) || !std::isfinite(b.from_tip_end_mm) || b.from_tip_start_mm < prev_end ||
        b.from_tip_end_mm <= b.from_tip_start_mm)
      throw InputError("instrument", at + " spans " + format_number(b.from_tip_start_mm) + ".." +
                                         format_number(b.from_tip_end_mm) +
                                         " mm from the tip; accepted: start >= 0 and >= the previous band's end, end > start");
    if (!std::isfinite(b.mu_per_mm) || b.mu_per_mm < 0.0)
      throw InputError("instrument", at + ".mu_per_mm " + format_number(b.mu_per_mm) + " is out of range; accepted: finite, >= 0 per mm");
    prev_end = b.from_tip_end_mm;
  }
}

PinholeCamera make_pinhole_camera(const Eigen::Matrix<double, 3, 4>& P, int width, int height) {
  if (width < 1 || width > 16384 || height < 1 || height > 16384)
    throw InputError("camera", "size " + std::to_string(width) + "x" + std::to_string(height) +
                                   " is out of range; accepted: 1..16384 pixels each way");
  const Eigen::Matrix3d M = P.leftCols<3>();
  if (!P.allFinite() || !(std::abs(M.determinant()) > 1e-12 * std::pow(M.norm(), 3.0)))
    throw InputError("camera", "the projection matrix's left 3x3 block is singular or not finite; accepted: a finite pinhole P = [M | p4], M invertible");
  PinholeCamera c;
  c.P = P;
  c.width = width;
  c.height = height;
  c.M_inv = M.inverse();
  c.centre_mm = -c.M_inv * P.col(3);
  return c;
}

Vec3 pixel_ray(const PinholeCamera& c, double u, double v) { return (c.M_inv * Vec3(u, v, 1.0)).normalized(); }

void accumulate_instrument(const InstrumentXray& x, const Vec3* nodes, size_t n, const PinholeCamera& cam, float* image,
                           float scale) {
  const Vec3& o = cam.centre_mm;
  for_each_piece(x, nodes, n, [&](const Piece& p) {
    // the projected bounding box of the piece's 3-D box grown by its reach
    const Vec3 lo = p.a.cwiseMin(p.b) - Vec3::Constant(p.reach_mm);
    const Vec3 hi = p.a.cwiseMax(p.b) + Vec3::Constant(p.reach_mm);
    double u0 = kInf, u1 = -kInf, v0 = kInf, v1 = -kInf;
    int behind = 0;
    for (int k = 0; k < 8; ++k) {
      const Vec3 corner((k & 1) ? hi.x() : lo.x(), (k & 2) ? hi.y() : lo.y(), (k & 4) ? hi.z() : lo.z());
      const Vec3 q = cam.P.leftCols<3>() * corner + cam.P.col(3);
      if (q.z() <= 1e-9) {
        ++behind;
        continue;
      }
      u0 = std::min(u0, q.x() / q.z()), u1 = std::max(u1, q.x() / q.z());
      v0 = std::min(v0, q.y() / q.z()), v1 = std::max(v1, q.y() / q.z());
    }
    if (behind == 8) return;
    int x0 = 0, x1 = cam.width - 1, y0 = 0, y1 = cam.height - 1;
    if (behind == 0) {
      if (u1 < -0.5 || v1 < -0.5 || u0 > cam.width - 0.5 || v0 > cam.height - 0.5) return;
      x0 = std::max(x0, static_cast<int>(std::floor(u0))), x1 = std::min(x1, static_cast<int>(std::ceil(u1)));
      y0 = std::max(y0, static_cast<int>(std::floor(v0))), y1 = std::min(y1, static_cast<int>(std::ceil(v1)));
    }
    // per piece: the ray origin's offsets; per pixel: its direction
    const Vec3 m = o - p.a;
    const Vec3 m_perp = m - m.dot(p.w) * p.w;
    const double m_perp2 = m_perp.squaredNorm(), ma = m.dot(p.n_a), mb = (o - p.b).dot(p.n_b);
    const float k = static_cast<float>(p.mu) * scale;
    for (int y = y0; y <= y1; ++y) {
      const Vec3 row = cam.M_inv * Vec3(0.0, y, 1.0);
      const Vec3 step = cam.M_inv.col(0);
      for (int xx = x0; xx <= x1; ++xx) {
        const Vec3 d = (row + xx * step).normalized();
        const double c = wall_chord(d, p.w, m_perp, m_perp2, ma, mb, p.n_a, p.n_b, p.r_outer, p.r_inner);
        if (c > 0.0) image[static_cast<size_t>(y) * static_cast<size_t>(cam.width) + static_cast<size_t>(xx)] += k * static_cast<float>(c);
      }
    }
  });
}

void accumulate_instrument_rays(const InstrumentXray& x, const Vec3* nodes, size_t n, const Vec3* origins,
                                const Vec3* directions, size_t rays, float* out) {
  for_each_piece(x, nodes, n, [&](const Piece& p) {
    for (size_t k = 0; k < rays; ++k) {
      const double c = piece_chord(p, origins[k], directions[k]);
      if (c > 0.0) out[k] += static_cast<float>(p.mu * c);
    }
  });
}

}  // namespace vasculab
