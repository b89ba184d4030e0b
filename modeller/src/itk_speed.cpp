// ITK bridge for the fast-marching speed image: curvature-anisotropic diffusion and the gradient
// magnitude by recursive Gaussian (declared in fastmarch.h).
// ITK 5.2's 2-D neighbourhood operators trip gcc 12's -Warray-bounds (a false positive in itkSize.h)
#pragma GCC diagnostic ignored "-Warray-bounds"
#include <itkCommand.h>
#include <itkCurvatureAnisotropicDiffusionImageFilter.h>
#include <itkGradientMagnitudeRecursiveGaussianImageFilter.h>
#include <itkImage.h>
#include <itkImportImageFilter.h>

#include <cmath>
#include <sstream>

#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"
#include "vasculab/modeller/fastmarch.h"

namespace vasculab {

namespace {

template <unsigned D>
using FloatImage = itk::Image<float, D>;

// copies one volume (D = 3) or one slice across `thin` (D = 2) into an ITK image
template <unsigned D>
typename FloatImage<D>::Pointer to_itk(const Image<float>& in, int thin, int64_t slice) {
  const ImageGeometry& g = in.geometry;
  auto out = FloatImage<D>::New();
  typename FloatImage<D>::RegionType region;
  typename FloatImage<D>::SpacingType spacing;
  int axes[3] = {0, 1, 2};
  if (D == 2) {
    int n = 0;
    for (int a = 0; a < 3; ++a)
      if (a != thin) axes[n++] = a;
  }
  for (unsigned d = 0; d < D; ++d) {
    region.SetSize(d, static_cast<itk::SizeValueType>(g.size[axes[d]]));
    spacing[d] = g.spacing_mm[axes[d]];
  }
  out->SetRegions(region);
  out->SetSpacing(spacing);  // direction and origin do not matter to these filters
  out->Allocate();
  float* dst = out->GetBufferPointer();
  if constexpr (D == 3) {
    std::copy(in.voxels.begin(), in.voxels.end(), dst);
  } else {
    const int64_t n0 = g.size[axes[0]], n1 = g.size[axes[1]];
    for (int64_t b = 0; b < n1; ++b)
      for (int64_t a = 0; a < n0; ++a) {
        int64_t ijk[3];
        ijk[thin] = slice;
        ijk[axes[0]] = a;
        ijk[axes[1]] = b;
        dst[a + n0 * b] = in.voxels[g.offset(ijk[0], ijk[1], ijk[2])];
      }
  }
  return out;
}

template <unsigned D>
void from_itk(const FloatImage<D>& in, Image<float>& out, int thin, int64_t slice) {
  const ImageGeometry& g = out.geometry;
  const float* src = in.GetBufferPointer();
  if constexpr (D == 3) {
    std::copy(src, src + out.voxels.size(), out.voxels.begin());
    (void)thin;
    (void)slice;
    return;
  }
  int axes[2], n = 0;
  for (int a = 0; a < 3; ++a)
    if (a != thin) axes[n++] = a;
  const int64_t n0 = g.size[axes[0]], n1 = g.size[axes[1]];
  for (int64_t b = 0; b < n1; ++b)
    for (int64_t a = 0; a < n0; ++a) {
      int64_t ijk[3];
      ijk[thin] = slice;
      ijk[axes[0]] = a;
      ijk[axes[1]] = b;
      out.voxels[g.offset(ijk[0], ijk[1], ijk[2])] = src[a + n0 * b];
    }
}

// forwards ITK progress events to our reporter
void watch(itk::ProcessObject* filter, Progress* progress, double base, double share) {
  if (!progress) return;
  auto cmd = itk::CStyleCommand::New();
  struct Ctx {
    Progress* p;
    double base, share;
  };
  static thread_local Ctx ctx;
  ctx = {progress, base, share};
  cmd->SetClientData(&ctx);
  cmd->SetConstCallback([](const itk::Object* o, const itk::EventObject&, void* data) {
    const auto* c = static_cast<const Ctx*>(data);
    c->p->update(c->base + c->share * static_cast<const itk::ProcessObject*>(o)->GetProgress());
  });
  filter->AddObserver(itk::ProgressEvent(), cmd);
}

// the axis thinner than 4 voxels (-1: none); InputError when two are
int thin_axis(const ImageGeometry& g) {
  int thin = -1, count = 0;
  for (int a = 0; a < 3; ++a)
    if (g.size[a] < 4) {
      thin = a;
      ++count;
    }
  if (count > 1) {
    std::ostringstream m;
    m << "the image is " << g.size[0] << "x" << g.size[1] << "x" << g.size[2]
      << " voxels; the gradient needs at least 4 voxels along two axes";
    throw InputError("image", m.str());
  }
  return thin;
}

template <unsigned D, class Run>
void per_slice(const Image<float>& in, Image<float>& out, int thin, Progress* progress, Run run) {
  if constexpr (D == 3) {
    auto img = to_itk<3>(in, -1, 0);
    auto res = run(img, 0.0, 1.0);
    from_itk<3>(*res, out, -1, 0);
  } else {
    const int64_t n = in.geometry.size[thin];
    for (int64_t s = 0; s < n; ++s) {
      auto img = to_itk<2>(in, thin, s);
      auto res = run(img, static_cast<double>(s) / static_cast<double>(n), 1.0 / static_cast<double>(n));
      from_itk<2>(*res, out, thin, s);
    }
  }
  (void)progress;
}

template <unsigned D>
void gradient_impl(const Image<float>& in, Image<float>& out, double sigma, int thin, Progress* progress) {
  per_slice<D>(in, out, thin, progress, [&](typename FloatImage<D>::Pointer img, double base, double share) {
    using F = itk::GradientMagnitudeRecursiveGaussianImageFilter<FloatImage<D>, FloatImage<D>>;
    auto f = F::New();
    f->SetInput(img);
    f->SetSigma(sigma);
    f->SetNormalizeAcrossScale(false);
    watch(f, progress, base, share);
    f->Update();
    typename FloatImage<D>::Pointer r = f->GetOutput();
    r->DisconnectPipeline();
    return r;
  });
}

template <unsigned D>
void smooth_impl(const Image<float>& in, Image<float>& out, int iterations, double conductance, int thin,
                 Progress* progress) {
  double hmin = INFINITY;
  for (int a = 0; a < 3; ++a)
    if (a != thin) hmin = std::min(hmin, in.geometry.spacing_mm[a]);
  const double step = hmin / std::pow(2.0, static_cast<double>(D) + 1.0);
  per_slice<D>(in, out, thin, progress, [&](typename FloatImage<D>::Pointer img, double base, double share) {
    using F = itk::CurvatureAnisotropicDiffusionImageFilter<FloatImage<D>, FloatImage<D>>;
    auto f = F::New();
    f->SetInput(img);
    f->SetNumberOfIterations(static_cast<unsigned>(iterations));
    f->SetConductanceParameter(conductance);
    f->SetTimeStep(step);
    watch(f, progress, base, share);
    f->Update();
    typename FloatImage<D>::Pointer r = f->GetOutput();
    r->DisconnectPipeline();
    return r;
  });
}

}  // namespace

Image<float> gradient_magnitude(const Image<float>& image, double sigma_mm, Progress* progress) {
  if (!(sigma_mm > 0.0) || !std::isfinite(sigma_mm))
    throw InputError("--sigma", "sigma must be a finite number > 0 mm; got " + std::to_string(sigma_mm));
  const int thin = thin_axis(image.geometry);
  Image<float> out(image.geometry);
  if (progress) progress->begin("gradient magnitude");
  try {
    if (thin < 0)
      gradient_impl<3>(image, out, sigma_mm, thin, progress);
    else
      gradient_impl<2>(image, out, sigma_mm, thin, progress);
  } catch (const itk::ExceptionObject& e) {
    throw RuntimeError(std::string("gradient magnitude: ") + e.GetDescription());
  }
  if (progress) progress->end();
  return out;
}

Image<float> curvature_anisotropic_smooth(const Image<float>& image, int iterations, double conductance,
                                          Progress* progress) {
  if (iterations < 1)
    throw InputError("--smooth-iterations", "needs at least 1 iteration; got " + std::to_string(iterations));
  if (!(conductance > 0.0) || !std::isfinite(conductance))
    throw InputError("--smooth-conductance", "conductance must be a finite number > 0; got " +
                                                 std::to_string(conductance));
  const int thin = thin_axis(image.geometry);
  Image<float> out(image.geometry);
  if (progress) progress->begin("curvature-anisotropic smoothing");
  try {
    if (thin < 0)
      smooth_impl<3>(image, out, iterations, conductance, thin, progress);
    else
      smooth_impl<2>(image, out, iterations, conductance, thin, progress);
  } catch (const itk::ExceptionObject& e) {
    throw RuntimeError(std::string("curvature-anisotropic smoothing: ") + e.GetDescription());
  }
  if (progress) progress->end();
  return out;
}

}  // namespace vasculab
