#pragma once
// The session journal (issue 11, "Recording"): an append-only file of records, each with a
// sequence number and a CRC-32, written from the session's real-time loop. The byte layout is in
// scenarios/JOURNAL.md. The writer buffers records in memory (append: a copy and a CRC, no
// syscall, no allocation in steady state), writes the buffer to the file every 100 ms and fsyncs
// it every second; the reader stops at the end record, at a torn tail (the writer was killed) or
// at the first corrupt record, and says which. Payloads are opaque bytes: the session defines
// record types >= 16 and what their payloads hold (inputs, events, state hashes).
#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace vasculab {

/// Record types the journal itself defines; the session's own types are kJournalFirstUserType
/// (16) to 255. Types 3 to 15 are reserved.
enum JournalRecordType : uint8_t {
  kJournalHeader = 0,  ///< the first record (sequence 0), its payload the session's header
  kJournalEnd = 1,     ///< the last record of a journal closed properly
  kJournalSync = 2,    ///< reserved for a sync marker (format version 1 writes none)
  kJournalFirstUserType = 16,
};

/// Sizes of the record layout (JOURNAL.md): a 28-byte head, the payload, a 4-byte CRC-32.
inline constexpr size_t kJournalHeadBytes = 28;
inline constexpr size_t kJournalCrcBytes = 4;
inline constexpr uint8_t kJournalFormatVersion = 1;
/// The largest payload a record may carry (16 MiB); larger lengths are read as corruption.
inline constexpr uint32_t kJournalMaxPayloadBytes = 16u << 20;

struct JournalWriterOptions {
  bool overwrite = false;           ///< replace an existing file instead of refusing it
  size_t buffer_bytes = 1u << 20;   ///< each of the two preallocated buffers, bytes (>= 4096)
  double flush_interval_s = 0.1;    ///< write(2) the buffer at least this often, s (> 0)
  double sync_interval_s = 1.0;     ///< fsync(2) at least this often, s (>= flush_interval_s)
  double flusher_period_s = 0.01;   ///< how often the background flusher calls poll(), s
};

/// What the writer has done so far (a copy, taken under the writer's lock).
struct JournalWriterStats {
  uint64_t records_appended = 0;  ///< records accepted by open/append/close (header included)
  uint64_t records_written = 0;   ///< records 0 .. records_written-1 were handed to write(2)
  uint64_t records_synced = 0;    ///< records 0 .. records_synced-1 were on disk after an fsync
  uint64_t bytes_written = 0;     ///< file size written so far, bytes
  uint64_t flushes = 0;           ///< write passes (polls that found data)
  uint64_t syncs = 0;             ///< fsync calls after the header's
  uint64_t buffer_growths = 0;    ///< appends that found the buffer full and grew it (allocated)
  uint64_t records_dropped = 0;   ///< appends refused after an error or with a bad type/size
  double max_write_ms = 0.0;      ///< the slowest write pass, ms
  double max_sync_ms = 0.0;       ///< the slowest fsync, ms
};

/// Writes a journal. Single producer: open, append and close from one thread (the session's
/// loop); poll() from that thread or, after start_flusher(), from the writer's own thread, which
/// then does all file I/O so that the loop makes no syscall. Durability, with the default
/// intervals: a process killed at any moment (kill -9) loses at most the records appended in the
/// last flush interval plus one poll period (about 110 ms), because written bytes survive in the
/// page cache; a machine that loses power loses at most what was appended since the last fsync
/// (about 1 s plus the fsync's own time). Errors (disk full, EIO) never throw after open(): the
/// writer stops writing, ok() turns false and error() names the file and the cause.
class JournalWriter {
 public:
  JournalWriter() = default;
  /// Flushes and fsyncs what is buffered without an end record (a journal abandoned by an
  /// exception reads as "no end record"); stops the flusher.
  ~JournalWriter();
  JournalWriter(const JournalWriter&) = delete;
  JournalWriter& operator=(const JournalWriter&) = delete;

