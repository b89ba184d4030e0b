// Reading a 512x512x600 int16 DICOM series must peak at no more than twice the voxel data. The
// series is written here with ITK's GDCM writer (independently of our reader), then read by the
// `vasculab` program in a child process whose peak resident memory is measured.
#include <gtest/gtest.h>
#include <itkGDCMImageIO.h>
#include <itkImage.h>
#include <itkImageFileWriter.h>
#include <itkMetaDataObject.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <nlohmann/json.hpp>

#include "test_support.h"

namespace fs = std::filesystem;

namespace {

constexpr int kCols = 512, kRows = 512, kSlices = 600;

void write_series(const fs::path& dir) {
  using I = itk::Image<int16_t, 3>;
  auto io = itk::GDCMImageIO::New();
  io->KeepOriginalUIDOn();
  for (int k = 0; k < kSlices; ++k) {
    auto im = I::New();
    I::RegionType region;
    region.SetSize({kCols, kRows, 1});
    im->SetRegions(region);
    I::SpacingType spacing;
    spacing[0] = 0.7;
    spacing[1] = 0.7;
    spacing[2] = 1.0;
    im->SetSpacing(spacing);
    // slices written in scrambled order: names do not follow position
    const int pos = (k * 7) % kSlices;
    I::PointType origin;
    origin[0] = -179.0;
    origin[1] = -179.0;
    origin[2] = -300.0 + pos;
    im->SetOrigin(origin);
    im->Allocate();
    int16_t* p = im->GetBufferPointer();
    for (int n = 0; n < kCols * kRows; ++n) p[n] = static_cast<int16_t>((n + pos) % 3000 - 1000);
    auto& dict = im->GetMetaDataDictionary();
    itk::EncapsulateMetaData<std::string>(dict, "0008|0060", "CT");
    itk::EncapsulateMetaData<std::string>(dict, "0020|000e", "1.2.826.0.1.3680043.2.1125.1.600");
    itk::EncapsulateMetaData<std::string>(dict, "0020|000d", "1.2.826.0.1.3680043.2.1125.1.601");
    itk::EncapsulateMetaData<std::string>(dict, "0008|0018",
                                          "1.2.826.0.1.3680043.2.1125.1.602." + std::to_string(k + 1));
    itk::EncapsulateMetaData<std::string>(dict, "0020|0013", std::to_string(k + 1));
    auto w = itk::ImageFileWriter<I>::New();
    w->SetImageIO(io);
    w->SetInput(im);
    w->SetFileName((dir / ("IM" + std::to_string(k))).string());
    w->Update();
  }
}

}  // namespace

TEST(DicomMemory, LargeSeriesPeaksBelowTwiceTheVoxelData) {
#ifdef VASCULAB_SANITIZED
  GTEST_SKIP() << "peak memory is not meaningful under a sanitizer (shadow memory); run it in a plain build";
#endif
  const fs::path dir = vasculab::test::scratch_dir() / "series";
  fs::create_directories(dir);
  write_series(dir);
  const std::string out = (dir.parent_path() / "info.json").string();
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    if (!freopen(out.c_str(), "w", stdout)) _exit(99);
    execl(VASCULAB_BIN_PATH, "vasculab", "info", dir.c_str(), "--json", "--quiet", static_cast<char*>(nullptr));
    _exit(98);
  }
  int status = 0;
  struct rusage usage {};
  ASSERT_EQ(wait4(child, &status, 0, &usage), child);
  ASSERT_TRUE(WIFEXITED(status));
  ASSERT_EQ(WEXITSTATUS(status), 0);
  const double voxel_bytes = 2.0 * kCols * kRows * kSlices;
  const double peak_bytes = static_cast<double>(usage.ru_maxrss) * 1024.0;  // ru_maxrss is in KiB
  RecordProperty("peak_over_voxel_data", std::to_string(peak_bytes / voxel_bytes));
  std::printf("peak RSS %.0f MiB for %.0f MiB of voxels (%.2fx)\n", peak_bytes / 1048576, voxel_bytes / 1048576,
              peak_bytes / voxel_bytes);
  EXPECT_LE(peak_bytes, 2.0 * voxel_bytes);
  std::FILE* f = std::fopen(out.c_str(), "r");
  ASSERT_NE(f, nullptr);
  const auto j = nlohmann::json::parse(f);
  std::fclose(f);
  EXPECT_EQ(j["dimensions"], nlohmann::json::parse("[512,512,600]"));
  EXPECT_NEAR(j["spacing_mm"][2].get<double>(), 1.0, 1e-6);
  EXPECT_NEAR(j["origin_mm"][2].get<double>(), -300.0, 1e-6);
}
