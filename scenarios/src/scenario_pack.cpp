// `scenario pack`: a ustar archive of a scenario folder (512-byte headers, POSIX.1-1988 with the
// ustar prefix field), refused when a file carries patient-identifying DICOM data.
#include <sys/stat.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <set>

#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"
#include "vasculab/scenarios/scenario_io.h"

namespace fs = std::filesystem;

namespace vasculab {

namespace {

// ---- patient data ----------------------------------------------------------------------------

struct NamedTag {
  const char* name;
  const char* group;
  const char* element;  // nullptr: any element of the group
};
// the identifying tags pack refuses, by name and by number
constexpr NamedTag kTags[] = {
    {"PatientName", "0010", "0010"},     {"PatientID", "0010", "0020"},       {"PatientBirthDate", "0010", "0030"},
    {"AccessionNumber", "0008", "0050"}, {"InstitutionName", "0008", "0080"},
};

bool is_hex(char ch) { return std::isxdigit(static_cast<unsigned char>(ch)) != 0; }

// searches a byte stream in chunks (matches may straddle chunk boundaries)
class PatientDataScanner {
 public:
  void feed(const char* data, size_t n) {
    // keep the last kKeep bytes of the previous chunk in front of this one
    buffer_.assign(tail_.begin(), tail_.end());
    buffer_.insert(buffer_.end(), data, data + n);
    scan(buffer_);
    const size_t keep = std::min(buffer_.size(), kKeep);
    tail_.assign(buffer_.end() - static_cast<long>(keep), buffer_.end());
  }
  const std::set<std::string>& found() const { return found_; }

 private:
  static constexpr size_t kKeep = 32;

  // every name found lands in a set: a match seen again in the overlap counts once
  void scan(const std::string& b) {
    for (const NamedTag& t : kTags)
      if (b.find(t.name) != std::string::npos) found_.insert(t.name);
    // tag numbers: GGGG,EEEE / GGGG|EEEE / GGGG, EEEE (parentheses optional)
    for (const char* group : {"0010", "0008"}) {
      for (size_t at = b.find(group); at != std::string::npos; at = b.find(group, at + 1)) {
        if (at > 0 && is_hex(b[at - 1])) continue;
        size_t q = at + 4;
        if (q >= b.size() || (b[q] != ',' && b[q] != '|')) continue;
        ++q;
        if (q < b.size() && b[q] == ' ') ++q;
        if (q + 4 > b.size()) continue;
        bool hex = true;
        for (size_t k = 0; k < 4; ++k) hex = hex && is_hex(b[q + k]);
        if (!hex || (q + 4 < b.size() && is_hex(b[q + 4]))) continue;
        std::string element = b.substr(q, 4);
        for (char& ch : element) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
        const NamedTag* named = nullptr;
        for (const NamedTag& t : kTags)
          if (std::strcmp(t.group, group) == 0 && element == t.element) named = &t;
        if (named)
          found_.insert(named->name);
        else if (std::strcmp(group, "0010") == 0)
          found_.insert("(0010," + element + ")");
      }
    }
    // binary explicit-VR little-endian elements: (0010,0010) PN, (0010,0020) LO
    static const std::string kBinaryName("\x10\x00\x10\x00PN", 6), kBinaryId("\x10\x00\x20\x00LO", 6);
    if (b.find(kBinaryName) != std::string::npos) found_.insert("PatientName");
    if (b.find(kBinaryId) != std::string::npos) found_.insert("PatientID");
  }

