// the shared transport vocabulary: status names and device selectors
#include "vasculab/devices/transport.h"

#include <gtest/gtest.h>

#include "test_support.h"

namespace vasculab {
namespace {

TEST(Transport, StatusNames) {
  EXPECT_STREQ(to_string(TransportStatus::kOk), "ok");
  EXPECT_STREQ(to_string(TransportStatus::kTimeout), "timeout");
  EXPECT_STREQ(to_string(TransportStatus::kDisconnected), "disconnected");
  EXPECT_STREQ(to_string(TransportStatus::kError), "error");
}

TEST(Transport, ParsesSelectors) {
  DeviceSelector s = parse_device_selector("046d:C52B");
  EXPECT_EQ(s.vendor_id, 0x046d);
  EXPECT_EQ(s.product_id, 0xc52b);
  EXPECT_TRUE(s.serial.empty());
  s = parse_device_selector("0x1:0xbeef:AB-12");
  EXPECT_EQ(s.vendor_id, 1);
  EXPECT_EQ(s.product_id, 0xbeef);
  EXPECT_EQ(s.serial, "AB-12");
  EXPECT_EQ(format_device_selector(s), "0001:beef:AB-12");
}

TEST(Transport, RefusesBadSelectorsNamingTheOption) {
  for (const char* bad : {"", "046d", "046d:", "12345:1", "xyz:1", "1:2:"}) {
    const std::string message = test::input_error_of([&] { parse_device_selector(bad, "--device"); });
    EXPECT_NE(message.find("--device"), std::string::npos) << bad << ": " << message;
    EXPECT_NE(message.find("VID:PID"), std::string::npos) << message;
  }
}

}  // namespace
}  // namespace vasculab
