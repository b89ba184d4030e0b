#include "vasculab/devices/mock_transport.h"

#include <chrono>
#include <condition_variable>
#include <cstring>
#include <mutex>
#include <random>
#include <thread>

#include "report_ring.h"

namespace vasculab {

TransportStatus MockDevice::get_feature(uint8_t*, size_t, size_t& length) {
  length = 0;
  return TransportStatus::kError;
}

TransportStatus MockDevice::set_feature(const uint8_t*, size_t) { return TransportStatus::kError; }

struct MockTransport::Impl {
  explicit Impl(const MockOptions& o)
      : options(o),
        input(o.input_reports, o.max_report_bytes),
        output(o.output_reports, o.max_report_bytes),
        feature(o.max_report_bytes, 0),
        rng(o.seed) {}

  MockOptions options;
  mutable std::mutex mutex;
  std::condition_variable changed;  // input pushed, a fault changed, or closed
  detail::ReportRing input;
  detail::ReportRing output;
  std::vector<uint8_t> feature;  // the last set_feature without a device
  size_t feature_length = 0;
  MockDevice* device = nullptr;
  bool open = false;
  bool unplugged = false;
  bool stalled = false;
  int64_t read_delay_us = 0;
  uint32_t drop_every = 0;
  double drop_probability = 0.0;
  uint32_t corrupt_remaining = 0;
  uint64_t candidates = 0;  // reports that reached the drop check
  std::mt19937_64 rng;
  MockStats stats;
  detail::ErrorText error;

  // uniform in [0, 1) from the seeded generator, the same on every platform
  double uniform() { return double(rng() >> 11) * (1.0 / 9007199254740992.0); }

  // applies drops and corruption to a report in buf; false when it is dropped (lock held)
  bool deliver(uint8_t* buf, size_t length) {
    ++candidates;
    bool drop = drop_every > 0 && candidates % drop_every == 0;
    if (!drop && drop_probability > 0.0 && uniform() < drop_probability) drop = true;
    if (drop) {
      ++stats.dropped;
      return false;
    }
    if (corrupt_remaining > 0 && length > 0) {
      --corrupt_remaining;
      const size_t byte = size_t(rng() % length);
      buf[byte] ^= uint8_t(1u << (rng() % 8));
      ++stats.corrupted;
    }
    ++stats.reports_read;
    return true;
  }
};

MockTransport::MockTransport(MockOptions options) : impl_(std::make_unique<Impl>(options)) {}

MockTransport::~MockTransport() { close(); }

TransportStatus MockTransport::open() {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->open = true;
  return TransportStatus::kOk;
}

void MockTransport::close() {
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    impl_->open = false;
  }
  impl_->changed.notify_all();
}

bool MockTransport::is_open() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->open;
}

TransportStatus MockTransport::read(uint8_t* buf, size_t capacity, size_t& length, int timeout_ms) {
  using Clock = std::chrono::steady_clock;
  length = 0;
  const Clock::time_point deadline = Clock::now() + std::chrono::milliseconds(timeout_ms > 0 ? timeout_ms : 0);
  Impl& m = *impl_;
  std::unique_lock<std::mutex> lock(m.mutex);
  for (;;) {
    if (!m.open) {
      m.error.set("mock: read on a closed transport");
      return TransportStatus::kError;
    }
    if (m.unplugged) return TransportStatus::kDisconnected;
    bool got = false;
    if (!m.stalled) {
      size_t n = 0;
      if (m.input.pop(buf, capacity, n)) {
        got = m.deliver(buf, n);
        if (!got) continue;  // dropped: try the next one
      } else if (m.device != nullptr) {
        MockDevice* device = m.device;
        lock.unlock();
        const bool produced = device->produce_input(buf, capacity, n);
        lock.lock();
        if (produced && !m.unplugged && m.open) {
          if (n > capacity) n = capacity;
          got = m.deliver(buf, n);  // a dropped one falls through to the wait below
        }
      }
      if (got) {
        length = n;
        const int64_t delay_us = m.read_delay_us;
        lock.unlock();
        if (delay_us > 0) std::this_thread::sleep_for(std::chrono::microseconds(delay_us));
        return TransportStatus::kOk;
      }
    }
    // nothing to deliver: wait for a push, a fault change or the deadline
    if (timeout_ms == 0 || (timeout_ms > 0 && Clock::now() >= deadline)) {
      ++m.stats.timeouts;
      return TransportStatus::kTimeout;
    }
    if (timeout_ms < 0) {
      m.changed.wait(lock);
    } else {
      m.changed.wait_until(lock, deadline);
    }
  }
}

