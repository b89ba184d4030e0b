// `vasculab drr` and `vasculab bench drr` as a user runs them: a water box's line integrals
// against its analytic thickness, the geometry printed, refusals with exit 2 naming the option.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "test_support.h"
#include "vasculab/modeller/image_io.h"

namespace vasculab {
namespace {

using vasculab::test::run_vasculab;
using vasculab::test::shell_quote;
namespace fs = std::filesystem;

// a 40 mm water cube (HU 0) in air, 1 mm voxels, centred at (5, -3, 12)
fs::path water_cube(const fs::path& dir) {
  const fs::path p = dir / "cube.mha";
  ImageGeometry g;
  g.size = {{60, 60, 60}};
  g.origin_mm = Vec3(5.0 - 29.5, -3.0 - 29.5, 12.0 - 29.5);
  Image<int16_t> ct(g, -1000);
  for (int64_t k = 10; k < 50; ++k)
    for (int64_t j = 10; j < 50; ++j)
      for (int64_t i = 10; i < 50; ++i) ct.at(i, j, k) = 0;
  write_image(AnyImage(ct), p);
  return p;
}

std::vector<float> read_pfm_floats(const fs::path& p, int& w, int& h) {
  std::ifstream f(p, std::ios::binary);
  std::string magic;
  double scale;
  f >> magic >> w >> h >> scale;
  f.get();
  std::vector<float> v(static_cast<size_t>(w) * h);
  f.read(reinterpret_cast<char*>(v.data()), static_cast<std::streamsize>(v.size() * 4));
  return v;
}

TEST(CliDrr, PfmOfAWaterCubeHoldsMuTimesThickness) {
  const fs::path dir = test::scratch_dir(), cube = water_cube(dir), out = dir / "ap.pfm";
  const auto r = run_vasculab("drr " + shell_quote(cube.string()) + " -o " + shell_quote(out.string()) +
                              " --hu-mode plastimatch --sad 1000 --sid 1500 --detector-pixels 33,21 --detector-mm 66,42 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  // clinical AP: the source posterior of the cube's centre (the default isocentre)
  const auto src = j["geometry"]["source_mm"];
  EXPECT_NEAR(src[0].get<double>(), 5.0, 1e-9);
  EXPECT_NEAR(src[1].get<double>(), -3.0 + 1000.0, 1e-9);
  EXPECT_NEAR(src[2].get<double>(), 12.0, 1e-9);
  EXPECT_EQ(j["geometry"]["u_axis"][0].get<double>(), 1.0);
  int w = 0, h = 0;
  const auto px = read_pfm_floats(out, w, h);
  ASSERT_EQ(w, 33);
  ASSERT_EQ(h, 21);
  // the central ray runs along y through 40 mm of water: 0.022 / mm x 40 mm
  EXPECT_NEAR(px[10 * 33 + 16], 0.022 * 40.0, 1e-4);
  // a ray 2 mm from the centre on the detector meets the cube's faces 40 mm apart still (magnification 1.5)
  EXPECT_NEAR(px[10 * 33 + 17], 0.022 * 40.0 * std::sqrt(1.0 + std::pow(2.0 / 1500.0, 2)), 1e-4);
}

TEST(CliDrr, PngIsWrittenInEitherStyle) {
  const fs::path dir = test::scratch_dir(), cube = water_cube(dir), out = dir / "lao.png";
  auto r = run_vasculab("drr " + shell_quote(cube.string()) + " -o " + shell_quote(out.string()) +
                        " --lao 30 --cranial 10 --zoom 1.5 --collimation 10,10,100,90 --rotation 5 --table 1,2,3 "
                        "--detector-pixels 128,128 --algorithm trilinear --threads 3");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::ifstream f(out, std::ios::binary);
  char sig[8] = {};
  f.read(sig, 8);
  EXPECT_EQ(std::string(sig + 1, 3), "PNG");
  r = run_vasculab("drr " + shell_quote(cube.string()) + " -o " + shell_quote(out.string()) +
                   " --isocenter 5,-3,12 --normal 1,0,0 --vup 0,0,1 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["geometry"]["style"], "plastimatch");
  EXPECT_NEAR(j["geometry"]["source_mm"][0].get<double>(), 5.0 + 800.0, 1e-9);
}

TEST(CliDrr, BadInputIsRefusedNamingTheOption) {
  const fs::path dir = test::scratch_dir(), cube = water_cube(dir);
  const std::string base = "drr " + shell_quote(cube.string()) + " -o " + shell_quote((dir / "x.pfm").string());
  auto r = run_vasculab(base + " --lao 20 --normal 0,1,0");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--normal: is a plastimatch-style option and --lao a clinical one"), std::string::npos) << r.err;
  r = run_vasculab(base + " --zoom 5m");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--zoom: \"5m\" is not a zoom"), std::string::npos) << r.err;
  r = run_vasculab(base + " --detector-pixels 12");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--detector-pixels: \"12\" is not W,H"), std::string::npos) << r.err;
  r = run_vasculab(base + " --sid 500");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--sid: 500 mm"), std::string::npos) << r.err;
  r = run_vasculab(base + " --hu-mode hounsfield");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--hu-mode"), std::string::npos) << r.err;
  r = run_vasculab("drr " + shell_quote(cube.string()) + " -o out.jpg");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("accepted an output ending .png or .pfm"), std::string::npos) << r.err;
}

TEST(CliBenchDrr, SmallRunReportsEveryFigure) {
  const fs::path cube = water_cube(test::scratch_dir());
  const bool plastimatch = fs::exists("/usr/bin/plastimatch");
  const auto r = run_vasculab("bench drr --ct " + shell_quote(cube.string()) + " --pixels 32 --frames 3 --json" +
                              (plastimatch ? "" : " --no-plastimatch"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_GT(j["ours_exact_ms"].get<double>(), 0.0);
  EXPECT_GT(j["moving_exact_frame_ms_median"].get<double>(), 0.0);
  EXPECT_GT(j["moving_trilinear_frame_ms_median"].get<double>(), 0.0);
  if (plastimatch) {
    EXPECT_GT(j["speedup_vs_plastimatch_wall"].get<double>(), 0.0);
    EXPECT_GT(j["ncc_vs_plastimatch"].get<double>(), 0.999);
    EXPECT_NEAR(j["plastimatch_over_ours_scale"].get<double>(), 0.1, 0.002);
  }
}

}  // namespace
}  // namespace vasculab
