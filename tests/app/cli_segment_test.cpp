// `vasculab segment threshold | components | fastmarch` end to end on a small phantom.
#include <gtest/gtest.h>

#include <unistd.h>

#include <fstream>

#include <nlohmann/json.hpp>

#include "test_support.h"
#include "vasculab/modeller/image_io.h"

namespace vasculab {
namespace {

using test::run_vasculab;
using test::shell_quote;
namespace fs = std::filesystem;

Image<uint8_t> read_mask(const fs::path& p) {
  return std::get<Image<uint8_t>>(convert_pixels(read_image(p), PixelType::UInt8));
}

double dice(const Image<uint8_t>& a, const Image<uint8_t>& b) {
  int64_t na = 0, nb = 0, both = 0;
  for (size_t n = 0; n < a.voxels.size(); ++n) {
    na += a.voxels[n] != 0;
    nb += b.voxels[n] != 0;
    both += a.voxels[n] && b.voxels[n];
  }
  return 2.0 * static_cast<double>(both) / static_cast<double>(na + nb);
}

// one 2 mm phantom for the whole suite
const fs::path& phantom_dir() {
  static const fs::path dir = [] {
    const fs::path d = fs::temp_directory_path() / ("vasculab_cli_segment_" + std::to_string(::getpid()));
    const auto r = run_vasculab("phantom --out " + shell_quote(d.string()) + " --spacing 2 --size 100,100,150 -q");
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return d;
  }();
  return dir;
}

struct Cleanup {
  ~Cleanup() {
    std::error_code ec;
    fs::remove_all(phantom_dir(), ec);
  }
};

TEST(CliSegment, FastmarchOnThePhantomFromTheAorticInlet) {
  static Cleanup cleanup;
  const fs::path scratch = test::scratch_dir();
  const fs::path ct = phantom_dir() / "ct.mha", out = scratch / "fm.mha", speed = scratch / "speed.mha";
  const auto r = run_vasculab("segment fastmarch -i " + shell_quote(ct.string()) + " -o " + shell_quote(out.string()) +
                              " --seed 8,1,136 --save-speed " + shell_quote(speed.string()) + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_LT(j["alpha"].get<double>(), 0.0);
  EXPECT_GT(j["stop_time"].get<double>(), 0.0);
  EXPECT_EQ(j["sigmoid"], "estimated");
  EXPECT_EQ(j["stop"], "automatic");
  EXPECT_NE(r.err.find("alpha"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("stop time"), std::string::npos) << r.err;
  const Image<uint8_t> truth = read_mask(phantom_dir() / "lumen.mha");
  const Image<uint8_t> mask = read_mask(out);
  const double d = dice(mask, truth);
  std::printf("cli fastmarch on the 2 mm phantom: dice %.4f\n", d);
  EXPECT_GE(d, 0.80);  // a coarse 2 mm grid; the accuracy test proper is fastmarch_test's at 1.5 mm

  // the saved speed, reloaded with the same stop time, gives the same mask
  const fs::path again = scratch / "again.mha";
  const auto r2 = run_vasculab("segment fastmarch -q -i " + shell_quote(ct.string()) + " -o " +
                               shell_quote(again.string()) + " --seed 8,1,136 --speed " + shell_quote(speed.string()) +
                               " --stop-time " + std::to_string(j["stop_time"].get<double>() * (1 + 1e-9)));
  ASSERT_EQ(r2.exit_code, 0) << r2.err;
  EXPECT_EQ(read_mask(again).voxels, mask.voxels);
}

TEST(CliSegment, Fastmarch2dSlicesAccumulate) {
  const fs::path ct = phantom_dir() / "ct.mha", out = test::scratch_dir() / "slices.mha";
  // two axial slices through the aorta (z = 40 and 60 mm), each seeded on its own slice
  for (const char* z : {"40", "60"}) {
    const auto r = run_vasculab("segment fastmarch -q -i " + shell_quote(ct.string()) + " -o " +
                                shell_quote(out.string()) + " --mode 2d --axis axial --seed 7,3," + z + " --json");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["axis"], 2);
    EXPECT_EQ(j["accumulated"], z[0] == '6');
  }
  const Image<uint8_t> m = read_mask(out);
  const ImageGeometry& g = m.geometry;
  std::vector<int64_t> per_slice(static_cast<size_t>(g.size[2]), 0);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) per_slice[static_cast<size_t>(k)] += m.at(i, j, k) != 0;
  const auto k40 = static_cast<size_t>(std::llround(g.physical_to_index(Vec3(0, 0, 40)).z()));
  const auto k60 = static_cast<size_t>(std::llround(g.physical_to_index(Vec3(0, 0, 60)).z()));
  int64_t total = 0;
  for (int64_t c : per_slice) total += c;
  EXPECT_GT(per_slice[k40], 30);  // the aorta's section, ~55 voxels of 4 mm^2
  EXPECT_LT(per_slice[k40], 90);
  EXPECT_GT(per_slice[k60], 30);
  EXPECT_EQ(total, per_slice[k40] + per_slice[k60]);
}

TEST(CliSegment, FastmarchRefusesBadInput) {
  const std::string ct = shell_quote((phantom_dir() / "ct.mha").string());
  const fs::path scratch = test::scratch_dir();
  const std::string out = shell_quote((scratch / "x.mha").string());
  auto r = run_vasculab("segment fastmarch -i " + ct + " -o " + out + " --seed 8,1,136 --sigma 0");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("vasculab: error: --sigma"), std::string::npos) << r.err;
  r = run_vasculab("segment fastmarch -i " + ct + " -o " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("no seed"), std::string::npos) << r.err;
  r = run_vasculab("segment fastmarch -i " + ct + " -o " + out + " --seed 8,1,900");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("outside the image"), std::string::npos) << r.err;
  r = run_vasculab("segment fastmarch -i " + ct + " -o " + out + " --seed 8,1,136 --alpha -5");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--beta"), std::string::npos) << r.err;
  r = run_vasculab("segment fastmarch -i " + ct + " -o " + out + " --seed 8,1,136 --mode 2d --axis oblique");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("axial"), std::string::npos) << r.err;
  // a speed image on another grid
  const fs::path small = scratch / "small";
  ASSERT_EQ(run_vasculab("phantom -q --out " + shell_quote(small.string()) + " --spacing 4 --size 50,50,75").exit_code, 0);
  r = run_vasculab("segment fastmarch -i " + ct + " -o " + out + " --seed 8,1,136 --speed " +
                   shell_quote((small / "ct.mha").string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("grid"), std::string::npos) << r.err;
}

