// libusb: enumeration (also of a device umockdev emulates) and the failure paths that need no
// device
#include "vasculab/devices/libusb_transport.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <sstream>

#include "test_support.h"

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
// does not answer without a recorded exchange; nor is a streamed exchange emulated: umockdev
// 0.17 replays one URB at a time, and the transport keeps several in flight.)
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

}  // namespace
}  // namespace vasculab