  std::string buffer_, tail_;
  std::set<std::string> found_;
};

}  // namespace

std::vector<std::string> patient_data_in_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), "cannot be read");
  std::vector<char> chunk(1 << 20);
  PatientDataScanner raw, inflated;
  bool dicom = false, gzip = false, first = true;
  z_stream z{};
  bool z_open = false;
  std::vector<char> out(1 << 20);
  while (in) {
    in.read(chunk.data(), static_cast<std::streamsize>(chunk.size()));
    const size_t n = static_cast<size_t>(in.gcount());
    if (n == 0) break;
    if (first) {
      dicom = n >= 132 && std::memcmp(chunk.data() + 128, "DICM", 4) == 0;
      gzip = n >= 2 && static_cast<unsigned char>(chunk[0]) == 0x1f && static_cast<unsigned char>(chunk[1]) == 0x8b;
      if (gzip) z_open = inflateInit2(&z, 15 + 32) == Z_OK;  // gzip (and zlib) headers
      first = false;
    }
    raw.feed(chunk.data(), n);
    if (z_open) {
      z.next_in = reinterpret_cast<Bytef*>(chunk.data());
      z.avail_in = static_cast<uInt>(n);
      while (z.avail_in > 0) {
        z.next_out = reinterpret_cast<Bytef*>(out.data());
        z.avail_out = static_cast<uInt>(out.size());
        const int rc = inflate(&z, Z_NO_FLUSH);
        inflated.feed(out.data(), out.size() - z.avail_out);
        if (rc == Z_STREAM_END) {
          // concatenated members: start the next one
          if (z.avail_in > 0 && inflateReset(&z) == Z_OK) continue;
          break;
        }
        if (rc != Z_OK) break;  // corrupt: what was inflated so far was searched
      }
    }
  }
  if (z_open) inflateEnd(&z);
  std::vector<std::string> names;
  if (dicom) names.push_back("DICOM file");
  std::set<std::string> all = raw.found();
  all.insert(inflated.found().begin(), inflated.found().end());
  // the named tags first, in their order, then numbered ones
  for (const NamedTag& t : kTags)
    if (all.erase(t.name)) names.push_back(t.name);
  names.insert(names.end(), all.begin(), all.end());
  return names;
}

namespace {

// ---- ustar -----------------------------------------------------------------------------------

// `value` in octal, zero-padded to width-1 digits and NUL-terminated, into `field`
bool put_octal(char* field, size_t width, unsigned long long value) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%0*llo", static_cast<int>(width - 1), value);
  if (std::strlen(buf) != width - 1) return false;
  std::memcpy(field, buf, width);  // with the NUL
  return true;
}

// splits `name` into ustar's prefix (<= 155) and name (<= 100) at a '/'
bool split_name(const std::string& full, std::string& prefix, std::string& name) {
  if (full.size() <= 100) {
    prefix.clear(), name = full;
    return true;
  }
  for (size_t i = full.size() > 101 ? full.size() - 101 : 0; i < full.size() && i <= 155; ++i) {
    if (full[i] != '/') continue;
    if (full.size() - i - 1 <= 100 && full.size() - i - 1 > 0) {
      prefix = full.substr(0, i), name = full.substr(i + 1);
      return true;
    }
  }
  return false;
}

std::array<char, 512> header(const std::string& prefix, const std::string& name, unsigned mode, unsigned long long size,
                             unsigned long long mtime) {
  std::array<char, 512> h{};
  std::memcpy(h.data(), name.data(), name.size());
  put_octal(h.data() + 100, 8, mode);
  put_octal(h.data() + 108, 8, 0);  // uid
  put_octal(h.data() + 116, 8, 0);  // gid
  put_octal(h.data() + 124, 12, size);
  put_octal(h.data() + 136, 12, mtime);
  h[156] = '0';                             // regular file
  std::memcpy(h.data() + 257, "ustar", 6);  // with the NUL
  std::memcpy(h.data() + 263, "00", 2);
  std::memcpy(h.data() + 345, prefix.data(), prefix.size());
  // checksum: the header's bytes with the checksum field as spaces
  std::memset(h.data() + 148, ' ', 8);
  unsigned sum = 0;
  for (char ch : h) sum += static_cast<unsigned char>(ch);
  std::snprintf(h.data() + 148, 8, "%06o", sum);  // six digits, NUL, then the space already there
  h[155] = ' ';
  return h;
}

struct Member {
  fs::path path;
  std::string name, prefix, short_name;
  unsigned mode = 0644;
  unsigned long long size = 0, mtime = 0;
};

}  // namespace

