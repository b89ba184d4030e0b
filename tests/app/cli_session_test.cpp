// `vasculab run`, `replay` and `report` as a user runs them on the shipped phantom-renal scenario
// with its script: the target is reached, the journal replays bit for bit, a run killed with
// SIGKILL replays up to its last record, the report is written, and bad input is refused by name.
#include <gtest/gtest.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <thread>

#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/common/private_display.h"

namespace vasculab {
namespace {

using test::run_vasculab;
using test::shell_quote;

// each test builds the bundle into a cache of its own in its scratch folder (about 10 s): ctest
// runs tests in parallel, and two builds into one scenario-bundles folder at once would race
std::string cache(const std::filesystem::path& dir) { return (dir / "cache").string(); }
std::string scenario() { return (test::source_dir() / "scenarios" / "phantom-renal").string(); }
std::string script() { return (test::source_dir() / "scenarios" / "phantom-renal" / "script.json").string(); }

TEST(CliSession, TheShippedScriptReachesTheTargetAndReplaysBitForBit) {
  const std::filesystem::path dir = test::scratch_dir();
  const std::string journal = (dir / "s.vjl").string(), db = (dir / "r.sqlite").string();
  auto r = run_vasculab("run " + shell_quote(scenario()) + " --headless --script " + shell_quote(script()) + " --record " + shell_quote(journal) +
                        " --frames " + shell_quote((dir / "frames").string()) + " --fps 2 --metrics " + shell_quote((dir / "metrics.json").string()) +
                        " --db " + shell_quote(db) + " --trainee t01 --cache " + shell_quote(cache(dir)) + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_TRUE(j["all_targets_reached"].get<bool>()) << r.out;
  ASSERT_EQ(j["targets"].size(), 1u);
  EXPECT_EQ(j["targets"][0]["name"], "left_renal");
  EXPECT_TRUE(j["targets"][0]["reached"].get<bool>());
  EXPECT_FALSE(j["script_failed"].get<bool>());
  EXPECT_GE(j["frames_written"].get<int>(), 10);
  EXPECT_GT(j["metrics"]["contrast_ml"].get<double>(), 5.0);
  EXPECT_GT(j["metrics"]["fluoro_frames"].get<int>(), 100);
  int pngs = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir / "frames")) pngs += e.path().extension() == ".png";
  EXPECT_EQ(pngs, j["frames_written"].get<int>());
  const auto m = nlohmann::json::parse(std::ifstream(dir / "metrics.json"));
  EXPECT_EQ(m["targets"], j["targets"]);
  EXPECT_EQ(m["all_targets_reached"], j["all_targets_reached"]);
  // the database holds the session
  r = run_vasculab("results --db " + shell_quote(db) + " --trainee t01 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("phantom-renal"), std::string::npos) << r.out;
  // replayed from its inputs: every state hash
  r = run_vasculab("replay " + shell_quote(journal) + " --cache " + shell_quote(cache(dir)) + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  const auto rp = nlohmann::json::parse(r.out);
  EXPECT_TRUE(rp["reproduced"].get<bool>());
  EXPECT_TRUE(rp["ended"].get<bool>());
  EXPECT_GT(rp["hashes_checked"].get<int>(), 100);
  EXPECT_EQ(rp["hashes_matched"], rp["hashes_checked"]);
  EXPECT_TRUE(rp["all_targets_reached"].get<bool>());
  // the report
  const std::string html = (dir / "report.html").string();
  r = run_vasculab("report " + shell_quote(journal) + " -o " + shell_quote(html) + " --cache " + shell_quote(cache(dir)) + " --no-3d");
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  std::stringstream page;
  page << std::ifstream(html).rdbuf();
  EXPECT_NE(page.str().find("every target reached"), std::string::npos);
  EXPECT_NE(page.str().find("data:image/png;base64,"), std::string::npos);  // the fluoroscopy snapshot
}

TEST(CliSession, ARunKilledWithSigkillReplaysUpToItsLastRecord) {
  const std::filesystem::path dir = test::scratch_dir();
  const std::string journal = (dir / "k.vjl").string();
  // the bundle first (cached), so that the run is past its start when it is killed
  ASSERT_EQ(run_vasculab("scenario validate " + shell_quote(scenario()) + " --cache " + shell_quote(cache(dir))).exit_code, 0);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string bin = test::vasculab_binary().string(), sc = scenario(), sp = script(), ca = cache(dir);
    const int null = ::open("/dev/null", O_WRONLY);
    dup2(null, 1);
    dup2(null, 2);
    execl(bin.c_str(), bin.c_str(), "run", sc.c_str(), "--headless", "--realtime", "--script", sp.c_str(), "--record", journal.c_str(), "--no-db",
          "--cache", ca.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  // wait until the journal has grown past a second of the session, then kill it mid-run
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < give_up &&
         (!std::filesystem::exists(journal) || std::filesystem::file_size(journal) < 300000))
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status));
  auto r = run_vasculab("replay " + shell_quote(journal) + " --cache " + shell_quote(cache(dir)) + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  const auto rp = nlohmann::json::parse(r.out);
  EXPECT_FALSE(rp["ended"].get<bool>());
  EXPECT_TRUE(rp["journal_clean"].get<bool>()) << rp["stop_detail"];
  EXPECT_TRUE(rp["reproduced"].get<bool>());
  EXPECT_GT(rp["hashes_checked"].get<int>(), 5);
  EXPECT_EQ(rp["hashes_matched"], rp["hashes_checked"]);
}

TEST(CliSession, BadInputIsRefusedByName) {
  const std::filesystem::path dir = test::scratch_dir();
  // without --headless a window opens: with no display the run says what to do
  const char* had = std::getenv("DISPLAY");
  const std::string saved = had ? had : "";
  unsetenv("DISPLAY");
  auto r = run_vasculab("run " + shell_quote(scenario()) + " --script " + shell_quote(script()) + " --no-db --cache " + shell_quote(cache(dir)));
  if (had) setenv("DISPLAY", saved.c_str(), 1);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("no window can be opened here"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("run with --headless"), std::string::npos) << r.err;
  // refused before the run, not after it
  r = run_vasculab("run " + shell_quote(scenario()) + " --headless --script " + shell_quote(script()) + " --trainee 'Anna Smith'");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--trainee: 'Anna Smith' is not a pseudonymous id"), std::string::npos) << r.err;
  r = run_vasculab("run " + shell_quote(scenario()) + " --headless --script " + shell_quote(script()) + " --metrics /nonexistent/m.json");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--metrics"), std::string::npos) << r.err;
  r = run_vasculab("run " + shell_quote(scenario()) + " --headless --cache " + shell_quote(cache(dir)));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("exactly one of --script FILE and --device SPEC"), std::string::npos) << r.err;
  const std::filesystem::path bad = dir / "bad.json";
  std::ofstream(bad) << R"({"format": "vasculab-session-script", "format_version": 1, "steps": [{"move": {"guidewire": {"speed_mm_per_s": 10}}}]})";
  r = run_vasculab("run " + shell_quote(scenario()) + " --headless --no-db --script " + shell_quote(bad.string()) + " --cache " + shell_quote(cache(dir)));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("/steps/0/move/guidewire"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("accepted: catheter, wire"), std::string::npos) << r.err;
  r = run_vasculab("replay " + shell_quote((dir / "none.vjl").string()));
  EXPECT_EQ(r.exit_code, 2);
}

}  // namespace
}  // namespace vasculab

