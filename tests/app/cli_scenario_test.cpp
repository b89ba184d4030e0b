// `vasculab scenario ...` as a user runs it: the two shipped scenarios validate with their bundles
// built from the recipes (one shared cache), new -> validate -> show round trip, every problem of
// a broken file at once with exit 2, pack read back by tar and refusing patient data, and a DICOM
// series carrying patient identifiers: `info` names the tags (never the values) and the bundle
// built from it holds none of the values.
#include <gtest/gtest.h>

#include <array>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "test_support.h"

namespace fs = std::filesystem;
using json = nlohmann::json;
using vasculab::test::run_vasculab;
using vasculab::test::shell_quote;

namespace {

std::string q(const fs::path& p) { return shell_quote(p.string()); }

std::string read(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void write(const fs::path& p, const std::string& bytes) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << bytes;
}

const fs::path& source() {
  static const fs::path s = vasculab::test::source_dir();
  return s;
}

// one build cache for the whole program: the shipped recipes are built once (scratch_dir() empties
// the calling test's folder, so this lives apart)
const fs::path& shared_cache() {
  static const fs::path dir = [] {
    const fs::path d = fs::temp_directory_path() / ("vasculab-cli-scenario-" + std::to_string(::getpid()));
    fs::remove_all(d);
    fs::create_directories(d);
    std::atexit([] {
      std::error_code ec;
      fs::remove_all(fs::temp_directory_path() / ("vasculab-cli-scenario-" + std::to_string(::getpid())), ec);
    });
    return d;
  }();
  return dir;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// ---- the shipped scenarios ---------------------------------------------------------------------

TEST(CliScenario, TheShippedScenariosValidateWithTheirBundlesBuilt) {
  for (const char* name : {"phantom-renal", "phantom-arch"}) {
    const fs::path dir = source() / "scenarios" / name;
    const auto t0 = std::chrono::steady_clock::now();
    const auto r = run_vasculab("scenario validate " + q(dir) + " --cache " + q(shared_cache()) + " -q");
    const double first = seconds_since(t0);
    EXPECT_EQ(r.exit_code, 0) << name << "\n" << r.out << r.err;
    EXPECT_NE(r.out.find("is valid"), std::string::npos) << r.out;
    EXPECT_NE(r.err.find("bundle of recipe"), std::string::npos) << r.err;  // built, not skipped
    const auto t1 = std::chrono::steady_clock::now();
    const auto again = run_vasculab("scenario validate " + q(dir) + " --cache " + q(shared_cache()) + " --json");
    const double second = seconds_since(t1);
    ASSERT_EQ(again.exit_code, 0) << again.out << again.err;
    EXPECT_TRUE(json::parse(again.out)["valid"].get<bool>());
    std::printf("scenario validate %s: %.1f s with the bundle built, %.1f s cached\n", name, first, second);
  }
}

TEST(CliScenario, TheRenalScenarioMatchesThePhantomsLandmarks) {
  // the phantom's own landmarks (written by `vasculab phantom`), not the scenario's numbers
  const fs::path ph = vasculab::test::scratch_dir() / "ph";
  ASSERT_EQ(run_vasculab("phantom --out " + q(ph) + " -q").exit_code, 0);
  const json lm = json::parse(read(ph / "landmarks.json"))["landmarks"];
  const auto r = run_vasculab("scenario show " + q(source() / "scenarios" / "phantom-renal") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json s = json::parse(r.out);
  auto at = [](const json& v) { return std::array<double, 3>{v[0].get<double>(), v[1].get<double>(), v[2].get<double>()}; };
  auto dist = [](const std::array<double, 3>& p, const std::array<double, 3>& q) {
    return std::sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]));
  };
  // the sheath 8 mm up the right common iliac from its femoral end (along its centreline)
  EXPECT_NEAR(dist(at(s["access"]["point_mm"]), at(lm["right_femoral_access"])), 8.0, 0.5);
  // the catheter's goal 15 mm into the left renal artery from its ostium, towards the phantom's
  // target; the wire's parking point the target itself
  const std::array<double, 3> ostium = at(lm["left_renal_ostium"]), target = at(lm["left_renal_target"]);
  const double len = dist(ostium, target);
  std::array<double, 3> goal{};
  for (int a = 0; a < 3; ++a) goal[a] = ostium[a] + 15.0 * (target[a] - ostium[a]) / len;
  EXPECT_EQ(s["targets"][0]["name"], "left_renal");
  EXPECT_LT(dist(at(s["targets"][0]["point_mm"]), goal), 1e-3);
  EXPECT_EQ(s["targets"][1]["name"], "left_renal_distal");
  EXPECT_LT(dist(at(s["targets"][1]["point_mm"]), target), 1e-3);
  EXPECT_EQ(s["patient"]["recipe"], "phantom");
  EXPECT_EQ(s["instruments"][0]["id"], "cobra-c2-5f");
  EXPECT_EQ(s["instruments"][0]["role"], "catheter");
  EXPECT_EQ(s["instruments"][1]["id"], "glidewire-035-angled");
  EXPECT_EQ(s["instruments"][1]["role"], "wire");
  EXPECT_EQ(s["instruments"][1]["inside"], "catheter");
  EXPECT_EQ(s["task"]["goals"][0]["instrument"], "catheter");
  EXPECT_EQ(s["targets"][0]["radius_mm"], 5.0);
  // up the right iliac: the phantom's last two control points of it run (-48,-9,-118) -> (-51,-12,-141)
  const double dz = s["access"]["direction"][2].get<double>();
  const double cos_angle =
      (3 * s["access"]["direction"][0].get<double>() + 3 * s["access"]["direction"][1].get<double>() + 23 * dz) /
      std::sqrt(9.0 + 9.0 + 529.0);
  EXPECT_GT(cos_angle, std::cos(15.0 * M_PI / 180.0));
}

