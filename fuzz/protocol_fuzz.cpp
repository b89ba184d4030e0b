// libFuzzer target for the device protocol codec (devices/src/protocol.cpp): feeds the input to
// decode_input, decode_output and an InputStream, and aborts when an invariant breaks. Built and
// run by `make fuzz`.
#include "vasculab/devices/protocol.h"

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>

using namespace vasculab::protocol;

namespace {

void check(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "protocol_fuzz: invariant broken: %s\n", what);
    std::abort();
  }
}

// rewrites the report's trailing little-endian CRC
void with_crc(std::uint8_t* report, std::size_t size) {
  const std::uint16_t crc = crc16_ccitt_false(report, size - 2);
  report[size - 2] = static_cast<std::uint8_t>(crc);
  report[size - 1] = static_cast<std::uint8_t>(crc >> 8);
}

bool same_input(const InputReport& a, const InputReport& b) {
  std::uint8_t ea[kInputReportSize], eb[kInputReportSize];
  return encode_input(a, ea) == DecodeStatus::kOk && encode_input(b, eb) == DecodeStatus::kOk &&
         std::memcmp(ea, eb, kInputReportSize) == 0;
}

// a report that decodes re-encodes to exactly its bytes, and those decode equal again
void check_input(const std::uint8_t* data, std::size_t size) {
  InputReport r;
  const DecodeStatus status = decode_input(data, size, r);
  check(std::strlen(to_string(status)) > 0, "input status name");
  if (status != DecodeStatus::kOk) return;
  std::uint8_t again[kInputReportSize];
  check(encode_input(r, again) == DecodeStatus::kOk, "decoded input re-encodes");
  check(std::memcmp(again, data, kInputReportSize) == 0, "input re-encodes to the same bytes");
  InputReport r2;
  check(decode_input(again, kInputReportSize, r2) == DecodeStatus::kOk, "re-encoded input decodes");
  check(same_input(r, r2), "re-encoded input decodes equal");
}

void check_output(const std::uint8_t* data, std::size_t size) {
  OutputReport r;
  const DecodeStatus status = decode_output(data, size, r);
  check(std::strlen(to_string(status)) > 0, "output status name");
  if (status != DecodeStatus::kOk) return;
  std::uint8_t again[kOutputReportSize];
  check(encode_output(r, again) == DecodeStatus::kOk, "decoded output re-encodes");
  check(std::memcmp(again, data, kOutputReportSize) == 0, "output re-encodes to the same bytes");
  OutputReport r2;
  check(decode_output(again, kOutputReportSize, r2) == DecodeStatus::kOk, "re-encoded output decodes");
  check(r2.sequence == r.sequence && r2.enable == r.enable && r2.watchdog_ms == r.watchdog_ms,
        "re-encoded output decodes equal");
  for (std::size_t c = 0; c < kMaxChannels; ++c) {
    check(r2.channels[c].force_N == r.channels[c].force_N &&
              r2.channels[c].torque_Nmm == r.channels[c].torque_Nmm,
          "re-encoded output channel decodes equal");
  }
}

// the stream: chunk sizes from the first byte; every byte is accounted for
void check_stream(const std::uint8_t* data, std::size_t size) {
  InputStream s;
  const std::size_t chunk = size > 0 ? 1 + data[0] % 97 : 1;
  std::size_t pos = 0;
  std::uint64_t got = 0;
  InputReport r;
  while (pos < size) {
    const std::size_t n = size - pos < chunk ? size - pos : chunk;
    const std::size_t took = s.feed(data + pos, n);
    check(took <= n, "feed takes at most what it is given");
    pos += took;
    while (s.next(r)) {
      ++got;
      std::uint8_t bytes[kInputReportSize];
      check(encode_input(r, bytes) == DecodeStatus::kOk, "streamed report re-encodes");
      InputReport r2;
      check(decode_input(bytes, kInputReportSize, r2) == DecodeStatus::kOk, "streamed report decodes");
      check(same_input(r, r2), "streamed report decodes equal");
    }
    check(took > 0 || s.buffered() < InputStream::kCapacity, "a drained stream takes bytes");
  }
  check(got == s.reports(), "report count");
  check(s.buffered() < kInputReportSize, "less than one report left after draining");
  check(s.garbage_bytes() + s.reports() * kInputReportSize + s.buffered() == size,
        "every byte is garbage, part of a report or buffered");
  check(s.bad_crc() + s.invalid() <= s.garbage_bytes(), "each rejected candidate skips a byte");
  check(s.reports() == 0 || s.sequence_gaps() < s.reports(), "gaps are between reports");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  check_input(data, size);
  check_output(data, size);
  // also each report-sized prefix, so that a fixed-size decode is reached often
  if (size >= kInputReportSize) check_input(data, kInputReportSize);
  if (size >= kOutputReportSize) check_output(data, kOutputReportSize);
  // random bytes rarely carry a valid CRC: decode copies with their CRC fixed, to reach the
  // version and range checks behind it
  if (size >= kInputReportSize) {
    std::uint8_t fixed[kInputReportSize];
    std::memcpy(fixed, data, kInputReportSize);
    fixed[0] = kInputReportId;
    with_crc(fixed, kInputReportSize);
    check_input(fixed, kInputReportSize);
  }
  if (size >= kOutputReportSize) {
    std::uint8_t fixed[kOutputReportSize];
    std::memcpy(fixed, data, kOutputReportSize);
    fixed[0] = kOutputReportId;
    with_crc(fixed, kOutputReportSize);
    check_output(fixed, kOutputReportSize);
  }
  check_stream(data, size);
  return 0;
}
