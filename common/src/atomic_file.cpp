#include "vasculab/common/atomic_file.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <fstream>
#include <system_error>

#include "vasculab/common/error.h"

namespace fs = std::filesystem;

namespace vasculab {

std::string lower_extension(const fs::path& path) {
  std::string name = path.filename().string();
  std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return std::tolower(c); });
  const auto ends_with = [&](const std::string& s) {
    return name.size() > s.size() && name.compare(name.size() - s.size(), s.size(), s) == 0;
  };
  for (const char* twin : {".nii.gz", ".img.gz", ".hdr.gz", ".gipl.gz", ".vtk.gz"})
    if (ends_with(twin)) return twin;
  const auto dot = name.find_last_of('.');
  if (dot == std::string::npos || dot == 0) return "";
  return name.substr(dot);
}

AtomicOutput::AtomicOutput(fs::path target) : target_(std::move(target)) {
  fs::path dir = target_.parent_path();
  if (dir.empty()) dir = ".";
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    throw InputError(target_.string(), "the output folder '" + dir.string() + "' does not exist");
  if (fs::is_directory(target_, ec))
    throw InputError(target_.string(), "is a folder; expected a file name");
  static std::atomic<unsigned> counter{0};
  const std::string ext = lower_extension(target_);
  std::string stem = target_.filename().string();
  stem = stem.substr(0, stem.size() - ext.size());
  temp_ = dir / ("." + stem + ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter++) + ext);
}

AtomicOutput::~AtomicOutput() {
  if (!committed_) {
    std::error_code ec;
    fs::remove(temp_, ec);
  }
}

void AtomicOutput::commit() {
  std::error_code ec;
  if (!fs::exists(temp_, ec))
    throw RuntimeError(target_.string() + ": nothing was written (temporary file missing)");
  fs::rename(temp_, target_, ec);
  if (ec) throw RuntimeError(target_.string() + ": cannot rename the temporary file into place: " + ec.message());
  committed_ = true;
}

void write_text_file(const fs::path& path, const std::string& text) {
  AtomicOutput out(path);
  {
    std::ofstream f(out.temp_path(), std::ios::binary);
    f << text;
    f.close();
    if (!f) throw RuntimeError(path.string() + ": cannot write");
  }
  out.commit();
}

}  // namespace vasculab
