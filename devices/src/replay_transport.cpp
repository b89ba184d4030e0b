#include "vasculab/devices/replay_transport.h"

#include <atomic>
#include <cerrno>
#include <chrono>
#include <climits>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <mutex>
#include <thread>
#include <vector>

#include "report_ring.h"
#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"

namespace vasculab {

namespace {

constexpr const char* kHeader = "vasculab-device-record";
constexpr const char* kAccepted =
    "accepted: a first line 'vasculab-device-record 1', then lines '<t_us> <hex>' with t_us a "
    "non-negative integer (microseconds, non-decreasing) and hex an even number of hex digits (1 to "
    "1024 bytes); '#' comments and blank lines are ignored";

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

std::string trim(const std::string& s) {
  size_t b = 0, e = s.size();
  while (b < e && (s[b] == ' ' || s[b] == '\t')) ++b;
  while (e > b && (s[e - 1] == ' ' || s[e - 1] == '\t' || s[e - 1] == '\r' || s[e - 1] == '\n')) --e;
  return s.substr(b, e - b);
}

}  // namespace

MicrosecondClock steady_microsecond_clock() {
  return []() -> int64_t {
    return std::chrono::duration_cast<std::chrono::microseconds>(
               std::chrono::steady_clock::now().time_since_epoch())
        .count();
  };
}

// ---------------------------------------------------------------------------------------------
// recording

struct RecordingTransport::Impl {
  std::unique_ptr<Transport> inner;
  std::filesystem::path path;
  MicrosecondClock clock;
  std::mutex mutex;  // guards the file against a close from another thread
  std::unique_ptr<AtomicOutput> output;
  std::FILE* file = nullptr;
  int64_t start_us = 0;
  uint64_t recorded = 0;
  detail::ErrorText error;
  // one formatted line: time, space, hex, newline
  char line[32 + 2 * kMaxRecordReportBytes];

  // closes and commits the file (mutex held); never throws
  void finish() {
    if (file == nullptr) return;
    const bool flushed = std::fflush(file) == 0;
    const bool closed = std::fclose(file) == 0;
    file = nullptr;
    if (!flushed || !closed) {
      error.set("recording %s: writing the temporary file failed", path.c_str());
      output.reset();
      return;
    }
    try {
      output->commit();
    } catch (const std::exception& e) {
      error.set("recording %s: %s", path.c_str(), e.what());
    }
    output.reset();
  }
};

RecordingTransport::RecordingTransport(std::unique_ptr<Transport> inner, std::filesystem::path path,
                                       MicrosecondClock clock)
    : impl_(std::make_unique<Impl>()) {
  VASCULAB_DEMAND(inner != nullptr, "RecordingTransport needs a transport to wrap");
  const std::filesystem::path folder = path.parent_path().empty() ? "." : path.parent_path();
  if (!std::filesystem::is_directory(folder)) {
    throw InputError(path.string(), "the folder '" + folder.string() +
                                        "' does not exist; accepted: a file in an existing folder");
  }
  impl_->inner = std::move(inner);
  impl_->path = std::move(path);
  impl_->clock = clock ? std::move(clock) : steady_microsecond_clock();
}

RecordingTransport::~RecordingTransport() { close(); }

TransportStatus RecordingTransport::open() {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  if (impl_->file != nullptr) return TransportStatus::kOk;
  const TransportStatus status = impl_->inner->open();
  if (status != TransportStatus::kOk) {
    impl_->error.set("%s", impl_->inner->last_error().c_str());
    return status;
  }
  try {
    impl_->output = std::make_unique<AtomicOutput>(impl_->path);
  } catch (const std::exception& e) {
    impl_->error.set("recording: %s", e.what());
    impl_->inner->close();
    return TransportStatus::kError;
  }
  impl_->file = std::fopen(impl_->output->temp_path().c_str(), "wb");
  if (impl_->file == nullptr) {
    impl_->error.set("recording %s: cannot create %s: %s", impl_->path.c_str(),
                     impl_->output->temp_path().c_str(), std::strerror(errno));
    impl_->output.reset();
    impl_->inner->close();
    return TransportStatus::kError;
  }
  std::fprintf(impl_->file, "%s 1\n# %s\n", kHeader, impl_->inner->description().c_str());
  impl_->recorded = 0;
  impl_->start_us = impl_->clock();
  return TransportStatus::kOk;
}

void RecordingTransport::close() {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->inner->close();
  impl_->finish();
}

TransportStatus RecordingTransport::reopen() {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->inner->reopen();
}

bool RecordingTransport::is_open() const { return impl_->inner->is_open(); }

TransportStatus RecordingTransport::read(uint8_t* buf, size_t capacity, size_t& length, int timeout_ms) {
  const TransportStatus status = impl_->inner->read(buf, capacity, length, timeout_ms);
  if (status != TransportStatus::kOk) return status;
  Impl& r = *impl_;
  const int64_t t_us = r.clock() - r.start_us;
  std::lock_guard<std::mutex> lock(r.mutex);
  if (r.file == nullptr) return status;
  if (length == 0 || length > kMaxRecordReportBytes) {
    r.error.set("recording: a report of %zu bytes was not recorded; accepted: 1 to %zu", length,
                kMaxRecordReportBytes);
    return status;
  }
  // format "<t_us> <hex>\n" by hand: no allocation
  static const char digits[] = "0123456789abcdef";
  int n = std::snprintf(r.line, 32, "%" PRId64 " ", t_us < 0 ? int64_t(0) : t_us);
  char* p = r.line + n;
  for (size_t i = 0; i < length; ++i) {
    *p++ = digits[buf[i] >> 4];
    *p++ = digits[buf[i] & 15];
  }
  *p++ = '\n';
  std::fwrite(r.line, 1, size_t(p - r.line), r.file);
  ++r.recorded;
  return status;
}

TransportStatus RecordingTransport::write(const uint8_t* data, size_t length) {
  return impl_->inner->write(data, length);
}

TransportStatus RecordingTransport::get_feature(uint8_t* buf, size_t capacity, size_t& length) {
  return impl_->inner->get_feature(buf, capacity, length);
}

TransportStatus RecordingTransport::set_feature(const uint8_t* data, size_t length) {
  return impl_->inner->set_feature(data, length);
}

std::string RecordingTransport::description() const {
  return "recording " + impl_->inner->description() + " to " + impl_->path.string();
}

std::string RecordingTransport::last_error() const {
  const std::string own = impl_->error.get();
  return own.empty() ? impl_->inner->last_error() : own;
}

uint64_t RecordingTransport::recorded() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->recorded;
}

