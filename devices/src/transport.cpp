#include "vasculab/devices/transport.h"

#include <cstdio>

#include "vasculab/common/error.h"

namespace vasculab {

const char* to_string(TransportStatus status) {
  switch (status) {
    case TransportStatus::kOk: return "ok";
    case TransportStatus::kTimeout: return "timeout";
    case TransportStatus::kDisconnected: return "disconnected";
    case TransportStatus::kError: return "error";
  }
  return "unknown";
}

namespace {

// 1 to 4 hex digits, an optional 0x prefix; false otherwise
bool parse_hex16(const std::string& text, uint16_t& value) {
  size_t start = 0;
  if (text.size() > 2 && text[0] == '0' && (text[1] == 'x' || text[1] == 'X')) start = 2;
  const size_t digits = text.size() - start;
  if (digits < 1 || digits > 4) return false;
  unsigned v = 0;
  for (size_t i = start; i < text.size(); ++i) {
    const char c = text[i];
    unsigned d;
    if (c >= '0' && c <= '9') d = unsigned(c - '0');
    else if (c >= 'a' && c <= 'f') d = unsigned(c - 'a' + 10);
    else if (c >= 'A' && c <= 'F') d = unsigned(c - 'A' + 10);
    else return false;
    v = v * 16 + d;
  }
  value = uint16_t(v);
  return true;
}

}  // namespace

DeviceSelector parse_device_selector(const std::string& text, const std::string& subject) {
  const auto fail = [&]() {
    throw InputError(subject, "'" + text +
                                  "' is not a device; accepted: VID:PID or VID:PID:SERIAL with VID "
                                  "and PID as 1 to 4 hex digits, e.g. 046d:c52b");
  };
  const size_t first = text.find(':');
  if (first == std::string::npos) fail();
  const size_t second = text.find(':', first + 1);
  DeviceSelector selector;
  if (!parse_hex16(text.substr(0, first), selector.vendor_id)) fail();
  const std::string pid = second == std::string::npos ? text.substr(first + 1)
                                                      : text.substr(first + 1, second - first - 1);
  if (!parse_hex16(pid, selector.product_id)) fail();
  if (second != std::string::npos) {
    selector.serial = text.substr(second + 1);
    if (selector.serial.empty()) fail();
  }
  return selector;
}

std::string format_device_selector(const DeviceSelector& selector) {
  char text[16];
  std::snprintf(text, sizeof(text), "%04x:%04x", unsigned(selector.vendor_id),
                unsigned(selector.product_id));
  std::string out = text;
  if (!selector.serial.empty()) out += ":" + selector.serial;
  return out;
}

}  // namespace vasculab
