// The wall's verification cases against their analytic answers.
#include "vasculab/simulator/verify_wall.h"

#include <gtest/gtest.h>

#include <cmath>

#include "vasculab/common/error.h"

namespace vasculab {
namespace {

TEST(VerifyWall, PatchTestReproducesAUniformDeformationExactly) {
  const VerifyResult r = verify_patch_test();
  EXPECT_TRUE(r.settled);
  EXPECT_LT(r.value("max_error_mm"), 1e-8);
  EXPECT_GT(r.value("max_displacement_mm"), 1e-3);
}

// Euler-Bernoulli: F L^3 / (3 E I), I = W^4 / 12 (E in N/mm^2 = kPa * 1e-3)
double euler_bernoulli_mm(const FemCantileverCase& c) {
  return c.tip_force_N * std::pow(c.length_mm, 3) / (3.0 * c.youngs_kPa * 1e-3 * std::pow(c.width_mm, 4) / 12.0);
}

TEST(VerifyWall, FemCantileverMatchesEulerBernoulliAndConverges) {
  FemCantileverCase c;
  c.length_mm = 25.0;  // L / W = 5 keeps the finest run small
  c.width_mm = 5.0;
  double previous = 1e9;
  for (int n : {4, 8, 16}) {
    c.resolution = n;
    const VerifyResult r = verify_fem_cantilever(c);
    EXPECT_TRUE(r.settled) << n;
    const double exact = euler_bernoulli_mm(c), error = std::abs(r.value("tip_deflection_mm") / exact - 1.0);
    std::printf("resolution %d: tip %.6g mm, Euler-Bernoulli %.6g mm, error %.2f%%\n", n, r.value("tip_deflection_mm"), exact, 100 * error);
    if (n == 8) {
      EXPECT_LT(error, 0.10);
    }
    EXPECT_LT(error, previous) << n;
    previous = error;
  }
}

TEST(VerifyWall, FemCantileverOfTheDefaultSlenderBeamIsWithinTenPercent) {
  FemCantileverCase c;  // L / W = 10, resolution 8
  const VerifyResult r = verify_fem_cantilever(c);
  EXPECT_TRUE(r.settled);
  EXPECT_NEAR(r.value("tip_deflection_mm") / euler_bernoulli_mm(c), 1.0, 0.10);
}

TEST(VerifyWall, LameCylinderMatchesThePlaneStrainSolution) {
  for (double nu : {0.3, 0.45}) {
    LameCase c;
    c.poisson = nu;
    const VerifyResult r = verify_lame_cylinder(c);
    EXPECT_TRUE(r.settled);
    const double E = c.youngs_kPa * 1e-3, p = c.pressure_kPa * 1e-3, a = c.inner_radius_mm, b = c.outer_radius_mm;
    const double lame = (1.0 + nu) * a * p * ((1.0 - 2.0 * nu) * a * a + b * b) / (E * (b * b - a * a));
    std::printf("nu %.2f: inner displacement %.6g mm, Lame %.6g mm\n", nu, r.value("inner_displacement_mm"), lame);
    EXPECT_NEAR(r.value("inner_displacement_mm") / lame, 1.0, 0.05) << nu;
  }
}

TEST(VerifyWall, RigidRotationMakesNoElasticForce) {
  const VerifyResult r = verify_rigid_rotation();
  EXPECT_LT(r.value("relative_force"), 1e-9);
  EXPECT_LT(r.value("drift_mm"), 1e-9);
  RigidRotationCase c;
  c.angle_deg = 180.0;
  c.axis = Vec3(0.0, 0.0, 1.0);
  EXPECT_LT(verify_rigid_rotation(c).value("relative_force"), 1e-9);
}

template <class F>
void expect_option_error(F&& f, const std::string& option) {
  try {
    f();
    ADD_FAILURE() << "no InputError for " << option;
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), option) << e.what();
    EXPECT_NE(std::string(e.what()).find("accepted"), std::string::npos) << e.what();
  }
}

TEST(VerifyWall, BadParametersNameTheirOption) {
  FemCantileverCase c;
  c.width_mm = -1.0;
  expect_option_error([&] { verify_fem_cantilever(c); }, "--width-mm");
  c = FemCantileverCase{};
  c.resolution = 0;
  expect_option_error([&] { verify_fem_cantilever(c); }, "--resolution");
  c = FemCantileverCase{};
  c.youngs_kPa = 0.0;
  expect_option_error([&] { verify_fem_cantilever(c); }, "--youngs-kPa");
  LameCase l;
  l.outer_radius_mm = l.inner_radius_mm;
  expect_option_error([&] { verify_lame_cylinder(l); }, "--outer-radius-mm");
  l = LameCase{};
  l.poisson = 0.5;
  expect_option_error([&] { verify_lame_cylinder(l); }, "--poisson");
  RigidRotationCase rr;
  rr.axis = Vec3::Zero();
  expect_option_error([&] { verify_rigid_rotation(rr); }, "--axis");
}

}  // namespace
}  // namespace vasculab
