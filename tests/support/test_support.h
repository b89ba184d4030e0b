#pragma once
// Shared helpers for the test suites: real-data lookup, scratch folders, running the CLI.
#include <filesystem>
#include <string>

#include "vasculab/common/error.h"

namespace vasculab::test {

/// Runs `f` and returns the message of the InputError it throws, or "no error".
template <class F>
std::string input_error_of(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "no error";
}

/// The real-data folder ($VASCULAB_DATA, else ../shared/data beside the checkout), or an empty
/// path when absent. Use VASCULAB_REQUIRE_DATA to skip with a message instead.
std::filesystem::path data_dir();

/// A fresh, empty scratch folder for the current test, removed at exit of the test program.
std::filesystem::path scratch_dir();

struct CommandResult {
  int exit_code = -1;
  std::string out;  ///< stdout
  std::string err;  ///< stderr
};
/// Runs `build/bin/vasculab` with `args` (a shell-quoted string), capturing stdout and stderr.
CommandResult run_vasculab(const std::string& args);

/// The `vasculab` program the tests run (build/bin/vasculab).
std::filesystem::path vasculab_binary();

/// The source tree (for files shipped in it, such as scenarios/recipes/).
std::filesystem::path source_dir();

/// True in a test program that umockdev-run started (UMOCKDEV_DIR is set).
bool inside_umockdev();

/// What running the current test again under umockdev-run gave.
struct UmockdevRun {
  bool ran = false;   ///< false: umockdev-run is missing or cannot preload here (`why` says)
  std::string why;
  int exit_code = -1; ///< the inner test program's
  std::string log;    ///< its output
};
/// Runs this test program again, filtered to the current test, under `umockdev-run ARGS --`
/// (ARGS shell-quoted by the caller, e.g. "--device 'f.umockdev'"): the inner run checks what the
/// drivers make of the emulated devices (inside_umockdev()), the outer one its exit code.
UmockdevRun run_self_under_umockdev(const std::string& umockdev_args);

/// True in a test program that umockdev-wrapper started (libumockdev-preload in LD_PRELOAD):
/// the test builds its own testbed with libumockdev's API.
bool inside_umockdev_wrapper();

/// Runs this test program again, filtered to the current test, under `umockdev-wrapper` (for
/// tests that drive libumockdev's API: hot-unplug, emulated usbdevfs); same fields as above.
UmockdevRun run_self_under_umockdev_wrapper();

/// Single-quotes `s` for /bin/sh.
std::string shell_quote(const std::string& s);

}  // namespace vasculab::test

/// Skips the current test with a clear message when the real-data file `rel` is absent.
#define VASCULAB_REQUIRE_DATA(rel)                                                              \
  do {                                                                                          \
    if (::vasculab::test::data_dir().empty() ||                                                 \
        !std::filesystem::exists(::vasculab::test::data_dir() / (rel)))                         \
      GTEST_SKIP() << "real test data '" << (rel)                                               \
                   << "' is absent (set VASCULAB_DATA or provide ../shared/data); skipping";    \
  } while (0)

// outside umockdev-wrapper: runs the current test again under it, checks its exit code and
// returns (skipping, saying why, where libumockdev or umockdev-wrapper cannot run). For tests built
// with VASCULAB_HAVE_UMOCKDEV (libumockdev's API linked in); without it they skip.
#ifdef VASCULAB_HAVE_UMOCKDEV
#define VASCULAB_RUN_UNDER_UMOCKDEV_WRAPPER()                                                       \
  do {                                                                                              \
    if (!::vasculab::test::inside_umockdev_wrapper()) {                                             \
      const ::vasculab::test::UmockdevRun run = ::vasculab::test::run_self_under_umockdev_wrapper();\
      if (!run.ran) GTEST_SKIP() << run.why;                                                        \
      EXPECT_EQ(run.exit_code, 0) << run.log;                                                       \
      return;                                                                                       \
    }                                                                                               \
  } while (0)
#else
#define VASCULAB_RUN_UNDER_UMOCKDEV_WRAPPER()                                                       \
  GTEST_SKIP() << "libumockdev's C API is absent (Debian package libumockdev-dev, pkg-config "      \
                  "umockdev-1.0): this test of an emulated device (hot-unplug, usbdevfs) "          \
                  "cannot run"
#endif
