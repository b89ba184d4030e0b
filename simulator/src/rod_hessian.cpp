// The rod energy's gradient and Hessian by hand (rod_hessian.h). One pass over the edges keeps the
// previous edge's frame; each interior vertex forms its 8 x 8 Hessian in its local values
// [e_a, theta_a, e_b, theta_b] from the gradients of (kappa_1, kappa_2, m) and, in the exact mode,
// their second derivatives; it is mapped to the 11 stencil unknowns and added into the band.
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
using Vec11 = Eigen::Matrix<double, 11, 1>;
using Mat11 = Eigen::Matrix<double, 11, 11>;

enum Pass { kGradientOnly, kGaussNewtonPass, kExactPass };

Matrix3d skew(const Vector3d& w) {
  Matrix3d m;
  m << 0.0, -w.z(), w.y(), w.z(), 0.0, -w.x(), -w.y(), w.x(), 0.0;
  return m;
}

// an 8-vector with v at the edge slots of edge `side` (0: e_a at 0..2, 1: e_b at 4..6)
void put(Vec8& g, int side, const Vector3d& v) { g.segment<3>(4 * side) = v; }

// one edge at the current state: its tangent, its reference frame carried there from the frame
// tangent t0, and kb(t0, t) / (2 l) (psi = -that . de), with its derivative in e
struct Edge {
  Vector3d e, t, d1, d2;
  double l = 1.0;
  Vector3d kh;   // kb(t0, t) / (2 l)
  Matrix3d dkh;  // d kh / d e (exact pass only)
};

template <int kPass>
Edge edge_at(const ConstQ& q, const RodFrames& f, int j) {
  Edge r;
  r.e = q.segment<3>(4 * j + 4) - q.segment<3>(4 * j);
  r.l = r.e.norm();
  r.t = r.e / r.l;
  const Vector3d& t0 = f.tangent[j];
  r.d1 = rod_detail::transport_d(f.d1[j], t0, r.t);
  r.d2 = r.t.cross(r.d1);
  const double c = 1.0 + t0.dot(r.t);
  const Vector3d kb = (2.0 / c) * t0.cross(r.t);
  r.kh = kb / (2.0 * r.l);
  if (kPass == kExactPass) {
    // d kb / d t = (2 [t0]x - kb t0^T) / c, d t / d e = (I - t t^T) / l, d l / d e = t^T
    Matrix3d a = (2.0 * skew(t0) - kb * t0.transpose()) / c;
    a -= (a * r.t) * r.t.transpose();
    r.dkh = (a - kb * r.t.transpose()) / (2.0 * r.l * r.l);
  }
  return r;
}

// stretching of one edge: energy, gradient in e into g, Hessian in e added into h; the
// Gauss-Newton pass keeps the transverse term only in tension
template <int kPass>
double stretch_term(const Edge& ed, double lbar, double ea, Vector3d& g, Matrix3d* h) {
  const double strain = ed.l / lbar - 1.0;
  g = ea * strain * ed.t;
  if (kPass != kGradientOnly) {
    const Matrix3d tt = ed.t * ed.t.transpose();
    *h += (ea / lbar) * tt;
    if (kPass == kExactPass || strain > 0.0) *h += (ea * strain / ed.l) * (Matrix3d::Identity() - tt);
  }
  return 0.5 * ea * strain * strain * lbar;
}

// adds the 8 x 8 local Hessian, as 11 x 11 stencil Hessian (e_a = x1 - x0, e_b = x2 - x1), into h
void add_stencil(const Mat8& h8, int base, BandedLdlt& h) {
  // local index of each stencil unknown's +1 and -1 coefficient (-1: none)
  static constexpr int kPlus[11] = {-1, -1, -1, 3, 0, 1, 2, 7, 4, 5, 6};
  static constexpr int kMinus[11] = {0, 1, 2, -1, 4, 5, 6, -1, -1, -1, -1};
  Eigen::Matrix<double, 8, 11> b;  // h8 A
  for (int c = 0; c < 11; ++c) {
    b.col(c).setZero();
    if (kPlus[c] >= 0) b.col(c) += h8.col(kPlus[c]);
    if (kMinus[c] >= 0) b.col(c) -= h8.col(kMinus[c]);
  }
  for (int r = 0; r < 11; ++r)
    for (int c = 0; c <= r; ++c) {
      double v = 0.0;
      if (kPlus[r] >= 0) v += b(kPlus[r], c);
      if (kMinus[r] >= 0) v -= b(kMinus[r], c);
      h.add(base + r, base + c, v);
    }
}

