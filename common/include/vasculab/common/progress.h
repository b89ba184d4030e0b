#pragma once
// Progress reporting on stderr for anything that can take over a second: a bar on a terminal,
// percent lines otherwise, nothing when quiet.
#include <chrono>
#include <cstdio>
#include <string>

namespace vasculab {

class Progress {
 public:
  enum class Style { Auto, Bar, Lines, Quiet };
  /// Reports on `stream` (stderr by default); Auto picks Bar on a terminal and Lines otherwise.
  explicit Progress(Style style = Style::Auto, std::FILE* stream = stderr);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  /// Starts a named stage; `update` then takes the fraction done of that stage, 0..1.
  void begin(const std::string& stage);
  void update(double fraction);
  /// Ends the current stage (prints 100% once).
  void end();
  bool quiet() const { return style_ == Style::Quiet; }

  /// A shared do-nothing reporter for library calls made without one.
  static Progress& none();

 private:
  Style style_;
  std::FILE* stream_;
  std::string stage_;
  int last_percent_ = -1;
  bool active_ = false;
  std::chrono::steady_clock::time_point last_draw_{};
};

}  // namespace vasculab
