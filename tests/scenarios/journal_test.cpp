// The session journal: round trip, sequence numbers, torn tails at every byte, flipped bytes in a
// middle record, the flush schedule, write errors, a writer killed with SIGKILL, and no
// allocation in append. Expected records are rebuilt from the test's own seeded inputs; expected
// sizes from the byte layout of JOURNAL.md (32 + payload bytes a record).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "malloc_count.h"
#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/scenarios/journal.h"

namespace vasculab {
namespace {

namespace fs = std::filesystem;

struct Expected {
  uint8_t type;
  int64_t time_us;
  std::vector<uint8_t> payload;
};

// seeded records: types 16..19, 1 ms apart, 0..199 payload bytes
std::vector<Expected> make_records(int n, unsigned seed) {
  std::mt19937 gen(seed);
  std::vector<Expected> out;
  for (int i = 0; i < n; ++i) {
    Expected e{static_cast<uint8_t>(16 + gen() % 4), 1000LL * (i + 1), {}};
    e.payload.resize(gen() % 200);
    for (auto& b : e.payload) b = static_cast<uint8_t>(gen());
    out.push_back(std::move(e));
  }
  return out;
}

std::vector<uint8_t> slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(f), {});
}

void spit(const fs::path& p, const std::vector<uint8_t>& bytes, size_t n) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(n));
}

const std::string kHeader = R"({"scenario":"phantom-renal","seed":7})";

// writes header + records (+ an end record "bye" at 99 ms when `close`)
void write_journal(const fs::path& path, const std::vector<Expected>& records, bool close) {
  JournalWriter w;
  w.open(path, kHeader);
  for (const auto& e : records) ASSERT_GE(w.append(e.type, e.time_us, e.payload.data(), e.payload.size()), 0);
  if (close) {
    ASSERT_TRUE(w.close(99000, "bye", 3)) << w.error();
  } else {
    ASSERT_TRUE(w.flush(true)) << w.error();
  }
}

void expect_records(const std::vector<JournalRecord>& got, const std::vector<Expected>& want, size_t count) {
  ASSERT_GE(got.size(), count + 1);
  EXPECT_EQ(got[0].type, kJournalHeader);
  EXPECT_EQ(got[0].payload_string(), kHeader);
  for (size_t i = 0; i < count; ++i) {
    const auto& g = got[i + 1];
    EXPECT_EQ(g.sequence, i + 1);
    EXPECT_EQ(g.type, want[i].type) << i;
    EXPECT_EQ(g.time_us, want[i].time_us) << i;
    EXPECT_EQ(g.payload, want[i].payload) << i;
  }
}

size_t layout_bytes(const std::vector<Expected>& records, size_t count) {
  size_t n = 32 + kHeader.size();
  for (size_t i = 0; i < count; ++i) n += 32 + records[i].payload.size();
  return n;
}

TEST(Journal, RoundTripKeepsEveryRecordAndTheLayoutsSize) {
  const fs::path path = test::scratch_dir() / "round.vlj";
  const auto want = make_records(50, 1);
  write_journal(path, want, true);
  EXPECT_EQ(fs::file_size(path), layout_bytes(want, want.size()) + 32 + 3);
  const JournalReadResult r = read_journal(path);
  EXPECT_EQ(r.stop, JournalStop::kEndRecord) << r.message;
  EXPECT_TRUE(r.clean());
  ASSERT_EQ(r.records.size(), 52u);
  expect_records(r.records, want, want.size());
  EXPECT_EQ(r.records.back().type, kJournalEnd);
  EXPECT_EQ(r.records.back().time_us, 99000);
  EXPECT_EQ(r.records.back().payload_string(), "bye");
  EXPECT_EQ(r.stop_offset, fs::file_size(path));
}

