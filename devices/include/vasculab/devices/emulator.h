#pragma once
// A software device speaking the reference protocol (PROTOCOL.md) behind a MockTransport: the
// `emulator` device. An operator's hand moves each channel's instrument sinusoidally in and out
// and rolls it; the device homes on the command feature report (taking homing_us), renders (keeps)
// the forces the host commands once homed, and enforces its own watchdog: no valid output report
// for watchdog_ms while enabled -> fault cause 1 and zero motor force, cleared by the clear-fault
// command. Called on the host's thread by the mock (no allocation, no throwing); the figures are
// atomics readable from any thread. Units mm, rad, N, N mm, µs.
#include <array>
#include <atomic>
#include <cstdint>
#include <functional>

#include "vasculab/devices/mock_transport.h"
#include "vasculab/devices/protocol.h"

namespace vasculab {

struct EmulatorOptions {
  int channels = 2;  ///< 1..3 instruments loaded (channel 0 outermost)
  /// the hand: channel c at depth0_mm[c] + amplitude_mm[c] sin(2 pi frequency_hz[c] t), rolled by
  /// roll_amplitude_rad sin(2 pi roll_frequency_hz t)
  std::array<double, 3> depth0_mm{40.0, 60.0, 80.0};
  std::array<double, 3> amplitude_mm{10.0, 8.0, 6.0};
  std::array<double, 3> frequency_hz{0.5, 0.4, 0.3};
  double roll_amplitude_rad = 0.5, roll_frequency_hz = 0.2;
  int64_t homing_us = 200000;          ///< homing takes this long
  double max_force_N = 4.0;            ///< the motors' limit per channel (commands beyond it are clipped)
  double max_torque_Nmm = 10.0;
  std::function<int64_t()> clock_us;   ///< the device's time (µs); default: steady_clock
};

class DeviceEmulator final : public MockDevice {
 public:
  explicit DeviceEmulator(EmulatorOptions options = {});

  bool produce_input(uint8_t* buf, size_t capacity, size_t& length) override;
  void consume_output(const uint8_t* data, size_t length) override;
  TransportStatus set_feature(const uint8_t* data, size_t length) override;

  /// Forgets its homing and its forces (as at power-up or a re-plug).
  void power_cycle();

  /// The force (N) the motors apply on channel c now (0 unless homed, enabled and not faulted).
  double motor_force_N(int c) const { return force_N_[c].load(std::memory_order_acquire); }
  int64_t outputs_received() const { return outputs_.load(std::memory_order_acquire); }
  int64_t bad_outputs() const { return bad_outputs_.load(std::memory_order_acquire); }
  protocol::FaultCause fault() const { return fault_.load(std::memory_order_acquire); }
  const EmulatorOptions& options() const { return o_; }

 private:
  int64_t now_us() const;
  EmulatorOptions o_;
  int64_t t0_us_ = 0;
  uint16_t sequence_ = 0;
  std::atomic<int64_t> homing_start_us_{-1};
  std::atomic<bool> homed_{false}, enabled_{false};
  std::atomic<int64_t> last_output_us_{0};
  std::atomic<uint16_t> watchdog_ms_{100};
  std::atomic<protocol::FaultCause> fault_{protocol::FaultCause::kNone};
  std::array<std::atomic<double>, 3> force_N_{};
  std::atomic<int64_t> outputs_{0}, bad_outputs_{0};
};

}  // namespace vasculab
