// The rod energy's gradient and Hessian by hand (rod_hessian.h). One pass over the edges keeps the
// previous edge's frame; each interior vertex forms its 8 x 8 Hessian in its local values
// [e_a, theta_a, e_b, theta_b] from the gradients of (kappa_1, kappa_2, m) and, in the exact mode,
// their second derivatives; it is mapped to the 11 stencil unknowns in an 11 x 11 window that
// moves along the rod, so each band entry is added into the matrix once. The same pass without
// the Hessian is rod_energy_gradient's, and without the gradient too rod_energy's (the line
// search's): one transport and one sincos per edge, the reference twist's angle by small_atan2.
//
// Notation per vertex: A1 = kb . m1, A2 = kb . m2 per edge, so kappa_1 = (A2a + A2b) / 2 and
// kappa_2 = -(A1a + A1b) / 2. With Psi the 1-form psi + dtheta of an edge's material frame and
// kb perpendicular to both edges, dA2 = m2 . dkb - A1 Psi and dA1 = m1 . dkb + A2 Psi.
#include "vasculab/simulator/rod_hessian.h"

#include <cmath>
#include <string>

#include "rod_detail.h"
#include "vasculab/common/error.h"

namespace vasculab {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;
using Vec8 = Eigen::Matrix<double, 8, 1>;
using Mat8 = Eigen::Matrix<double, 8, 8>;
using Mat11 = Eigen::Matrix<double, 11, 11>;

// what one pass computes: the energy alone (the line search), with its gradient, with a Hessian
enum Pass { kEnergyOnly, kGradientOnly, kGaussNewtonPass, kExactPass };
constexpr bool with_gradient(int pass) { return pass != kEnergyOnly; }
constexpr bool with_hessian(int pass) { return pass == kGaussNewtonPass || pass == kExactPass; }

Matrix3d skew(const Vector3d& w) {
  Matrix3d m;
  m << 0.0, -w.z(), w.y(), w.z(), 0.0, -w.x(), -w.y(), w.x(), 0.0;
  return m;
}

// a . (b x c) in scalars: an Eigen cross product's result read back as a vector right away
// waits for its scalar stores (no store forwarding across them)
inline double triple(const Vector3d& a, const Vector3d& b, const Vector3d& c) {
  return a.x() * (b.y() * c.z() - b.z() * c.y()) + a.y() * (b.z() * c.x() - b.x() * c.z()) +
         a.z() * (b.x() * c.y() - b.y() * c.x());
}

// an 8-vector with v at the edge slots of edge `side` (0: e_a at 0..2, 1: e_b at 4..6)
template <class V>
void put(V&& g, int side, const Vector3d& v) {
  g.template segment<3>(4 * side) = v;
}

// one edge at the current state: its tangent, its reference frame carried there from the frame
// tangent t0, its material frame, and kb(t0, t) / (2 l) (psi = -that . de) with its derivative in e
struct Edge {
  Vector3d e, t, d1, m1, m2;
  double l = 1.0, il = 1.0;  // length and its inverse
  Vector3d kh;   // kb(t0, t) / (2 l)
  Matrix3d dkh;  // d kh / d e (exact pass only)
};

template <int kPass>
Edge edge_at(const ConstQ& q, const RodFrames& f, int j) {
  Edge r;
  r.e = q.segment<3>(4 * j + 4) - q.segment<3>(4 * j);
  r.l = r.e.norm();
  r.il = 1.0 / r.l;
  r.t = r.il * r.e;
  const Vector3d& t0 = f.tangent[j];
  r.d1 = rod_detail::transport_d(f.d1[j], t0, r.t);
  const Vector3d d2 = r.t.cross(r.d1);
  const double th = q[4 * j + 3], ct = std::cos(th), st = std::sin(th);
  r.m1 = ct * r.d1 + st * d2;
  r.m2 = ct * d2 - st * r.d1;
  if (!with_gradient(kPass)) return r;
  const double c = 1.0 + t0.dot(r.t);
  const Vector3d kb = (2.0 / c) * t0.cross(r.t);
  r.kh = (0.5 * r.il) * kb;
  if (kPass == kExactPass) {
    // d kb / d t = (2 [t0]x - kb t0^T) / c, d t / d e = (I - t t^T) / l, d l / d e = t^T; with
    // 2 t0 x t = c kb the first two give (2 [t0]x - kb (t0 + t)^T) / (c l)
    const double s = 0.5 * r.il * r.il;
    r.dkh = (s / c) * (2.0 * skew(t0) - kb * (t0 + r.t).transpose()) - s * kb * r.t.transpose();
  }
  return r;
}

// stretching of one edge: energy, gradient in e into g, Hessian in e added into h; the
// Gauss-Newton pass keeps the transverse term only in tension
template <int kPass>
double stretch_term(const Edge& ed, double rest_mm, double ea, Vector3d& g, Matrix3d* h) {
  const double strain = ed.l / rest_mm - 1.0;
  if (with_gradient(kPass)) g = ea * strain * ed.t;
  if (with_hessian(kPass)) {
    const Matrix3d tt = ed.t * ed.t.transpose();
    *h += (ea / rest_mm) * tt;
    if (kPass == kExactPass || strain > 0.0) *h += (ea * strain * ed.il) * (Matrix3d::Identity() - tt);
  }
  return 0.5 * ea * strain * strain * rest_mm;
}

// the 11 x 11 stencil Hessian A^T h8 A of the local one (e_a = x1 - x0, e_b = x2 - x1), added to
// the window
void add_stencil(const Mat8& h8, Mat11& win) {
  Eigen::Matrix<double, 8, 11> b;  // h8 A
  b.middleCols<3>(0) = -h8.middleCols<3>(0);
  b.col(3) = h8.col(3);
  b.middleCols<3>(4) = h8.middleCols<3>(0) - h8.middleCols<3>(4);
  b.col(7) = h8.col(7);
  b.middleCols<3>(8) = h8.middleCols<3>(4);
  win.middleRows<3>(0) -= b.middleRows<3>(0);
  win.row(3) += b.row(3);
  win.middleRows<3>(4) += b.middleRows<3>(0) - b.middleRows<3>(4);
  win.row(7) += b.row(7);
  win.middleRows<3>(8) += b.middleRows<3>(4);
}

// adds the window's lower triangle, columns c0..c1-1, into h at unknown `base`
void flush(const Mat11& win, int base, int c0, int c1, BandedLdlt& h) {
  h.add_lower_block(base, 11, c0, c1, win.data(), 11);
}

void add_gradient(const Vec8& g8, int base, MutQ& grad) {
  grad.segment<3>(base) -= g8.segment<3>(0);
  grad[base + 3] += g8[3];
  grad.segment<3>(base + 4) += g8.segment<3>(0) - g8.segment<3>(4);
  grad[base + 7] += g8[7];
  grad.segment<3>(base + 8) += g8.segment<3>(4);
}

// the bend/twist term of interior vertex i between edges a = i - 1 and b = i: energy, gradient
// g8 and (with a Hessian pass) Hessian assigned to h8, in the local values
template <int kPass>
double vertex_term(const RodRest& rest, const RodFrames& f, const ConstQ& q, int i, const Edge& a, const Edge& b,
                   Vec8& g8, Mat8& h8) {
  const double eba = rest.edge_length_mm[i - 1], ebb = rest.edge_length_mm[i];
  const double lbar = 0.5 * (eba + ebb);
  const double ilbar = 1.0 / lbar, ei = rest.ei_Nmm2[i - 1] * ilbar, gj = rest.gj_Nmm2[i - 1] * ilbar;
  const double tha = q[4 * i - 1], thb = q[4 * i + 3];
  const Vector3d &m1a = a.m1, &m2a = a.m2, &m1b = b.m1, &m2b = b.m2;

  // curvature binormal kb = 2 e_a x e_b / den and its material components
  const double den = eba * ebb + a.e.dot(b.e);
  const double iden = 1.0 / den;
  const Vector3d kb = (2.0 * iden) * a.e.cross(b.e);
  // kb . m = 2 m . (e_a x e_b) / den
  const double a1a = (2.0 * iden) * triple(m1a, a.e, b.e), a2a = (2.0 * iden) * triple(m2a, a.e, b.e);
  const double a1b = (2.0 * iden) * triple(m1b, a.e, b.e), a2b = (2.0 * iden) * triple(m2b, a.e, b.e);
  const double k1 = 0.5 * (a2a + a2b), k2 = -0.5 * (a1a + a1b);
  // reference twist: angle about t_b from d1_a transported to edge b to d1_b, continued from
  // the frames' twist
  // (c0, s0): the frames' own angle at their tangents, up to a positive factor; (cs, sn) the
  // current one. Both from transported directors scaled by 1 + t . t' > 0 (no division).
  const Vector3d& tb0 = f.tangent[i];
  const Vector3d u0 = rod_detail::transport_d_scaled(f.d1[i - 1], f.tangent[i - 1], tb0);
  double c0 = u0.dot(f.d1[i]), s0 = triple(tb0, u0, f.d1[i]);
  if (!(c0 * c0 + s0 * s0 > 0.0))  // throws
    rod_detail::unit_angle(rod_detail::transport_d(f.d1[i - 1], f.tangent[i - 1], tb0), f.d1[i], tb0, c0, s0);
  const Vector3d u = rod_detail::transport_d_scaled(a.d1, a.t, b.t);
  const double cs = u.dot(b.d1), sn = triple(b.t, u, b.d1);
  const double m = f.twist[i - 1] + rod_detail::small_atan2(sn * c0 - cs * s0, cs * c0 + sn * s0);
  const double r1 = k1 - rest.kappa_bar[i - 1].x(), r2 = k2 - rest.kappa_bar[i - 1].y();
  const double rt = thb - tha + m - rest.twist_bar[i - 1];
  if (!with_gradient(kPass)) return 0.5 * ei * (r1 * r1 + r2 * r2) + 0.5 * gj * rt * rt;
  // the reference twist's gradient; nu = kb(t_a, t_b)
  const double cab = 1.0 + a.t.dot(b.t);
  const double icab = 1.0 / cab;
  const Vector3d nu = (2.0 * icab) * a.t.cross(b.t);
  if (kPass == kGradientOnly) {
    // the gradient alone: ei r1 grad(k1) + ei r2 grad(k2) + gj rt grad(m) gathered, kb's part
    // linear in its weight (one grad_kb for both curvatures), Psi's parts on their 4 slots
    const Vector3d wg = (0.5 * ei) * (r1 * (m2a + m2b) - r2 * (m1a + m1b));
    const double kw = kb.dot(wg), gt = gj * rt;
    const double ca = -0.5 * ei * (r1 * a1a + r2 * a2a), cb = -0.5 * ei * (r1 * a1b + r2 * a2b);
    put(g8, 0, iden * (2.0 * b.e.cross(wg) - kw * b.e) - ca * a.kh + gt * (a.kh + (0.5 * a.il) * nu));
    g8[3] = ca - gt;
    put(g8, 1, iden * (2.0 * wg.cross(a.e) - kw * a.e) - cb * b.kh + gt * ((0.5 * b.il) * nu - b.kh));
    g8[7] = cb + gt;
    return 0.5 * ei * (r1 * r1 + r2 * r2) + 0.5 * gj * rt * rt;
  }
  // gradient of kb . w for a constant w: (2 e_b x w - e_b (kb . w), 2 w x e_a - e_a (kb . w)) / den
  const auto grad_kb = [&](const Vector3d& w) {
    const double kw = kb.dot(w);
    Vec8 g;
    put(g, 0, iden * (2.0 * b.e.cross(w) - kw * b.e));
    g[3] = 0.0;
    put(g, 1, iden * (2.0 * w.cross(a.e) - kw * a.e));
    g[7] = 0.0;
    return g;
  };
  Vec8 psia = Vec8::Zero(), psib = Vec8::Zero();
  put(psia, 0, -a.kh);
  psia[3] = 1.0;
  put(psib, 1, -b.kh);
  psib[7] = 1.0;
  const Vec8 gk1 = 0.5 * (grad_kb(m2a + m2b) - a1a * psia - a1b * psib);
  const Vec8 gk2 = -0.5 * (grad_kb(m1a + m1b) + a2a * psia + a2b * psib);

  Vec8 gtw;
  put(gtw, 0, a.kh + (0.5 * a.il) * nu);
  gtw[3] = -1.0;
  put(gtw, 1, (0.5 * b.il) * nu - b.kh);
  gtw[7] = 1.0;

  g8 = (ei * r1) * gk1 + (ei * r2) * gk2 + (gj * rt) * gtw;
  if (!with_hessian(kPass)) return 0.5 * ei * (r1 * r1 + r2 * r2) + 0.5 * gj * rt * rt;
  // the Hessian as sum_k U_k V_k^T plus 3 x 3 blocks, symmetrised (its exact value is
  // symmetric, so a term may stand for half of itself plus half of its transpose)
  constexpr int kRank = kPass == kExactPass ? 8 : 3;
  Eigen::Matrix<double, 8, kRank> uu, vv;
  uu.col(0) = ei * gk1;
  vv.col(0) = gk1;
  uu.col(1) = ei * gk2;
  vv.col(1) = gk2;
  uu.col(2) = gj * gtw;
  vv.col(2) = gtw;
  if (kPass != kExactPass) {
    h8.noalias() = uu.lazyProduct(vv.transpose());
    return 0.5 * ei * (r1 * r1 + r2 * r2) + 0.5 * gj * rt * rt;
  }
  // second derivatives, weighted by the residuals: al H[A2] + be H[A1] per edge, wt H[m]
  const double al = 0.5 * ei * r1, be = -0.5 * ei * r2, wt = gj * rt;
  const auto edge_part = [&](int side, const Edge& ed, const Vector3d& m1, const Vector3d& m2, double a1, double a2,
                             const Vec8& psi, int k) {
    // d m2 = -t (m2 . dt) - Psi m1, d m1 = -t (m1 . dt) + Psi m2 (kb . t = 0), dt = P de / l
    uu.col(k) = -grad_kb(ed.t);
    vv.col(k).setZero();
    vv.col(k).template segment<3>(4 * side) = ed.il * (al * m2 + be * m1);
    // -(gm Psi^T + Psi gm^T) - (al A2 + be A1) Psi Psi^T
    uu.col(k + 1) = -2.0 * grad_kb(al * m1 - be * m2) - (al * a2 + be * a1) * psi;
    vv.col(k + 1) = psi;
  };
  edge_part(0, a, m1a, m2a, a1a, a2a, psia, 3);
  edge_part(1, b, m1b, m2b, a1b, a2b, psib, 5);
  // w . d2 kb for w = al (m2a + m2b) + be (m1a + m1b), from kb den = 2 e_a x e_b
  const Vector3d w = al * (m2a + m2b) + be * (m1a + m1b);
  uu.col(7) = (-2.0 * iden) * grad_kb(w);
  put(vv.col(7), 0, b.e);
  vv(3, 7) = 0.0;
  put(vv.col(7), 1, a.e);
  vv(7, 7) = 0.0;
  const Matrix3d cross_ab = (-2.0 * iden) * skew(w) - (kb.dot(w) * iden) * Matrix3d::Identity();
  // the reference twist: d nu / d t_a (I - t_a t_a^T) = (-2 [t_b]x - nu (t_a + t_b)^T) / cab and
  // d nu / d t_b (I - t_b t_b^T) = (2 [t_a]x - nu (t_a + t_b)^T) / cab (2 t_a x t_b = cab nu)
  const Vector3d tab = a.t + b.t;
  const Matrix3d na = icab * (-2.0 * skew(b.t) - nu * tab.transpose());
  const Matrix3d nb = icab * (2.0 * skew(a.t) - nu * tab.transpose());
  // the rank-one terms first (x assigned whole, no zeroing), then the 3 x 3 blocks; Psi's own
  // derivative d(-kh . de) = -de^T dkh de' in each edge's block
  Mat8 x;
  x.noalias() = uu.lazyProduct(vv.transpose());  // coefficient-wise: small, fixed sizes
  x.block<3, 3>(0, 0) += (al * a1a - be * a2a) * a.dkh + wt * (a.dkh + (0.5 * a.il * a.il) * (na - nu * a.t.transpose()));
  const double sab = 0.5 * wt * a.il * b.il;
  x.block<3, 3>(0, 4) += cross_ab + sab * nb;
  x.block<3, 3>(4, 0) += cross_ab.transpose() + sab * na;
  x.block<3, 3>(4, 4) += (al * a1b - be * a2b) * b.dkh + wt * ((0.5 * b.il * b.il) * (nb - nu * b.t.transpose()) - b.dkh);
  h8 = 0.5 * (x + x.transpose());
  return 0.5 * ei * (r1 * r1 + r2 * r2) + 0.5 * gj * rt * rt;
}

template <int kPass>
double rod_pass(const RodRest& rest, const ConstQ& q, const RodFrames& f, int n, MutQ& grad, BandedLdlt* h) {
  double e = 0.0;
  Edge prev = edge_at<kPass>(q, f, 0);
  Vector3d gs;
  Matrix3d hs;
  if (n == 2) {
    hs.setZero();
    e += stretch_term<kPass>(prev, rest.edge_length_mm[0], rest.ea_N[0], gs, &hs);
    if (!with_gradient(kPass)) return e;
    grad.segment<3>(0) -= gs;
    grad.segment<3>(4) += gs;
    if (with_hessian(kPass))
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) {
          if (c <= r) {
            h->add(r, c, hs(r, c));
            h->add(4 + r, 4 + c, hs(r, c));
          }
          h->add(4 + r, c, -hs(r, c));
        }
    return e;
  }
  // the stencil of vertex i covers unknowns 4 (i - 1) .. 4 (i - 1) + 10; its first 4 columns are
  // complete once it is added, so each entry of the band is added to h once
  Mat11 win = Mat11::Zero();
  for (int i = 1; i + 1 < n; ++i) {
    const Edge cur = edge_at<kPass>(q, f, i);
    Vec8 g8;
    Mat8 h8;  // assigned by vertex_term
    e += vertex_term<kPass>(rest, f, q, i, prev, cur, g8, h8);
    // each edge's stretching joins the first vertex it belongs to, the last edge the last vertex
    if (with_hessian(kPass)) hs.setZero();
    e += stretch_term<kPass>(prev, rest.edge_length_mm[i - 1], rest.ea_N[i - 1], gs, &hs);
    if (with_gradient(kPass)) g8.segment<3>(0) += gs;
    if (with_hessian(kPass)) h8.block<3, 3>(0, 0) += hs;
    if (i + 2 == n) {
      if (with_hessian(kPass)) hs.setZero();
      e += stretch_term<kPass>(cur, rest.edge_length_mm[i], rest.ea_N[i], gs, &hs);
      if (with_gradient(kPass)) g8.segment<3>(4) += gs;
      if (with_hessian(kPass)) h8.block<3, 3>(4, 4) += hs;
    }
    if (with_gradient(kPass)) add_gradient(g8, 4 * (i - 1), grad);
    if (with_hessian(kPass)) {
      add_stencil(h8, win);
      if (i + 2 < n) {
        flush(win, 4 * (i - 1), 0, 4, *h);
        // the window moves by one node: its last 7 x 7 to the front (in place, each entry read
        // before it is written), the rest zero (small stores, not a memset)
        for (int c = 0; c < 7; ++c)
          for (int r = 0; r < 7; ++r) win(r, c) = win(r + 4, c + 4);
        win.bottomLeftCorner<4, 7>().setZero();
        win.rightCols<4>().setZero();
      } else {
        flush(win, 4 * (i - 1), 0, 11, *h);
      }
    }
    prev = cur;
  }
  return e;
}