TEST(Journal, TheFirstRecordsBytesAreTheDocumentedLayout) {
  const fs::path path = test::scratch_dir() / "layout.vlj";
  {
    JournalWriter w;
    w.open(path, "H");
    const uint8_t p[2] = {0xAB, 0xCD};
    w.append(200, -5, p, 2);
    w.flush(false);
  }
  const auto b = slurp(path);
  ASSERT_EQ(b.size(), 33u + 34u);
  // record 0: "VLJR", version 1, type 0, 2 zero bytes, sequence 0, time 0, length 1, 'H', CRC
  EXPECT_EQ(std::string(b.begin(), b.begin() + 4), "VLJR");
  EXPECT_EQ(b[4], 1);
  EXPECT_EQ(b[5], 0);
  EXPECT_EQ(b[24], 1);
  EXPECT_EQ(b[28], 'H');
  // the CRC-32 of the 29 bytes before it, little-endian: recompute it bit by bit (reflected 0xEDB88320)
  auto crc = [](const uint8_t* p, size_t n) {
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; ++i) {
      c ^= p[i];
      for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
    }
    return ~c;
  };
  const uint32_t c0 = crc(b.data(), 29);
  EXPECT_EQ(b[29] | (b[30] << 8) | (b[31] << 16) | (uint32_t(b[32]) << 24), c0);
  // record 1 at byte 33: type 200, sequence 1 (LE at 41), time -5 as two's complement (LE at 49)
  const uint8_t* r1 = b.data() + 33;
  EXPECT_EQ(r1[5], 200);
  EXPECT_EQ(r1[8], 1);
  for (int i = 9; i < 16; ++i) EXPECT_EQ(r1[i], 0);
  EXPECT_EQ(r1[16], 0xFB);
  for (int i = 17; i < 24; ++i) EXPECT_EQ(r1[i], 0xFF);
  EXPECT_EQ(r1[24], 2);
  EXPECT_EQ(r1[28], 0xAB);
  EXPECT_EQ(r1[29], 0xCD);
  EXPECT_EQ(r1[30] | (r1[31] << 8) | (r1[32] << 16) | (uint32_t(r1[33]) << 24), crc(r1, 30));
}

TEST(Journal, SequenceNumbersCountFromZeroAndGapsAreCaught) {
  const fs::path path = test::scratch_dir() / "seq.vlj";
  JournalWriter w;
  w.open(path, kHeader);
  for (int i = 1; i <= 5; ++i) EXPECT_EQ(w.append(16, i, "x", 1), i);
  // reserved types are refused without writing
  EXPECT_EQ(w.append(kJournalEnd, 6, "x", 1), -1);
  EXPECT_EQ(w.append(15, 6, "x", 1), -1);
  EXPECT_EQ(w.stats().records_dropped, 2u);
  EXPECT_EQ(w.append(16, 7, nullptr, 0), 6);
  ASSERT_TRUE(w.close(8));
  const auto r = read_journal(path);
  ASSERT_EQ(r.records.size(), 8u);
  for (size_t i = 0; i < r.records.size(); ++i) EXPECT_EQ(r.records[i].sequence, i);

  // hand-built: 0, 1, 3
  std::vector<uint8_t> bytes;
  encode_journal_record(bytes, 0, kJournalHeader, 0, "h", 1);
  encode_journal_record(bytes, 1, 16, 1, "a", 1);
  const size_t third = bytes.size();
  encode_journal_record(bytes, 3, 16, 2, "b", 1);
  const fs::path gap = test::scratch_dir() / "gap.vlj";
  spit(gap, bytes, bytes.size());
  const auto g = read_journal(gap);
  EXPECT_EQ(g.stop, JournalStop::kSequenceGap);
  EXPECT_FALSE(g.clean());
  EXPECT_EQ(g.records.size(), 2u);
  EXPECT_EQ(g.stop_offset, third);
  EXPECT_NE(g.message.find("sequence gap at record 2, byte " + std::to_string(third)), std::string::npos) << g.message;
  EXPECT_NE(g.message.find("sequence number 3, expected 2"), std::string::npos) << g.message;
}

