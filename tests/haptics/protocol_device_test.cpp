// The protocol device (protocol_device.cpp) over the emulator behind the mock transport, with an
// injected clock: homing to Ready, forces reaching the motors only when enabled, an unplug
// mid-stream (Disconnected, one event, no force; the re-plug needs homing again), garbled reports
// and a stalled stream faulting it, and the stream's return (Ready again while the device kept its homing).
#include "vasculab/haptics/protocol_device.h"

#include <gtest/gtest.h>

#include "vasculab/devices/emulator.h"
#include "vasculab/devices/replay_transport.h"

#include <cstdio>
#include <vector>

namespace vasculab {
namespace {

struct Rig {
  int64_t t = 1000000;
  DeviceEmulator emu;
  MockTransport* mock = nullptr;
  std::unique_ptr<ProtocolDevice> dev;
  Rig() : emu(options(&t)) {
    auto m = std::make_unique<MockTransport>();
    mock = m.get();
    mock->set_device(&emu);
    DeviceCapabilities caps;
    caps.kind = "emulator";
    caps.channels = 2;
    dev = std::make_unique<ProtocolDevice>(std::move(m), caps);
  }
  static EmulatorOptions options(int64_t* t) {
    EmulatorOptions o;
    o.clock_us = [t] { return *t; };
    return o;
  }
  bool poll() {
    DeviceReading r;
    const bool got = dev->poll(t, r);
    t += 1000;
    return got;
  }
  std::string events() {
    std::string s;
    DeviceEvent e;
    while (dev->next_event(e)) s += std::string(to_string(e.kind)) + ",";
    return s;
  }
  void ready() {
    ASSERT_TRUE(dev->connect());
    EXPECT_EQ(dev->state(), DeviceState::kHoming);
    for (int i = 0; i < 250; ++i) poll();
    ASSERT_EQ(dev->state(), DeviceState::kReady);
    ASSERT_TRUE(dev->enable_forces(true));
  }
  void push(double f) {
    DeviceCommand c;
    c.enable = true;
    c.force_N[0] = f;
    dev->submit(c);
  }
};

TEST(ProtocolDevice, HomesToReadyAndRendersForcesOnlyWhenEnabled) {
  Rig rig;
  ASSERT_TRUE(rig.dev->connect());
  rig.push(1.0);
  EXPECT_EQ(rig.emu.motor_force_N(0), 0.0);  // homing: the command goes out disabled
  for (int i = 0; i < 150; ++i) rig.poll();
  EXPECT_EQ(rig.dev->state(), DeviceState::kHoming);  // 200 ms
  for (int i = 0; i < 100; ++i) rig.poll();
  EXPECT_EQ(rig.dev->state(), DeviceState::kReady);
  ASSERT_TRUE(rig.dev->enable_forces(true));
  rig.push(1.0);
  EXPECT_EQ(rig.emu.motor_force_N(0), 1.0);
  rig.dev->close();
  EXPECT_EQ(rig.emu.motor_force_N(0), 0.0);  // close sends zero force
  rig.dev->close();                          // twice: safe
  EXPECT_EQ(rig.dev->state(), DeviceState::kDisconnected);
}

TEST(ProtocolDevice, AnUnplugIsOneEventAndNoForceAndTheReplugNeedsHomingAgain) {
  Rig rig;
  rig.ready();
  rig.push(1.0);
  rig.events();
  rig.mock->unplug();
  EXPECT_FALSE(rig.poll());
  EXPECT_EQ(rig.dev->state(), DeviceState::kDisconnected);
  DeviceCommand c;
  c.enable = true;
  c.force_N[0] = 1.0;
  EXPECT_FALSE(rig.dev->submit(c));
  for (int i = 0; i < 50; ++i) rig.poll();  // still unplugged: no more events
  EXPECT_EQ(rig.events(), "unplugged,");
  rig.emu.power_cycle();  // the device lost power with its cable
  rig.mock->replug();
  for (int i = 0; i < 120; ++i) rig.poll();  // a re-open within 100 ms
  EXPECT_EQ(rig.events(), "plugged,");
  EXPECT_EQ(rig.dev->state(), DeviceState::kHoming);
  EXPECT_FALSE(rig.dev->enable_forces(true));
  for (int i = 0; i < 250; ++i) rig.poll();
  EXPECT_EQ(rig.dev->state(), DeviceState::kReady);
}

TEST(ProtocolDevice, GarbledReportsAndAStalledStreamFaultItUntilTheStreamReturns) {
  Rig rig;
  rig.ready();
  rig.mock->corrupt_next(3);
  for (int i = 0; i < 3; ++i) EXPECT_FALSE(rig.poll());
  EXPECT_EQ(rig.dev->state(), DeviceState::kFaulted);
  EXPECT_EQ(rig.dev->fault(), DeviceFault::kBadReport);
  EXPECT_EQ(rig.dev->bad_reports(), 3);
  EXPECT_TRUE(rig.poll());  // good reports again, the device still homed: Ready (forces through the gate)
  EXPECT_EQ(rig.dev->state(), DeviceState::kReady);
  rig.mock->set_stalled(true);
  for (int i = 0; i < 19; ++i) rig.poll();
  EXPECT_EQ(rig.dev->state(), DeviceState::kReady);
  rig.poll();  // the 20th poll without a report
  EXPECT_EQ(rig.dev->state(), DeviceState::kFaulted);
  EXPECT_EQ(rig.dev->fault(), DeviceFault::kTimeout);
  EXPECT_EQ(rig.events(), "faulted,faulted,");
}

// a session recorded through a RecordingTransport plays back through a ReplayTransport as the same
// readings at the same times, the replay Ready from its reports' homed flag, and its end is final
TEST(ProtocolDevice, ARecordedSessionReplaysTheSameReadings) {
  const std::string path = ::testing::TempDir() + "/vasculab_protocol_device.vdr";
  int64_t t = 0;
  auto clock = [&t] { return t; };
  std::vector<double> recorded;
  {
    EmulatorOptions eo;
    eo.clock_us = clock;
    DeviceEmulator emu(eo);
    auto mock = std::make_unique<MockTransport>();
    mock->set_device(&emu);
    ProtocolDevice dev(std::make_unique<RecordingTransport>(std::move(mock), path, clock), DeviceCapabilities{});
    ASSERT_TRUE(dev.connect());
    for (int i = 0; i < 400; ++i, t += 1000) {
      DeviceReading r;
      if (dev.poll(t, r) && r.homed) recorded.push_back(r.channel[0].depth_mm);
    }
    dev.close();  // commits the record
  }
  ASSERT_GT(recorded.size(), 150u);
  t = 0;
  ProtocolDeviceOptions o;
  o.reconnect = false;
  o.home_on_connect = false;
  DeviceCapabilities caps;
  caps.channels = 2;
  ProtocolDevice replay(std::make_unique<ReplayTransport>(path, clock), caps, o);
  ASSERT_TRUE(replay.connect());
  std::vector<double> played;
  for (int i = 0; i < 600; ++i, t += 1000) {
    DeviceReading r;
    if (replay.poll(t, r) && r.homed) played.push_back(r.channel[0].depth_mm);
  }
  EXPECT_EQ(played, recorded);
  EXPECT_EQ(replay.state(), DeviceState::kDisconnected);  // the end of the record, not re-opened
  std::remove(path.c_str());
}

}  // namespace
}  // namespace vasculab