void add_gradient(const Vec8& g8, int base, MutQ& grad) {
  grad.segment<3>(base) -= g8.segment<3>(0);
  grad[base + 3] += g8[3];
  grad.segment<3>(base + 4) += g8.segment<3>(0) - g8.segment<3>(4);
  grad[base + 7] += g8[7];
  grad.segment<3>(base + 8) += g8.segment<3>(4);
}

// the bend/twist term of interior vertex i between edges a = i - 1 and b = i: energy, gradient
// g8 and (except kGradientOnly) Hessian added into h8, in the local values
template <int kPass>
double vertex_term(const RodRest& rest, const RodFrames& f, const ConstQ& q, int i, const Edge& a, const Edge& b,
                   Vec8& g8, Mat8& h8) {
  const double eba = rest.edge_length_mm[i - 1], ebb = rest.edge_length_mm[i];
  const double lbar = 0.5 * (eba + ebb);
  const double ei = rest.ei_Nmm2[i - 1] / lbar, gj = rest.gj_Nmm2[i - 1] / lbar;
  const double tha = q[4 * i - 1], thb = q[4 * i + 3];

  // curvature binormal kb = 2 e_a x e_b / den and its material components
  const double den = eba * ebb + a.e.dot(b.e);
  const Vector3d kb = (2.0 / den) * a.e.cross(b.e);
  const double ca = std::cos(tha), sa = std::sin(tha), cb = std::cos(thb), sb = std::sin(thb);
  const Vector3d m1a = ca * a.d1 + sa * a.d2, m2a = ca * a.d2 - sa * a.d1;
  const Vector3d m1b = cb * b.d1 + sb * b.d2, m2b = cb * b.d2 - sb * b.d1;
  const double a1a = kb.dot(m1a), a2a = kb.dot(m2a), a1b = kb.dot(m1b), a2b = kb.dot(m2b);
  const double k1 = 0.5 * (a2a + a2b), k2 = -0.5 * (a1a + a1b);
  // gradient of kb . w for a constant w: (2 e_b x w - e_b (kb . w), 2 w x e_a - e_a (kb . w)) / den
  const auto grad_kb = [&](const Vector3d& w) {
    const double kw = kb.dot(w);
    Vec8 g;
    put(g, 0, (2.0 * b.e.cross(w) - kw * b.e) / den);
    g[3] = 0.0;
    put(g, 1, (2.0 * w.cross(a.e) - kw * a.e) / den);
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

  // reference twist: angle about t_b from d1_a transported to edge b to d1_b, continued from
  // the frames' twist; nu = kb(t_a, t_b)
  double c0, s0;
  const Vector3d& ta0 = f.tangent[i - 1];
  const Vector3d& tb0 = f.tangent[i];
  rod_detail::unit_angle(rod_detail::transport_d(f.d1[i - 1], ta0, tb0), f.d1[i], tb0, c0, s0);
  const Vector3d u = rod_detail::transport_d(a.d1, a.t, b.t);
  const double cs = u.dot(b.d1), sn = u.cross(b.d1).dot(b.t);
  const double m = f.twist[i - 1] + std::atan2(sn * c0 - cs * s0, cs * c0 + sn * s0);
  const double cab = 1.0 + a.t.dot(b.t);
  const Vector3d nu = (2.0 / cab) * a.t.cross(b.t);
  Vec8 gtw;
  put(gtw, 0, a.kh + nu / (2.0 * a.l));
  gtw[3] = -1.0;
  put(gtw, 1, nu / (2.0 * b.l) - b.kh);
  gtw[7] = 1.0;

  const double r1 = k1 - rest.kappa_bar[i - 1].x(), r2 = k2 - rest.kappa_bar[i - 1].y();
  const double rt = thb - tha + m - rest.twist_bar[i - 1];
  g8 = (ei * r1) * gk1 + (ei * r2) * gk2 + (gj * rt) * gtw;
  if (kPass != kGradientOnly) {
    h8.noalias() += ei * gk1 * gk1.transpose();
    h8.noalias() += ei * gk2 * gk2.transpose();
    h8.noalias() += gj * gtw * gtw.transpose();
  }
  if (kPass == kExactPass) {
    // second derivatives, weighted by the residuals: al H[A2] + be H[A1] per edge, wt H[m]
    const double al = 0.5 * ei * r1, be = -0.5 * ei * r2, wt = gj * rt;
    Mat8 x = Mat8::Zero();  // not yet symmetric
    const auto edge_part = [&](int side, const Edge& ed, const Vector3d& m1, const Vector3d& m2, double a1,
                               double a2, const Vec8& psi) {
      // d m2 = -t (m2 . dt) - Psi m1, d m1 = -t (m1 . dt) + Psi m2 (kb . t = 0), dt = P de / l
      Vec8 ew = Vec8::Zero();
      put(ew, side, (al * m2 + be * m1) / ed.l);
      x.noalias() -= grad_kb(ed.t) * ew.transpose();
      const Vec8 gm = grad_kb(al * m1 - be * m2);
      x.noalias() -= gm * psi.transpose();
      x.noalias() -= psi * gm.transpose();
      x.noalias() -= (al * a2 + be * a1) * psi * psi.transpose();
      // Psi's own derivative: d(-kh . de) = -de^T dkh de'
      x.block<3, 3>(4 * side, 4 * side) += (al * a1 - be * a2) * ed.dkh;
    };
    edge_part(0, a, m1a, m2a, a1a, a2a, psia);
    edge_part(1, b, m1b, m2b, a1b, a2b, psib);
    // w . d2 kb for w = al (m2a + m2b) + be (m1a + m1b), from kb den = 2 e_a x e_b
    const Vector3d w = al * (m2a + m2b) + be * (m1a + m1b);
    const Vec8 gw = grad_kb(w);
    Vec8 gden;
    put(gden, 0, b.e);
    gden[3] = 0.0;
    put(gden, 1, a.e);
    gden[7] = 0.0;
    x.noalias() -= (gw / den) * gden.transpose();
    x.noalias() -= gden * (gw / den).transpose();
    const Matrix3d cross_ab = (-2.0 * skew(w) - kb.dot(w) * Matrix3d::Identity()) / den;
    x.block<3, 3>(0, 4) += cross_ab;
    x.block<3, 3>(4, 0) += cross_ab.transpose();
    // the reference twist: d nu / d t_a = (-2 [t_b]x - nu t_b^T) / cab, d nu / d t_b = (2 [t_a]x - nu t_a^T) / cab
    Matrix3d na = (-2.0 * skew(b.t) - nu * b.t.transpose()) / cab;
    Matrix3d nb = (2.0 * skew(a.t) - nu * a.t.transpose()) / cab;
    na -= (na * a.t) * a.t.transpose();  // times P_a
    nb -= (nb * b.t) * b.t.transpose();
    x.block<3, 3>(0, 0) += wt * (a.dkh + (na - nu * a.t.transpose()) / (2.0 * a.l * a.l));
    x.block<3, 3>(0, 4) += (wt / (2.0 * a.l * b.l)) * nb;
    x.block<3, 3>(4, 0) += (wt / (2.0 * a.l * b.l)) * na;
    x.block<3, 3>(4, 4) += wt * ((nb - nu * b.t.transpose()) / (2.0 * b.l * b.l) - b.dkh);
    h8 += 0.5 * (x + x.transpose());
  }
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
    grad.segment<3>(0) -= gs;
    grad.segment<3>(4) += gs;
    if (kPass != kGradientOnly)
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
  for (int i = 1; i + 1 < n; ++i) {
    const Edge cur = edge_at<kPass>(q, f, i);
    Vec8 g8;
    Mat8 h8;
    if (kPass != kGradientOnly) h8.setZero();
    e += vertex_term<kPass>(rest, f, q, i, prev, cur, g8, h8);
    // each edge's stretching joins the first vertex it belongs to, the last edge the last vertex
    hs.setZero();
    e += stretch_term<kPass>(prev, rest.edge_length_mm[i - 1], rest.ea_N[i - 1], gs, &hs);
    g8.segment<3>(0) += gs;
    if (kPass != kGradientOnly) h8.block<3, 3>(0, 0) += hs;
    if (i + 2 == n) {
      hs.setZero();
      e += stretch_term<kPass>(cur, rest.edge_length_mm[i], rest.ea_N[i], gs, &hs);
      g8.segment<3>(4) += gs;
      if (kPass != kGradientOnly) h8.block<3, 3>(4, 4) += hs;
    }
    add_gradient(g8, 4 * (i - 1), grad);
    if (kPass != kGradientOnly) add_stencil(h8, 4 * (i - 1), *h);
    prev = cur;
  }
  return e;
}

}  // namespace

double rod_energy_gradient_hessian(const RodRest& rest, const ConstQ& q, const RodFrames& frames, MutQ grad,
                                   BandedLdlt& hessian, RodHessianMode mode) {
  const int n = rod_detail::check_all(rest, q, frames);
  if (grad.size() != q.size())
    throw InputError("rod", "gradient of " + std::to_string(grad.size()) + " values: accepted " +
                                std::to_string(q.size()));
  rod_detail::check_hessian(hessian, n);
  grad.setZero();
  if (mode == RodHessianMode::kGaussNewton) return rod_pass<kGaussNewtonPass>(rest, q, frames, n, grad, &hessian);
  return rod_pass<kExactPass>(rest, q, frames, n, grad, &hessian);
}

}  // namespace vasculab
