#include "vasculab/devices/hidapi_transport.h"

#include <hidapi.h>

#include <cerrno>
#include <cstring>
#include <cwchar>
#include <mutex>

#include "report_ring.h"

namespace vasculab {

namespace {

// hid_init once per process; hid_exit is left to process exit (other transports may be open)
bool hid_ready() {
  static const bool ok = hid_init() == 0;
  return ok;
}

// wide to narrow without allocating: UTF-8 for the characters below U+0800, '?' beyond
void narrow_into(const wchar_t* text, char* out, size_t capacity) {
  size_t n = 0;
  if (text != nullptr) {
    for (; *text != 0 && n + 3 < capacity; ++text) {
      const unsigned c = unsigned(*text);
      if (c < 0x80) {
        out[n++] = char(c);
      } else if (c < 0x800) {
        out[n++] = char(0xC0 | (c >> 6));
        out[n++] = char(0x80 | (c & 0x3F));
      } else {
        out[n++] = '?';
      }
    }
  }
  out[n] = 0;
}

std::string narrow(const wchar_t* text) {
  char buffer[512];
  narrow_into(text, buffer, sizeof(buffer));
  return buffer;
}

}  // namespace

std::vector<DeviceInfo> enumerate_hid(uint16_t vid, uint16_t pid) {
  std::vector<DeviceInfo> devices;
  if (!hid_ready()) return devices;
  hid_device_info* list = hid_enumerate(vid, pid);
  for (hid_device_info* d = list; d != nullptr; d = d->next) {
    DeviceInfo info;
    info.vendor_id = d->vendor_id;
    info.product_id = d->product_id;
    info.serial = narrow(d->serial_number);
    info.manufacturer = narrow(d->manufacturer_string);
    info.product = narrow(d->product_string);
    info.path = d->path != nullptr ? d->path : "";
    info.usage_page = d->usage_page;
    info.usage = d->usage;
    info.interface_number = d->interface_number;
    devices.push_back(std::move(info));
  }
  hid_free_enumeration(list);
  return devices;
}

struct HidapiTransport::Impl {
  DeviceSelector selector;
  std::string name;  // "vvvv:pppp[:serial]"
  mutable std::mutex mutex;  // guards device against open/close from another thread
  hid_device* device = nullptr;
  bool disconnected = false;
  detail::ErrorText error;

  // records hidapi's reason for a failure on the device (no allocation)
  void fail(const char* what) {
    char reason[256];
    narrow_into(device != nullptr ? hid_error(device) : hid_error(nullptr), reason, sizeof(reason));
    error.set("hidapi %s: %s failed: %s", name.c_str(), what, reason[0] != 0 ? reason : "unknown error");
  }
};

HidapiTransport::HidapiTransport(DeviceSelector selector) : impl_(std::make_unique<Impl>()) {
  impl_->selector = std::move(selector);
  impl_->name = format_device_selector(impl_->selector);
}

HidapiTransport::~HidapiTransport() { close(); }

TransportStatus HidapiTransport::open() {
  Impl& h = *impl_;
  std::lock_guard<std::mutex> lock(h.mutex);
  if (h.device != nullptr) return TransportStatus::kOk;
  if (!hid_ready()) {
    h.error.set("hidapi %s: hid_init failed", h.name.c_str());
    return TransportStatus::kError;
  }
  // enumerate everything and match here: the path then says which device, and "not present"
  // reads differently from "present but not openable"
  std::string path;
  for (const DeviceInfo& d : enumerate_hid()) {
    if (d.vendor_id != h.selector.vendor_id || d.product_id != h.selector.product_id) continue;
    if (!h.selector.serial.empty() && d.serial != h.selector.serial) continue;
    path = d.path;
    break;
  }
  if (path.empty()) {
    h.error.set("hidapi %s: no HID device with that VID:PID%s is connected (enumerate_hid lists them)",
                h.name.c_str(), h.selector.serial.empty() ? "" : " and serial");
    return TransportStatus::kError;
  }
  h.device = hid_open_path(path.c_str());
  if (h.device == nullptr) {
    char reason[256];
    narrow_into(hid_error(nullptr), reason, sizeof(reason));
    h.error.set("hidapi %s: cannot open %s (%s); check the permissions of /dev/hidraw* (a udev rule)",
                h.name.c_str(), path.c_str(), reason[0] != 0 ? reason : "no reason given");
    return TransportStatus::kError;
  }
  h.disconnected = false;
  return TransportStatus::kOk;
}

void HidapiTransport::close() {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  if (impl_->device != nullptr) hid_close(impl_->device);
  impl_->device = nullptr;
  impl_->disconnected = false;
}

bool HidapiTransport::is_open() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->device != nullptr;
}