TEST(Journal, HeaderFirstOnceAndNothingAfterTheEnd) {
  auto read_bytes = [](const std::vector<uint8_t>& bytes) {
    const fs::path p = test::scratch_dir() / "order.vlj";
    spit(p, bytes, bytes.size());
    return read_journal(p);
  };
  std::vector<uint8_t> b;
  encode_journal_record(b, 0, 16, 0, "a", 1);
  auto r = read_bytes(b);
  EXPECT_EQ(r.stop, JournalStop::kBadOrder);
  EXPECT_NE(r.message.find("not a header"), std::string::npos) << r.message;
  EXPECT_TRUE(r.records.empty());
  b.clear();
  encode_journal_record(b, 0, kJournalHeader, 0, "h", 1);
  encode_journal_record(b, 1, kJournalHeader, 0, "h", 1);
  r = read_bytes(b);
  EXPECT_EQ(r.stop, JournalStop::kBadOrder);
  EXPECT_EQ(r.records.size(), 1u);
  b.clear();
  encode_journal_record(b, 0, kJournalHeader, 0, "h", 1);
  encode_journal_record(b, 1, kJournalEnd, 0, nullptr, 0);
  const size_t end = b.size();
  encode_journal_record(b, 2, 16, 0, "late", 4);
  r = read_bytes(b);
  EXPECT_EQ(r.stop, JournalStop::kBadOrder);
  EXPECT_EQ(r.records.size(), 2u);  // the end record is returned, the late one is not
  EXPECT_EQ(r.stop_offset, end);
  EXPECT_NE(r.message.find("after the end record"), std::string::npos) << r.message;
}

TEST(Journal, ATornTailAtEveryByteKeepsEveryEarlierRecord) {
  const fs::path whole = test::scratch_dir() / "whole.vlj";
  const auto want = make_records(8, 2);
  write_journal(whole, want, false);  // a killed writer: no end record
  const auto bytes = slurp(whole);
  const size_t last_start = layout_bytes(want, want.size() - 1);
  ASSERT_EQ(bytes.size(), layout_bytes(want, want.size()));
  {
    const auto r = read_journal(whole);
    EXPECT_EQ(r.stop, JournalStop::kEndOfFile) << r.message;
    EXPECT_TRUE(r.clean());
    EXPECT_NE(r.message.find("no end record"), std::string::npos) << r.message;
    expect_records(r.records, want, want.size());
  }
  const fs::path cut = test::scratch_dir() / "cut.vlj";
  for (size_t n = last_start; n < bytes.size(); ++n) {
    spit(cut, bytes, n);
    const auto r = read_journal(cut);
    SCOPED_TRACE("cut at byte " + std::to_string(n));
    ASSERT_EQ(r.records.size(), want.size());  // header + all but the last
    expect_records(r.records, want, want.size() - 1);
    EXPECT_EQ(r.stop_offset, last_start);
    EXPECT_TRUE(r.clean());
    if (n == last_start) {
      EXPECT_EQ(r.stop, JournalStop::kEndOfFile);
    } else {
      EXPECT_EQ(r.stop, JournalStop::kTornTail) << r.message;
      EXPECT_NE(r.message.find("torn tail at byte " + std::to_string(last_start)), std::string::npos) << r.message;
      EXPECT_NE(r.message.find("the writer was killed"), std::string::npos) << r.message;
    }
  }
  // a zero-filled tail (the file grew, its data never reached the disk) is a torn tail too
  std::vector<uint8_t> zeros = bytes;
  zeros.resize(bytes.size() + 300, 0);
  spit(cut, zeros, zeros.size());
  const auto z = read_journal(cut);
  EXPECT_EQ(z.stop, JournalStop::kTornTail) << z.message;
  EXPECT_EQ(z.records.size(), want.size() + 1);
}

