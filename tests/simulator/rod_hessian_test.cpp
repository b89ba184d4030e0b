// The hand-written rod Hessian (rod_hessian.cpp): the exact mode against the automatic
// differentiation of rod_add_hessian and the gradient against rod_energy_gradient on random bent,
// twisted rods with rest curvature and lagging frames; the Gauss-Newton mode positive
// semi-definite, equal to J^T W J from finite-difference Jacobians of (kappa_1, kappa_2, twist)
// and to the exact mode at rest; no allocation; the fast atan2 of the reference twist; refusals.
#include "vasculab/simulator/rod_hessian.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdlib>
#include <random>

#include "../../simulator/src/rod_detail.h"  // the automatic-differentiation gradient
#include "malloc_count.h"
#include "vasculab/common/error.h"
#include "vasculab/simulator/rod_energy.h"

namespace vasculab {
namespace {

using Eigen::Vector3d;

// a random walk of n nodes: edges 1..2 mm, each turning by up to ~`turn`
std::vector<Vector3d> random_polyline(std::mt19937& rng, int n, double turn = 0.5) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), len(1.0, 2.0);
  std::vector<Vector3d> x{Vector3d(u(rng), u(rng), u(rng))};
  Vector3d d = Vector3d(u(rng), u(rng), u(rng)).normalized();
  for (int i = 1; i < n; ++i) {
    x.push_back(x.back() + len(rng) * d);
    d = (d + turn * Vector3d(u(rng), u(rng), u(rng))).normalized();
  }
  return x;
}

std::vector<double> random_angles(std::mt19937& rng, int n, double scale) {
  std::uniform_real_distribution<double> u(-scale, scale);
  std::vector<double> th;
  for (int i = 0; i + 1 < n; ++i) th.push_back(u(rng));
  return th;
}

// rest shape one random curve (rest curvature and twist, varied stiffnesses), state another,
// frames those of the rest curve carried to a third curve `lag` away from the state
struct Scene {
  RodRest rest;
  RodFrames frames;
  Eigen::VectorXd q;
};

Scene random_scene(unsigned seed, int n = 9, double lag = 0.05) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0), stiff(0.5, 2.0);
  const std::vector<Vector3d> xr = random_polyline(rng, n);
  RodFrames fr = rod_space_parallel_frames(xr, Vector3d(u(rng), u(rng), u(rng)));
  Scene s;
  s.rest = rod_rest_from_state(xr, random_angles(rng, n, 1.0), fr, 1.0, 1.0, 1.0);
  for (auto& v : s.rest.ei_Nmm2) v = 3.0 * stiff(rng);
  for (auto& v : s.rest.gj_Nmm2) v = 2.0 * stiff(rng);
  for (auto& v : s.rest.ea_N) v = 20.0 * stiff(rng);
  std::vector<Vector3d> x = random_polyline(rng, n, 0.8), xf = x;
  for (auto& p : xf) p += lag * Vector3d(u(rng), u(rng), u(rng));
  s.frames = fr;
  rod_update_frames(xf, s.frames);
  s.q = rod_pack(x, random_angles(rng, n, 1.5));
  return s;
}

Eigen::MatrixXd dense(const BandedLdlt& a) {
  Eigen::MatrixXd m(a.size(), a.size());
  for (int i = 0; i < a.size(); ++i)
    for (int j = 0; j < a.size(); ++j) m(i, j) = a.get(i, j);
  return m;
}

// the largest entry difference over the largest entry
double entry_error(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return (a - b).cwiseAbs().maxCoeff() / b.cwiseAbs().maxCoeff();
}

struct Result {
  double energy;
  Eigen::VectorXd grad;
  Eigen::MatrixXd hessian;
};

Result hand(const Scene& s, RodHessianMode mode) {
  const int m = static_cast<int>(s.q.size());
  BandedLdlt h(m, kRodHessianBandwidth);
  Result r;
  r.grad = Eigen::VectorXd::Constant(m, 7.0);  // overwritten, not added to
  r.energy = rod_energy_gradient_hessian(s.rest, s.q, s.frames, r.grad, h, mode);
  r.hessian = dense(h);
  return r;
}

