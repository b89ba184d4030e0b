#pragma once
// A lock-free latest-value buffer between one writer (the simulation, at its own rate) and one
// reader (the 1 kHz haptic loop): the reader always gets the last complete value, never a torn one,
// and neither side ever blocks or allocates. A sequence lock over two slots: the writer fills the
// slot the readers are not directed to, then publishes it with an even sequence number; a reader
// retries only when the writer lapped it (two writes during one copy).
#include <array>
#include <atomic>
#include <cstdint>
#include <type_traits>

namespace vasculab {

template <class T>
class LatestValue {
  static_assert(std::is_trivially_copyable_v<T>, "LatestValue holds plain values (memcpy-able)");

 public:
  /// Publishes `value` (writer thread only). Wait-free.
  void publish(const T& value) {
    // odd: a write is in progress (acquire: the slot's stores cannot move above it)
    const uint64_t seq = seq_.fetch_add(1, std::memory_order_acquire);
    const size_t slot = static_cast<size_t>((seq / 2 + 1) % 2);  // the slot readers are not on
    store(slot, value);                                           // release stores
    seq_.store(seq + 2, std::memory_order_release);               // even: slot (seq / 2 + 1) % 2 is current
  }

  /// Copies the last published value into `out` (reader thread). False when nothing has been
  /// published yet. Lock-free: retries only while a write overlaps the copy.
  bool read(T& out) const {
    for (;;) {
      // the w-th write goes to slot w % 2 and moves the sequence from 2 (w - 1) through 2 w - 1 to
      // 2 w; at sequence 2 k or 2 k + 1 write k is the last complete one
      const uint64_t before = seq_.load(std::memory_order_acquire);
      const uint64_t stable = before & ~uint64_t{1};
      if (stable == 0) return false;
      load(static_cast<size_t>((stable / 2) % 2), out);  // acquire loads: the check below stays after them
      const uint64_t after = seq_.load(std::memory_order_relaxed);
      // slot k % 2 is written again only by write k + 2, which starts at sequence 2 k + 3
      if (after <= stable + 2) return true;
    }
  }

  /// How many values have been published.
  uint64_t published() const { return seq_.load(std::memory_order_acquire) / 2; }

 private:
  // word-wise atomic copies, so an overlapping read and write are not a data race: a reader that
  // sees a word of a later write (release store, acquire load) also sees that write's odd sequence
  // number. No fences: ThreadSanitizer does not model them
  static constexpr size_t kWords = (sizeof(T) + sizeof(uint64_t) - 1) / sizeof(uint64_t);
  void store(size_t slot, const T& value) {
    uint64_t words[kWords] = {};
    __builtin_memcpy(words, &value, sizeof(T));
    for (size_t i = 0; i < kWords; ++i) slots_[slot][i].store(words[i], std::memory_order_release);
  }
  void load(size_t slot, T& out) const {
    uint64_t words[kWords];
    for (size_t i = 0; i < kWords; ++i) words[i] = slots_[slot][i].load(std::memory_order_acquire);
    __builtin_memcpy(&out, words, sizeof(T));
  }
  std::atomic<uint64_t> seq_{0};
  std::array<std::array<std::atomic<uint64_t>, kWords>, 2> slots_{};
};

}  // namespace vasculab
