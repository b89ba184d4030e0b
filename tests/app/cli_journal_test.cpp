// `vasculab journal FILE` as a user runs it: counts per type and the time span of a journal
// written here, a torn tail (exit 0) and a flipped byte (exit 1, the stop named), and a missing
// file (exit 2).
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <vector>

#include "test_support.h"
#include "vasculab/scenarios/journal.h"

namespace vasculab {
namespace {

namespace fs = std::filesystem;
using test::run_vasculab;
using test::shell_quote;

// header + 10 records of type 16 (8 bytes) + 3 of type 20 (100 bytes), 1 ms apart from 1 ms
fs::path make_journal(const std::string& name, bool close) {
  const fs::path path = test::scratch_dir() / name;
  JournalWriter w;
  w.open(path, std::string(R"({"scenario":"phantom-renal"})"));
  const std::vector<uint8_t> small(8, 1), big(100, 2);
  for (int i = 1; i <= 13; ++i) {
    const auto& p = i <= 10 ? small : big;
    w.append(i <= 10 ? 16 : 20, i * 1000, p.data(), p.size());
  }
  if (close) w.close(14000);
  else w.flush(true);
  return path;
}

TEST(CliJournal, JsonCountsRecordsPerTypeAndTheTimeSpan) {
  const fs::path path = make_journal("list.vlj", true);
  const auto r = run_vasculab("journal " + shell_quote(path.string()) + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["records"], 15);
  EXPECT_EQ(j["closed"], true);
  EXPECT_EQ(j["bytes"], fs::file_size(path));
  EXPECT_EQ(j["header"]["scenario"], "phantom-renal");
  EXPECT_DOUBLE_EQ(j["first_time_s"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(j["last_time_s"].get<double>(), 0.014);
  ASSERT_EQ(j["types"].size(), 4u);  // 0, 1, 16, 20
  EXPECT_EQ(j["types"][2]["type"], 16);
  EXPECT_EQ(j["types"][2]["records"], 10);
  EXPECT_EQ(j["types"][2]["payload_bytes"], 80);
  EXPECT_EQ(j["types"][3]["records"], 3);
  EXPECT_EQ(j["types"][3]["payload_bytes"], 300);
  EXPECT_EQ(j["stop"]["reason"], "end record");
  EXPECT_EQ(j["stop"]["clean"], true);
}

TEST(CliJournal, ATornTailIsNormalAndAFlippedByteFails) {
  const fs::path path = make_journal("torn.vlj", false);
  std::vector<char> bytes(fs::file_size(path));
  std::ifstream(path, std::ios::binary).read(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  const fs::path torn = test::scratch_dir() / "torn_cut.vlj";
  std::ofstream(torn, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size() - 50));
  auto r = run_vasculab("journal " + shell_quote(torn.string()));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("stopped: torn tail"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("the writer was killed"), std::string::npos) << r.out;
  // record 1 starts after the header (32 + 28 bytes); flip a payload byte of it
  const size_t header_bytes = 32 + std::string(R"({"scenario":"phantom-renal"})").size();
  bytes[header_bytes + 30] ^= 0x10;
  const fs::path flipped = test::scratch_dir() / "flipped.vlj";
  std::ofstream(flipped, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  r = run_vasculab("journal " + shell_quote(flipped.string()) + " --json");
  EXPECT_EQ(r.exit_code, 1);
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["records"], 1);
  EXPECT_EQ(j["stop"]["reason"], "bad CRC");
  EXPECT_EQ(j["stop"]["byte"], header_bytes);
  EXPECT_NE(r.err.find("bad CRC at record 1, byte " + std::to_string(header_bytes)), std::string::npos) << r.err;
}

TEST(CliJournal, AMissingFileIsRefusedByName) {
  const auto r = run_vasculab("journal " + shell_quote((test::scratch_dir() / "nope.vlj").string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("nope.vlj"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace vasculab
