#pragma once
// Private helpers of the transports: a fixed-capacity ring of reports and a fixed-size error text.
// Neither allocates after construction and neither locks: callers hold their own mutex.
#include <cstdarg>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <mutex>
#include <string>
#include <vector>

namespace vasculab::detail {

// reports of up to max_bytes each, in slots allocated once
class ReportRing {
 public:
  ReportRing(size_t slots, size_t max_bytes)
      : max_bytes_(max_bytes), data_(slots * max_bytes), lengths_(slots, 0) {}

  size_t size() const { return count_; }
  size_t slots() const { return lengths_.size(); }
  size_t max_bytes() const { return max_bytes_; }
  bool empty() const { return count_ == 0; }
  bool full() const { return count_ == lengths_.size(); }
  void clear() { head_ = count_ = 0; }

  // false when full, empty or too long
  bool push(const uint8_t* data, size_t length) {
    if (full() || length == 0 || length > max_bytes_) return false;
    const size_t slot = (head_ + count_) % lengths_.size();
    std::memcpy(&data_[slot * max_bytes_], data, length);
    lengths_[slot] = length;
    ++count_;
    return true;
  }

  // copies the oldest report (truncated to capacity) and removes it; false when empty
  bool pop(uint8_t* buf, size_t capacity, size_t& length) {
    if (empty()) return false;
    length = lengths_[head_] < capacity ? lengths_[head_] : capacity;
    if (length > 0) std::memcpy(buf, &data_[head_ * max_bytes_], length);
    head_ = (head_ + 1) % lengths_.size();
    --count_;
    return true;
  }

 private:
  size_t max_bytes_;
  std::vector<uint8_t> data_;
  std::vector<size_t> lengths_;
  size_t head_ = 0;
  size_t count_ = 0;
};

// the last error of a transport, settable from the real-time path without allocating
class ErrorText {
 public:
  void set(const char* format, ...) __attribute__((format(printf, 2, 3))) {
    std::lock_guard<std::mutex> lock(mutex_);
    va_list args;
    va_start(args, format);
    std::vsnprintf(text_, sizeof(text_), format, args);
    va_end(args);
  }
  std::string get() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return std::string(text_);
  }

 private:
  mutable std::mutex mutex_;
  char text_[512] = {0};
};

}  // namespace vasculab::detail