// the pass in AVX2's three-operand encoding where the CPU has it, everything it calls inlined
// (flatten); no fused multiply-add, so equal bit for bit to the baseline build's pass
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
template <int kPass>
__attribute__((target("avx2"), flatten)) double rod_pass_avx2(const RodRest& rest, const ConstQ& q, const RodFrames& f,
                                                              int n, MutQ& grad, BandedLdlt* h) {
  return rod_pass<kPass>(rest, q, f, n, grad, h);
}
bool cpu_has_avx2() {
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
}
template <int kPass>
double run_pass(const RodRest& rest, const ConstQ& q, const RodFrames& f, int n, MutQ& grad, BandedLdlt* h) {
  if (cpu_has_avx2()) return rod_pass_avx2<kPass>(rest, q, f, n, grad, h);
  return rod_pass<kPass>(rest, q, f, n, grad, h);
}
#else
template <int kPass>
double run_pass(const RodRest& rest, const ConstQ& q, const RodFrames& f, int n, MutQ& grad, BandedLdlt* h) {
  return rod_pass<kPass>(rest, q, f, n, grad, h);
}
#endif

}  // namespace

double rod_detail::energy_by_hand(const RodRest& rest, const ConstQ& q, const RodFrames& frames, int n) {
  Eigen::VectorXd none;  // not written: the energy pass has no gradient
  MutQ no_grad(none);
  return run_pass<kEnergyOnly>(rest, q, frames, n, no_grad, nullptr);
}

double rod_detail::energy_gradient_by_hand(const RodRest& rest, const ConstQ& q, const RodFrames& frames, int n,
                                           MutQ grad) {
  return run_pass<kGradientOnly>(rest, q, frames, n, grad, nullptr);
}

double rod_energy_gradient_hessian(const RodRest& rest, const ConstQ& q, const RodFrames& frames, MutQ grad,
                                   BandedLdlt& hessian, RodHessianMode mode) {
  const int n = rod_detail::check_all(rest, q, frames);
  if (grad.size() != q.size())
    throw InputError("rod", "gradient of " + std::to_string(grad.size()) + " values: accepted " +
                                std::to_string(q.size()));
  rod_detail::check_hessian(hessian, n);
  grad.setZero();
  if (mode == RodHessianMode::kGaussNewton) return run_pass<kGaussNewtonPass>(rest, q, frames, n, grad, &hessian);
  return run_pass<kExactPass>(rest, q, frames, n, grad, &hessian);
}

}  // namespace vasculab
