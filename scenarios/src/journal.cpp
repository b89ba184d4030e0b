#include "vasculab/scenarios/journal.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <new>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"

namespace vasculab {

namespace {

constexpr uint8_t kMagic[4] = {'V', 'L', 'J', 'R'};

// little-endian stores and loads, whatever the host
void put_u32(uint8_t* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}
void put_u64(uint8_t* p, uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}
uint32_t get_u32(const uint8_t* p) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(p[i]) << (8 * i);
  return v;
}
uint64_t get_u64(const uint8_t* p) {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= static_cast<uint64_t>(p[i]) << (8 * i);
  return v;
}

uint32_t crc_of(const uint8_t* p, size_t n) {
  return static_cast<uint32_t>(::crc32(0L, p, static_cast<uInt>(n)));
}

// the head and CRC of one record around a payload already at p + kJournalHeadBytes
void encode_at(uint8_t* p, uint64_t sequence, uint8_t type, int64_t time_us, size_t size) {
  std::memcpy(p, kMagic, 4);
  p[4] = kJournalFormatVersion;
  p[5] = type;
  p[6] = p[7] = 0;
  put_u64(p + 8, sequence);
  put_u64(p + 16, static_cast<uint64_t>(time_us));
  put_u32(p + 24, static_cast<uint32_t>(size));
  put_u32(p + kJournalHeadBytes + size, crc_of(p, kJournalHeadBytes + size));
}

double steady_now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace

void encode_journal_record(std::vector<uint8_t>& out, uint64_t sequence, uint8_t type, int64_t time_us,
                           const void* payload, size_t size) {
  const size_t at = out.size();
  out.resize(at + kJournalHeadBytes + size + kJournalCrcBytes);
  if (size) std::memcpy(out.data() + at + kJournalHeadBytes, payload, size);
  encode_at(out.data() + at, sequence, type, time_us, size);
}

// ---------------------------------------------------------------------------------------------
// writer

JournalWriter::~JournalWriter() {
  if (fd_ < 0) return;
  stop_flusher();
  flush(true);
  ::close(fd_);
  fd_ = -1;
}

void JournalWriter::open(const std::filesystem::path& path, const void* header, size_t header_bytes,
                         const JournalWriterOptions& options) {
  const std::string name = path.string();
  if (fd_ >= 0) throw RuntimeError("journal " + name + ": the writer already has " + path_.string() + " open");
  if (options.buffer_bytes < 4096)
    throw InputError(name, "journal buffer of " + std::to_string(options.buffer_bytes) + " bytes; accepted: >= 4096");
  if (!(options.flush_interval_s > 0.0) || !(options.sync_interval_s >= options.flush_interval_s) ||
      !(options.flusher_period_s > 0.0))
    throw InputError(name, "journal intervals flush " + format_number(options.flush_interval_s) + " s, sync " +
                               format_number(options.sync_interval_s) + " s, flusher " +
                               format_number(options.flusher_period_s) + " s; accepted: 0 < flush <= sync, flusher > 0");
  if (header_bytes > kJournalMaxPayloadBytes)
    throw InputError(name, "journal header of " + std::to_string(header_bytes) + " bytes; accepted: at most " +
                               std::to_string(kJournalMaxPayloadBytes));
  const std::filesystem::path folder = path.parent_path().empty() ? std::filesystem::path(".") : path.parent_path();
  std::error_code ec;
  if (!std::filesystem::is_directory(folder, ec))
    throw InputError(name, "cannot create the journal: the folder " + folder.string() + " does not exist");
  const int flags = O_WRONLY | O_CREAT | O_CLOEXEC | (options.overwrite ? O_TRUNC : O_EXCL);
  const int fd = ::open(path.c_str(), flags, 0644);
  if (fd < 0) {
    if (errno == EEXIST)
      throw InputError(name, "the journal exists; a journal is never overwritten unless asked (choose another file)");
    throw RuntimeError("journal " + name + ": cannot create the file: " + std::strerror(errno));
  }
  path_ = path;
  fd_ = fd;
  opened_ = true;
  options_ = options;
  failed_ = false;
  error_.clear();
  next_sequence_ = 0;
  stats_ = JournalWriterStats{};
  clock_started_ = false;
  flusher_stop_ = false;
  for (Buffer* b : {&active_, &pending_}) {
    if (b->capacity != options.buffer_bytes) {
      b->data.reset(new uint8_t[options.buffer_bytes]());  // zeroed: its pages are touched now, not in append
      b->capacity = options.buffer_bytes;
    }
    b->size = 0;
    b->records = 0;
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    put_record(kJournalHeader, 0, header, header_bytes);
  }
  // the header is durable before open returns: the file, its content and its folder entry
  flush(true);
  const int dir = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    ::fsync(dir);  // best effort: some file systems refuse fsync on folders
    ::close(dir);
  }
  if (!ok()) {
    const std::string why = error();
    ::close(fd_);
    fd_ = -1;
    opened_ = false;
    throw RuntimeError(why);
  }
}

