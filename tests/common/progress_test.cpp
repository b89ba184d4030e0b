#include "vasculab/common/progress.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <string>

namespace {
std::string run(vasculab::Progress::Style style) {
  std::FILE* f = std::tmpfile();
  {
    vasculab::Progress p(style, f);
    p.begin("stage");
    for (int i = 0; i <= 100; ++i) p.update(i / 100.0);
    p.end();
  }
  std::rewind(f);
  std::string s;
  for (int c; (c = std::fgetc(f)) != EOF;) s += static_cast<char>(c);
  std::fclose(f);
  return s;
}
}  // namespace

TEST(Progress, LinesEveryTenPercent) {
  const std::string s = run(vasculab::Progress::Style::Lines);
  EXPECT_NE(s.find("stage: 0%\n"), std::string::npos);
  EXPECT_NE(s.find("stage: 50%\n"), std::string::npos);
  EXPECT_NE(s.find("stage: 100%\n"), std::string::npos);
  size_t lines = 0;
  for (char c : s) lines += c == '\n';
  EXPECT_EQ(lines, 11u);
}

TEST(Progress, QuietPrintsNothing) { EXPECT_TRUE(run(vasculab::Progress::Style::Quiet).empty()); }

TEST(Progress, BarEndsAtHundredPercent) {
  const std::string s = run(vasculab::Progress::Style::Bar);
  EXPECT_NE(s.find("100%"), std::string::npos);
  EXPECT_EQ(s.back(), '\n');
}
