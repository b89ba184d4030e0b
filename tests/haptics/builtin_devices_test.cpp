// The devices without hardware (builtin_devices.cpp): the script format's refusals by field, its
// timeline against hand-computed interpolation, button edges, the lifecycle (no forces before
// homing, zero force on close, close twice), the registry.
#include "vasculab/haptics/builtin_devices.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <string>

#include "vasculab/common/error.h"

namespace vasculab {
namespace {

const char* kScript = R"({"format": "vasculab-device-script", "format_version": 1,
  "channels": [{"keys": [{"t_s": 0.0, "depth_mm": 0.0, "roll_rad": 0.0}, {"t_s": 2.0, "depth_mm": 20.0, "roll_rad": 1.0},
                         {"t_s": 3.0, "depth_mm": 10.0}]},
               {"keys": [{"t_s": 1.0, "depth_mm": 5.0}]}],
  "buttons": [{"t_s": 1.5, "button": 3, "down": false}, {"t_s": 0.5, "button": 3, "down": true}]})";

std::string refusal(const std::string& text) {
  try {
    parse_device_script(text, "s.json");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(ScriptDevice, FollowsItsTimelineLinearlyBetweenKeys) {
  auto d = make_script_device(parse_device_script(kScript, "s.json"), "s.json");
  EXPECT_EQ(d->capabilities().channels, 2);
  EXPECT_EQ(d->capabilities().buttons, 4);
  ASSERT_TRUE(d->connect());
  ASSERT_TRUE(d->home());
  DeviceReading r;
  const int64_t t0 = 5000000;
  ASSERT_TRUE(d->poll(t0, r));  // the clock starts here; homing completes
  EXPECT_EQ(d->state(), DeviceState::kReady);
  EXPECT_TRUE(r.homed);
  EXPECT_TRUE(r.channel[0].present);
  EXPECT_FALSE(r.channel[1].present);  // from t = 1 s
  d->poll(t0 + 500000, r);             // t = 0.5 s: a quarter of the first interval
  EXPECT_DOUBLE_EQ(r.channel[0].depth_mm, 5.0);
  EXPECT_DOUBLE_EQ(r.channel[0].roll_rad, 0.25);
  EXPECT_EQ(r.buttons, 1u << 3);
  d->poll(t0 + 2500000, r);            // t = 2.5 s: half way from (20, 1) to (10, 1: roll kept)
  EXPECT_DOUBLE_EQ(r.channel[0].depth_mm, 15.0);
  EXPECT_DOUBLE_EQ(r.channel[0].roll_rad, 1.0);
  EXPECT_TRUE(r.channel[1].present);
  EXPECT_DOUBLE_EQ(r.channel[1].depth_mm, 5.0);
  EXPECT_EQ(r.buttons, 0u);
  d->poll(t0 + 9000000, r);            // after the last key: its values
  EXPECT_DOUBLE_EQ(r.channel[0].depth_mm, 10.0);
  // events: button 3 down at 0.5 s, channel 1 in at 2.5 s (the first poll after 1 s), button 3 up
  std::string got;
  DeviceEvent e;
  while (d->next_event(e)) got += std::string(to_string(e.kind)) + " " + std::to_string(e.index) + ",";
  EXPECT_EQ(got, "button-pressed 3,button-released 3,channel-added 1,");
}

TEST(ScriptDevice, NoForcesBeforeHomingAndZeroForceOnClose) {
  auto d = make_script_device(parse_device_script(kScript, "s.json"), "s.json");
  EXPECT_FALSE(d->enable_forces(true));  // disconnected
  d->connect();
  EXPECT_FALSE(d->enable_forces(true));  // connected, not homed
  d->home();
  DeviceReading r;
  d->poll(0, r);
  EXPECT_TRUE(d->enable_forces(true));
  EXPECT_EQ(d->state(), DeviceState::kEnabled);
  d->close();
  d->close();  // twice: safe
  EXPECT_EQ(d->state(), DeviceState::kDisconnected);
  EXPECT_FALSE(d->poll(1000, r));
}

TEST(ScriptDevice, BadScriptsAreRefusedByField) {
  EXPECT_NE(refusal("{").find("not valid JSON"), std::string::npos);
  EXPECT_NE(refusal(R"({"format": "x", "format_version": 1, "channels": []})").find("format"), std::string::npos);
  EXPECT_NE(refusal(R"({"format": "vasculab-device-script", "format_version": 2, "channels": []})").find("format_version: is 2"), std::string::npos);
  const std::string m = refusal(R"({"format": "vasculab-device-script", "format_version": 1,
      "channels": [{"keys": [{"t_s": 1.0, "depth_mm": 0}, {"t_s": 0.5, "depth_mm": 1}]}]})");
  EXPECT_NE(m.find("s.json: channels[0].keys[1].t_s"), std::string::npos) << m;
  EXPECT_NE(m.find("increasing"), std::string::npos) << m;
  EXPECT_NE(refusal(R"({"format": "vasculab-device-script", "format_version": 1, "channels": [{"keys": [{"t_s": 0}]}]})")
                .find("channels[0].keys[0].depth_mm: missing"),
            std::string::npos);
  EXPECT_NE(refusal(R"({"format": "vasculab-device-script", "format_version": 1, "channels": [],
      "buttons": [{"t_s": 0, "button": 40, "down": true}]})").find("buttons[0].button: is 40; accepted: an integer 0..31"),
            std::string::npos);
  EXPECT_NE(refusal(R"({"format": "vasculab-device-script", "format_version": 1,
      "channels": [{"keys": [{"t_s": 0, "depth_mm": 0}]}, {"keys": [{"t_s": 0, "depth_mm": 0}]},
                   {"keys": [{"t_s": 0, "depth_mm": 0}]}, {"keys": [{"t_s": 0, "depth_mm": 0}]}]})").find("at most 3"),
            std::string::npos);
}