  /// Creates `path`, writes the header record (sequence 0, type kJournalHeader, simulation time 0,
  /// payload `header` of `header_bytes` bytes) and fsyncs it and its folder. Throws InputError
  /// naming the file when it exists (unless options.overwrite), its folder is missing or the
  /// options are out of range; RuntimeError naming it when it cannot be created or written.
  void open(const std::filesystem::path& path, const void* header, size_t header_bytes,
            const JournalWriterOptions& options = {});
  void open(const std::filesystem::path& path, const std::string& header, const JournalWriterOptions& options = {}) {
    open(path, header.data(), header.size(), options);
  }

  /// Appends one record of `type` (kJournalFirstUserType..255) at simulation time `time_us`
  /// (microseconds) with `size` payload bytes copied from `payload`, and returns its sequence
  /// number. O(size): a copy and a CRC into the preallocated buffer, no syscall; it allocates only
  /// when the buffer is full (stats().buffer_growths counts it). Returns -1 and counts the record
  /// as dropped when the writer is not open, has failed, the type is reserved or size exceeds
  /// kJournalMaxPayloadBytes. Never throws.
  int64_t append(uint8_t type, int64_t time_us, const void* payload, size_t size) noexcept;

  /// The flush schedule, driven by a monotonic wall clock `now_s` (seconds, any origin, e.g.
  /// steady_clock): the first call starts the clock; afterwards, once flush_interval_s has passed
  /// since the last write pass, the buffered records are written (write(2)), and once
  /// sync_interval_s has passed since the last fsync they are written and fsynced. Tests pass
  /// their own times. Never throws; returns ok().
  bool poll(double now_s) noexcept;

  /// Writes every buffered record now and, with `sync`, fsyncs the file. Never throws; returns ok().
  bool flush(bool sync) noexcept;

  /// Starts a thread that calls poll(steady clock) every flusher_period_s, so that the appending
  /// thread makes no syscall. close() and the destructor stop it.
  void start_flusher();

  /// Appends the end record (type kJournalEnd at `time_us`, payload optional), writes, fsyncs and
  /// closes the file. Returns ok(); never throws. The writer can then open another file.
  bool close(int64_t time_us, const void* payload = nullptr, size_t size = 0) noexcept;

  bool is_open() const { return fd_ >= 0; }
  /// False once a write or fsync failed (or the writer was never opened); error() says why. It
  /// stays as it was after close(), so a session can check it then.
  bool ok() const { return opened_ && !failed_.load(std::memory_order_acquire); }
  /// "journal FILE: write failed: No space left on device" and the like; empty while ok().
  std::string error() const;
  const std::filesystem::path& path() const { return path_; }
  JournalWriterStats stats() const;

 private:
  struct Buffer {
    std::unique_ptr<uint8_t[]> data;
    size_t size = 0, capacity = 0;
    uint64_t records = 0;  // records held
  };
  void put_record(uint8_t type, int64_t time_us, const void* payload, size_t size);  // under mu_
  bool write_pending() noexcept;  // under io_mu_: swap buffers, write the full one
  bool sync_file() noexcept;      // under io_mu_
  void fail(const std::string& what, int err) noexcept;
  void stop_flusher() noexcept;

  std::filesystem::path path_;
  int fd_ = -1;
  bool opened_ = false;  // open() succeeded (ok() is then the error state)
  JournalWriterOptions options_;
  // mu_ guards active_ and the append-side counters; io_mu_ serialises file I/O (poll, flush, close)
  mutable std::mutex mu_, io_mu_, error_mu_;
  Buffer active_, pending_;
  uint64_t next_sequence_ = 0;
  JournalWriterStats stats_;
  std::atomic<bool> failed_{false};
  std::string error_;
  bool clock_started_ = false;
  double last_write_s_ = 0.0, last_sync_s_ = 0.0;
  std::thread flusher_;
  std::mutex flusher_mu_;
  std::condition_variable flusher_cv_;
  bool flusher_stop_ = false;
};