// ---- new -> validate -> show -----------------------------------------------------------------

TEST(CliScenario, NewValidateShowRoundTrip) {
  const fs::path root = vasculab::test::scratch_dir();
  const fs::path ph = root / "ph";
  ASSERT_EQ(run_vasculab("phantom --out " + q(ph) + " -q").exit_code, 0);
  const json lm = json::parse(read(ph / "landmarks.json"))["landmarks"];
  auto point = [&](const char* name) {
    char b[128];
    std::snprintf(b, sizeof b, "%.17g,%.17g,%.17g", lm[name][0].get<double>(), lm[name][1].get<double>(),
                  lm[name][2].get<double>());
    return std::string(b);
  };
  const fs::path dir = root / "authored";
  const auto r = run_vasculab("scenario new --recipe phantom --access right_femoral=" + point("right_femoral_access") +
                              " --target renal=" + point("left_renal_target") + " --target sma=" + point("sma_target") +
                              " --instrument glidewire-035-angled:wire:catheter --instrument cobra-c2-5f:catheter"
                              " --goal-instrument catheter --title 'Two targets' -o " +
                              q(dir) + " --cache " + q(shared_cache()) + " -q");
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_TRUE(fs::is_regular_file(dir / "scenario.json"));
  const auto v = run_vasculab("scenario validate " + q(dir) + " --cache " + q(shared_cache()) + " -q");
  EXPECT_EQ(v.exit_code, 0) << v.out << v.err;
  const auto sh = run_vasculab("scenario show " + q(dir) + " --json");
  ASSERT_EQ(sh.exit_code, 0) << sh.err;
  const json s = json::parse(sh.out);
  EXPECT_EQ(s["id"], "authored");
  EXPECT_EQ(s["title"], "Two targets");
  ASSERT_EQ(s["targets"].size(), 2u);
  EXPECT_EQ(s["targets"][0]["name"], "renal");
  EXPECT_EQ(s["targets"][0]["branch"], "left_renal");  // the nearest branch of the phantom's centreline
  EXPECT_EQ(s["targets"][1]["branch"], "sma");
  for (int a = 0; a < 3; ++a)
    EXPECT_EQ(s["targets"][0]["point_mm"][a].get<double>(), lm["left_renal_target"][a].get<double>());
  ASSERT_EQ(s["task"]["goals"].size(), 2u);
  EXPECT_EQ(s["task"]["goals"][1]["target"], "sma");
  EXPECT_EQ(s["task"]["goals"][1]["instrument"], "catheter");
  EXPECT_EQ(s["resolved"]["recipe_file"],
            fs::weakly_canonical(source() / "scenarios" / "recipes" / "phantom.json").string());
  // the direction from the centreline: up the right iliac (its last control points, see above)
  const json& d = s["access"]["direction"];
  EXPECT_NEAR(std::hypot(d[0].get<double>(), d[1].get<double>(), d[2].get<double>()), 1.0, 1e-12);
  EXPECT_GT((3 * d[0].get<double>() + 3 * d[1].get<double>() + 23 * d[2].get<double>()) / std::sqrt(547.0),
            std::cos(15.0 * M_PI / 180.0));
  // the text form names the parts
  const auto text = run_vasculab("scenario show " + q(dir));
  EXPECT_NE(text.out.find("instrument wire: glidewire-035-angled"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("goal 2: the catheter tip in sma"), std::string::npos) << text.out;
  // a second `new` on the same folder is refused unless --force
  const auto again = run_vasculab(
      "scenario new --recipe phantom --access a=0,0,0 --access-direction 0,0,1 --target t=0,0,1 "
      "--no-build -o " +
      q(dir));
  EXPECT_EQ(again.exit_code, 2);
  EXPECT_NE(again.err.find("exists: give --force"), std::string::npos) << again.err;
}

TEST(CliScenario, NewRefusesATargetOutsideTheLumenAndLeavesNothing) {
  const fs::path dir = vasculab::test::scratch_dir() / "bad";
  const auto r = run_vasculab("scenario new --recipe phantom --access a=-51,-12,-141 --target nowhere=80,80,0 -o " +
                              q(dir) + " --cache " + q(shared_cache()) + " -q");
  EXPECT_EQ(r.exit_code, 2) << r.out << r.err;
  EXPECT_NE(r.out.find("/targets/0/point_mm: lies outside the lumen"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "scenario.json"));
  // without the bundle the direction must be given
  const auto nb =
      run_vasculab("scenario new --recipe phantom --access a=0,0,0 --target t=0,0,1 --no-build -o " + q(dir));
  EXPECT_EQ(nb.exit_code, 2);
  EXPECT_NE(nb.err.find("--access-direction: is required with --no-build"), std::string::npos) << nb.err;
}

// ---- validate: every problem, exit 2 ------------------------------------------------------------

TEST(CliScenario, ValidateListsEveryProblemWithItsPointer) {
  const fs::path root = vasculab::test::scratch_dir();  // (each call empties the test's folder)
  const fs::path dir = root / "broken";
  write(dir / "scenario.json", R"({
    "format": "vasculab-scenario", "format_version": 1, "id": "broken", "title": "Broken",
    "patient": {"recipe": "../phantom.json"},
    "instruments": [{"id": "cobra-c2-5g", "role": "catheter"}, {"id": "glidewire-035-angled", "role": "wire", "inside": "sheath"}],
    "access": {"name": "a", "point_mm": [0, 0, 0], "direction": [0, 0, 1]},
    "targets": [{"name": "t", "point_mm": [0, 0, 10], "radius_mm": -2}],
    "task": {"goals": [{"target": "u"}], "time_limt_s": 5}
  })");
  const auto r = run_vasculab("scenario validate " + q(dir) + " --json");
  EXPECT_EQ(r.exit_code, 2);
  const json j = json::parse(r.out);
  EXPECT_FALSE(j["valid"].get<bool>());
  std::set<std::string> pointers;
  for (const auto& i : j["issues"]) {
    pointers.insert(i["pointer"].get<std::string>());
    EXPECT_EQ(i["file"], (dir / "scenario.json").string());
  }
  EXPECT_EQ(pointers, (std::set<std::string>{"/patient/recipe", "/instruments/0/id", "/instruments/1/inside",
                                             "/targets/0/radius_mm", "/task/goals/0/target", "/task/time_limt_s"}))
      << r.out;
  EXPECT_NE(r.err.find("is not a valid scenario: 6 problems"), std::string::npos) << r.err;
  // the text form: one line each, with the value
  const auto t = run_vasculab("scenario validate " + q(dir));
  EXPECT_NE(t.out.find("/instruments/0/id: is not in the instrument catalogue"), std::string::npos) << t.out;
  EXPECT_NE(t.out.find("did you mean `cobra-c2-5f`?"), std::string::npos) << t.out;
  EXPECT_NE(t.out.find("(value \"cobra-c2-5g\")"), std::string::npos) << t.out;
  // --catalogue: another folder, where the id is unknown
  const fs::path cat = root / "catalogue";
  fs::create_directories(cat);
  fs::copy_file(source() / "scenarios" / "instruments" / "vertebral-4f.json", cat / "vertebral-4f.json");
  const auto c = run_vasculab("scenario validate " + q(dir) + " --catalogue " + q(cat) + " --json");
  EXPECT_NE(c.out.find("is not in the instrument catalogue (" + cat.string() + ") (accepted: vertebral-4f)"),
            std::string::npos)
      << c.out;
}

