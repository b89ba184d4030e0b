// `vasculab segment vesselness` end to end: output geometry, type and range, the raw mode that
// equals the library's (ITK-matching) measure, and the error paths.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>

#include "test_support.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/modeller/vesselness.h"

namespace fs = std::filesystem;
using namespace vasculab;
using vasculab::test::run_vasculab;
using vasculab::test::shell_quote;

namespace {

std::string q(const fs::path& p) { return shell_quote(p.string()); }

// a coarse phantom on disk, written once per test program into its own folder (scratch_dir()
// empties the current test's folder on every call), removed at exit
const fs::path& phantom_dir() {
  static const fs::path dir = [] {
    const fs::path d = fs::temp_directory_path() / ("vasculab-cli-vesselness-" + std::to_string(::getpid()));
    std::atexit([] {
      std::error_code ec;
      fs::remove_all(fs::temp_directory_path() / ("vasculab-cli-vesselness-" + std::to_string(::getpid())), ec);
    });
    PhantomOptions o;
    o.size = {70, 60, 60};
    o.spacing_mm = Vec3(2.0, 2.0, 2.0);
    write_phantom(make_phantom(o), d);
    return d;
  }();
  return dir;
}

bool starts_with(const std::string& s, const std::string& prefix) { return s.rfind(prefix, 0) == 0; }

}  // namespace