namespace vasculab {
namespace {

// a device drives the session: a scripted device pushes channel 0 (the catheter) 20 mm in a
// second; the run lasts 1.5 s in real time, and its journal replays
TEST(CliSession, ADeviceDrivesTheInstrumentsInRealTimeAndTheRunReplays) {
  const std::filesystem::path dir = test::scratch_dir();
  const std::filesystem::path dev = dir / "push.json";
  std::ofstream(dev) << R"({"format": "vasculab-device-script", "format_version": 1,
    "channels": [{"keys": [{"t_s": 0, "depth_mm": 0}, {"t_s": 1, "depth_mm": 20}]}, {"keys": [{"t_s": 0, "depth_mm": 0}]}]})";
  const std::string journal = (dir / "d.vjl").string();
  auto r = run_vasculab("run " + shell_quote(scenario()) + " --headless --device " + shell_quote("script:" + dev.string()) + " --duration 1.5 --no-db --record " +
                        shell_quote(journal) + " --cache " + shell_quote(cache(dir)) + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["stopped_because"], "duration");
  EXPECT_NEAR(j["time_s"].get<double>(), 1.5, 0.002);
  EXPECT_GT(j["wall_s"].get<double>(), 1.4);  // paced to the clock
  EXPECT_EQ(j["device"]["spec"], "script:" + dev.string());
  // the catheter went in with the device: its tip travelled about the 20 mm pushed
  EXPECT_GT(j["metrics"]["tip_paths"][0]["tip_path_mm"].get<double>(), 15.0);
  r = run_vasculab("replay " + shell_quote(journal) + " --cache " + shell_quote(cache(dir)) + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  EXPECT_TRUE(nlohmann::json::parse(r.out)["reproduced"].get<bool>());
}

TEST(CliFluoroDemo, ThePhantomSequenceHasItsFramesAndItsRoadmap) {
  const std::filesystem::path dir = test::scratch_dir() / "fd";
  auto r = run_vasculab("fluoro-demo phantom -o " + shell_quote(dir.string()) + " --pixels 64 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  // 15 pulses/s over three runs: 0-2.9 s, 3-5 s, 5.5-8 s
  EXPECT_EQ(j["frames"], 44 + 30 + 38);
  EXPECT_TRUE(j["roadmap_ready"].get<bool>());
  EXPECT_EQ(j["background_renders"], 2);  // AP, then LAO
  int pngs = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) pngs += e.path().extension() == ".png";
  EXPECT_EQ(pngs, j["frames"].get<int>());
  EXPECT_TRUE(std::filesystem::exists(dir / "summary.json"));
  r = run_vasculab("fluoro-demo " + shell_quote(test::scratch_dir().string()) + " -o " + shell_quote(dir.string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--ct"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace vasculab

namespace vasculab {
namespace {

// issue 11's real-data case: a scenario authored from VMTK's aorta CT with the vesselness recipe,
// access at the aortic inlet and a target in the right iliac, validates and runs headless
TEST(CliSession, AScenarioAuthoredFromTheVmtkAortaValidatesAndRunsHeadless) {
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta.mha");
  const std::filesystem::path dir = test::scratch_dir();
  const std::filesystem::path sc = dir / "aorta-iliac";
  auto r = run_vasculab("scenario new --recipe cta-vesselness-fastmarch --image " + shell_quote((test::data_dir() / "vmtk-aorta" / "aorta.mha").string()) +
                        " --access aortic_inlet=-219.5,-303,25.3 --target right_iliac=-230.6,-117.4,25.4 --instrument glidewire-035-angled:wire"
                        " --id aorta-iliac -o " + shell_quote(sc.string()) + " --cache " + shell_quote(cache(dir)));
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  r = run_vasculab("scenario validate " + shell_quote(sc.string()) + " --cache " + shell_quote(cache(dir)));
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  const std::filesystem::path push = dir / "push.json";
  std::ofstream(push) << R"({"format": "vasculab-session-script", "format_version": 1, "steps": [
    {"move": {"wire": {"speed_mm_per_s": 30}}, "fluoro": true, "until": {"any": [{"reached": "right_iliac"}, {"after_s": 8}]}, "timeout_s": 10}]})";
  r = run_vasculab("run " + shell_quote(sc.string()) + " --headless --no-db --script " + shell_quote(push.string()) + " --frames " +
                   shell_quote((dir / "frames").string()) + " --fps 2 --cache " + shell_quote(cache(dir)) + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_FALSE(j["script_failed"].get<bool>());
  EXPECT_EQ(j["metrics"]["solver_failures"], 0);
  EXPECT_GE(j["frames_written"].get<int>(), 3);
  std::printf("aorta scenario: %s, right iliac %s at %.2f s\n", j["stopped_because"].get<std::string>().c_str(),
              j["targets"][0]["reached"].get<bool>() ? "reached" : "not reached", j["time_s"].get<double>());
}

}  // namespace
}  // namespace vasculab

namespace vasculab {
namespace {

// without --headless the session runs in real time in a window showing its fluoroscopy (here on a
// private Xvfb)
TEST(CliSession, AWindowedRunShowsTheLiveFluoroscopy) {
  const std::filesystem::path dir = test::scratch_dir();
  const char* had = std::getenv("DISPLAY");
  const std::string saved = had ? had : "";
  unsetenv("DISPLAY");
  test::CommandResult r;
  {
    std::optional<PrivateDisplay> x;
    try {
      x.emplace("window test");
    } catch (const RuntimeError& e) {
      if (had) setenv("DISPLAY", saved.c_str(), 1);
      GTEST_SKIP() << e.what();
    }
    r = run_vasculab("run " + shell_quote(scenario()) + " --script " + shell_quote(script()) + " --duration 1.5 --no-db --cache " +
                     shell_quote(cache(dir)) + " --json");
  }
  if (had) setenv("DISPLAY", saved.c_str(), 1);
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["stopped_because"], "duration");
  EXPECT_GT(j["wall_s"].get<double>(), 1.4);  // real time for a person watching
  // 15 pulses a second with the pedal down from the start: about 22 frames shown
  EXPECT_GE(j["window_frames_shown"].get<int>(), 15);
}

}  // namespace
}  // namespace vasculab
