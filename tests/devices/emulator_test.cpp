// The software device (emulator.cpp) through the mock transport with an injected clock: valid
// reports with the hand's motion, homing on the command report, forces only once homed and
// enabled and clipped to the motors' limit, its own watchdog, clear fault.
#include "vasculab/devices/emulator.h"

#include <gtest/gtest.h>

#include <cmath>

namespace vasculab {
namespace {

using protocol::DecodeStatus;

struct Rig {
  int64_t t = 0;
  DeviceEmulator emu;
  MockTransport mock;
  Rig() : emu(options(&t)) {
    mock.set_device(&emu);
    mock.open();
  }
  static EmulatorOptions options(int64_t* t) {
    EmulatorOptions o;
    o.clock_us = [t] { return *t; };
    return o;
  }
  protocol::InputReport read() {
    uint8_t b[64];
    size_t n = 0;
    EXPECT_EQ(mock.read(b, sizeof b, n, 0), TransportStatus::kOk);
    protocol::InputReport r;
    EXPECT_EQ(protocol::decode_input(b, n, r), DecodeStatus::kOk);
    return r;
  }
  void command(protocol::Command c) {
    uint8_t b[protocol::kCommandReportSize];
    protocol::encode_command(c, b);
    EXPECT_EQ(mock.set_feature(b, sizeof b), TransportStatus::kOk);
  }
  void force(double f, bool enable = true) {
    protocol::OutputReport o;
    o.enable = enable;
    o.channels[0].force_N = f;
    o.watchdog_ms = 50;
    uint8_t b[protocol::kOutputReportSize];
    ASSERT_EQ(protocol::encode_output(o, b), DecodeStatus::kOk);
    EXPECT_EQ(mock.write(b, sizeof b), TransportStatus::kOk);
  }
};

TEST(DeviceEmulator, ReportsTheHandsMotionAndHomesOnCommand) {
  Rig rig;
  protocol::InputReport r = rig.read();
  EXPECT_FALSE(r.homed);
  EXPECT_TRUE(r.channels[0].present);
  EXPECT_TRUE(r.channels[1].present);
  EXPECT_FALSE(r.channels[2].present);
  EXPECT_NEAR(r.channels[0].depth_mm, 40.0, 1e-3);  // sin(0) = 0
  rig.t = 500000;  // a quarter period of the 0.5 Hz hand: depth0 + amplitude
  r = rig.read();
  EXPECT_NEAR(r.channels[0].depth_mm, 50.0, 1e-3);
  rig.command(protocol::Command::kHome);
  rig.t += 100000;
  EXPECT_FALSE(rig.read().homed);  // homing takes 200 ms
  rig.t += 100000;
  EXPECT_TRUE(rig.read().homed);
}

TEST(DeviceEmulator, RendersForcesOnlyWhenHomedAndEnabledAndClipsThem) {
  Rig rig;
  rig.force(2.0);
  EXPECT_EQ(rig.emu.motor_force_N(0), 0.0);  // not homed
  rig.command(protocol::Command::kHome);
  rig.t += 200000;
  rig.read();
  rig.force(2.0);
  EXPECT_EQ(rig.emu.motor_force_N(0), 2.0);
  rig.force(2.0, false);
  EXPECT_EQ(rig.emu.motor_force_N(0), 0.0);  // disabled
  rig.force(9.0);
  EXPECT_EQ(rig.emu.motor_force_N(0), 4.0);  // the motors' limit
  EXPECT_EQ(rig.emu.outputs_received(), 4);
  uint8_t junk[protocol::kOutputReportSize] = {0x02};
  rig.mock.write(junk, sizeof junk);
  EXPECT_EQ(rig.emu.bad_outputs(), 1);
}

TEST(DeviceEmulator, ItsWatchdogZeroesTheMotorsWhenTheHostFallsSilent) {
  Rig rig;
  rig.command(protocol::Command::kHome);
  rig.t += 200000;
  rig.read();
  rig.force(1.5);  // watchdog 50 ms
  rig.t += 40000;
  EXPECT_EQ(rig.read().fault_cause, protocol::FaultCause::kNone);
  rig.t += 20000;  // 60 ms of silence
  EXPECT_EQ(rig.read().fault_cause, protocol::FaultCause::kWatchdog);
  EXPECT_EQ(rig.emu.motor_force_N(0), 0.0);
  rig.force(1.5);
  EXPECT_EQ(rig.emu.motor_force_N(0), 0.0);  // faulted: no force until cleared
  rig.command(protocol::Command::kClearFault);
  EXPECT_EQ(rig.read().fault_cause, protocol::FaultCause::kNone);
  rig.force(1.5);
  EXPECT_EQ(rig.emu.motor_force_N(0), 1.5);
}

}  // namespace
}  // namespace vasculab
