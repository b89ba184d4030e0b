// Preprocessing on the default phantom grid (200x200x300 at 1 mm, 12 M voxels), in memory (no I/O):
// ball morphology through the exact distance transform, resampling, and mask comparison.
#include <benchmark/benchmark.h>

#include "vasculab/modeller/compare.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/modeller/preprocess.h"

namespace {

using namespace vasculab;

const Phantom& phantom() {
  static const Phantom p = make_phantom(PhantomOptions{});
  return p;
}

void morph_bench(benchmark::State& state, MorphOp op, double radius_mm) {
  const Image<uint8_t>& lumen = phantom().lumen;
  MorphOptions o;
  o.op = op;
  o.radius_mm = radius_mm;
  for (auto _ : state) {
    Image<uint8_t> out = morph(lumen, o);
    benchmark::DoNotOptimize(out.voxels.data());
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations() * lumen.voxels.size()));
}

/// dilation of the lumen mask by a 3 mm ball (one distance transform)
void BM_DilateLumen3mm(benchmark::State& state) { morph_bench(state, MorphOp::Dilate, 3.0); }
/// closing by 3 mm (two distance transforms)
void BM_CloseLumen3mm(benchmark::State& state) { morph_bench(state, MorphOp::Close, 3.0); }
/// 3-D hole filling of the lumen mask
void BM_FillHolesLumen(benchmark::State& state) { morph_bench(state, MorphOp::FillHoles, 1.0); }

void resample_bench(benchmark::State& state, Interpolation interp) {
  const AnyImage ct = phantom().ct;
  ResampleOptions o;
  o.spacing_mm = Vec3(0.7, 0.7, 0.7);  // 286x286x429: 35 M voxels out
  o.interpolation = interp;
  for (auto _ : state) {
    AnyImage out = resample(ct, o);
    benchmark::DoNotOptimize(&out);
  }
}

/// int16 CT from 1 mm to 0.7 mm
void BM_ResampleCtLinear(benchmark::State& state) { resample_bench(state, Interpolation::Linear); }
void BM_ResampleCtBSpline(benchmark::State& state) { resample_bench(state, Interpolation::BSpline); }

/// dice, jaccard and surface distances of the lumen against its 2 mm dilation
void BM_CompareLumenWithDilation(benchmark::State& state) {
  const Image<uint8_t>& lumen = phantom().lumen;
  MorphOptions o;
  o.radius_mm = 2.0;
  const Image<uint8_t> grown = morph(lumen, o);
  for (auto _ : state) {
    CompareResult r = compare_masks(lumen, grown);
    benchmark::DoNotOptimize(r.hausdorff_mm);
  }
}

}  // namespace

BENCHMARK(BM_DilateLumen3mm)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_CloseLumen3mm)->Unit(benchmark::kMillisecond)->Iterations(2);
BENCHMARK(BM_FillHolesLumen)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_ResampleCtLinear)->Unit(benchmark::kMillisecond)->Iterations(2);
BENCHMARK(BM_ResampleCtBSpline)->Unit(benchmark::kMillisecond)->Iterations(2);
BENCHMARK(BM_CompareLumenWithDilation)->Unit(benchmark::kMillisecond)->Iterations(2);
