// `vasculab devices` and `vasculab haptics probe` as a user runs them: the built-in devices listed;
// the loop run against a scripted device with a stall and a NaN injected (the exact bounds are
// checked in tests/haptics/runner_test.cpp: here, on a shared machine, loosely); refusals.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include <optional>

#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/common/private_display.h"

namespace vasculab {
namespace {

using vasculab::test::run_vasculab;

TEST(CliDevices, ListsTheBuiltInDevices) {
  auto r = run_vasculab("devices --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_TRUE(j["devices"].is_array());
  bool null = false, script = false;
  for (const auto& d : j["devices"]) {
    null = null || d["spec"] == "null";
    script = script || d["spec"] == "script:FILE";
    EXPECT_TRUE(d["capabilities"].contains("channels"));
  }
  EXPECT_TRUE(null);
  EXPECT_TRUE(script);
  bool emulator = false;
  for (const auto& d : j["devices"])
    if (d["spec"] == "emulator") {
      emulator = true;
      EXPECT_EQ(d["capabilities"]["channels"], 2);
      EXPECT_TRUE(d["capabilities"]["force_feedback"].get<bool>());
    }
  EXPECT_TRUE(emulator);
  bool keyboard = false;
  for (const auto& d : j["devices"]) keyboard = keyboard || d["spec"] == "keyboard";
  EXPECT_TRUE(keyboard);
  r = run_vasculab("devices");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("null"), std::string::npos) << r.out;
}


// the keyboard is input only: the probe runs its loop, the keys sampled on the main thread, and
// renders nothing. Without a display it fails (exit 1) saying why.
TEST(CliHapticsProbe, TheKeyboardRunsWithADisplayAndSaysWhyNotWithout) {
  const char* had = std::getenv("DISPLAY");
  const std::string saved = had ? had : "";
  unsetenv("DISPLAY");
  auto r = run_vasculab("haptics probe --device keyboard --seconds 0.2 --json");
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.err.find("need an X display"), std::string::npos) << r.err;
  {
    std::optional<PrivateDisplay> x;
    try {
      x.emplace("probe test");
    } catch (const RuntimeError& e) {
      if (had) setenv("DISPLAY", saved.c_str(), 1);
      GTEST_SKIP() << e.what();
    }
    r = run_vasculab("haptics probe --device keyboard --seconds 0.3 --json");
  }
  if (had) setenv("DISPLAY", saved.c_str(), 1);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["capabilities"]["kind"], "keyboard");
  EXPECT_FALSE(j["capabilities"]["force_feedback"].get<bool>());
  EXPECT_GT(j["rate_hz"].get<double>(), 900.0);
  EXPECT_EQ(j["max_force_N"].get<double>(), 0.0);  // nothing pressed: the spring stays relaxed
}

std::string push_script() {
  const std::string path = ::testing::TempDir() + "/vasculab_probe_push.json";
  std::ofstream f(path);
  f << R"({"format": "vasculab-device-script", "format_version": 1,
           "channels": [{"keys": [{"t_s": 0, "depth_mm": 0}, {"t_s": 10, "depth_mm": 100}]}]})";
  return path;
}

TEST(CliHapticsProbe, AStallAndANanReachZeroForce) {
  const std::string script = push_script();
  auto r = run_vasculab("haptics probe --device script:" + script + " --seconds 1.2 --inject stall@1 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_GT(j["rate_hz"].get<double>(), 900.0);
  EXPECT_GT(j["max_force_N"].get<double>(), 1.0);  // 0.2 N/mm x ~10 mm before the stall
  ASSERT_FALSE(j["injected"]["fault_to_zero_force_ms"].is_null()) << r.out;
  EXPECT_GT(j["injected"]["fault_to_zero_force_ms"].get<double>(), 40.0);  // a model 50 ms old is fresh
  EXPECT_LT(j["injected"]["fault_to_zero_force_ms"].get<double>(), 100.0);
  r = run_vasculab("haptics probe --device script:" + script + " --seconds 1 --inject nan@0.8:0.1 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = nlohmann::json::parse(r.out);
  EXPECT_LT(j["injected"]["fault_to_zero_force_ms"].get<double>(), 20.0);
  EXPECT_GT(j["faults"]["nan"].get<int>(), 0);
  std::remove(script.c_str());
}

TEST(CliHapticsProbe, BadInjectionsAndDevicesAreRefusedByName) {
  auto r = run_vasculab("haptics probe --device null --seconds 1 --inject boom@0.5");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--inject"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("stall, nan, unplug or garbage"), std::string::npos) << r.err;
  r = run_vasculab("haptics probe --device null --seconds 1 --inject stall@5");
  EXPECT_EQ(r.exit_code, 2);
  r = run_vasculab("haptics probe --device null --seconds 1 --inject unplug@0.5");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("only the emulator"), std::string::npos) << r.err;
  r = run_vasculab("haptics probe --device teleport --seconds 1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--device"), std::string::npos) << r.err;
}

TEST(CliHapticsProbe, TheEmulatorUnpluggedOrGarbledReachesZeroForce) {
  auto r = run_vasculab("haptics probe --device emulator --seconds 1.5 --inject unplug@1:0.3 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_GT(j["max_force_N"].get<double>(), 0.5);  // the hand moves the instruments against the spring
  ASSERT_FALSE(j["injected"]["fault_to_zero_force_ms"].is_null()) << r.out;
  EXPECT_LT(j["injected"]["fault_to_zero_force_ms"].get<double>(), 20.0);
  EXPECT_GT(j["faults"]["device_fault_ticks"].get<int>(), 100);  // unplugged for 0.3 s
  r = run_vasculab("haptics probe --device emulator --seconds 1.3 --inject garbage@1:0.1 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = nlohmann::json::parse(r.out);
  EXPECT_LT(j["injected"]["fault_to_zero_force_ms"].get<double>(), 30.0);
}

TEST(CliHapticsProbe, ARecordedRunReplaysAndRecordingNeedsATransport) {
  const std::string vdr = ::testing::TempDir() + "/vasculab_probe_run.vdr";
  auto r = run_vasculab("haptics probe --device emulator --seconds 0.8 --record " + vdr + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = run_vasculab("haptics probe --device replay:" + vdr + " --seconds 0.8 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_GT(j["max_force_N"].get<double>(), 0.1);  // the recorded hand's motion against the spring
  std::remove(vdr.c_str());
  r = run_vasculab("haptics probe --device null --seconds 0.5 --record " + vdr);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--record"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace vasculab
