// vesselness.cpp against ITK's own pipeline (HessianRecursiveGaussianImageFilter +
// Hessian3DToVesselnessMeasureImageFilter, called here as an independent reference), against the
// analytic response of a solid tube, and on the phantom's ground truth.
#include <gtest/gtest.h>
#include <itkHessian3DToVesselnessMeasureImageFilter.h>
#include <itkHessianRecursiveGaussianImageFilter.h>
#include <itkImage.h>
#include <itkMultiThreaderBase.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>

#include "vasculab/common/error.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/modeller/vesselness.h"

using namespace vasculab;

namespace {

// ITK's raw Sato measure at one scale
Image<float> itk_sato(const Image<float>& im, double sigma, bool normalize) {
  using I = itk::Image<float, 3>;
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
  auto hessian = itk::HessianRecursiveGaussianImageFilter<I>::New();
  hessian->SetInput(img);
  hessian->SetSigma(sigma);
  hessian->SetNormalizeAcrossScale(normalize);
  auto sato = itk::Hessian3DToVesselnessMeasureImageFilter<float>::New();
  sato->SetInput(hessian->GetOutput());
  sato->SetAlpha1(0.5);
  sato->SetAlpha2(2.0);
  sato->Update();
  Image<float> out(im.geometry);
  const float* p = sato->GetOutput()->GetBufferPointer();
  std::copy(p, p + out.voxels.size(), out.voxels.begin());
  return out;
}

double pearson(const std::vector<float>& a, const std::vector<float>& b) {
  double ma = 0, mb = 0;
  for (size_t n = 0; n < a.size(); ++n) ma += a[n], mb += b[n];
  ma /= static_cast<double>(a.size()), mb /= static_cast<double>(b.size());
  double sab = 0, saa = 0, sbb = 0;
  for (size_t n = 0; n < a.size(); ++n) {
    const double da = a[n] - ma, db = b[n] - mb;
    sab += da * db, saa += da * da, sbb += db * db;
  }
  return sab / std::sqrt(saa * sbb);
}

Image<float> to_float_image(const Image<int16_t>& ct) {
  Image<float> f(ct.geometry);
  for (size_t n = 0; n < f.voxels.size(); ++n) f.voxels[n] = ct.voxels[n];
  return f;
}

// a phantom sub-volume around the aorta and the vertebra, anisotropic spacing
const Phantom& small_phantom() {
  static const Phantom p = [] {
    PhantomOptions o;
    o.size = {60, 70, 50};
    o.spacing_mm = Vec3(1.2, 1.0, 1.6);
    return make_phantom(o);
  }();
  return p;
}

// a bright solid cylinder of radius r (mm) and contrast h along index axis `axis`, through the
// grid's centre, with exact partial-volume coverage by 4x4 supersampling in the cross-section
Image<float> tube(const ImageGeometry& g, int axis, double r, double h, double background) {
  Image<float> im(g, static_cast<float>(background));
  const int u = (axis + 1) % 3, v = (axis + 2) % 3;
  const double cu = 0.5 * static_cast<double>(g.size[u] - 1) * g.spacing_mm[u];
  const double cv = 0.5 * static_cast<double>(g.size[v] - 1) * g.spacing_mm[v];
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const int64_t idx[3] = {i, j, k};
        int inside = 0;
        for (int a = 0; a < 4; ++a)
          for (int b = 0; b < 4; ++b) {
            const double pu = (static_cast<double>(idx[u]) + (a + 0.5) / 4 - 0.5) * g.spacing_mm[u] - cu;
            const double pv = (static_cast<double>(idx[v]) + (b + 0.5) / 4 - 0.5) * g.spacing_mm[v] - cv;
            inside += pu * pu + pv * pv <= r * r;
          }
        im.at(i, j, k) = static_cast<float>(background + h * inside / 16.0);
      }
  return im;
}

