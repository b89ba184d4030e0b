// The haptic loop's timing (loop.cpp) with an injected clock: ticks on the grid, overruns counted
// without drifting behind, a throwing handler stops the loop, start/stop misuse; and the
// latest-value buffer (latest_value.h) between two threads.
#include "vasculab/haptics/loop.h"

#include <gtest/gtest.h>

#include <fstream>

#include <atomic>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

#include "vasculab/common/error.h"
#include "vasculab/haptics/latest_value.h"

namespace vasculab {
namespace {

// time advances only when the loop sleeps or a handler works
class FakeClock final : public LoopClock {
 public:
  int64_t now_us() override { return t_.load(); }
  void sleep_until_us(int64_t t) override {
    if (t > t_.load()) t_.store(t);
  }
  void advance(int64_t dt) { t_.fetch_add(dt); }
  std::atomic<int64_t> t_{1000000};
};

// records each tick's start; works `work_us` on every `every`-th tick
class Recorder final : public TickHandler {
 public:
  Recorder(FakeClock& c, int64_t work_us, int every) : clock(c), work(work_us), every_(every) {}
  void tick(int64_t k, int64_t now_us) override {
    starts.push_back(now_us);
    ks.push_back(k);
    if (every_ > 0 && k % every_ == every_ - 1) clock.advance(work);
  }
  FakeClock& clock;
  int64_t work;
  int every_;
  std::vector<int64_t> starts, ks;
};

LoopOptions ticks(int64_t n) {
  LoopOptions o;
  o.max_ticks = n;
  o.realtime_priority = false;
  return o;
}

TEST(HapticLoop, TicksOnTheGridAtExactlyTheRate) {
  FakeClock clock;
  Recorder r(clock, 0, 0);
  r.starts.reserve(1000);
  r.ks.reserve(1000);
  HapticLoop loop(clock, r, ticks(1000));
  loop.start();
  loop.join();
  const LoopStats s = loop.stats();
  EXPECT_EQ(s.ticks, 1000);
  EXPECT_EQ(s.overruns, 0);
  EXPECT_DOUBLE_EQ(s.rate_hz, 1000.0);
  EXPECT_DOUBLE_EQ(s.period_us_p50, 1000.0);
  EXPECT_DOUBLE_EQ(s.period_us_max, 1000.0);
  for (size_t i = 0; i < r.starts.size(); ++i) EXPECT_EQ(r.starts[i], 1000000 + 1000 * static_cast<int64_t>(i));
}

TEST(HapticLoop, ASlowTickIsAnOverrunAndTheNextStartsBackOnTheGrid) {
  FakeClock clock;
  Recorder r(clock, 2500, 10);  // every 10th tick works 2.5 ms
  r.starts.reserve(100);
  r.ks.reserve(100);
  HapticLoop loop(clock, r, ticks(100));
  loop.start();
  loop.join();
  const LoopStats s = loop.stats();
  // a slow tick at deadline k ends 2.5 ms later: deadlines k + 1 and k + 2 are gone, the next tick
  // starts at k + 3. The slow ones are k = 9, 19, 29, ...: ticks k = 0..9, then 12..19, 22..29, ...
  // (8 a decade), so 100 ticks reach k = 123 and 12 of them were slow
  EXPECT_EQ(s.ticks, 100);
  EXPECT_EQ(s.overruns, 12);
  EXPECT_EQ(s.skipped_deadlines, 24);
  EXPECT_EQ(r.ks.back(), 123);
  for (size_t i = 0; i < r.starts.size(); ++i) {
    EXPECT_EQ((r.starts[i] - 1000000) % 1000, 0) << i;             // every start on the grid
    EXPECT_EQ(r.starts[i], 1000000 + 1000 * r.ks[i]) << i;          // at its own deadline
  }
  EXPECT_DOUBLE_EQ(s.period_us_max, 3000.0);  // the slow tick's start to the next grid point ahead
}

// wakes `late_us` past the asked time on its `which`-th sleep, on time otherwise
class LateClock final : public LoopClock {
 public:
  LateClock(int which, int64_t late_us) : which_(which), late_(late_us) {}
  int64_t now_us() override { return t_; }
  void sleep_until_us(int64_t t) override {
    if (t > t_) t_ = t;
    if (++sleeps_ == which_) t_ += late_;
  }
  int64_t t_ = 1000000;
  int which_, sleeps_ = 0;
  int64_t late_;
};

class Worker final : public TickHandler {
 public:
  Worker(LateClock& c, int64_t k, int64_t work_us) : clock_(c), k_(k), work_(work_us) {}
  void tick(int64_t k, int64_t) override {
    if (k == k_) clock_.t_ += work_;
  }
  LateClock& clock_;
  int64_t k_, work_;
};

TEST(HapticLoop, ALongPeriodIsSplitIntoLateWakeUpAndTickWork) {
  // the 20th sleep wakes 700 us late, tick 40 works 300 us: each part reported on its own
  LateClock clock(20, 700);
  Worker w(clock, 40, 300);
  HapticLoop loop(clock, w, ticks(100));
  loop.start();
  loop.join();
  const LoopStats s = loop.stats();
  EXPECT_DOUBLE_EQ(s.wake_late_us_max, 700.0);
  EXPECT_DOUBLE_EQ(s.tick_us_max, 300.0);
  EXPECT_DOUBLE_EQ(s.period_us_max, 1700.0);  // the late tick's start from the one before it
  EXPECT_EQ(s.overruns, 0);
}

class Thrower final : public TickHandler {
 public:
  void tick(int64_t k, int64_t) override {
    if (k == 5) throw std::runtime_error("boom");
  }
};

TEST(HapticLoop, AThrowingHandlerStopsTheLoopAndIsCounted) {
  FakeClock clock;
  Thrower t;
  HapticLoop loop(clock, t, ticks(100));
  loop.start();
  loop.join();
  const LoopStats s = loop.stats();
  EXPECT_EQ(s.ticks, 5);
  EXPECT_EQ(s.handler_faults, 1);
  EXPECT_FALSE(loop.running());
}

TEST(HapticLoop, StopTwiceIsSafeAndStartTwiceIsRefused) {
  FakeClock clock;
  Recorder r(clock, 0, 0);
  r.starts.reserve(1 << 16);
  r.ks.reserve(1 << 16);
  HapticLoop loop(clock, r, ticks(50));
  loop.start();
  EXPECT_THROW(loop.start(), std::logic_error);
  loop.stop();
  loop.stop();
  EXPECT_FALSE(loop.running());
}

TEST(HapticLoop, BadOptionsAreRefusedByName) {
  FakeClock clock;
  Thrower t;
  LoopOptions o;
  o.period_us = 10;
  try {
    HapticLoop loop(clock, t, o);
    ADD_FAILURE() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "period_us");
  }
  o = LoopOptions{};
  o.priority = 0;
  EXPECT_THROW(HapticLoop(clock, t, o), InputError);
}

TEST(HapticLoop, RealTimePriorityIsReportedEitherWay) {
  SteadyClock clock;
  Thrower never;  // throws only at tick 5: 3 ticks
  LoopOptions o;
  o.max_ticks = 3;
  HapticLoop loop(clock, never, o);
  loop.start();
  loop.join();
  const LoopStats s = loop.stats();
  EXPECT_EQ(s.ticks, 3);
  if (!s.realtime) {
    EXPECT_NE(s.realtime_note.find("SCHED_FIFO"), std::string::npos) << s.realtime_note;
  }
}

// a value whose halves must always agree: a torn read would show a mismatch
struct Pair {
  int64_t a, b;
  double c[6];
};

TEST(LatestValue, AReaderNeverSeesATornValueAndEndsOnTheLastOne) {
  LatestValue<Pair> box;
  Pair p{};
  EXPECT_FALSE(box.read(p));
  constexpr int64_t kWrites = 200000;
  std::atomic<bool> started{false};
  std::atomic<int64_t> torn{0}, reads{0};
  // the reader runs until it has seen the last value; the writer starts once the reader runs
  std::thread reader([&] {
    Pair q{};
    int64_t last = 0;
    started.store(true);
    for (;;) {
      if (!box.read(q)) continue;
      ++reads;
      if (q.a != q.b || q.c[5] != static_cast<double>(q.a) || q.a < last) ++torn;
      last = q.a;
      if (q.a == kWrites) break;
    }
  });
  while (!started.load()) std::this_thread::yield();
  for (int64_t i = 1; i <= kWrites; ++i) {
    Pair w{i, i, {0, 0, 0, 0, 0, static_cast<double>(i)}};
    box.publish(w);
  }
  reader.join();
  EXPECT_EQ(torn.load(), 0);
  EXPECT_GT(reads.load(), 0);
  ASSERT_TRUE(box.read(p));
  EXPECT_EQ(p.a, kWrites);
  EXPECT_EQ(box.published(), static_cast<uint64_t>(kWrites));
}

}  // namespace
}  // namespace vasculab

