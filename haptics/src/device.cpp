// The device base (device.h): lifecycle names, the event queue and the edge events.
#include "vasculab/haptics/device.h"

#include <algorithm>
#include <cmath>

namespace vasculab {

const char* to_string(DeviceState s) {
  switch (s) {
    case DeviceState::kDisconnected: return "disconnected";
    case DeviceState::kConnected: return "connected";
    case DeviceState::kHoming: return "homing";
    case DeviceState::kReady: return "ready";
    case DeviceState::kEnabled: return "enabled";
    case DeviceState::kFaulted: return "faulted";
  }
  return "?";
}

const char* to_string(DeviceFault f) {
  switch (f) {
    case DeviceFault::kNone: return "none";
    case DeviceFault::kTimeout: return "timeout";
    case DeviceFault::kUnplugged: return "unplugged";
    case DeviceFault::kBadReport: return "bad-report";
    case DeviceFault::kDeviceReported: return "device-reported";
    case DeviceFault::kEmergencyStop: return "emergency-stop";
    case DeviceFault::kNonFinite: return "non-finite";
    case DeviceFault::kStale: return "stale";
  }
  return "?";
}

const char* to_string(DeviceEventKind k) {
  switch (k) {
    case DeviceEventKind::kButtonPressed: return "button-pressed";
    case DeviceEventKind::kButtonReleased: return "button-released";
    case DeviceEventKind::kPlugged: return "plugged";
    case DeviceEventKind::kUnplugged: return "unplugged";
    case DeviceEventKind::kFaulted: return "faulted";
    case DeviceEventKind::kChannelAdded: return "channel-added";
    case DeviceEventKind::kChannelRemoved: return "channel-removed";
  }
  return "?";
}

bool HapticDevice::next_event(DeviceEvent& out) {
  if (count_ == 0) return false;
  out = events_[head_];
  head_ = (head_ + 1) % kEventCapacity;
  --count_;
  return true;
}

void HapticDevice::push_event(DeviceEventKind kind, int index, int64_t time_us) {
  if (count_ == kEventCapacity) {
    ++dropped_events_;
    return;
  }
  events_[(head_ + count_) % kEventCapacity] = DeviceEvent{kind, index, time_us};
  ++count_;
}

void HapticDevice::set_fault(DeviceFault cause, int64_t now_us) {
  if (state_ == DeviceState::kFaulted && fault_ == cause) return;  // one event per fault
  state_ = DeviceState::kFaulted;
  fault_ = cause;
  push_event(DeviceEventKind::kFaulted, static_cast<int>(cause), now_us);
}

void HapticDevice::note_reading(const DeviceReading& now) {
  // timing: Welford's running mean and variance of the periods
  DeviceTiming& t = timing_;
  if (t.readings == 0) first_us_ = now.time_us;
  if (t.readings > 0) {
    const int64_t period = now.time_us - last_.time_us;
    const int64_t n = t.readings;  // periods after this one
    if (n > 1 && static_cast<double>(period) > 1.5 * t.period_us_mean) ++t.overruns;
    const double delta = static_cast<double>(period) - t.period_us_mean;
    t.period_us_mean += delta / static_cast<double>(n);
    period_m2_ += delta * (static_cast<double>(period) - t.period_us_mean);
    t.jitter_us_rms = n > 1 ? std::sqrt(period_m2_ / static_cast<double>(n)) : 0.0;
    t.period_us_max = std::max(t.period_us_max, period);
    const int64_t span = now.time_us - first_us_;
    t.rate_hz = span > 0 ? 1e6 * static_cast<double>(n) / static_cast<double>(span) : 0.0;
  }
  ++t.readings;
  if (have_last_) {
    // one event per edge, in bit order (pedals raise none: read their mask)
    const uint32_t changed = now.buttons ^ last_.buttons;
    for (int b = 0; b < 32; ++b)
      if (changed & (1u << b))
        push_event((now.buttons & (1u << b)) ? DeviceEventKind::kButtonPressed : DeviceEventKind::kButtonReleased, b, now.time_us);
    for (int c = 0; c < kMaxDeviceChannels; ++c)
      if (now.channel[c].present != last_.channel[c].present)
        push_event(now.channel[c].present ? DeviceEventKind::kChannelAdded : DeviceEventKind::kChannelRemoved, c, now.time_us);
  }
  last_ = now;
  have_last_ = true;
}

}  // namespace vasculab