TEST(RodHessian, ExactEqualsAutomaticDifferentiation) {
  for (unsigned seed = 1; seed <= 12; ++seed) {
    // short and long rods, frames on the state (lag 0) and lagging
    const int n = seed == 1 ? 3 : seed == 2 ? 4 : 9 + static_cast<int>(seed % 3) * 5;
    Scene s = random_scene(seed, n, seed % 4 == 0 ? 0.0 : 0.08);
    if (seed % 2 == 0)
      for (auto& v : s.rest.ea_N) v = 0.01;  // bending and twist alone dominate the entries
    const Result r = hand(s, RodHessianMode::kExact);
    BandedLdlt ad(static_cast<int>(s.q.size()), kRodHessianBandwidth);
    rod_add_hessian(s.rest, s.q, s.frames, ad);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(s.q.size()), g_public;
    const double e = rod_detail::energy_gradient_autodiff(s.rest, s.q, s.frames, n, g);
    EXPECT_NEAR(r.energy, rod_energy(s.rest, s.q, s.frames), 1e-12 * e) << "seed " << seed;
    EXPECT_NEAR(e, rod_energy(s.rest, s.q, s.frames), 1e-12 * e) << "seed " << seed;
    EXPECT_GT(g.norm(), 1.0);
    EXPECT_LT((r.grad - g).cwiseAbs().maxCoeff(), 1e-11 * g.cwiseAbs().maxCoeff()) << "seed " << seed;
    // rod_energy_gradient is the hand-written gradient too
    EXPECT_NEAR(rod_energy_gradient(s.rest, s.q, s.frames, g_public), r.energy, 1e-14 * e);
    EXPECT_LT((g_public - g).cwiseAbs().maxCoeff(), 1e-11 * g.cwiseAbs().maxCoeff()) << "seed " << seed;
    EXPECT_LT(entry_error(r.hessian, dense(ad)), 1e-11) << "seed " << seed;
  }
}

TEST(RodHessian, ExactOnTwoNodesAndWithTheMaterialAnglesWoundUp) {
  // one edge: stretching only, in tension and compression
  for (double len : {0.7, 1.6}) {
    Scene s;
    const std::vector<Vector3d> x{Vector3d(0.1, 0.2, 0.3), Vector3d(0.1, 0.2, 0.3) + len * Vector3d(1, 2, 2) / 3.0};
    s.frames = rod_space_parallel_frames(x);
    s.rest = rod_rest_from_state(x, {0.4}, s.frames, 1.0, 1.0, 30.0);
    s.rest.edge_length_mm[0] = 1.0;
    s.q = rod_pack(x, {0.4});
    BandedLdlt ad(7, kRodHessianBandwidth);
    rod_add_hessian(s.rest, s.q, s.frames, ad);
    const Result r = hand(s, RodHessianMode::kExact);
    EXPECT_LT(entry_error(r.hessian, dense(ad)), 1e-12) << len;
    EXPECT_NEAR(r.energy, rod_energy(s.rest, s.q, s.frames), 1e-14);
    // Gauss-Newton: the same in tension; in compression only the axial stiffness is left (one
    // non-zero eigenvalue, 2 EA / rest length, where the exact Hessian has two negative ones)
    const Eigen::MatrixXd gn = hand(s, RodHessianMode::kGaussNewton).hessian;
    if (len > 1.0) {
      EXPECT_LT(entry_error(gn, r.hessian), 1e-15);
    } else {
      const Eigen::VectorXd ev = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(gn).eigenvalues();
      EXPECT_NEAR(ev[6], 2.0 * 30.0, 1e-12);
      EXPECT_LT(ev.head(6).cwiseAbs().maxCoeff(), 1e-12);
      EXPECT_LT(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(r.hessian).eigenvalues()[1], -1.0);
    }
  }
  // material angles several turns away from the reference frames
  Scene s = random_scene(40);
  for (int k = 3; k < s.q.size(); k += 4) s.q[k] += 9.0 * (k % 8 == 3 ? 1 : -1);
  BandedLdlt ad(static_cast<int>(s.q.size()), kRodHessianBandwidth);
  rod_add_hessian(s.rest, s.q, s.frames, ad);
  const Result r = hand(s, RodHessianMode::kExact);
  EXPECT_LT(entry_error(r.hessian, dense(ad)), 1e-11);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(s.q.size());
  rod_detail::energy_gradient_autodiff(s.rest, s.q, s.frames, static_cast<int>(s.q.size() + 1) / 4, g);
  EXPECT_LT((r.grad - g).cwiseAbs().maxCoeff(), 1e-11 * g.cwiseAbs().maxCoeff());
}