void JournalWriter::put_record(uint8_t type, int64_t time_us, const void* payload, size_t size) {
  const size_t need = kJournalHeadBytes + size + kJournalCrcBytes;
  if (active_.size + need > active_.capacity) {
    // the buffer is full before a flush emptied it: grow (the only allocation of append)
    const size_t cap = std::max(2 * active_.capacity, active_.size + need);
    std::unique_ptr<uint8_t[]> bigger(new uint8_t[cap]);
    if (active_.size) std::memcpy(bigger.get(), active_.data.get(), active_.size);
    active_.data = std::move(bigger);
    active_.capacity = cap;
    ++stats_.buffer_growths;
  }
  uint8_t* p = active_.data.get() + active_.size;
  if (size) std::memcpy(p + kJournalHeadBytes, payload, size);
  encode_at(p, next_sequence_, type, time_us, size);
  active_.size += need;
  ++active_.records;
  ++next_sequence_;
  ++stats_.records_appended;
}

int64_t JournalWriter::append(uint8_t type, int64_t time_us, const void* payload, size_t size) noexcept {
  std::lock_guard<std::mutex> lock(mu_);
  if (fd_ < 0 || failed_.load(std::memory_order_acquire) || type < kJournalFirstUserType ||
      size > kJournalMaxPayloadBytes || (size && !payload)) {
    ++stats_.records_dropped;
    return -1;
  }
  const uint64_t seq = next_sequence_;
  try {
    put_record(type, time_us, payload, size);
  } catch (const std::bad_alloc&) {
    ++stats_.records_dropped;
    fail("out of memory growing the journal buffer", ENOMEM);
    return -1;
  }
  return static_cast<int64_t>(seq);
}

void JournalWriter::fail(const std::string& what, int err) noexcept {
  try {
    std::lock_guard<std::mutex> lock(error_mu_);
    if (!failed_.load()) error_ = "journal " + path_.string() + ": " + what + ": " + std::strerror(err);
  } catch (...) {
  }
  failed_.store(true, std::memory_order_release);
}

std::string JournalWriter::error() const {
  std::lock_guard<std::mutex> lock(error_mu_);
  return error_;
}

JournalWriterStats JournalWriter::stats() const {
  std::lock_guard<std::mutex> lock(mu_);
  return stats_;
}

bool JournalWriter::write_pending() noexcept {
  // take the filled buffer (O(1) under the append lock), then write it without holding that lock
  uint64_t covered = 0;
  {
    std::lock_guard<std::mutex> lock(mu_);
    std::swap(active_, pending_);
    covered = next_sequence_;
  }
  const auto t0 = std::chrono::steady_clock::now();
  bool wrote = false;
  if (!failed_.load(std::memory_order_acquire) && pending_.size > 0) {
    const uint8_t* p = pending_.data.get();
    size_t left = pending_.size;
    while (left > 0) {
      const ssize_t n = ::write(fd_, p, left);
      if (n < 0) {
        if (errno == EINTR) continue;
        fail("write failed", errno);
        break;
      }
      p += n;
      left -= static_cast<size_t>(n);
    }
    wrote = true;
  }
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (failed_.load()) {
      stats_.records_dropped += pending_.records;
    } else if (wrote) {
      stats_.records_written = covered;
      stats_.bytes_written += pending_.size;
      ++stats_.flushes;
      stats_.max_write_ms = std::max(stats_.max_write_ms, ms);
    }
  }
  pending_.size = 0;
  pending_.records = 0;
  return !failed_.load();
}

