#include "vasculab/common/atomic_file.h"

#include <gtest/gtest.h>

#include <fstream>

#include "test_support.h"
#include "vasculab/common/error.h"

namespace fs = std::filesystem;
using namespace vasculab;

TEST(AtomicFile, LowerExtensionKeepsDoubleExtensions) {
  EXPECT_EQ(lower_extension("a/B.NII.GZ"), ".nii.gz");
  EXPECT_EQ(lower_extension("c.mha"), ".mha");
  EXPECT_EQ(lower_extension("dir.d/noext"), "");
  EXPECT_EQ(lower_extension(".hidden"), "");
  EXPECT_EQ(lower_extension("x.tar.gz"), ".gz");
}

TEST(AtomicFile, NothingAppearsUntilCommit) {
  const fs::path dir = test::scratch_dir();
  const fs::path target = dir / "out.nii.gz";
  {
    AtomicOutput out(target);
    EXPECT_EQ(lower_extension(out.temp_path()), ".nii.gz");
    EXPECT_EQ(out.temp_path().parent_path(), dir);
    std::ofstream(out.temp_path()) << "half";
    EXPECT_FALSE(fs::exists(target));
  }  // not committed: the temporary file is removed and the target never appears
  EXPECT_FALSE(fs::exists(target));
  EXPECT_TRUE(fs::is_empty(dir));
  {
    AtomicOutput out(target);
    std::ofstream(out.temp_path()) << "whole";
    out.commit();
  }
  std::ifstream f(target);
  std::string s;
  f >> s;
  EXPECT_EQ(s, "whole");
}

TEST(AtomicFile, MissingFolderIsAnInputError) {
  const fs::path target = test::scratch_dir() / "no" / "such" / "out.mha";
  try {
    AtomicOutput out(target);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), target.string());
    EXPECT_NE(std::string(e.what()).find("does not exist"), std::string::npos) << e.what();
  }
}

TEST(AtomicFile, CommitWithoutWritingFails) {
  AtomicOutput out(test::scratch_dir() / "x.txt");
  EXPECT_THROW(out.commit(), RuntimeError);
}

TEST(AtomicFile, WriteTextFile) {
  const fs::path p = test::scratch_dir() / "a.json";
  write_text_file(p, "{}\n");
  std::ifstream f(p);
  std::string s((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_EQ(s, "{}\n");
}
