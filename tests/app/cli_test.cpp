// The `vasculab` program as a user runs it: exit codes, error format, and the acceptance facts.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "test_support.h"
#include "vasculab/modeller/image_io.h"

namespace fs = std::filesystem;
using nlohmann::json;
using vasculab::test::run_vasculab;
using vasculab::test::shell_quote;

namespace {
std::string q(const fs::path& p) { return shell_quote(p.string()); }
bool starts_with(const std::string& s, const std::string& prefix) { return s.rfind(prefix, 0) == 0; }
}  // namespace

TEST(Cli, NoSubcommandIsAUsageError) {
  const auto r = run_vasculab("");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(starts_with(r.err, "vasculab: error: ")) << r.err;
}

TEST(Cli, UnknownOptionIsAUsageError) {
  const auto r = run_vasculab("info --bogus x");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--bogus"), std::string::npos) << r.err;
}

TEST(Cli, HelpSaysUnitsAndDefaults) {
  const auto r = run_vasculab("phantom --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("mm"), std::string::npos);
  EXPECT_NE(r.out.find("default 200,200,300"), std::string::npos) << r.out;
  for (const char* sub : {"info", "convert"}) EXPECT_EQ(run_vasculab(std::string(sub) + " --help").exit_code, 0);
}

TEST(Cli, InfoOnTheVmtkAorta) {
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta.mha");
  const auto r = run_vasculab("info " + q(vasculab::test::data_dir() / "vmtk-aorta/aorta.mha") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j["dimensions"], json::parse("[157,393,34]"));
  EXPECT_NEAR(j["spacing_mm"][0].get<double>(), 0.8789, 1e-4);
  EXPECT_NEAR(j["spacing_mm"][1].get<double>(), 0.8789, 1e-4);
  EXPECT_NEAR(j["spacing_mm"][2].get<double>(), 1.5001, 1e-4);
  EXPECT_EQ(j["direction"], json::parse("[-1,0,0,0,-1,0,0,0,1]"));
  EXPECT_EQ(j["pixel_type"], "float32");
  EXPECT_TRUE(j["range"].is_array());
}

TEST(Cli, InfoOnTheJpeg2000DicomSeries) {
  VASCULAB_REQUIRE_DATA("dicom/totalseg-ct-jpeg2000");
  const auto r = run_vasculab("info " + q(vasculab::test::data_dir() / "dicom/totalseg-ct-jpeg2000") + " --json -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j["dimensions"], json::parse("[512,512,20]"));
  EXPECT_NEAR(j["spacing_mm"][2].get<double>(), 2.0, 1e-6);
  EXPECT_EQ(j["range"][0].get<double>(), -1024.0);
  EXPECT_EQ(j["range"][1].get<double>(), 1839.0);
  EXPECT_EQ(j["modality"], "CT");
  EXPECT_TRUE(j["phi_tags"].is_array());
}

TEST(Cli, DicomSeriesWithAGapIsRefused) {
  VASCULAB_REQUIRE_DATA("dicom/pydicom/CT2");
  const auto r = run_vasculab("info " + q(vasculab::test::data_dir() / "dicom/pydicom/CT2") + " -q");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(starts_with(r.err, "vasculab: error: ")) << r.err;
  EXPECT_NE(r.err.find("CT2"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("gap"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--resample-nonuniform"), std::string::npos) << r.err;
}

TEST(Cli, ErrorsForBadFiles) {
  const fs::path dir = vasculab::test::scratch_dir();
  // unknown extension
  std::ofstream(dir / "x.qqq") << "?";
  auto r = run_vasculab("info " + q(dir / "x.qqq"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(starts_with(r.err, "vasculab: error: " + (dir / "x.qqq").string() + ": unknown image extension")) << r.err;
  // empty folder
  fs::create_directories(dir / "empty");
  r = run_vasculab("info " + q(dir / "empty") + " -q");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("no DICOM"), std::string::npos) << r.err;
  // truncated MetaImage
  std::ofstream(dir / "t.mha") << "ObjectType = Image\nNDims = 3\nDimSize = 10 10 10\nElementType = MET_SHORT\n"
                                  "ElementDataFile = LOCAL\n0123456789";
  r = run_vasculab("info " + q(dir / "t.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(starts_with(r.err, "vasculab: error: " + (dir / "t.mha").string() + ": ")) << r.err;
  // missing file
  r = run_vasculab("info " + q(dir / "absent.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("no such file"), std::string::npos) << r.err;
}

TEST(Cli, ConvertImageKeepsGeometryAndLeavesNoTemporaryFile) {
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta.mha");
  const fs::path dir = vasculab::test::scratch_dir();
  const fs::path src = vasculab::test::data_dir() / "vmtk-aorta/aorta.mha";
  auto r = run_vasculab("convert " + q(src) + " " + q(dir / "a.nii.gz") + " -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = run_vasculab("convert " + q(dir / "a.nii.gz") + " " + q(dir / "b.mha") + " --type int16 -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto a = vasculab::read_image(src), b = vasculab::read_image(dir / "b.mha");
  EXPECT_TRUE(vasculab::geometry_of(a).same_grid(vasculab::geometry_of(b), 1e-4));
  EXPECT_EQ(vasculab::pixel_type_of(b), vasculab::PixelType::Int16);
  size_t files = 0;
  for (const auto& e : fs::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 2u);
  // a bad output extension is refused before anything is read or written
  r = run_vasculab("convert " + q(src) + " " + q(dir / "c.jpg"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("accepted: .mha"), std::string::npos) << r.err;
}

TEST(Cli, ConvertAndInfoOnMeshes) {
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta-surface.stl");
  const fs::path dir = vasculab::test::scratch_dir();
  const fs::path src = vasculab::test::data_dir() / "vmtk-aorta/aorta-surface.stl";
  auto r = run_vasculab("info " + q(src) + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json ras = json::parse(r.out);
  EXPECT_EQ(ras["triangles"], 12932);
  EXPECT_EQ(ras["closed"], true);
  EXPECT_EQ(ras["manifold"], true);
  r = run_vasculab("convert " + q(src) + " " + q(dir / "lps.vtp") + " --from-ras");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = run_vasculab("info " + q(dir / "lps.vtp") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json lps = json::parse(r.out);
  // x and y bounds are negated and swapped; z unchanged
  EXPECT_NEAR(lps["bounds_mm"][0].get<double>(), -ras["bounds_mm"][1].get<double>(), 1e-3);
  EXPECT_NEAR(lps["bounds_mm"][3].get<double>(), -ras["bounds_mm"][2].get<double>(), 1e-3);
  EXPECT_NEAR(lps["bounds_mm"][4].get<double>(), ras["bounds_mm"][4].get<double>(), 1e-3);
  EXPECT_NEAR(lps["area_mm2"].get<double>(), ras["area_mm2"].get<double>(), 1e-3);
}

TEST(Cli, PhantomWritesItsFiveFiles) {
  const fs::path dir = vasculab::test::scratch_dir() / "ph";
  auto r = run_vasculab("phantom --out " + q(dir) + " --size 80,80,120 --spacing 2.5 --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* f : {"ct.mha", "lumen.mha", "centreline.vtp", "landmarks.json", "phantom.json"})
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  r = run_vasculab("info " + q(dir / "ct.mha") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j["dimensions"], json::parse("[80,80,120]"));
  EXPECT_EQ(j["pixel_type"], "int16");
  EXPECT_NEAR(j["spacing_mm"][1].get<double>(), 2.5, 1e-9);
  r = run_vasculab("info " + q(dir / "centreline.vtp") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(json::parse(r.out)["kind"], "centreline");
  std::ifstream lf(dir / "landmarks.json");
  const json lm = json::parse(lf);
  EXPECT_TRUE(lm["landmarks"].contains("left_renal_target")) << lm.dump();
}

TEST(Cli, PhantomRejectsBadOptions) {
  const fs::path dir = vasculab::test::scratch_dir();
  auto r = run_vasculab("phantom --out " + q(dir / "p") + " --spacing -1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(starts_with(r.err, "vasculab: error: --spacing: ")) << r.err;
  r = run_vasculab("phantom --out " + q(dir / "p") + " --size 10,10");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(starts_with(r.err, "vasculab: error: --size: ")) << r.err;
  r = run_vasculab("phantom --out " + q(dir / "p") + " --anatomy knee");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("aorto-iliac"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "p" / "ct.mha"));
}
