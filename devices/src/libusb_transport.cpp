#include "vasculab/devices/libusb_transport.h"

#include <libusb.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <mutex>
#include <thread>

#include "report_ring.h"

namespace vasculab {

namespace {

// HID class requests (HID 1.11, section 7.2)
constexpr uint8_t kHidGetReport = 0x01;
constexpr uint8_t kHidSetReport = 0x09;
constexpr uint16_t kHidReportOutput = 2;
constexpr uint16_t kHidReportFeature = 3;
constexpr unsigned kControlTimeoutMs = 1000;

TransportStatus status_of(int libusb_error) {
  if (libusb_error >= 0) return TransportStatus::kOk;
  if (libusb_error == LIBUSB_ERROR_NO_DEVICE) return TransportStatus::kDisconnected;
  if (libusb_error == LIBUSB_ERROR_TIMEOUT) return TransportStatus::kTimeout;
  return TransportStatus::kError;
}

std::string string_descriptor(libusb_device_handle* handle, uint8_t index) {
  if (index == 0) return {};
  unsigned char text[256];
  const int n = libusb_get_string_descriptor_ascii(handle, index, text, sizeof(text));
  return n > 0 ? std::string(reinterpret_cast<const char*>(text), size_t(n)) : std::string();
}

}  // namespace

std::vector<DeviceInfo> enumerate_usb(uint16_t vid, uint16_t pid) {
  std::vector<DeviceInfo> devices;
  libusb_context* context = nullptr;
  if (libusb_init(&context) != 0) return devices;
  libusb_device** list = nullptr;
  const ssize_t count = libusb_get_device_list(context, &list);
  for (ssize_t i = 0; i < count; ++i) {
    libusb_device_descriptor descriptor;
    if (libusb_get_device_descriptor(list[i], &descriptor) != 0) continue;
    if ((vid != 0 && descriptor.idVendor != vid) || (pid != 0 && descriptor.idProduct != pid)) continue;
    DeviceInfo info;
    info.vendor_id = descriptor.idVendor;
    info.product_id = descriptor.idProduct;
    info.path = "usb:" + std::to_string(libusb_get_bus_number(list[i])) + "-" +
                std::to_string(libusb_get_device_address(list[i]));
    // strings need the device opened: left empty where permissions do not allow it
    libusb_device_handle* handle = nullptr;
    if (libusb_open(list[i], &handle) == 0) {
      info.serial = string_descriptor(handle, descriptor.iSerialNumber);
      info.manufacturer = string_descriptor(handle, descriptor.iManufacturer);
      info.product = string_descriptor(handle, descriptor.iProduct);
      libusb_close(handle);
    }
    devices.push_back(std::move(info));
  }
  if (count >= 0) libusb_free_device_list(list, 1);
  libusb_exit(context);
  return devices;
}

struct LibusbTransport::Impl {
  DeviceSelector selector;
  LibusbOptions options;
  std::string name;

  libusb_context* context = nullptr;
  libusb_device_handle* handle = nullptr;
  int interface_number = -1;
  uint8_t endpoint_in = 0;
  uint8_t endpoint_out = 0;  // 0: none, writes go as SET_REPORT
  size_t packet_in = 0;
  size_t packet_out = 0;

  std::vector<libusb_transfer*> transfers_in;
  std::vector<uint8_t> buffers_in;
  libusb_transfer* transfer_out = nullptr;
  std::vector<uint8_t> buffer_out;

  std::mutex mutex;  // guards everything below; the callbacks take it too
  std::condition_variable changed;
  std::unique_ptr<detail::ReportRing> ring;
  int in_flight = 0;
  bool stopping = false;
  bool disconnected = false;
  bool out_busy = false;
  int out_status = 0;  // libusb_transfer_status of the last OUT transfer
  size_t out_actual = 0;
  uint64_t transfer_errors = 0;
  uint64_t overflows = 0;
  int consecutive_errors = 0;

  std::atomic<bool> stop_events{false};
  std::thread events;
  detail::ErrorText error;

