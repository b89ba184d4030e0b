#pragma once
// A raw USB device through libusb-1.0 with asynchronous interrupt transfers. libusb itself stays
// inside the .cpp.
#include <memory>
#include <string>
#include <vector>

#include "vasculab/devices/transport.h"

namespace vasculab {

/// USB devices present now, filtered by vendor and product id (0 matches any). Strings are read
/// only where the device can be opened (else empty). Returns an empty list when libusb cannot
/// initialise (no USB in a container); never throws.
std::vector<DeviceInfo> enumerate_usb(uint16_t vid = 0, uint16_t pid = 0);

/// Sizes of the libusb transport's buffers.
struct LibusbOptions {
  int transfers_in_flight = 4;  // IN transfers kept submitted at all times
  size_t ring_reports = 256;    // completed reports waiting for read()
  int write_timeout_ms = 100;   // how long write() waits for its OUT transfer
};

/// The first interface with an interrupt IN endpoint is claimed (the kernel driver detached while
/// claimed). A small event thread runs libusb_handle_events_timeout_completed, so transfers keep
/// completing into the ring whether or not read() is waiting; read() only waits on the ring.
class LibusbTransport final : public Transport {
 public:
  explicit LibusbTransport(DeviceSelector selector, LibusbOptions options = {});
  ~LibusbTransport() override;

  /// Opens the first device matching the selector, claims its interface and submits the IN
  /// transfers; kError (kDisconnected when it vanished) with last_error() naming the VID:PID.
  TransportStatus open() override;
  void close() override;
  bool is_open() const override;
  TransportStatus read(uint8_t* buf, size_t capacity, size_t& length, int timeout_ms) override;
  /// Sends through the interrupt OUT endpoint with a preallocated transfer, or as a HID
  /// SET_REPORT(output) control transfer when the interface has none (that one allocates).
  TransportStatus write(const uint8_t* data, size_t length) override;
  /// HID GET_REPORT / SET_REPORT(feature) control transfers on the claimed interface.
  TransportStatus get_feature(uint8_t* buf, size_t capacity, size_t& length) override;
  TransportStatus set_feature(const uint8_t* data, size_t length) override;
  std::string description() const override;
  std::string last_error() const override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vasculab