// ---- pack --------------------------------------------------------------------------------------

TEST(CliScenario, PackIsReadableByTarAndRefusesPatientData) {
  const fs::path root = vasculab::test::scratch_dir();
  const fs::path dir = root / "phantom-renal";
  fs::copy(source() / "scenarios" / "phantom-renal", dir, fs::copy_options::recursive);
  const fs::path tar = root / "renal.tar";
  const auto r = run_vasculab("scenario pack " + q(dir) + " -o " + q(tar) + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::set<std::string> expected, listed;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) expected.insert("phantom-renal/" + fs::relative(e.path(), dir).generic_string());
  FILE* f = popen(("tar -tf " + q(tar)).c_str(), "r");
  ASSERT_NE(f, nullptr);
  char line[4096];
  while (fgets(line, sizeof line, f)) {
    std::string s(line);
    if (!s.empty() && s.back() == '\n') s.pop_back();
    listed.insert(s);
  }
  EXPECT_EQ(pclose(f), 0);
  EXPECT_EQ(listed, expected);
  EXPECT_EQ(json::parse(r.out)["files"].size(), expected.size());

  // a DICOM file and a file naming PatientName: refused, each named, nothing written
  std::string dicom(128, '\0');
  write(dir / "images" / "slice.dcm", dicom + "DICM" + std::string(64, '\0'));
  write(dir / "notes" / "header.txt", "PatientName = someone\n");
  const fs::path refused = root / "refused.tar";
  const auto p = run_vasculab("scenario pack " + q(dir) + " -o " + q(refused));
  EXPECT_EQ(p.exit_code, 2);
  EXPECT_NE(p.err.find((dir / "images" / "slice.dcm").string() + ": holds patient-identifying data (DICOM file)"),
            std::string::npos)
      << p.err;
  EXPECT_NE(p.err.find((dir / "notes" / "header.txt").string() + " (PatientName)"), std::string::npos) << p.err;
  EXPECT_FALSE(fs::exists(refused));
}