// ---------------------------------------------------------------------------------------------
// replay

struct ReplayTransport::Impl {
  std::filesystem::path path;
  MicrosecondClock clock;
  std::vector<int64_t> times_us;
  std::vector<size_t> offsets;  // report i is bytes[offsets[i], offsets[i + 1])
  std::vector<uint8_t> bytes;
  std::atomic<bool> open{false};
  std::atomic<size_t> position{0};
  int64_t start_us = 0;
  detail::ErrorText error;
};

ReplayTransport::ReplayTransport(std::filesystem::path path, MicrosecondClock clock)
    : impl_(std::make_unique<Impl>()) {
  Impl& r = *impl_;
  r.path = std::move(path);
  r.clock = clock ? std::move(clock) : steady_microsecond_clock();
  const std::string subject = r.path.string();
  std::ifstream in(r.path, std::ios::binary);
  if (!in) throw InputError(subject, "cannot be read (missing or no permission); " + std::string(kAccepted));
  std::string raw;
  size_t line_number = 0;
  bool header = false;
  r.offsets.push_back(0);
  while (std::getline(in, raw)) {
    ++line_number;
    const std::string line = trim(raw);
    const std::string where = "line " + std::to_string(line_number) + ": ";
    if (!header) {
      const std::string prefix = std::string(kHeader) + " ";
      if (line.rfind(prefix, 0) != 0) {
        throw InputError(subject, where + "'" + line.substr(0, 60) +
                                      "' is not a device record header; " + kAccepted);
      }
      if (trim(line.substr(prefix.size())) != "1") {
        throw InputError(subject, where + "record version '" + line.substr(prefix.size()) +
                                      "' is not supported; accepted: 1");
      }
      header = true;
      continue;
    }
    if (line.empty() || line[0] == '#') continue;
    const size_t space = line.find_first_of(" \t");
    const auto bad = [&](const std::string& what) {
      throw InputError(subject, where + what + " in '" + line.substr(0, 60) + "'; " + kAccepted);
    };
    if (space == std::string::npos) bad("no space between time and report");
    const std::string time_text = line.substr(0, space);
    const std::string hex = trim(line.substr(space + 1));
    int64_t t_us = 0;
    for (char c : time_text) {
      if (c < '0' || c > '9' || t_us > (INT64_MAX - 9) / 10) bad("the time '" + time_text + "' is not a non-negative integer");
      t_us = t_us * 10 + (c - '0');
    }
    if (!r.times_us.empty() && t_us < r.times_us.back()) {
      bad("the time " + std::to_string(t_us) + " us is before the previous report's " +
          std::to_string(r.times_us.back()) + " us");
    }
    if (hex.empty() || hex.size() % 2 != 0) bad("the report has an odd or zero number of hex digits");
    if (hex.size() / 2 > kMaxRecordReportBytes) bad("the report is longer than 1024 bytes");
    for (size_t i = 0; i < hex.size(); i += 2) {
      const int hi = hex_value(hex[i]);
      const int lo = hex_value(hex[i + 1]);
      if (hi < 0 || lo < 0) bad("'" + hex.substr(i, 2) + "' is not a hex byte");
      r.bytes.push_back(uint8_t(hi * 16 + lo));
    }
    r.times_us.push_back(t_us);
    r.offsets.push_back(r.bytes.size());
  }
  if (!header) throw InputError(subject, "line 1: the file is empty; " + std::string(kAccepted));
}

