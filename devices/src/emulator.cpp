// The software device behind the mock transport (emulator.h).
#include "vasculab/devices/emulator.h"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace vasculab {

DeviceEmulator::DeviceEmulator(EmulatorOptions options) : o_(std::move(options)) {
  o_.channels = std::clamp(o_.channels, 1, 3);
  t0_us_ = now_us();
  for (auto& f : force_N_) f.store(0.0);
}

int64_t DeviceEmulator::now_us() const {
  if (o_.clock_us) return o_.clock_us();
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void DeviceEmulator::power_cycle() {
  homed_.store(false);
  enabled_.store(false);
  homing_start_us_.store(-1);
  fault_.store(protocol::FaultCause::kNone);
  for (auto& f : force_N_) f.store(0.0);
}

bool DeviceEmulator::produce_input(uint8_t* buf, size_t capacity, size_t& length) {
  if (capacity < protocol::kInputReportSize) return false;
  const int64_t now = now_us();
  // homing completes after homing_us
  const int64_t hs = homing_start_us_.load();
  if (!homed_.load() && hs >= 0 && now - hs >= o_.homing_us) homed_.store(true);
  // the device's own watchdog: no valid output report for watchdog_ms while enabled
  if (enabled_.load() && fault_.load() == protocol::FaultCause::kNone &&
      now - last_output_us_.load() > 1000 * static_cast<int64_t>(watchdog_ms_.load())) {
    fault_.store(protocol::FaultCause::kWatchdog);
    for (auto& f : force_N_) f.store(0.0);
  }
  protocol::InputReport r;
  r.sequence = ++sequence_;
  r.device_time_us = static_cast<uint32_t>(now - t0_us_);
  r.fault_cause = fault_.load();
  r.deadman = true;
  r.homed = homed_.load();
  const double t = 1e-6 * static_cast<double>(now - t0_us_);
  constexpr double kTwoPi = 6.283185307179586;
  for (int c = 0; c < o_.channels; ++c) {
    r.channels[c].present = true;
    r.channels[c].depth_mm = o_.depth0_mm[c] + o_.amplitude_mm[c] * std::sin(kTwoPi * o_.frequency_hz[c] * t);
    r.channels[c].roll_rad = o_.roll_amplitude_rad * std::sin(kTwoPi * o_.roll_frequency_hz * t + c);
  }
  if (protocol::encode_input(r, buf) != protocol::DecodeStatus::kOk) return false;
  length = protocol::kInputReportSize;
  return true;
}

void DeviceEmulator::consume_output(const uint8_t* data, size_t length) {
  protocol::OutputReport out;
  if (protocol::decode_output(data, length, out) != protocol::DecodeStatus::kOk) {
    bad_outputs_.fetch_add(1);
    return;
  }
  outputs_.fetch_add(1);
  last_output_us_.store(now_us());
  watchdog_ms_.store(out.watchdog_ms);
  const bool run = out.enable && homed_.load() && fault_.load() == protocol::FaultCause::kNone;
  enabled_.store(out.enable && homed_.load());
  for (int c = 0; c < 3; ++c)
    force_N_[c].store(run && c < o_.channels ? std::clamp(out.channels[c].force_N, -o_.max_force_N, o_.max_force_N) : 0.0);
}

TransportStatus DeviceEmulator::set_feature(const uint8_t* data, size_t length) {
  protocol::Command c;
  if (protocol::decode_command(data, length, c) != protocol::DecodeStatus::kOk) return TransportStatus::kError;
  if (c == protocol::Command::kHome) {
    homed_.store(false);
    homing_start_us_.store(now_us());
  } else {
    fault_.store(protocol::FaultCause::kNone);
    last_output_us_.store(now_us());
  }
  return TransportStatus::kOk;
}

}  // namespace vasculab
