// `vasculab devices` as a user runs it: the built-in devices listed, as JSON and as text.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "test_support.h"

namespace vasculab {
namespace {

using vasculab::test::run_vasculab;

TEST(CliDevices, ListsTheBuiltInDevices) {
  auto r = run_vasculab("devices --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_TRUE(j["devices"].is_array());
  bool null = false, script = false;
  for (const auto& d : j["devices"]) {
    null = null || d["spec"] == "null";
    script = script || d["spec"] == "script:FILE";
    EXPECT_TRUE(d["capabilities"].contains("channels"));
  }
  EXPECT_TRUE(null);
  EXPECT_TRUE(script);
  r = run_vasculab("devices");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("null"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace vasculab
