// The device base (device.cpp): exactly one press and one release event per button edge, channel
// added/removed events, one event per fault, the queue's capacity, the names.
#include "vasculab/haptics/device.h"

#include <gtest/gtest.h>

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