PackReport pack_scenario(const fs::path& dir, const fs::path& tar_path) {
  std::error_code ec;
  if (!fs::is_regular_file(dir / "scenario.json", ec))
    throw InputError(dir.string(), "is not a scenario folder (no scenario.json)");
  fs::path root = fs::absolute(dir).lexically_normal();
  if (root.filename().empty()) root = root.parent_path();
  const std::string top = root.filename().string();
  const fs::path target = fs::weakly_canonical(fs::absolute(tar_path), ec);

  // the members: every regular file, sorted; anything else refused
  std::vector<Member> members;
  for (auto it = fs::recursive_directory_iterator(root); it != fs::recursive_directory_iterator(); ++it) {
    const fs::directory_entry& e = *it;
    if (e.is_symlink())
      throw InputError(e.path().string(),
                       "is a symbolic link: a pack holds regular files only (replace it by the file it names)");
    if (e.is_directory()) continue;
    if (!e.is_regular_file())
      throw InputError(e.path().string(), "is not a regular file or folder: a pack holds regular files only");
    if (fs::weakly_canonical(e.path(), ec) == target) continue;  // the archive itself, written inside
    Member m;
    m.path = e.path();
    m.name = top + "/" + fs::relative(e.path(), root).generic_string();
    struct stat st {};
    if (::stat(e.path().c_str(), &st) != 0) throw InputError(e.path().string(), "cannot be read");
    m.size = static_cast<unsigned long long>(st.st_size);
    m.mtime = static_cast<unsigned long long>(std::max<long long>(0, st.st_mtime));
    m.mode = (st.st_mode & S_IXUSR) ? 0755 : 0644;
    if (!split_name(m.name, m.prefix, m.short_name))
      throw InputError(
          e.path().string(),
          "its archive name `" + m.name + "` is too long for ustar (at most 255 bytes, split at a '/' into 155 + 100)");
    if (m.size > 077777777777ULL) throw InputError(e.path().string(), "is larger than ustar's 8 GiB per file");
    members.push_back(std::move(m));
  }
  std::sort(members.begin(), members.end(), [](const Member& a, const Member& b) { return a.name < b.name; });

  // patient data: every offending file named, none written
  std::vector<std::pair<std::string, std::vector<std::string>>> refused;
  for (const Member& m : members)
    if (auto found = patient_data_in_file(m.path); !found.empty())
      refused.emplace_back(m.path.string(), std::move(found));
  if (!refused.empty()) {
    std::string detail = "holds patient-identifying data (" + join(refused.front().second) +
                         "): a shareable pack must not; remove the file or anonymise it";
    for (size_t k = 1; k < refused.size(); ++k)
      detail += (k == 1 ? "; also " : "; ") + refused[k].first + " (" + join(refused[k].second) + ")";
    throw InputError(refused.front().first, detail);
  }

  AtomicOutput out(tar_path);
  PackReport report;
  {
    std::ofstream tar(out.temp_path(), std::ios::binary | std::ios::trunc);
    if (!tar) throw RuntimeError("cannot write " + out.temp_path().string());
    std::vector<char> buf(1 << 20);
    for (const Member& m : members) {
      const auto h = header(m.prefix, m.short_name, m.mode, m.size, m.mtime);
      tar.write(h.data(), 512);
      std::ifstream in(m.path, std::ios::binary);
      if (!in) throw InputError(m.path.string(), "cannot be read");
      unsigned long long written = 0;
      while (in && written < m.size) {
        in.read(buf.data(), static_cast<std::streamsize>(std::min<unsigned long long>(buf.size(), m.size - written)));
        const auto n = in.gcount();
        if (n <= 0) break;
        tar.write(buf.data(), n);
        written += static_cast<unsigned long long>(n);
      }
      if (written != m.size) throw RuntimeError(m.path.string() + " changed size while it was packed");
      const size_t pad = static_cast<size_t>((512 - m.size % 512) % 512);
      static const std::array<char, 512> zeros{};
      tar.write(zeros.data(), static_cast<std::streamsize>(pad));
      report.files.push_back(m.name);
    }
    static const std::array<char, 1024> end{};
    tar.write(end.data(), end.size());
    tar.flush();
    if (!tar) throw RuntimeError("cannot write " + out.temp_path().string());
    report.bytes = static_cast<uint64_t>(tar.tellp());
  }
  out.commit();
  return report;
}

}  // namespace vasculab
