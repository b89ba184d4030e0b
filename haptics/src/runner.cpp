// One tick of the haptic loop (runner.h): device -> safety chain -> device.
#include "vasculab/haptics/runner.h"

#include <algorithm>
#include <cmath>

namespace vasculab {

// the safety chain's, the device's and the protocol's channel counts are one number
static_assert(kMaxChannels == kMaxDeviceChannels, "safety.h and device.h disagree on the channels");

HapticRunner::HapticRunner(HapticDevice& device, const SafetyLimits& limits, bool auto_enable)
    : device_(device), limits_(limits), auto_enable_(auto_enable) {
  validate_safety_limits(limits_);
}

void HapticRunner::tick(int64_t, int64_t now_us) {
  ++stats_.ticks;
  ticks_.store(stats_.ticks, std::memory_order_release);
  // the device's inputs; velocities by the difference over the last reading
  const bool fresh = device_.poll(now_us, reading_);
  if (fresh) {
    ++stats_.readings;
    readings_.publish(reading_);
  } else {
    ++stats_.missed_readings;
  }
  const DeviceState st = device_.state();
  if (auto_enable_ && st == DeviceState::kReady) device_.enable_forces(true);
  const bool ok = st != DeviceState::kFaulted && st != DeviceState::kDisconnected;
  if (!ok) ++stats_.device_faults;
  DeviceSample sample;
  sample.homed = reading_.homed && (st == DeviceState::kReady || st == DeviceState::kEnabled);
  sample.device_ok = ok;
  const double dt_s = have_previous_ && now_us > previous_us_ ? 1e-6 * static_cast<double>(now_us - previous_us_) : 0.0;
  for (int c = 0; c < kMaxChannels; ++c) {
    DeviceChannelSample& s = sample.channel[c];
    s.present = reading_.channel[c].present;
    s.depth_mm = reading_.channel[c].depth_mm;
    s.roll_rad = reading_.channel[c].roll_rad;
    if (dt_s > 0.0 && previous_.channel[c].present && s.present) {
      s.depth_velocity_mm_per_s = (s.depth_mm - previous_.channel[c].depth_mm) / dt_s;
      s.roll_velocity_rad_per_s = (s.roll_rad - previous_.channel[c].roll_rad) / dt_s;
    }
  }
  if (fresh) {
    previous_ = reading_;
    previous_us_ = now_us;
    have_previous_ = true;
  }
  // the chain on the newest model
  LocalForceModel model;
  const bool have_model = models_.read(model);
  const SafetyOutput out = safety_tick(limits_, stats_.safety, now_us, have_model ? &model : nullptr, sample);
  DeviceCommand cmd;
  cmd.enable = out.enable;
  bool zero = true;
  for (int c = 0; c < kMaxChannels; ++c) {
    cmd.force_N[c] = out.force_N[c];
    cmd.torque_Nmm[c] = out.torque_Nmm[c];
    stats_.max_force_N = std::max(stats_.max_force_N, std::abs(out.force_N[c]));
    stats_.max_torque_Nmm = std::max(stats_.max_torque_Nmm, std::abs(out.torque_Nmm[c]));
    zero = zero && std::abs(out.force_N[c]) < 1e-6 && std::abs(out.torque_Nmm[c]) < 1e-6;
  }
  if (!device_.submit(cmd)) ++stats_.submit_failures;
  const int64_t mark = fault_mark_us_.load(std::memory_order_acquire);
  if (mark >= 0 && now_us >= mark && stats_.zero_force_us < 0 && zero) stats_.zero_force_us = now_us;
}

}  // namespace vasculab
