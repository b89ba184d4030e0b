// Skeletal points of the default phantom's lumen (200x200x300 at 1 mm, 12 M voxels), in memory:
// the distance map alone, the whole skeletonisation, and the spheres drawn back.
#include <benchmark/benchmark.h>

#include "vasculab/modeller/phantom.h"
#include "vasculab/modeller/reconstruct.h"
#include "vasculab/modeller/skeleton.h"

namespace {

using namespace vasculab;

const Phantom& phantom() {
  static const Phantom p = [] {
    PhantomOptions o;
    o.noise_hu = 0;
    return make_phantom(o);
  }();
  return p;
}

/// exact distance map (mm) of the lumen; items = voxels
void BM_DistanceMapLumen(benchmark::State& state) {
  const Image<uint8_t>& lumen = phantom().lumen;
  for (auto _ : state) {
    Image<float> d = distance_map_mm(lumen);
    benchmark::DoNotOptimize(d.voxels.data());
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations() * lumen.voxels.size()));
}

/// skeletal points of the lumen (distance map + local-maximum scan), thinness from the argument
/// in tenths of a mm; items = voxels, counter `points` = skeletal points found
void BM_SkeletalPointsLumen(benchmark::State& state) {
  const Image<uint8_t>& lumen = phantom().lumen;
  SkeletonOptions o;
  o.thinness_mm = static_cast<double>(state.range(0)) / 10.0;
  size_t points = 0;
  for (auto _ : state) {
    SkeletalPoints sp = skeletal_points(lumen, o);
    points = sp.points_mm.size();
    benchmark::DoNotOptimize(sp.points_mm.data());
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations() * lumen.voxels.size()));
  state.counters["points"] = static_cast<double>(points);
  state.counters["points_per_s"] =
      benchmark::Counter(static_cast<double>(points) * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

/// the thick skeleton's spheres drawn back on the lumen's grid; items = spheres
void BM_DrawSkeletonSpheres(benchmark::State& state) {
  const Image<uint8_t>& lumen = phantom().lumen;
  static const SkeletalPoints sp = skeletal_points(lumen);
  for (auto _ : state) {
    Image<uint8_t> m = draw_spheres(lumen.geometry, sp.points_mm, sp.radius_mm);
    benchmark::DoNotOptimize(m.voxels.data());
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations() * sp.points_mm.size()));
}

/// the ground-truth centreline's round cones on the lumen's grid; items = edges
void BM_DrawCentrelineTubes(benchmark::State& state) {
  const Phantom& p = phantom();
  for (auto _ : state) {
    Image<uint8_t> m = draw_centreline_tubes(p.lumen.geometry, p.centreline);
    benchmark::DoNotOptimize(m.voxels.data());
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations() * p.centreline.edges.size()));
}

}  // namespace

BENCHMARK(BM_DistanceMapLumen)->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();
BENCHMARK(BM_SkeletalPointsLumen)->Arg(0)->Arg(5)->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();
BENCHMARK(BM_DrawSkeletonSpheres)->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();
BENCHMARK(BM_DrawCentrelineTubes)->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();
