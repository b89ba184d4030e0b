// Tests of the per-tick haptic safety chain (haptics/src/safety.cpp): faults, staleness, clamp,
// norm limit, slew limit, homing and the engage gate, channel independence, units, allocations, and
// the passivity observer/controller on a sampled virtual wall.
#include "vasculab/haptics/safety.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "expect_input_error.h"
#include "malloc_count.h"

namespace vasculab {
namespace {

constexpr int64_t kTickUs = 1000;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// limits that leave only the stage under test acting: no engage ramp, no slew, no passivity
SafetyLimits open_limits() {
  SafetyLimits l;
  l.engage_ramp_us = 0;
  l.max_force_rate_N_per_s = 1e9;
  l.max_torque_rate_Nmm_per_s = 1e9;
  l.max_force_norm_N = 100.0;
  l.passivity_enabled = false;
  return l;
}

// a model whose channels all push with force_N (torque_Nmm) at depth 0, roll 0, no stiffness
LocalForceModel constant_model(int64_t published_us, int channels, double force_N, double torque_Nmm = 0.0) {
  LocalForceModel m;
  m.published_us = published_us;
  m.channels = channels;
  for (int c = 0; c < channels; ++c) {
    m.channel[c].force_N = force_N;
    m.channel[c].torque_Nmm = torque_Nmm;
  }
  return m;
}

// a homed sample with the first `channels` channels present, at rest at depth 0, roll 0
DeviceSample homed_sample(int channels) {
  DeviceSample s;
  s.homed = true;
  s.device_ok = true;
  for (int c = 0; c < channels; ++c) s.channel[c].present = true;
  return s;
}

// one tick with a zero model engages every present channel (the gate is open at zero force)
void engage(const SafetyLimits& l, SafetyState& st, int64_t now_us, int channels) {
  const LocalForceModel zero = constant_model(now_us, channels, 0.0);
  const SafetyOutput o = safety_tick(l, st, now_us, &zero, homed_sample(channels));
  for (int c = 0; c < channels; ++c) ASSERT_TRUE(o.engaged[c]);
}

// ---- validation ----

TEST(SafetyLimits, DefaultsAreValid) { EXPECT_NO_THROW(validate_safety_limits(SafetyLimits{})); }

TEST(SafetyLimits, BadFieldsAreNamedWithWhatIsAccepted) {
  SafetyLimits l;
  l.max_force_N[1] = -1.0;
  test::expect_input_error([&] { validate_safety_limits(l); }, "SafetyLimits.max_force_N[1]", "> 0");
  l = SafetyLimits{};
  l.max_force_norm_N = kNaN;
  test::expect_input_error([&] { validate_safety_limits(l); }, "SafetyLimits.max_force_norm_N", "finite");
  l = SafetyLimits{};
  l.stale_ramp_us = 0;
  test::expect_input_error([&] { validate_safety_limits(l); }, "SafetyLimits.stale_ramp_us", "microseconds");
  l = SafetyLimits{};
  l.engage_ramp_us = -5;
  test::expect_input_error([&] { validate_safety_limits(l); }, "SafetyLimits.engage_ramp_us", ">= 0");
  l = SafetyLimits{};
  l.device_damping_Ns_per_mm = -1e-4;
  test::expect_input_error([&] { validate_safety_limits(l); }, "SafetyLimits.device_damping_Ns_per_mm", ">= 0");
}

// ---- faults ----

TEST(Safety, NaNOrInfInTheModelZeroesTheForceOnTheSameTick) {
  const SafetyLimits l = open_limits();
  SafetyState st;
  engage(l, st, 0, 2);
  LocalForceModel m = constant_model(kTickUs, 2, 1.5, 2.0);
  SafetyOutput o = safety_tick(l, st, kTickUs, &m, homed_sample(2));
  ASSERT_DOUBLE_EQ(o.force_N[0], 1.5);
  m.published_us = 2 * kTickUs;
  m.channel[1].stiffness_N_per_mm = kNaN;
  o = safety_tick(l, st, 2 * kTickUs, &m, homed_sample(2));
  EXPECT_TRUE(o.fault);
  EXPECT_FALSE(o.enable);
  for (int c = 0; c < kMaxChannels; ++c) {
    EXPECT_EQ(o.force_N[c], 0.0);
    EXPECT_EQ(o.torque_Nmm[c], 0.0);
  }
  EXPECT_EQ(st.nan_count, 1);
  // a good model again: the channels re-engage only through the gate
  m = constant_model(3 * kTickUs, 2, 1.5);
  o = safety_tick(l, st, 3 * kTickUs, &m, homed_sample(2));
  EXPECT_EQ(o.force_N[0], 0.0);
  EXPECT_FALSE(o.engaged[0]);
}

TEST(Safety, NaNOrInfInTheSampleZeroesTheForceOnTheSameTick) {
  const SafetyLimits l = open_limits();
  for (int which = 0; which < 4; ++which) {
    SafetyState st;
    engage(l, st, 0, 3);
    const LocalForceModel m = constant_model(kTickUs, 3, -0.8, 1.0);
    DeviceSample s = homed_sample(3);
    EXPECT_DOUBLE_EQ(safety_tick(l, st, kTickUs, &m, s).force_N[2], -0.8);
    DeviceChannelSample& ch = s.channel[2];
    if (which == 0) ch.depth_mm = kNaN;
    if (which == 1) ch.roll_rad = kInf;
    if (which == 2) ch.depth_velocity_mm_per_s = -kInf;
    if (which == 3) ch.roll_velocity_rad_per_s = kNaN;
    const SafetyOutput o = safety_tick(l, st, 2 * kTickUs, &m, s);
    EXPECT_TRUE(o.fault) << which;
    for (int c = 0; c < kMaxChannels; ++c) EXPECT_EQ(o.force_N[c], 0.0) << which;
    EXPECT_EQ(st.nan_count, 1);
  }
}

TEST(Safety, NaNInAnAbsentChannelOrUnusedModelChannelIsIgnored) {
  const SafetyLimits l = open_limits();
  SafetyState st;
  engage(l, st, 0, 1);
  LocalForceModel m = constant_model(kTickUs, 1, 0.7);
  m.channel[2].force_N = kNaN;  // beyond m.channels
  DeviceSample s = homed_sample(1);
  s.channel[1].depth_mm = kNaN;  // not present
  const SafetyOutput o = safety_tick(l, st, kTickUs, &m, s);
  EXPECT_FALSE(o.fault);
  EXPECT_DOUBLE_EQ(o.force_N[0], 0.7);
  EXPECT_EQ(st.nan_count, 0);
}

TEST(Safety, InvalidModelIsAFault) {
  const SafetyLimits l = open_limits();
  for (int which = 0; which < 3; ++which) {
    SafetyState st;
    engage(l, st, 0, 1);
    LocalForceModel m = constant_model(kTickUs, 1, 0.02);
    if (which == 0) m.channels = 4;
    if (which == 1) m.channel[0].stiffness_N_per_mm = -1.0;  // an active spring
    if (which == 2) m.channel[0].torsional_damping_Nmms_per_rad = -0.1;
    const SafetyOutput o = safety_tick(l, st, kTickUs, &m, homed_sample(1));
    EXPECT_TRUE(o.fault) << which;
    EXPECT_EQ(o.force_N[0], 0.0);
    EXPECT_EQ(st.nan_count, 1);
  }
}

TEST(Safety, ClockGoingBackwardsAndDeviceFaultZeroTheForce) {
  const SafetyLimits l = open_limits();
  SafetyState st;
  engage(l, st, 5 * kTickUs, 1);
  const LocalForceModel m = constant_model(5 * kTickUs, 1, 1.0);
  SafetyOutput o = safety_tick(l, st, 4 * kTickUs, &m, homed_sample(1));
  EXPECT_TRUE(o.fault);
  EXPECT_EQ(o.force_N[0], 0.0);
  EXPECT_EQ(st.clock_fault_count, 1);
  engage(l, st, 6 * kTickUs, 1);
  DeviceSample s = homed_sample(1);
  s.device_ok = false;
  o = safety_tick(l, st, 7 * kTickUs, &m, s);
  EXPECT_TRUE(o.fault);
  EXPECT_EQ(o.force_N[0], 0.0);
  EXPECT_EQ(st.device_fault_count, 1);
}

// ---- staleness ----

TEST(Safety, StaleModelRampsToZeroWithinTheRampTimeAfterTheStaleLimit) {
  const SafetyLimits l = open_limits();  // stale after 50 ms, ramp 5 ms
  SafetyState st;
  engage(l, st, 0, 1);
  const LocalForceModel m = constant_model(kTickUs, 1, 2.0, -4.0);  // published at 1 ms, never again
  // fresh while now - published <= 50 ms
  for (int64_t t = kTickUs; t <= kTickUs + l.stale_after_us; t += kTickUs) {
    const SafetyOutput o = safety_tick(l, st, t, &m, homed_sample(1));
    ASSERT_FALSE(o.stale) << t;
    ASSERT_DOUBLE_EQ(o.force_N[0], 2.0) << t;
  }
  // stale from 51 ms: the output is held x (1 - (now - 51 ms) / 5 ms), exactly zero from 56 ms
  const double expected[] = {0.8, 0.6, 0.4, 0.2, 0.0, 0.0, 0.0};
  for (int k = 0; k < 7; ++k) {
    const int64_t t = kTickUs + l.stale_after_us + (k + 1) * kTickUs;
    const SafetyOutput o = safety_tick(l, st, t, &m, homed_sample(1));
    EXPECT_TRUE(o.stale);
    EXPECT_NEAR(o.force_N[0], 2.0 * expected[k], 1e-12) << t;
    EXPECT_NEAR(o.torque_Nmm[0], -4.0 * expected[k], 1e-12) << t;
    if (t >= m.published_us + l.stale_after_us + l.stale_ramp_us) {
      EXPECT_EQ(o.force_N[0], 0.0);
      EXPECT_EQ(o.torque_Nmm[0], 0.0);
    }
  }
  EXPECT_EQ(st.stale_count, 7);
  // a fresh model with a large force does not re-engage; a small one does
  LocalForceModel fresh = constant_model(60 * kTickUs, 1, 1.0);
  SafetyOutput o = safety_tick(l, st, 60 * kTickUs, &fresh, homed_sample(1));
  EXPECT_FALSE(o.stale);
  EXPECT_EQ(o.force_N[0], 0.0);
  EXPECT_FALSE(o.engaged[0]);
  fresh = constant_model(61 * kTickUs, 1, 0.01);
  o = safety_tick(l, st, 61 * kTickUs, &fresh, homed_sample(1));
  EXPECT_TRUE(o.engaged[0]);
  EXPECT_DOUBLE_EQ(o.force_N[0], 0.01);
}

TEST(Safety, StaleBoundHoldsWithJitteredTicksAndASlowSlewLimit) {
  // the ramp-down bypasses the slew limit, so the bound holds even when slewing would be slower
  SafetyLimits l = open_limits();
  l.max_force_rate_N_per_s = 100.0;  // 0.1 N per ms: 30 ms from 3 N to 0
  std::mt19937 rng(9);
  std::uniform_int_distribution<int64_t> jitter(700, 1300);
  for (int trial = 0; trial < 20; ++trial) {
    SafetyState st;
    engage(l, st, 0, 1);
    int64_t t = 0;
    // engage at 0.03 N, then a model of 3 N slewed up and published at 100 ms
    LocalForceModel big = constant_model(0, 1, 3.0);
    for (; t < 100000; t += jitter(rng)) {
      big.published_us = t;
      safety_tick(l, st, t, &big, homed_sample(1));
    }
    const int64_t published = big.published_us;
    const double held = st.channel[0].last_force_N;
    ASSERT_DOUBLE_EQ(held, 3.0);
    for (; t < published + 80000; t += jitter(rng)) {
      const SafetyOutput o = safety_tick(l, st, t, &big, homed_sample(1));
      const double over = static_cast<double>(t - published - l.stale_after_us);
      if (over <= 0.0) {
        EXPECT_DOUBLE_EQ(o.force_N[0], held);
      } else {
        const double bound = held * std::max(0.0, 1.0 - over / static_cast<double>(l.stale_ramp_us));
        EXPECT_LE(std::fabs(o.force_N[0]), bound + 1e-12) << t;
        if (t >= published + l.stale_after_us + l.stale_ramp_us) {
          EXPECT_EQ(o.force_N[0], 0.0) << t;
        }
      }
    }
  }
}

TEST(Safety, NoModelYetOutputsZero) {
  const SafetyLimits l = open_limits();
  SafetyState st;
  const SafetyOutput o = safety_tick(l, st, 0, nullptr, homed_sample(3));
  EXPECT_TRUE(o.stale);
  EXPECT_FALSE(o.enable);
  for (int c = 0; c < kMaxChannels; ++c) EXPECT_EQ(o.force_N[c], 0.0);
}

// ---- clamp and norm limit ----

TEST(Safety, ClampPerChannelThenScaleToTheNormLimit) {
  SafetyLimits l = open_limits();
  l.max_force_N = {4.0, 4.0, 4.0};
  l.max_torque_Nmm = {10.0, 5.0, 10.0};
  l.max_force_norm_N = 6.0;
  SafetyState st;
  engage(l, st, 0, 3);
  // per channel: 10 N -> 4 N, -30 N·mm -> -10 N·mm; then |(4,4,4)| = 4 sqrt 3 > 6 -> each 6 / sqrt 3
  LocalForceModel m = constant_model(kTickUs, 3, 10.0, -30.0);
  SafetyOutput o = safety_tick(l, st, kTickUs, &m, homed_sample(3));
  EXPECT_TRUE(o.clamped);
  EXPECT_TRUE(o.norm_limited);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(o.force_N[c], 6.0 / std::sqrt(3.0), 1e-12);
  EXPECT_DOUBLE_EQ(o.torque_Nmm[0], -10.0);
  EXPECT_DOUBLE_EQ(o.torque_Nmm[1], -5.0);
  // norm only: (3, -4, 0) has norm 5 -> scaled to 2.5: (1.5, -2, 0)
  l.max_force_norm_N = 2.5;
  m = constant_model(2 * kTickUs, 3, 0.0);
  m.channel[0].force_N = 3.0;
  m.channel[1].force_N = -4.0;
  o = safety_tick(l, st, 2 * kTickUs, &m, homed_sample(3));
  EXPECT_FALSE(o.clamped);
  EXPECT_TRUE(o.norm_limited);
  EXPECT_NEAR(o.force_N[0], 1.5, 1e-12);
  EXPECT_NEAR(o.force_N[1], -2.0, 1e-12);
  EXPECT_EQ(o.force_N[2], 0.0);
  EXPECT_EQ(st.clamp_count, 2);
  // within every limit: untouched
  m.channel[0].force_N = 1.0;
  m.channel[1].force_N = -2.0;
  o = safety_tick(l, st, 3 * kTickUs, &m, homed_sample(3));
  EXPECT_FALSE(o.clamped || o.norm_limited);
  EXPECT_EQ(o.force_N[0], 1.0);
  EXPECT_EQ(o.force_N[1], -2.0);
}

// ---- slew limit ----

TEST(Safety, SlewLimitIsRateTimesTheTickInterval) {
  SafetyLimits l = open_limits();
  l.max_force_rate_N_per_s = 200.0;       // 0.2 N per ms
  l.max_torque_rate_Nmm_per_s = 1000.0;   // 1 N·mm per ms
  SafetyState st;
  engage(l, st, 0, 1);
  LocalForceModel m = constant_model(0, 1, 1.0, -2.5);
  int64_t t = 0;
  const double expected_force[] = {0.2, 0.4, 0.6, 0.8, 1.0, 1.0};
  const double expected_torque[] = {-1.0, -2.0, -2.5, -2.5, -2.5, -2.5};
  for (int k = 0; k < 6; ++k) {
    t += kTickUs;
    m.published_us = t;
    const SafetyOutput o = safety_tick(l, st, t, &m, homed_sample(1));
    EXPECT_NEAR(o.force_N[0], expected_force[k], 1e-12) << k;
    EXPECT_NEAR(o.torque_Nmm[0], expected_torque[k], 1e-12) << k;
    EXPECT_EQ(o.slew_limited, k < 4) << k;
  }
  // a 2 ms tick allows twice the step, downwards too
  m.channel[0].force_N = -1.0;
  t += 2 * kTickUs;
  m.published_us = t;
  const SafetyOutput o = safety_tick(l, st, t, &m, homed_sample(1));
  EXPECT_NEAR(o.force_N[0], 0.6, 1e-12);
  // after a 500 ms stall the step is still that of 2 ms
  t += 500 * kTickUs;
  m.published_us = t;
  EXPECT_NEAR(safety_tick(l, st, t, &m, homed_sample(1)).force_N[0], 0.2, 1e-12);
  EXPECT_EQ(st.slew_limited_count, 6);
}

TEST(Safety, NormLimitStillHoldsAfterTheSlewLimiter) {
  // the slew limiter moves each channel by its own step: from (3, 4) towards (5, 0) with 1.5 N per
  // tick it would give (4.5, 2.5), of norm 5.15 > 5; the final envelope scales it back to 5
  SafetyLimits l = open_limits();
  l.max_force_N = {10.0, 10.0, 10.0};
  l.max_force_norm_N = 5.0;
  l.max_force_rate_N_per_s = 1500.0;
  SafetyState st;
  engage(l, st, 0, 2);
  LocalForceModel m = constant_model(0, 2, 0.0);
  m.channel[0].force_N = 3.0;
  m.channel[1].force_N = 4.0;
  SafetyOutput o;
  for (int k = 1; k <= 3; ++k) {
    m.published_us = k * kTickUs;
    o = safety_tick(l, st, k * kTickUs, &m, homed_sample(2));
  }
  ASSERT_DOUBLE_EQ(o.force_N[0], 3.0);
  ASSERT_DOUBLE_EQ(o.force_N[1], 4.0);
  m.published_us = 4 * kTickUs;
  m.channel[0].force_N = 5.0;
  m.channel[1].force_N = 0.0;
  o = safety_tick(l, st, 4 * kTickUs, &m, homed_sample(2));
  EXPECT_TRUE(o.slew_limited);
  EXPECT_TRUE(o.norm_limited);
  const double scale = 5.0 / std::hypot(4.5, 2.5);
  EXPECT_NEAR(o.force_N[0], 4.5 * scale, 1e-12);
  EXPECT_NEAR(o.force_N[1], 2.5 * scale, 1e-12);
  EXPECT_LE(std::hypot(o.force_N[0], o.force_N[1]), 5.0 + 1e-12);
}

// ---- homing and the engage gate ----

TEST(Safety, NoForcesBeforeHoming) {
  const SafetyLimits l = open_limits();
  SafetyState st;
  DeviceSample s = homed_sample(2);
  s.homed = false;
  for (int k = 0; k < 50; ++k) {
    const LocalForceModel m = constant_model(k * kTickUs, 2, 0.01);  // below the gate
    const SafetyOutput o = safety_tick(l, st, k * kTickUs, &m, s);
    ASSERT_FALSE(o.enable);
    ASSERT_FALSE(o.fault);
    ASSERT_EQ(o.force_N[0], 0.0);
    ASSERT_EQ(o.force_N[1], 0.0);
  }
  s.homed = true;
  const LocalForceModel m = constant_model(50 * kTickUs, 2, 0.01);
  const SafetyOutput o = safety_tick(l, st, 50 * kTickUs, &m, s);
  EXPECT_TRUE(o.engaged[0] && o.engaged[1]);
  EXPECT_DOUBLE_EQ(o.force_N[1], 0.01);
  // losing the homing zeroes at once
  s.homed = false;
  EXPECT_EQ(safety_tick(l, st, 51 * kTickUs, &m, s).force_N[1], 0.0);
  EXPECT_FALSE(st.channel[1].engaged);
}

TEST(Safety, EngageGateWaitsForASmallForceThenRampsLinearly) {
  SafetyLimits l = open_limits();
  l.engage_force_N = 0.05;
  l.engage_ramp_us = 200000;
  SafetyState st;
  // a large commanded force after homing: nothing engages
  int64_t t = 0;
  for (; t < 100 * kTickUs; t += kTickUs) {
    const LocalForceModel m = constant_model(t, 1, 3.0);
    const SafetyOutput o = safety_tick(l, st, t, &m, homed_sample(1));
    ASSERT_FALSE(o.engaged[0]);
    ASSERT_EQ(o.force_N[0], 0.0);
  }
  // 0.06 N is still above the threshold
  LocalForceModel m = constant_model(t, 1, 0.06);
  EXPECT_FALSE(safety_tick(l, st, t, &m, homed_sample(1)).engaged[0]);
  // 0.02 N engages, with the ramp at 0
  t += kTickUs;
  const int64_t engaged_at = t;
  m = constant_model(t, 1, 0.02);
  SafetyOutput o = safety_tick(l, st, t, &m, homed_sample(1));
  EXPECT_TRUE(o.engaged[0]);
  EXPECT_EQ(o.force_N[0], 0.0);
  // then 1 N comes through the ramp: 1 N x (now - engaged_at) / 200 ms
  for (int k = 1; k <= 250; ++k) {
    t = engaged_at + k * kTickUs;
    m = constant_model(t, 1, 1.0);
    o = safety_tick(l, st, t, &m, homed_sample(1));
    const double expected = std::min(1.0, k / 200.0);
    ASSERT_NEAR(o.force_N[0], expected, 1e-12) << k;
  }
}

// ---- channels are independent ----

TEST(Safety, AbsentChannelLeavesTheOthersBitIdentical) {
  SafetyLimits l;  // defaults: slew limit, engage ramp, passivity all on
  l.max_force_norm_N = 100.0;  // the norm limit is the one intended coupling between channels
  SafetyState with3, with2;
  std::mt19937 rng(20261222);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  DeviceSample s3 = homed_sample(3);
  LocalForceModel m = constant_model(0, 3, 0.0);
  bool any_passivity = false;
  int64_t t = 0;
  for (int k = 0; k < 3000; ++k, t += kTickUs) {
    for (int c = 0; c < 3; ++c) {
      s3.channel[c].depth_velocity_mm_per_s = 30.0 * u(rng);
      s3.channel[c].roll_velocity_rad_per_s = 2.0 * u(rng);
      s3.channel[c].depth_mm += s3.channel[c].depth_velocity_mm_per_s * 1e-3;
      s3.channel[c].roll_rad += s3.channel[c].roll_velocity_rad_per_s * 1e-3;
    }
    if (k % 10 == 0 && k > 0) {  // a model every 10 ms, after a first one at rest
      m.published_us = t;
      for (int c = 0; c < 3; ++c) {
        m.channel[c].depth_mm = s3.channel[c].depth_mm;
        m.channel[c].roll_rad = s3.channel[c].roll_rad;
        m.channel[c].force_N = 2.0 * u(rng);
        m.channel[c].torque_Nmm = 5.0 * u(rng);
        m.channel[c].stiffness_N_per_mm = 1.0 + u(rng);
        m.channel[c].torsional_stiffness_Nmm_per_rad = 10.0 + 5.0 * u(rng);
      }
    }
    DeviceSample s2 = s3;
    s2.channel[2].present = false;
    const SafetyOutput a = safety_tick(l, with3, t, &m, s3);
    const SafetyOutput b = safety_tick(l, with2, t, &m, s2);
    for (int c = 0; c < 2; ++c) {
      ASSERT_EQ(a.force_N[c], b.force_N[c]) << k;
      ASSERT_EQ(a.torque_Nmm[c], b.torque_Nmm[c]) << k;
    }
    ASSERT_EQ(b.force_N[2], 0.0);
    ASSERT_EQ(b.torque_Nmm[2], 0.0);
    any_passivity = any_passivity || a.passivity;
  }
  EXPECT_TRUE(with3.channel[2].engaged);
  EXPECT_GT(with3.slew_limited_count, 0);
  EXPECT_TRUE(any_passivity);  // the test exercises the observer too
}

// ---- units ----

TEST(Safety, LocalModelIsEvaluatedInMillimetresRadiansNewtonsAndNewtonMillimetres) {
  const SafetyLimits l = open_limits();
  SafetyState st;
  engage(l, st, 0, 1);
  LocalForceModel m = constant_model(kTickUs, 1, 0.5, 1.0);
  m.channel[0].depth_mm = 10.0;
  m.channel[0].roll_rad = 0.3;
  m.channel[0].stiffness_N_per_mm = 0.5;
  m.channel[0].torsional_stiffness_Nmm_per_rad = 20.0;
  m.channel[0].damping_Ns_per_mm = 0.01;
  m.channel[0].torsional_damping_Nmms_per_rad = 0.5;
  DeviceSample s = homed_sample(1);
  s.channel[0].depth_mm = 12.0;                // 2 mm deeper: -1 N
  s.channel[0].roll_rad = 0.4;                 // 0.1 rad further: -2 N·mm
  s.channel[0].depth_velocity_mm_per_s = 10.0; // -0.1 N
  s.channel[0].roll_velocity_rad_per_s = 2.0;  // -1 N·mm
  const SafetyOutput o = safety_tick(l, st, kTickUs, &m, s);
  EXPECT_NEAR(o.force_N[0], 0.5 - 1.0 - 0.1, 1e-12);
  EXPECT_NEAR(o.torque_Nmm[0], 1.0 - 2.0 - 1.0, 1e-12);
}

TEST(Safety, ObserverEnergyIsForceTimesDisplacementInNewtonMillimetres) {
  SafetyLimits l = open_limits();
  l.device_damping_Ns_per_mm = 0.0;
  SafetyState st;
  engage(l, st, 0, 1);
  const LocalForceModel m = constant_model(kTickUs, 1, 2.0, 3.0);
  DeviceSample s = homed_sample(1);
  safety_tick(l, st, kTickUs, &m, s);  // output 2 N, 3 N·mm, held over the next interval
  s.channel[0].depth_mm = 1.5;         // the device moved along the force: 3 N·mm delivered
  s.channel[0].roll_rad = -0.5;        // against the torque: 1.5 N·mm absorbed
  safety_tick(l, st, 2 * kTickUs, &m, s);
  EXPECT_NEAR(st.channel[0].energy_Nmm, -3.0, 1e-12);
  EXPECT_NEAR(st.channel[0].torsional_energy_Nmm, 1.5, 1e-12);
}

// ---- real time ----

TEST(Safety, TickAllocatesNothing) {
  if (!test::malloc_counting_available()) GTEST_SKIP() << "allocations are not counted under a sanitizer";
  const SafetyLimits l;
  SafetyState st;
  LocalForceModel m = constant_model(0, 3, 0.0);
  DeviceSample s = homed_sample(3);
  test::start_counting_mallocs();
  double sum = 0.0;
  for (int k = 0; k < 2000; ++k) {
    const int64_t t = k * kTickUs;
    if (k % 7 == 0 && k < 1500) m.published_us = t;  // then stale
    for (int c = 0; c < 3; ++c) {
      m.channel[c].force_N = 0.5 * std::sin(0.01 * k + c);
      s.channel[c].depth_velocity_mm_per_s = 20.0 * std::cos(0.02 * k);
      s.channel[c].depth_mm += s.channel[c].depth_velocity_mm_per_s * 1e-3;
    }
    if (k == 800) s.channel[1].depth_mm = kNaN;
    if (k == 801) s.channel[1].depth_mm = 0.0;
    sum += safety_tick(l, st, t, &m, s).force_N[0];
  }
  EXPECT_EQ(test::stop_counting_mallocs(), 0);
  EXPECT_TRUE(std::isfinite(sum));
}

// ---- passivity: a sampled virtual wall ----

// A 1-D device (mass m, physical damping b) pushed by a constant hand force into a virtual wall
// of stiffness K at x < 0, sampled at T = 1 ms with zero-order hold: the simulation publishes, each
// tick, the local model of the wall at the sampled position (its force and stiffness). Colgate &
// Schenkel: the sampled wall is passive iff b > K T / 2 + |B| (here B = 0).
struct WallRun {
  std::vector<double> apex_mm;  // the height of each bounce
  double energy_start_Nmm = 0.0;
  double energy_max_late_Nmm = 0.0;  // the highest energy in free flight over the last half of the run
  int64_t passivity_count = 0;
};

constexpr double kMass_kg = 0.05;
constexpr double kDamping_Ns_per_mm = 2e-4;  // 0.2 N s/m
constexpr double kHand_N = -0.3;

double wall_energy_Nmm(double x_mm, double v_mm_per_s, double k_N_per_mm) {
  // kinetic (kg mm^2/s^2 = 1e-3 N·mm) + the hand force's potential + the wall's spring
  const double spring = x_mm < 0.0 ? 0.5 * k_N_per_mm * x_mm * x_mm : 0.0;
  return 0.5 * kMass_kg * v_mm_per_s * v_mm_per_s * 1e-3 - kHand_N * x_mm + spring;
}

// credit_Ns_per_mm: the device damping the observer is told about
WallRun run_wall(double k_N_per_mm, bool observer, double seconds, double credit_Ns_per_mm = kDamping_Ns_per_mm) {
  SafetyLimits l;
  l.engage_ramp_us = 0;
  l.max_force_rate_N_per_s = 1e9;
  l.max_force_N = {100.0, 100.0, 100.0};
  l.max_force_norm_N = 100.0;
  l.passivity_enabled = observer;
  l.device_damping_Ns_per_mm = credit_Ns_per_mm;
  l.passivity_max_damping_Ns_per_mm = 0.5;
  validate_safety_limits(l);
  SafetyState st;
  double x = 2.0, v = 0.0;  // mm, mm/s: 2 mm above the wall, at rest
  WallRun run;
  run.energy_start_Nmm = wall_energy_Nmm(x, v, k_N_per_mm);
  const int ticks = static_cast<int>(seconds * 1000.0);
  const int substeps = 200;
  const double h = 1e-3 / substeps;
  double last_v = v;
  for (int n = 0; n < ticks; ++n) {
    const int64_t t = n * kTickUs;
    LocalForceModel m;
    m.published_us = t;
    m.channels = 1;
    m.channel[0].depth_mm = x;
    m.channel[0].force_N = x < 0.0 ? -k_N_per_mm * x : 0.0;
    m.channel[0].stiffness_N_per_mm = x < 0.0 ? k_N_per_mm : 0.0;
    DeviceSample s;
    s.homed = true;
    s.channel[0].present = true;
    s.channel[0].depth_mm = x;
    s.channel[0].depth_velocity_mm_per_s = v;
    const double f = safety_tick(l, st, t, &m, s).force_N[0];  // held over the next 1 ms
    for (int i = 0; i < substeps; ++i) {
      const double a = (f + kHand_N - kDamping_Ns_per_mm * v) / kMass_kg * 1000.0;  // mm/s^2
      v += a * h;
      x += v * h;
    }
    if (last_v > 0.0 && v <= 0.0 && x > 0.0) run.apex_mm.push_back(x);
    last_v = v;
    // out of the wall the energy is the mechanical one (in contact the sampled spring stores
    // energy that K x^2 / 2 does not describe)
    if (n >= ticks / 2 && x > 0.0 && f == 0.0)
      run.energy_max_late_Nmm = std::max(run.energy_max_late_Nmm, wall_energy_Nmm(x, v, k_N_per_mm));
  }
  run.passivity_count = st.passivity_count;
  return run;
}

TEST(SafetyPassivity, StiffWallGainsEnergyWithoutTheObserverAndNotWithIt) {
  const double k = 3.0;  // N/mm: K T / 2 = 1.5e-3 N s/mm > b = 2e-4
  ASSERT_GT(k * 1e-3 / 2.0, kDamping_Ns_per_mm);
  const WallRun off = run_wall(k, false, 2.0);
  ASSERT_GE(off.apex_mm.size(), 6u);
  // without the observer every bounce is higher than the last (for the first ones) and the energy grows
  for (int i = 1; i < 5; ++i) EXPECT_GT(off.apex_mm[i], off.apex_mm[i - 1]) << i;
  EXPECT_GT(off.apex_mm[4], 1.5 * off.apex_mm[0]);
  EXPECT_GT(off.energy_max_late_Nmm, 2.0 * off.energy_start_Nmm);

  const WallRun on = run_wall(k, true, 2.0);
  ASSERT_GE(on.apex_mm.size(), 2u);
  EXPECT_GT(on.passivity_count, 0);
  for (double apex : on.apex_mm) EXPECT_LE(apex, 1.01 * 2.0);
  for (size_t i = 1; i < on.apex_mm.size(); ++i) EXPECT_LE(on.apex_mm[i], on.apex_mm[i - 1]) << i;

  // the conservative observer (no credit for the device's damping) damps harder; near rest, below
  // passivity_min_speed_mm_per_s, hops of a few hundredths of a mm remain, far below the start
  const WallRun strict = run_wall(k, true, 2.0, 0.0);
  ASSERT_GE(strict.apex_mm.size(), 10u);
  for (size_t i = 1; i < 10; ++i) EXPECT_LE(strict.apex_mm[i], strict.apex_mm[i - 1]) << i;
  for (double apex : strict.apex_mm) EXPECT_LE(apex, 1.01 * 2.0);
  EXPECT_LE(strict.energy_max_late_Nmm, 0.1 * strict.energy_start_Nmm);
  EXPECT_GE(strict.passivity_count, on.passivity_count);
  EXPECT_LE(on.energy_max_late_Nmm, 1.01 * on.energy_start_Nmm);
}

TEST(SafetyPassivity, SoftWallIsPassiveAndTheObserverDoesNotAct) {
  const double k = 0.2;  // N/mm: K T / 2 = 1e-4 N s/mm < b = 2e-4
  ASSERT_LT(k * 1e-3 / 2.0, kDamping_Ns_per_mm);
  const WallRun off = run_wall(k, false, 2.0);
  ASSERT_GE(off.apex_mm.size(), 3u);
  for (size_t i = 1; i < off.apex_mm.size(); ++i) EXPECT_LE(off.apex_mm[i], off.apex_mm[i - 1]) << i;
  const WallRun on = run_wall(k, true, 2.0);
  EXPECT_EQ(on.passivity_count, 0);
  ASSERT_EQ(on.apex_mm.size(), off.apex_mm.size());
  for (size_t i = 0; i < on.apex_mm.size(); ++i) EXPECT_EQ(on.apex_mm[i], off.apex_mm[i]);
}

}  // namespace
}  // namespace vasculab
