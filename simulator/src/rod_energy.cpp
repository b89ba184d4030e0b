// Discrete elastic rod energy (rod_energy.h). Stretching is differentiated by hand. Each
// bend/twist term, a function of its two edge vectors and two angles, is one templated function:
// evaluated in double for the rest state, with Eigen's forward-mode AutoDiffScalar for the
// reference gradient (rod_energy and rod_energy_gradient themselves use the hand-written pass of
// rod_hessian.cpp, one transport and one sincos per edge), and with a
// second-order forward type (value, gradient, Hessian) for the Hessian. The
// derivatives are exact to rounding and include the reference frames' and reference twist's
// dependence on positions through parallel transport.
#include "vasculab/simulator/rod_energy.h"

#include <cmath>
#include <string>
#include <unsupported/Eigen/AutoDiff>

#include "rod_detail.h"
#include "vasculab/common/error.h"

namespace vasculab {
namespace {

using rod_detail::check_all;
using rod_detail::transport_d;

using Eigen::Vector3d;
constexpr int kStencil = 11;  // unknowns of one bend/twist term: x_{i-1}, th_{i-1}, x_i, th_i, x_{i+1}
constexpr int kLocal = 8;     // what the term depends on: e_{i-1}, th_{i-1}, e_i, th_i
using Ad1 = Eigen::AutoDiffScalar<Eigen::Matrix<double, kLocal, 1>>;
// value, gradient and Hessian in the kLocal variables, carried through every operation
// (second-order forward mode; faster here than nesting AutoDiffScalar)
struct Ad2 {
  // every operation sets all fields (no zero-filling of results)
  bool constant = false;  // g and h are zero: products with it are scalings
  double v;
  Eigen::Matrix<double, kLocal, 1> g;
  Eigen::Matrix<double, kLocal, kLocal> h;
};
Ad2 scaled(const Ad2& a, double s) {
  Ad2 r;
  r.v = a.v * s;
  r.g = a.g * s;
  r.h = a.h * s;
  return r;
}
Ad2 operator+(const Ad2& a, const Ad2& b) {
  if (b.constant) {
    Ad2 r = a;
    r.v += b.v;
    return r;
  }
  Ad2 r;
  r.v = a.v + b.v;
  r.g = a.g + b.g;
  r.h = a.h + b.h;
  return r;
}
Ad2 operator-(const Ad2& a, const Ad2& b) {
  if (b.constant) {
    Ad2 r = a;
    r.v -= b.v;
    return r;
  }
  Ad2 r;
  r.v = a.v - b.v;
  r.g = a.g - b.g;
  r.h = a.h - b.h;
  return r;
}
Ad2 operator*(const Ad2& a, const Ad2& b) {
  if (b.constant) return scaled(a, b.v);
  if (a.constant) return scaled(b, a.v);
  Ad2 r;
  r.v = a.v * b.v;
  r.g = a.g * b.v + b.g * a.v;
  r.h = a.h * b.v + b.h * a.v + a.g * b.g.transpose() + b.g * a.g.transpose();
  return r;
}
// f(a) from f, f' and f'' at a's value
Ad2 chain(const Ad2& a, double f, double f1, double f2) {
  Ad2 r;
  r.v = f;
  r.g = f1 * a.g;
  r.h = f1 * a.h + f2 * a.g * a.g.transpose();
  return r;
}
Ad2 operator/(const Ad2& a, const Ad2& b) {
  return a * chain(b, 1.0 / b.v, -1.0 / (b.v * b.v), 2.0 / (b.v * b.v * b.v));
}
Ad2 sqrt(const Ad2& a) {
  const double s = std::sqrt(a.v);
  return chain(a, s, 0.5 / s, -0.25 / (s * a.v));
}
Ad2 sin(const Ad2& a) { return chain(a, std::sin(a.v), std::cos(a.v), -std::sin(a.v)); }
Ad2 cos(const Ad2& a) { return chain(a, std::cos(a.v), -std::sin(a.v), -std::cos(a.v)); }
Ad2 asin(const Ad2& a) {
  const double c = 1.0 - a.v * a.v;
  return chain(a, std::asin(a.v), 1.0 / std::sqrt(c), a.v / (c * std::sqrt(c)));
}
using Local = Eigen::Matrix<double, kLocal, 1>;

// the local values [e_{i-1}, th_{i-1}, e_i, th_i] = A q_stencil
Eigen::Matrix<double, kLocal, kStencil> local_map() {
  Eigen::Matrix<double, kLocal, kStencil> a = Eigen::Matrix<double, kLocal, kStencil>::Zero();
  for (int k = 0; k < 3; ++k) {
    a(k, 4 + k) = 1.0;
    a(k, k) = -1.0;
    a(4 + k, 8 + k) = 1.0;
    a(4 + k, 4 + k) = -1.0;
  }
  a(3, 3) = 1.0;
  a(7, 7) = 1.0;
  return a;
}

Local local_values(const double* q) {
  Local v;
  for (int k = 0; k < 3; ++k) {
    v[k] = q[4 + k] - q[k];
    v[4 + k] = q[8 + k] - q[4 + k];
  }
  v[3] = q[3];
  v[7] = q[7];
  return v;
}

// constants lifted into a scalar type
template <class S>
S cst(double v) {
  return S(v);
}
template <>
Ad2 cst<Ad2>(double v) {
  Ad2 r;
  r.constant = true;
  r.v = v;
  r.g.setZero();
  r.h.setZero();
  return r;
}

// a minimal 3-vector over any scalar (keeps AutoDiffScalar expression templates out of Eigen)
template <class S>
struct V3 {
  S x, y, z;
};
template <class S>
V3<S> lift(const Vector3d& v) {
  return {cst<S>(v.x()), cst<S>(v.y()), cst<S>(v.z())};
}
template <class S>
V3<S> operator+(const V3<S>& a, const V3<S>& b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
template <class S>
V3<S> operator-(const V3<S>& a, const V3<S>& b) {
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
template <class S>
V3<S> scale(const V3<S>& a, const S& s) {
  return {a.x * s, a.y * s, a.z * s};
}
template <class S>
S dot(const V3<S>& a, const V3<S>& b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
template <class S>
V3<S> cross(const V3<S>& a, const V3<S>& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

// parallel transport of v (perpendicular to unit t0) to unit t: the rotation about t0 x t that
// takes t0 to t, applied to v
template <class S>
V3<S> transport(const V3<S>& v, const V3<S>& t0, const V3<S>& t) {
  const S f = dot(v, t) / (cst<S>(1.0) + dot(t0, t));
  return v - scale(t0 + t, f);
}

double value_of(double v) { return v; }
double value_of(const Ad1& v) { return v.value(); }
double value_of(const Ad2& v) { return v.v; }

// atan2(y, x) for any scalar (Eigen's AutoDiff atan2 returns dynamic-size derivatives): the
// angle a of the values, plus the angle of (x, y) turned back by a, which is near 0 where asin is
// smooth
template <class S>
S smooth_atan2(const S& y, const S& x) {
  using std::asin;
  using std::sqrt;
  const double a = std::atan2(value_of(y), value_of(x)), c = std::cos(a), s = std::sin(a);
  const S yr = y * cst<S>(c) - x * cst<S>(s), xr = x * cst<S>(c) + y * cst<S>(s);
  return cst<S>(a) + asin(S(yr / sqrt(S(xr * xr + yr * yr))));
}

// the constants of one interior vertex's bend/twist term
struct Stencil {
  Vector3d ta0, tb0, d1a0, d1b0;  // frames' tangents and directors of edges i-1 and i
  double twist0 = 0.0;            // reference twist at those tangents
  double c0 = 1.0, s0 = 0.0;      // cos, sin of the transported-frame angle at those tangents
  double eba = 1.0, ebb = 1.0;    // rest lengths
};

// material curvature (k1, k2) and reference twist m of the stencil's local values
// q = [e_{i-1}, th_{i-1}, e_i, th_i] (8 values)
template <class S>
void stencil_terms(const S* q, const Stencil& c, S& k1, S& k2, S& m) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const V3<S> ea{q[0], q[1], q[2]}, eb{q[4], q[5], q[6]};
  const S tha = q[3], thb = q[7];
  const S la = sqrt(dot(ea, ea)), lb = sqrt(dot(eb, eb));
  const V3<S> ta = scale(ea, S(cst<S>(1.0) / la)), tb = scale(eb, S(cst<S>(1.0) / lb));
  // reference directors carried to the current edges
  const V3<S> d1a = transport(lift<S>(c.d1a0), lift<S>(c.ta0), ta);
  const V3<S> d1b = transport(lift<S>(c.d1b0), lift<S>(c.tb0), tb);
  // reference twist: angle about tb from d1a (transported to edge i) to d1b, continued from twist0
  const V3<S> u = transport(d1a, ta, tb);
  const S cs = dot(u, d1b), sn = dot(cross(u, d1b), tb);
  m = cst<S>(c.twist0) + smooth_atan2(S(sn * cst<S>(c.c0) - cs * cst<S>(c.s0)), S(cs * cst<S>(c.c0) + sn * cst<S>(c.s0)));
  // material frames
  const V3<S> d2a = cross(ta, d1a), d2b = cross(tb, d1b);
  const S ca = cos(tha), sa = sin(tha), cb = cos(thb), sb = sin(thb);
  const V3<S> m1a = scale(d1a, ca) + scale(d2a, sa), m2a = scale(d2a, ca) - scale(d1a, sa);
  const V3<S> m1b = scale(d1b, cb) + scale(d2b, sb), m2b = scale(d2b, cb) - scale(d1b, sb);
  // curvature binormal and its material components, averaged over the two edges
  const S den = cst<S>(c.eba * c.ebb) + dot(ea, eb);
  const V3<S> kb = scale(cross(ea, eb), S(cst<S>(2.0) / den));
  k1 = cst<S>(0.5) * (dot(kb, m2a) + dot(kb, m2b));
  k2 = cst<S>(-0.5) * (dot(kb, m1a) + dot(kb, m1b));
}

template <class S>
S stencil_energy(const S* q, const Stencil& c, const Eigen::Vector2d& kbar, double twist_bar, double ei, double gj) {
  S k1, k2, m;
  stencil_terms(q, c, k1, k2, m);
  const double lbar = 0.5 * (c.eba + c.ebb);
  const S dk1 = k1 - cst<S>(kbar.x()), dk2 = k2 - cst<S>(kbar.y());
  const S tw = q[7] - q[3] + m - cst<S>(twist_bar);
  return cst<S>(0.5 * ei / lbar) * (dk1 * dk1 + dk2 * dk2) + cst<S>(0.5 * gj / lbar) * (tw * tw);
}

double angle_of(const Vector3d& u, const Vector3d& d1b, const Vector3d& tb, double& c, double& s) {
  rod_detail::unit_angle(u, d1b, tb, c, s);
  return std::atan2(s, c);
}

Stencil make_stencil(const RodRest& rest, const RodFrames& f, int i) {
  Stencil c;
  c.ta0 = f.tangent[i - 1];
  c.tb0 = f.tangent[i];
  c.d1a0 = f.d1[i - 1];
  c.d1b0 = f.d1[i];
  c.twist0 = f.twist[i - 1];
  angle_of(transport_d(c.d1a0, c.ta0, c.tb0), c.d1b0, c.tb0, c.c0, c.s0);
  c.eba = rest.edge_length_mm[i - 1];
  c.ebb = rest.edge_length_mm[i];
  return c;
}

std::string num(size_t v) { return std::to_string(v); }

// checks sizes and returns n (nodes)
int check_frames(const RodFrames& f, size_t n) {
  if (f.tangent.size() != n - 1 || f.d1.size() != n - 1 || f.twist.size() != n - 2)
    throw InputError("rod", "frames hold " + num(f.tangent.size()) + " tangents, " + num(f.d1.size()) + " d1 and " +
                                num(f.twist.size()) + " twists: accepted " + num(n - 1) + ", " + num(n - 1) + " and " +
                                num(n - 2) + " for " + num(n) + " nodes");
  return static_cast<int>(n);
}

// an edge must have a length and must not point against its frame's tangent (where parallel
// transport is undefined)
void check_edge(const Vector3d& e, const Vector3d& frame_tangent, size_t j) {
  const double l = e.norm();
  if (!(l > 0.0)) throw InputError("rod", "edge " + num(j) + " has zero length");
  if (!(e.dot(frame_tangent) > -(1.0 - 1e-9) * l))
    throw InputError("rod", "edge " + num(j) +
                                " points against its reference frame's tangent: accepted less than 180 degrees of "
                                "turn between frame updates");
}

// stretching of edge j: energy, gradient along e, Hessian in e
double stretch(const RodRest& r, const ConstQ& q, int j, Vector3d* g, Eigen::Matrix3d* h) {
  const Vector3d e = q.segment<3>(4 * j + 4) - q.segment<3>(4 * j);
  const double l = e.norm(), lb = r.edge_length_mm[j], ea = r.ea_N[j];
  const double strain = l / lb - 1.0;
  const Vector3d t = e / l;
  if (g) *g = ea * strain * t;
  if (h) {
    const Eigen::Matrix3d tt = t * t.transpose();
    *h = (ea / lb) * tt + (ea * strain / l) * (Eigen::Matrix3d::Identity() - tt);
  }
  return 0.5 * ea * strain * strain * lb;
}

}  // namespace

namespace rod_detail {

int check_all(const RodRest& r, const ConstQ& q, const RodFrames& f) {
  if (q.size() < 7 || (q.size() + 1) % 4 != 0)
    throw InputError("rod", "state of " + std::to_string(q.size()) + " values: accepted 4n - 1 with n >= 2 nodes");
  const size_t n = static_cast<size_t>((q.size() + 1) / 4);
  if (r.edge_length_mm.size() != n - 1 || r.ea_N.size() != n - 1 || r.kappa_bar.size() != n - 2 || r.twist_bar.size() != n - 2 ||
      r.ei_Nmm2.size() != n - 2 || r.gj_Nmm2.size() != n - 2)
    throw InputError("rod", "rest state sizes do not match " + num(n) +
                                " nodes: accepted n - 1 edge lengths and EA, n - 2 kappa_bar, twist_bar, EI and GJ");
  for (double l : r.edge_length_mm)
    if (!(l > 0.0)) throw InputError("rod", "rest edge length " + std::to_string(l) + ": accepted > 0 mm");
  check_frames(f, n);
  // check_edge's conditions without its square root (every energy evaluation runs them): |e|^2 > 0
  // and e . t0 > -(1 - 1e-9) |e|; an edge that fails them goes to check_edge for its message
  constexpr double kOpposite = (1.0 - 1e-9) * (1.0 - 1e-9);
  const double* x = q.data();
  for (size_t j = 0; j + 1 < n; ++j, x += 4) {
    const double e0 = x[4] - x[0], e1 = x[5] - x[1], e2 = x[6] - x[2];
    const double ll = e0 * e0 + e1 * e1 + e2 * e2;
    const Vector3d& t0 = f.tangent[j];
    const double along = e0 * t0.x() + e1 * t0.y() + e2 * t0.z();
    if (!(ll > 0.0 && (along >= 0.0 || along * along < kOpposite * ll)))
      check_edge(q.segment<3>(4 * j + 4) - q.segment<3>(4 * j), f.tangent[j], j);
  }
  return static_cast<int>(n);
}

void check_hessian(const BandedLdlt& h, int n) {
  const int size = 4 * n - 1;
  if (h.size() != size || h.bandwidth() < std::min(kRodHessianBandwidth, size - 1))
    throw InputError("rod", "Hessian of size " + std::to_string(h.size()) + " and bandwidth " +
                                std::to_string(h.bandwidth()) + ": accepted size " + std::to_string(size) +
                                " and bandwidth >= " + std::to_string(kRodHessianBandwidth));
}

void unit_angle(const Vector3d& u, const Vector3d& d1b, const Vector3d& tb, double& c, double& s) {
  c = u.dot(d1b);
  s = u.cross(d1b).dot(tb);
  const double r = std::hypot(c, s);
  if (!(r > 0.0)) throw InputError("rod", "reference directors are not perpendicular to their tangents");
  c /= r;
  s /= r;
}

}  // namespace rod_detail

namespace {

// one pass, in place (no allocation): keep the previous edge's old frame
template <class Pos>
void update_frames_unchecked(const Pos& x, size_t n, RodFrames& f) {
  Vector3d prev_t = Vector3d::Zero(), prev_d1 = Vector3d::Zero();  // set before first use (j > 0)
  for (size_t j = 0; j + 1 < n; ++j) {
    const Vector3d old_t = f.tangent[j], old_d1 = f.d1[j];
    const Vector3d t = (x(j + 1) - x(j)).normalized();
    Vector3d d1 = transport_d(old_d1, old_t, t);
    d1 = (d1 - d1.dot(t) * t).normalized();  // remove rounding drift: unit and perpendicular
    if (j > 0) {
      // the twist's change: the angle from (c0, s0) (the old frames) to (c1, s1) (the new), each
      // up to a positive factor (directors transported without the division, not normalised)
      const Vector3d u0 = rod_detail::transport_d_scaled(prev_d1, prev_t, old_t);
      const Vector3d u1 = rod_detail::transport_d_scaled(f.d1[j - 1], f.tangent[j - 1], t);
      double c0 = u0.dot(old_d1), s0 = u0.cross(old_d1).dot(old_t);
      double c1 = u1.dot(d1), s1 = u1.cross(d1).dot(t);
      if (!(c0 * c0 + s0 * s0 > 0.0))  // throws
        rod_detail::unit_angle(transport_d(prev_d1, prev_t, old_t), old_d1, old_t, c0, s0);
      if (!(c1 * c1 + s1 * s1 > 0.0))  // throws
        rod_detail::unit_angle(transport_d(f.d1[j - 1], f.tangent[j - 1], t), d1, t, c1, s1);
      f.twist[j - 1] += rod_detail::small_atan2(s1 * c0 - c1 * s0, c1 * c0 + s1 * s0);
    }
    prev_t = old_t;
    prev_d1 = old_d1;
    f.tangent[j] = t;
    f.d1[j] = d1;
  }
}

}  // namespace

RodFrames rod_space_parallel_frames(const std::vector<Vector3d>& x, const Vector3d& d1_hint) {
  if (x.size() < 2) throw InputError("rod", num(x.size()) + " nodes: accepted at least 2");
  RodFrames f;
  for (size_t j = 0; j + 1 < x.size(); ++j) {
    const Vector3d e = x[j + 1] - x[j];
    if (!(e.norm() > 0.0)) throw InputError("rod", "edge " + num(j) + " has zero length");
    f.tangent.push_back(e.normalized());
  }
  Vector3d d = d1_hint - d1_hint.dot(f.tangent[0]) * f.tangent[0];
  if (!(d.norm() > 1e-9 * d1_hint.norm()))
    throw InputError("rod", "d1 hint is parallel to the first edge: accepted any other direction");
  f.d1.push_back(d.normalized());
  for (size_t j = 1; j < f.tangent.size(); ++j) {
    if (f.tangent[j - 1].dot(f.tangent[j]) < -1.0 + 1e-12)
      throw InputError("rod", "edges " + num(j - 1) + " and " + num(j) + " are opposite");
    f.d1.push_back(transport_d(f.d1[j - 1], f.tangent[j - 1], f.tangent[j]).normalized());
  }
  f.twist.assign(x.size() - 2, 0.0);
  return f;
}

void rod_update_frames(const std::vector<Vector3d>& x, RodFrames& f) {
  if (x.size() < 2) throw InputError("rod", num(x.size()) + " nodes: accepted at least 2");
  const size_t n = x.size();
  check_frames(f, n);
  for (size_t j = 0; j + 1 < n; ++j) check_edge(x[j + 1] - x[j], f.tangent[j], j);
  update_frames_unchecked([&](size_t j) { return x[j]; }, n, f);
}

void rod_update_frames(const ConstQ& q, RodFrames& f) {
  if (q.size() < 7 || (q.size() + 1) % 4 != 0)
    throw InputError("rod", "state of " + std::to_string(q.size()) + " values: accepted 4n - 1 with n >= 2 nodes");
  const size_t n = static_cast<size_t>((q.size() + 1) / 4);
  check_frames(f, n);
  for (size_t j = 0; j + 1 < n; ++j) check_edge(q.segment<3>(4 * j + 4) - q.segment<3>(4 * j), f.tangent[j], j);
  update_frames_unchecked([&](size_t j) { return Vector3d(q.segment<3>(4 * j)); }, n, f);
}

RodRest rod_rest_from_state(const std::vector<Vector3d>& x, const std::vector<double>& th, const RodFrames& f,
                            double ei, double gj, double ea) {
  if (th.size() + 1 != x.size())
    throw InputError("rod", num(x.size()) + " nodes and " + num(th.size()) + " angles: accepted n and n - 1");
  const Eigen::VectorXd q = rod_pack(x, th);
  const size_t n = x.size();
  RodRest r;
  for (size_t j = 0; j + 1 < n; ++j) r.edge_length_mm.push_back((x[j + 1] - x[j]).norm());
  r.ea_N.assign(n - 1, ea);
  r.ei_Nmm2.assign(n - 2, ei);
  r.gj_Nmm2.assign(n - 2, gj);
  r.kappa_bar.assign(n - 2, Eigen::Vector2d::Zero());
  r.twist_bar.assign(n - 2, 0.0);
  check_all(r, q, f);
  for (size_t i = 1; i + 1 < n; ++i) {
    const Stencil c = make_stencil(r, f, static_cast<int>(i));
    double k1, k2, m;
    const Local v = local_values(q.data() + 4 * (i - 1));
    stencil_terms(v.data(), c, k1, k2, m);
    r.kappa_bar[i - 1] = Eigen::Vector2d(k1, k2);
    r.twist_bar[i - 1] = th[i] - th[i - 1] + m;
  }
  return r;
}

double rod_energy(const RodRest& rest, const ConstQ& q, const RodFrames& frames) {
  const int n = check_all(rest, q, frames);
  // the hand-written pass (rod_hessian.cpp), equal to rod_energy_gradient's energy; the templated
  // stencil_energy above stays the automatic differentiation's reference
  return rod_detail::energy_by_hand(rest, q, frames, n);
}

double rod_energy_gradient(const RodRest& rest, const ConstQ& q, const RodFrames& frames,
                           Eigen::VectorXd& grad) {
  grad.resize(q.size());
  return rod_energy_gradient_into(rest, q, frames, grad);
}

double rod_energy_gradient_into(const RodRest& rest, const ConstQ& q, const RodFrames& frames, MutQ grad) {
  const int n = check_all(rest, q, frames);
  if (grad.size() != q.size())
    throw InputError("rod", "gradient of " + std::to_string(grad.size()) + " values: accepted " + std::to_string(q.size()));
  grad.setZero();
  return rod_detail::energy_gradient_by_hand(rest, q, frames, n, grad);
}

double rod_detail::energy_gradient_autodiff(const RodRest& rest, const ConstQ& q, const RodFrames& frames, int n,
                                            MutQ grad) {
  double e = 0.0;
  for (int j = 0; j + 1 < n; ++j) {
    Vector3d g;
    e += stretch(rest, q, j, &g, nullptr);
    grad.segment<3>(4 * j) -= g;
    grad.segment<3>(4 * j + 4) += g;
  }
  const Eigen::Matrix<double, kLocal, kStencil> a = local_map();
  Ad1 s[kLocal];
  for (int i = 1; i + 1 < n; ++i) {
    const int base = 4 * (i - 1);
    const Local lv = local_values(q.data() + base);
    for (int k = 0; k < kLocal; ++k) s[k] = Ad1(lv[k], kLocal, k);
    const Ad1 v = stencil_energy(s, make_stencil(rest, frames, i), rest.kappa_bar[i - 1], rest.twist_bar[i - 1], rest.ei_Nmm2[i - 1],
                                 rest.gj_Nmm2[i - 1]);
    e += v.value();
    grad.segment<kStencil>(base) += a.transpose() * v.derivatives();
  }
  return e;
}

void rod_add_hessian(const RodRest& rest, const ConstQ& q, const RodFrames& frames, BandedLdlt& h) {
  const int n = check_all(rest, q, frames);
  rod_detail::check_hessian(h, n);
  for (int j = 0; j + 1 < n; ++j) {
    Eigen::Matrix3d k;
    stretch(rest, q, j, nullptr, &k);
    const int a = 4 * j, b = 4 * j + 4;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        if (c <= r) {
          h.add(a + r, a + c, k(r, c));
          h.add(b + r, b + c, k(r, c));
        }
        h.add(b + r, a + c, -k(r, c));
      }
  }
  const Eigen::Matrix<double, kLocal, kStencil> a = local_map();
  Ad2 s[kLocal];
  for (int i = 1; i + 1 < n; ++i) {
    const int base = 4 * (i - 1);
    const Local lv = local_values(q.data() + base);
    for (int k = 0; k < kLocal; ++k) {
      s[k] = cst<Ad2>(lv[k]);
      s[k].constant = false;
      s[k].g[k] = 1.0;
    }
    const Ad2 v = stencil_energy(s, make_stencil(rest, frames, i), rest.kappa_bar[i - 1], rest.twist_bar[i - 1], rest.ei_Nmm2[i - 1],
                                 rest.gj_Nmm2[i - 1]);
    const Eigen::Matrix<double, kStencil, kStencil> hs = a.transpose() * v.h * a;
    for (int r = 0; r < kStencil; ++r)
      for (int c = 0; c <= r; ++c) h.add(base + r, base + c, hs(r, c));
  }
}

Eigen::VectorXd rod_pack(const std::vector<Vector3d>& x, const std::vector<double>& th) {
  if (x.size() < 2 || th.size() + 1 != x.size())
    throw InputError("rod", num(x.size()) + " nodes and " + num(th.size()) + " angles: accepted n >= 2 and n - 1");
  Eigen::VectorXd q(4 * x.size() - 1);
  for (size_t i = 0; i < x.size(); ++i) {
    q.segment<3>(4 * i) = x[i];
    if (i < th.size()) q[4 * i + 3] = th[i];
  }
  return q;
}

void rod_unpack(const Eigen::VectorXd& q, std::vector<Vector3d>& x, std::vector<double>& th) {
  if (q.size() < 7 || (q.size() + 1) % 4 != 0)
    throw InputError("rod", "state of " + std::to_string(q.size()) + " values: accepted 4n - 1 with n >= 2 nodes");
  const size_t n = static_cast<size_t>((q.size() + 1) / 4);
  x.resize(n);
  th.resize(n - 1);
  for (size_t i = 0; i < n; ++i) {
    x[i] = q.segment<3>(4 * i);
    if (i + 1 < n) th[i] = q[4 * i + 3];
  }
}

}  // namespace vasculab
