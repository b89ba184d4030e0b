#include "test_support.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <sstream>

namespace fs = std::filesystem;

namespace vasculab::test {

fs::path data_dir() {
  if (const char* env = std::getenv("VASCULAB_DATA"); env && *env) {
    return fs::is_directory(env) ? fs::path(env) : fs::path();
  }
  const fs::path def = VASCULAB_DEFAULT_DATA;
  return fs::is_directory(def) ? def : fs::path();
}

namespace {
struct ScratchRoot {
  fs::path root;
  ScratchRoot() {
    std::string tmpl = (fs::temp_directory_path() / "vasculab-test-XXXXXX").string();
    if (!mkdtemp(tmpl.data())) std::abort();
    root = tmpl;
  }
  ~ScratchRoot() {
    std::error_code ec;
    if (!std::getenv("VASCULAB_KEEP_SCRATCH")) fs::remove_all(root, ec);
  }
};
ScratchRoot& scratch_root() {
  static ScratchRoot r;
  return r;
}
std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}
}  // namespace

fs::path scratch_dir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "global";
  for (char& c : name)
    if (c == '/') c = '_';
  const fs::path dir = scratch_root().root / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

bool inside_umockdev() { return std::getenv("UMOCKDEV_DIR") != nullptr; }

bool inside_umockdev_wrapper() {
  const char* preload = std::getenv("LD_PRELOAD");
  return preload != nullptr && std::string(preload).find("libumockdev-preload") != std::string::npos;
}

namespace {
// runs this test program, filtered to the current test, after `launcher` (e.g. "umockdev-run
// ARGS --"), which must be the installed program `tool`
UmockdevRun run_self_after(const std::string& tool, const std::string& launcher) {
  UmockdevRun r;
  if (std::system(("command -v " + tool + " >/dev/null 2>&1").c_str()) != 0) {
    r.why = tool + " is not installed (Debian package umockdev)";
    return r;
  }
  char self[4096] = {0};
  if (readlink("/proc/self/exe", self, sizeof(self) - 1) <= 0) {
    r.why = "cannot find this test program (/proc/self/exe)";
    return r;
  }
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const fs::path log = scratch_root().root / (std::string(info->test_suite_name()) + "." + info->name() + ".umockdev.log");
  const std::string command = launcher + " " + shell_quote(self) + " --gtest_filter=" + info->test_suite_name() +
                              "." + info->name() + " > " + shell_quote(log.string()) + " 2>&1";
  const int rc = std::system(command.c_str());
  std::stringstream text;
  text << std::ifstream(log).rdbuf();
  r.log = text.str();
  if (rc != 0 && (r.log.find("does not come first") != std::string::npos || r.log.find("umockdev") == 0)) {
    r.why = "umockdev cannot preload here (a sanitizer build?): " + r.log;
    return r;
  }
  r.ran = true;
  r.exit_code = rc;
  return r;
}
}  // namespace

UmockdevRun run_self_under_umockdev(const std::string& umockdev_args) {
  return run_self_after("umockdev-run", "umockdev-run " + umockdev_args + " --");
}

UmockdevRun run_self_under_umockdev_wrapper() { return run_self_after("umockdev-wrapper", "umockdev-wrapper"); }

std::string shell_quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += (c == '\'') ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

CommandResult run_vasculab(const std::string& args) {
  const fs::path dir = scratch_root().root;
  static int counter = 0;
  const fs::path out = dir / ("cmd" + std::to_string(++counter) + ".out");
  const fs::path err = dir / ("cmd" + std::to_string(counter) + ".err");
  const std::string cmd = shell_quote(VASCULAB_BIN) + " " + args + " >" + shell_quote(out.string()) + " 2>" +
                          shell_quote(err.string()) + " </dev/null";
  const int status = std::system(cmd.c_str());
  CommandResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

std::filesystem::path vasculab_binary() { return VASCULAB_BIN; }

std::filesystem::path source_dir() { return VASCULAB_SOURCE; }

}  // namespace vasculab::test