  // completion of an IN transfer, on the event thread
  static void LIBUSB_CALL on_in(libusb_transfer* t) {
    Impl& u = *static_cast<Impl*>(t->user_data);
    std::lock_guard<std::mutex> lock(u.mutex);
    switch (t->status) {
      case LIBUSB_TRANSFER_COMPLETED:
        u.consecutive_errors = 0;
        if (t->actual_length > 0 && !u.ring->push(t->buffer, size_t(t->actual_length))) ++u.overflows;
        break;
      case LIBUSB_TRANSFER_NO_DEVICE:
        u.disconnected = true;
        break;
      case LIBUSB_TRANSFER_CANCELLED:
        break;
      default:  // error, stall, timeout, overflow: count and go on
        ++u.transfer_errors;
        ++u.consecutive_errors;
        break;
    }
    bool resubmit = !u.stopping && !u.disconnected && t->status != LIBUSB_TRANSFER_CANCELLED &&
                    u.consecutive_errors < 100;
    if (resubmit) {
      const int rc = libusb_submit_transfer(t);
      if (rc == LIBUSB_ERROR_NO_DEVICE) u.disconnected = true;
      if (rc != 0) resubmit = false;
    }
    if (!resubmit) --u.in_flight;
    u.changed.notify_all();
  }

  // completion of the OUT transfer, on the event thread
  static void LIBUSB_CALL on_out(libusb_transfer* t) {
    Impl& u = *static_cast<Impl*>(t->user_data);
    std::lock_guard<std::mutex> lock(u.mutex);
    u.out_status = t->status;
    u.out_actual = size_t(t->actual_length);
    if (t->status == LIBUSB_TRANSFER_NO_DEVICE) u.disconnected = true;
    u.out_busy = false;
    u.changed.notify_all();
  }