ImageGeometry grid(int64_t nx, int64_t ny, int64_t nz, const Vec3& spacing) {
  ImageGeometry g;
  g.size = {nx, ny, nz};
  g.spacing_mm = spacing;
  return g;
}

}  // namespace

TEST(Vesselness, MatchesItkAtOneScaleOnThePhantom) {
  itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(2);
  const Image<float> ct = to_float_image(small_phantom().ct);
  for (double sigma : {1.5, 3.0}) {
    VesselnessOptions o;
    o.sigmas_mm = {sigma};
    o.threshold = 0;
    o.clamp = false;
    const Image<float> ours = vesselness(ct, o);
    const Image<float> ref = itk_sato(ct, sigma, false);
    const double r = pearson(ours.voxels, ref.voxels);
    EXPECT_GE(r, 0.999) << "sigma " << sigma;
    // and voxel by voxel, relative to the largest response
    float mx = 0, diff = 0;
    for (size_t n = 0; n < ref.voxels.size(); ++n) {
      mx = std::max(mx, ref.voxels[n]);
      diff = std::max(diff, std::abs(ref.voxels[n] - ours.voxels[n]));
    }
    EXPECT_GT(mx, 0.1f);
    EXPECT_LT(diff, 1e-3f * mx) << "sigma " << sigma << " max " << mx;
    std::printf("sigma %.1f mm: Pearson r with ITK %.8f, max |diff| %.3g of max %.3g\n", sigma, r, diff, mx);
  }
}

TEST(Vesselness, NormalizeAcrossScaleMatchesItk) {
  const Image<float> ct = to_float_image(small_phantom().ct);
  VesselnessOptions o;
  o.sigmas_mm = {2.5};
  o.clamp = false;
  o.normalize_scale = true;
  const Image<float> ours = vesselness(ct, o);
  const Image<float> ref = itk_sato(ct, 2.5, true);
  EXPECT_GE(pearson(ours.voxels, ref.voxels), 0.999);
}

TEST(Vesselness, ResultDoesNotDependOnThreadCount) {
  const Image<float> ct = to_float_image(small_phantom().ct);
  VesselnessOptions o;
  o.sigmas_mm = {1.0, 2.0};
  o.threads = 1;
  const Image<float> one = vesselness(ct, o);
  o.threads = 3;
  const Image<float> three = vesselness(ct, o);
  EXPECT_EQ(one.voxels, three.voxels);
}

TEST(Vesselness, EigenvaluesAndSatoFormula) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-5, 5);
  for (int n = 0; n < 200; ++n) {
    const std::array<double, 6> h{u(rng), u(rng), u(rng), u(rng), u(rng), u(rng)};
    Eigen::Matrix3d m;
    m << h[0], h[3], h[4], h[3], h[1], h[5], h[4], h[5], h[2];
    const Eigen::Vector3d want = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(m).eigenvalues();  // ascending
    const auto got = symmetric_eigenvalues(h);
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(got[a], want[a], 1e-9 * (1 + want.cwiseAbs().maxCoeff()));
  }
  // a bright tube: two equal negative eigenvalues, the third 0 -> lc exactly
  EXPECT_NEAR(sato_measure({-3, -3, 0, 0, 0, 0}, 0.5, 2.0), 3.0, 1e-12);
  // third eigenvalue negative: alpha1 branch; positive: alpha2 branch
  EXPECT_NEAR(sato_measure({-4, -2, -1, 0, 0, 0}, 0.5, 2.0), 2.0 * std::exp(-0.5 * std::pow(-1.0 / (0.5 * 2.0), 2)), 1e-12);
  EXPECT_NEAR(sato_measure({-4, -2, 1, 0, 0, 0}, 0.5, 2.0), 2.0 * std::exp(-0.5 * std::pow(1.0 / (2.0 * 2.0), 2)), 1e-12);
  // plates and blobs of the wrong sign give 0
  EXPECT_NEAR(sato_measure({-4, 0, 0, 0, 0, 0}, 0.5, 2.0), 0.0, 1e-6);
  EXPECT_EQ(sato_measure({3, 3, 1, 0, 0, 0}, 0.5, 2.0), 0.0);
}