bool JournalWriter::sync_file() noexcept {
  uint64_t written = 0, synced = 0;
  {
    std::lock_guard<std::mutex> lock(mu_);
    written = stats_.records_written;
    synced = stats_.records_synced;
  }
  if (failed_.load() || written == synced) return !failed_.load();
  const auto t0 = std::chrono::steady_clock::now();
  int rc;
  do rc = ::fdatasync(fd_);
  while (rc != 0 && errno == EINTR);
  if (rc != 0) {
    fail("fsync failed", errno);
    return false;
  }
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::lock_guard<std::mutex> lock(mu_);
  stats_.records_synced = written;
  if (synced > 0) ++stats_.syncs;  // the header's sync is open()'s
  stats_.max_sync_ms = std::max(stats_.max_sync_ms, ms);
  return true;
}

bool JournalWriter::poll(double now_s) noexcept {
  if (fd_ < 0) return false;
  std::lock_guard<std::mutex> io(io_mu_);
  if (!clock_started_) {
    clock_started_ = true;
    last_write_s_ = last_sync_s_ = now_s;
    return ok();
  }
  const bool sync_due = now_s - last_sync_s_ >= options_.sync_interval_s;
  if (sync_due || now_s - last_write_s_ >= options_.flush_interval_s) {
    write_pending();
    last_write_s_ = now_s;
  }
  if (sync_due) {
    sync_file();
    last_sync_s_ = now_s;
  }
  return ok();
}

bool JournalWriter::flush(bool sync) noexcept {
  if (fd_ < 0) return false;
  std::lock_guard<std::mutex> io(io_mu_);
  write_pending();
  if (sync) sync_file();
  return ok();
}

void JournalWriter::start_flusher() {
  if (fd_ < 0) throw RuntimeError("journal: start_flusher() before open()");
  if (flusher_.joinable()) return;
  {
    std::lock_guard<std::mutex> io(io_mu_);
    clock_started_ = false;  // the flusher's clock is the steady clock
  }
  flusher_stop_ = false;
  flusher_ = std::thread([this] {
    std::unique_lock<std::mutex> lock(flusher_mu_);
    const auto period = std::chrono::duration<double>(options_.flusher_period_s);
    while (!flusher_stop_) {
      flusher_cv_.wait_for(lock, period, [this] { return flusher_stop_; });
      if (flusher_stop_) break;
      lock.unlock();
      poll(steady_now_s());
      lock.lock();
    }
  });
}

void JournalWriter::stop_flusher() noexcept {
  if (!flusher_.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(flusher_mu_);
    flusher_stop_ = true;
  }
  flusher_cv_.notify_all();
  flusher_.join();
}

bool JournalWriter::close(int64_t time_us, const void* payload, size_t size) noexcept {
  if (fd_ < 0) return false;
  stop_flusher();
  if (!failed_.load() && size <= kJournalMaxPayloadBytes && (payload || !size)) {
    std::lock_guard<std::mutex> lock(mu_);
    try {
      put_record(kJournalEnd, time_us, payload, size);
    } catch (const std::bad_alloc&) {
      fail("out of memory writing the end record", ENOMEM);
    }
  }
  flush(true);
  if (::close(fd_) != 0 && !failed_.load()) fail("close failed", errno);
  fd_ = -1;
  return !failed_.load();
}

// ---------------------------------------------------------------------------------------------
// reader

const char* journal_stop_name(JournalStop stop) {
  switch (stop) {
    case JournalStop::kReading: return "reading";
    case JournalStop::kEndRecord: return "end record";
    case JournalStop::kEndOfFile: return "end of file";
    case JournalStop::kTornTail: return "torn tail";
    case JournalStop::kBadMagic: return "bad magic";
    case JournalStop::kBadVersion: return "bad version";
    case JournalStop::kBadLength: return "bad length";
    case JournalStop::kBadCrc: return "bad CRC";
    case JournalStop::kSequenceGap: return "sequence gap";
    case JournalStop::kBadOrder: return "bad order";
  }
  return "?";
}

