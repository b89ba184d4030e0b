// A 512x512x600 phantom mask goes to a centreline in one piece (no splitting, as the thesis had to)
// under 4 GB of peak resident memory, measured on the `vasculab` program in a child process.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>

#include "test_support.h"
#include "vasculab/modeller/centreline_io.h"
#include "vasculab/modeller/centreline_tools.h"

namespace fs = std::filesystem;

TEST(CentrelineMemory, FullSizeMaskInOnePieceUnderFourGigabytes) {
#ifdef VASCULAB_SANITIZED
  GTEST_SKIP() << "peak memory is not meaningful under a sanitizer (shadow memory); run it in a plain build";
#endif
  const fs::path dir = vasculab::test::scratch_dir();
  const auto ph = vasculab::test::run_vasculab("phantom -q --out " + vasculab::test::shell_quote((dir / "ph").string()) +
                                               " --size 512,512,600 --spacing 0.5");
  ASSERT_EQ(ph.exit_code, 0) << ph.err;
  fs::remove(dir / "ph" / "ct.mha");  // 300 MB not needed
  const std::string mask = (dir / "ph" / "lumen.mha").string(), out = (dir / "c.vtp").string();
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    execl(VASCULAB_BIN_PATH, "vasculab", "centreline", "-q", "-i", mask.c_str(), "-o", out.c_str(),
          static_cast<char*>(nullptr));
    _exit(98);
  }
  int status = 0;
  struct rusage usage {};
  ASSERT_EQ(wait4(child, &status, 0, &usage), child);
  ASSERT_TRUE(WIFEXITED(status));
  ASSERT_EQ(WEXITSTATUS(status), 0);
  const double peak_gib = static_cast<double>(usage.ru_maxrss) / (1024.0 * 1024.0);  // ru_maxrss is KiB
  RecordProperty("peak_rss_gib", std::to_string(peak_gib));
  std::printf("centreline of a 512x512x600 mask: peak RSS %.2f GiB\n", peak_gib);
  EXPECT_LT(peak_gib, 4.0 * 1e9 / (1024.0 * 1024.0 * 1024.0));
  // one piece: the phantom's topology, not fragments
  const auto c = vasculab::read_centreline_file(out);
  const auto truth = vasculab::read_centreline_file(dir / "ph" / "centreline.vtp");
  EXPECT_EQ(vasculab::summarize_centreline(c).parts, 1u);
  EXPECT_EQ(vasculab::summarize_centreline(c).branches, vasculab::summarize_centreline(truth).branches);
}