namespace vasculab {
namespace {

// VmLck of /proc/self/status, kB (-1 when unreadable)
long locked_kb() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmLck:", 0) == 0) return std::stol(line.substr(6));
  return -1;
}

TEST(HapticLoop, MemoryIsLockedWhileTheLoopRunsOrTheRefusalIsSaid) {
  SteadyClock clock;
  Thrower never;
  LoopOptions o;
  o.max_ticks = 50;
  HapticLoop loop(clock, never, o);
  loop.start();
  const long during = locked_kb();
  loop.join();
  const LoopStats s = loop.stats();
  if (s.memory_locked) {
    EXPECT_GT(during, 0);
  } else {
    EXPECT_TRUE(s.memory_note.find("mlockall refused") != std::string::npos || s.memory_note.find("sanitizer") != std::string::npos)
        << s.memory_note;
  }
  loop.stop();
  EXPECT_EQ(locked_kb(), 0);  // released with the loop
  LoopOptions no;
  no.lock_memory = false;
  no.max_ticks = 1;
  HapticLoop plain(clock, never, no);
  plain.start();
  plain.join();
  EXPECT_FALSE(plain.stats().memory_locked);
  EXPECT_EQ(plain.stats().memory_note, "memory locking not asked for");
}

}  // namespace
}  // namespace vasculab
