// `vasculab verify physics` and `vasculab bench catheter` as a user runs them: JSON output checked
// against the analytic answers, refusals with exit 2 naming the option.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "test_support.h"

namespace vasculab {
namespace {

using vasculab::test::run_vasculab;

TEST(CliVerifyPhysics, TorsionJsonMatchesTLOverGJ) {
  const auto r = run_vasculab("verify physics --case torsion --length-mm 50 --gj 5 --torque-Nmm 0.2 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["case"], "torsion");
  EXPECT_TRUE(j["settled"].get<bool>());
  EXPECT_NEAR(j["values"]["twist_rad"].get<double>(), 0.2 * 50 / 5, 0.01 * 2.0);
}

TEST(CliVerifyPhysics, CantileverTextNamesItsQuantities) {
  const auto r = run_vasculab("verify physics --case cantilever --length-mm 60 --ei 20 --tip-force-N 1e-5");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("tip_deflection_mm"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("at rest"), std::string::npos) << r.out;
}

TEST(CliVerifyPhysics, UnknownCasesAndForeignParametersAreRefused) {
  auto r = run_vasculab("verify physics --case pendulum");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--case"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("cantilever"), std::string::npos) << r.err;
  r = run_vasculab("verify physics --case capstan --ei 3");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--ei: does not apply to --case capstan"), std::string::npos) << r.err;
  r = run_vasculab("verify physics --case cantilever --ei -1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--ei"), std::string::npos) << r.err;
}

TEST(CliBenchCatheter, ReportsItsFiguresForOneWireAndACoaxialPair) {
  auto r = run_vasculab("bench catheter --nodes 32 --steps 20 --triangles 5000 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  for (const char* k : {"step_ms_median", "step_ms_p99", "nodes", "contacts_per_step", "surface_triangles"})
    EXPECT_TRUE(j.contains(k)) << k;
  EXPECT_GE(j["surface_triangles"].get<double>(), 5000);
  EXPECT_GT(j["nodes"].get<double>(), 25);
  EXPECT_EQ(j["solver_failures"].get<int>(), 0);
  EXPECT_EQ(j["instruments"].get<int>(), 1);
  r = run_vasculab("bench catheter --coaxial --nodes 48 --steps 20 --triangles 5000 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["instruments"].get<int>(), 2);
  EXPECT_GT(j["nodes"].get<double>(), 2 * 48 - 30);  // the catheter is 20 mm shorter
  EXPECT_EQ(j["solver_failures"].get<int>(), 0);
  r = run_vasculab("bench catheter --nodes 3");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--nodes"), std::string::npos) << r.err;
}

TEST(CliVerifyPhysics, CoaxialStraightenReportsBothAngles) {
  const auto r = run_vasculab(
      "verify physics --case coaxial-straighten --catheter-ei 100 --wire-ei 900 --angle-deg 40 --curve-length-mm 20 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["case"], "coaxial-straighten");
  EXPECT_NEAR(j["values"]["tip_angle_before_deg"].get<double>(), 40.0, 1.0);
  // the composite beam: 40 * 100 / (100 + 900); the catheter's last edge tilts a little further
  // on the coupling's springs (its curve's moment over 1 mm against 400 N/mm per node: about half
  // a degree)
  EXPECT_NEAR(j["values"]["tip_angle_after_deg"].get<double>(), 4.0, 0.8);
  EXPECT_NEAR(j["values"]["wire_tip_angle_after_deg"].get<double>(), 4.0, 0.4);
  const auto bad = run_vasculab("verify physics --case coaxial-straighten --wire-beyond-mm 80");
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("--wire-beyond-mm"), std::string::npos) << bad.err;
}

TEST(CliVerifyPhysics, WallCasesReportTheirFiguresAndRefuseForeignOptions) {
  // a short beam at a low resolution keeps this quick; the analytic answers are checked in
  // verify_wall_test.cpp, here only that the command runs the case with the given parameters
  auto r = run_vasculab(
      "verify physics --case fem-cantilever --length-mm 20 --width-mm 5 --youngs-kPa 500 --tip-force-N 1e-4 --resolution 2 "
      "--json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["case"], "fem-cantilever");
  // F L^3 / (3 E W^4 / 12) with E = 0.5 N/mm^2
  EXPECT_NEAR(j["values"]["euler_bernoulli_mm"].get<double>(), 1e-4 * 8000.0 / (3.0 * 0.5 * 625.0 / 12.0), 1e-12);
  EXPECT_GT(j["values"]["tip_deflection_mm"].get<double>(), 0.0);
  r = run_vasculab("verify physics --case rigid-rotation --angle-deg 90 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_LT(nlohmann::json::parse(r.out)["values"]["relative_force"].get<double>(), 1e-9);
  r = run_vasculab("verify physics --case lame-cylinder --poisson 0.5");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--poisson"), std::string::npos) << r.err;
  r = run_vasculab("verify physics --case patch-test --ei 3");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--ei: does not apply to --case patch-test"), std::string::npos) << r.err;
}

TEST(CliBenchWall, ReportsItsRateAndRefusesBadSizes) {
  auto r = run_vasculab("bench wall --tets 768 --steps 10 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_GT(j["rate_hz"].get<double>(), 0.0);
  EXPECT_NEAR(j["tets"].get<double>(), 768.0, 384.0);
  EXPECT_EQ(j["inverted_element_steps"].get<int>(), 0);
  r = run_vasculab("bench wall --tets 10");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--tets"), std::string::npos) << r.err;
}

TEST(CliBenchCoupled, TimesTheCoupledAndTheRigidSceneAndRefusesBadOptions) {
  auto r = run_vasculab("bench coupled --nodes 64 --tets 1536 --length-mm 20 --steps 40 --wall-every 2 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_GT(j["steps_per_s"].get<double>(), 0.0);
  EXPECT_GT(j["rigid_steps_per_s"].get<double>(), 0.0);
  EXPECT_NEAR(j["ratio_to_sofa"].get<double>(), j["steps_per_s"].get<double>() / 113.7, 1e-9);
  EXPECT_EQ(j["wall_steps"].get<int>(), 20);  // one every 2 of the 40 steps
  EXPECT_NEAR(j["wall_tets"].get<double>(), 1536.0, 384.0);
  EXPECT_EQ(j["solver_failures"].get<int>(), 0);
  r = run_vasculab("bench coupled --wall-every 0");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--wall-every"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace vasculab
