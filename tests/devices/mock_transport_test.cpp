// the mock transport: round trips, timeouts and every injected fault
#include "vasculab/devices/mock_transport.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

#include "malloc_count.h"

// weak: devices_tests counts allocations only once it links support/malloc_count.cpp
namespace vasculab::test {
bool malloc_counting_available() __attribute__((weak));
void start_counting_mallocs() __attribute__((weak));
long stop_counting_mallocs() __attribute__((weak));
}  // namespace vasculab::test

namespace vasculab {
namespace {

using Clock = std::chrono::steady_clock;
using Bytes = std::vector<uint8_t>;

// reads one report, returning its status and filling `out`
TransportStatus read_one(Transport& t, Bytes& out, int timeout_ms = 50) {
  uint8_t buf[64];
  size_t length = 0;
  const TransportStatus s = t.read(buf, sizeof(buf), length, timeout_ms);
  out.assign(buf, buf + length);
  return s;
}

TEST(MockTransport, RoundTripsInputAndOutput) {
  MockTransport mock;
  ASSERT_EQ(mock.open(), TransportStatus::kOk);
  EXPECT_TRUE(mock.is_open());
  ASSERT_TRUE(mock.device_push_input(Bytes{1, 2, 3}));
  ASSERT_TRUE(mock.device_push_input(Bytes{4}));
  Bytes got;
  EXPECT_EQ(read_one(mock, got), TransportStatus::kOk);
  EXPECT_EQ(got, (Bytes{1, 2, 3}));
  EXPECT_EQ(read_one(mock, got), TransportStatus::kOk);
  EXPECT_EQ(got, (Bytes{4}));

  const uint8_t out[] = {9, 8, 7, 6};
  EXPECT_EQ(mock.write(out, sizeof(out)), TransportStatus::kOk);
  EXPECT_EQ(mock.device_pop_output(), (Bytes{9, 8, 7, 6}));
  EXPECT_TRUE(mock.device_pop_output().empty());
  EXPECT_EQ(mock.stats().reports_read, 2u);
  EXPECT_EQ(mock.stats().reports_written, 1u);
}

TEST(MockTransport, TruncatesToTheCallersCapacity) {
  MockTransport mock;
  mock.open();
  mock.device_push_input(Bytes{1, 2, 3, 4, 5});
  uint8_t buf[2];
  size_t length = 0;
  EXPECT_EQ(mock.read(buf, sizeof(buf), length, 0), TransportStatus::kOk);
  EXPECT_EQ(length, 2u);
  EXPECT_EQ(buf[1], 2);
}

TEST(MockTransport, RefusesOversizedReportsAndAFullRing) {
  MockOptions options;
  options.max_report_bytes = 4;
  options.input_reports = 2;
  options.output_reports = 1;
  MockTransport mock(options);
  mock.open();
  EXPECT_FALSE(mock.device_push_input(Bytes{1, 2, 3, 4, 5}));
  EXPECT_FALSE(mock.device_push_input(Bytes{}));
  EXPECT_TRUE(mock.device_push_input(Bytes{1}));
  EXPECT_TRUE(mock.device_push_input(Bytes{2}));
  EXPECT_FALSE(mock.device_push_input(Bytes{3}));
  const uint8_t out[] = {1, 2, 3, 4, 5};
  EXPECT_EQ(mock.write(out, 5), TransportStatus::kError);
  EXPECT_NE(mock.last_error().find("1 to 4"), std::string::npos) << mock.last_error();
  EXPECT_EQ(mock.write(out, 1), TransportStatus::kOk);
  EXPECT_EQ(mock.write(out, 1), TransportStatus::kError);
  EXPECT_NE(mock.last_error().find("full"), std::string::npos) << mock.last_error();
}

TEST(MockTransport, TimesOutWhenEmptyAfterAtLeastTheTimeout) {
  MockTransport mock;
  mock.open();
  Bytes got;
  const auto start = Clock::now();
  EXPECT_EQ(read_one(mock, got, 30), TransportStatus::kTimeout);
  EXPECT_GE(Clock::now() - start, std::chrono::milliseconds(30));
  EXPECT_TRUE(got.empty());
  EXPECT_EQ(read_one(mock, got, 0), TransportStatus::kTimeout);
  EXPECT_EQ(mock.stats().timeouts, 2u);
}

TEST(MockTransport, AReadWaitingWakesOnAPush) {
  MockTransport mock;
  mock.open();
  std::thread device([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    mock.device_push_input(Bytes{42});
  });
  Bytes got;
  EXPECT_EQ(read_one(mock, got, 5000), TransportStatus::kOk);
  EXPECT_EQ(got, Bytes{42});
  device.join();
}

TEST(MockTransport, UnplugDisconnectsUntilReplug) {
  MockTransport mock;
  mock.open();
  mock.device_push_input(Bytes{1});
  mock.device_push_input(Bytes{2});
  Bytes got;
  EXPECT_EQ(read_one(mock, got), TransportStatus::kOk);
  mock.unplug();
  EXPECT_EQ(read_one(mock, got), TransportStatus::kDisconnected);  // the queued report is lost
  EXPECT_EQ(read_one(mock, got), TransportStatus::kDisconnected);
  const uint8_t out[] = {5};
  EXPECT_EQ(mock.write(out, 1), TransportStatus::kDisconnected);
  EXPECT_FALSE(mock.device_push_input(Bytes{3}));
  mock.replug();
  EXPECT_EQ(mock.write(out, 1), TransportStatus::kOk);
  EXPECT_TRUE(mock.device_push_input(Bytes{4}));
  EXPECT_EQ(read_one(mock, got), TransportStatus::kOk);
  EXPECT_EQ(got, Bytes{4});
}

TEST(MockTransport, UnplugWakesABlockedRead) {
  MockTransport mock;
  mock.open();
  std::thread fault([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    mock.unplug();
  });
  Bytes got;
  EXPECT_EQ(read_one(mock, got, -1), TransportStatus::kDisconnected);
  fault.join();
}

TEST(MockTransport, StallTimesOutAndKeepsTheQueue) {
  MockTransport mock;
  mock.open();
  mock.device_push_input(Bytes{7});
  mock.set_stalled(true);
  Bytes got;
  const auto start = Clock::now();
  EXPECT_EQ(read_one(mock, got, 20), TransportStatus::kTimeout);
  EXPECT_GE(Clock::now() - start, std::chrono::milliseconds(20));
  mock.set_stalled(false);
  EXPECT_EQ(read_one(mock, got), TransportStatus::kOk);
  EXPECT_EQ(got, Bytes{7});
}

TEST(MockTransport, CorruptionFlipsOneBitInTheNextReports) {
  MockTransport mock;
  mock.open();
  const Bytes clean{0x10, 0x20, 0x30, 0x40};
  mock.corrupt_next(2);
  for (int i = 0; i < 3; ++i) mock.device_push_input(clean);
  for (int i = 0; i < 3; ++i) {
    Bytes got;
    ASSERT_EQ(read_one(mock, got), TransportStatus::kOk);
    ASSERT_EQ(got.size(), clean.size());
    int flipped = 0;
    for (size_t b = 0; b < clean.size(); ++b) flipped += __builtin_popcount(unsigned(got[b] ^ clean[b]));
    EXPECT_EQ(flipped, i < 2 ? 1 : 0) << "report " << i;
  }
  EXPECT_EQ(mock.stats().corrupted, 2u);
}

TEST(MockTransport, DropsEveryNth) {
  MockTransport mock;
  mock.open();
  mock.set_drop_every(3);
  for (uint8_t i = 1; i <= 9; ++i) mock.device_push_input(Bytes{i});
  Bytes got;
  Bytes seen;
  while (read_one(mock, got, 0) == TransportStatus::kOk) seen.push_back(got[0]);
  EXPECT_EQ(seen, (Bytes{1, 2, 4, 5, 7, 8}));
  EXPECT_EQ(mock.stats().dropped, 3u);
}

TEST(MockTransport, DropsWithASeededProbability) {
  // the same seed drops the same reports
  auto run = [](uint64_t seed) {
    MockOptions options;
    options.seed = seed;
    MockTransport mock(options);
    mock.open();
    mock.set_drop_probability(0.25);
    for (int i = 0; i < 200; ++i) mock.device_push_input(Bytes{uint8_t(i)});
    Bytes got, seen;
    while (read_one(mock, got, 0) == TransportStatus::kOk) seen.push_back(got[0]);
    return seen;
  };
  const Bytes a = run(7);
  EXPECT_EQ(a, run(7));
  EXPECT_GT(a.size(), 120u);
  EXPECT_LT(a.size(), 180u);
}

TEST(MockTransport, ReadDelayIsAddedToEachReport) {
  MockTransport mock;
  mock.open();
  mock.set_read_delay_us(5000);
  mock.device_push_input(Bytes{1});
  Bytes got;
  const auto start = Clock::now();
  EXPECT_EQ(read_one(mock, got), TransportStatus::kOk);
  EXPECT_GE(Clock::now() - start, std::chrono::microseconds(5000));
}

TEST(MockTransport, CloseTwiceIsSafeAndReadsAfterCloseFail) {
  MockTransport mock;
  mock.open();
  mock.close();
  mock.close();
  EXPECT_FALSE(mock.is_open());
  Bytes got;
  EXPECT_EQ(read_one(mock, got), TransportStatus::kError);
  EXPECT_NE(mock.last_error().find("closed"), std::string::npos);
  MockTransport never_opened;
  never_opened.close();
}

TEST(MockTransport, FeatureReportsWithoutADeviceEchoTheLastSet) {
  MockTransport mock;
  mock.open();
  const uint8_t feature[] = {3, 0xaa, 0xbb};
  EXPECT_EQ(mock.set_feature(feature, sizeof(feature)), TransportStatus::kOk);
  uint8_t buf[8] = {3};
  size_t length = 0;
  EXPECT_EQ(mock.get_feature(buf, sizeof(buf), length), TransportStatus::kOk);
  EXPECT_EQ(length, 3u);
  EXPECT_EQ(buf[2], 0xbb);
  buf[0] = 4;
  EXPECT_EQ(mock.get_feature(buf, sizeof(buf), length), TransportStatus::kError);
}

// a software device: counts up on each input, remembers the last output
class CountingDevice : public MockDevice {
 public:
  bool produce_input(uint8_t* buf, size_t capacity, size_t& length) override {
    if (capacity < 2) return false;
    buf[0] = 1;
    buf[1] = next++;
    length = 2;
    return true;
  }
  void consume_output(const uint8_t* data, size_t length) override { last.assign(data, data + length); }
  uint8_t next = 0;
  Bytes last;
};

TEST(MockTransport, ASoftwareDeviceProducesAndConsumes) {
  MockTransport mock;
  CountingDevice device;
  mock.set_device(&device);
  mock.open();
  Bytes got;
  for (uint8_t i = 0; i < 3; ++i) {
    ASSERT_EQ(read_one(mock, got, 0), TransportStatus::kOk);
    EXPECT_EQ(got, (Bytes{1, i}));
  }
  // queued reports come before the device's own
  mock.device_push_input(Bytes{9});
  ASSERT_EQ(read_one(mock, got, 0), TransportStatus::kOk);
  EXPECT_EQ(got, Bytes{9});
  const uint8_t out[] = {2, 5};
  EXPECT_EQ(mock.write(out, 2), TransportStatus::kOk);
  EXPECT_EQ(device.last, (Bytes{2, 5}));
  uint8_t feature[4] = {1};
  size_t length = 0;
  EXPECT_EQ(mock.get_feature(feature, sizeof(feature), length), TransportStatus::kError);  // default
  mock.unplug();
  EXPECT_EQ(read_one(mock, got, 0), TransportStatus::kDisconnected);
}

TEST(MockTransport, ReadingWhileAnotherThreadInjects) {
  MockTransport mock;
  mock.open();
  std::atomic<bool> done{false};
  std::thread loop([&] {
    uint8_t buf[64];
    while (!done) {
      size_t length = 0;
      const TransportStatus s = mock.read(buf, sizeof(buf), length, 1);
      if (s == TransportStatus::kError) ADD_FAILURE() << mock.last_error();
      const uint8_t out[] = {1, 2};
      mock.write(out, 2);
    }
  });
  for (int i = 0; i < 2000; ++i) {
    mock.device_push_input(Bytes{uint8_t(i), uint8_t(i >> 8), 3});
    if (i % 97 == 0) mock.corrupt_next(3);
    if (i % 211 == 0) mock.set_drop_every(uint32_t(i % 5));
    if (i % 301 == 0) mock.set_drop_probability(0.1);
    if (i % 401 == 0) mock.unplug();
    if (i % 401 == 5) mock.replug();
    if (i % 500 == 0) mock.set_stalled(true);
    if (i % 500 == 3) mock.set_stalled(false);
    if (i % 50 == 0) mock.device_pop_output();
    if (i % 10 == 0) std::this_thread::sleep_for(std::chrono::microseconds(100));
  }
  mock.replug();
  mock.set_stalled(false);
  mock.set_drop_every(0);
  mock.set_drop_probability(0.0);
  // the loop still reads once the faults are gone
  const auto give_up = Clock::now() + std::chrono::seconds(5);
  const uint64_t before = mock.stats().reports_read;
  while (mock.stats().reports_read == before && Clock::now() < give_up) {
    mock.device_push_input(Bytes{1});
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  done = true;
  loop.join();
  EXPECT_GT(mock.stats().reports_read, before);
}

TEST(MockTransport, SteadyStateReadAndWriteDoNotAllocate) {
  if (&test::malloc_counting_available == nullptr || !test::malloc_counting_available()) {
    GTEST_SKIP() << "allocation counting needs support/malloc_count.cpp linked into devices_tests "
                    "(and no sanitizer)";
  }
  MockTransport mock;
  mock.open();
  mock.corrupt_next(1000);
  mock.set_drop_every(7);
  const uint8_t report[] = {1, 2, 3, 4};
  uint8_t buf[64];
  size_t length = 0;
  test::start_counting_mallocs();
  for (int i = 0; i < 1000; ++i) {
    mock.device_push_input(report, sizeof(report));
    mock.read(buf, sizeof(buf), length, 0);
    mock.write(report, sizeof(report));
    mock.device_pop_output(buf, sizeof(buf), length);
  }
  mock.read(buf, sizeof(buf), length, 0);  // a timeout
  EXPECT_EQ(test::stop_counting_mallocs(), 0);
}

}  // namespace
}  // namespace vasculab