bool journal_stop_is_clean(JournalStop stop) {
  return stop == JournalStop::kEndRecord || stop == JournalStop::kEndOfFile || stop == JournalStop::kTornTail;
}

JournalReader::JournalReader(const std::filesystem::path& path) : path_(path) {
  f_ = std::fopen(path.c_str(), "rb");
  if (!f_) throw InputError(path.string(), std::string("cannot read the journal: ") + std::strerror(errno));
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    std::fclose(f_);
    f_ = nullptr;
    throw InputError(path.string(), "is a folder, not a journal file");
  }
  std::fseek(f_, 0, SEEK_END);
  const long size = std::ftell(f_);
  std::fseek(f_, 0, SEEK_SET);
  file_bytes_ = size > 0 ? static_cast<uint64_t>(size) : 0;
}

JournalReader::~JournalReader() {
  if (f_) std::fclose(f_);
}

void JournalReader::halt(JournalStop why, uint64_t offset, std::string message) {
  stop_ = why;
  stop_offset_ = offset;
  message_ = std::move(message);
}

bool JournalReader::sound_record_after(uint64_t offset) {
  std::vector<uint8_t> rest(file_bytes_ - offset);
  std::fseek(f_, static_cast<long>(offset), SEEK_SET);
  if (std::fread(rest.data(), 1, rest.size(), f_) != rest.size()) return false;
  for (size_t at = 1; at + kJournalHeadBytes + kJournalCrcBytes <= rest.size(); ++at) {
    const uint8_t* p = rest.data() + at;
    if (std::memcmp(p, kMagic, 4) != 0 || p[4] != kJournalFormatVersion) continue;
    const uint32_t len = get_u32(p + 24);
    if (len > kJournalMaxPayloadBytes || at + kJournalHeadBytes + len + kJournalCrcBytes > rest.size()) continue;
    if (crc_of(p, kJournalHeadBytes + len) == get_u32(p + kJournalHeadBytes + len)) return true;
  }
  return false;
}

