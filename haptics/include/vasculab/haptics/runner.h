#pragma once
// What the haptic loop does every tick (issue 9, layer 4): read the device, run the safety chain
// on the latest local force model the simulation published, write the command, and keep the
// figures a probe reports (largest force, faults, when the force reached zero after a fault was
// injected). Allocation-free and never throwing on the loop's thread; the simulation side
// publishes models and reads the device's latest reading through lock-free latest-value buffers.
#include <atomic>
#include <cstdint>

#include "vasculab/haptics/device.h"
#include "vasculab/haptics/latest_value.h"
#include "vasculab/haptics/loop.h"
#include "vasculab/haptics/safety.h"

namespace vasculab {

/// The runner's figures (read once the loop has stopped, or `ticks` at any time).
struct RunnerStats {
  int64_t ticks = 0;
  int64_t readings = 0;            ///< ticks that got a new device reading
  int64_t missed_readings = 0;     ///< ticks without one
  int64_t submit_failures = 0;
  double max_force_N = 0.0;        ///< largest |force| written on any channel
  double max_torque_Nmm = 0.0;
  int64_t device_faults = 0;       ///< ticks the device was faulted or disconnected
  int64_t zero_force_us = -1;      ///< the first tick at or after the marked fault whose command was
                                   ///< |force| < 1e-6 N and |torque| < 1e-6 N mm on every channel (-1: none)
  SafetyState safety;              ///< the chain's counters
};

class HapticRunner final : public TickHandler {
 public:
  /// `device` must be connected (and is enabled by the runner once Ready, when auto_enable);
  /// `limits` must pass validate_safety_limits (checked here: InputError).
  HapticRunner(HapticDevice& device, const SafetyLimits& limits, bool auto_enable = true);

  void tick(int64_t k, int64_t now_us) override;

  /// The simulation's side: publish a local force model (any thread, one writer).
  void publish(const LocalForceModel& model) { models_.publish(model); }
  /// The device's latest reading (any thread).
  bool latest_reading(DeviceReading& out) const { return readings_.read(out); }
  /// Marks a fault injected at time t_us (same clock as the loop): zero_force_us then records the
  /// first all-zero command from then on.
  void mark_fault(int64_t t_us) { fault_mark_us_.store(t_us, std::memory_order_release); }
  int64_t ticks() const { return ticks_.load(std::memory_order_acquire); }
  /// The figures; call once the loop has stopped.
  const RunnerStats& stats() const { return stats_; }

 private:
  HapticDevice& device_;
  SafetyLimits limits_;
  bool auto_enable_;
  LatestValue<LocalForceModel> models_;
  LatestValue<DeviceReading> readings_;
  std::atomic<int64_t> fault_mark_us_{-1};
  std::atomic<int64_t> ticks_{0};
  DeviceReading reading_{};
  DeviceReading previous_{};
  bool have_previous_ = false;
  int64_t previous_us_ = 0;
  RunnerStats stats_;
};

}  // namespace vasculab