  // finds the device, and the first interface with an interrupt IN endpoint; libusb error or 0
  int find_device(libusb_device_handle*& found);
  int find_endpoints();
  void release();
};

int LibusbTransport::Impl::find_device(libusb_device_handle*& found) {
  found = nullptr;
  libusb_device** list = nullptr;
  const ssize_t count = libusb_get_device_list(context, &list);
  if (count < 0) return int(count);
  int last_error = LIBUSB_ERROR_NOT_FOUND;
  for (ssize_t i = 0; i < count && found == nullptr; ++i) {
    libusb_device_descriptor d;
    if (libusb_get_device_descriptor(list[i], &d) != 0) continue;
    if (d.idVendor != selector.vendor_id || d.idProduct != selector.product_id) continue;
    libusb_device_handle* h = nullptr;
    const int rc = libusb_open(list[i], &h);
    if (rc != 0) {
      last_error = rc;
      continue;
    }
    if (!selector.serial.empty() && string_descriptor(h, d.iSerialNumber) != selector.serial) {
      libusb_close(h);
      continue;
    }
    found = h;
  }
  libusb_free_device_list(list, 1);
  return found != nullptr ? 0 : last_error;
}

int LibusbTransport::Impl::find_endpoints() {
  libusb_config_descriptor* config = nullptr;
  const int rc = libusb_get_active_config_descriptor(libusb_get_device(handle), &config);
  if (rc != 0) return rc;
  for (uint8_t i = 0; i < config->bNumInterfaces && endpoint_in == 0; ++i) {
    if (config->interface[i].num_altsetting < 1) continue;
    const libusb_interface_descriptor& alt = config->interface[i].altsetting[0];
    uint8_t in = 0, out = 0;
    size_t in_size = 0, out_size = 0;
    for (uint8_t e = 0; e < alt.bNumEndpoints; ++e) {
      const libusb_endpoint_descriptor& ep = alt.endpoint[e];
      if ((ep.bmAttributes & LIBUSB_TRANSFER_TYPE_MASK) != LIBUSB_TRANSFER_TYPE_INTERRUPT) continue;
      if ((ep.bEndpointAddress & LIBUSB_ENDPOINT_DIR_MASK) == LIBUSB_ENDPOINT_IN) {
        if (in == 0) in = ep.bEndpointAddress, in_size = ep.wMaxPacketSize & 0x7FF;
      } else if (out == 0) {
        out = ep.bEndpointAddress, out_size = ep.wMaxPacketSize & 0x7FF;
      }
    }
    if (in != 0) {
      interface_number = alt.bInterfaceNumber;
      endpoint_in = in;
      endpoint_out = out;
      packet_in = in_size > 0 ? in_size : 64;
      packet_out = out_size > 0 ? out_size : 64;
    }
  }
  libusb_free_config_descriptor(config);
  return endpoint_in != 0 ? 0 : LIBUSB_ERROR_NOT_FOUND;
}

// undoes open() from whatever point it reached; the event thread is stopped by the caller
void LibusbTransport::Impl::release() {
  for (libusb_transfer* t : transfers_in) libusb_free_transfer(t);
  transfers_in.clear();
  if (transfer_out != nullptr) libusb_free_transfer(transfer_out);
  transfer_out = nullptr;
  if (handle != nullptr) {
    if (interface_number >= 0) libusb_release_interface(handle, interface_number);
    libusb_close(handle);
  }
  handle = nullptr;
  interface_number = -1;
  endpoint_in = endpoint_out = 0;
  if (context != nullptr) libusb_exit(context);
  context = nullptr;
  std::lock_guard<std::mutex> lock(mutex);
  ring.reset();
}

LibusbTransport::LibusbTransport(DeviceSelector selector, LibusbOptions options)
    : impl_(std::make_unique<Impl>()) {
  impl_->selector = std::move(selector);
  impl_->options = options;
  if (impl_->options.transfers_in_flight < 1) impl_->options.transfers_in_flight = 1;
  if (impl_->options.ring_reports < 1) impl_->options.ring_reports = 1;
  impl_->name = format_device_selector(impl_->selector);
}

LibusbTransport::~LibusbTransport() { close(); }

TransportStatus LibusbTransport::open() {
  Impl& u = *impl_;
  if (u.handle != nullptr) return TransportStatus::kOk;
  const char* who = u.name.c_str();
  int rc = libusb_init(&u.context);
  if (rc != 0) {
    u.context = nullptr;
    u.error.set("libusb %s: libusb_init failed: %s", who, libusb_strerror(libusb_error(rc)));
    return TransportStatus::kError;
  }
  rc = u.find_device(u.handle);
  if (rc != 0) {
    if (rc == LIBUSB_ERROR_NOT_FOUND) {
      u.error.set("libusb %s: no USB device with that VID:PID%s is connected (enumerate_usb lists them)",
                  who, u.selector.serial.empty() ? "" : " and serial");
    } else {
      u.error.set("libusb %s: cannot open the device: %s%s", who, libusb_strerror(libusb_error(rc)),
                  rc == LIBUSB_ERROR_ACCESS ? " (a udev rule must grant access to /dev/bus/usb)" : "");
    }
    u.release();
    return rc == LIBUSB_ERROR_NO_DEVICE ? TransportStatus::kDisconnected : TransportStatus::kError;
  }
  rc = u.find_endpoints();
  if (rc != 0) {
    u.error.set("libusb %s: no interface with an interrupt IN endpoint", who);
    u.release();
    return TransportStatus::kError;
  }
  libusb_set_auto_detach_kernel_driver(u.handle, 1);
  const int claimed_interface = u.interface_number;
  u.interface_number = -1;  // not claimed yet
  rc = libusb_claim_interface(u.handle, claimed_interface);
  if (rc != 0) {
    u.error.set("libusb %s: cannot claim interface %d: %s", who, claimed_interface,
                libusb_strerror(libusb_error(rc)));
    u.release();
    return status_of(rc) == TransportStatus::kDisconnected ? TransportStatus::kDisconnected
                                                           : TransportStatus::kError;
  }
  u.interface_number = claimed_interface;

  // every buffer of the steady state, allocated now
  u.ring = std::make_unique<detail::ReportRing>(u.options.ring_reports, u.packet_in);
  const int n = u.options.transfers_in_flight;
  u.buffers_in.assign(size_t(n) * u.packet_in, 0);
  u.stopping = false;
  u.disconnected = false;
  u.in_flight = 0;
  u.consecutive_errors = 0;
  for (int i = 0; i < n; ++i) {
    libusb_transfer* t = libusb_alloc_transfer(0);
    if (t == nullptr) break;
    libusb_fill_interrupt_transfer(t, u.handle, u.endpoint_in, &u.buffers_in[size_t(i) * u.packet_in],
                                   int(u.packet_in), &Impl::on_in, &u, 0);
    u.transfers_in.push_back(t);
  }
  if (u.endpoint_out != 0) {
    u.buffer_out.assign(u.packet_out, 0);
    u.transfer_out = libusb_alloc_transfer(0);
  }
  for (libusb_transfer* t : u.transfers_in) {
    rc = libusb_submit_transfer(t);
    if (rc != 0) break;
    ++u.in_flight;
  }
  if (rc != 0 || u.in_flight == 0) {
    u.error.set("libusb %s: cannot submit the IN transfers: %s", who,
                libusb_strerror(libusb_error(rc != 0 ? rc : LIBUSB_ERROR_NO_MEM)));
    // cancel those already submitted and let them come back before freeing
    u.stopping = true;
    for (libusb_transfer* t : u.transfers_in) libusb_cancel_transfer(t);
    for (int k = 0; k < 100 && u.in_flight > 0; ++k) {
      timeval tv{0, 10000};
      libusb_handle_events_timeout_completed(u.context, &tv, nullptr);
    }
    if (u.in_flight > 0) u.transfers_in.clear();  // still owned by libusb: leak rather than free
    u.release();
    return status_of(rc) == TransportStatus::kDisconnected ? TransportStatus::kDisconnected
                                                           : TransportStatus::kError;
  }

  // the event thread: completions land in the ring whether or not anyone is reading
  u.stop_events = false;
  u.events = std::thread([&u]() {
    while (!u.stop_events) {
      timeval tv{0, 100000};
      libusb_handle_events_timeout_completed(u.context, &tv, nullptr);
    }
  });
  return TransportStatus::kOk;
}

void LibusbTransport::close() {
  Impl& u = *impl_;
  if (u.handle == nullptr) return;
  {
    std::unique_lock<std::mutex> lock(u.mutex);
    u.stopping = true;
    for (libusb_transfer* t : u.transfers_in) libusb_cancel_transfer(t);
    if (u.out_busy && u.transfer_out != nullptr) libusb_cancel_transfer(u.transfer_out);
    // the event thread brings the cancelled transfers back
    u.changed.wait_for(lock, std::chrono::seconds(2), [&u]() { return u.in_flight == 0 && !u.out_busy; });
    if (u.in_flight > 0) u.transfers_in.clear();  // still owned by libusb: leak rather than free
    if (u.out_busy) u.transfer_out = nullptr;
  }
  u.stop_events = true;
  libusb_interrupt_event_handler(u.context);
  if (u.events.joinable()) u.events.join();
  u.release();
  u.changed.notify_all();
}

bool LibusbTransport::is_open() const { return impl_->handle != nullptr; }

TransportStatus LibusbTransport::read(uint8_t* buf, size_t capacity, size_t& length, int timeout_ms) {
  using Clock = std::chrono::steady_clock;
  Impl& u = *impl_;
  length = 0;
  const Clock::time_point deadline = Clock::now() + std::chrono::milliseconds(timeout_ms > 0 ? timeout_ms : 0);
  std::unique_lock<std::mutex> lock(u.mutex);
  for (;;) {
    if (u.ring == nullptr || u.stopping) {
      u.error.set("libusb %s: read on a closed transport", u.name.c_str());
      return TransportStatus::kError;
    }
    // reports that arrived before an unplug are still delivered
    if (u.ring->pop(buf, capacity, length)) return TransportStatus::kOk;
    if (u.disconnected) {
      u.error.set("libusb %s: the device is gone (LIBUSB_TRANSFER_NO_DEVICE)", u.name.c_str());
      return TransportStatus::kDisconnected;
    }
    if (u.in_flight == 0) {
      u.error.set("libusb %s: no IN transfer left after %llu transfer errors", u.name.c_str(),
                  static_cast<unsigned long long>(u.transfer_errors));
      return TransportStatus::kError;
    }
    if (timeout_ms == 0 || (timeout_ms > 0 && Clock::now() >= deadline)) return TransportStatus::kTimeout;
    if (timeout_ms < 0) {
      u.changed.wait(lock);
    } else {
      u.changed.wait_until(lock, deadline);
    }
  }
}

TransportStatus LibusbTransport::write(const uint8_t* data, size_t length) {
  Impl& u = *impl_;
  if (u.handle == nullptr) {
    u.error.set("libusb %s: write on a closed transport", u.name.c_str());
    return TransportStatus::kError;
  }
  if (length == 0) {
    u.error.set("libusb %s: write of 0 bytes; accepted: 1 or more", u.name.c_str());
    return TransportStatus::kError;
  }
  if (u.transfer_out == nullptr) {
    // no OUT endpoint: HID SET_REPORT(output) on the control pipe, report id in data[0]
    const uint8_t id = data[0];
    const uint8_t* payload = id == 0 ? data + 1 : data;
    const uint16_t size = uint16_t(id == 0 ? length - 1 : length);
    const int rc = libusb_control_transfer(
        u.handle, LIBUSB_ENDPOINT_OUT | LIBUSB_REQUEST_TYPE_CLASS | LIBUSB_RECIPIENT_INTERFACE,
        kHidSetReport, uint16_t((kHidReportOutput << 8) | id), uint16_t(u.interface_number),
        const_cast<uint8_t*>(payload), size, kControlTimeoutMs);
    if (rc < 0) u.error.set("libusb %s: SET_REPORT failed: %s", u.name.c_str(), libusb_strerror(libusb_error(rc)));
    return status_of(rc);
  }
  std::unique_lock<std::mutex> lock(u.mutex);
  if (u.disconnected) return TransportStatus::kDisconnected;
  if (u.stopping) return TransportStatus::kError;
  if (u.out_busy) {
    u.error.set("libusb %s: the previous write is still in flight", u.name.c_str());
    return TransportStatus::kError;
  }
  if (length > u.packet_out) {
    u.error.set("libusb %s: write of %zu bytes; accepted: 1 to %zu (the OUT endpoint's packet)",
                u.name.c_str(), length, u.packet_out);
    return TransportStatus::kError;
  }
  std::memcpy(u.buffer_out.data(), data, length);
  libusb_fill_interrupt_transfer(u.transfer_out, u.handle, u.endpoint_out, u.buffer_out.data(), int(length),
                                 &Impl::on_out, &u, 0);
  const int rc = libusb_submit_transfer(u.transfer_out);
  if (rc != 0) {
    if (rc == LIBUSB_ERROR_NO_DEVICE) u.disconnected = true;
    u.error.set("libusb %s: cannot submit the OUT transfer: %s", u.name.c_str(), libusb_strerror(libusb_error(rc)));
    return status_of(rc);
  }
  u.out_busy = true;
  const bool done = u.changed.wait_for(lock, std::chrono::milliseconds(u.options.write_timeout_ms),
                                       [&u]() { return !u.out_busy; });
  if (!done) {
    libusb_cancel_transfer(u.transfer_out);
    u.changed.wait_for(lock, std::chrono::seconds(1), [&u]() { return !u.out_busy; });
    u.error.set("libusb %s: write timed out after %d ms", u.name.c_str(), u.options.write_timeout_ms);
    return TransportStatus::kTimeout;
  }
  if (u.out_status == LIBUSB_TRANSFER_COMPLETED) return TransportStatus::kOk;
  if (u.out_status == LIBUSB_TRANSFER_NO_DEVICE) return TransportStatus::kDisconnected;
  u.error.set("libusb %s: OUT transfer failed: %s", u.name.c_str(),
              libusb_error_name(u.out_status));
  return TransportStatus::kError;
}

TransportStatus LibusbTransport::get_feature(uint8_t* buf, size_t capacity, size_t& length) {
  Impl& u = *impl_;
  length = 0;
  if (u.handle == nullptr || capacity == 0) {
    u.error.set("libusb %s: get_feature on a closed transport or with no room", u.name.c_str());
    return TransportStatus::kError;
  }
  const uint8_t id = buf[0];
  uint8_t* payload = id == 0 ? buf + 1 : buf;
  const uint16_t room = uint16_t(id == 0 ? capacity - 1 : capacity);
  const int rc = libusb_control_transfer(
      u.handle, LIBUSB_ENDPOINT_IN | LIBUSB_REQUEST_TYPE_CLASS | LIBUSB_RECIPIENT_INTERFACE, kHidGetReport,
      uint16_t((kHidReportFeature << 8) | id), uint16_t(u.interface_number), payload, room, kControlTimeoutMs);
  if (rc < 0) {
    u.error.set("libusb %s: GET_REPORT(feature %u) failed: %s", u.name.c_str(), unsigned(id),
                libusb_strerror(libusb_error(rc)));
    return status_of(rc);
  }
  length = size_t(rc) + (id == 0 ? 1 : 0);
  return TransportStatus::kOk;
}

TransportStatus LibusbTransport::set_feature(const uint8_t* data, size_t length) {
  Impl& u = *impl_;
  if (u.handle == nullptr || length == 0) {
    u.error.set("libusb %s: set_feature on a closed transport or of 0 bytes", u.name.c_str());
    return TransportStatus::kError;
  }
  const uint8_t id = data[0];
  const uint8_t* payload = id == 0 ? data + 1 : data;
  const uint16_t size = uint16_t(id == 0 ? length - 1 : length);
  const int rc = libusb_control_transfer(
      u.handle, LIBUSB_ENDPOINT_OUT | LIBUSB_REQUEST_TYPE_CLASS | LIBUSB_RECIPIENT_INTERFACE, kHidSetReport,
      uint16_t((kHidReportFeature << 8) | id), uint16_t(u.interface_number), const_cast<uint8_t*>(payload),
      size, kControlTimeoutMs);
  if (rc < 0) {
    u.error.set("libusb %s: SET_REPORT(feature %u) failed: %s", u.name.c_str(), unsigned(id),
                libusb_strerror(libusb_error(rc)));
  }
  return status_of(rc);
}

std::string LibusbTransport::description() const { return "libusb " + impl_->name; }

std::string LibusbTransport::last_error() const { return impl_->error.get(); }

}  // namespace vasculab