TEST(Journal, EveryFlippedByteOfAMiddleRecordIsCaughtThere) {
  const fs::path whole = test::scratch_dir() / "flip_src.vlj";
  const auto want = make_records(5, 3);
  write_journal(whole, want, true);
  const auto bytes = slurp(whole);
  const size_t k = 3;  // record 3 (the third session record)
  const size_t start = layout_bytes(want, k - 1), end = layout_bytes(want, k);
  const fs::path flipped = test::scratch_dir() / "flipped.vlj";
  int crc = 0, magic = 0, version = 0, length = 0;
  for (size_t i = start; i < end; ++i)
    for (uint8_t mask : {uint8_t{0x01}, uint8_t{0x80}, uint8_t{0xFF}}) {
      auto b = bytes;
      b[i] ^= mask;
      spit(flipped, b, b.size());
      const auto r = read_journal(flipped);
      SCOPED_TRACE("byte " + std::to_string(i) + " ^ " + std::to_string(mask));
      EXPECT_FALSE(r.clean()) << journal_stop_name(r.stop) << ": " << r.message;
      ASSERT_EQ(r.records.size(), k);  // exactly the records before it, unaltered
      expect_records(r.records, want, k - 1);
      EXPECT_EQ(r.stop_offset, start);
      EXPECT_NE(r.message.find("at record 3, byte " + std::to_string(start)), std::string::npos) << r.message;
      crc += r.stop == JournalStop::kBadCrc;
      magic += r.stop == JournalStop::kBadMagic;
      version += r.stop == JournalStop::kBadVersion;
      length += r.stop == JournalStop::kBadLength;
    }
  EXPECT_EQ(magic, 4 * 3);
  EXPECT_EQ(version, 3 * 3);  // the version byte and the two zero bytes (a flipped type fails the CRC)
  EXPECT_GT(crc, 0);
  EXPECT_GT(length, 0);
}

TEST(Journal, TheScheduleWritesEvery100msAndSyncsEverySecond) {
  const fs::path path = test::scratch_dir() / "schedule.vlj";
  JournalWriter w;
  w.open(path, kHeader);
  EXPECT_EQ(w.stats().records_written, 1u);  // open wrote and synced the header
  EXPECT_EQ(w.stats().records_synced, 1u);
  EXPECT_EQ(fs::file_size(path), 32 + kHeader.size());
  // (binary-exact times, so that the interval comparisons are exact)
  w.poll(0.0);  // starts the clock
  w.append(16, 1, "a", 1);
  w.poll(0.0625);
  EXPECT_EQ(w.stats().records_written, 1u);  // not yet 100 ms
  EXPECT_EQ(fs::file_size(path), 32 + kHeader.size());
  w.poll(0.125);
  EXPECT_EQ(w.stats().records_written, 2u);
  EXPECT_EQ(w.stats().records_synced, 1u);
  EXPECT_EQ(fs::file_size(path), 32 + kHeader.size() + 33);
  w.append(16, 2, "b", 1);
  w.poll(0.875);
  EXPECT_EQ(w.stats().records_written, 3u);
  EXPECT_EQ(w.stats().records_synced, 1u);
  w.append(16, 3, "c", 1);
  w.poll(1.0);  // a second after the clock started: write and sync
  EXPECT_EQ(w.stats().records_written, 4u);
  EXPECT_EQ(w.stats().records_synced, 4u);
  EXPECT_EQ(w.stats().syncs, 1u);
  w.poll(2.5);  // nothing new: no sync
  EXPECT_EQ(w.stats().syncs, 1u);
  EXPECT_TRUE(w.close(4));
  EXPECT_TRUE(w.ok());  // still after close
  EXPECT_FALSE(w.is_open());
  EXPECT_EQ(w.stats().records_synced, 5u);
}

TEST(Journal, OpenRefusesExistingFilesMissingFoldersAndBadOptions) {
  const fs::path path = test::scratch_dir() / "exists.vlj";
  std::ofstream(path) << "x";
  JournalWriter w;
  const std::string e = test::input_error_of([&] { w.open(path, kHeader); });
  EXPECT_NE(e.find(path.string()), std::string::npos) << e;
  EXPECT_NE(e.find("exists"), std::string::npos) << e;
  EXPECT_EQ(slurp(path).size(), 1u);  // untouched
  JournalWriterOptions o;
  o.overwrite = true;
  w.open(path, kHeader, o);
  EXPECT_TRUE(w.close(0));
  EXPECT_EQ(read_journal(path).stop, JournalStop::kEndRecord);

  const fs::path nowhere = test::scratch_dir() / "no" / "such" / "j.vlj";
  const std::string m = test::input_error_of([&] { w.open(nowhere, kHeader); });
  EXPECT_NE(m.find((test::scratch_dir() / "no" / "such").string()), std::string::npos) << m;
  EXPECT_NE(m.find("does not exist"), std::string::npos) << m;
  JournalWriterOptions bad;
  bad.sync_interval_s = 0.05;  // below the flush interval
  const std::string b = test::input_error_of([&] { w.open(test::scratch_dir() / "bad.vlj", kHeader, bad); });
  EXPECT_NE(b.find("0 < flush <= sync"), std::string::npos) << b;

  // a device that is always full: open cannot write the header and says so
  if (fs::exists("/dev/full")) {
    try {
      w.open("/dev/full", kHeader, o);
      FAIL() << "no throw";
    } catch (const RuntimeError& err) {
      EXPECT_NE(std::string(err.what()).find("/dev/full"), std::string::npos) << err.what();
      EXPECT_NE(std::string(err.what()).find("No space left"), std::string::npos) << err.what();
    }
    EXPECT_FALSE(w.is_open());
    EXPECT_FALSE(w.ok());
  }
  // the reader names a missing file
  const std::string r = test::input_error_of([&] { read_journal(test::scratch_dir() / "missing.vlj"); });
  EXPECT_NE(r.find("missing.vlj"), std::string::npos) << r;
  // an empty file (killed while creating it) has no record
  const fs::path empty = test::scratch_dir() / "empty.vlj";
  std::ofstream(empty).close();
  const auto er = read_journal(empty);
  EXPECT_EQ(er.stop, JournalStop::kTornTail);
  EXPECT_TRUE(er.records.empty());
}

