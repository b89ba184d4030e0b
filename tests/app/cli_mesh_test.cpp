// `vasculab mesh contour` as a user runs it, and its refusals.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "test_support.h"

namespace fs = std::filesystem;
using vasculab::test::run_vasculab;
using vasculab::test::shell_quote;

namespace {

std::string q(const fs::path& p) { return shell_quote(p.string()); }

TEST(CliMesh, ContourOfAMaskAndOfALevelSet) {
  const fs::path dir = vasculab::test::scratch_dir();
  ASSERT_EQ(run_vasculab("phantom -q --out " + q(dir / "ph") + " --size 75,65,150 --spacing 2").exit_code, 0);
  const auto r = run_vasculab("mesh contour -i " + q(dir / "ph/lumen.mha") + " -o " + q(dir / "lumen.stl"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("closed, manifold"), std::string::npos) << r.err;
  const auto info = run_vasculab("info --json " + q(dir / "lumen.stl"));
  ASSERT_EQ(info.exit_code, 0) << info.err;
  const auto j = nlohmann::json::parse(info.out);
  EXPECT_TRUE(j["closed"].get<bool>());
  EXPECT_GT(j["volume_mm3"].get<double>(), 0.0);
  // the CT at a HU level, inside above
  const auto ct = run_vasculab("mesh contour -q -i " + q(dir / "ph/ct.mha") + " --iso 200 -o " + q(dir / "ct.vtp"));
  EXPECT_EQ(ct.exit_code, 0) << ct.err;
}

TEST(CliMesh, RefusalsNameTheOption) {
  const fs::path dir = vasculab::test::scratch_dir();
  ASSERT_EQ(run_vasculab("phantom -q --out " + q(dir / "ph") + " --size 20,20,20 --spacing 2").exit_code, 0);
  auto r = run_vasculab("mesh contour -i " + q(dir / "ph/lumen.mha") + " -o " + q(dir / "s.xyz"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("s.xyz"), std::string::npos) << r.err;
  r = run_vasculab("mesh contour -i " + q(dir / "ph/lumen.mha") + " -o " + q(dir / "s.stl") + " --inside sideways --iso 0");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--inside"), std::string::npos) << r.err;
  r = run_vasculab("mesh contour -i " + q(dir / "ph/lumen.mha") + " -o " + q(dir / "s.stl") + " --inside below");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--iso"), std::string::npos) << r.err;
  r = run_vasculab("mesh contour -i " + q(dir / "ph/lumen.mha") + " -o " + q(dir / "s.stl") + " --iso 5");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("iso-value"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "s.stl"));
}

}  // namespace
