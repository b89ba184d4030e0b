// `vasculab journal FILE [--json]`: what a session journal holds and where reading stopped.
#include "cli_journal.h"

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"
#include "vasculab/scenarios/journal.h"

namespace vasculab {

namespace {

using json = nlohmann::ordered_json;

const char* type_name(int type) {
  if (type == kJournalHeader) return "header";
  if (type == kJournalEnd) return "end";
  if (type == kJournalSync) return "sync";
  if (type < kJournalFirstUserType) return "reserved";
  return "session";
}

}  // namespace

void register_journal_command(CLI::App& app) {
  struct Args {
    std::string file;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand(
      "journal",
      "List a session journal (vasculab run --record): records and payload bytes per type, the simulation time span, and "
      "where and why reading stopped (end record; end of file or torn tail: the writer was killed; or corruption: bad "
      "magic, version, length, CRC, sequence gap, order). Exits 0 when no record is corrupt, 1 when one is (the records "
      "before it are listed). The format is in scenarios/JOURNAL.md.");
  sub->add_option("FILE", a->file, "the journal")->required();
  sub->add_flag("--json", a->json, "print JSON");
  sub->callback([a] {
    JournalReader reader(a->file);
    JournalRecord r;
    struct PerType {
      uint64_t records = 0, payload_bytes = 0;
    };
    std::map<int, PerType> types;
    uint64_t records = 0;
    int64_t first_us = 0, last_us = 0;
    json header = nullptr;
    size_t header_bytes = 0;
    bool closed = false;
    while (reader.next(r)) {
      if (records == 0) {
        first_us = last_us = r.time_us;
      }
      first_us = std::min(first_us, r.time_us);
      last_us = std::max(last_us, r.time_us);
      auto& t = types[r.type];
      ++t.records;
      t.payload_bytes += r.payload.size();
      if (r.type == kJournalHeader) {
        header_bytes = r.payload.size();
        header = json::parse(r.payload.begin(), r.payload.end(), nullptr, false);
        if (header.is_discarded()) header = nullptr;  // the session's header is opaque: JSON is shown, bytes are not
      }
      if (r.type == kJournalEnd) closed = true;
      ++records;
    }
    const bool clean = journal_stop_is_clean(reader.stop());
    if (a->json) {
      json jt = json::array();
      for (const auto& [type, t] : types)
        jt.push_back({{"type", type}, {"kind", type_name(type)}, {"records", t.records}, {"payload_bytes", t.payload_bytes}});
      json j = {{"file", a->file},
                {"bytes", reader.file_bytes()},
                {"records", records},
                {"closed", closed},
                {"first_time_s", first_us * 1e-6},
                {"last_time_s", last_us * 1e-6},
                {"span_s", (last_us - first_us) * 1e-6},
                {"header_bytes", header_bytes},
                {"header", header},
                {"types", jt},
                {"stop",
                 {{"reason", journal_stop_name(reader.stop())},
                  {"clean", clean},
                  {"byte", reader.stop_offset()},
                  {"record", reader.records()},
                  {"message", reader.message()}}}};
      std::cout << j.dump(2) << "\n";
    } else {
      std::cout << "journal " << a->file << ": " << records << " records, " << reader.file_bytes() << " bytes";
      if (records)
        std::cout << ", simulation time " << format_number(first_us * 1e-6) << " to " << format_number(last_us * 1e-6)
                  << " s (" << format_number((last_us - first_us) * 1e-6) << " s)";
      std::cout << "\n";
      if (!header.is_null()) std::cout << "header: " << header.dump() << "\n";
      std::cout << "  type  kind      records  payload bytes\n";
      for (const auto& [type, t] : types) {
        char line[96];
        std::snprintf(line, sizeof line, "  %4d  %-8s %8llu  %13llu\n", type, type_name(type),
                      static_cast<unsigned long long>(t.records), static_cast<unsigned long long>(t.payload_bytes));
        std::cout << line;
      }
      std::cout << "stopped: " << journal_stop_name(reader.stop()) << ": " << reader.message() << "\n";
    }
    std::cout.flush();
    if (!clean)
      throw RuntimeError("journal " + a->file + ": corrupt: " + reader.message() + " (the " +
                         std::to_string(reader.records()) + " records before it are sound)");
  });
}

void register_journal_bench(CLI::App& app) {
  CLI::App* bench = nullptr;
  try {
    bench = app.get_subcommand("bench");
  } catch (const CLI::OptionNotFound&) {
    bench = app.add_subcommand("bench", "Speed measurements of the real-time parts.");
  }
  struct Args {
    long records = 200000;
    int payload_bytes = 64;
    double realtime_s = 2.0;
    std::string dir;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = bench->add_subcommand(
      "journal",
      "Time the session journal's append (one record: a copy and a CRC-32 into the buffer) with the background flusher "
      "on: --records appends as fast as possible (append_ns_median, append_ns_p99, append_ns_max, records_per_s), then "
      "--realtime-s seconds at 1 kHz (max_write_ms, max_sync_ms of the flusher's write(2) and fdatasync(2)). Writes a "
      "scratch journal in --dir (default: the temporary folder) and removes it.");
  sub->add_option("--records", a->records, "appends timed as fast as possible")->check(CLI::Range(1000L, 100000000L));
  sub->add_option("--payload-bytes", a->payload_bytes, "bytes per record's payload")->check(CLI::Range(0, 1 << 20));
  sub->add_option("--realtime-s", a->realtime_s, "then this long at 1 kHz, s (0: skip)")->check(CLI::Range(0.0, 600.0));
  sub->add_option("--dir", a->dir, "folder for the scratch journal")->check(CLI::ExistingDirectory);
  sub->add_flag("--json", a->json, "print JSON");
  sub->callback([a] {
    using clock = std::chrono::steady_clock;
    const std::filesystem::path dir = a->dir.empty() ? std::filesystem::temp_directory_path() : std::filesystem::path(a->dir);
    const std::filesystem::path path = dir / ("vasculab-bench-journal-" + std::to_string(::getpid()) + ".vlj");
    const size_t record_bytes = kJournalHeadBytes + static_cast<size_t>(a->payload_bytes) + kJournalCrcBytes;
    JournalWriterOptions o;
    o.overwrite = true;
    // the fast phase appends far more than 100 ms of a session: size the buffer for it (no growth)
    o.buffer_bytes = std::max<size_t>(1u << 20, std::min<size_t>(record_bytes * static_cast<size_t>(a->records), 256u << 20));
    std::vector<uint8_t> payload(static_cast<size_t>(a->payload_bytes));
    for (size_t i = 0; i < payload.size(); ++i) payload[i] = static_cast<uint8_t>(i * 37);
    std::vector<double> ns(static_cast<size_t>(a->records));
    JournalWriter w;
    w.open(path, "{\"bench\":\"journal\"}", o);
    w.start_flusher();
    const auto start = clock::now();
    for (long i = 0; i < a->records; ++i) {
      const auto t0 = clock::now();
      w.append(16, i * 1000, payload.data(), payload.size());
      ns[static_cast<size_t>(i)] = std::chrono::duration<double, std::nano>(clock::now() - t0).count();
    }
    const double fast_s = std::chrono::duration<double>(clock::now() - start).count();
    const JournalWriterStats fast = w.stats();
    const bool fast_closed = w.close(a->records * 1000);
    const std::string fast_error = w.error();
    std::error_code ec;
    std::filesystem::remove(path, ec);
    if (!fast_closed) throw RuntimeError(fast_error);
    // real time, a fresh journal with the default options: one record a millisecond, the flusher
    // writing every 100 ms and syncing every second
    const long paced = static_cast<long>(a->realtime_s * 1000.0);
    std::vector<double> paced_ns;
    paced_ns.reserve(static_cast<size_t>(paced));
    JournalWriterOptions ro;
    ro.overwrite = true;
    JournalWriter rt;
    rt.open(path, "{\"bench\":\"journal realtime\"}", ro);
    rt.start_flusher();
    auto next = clock::now();
    for (long i = 0; i < paced; ++i) {
      next += std::chrono::milliseconds(1);
      std::this_thread::sleep_until(next);
      const auto t0 = clock::now();
      rt.append(16, i * 1000, payload.data(), payload.size());
      paced_ns.push_back(std::chrono::duration<double, std::nano>(clock::now() - t0).count());
    }
    const bool closed = rt.close(paced * 1000);
    const JournalWriterStats after = rt.stats();
    std::filesystem::remove(path, ec);
    if (!closed) throw RuntimeError(rt.error());
    auto pct = [](std::vector<double> v, double q) {
      if (v.empty()) return 0.0;
      std::sort(v.begin(), v.end());
      return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
    };
    json j = {{"records", a->records},
              {"payload_bytes", a->payload_bytes},
              {"record_bytes", record_bytes},
              {"append_ns_median", pct(ns, 0.5)},
              {"append_ns_p99", pct(ns, 0.99)},
              {"append_ns_max", pct(ns, 1.0)},
              {"records_per_s", a->records / fast_s},
              {"MB_per_s", a->records * record_bytes / fast_s / 1e6},
              {"buffer_growths", fast.buffer_growths},
              {"realtime_s", a->realtime_s},
              {"realtime_records", paced},
              {"realtime_append_ns_median", pct(paced_ns, 0.5)},
              {"realtime_append_ns_p99", pct(paced_ns, 0.99)},
              {"realtime_append_ns_max", pct(paced_ns, 1.0)},
              {"realtime_flushes", after.flushes},
              {"realtime_syncs", after.syncs},
              {"max_write_ms", after.max_write_ms},
              {"max_sync_ms", after.max_sync_ms},
              {"dir", dir.string()}};
    if (a->json)
      std::cout << j.dump(2) << "\n";
    else
      for (const auto& [key, v] : j.items()) std::cout << key << ": " << v << "\n";
  });
}

}  // namespace vasculab
