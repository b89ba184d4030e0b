// Fast marching once the speed image exists: one 512x512 axial slice in 2-D (the interactive
// case, target < 100 ms) and the whole 1.5 mm phantom in 3-D, both with the automatic stop.
#include <benchmark/benchmark.h>

#include <cmath>

#include "vasculab/modeller/fastmarch.h"
#include "vasculab/modeller/phantom.h"

namespace {

using namespace vasculab;

struct Case {
  Image<float> speed;
  Vec3 seed;
};

Case make_case(const PhantomOptions& po, double z_mm) {
  const Phantom ph = make_phantom(po);
  const Image<float> ct = std::get<Image<float>>(convert_pixels(ph.ct, PixelType::Float32));
  // the aorta's centre at height z
  Vec3 seed = ph.landmarks.front().position_mm;
  double best = INFINITY;
  for (const auto& n : ph.centreline.nodes)
    if (n.radius_mm > 7.0 && std::abs(n.position_mm.z() - z_mm) < best) {
      best = std::abs(n.position_mm.z() - z_mm);
      seed = n.position_mm;
    }
  Vec3 c = ct.geometry.physical_to_index(seed);
  for (int a = 0; a < 3; ++a) c[a] = std::round(c[a]);
  seed = ct.geometry.index_to_physical(c);
  const Image<float> grad = gradient_magnitude(ct, 1.0);
  const SigmoidEstimate e = estimate_sigmoid(grad, {seed});
  return {sigmoid_speed(grad, e.alpha, e.beta), seed};
}

/// 2-D: one 512x512 axial slice at 0.7 mm through the abdominal aorta, automatic stop
void BM_FastMarch2dSlice512(benchmark::State& state) {
  PhantomOptions po;
  po.size = {512, 512, 8};
  po.spacing_mm = Vec3(0.7, 0.7, 1.0);
  static const Case c = make_case(po, 0.0);
  FastMarchOptions o;
  o.region.axis = 2;
  o.region.index = std::llround(c.speed.geometry.physical_to_index(c.seed).z());
  int64_t voxels = 0;
  for (auto _ : state) {
    const FastMarchResult r = fast_march(c.speed, {c.seed}, o);
    voxels = r.stop.volume_voxels;
    benchmark::DoNotOptimize(r.mask.voxels.data());
  }
  state.counters["mask_voxels"] = static_cast<double>(voxels);
}

/// worst case: the same slice marched to the end (every one of the 262,144 voxels), no stop rule
void BM_FastMarch2dSlice512Whole(benchmark::State& state) {
  PhantomOptions po;
  po.size = {512, 512, 8};
  po.spacing_mm = Vec3(0.7, 0.7, 1.0);
  static const Case c = make_case(po, 0.0);
  const MarchRegion region{2, std::llround(c.speed.geometry.physical_to_index(c.seed).z())};
  for (auto _ : state) {
    const Image<float> t = arrival_times(c.speed, {c.seed}, region);
    benchmark::DoNotOptimize(t.voxels.data());
  }
}

/// 3-D: the whole aorto-iliac phantom at 1.5 mm (134x134x200), seeded at the aortic inlet
void BM_FastMarch3dPhantom15(benchmark::State& state) {
  PhantomOptions po;
  po.size = {134, 134, 200};
  po.spacing_mm = Vec3(1.5, 1.5, 1.5);
  static const Case c = make_case(po, 136.0);
  int64_t voxels = 0;
  for (auto _ : state) {
    const FastMarchResult r = fast_march(c.speed, {c.seed});
    voxels = r.stop.volume_voxels;
    benchmark::DoNotOptimize(r.mask.voxels.data());
  }
  state.counters["mask_voxels"] = static_cast<double>(voxels);
}

}  // namespace

BENCHMARK(BM_FastMarch2dSlice512)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FastMarch2dSlice512Whole)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FastMarch3dPhantom15)->Unit(benchmark::kMillisecond)->Iterations(3);
