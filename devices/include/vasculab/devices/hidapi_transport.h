#pragma once
// A HID device through hidapi's hidraw backend (Linux). hidapi itself stays inside the .cpp.
#include <memory>
#include <string>
#include <vector>

#include "vasculab/devices/transport.h"

namespace vasculab {

/// HID devices present now, filtered by vendor and product id (0 matches any). Returns an empty
/// list when there are none or hidapi cannot initialise; never throws on a missing device.
std::vector<DeviceInfo> enumerate_hid(uint16_t vid = 0, uint16_t pid = 0);

class HidapiTransport final : public Transport {
 public:
  /// Selects the device; nothing is opened until open().
  explicit HidapiTransport(DeviceSelector selector);
  ~HidapiTransport() override;

  /// Opens the first HID device matching the selector; kError with last_error() naming the
  /// VID:PID when none does or it cannot be opened (permissions of /dev/hidraw*).
  TransportStatus open() override;
  void close() override;
  bool is_open() const override;
  /// hid_read_timeout; after a failed read (the device unplugged) every call returns
  /// kDisconnected until the transport is closed and reopened.
  TransportStatus read(uint8_t* buf, size_t capacity, size_t& length, int timeout_ms) override;
  TransportStatus write(const uint8_t* data, size_t length) override;
  TransportStatus get_feature(uint8_t* buf, size_t capacity, size_t& length) override;
  TransportStatus set_feature(const uint8_t* data, size_t length) override;
  std::string description() const override;
  std::string last_error() const override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vasculab
