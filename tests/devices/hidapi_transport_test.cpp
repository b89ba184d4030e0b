// hidapi: enumeration and the failure paths that need no device
#include "vasculab/devices/hidapi_transport.h"

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace vasculab
