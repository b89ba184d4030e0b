// `hierarchical --mode 2d` on one 512x512 slice (target: under 200 ms per click): a noisy slice
// with three discs, two interior marks and one exterior mark.
#include <benchmark/benchmark.h>

#include <random>

#include "vasculab/modeller/hierarchical.h"

namespace {

using namespace vasculab;

Image<float> noisy_slice(int64_t n) {
  ImageGeometry g;
  g.size = {{n, n, 1}};
  g.spacing_mm = Vec3(0.7, 0.7, 1.0);
  Image<float> img(g);
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 15.0);
  for (int64_t j = 0; j < n; ++j)
    for (int64_t i = 0; i < n; ++i) {
      const Vec3 p(i, j, 0);
      double v = 40.0;
      if ((p - Vec3(n * 0.4, n * 0.45, 0)).norm() < n * 0.06) v = 350.0;
      if ((p - Vec3(n * 0.65, n * 0.5, 0)).norm() < n * 0.03) v = 350.0;
      if ((p - Vec3(n * 0.5, n * 0.75, 0)).norm() < n * 0.08) v = 700.0;
      img.at(i, j, 0) = static_cast<float>(v + noise(rng));
    }
  return img;
}

void BM_Hierarchical2dSlice512(benchmark::State& state) {
  const Image<float> img = noisy_slice(512);
  const auto at = [&](double i, double j) { return img.geometry.index_to_physical(Vec3(i, j, 0)); };
  const std::vector<Mark> marks{{at(512 * 0.4, 512 * 0.45), true, "a"},
                                {at(512 * 0.65, 512 * 0.5), true, "b"},
                                {at(20, 20), false, "c"}};
  for (auto _ : state) {
    Image<uint8_t> m = hierarchical_segment_2d(img, 2, 0, marks);
    benchmark::DoNotOptimize(m.voxels.data());
  }
}
BENCHMARK(BM_Hierarchical2dSlice512)->Unit(benchmark::kMillisecond);

}  // namespace