bool JournalReader::next(JournalRecord& out) {
  if (stop_ != JournalStop::kReading) return false;
  const uint64_t at = offset_;
  const uint64_t remaining = file_bytes_ - at;
  // (the messages are built only when reading stops)
  auto where = [&] { return "byte " + std::to_string(at); };
  auto after = [&] { return records_ ? "after record " + std::to_string(records_ - 1) : std::string("before any record"); };
  if (ended_) {
    if (remaining == 0)
      halt(JournalStop::kEndRecord, at, "end record after " + std::to_string(records_) + " records");
    else
      halt(JournalStop::kBadOrder, at,
           std::to_string(remaining) + " bytes after the end record, at " + where() + " (the file was appended to after it closed)");
    return false;
  }
  if (remaining == 0) {
    if (records_ == 0)
      halt(JournalStop::kTornTail, 0, "torn tail at byte 0 (the file is empty: the writer was killed while creating it)");
    else
      halt(JournalStop::kEndOfFile, at,
           "end of file at " + where() + " " + after() + " (no end record: the writer did not close the journal)");
    return false;
  }
  // the head, or what there is of it
  uint8_t head[kJournalHeadBytes];
  const size_t got = static_cast<size_t>(std::min<uint64_t>(remaining, kJournalHeadBytes));
  std::fseek(f_, static_cast<long>(at), SEEK_SET);
  if (std::fread(head, 1, got, f_) != got) {
    halt(JournalStop::kTornTail, at, "torn tail at " + where() + " (a read error: " + std::strerror(errno) + ")");
    return false;
  }
  auto zero_tail = [&] {
    std::vector<uint8_t> rest(remaining);
    std::fseek(f_, static_cast<long>(at), SEEK_SET);
    if (std::fread(rest.data(), 1, rest.size(), f_) != rest.size()) return false;
    return std::all_of(rest.begin(), rest.end(), [](uint8_t b) { return b == 0; });
  };
  auto torn = [&] {
    return "torn tail at " + where() + " (a partial record of " + std::to_string(remaining) + " bytes " + after() +
           ": the writer was killed)";
  };
  if (got < kJournalHeadBytes) {
    const bool magic_prefix = std::memcmp(head, kMagic, std::min<size_t>(got, 4)) == 0;
    if (magic_prefix || zero_tail()) {
      halt(JournalStop::kTornTail, at, torn());
    } else {
      halt(JournalStop::kBadMagic, at, "bad magic at record " + std::to_string(records_) + ", " + where());
    }
    return false;
  }
  if (std::memcmp(head, kMagic, 4) != 0) {
    if (zero_tail())
      halt(JournalStop::kTornTail, at,
           "torn tail at " + where() + " (" + std::to_string(remaining) + " zero bytes " + after() +
               ": the machine stopped before the file's data reached the disk)");
    else
      halt(JournalStop::kBadMagic, at, "bad magic at record " + std::to_string(records_) + ", " + where());
    return false;
  }
  if (head[4] != kJournalFormatVersion || head[6] != 0 || head[7] != 0) {
    halt(JournalStop::kBadVersion, at,
         "bad version at record " + std::to_string(records_) + ", " + where() + " (format version " + std::to_string(head[4]) +
             ", flags " + std::to_string(head[6]) + "/" + std::to_string(head[7]) + "; this build reads version " +
             std::to_string(kJournalFormatVersion) + " with zero flags)");
    return false;
  }
  const uint32_t len = get_u32(head + 24);
  if (len > kJournalMaxPayloadBytes) {
    halt(JournalStop::kBadLength, at,
         "bad length at record " + std::to_string(records_) + ", " + where() + " (payload of " + std::to_string(len) +
             " bytes; at most " + std::to_string(kJournalMaxPayloadBytes) + ")");
    return false;
  }
  const uint64_t total = kJournalHeadBytes + uint64_t{len} + kJournalCrcBytes;
  if (total > remaining) {
    if (sound_record_after(at))
      halt(JournalStop::kBadLength, at,
           "bad length at record " + std::to_string(records_) + ", " + where() + " (a payload of " + std::to_string(len) +
               " bytes runs past the end of the file, yet sound records follow)");
    else
      halt(JournalStop::kTornTail, at, torn());
    return false;
  }
  // payload and CRC
  out.payload.resize(len);
  uint8_t crc_bytes[kJournalCrcBytes];
  if ((len && std::fread(out.payload.data(), 1, len, f_) != len) || std::fread(crc_bytes, 1, 4, f_) != 4) {
    halt(JournalStop::kTornTail, at, "torn tail at " + where() + " (a read error)");
    return false;
  }
  uint32_t crc = static_cast<uint32_t>(::crc32(0L, head, kJournalHeadBytes));
  if (len) crc = static_cast<uint32_t>(::crc32(crc, out.payload.data(), len));
  if (crc != get_u32(crc_bytes)) {
    halt(JournalStop::kBadCrc, at, "bad CRC at record " + std::to_string(records_) + ", " + where());
    return false;
  }
  const uint64_t seq = get_u64(head + 8);
  if (seq != records_) {
    halt(JournalStop::kSequenceGap, at,
         "sequence gap at record " + std::to_string(records_) + ", " + where() + " (sequence number " + std::to_string(seq) +
             ", expected " + std::to_string(records_) + ")");
    return false;
  }
  const uint8_t type = head[5];
  if (records_ == 0 && type != kJournalHeader) {
    halt(JournalStop::kBadOrder, at, "bad order: the first record (type " + std::to_string(type) + ") is not a header");
    return false;
  }
  if (records_ > 0 && type == kJournalHeader) {
    halt(JournalStop::kBadOrder, at, "bad order: a second header at record " + std::to_string(records_) + ", " + where());
    return false;
  }
  out.sequence = seq;
  out.type = type;
  out.time_us = static_cast<int64_t>(get_u64(head + 16));
  out.offset = at;
  offset_ = at + total;
  ++records_;
  if (type == kJournalEnd) ended_ = true;
  return true;
}

JournalReadResult read_journal(const std::filesystem::path& path) {
  JournalReader reader(path);
  JournalReadResult result;
  JournalRecord record;
  while (reader.next(record)) result.records.push_back(std::move(record));
  result.stop = reader.stop();
  result.stop_offset = reader.stop_offset();
  result.file_bytes = reader.file_bytes();
  result.message = reader.message();
  return result;
}

}  // namespace vasculab