TEST(RodHessian, AddsIntoTheMatrix) {
  const Scene s = random_scene(50);
  const int m = static_cast<int>(s.q.size());
  BandedLdlt h(m, kRodHessianBandwidth + 2);  // a wider band is accepted
  Eigen::VectorXd g(m);
  for (int i = 0; i < m; ++i) h.add(i, i, 1.0);
  rod_energy_gradient_hessian(s.rest, s.q, s.frames, g, h);
  rod_energy_gradient_hessian(s.rest, s.q, s.frames, g, h);
  const Result r = hand(s, RodHessianMode::kExact);
  EXPECT_LT(entry_error(dense(h), 2.0 * r.hessian + Eigen::MatrixXd::Identity(m, m)), 1e-14);
}

TEST(RodHessian, WorksOnTheHeadOfLargerBuffers) {
  // a rod being inserted: state, gradient and matrix preallocated for more nodes than it has now
  const Scene s = random_scene(55, 10);
  const int m = static_cast<int>(s.q.size());
  Eigen::VectorXd q = Eigen::VectorXd::Constant(m + 40, 3.0), g = Eigen::VectorXd::Constant(m + 40, 5.0);
  q.head(m) = s.q;
  BandedLdlt h(m + 40, kRodHessianBandwidth);
  h.resize(m);
  const double e = rod_energy_gradient_hessian(s.rest, q.head(m), s.frames, g.head(m), h, RodHessianMode::kExact);
  const Result r = hand(s, RodHessianMode::kExact);
  EXPECT_EQ(e, r.energy);
  EXPECT_EQ((g.head(m) - r.grad).norm(), 0.0);
  EXPECT_EQ(g.tail(40), Eigen::VectorXd::Constant(40, 5.0));
  EXPECT_EQ((dense(h) - r.hessian).norm(), 0.0);
}

// (kappa_1, kappa_2, twist) of vertex i, each as an independent function of q: the energy's change
// when that vertex's rest value moves by 1 with unit stiffness is (1 - 2 value) / (2 l_bar)
Eigen::Vector3d strains(const Scene& s, const Eigen::VectorXd& q, int i) {
  RodRest r = s.rest;
  for (auto& v : r.ei_Nmm2) v = 0.0;
  for (auto& v : r.gj_Nmm2) v = 0.0;
  for (auto& v : r.ea_N) v = 0.0;
  const double lbar = 0.5 * (r.edge_length_mm[i - 1] + r.edge_length_mm[i]);
  Eigen::Vector3d out;
  for (int c = 0; c < 3; ++c) {
    RodRest a = r;
    (c < 2 ? a.ei_Nmm2 : a.gj_Nmm2)[i - 1] = 1.0;
    const double e0 = rod_energy(a, q, s.frames);
    if (c < 2) {
      a.kappa_bar[i - 1][c] += 1.0;
    } else {
      a.twist_bar[i - 1] += 1.0;
    }
    const double e1 = rod_energy(a, q, s.frames);
    out[c] = (1.0 - 2.0 * lbar * (e1 - e0)) / 2.0 + (c < 2 ? s.rest.kappa_bar[i - 1][c] : s.rest.twist_bar[i - 1]);
  }
  return out;
}