TEST(Journal, AWriteErrorIsReportedNotThrownAndStopsWriting) {
  // a 4 KiB file-size limit: write(2) fails with EFBIG once the journal reaches it
  const fs::path path = test::scratch_dir() / "limited.vlj";
  struct rlimit old {};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &old), 0);
  auto old_handler = ::signal(SIGXFSZ, SIG_IGN);
  JournalWriter w;
  w.open(path, kHeader);
  struct rlimit lim = old;
  lim.rlim_cur = 4096;
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &lim), 0);
  std::vector<uint8_t> payload(100, 0x5A);
  for (int i = 0; i < 100; ++i) EXPECT_GE(w.append(16, i, payload.data(), payload.size()), 0);
  const bool flushed = w.flush(true);
  setrlimit(RLIMIT_FSIZE, &old);
  ::signal(SIGXFSZ, old_handler);
  EXPECT_FALSE(flushed);
  EXPECT_FALSE(w.ok());
  EXPECT_NE(w.error().find(path.string()), std::string::npos) << w.error();
  EXPECT_NE(w.error().find("write failed"), std::string::npos) << w.error();
  EXPECT_EQ(w.append(16, 100, payload.data(), payload.size()), -1);
  EXPECT_FALSE(w.close(101));
  // what reached the file reads back to a record boundary or a torn tail
  const auto r = read_journal(path);
  EXPECT_TRUE(r.clean()) << r.message;
  EXPECT_LE(fs::file_size(path), 4096u);
  EXPECT_EQ(r.records.size(), (4096 - (32 + kHeader.size())) / 132 + 1);
}

TEST(Journal, AppendDoesNotAllocateAndAFullBufferGrows) {
  if (!test::malloc_counting_available()) GTEST_SKIP() << "malloc counting is off under sanitizers";
  const fs::path path = test::scratch_dir() / "noalloc.vlj";
  JournalWriter w;
  w.open(path, kHeader);
  std::vector<uint8_t> payload(120, 7);
  w.poll(0.0);
  test::start_counting_mallocs();
  for (int i = 0; i < 3000; ++i) {
    w.append(16, i * 1000, payload.data(), payload.size());
    w.poll(i * 0.001);  // writes every 100 ms, syncs every second
  }
  const long allocations = test::stop_counting_mallocs();
  EXPECT_EQ(allocations, 0);
  EXPECT_GE(w.stats().syncs, 2u);
  EXPECT_EQ(w.stats().buffer_growths, 0u);
  EXPECT_TRUE(w.close(3000000));

  // a 4 KiB buffer and no flush: append grows it and keeps every record
  JournalWriterOptions small;
  small.buffer_bytes = 4096;
  const fs::path p2 = test::scratch_dir() / "grow.vlj";
  w.open(p2, kHeader, small);
  for (int i = 0; i < 100; ++i) w.append(16, i, payload.data(), payload.size());
  EXPECT_GT(w.stats().buffer_growths, 0u);
  EXPECT_TRUE(w.close(100));
  EXPECT_EQ(read_journal(p2).records.size(), 102u);
}

