// hidapi: enumeration and the failure paths that need no device
#include "vasculab/devices/hidapi_transport.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <unistd.h>

#include "test_support.h"
#include "vasculab/devices/protocol.h"

#ifdef VASCULAB_HAVE_UMOCKDEV
#include <fcntl.h>
#include <umockdev.h>

#include <chrono>
#include <thread>
#endif

namespace vasculab {
namespace {

// a VID:PID no one ships (0xdead is unassigned)
const DeviceSelector kAbsent{0xdead, 0xbeef, ""};

TEST(HidapiTransport, EnumerationReturnsWithoutCrashing) {
  const std::vector<DeviceInfo> all = enumerate_hid();
  for (const DeviceInfo& d : all) EXPECT_FALSE(d.path.empty());
  EXPECT_TRUE(enumerate_hid(kAbsent.vendor_id, kAbsent.product_id).empty());
}

TEST(HidapiTransport, OpeningAnAbsentDeviceSaysSo) {
  HidapiTransport hid(kAbsent);
  EXPECT_EQ(hid.description(), "hidapi dead:beef");
  const TransportStatus status = hid.open();
  EXPECT_TRUE(status == TransportStatus::kError || status == TransportStatus::kDisconnected);
  EXPECT_FALSE(hid.is_open());
  EXPECT_NE(hid.last_error().find("dead:beef"), std::string::npos) << hid.last_error();
  EXPECT_NE(hid.last_error().find("no HID device"), std::string::npos) << hid.last_error();
}

TEST(HidapiTransport, CallsOnAClosedTransportFailWithoutThrowing) {
  HidapiTransport hid(DeviceSelector{0xdead, 0xbeef, "X1"});
  uint8_t buf[8] = {0};
  size_t length = 1;
  EXPECT_EQ(hid.read(buf, sizeof(buf), length, 0), TransportStatus::kError);
  EXPECT_EQ(length, 0u);
  EXPECT_EQ(hid.write(buf, 1), TransportStatus::kError);
  EXPECT_EQ(hid.get_feature(buf, sizeof(buf), length), TransportStatus::kError);
  EXPECT_EQ(hid.set_feature(buf, 1), TransportStatus::kError);
  EXPECT_NE(hid.last_error().find("closed"), std::string::npos);
  hid.close();
  hid.close();
}

// an emulated USB HID device (dead:beef) as umockdev describes it: hidraw node, hid parent with
// its uevent, the USB interface and the USB device with its strings
const char* kUmockdevHid = R"(P: /devices/pci0000:00/0000:00:14.0/usb1/1-1/1-1:1.0/0003:DEAD:BEEF.0001/hidraw/hidraw0
N: hidraw0
E: DEVNAME=/dev/hidraw0
E: MAJOR=240
E: MINOR=0
E: SUBSYSTEM=hidraw

P: /devices/pci0000:00/0000:00:14.0/usb1/1-1/1-1:1.0/0003:DEAD:BEEF.0001
E: DRIVER=hid-generic
E: HID_ID=0003:0000DEAD:0000BEEF
E: HID_NAME=Vasculab Test Handle
E: HID_PHYS=usb-0000:00:14.0-1/input0
E: HID_UNIQ=SN42
E: MODALIAS=hid:b0003g0001v0000DEADp0000BEEF
E: SUBSYSTEM=hid
H: report_descriptor=0600FF0901A101150026FF0075089540090181020940910200C0

P: /devices/pci0000:00/0000:00:14.0/usb1/1-1/1-1:1.0
E: DEVTYPE=usb_interface
E: SUBSYSTEM=usb
A: bInterfaceNumber=00
A: bInterfaceClass=03

P: /devices/pci0000:00/0000:00:14.0/usb1/1-1
N: bus/usb/001/002
E: DEVNAME=/dev/bus/usb/001/002
E: DEVTYPE=usb_device
E: SUBSYSTEM=usb
E: BUSNUM=001
E: DEVNUM=002
A: idVendor=dead
A: idProduct=beef
A: manufacturer=Vasculab
A: product=Test Handle
A: serial=SN42
A: busnum=1
A: devnum=2
A: bcdDevice=0100
)";

// outside umockdev it runs itself again under umockdev-run (skipping when umockdev is missing or
// cannot preload); inside, it checks what hidapi makes of the emulated device
TEST(HidapiTransport, UmockdevEnumeratesAnEmulatedDeviceAndNamesItWhenOpenFails) {
  if (!test::inside_umockdev()) {
    const std::filesystem::path dir = test::scratch_dir();
    std::ofstream(dir / "hid.umockdev") << kUmockdevHid;
    const test::UmockdevRun run = test::run_self_under_umockdev("--device " + test::shell_quote((dir / "hid.umockdev").string()));
    if (!run.ran) GTEST_SKIP() << run.why;
    EXPECT_EQ(run.exit_code, 0) << run.log;
    return;
  }
  // inside umockdev: the emulated device, and no other
  const std::vector<DeviceInfo> devices = enumerate_hid(0, 0);
  ASSERT_EQ(devices.size(), 1u);
  const DeviceInfo& d = devices[0];
  EXPECT_EQ(d.vendor_id, 0xdead);
  EXPECT_EQ(d.product_id, 0xbeef);
  EXPECT_EQ(d.serial, "SN42");
  EXPECT_EQ(d.manufacturer, "Vasculab");
  EXPECT_EQ(d.product, "Test Handle");
  EXPECT_EQ(d.path, "/dev/hidraw0");
  EXPECT_EQ(d.interface_number, 0);
  // umockdev does not emulate hidraw's ioctls, so opening fails, but as "present, not openable"
  HidapiTransport hid(DeviceSelector{0xdead, 0xbeef, "SN42"});
  EXPECT_NE(hid.open(), TransportStatus::kOk);
  EXPECT_NE(hid.last_error().find("cannot open /dev/hidraw0"), std::string::npos) << hid.last_error();
  HidapiTransport other_serial(DeviceSelector{0xdead, 0xbeef, "SN43"});
  EXPECT_NE(other_serial.open(), TransportStatus::kOk);
  EXPECT_NE(other_serial.last_error().find("no HID device with that VID:PID and serial"), std::string::npos)
      << other_serial.last_error();
}

// umockdev's script notation for one block: bytes < 32 as '^' + (b + 64), '^' as "^`", the
// rest verbatim
std::string umockdev_block(const uint8_t* data, size_t n) {
  std::string out;
  for (size_t i = 0; i < n; ++i) {
    const uint8_t b = data[i];
    if (b == '^') out += "^`";
    else if (b < 32) out += {'^', static_cast<char>(b + 64)};
    else out += static_cast<char>(b);
  }
  return out;
}

constexpr int kStreamReports = 20;

protocol::InputReport stream_report(int i) {
  protocol::InputReport r;
  r.sequence = static_cast<uint16_t>(100 + i);
  r.device_time_us = static_cast<uint32_t>(1000 * i);
  r.channels[0].present = true;
  r.channels[0].depth_mm = 0.5 * i;       // exact in µm
  r.channels[0].roll_rad = -0.001 * i;    // exact in µrad
  r.buttons = static_cast<uint16_t>(i % 2);
  r.deadman = r.homed = true;
  return r;
}

protocol::OutputReport stream_command() {
  protocol::OutputReport o;
  o.sequence = 7;
  o.enable = true;
  o.channels[0].force_N = -1.25;
  o.channels[1].torque_Nmm = 3.5;
  o.watchdog_ms = 50;
  return o;
}

// the hidraw ioctls hidapi asks for on open, recorded for umockdev-run --ioctl: the report
// descriptor of kUmockdevHid as HIDIOCGRDESCSIZE and HIDIOCGRDESC return it, and the raw info
void write_hid_ioctls(const std::filesystem::path& file) {
  const std::string desc = "0600FF0901A101150026FF0075089540090181020940910200C0";
  char size_hex[16];
  std::snprintf(size_hex, sizeof size_hex, "%02X000000", static_cast<unsigned>(desc.size() / 2));
  std::ofstream(file) << "@DEV /dev/hidraw0\n"
                      << "HIDIOCGRDESCSIZE 0 " << size_hex << "\n"
                      << "HIDIOCGRDESC 0 " << size_hex << desc << "\n"
                      << "HIDIOCGRAWINFO 0 03000000ADDEEFBE\n";
}

// the real hidapi driver against a scripted device under umockdev: the hidraw ioctls hidapi asks
// for on open (descriptor size, descriptor, raw info), then a stream of input reports, one output
// report that must match byte for byte, and more input reports. Outside umockdev the test runs
// itself again under umockdev-run.
TEST(HidapiTransport, UmockdevStreamsInputReportsAndTakesAnOutputReport) {
  if (!test::inside_umockdev()) {
    const std::filesystem::path dir = test::scratch_dir();
    std::ofstream(dir / "hid.umockdev") << kUmockdevHid;
    write_hid_ioctls(dir / "hid.ioctl");
    std::ofstream script(dir / "hid.script", std::ios::binary);
    uint8_t buf[protocol::kInputReportSize];
    // the host speaks first, as a device driver does on connect: a zero-force report (umockdev
    // 0.17 replays a script that opens with a read from its start again after the first write)
    uint8_t zero[protocol::kOutputReportSize];
    ASSERT_EQ(protocol::encode_output(protocol::OutputReport{}, zero), protocol::DecodeStatus::kOk);
    script << "w 0 " << umockdev_block(zero, sizeof zero) << "\n";
    for (int i = 0; i < kStreamReports; ++i) {
      ASSERT_EQ(protocol::encode_input(stream_report(i), buf), protocol::DecodeStatus::kOk);
      script << "r 2 " << umockdev_block(buf, sizeof buf) << "\n";
      if (i == kStreamReports / 2 - 1) {
        uint8_t out[protocol::kOutputReportSize];
        ASSERT_EQ(protocol::encode_output(stream_command(), out), protocol::DecodeStatus::kOk);
        script << "w 0 " << umockdev_block(out, sizeof out) << "\n";
      }
    }
    script.close();
    const test::UmockdevRun run = test::run_self_under_umockdev(
        "--device " + test::shell_quote((dir / "hid.umockdev").string()) + " --ioctl " +
        test::shell_quote("/dev/hidraw0=" + (dir / "hid.ioctl").string()) + " --script " +
        test::shell_quote("/dev/hidraw0=" + (dir / "hid.script").string()));
    if (!run.ran) GTEST_SKIP() << run.why;
    EXPECT_EQ(run.exit_code, 0) << run.log;
    return;
  }
  HidapiTransport hid(DeviceSelector{0xdead, 0xbeef, "SN42"});
  ASSERT_EQ(hid.open(), TransportStatus::kOk) << hid.last_error();
  uint8_t zero[protocol::kOutputReportSize];
  ASSERT_EQ(protocol::encode_output(protocol::OutputReport{}, zero), protocol::DecodeStatus::kOk);
  EXPECT_EQ(hid.write(zero, sizeof zero), TransportStatus::kOk) << hid.last_error();
  uint8_t buf[64];
  auto read_report = [&](int i) {
    size_t n = 0;
    // one report's size: hidraw returns one report per read, but umockdev's emulated node is a
    // byte stream, where a larger read would take the next report's start too
    ASSERT_EQ(hid.read(buf, protocol::kInputReportSize, n, 2000), TransportStatus::kOk) << "report " << i << ": " << hid.last_error();
    protocol::InputReport r;
    uint8_t expected[protocol::kInputReportSize];
    protocol::encode_input(stream_report(i), expected);
    std::string got_hex, want_hex;
    for (size_t k = 0; k < n; ++k) got_hex += std::to_string(buf[k]) + " ";
    for (uint8_t b : expected) want_hex += std::to_string(b) + " ";
    ASSERT_EQ(protocol::decode_input(buf, n, r), protocol::DecodeStatus::kOk)
        << "report " << i << " of " << n << " bytes: " << got_hex << "\nwanted " << want_hex;
    const protocol::InputReport want = stream_report(i);
    EXPECT_EQ(r.sequence, want.sequence);
    EXPECT_EQ(r.device_time_us, want.device_time_us);
    EXPECT_EQ(r.channels[0].depth_mm, want.channels[0].depth_mm);
    EXPECT_NEAR(r.channels[0].roll_rad, want.channels[0].roll_rad, 1e-9);  // 1 µrad resolution
    EXPECT_EQ(r.buttons, want.buttons);
    EXPECT_TRUE(r.homed);
  };
  for (int i = 0; i < kStreamReports / 2; ++i) read_report(i);
  uint8_t out[protocol::kOutputReportSize];
  ASSERT_EQ(protocol::encode_output(stream_command(), out), protocol::DecodeStatus::kOk);
  EXPECT_EQ(hid.write(out, sizeof out), TransportStatus::kOk) << hid.last_error();
  for (int i = kStreamReports / 2; i < kStreamReports; ++i) read_report(i);
  // the script is spent: nothing more arrives
  size_t n = 0;
  EXPECT_EQ(hid.read(buf, sizeof buf, n, 50), TransportStatus::kTimeout);
  hid.close();
}

#ifdef VASCULAB_HAVE_UMOCKDEV
// hot-unplug of the emulated hidraw device, as the kernel shows it: the node's open file hangs up
// (hidraw_poll answers POLLHUP | POLLERR once the device is gone), a "remove" uevent, and the
// device's sysfs entries and node deleted. umockdev 0.17 backs the scripted node with a pty whose
// master (umockdev_testbed_get_dev_fd) the test hangs up; umockdev_testbed_remove_device alone
// leaves an open node readable (a pending read then just times out), and a script cannot end the
// stream ('Q' stops replaying, the node stays open).
void unplug_hidraw(UMockdevTestbed* testbed) {
  const int master = umockdev_testbed_get_dev_fd(testbed, "/dev/hidraw0");
  ASSERT_GE(master, 0);
  // the master replaced by /dev/null: the pty hangs up, and the testbed's own close at its end
  // still closes a descriptor it owns
  const int null = open("/dev/null", O_RDWR | O_CLOEXEC);
  ASSERT_GE(null, 0);
  ASSERT_EQ(dup2(null, master), master);
  ::close(null);
  umockdev_testbed_uevent(testbed, "/sys/devices/pci0000:00/0000:00:14.0/usb1/1-1/1-1:1.0/0003:DEAD:BEEF.0001/hidraw/hidraw0", "remove");
  umockdev_testbed_remove_device(testbed, "/sys/devices/pci0000:00/0000:00:14.0/usb1/1-1");
}
#endif

// the real hidapi driver loses the scripted device, while a read waits and between reads: the read
// ends with kDisconnected well before its timeout, so do the next read and a write, and opening
// again fails cleanly (the device is no longer listed)
TEST(HidapiTransport, UmockdevUnplugSaysDisconnectedAndALaterOpenFails) {
  VASCULAB_RUN_UNDER_UMOCKDEV_WRAPPER();
#ifdef VASCULAB_HAVE_UMOCKDEV
  const std::filesystem::path dir = test::scratch_dir();
  write_hid_ioctls(dir / "hid.ioctl");
  uint8_t zero[protocol::kOutputReportSize];
  ASSERT_EQ(protocol::encode_output(protocol::OutputReport{}, zero), protocol::DecodeStatus::kOk);
  {
    std::ofstream script(dir / "hid.script", std::ios::binary);
    script << "w 0 " << umockdev_block(zero, sizeof zero) << "\n";
    uint8_t buf[protocol::kInputReportSize];
    for (int i = 0; i < 3; ++i) {
      ASSERT_EQ(protocol::encode_input(stream_report(i), buf), protocol::DecodeStatus::kOk);
      script << "r 0 " << umockdev_block(buf, sizeof buf) << "\n";
    }
  }
  for (const bool read_pending : {true, false}) {
    SCOPED_TRACE(read_pending ? "unplug while a read waits" : "unplug between reads");
    UMockdevTestbed* testbed = umockdev_testbed_new();
    GError* error = nullptr;
    ASSERT_TRUE(umockdev_testbed_add_from_string(testbed, kUmockdevHid, &error)) << error->message;
    ASSERT_TRUE(umockdev_testbed_load_ioctl(testbed, "/dev/hidraw0", (dir / "hid.ioctl").c_str(), &error)) << error->message;
    ASSERT_TRUE(umockdev_testbed_load_script(testbed, "/dev/hidraw0", (dir / "hid.script").c_str(), &error)) << error->message;
    HidapiTransport hid(DeviceSelector{0xdead, 0xbeef, "SN42"});
    ASSERT_EQ(hid.open(), TransportStatus::kOk) << hid.last_error();
    EXPECT_EQ(hid.write(zero, sizeof zero), TransportStatus::kOk) << hid.last_error();
    uint8_t buf[64];
    size_t n = 0;
    for (int i = 0; i < 3; ++i) {
      ASSERT_EQ(hid.read(buf, protocol::kInputReportSize, n, 2000), TransportStatus::kOk) << "report " << i << ": " << hid.last_error();
      uint8_t expected[protocol::kInputReportSize];
      protocol::encode_input(stream_report(i), expected);
      EXPECT_EQ(std::vector<uint8_t>(buf, buf + n), std::vector<uint8_t>(expected, expected + sizeof expected)) << "report " << i;
    }
    std::thread unplug;
    if (read_pending) {
      unplug = std::thread([testbed]() {
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
        unplug_hidraw(testbed);
      });
    } else {
      unplug_hidraw(testbed);
    }
    const auto start = std::chrono::steady_clock::now();
    const TransportStatus status = hid.read(buf, protocol::kInputReportSize, n, 10000);
    const double waited_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (unplug.joinable()) unplug.join();
    EXPECT_EQ(status, TransportStatus::kDisconnected) << hid.last_error();
    EXPECT_EQ(n, 0u);
    EXPECT_LT(waited_s, 5.0);
    EXPECT_NE(hid.last_error().find("disconnected"), std::string::npos) << hid.last_error();
    EXPECT_EQ(hid.read(buf, sizeof buf, n, 0), TransportStatus::kDisconnected);
    EXPECT_EQ(hid.write(zero, sizeof zero), TransportStatus::kDisconnected);
    hid.close();
    EXPECT_FALSE(hid.is_open());
    EXPECT_TRUE(enumerate_hid(0xdead, 0xbeef).empty());
    EXPECT_EQ(hid.open(), TransportStatus::kError);
    EXPECT_NE(hid.last_error().find("no HID device"), std::string::npos) << hid.last_error();
    g_object_unref(testbed);
  }
#endif
}

}  // namespace
}  // namespace vasculab
