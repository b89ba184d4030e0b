// recording a mock's input and playing it back against an injected clock; bad record files
#include "vasculab/devices/replay_transport.h"

#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <memory>
#include <vector>

#include "malloc_count.h"
#include "test_support.h"
#include "vasculab/devices/mock_transport.h"

// weak: devices_tests counts allocations only once it links support/malloc_count.cpp
namespace vasculab::test {
bool malloc_counting_available() __attribute__((weak));
void start_counting_mallocs() __attribute__((weak));
long stop_counting_mallocs() __attribute__((weak));
}  // namespace vasculab::test

namespace vasculab {
namespace {

using Bytes = std::vector<uint8_t>;

struct Read {
  int64_t t_us;
  Bytes bytes;
};

std::filesystem::path write_file(const std::string& name, const std::string& text) {
  const std::filesystem::path path = test::scratch_dir() / name;
  std::ofstream(path) << text;
  return path;
}

TEST(ReplayTransport, PlaysBackWhatWasRecordedAtTheSameTimes) {
  const std::filesystem::path path = test::scratch_dir() / "session.vdr";
  int64_t now_us = 1000000;  // the injected clock, advanced by hand
  const MicrosecondClock clock = [&now_us]() { return now_us; };

  // record: the mock's reports read at chosen times
  auto mock = std::make_unique<MockTransport>();
  MockTransport* device = mock.get();
  std::vector<Read> recorded;
  {
    RecordingTransport recording(std::move(mock), path, clock);
    ASSERT_EQ(recording.open(), TransportStatus::kOk);
    const std::vector<Read> script = {{0, {1, 2, 3}}, {1000, {0xff}}, {1000, {0, 0x7f, 0x80}}, {2500, {9, 9}}};
    for (const Read& r : script) {
      now_us = 1000000 + r.t_us;
      device->device_push_input(r.bytes);
      uint8_t buf[64];
      size_t length = 0;
      ASSERT_EQ(recording.read(buf, sizeof(buf), length, 0), TransportStatus::kOk);
      recorded.push_back({r.t_us, Bytes(buf, buf + length)});
    }
    uint8_t buf[64];
    size_t length = 0;
    EXPECT_EQ(recording.read(buf, sizeof(buf), length, 0), TransportStatus::kTimeout);  // not recorded
    EXPECT_EQ(recording.recorded(), 4u);
    EXPECT_FALSE(std::filesystem::exists(path)) << "the record appears only on close";
    recording.close();
    recording.close();
    EXPECT_TRUE(recording.last_error().empty()) << recording.last_error();
  }
  ASSERT_TRUE(std::filesystem::exists(path));

  // replay: nothing before its time, each report at its time, then the end
  now_us = 5000000;
  ReplayTransport replay(path, clock);
  ASSERT_EQ(replay.report_count(), 4u);
  ASSERT_EQ(replay.open(), TransportStatus::kOk);
  for (const Read& r : recorded) {
    uint8_t buf[64];
    size_t length = 0;
    if (r.t_us > 0) {
      now_us = 5000000 + r.t_us - 1;
      if (replay.position() == 0 || recorded[replay.position() - 1].t_us < r.t_us) {
        EXPECT_EQ(replay.read(buf, sizeof(buf), length, 0), TransportStatus::kTimeout) << r.t_us;
      }
    }
    now_us = 5000000 + r.t_us;
    ASSERT_EQ(replay.read(buf, sizeof(buf), length, 0), TransportStatus::kOk) << r.t_us;
    EXPECT_EQ(Bytes(buf, buf + length), r.bytes) << r.t_us;
  }
  uint8_t buf[64];
  size_t length = 0;
  EXPECT_EQ(replay.read(buf, sizeof(buf), length, 0), TransportStatus::kDisconnected);
  EXPECT_EQ(replay.write(buf, 1), TransportStatus::kDisconnected);
  replay.close();
  replay.close();
}

TEST(ReplayTransport, PacesOnTheRealClockByDefault) {
  const auto path = write_file("paced.vdr", "vasculab-device-record 1\n0 01\n20000 02\n");
  ReplayTransport replay(path);
  replay.open();
  uint8_t buf[8];
  size_t length = 0;
  const auto start = std::chrono::steady_clock::now();
  EXPECT_EQ(replay.read(buf, sizeof(buf), length, 1000), TransportStatus::kOk);
  EXPECT_EQ(replay.read(buf, sizeof(buf), length, 1000), TransportStatus::kOk);
  EXPECT_EQ(buf[0], 2);
  EXPECT_GE(std::chrono::steady_clock::now() - start, std::chrono::microseconds(20000));
}

TEST(ReplayTransport, ReadsCommentsBlankLinesAndUpperCase) {
  const auto path = write_file("ok.vdr", "vasculab-device-record 1\r\n# a comment\n\n  7 AbCd  \r\n");
  int64_t now_us = 100;
  ReplayTransport replay(path, [&now_us] { return now_us; });
  ASSERT_EQ(replay.report_count(), 1u);
  replay.open();
  uint8_t buf[8];
  size_t length = 0;
  ASSERT_EQ(replay.read(buf, sizeof(buf), length, 0), TransportStatus::kTimeout);  // due at 7 us
  now_us = 107;
  ASSERT_EQ(replay.read(buf, sizeof(buf), length, 0), TransportStatus::kOk);
  EXPECT_EQ(Bytes(buf, buf + length), (Bytes{0xab, 0xcd}));
}

TEST(ReplayTransport, RefusesBadFilesNamingTheLine) {
  struct Case {
    std::string text;
    std::string expected;  // in the message
  };
  const std::vector<Case> cases = {
      {"", "line 1: the file is empty"},
      {"hello\n0 01\n", "line 1: 'hello' is not a device record header"},
      {"vasculab-device-record 2\n", "line 1: record version '2' is not supported; accepted: 1"},
      {"vasculab-device-record 1\n0 01\n12\n", "line 3: no space between time and report"},
      {"vasculab-device-record 1\n-5 01\n", "line 2: the time '-5' is not a non-negative integer"},
      {"vasculab-device-record 1\n10 01\n5 02\n", "line 3: the time 5 us is before the previous report's 10 us"},
      {"vasculab-device-record 1\n0 012\n", "line 2: the report has an odd or zero number of hex digits"},
      {"vasculab-device-record 1\n0 0g\n", "line 2: '0g' is not a hex byte"},
      {"vasculab-device-record 1\n0 " + std::string(2050, 'a') + "\n", "line 2: the report is longer than 1024 bytes"},
  };
  int i = 0;
  for (const Case& c : cases) {
    const auto path = write_file("bad" + std::to_string(i++) + ".vdr", c.text);
    const std::string message = test::input_error_of([&] { ReplayTransport replay(path); });
    EXPECT_NE(message.find(path.string()), std::string::npos) << message;
    EXPECT_NE(message.find(c.expected), std::string::npos) << message;
    EXPECT_NE(message.find("accepted"), std::string::npos) << message;
  }
  const std::string missing =
      test::input_error_of([&] { ReplayTransport replay(test::scratch_dir() / "none.vdr"); });
  EXPECT_NE(missing.find("none.vdr: cannot be read"), std::string::npos) << missing;
}

TEST(RecordingTransport, RefusesAMissingFolder) {
  const std::string message = test::input_error_of([] {
    RecordingTransport r(std::make_unique<MockTransport>(), "/nonexistent-folder/x.vdr");
  });
  EXPECT_NE(message.find("/nonexistent-folder"), std::string::npos) << message;
  EXPECT_NE(message.find("does not exist"), std::string::npos) << message;
}

TEST(RecordingTransport, PassesWritesAndFeaturesThrough) {
  auto mock = std::make_unique<MockTransport>();
  MockTransport* device = mock.get();
  RecordingTransport recording(std::move(mock), test::scratch_dir() / "pass.vdr");
  ASSERT_EQ(recording.open(), TransportStatus::kOk);
  const uint8_t out[] = {4, 5};
  EXPECT_EQ(recording.write(out, 2), TransportStatus::kOk);
  EXPECT_EQ(device->device_pop_output(), (Bytes{4, 5}));
  EXPECT_EQ(recording.set_feature(out, 2), TransportStatus::kOk);
  EXPECT_NE(recording.description().find("mock"), std::string::npos);
}

TEST(RecordingTransport, SteadyStateRecordAndReplayDoNotAllocate) {
  if (&test::malloc_counting_available == nullptr || !test::malloc_counting_available()) {
    GTEST_SKIP() << "allocation counting needs support/malloc_count.cpp linked into devices_tests "
                    "(and no sanitizer)";
  }
  const std::filesystem::path path = test::scratch_dir() / "alloc.vdr";
  auto mock = std::make_unique<MockTransport>();
  MockTransport* device = mock.get();
  const uint8_t report[] = {1, 2, 3, 4, 5, 6, 7, 8};
  uint8_t buf[64];
  size_t length = 0;
  {
    RecordingTransport recording(std::move(mock), path, [] { return int64_t(0); });
    recording.open();
    device->device_push_input(report, sizeof(report));
    recording.read(buf, sizeof(buf), length, 0);  // the first write allocates stdio's buffer
    test::start_counting_mallocs();
    for (int i = 0; i < 1000; ++i) {
      device->device_push_input(report, sizeof(report));
      recording.read(buf, sizeof(buf), length, 0);
    }
    EXPECT_EQ(test::stop_counting_mallocs(), 0);
  }
  ReplayTransport replay(path, [] { return int64_t(0); });
  replay.open();
  test::start_counting_mallocs();
  while (replay.read(buf, sizeof(buf), length, 0) == TransportStatus::kOk) {
  }
  EXPECT_EQ(test::stop_counting_mallocs(), 0);
  EXPECT_EQ(replay.position(), 1001u);
}

// a re-plug re-opens the inner transport only: the record goes on across the gap
TEST(RecordingTransport, AReopenAfterAnUnplugKeepsTheRecordGoing) {
  const std::filesystem::path path = std::filesystem::path(::testing::TempDir()) / "vasculab_reopen.vdr";
  int64_t now_us = 0;
  const MicrosecondClock clock = [&now_us]() { return now_us; };
  auto mock = std::make_unique<MockTransport>();
  MockTransport* m = mock.get();
  {
    RecordingTransport rec(std::move(mock), path, clock);
    ASSERT_EQ(rec.open(), TransportStatus::kOk);
    uint8_t buf[8];
    size_t n = 0;
    const uint8_t a[2] = {1, 2}, b[2] = {3, 4};
    m->device_push_input(a, 2);
    ASSERT_EQ(rec.read(buf, sizeof buf, n, 0), TransportStatus::kOk);
    m->unplug();
    EXPECT_EQ(rec.read(buf, sizeof buf, n, 0), TransportStatus::kDisconnected);
    now_us = 500000;
    m->replug();
    ASSERT_EQ(rec.reopen(), TransportStatus::kOk);
    m->device_push_input(b, 2);
    ASSERT_EQ(rec.read(buf, sizeof buf, n, 0), TransportStatus::kOk);
    EXPECT_EQ(rec.recorded(), 2u);
    rec.close();
  }
  ReplayTransport replay(path, clock);
  now_us = 0;
  ASSERT_EQ(replay.open(), TransportStatus::kOk);
  uint8_t buf[8];
  size_t n = 0;
  ASSERT_EQ(replay.read(buf, sizeof buf, n, 0), TransportStatus::kOk);
  EXPECT_EQ(buf[0], 1);
  now_us = 500000;
  ASSERT_EQ(replay.read(buf, sizeof buf, n, 0), TransportStatus::kOk);
  EXPECT_EQ(buf[0], 3);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace vasculab