// the child: appends a record a millisecond with the background flusher on and reports on `fd`
// "W n" when records 0..n-1 were written and "S n" when they were fsynced; never returns
[[noreturn]] void killed_writer(const fs::path& path, int fd) {
  JournalWriter w;
  w.open(path, kHeader);
  uint64_t written = w.stats().records_written, synced = w.stats().records_synced;  // the header's
  w.start_flusher();
  std::vector<uint8_t> payload(64);
  for (uint64_t i = 1;; ++i) {
    for (size_t k = 0; k < payload.size(); ++k) payload[k] = static_cast<uint8_t>(i * 31 + k);
    w.append(16, static_cast<int64_t>(i) * 1000, payload.data(), payload.size());
    const JournalWriterStats s = w.stats();
    char line[64];
    if (s.records_written != written) {
      written = s.records_written;
      const int n = std::snprintf(line, sizeof line, "W %llu\n", static_cast<unsigned long long>(written));
      if (::write(fd, line, static_cast<size_t>(n)) < 0) _exit(3);
    }
    if (s.records_synced != synced) {
      synced = s.records_synced;
      const int n = std::snprintf(line, sizeof line, "S %llu\n", static_cast<unsigned long long>(synced));
      if (::write(fd, line, static_cast<size_t>(n)) < 0) _exit(3);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

TEST(Journal, AWriterKilledWithSigkillLeavesEverythingItHadWritten) {
  const fs::path path = test::scratch_dir() / "killed.vlj";
  int pipe_fd[2];
  ASSERT_EQ(::pipe(pipe_fd), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    ::close(pipe_fd[0]);
    killed_writer(path, pipe_fd[1]);
  }
  ::close(pipe_fd[1]);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  ASSERT_EQ(::kill(child, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL);
  // everything the child reported before it died
  std::string reports;
  char buf[4096];
  ssize_t n;
  while ((n = ::read(pipe_fd[0], buf, sizeof buf)) > 0) reports.append(buf, static_cast<size_t>(n));
  ::close(pipe_fd[0]);
  unsigned long long last_written = 0, last_synced = 0, v = 0;
  int syncs = 0;
  for (size_t at = 0; at < reports.size();) {
    const size_t eol = reports.find('\n', at);
    if (eol == std::string::npos) break;
    char kind = 0;
    if (std::sscanf(reports.c_str() + at, "%c %llu", &kind, &v) == 2) {
      if (kind == 'W') last_written = v;
      if (kind == 'S') last_synced = v, ++syncs;
    }
    at = eol + 1;
  }
  EXPECT_GE(syncs, 1) << reports;  // 1.5 s of writing: at least one fsync after the header's
  const auto r = read_journal(path);
  EXPECT_TRUE(r.stop == JournalStop::kEndOfFile || r.stop == JournalStop::kTornTail) << r.message;
  EXPECT_GE(r.records.size(), last_synced);
  EXPECT_GE(r.records.size(), last_written);
  EXPECT_GT(last_written, 100u);
  // and every record is the one appended: sequence, time, payload pattern
  for (size_t i = 1; i < r.records.size(); ++i) {
    const auto& rec = r.records[i];
    ASSERT_EQ(rec.sequence, i);
    ASSERT_EQ(rec.time_us, static_cast<int64_t>(i) * 1000);
    ASSERT_EQ(rec.payload.size(), 64u);
    for (size_t k = 0; k < 64; ++k) ASSERT_EQ(rec.payload[k], static_cast<uint8_t>(i * 31 + k)) << i;
  }
}

TEST(Journal, TheDestructorKeepsWhatWasAppendedWithoutAnEndRecord) {
  const fs::path path = test::scratch_dir() / "abandoned.vlj";
  const auto want = make_records(3, 4);
  {
    JournalWriter w;
    w.open(path, kHeader);
    for (const auto& e : want) w.append(e.type, e.time_us, e.payload.data(), e.payload.size());
  }
  const auto r = read_journal(path);
  EXPECT_EQ(r.stop, JournalStop::kEndOfFile);
  expect_records(r.records, want, want.size());
}

}  // namespace
}  // namespace vasculab
