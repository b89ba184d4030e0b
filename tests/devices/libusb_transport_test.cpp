// libusb: enumeration (also of a device umockdev emulates), the failure paths that need no
// device, and (with libumockdev's API) a streamed exchange and hot-unplug of an emulated device
#include "vasculab/devices/libusb_transport.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstddef>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include "test_support.h"
#include "vasculab/devices/protocol.h"

#ifdef VASCULAB_HAVE_UMOCKDEV
#include <linux/usbdevice_fs.h>
#include <sys/ioctl.h>
#include <umockdev.h>

#include <cerrno>
#endif

namespace vasculab {
namespace {

const DeviceSelector kAbsent{0xdead, 0xbeef, ""};

TEST(LibusbTransport, EnumerationReturnsWithoutCrashing) {
  const std::vector<DeviceInfo> all = enumerate_usb();
  for (const DeviceInfo& d : all) EXPECT_EQ(d.path.rfind("usb:", 0), 0u) << d.path;
  EXPECT_TRUE(enumerate_usb(kAbsent.vendor_id, kAbsent.product_id).empty());
}

TEST(LibusbTransport, OpeningAnAbsentDeviceSaysSo) {
  LibusbTransport usb(kAbsent);
  EXPECT_EQ(usb.description(), "libusb dead:beef");
  const TransportStatus status = usb.open();
  EXPECT_TRUE(status == TransportStatus::kError || status == TransportStatus::kDisconnected);
  EXPECT_FALSE(usb.is_open());
  // either no device with that id, or libusb could not start at all (no USB in a container)
  const std::string error = usb.last_error();
  EXPECT_NE(error.find("dead:beef"), std::string::npos) << error;
  EXPECT_TRUE(error.find("no USB device") != std::string::npos ||
              error.find("libusb_init failed") != std::string::npos)
      << error;
  // open again after a failure: same answer, nothing leaked or left half-open
  EXPECT_NE(usb.open(), TransportStatus::kOk);
}

TEST(LibusbTransport, CallsOnAClosedTransportFailWithoutThrowing) {
  LibusbTransport usb(kAbsent);
  uint8_t buf[8] = {0};
  size_t length = 1;
  EXPECT_EQ(usb.read(buf, sizeof(buf), length, 0), TransportStatus::kError);
  EXPECT_EQ(length, 0u);
  EXPECT_EQ(usb.write(buf, 1), TransportStatus::kError);
  EXPECT_EQ(usb.get_feature(buf, sizeof(buf), length), TransportStatus::kError);
  EXPECT_EQ(usb.set_feature(buf, 1), TransportStatus::kError);
  EXPECT_NE(usb.last_error().find("closed"), std::string::npos);
  usb.close();
  usb.close();
}

// a USB device (dead:beef) as umockdev describes it: its sysfs attributes and the binary
// descriptors libusb reads (device; one configuration with a HID interface and interrupt
// endpoints 0x81 in and 0x02 out, 64 bytes each)
const char* kUmockdevUsb = R"(P: /devices/pci0000:00/0000:00:14.0/usb1/1-1
N: bus/usb/001/002
E: DEVNAME=/dev/bus/usb/001/002
E: DEVTYPE=usb_device
E: SUBSYSTEM=usb
E: BUSNUM=001
E: DEVNUM=002
E: PRODUCT=dead/beef/100
A: idVendor=dead
A: idProduct=beef
A: manufacturer=Vasculab
A: product=Test Handle
A: serial=SN42
A: busnum=1
A: devnum=2
A: bcdDevice=0100
A: bConfigurationValue=1
A: bNumConfigurations=1
A: speed=12
H: descriptors=1201000200000040ADDEEFBE000101020301090229000101008032090400000203000000092111010001221A000705810340000107050203400001
)";

// outside umockdev the test runs itself again under umockdev-run; inside, libusb enumerates the
// emulated device by its descriptors. (Its strings come by control transfers, which umockdev
// does not answer without a recorded exchange. The streamed exchange is below, with usbdevfs
// emulated through libumockdev's API: umockdev 0.17's recorded-ioctl replay holds one URB at a
// time, and the transport keeps several in flight.)
TEST(LibusbTransport, UmockdevEnumeratesAnEmulatedDevice) {
  if (!test::inside_umockdev()) {
    const std::filesystem::path dir = test::scratch_dir();
    std::ofstream(dir / "usb.umockdev") << kUmockdevUsb;
    const test::UmockdevRun run = test::run_self_under_umockdev("--device " + test::shell_quote((dir / "usb.umockdev").string()));
    if (!run.ran) GTEST_SKIP() << run.why;
    EXPECT_EQ(run.exit_code, 0) << run.log;
    return;
  }
  const std::vector<DeviceInfo> devices = enumerate_usb(0xdead, 0xbeef);
  ASSERT_EQ(devices.size(), 1u);
  EXPECT_EQ(devices[0].vendor_id, 0xdead);
  EXPECT_EQ(devices[0].product_id, 0xbeef);
  EXPECT_EQ(devices[0].path, "usb:1-2");
  EXPECT_TRUE(enumerate_usb(0xdead, 0xbeee).empty());
}

// --- usbdevfs emulated through libumockdev's API (run under umockdev-wrapper) ---

protocol::InputReport usb_report(int i) {
  protocol::InputReport r;
  r.sequence = static_cast<uint16_t>(500 + i);
  r.device_time_us = static_cast<uint32_t>(2000 * i + 1);
  r.channels[1].present = true;
  r.channels[1].depth_mm = -0.25 * i;  // exact in µm
  r.buttons = static_cast<uint16_t>(1u << (i % 16));
  r.deadman = true;
  return r;
}

std::vector<uint8_t> usb_report_bytes(int i) {
  std::vector<uint8_t> bytes(protocol::kInputReportSize);
  EXPECT_EQ(protocol::encode_input(usb_report(i), bytes.data()), protocol::DecodeStatus::kOk);
  return bytes;
}

std::vector<uint8_t> usb_command_bytes() {
  protocol::OutputReport o;
  o.sequence = 9;
  o.enable = true;
  o.channels[2].force_N = 0.75;
  o.channels[0].torque_Nmm = -2.5;
  o.watchdog_ms = 40;
  std::vector<uint8_t> bytes(protocol::kOutputReportSize);
  EXPECT_EQ(protocol::encode_output(o, bytes.data()), protocol::DecodeStatus::kOk);
  return bytes;
}

#ifdef VASCULAB_HAVE_UMOCKDEV

// what the emulated device does, in order: send an input report (an IN URB completes with it), or
// expect an output report (IN URBs wait until an OUT URB brings exactly these bytes)
struct UsbStep {
  bool in = true;
  std::vector<uint8_t> bytes;
};

// the USB device of kUmockdevUsb in a libumockdev testbed, with its usbdevfs node answered here
// the way the kernel answers it: any number of URBs in flight, reaped in completion order,
// DISCARDURB, and on unplug the URBs still in flight reaped with -ESHUTDOWN (kernel: the host
// controller flushes them), then ENODEV for every ioctl. umockdev's own replay of recorded
// ioctls (umockdev-run --ioctl) holds a single URB (its usbdevfs_reapurb_execute asserts
// "submit_node == NULL" on a second submit), which the transport's several IN transfers and its
// OUT transfer cannot keep to.
class EmulatedUsb {
 public:
  static constexpr const char* kSysPath = "/sys/devices/pci0000:00/0000:00:14.0/usb1/1-1";
  static constexpr const char* kNode = "/dev/bus/usb/001/002";

