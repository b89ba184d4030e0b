#pragma once
// The reference catheter-interface device's HID protocol (vendor usage page 0xFF00): one fixed
// input report (device -> host) and one fixed output report (host -> device), their pure codec
// and a stream decoder that re-synchronises after garbage. The byte layout, fixed-point units,
// ranges and CRC are documented in devices/PROTOCOL.md. Nothing here does I/O, throws or
// allocates.

#include <array>
#include <cstddef>
#include <cstdint>

namespace vasculab::protocol {

// ---- constants of the wire format (devices/PROTOCOL.md) ----
inline constexpr std::uint16_t kUsagePage = 0xFF00;
inline constexpr std::uint8_t kProtocolVersion = 1;
inline constexpr std::uint8_t kInputReportId = 0x01;
inline constexpr std::uint8_t kOutputReportId = 0x02;
inline constexpr std::size_t kMaxChannels = 3;
inline constexpr std::size_t kPedalCount = 4;
/// Bytes of one input report, report ID and CRC included.
inline constexpr std::size_t kInputReportSize = 46;
/// Bytes of one output report, report ID and CRC included.
inline constexpr std::size_t kOutputReportSize = 27;

// documented ranges, in the wire's integer units
inline constexpr std::int32_t kDepthMaxUm = 2'000'000;         // |depth| <= 2 m
inline constexpr std::int32_t kRollMaxUrad = 2'000'000'000;    // |roll| <= 2000 rad (~318 turns)
inline constexpr std::uint16_t kSyringeMaxUl = 60'000;         // 0 .. 60 mL
inline constexpr std::int16_t kBalloonMinDkpa = -1'000;        // -100 kPa gauge (vacuum)
inline constexpr std::int16_t kBalloonMaxDkpa = 30'000;        // 3000 kPa gauge (~30 atm)
inline constexpr std::int16_t kForceMaxMn = 30'000;            // |force| <= 30 N
inline constexpr std::int32_t kTorqueMaxUnm = 1'000'000;       // |torque| <= 1000 N·mm
inline constexpr std::uint16_t kWatchdogMinMs = 1;
inline constexpr std::uint16_t kWatchdogMaxMs = 1'000;

/// Why the device stopped driving its motors; kNone while it runs normally.
enum class FaultCause : std::uint8_t {
  kNone = 0,
  kWatchdog = 1,         // no valid output report within the watchdog timeout
  kOverCurrent = 2,
  kEncoder = 3,          // an encoder lost its count or reads implausible steps
  kOverTemperature = 4,
  kSupply = 5,           // motor supply under- or over-voltage
  kEstop = 6,            // the emergency stop is pressed
  kInternal = 7,         // firmware self-test or assertion
};
inline constexpr std::uint8_t kMaxFaultCause = 7;

/// What decode (and encode) found: kOk or the first problem, checked in this order: length,
/// report ID, CRC, version, field ranges.
enum class DecodeStatus : std::uint8_t {
  kOk,
  kShort,           // fewer bytes than the report's size
  kLong,            // more bytes than the report's size
  kWrongReportId,   // the first byte is not this report's ID
  kBadCrc,          // the CRC does not match the bytes before it
  kBadVersion,      // a protocol version other than kProtocolVersion
  kOutOfRange,      // a field outside its documented range (encode: also NaN and infinities)
};

/// A short lowercase name of `status` ("ok", "short", "bad crc", ...), a static string.
const char* to_string(DecodeStatus status);

/// One coaxial channel (outer catheter, inner catheter, guidewire) as the device measures it.
struct InputChannel {
  bool present = false;   // an instrument is loaded in this channel's sensor
  double depth_mm = 0.0;  // insertion depth, 1 µm resolution, |depth| <= 2000 mm; 0 when absent
  double roll_rad = 0.0;  // accumulated roll, 1 µrad resolution, |roll| <= 2000 rad; 0 when absent
};

/// The device's input report in host units.
struct InputReport {
  std::uint8_t version = kProtocolVersion;
  std::uint16_t sequence = 0;        // +1 per report, wraps 0xFFFF -> 0
  std::uint32_t device_time_us = 0;  // device clock, µs, wraps after ~71.6 min
  FaultCause fault_cause = FaultCause::kNone;
  std::array<InputChannel, kMaxChannels> channels{};
  std::uint16_t buttons = 0;         // bit i: button i pressed
  std::uint8_t pedals = 0;           // bit i (i < kPedalCount): pedal i pressed
  double syringe_ml = 0.0;           // contrast syringe volume, 1 µL resolution, 0 .. 60 mL
  double balloon_kpa = 0.0;          // balloon gauge pressure, 0.1 kPa resolution, -100 .. 3000 kPa
  bool estop = false;                // the emergency stop is pressed
  bool deadman = false;              // the dead-man switch is held (motors may run)
  bool homed = false;                // the device has found its reference positions since power-up
};

/// One channel's commanded haptic load.
struct OutputChannel {
  double force_N = 0.0;     // axial force, 1 mN resolution, |force| <= 30 N
  double torque_Nmm = 0.0;  // roll torque, 0.001 N·mm resolution, |torque| <= 1000 N·mm
};

/// The host's output report in host units.
struct OutputReport {
  std::uint16_t sequence = 0;  // +1 per report, wraps 0xFFFF -> 0
  bool enable = false;         // false: the device holds its motors at zero load
  std::array<OutputChannel, kMaxChannels> channels{};
  std::uint16_t watchdog_ms = 100;  // device zeroes its motors this long after the last valid report, 1 .. 1000 ms
};

/// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor) of `len` bytes at
/// `data`; CRC of "123456789" is 0x29B1.
std::uint16_t crc16_ccitt_false(const std::uint8_t* data, std::size_t len);

/// Writes `in` as exactly kInputReportSize bytes to `out` (depth rounded to µm, roll to µrad,
/// syringe to µL, balloon to 0.1 kPa). Returns kOk; or, writing nothing, kBadVersion when
/// `in.version` is not kProtocolVersion and kOutOfRange when a value is NaN, infinite, outside
/// its documented range after rounding, a pedal bit above kPedalCount, an unknown fault cause or
/// an absent channel with a non-zero depth or roll (values are rejected, never saturated).
DecodeStatus encode_input(const InputReport& in, std::uint8_t* out);

/// Decodes `len` bytes at `data` into `out`, which is written only when the result is kOk.
/// Accepts exactly kInputReportSize bytes; a report that decodes re-encodes to the same bytes.
DecodeStatus decode_input(const std::uint8_t* data, std::size_t len, InputReport& out);

/// Writes `in` as exactly kOutputReportSize bytes to `out` (force rounded to mN, torque to
/// 0.001 N·mm). Returns kOk; or, writing nothing, kOutOfRange when a value is NaN, infinite or
/// outside its documented range after rounding, or the watchdog is outside 1 .. 1000 ms.
DecodeStatus encode_output(const OutputReport& in, std::uint8_t* out);

/// Decodes `len` bytes at `data` into `out`, which is written only when the result is kOk.
/// Accepts exactly kOutputReportSize bytes; a report that decodes re-encodes to the same bytes.
DecodeStatus decode_output(const std::uint8_t* data, std::size_t len, OutputReport& out);

/// Finds input reports in a byte stream that may hold garbage (a serial or bulk stream, a
/// corrupted buffer): feed() bytes, then call next() until it returns false. It scans for the
/// report ID, checks the CRC, version and ranges, and after a bad candidate skips one byte and
/// rescans. Its buffer is a fixed member array; nothing allocates.
class InputStream {
 public:
  /// Bytes the internal buffer holds (eight reports).
  static constexpr std::size_t kCapacity = 8 * kInputReportSize;