// ---- patient identifiers in a DICOM series ----------------------------------------------------

// explicit-VR little-endian DICOM, written by hand so that the test does not rely on our reader's
// library to make its input
struct DicomWriter {
  std::string out;
  void element(uint16_t group, uint16_t elem, const char* vr, std::string value, char pad = ' ') {
    if (value.size() % 2) value += pad;
    auto u16 = [&](uint16_t v) { out += char(v & 0xff), out += char(v >> 8); };
    auto u32 = [&](uint32_t v) {
      for (int k = 0; k < 4; ++k) out += char((v >> (8 * k)) & 0xff);
    };
    u16(group), u16(elem);
    out += vr;
    if (std::string(vr) == "OB" || std::string(vr) == "OW") {
      u16(0), u32(static_cast<uint32_t>(value.size()));
    } else {
      u16(static_cast<uint16_t>(value.size()));
    }
    out += value;
  }
  static std::string us(uint16_t v) { return std::string{char(v & 0xff), char(v >> 8)}; }
};

const char* const kPhiValues[] = {"QUIXOTE^ALONSO", "PID4471", "19470312", "ACC99887", "ZEBRA HOSPITAL"};

// a 32 x 32 x 40 CT of a tube along z (radius 6 mm, 300 HU, z 4..35 mm) carrying patient identifiers
void write_tube_series(const fs::path& dir) {
  fs::create_directories(dir);
  const int n = 32, slices = 40;
  for (int k = 0; k < slices; ++k) {
    std::string pixels;
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const bool in = k >= 4 && k <= 35 && std::hypot(i - 15.5, j - 15.5) <= 6.0;
        pixels += DicomWriter::us(static_cast<uint16_t>(in ? 300 : 0));
      }
    const std::string uid = "1.2.826.0.1.3680043.9.7777.2." + std::to_string(k + 1);
    DicomWriter meta, ds;
    meta.element(0x0002, 0x0001, "OB", std::string("\x00\x01", 2));
    meta.element(0x0002, 0x0002, "UI", "1.2.840.10008.5.1.4.1.1.2", '\0');
    meta.element(0x0002, 0x0003, "UI", uid, '\0');
    meta.element(0x0002, 0x0010, "UI", "1.2.840.10008.1.2.1", '\0');
    ds.element(0x0008, 0x0016, "UI", "1.2.840.10008.5.1.4.1.1.2", '\0');
    ds.element(0x0008, 0x0018, "UI", uid, '\0');
    ds.element(0x0008, 0x0050, "SH", kPhiValues[3]);
    ds.element(0x0008, 0x0060, "CS", "CT");
    ds.element(0x0008, 0x0080, "LO", kPhiValues[4]);
    ds.element(0x0008, 0x103e, "LO", "tube");
    ds.element(0x0010, 0x0010, "PN", kPhiValues[0]);
    ds.element(0x0010, 0x0020, "LO", kPhiValues[1]);
    ds.element(0x0010, 0x0030, "DA", kPhiValues[2]);
    ds.element(0x0018, 0x0050, "DS", "1");
    ds.element(0x0020, 0x000d, "UI", "1.2.826.0.1.3680043.9.7777.1", '\0');
    ds.element(0x0020, 0x000e, "UI", "1.2.826.0.1.3680043.9.7777.2", '\0');
    ds.element(0x0020, 0x0013, "IS", std::to_string(k + 1));
    ds.element(0x0020, 0x0032, "DS", "-15.5\\-15.5\\" + std::to_string(k));
    ds.element(0x0020, 0x0037, "DS", "1\\0\\0\\0\\1\\0");
    ds.element(0x0028, 0x0002, "US", DicomWriter::us(1));
    ds.element(0x0028, 0x0004, "CS", "MONOCHROME2");
    ds.element(0x0028, 0x0010, "US", DicomWriter::us(n));
    ds.element(0x0028, 0x0011, "US", DicomWriter::us(n));
    ds.element(0x0028, 0x0030, "DS", "1\\1");
    ds.element(0x0028, 0x0100, "US", DicomWriter::us(16));
    ds.element(0x0028, 0x0101, "US", DicomWriter::us(16));
    ds.element(0x0028, 0x0102, "US", DicomWriter::us(15));
    ds.element(0x0028, 0x0103, "US", DicomWriter::us(0));
    ds.element(0x0028, 0x1052, "DS", "0");
    ds.element(0x0028, 0x1053, "DS", "1");
    ds.element(0x7fe0, 0x0010, "OW", pixels);
    DicomWriter length;
    length.element(0x0002, 0x0000, "UL",
                   std::string{char(meta.out.size() & 0xff), char((meta.out.size() >> 8) & 0xff), 0, 0});
    char name[32];
    std::snprintf(name, sizeof name, "IM%04d", k);
    write(dir / name, std::string(128, '\0') + "DICM" + length.out + meta.out + ds.out);
  }
}