  explicit EmulatedUsb(std::vector<UsbStep> script) : script_(std::move(script)) {
    testbed_ = umockdev_testbed_new();
    GError* error = nullptr;
    if (!umockdev_testbed_add_from_string(testbed_, kUmockdevUsb, &error)) {
      fail(error);
      return;
    }
    handler_ = umockdev_ioctl_base_new();
    g_signal_connect(handler_, "handle-ioctl", G_CALLBACK(&EmulatedUsb::on_ioctl), this);
    if (!umockdev_testbed_attach_ioctl(testbed_, kNode, handler_, &error)) {
      fail(error);
      return;
    }
    ready_ = true;
  }

  ~EmulatedUsb() {
    if (handler_ != nullptr && !removed_) umockdev_testbed_detach_ioctl(testbed_, kNode, nullptr);
    if (handler_ != nullptr) g_object_unref(handler_);
    for (Urb& u : urbs_) release(u);
    g_object_unref(testbed_);
  }

  bool ready() const { return ready_; }
  const std::string& setup_error() const { return setup_error_; }

  // the device goes: a "remove" uevent, its sysfs entry and node deleted, URBs flushed
  void unplug() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      unplugged_ = true;
    }
    umockdev_testbed_uevent(testbed_, kSysPath, "remove");
    umockdev_testbed_remove_device(testbed_, kSysPath);
    removed_ = true;
  }

  // steps of the script done so far (input reports sent, output reports taken)
  size_t steps_done() {
    std::lock_guard<std::mutex> lock(mutex_);
    return next_;
  }
  // OUT URBs whose bytes were not the script's next output report, hex-dumped
  std::vector<std::string> unexpected_writes() {
    std::lock_guard<std::mutex> lock(mutex_);
    return unexpected_;
  }
  // the most URBs in flight at once
  size_t max_in_flight() {
    std::lock_guard<std::mutex> lock(mutex_);
    return max_in_flight_;
  }

 private:
  struct Urb {
    UMockdevIoctlData* urb = nullptr;     // the client's usbdevfs_urb, resolved
    UMockdevIoctlData* buffer = nullptr;  // its data buffer, resolved
    bool discarded = false;
  };

  void fail(GError* error) {
    setup_error_ = error != nullptr ? error->message : "unknown error";
    if (error != nullptr) g_error_free(error);
  }
  static void release(Urb& u) {
    if (u.buffer != nullptr) g_object_unref(u.buffer);
    if (u.urb != nullptr) g_object_unref(u.urb);
    u.buffer = u.urb = nullptr;
  }
  static usbdevfs_urb* urb_of(const Urb& u) { return reinterpret_cast<usbdevfs_urb*>(u.urb->data); }

  static gboolean on_ioctl(UMockdevIoctlBase*, UMockdevIoctlClient* client, gpointer self) {
    return static_cast<EmulatedUsb*>(self)->handle(client);
  }

  static std::string hex(const uint8_t* data, size_t n) {
    std::string s;
    char b[4];
    for (size_t i = 0; i < n; ++i) std::snprintf(b, sizeof b, "%02x ", data[i]), s += b;
    return s;
  }

  // on the testbed's worker thread
  gboolean handle(UMockdevIoctlClient* client) {
    const gulong request = umockdev_ioctl_client_get_request(client);
    UMockdevIoctlData* arg = umockdev_ioctl_client_get_arg(client);
    std::lock_guard<std::mutex> lock(mutex_);
    const bool reap = request == USBDEVFS_REAPURB || request == USBDEVFS_REAPURBNDELAY;
    if (unplugged_ && !reap) {
      umockdev_ioctl_client_complete(client, -1, ENODEV);
      return TRUE;
    }
    switch (request) {
      case USBDEVFS_GET_CAPABILITIES: {
        UMockdevIoctlData* caps = umockdev_ioctl_data_resolve(arg, 0, sizeof(uint32_t), nullptr);
        const uint32_t value = USBDEVFS_CAP_REAP_AFTER_DISCONNECT;
        std::memcpy(caps->data, &value, sizeof value);
        umockdev_ioctl_client_complete(client, 0, 0);
        g_object_unref(caps);
        return TRUE;
      }
      case USBDEVFS_GETDRIVER:
      case USBDEVFS_IOCTL:  // no kernel driver bound: nothing to detach
        umockdev_ioctl_client_complete(client, -1, ENODATA);
        return TRUE;
      case USBDEVFS_DISCONNECT_CLAIM:
      case USBDEVFS_CLAIMINTERFACE:
      case USBDEVFS_RELEASEINTERFACE:
      case USBDEVFS_SETINTERFACE:
      case USBDEVFS_CLEAR_HALT:
        umockdev_ioctl_client_complete(client, 0, 0);
        return TRUE;
      case USBDEVFS_SUBMITURB: {
        Urb u;
        u.urb = umockdev_ioctl_data_resolve(arg, 0, sizeof(usbdevfs_urb), nullptr);
        const usbdevfs_urb* raw = urb_of(u);
        if (raw->buffer_length > 0)
          u.buffer = umockdev_ioctl_data_resolve(u.urb, offsetof(usbdevfs_urb, buffer), size_t(raw->buffer_length), nullptr);
        urbs_.push_back(u);
        max_in_flight_ = std::max(max_in_flight_, urbs_.size());
        umockdev_ioctl_client_complete(client, 0, 0);
        return TRUE;
      }
      case USBDEVFS_DISCARDURB: {
        gulong address = 0;
        std::memcpy(&address, arg->data, sizeof address);
        for (Urb& u : urbs_) {
          if (u.urb->client_addr == address) {
            u.discarded = true;
            umockdev_ioctl_client_complete(client, 0, 0);
            return TRUE;
          }
        }
        umockdev_ioctl_client_complete(client, -1, EINVAL);
        return TRUE;
      }
      case USBDEVFS_REAPURB:
      case USBDEVFS_REAPURBNDELAY:
        return reap_one(client, arg);
      default:
        return FALSE;
    }
  }

  // completes the first URB that can complete now, or says EAGAIN (ENODEV once unplugged and
  // flushed)
  gboolean reap_one(UMockdevIoctlClient* client, UMockdevIoctlData* arg) {
    for (size_t k = 0; k < urbs_.size(); ++k) {
      Urb& u = urbs_[k];
      usbdevfs_urb* raw = urb_of(u);
      const bool out = (raw->endpoint & USB_DIR_IN_BIT) == 0;
      int status = 0, actual = 0;
      if (u.discarded) {
        status = -ECONNRESET;
      } else if (unplugged_) {
        status = -ESHUTDOWN;
      } else if (out) {
        const uint8_t* data = u.buffer != nullptr ? u.buffer->data : nullptr;
        const size_t n = size_t(raw->buffer_length);
        const bool expected = next_ < script_.size() && !script_[next_].in &&
                              script_[next_].bytes == std::vector<uint8_t>(data, data + n);
        if (expected) ++next_;
        else unexpected_.push_back(hex(data, n));
        actual = raw->buffer_length;
      } else if (next_ < script_.size() && script_[next_].in) {
        const std::vector<uint8_t>& bytes = script_[next_++].bytes;
        actual = int(std::min(bytes.size(), size_t(raw->buffer_length)));
        std::memcpy(u.buffer->data, bytes.data(), size_t(actual));
      } else {
        continue;  // an IN URB with nothing to send yet
      }
      raw->status = status;
      raw->actual_length = actual;
      UMockdevIoctlData* slot = umockdev_ioctl_data_resolve(arg, 0, sizeof(void*), nullptr);
      umockdev_ioctl_data_set_ptr(slot, 0, u.urb);
      umockdev_ioctl_client_complete(client, 0, 0);
      g_object_unref(slot);
      release(u);
      urbs_.erase(urbs_.begin() + std::ptrdiff_t(k));
      return TRUE;
    }
    umockdev_ioctl_client_complete(client, -1, unplugged_ ? ENODEV : EAGAIN);
    return TRUE;
  }

  static constexpr unsigned USB_DIR_IN_BIT = 0x80;

  UMockdevTestbed* testbed_ = nullptr;
  UMockdevIoctlBase* handler_ = nullptr;
  bool ready_ = false;
  bool removed_ = false;
  std::string setup_error_;
  std::mutex mutex_;  // guards everything below; the worker thread takes it too
  std::vector<UsbStep> script_;
  size_t next_ = 0;
  bool unplugged_ = false;
  std::vector<Urb> urbs_;
  size_t max_in_flight_ = 0;
  std::vector<std::string> unexpected_;
};