  /// Appends up to `len` bytes at `data` and returns how many it took: all of them unless the
  /// buffer is full, in which case the caller drains next() and feeds the rest again.
  std::size_t feed(const std::uint8_t* data, std::size_t len);

  /// Writes the next valid report to `out` and returns true, or returns false when the buffered
  /// bytes hold no complete valid report yet (a partial candidate stays buffered).
  bool next(InputReport& out);

  /// Forgets buffered bytes, the last sequence number and every counter.
  void reset();

  /// Bytes fed but not yet consumed as garbage or as part of a report.
  std::size_t buffered() const { return end_ - begin_; }
  /// Bytes skipped while scanning (not a report ID, or the first byte of a rejected candidate).
  std::uint64_t garbage_bytes() const { return garbage_bytes_; }
  /// Candidates (report ID plus kInputReportSize - 1 bytes) whose CRC did not match.
  std::uint64_t bad_crc() const { return bad_crc_; }
  /// Candidates with a valid CRC but a wrong version or a field out of range.
  std::uint64_t invalid() const { return invalid_; }
  /// Reports whose sequence was not the previous report's plus one (0xFFFF -> 0 is no gap).
  std::uint64_t sequence_gaps() const { return sequence_gaps_; }
  /// Valid reports returned by next().
  std::uint64_t reports() const { return reports_; }

 private:
  std::array<std::uint8_t, kCapacity> buffer_{};
  std::size_t begin_ = 0;
  std::size_t end_ = 0;
  bool have_sequence_ = false;
  std::uint16_t last_sequence_ = 0;
  std::uint64_t garbage_bytes_ = 0;
  std::uint64_t bad_crc_ = 0;
  std::uint64_t invalid_ = 0;
  std::uint64_t sequence_gaps_ = 0;
  std::uint64_t reports_ = 0;
};

/// The command feature report (host -> device, a HID SET_FEATURE), ID 0x03, 5 bytes: report ID,
/// version, command code, CRC-16/CCITT-FALSE of bytes 0-2 (little-endian).
inline constexpr std::uint8_t kCommandReportId = 0x03;
inline constexpr std::size_t kCommandReportSize = 5;
enum class Command : std::uint8_t {
  kHome = 1,        // find the reference positions; the input report's homed flag rises when done
  kClearFault = 2,  // leave the fault state (the fault cause returns to 0 once its reason is gone)
};
/// Writes the command report for `command` into out (kCommandReportSize bytes).
void encode_command(Command command, std::uint8_t* out);
/// Reads a command report: kOk with `command` set, or the first problem (length, ID, CRC, version,
/// an unknown command code as kOutOfRange).
DecodeStatus decode_command(const std::uint8_t* data, std::size_t len, Command& command);

}  // namespace vasculab::protocol