TEST(DeviceRegistry, OpensByNameAndRefusesUnknownNames) {
  auto n = open_device("null");
  EXPECT_EQ(n->capabilities().kind, "null");
  EXPECT_TRUE(n->connect());
  const std::string path = ::testing::TempDir() + "/vasculab_script_test.json";
  {
    std::ofstream f(path);
    f << kScript;
  }
  auto s = open_device("script:" + path);
  EXPECT_EQ(s->capabilities().channels, 2);
  std::remove(path.c_str());
  try {
    open_device("warp-drive");
    ADD_FAILURE() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "--device");
    EXPECT_NE(std::string(e.what()).find("accepted: null, mock, emulator, script:FILE, replay:FILE, keyboard, gamepad[:N], hid:VID:PID[:SERIAL], usb:VID:PID"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(open_device("script:/nonexistent/x.json"), InputError);
  const auto listed = list_devices();
  ASSERT_GE(listed.size(), 2u);
  EXPECT_EQ(listed[0].spec, "null");
}

TEST(DeviceRegistry, TheEmulatorAndTheHardwareSpecs) {
  auto e = open_device("emulator");
  EXPECT_EQ(e->capabilities().kind, "emulator");
  EXPECT_EQ(e->capabilities().channels, 2);
  ASSERT_TRUE(e->connect());
  EXPECT_EQ(e->state(), DeviceState::kHoming);  // homing is asked for on connect
  auto m = open_device("mock");
  ASSERT_TRUE(m->connect());
  DeviceReading r1, r2;
  for (int i = 0; i < 300; ++i) m->poll(1000 * i, i < 150 ? r1 : r2);  // held still: the same depth throughout
  EXPECT_EQ(r1.channel[0].depth_mm, r2.channel[0].depth_mm);
  EXPECT_THROW(open_device("hid:zz"), InputError);
  EXPECT_THROW(open_device("usb:"), InputError);
  // a well-formed selector for a device that is not there: it opens nothing, and says so by failing to connect
  auto h = open_device("hid:dead:beef");
  EXPECT_EQ(h->capabilities().kind, "hid");
  EXPECT_FALSE(h->connect());
  EXPECT_EQ(h->state(), DeviceState::kDisconnected);
  h->close();
}

}  // namespace
}  // namespace vasculab
