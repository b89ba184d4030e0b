// A private Xvfb for one object's lifetime (private_display.h).
#include "vasculab/common/private_display.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>

#include "vasculab/common/error.h"

namespace vasculab {

PrivateDisplay::PrivateDisplay(const std::string& who) {
  const char* d = std::getenv("DISPLAY");
  if (d && *d) return;
  int fds[2];
  if (pipe(fds) != 0) throw RuntimeError(who + ": cannot create a pipe to start Xvfb");
  pid_ = fork();
  if (pid_ < 0) throw RuntimeError(who + ": cannot fork to start Xvfb");
  if (pid_ == 0) {
    close(fds[0]);
    const int null = open("/dev/null", O_RDWR);
    if (null >= 0) {
      dup2(null, 0);
      dup2(null, 1);
      dup2(null, 2);
    }
    const std::string fd = std::to_string(fds[1]);
    // -displayfd: Xvfb picks a free display number and writes it to the pipe when ready
    execlp("Xvfb", "Xvfb", "-displayfd", fd.c_str(), "-screen", "0", "2048x2048x24", "-nolisten", "tcp", "-noreset",
           static_cast<char*>(nullptr));
    _exit(127);
  }
  close(fds[1]);
  std::string number;
  pollfd p{fds[0], POLLIN, 0};
  char c = 0;
  while (poll(&p, 1, 20000) > 0 && read(fds[0], &c, 1) == 1 && c != '\n') number += c;
  close(fds[0]);
  if (number.empty()) {
    stop();
    throw RuntimeError(who + ": there is no X display (DISPLAY is unset) and a private Xvfb could not be started; "
                             "install Xvfb (Debian package xvfb, `make deps`) or set DISPLAY");
  }
  setenv("DISPLAY", (":" + number).c_str(), 1);
}

PrivateDisplay::~PrivateDisplay() {
  if (pid_ > 0) {
    unsetenv("DISPLAY");
    stop();
  }
}

void PrivateDisplay::stop() {
  if (pid_ <= 0) return;
  kill(pid_, SIGTERM);
  waitpid(pid_, nullptr, 0);
  pid_ = -1;
}

}  // namespace vasculab