// reads input report `i` of usb_report() and checks it byte for byte
void expect_usb_report(LibusbTransport& usb, int i) {
  uint8_t buf[64];
  size_t n = 0;
  ASSERT_EQ(usb.read(buf, sizeof buf, n, 3000), TransportStatus::kOk) << "report " << i << ": " << usb.last_error();
  EXPECT_EQ(std::vector<uint8_t>(buf, buf + n), usb_report_bytes(i)) << "report " << i;
}

#endif  // VASCULAB_HAVE_UMOCKDEV

// the real libusb driver against the emulated device: ten input reports streamed in order, an
// output report through the interrupt OUT endpoint (the device waits for it, bytes compared),
// ten more, then silence; with one IN transfer in flight and with the default four
TEST(LibusbTransport, UmockdevStreamsInputReportsAndTakesAnOutputReport) {
  VASCULAB_RUN_UNDER_UMOCKDEV_WRAPPER();
#ifdef VASCULAB_HAVE_UMOCKDEV
  for (const int in_flight : {1, 4}) {
    SCOPED_TRACE("transfers_in_flight " + std::to_string(in_flight));
    std::vector<UsbStep> script;
    for (int i = 0; i < 10; ++i) script.push_back({true, usb_report_bytes(i)});
    script.push_back({false, usb_command_bytes()});
    for (int i = 10; i < 20; ++i) script.push_back({true, usb_report_bytes(i)});
    EmulatedUsb device(script);
    ASSERT_TRUE(device.ready()) << device.setup_error();
    LibusbOptions options;
    options.transfers_in_flight = in_flight;
    LibusbTransport usb(DeviceSelector{0xdead, 0xbeef, ""}, options);
    ASSERT_EQ(usb.open(), TransportStatus::kOk) << usb.last_error();
    for (int i = 0; i < 10; ++i) ASSERT_NO_FATAL_FAILURE(expect_usb_report(usb, i));
    // the device holds its next reports until the command comes
    uint8_t buf[64];
    size_t n = 0;
    EXPECT_EQ(usb.read(buf, sizeof buf, n, 50), TransportStatus::kTimeout);
    const std::vector<uint8_t> command = usb_command_bytes();
    EXPECT_EQ(usb.write(command.data(), command.size()), TransportStatus::kOk) << usb.last_error();
    // the OUT URB's bytes were compared before it completed
    ASSERT_TRUE(device.unexpected_writes().empty()) << "the device got " << device.unexpected_writes()[0];
    for (int i = 10; i < 20; ++i) ASSERT_NO_FATAL_FAILURE(expect_usb_report(usb, i));
    EXPECT_EQ(usb.read(buf, sizeof buf, n, 50), TransportStatus::kTimeout);
    EXPECT_EQ(device.steps_done(), script.size());
    // the transport's IN transfers and its OUT transfer were in flight together
    EXPECT_EQ(device.max_in_flight(), size_t(in_flight) + 1);
    usb.close();
    EXPECT_FALSE(usb.is_open());
  }
#endif
}

