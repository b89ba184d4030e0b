// hidapi: enumeration and the failure paths that need no device
#include "vasculab/devices/hidapi_transport.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <sstream>
#include <unistd.h>

#include "test_support.h"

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
  if (std::getenv("UMOCKDEV_DIR") == nullptr) {
    if (std::system("command -v umockdev-run >/dev/null 2>&1") != 0) {
      GTEST_SKIP() << "umockdev-run is not installed (Debian package umockdev)";
    }
    const std::filesystem::path dir = test::scratch_dir();
    std::ofstream(dir / "hid.umockdev") << kUmockdevHid;
    char self[4096] = {0};
    ASSERT_GT(readlink("/proc/self/exe", self, sizeof(self) - 1), 0);
    const std::filesystem::path log = dir / "umockdev.log";
    const std::string command = "umockdev-run --device '" + (dir / "hid.umockdev").string() + "' -- '" +
                                self + "' --gtest_filter=" +
                                ::testing::UnitTest::GetInstance()->current_test_info()->test_suite_name() +
                                "." + ::testing::UnitTest::GetInstance()->current_test_info()->name() +
                                " > '" + log.string() + "' 2>&1";
    const int rc = std::system(command.c_str());
    std::stringstream text;
    text << std::ifstream(log).rdbuf();
    if (rc != 0 && (text.str().find("does not come first") != std::string::npos ||
                    text.str().find("umockdev") == 0)) {
      GTEST_SKIP() << "umockdev cannot preload here (a sanitizer build?): " << text.str();
    }
    EXPECT_EQ(rc, 0) << text.str();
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

}  // namespace
}  // namespace vasculab
