#include "vasculab/devices/protocol.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

namespace vasculab::protocol {
namespace {

using Bytes = std::vector<std::uint8_t>;

// a report with every field away from its default, the one whose bytes are written out by hand
InputReport sample_input() {
  InputReport r;
  r.sequence = 0x1234;
  r.device_time_us = 123456789;
  r.fault_cause = FaultCause::kOverCurrent;
  r.deadman = true;
  r.buttons = 0x8001;
  r.pedals = 0x05;
  r.channels[0] = {true, 1234.567, -1.5};
  r.channels[1] = {true, -12.001, 0.000001};
  r.syringe_ml = 12.345;
  r.balloon_kpa = -50.5;
  return r;
}

OutputReport sample_output() {
  OutputReport r;
  r.sequence = 0xFFFF;
  r.enable = true;
  r.channels[0] = {1.5, -2.25};
  r.channels[1] = {-30.0, 1000.0};
  r.watchdog_ms = 50;
  return r;
}

Bytes encoded_input(const InputReport& r) {
  Bytes b(kInputReportSize);
  EXPECT_EQ(encode_input(r, b.data()), DecodeStatus::kOk);
  return b;
}

Bytes encoded_output(const OutputReport& r) {
  Bytes b(kOutputReportSize);
  EXPECT_EQ(encode_output(r, b.data()), DecodeStatus::kOk);
  return b;
}

// rewrites the trailing CRC after a test patched the bytes before it
void fix_crc(Bytes& b) {
  const std::uint16_t crc = crc16_ccitt_false(b.data(), b.size() - 2);
  b[b.size() - 2] = static_cast<std::uint8_t>(crc);
  b[b.size() - 1] = static_cast<std::uint8_t>(crc >> 8);
}

void put_le(Bytes& b, std::size_t offset, std::uint32_t v, int n) {
  for (int i = 0; i < n; ++i) b[offset + i] = static_cast<std::uint8_t>(v >> (8 * i));
}

DecodeStatus decode_in(const Bytes& b) {
  InputReport r;
  return decode_input(b.data(), b.size(), r);
}

DecodeStatus decode_out(const Bytes& b) {
  OutputReport r;
  return decode_output(b.data(), b.size(), r);
}

void expect_input_near(const InputReport& a, const InputReport& b) {
  EXPECT_EQ(a.version, b.version);
  EXPECT_EQ(a.sequence, b.sequence);
  EXPECT_EQ(a.device_time_us, b.device_time_us);
  EXPECT_EQ(a.fault_cause, b.fault_cause);
  EXPECT_EQ(a.buttons, b.buttons);
  EXPECT_EQ(a.pedals, b.pedals);
  EXPECT_EQ(a.estop, b.estop);
  EXPECT_EQ(a.deadman, b.deadman);
  EXPECT_EQ(a.homed, b.homed);
  for (std::size_t c = 0; c < kMaxChannels; ++c) {
    EXPECT_EQ(a.channels[c].present, b.channels[c].present) << c;
    EXPECT_NEAR(a.channels[c].depth_mm, b.channels[c].depth_mm, 0.5e-3 + 1e-9) << c;
    EXPECT_NEAR(a.channels[c].roll_rad, b.channels[c].roll_rad, 0.5e-6 + 1e-9) << c;
  }
  EXPECT_NEAR(a.syringe_ml, b.syringe_ml, 0.5e-3 + 1e-9);
  EXPECT_NEAR(a.balloon_kpa, b.balloon_kpa, 0.05 + 1e-9);
}

InputReport random_input(std::mt19937& rng) {
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::uniform_int_distribution<int> byte(0, 255);
  InputReport r;
  r.sequence = static_cast<std::uint16_t>(rng());
  r.device_time_us = static_cast<std::uint32_t>(rng());
  r.fault_cause = static_cast<FaultCause>(byte(rng) % (kMaxFaultCause + 1));
  r.buttons = static_cast<std::uint16_t>(rng());
  r.pedals = static_cast<std::uint8_t>(byte(rng) & 0x0F);
  r.estop = byte(rng) & 1;
  r.deadman = byte(rng) & 1;
  r.homed = byte(rng) & 1;
  for (auto& ch : r.channels) {
    ch.present = byte(rng) & 1;
    if (ch.present) {
      ch.depth_mm = 2000.0 * unit(rng);
      ch.roll_rad = 2000.0 * unit(rng);
    }
  }
  r.syringe_ml = 30.0 * (unit(rng) + 1.0);
  r.balloon_kpa = -100.0 + 1550.0 * (unit(rng) + 1.0);
  return r;
}

OutputReport random_output(std::mt19937& rng) {
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  OutputReport r;
  r.sequence = static_cast<std::uint16_t>(rng());
  r.enable = rng() & 1;
  for (auto& ch : r.channels) {
    ch.force_N = 30.0 * unit(rng);
    ch.torque_Nmm = 1000.0 * unit(rng);
  }
  r.watchdog_ms = static_cast<std::uint16_t>(1 + rng() % 1000);
  return r;
}

// ---- crc ----

TEST(Protocol, Crc16CcittFalseKnownVector) {
  const char* check = "123456789";
  EXPECT_EQ(crc16_ccitt_false(reinterpret_cast<const std::uint8_t*>(check), 9), 0x29B1);
  EXPECT_EQ(crc16_ccitt_false(nullptr, 0), 0xFFFF);
}

// ---- byte layout, written out by hand from PROTOCOL.md; CRCs computed independently ----

TEST(Protocol, InputEncodesDocumentedBytes) {
  const Bytes expected = {
      0x01, 0x01, 0x34, 0x12,                          // id, version, sequence 0x1234
      0x15, 0xCD, 0x5B, 0x07,                          // time 123456789 µs
      0x02, 0x02, 0x01, 0x80, 0x05,                    // over-current, dead-man, buttons, pedals
      0x01, 0x87, 0xD6, 0x12, 0x00, 0xA0, 0x1C, 0xE9, 0xFF,  // present, 1234567 µm, -1500000 µrad
      0x01, 0x1F, 0xD1, 0xFF, 0xFF, 0x01, 0x00, 0x00, 0x00,  // present, -12001 µm, 1 µrad
      0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,  // absent
      0x39, 0x30, 0x07, 0xFE,                          // 12345 µL, -505 (0.1 kPa)
      0x10, 0x70};                                     // CRC-16/CCITT-FALSE 0x7010
  ASSERT_EQ(expected.size(), kInputReportSize);
  EXPECT_EQ(encoded_input(sample_input()), expected);
  InputReport decoded;
  ASSERT_EQ(decode_input(expected.data(), expected.size(), decoded), DecodeStatus::kOk);
  expect_input_near(decoded, sample_input());
  EXPECT_EQ(decoded.channels[0].depth_mm, 1234.567);
  EXPECT_EQ(decoded.balloon_kpa, -50.5);
}

TEST(Protocol, OutputEncodesDocumentedBytes) {
  const Bytes expected = {
      0x02, 0x01, 0xFF, 0xFF, 0x01,                    // id, version, sequence 0xFFFF, enable
      0xDC, 0x05, 0x36, 0xF7, 0xFF, 0xFF,              // 1500 mN, -2250 µN·m
      0xD0, 0x8A, 0x40, 0x42, 0x0F, 0x00,              // -30000 mN, 1000000 µN·m
      0x00, 0x00, 0x00, 0x00, 0x00, 0x00,              // zero load
      0x32, 0x00,                                      // watchdog 50 ms
      0xBF, 0x5F};                                     // CRC-16/CCITT-FALSE 0x5FBF
  ASSERT_EQ(expected.size(), kOutputReportSize);
  EXPECT_EQ(encoded_output(sample_output()), expected);
  OutputReport decoded;
  ASSERT_EQ(decode_output(expected.data(), expected.size(), decoded), DecodeStatus::kOk);
  EXPECT_EQ(decoded.sequence, 0xFFFF);
  EXPECT_TRUE(decoded.enable);
  EXPECT_EQ(decoded.channels[0].force_N, 1.5);
  EXPECT_EQ(decoded.channels[0].torque_Nmm, -2.25);
  EXPECT_EQ(decoded.channels[1].force_N, -30.0);
  EXPECT_EQ(decoded.channels[1].torque_Nmm, 1000.0);
  EXPECT_EQ(decoded.channels[2].force_N, 0.0);
  EXPECT_EQ(decoded.watchdog_ms, 50);
}

// ---- round trips ----

TEST(Protocol, InputRoundTripWithinResolution) {
  std::mt19937 rng(9);
  for (int i = 0; i < 2000; ++i) {
    const InputReport r = random_input(rng);
    const Bytes b = encoded_input(r);
    InputReport d;
    ASSERT_EQ(decode_input(b.data(), b.size(), d), DecodeStatus::kOk) << i;
    expect_input_near(d, r);
    // a decoded report re-encodes to the same bytes
    EXPECT_EQ(encoded_input(d), b) << i;
  }
}

TEST(Protocol, OutputRoundTripWithinResolution) {
  std::mt19937 rng(10);
  for (int i = 0; i < 2000; ++i) {
    const OutputReport r = random_output(rng);
    const Bytes b = encoded_output(r);
    OutputReport d;
    ASSERT_EQ(decode_output(b.data(), b.size(), d), DecodeStatus::kOk) << i;
    EXPECT_EQ(d.sequence, r.sequence);
    EXPECT_EQ(d.enable, r.enable);
    EXPECT_EQ(d.watchdog_ms, r.watchdog_ms);
    for (std::size_t c = 0; c < kMaxChannels; ++c) {
      EXPECT_NEAR(d.channels[c].force_N, r.channels[c].force_N, 0.5e-3 + 1e-9);
      EXPECT_NEAR(d.channels[c].torque_Nmm, r.channels[c].torque_Nmm, 0.5e-3 + 1e-9);
    }
    EXPECT_EQ(encoded_output(d), b) << i;
  }
}

TEST(Protocol, RangeLimitsRoundTrip) {
  InputReport r;
  r.channels[0] = {true, 2000.0, 2000.0};
  r.channels[1] = {true, -2000.0, -2000.0};
  r.syringe_ml = 60.0;
  r.balloon_kpa = 3000.0;
  r.buttons = 0xFFFF;
  r.pedals = 0x0F;
  r.fault_cause = FaultCause::kInternal;
  r.estop = true;
  r.deadman = true;
  r.sequence = 0xFFFF;
  r.device_time_us = 0xFFFFFFFFu;
  InputReport d;
  const Bytes b = encoded_input(r);
  ASSERT_EQ(decode_input(b.data(), b.size(), d), DecodeStatus::kOk);
  expect_input_near(d, r);
  r.balloon_kpa = -100.0;
  r.syringe_ml = 0.0;
  const Bytes b2 = encoded_input(r);
  ASSERT_EQ(decode_input(b2.data(), b2.size(), d), DecodeStatus::kOk);
  EXPECT_EQ(d.balloon_kpa, -100.0);

  OutputReport o;
  o.channels[0] = {30.0, 1000.0};
  o.channels[1] = {-30.0, -1000.0};
  o.watchdog_ms = 1000;
  OutputReport od;
  const Bytes ob = encoded_output(o);
  ASSERT_EQ(decode_output(ob.data(), ob.size(), od), DecodeStatus::kOk);
  EXPECT_EQ(od.channels[1].torque_Nmm, -1000.0);
  o.watchdog_ms = 1;
  EXPECT_EQ(encode_output(o, Bytes(kOutputReportSize).data()), DecodeStatus::kOk);
}

// ---- length and report id ----

TEST(Protocol, ShortAndLong) {
  Bytes in = encoded_input(sample_input());
  Bytes out = encoded_output(sample_output());
  InputReport ir;
  OutputReport orr;
  EXPECT_EQ(decode_input(in.data(), 0, ir), DecodeStatus::kShort);
  EXPECT_EQ(decode_input(in.data(), kInputReportSize - 1, ir), DecodeStatus::kShort);
  EXPECT_EQ(decode_output(out.data(), 0, orr), DecodeStatus::kShort);
  EXPECT_EQ(decode_output(out.data(), kOutputReportSize - 1, orr), DecodeStatus::kShort);
  in.push_back(0);
  out.push_back(0);
  EXPECT_EQ(decode_in(in), DecodeStatus::kLong);
  EXPECT_EQ(decode_out(out), DecodeStatus::kLong);
  // an output report handed to the input decoder is too short, not misread
  EXPECT_EQ(decode_input(out.data(), kOutputReportSize, ir), DecodeStatus::kShort);
}

TEST(Protocol, WrongReportId) {
  Bytes in = encoded_input(sample_input());
  Bytes out = encoded_output(sample_output());
  in[0] = kOutputReportId;
  fix_crc(in);
  out[0] = kInputReportId;
  fix_crc(out);
  EXPECT_EQ(decode_in(in), DecodeStatus::kWrongReportId);
  EXPECT_EQ(decode_out(out), DecodeStatus::kWrongReportId);
  in[0] = 0;
  EXPECT_EQ(decode_in(in), DecodeStatus::kWrongReportId);
}

// ---- crc: every single-bit error is caught ----

TEST(Protocol, EverySingleBitFlipIsRejected) {
  const Bytes in = encoded_input(sample_input());
  for (std::size_t bit = 0; bit < 8 * in.size(); ++bit) {
    Bytes b = in;
    b[bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
    EXPECT_EQ(decode_in(b), bit < 8 ? DecodeStatus::kWrongReportId : DecodeStatus::kBadCrc) << bit;
  }
  const Bytes out = encoded_output(sample_output());
  for (std::size_t bit = 0; bit < 8 * out.size(); ++bit) {
    Bytes b = out;
    b[bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
    EXPECT_EQ(decode_out(b), bit < 8 ? DecodeStatus::kWrongReportId : DecodeStatus::kBadCrc) << bit;
  }
}

TEST(Protocol, BadVersion) {
  Bytes in = encoded_input(sample_input());
  Bytes out = encoded_output(sample_output());
  in[1] = 2;
  fix_crc(in);
  out[1] = 0;
  fix_crc(out);
  EXPECT_EQ(decode_in(in), DecodeStatus::kBadVersion);
  EXPECT_EQ(decode_out(out), DecodeStatus::kBadVersion);
  InputReport r = sample_input();
  r.version = 2;
  Bytes buf(kInputReportSize, 0xAA);
  EXPECT_EQ(encode_input(r, buf.data()), DecodeStatus::kBadVersion);
  EXPECT_EQ(buf, Bytes(kInputReportSize, 0xAA));
}

// ---- decode: each field just outside its range, with a valid CRC ----

TEST(Protocol, InputFieldsOutOfRange) {
  const Bytes good = encoded_input(sample_input());
  struct Patch {
    const char* what;
    std::size_t offset;
    std::uint32_t value;
    int bytes;
  };
  const Patch patches[] = {
      {"fault cause 8", 8, 8, 1},
      {"reserved flag bit", 9, 0x0A, 1},
      {"pedal bit 4", 12, 0x15, 1},
      {"present 2", 13, 2, 1},
      {"depth +2000.001 mm", 14, 2'000'001, 4},
      {"depth -2000.001 mm", 14, static_cast<std::uint32_t>(-2'000'001), 4},
      {"roll +2000.000001 rad", 18, 2'000'000'001u, 4},
      {"roll int32 min", 18, 0x80000000u, 4},
      {"absent channel with depth", 32, 1, 4},
      {"absent channel with roll", 36, static_cast<std::uint32_t>(-1), 4},
      {"syringe 60.001 mL", 40, 60'001, 2},
      {"balloon 3000.1 kPa", 42, 30'001, 2},
      {"balloon -100.1 kPa", 42, static_cast<std::uint16_t>(-1'001), 2},
  };
  for (const Patch& p : patches) {
    Bytes b = good;
    put_le(b, p.offset, p.value, p.bytes);
    fix_crc(b);
    EXPECT_EQ(decode_in(b), DecodeStatus::kOutOfRange) << p.what;
  }
  // the range limits themselves are accepted
  Bytes b = good;
  put_le(b, 14, static_cast<std::uint32_t>(-2'000'000), 4);
  put_le(b, 18, 2'000'000'000u, 4);
  put_le(b, 40, 60'000, 2);
  put_le(b, 42, 30'000, 2);
  fix_crc(b);
  InputReport d;
  ASSERT_EQ(decode_input(b.data(), b.size(), d), DecodeStatus::kOk);
  EXPECT_EQ(d.channels[0].depth_mm, -2000.0);
  EXPECT_EQ(d.channels[0].roll_rad, 2000.0);
  EXPECT_EQ(d.syringe_ml, 60.0);
  EXPECT_EQ(d.balloon_kpa, 3000.0);
}

TEST(Protocol, OutputFieldsOutOfRange) {
  const Bytes good = encoded_output(sample_output());
  struct Patch {
    const char* what;
    std::size_t offset;
    std::uint32_t value;
    int bytes;
  };
  const Patch patches[] = {
      {"reserved flag bit", 4, 0x03, 1},
      {"force 30.001 N", 5, 30'001, 2},
      {"force int16 min", 5, 0x8000, 2},
      {"torque 1000.001 N·mm", 7, 1'000'001, 4},
      {"torque -1000.001 N·mm", 13, static_cast<std::uint32_t>(-1'000'001), 4},
      {"watchdog 0 ms", 23, 0, 2},
      {"watchdog 1001 ms", 23, 1001, 2},
  };
  for (const Patch& p : patches) {
    Bytes b = good;
    put_le(b, p.offset, p.value, p.bytes);
    fix_crc(b);
    EXPECT_EQ(decode_out(b), DecodeStatus::kOutOfRange) << p.what;
  }
}

// ---- encode: NaN, infinities and out-of-range doubles are rejected and nothing is written ----

TEST(Protocol, EncodeInputRejectsNonFiniteAndOutOfRange) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<InputReport> bad;
  for (double v : {nan, inf, -inf}) {
    for (std::size_t c = 0; c < kMaxChannels; ++c) {
      InputReport r = sample_input();
      r.channels[c].present = true;
      r.channels[c].depth_mm = v;
      bad.push_back(r);
      r.channels[c].depth_mm = 0.0;
      r.channels[c].roll_rad = v;
      bad.push_back(r);
    }
    InputReport r = sample_input();
    r.syringe_ml = v;
    bad.push_back(r);
    r = sample_input();
    r.balloon_kpa = v;
    bad.push_back(r);
  }
  auto with = [](auto change) {
    InputReport r = sample_input();
    change(r);
    return r;
  };
  bad.push_back(with([](InputReport& r) { r.channels[0].depth_mm = 2000.0006; }));
  bad.push_back(with([](InputReport& r) { r.channels[0].depth_mm = -2000.0006; }));
  bad.push_back(with([](InputReport& r) { r.channels[0].roll_rad = 2000.0000006; }));
  bad.push_back(with([](InputReport& r) { r.channels[2].depth_mm = 1.0; }));  // absent
  bad.push_back(with([](InputReport& r) { r.channels[2].roll_rad = 1e-6; }));  // absent
  bad.push_back(with([](InputReport& r) { r.syringe_ml = -0.0006; }));
  bad.push_back(with([](InputReport& r) { r.syringe_ml = 60.0006; }));
  bad.push_back(with([](InputReport& r) { r.balloon_kpa = 3000.06; }));
  bad.push_back(with([](InputReport& r) { r.balloon_kpa = -100.06; }));
  bad.push_back(with([](InputReport& r) { r.pedals = 0x10; }));
  bad.push_back(with([](InputReport& r) { r.fault_cause = static_cast<FaultCause>(8); }));
  for (std::size_t i = 0; i < bad.size(); ++i) {
    Bytes buf(kInputReportSize, 0xAA);
    EXPECT_EQ(encode_input(bad[i], buf.data()), DecodeStatus::kOutOfRange) << i;
    EXPECT_EQ(buf, Bytes(kInputReportSize, 0xAA)) << i;
  }
  // values that round onto the range limit are accepted
  InputReport r = sample_input();
  r.channels[0].depth_mm = 2000.0004;
  r.syringe_ml = -0.0004;
  Bytes buf(kInputReportSize);
  EXPECT_EQ(encode_input(r, buf.data()), DecodeStatus::kOk);
}

TEST(Protocol, EncodeOutputRejectsNonFiniteAndOutOfRange) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<OutputReport> bad;
  for (double v : {nan, inf, -inf, 30.0006, -30.0006}) {
    for (std::size_t c = 0; c < kMaxChannels; ++c) {
      OutputReport r = sample_output();
      r.channels[c].force_N = v;
      bad.push_back(r);
    }
  }
  for (double v : {nan, inf, -inf, 1000.0006, -1000.0006}) {
    for (std::size_t c = 0; c < kMaxChannels; ++c) {
      OutputReport r = sample_output();
      r.channels[c].torque_Nmm = v;
      bad.push_back(r);
    }
  }
  for (std::uint16_t ms : {0, 1001, 0xFFFF}) {
    OutputReport r = sample_output();
    r.watchdog_ms = ms;
    bad.push_back(r);
  }
  for (std::size_t i = 0; i < bad.size(); ++i) {
    Bytes buf(kOutputReportSize, 0xAA);
    EXPECT_EQ(encode_output(bad[i], buf.data()), DecodeStatus::kOutOfRange) << i;
    EXPECT_EQ(buf, Bytes(kOutputReportSize, 0xAA)) << i;
  }
}

TEST(Protocol, StatusNames) {
  EXPECT_STREQ(to_string(DecodeStatus::kOk), "ok");
  EXPECT_STREQ(to_string(DecodeStatus::kShort), "short");
  EXPECT_STREQ(to_string(DecodeStatus::kLong), "long");
  EXPECT_STREQ(to_string(DecodeStatus::kWrongReportId), "wrong report id");
  EXPECT_STREQ(to_string(DecodeStatus::kBadCrc), "bad crc");
  EXPECT_STREQ(to_string(DecodeStatus::kBadVersion), "bad version");
  EXPECT_STREQ(to_string(DecodeStatus::kOutOfRange), "out of range");
  EXPECT_STREQ(to_string(static_cast<DecodeStatus>(200)), "unknown status");
}

// ---- the stream decoder ----

// feeds all of `bytes` in chunks of `chunk`, draining next() whenever the buffer fills
std::vector<InputReport> run_stream(InputStream& s, const Bytes& bytes, std::size_t chunk) {
  std::vector<InputReport> got;
  InputReport r;
  std::size_t pos = 0;
  while (pos < bytes.size()) {
    const std::size_t n = std::min(chunk, bytes.size() - pos);
    pos += s.feed(bytes.data() + pos, n);
    while (s.next(r)) got.push_back(r);
  }
  return got;
}

Bytes reports_with_sequences(std::initializer_list<std::uint16_t> sequences) {
  Bytes all;
  for (std::uint16_t seq : sequences) {
    InputReport r = sample_input();
    r.sequence = seq;
    const Bytes b = encoded_input(r);
    all.insert(all.end(), b.begin(), b.end());
  }
  return all;
}

TEST(InputStream, ConsecutiveReportsAndWrapHaveNoGap) {
  InputStream s;
  const auto got = run_stream(s, reports_with_sequences({0xFFFD, 0xFFFE, 0xFFFF, 0, 1}), 7);
  ASSERT_EQ(got.size(), 5u);
  EXPECT_EQ(got[3].sequence, 0);
  EXPECT_EQ(s.sequence_gaps(), 0u);
  EXPECT_EQ(s.garbage_bytes(), 0u);
  EXPECT_EQ(s.bad_crc(), 0u);
  EXPECT_EQ(s.reports(), 5u);
  EXPECT_EQ(s.buffered(), 0u);
}

TEST(InputStream, CountsSequenceGaps) {
  InputStream s;
  // 5 -> 7 skips one, 7 -> 7 repeats, 7 -> 6 goes back, 0xFFFF -> 1 skips 0
  const auto got = run_stream(s, reports_with_sequences({5, 7, 7, 6, 0xFFFF, 1, 2}), 1000);
  ASSERT_EQ(got.size(), 7u);
  EXPECT_EQ(s.sequence_gaps(), 5u);  // 5->7, 7->7, 7->6, 6->0xFFFF, 0xFFFF->1
  s.reset();
  EXPECT_EQ(s.sequence_gaps(), 0u);
  EXPECT_EQ(s.reports(), 0u);
  // after a reset the first report is no gap whatever its sequence
  run_stream(s, reports_with_sequences({100, 101}), 1000);
  EXPECT_EQ(s.sequence_gaps(), 0u);
}

TEST(InputStream, WaitsForAPartialReport) {
  InputStream s;
  const Bytes b = encoded_input(sample_input());
  InputReport r;
  EXPECT_EQ(s.feed(b.data(), 20), 20u);
  EXPECT_FALSE(s.next(r));
  EXPECT_EQ(s.buffered(), 20u);
  EXPECT_EQ(s.feed(b.data() + 20, b.size() - 20), b.size() - 20);
  ASSERT_TRUE(s.next(r));
  expect_input_near(r, sample_input());
  EXPECT_FALSE(s.next(r));
  EXPECT_EQ(s.garbage_bytes(), 0u);
}

TEST(InputStream, FeedTakesOnlyWhatFits) {
  InputStream s;
  Bytes many;
  for (int i = 0; i < 20; ++i) {
    InputReport r = sample_input();
    r.sequence = static_cast<std::uint16_t>(i);
    const Bytes b = encoded_input(r);
    many.insert(many.end(), b.begin(), b.end());
  }
  EXPECT_EQ(s.feed(many.data(), many.size()), InputStream::kCapacity);
  EXPECT_EQ(s.feed(many.data(), many.size()), 0u);
  const auto got = run_stream(s, Bytes(many.begin() + InputStream::kCapacity, many.end()), 1000);
  ASSERT_EQ(got.size(), 20u);
  for (int i = 0; i < 20; ++i) EXPECT_EQ(got[i].sequence, i);
  EXPECT_EQ(s.sequence_gaps(), 0u);
}

TEST(InputStream, ResynchronisesAfterRandomGarbage) {
  std::mt19937 rng(1);
  std::uniform_int_distribution<int> byte(0, 255);
  std::uniform_int_distribution<int> garbage_len(0, 60);
  Bytes stream;
  std::vector<InputReport> sent;
  std::size_t garbage = 0;
  for (int i = 0; i < 300; ++i) {
    // garbage, heavy in report-ID bytes so that false candidates are common
    const int n = garbage_len(rng);
    for (int k = 0; k < n; ++k) {
      const int v = byte(rng);
      stream.push_back(v < 64 ? kInputReportId : static_cast<std::uint8_t>(v));
    }
    garbage += static_cast<std::size_t>(n);
    InputReport r = random_input(rng);
    r.sequence = static_cast<std::uint16_t>(0xFF00 + i);  // wraps at i = 256
    sent.push_back(r);
    const Bytes b = encoded_input(r);
    stream.insert(stream.end(), b.begin(), b.end());
  }
  for (std::size_t chunk : {1, 13, 64, 1000}) {
    InputStream s;
    const auto got = run_stream(s, stream, chunk);
    ASSERT_EQ(got.size(), sent.size()) << chunk;
    for (std::size_t i = 0; i < sent.size(); ++i) expect_input_near(got[i], sent[i]);
    EXPECT_EQ(s.garbage_bytes(), garbage) << chunk;
    EXPECT_EQ(s.sequence_gaps(), 0u) << chunk;
    EXPECT_GT(s.bad_crc(), 0u) << chunk;  // the report-ID bytes in the garbage were tried
    EXPECT_EQ(s.buffered(), 0u);
  }
}

TEST(InputStream, SkipsACorruptedReport) {
  Bytes stream = reports_with_sequences({10, 11, 12, 13});
  stream[kInputReportSize + 20] ^= 0x10;  // a bit error inside report 11
  InputStream s;
  const auto got = run_stream(s, stream, 5);
  ASSERT_EQ(got.size(), 3u);
  EXPECT_EQ(got[0].sequence, 10);
  EXPECT_EQ(got[1].sequence, 12);
  EXPECT_EQ(got[2].sequence, 13);
  // every report-ID byte of the skipped report began a candidate that failed its CRC
  const auto ids = std::count(stream.begin() + kInputReportSize, stream.begin() + 2 * kInputReportSize,
                              kInputReportId);
  EXPECT_EQ(s.bad_crc(), static_cast<std::uint64_t>(ids));
  EXPECT_EQ(s.sequence_gaps(), 1u);
  EXPECT_EQ(s.garbage_bytes(), kInputReportSize);
}

TEST(InputStream, SkipsAReportWithValidCrcButInvalidFields) {
  Bytes stream = reports_with_sequences({1, 2, 3});
  Bytes middle(stream.begin() + kInputReportSize, stream.begin() + 2 * kInputReportSize);
  middle[1] = 9;  // version
  fix_crc(middle);
  std::copy(middle.begin(), middle.end(), stream.begin() + kInputReportSize);
  InputStream s;
  const auto got = run_stream(s, stream, 1000);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(s.invalid(), 1u);
  // the other report-ID bytes inside the skipped report began candidates that failed their CRC
  const auto ids = std::count(middle.begin() + 1, middle.end(), kInputReportId);
  EXPECT_EQ(s.bad_crc(), static_cast<std::uint64_t>(ids));
  EXPECT_EQ(s.garbage_bytes(), kInputReportSize);
  EXPECT_EQ(s.sequence_gaps(), 1u);
}

TEST(InputStream, AccountsForEveryByte) {
  std::mt19937 rng(3);
  Bytes noise(5000);
  for (auto& b : noise) b = static_cast<std::uint8_t>(rng() % 4 == 0 ? kInputReportId : rng());
  InputStream s;
  const auto got = run_stream(s, noise, 17);
  EXPECT_EQ(s.garbage_bytes() + s.reports() * kInputReportSize + s.buffered(), noise.size());
  EXPECT_EQ(got.size(), s.reports());
  EXPECT_LT(s.buffered(), kInputReportSize);
}

}  // namespace
}  // namespace vasculab::protocol

namespace vasculab::protocol {
namespace {

// the command feature report: bytes by hand (CRC-16/CCITT-FALSE of 03 01 01 computed independently
// with Python's binascii.crc_hqx(bytes([3, 1, 1]), 0xFFFF)), refusals
TEST(Protocol, CommandReportBytesAndRefusals) {
  std::uint8_t b[kCommandReportSize];
  encode_command(Command::kHome, b);
  EXPECT_EQ(b[0], 0x03);
  EXPECT_EQ(b[1], 0x01);
  EXPECT_EQ(b[2], 0x01);
  const std::uint16_t crc = crc16_ccitt_false(b, 3);
  EXPECT_EQ(crc, 0xB6DC);
  EXPECT_EQ(b[3], crc & 0xFF);
  EXPECT_EQ(b[4], crc >> 8);
  Command c = Command::kClearFault;
  EXPECT_EQ(decode_command(b, sizeof b, c), DecodeStatus::kOk);
  EXPECT_EQ(c, Command::kHome);
  EXPECT_EQ(decode_command(b, 4, c), DecodeStatus::kShort);
  std::uint8_t bad[kCommandReportSize];
  std::copy(b, b + kCommandReportSize, bad);
  bad[2] = 9;  // unknown code, CRC fixed
  const std::uint16_t c2 = crc16_ccitt_false(bad, 3);
  bad[3] = c2 & 0xFF;
  bad[4] = c2 >> 8;
  EXPECT_EQ(decode_command(bad, sizeof bad, c), DecodeStatus::kOutOfRange);
  for (int bit = 0; bit < 8 * static_cast<int>(kCommandReportSize); ++bit) {
    std::uint8_t f[kCommandReportSize];
    std::copy(b, b + kCommandReportSize, f);
    f[bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
    EXPECT_NE(decode_command(f, sizeof f, c), DecodeStatus::kOk) << bit;
  }
}

}  // namespace
}  // namespace vasculab::protocol