ReplayTransport::~ReplayTransport() { close(); }

TransportStatus ReplayTransport::open() {
  if (impl_->open) return TransportStatus::kOk;
  impl_->position = 0;
  impl_->start_us = impl_->clock();
  impl_->open = true;
  return TransportStatus::kOk;
}

void ReplayTransport::close() { impl_->open = false; }

bool ReplayTransport::is_open() const { return impl_->open; }

TransportStatus ReplayTransport::read(uint8_t* buf, size_t capacity, size_t& length, int timeout_ms) {
  using Clock = std::chrono::steady_clock;
  Impl& r = *impl_;
  length = 0;
  if (!r.open) {
    r.error.set("replay %s: read on a closed transport", r.path.c_str());
    return TransportStatus::kError;
  }
  const size_t i = r.position;
  if (i >= r.times_us.size()) return TransportStatus::kDisconnected;
  // the timeout runs on the real clock; the report is due on the (injectable) replay clock
  const Clock::time_point deadline = Clock::now() + std::chrono::milliseconds(timeout_ms > 0 ? timeout_ms : 0);
  for (;;) {
    const int64_t now_us = r.clock() - r.start_us;
    if (now_us >= r.times_us[i]) break;
    if (timeout_ms == 0) return TransportStatus::kTimeout;
    int64_t sleep_us = r.times_us[i] - now_us;
    if (sleep_us > 1000) sleep_us = 1000;  // the injected clock may jump: look again each ms
    if (timeout_ms > 0) {
      const int64_t left_us =
          std::chrono::duration_cast<std::chrono::microseconds>(deadline - Clock::now()).count();
      if (left_us <= 0) return TransportStatus::kTimeout;
      if (sleep_us > left_us) sleep_us = left_us;
    }
    std::this_thread::sleep_for(std::chrono::microseconds(sleep_us));
  }
  const size_t size = r.offsets[i + 1] - r.offsets[i];
  length = size < capacity ? size : capacity;
  std::memcpy(buf, &r.bytes[r.offsets[i]], length);
  r.position = i + 1;
  return TransportStatus::kOk;
}

TransportStatus ReplayTransport::write(const uint8_t*, size_t) {
  if (!impl_->open) return TransportStatus::kError;
  return impl_->position >= impl_->times_us.size() ? TransportStatus::kDisconnected : TransportStatus::kOk;
}

TransportStatus ReplayTransport::get_feature(uint8_t*, size_t, size_t& length) {
  length = 0;
  impl_->error.set("replay %s: a record holds no feature reports", impl_->path.c_str());
  return TransportStatus::kError;
}

TransportStatus ReplayTransport::set_feature(const uint8_t*, size_t) {
  impl_->error.set("replay %s: a record holds no feature reports", impl_->path.c_str());
  return TransportStatus::kError;
}

std::string ReplayTransport::description() const { return "replay " + impl_->path.string(); }

std::string ReplayTransport::last_error() const { return impl_->error.get(); }

size_t ReplayTransport::report_count() const { return impl_->times_us.size(); }

size_t ReplayTransport::position() const { return impl_->position; }

}  // namespace vasculab
