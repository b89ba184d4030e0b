// scenario pack: patient data found by name, tag number, DICOM magic and inside gzip; the ustar
// archive read back by the system's tar (names, contents, a long name in the prefix field);
// refusals naming the file and writing nothing.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "expect_input_error.h"
#include "test_support.h"
#include "vasculab/scenarios/scenario_io.h"

namespace fs = std::filesystem;

namespace vasculab {
namespace {

void write(const fs::path& p, const std::string& bytes) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << bytes;
}

std::string read(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// stdout of a shell command
std::string shell(const std::string& cmd) {
  std::string out;
  FILE* f = popen(cmd.c_str(), "r");
  if (!f) return out;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, f)) > 0) out.append(buf, n);
  pclose(f);
  return out;
}

std::vector<std::string> found_in(const std::string& bytes) {
  const fs::path p = test::scratch_dir() / "probe.bin";
  write(p, bytes);
  return patient_data_in_file(p);
}

using Names = std::vector<std::string>;

TEST(ScenarioPackPatientData, NamesTagNumbersAndTheDicomMagic) {
  EXPECT_EQ(found_in("{\"PatientName\": \"\"}"), Names{"PatientName"});
  EXPECT_EQ(found_in("ElementData = LOCAL\n0010|0020 = 12345\n"), Names{"PatientID"});
  EXPECT_EQ(found_in("(0010,0030) DA 19700101"), Names{"PatientBirthDate"});
  EXPECT_EQ(found_in("tag (0008, 0050) and 0008|0080"), (Names{"AccessionNumber", "InstitutionName"}));
  EXPECT_EQ(found_in("(0010,1010) AS 042Y"), Names{"(0010,1010)"});
  EXPECT_EQ(found_in("InstitutionName PatientBirthDate"), (Names{"PatientBirthDate", "InstitutionName"}));
  std::string dicom(128, '\0');
  dicom += "DICM";
  dicom += std::string(64, '\x01');
  EXPECT_EQ(found_in(dicom), Names{"DICOM file"});
  // binary explicit-VR elements without the preamble
  EXPECT_EQ(found_in(std::string("\x08\x00\x60\x00"
                                 "CS\x02\x00"
                                 "CT\x10\x00\x10\x00"
                                 "PN\x04\x00"
                                 "DOE^",
                                 22)),
            Names{"PatientName"});
}

TEST(ScenarioPackPatientData, CleanFilesAndNearMisses) {
  EXPECT_TRUE(found_in("{\"format\": \"vasculab-scenario\", \"point_mm\": [10.0010, 0.0008, 100010]}").empty());
  EXPECT_TRUE(found_in("a0010,0010 10010,0020 0010,00201 0008,0060 0008|0018").empty());  // no boundary, or other tags
  EXPECT_TRUE(found_in(std::string(5000, '\0')).empty());
  std::string noise;
  uint32_t x = 12345;  // a fixed seed: the same bytes every run
  for (int i = 0; i < 1 << 20; ++i) noise += static_cast<char>((x = x * 1664525u + 1013904223u) >> 24);
  EXPECT_TRUE(found_in(noise).empty());
}

TEST(ScenarioPackPatientData, AcrossTheReadChunkAndInsideGzip) {
  // the name straddles the 1 MiB read boundary
  EXPECT_EQ(found_in(std::string((1 << 20) - 5, 'a') + "PatientID"), Names{"PatientID"});
  const fs::path dir = test::scratch_dir();
  write(dir / "meta.txt", std::string(3000, 'x') + "PatientBirthDate = 19700101\n");
  ASSERT_EQ(std::system(("gzip -c " + test::shell_quote((dir / "meta.txt").string()) + " > " +
                         test::shell_quote((dir / "meta.nii.gz").string()))
                            .c_str()),
            0);
  EXPECT_EQ(read(dir / "meta.nii.gz").find("PatientBirthDate"), std::string::npos);  // compressed away
  EXPECT_EQ(patient_data_in_file(dir / "meta.nii.gz"), Names{"PatientBirthDate"});
}

