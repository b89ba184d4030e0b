#pragma once
// A transport moves whole reports between the host and one input device: a HID device through
// hidapi, a raw USB device through libusb, an in-process mock, or a recorded session played back.
// The haptics loop calls read() and write() at 1 kHz, so those two never throw and never
// allocate once the transport is open; everything else (open, enumeration, parsing) may.
#include <cstddef>
#include <cstdint>
#include <string>

namespace vasculab {

/// The outcome of a transport call. kTimeout: nothing arrived in time (not a fault);
/// kDisconnected: the device is gone (unplugged, end of a replay) and later calls keep saying so
/// until it is reopened (or replugged, for the mock); kError: any other failure, see last_error().
enum class TransportStatus { kOk, kTimeout, kDisconnected, kError };

/// The status as a short lowercase word ("ok", "timeout", "disconnected", "error").
const char* to_string(TransportStatus status);

/// One device as enumeration finds it. Strings are UTF-8 (empty when the device does not report
/// them); usage_page and usage are HID-only (0 for raw USB); interface_number is -1 when unknown.
struct DeviceInfo {
  uint16_t vendor_id = 0;
  uint16_t product_id = 0;
  std::string serial;
  std::string manufacturer;
  std::string product;
  std::string path;  // platform path (hidraw node, or "usb:<bus>-<address>" for libusb)
  uint16_t usage_page = 0;
  uint16_t usage = 0;
  int interface_number = -1;
};

/// Which device to open: a vendor and product id, and optionally a serial number (empty: the
/// first device with that VID:PID).
struct DeviceSelector {
  uint16_t vendor_id = 0;
  uint16_t product_id = 0;
  std::string serial;
};

/// Parses "VID:PID" or "VID:PID:SERIAL" with VID and PID as 1 to 4 hexadecimal digits
/// ("046d:c52b", "0x046d:0xc52b:AB12"). Throws InputError naming `subject` (an option or a field)
/// and the accepted form when the text does not parse.
DeviceSelector parse_device_selector(const std::string& text, const std::string& subject = "device");

/// "vvvv:pppp" in lowercase hex, with ":serial" appended when a serial is given.
std::string format_device_selector(const DeviceSelector& selector);

/// The abstract transport. Implementations close themselves in their destructors; close() is
/// idempotent. One thread at a time calls read() and write() (the loop); last_error(),
/// description() and is_open() may be called from any thread. open() and close() must not run
/// while the loop is inside read() or write() (stop the loop first); MockTransport alone allows it.
class Transport {
 public:
  virtual ~Transport() = default;
  Transport() = default;
  Transport(const Transport&) = delete;
  Transport& operator=(const Transport&) = delete;

  /// Opens the device and allocates every buffer the steady state needs. Returns kOk, or
  /// kDisconnected / kError with last_error() saying why. Opening an open transport returns kOk.
  virtual TransportStatus open() = 0;
  /// Releases the device; safe to call twice and on a transport that never opened.
  virtual void close() = 0;
  virtual bool is_open() const = 0;

  /// Reads one input report of at most `capacity` bytes into `buf`, setting `length` to its size in
  /// bytes (longer reports are truncated to `capacity`). Waits up to `timeout_ms` milliseconds
  /// (0: do not wait, negative: wait without limit) and returns kTimeout when none arrived, with
  /// `length` 0. Never throws; does not allocate once open.
  virtual TransportStatus read(uint8_t* buf, size_t capacity, size_t& length, int timeout_ms) = 0;
  /// Writes one output report of `length` bytes (for HID, data[0] is the report id, 0 when the
  /// device does not number its reports). Never throws; does not allocate once open.
  virtual TransportStatus write(const uint8_t* data, size_t length) = 0;
  /// Reads a feature report into `buf` (`capacity` bytes): buf[0] holds the report id to ask for on
  /// entry, and `length` is the size in bytes on return, report id included. May block and
  /// allocate: not for the real-time loop.
  virtual TransportStatus get_feature(uint8_t* buf, size_t capacity, size_t& length) = 0;
  /// Sends a feature report of `length` bytes, data[0] being the report id. May block and
  /// allocate: not for the real-time loop.
  virtual TransportStatus set_feature(const uint8_t* data, size_t length) = 0;

  /// Re-opens the device after it went away (kDisconnected: a re-plug): by default close() then
  /// open(). Decorators keep their own state (a RecordingTransport keeps its record going). May
  /// block and allocate: called while the device is gone, not in the steady state.
  virtual TransportStatus reopen() {
    close();
    return open();
  }

  /// A human-readable name for logs ("hidapi 046d:c52b", "mock", "replay run.vdr").
  virtual std::string description() const = 0;
  /// The reason for the last failure (empty when none yet).
  virtual std::string last_error() const = 0;
};

}  // namespace vasculab
