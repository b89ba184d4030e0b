// Keys and sticks to insertion and roll: speeds integrate exactly, channels stay apart, stale or
// broken samples move nothing.
#include "vasculab/haptics/manual_input.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "malloc_count.h"
#include "vasculab/common/error.h"

namespace vasculab {
namespace {

// holds `c` (re-sampled every ms) from t0 for `ms` milliseconds of 1 kHz polls
DeviceReading hold(const ManualMapping& m, ManualControls c, ManualState& s, int64_t t0_us, int ms) {
  DeviceReading r;
  for (int i = 0; i <= ms; ++i) {
    const int64_t t = t0_us + 1000 * i;
    c.sampled_us = t;
    advance_manual(m, c, t, s, r);
  }
  return r;
}

TEST(ManualInput, AHeldKeyAdvancesTheActiveChannelAtItsSpeed) {
  ManualMapping m;  // 20 mm/s, pi rad/s
  KeyboardKeys k;
  k.up = true;
  k.right = true;
  ManualState s;
  const DeviceReading r = hold(m, keyboard_controls(k, 0, m), s, 5000, 500);
  EXPECT_NEAR(r.channel[0].depth_mm, 0.5 * 20.0, 1e-9);
  EXPECT_NEAR(r.channel[0].roll_rad, 0.5 * 3.14159, 1e-9);
  EXPECT_EQ(r.channel[1].depth_mm, 0.0);
  EXPECT_TRUE(r.channel[0].present && r.channel[1].present);
  EXPECT_FALSE(r.channel[2].present);
  EXPECT_TRUE(r.homed && r.deadman);
}

TEST(ManualInput, ShiftIsFastAndOppositeKeysCancel) {
  ManualMapping m;
  KeyboardKeys k;
  k.up = k.shift = k.left = true;
  ManualState s;
  DeviceReading r = hold(m, keyboard_controls(k, 0, m), s, 0, 100);
  EXPECT_NEAR(r.channel[0].depth_mm, 3.0 * 20.0 * 0.1, 1e-9);
  EXPECT_NEAR(r.channel[0].roll_rad, -3.0 * 3.14159 * 0.1, 1e-9);
  KeyboardKeys both;
  both.up = both.down = both.left = both.right = true;
  const ManualControls c = keyboard_controls(both, 0, m);
  EXPECT_EQ(c.insert, 0.0);
  EXPECT_EQ(c.roll, 0.0);
}

TEST(ManualInput, DigitsPickTheChannelThatMovesAndTheOthersStay) {
  ManualMapping m;
  ManualState s;
  KeyboardKeys k;
  k.up = true;
  DeviceReading r = hold(m, keyboard_controls(k, 0, m), s, 0, 100);  // channel 0: 2 mm
  KeyboardKeys pick;
  pick.digit[1] = true;
  const ManualControls picked = keyboard_controls(pick, 0, m);
  EXPECT_EQ(picked.active_channel, 1);
  EXPECT_EQ(picked.insert, 0.0);
  // the next samples keep channel 1 without the digit held
  const ManualControls c = keyboard_controls(k, picked.active_channel, m);
  EXPECT_EQ(c.active_channel, 1);
  r = hold(m, c, s, 100000, 50);
  EXPECT_NEAR(r.channel[0].depth_mm, 2.0, 1e-9);
  EXPECT_NEAR(r.channel[1].depth_mm, 20.0 * 0.05, 1e-9);
  // a third channel does not exist with two: digit 3 is ignored
  KeyboardKeys three;
  three.digit[2] = true;
  EXPECT_EQ(keyboard_controls(three, 1, m).active_channel, 1);
}

TEST(ManualInput, DepthsStayBetweenTheSheathAndTheLimit) {
  ManualMapping m;
  m.max_depth_mm = 5.0;
  KeyboardKeys down;
  down.down = true;
  ManualState s;
  DeviceReading r = hold(m, keyboard_controls(down, 0, m), s, 0, 200);
  EXPECT_EQ(r.channel[0].depth_mm, 0.0);
  KeyboardKeys up;
  up.up = true;
  r = hold(m, keyboard_controls(up, 0, m), s, 201000, 1000);
  EXPECT_EQ(r.channel[0].depth_mm, 5.0);
}

TEST(ManualInput, ButtonsPedalsAndInjection) {
  ManualMapping m;
  KeyboardKeys k;
  k.space = k.f = k.i = true;
  ManualState s;
  const DeviceReading r = hold(m, keyboard_controls(k, 0, m), s, 0, 1000);
  EXPECT_EQ(r.buttons, 1u);
  EXPECT_EQ(r.pedals, 1u);
  EXPECT_NEAR(r.syringe_ml, 3.0, 1e-9);  // 3 ml/s for 1 s
  KeyboardKeys k2;
  k2.enter = k2.c = true;
  const ManualControls c = keyboard_controls(k2, 0, m);
  EXPECT_EQ(c.buttons, 2u);
  EXPECT_EQ(c.pedals, 2u);
}

TEST(ManualInput, AStaleOrBrokenSampleMovesNothing) {
  ManualMapping m;
  KeyboardKeys k;
  k.up = k.space = true;
  ManualControls c = keyboard_controls(k, 0, m);
  c.sampled_us = 0;
  ManualState s;
  DeviceReading r;
  advance_manual(m, c, 0, s, r);
  advance_manual(m, c, m.stale_us, s, r);  // just fresh: moves for the (capped) step
  const double moved = r.channel[0].depth_mm;
  EXPECT_NEAR(moved, 20.0 * 1e-6 * static_cast<double>(m.max_step_us), 1e-9);
  advance_manual(m, c, m.stale_us + 1000, s, r);  // the main thread stopped sampling
  EXPECT_EQ(r.channel[0].depth_mm, moved);
  EXPECT_EQ(r.buttons, 0u);
  EXPECT_FALSE(r.deadman);
  // nothing sampled yet
  ManualState s2;
  advance_manual(m, ManualControls{}, 0, s2, r);
  advance_manual(m, ManualControls{}, 1000, s2, r);
  EXPECT_FALSE(r.deadman);
  // a non-finite speed
  ManualControls bad;
  bad.insert = std::numeric_limits<double>::quiet_NaN();
  bad.roll = std::numeric_limits<double>::infinity();
  ManualState s3;
  bad.sampled_us = 0;
  advance_manual(m, bad, 0, s3, r);
  bad.sampled_us = 1000;
  advance_manual(m, bad, 1000, s3, r);
  EXPECT_EQ(r.channel[0].depth_mm, 0.0);
  EXPECT_EQ(r.channel[0].roll_rad, 0.0);
}

TEST(ManualInput, ALongGapBetweenPollsIsCapped) {
  ManualMapping m;
  KeyboardKeys k;
  k.up = true;
  ManualControls c = keyboard_controls(k, 0, m);
  ManualState s;
  DeviceReading r;
  c.sampled_us = 0;
  advance_manual(m, c, 0, s, r);
  c.sampled_us = 1000000;
  advance_manual(m, c, 1000000, s, r);  // the loop stalled for a second
  EXPECT_NEAR(r.channel[0].depth_mm, 20.0 * 0.05, 1e-9);
}

TEST(ManualInput, DeadZoneIsContinuousAndReachesFullDeflection) {
  EXPECT_EQ(apply_deadzone(0.1, 0.15), 0.0);
  EXPECT_EQ(apply_deadzone(-0.15, 0.15), 0.0);
  EXPECT_NEAR(apply_deadzone(0.575, 0.15), 0.5, 1e-12);
  EXPECT_NEAR(apply_deadzone(-1.0, 0.15), -1.0, 1e-12);
  EXPECT_EQ(apply_deadzone(1.2, 0.15), 1.0);
  EXPECT_EQ(apply_deadzone(std::numeric_limits<double>::quiet_NaN(), 0.15), 0.0);
}

TEST(ManualInput, GamepadSticksTriggersAndChannelEdges) {
  ManualMapping m;
  m.channels = 3;
  GamepadSnapshot rest, pad;
  pad.axes[1] = -1.f;   // left stick fully up
  pad.axes[2] = 0.575f;  // right stick half right past the dead zone
  pad.axes[5] = 1.f;    // right trigger fully pulled
  pad.buttons[0] = pad.buttons[2] = true;  // A, X
  ManualControls c = gamepad_controls(pad, rest, 0, m);
  EXPECT_NEAR(c.insert, 1.0, 1e-12);
  EXPECT_NEAR(c.roll, 0.5, 1e-6);
  EXPECT_NEAR(c.inject, 1.0, 1e-12);
  EXPECT_EQ(c.buttons, 1u);
  EXPECT_EQ(c.pedals, 1u);
  EXPECT_EQ(gamepad_controls(rest, rest, 0, m).inject, 0.0);  // a released trigger rests at -1
  // RB: one step per press, not per sample held
  GamepadSnapshot rb = rest;
  rb.buttons[5] = true;
  c = gamepad_controls(rb, rest, 0, m);
  EXPECT_EQ(c.active_channel, 1);
  c = gamepad_controls(rb, rb, c.active_channel, m);
  EXPECT_EQ(c.active_channel, 1);
  // LB from channel 0 wraps to the last
  GamepadSnapshot lb = rest;
  lb.buttons[4] = true;
  EXPECT_EQ(gamepad_controls(lb, rest, 0, m).active_channel, 2);
}

TEST(ManualInput, BadMappingsNameTheField) {
  auto expect = [](ManualMapping m, const std::string& field) {
    try {
      check_manual_mapping(m, "keyboard");
      ADD_FAILURE() << "accepted a bad " << field;
    } catch (const InputError& e) {
      EXPECT_EQ(e.subject(), "keyboard." + field) << e.what();
      EXPECT_NE(std::string(e.what()).find("accepted"), std::string::npos) << e.what();
    }
  };
  ManualMapping m;
  m.channels = 4;
  expect(m, "channels");
  m = {};
  m.insert_mm_per_s = 0.0;
  expect(m, "insert_mm_per_s");
  m = {};
  m.deadzone = 0.95;
  expect(m, "deadzone");
  m = {};
  m.fast_factor = 0.5;
  expect(m, "fast_factor");
  EXPECT_NO_THROW(check_manual_mapping(ManualMapping{}, "keyboard"));
}

TEST(ManualInput, AdvancingAllocatesNothing) {
  if (!test::malloc_counting_available()) GTEST_SKIP() << "allocation counting is off under sanitizers";
  ManualMapping m;
  KeyboardKeys k;
  k.up = true;
  ManualControls c = keyboard_controls(k, 0, m);
  ManualState s;
  DeviceReading r;
  test::start_counting_mallocs();
  for (int i = 0; i < 1000; ++i) {
    c.sampled_us = 1000 * i;
    advance_manual(m, c, 1000 * i, s, r);
  }
  EXPECT_EQ(test::stop_counting_mallocs(), 0);
}

}  // namespace
}  // namespace vasculab
