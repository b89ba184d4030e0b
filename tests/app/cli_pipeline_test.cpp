// The thesis's fast vessel path end to end through the program, on the phantom's ground truth:
// vesselness -> window -> fastmarch seeded inside the wanted vessels, and fastmarch alone.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "test_support.h"
#include "vasculab/modeller/image_io.h"

namespace fs = std::filesystem;
using vasculab::test::run_vasculab;
using vasculab::test::shell_quote;

namespace {

std::string q(const fs::path& p) { return shell_quote(p.string()); }

std::string landmark(const fs::path& dir, const std::string& name) {
  std::ifstream f(dir / "landmarks.json");
  const auto j = nlohmann::json::parse(f);
  const auto& p = j["landmarks"].at(name);
  return std::to_string(p[0].get<double>()) + "," + std::to_string(p[1].get<double>()) + "," +
         std::to_string(p[2].get<double>());
}

struct Overlap {
  double dice = 0.0;
  size_t bone_included = 0, bone = 0;  // voxels > 600 HU outside the true lumen
};

// dice against the ground truth and how much bright bone was taken, computed here
Overlap overlap(const fs::path& dir, const fs::path& mask_path) {
  using namespace vasculab;
  const auto truth = std::get<Image<uint8_t>>(read_image(dir / "lumen.mha"));
  const auto ct = std::get<Image<int16_t>>(read_image(dir / "ct.mha"));
  const auto mask = std::get<Image<uint8_t>>(read_image(mask_path));
  size_t a = 0, b = 0, ab = 0;
  Overlap o;
  for (size_t n = 0; n < truth.voxels.size(); ++n) {
    const bool t = truth.voxels[n] != 0, m = mask.voxels[n] != 0;
    a += t;
    b += m;
    ab += t && m;
    if (!t && ct.voxels[n] > 600) {
      ++o.bone;
      o.bone_included += m;
    }
  }
  o.dice = 2.0 * static_cast<double>(ab) / static_cast<double>(a + b);
  return o;
}

}  // namespace

TEST(CliPipeline, VesselnessWindowFastmarchKeepsTheTreeWithoutTheVertebra) {
  const fs::path dir = vasculab::test::scratch_dir();
  ASSERT_EQ(run_vasculab("phantom --out " + q(dir) + " --spacing 1.5 --size 134,134,200 -q").exit_code, 0);
  auto r = run_vasculab("segment vesselness -i " + q(dir / "ct.mha") + " -o " + q(dir / "v.mha") + " --radii 2:10:2 -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // the contrast tool: vesselness of 0.7 and above becomes uniformly bright
  r = run_vasculab("image window -i " + q(dir / "v.mha") + " -o " + q(dir / "w.mha") + " --curve 0:0,0.7:1000 -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = run_vasculab("segment fastmarch -i " + q(dir / "w.mha") + " -o " + q(dir / "m.mha") + " --seed " +
                   landmark(dir, "aortic_inlet") + " -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Overlap o = overlap(dir, dir / "m.mha");
  EXPECT_GE(o.dice, 0.90);
  ASSERT_GT(o.bone, 1000u);
  EXPECT_LT(static_cast<double>(o.bone_included), 0.01 * static_cast<double>(o.bone)) << o.bone_included;
}

TEST(CliPipeline, FastmarchAloneOnTheDefaultPhantom) {
  const fs::path dir = vasculab::test::scratch_dir();
  ASSERT_EQ(run_vasculab("phantom --out " + q(dir) + " -q").exit_code, 0);
  // seeds at the aortic inlet, the bifurcation and both femoral access points (landmarks)
  std::string seeds;
  for (const char* name : {"aortic_inlet", "aortic_bifurcation", "left_femoral_access", "right_femoral_access"})
    seeds += " --seed " + landmark(dir, name);
  const auto r = run_vasculab("segment fastmarch -i " + q(dir / "ct.mha") + " -o " + q(dir / "m.mha") + seeds + " -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Overlap o = overlap(dir, dir / "m.mha");
  EXPECT_GE(o.dice, 0.90);
  EXPECT_LT(static_cast<double>(o.bone_included), 0.01 * static_cast<double>(o.bone)) << o.bone_included;
}
