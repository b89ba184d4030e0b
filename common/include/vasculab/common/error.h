#pragma once
// The three error tiers of the project (see STYLE.md):
//  1. bad user input throws InputError, whose message names the file/field/option, the value and
//     what is accepted; the CLI prints it and exits 2;
//  2. a broken internal invariant aborts with file:line through VASCULAB_DEMAND (always on);
//  3. real-time loops never throw: they count faults and recover (see the simulator and haptics).
#include <stdexcept>
#include <string>

namespace vasculab {

/// Bad input from a user or a file. `subject()` is the file, field or option at fault (may be
/// empty); `what()` is "<subject>: <detail>" so that it reads well on its own.
class InputError : public std::runtime_error {
 public:
  InputError(std::string subject, const std::string& detail)
      : std::runtime_error(subject.empty() ? detail : subject + ": " + detail),
        subject_(std::move(subject)),
        detail_(detail) {}
  const std::string& subject() const noexcept { return subject_; }
  const std::string& detail() const noexcept { return detail_; }

 private:
  std::string subject_;
  std::string detail_;
};

/// A runtime failure that is not the user's fault (an I/O error, a library failure). The CLI
/// exits 1 on these.
class RuntimeError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

[[noreturn]] void demand_failed(const char* condition, const char* file, int line, const char* message);

}  // namespace vasculab

/// Always-on invariant check: prints the condition with file:line and aborts. Not for user input.
#define VASCULAB_DEMAND(cond, msg)                                        \
  do {                                                                    \
    if (!(cond)) ::vasculab::demand_failed(#cond, __FILE__, __LINE__, msg); \
  } while (0)