/// One record as read back.
struct JournalRecord {
  uint64_t sequence = 0;
  uint8_t type = 0;
  int64_t time_us = 0;          ///< simulation time, microseconds
  uint64_t offset = 0;          ///< where the record starts in the file, bytes
  std::vector<uint8_t> payload;
  std::string payload_string() const { return std::string(payload.begin(), payload.end()); }
};

/// Why reading stopped. The first three are normal ends; the rest are corruption: the records
/// before it are sound (each passed its CRC and sequence check), nothing from it on is returned,
/// and the caller decides whether that is enough.
enum class JournalStop {
  kReading,      ///< not stopped yet (a streaming reader in progress)
  kEndRecord,    ///< the end record: the writer closed the journal
  kEndOfFile,    ///< the file ends at a record boundary without an end record (a killed writer)
  kTornTail,     ///< a partial last record (a killed writer), or a zero-filled tail
  kBadMagic,     ///< a record does not start with the magic bytes
  kBadVersion,   ///< a record of an unknown format version
  kBadLength,    ///< a payload length over the maximum, or one pointing past valid records
  kBadCrc,       ///< a record whose CRC-32 does not match its bytes
  kSequenceGap,  ///< a sound record whose sequence number is not the previous one + 1
  kBadOrder,     ///< no header first, a second header, or bytes after the end record
};

/// "end record", "torn tail", "bad CRC", ... (the text the CLI prints and --json carries).
const char* journal_stop_name(JournalStop stop);
/// True for kEndRecord, kEndOfFile and kTornTail: the journal has no corrupt record.
bool journal_stop_is_clean(JournalStop stop);

/// Reads a journal record by record, checking each magic, version, length, CRC and sequence
/// number; memory is one record at a time.
class JournalReader {
 public:
  /// Opens `path`; throws InputError naming it when it cannot be read.
  explicit JournalReader(const std::filesystem::path& path);
  ~JournalReader();
  JournalReader(const JournalReader&) = delete;
  JournalReader& operator=(const JournalReader&) = delete;

  /// Reads the next sound record into `out` (its payload buffer is reused) and returns true, or
  /// returns false once reading has stopped (stop() says why; the end record is returned before
  /// that, as a record of type kJournalEnd).
  bool next(JournalRecord& out);

  JournalStop stop() const { return stop_; }
  /// Where reading stopped: the first byte not accepted (the file size after an end record).
  uint64_t stop_offset() const { return stop_offset_; }
  /// Sound records read so far (the index of the offending record after corruption).
  uint64_t records() const { return records_; }
  uint64_t file_bytes() const { return file_bytes_; }
  /// A sentence for people: "torn tail at byte 4120 (a partial record of 12 bytes after record
  /// 127: the writer was killed)", "bad CRC at record 3, byte 96", ...
  const std::string& message() const { return message_; }

 private:
  void halt(JournalStop why, uint64_t offset, std::string message);
  bool sound_record_after(uint64_t offset);  // is there a valid record starting after `offset`?
  std::filesystem::path path_;
  std::FILE* f_ = nullptr;
  uint64_t offset_ = 0, file_bytes_ = 0, records_ = 0;
  JournalStop stop_ = JournalStop::kReading;
  uint64_t stop_offset_ = 0;
  std::string message_;
  bool ended_ = false;
};

/// A whole journal read into memory, and where and why reading stopped.
struct JournalReadResult {
  std::vector<JournalRecord> records;  ///< the sound records, header first
  JournalStop stop = JournalStop::kReading;
  uint64_t stop_offset = 0;  ///< bytes
  uint64_t file_bytes = 0;
  std::string message;
  bool clean() const { return journal_stop_is_clean(stop); }
};

/// Reads every sound record of `path` (see JournalReader). Throws InputError when the file cannot
/// be read; corruption is reported in the result, not thrown.
JournalReadResult read_journal(const std::filesystem::path& path);

/// Encodes one record (head, payload, CRC) into `out` (appended): the byte layout of JOURNAL.md,
/// for tests and tools that build journals by hand.
void encode_journal_record(std::vector<uint8_t>& out, uint64_t sequence, uint8_t type, int64_t time_us,
                           const void* payload, size_t size);

}  // namespace vasculab