TEST(CliVesselness, ScaledFloatOutputOnThePhantom) {
  const fs::path out = vasculab::test::scratch_dir() / "v.mha";
  const auto r = run_vasculab("segment vesselness -i " + q(phantom_dir() / "ct.mha") + " -o " + q(out) +
                              " --radii 2:6:2 -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << r.err;  // quiet
  const AnyImage v = read_image(out);
  ASSERT_EQ(pixel_type_of(v), PixelType::Float32);
  const auto& f = std::get<Image<float>>(v);
  const auto lumen = std::get<Image<uint8_t>>(read_image(phantom_dir() / "lumen.mha"));
  ASSERT_TRUE(f.geometry.same_grid(lumen.geometry));
  const auto range = value_range(v);
  EXPECT_EQ(range[0], 0.0);
  EXPECT_EQ(range[1], 1.0);
  double in = 0, outside = 0;
  size_t nin = 0, nout = 0;
  for (size_t n = 0; n < f.voxels.size(); ++n) (lumen.voxels[n] ? in : outside) += f.voxels[n], ++(lumen.voxels[n] ? nin : nout);
  EXPECT_GT(in / static_cast<double>(nin), 4.0 * outside / static_cast<double>(nout));
}

TEST(CliVesselness, RawModeEqualsTheLibraryAndUint16Scales) {
  const fs::path dir = vasculab::test::scratch_dir(), raw = dir / "raw.nrrd", u16 = dir / "u16.mha";
  auto r = run_vasculab("segment vesselness -i " + q(phantom_dir() / "ct.mha") + " -o " + q(raw) +
                        " --sigmas 3 --threshold 0 --no-clamp --no-rescale -q --threads 1");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto ct = std::get<Image<float>>(convert_pixels(read_image(phantom_dir() / "ct.mha"), PixelType::Float32));
  VesselnessOptions o;
  o.sigmas_mm = {3.0};
  o.clamp = false;
  const Image<float> want = vesselness(ct, o);
  EXPECT_EQ(std::get<Image<float>>(read_image(raw)).voxels, want.voxels);

  r = run_vasculab("segment vesselness -i " + q(phantom_dir() / "ct.mha") + " -o " + q(u16) +
                   " --sigmas 3 --no-clamp --output-type uint16 -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const AnyImage u = read_image(u16);
  ASSERT_EQ(pixel_type_of(u), PixelType::UInt16);
  EXPECT_EQ(value_range(u)[1], 65535.0);
  float mx = 0;
  for (float v : want.voxels) mx = std::max(mx, v);
  const auto& uv = std::get<Image<uint16_t>>(u).voxels;
  for (size_t n = 0; n < uv.size(); n += 97) ASSERT_NEAR(uv[n], want.voxels[n] / mx * 65535.0, 0.51);
}

TEST(CliVesselness, OtherMeasuresAndModesRun) {
  const fs::path out = vasculab::test::scratch_dir() / "f.mha";
  for (const char* extra : {"--measure frangi", "--measure frangi --c 20 --normalize-scale", "--dark --combine max",
                            "--clip-above 400 --threshold 0.5"}) {
    const auto r = run_vasculab("segment vesselness -i " + q(phantom_dir() / "ct.mha") + " -o " + q(out) +
                                " --radii 2:4:2 -q " + extra);
    EXPECT_EQ(r.exit_code, 0) << extra << ": " << r.err;
    const auto range = value_range(read_image(out));
    EXPECT_GE(range[0], 0.0) << extra;
    EXPECT_LE(range[1], 1.0) << extra;
  }
}

TEST(CliVesselness, BadParametersExitTwoNamingTheOption) {
  const fs::path bad = vasculab::test::scratch_dir() / "bad.mha";
  const std::string io = "segment vesselness -i " + q(phantom_dir() / "ct.mha") + " -o " + q(bad) + " -q ";
  struct Case {
    std::string args, subject, text;
  };
  for (const Case& c : {Case{"--radii 5:1:1", "--radii", "MIN > MAX"},
                        Case{"--radii 1:5:0", "--radii", "STEP must be > 0"},
                        Case{"--radii 1:5:-1", "--radii", "STEP must be > 0"},
                        Case{"--radii 0:5:1", "--radii", "MIN must be > 0"},
                        Case{"--radii 1:5", "--radii", "MIN:MAX:STEP"},
                        Case{"--sigmas 0", "--sigmas", "> 0 mm"},
                        Case{"--sigmas 1,-2", "--sigmas", "> 0 mm"},
                        Case{"--sigmas x", "--sigmas", "comma-separated"},
                        Case{"", "--radii", "exactly one of --radii"},
                        Case{"--radii 1:2:1 --sigmas 1", "--radii", "exactly one of --radii"},
                        Case{"--radii 1:2:1 --measure hessian", "--measure", "sato, frangi"},
                        Case{"--radii 1:2:1 --combine mean", "--combine", "sum, max"},
                        Case{"--radii 1:2:1 --output-type int8", "--output-type", "float, uint16"},
                        Case{"--radii 1:2:1 --alpha1 0", "--alpha1", "> 0"},
                        Case{"--radii 1:2:1 --threshold -1", "--threshold", ">= 0"}}) {
    const auto r = run_vasculab(io + c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << ": " << r.err;
    EXPECT_TRUE(starts_with(r.err, "vasculab: error: " + c.subject + ": ")) << c.args << ": " << r.err;
    EXPECT_NE(r.err.find(c.text), std::string::npos) << c.args << ": " << r.err;
  }
  EXPECT_FALSE(fs::exists(bad));
  // an image too thin for the recursive filters
  ImageGeometry g;
  g.size = {3, 10, 10};
  const fs::path thin = bad.parent_path() / "thin.mha";
  write_image(Image<int16_t>(g), thin);
  const auto r = run_vasculab("segment vesselness -i " + q(thin) + " -o " + q(bad) + " --radii 1:2:1 -q");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_TRUE(starts_with(r.err, "vasculab: error: " + thin.string() + ": ")) << r.err;
  EXPECT_NE(r.err.find("at least 4 voxels along each axis"), std::string::npos) << r.err;
}

TEST(CliVesselness, HelpSaysUnitsAndDefaults) {
  const auto r = run_vasculab("segment vesselness --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* s : {"MIN:MAX:STEP in mm", "sigma = r/sqrt(2)", "default 0.5", "default 2.0", "sum (default",
                        "--no-clamp", "--dark", "--clip-above", "uint16", "default 2)"})
    EXPECT_NE(r.out.find(s), std::string::npos) << s << "\n" << r.out;
}