// hot-unplug while a read waits: the read ends with kDisconnected (well before its timeout), so
// does a write, and opening again fails cleanly with the device no longer listed
TEST(LibusbTransport, UmockdevUnplugDuringAPendingReadSaysDisconnected) {
  VASCULAB_RUN_UNDER_UMOCKDEV_WRAPPER();
#ifdef VASCULAB_HAVE_UMOCKDEV
  std::vector<UsbStep> script;
  for (int i = 0; i < 3; ++i) script.push_back({true, usb_report_bytes(i)});
  EmulatedUsb device(script);
  ASSERT_TRUE(device.ready()) << device.setup_error();
  LibusbTransport usb(DeviceSelector{0xdead, 0xbeef, ""});
  ASSERT_EQ(usb.open(), TransportStatus::kOk) << usb.last_error();
  for (int i = 0; i < 3; ++i) ASSERT_NO_FATAL_FAILURE(expect_usb_report(usb, i));
  // the unplug comes while the read below waits (or, were the thread quicker, just before it:
  // the answer is the same)
  std::thread unplug([&device]() {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    device.unplug();
  });
  uint8_t buf[64];
  size_t n = 0;
  const auto start = std::chrono::steady_clock::now();
  const TransportStatus status = usb.read(buf, sizeof buf, n, 10000);
  const double waited_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  unplug.join();
  EXPECT_EQ(status, TransportStatus::kDisconnected) << usb.last_error();
  EXPECT_EQ(n, 0u);
  EXPECT_LT(waited_s, 5.0);
  EXPECT_NE(usb.last_error().find("gone"), std::string::npos) << usb.last_error();
  EXPECT_EQ(usb.read(buf, sizeof buf, n, 0), TransportStatus::kDisconnected);
  const std::vector<uint8_t> command = usb_command_bytes();
  EXPECT_EQ(usb.write(command.data(), command.size()), TransportStatus::kDisconnected);
  usb.close();
  EXPECT_FALSE(usb.is_open());
  EXPECT_TRUE(enumerate_usb(0xdead, 0xbeef).empty());
  EXPECT_EQ(usb.open(), TransportStatus::kError);
  EXPECT_FALSE(usb.is_open());
  EXPECT_NE(usb.last_error().find("no USB device"), std::string::npos) << usb.last_error();
  EXPECT_TRUE(device.unexpected_writes().empty());
#endif
}