TEST(RodHessian, GaussNewtonIsJtWJFromFiniteDifferences) {
  for (unsigned seed : {60u, 61u}) {
    Scene s = random_scene(seed, 8);
    // compress some edges, stretch others: the transverse stretching term only in tension
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> f(0.8, 1.25);
    for (auto& l : s.rest.edge_length_mm) l *= f(rng);
    const int m = static_cast<int>(s.q.size()), n = (m + 1) / 4;
    Eigen::MatrixXd expected = Eigen::MatrixXd::Zero(m, m);
    const double step = 1e-5;
    for (int i = 1; i + 1 < n; ++i) {
      Eigen::MatrixXd jac(3, m);
      for (int k = 0; k < m; ++k) {
        Eigen::VectorXd qp = s.q, qm = s.q;
        qp[k] += step;
        qm[k] -= step;
        jac.col(k) = (strains(s, qp, i) - strains(s, qm, i)) / (2 * step);
      }
      const double lbar = 0.5 * (s.rest.edge_length_mm[i - 1] + s.rest.edge_length_mm[i]);
      const Eigen::Vector3d w(s.rest.ei_Nmm2[i - 1], s.rest.ei_Nmm2[i - 1], s.rest.gj_Nmm2[i - 1]);
      expected += jac.transpose() * (w / lbar).asDiagonal() * jac;
    }
    int tension = 0, compression = 0;
    for (int j = 0; j + 1 < n; ++j) {
      const Vector3d e = s.q.segment<3>(4 * j + 4) - s.q.segment<3>(4 * j);
      const double l = e.norm(), lb = s.rest.edge_length_mm[j], ea = s.rest.ea_N[j], strain = l / lb - 1.0;
      const Vector3d t = e / l;
      Eigen::Matrix3d k = (ea / lb) * t * t.transpose();
      if (strain > 0.0) {
        k += (ea * strain / l) * (Eigen::Matrix3d::Identity() - t * t.transpose());
        ++tension;
      } else {
        ++compression;
      }
      expected.block<3, 3>(4 * j, 4 * j) += k;
      expected.block<3, 3>(4 * j + 4, 4 * j + 4) += k;
      expected.block<3, 3>(4 * j, 4 * j + 4) -= k;
      expected.block<3, 3>(4 * j + 4, 4 * j) -= k;
    }
    EXPECT_GT(tension, 0);
    EXPECT_GT(compression, 0);
    const Result r = hand(s, RodHessianMode::kGaussNewton);
    EXPECT_LT(entry_error(r.hessian, expected), 1e-7) << "seed " << seed;
    // its energy and gradient are the exact ones
    Eigen::VectorXd g;
    EXPECT_NEAR(r.energy, rod_energy_gradient(s.rest, s.q, s.frames, g), 1e-12 * r.energy);
    EXPECT_LT((r.grad - g).cwiseAbs().maxCoeff(), 1e-11 * g.cwiseAbs().maxCoeff());
  }
}

TEST(RodHessian, GaussNewtonIsPositiveSemiDefinite) {
  for (unsigned seed = 70; seed < 76; ++seed) {
    Scene s = random_scene(seed, 12);
    for (size_t j = 0; j < s.rest.edge_length_mm.size(); ++j) s.rest.edge_length_mm[j] *= j % 2 ? 1.3 : 0.8;
    const Eigen::VectorXd ev = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(hand(s, RodHessianMode::kGaussNewton).hessian).eigenvalues();
    EXPECT_GE(ev.minCoeff(), -1e-9 * ev.maxCoeff()) << "seed " << seed;
    // while the exact Hessian of the same state is indefinite
    const Eigen::VectorXd ex = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(hand(s, RodHessianMode::kExact).hessian).eigenvalues();
    EXPECT_LT(ex.minCoeff(), -1e-6 * ex.maxCoeff()) << "seed " << seed;
  }
}

TEST(RodHessian, GaussNewtonEqualsExactAtRest) {
  std::mt19937 rng(80);
  const int n = 11;
  const std::vector<Vector3d> x = random_polyline(rng, n, 0.8);
  const std::vector<double> th = random_angles(rng, n, 2.0);
  Scene s;
  s.frames = rod_space_parallel_frames(x, Vector3d(0, 1, 0));
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  std::vector<Vector3d> xo = x;
  for (auto& p : xo) p += Vector3d(u(rng), u(rng), u(rng));
  rod_update_frames(xo, s.frames);  // frames moved elsewhere and back: reference twists non-zero
  rod_update_frames(x, s.frames);
  s.rest = rod_rest_from_state(x, th, s.frames, 3.0, 2.0, 40.0);
  s.q = rod_pack(x, th);
  const Result gn = hand(s, RodHessianMode::kGaussNewton), ex = hand(s, RodHessianMode::kExact);
  EXPECT_LT(gn.grad.norm(), 1e-12);
  EXPECT_LT(entry_error(gn.hessian, ex.hessian), 1e-12);
  BandedLdlt ad(4 * n - 1, kRodHessianBandwidth);
  rod_add_hessian(s.rest, s.q, s.frames, ad);
  EXPECT_LT(entry_error(gn.hessian, dense(ad)), 1e-9);
}

