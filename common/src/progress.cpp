#include "vasculab/common/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>

namespace vasculab {

Progress::Progress(Style style, std::FILE* stream) : style_(style), stream_(stream) {
  if (style_ == Style::Auto) style_ = isatty(fileno(stream_)) ? Style::Bar : Style::Lines;
}

Progress::~Progress() {
  if (active_) end();
}

Progress& Progress::none() {
  static Progress quiet(Style::Quiet);
  return quiet;
}

void Progress::begin(const std::string& stage) {
  if (active_) end();
  stage_ = stage;
  last_percent_ = -1;
  active_ = true;
  update(0.0);
}

void Progress::update(double fraction) {
  if (style_ == Style::Quiet || !active_) return;
  const int percent = static_cast<int>(std::floor(std::clamp(fraction, 0.0, 1.0) * 100.0));
  if (style_ == Style::Lines) {
    // one line per 10 %, so logs stay short
    if (percent / 10 == last_percent_ / 10 && last_percent_ >= 0) return;
    last_percent_ = percent;
    std::fprintf(stream_, "%s: %d%%\n", stage_.c_str(), percent / 10 * 10);
    std::fflush(stream_);
    return;
  }
  if (percent == last_percent_) return;
  const auto now = std::chrono::steady_clock::now();
  if (percent < 100 && last_percent_ >= 0 && now - last_draw_ < std::chrono::milliseconds(100)) return;
  last_percent_ = percent;
  last_draw_ = now;
  constexpr int width = 30;
  const int filled = percent * width / 100;
  std::fprintf(stream_, "\r%-28.28s [%.*s%*s] %3d%%", stage_.c_str(), filled,
               "##############################", width - filled, "", percent);
  std::fflush(stream_);
}

void Progress::end() {
  if (!active_) return;
  if (style_ != Style::Quiet) {
    if (last_percent_ < 100) update(1.0);
    if (style_ == Style::Bar) std::fputc('\n', stream_);
    std::fflush(stream_);
  }
  active_ = false;
}

}  // namespace vasculab