// hot-unplug between reads: the reports that arrived before it are still read, in order, then
// kDisconnected
TEST(LibusbTransport, UmockdevReportsReceivedBeforeAnUnplugAreStillRead) {
  VASCULAB_RUN_UNDER_UMOCKDEV_WRAPPER();
#ifdef VASCULAB_HAVE_UMOCKDEV
  std::vector<UsbStep> script;
  for (int i = 0; i < 5; ++i) script.push_back({true, usb_report_bytes(i)});
  EmulatedUsb device(script);
  ASSERT_TRUE(device.ready()) << device.setup_error();
  LibusbTransport usb(DeviceSelector{0xdead, 0xbeef, ""});
  ASSERT_EQ(usb.open(), TransportStatus::kOk) << usb.last_error();
  // every report sent (in the transport's ring) before the device goes
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (device.steps_done() < script.size() && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ASSERT_EQ(device.steps_done(), script.size());
  device.unplug();
  for (int i = 0; i < 5; ++i) ASSERT_NO_FATAL_FAILURE(expect_usb_report(usb, i));
  uint8_t buf[64];
  size_t n = 0;
  EXPECT_EQ(usb.read(buf, sizeof buf, n, 5000), TransportStatus::kDisconnected) << usb.last_error();
  usb.close();
  LibusbTransport again(DeviceSelector{0xdead, 0xbeef, ""});
  EXPECT_EQ(again.open(), TransportStatus::kError);
  EXPECT_NE(again.last_error().find("no USB device"), std::string::npos) << again.last_error();
#endif
}

}  // namespace
}  // namespace vasculab
