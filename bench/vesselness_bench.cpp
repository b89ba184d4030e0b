// `segment vesselness` against ITK's own pipeline on the same input, radii and thread count, each
// timed whole: read the CT, filter, write the result.
//   ours: vasculab::vesselness (radii 1:5:1 mm -> 5 scales, Sato, threshold 0, clamp, sum)
//   ITK:  per scale HessianRecursiveGaussianImageFilter + Hessian3DToVesselnessMeasureImageFilter
//         (alpha1 0.5, alpha2 2.0), then the same threshold, clamp and sum, and the same scaling.
// Input: the default phantom CT (200x200x300 at 1 mm, int16), written once to a temporary .mha.
// Threads: 2 for both (VASCULAB_BENCH_THREADS overrides); ITK's through
// MultiThreaderBase::SetGlobalDefaultNumberOfThreads.
#include <benchmark/benchmark.h>
#include <itkHessian3DToVesselnessMeasureImageFilter.h>
#include <itkHessianRecursiveGaussianImageFilter.h>
#include <itkImage.h>
#include <itkMultiThreaderBase.h>

#include <unistd.h>

#include <cstdlib>
#include <filesystem>

#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/modeller/vesselness.h"

namespace {

namespace fs = std::filesystem;
using namespace vasculab;

int bench_threads() {
  const char* t = std::getenv("VASCULAB_BENCH_THREADS");
  return t ? std::max(1, std::atoi(t)) : 2;
}

const fs::path& input_ct() {
  static const fs::path path = [] {
    const fs::path dir = fs::temp_directory_path() / ("vasculab_vesselness_bench_" + std::to_string(::getpid()));
    fs::create_directories(dir);
    const Phantom p = make_phantom(PhantomOptions{});
    write_image(p.ct, dir / "ct.mha");
    std::atexit([] {
      std::error_code ec;
      fs::remove_all(fs::temp_directory_path() / ("vasculab_vesselness_bench_" + std::to_string(::getpid())), ec);
    });
    return dir / "ct.mha";
  }();
  return path;
}

Image<float> read_float(const fs::path& path) {
  return std::get<Image<float>>(convert_pixels(read_image(path), PixelType::Float32));
}

const std::vector<double>& radii_sigmas() {
  static const std::vector<double> s = sigmas_for_radii(1, 5, 1);
  return s;
}

void BM_VesselnessOurs(benchmark::State& state) {
  const fs::path in = input_ct(), out = in.parent_path() / "ours.mha";
  for (auto _ : state) {
    Image<float> im = read_float(in);
    VesselnessOptions o;
    o.sigmas_mm = radii_sigmas();
    o.threads = bench_threads();
    Image<float> v = vesselness(im, o);
    rescale_to_unit(v);
    write_image(v, out);
  }
  state.counters["threads"] = bench_threads();
}

void BM_VesselnessItk(benchmark::State& state) {
  const fs::path in = input_ct(), out = in.parent_path() / "itk.mha";
  itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(bench_threads());
  using I = itk::Image<float, 3>;
  for (auto _ : state) {
    const Image<float> im = read_float(in);
    auto img = I::New();
    I::RegionType region;
    I::SpacingType sp;
    I::PointType org;
    I::DirectionType dir;
    for (unsigned a = 0; a < 3; ++a) {
      region.SetSize(a, static_cast<itk::SizeValueType>(im.geometry.size[a]));
      sp[a] = im.geometry.spacing_mm[a];
      org[a] = im.geometry.origin_mm[a];
      for (unsigned b = 0; b < 3; ++b) dir[a][b] = im.geometry.direction(a, b);
    }
    img->SetRegions(region);
    img->SetSpacing(sp);
    img->SetOrigin(org);
    img->SetDirection(dir);
    img->Allocate();
    std::copy(im.voxels.begin(), im.voxels.end(), img->GetBufferPointer());
    Image<float> sum(im.geometry, 0.0f);
    for (double sigma : radii_sigmas()) {
      auto hessian = itk::HessianRecursiveGaussianImageFilter<I>::New();
      hessian->SetInput(img);
      hessian->SetSigma(sigma);
      auto sato = itk::Hessian3DToVesselnessMeasureImageFilter<float>::New();
      sato->SetInput(hessian->GetOutput());
      sato->SetAlpha1(0.5);
      sato->SetAlpha2(2.0);
      sato->Update();
      // the thesis's threshold (0: keeps all), clamp at 1 and sum
      const float* p = sato->GetOutput()->GetBufferPointer();
      for (size_t n = 0; n < sum.voxels.size(); ++n) sum.voxels[n] += std::min(p[n], 1.0f);
    }
    rescale_to_unit(sum);
    write_image(sum, out);
  }
  state.counters["threads"] = bench_threads();
}

}  // namespace

BENCHMARK(BM_VesselnessOurs)->Unit(benchmark::kSecond)->Iterations(1)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_VesselnessItk)->Unit(benchmark::kSecond)->Iterations(1)->MeasureProcessCPUTime()->UseRealTime();
