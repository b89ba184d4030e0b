// Image read/write throughput for each writable format, on a 256^3 int16 volume.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <unistd.h>

#include "vasculab/modeller/image_io.h"

namespace fs = std::filesystem;
using namespace vasculab;

namespace {

const Image<int16_t>& volume() {
  static const Image<int16_t> im = [] {
    ImageGeometry g;
    g.size = {256, 256, 256};
    g.spacing_mm = Vec3(0.8, 0.8, 1.0);
    Image<int16_t> v(g);
    for (size_t n = 0; n < v.voxels.size(); ++n) v.voxels[n] = static_cast<int16_t>((n * 2654435761u >> 20) % 2000 - 1000);
    return v;
  }();
  return im;
}

fs::path bench_file(const std::string& ext) {
  return fs::temp_directory_path() / ("vasculab-bench-" + std::to_string(getpid()) + ext);
}

void BM_WriteImage(benchmark::State& state, std::string ext) {
  const fs::path p = bench_file(ext);
  for (auto _ : state) write_image(volume(), p);
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) * volume().voxels.size() * 2);
  fs::remove(p);
}

void BM_ReadImage(benchmark::State& state, std::string ext) {
  const fs::path p = bench_file(ext);
  write_image(volume(), p);
  for (auto _ : state) benchmark::DoNotOptimize(read_image(p));
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) * volume().voxels.size() * 2);
  fs::remove(p);
}

}  // namespace

BENCHMARK_CAPTURE(BM_WriteImage, mha, std::string(".mha"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_WriteImage, nii_gz, std::string(".nii.gz"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_WriteImage, vti, std::string(".vti"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ReadImage, mha, std::string(".mha"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ReadImage, nii_gz, std::string(".nii.gz"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ReadImage, vti, std::string(".vti"))->Unit(benchmark::kMillisecond);
