// The protocol device (protocol_device.h): reports in, commands out, faults and re-plugs.
#include "vasculab/haptics/protocol_device.h"

#include <cmath>

namespace vasculab {

static_assert(protocol::kMaxChannels == kMaxDeviceChannels, "the protocol and the device abstraction disagree on the channels");

ProtocolDevice::ProtocolDevice(std::unique_ptr<Transport> transport, DeviceCapabilities caps, ProtocolDeviceOptions options)
    : transport_(std::move(transport)), caps_(std::move(caps)), o_(options) {}

ProtocolDevice::~ProtocolDevice() { close(); }

bool ProtocolDevice::connect() {
  if (state() != DeviceState::kDisconnected && state() != DeviceState::kFaulted) return true;
  if (transport_->open() != TransportStatus::kOk) return false;
  closed_ = false;
  clear_fault();
  set_state(DeviceState::kConnected);
  reset_edges();
  have_sequence_ = false;
  missed_ = bad_ = 0;
  if (o_.home_on_connect) home();
  return true;
}

bool ProtocolDevice::home() {
  if (state() != DeviceState::kConnected && state() != DeviceState::kReady) return false;
  uint8_t cmd[protocol::kCommandReportSize];
  protocol::encode_command(protocol::Command::kHome, cmd);
  if (transport_->set_feature(cmd, sizeof cmd) != TransportStatus::kOk) return false;
  set_state(DeviceState::kHoming);
  return true;
}

bool ProtocolDevice::enable_forces(bool on) {
  if (on && state() == DeviceState::kReady) {
    set_state(DeviceState::kEnabled);
    return true;
  }
  if (!on && state() == DeviceState::kEnabled) {
    set_state(DeviceState::kReady);
    return true;
  }
  return false;
}

bool ProtocolDevice::poll(int64_t now_us, DeviceReading& out) {
  if (state() == DeviceState::kDisconnected) {
    // unplugged: re-open now and then (this may allocate, while unplugged only); a device the
    // host closed stays closed
    if (closed_ || !o_.reconnect || now_us - last_reconnect_us_ < o_.reconnect_us) return false;
    last_reconnect_us_ = now_us;
    if (transport_->reopen() != TransportStatus::kOk) return false;
    size_t n = 0;
    if (transport_->read(buf_, sizeof buf_, n, 0) == TransportStatus::kDisconnected) return false;
    set_state(DeviceState::kConnected);
    push_event(DeviceEventKind::kPlugged, 0, now_us);
    reset_edges();
    have_sequence_ = false;
    missed_ = bad_ = 0;
    if (o_.home_on_connect) home();
    return false;
  }
  size_t n = 0;
  const TransportStatus st = transport_->read(buf_, sizeof buf_, n, 0);
  if (st == TransportStatus::kDisconnected) {
    set_state(DeviceState::kDisconnected);
    push_event(DeviceEventKind::kUnplugged, 0, now_us);
    last_reconnect_us_ = now_us;
    return false;
  }
  if (st != TransportStatus::kOk) {
    if (++missed_ >= o_.missed_reports_to_fault) set_fault(DeviceFault::kTimeout, now_us);
    return false;
  }
  protocol::InputReport r;
  if (protocol::decode_input(buf_, n, r) != protocol::DecodeStatus::kOk) {
    ++bad_reports_total_;
    if (++bad_ >= o_.bad_reports_to_fault) set_fault(DeviceFault::kBadReport, now_us);
    return false;
  }
  missed_ = bad_ = 0;
  if (have_sequence_ && static_cast<uint16_t>(last_sequence_ + 1) != r.sequence) ++sequence_gaps_;
  last_sequence_ = r.sequence;
  have_sequence_ = true;
  // the device's own state
  if (r.estop) set_fault(DeviceFault::kEmergencyStop, now_us);
  else if (r.fault_cause != protocol::FaultCause::kNone) set_fault(DeviceFault::kDeviceReported, now_us);
  else if (state() == DeviceState::kFaulted && (fault() == DeviceFault::kTimeout || fault() == DeviceFault::kBadReport)) {
    // the stream is back: Ready again if the device kept its homing (forces restart through the
    // safety chain's engage gate), else homing first
    clear_fault();
    set_state(r.homed ? DeviceState::kReady : DeviceState::kConnected);
    if (!r.homed && o_.home_on_connect) home();
  }
  // homed: Ready (also a device that was homed before we connected, or a replay of one)
  if ((state() == DeviceState::kHoming || state() == DeviceState::kConnected) && r.homed) set_state(DeviceState::kReady);
  if (!r.homed && (state() == DeviceState::kReady || state() == DeviceState::kEnabled)) set_state(DeviceState::kConnected);
  DeviceReading& d = last_;
  d.time_us = now_us;
  d.sequence = r.sequence;
  for (int c = 0; c < kMaxDeviceChannels; ++c) {
    d.channel[c].present = c < caps_.channels && r.channels[c].present;
    d.channel[c].depth_mm = r.channels[c].depth_mm;
    d.channel[c].roll_rad = r.channels[c].roll_rad;
  }
  d.buttons = r.buttons;
  d.pedals = r.pedals;
  d.syringe_ml = r.syringe_ml;
  d.balloon_kPa = r.balloon_kpa;
  d.deadman = r.deadman;
  d.homed = r.homed;
  note_reading(d);
  out = d;
  return true;
}

bool ProtocolDevice::submit(const DeviceCommand& c) {
  if (state() == DeviceState::kDisconnected || !transport_->is_open()) return false;
  protocol::OutputReport r;
  r.sequence = ++out_sequence_;
  r.enable = c.enable && state() == DeviceState::kEnabled;
  r.watchdog_ms = o_.watchdog_ms;
  for (int k = 0; k < kMaxDeviceChannels; ++k) {
    // anything the codec cannot carry (non-finite, beyond its range) is sent as zero
    const bool ok = r.enable && std::isfinite(c.force_N[k]) && std::isfinite(c.torque_Nmm[k]);
    r.channels[k].force_N = ok ? c.force_N[k] : 0.0;
    r.channels[k].torque_Nmm = ok ? c.torque_Nmm[k] : 0.0;
  }
  if (protocol::encode_output(r, out_) != protocol::DecodeStatus::kOk) {
    r.enable = false;
    for (auto& ch : r.channels) ch = protocol::OutputChannel{};
    protocol::encode_output(r, out_);
  }
  return transport_->write(out_, sizeof out_) == TransportStatus::kOk;
}

void ProtocolDevice::close() {
  if (transport_->is_open()) {
    DeviceCommand zero;  // zero force before letting go
    if (state() != DeviceState::kDisconnected) submit(zero);
    transport_->close();
  }
  closed_ = true;
  set_state(DeviceState::kDisconnected);
}

}  // namespace vasculab