TEST(CliScenarioPatientData, InfoNamesTheTagsAndTheBundleHoldsNoValues) {
  const fs::path dir = vasculab::test::scratch_dir();
  const fs::path series = dir / "series";
  write_tube_series(series);
  // info: the names present, never the values
  const auto info = run_vasculab("info " + q(series) + " --json -q");
  ASSERT_EQ(info.exit_code, 0) << info.err;
  const json j = json::parse(info.out);
  std::set<std::string> tags;
  for (const auto& t : j["phi_tags"]) tags.insert(t.get<std::string>());
  for (const char* name : {"PatientName", "PatientID", "PatientBirthDate", "AccessionNumber", "InstitutionName"})
    EXPECT_TRUE(tags.count(name)) << name << " in " << info.out;
  EXPECT_TRUE(j["phi_present"].get<bool>());
  const auto text = run_vasculab("info " + q(series) + " -q");
  EXPECT_NE(text.out.find("patient-identifying tags (names only, values never shown): PatientName"), std::string::npos)
      << text.out;
  for (const char* value : kPhiValues) {
    EXPECT_EQ(info.out.find(value), std::string::npos) << value;
    EXPECT_EQ(text.out.find(value), std::string::npos) << value;
  }

  // a bundle built from the series
  write(dir / "recipe.json", R"({"format": "vasculab-recipe", "format_version": 1, "name": "tube",
    "image": {"dicom": "series"},
    "steps": [
      {"id": "lumen", "tool": "segment threshold", "params": {"lower": 200, "upper": 3000}, "inputs": {"input": "image"}},
      {"id": "surface", "tool": "mesh contour", "inputs": {"input": "lumen"}},
      {"id": "centreline", "tool": "centreline", "inputs": {"input": "lumen"}},
      {"id": "open", "tool": "mesh clip-ends", "params": {"all-ends": true}, "inputs": {"input": "surface", "centreline": "centreline"}},
      {"id": "wall", "tool": "mesh tetra", "params": {"wall": 1.0}, "inputs": {"input": "open"}}],
    "bundle": {"lumen": "lumen", "surface": "surface", "surface_open": "open", "centreline": "centreline", "wall": "wall"}})");
  const auto b = run_vasculab("build " + q(dir / "recipe.json") + " -o " + q(dir / "bundle") + " --cache " +
                              q(dir / "cache") + " -q");
  ASSERT_EQ(b.exit_code, 0) << b.err;
  // no value in any file of the bundle or of the build cache
  size_t files = 0;
  for (const fs::path& root : {dir / "bundle", dir / "cache"})
    for (const auto& e : fs::recursive_directory_iterator(root)) {
      if (!e.is_regular_file()) continue;
      ++files;
      const std::string bytes = read(e.path());
      for (const char* value : kPhiValues)
        EXPECT_EQ(bytes.find(value), std::string::npos) << value << " in " << e.path();
    }
  EXPECT_GT(files, 10u);
  // a scenario on that bundle packs (nothing identifying in it); with a slice beside it, refused
  const fs::path scen = dir / "tube-scenario";
  const auto n =
      run_vasculab("scenario new --bundle " + q(dir / "bundle") +
                   " --access bottom=0,0,8 --access-direction 0,0,1 --target top=0,0,30 -o " + q(scen) + " -q");
  ASSERT_EQ(n.exit_code, 0) << n.out << n.err;
  const auto ok = run_vasculab("scenario pack " + q(scen) + " -o " + q(dir / "tube.tar"));
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
  fs::copy_file(series / "IM0000", scen / "IM0000");
  const auto no = run_vasculab("scenario pack " + q(scen) + " -o " + q(dir / "tube2.tar"));
  EXPECT_EQ(no.exit_code, 2);
  EXPECT_NE(no.err.find((scen / "IM0000").string() + ": holds patient-identifying data (DICOM file"), std::string::npos)
      << no.err;
}

}  // namespace
