// One tick of the haptic loop (runner.cpp), ticked by hand at 1 ms with a scripted device pushed
// steadily in: no force before homing and the engage gate; the spring the "simulation" publishes
// rendered; a stalled simulation reaching zero force within 55 ms; a NaN model zeroing the same
// tick; a device that goes away zeroing at once.
#include "vasculab/haptics/runner.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "vasculab/haptics/builtin_devices.h"

#include <atomic>
#include <thread>

namespace vasculab {
namespace {

// one channel pushed in at 10 mm/s from 0 for 10 s
DeviceScript push_script() {
  DeviceScript s;
  s.channels.push_back({ScriptKey{0.0, 0.0, 0.0}, ScriptKey{10.0, 100.0, 0.0}});
  return s;
}

// a spring of k N/mm around depth 0 evaluated where the device is now
LocalForceModel spring(double depth_mm, double k, int64_t now_us) {
  LocalForceModel m;
  m.published_us = now_us;
  m.channels = 1;
  m.channel[0].depth_mm = depth_mm;
  m.channel[0].force_N = -k * depth_mm;
  m.channel[0].stiffness_N_per_mm = k;
  return m;
}

struct Rig {
  std::unique_ptr<HapticDevice> device = make_script_device(push_script(), "push");
  SafetyLimits limits;
  std::unique_ptr<HapticRunner> runner;
  int64_t t = 1000000;
  Rig() {
    limits.passivity_enabled = false;  // a steady push: nothing for it to do, keep the figures exact
    device->connect();
    device->home();
    runner = std::make_unique<HapticRunner>(*device, limits);
  }
  // one tick at t, publishing the spring first when `publish`
  void tick(bool publish, double k = 0.2) {
    DeviceReading r;
    if (publish && runner->latest_reading(r)) runner->publish(spring(r.channel[0].depth_mm, k, t));
    runner->tick(0, t);
    t += 1000;
  }
};

TEST(HapticRunner, RendersThePublishedSpringOnceEngagedAndRampedIn) {
  Rig rig;
  rig.tick(false);  // the first reading: homing completes
  EXPECT_EQ(rig.device->state(), DeviceState::kEnabled);
  // the spring's force grows from 0 as the instrument goes in (10 mm/s x 0.2 N/mm = 2 N/s): it is
  // under the engage threshold at first, so the channel engages and ramps in over 200 ms
  for (int i = 0; i < 1000; ++i) rig.tick(true);
  const RunnerStats& s = rig.runner->stats();
  EXPECT_EQ(s.ticks, 1001);
  EXPECT_EQ(s.readings, 1001);
  // after 1 s at 10 mm/s: 10 mm in, the spring 2 N (the last tick's command, within a tick)
  EXPECT_NEAR(s.max_force_N, 2.0, 0.03);
  EXPECT_EQ(s.safety.nan_count, 0);
  EXPECT_EQ(s.device_faults, 0);
}

TEST(HapticRunner, AStalledSimulationReachesZeroForceWithin55ms) {
  Rig rig;
  rig.tick(false);
  for (int i = 0; i < 1000; ++i) rig.tick(true);
  ASSERT_GT(rig.runner->stats().max_force_N, 1.0);
  const int64_t stall = rig.t;
  rig.runner->mark_fault(stall);
  for (int i = 0; i < 100; ++i) rig.tick(false);  // nothing published any more
  const RunnerStats& s = rig.runner->stats();
  ASSERT_GE(s.zero_force_us, 0);
  EXPECT_LE(s.zero_force_us - stall, 55000);
  EXPECT_GE(s.zero_force_us - stall, 49000);  // a model 50 ms old is still fresh
  EXPECT_GT(s.safety.stale_count, 0);
}

TEST(HapticRunner, ANanModelZeroesTheForceInTheSameTick) {
  Rig rig;
  rig.tick(false);
  for (int i = 0; i < 1000; ++i) rig.tick(true);
  LocalForceModel bad = spring(10.0, 0.2, rig.t);
  bad.channel[0].force_N = std::numeric_limits<double>::quiet_NaN();
  rig.runner->publish(bad);
  rig.runner->mark_fault(rig.t);
  const int64_t at = rig.t;
  rig.tick(false);
  EXPECT_EQ(rig.runner->stats().zero_force_us, at);
  EXPECT_GT(rig.runner->stats().safety.nan_count, 0);
}

TEST(HapticRunner, ADeviceThatGoesAwayGetsZeroForceAtOnce) {
  Rig rig;
  rig.tick(false);
  for (int i = 0; i < 1000; ++i) rig.tick(true);
  rig.device->close();  // as if unplugged: no readings, commands refused
  rig.runner->mark_fault(rig.t);
  const int64_t at = rig.t;
  rig.tick(true);
  rig.tick(true);
  const RunnerStats& s = rig.runner->stats();
  EXPECT_EQ(s.zero_force_us, at);
  EXPECT_EQ(s.device_faults, 2);
  EXPECT_EQ(s.missed_readings, 2);
}

// the real threads: the 1 kHz loop on the emulator and a "simulation" thread publishing a spring at
// 500 Hz for 0.4 s (make tsan runs this under ThreadSanitizer)
TEST(HapticRunner, TheLoopAndASimulationThreadShareOnlyTheLatestValues) {
  EmulatorDevice device;
  ASSERT_TRUE(device.connect());
  SafetyLimits limits;
  HapticRunner runner(device, limits);
  SteadyClock clock;
  LoopOptions o;
  o.realtime_priority = false;
  HapticLoop loop(clock, runner, o);
  loop.start();
  std::atomic<bool> done{false};
  std::thread sim([&] {
    DeviceReading r, start;
    bool have = false;
    while (!done.load()) {
      if (runner.latest_reading(r) && r.homed) {
        if (!have) start = r;
        have = true;
        LocalForceModel m;
        m.published_us = clock.now_us();
        m.channels = 2;
        for (int c = 0; c < 2; ++c) {
          m.channel[c].depth_mm = r.channel[c].depth_mm;
          m.channel[c].force_N = -0.2 * (r.channel[c].depth_mm - start.channel[c].depth_mm);
          m.channel[c].stiffness_N_per_mm = 0.2;
        }
        runner.publish(m);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  done.store(true);
  sim.join();
  loop.stop();
  const RunnerStats& s = runner.stats();
  EXPECT_GT(s.ticks, 100);
  EXPECT_EQ(s.safety.nan_count, 0);
  EXPECT_EQ(s.device_faults, 0);
  EXPECT_GT(s.readings, 100);
  EXPECT_EQ(device.state(), DeviceState::kEnabled);
}

}  // namespace
}  // namespace vasculab