TEST(CliSegment, ThresholdAndComponents) {
  const std::string ct = shell_quote((phantom_dir() / "ct.mha").string());
  const fs::path scratch = test::scratch_dir();
  const fs::path bright = scratch / "bright.mha", aorta = scratch / "aorta.mha", two = scratch / "two.mha";
  // the lumen (350 HU) and the vertebra (700 HU) are separate components above 200 HU
  auto r = run_vasculab("segment threshold -i " + ct + " -o " + shell_quote(bright.string()) + " --lower 200 --upper 3000");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = run_vasculab("segment components -i " + shell_quote(bright.string()) + " -o " + shell_quote(aorta.string()) +
                   " --seed 8,1,100");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("components"), std::string::npos) << r.err;
  const double d = dice(read_mask(aorta), read_mask(phantom_dir() / "lumen.mha"));
  EXPECT_GT(d, 0.85) << "threshold 200 + the seed's component vs the lumen";
  r = run_vasculab("segment components -q -i " + shell_quote(bright.string()) + " -o " + shell_quote(two.string()) +
                   " --largest 2 --connectivity 6");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << r.err;
  // a seed off the mask names itself
  r = run_vasculab("segment components -i " + shell_quote(bright.string()) + " -o " + shell_quote(two.string()) +
                   " --seed 8,1,100 --seed -80,0,0");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("seed 2"), std::string::npos) << r.err;
  // L > U, kept values
  r = run_vasculab("segment threshold -i " + ct + " -o " + shell_quote(two.string()) + " --lower 5 --upper 1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("vasculab: error: --lower"), std::string::npos) << r.err;
  r = run_vasculab("segment threshold -q -i " + ct + " -o " + shell_quote(two.string()) +
                   " --lower 300 --upper 3000 --keep-values --background -1000");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const AnyImage kept = read_image(two);
  EXPECT_EQ(pixel_type_of(kept), PixelType::Int16);
  EXPECT_EQ(value_range(kept)[0], -1000.0);
}


TEST(CliSegment, FastmarchSeedsFromFiles) {
  static Cleanup cleanup;
  const fs::path scratch = test::scratch_dir();
  const std::string ct = shell_quote((phantom_dir() / "ct.mha").string());
  const fs::path ref = scratch / "ref.mha", pts = scratch / "s.points", marks = scratch / "s.txt", far = scratch / "far.txt";
  auto r = run_vasculab("segment fastmarch -q -i " + ct + " -o " + shell_quote(ref.string()) + " --seed 8,1,136");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Image<uint8_t> expected = read_mask(ref);
  // the same seed from a POINTS file, and as the one interior mark of a SEEDS file (the exterior
  // mark is not a seed): the same mask
  {
    std::ofstream(pts) << "POINTS 1\n8 1 136\n";
    std::ofstream(marks) << "SEEDS 1\n# from a centreline\nVIEW 3d 2\n-40 -40 100 0\n8 1 136 1\n";
    std::ofstream(far) << "SEEDS 1\nVIEW 3d 2\n8 1 136 1\n8 1 9000 1\n";
  }
  for (const fs::path& f : {pts, marks}) {
    const fs::path out = scratch / (f.filename().string() + ".mha");
    r = run_vasculab("segment fastmarch -q -i " + ct + " -o " + shell_quote(out.string()) + " --seeds " +
                     shell_quote(f.string()));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_EQ(read_mask(out).voxels, expected.voxels) << f;
  }
  // a seed outside the image names its file and line
  r = run_vasculab("segment fastmarch -q -i " + ct + " -o " + shell_quote((scratch / "x.mha").string()) + " --seeds " +
                   shell_quote(far.string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(far.string() + ":4: seed 2"), std::string::npos) << r.err;
  // neither format, or missing
  r = run_vasculab("segment fastmarch -q -i " + ct + " -o " + shell_quote((scratch / "x.mha").string()) + " --seeds " +
                   shell_quote(ref.string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("neither a SEEDS nor a POINTS file"), std::string::npos) << r.err;
  r = run_vasculab("segment fastmarch -q -i " + ct + " -o " + shell_quote((scratch / "x.mha").string()) + " --seeds " +
                   shell_quote((scratch / "none.points").string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("none.points"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace vasculab
