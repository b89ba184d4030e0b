// Mask to centreline: the shared VMTK aorta level set (thresholded at 0; target < 1 s) and the
// 1 mm phantom lumen, each end to end (distance map, skeleton, graph, refinement).
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <filesystem>

#include "vasculab/modeller/centreline.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/phantom.h"

namespace {

using namespace vasculab;
namespace fs = std::filesystem;

fs::path data_dir() {
  if (const char* d = std::getenv("VASCULAB_DATA")) return d;
  return fs::path(VASCULAB_SOURCE_DIR) / ".." / "shared" / "data";
}

void BM_CentrelineVmtkAortaMask(benchmark::State& state) {
  const fs::path path = data_dir() / "vmtk-aorta" / "aorta-final-levelset.mha";
  if (!fs::exists(path)) {
    state.SkipWithError("vmtk-aorta/aorta-final-levelset.mha is absent (set VASCULAB_DATA)");
    return;
  }
  const auto level = std::get<Image<float>>(read_image(path));
  Image<uint8_t> mask(level.geometry, 0);
  for (size_t n = 0; n < mask.voxels.size(); ++n) mask.voxels[n] = level.voxels[n] < 0.0f ? 1 : 0;
  size_t branches = 0;
  for (auto _ : state) {
    const Centreline c = centreline_from_mask(mask);
    branches = c.branches.size();
    benchmark::DoNotOptimize(c.nodes.data());
  }
  state.counters["branches"] = static_cast<double>(branches);
  state.counters["voxels"] = static_cast<double>(mask.voxels.size());
}
BENCHMARK(BM_CentrelineVmtkAortaMask)->Unit(benchmark::kMillisecond);

void BM_CentrelinePhantom1mm(benchmark::State& state) {
  PhantomOptions o;
  o.size = {150, 130, 300};
  const Phantom ph = make_phantom(o);
  size_t branches = 0;
  for (auto _ : state) {
    const Centreline c = centreline_from_mask(ph.lumen);
    branches = c.branches.size();
    benchmark::DoNotOptimize(c.nodes.data());
  }
  state.counters["branches"] = static_cast<double>(branches);
}
BENCHMARK(BM_CentrelinePhantom1mm)->Unit(benchmark::kMillisecond);

}  // namespace
