// The haptic loop's timing (loop.h): absolute deadlines, overruns, real-time priority, statistics.
#include "vasculab/haptics/loop.h"

#include <pthread.h>
#include <sys/mman.h>
#include <sched.h>
#include <time.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <mutex>
#include <stdexcept>

#include "vasculab/common/error.h"

namespace vasculab {

int64_t SteadyClock::now_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void SteadyClock::sleep_until_us(int64_t t_us) {
  // steady_clock is CLOCK_MONOTONIC on Linux: sleep to the absolute time, resuming after signals
  timespec ts;
  ts.tv_sec = static_cast<time_t>(t_us / 1000000);
  ts.tv_nsec = static_cast<long>((t_us % 1000000) * 1000);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

HapticLoop::HapticLoop(LoopClock& clock, TickHandler& handler, const LoopOptions& options, size_t period_capacity)
    : clock_(clock), handler_(handler), options_(options) {
  if (options.period_us < 50)
    throw InputError("period_us", "is " + std::to_string(options.period_us) + "; accepted: >= 50 µs (at most 20 kHz)");
  if (options.priority < 1 || options.priority > 99)
    throw InputError("priority", "is " + std::to_string(options.priority) + "; accepted: 1..99 (SCHED_FIFO)");
  periods_us_.resize(period_capacity);
  jitter_us_.resize(period_capacity);
}

namespace {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr bool kSanitized = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
constexpr bool kSanitized = true;
#else
constexpr bool kSanitized = false;
#endif
#else
constexpr bool kSanitized = false;
#endif
std::mutex g_lock_mutex;  // guards g_lockers: loops holding the process's memory lock
int g_lockers = 0;
}  // namespace

HapticLoop::~HapticLoop() { stop(); }

void HapticLoop::start() {
  if (started_) throw std::logic_error("HapticLoop::start called twice");
  started_ = true;
  // the process's pages locked in memory, so that no tick waits on a page fault (the usual
  // real-time practice; on the 2-core VM the probe's longest period still varies from 1.3 to 7.6 ms
  // between 10 s runs, locked or not: late wake-ups, as cyclictest's own, SAFETY.md "The loop's timing")
  if (options_.lock_memory && kSanitized) {
    stats_.memory_note = "memory locking off under a sanitizer (its shadow memory would be locked too)";
  } else if (options_.lock_memory) {
    // process-wide: the first loop to start locks, the last to stop unlocks
    std::lock_guard<std::mutex> lock(g_lock_mutex);
    locked_ = g_lockers > 0 || mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
    if (locked_) ++g_lockers;
    if (!locked_)
      stats_.memory_note = std::string("mlockall refused (") + std::strerror(errno) +
                           "): page faults may delay ticks; grant CAP_IPC_LOCK or a memlock limit";
  } else {
    stats_.memory_note = "memory locking not asked for";
  }
  stats_.memory_locked = locked_;
  running_.store(true, std::memory_order_release);
  thread_ = std::thread([this] { run(); });
}

void HapticLoop::stop() {
  stop_.store(true, std::memory_order_release);
  join();
  if (locked_) {
    std::lock_guard<std::mutex> lock(g_lock_mutex);
    if (--g_lockers == 0) munlockall();  // the lock served the loops only
    locked_ = false;
  }
}

void HapticLoop::join() {
  if (thread_.joinable()) thread_.join();
}

void HapticLoop::run() {
  if (options_.realtime_priority) {

    sched_param sp{};
    sp.sched_priority = options_.priority;
    const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
    stats_.realtime = rc == 0;
    if (rc != 0)
      stats_.realtime_note = std::string("SCHED_FIFO refused (") + std::strerror(rc) +
                             "): running at normal priority; grant CAP_SYS_NICE or an rtprio limit for real-time scheduling";
  } else {
    stats_.realtime_note = "real-time priority not asked for";
  }
  const int64_t T = options_.period_us;
  const int64_t t0 = clock_.now_us();
  int64_t k = 0, last_start = 0;
  first_us_ = t0;
  while (!stop_.load(std::memory_order_acquire) && (options_.max_ticks < 0 || stats_.ticks < options_.max_ticks)) {
    const int64_t deadline = t0 + k * T;
    clock_.sleep_until_us(deadline);
    const int64_t start = clock_.now_us();
    if (stats_.ticks > 0) {
      const int64_t period = start - last_start;
      if (kept_ < periods_us_.size()) {
        periods_us_[kept_] = static_cast<float>(period);
        jitter_us_[kept_] = static_cast<float>(std::abs(start - deadline));
        ++kept_;
      }
      stats_.period_us_max = std::max(stats_.period_us_max, static_cast<double>(period));
    }
    stats_.wake_late_us_max = std::max(stats_.wake_late_us_max, static_cast<double>(start - deadline));
    last_start = start;
    try {
      handler_.tick(k, start);
    } catch (...) {
      ++stats_.handler_faults;
      break;
    }
    ++stats_.ticks;
    ticks_.store(stats_.ticks, std::memory_order_release);
    // the next deadline on the grid; a tick that ran past it is an overrun, and the deadlines
    // already gone are skipped to the next one ahead, rather than running late ticks back to
    // back: the loop never drifts behind the grid
    ++k;
    const int64_t now = clock_.now_us();
    stats_.tick_us_max = std::max(stats_.tick_us_max, static_cast<double>(now - start));
    if (now > t0 + k * T) {
      ++stats_.overruns;
      const int64_t behind = (now - (t0 + k * T)) / T + 1;
      stats_.skipped_deadlines += behind;
      k += behind;
    }
  }
  last_us_ = last_start;
  running_.store(false, std::memory_order_release);
}

LoopStats HapticLoop::stats() const {
  if (running_.load(std::memory_order_acquire)) {
    LoopStats s;  // while it runs only the tick count is safe to read
    s.ticks = ticks_.load(std::memory_order_acquire);
    return s;
  }
  LoopStats s = stats_;
  if (s.ticks > 1 && last_us_ > first_us_) s.rate_hz = 1e6 * static_cast<double>(s.ticks - 1) / static_cast<double>(last_us_ - first_us_);
  if (kept_ > 0) {
    std::vector<float> p(periods_us_.begin(), periods_us_.begin() + static_cast<std::ptrdiff_t>(kept_));
    std::vector<float> j(jitter_us_.begin(), jitter_us_.begin() + static_cast<std::ptrdiff_t>(kept_));
    auto pct = [](std::vector<float>& v, double q) {
      const size_t i = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
      std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(i), v.end());
      return static_cast<double>(v[i]);
    };
    s.period_us_p50 = pct(p, 0.50);
    s.period_us_p99 = pct(p, 0.99);
    s.jitter_us_p99 = pct(j, 0.99);
  }
  return s;
}

}  // namespace vasculab