TransportStatus HidapiTransport::read(uint8_t* buf, size_t capacity, size_t& length, int timeout_ms) {
  Impl& h = *impl_;
  length = 0;
  if (h.device == nullptr) {
    h.error.set("hidapi %s: read on a closed transport", h.name.c_str());
    return TransportStatus::kError;
  }
  if (h.disconnected) return TransportStatus::kDisconnected;
  const int n = hid_read_timeout(h.device, buf, capacity, timeout_ms < 0 ? -1 : timeout_ms);
  if (n > 0) {
    length = size_t(n);
    return TransportStatus::kOk;
  }
  if (n == 0) return TransportStatus::kTimeout;
  // hidraw reports an unplugged device as a failed read (poll error / ENODEV)
  h.fail("hid_read_timeout (device disconnected?)");
  h.disconnected = true;
  return TransportStatus::kDisconnected;
}

TransportStatus HidapiTransport::write(const uint8_t* data, size_t length) {
  Impl& h = *impl_;
  if (h.device == nullptr) {
    h.error.set("hidapi %s: write on a closed transport", h.name.c_str());
    return TransportStatus::kError;
  }
  if (h.disconnected) return TransportStatus::kDisconnected;
  errno = 0;
  const int n = hid_write(h.device, data, length);
  if (n >= 0) return TransportStatus::kOk;
  const int saved = errno;
  h.fail("hid_write");
  if (saved == ENODEV || saved == EPIPE || saved == EIO) {
    h.disconnected = true;
    return TransportStatus::kDisconnected;
  }
  return TransportStatus::kError;
}

TransportStatus HidapiTransport::get_feature(uint8_t* buf, size_t capacity, size_t& length) {
  Impl& h = *impl_;
  length = 0;
  std::lock_guard<std::mutex> lock(h.mutex);
  if (h.device == nullptr) {
    h.error.set("hidapi %s: get_feature on a closed transport", h.name.c_str());
    return TransportStatus::kError;
  }
  if (h.disconnected) return TransportStatus::kDisconnected;
  errno = 0;
  const int n = hid_get_feature_report(h.device, buf, capacity);
  if (n >= 0) {
    length = size_t(n);
    return TransportStatus::kOk;
  }
  const int saved = errno;
  h.fail("hid_get_feature_report");
  return saved == ENODEV ? TransportStatus::kDisconnected : TransportStatus::kError;
}

TransportStatus HidapiTransport::set_feature(const uint8_t* data, size_t length) {
  Impl& h = *impl_;
  std::lock_guard<std::mutex> lock(h.mutex);
  if (h.device == nullptr) {
    h.error.set("hidapi %s: set_feature on a closed transport", h.name.c_str());
    return TransportStatus::kError;
  }
  if (h.disconnected) return TransportStatus::kDisconnected;
  errno = 0;
  const int n = hid_send_feature_report(h.device, data, length);
  if (n >= 0) return TransportStatus::kOk;
  const int saved = errno;
  h.fail("hid_send_feature_report");
  return saved == ENODEV ? TransportStatus::kDisconnected : TransportStatus::kError;
}

std::string HidapiTransport::description() const { return "hidapi " + impl_->name; }

std::string HidapiTransport::last_error() const { return impl_->error.get(); }

}  // namespace vasculab
