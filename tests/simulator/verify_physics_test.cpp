// verify_physics.cpp: every case against its analytic answer (the elastica by an independent
// shooting integration here, not by the rod code).
#include "vasculab/simulator/verify_physics.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <cmath>
#include <cstdio>
#include <functional>

#include "vasculab/common/error.h"

namespace vasculab {
namespace {

constexpr double kPi = 3.14159265358979323846;

// the elastica of a cantilever with a dead tip load F perpendicular to its clamped direction:
// theta'' = -(F/EI) cos(theta), theta(0) = 0, theta'(L) = 0, integrated by RK4 from the clamp
// and shot on theta'(0); returns the tip (x, y)
Eigen::Vector2d elastica_tip(double L, double ei, double F) {
  const int steps = 20000;
  auto shoot = [&](double k0, Eigen::Vector2d* tip) {
    double th = 0.0, k = k0, x = 0.0, y = 0.0;
    const double h = L / steps;
    auto f = [&](double t, double kk) { return Eigen::Vector4d(kk, -(F / ei) * std::cos(t), std::cos(t), std::sin(t)); };
    for (int s = 0; s < steps; ++s) {
      const Eigen::Vector4d a = f(th, k);
      const Eigen::Vector4d b = f(th + 0.5 * h * a[0], k + 0.5 * h * a[1]);
      const Eigen::Vector4d c = f(th + 0.5 * h * b[0], k + 0.5 * h * b[1]);
      const Eigen::Vector4d d = f(th + h * c[0], k + h * c[1]);
      const Eigen::Vector4d inc = (a + 2 * b + 2 * c + d) * (h / 6.0);
      th += inc[0];
      k += inc[1];
      x += inc[2];
      y += inc[3];
    }
    if (tip) *tip = Eigen::Vector2d(x, y);
    return k;  // theta'(L), to be zero
  };
  double lo = 0.0, hi = F * L / ei;  // the linear answer is an upper bound on theta'(0)
  for (int it = 0; it < 200; ++it) {
    const double mid = 0.5 * (lo + hi);
    (shoot(mid, nullptr) > 0.0 ? hi : lo) = mid;
  }
  Eigen::Vector2d tip;
  shoot(0.5 * (lo + hi), &tip);
  return tip;
}

TEST(VerifyPhysics, CantileverSmallLoadMatchesBeamTheory) {
  CantileverCase c;
  c.length_mm = 100.0;
  c.ei_Nmm2 = 10.0;
  c.tip_force_N = 1e-5;
  const VerifyResult r = verify_cantilever(c);
  EXPECT_TRUE(r.settled);
  const double expected = c.tip_force_N * std::pow(c.length_mm, 3) / (3.0 * c.ei_Nmm2);
  EXPECT_NEAR(r.value("tip_y_mm"), expected, 0.02 * expected);
  EXPECT_NEAR(r.value("tip_deflection_mm"), expected, 0.02 * expected);
}

TEST(VerifyPhysics, CantileverLargeLoadsMatchTheElastica) {
  for (double load : {2.0, 10.0}) {  // F L^2 / EI
    CantileverCase c;
    c.length_mm = 80.0;
    c.ei_Nmm2 = 20.0;
    c.tip_force_N = load * c.ei_Nmm2 / (c.length_mm * c.length_mm);
    c.elements = 80;
    const VerifyResult r = verify_cantilever(c);
    EXPECT_TRUE(r.settled) << load;
    const Eigen::Vector2d tip = elastica_tip(c.length_mm, c.ei_Nmm2, c.tip_force_N);
    // 3% of the deflection the elastica gives
    const double scale = std::hypot(c.length_mm - tip.x(), tip.y());
    EXPECT_NEAR(r.value("tip_x_mm"), tip.x(), 0.03 * scale) << "F L^2/EI = " << load;
    EXPECT_NEAR(r.value("tip_y_mm"), tip.y(), 0.03 * scale) << "F L^2/EI = " << load;
  }
}

TEST(VerifyPhysics, TorsionMatchesTLOverGJ) {
  TorsionCase c;
  c.length_mm = 100.0;
  c.gj_Nmm2 = 10.0;
  c.torque_Nmm = 0.1;
  const VerifyResult r = verify_torsion(c);
  EXPECT_TRUE(r.settled);
  const double expected = c.torque_Nmm * c.length_mm / c.gj_Nmm2;
  EXPECT_NEAR(r.value("twist_rad"), expected, 0.01 * expected);
  // the clamp holds the torque the tip is given: the rod drives the clamp forwards, so the torque
  // it reports (positive when resisting positive roll) is -T
  EXPECT_NEAR(r.value("proximal_torque_Nmm"), -c.torque_Nmm, 1e-3 * c.torque_Nmm);
}

TEST(VerifyPhysics, AngledTipRestsAtItsAngle) {
  for (double angle : {30.0, 45.0, 90.0}) {
    TipRestCase c;
    c.angle_deg = angle;
    c.length_mm = 8.0;
    const VerifyResult r = verify_tip_rest(c);
    EXPECT_TRUE(r.settled);
    EXPECT_NEAR(r.value("tip_angle_deg"), angle, 0.5);
  }
}

TEST(VerifyPhysics, CapstanPullFollowsTheExponentialLaw) {
  CapstanCase c;
  c.bend_deg = 90.0;
  c.bend_radius_mm = 20.0;
  c.mu = 0.2;
  c.back_tension_N = 0.5;
  const VerifyResult r = verify_capstan(c);
  EXPECT_TRUE(r.settled);
  const double expected = c.back_tension_N * std::exp(c.mu * c.bend_deg * kPi / 180.0);
  EXPECT_NEAR(r.value("pull_force_N"), expected, 0.05 * expected);
  std::printf("capstan pull %.4f N, T e^(mu theta) %.4f N\n", r.value("pull_force_N"), expected);
}

TEST(VerifyPhysics, BadParametersNameTheOption) {
  CantileverCase c;
  c.ei_Nmm2 = -1.0;
  try {
    verify_cantilever(c);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("--ei"), std::string::npos) << e.what();
  }
  TipRestCase t;
  t.shape = "spiral";
  EXPECT_THROW(verify_tip_rest(t), InputError);
  TorsionCase tc;
  tc.elements = 1;  // the same element rule as the cantilever
  try {
    verify_torsion(tc);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("--elements"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace vasculab