TransportStatus MockTransport::write(const uint8_t* data, size_t length) {
  Impl& m = *impl_;
  std::unique_lock<std::mutex> lock(m.mutex);
  if (!m.open) {
    m.error.set("mock: write on a closed transport");
    return TransportStatus::kError;
  }
  if (m.unplugged) return TransportStatus::kDisconnected;
  if (length == 0 || length > m.options.max_report_bytes) {
    m.error.set("mock: write of %zu bytes; accepted: 1 to %zu", length, m.options.max_report_bytes);
    return TransportStatus::kError;
  }
  if (m.device != nullptr) {
    MockDevice* device = m.device;
    ++m.stats.reports_written;
    lock.unlock();
    device->consume_output(data, length);
    return TransportStatus::kOk;
  }
  if (!m.output.push(data, length)) {
    ++m.stats.overflows;
    m.error.set("mock: output ring full (%zu reports): the device side is not popping", m.output.slots());
    return TransportStatus::kError;
  }
  ++m.stats.reports_written;
  return TransportStatus::kOk;
}

TransportStatus MockTransport::get_feature(uint8_t* buf, size_t capacity, size_t& length) {
  Impl& m = *impl_;
  length = 0;
  std::unique_lock<std::mutex> lock(m.mutex);
  if (!m.open) {
    m.error.set("mock: get_feature on a closed transport");
    return TransportStatus::kError;
  }
  if (m.unplugged) return TransportStatus::kDisconnected;
  if (m.device != nullptr) {
    MockDevice* device = m.device;
    lock.unlock();
    return device->get_feature(buf, capacity, length);
  }
  // without a device: the last feature report set, when its id matches
  if (m.feature_length == 0 || capacity == 0 || buf[0] != m.feature[0]) {
    m.error.set("mock: no feature report %u was set", capacity > 0 ? unsigned(buf[0]) : 0u);
    return TransportStatus::kError;
  }
  length = m.feature_length < capacity ? m.feature_length : capacity;
  std::memcpy(buf, m.feature.data(), length);
  return TransportStatus::kOk;
}

TransportStatus MockTransport::set_feature(const uint8_t* data, size_t length) {
  Impl& m = *impl_;
  std::unique_lock<std::mutex> lock(m.mutex);
  if (!m.open) {
    m.error.set("mock: set_feature on a closed transport");
    return TransportStatus::kError;
  }
  if (m.unplugged) return TransportStatus::kDisconnected;
  if (m.device != nullptr) {
    MockDevice* device = m.device;
    lock.unlock();
    return device->set_feature(data, length);
  }
  if (length == 0 || length > m.feature.size()) {
    m.error.set("mock: feature report of %zu bytes; accepted: 1 to %zu", length, m.feature.size());
    return TransportStatus::kError;
  }
  std::memcpy(m.feature.data(), data, length);
  m.feature_length = length;
  return TransportStatus::kOk;
}

std::string MockTransport::description() const { return "mock"; }

std::string MockTransport::last_error() const { return impl_->error.get(); }

bool MockTransport::device_push_input(const uint8_t* data, size_t length) {
  Impl& m = *impl_;
  {
    std::lock_guard<std::mutex> lock(m.mutex);
    if (m.unplugged) return false;
    if (!m.input.push(data, length)) {
      if (m.input.full()) ++m.stats.overflows;
      return false;
    }
  }
  m.changed.notify_all();
  return true;
}

bool MockTransport::device_push_input(const std::vector<uint8_t>& report) {
  return device_push_input(report.data(), report.size());
}

bool MockTransport::device_pop_output(uint8_t* buf, size_t capacity, size_t& length) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  length = 0;
  return impl_->output.pop(buf, capacity, length);
}

std::vector<uint8_t> MockTransport::device_pop_output() {
  std::vector<uint8_t> report(impl_->options.max_report_bytes);
  size_t length = 0;
  if (!device_pop_output(report.data(), report.size(), length)) return {};
  report.resize(length);
  return report;
}

void MockTransport::set_device(MockDevice* device) {
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    impl_->device = device;
  }
  impl_->changed.notify_all();
}

void MockTransport::set_read_delay_us(int64_t delay_us) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->read_delay_us = delay_us > 0 ? delay_us : 0;
}

void MockTransport::set_drop_every(uint32_t n) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->drop_every = n;
  impl_->candidates = 0;
}

void MockTransport::set_drop_probability(double probability) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->drop_probability = probability < 0.0 ? 0.0 : (probability > 1.0 ? 1.0 : probability);
}

void MockTransport::corrupt_next(uint32_t reports) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->corrupt_remaining = reports;
}

void MockTransport::unplug() {
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    impl_->unplugged = true;
    impl_->input.clear();
  }
  impl_->changed.notify_all();
}

void MockTransport::replug() {
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    impl_->unplugged = false;
  }
  impl_->changed.notify_all();
}

void MockTransport::set_stalled(bool stalled) {
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    impl_->stalled = stalled;
  }
  impl_->changed.notify_all();
}

MockStats MockTransport::stats() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->stats;
}

}  // namespace vasculab
