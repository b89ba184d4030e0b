// The device base (device.cpp): exactly one press and one release event per button edge, channel
// added/removed events, one event per fault, the queue's capacity, the names.
#include "vasculab/haptics/device.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

namespace vasculab {
namespace {

// exposes the base's protected helpers
class Probe final : public HapticDevice {
 public:
  const DeviceCapabilities& capabilities() const override { return caps; }
  bool connect() override { return true; }
  bool home() override { return true; }
  bool enable_forces(bool) override { return true; }
  bool poll(int64_t, DeviceReading&) override { return true; }
  bool submit(const DeviceCommand&) override { return true; }
  void close() override {}
  void reading(uint32_t buttons, bool ch1, int64_t t) {
    DeviceReading r;
    r.buttons = buttons;
    r.channel[1].present = ch1;
    r.time_us = t;
    note_reading(r);
  }
  void raise(DeviceFault f) { set_fault(f, 7); }
  DeviceCapabilities caps;
};

TEST(HapticDevice, OnePressAndOneReleasePerButtonEdge) {
  Probe p;
  p.reading(0, false, 0);           // the first reading raises nothing
  p.reading(0b101, false, 1);       // buttons 0 and 2 down
  p.reading(0b101, false, 2);       // held: nothing
  p.reading(0b100, false, 3);       // 0 up
  p.reading(0b110, true, 4);        // 1 down, channel 1 in
  p.reading(0b000, false, 5);       // 1 and 2 up, channel 1 out
  const std::string want =
      "button-pressed 0 1,button-pressed 2 1,button-released 0 3,button-pressed 1 4,channel-added 1 4,"
      "button-released 1 5,button-released 2 5,channel-removed 1 5,";
  std::string got;
  DeviceEvent e;
  while (p.next_event(e)) got += std::string(to_string(e.kind)) + " " + std::to_string(e.index) + " " + std::to_string(e.time_us) + ",";
  EXPECT_EQ(got, want);
}

TEST(HapticDevice, AFaultRaisesOneEventAndTheQueueDropsBeyondItsCapacity) {
  Probe p;
  p.raise(DeviceFault::kUnplugged);
  p.raise(DeviceFault::kUnplugged);  // the same fault again: no second event
  EXPECT_EQ(p.state(), DeviceState::kFaulted);
  EXPECT_EQ(p.fault(), DeviceFault::kUnplugged);
  DeviceEvent e;
  ASSERT_TRUE(p.next_event(e));
  EXPECT_EQ(e.kind, DeviceEventKind::kFaulted);
  EXPECT_EQ(e.index, static_cast<int>(DeviceFault::kUnplugged));
  EXPECT_FALSE(p.next_event(e));
  p.reading(0, false, 0);
  for (int k = 1; k <= 300; ++k) p.reading(k % 2, false, k);  // 300 edges
  int n = 0;
  while (p.next_event(e)) ++n;
  EXPECT_EQ(n, 256);
  EXPECT_EQ(p.dropped_events(), 44);
}

TEST(HapticDevice, NamesForTheLogs) {
  EXPECT_STREQ(to_string(DeviceState::kHoming), "homing");
  EXPECT_STREQ(to_string(DeviceFault::kStale), "stale");
  EXPECT_STREQ(to_string(DeviceEventKind::kUnplugged), "unplugged");
}

}  // namespace
}  // namespace vasculab

namespace vasculab {
namespace {

TEST(HapticDevice, TimingMeasuresRateJitterAndOverrunsOfTheReadings) {
  Probe p;
  // periods: 1000 us nine times, then one of 3000 us (a late report), then 1000 again
  int64_t t = 5000;
  p.reading(0, false, t);
  for (int i = 0; i < 9; ++i) p.reading(0, false, t += 1000);
  p.reading(0, false, t += 3000);
  p.reading(0, false, t += 1000);
  const DeviceTiming& d = p.timing();
  EXPECT_EQ(d.readings, 12);
  // 11 periods: ten of 1000 and one of 3000
  const double mean = (10 * 1000.0 + 3000.0) / 11.0;
  const double var = (10 * (1000.0 - mean) * (1000.0 - mean) + (3000.0 - mean) * (3000.0 - mean)) / 11.0;
  EXPECT_NEAR(d.period_us_mean, mean, 1e-9);
  EXPECT_NEAR(d.jitter_us_rms, std::sqrt(var), 1e-9);
  EXPECT_EQ(d.period_us_max, 3000);
  EXPECT_EQ(d.overruns, 1);
  EXPECT_NEAR(d.rate_hz, 11.0 / 13000e-6, 1e-6);
}

}  // namespace
}  // namespace vasculab
