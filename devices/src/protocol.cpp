#include "vasculab/devices/protocol.h"

#include <cmath>
#include <cstring>

namespace vasculab::protocol {

namespace {

// ---- byte offsets (devices/PROTOCOL.md) ----
namespace in_off {
constexpr std::size_t kId = 0, kVersion = 1, kSequence = 2, kTime = 4, kFault = 8, kFlags = 9,
                      kButtons = 10, kPedals = 12, kChannels = 13, kChannelStride = 9,
                      kSyringe = 40, kBalloon = 42, kCrc = 44;
}  // namespace in_off
namespace out_off {
constexpr std::size_t kId = 0, kVersion = 1, kSequence = 2, kFlags = 4, kChannels = 5,
                      kChannelStride = 6, kWatchdog = 23, kCrc = 25;
}  // namespace out_off
static_assert(in_off::kChannels + kMaxChannels * in_off::kChannelStride == in_off::kSyringe);
static_assert(in_off::kCrc + 2 == kInputReportSize);
static_assert(out_off::kChannels + kMaxChannels * out_off::kChannelStride == out_off::kWatchdog);
static_assert(out_off::kCrc + 2 == kOutputReportSize);

constexpr std::uint8_t kFlagEstop = 0x01, kFlagDeadman = 0x02, kFlagHomed = 0x04, kInputFlagsMask = 0x07;
constexpr std::uint8_t kFlagEnable = 0x01, kOutputFlagsMask = 0x01;
constexpr std::uint8_t kPedalMask = (1u << kPedalCount) - 1u;

// ---- little-endian access ----
void put_u16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
void put_u32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
std::uint16_t get_u16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
std::uint32_t get_u32(const std::uint8_t* p) {
  std::uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<std::uint32_t>(p[i]) << (8 * i);
  return v;
}
// two's complement: the conversion of an out-of-range unsigned value is well defined since C++20
// and implementation-defined (modular on every compiler we use) before; do it explicitly.
std::int16_t get_i16(const std::uint8_t* p) {
  const std::int32_t u = get_u16(p);
  return static_cast<std::int16_t>(u >= 0x8000 ? u - 0x10000 : u);
}
std::int32_t get_i32(const std::uint8_t* p) {
  const std::int64_t u = get_u32(p);
  return static_cast<std::int32_t>(u >= 0x80000000LL ? u - 0x100000000LL : u);
}
void put_i16(std::uint8_t* p, std::int16_t v) { put_u16(p, static_cast<std::uint16_t>(v)); }
void put_i32(std::uint8_t* p, std::int32_t v) { put_u32(p, static_cast<std::uint32_t>(v)); }

// rounds `value * scale` to the nearest integer in [lo, hi]; false for NaN, infinities and
// values outside the range after rounding.
bool to_fixed(double value, double scale, std::int64_t lo, std::int64_t hi, std::int64_t& out) {
  const double r = std::round(value * scale);
  if (!(r >= static_cast<double>(lo) && r <= static_cast<double>(hi))) return false;
  out = static_cast<std::int64_t>(r);
  return true;
}

void put_crc(std::uint8_t* report, std::size_t crc_offset) {
  put_u16(report + crc_offset, crc16_ccitt_false(report, crc_offset));
}

bool crc_ok(const std::uint8_t* report, std::size_t crc_offset) {
  return get_u16(report + crc_offset) == crc16_ccitt_false(report, crc_offset);
}

// the checks after the CRC: version and ranges, then the conversion to host units.
DecodeStatus decode_input_body(const std::uint8_t* d, InputReport& out) {
  using namespace in_off;
  if (d[kVersion] != kProtocolVersion) return DecodeStatus::kBadVersion;
  if (d[kFault] > kMaxFaultCause) return DecodeStatus::kOutOfRange;
  if ((d[kFlags] & ~kInputFlagsMask) != 0) return DecodeStatus::kOutOfRange;
  if ((d[kPedals] & ~kPedalMask) != 0) return DecodeStatus::kOutOfRange;
  InputReport r;
  for (std::size_t c = 0; c < kMaxChannels; ++c) {
    const std::uint8_t* ch = d + kChannels + c * kChannelStride;
    const std::int32_t depth_um = get_i32(ch + 1);
    const std::int32_t roll_urad = get_i32(ch + 5);
    if (ch[0] > 1) return DecodeStatus::kOutOfRange;
    if (depth_um < -kDepthMaxUm || depth_um > kDepthMaxUm) return DecodeStatus::kOutOfRange;
    if (roll_urad < -kRollMaxUrad || roll_urad > kRollMaxUrad) return DecodeStatus::kOutOfRange;
    if (ch[0] == 0 && (depth_um != 0 || roll_urad != 0)) return DecodeStatus::kOutOfRange;
    r.channels[c].present = ch[0] == 1;
    r.channels[c].depth_mm = depth_um / 1e3;
    r.channels[c].roll_rad = roll_urad / 1e6;
  }
  const std::uint16_t syringe_ul = get_u16(d + kSyringe);
  const std::int16_t balloon_dkpa = get_i16(d + kBalloon);
  if (syringe_ul > kSyringeMaxUl) return DecodeStatus::kOutOfRange;
  if (balloon_dkpa < kBalloonMinDkpa || balloon_dkpa > kBalloonMaxDkpa) {
    return DecodeStatus::kOutOfRange;
  }
  r.version = d[kVersion];
  r.sequence = get_u16(d + kSequence);
  r.device_time_us = get_u32(d + kTime);
  r.fault_cause = static_cast<FaultCause>(d[kFault]);
  r.estop = (d[kFlags] & kFlagEstop) != 0;
  r.deadman = (d[kFlags] & kFlagDeadman) != 0;
  r.homed = (d[kFlags] & kFlagHomed) != 0;
  r.buttons = get_u16(d + kButtons);
  r.pedals = d[kPedals];
  r.syringe_ml = syringe_ul / 1e3;
  r.balloon_kpa = balloon_dkpa / 10.0;
  out = r;
  return DecodeStatus::kOk;
}

}  // namespace

const char* to_string(DecodeStatus status) {
  switch (status) {
    case DecodeStatus::kOk: return "ok";
    case DecodeStatus::kShort: return "short";
    case DecodeStatus::kLong: return "long";
    case DecodeStatus::kWrongReportId: return "wrong report id";
    case DecodeStatus::kBadCrc: return "bad crc";
    case DecodeStatus::kBadVersion: return "bad version";
    case DecodeStatus::kOutOfRange: return "out of range";
  }
  return "unknown status";
}

std::uint16_t crc16_ccitt_false(const std::uint8_t* data, std::size_t len) {
  // bitwise, msb first: 46 bytes per report do not need a table
  std::uint16_t crc = 0xFFFF;
  for (std::size_t i = 0; i < len; ++i) {
    crc = static_cast<std::uint16_t>(crc ^ (data[i] << 8));
    for (int b = 0; b < 8; ++b) {
      crc = (crc & 0x8000) ? static_cast<std::uint16_t>((crc << 1) ^ 0x1021)
                           : static_cast<std::uint16_t>(crc << 1);
    }
  }
  return crc;
}

DecodeStatus encode_input(const InputReport& in, std::uint8_t* out) {
  using namespace in_off;
  if (in.version != kProtocolVersion) return DecodeStatus::kBadVersion;
  if (static_cast<std::uint8_t>(in.fault_cause) > kMaxFaultCause) return DecodeStatus::kOutOfRange;
  if ((in.pedals & ~kPedalMask) != 0) return DecodeStatus::kOutOfRange;

  // convert every value first so that a rejected report writes nothing
  std::int64_t depth_um[kMaxChannels], roll_urad[kMaxChannels], syringe_ul = 0, balloon_dkpa = 0;
  for (std::size_t c = 0; c < kMaxChannels; ++c) {
    const InputChannel& ch = in.channels[c];
    if (!to_fixed(ch.depth_mm, 1e3, -kDepthMaxUm, kDepthMaxUm, depth_um[c]) ||
        !to_fixed(ch.roll_rad, 1e6, -kRollMaxUrad, kRollMaxUrad, roll_urad[c])) {
      return DecodeStatus::kOutOfRange;
    }
    if (!ch.present && (depth_um[c] != 0 || roll_urad[c] != 0)) return DecodeStatus::kOutOfRange;
  }
  if (!to_fixed(in.syringe_ml, 1e3, 0, kSyringeMaxUl, syringe_ul) ||
      !to_fixed(in.balloon_kpa, 10.0, kBalloonMinDkpa, kBalloonMaxDkpa, balloon_dkpa)) {
    return DecodeStatus::kOutOfRange;
  }

  out[kId] = kInputReportId;
  out[kVersion] = in.version;
  put_u16(out + kSequence, in.sequence);
  put_u32(out + kTime, in.device_time_us);
  out[kFault] = static_cast<std::uint8_t>(in.fault_cause);
  out[kFlags] = static_cast<std::uint8_t>((in.estop ? kFlagEstop : 0) | (in.deadman ? kFlagDeadman : 0) | (in.homed ? kFlagHomed : 0));
  put_u16(out + kButtons, in.buttons);
  out[kPedals] = in.pedals;
  for (std::size_t c = 0; c < kMaxChannels; ++c) {
    std::uint8_t* ch = out + kChannels + c * kChannelStride;
    ch[0] = in.channels[c].present ? 1 : 0;
    put_i32(ch + 1, static_cast<std::int32_t>(depth_um[c]));
    put_i32(ch + 5, static_cast<std::int32_t>(roll_urad[c]));
  }
  put_u16(out + kSyringe, static_cast<std::uint16_t>(syringe_ul));
  put_i16(out + kBalloon, static_cast<std::int16_t>(balloon_dkpa));
  put_crc(out, kCrc);
  return DecodeStatus::kOk;
}

DecodeStatus decode_input(const std::uint8_t* data, std::size_t len, InputReport& out) {
  if (len < kInputReportSize) return DecodeStatus::kShort;
  if (len > kInputReportSize) return DecodeStatus::kLong;
  if (data[in_off::kId] != kInputReportId) return DecodeStatus::kWrongReportId;
  if (!crc_ok(data, in_off::kCrc)) return DecodeStatus::kBadCrc;
  return decode_input_body(data, out);
}

DecodeStatus encode_output(const OutputReport& in, std::uint8_t* out) {
  using namespace out_off;
  if (in.watchdog_ms < kWatchdogMinMs || in.watchdog_ms > kWatchdogMaxMs) {
    return DecodeStatus::kOutOfRange;
  }
  std::int64_t force_mn[kMaxChannels], torque_unm[kMaxChannels];
  for (std::size_t c = 0; c < kMaxChannels; ++c) {
    if (!to_fixed(in.channels[c].force_N, 1e3, -kForceMaxMn, kForceMaxMn, force_mn[c]) ||
        !to_fixed(in.channels[c].torque_Nmm, 1e3, -kTorqueMaxUnm, kTorqueMaxUnm, torque_unm[c])) {
      return DecodeStatus::kOutOfRange;
    }
  }
  out[kId] = kOutputReportId;
  out[kVersion] = kProtocolVersion;
  put_u16(out + kSequence, in.sequence);
  out[kFlags] = in.enable ? kFlagEnable : 0;
  for (std::size_t c = 0; c < kMaxChannels; ++c) {
    std::uint8_t* ch = out + kChannels + c * kChannelStride;
    put_i16(ch, static_cast<std::int16_t>(force_mn[c]));
    put_i32(ch + 2, static_cast<std::int32_t>(torque_unm[c]));
  }
  put_u16(out + kWatchdog, in.watchdog_ms);
  put_crc(out, kCrc);
  return DecodeStatus::kOk;
}

DecodeStatus decode_output(const std::uint8_t* data, std::size_t len, OutputReport& out) {
  using namespace out_off;
  if (len < kOutputReportSize) return DecodeStatus::kShort;
  if (len > kOutputReportSize) return DecodeStatus::kLong;
  if (data[kId] != kOutputReportId) return DecodeStatus::kWrongReportId;
  if (!crc_ok(data, kCrc)) return DecodeStatus::kBadCrc;
  if (data[kVersion] != kProtocolVersion) return DecodeStatus::kBadVersion;
  if ((data[kFlags] & ~kOutputFlagsMask) != 0) return DecodeStatus::kOutOfRange;
  OutputReport r;
  for (std::size_t c = 0; c < kMaxChannels; ++c) {
    const std::uint8_t* ch = data + kChannels + c * kChannelStride;
    const std::int16_t force_mn = get_i16(ch);
    const std::int32_t torque_unm = get_i32(ch + 2);
    if (force_mn < -kForceMaxMn || force_mn > kForceMaxMn) return DecodeStatus::kOutOfRange;
    if (torque_unm < -kTorqueMaxUnm || torque_unm > kTorqueMaxUnm) return DecodeStatus::kOutOfRange;
    r.channels[c].force_N = force_mn / 1e3;
    r.channels[c].torque_Nmm = torque_unm / 1e3;
  }
  r.watchdog_ms = get_u16(data + kWatchdog);
  if (r.watchdog_ms < kWatchdogMinMs || r.watchdog_ms > kWatchdogMaxMs) {
    return DecodeStatus::kOutOfRange;
  }
  r.sequence = get_u16(data + kSequence);
  r.enable = (data[kFlags] & kFlagEnable) != 0;
  out = r;
  return DecodeStatus::kOk;
}

// ---- the stream decoder ----

std::size_t InputStream::feed(const std::uint8_t* data, std::size_t len) {
  // move the unconsumed bytes to the front, then take what fits
  if (begin_ > 0) {
    std::memmove(buffer_.data(), buffer_.data() + begin_, end_ - begin_);
    end_ -= begin_;
    begin_ = 0;
  }
  const std::size_t take = len < kCapacity - end_ ? len : kCapacity - end_;
  if (take > 0) std::memcpy(buffer_.data() + end_, data, take);
  end_ += take;
  return take;
}

bool InputStream::next(InputReport& out) {
  while (begin_ < end_) {
    const std::uint8_t* p = buffer_.data() + begin_;
    if (p[0] != kInputReportId) {
      ++garbage_bytes_;
      ++begin_;
      continue;
    }
    if (end_ - begin_ < kInputReportSize) return false;  // wait for the rest of the candidate
    InputReport r;
    DecodeStatus status = DecodeStatus::kBadCrc;
    if (crc_ok(p, in_off::kCrc)) status = decode_input_body(p, r);
    if (status != DecodeStatus::kOk) {
      // not a report here: skip its first byte and rescan from the next one
      if (status == DecodeStatus::kBadCrc) {
        ++bad_crc_;
      } else {
        ++invalid_;
      }
      ++garbage_bytes_;
      ++begin_;
      continue;
    }
    if (have_sequence_ && r.sequence != static_cast<std::uint16_t>(last_sequence_ + 1)) {
      ++sequence_gaps_;
    }
    have_sequence_ = true;
    last_sequence_ = r.sequence;
    ++reports_;
    begin_ += kInputReportSize;
    out = r;
    return true;
  }
  return false;
}

void InputStream::reset() { *this = InputStream(); }

void encode_command(Command command, std::uint8_t* out) {
  out[0] = kCommandReportId;
  out[1] = kProtocolVersion;
  out[2] = static_cast<std::uint8_t>(command);
  put_crc(out, 3);
}

DecodeStatus decode_command(const std::uint8_t* data, std::size_t len, Command& command) {
  if (len < kCommandReportSize) return DecodeStatus::kShort;
  if (len > kCommandReportSize) return DecodeStatus::kLong;
  if (data[0] != kCommandReportId) return DecodeStatus::kWrongReportId;
  if (!crc_ok(data, 3)) return DecodeStatus::kBadCrc;
  if (data[1] != kProtocolVersion) return DecodeStatus::kBadVersion;
  if (data[2] != static_cast<std::uint8_t>(Command::kHome) && data[2] != static_cast<std::uint8_t>(Command::kClearFault))
    return DecodeStatus::kOutOfRange;
  command = static_cast<Command>(data[2]);
  return DecodeStatus::kOk;
}

}  // namespace vasculab::protocol
