#pragma once
// Recording and playback of device input.
//
// The record format (".vdr", text, one report a line):
//   vasculab-device-record 1
//   # lines starting with '#' and blank lines are ignored
//   <t_us> <hex>
// where t_us is the time in microseconds since the recording transport opened (a non-negative
// integer, non-decreasing from line to line) and hex is the report as an even number of hex digits
// (2 to 2 * kMaxRecordReportBytes of them, upper or lower case), e.g. "1500 01ff7f00".
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "vasculab/devices/transport.h"

namespace vasculab {

/// The longest report a record file holds, in bytes.
constexpr size_t kMaxRecordReportBytes = 1024;

/// A monotonic clock in microseconds; the default is std::chrono::steady_clock.
using MicrosecondClock = std::function<int64_t()>;
MicrosecondClock steady_microsecond_clock();

/// Wraps any transport and records every input report it reads (kOk only) with its time.
/// Lines stream into a temporary file beside `path` and the file is renamed over `path` on
/// close(), so an interrupted session never leaves a half-written record. Everything else is passed
/// through to the inner transport.
class RecordingTransport final : public Transport {
 public:
  /// Throws InputError when the folder of `path` does not exist. `clock` gives the report times.
  RecordingTransport(std::unique_ptr<Transport> inner, std::filesystem::path path,
                     MicrosecondClock clock = steady_microsecond_clock());
  ~RecordingTransport() override;

  /// Opens the inner transport and starts the record (time 0 is now).
  TransportStatus open() override;
  /// Closes the inner transport and commits the record file; a failure to write it shows in
  /// last_error().
  void close() override;
  bool is_open() const override;
  TransportStatus read(uint8_t* buf, size_t capacity, size_t& length, int timeout_ms) override;
  TransportStatus write(const uint8_t* data, size_t length) override;
  TransportStatus get_feature(uint8_t* buf, size_t capacity, size_t& length) override;
  TransportStatus set_feature(const uint8_t* data, size_t length) override;
  /// Re-opens the inner transport only: the record goes on (a re-plug is a gap in its times).
  TransportStatus reopen() override;
  std::string description() const override;
  std::string last_error() const override;

  /// Reports recorded so far.
  uint64_t recorded() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Plays a record file back: read() returns each report once the clock has reached its time
/// (measured from open()), kTimeout before that, and kDisconnected after the last one. Writes are
/// accepted and discarded; feature reports answer kError.
class ReplayTransport final : public Transport {
 public:
  /// Reads and checks the whole file now. Throws InputError naming the file and line when it is
  /// missing, has no or a wrong header, or a line is not "<t_us> <hex>" with times non-decreasing.
  explicit ReplayTransport(std::filesystem::path path,
                           MicrosecondClock clock = steady_microsecond_clock());
  ~ReplayTransport() override;

  TransportStatus open() override;
  void close() override;
  bool is_open() const override;
  TransportStatus read(uint8_t* buf, size_t capacity, size_t& length, int timeout_ms) override;
  TransportStatus write(const uint8_t* data, size_t length) override;
  TransportStatus get_feature(uint8_t* buf, size_t capacity, size_t& length) override;
  TransportStatus set_feature(const uint8_t* data, size_t length) override;
  std::string description() const override;
  std::string last_error() const override;

  /// Reports in the file, and reports returned so far since open().
  size_t report_count() const;
  size_t position() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vasculab
