#pragma once
// An in-process transport for tests and for software devices. The host side is the Transport;
// the device side either queues reports by hand (device_push_input / device_pop_output) or sits
// behind a MockDevice, which a device emulator implements. Faults are injected from any thread
// while the loop reads: read delay, drops, bit flips, unplug/replug and stalls.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vasculab/devices/transport.h"

namespace vasculab {

/// A software device behind a MockTransport. Its methods are called from the host's thread
/// (the one calling read/write), without the mock's lock held, so they may call the mock's
/// device_* functions; they must not throw and, for the real-time path, should not allocate.
class MockDevice {
 public:
  virtual ~MockDevice() = default;
  /// Called by read() when no queued report is waiting: fills `buf` (`capacity` bytes) with the
  /// next input report and sets `length` in bytes, or returns false when it has none right now.
  virtual bool produce_input(uint8_t* buf, size_t capacity, size_t& length) = 0;
  /// Called by write() with each output report the host sends (`length` bytes).
  virtual void consume_output(const uint8_t* data, size_t length) = 0;
  /// Feature reports: the defaults answer kError ("no feature reports").
  virtual TransportStatus get_feature(uint8_t* buf, size_t capacity, size_t& length);
  virtual TransportStatus set_feature(const uint8_t* data, size_t length);
};

/// Sizes of the mock's fixed rings, allocated on construction.
struct MockOptions {
  size_t max_report_bytes = 64;  // longest report either way, in bytes
  size_t input_reports = 256;    // input reports that can wait for the host
  size_t output_reports = 256;   // output reports that can wait for the device side
  uint64_t seed = 1;             // seeds the drop and corruption generator
};

/// What the mock has done so far (counts since construction).
struct MockStats {
  uint64_t reports_read = 0;     // delivered to the host
  uint64_t reports_written = 0;  // accepted from the host
  uint64_t dropped = 0;          // input reports discarded by the drop faults
  uint64_t corrupted = 0;        // input reports with a flipped bit
  uint64_t timeouts = 0;
  uint64_t overflows = 0;        // device_push_input or write refused because a ring was full
};

class MockTransport final : public Transport {
 public:
  explicit MockTransport(MockOptions options = {});
  ~MockTransport() override;

  // the host side
  TransportStatus open() override;
  void close() override;
  bool is_open() const override;
  TransportStatus read(uint8_t* buf, size_t capacity, size_t& length, int timeout_ms) override;
  TransportStatus write(const uint8_t* data, size_t length) override;
  TransportStatus get_feature(uint8_t* buf, size_t capacity, size_t& length) override;
  TransportStatus set_feature(const uint8_t* data, size_t length) override;
  std::string description() const override;
  std::string last_error() const override;

  // the device side (any thread)
  /// Queues one input report of `length` bytes (1 to max_report_bytes) for the host to read.
  /// Returns false when the report is empty or too long, the ring is full, or the mock is
  /// unplugged. Does not allocate.
  bool device_push_input(const uint8_t* data, size_t length);
  bool device_push_input(const std::vector<uint8_t>& report);
  /// Takes the oldest output report the host wrote into `buf` (`capacity` bytes), setting `length`
  /// in bytes. Returns false when none is waiting. Ignored (always false) while a MockDevice is set.
  bool device_pop_output(uint8_t* buf, size_t capacity, size_t& length);
  /// The oldest output report as a vector, or an empty vector when none is waiting.
  std::vector<uint8_t> device_pop_output();
  /// Puts a software device behind the mock (nullptr removes it). Set it before the loop starts;
  /// the mock does not own it and it must outlive its use.
  void set_device(MockDevice* device);

  // faults (any thread, take effect on the next call)
  /// Every read sleeps this many microseconds before returning a report (0: none).
  void set_read_delay_us(int64_t delay_us);
  /// Drops every n-th input report that would reach the host (0: off, 1: drops them all).
  void set_drop_every(uint32_t n);
  /// Drops each input report with this probability (0 to 1) from the seeded generator.
  void set_drop_probability(double probability);
  /// Flips one random bit in each of the next `reports` input reports delivered.
  void corrupt_next(uint32_t reports);
  /// Unplugs: queued input is lost and every call returns kDisconnected until replug().
  void unplug();
  void replug();
  /// While stalled, reads wait out their timeout and return kTimeout; queued input stays queued.
  void set_stalled(bool stalled);

  MockStats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vasculab
