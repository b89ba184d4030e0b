// libusb: enumeration and the failure paths that need no device
#include "vasculab/devices/libusb_transport.h"

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace vasculab
