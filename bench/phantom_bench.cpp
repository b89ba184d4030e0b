// Phantom generation time: the default grid (what tests and the demo use) and a large one.
#include <benchmark/benchmark.h>

#include "vasculab/modeller/phantom.h"

namespace {

using vasculab::PhantomOptions;

void run(benchmark::State& state, const PhantomOptions& options) {
  size_t voxels = 0;
  for (auto _ : state) {
    vasculab::Phantom p = vasculab::make_phantom(options);
    voxels = p.ct.voxels.size();
    benchmark::DoNotOptimize(p.ct.voxels.data());
  }
  state.counters["voxels"] = static_cast<double>(voxels);
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(voxels));
}

/// default options: aorto-iliac, 200x200x300 at 1 mm
void BM_PhantomDefault(benchmark::State& state) { run(state, PhantomOptions{}); }

/// the arch anatomy on the default grid
void BM_PhantomArch(benchmark::State& state) {
  PhantomOptions o;
  o.anatomy = "arch";
  run(state, o);
}

/// 512x512x600 at 1 mm: the same body in a wider field (~157 M voxels, ~0.5 GB of output)
void BM_PhantomLarge(benchmark::State& state) {
  PhantomOptions o;
  o.size = {512, 512, 600};
  run(state, o);
}

}  // namespace

BENCHMARK(BM_PhantomDefault)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_PhantomArch)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_PhantomLarge)->Unit(benchmark::kMillisecond)->Iterations(1);
