#pragma once
// A private X server (Xvfb) for the lifetime of one object, for off-screen pictures and for tests
// of window-system input, when the process has no X display of its own.
#include <string>
#include <sys/types.h>

namespace vasculab {

/// When DISPLAY is unset or empty, starts `Xvfb -displayfd` (a free display number, a 2048x2048x24
/// screen, no TCP) and sets DISPLAY to it until destruction, which stops it and unsets DISPLAY.
/// With a display already set it does nothing. Throws RuntimeError, its message starting with
/// `who` (e.g. "snapshot"), when Xvfb cannot be started, naming the Debian package to install.
class PrivateDisplay {
 public:
  explicit PrivateDisplay(const std::string& who);
  ~PrivateDisplay();
  PrivateDisplay(const PrivateDisplay&) = delete;
  PrivateDisplay& operator=(const PrivateDisplay&) = delete;
  /// True when this object started the server (false: DISPLAY was already set).
  bool started() const { return pid_ > 0; }

 private:
  void stop();
  pid_t pid_ = -1;
};

}  // namespace vasculab