// a scenario folder with a few files, one deep enough to need ustar's prefix field
fs::path sample_scenario(const fs::path& root) {
  const fs::path dir = root / "my-scenario";
  write(dir / "scenario.json", "{\"format\": \"vasculab-scenario\"}\n");
  write(dir / "recipe.json", std::string(1000, ' ') + "{}\n");  // two blocks
  write(dir / "empty.txt", "");
  write(dir / "bundle" / "landmarks.json", std::string(512, 'L'));  // exactly one block
  const std::string deep = std::string(60, 'd') + "/" + std::string(60, 'e') + "/" + std::string(40, 'f') + ".txt";
  write(dir / deep, "deep\n");
  return dir;
}

TEST(ScenarioPack, TheArchiveHoldsExactlyTheFilesAndTarReadsThem) {
  const fs::path root = test::scratch_dir();
  const fs::path dir = sample_scenario(root);
  const fs::path tar = root / "out" / "s.tar";
  fs::create_directories(tar.parent_path());
  const PackReport r = pack_scenario(dir, tar);
  std::set<std::string> expected;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) expected.insert("my-scenario/" + fs::relative(e.path(), dir).generic_string());
  EXPECT_EQ(std::set<std::string>(r.files.begin(), r.files.end()), expected);
  EXPECT_EQ(r.bytes, fs::file_size(tar));
  EXPECT_EQ(r.bytes % 512, 0u);
  // tar -tf: the same names, and nothing else
  std::set<std::string> listed;
  std::istringstream lines(shell("tar -tf " + test::shell_quote(tar.string()) + " 2>&1"));
  for (std::string line; std::getline(lines, line);) listed.insert(line);
  EXPECT_EQ(listed, expected);
  // extracted: byte for byte the same
  const fs::path x = root / "x";
  fs::create_directories(x);
  ASSERT_EQ(
      std::system(("tar -xf " + test::shell_quote(tar.string()) + " -C " + test::shell_quote(x.string())).c_str()), 0);
  for (const auto& name : expected)
    EXPECT_EQ(read(x / name), read(dir / fs::path(name).lexically_relative("my-scenario"))) << name;
  // sizes: five headers, 1 + 2 + 0 + 1 + 1 data blocks, two end blocks
  EXPECT_EQ(r.bytes, 512u * (5 + 5 + 2));
}

TEST(ScenarioPack, RefusesPatientDataNamingTheFileAndWritesNothing) {
  const fs::path root = test::scratch_dir();
  const fs::path dir = sample_scenario(root);
  std::string dicom(128, '\0');
  dicom += "DICM";
  write(dir / "images" / "IM0001", dicom + std::string(100, '\0'));
  write(dir / "bundle" / "notes.txt", "PatientName: x\n");
  const fs::path tar = root / "s.tar";
  std::string detail;
  const std::string subject = test::input_error_subject([&] { pack_scenario(dir, tar); }, &detail);
  EXPECT_EQ(subject, (dir / "bundle" / "notes.txt").string());
  EXPECT_NE(detail.find("holds patient-identifying data (PatientName)"), std::string::npos) << detail;
  EXPECT_NE(detail.find((dir / "images" / "IM0001").string() + " (DICOM file)"), std::string::npos) << detail;
  EXPECT_FALSE(fs::exists(tar));
  for (const auto& e : fs::directory_iterator(tar.parent_path()))
    EXPECT_EQ(e.path().filename().string().find("s.tar"), std::string::npos) << e.path();  // no temporary left
}

TEST(ScenarioPack, RefusesSymlinksAndFoldersWithoutAScenario) {
  const fs::path root = test::scratch_dir();
  const fs::path dir = sample_scenario(root);
  fs::create_symlink("/etc/hostname", dir / "link");
  test::expect_input_error([&] { pack_scenario(dir, root / "a.tar"); }, (dir / "link").string(), "is a symbolic link");
  const fs::path empty = root / "none";
  fs::create_directories(empty);
  test::expect_input_error([&] { pack_scenario(empty, root / "b.tar"); }, empty.string(),
                           "no scenario.json");
}

TEST(ScenarioPack, AnArchiveWrittenInsideTheFolderLeavesItselfOut) {
  const fs::path dir = sample_scenario(test::scratch_dir());
  pack_scenario(dir, dir / "s.tar");
  const PackReport again = pack_scenario(dir, dir / "s.tar");
  for (const auto& f : again.files) EXPECT_EQ(f.find("s.tar"), std::string::npos) << f;
  EXPECT_EQ(again.files.size(), 5u);
}

}  // namespace
}  // namespace vasculab