TEST(RodHessian, AllocatesNothing) {
  if (!test::malloc_counting_available()) GTEST_SKIP() << "allocations are not counted under a sanitizer";
  const Scene s = random_scene(90, 40);
  BandedLdlt h(static_cast<int>(s.q.size()), kRodHessianBandwidth);
  Eigen::VectorXd g(s.q.size());
  test::start_counting_mallocs();
  rod_energy_gradient_hessian(s.rest, s.q, s.frames, g, h, RodHessianMode::kExact);
  rod_energy_gradient_hessian(s.rest, s.q, s.frames, g, h, RodHessianMode::kGaussNewton);
  rod_energy_gradient(s.rest, s.q, s.frames, g);
  const long used = test::stop_counting_mallocs();
  // the count sees Eigen's allocations and operator new's
  test::start_counting_mallocs();
  Eigen::VectorXd probe = Eigen::VectorXd::Zero(100);
  std::vector<double> probe_std(100, 1.0);
  const long probed = test::stop_counting_mallocs();
  EXPECT_EQ(probe[7] + probe_std[7], 1.0);  // used after the count, so neither is optimised away
  EXPECT_EQ(probed, 2);
  EXPECT_EQ(used, 0);
}

template <class F>
void expect_refusal(F f, const std::string& part) {
  try {
    f();
    FAIL() << "no throw";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
  }
}

TEST(RodHessian, SmallAtan2IsAtan2ToRounding) {
  // the reference twist's increment: the polynomial below 0.245 rad, std::atan2 beyond (large
  // angles, turned frames, x <= 0), both ways and at every scale of (x, y)
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> angle(-3.14159, 3.14159), small(-0.3, 0.3), scale(-30.0, 30.0);
  for (int k = 0; k < 200000; ++k) {
    const double a = k % 2 ? small(rng) * std::pow(10.0, -std::abs(scale(rng)) / 3.0) : angle(rng);
    const double r = std::pow(2.0, scale(rng)), x = r * std::cos(a), y = r * std::sin(a);
    const double ref = std::atan2(y, x), got = rod_detail::small_atan2(y, x);
    ASSERT_LE(std::abs(got - ref), 3e-16 * std::abs(ref)) << "y " << y << " x " << x;
  }
  EXPECT_EQ(rod_detail::small_atan2(0.0, 1.0), 0.0);
  EXPECT_EQ(rod_detail::small_atan2(1.0, 0.0), std::atan2(1.0, 0.0));
  EXPECT_EQ(rod_detail::small_atan2(0.0, -1.0), std::atan2(0.0, -1.0));
  EXPECT_TRUE(std::isnan(rod_detail::small_atan2(std::nan(""), 1.0)));
}

TEST(RodHessian, RefusesMismatchedInput) {
  const Scene s = random_scene(100);
  const int m = static_cast<int>(s.q.size());
  BandedLdlt h(m, kRodHessianBandwidth), narrow(m, 6), small(m - 4, kRodHessianBandwidth);
  Eigen::VectorXd g(m), g_short(m - 1);
  expect_refusal([&] { rod_energy_gradient_hessian(s.rest, s.q, s.frames, g_short, h); },
                 "gradient of 34 values: accepted 35");
  expect_refusal([&] { rod_energy_gradient_hessian(s.rest, s.q, s.frames, g, narrow); }, "bandwidth >= 10");
  expect_refusal([&] { rod_energy_gradient_hessian(s.rest, s.q, s.frames, g, small); }, "accepted size 35");
  expect_refusal([&] { rod_energy_gradient_hessian(s.rest, s.q.head(m - 4), s.frames, g, h); },
                 "rest state sizes do not match 8 nodes");
  Eigen::VectorXd q = s.q;
  q.segment<3>(8) = q.segment<3>(4);
  expect_refusal([&] { rod_energy_gradient_hessian(s.rest, q, s.frames, g, h); }, "edge 1 has zero length");
  // nothing was added on refusal
  EXPECT_EQ(dense(h).norm(), 0.0);
}

}  // namespace
}  // namespace vasculab
