#pragma once
// The 1 kHz haptic loop's timing: a thread that calls a tick handler on absolute deadlines
// (t0 + k period, never drifting behind: a late tick is counted as an overrun and the next
// deadline stays on the grid), with real-time priority when the system permits it (and says when
// it does not), and an injectable clock so tests run deterministically and fast. What a tick does
// (read the device, run the safety chain, write the command) is the handler's. Times in µs.
#include <atomic>
#include <cstdint>
#include <string>
#include <thread>
#include <vector>

namespace vasculab {

/// The loop's time source. now_us is monotonic (µs); sleep_until_us blocks until now_us() >= t
/// (a test clock may simply advance its time to t).
class LoopClock {
 public:
  virtual ~LoopClock() = default;
  virtual int64_t now_us() = 0;
  virtual void sleep_until_us(int64_t t_us) = 0;
};

/// std::chrono::steady_clock, sleeping with clock_nanosleep(TIMER_ABSTIME) on CLOCK_MONOTONIC.
class SteadyClock final : public LoopClock {
 public:
  int64_t now_us() override;
  void sleep_until_us(int64_t t_us) override;
};

/// Called once per tick on the loop's thread. Must not block for long, allocate or throw: a
/// throwing handler stops the loop (counted in LoopStats::handler_faults).
class TickHandler {
 public:
  virtual ~TickHandler() = default;
  /// tick k of the loop, at time now_us (its deadline was t0 + k period)
  virtual void tick(int64_t k, int64_t now_us) = 0;
};

struct LoopOptions {
  int64_t period_us = 1000;      ///< 1 kHz, >= 50
  bool realtime_priority = true; ///< ask for SCHED_FIFO (granted only with the right to it)
  int priority = 80;             ///< SCHED_FIFO priority, 1..99
  int64_t max_ticks = -1;        ///< stop after this many ticks (-1: until stop())
  /// lock the process's memory (mlockall, current and future pages) from start() to stop(), when
  /// permitted (and not under a sanitizer), so that no tick waits on a page fault
  bool lock_memory = true;
};

/// Timing of a run. Periods are the times between successive tick starts.
struct LoopStats {
  int64_t ticks = 0;
  int64_t overruns = 0;           ///< ticks whose handler ran past the next deadline
  int64_t skipped_deadlines = 0;  ///< deadlines given up after overruns (the next tick starts on the grid)
  int64_t handler_faults = 0;
  double rate_hz = 0;             ///< ticks over the run's duration
  double period_us_p50 = 0, period_us_p99 = 0, period_us_max = 0;
  double jitter_us_p99 = 0;       ///< |start - deadline|, 99th percentile
  /// the two parts of a long period: the largest lateness of a tick's start past its deadline (the
  /// thread woke late: the machine's scheduling, what cyclictest measures) and the longest
  /// handler run (the loop's own work), both µs
  double wake_late_us_max = 0, tick_us_max = 0;
  bool realtime = false;          ///< SCHED_FIFO was granted
  std::string realtime_note;      ///< why not, when it was asked for and refused
  bool memory_locked = false;     ///< mlockall was granted
  std::string memory_note;        ///< why not
};

/// Runs `handler` every options.period_us on its own thread between start() and stop(). The
/// period samples are kept in a preallocated buffer (the first `period_capacity` periods; later
/// ones only update the maximum), so the loop allocates nothing while it runs.
class HapticLoop {
 public:
  HapticLoop(LoopClock& clock, TickHandler& handler, const LoopOptions& options, size_t period_capacity = 1 << 20);
  ~HapticLoop();  ///< stops
  HapticLoop(const HapticLoop&) = delete;
  HapticLoop& operator=(const HapticLoop&) = delete;

  /// Starts the thread (InputError("period_us" / "priority") for options out of range, checked
  /// by the constructor). Calling it twice is an error (std::logic_error).
  void start();
  /// Asks the loop to stop after its current tick and joins the thread. Safe to call twice.
  void stop();
  /// Blocks until the loop has stopped by itself (max_ticks reached) or was stopped.
  void join();
  bool running() const { return running_.load(std::memory_order_acquire); }

  /// The run's timing, computed when the loop has stopped (percentiles over the kept periods);
  /// while it runs, only `ticks`.
  LoopStats stats() const;

 private:
  void run();
  LoopClock& clock_;
  TickHandler& handler_;
  LoopOptions options_;
  std::thread thread_;
  std::atomic<bool> stop_{false}, running_{false};
  std::atomic<int64_t> ticks_{0};
  bool started_ = false;
  bool locked_ = false;  // mlockall held (released by stop)
  std::vector<float> periods_us_, jitter_us_;
  size_t kept_ = 0;
  LoopStats stats_;
  int64_t first_us_ = 0, last_us_ = 0;
};

}  // namespace vasculab
