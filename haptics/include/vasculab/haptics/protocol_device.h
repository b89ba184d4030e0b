#pragma once
// A HapticDevice over a Transport speaking the reference protocol (devices/PROTOCOL.md): the
// emulator behind the mock transport, or real hardware through hidapi or libusb. poll() reads one
// input report without waiting; timeouts, garbled reports, the device's own fault and emergency
// stop, and the transport going away move the device to Faulted (or Disconnected on unplug) with
// one event; an unplugged device is re-opened every reconnect_ms and must be homed again.
#include <memory>
#include <string>

#include "vasculab/devices/protocol.h"
#include "vasculab/devices/transport.h"
#include "vasculab/haptics/device.h"

namespace vasculab {

struct ProtocolDeviceOptions {
  int missed_reports_to_fault = 20;   ///< consecutive polls without a report -> Faulted (timeout)
  int bad_reports_to_fault = 3;       ///< consecutive garbled reports -> Faulted (bad report)
  int64_t reconnect_us = 100000;      ///< while unplugged, try to re-open this often
  uint16_t watchdog_ms = 100;         ///< the device zeroes its motors when we are silent this long
  bool home_on_connect = true;        ///< send the home command on connect and after a re-plug
  bool reconnect = true;              ///< re-open an unplugged transport (false: a replay's end is final)
};

class ProtocolDevice : public HapticDevice {
 public:
  /// `transport` is owned; `caps` describes the device (kind, name, channels, limits).
  ProtocolDevice(std::unique_ptr<Transport> transport, DeviceCapabilities caps, ProtocolDeviceOptions options = {});
  ~ProtocolDevice() override;

  const DeviceCapabilities& capabilities() const override { return caps_; }
  bool connect() override;
  bool home() override;
  bool enable_forces(bool on) override;
  bool poll(int64_t now_us, DeviceReading& out) override;
  bool submit(const DeviceCommand& command) override;
  void close() override;

  Transport& transport() { return *transport_; }
  int64_t bad_reports() const { return bad_reports_total_; }
  int64_t sequence_gaps() const { return sequence_gaps_; }

 private:
  std::unique_ptr<Transport> transport_;
  DeviceCapabilities caps_;
  ProtocolDeviceOptions o_;
  uint8_t buf_[64] = {};
  uint8_t out_[protocol::kOutputReportSize] = {};
  uint16_t out_sequence_ = 0;
  bool have_sequence_ = false;
  uint16_t last_sequence_ = 0;
  int missed_ = 0, bad_ = 0;
  int64_t bad_reports_total_ = 0, sequence_gaps_ = 0;
  int64_t last_reconnect_us_ = 0;
  bool closed_ = true;  // by the host (close), or never connected: no re-plug attempts
  DeviceReading last_{};
};

}  // namespace vasculab