// the scale-normalised response on the axis of a solid tube peaks at sigma = r/sqrt(2) with
// value h U e^-U (U = r^2 / (2 sigma^2)); the raw response peaks at sigma = r/2
TEST(Vesselness, AnalyticTubePeaksAtTheDocumentedScale) {
  const double r = 3.0, h = 100.0;
  const ImageGeometry g = grid(72, 72, 8, Vec3(0.5, 0.5, 0.5));
  const Image<float> im = tube(g, 2, r, h, 0.0);
  const int64_t c = 36;  // between voxels 35 and 36 the axis lies at 35.5; take the nearest voxel
  double best_norm = 0, best_norm_sigma = 0, best_raw = 0, best_raw_sigma = 0;
  for (double sigma = 1.0; sigma <= 3.6; sigma += 0.1) {
    VesselnessOptions o;
    o.sigmas_mm = {sigma};
    o.clamp = false;
    o.normalize_scale = true;
    const Image<float> vn = vesselness(im, o);
    o.normalize_scale = false;
    const Image<float> vr = vesselness(im, o);
    // analytic value at the axis (the voxel is 0.25 mm off-axis in x and y: small)
    const double U = r * r / (2 * sigma * sigma);
    EXPECT_NEAR(vn.at(c, c, 4), h * U * std::exp(-U), 0.04 * h * std::exp(-1.0)) << "sigma " << sigma;
    if (vn.at(c, c, 4) > best_norm) best_norm = vn.at(c, c, 4), best_norm_sigma = sigma;
    if (vr.at(c, c, 4) > best_raw) best_raw = vr.at(c, c, 4), best_raw_sigma = sigma;
  }
  EXPECT_NEAR(best_norm_sigma, radius_to_sigma_mm(r), 0.15);
  EXPECT_NEAR(radius_to_sigma_mm(r), r / std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(best_raw_sigma, r / 2, 0.15);

  // at sigma(r): maximal at the centre of the cross-section, near zero far away
  VesselnessOptions o;
  o.sigmas_mm = {radius_to_sigma_mm(r)};
  o.clamp = false;
  o.normalize_scale = true;
  const Image<float> v = vesselness(im, o);
  float mx = 0;
  int64_t mi = 0, mj = 0;
  for (int64_t j = 0; j < 72; ++j)
    for (int64_t i = 0; i < 72; ++i)
      if (v.at(i, j, 4) > mx) mx = v.at(i, j, 4), mi = i, mj = j;
  EXPECT_NEAR(static_cast<double>(mi), 35.5, 0.6);
  EXPECT_NEAR(static_cast<double>(mj), 35.5, 0.6);
  // 14 mm from the axis (r + 5 sigma)
  EXPECT_LT(v.at(35 + 28, 35, 4), 1e-3 * mx);
  EXPECT_LT(v.at(35, 35 - 28 + 1, 4), 1e-3 * mx);
}

TEST(Vesselness, AnisotropicSpacingTubeAlongX) {
  const double r = 2.5, h = 200.0;
  const ImageGeometry g = grid(10, 70, 60, Vec3(0.7, 0.35, 0.45));
  const Image<float> im = tube(g, 0, r, h, -50.0);
  VesselnessOptions o;
  o.sigmas_mm = {radius_to_sigma_mm(r)};
  o.clamp = false;
  o.normalize_scale = true;
  const Image<float> v = vesselness(im, o);
  // the axis lies at j = 34.5, k = 29.5; voxel (5, 34, 29) is within 0.25 mm of it
  const double want = h * std::exp(-1.0);
  EXPECT_NEAR(v.at(5, 34, 29), want, 0.05 * want);
}

TEST(Vesselness, DarkModeRespondsToADarkTube) {
  const double r = 2.0;
  const ImageGeometry g = grid(48, 48, 8, Vec3(0.5, 0.5, 0.5));
  const Image<float> dark_tube = tube(g, 2, r, -300.0, 300.0);
  VesselnessOptions o;
  o.sigmas_mm = {radius_to_sigma_mm(r)};
  o.clamp = false;
  o.normalize_scale = true;
  const Image<float> bright = vesselness(dark_tube, o);
  o.dark = true;
  const Image<float> dark = vesselness(dark_tube, o);
  EXPECT_NEAR(dark.at(24, 24, 4), 300.0 * std::exp(-1.0), 0.05 * 300.0 * std::exp(-1.0));
  EXPECT_LT(bright.at(24, 24, 4), 1e-6f);
  // Frangi responds too: at the axis Ra = 1, Rb = 0, so with c well below the tube's Hessian
  // norm the measure is 1 - exp(-1 / (2 alpha^2)) = 0.865 for alpha 0.5
  o.measure = VesselnessMeasure::Frangi;
  o.frangi_c = 10.0;
  const Image<float> fr = vesselness(dark_tube, o);
  EXPECT_NEAR(fr.at(24, 24, 4), 1.0 - std::exp(-2.0), 0.02);
  EXPECT_LT(fr.at(2, 2, 4), 0.01f);
}

// the thesis's pipeline (threshold 0, clamp at 1, sum over radii 2..5 mm) on the phantom: high in
// the vessels, low inside the vertebral body, which at these scales is a flat bright blob. (Its
// curved cortical edge does respond: a convex 660 HU edge has a tangential second derivative of
// curvature x gradient, several HU/mm^2, which Sato's measure takes for a wide line.)
TEST(Vesselness, PhantomVesselsVersusVertebra) {
  PhantomOptions po;
  po.size = {118, 94, 160};
  po.spacing_mm = Vec3(1.5, 1.5, 1.5);
  const Phantom p = make_phantom(po);
  const Image<float> ct = to_float_image(p.ct);
  struct Case {
    const char* name;
    VesselnessMeasure measure;
    bool clamp;
    double ratio;  // at least this much higher in the lumen
  };
  for (const Case& c : {Case{"sato (thesis: clamp at 1)", VesselnessMeasure::Sato, true, 4.0},
                        Case{"sato --no-clamp", VesselnessMeasure::Sato, false, 10.0},
                        Case{"frangi", VesselnessMeasure::Frangi, true, 10.0}}) {
    VesselnessOptions o;
    o.sigmas_mm = sigmas_for_radii(2, 5, 1);
    o.measure = c.measure;
    o.clamp = c.clamp;
    Image<float> v = vesselness(ct, o);
    rescale_to_unit(v);
    double in_sum = 0, bone_sum = 0;
    size_t in_n = 0, bone_n = 0;
    const ImageGeometry& g = ct.geometry;
    for (int64_t k = 0; k < g.size[2]; ++k)
      for (int64_t j = 0; j < g.size[1]; ++j)
        for (int64_t i = 0; i < g.size[0]; ++i) {
          const Vec3 x = g.index_to_physical(Vec3(i, j, k));
          if (p.lumen.at(i, j, k) && x.z() > 0) in_sum += v.at(i, j, k), ++in_n;  // aorta and branches
          // the vertebral body (ellipse centre (0, 32) mm, semi-axes 20 x 16), 8 mm inside its edge
          const double ex = x.x() / 12.0, ey = (x.y() - 32.0) / 8.0;
          if (ex * ex + ey * ey < 1.0) bone_sum += v.at(i, j, k), ++bone_n;
        }
    ASSERT_GT(in_n, 1000u);
    ASSERT_GT(bone_n, 1000u);
    const double in_mean = in_sum / static_cast<double>(in_n), bone_mean = bone_sum / static_cast<double>(bone_n);
    std::printf("%s: mean vesselness in the lumen %.3f, in the vertebral body %.4f\n", c.name, in_mean, bone_mean);
    EXPECT_GT(in_mean, c.ratio * bone_mean) << c.name;
    EXPECT_GT(in_mean, 0.1) << c.name;
  }
}

TEST(Vesselness, BadParametersNameTheOption) {
  const auto expect_error = [](const auto& fn, const std::string& subject, const std::string& text) {
    try {
      fn();
      ADD_FAILURE() << "no error for " << subject;
    } catch (const InputError& e) {
      EXPECT_EQ(e.subject(), subject);
      EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
    }
  };
  expect_error([] { sigmas_for_radii(5, 1, 1); }, "--radii", "MIN > MAX");
  expect_error([] { sigmas_for_radii(1, 5, 0); }, "--radii", "STEP must be > 0");
  expect_error([] { sigmas_for_radii(1, 5, -1); }, "--radii", "STEP must be > 0");
  expect_error([] { sigmas_for_radii(0, 5, 1); }, "--radii", "MIN must be > 0");
  const Image<float> im(grid(8, 8, 8, Vec3(1, 1, 1)));
  VesselnessOptions o;
  o.sigmas_mm = {1.0, 0.0};
  expect_error([&] { vesselness(im, o); }, "--sigmas", "must be a finite number > 0 mm");
  o.sigmas_mm = {-2.0};
  expect_error([&] { vesselness(im, o); }, "--sigmas", "-2");
  o.sigmas_mm = {};
  expect_error([&] { vesselness(im, o); }, "--sigmas", "at least one");
  o.sigmas_mm = {1.0};
  o.alpha1 = 0;
  expect_error([&] { vesselness(im, o); }, "--alpha1", "> 0");
  o.alpha1 = 0.5;
  o.threshold = -1;
  expect_error([&] { vesselness(im, o); }, "--threshold", ">= 0");
  o.threshold = 0;
  const Image<float> thin(grid(8, 3, 8, Vec3(1, 1, 1)));
  expect_error([&] { vesselness(thin, o); }, "image", "at least 4");
  // the radii map one by one
  const auto s = sigmas_for_radii(1, 5, 1);
  ASSERT_EQ(s.size(), 5u);
  EXPECT_NEAR(s[4], 5 / std::sqrt(2.0), 1e-12);
  EXPECT_EQ(sigmas_for_radii(2, 2, 1).size(), 1u);
}

TEST(Vesselness, ThresholdClampCombineAndClip) {
  const Image<float> ct = to_float_image(small_phantom().ct);
  VesselnessOptions o;
  o.sigmas_mm = {1.5, 3.0};
  o.clamp = false;
  o.combine = ScaleCombination::Max;
  const Image<float> mx = vesselness(ct, o);
  o.combine = ScaleCombination::Sum;
  const Image<float> sum = vesselness(ct, o);
  o.sigmas_mm = {1.5};
  const Image<float> a = vesselness(ct, o);
  o.sigmas_mm = {3.0};
  const Image<float> b = vesselness(ct, o);
  o.clamp = true;
  o.threshold = 0.5;
  const Image<float> bt = vesselness(ct, o);
  for (size_t n = 0; n < a.voxels.size(); ++n) {
    ASSERT_NEAR(sum.voxels[n], a.voxels[n] + b.voxels[n], 1e-5f * (1 + sum.voxels[n]));
    ASSERT_EQ(mx.voxels[n], std::max(a.voxels[n], b.voxels[n]));
    const float want = b.voxels[n] < 0.5f ? 0.0f : std::min(b.voxels[n], 1.0f);
    ASSERT_EQ(bt.voxels[n], want);
  }
  // --clip-above is the same as clipping the input by hand
  o = VesselnessOptions{};
  o.sigmas_mm = {3.0};
  o.clamp = false;
  o.clip_above = 100.0;
  const Image<float> clipped = vesselness(ct, o);
  Image<float> manual = ct;
  for (float& v : manual.voxels) v = std::min(v, 100.0f);
  o.clip_above = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(vesselness(manual, o).voxels, clipped.voxels);
}
