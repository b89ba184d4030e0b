// roi, resample, window, distance transform, morphology and measure against analytic answers and
// brute force on small images.
#include "vasculab/modeller/preprocess.h"

#include <gtest/gtest.h>
#include <itkBSplineInterpolateImageFunction.h>
#include <itkImage.h>
#include <itkLinearInterpolateImageFunction.h>
#include <itkNearestNeighborInterpolateImageFunction.h>

#include <cmath>
#include <random>
#include <set>

#include "vasculab/common/error.h"

using namespace vasculab;

namespace {

// rotation about z by 30 degrees then a flip of k, anisotropic spacing
ImageGeometry oblique(std::array<int64_t, 3> size = {12, 10, 8}) {
  ImageGeometry g;
  g.size = size;
  g.spacing_mm = Vec3(0.5, 0.75, 2.0);
  g.origin_mm = Vec3(-10.0, 20.0, 5.0);
  const double c = std::cos(M_PI / 6), s = std::sin(M_PI / 6);
  g.direction << c, -s, 0, s, c, 0, 0, 0, -1;
  return g;
}

// axes permuted and flipped: i -> -y, j -> +x, k -> -z
ImageGeometry permuted() {
  ImageGeometry g;
  g.size = {9, 7, 6};
  g.spacing_mm = Vec3(0.8, 1.1, 2.5);
  g.origin_mm = Vec3(3.0, -4.0, 12.0);
  g.direction << 0, 1, 0, -1, 0, 0, 0, 0, -1;
  return g;
}

Image<float> coded(const ImageGeometry& g) {
  Image<float> im(g);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) im.at(i, j, k) = static_cast<float>(i + 100 * j + 10000 * k);
  return im;
}

template <class F>
void expect_throws_input(F&& f, const std::string& subject, const std::string& fragment) {
  try {
    f();
    ADD_FAILURE() << "no InputError thrown";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), subject) << e.what();
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

Vec3 idx(int64_t i, int64_t j, int64_t k) { return Vec3(double(i), double(j), double(k)); }

}  // namespace

// ---- roi -----------------------------------------------------------------------------------------

TEST(Roi, ByIndexKeepsValuesAndPhysicalPositions) {
  const Image<float> src = coded(oblique());
  IndexBox box;
  box.lo = {2, 3, 1};
  box.hi = {9, 6, 5};
  const Image<float> out = extract_roi(src, box);
  ASSERT_EQ(out.geometry.size, (std::array<int64_t, 3>{8, 4, 5}));
  EXPECT_TRUE(out.geometry.direction.isApprox(src.geometry.direction));
  EXPECT_TRUE(out.geometry.spacing_mm.isApprox(src.geometry.spacing_mm));
  for (int64_t k = 0; k < 5; ++k)
    for (int64_t j = 0; j < 4; ++j)
      for (int64_t i = 0; i < 8; ++i) {
        EXPECT_EQ(out.at(i, j, k), src.at(i + 2, j + 3, k + 1));
        const Vec3 a = out.geometry.index_to_physical(idx(i, j, k));
        const Vec3 b = src.geometry.index_to_physical(idx(i + 2, j + 3, k + 1));
        EXPECT_LT((a - b).norm(), 1e-9);
      }
}

TEST(Roi, AnyImageKeepsThePixelType) {
  Image<int16_t> src(permuted(), 7);
  IndexBox box;
  box.lo = {1, 1, 1};
  box.hi = {2, 2, 2};
  const AnyImage out = extract_roi(AnyImage(src), box);
  EXPECT_EQ(pixel_type_of(out), PixelType::Int16);
  EXPECT_EQ(geometry_of(out).voxel_count(), 8u);
}

TEST(Roi, BoundsOnAPermutedDirectionGiveTheExactIndexBox) {
  const ImageGeometry g = permuted();
  // an LPS box from voxel (2,1,1)'s centre to voxel (6,5,4)'s centre, in either corner order
  const Vec3 a = g.index_to_physical(idx(2, 1, 1)), b = g.index_to_physical(idx(6, 5, 4));
  for (const auto& [p, q] : {std::pair{a, b}, std::pair{b, a}}) {
    const IndexBox box = index_box_from_bounds(g, p, q);
    EXPECT_EQ(box.lo, (std::array<int64_t, 3>{2, 1, 1}));
    EXPECT_EQ(box.hi, (std::array<int64_t, 3>{6, 5, 4}));
  }
  // widening by less than half a voxel adds nothing; by more adds the neighbour layer
  const Vec3 d = g.direction * Vec3(0.4 * g.spacing_mm.x(), 0, 0);
  EXPECT_EQ(index_box_from_bounds(g, a - d, b).lo[0], 2);
  EXPECT_EQ(index_box_from_bounds(g, a - 1.5 * d, b).lo[0], 1);
  const Image<float> src = coded(g);
  const Image<float> out = extract_roi(src, index_box_from_bounds(g, a, b));
  EXPECT_LT((out.geometry.origin_mm - a).norm(), 1e-9);
  EXPECT_EQ(out.at(0, 0, 0), src.at(2, 1, 1));
  EXPECT_EQ(out.at(4, 4, 3), src.at(6, 5, 4));
}

TEST(Roi, BoundsOnAnObliqueImageCoverEveryVoxelCentreInside) {
  const ImageGeometry g = oblique({20, 20, 10});
  const Vec3 lo(-8.0, 22.0, -9.0), hi(-4.0, 26.0, -1.0);
  const IndexBox box = index_box_from_bounds(g, lo, hi);
  int inside = 0;
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 p = g.index_to_physical(idx(i, j, k));
        if ((p.array() >= lo.array()).all() && (p.array() <= hi.array()).all()) {
          ++inside;
          EXPECT_TRUE(i >= box.lo[0] && i <= box.hi[0] && j >= box.lo[1] && j <= box.hi[1] && k >= box.lo[2] &&
                      k <= box.hi[2])
              << i << "," << j << "," << k;
        }
      }
  EXPECT_GT(inside, 20);
  const Image<float> src = coded(g);
  const IndexBox c = clip_box(g, box, "--bounds");
  const Image<float> out = extract_roi(src, c);
  const Vec3 first = out.geometry.index_to_physical(Vec3::Zero());
  EXPECT_LT((first - g.index_to_physical(idx(c.lo[0], c.lo[1], c.lo[2]))).norm(), 1e-9);
  EXPECT_EQ(out.at(1, 2, 0), src.at(c.lo[0] + 1, c.lo[1] + 2, c.lo[2]));
}

TEST(Roi, PartialBoxesAreClippedAndEmptyOnesRefused) {
  const ImageGeometry g = permuted();
  IndexBox box;
  box.lo = {-3, 2, 4};
  box.hi = {4, 20, 5};
  bool clipped = false;
  const IndexBox c = clip_box(g, box, "--index", &clipped);
  EXPECT_TRUE(clipped);
  EXPECT_EQ(c.lo, (std::array<int64_t, 3>{0, 2, 4}));
  EXPECT_EQ(c.hi, (std::array<int64_t, 3>{4, 6, 5}));
  box.lo = {10, 0, 0};
  box.hi = {12, 2, 2};
  expect_throws_input([&] { clip_box(g, box, "--index"); }, "--index", "does not overlap the image");
  expect_throws_input([&] { parse_index_box("1,2,3,4,5", "--index"); }, "--index", "expected six");
  expect_throws_input([&] { parse_index_box("1,2,3,4,5,6.5", "--index"); }, "--index", "whole");
  const IndexBox p = parse_index_box("5,1,2,3,4,0", "--index");
  EXPECT_EQ(p.lo, (std::array<int64_t, 3>{3, 1, 0}));
  EXPECT_EQ(p.hi, (std::array<int64_t, 3>{5, 4, 2}));
}

// ---- resample ------------------------------------------------------------------------------------

TEST(Resample, SpacingAndSizeFollowEachOtherOverTheSameExtent) {
  ImageGeometry g = oblique({10, 7, 5});
  g.spacing_mm = Vec3(1.0, 1.5, 2.0);
  ResampleOptions o;
  o.spacing_mm = Vec3(0.3, 1.5, 3.0);
  const ImageGeometry r = resampled_geometry(g, o);
  EXPECT_EQ(r.size, (std::array<int64_t, 3>{33, 7, 3}));  // round(10/0.3), 7, round(10/3)
  for (int a = 0; a < 3; ++a)
    EXPECT_NEAR(double(r.size[a]) * r.spacing_mm[a], double(g.size[a]) * g.spacing_mm[a], 1e-12);
  // same outer corner and direction
  const Vec3 corner_g = g.index_to_physical(Vec3::Constant(-0.5)), corner_r = r.index_to_physical(Vec3::Constant(-0.5));
  EXPECT_LT((corner_g - corner_r).norm(), 1e-12);
  EXPECT_TRUE(r.direction.isApprox(g.direction));
  ResampleOptions s;
  s.size = {{4, 14, 1}};
  const ImageGeometry q = resampled_geometry(g, s);
  EXPECT_NEAR(q.spacing_mm.x(), 2.5, 1e-12);
  EXPECT_NEAR(q.spacing_mm.y(), 0.75, 1e-12);
  EXPECT_NEAR(q.spacing_mm.z(), 10.0, 1e-12);
  ResampleOptions bad;
  bad.spacing_mm = Vec3(1, 0, 1);
  expect_throws_input([&] { resampled_geometry(g, bad); }, "--spacing", "> 0");
  ResampleOptions both = o;
  both.size = s.size;
  expect_throws_input([&] { resampled_geometry(g, both); }, "--spacing", "exactly one");
  ResampleOptions zero;
  zero.size = {{4, 0, 1}};
  expect_throws_input([&] { resampled_geometry(g, zero); }, "--size", ">= 1");
}

TEST(Resample, LinearReproducesARampExactly) {
  ImageGeometry g = oblique({10, 8, 6});
  Image<double> ramp(g);
  const auto f = [](const Vec3& x) { return 5.0 + 2.0 * x[0] + 3.0 * x[1] - 1.5 * x[2]; };
  for (int64_t k = 0; k < 6; ++k)
    for (int64_t j = 0; j < 8; ++j)
      for (int64_t i = 0; i < 10; ++i) ramp.at(i, j, k) = f(idx(i, j, k));
  ResampleOptions o;
  o.spacing_mm = Vec3(0.2, 1.1, 0.7);
  o.interpolation = Interpolation::Linear;
  const Image<double> out = std::get<Image<double>>(resample(ramp, o));
  int checked = 0;
  for (int64_t k = 0; k < out.geometry.size[2]; ++k)
    for (int64_t j = 0; j < out.geometry.size[1]; ++j)
      for (int64_t i = 0; i < out.geometry.size[0]; ++i) {
        const Vec3 x = g.physical_to_index(out.geometry.index_to_physical(idx(i, j, k)));
        // beyond the outermost centres the edge is replicated: check the clamped index there
        const Vec3 xc = x.cwiseMax(Vec3::Zero()).cwiseMin(Vec3(9, 7, 5));
        EXPECT_NEAR(out.at(i, j, k), f(xc), 1e-9);
        ++checked;
      }
  EXPECT_EQ(checked, int(out.voxels.size()));
}

TEST(Resample, BSplineReproducesAQuadraticAwayFromTheBorder) {
  ImageGeometry g;
  g.size = {40, 36, 32};
  g.spacing_mm = Vec3(1.0, 0.8, 1.2);
  Image<double> im(g);
  const auto f = [](const Vec3& x) {
    return 0.05 * (x[0] - 17) * (x[0] - 17) - 0.03 * (x[1] - 5) * (x[2] - 20) + 0.02 * x[2] * x[2] + x[1];
  };
  for (int64_t k = 0; k < 32; ++k)
    for (int64_t j = 0; j < 36; ++j)
      for (int64_t i = 0; i < 40; ++i) im.at(i, j, k) = f(idx(i, j, k));
  ResampleOptions o;
  o.spacing_mm = Vec3(0.7, 1.3, 0.9);
  o.interpolation = Interpolation::BSpline;
  const Image<double> out = std::get<Image<double>>(resample(im, o));
  double worst = 0, worst_linear = 0;
  o.interpolation = Interpolation::Linear;
  const Image<double> lin = std::get<Image<double>>(resample(im, o));
  for (int64_t k = 0; k < out.geometry.size[2]; ++k)
    for (int64_t j = 0; j < out.geometry.size[1]; ++j)
      for (int64_t i = 0; i < out.geometry.size[0]; ++i) {
        const Vec3 x = g.physical_to_index(out.geometry.index_to_physical(idx(i, j, k)));
        if ((x.array() < 12).any() || (x.array() > Vec3(27, 23, 19).array()).any()) continue;
        worst = std::max(worst, std::fabs(out.at(i, j, k) - f(x)));
        worst_linear = std::max(worst_linear, std::fabs(lin.at(i, j, k) - f(x)));
      }
  EXPECT_LT(worst, 1e-4);  // the mirror boundary's influence decays as 0.268^distance
  EXPECT_GT(worst_linear, 1e-3);  // linear does not: the test can tell them apart
}

TEST(Resample, BSplineKeepsAConstant) {
  ImageGeometry g;
  g.size = {7, 1, 5};
  Image<float> im(g, 42.0f);
  ResampleOptions o;
  o.size = {{17, 3, 2}};
  o.interpolation = Interpolation::BSpline;
  const Image<float> out = std::get<Image<float>>(resample(im, o));
  for (float v : out.voxels) EXPECT_NEAR(v, 42.0f, 1e-4);
}

TEST(Resample, NearestKeepsLabelsAndIsTheDefaultForMasks) {
  ImageGeometry g = permuted();
  Image<uint8_t> labels(g);
  std::mt19937 rng(3);
  const uint8_t values[3] = {0, 3, 7};
  for (auto& v : labels.voxels) v = values[rng() % 3];
  ResampleOptions o;
  o.spacing_mm = Vec3(0.33, 0.5, 1.7);
  const Image<uint8_t> out = std::get<Image<uint8_t>>(resample(labels, o));
  std::set<int> seen;
  for (uint8_t v : out.voxels) seen.insert(v);
  EXPECT_EQ(seen, (std::set<int>{0, 3, 7}));
  // each output voxel takes the label of the source voxel containing its centre
  for (int64_t k = 0; k < out.geometry.size[2]; k += 3)
    for (int64_t j = 0; j < out.geometry.size[1]; j += 2)
      for (int64_t i = 0; i < out.geometry.size[0]; ++i) {
        const Vec3 x = g.physical_to_index(out.geometry.index_to_physical(idx(i, j, k)));
        const Vec3 r = (x.array() + 0.5).floor();
        EXPECT_EQ(out.at(i, j, k), labels.at(int64_t(r[0]), int64_t(r[1]), int64_t(r[2])));
      }
}

TEST(Resample, IntegerTypesAreRoundedAndClamped) {
  ImageGeometry g;
  g.size = {2, 1, 1};
  Image<int16_t> im(g);
  im.voxels = {0, 3};
  ResampleOptions o;
  o.size = {{4, 1, 1}};  // new centres at source index -0.25, 0.25, 0.75, 1.25
  const AnyImage out = resample(im, o);
  ASSERT_EQ(pixel_type_of(out), PixelType::Int16);
  EXPECT_EQ(std::get<Image<int16_t>>(out).voxels, (std::vector<int16_t>{0, 1, 2, 3}));  // 0, 0.75, 2.25, 3
  // a step rings under B-spline interpolation: the uint8 result is the double one rounded and clamped
  ImageGeometry h;
  h.size = {8, 1, 1};
  Image<uint8_t> m(h);
  m.voxels = {0, 0, 0, 0, 255, 255, 255, 255};
  Image<double> md(h);
  md.voxels.assign(m.voxels.begin(), m.voxels.end());
  o.size = {{29, 1, 1}};
  o.interpolation = Interpolation::BSpline;
  const AnyImage su = resample(m, o), sd = resample(md, o);
  const auto& u = std::get<Image<uint8_t>>(su).voxels;
  const auto& d = std::get<Image<double>>(sd).voxels;
  EXPECT_LT(*std::min_element(d.begin(), d.end()), -1.0);
  EXPECT_GT(*std::max_element(d.begin(), d.end()), 256.0);
  for (size_t n = 0; n < u.size(); ++n) EXPECT_EQ(double(u[n]), std::clamp(std::round(d[n]), 0.0, 255.0)) << n;
}

TEST(Resample, NearestOntoAnotherGrid) {
  const ImageGeometry g = permuted();
  Image<uint8_t> m(g);
  m.at(4, 3, 2) = 1;
  ImageGeometry t = g;
  t.origin_mm = g.index_to_physical(idx(2, 1, 1));
  const Image<uint8_t> out = resample_nearest_onto(m, t, 9);
  EXPECT_EQ(out.at(2, 2, 1), 1);
  EXPECT_EQ(out.at(0, 0, 0), 0);
  EXPECT_EQ(out.at(8, 6, 5), 9);  // beyond the source
}

namespace {

using ItkImage = itk::Image<double, 3>;

ItkImage::Pointer to_itk(const Image<double>& im) {
  auto out = ItkImage::New();
  ItkImage::RegionType region;
  ItkImage::SizeType size;
  ItkImage::SpacingType spacing;
  ItkImage::PointType origin;
  ItkImage::DirectionType dir;
  for (unsigned a = 0; a < 3; ++a) {
    size[a] = static_cast<itk::SizeValueType>(im.geometry.size[a]);
    spacing[a] = im.geometry.spacing_mm[a];
    origin[a] = im.geometry.origin_mm[a];
    for (unsigned c = 0; c < 3; ++c) dir(a, c) = im.geometry.direction(a, c);
  }
  region.SetSize(size);
  out->SetRegions(region);
  out->SetSpacing(spacing);
  out->SetOrigin(origin);
  out->SetDirection(dir);
  out->Allocate();
  std::copy(im.voxels.begin(), im.voxels.end(), out->GetBufferPointer());
  return out;
}

// ITK's interpolators evaluated at the centres of `target` (mapped by ITK's own physical-to-index
// transform): an independent reference; centres outside ITK's buffer get -12345
std::vector<double> itk_resample(const Image<double>& im, const ImageGeometry& target, Interpolation interp) {
  const ItkImage::Pointer src = to_itk(im);
  itk::InterpolateImageFunction<ItkImage, double>::Pointer f;
  if (interp == Interpolation::Nearest) {
    f = itk::NearestNeighborInterpolateImageFunction<ItkImage, double>::New();
  } else if (interp == Interpolation::Linear) {
    f = itk::LinearInterpolateImageFunction<ItkImage, double>::New();
  } else {
    auto b = itk::BSplineInterpolateImageFunction<ItkImage, double, double>::New();
    b->SetSplineOrder(3);
    f = b;
  }
  f->SetInputImage(src);
  std::vector<double> out(target.voxel_count(), -12345.0);
  for (int64_t k = 0; k < target.size[2]; ++k)
    for (int64_t j = 0; j < target.size[1]; ++j)
      for (int64_t i = 0; i < target.size[0]; ++i) {
        const Vec3 p = target.index_to_physical(idx(i, j, k));
        ItkImage::PointType pt;
        for (unsigned a = 0; a < 3; ++a) pt[a] = p[a];
        itk::ContinuousIndex<double, 3> ci;
        src->TransformPhysicalPointToContinuousIndex(pt, ci);
        if (f->IsInsideBuffer(ci)) out[target.offset(i, j, k)] = f->EvaluateAtContinuousIndex(ci);
      }
  return out;
}

}  // namespace

TEST(Resample, AgreesWithItkOnRandomData) {
  ImageGeometry g = oblique({13, 11, 9});
  Image<double> im(g);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-100.0, 100.0);
  for (auto& v : im.voxels) v = u(rng);
  for (Interpolation interp : {Interpolation::Nearest, Interpolation::Linear, Interpolation::BSpline}) {
    ResampleOptions o;
    o.spacing_mm = Vec3(0.37, 1.13, 0.81);
    o.interpolation = interp;
    const Image<double> ours = std::get<Image<double>>(resample(im, o));
    const std::vector<double> ref = itk_resample(im, ours.geometry, interp);
    double worst = 0;
    size_t outside = 0;
    for (size_t n = 0; n < ref.size(); ++n) {
      if (ref[n] == -12345.0) {
        ++outside;  // ITK leaves a centre exactly on the outer boundary out; we do not
        continue;
      }
      worst = std::max(worst, std::fabs(ours.voxels[n] - ref[n]));
    }
    EXPECT_LT(worst, 1e-6) << interpolation_name(interp);
    EXPECT_LT(outside, ref.size() / 100) << interpolation_name(interp);
  }
}

// ---- window ---------------------------------------------------------------------------------------

TEST(Window, PiecewiseLinearWithClampedEnds) {
  const ContrastCurve c = parse_contrast_curve("0:0,100:1,200:0.5", "--curve");
  EXPECT_DOUBLE_EQ(c(-50), 0.0);
  EXPECT_DOUBLE_EQ(c(0), 0.0);
  EXPECT_DOUBLE_EQ(c(50), 0.5);
  EXPECT_DOUBLE_EQ(c(100), 1.0);
  EXPECT_DOUBLE_EQ(c(150), 0.75);
  EXPECT_DOUBLE_EQ(c(200), 0.5);
  EXPECT_DOUBLE_EQ(c(1e6), 0.5);
  ImageGeometry g;
  g.size = {4, 1, 1};
  Image<int16_t> im(g);
  im.voxels = {-1000, 25, 175, 3000};
  const AnyImage f = apply_contrast_curve(im, c);
  EXPECT_EQ(pixel_type_of(f), PixelType::Float32);
  EXPECT_EQ(std::get<Image<float>>(f).voxels, (std::vector<float>{0.0f, 0.25f, 0.625f, 0.5f}));
  const ContrastCurve scale = parse_contrast_curve("-100:0,100:200", "--curve");
  const AnyImage u = apply_contrast_curve(im, scale, PixelType::UInt8);
  EXPECT_EQ(std::get<Image<uint8_t>>(u).voxels, (std::vector<uint8_t>{0, 125, 200, 200}));
}

TEST(Window, BadCurvesNameTheOption) {
  expect_throws_input([] { parse_contrast_curve("0:0,0:1", "--curve"); }, "--curve", "strictly increasing");
  expect_throws_input([] { parse_contrast_curve("10:0,5:1", "--curve"); }, "--curve", "strictly increasing");
  expect_throws_input([] { parse_contrast_curve("0:0", "--curve"); }, "--curve", "at least two");
  expect_throws_input([] { parse_contrast_curve("0:0,1", "--curve"); }, "--curve", "INPUT:OUTPUT");
  expect_throws_input([] { parse_contrast_curve("0:0,a:1", "--curve"); }, "--curve", "not a finite number");
  expect_throws_input([] { parse_contrast_curve("0:0,1:1,", "--curve"); }, "--curve", "");
}

// ---- distance transform and morphology -------------------------------------------------------------

namespace {

ImageGeometry aniso(std::array<int64_t, 3> size = {15, 13, 11}) {
  ImageGeometry g;
  g.size = size;
  g.spacing_mm = Vec3(0.7, 1.0, 1.6);
  g.direction << 0, 1, 0, 1, 0, 0, 0, 0, 1;  // a permutation: orthonormal, not the identity
  return g;
}

double d2(const ImageGeometry& g, int64_t i, int64_t j, int64_t k, int64_t a, int64_t b, int64_t c) {
  const double x = (i - a) * g.spacing_mm[0], y = (j - b) * g.spacing_mm[1], z = (k - c) * g.spacing_mm[2];
  return x * x + y * y + z * z;
}

Image<uint8_t> random_mask(const ImageGeometry& g, double p, unsigned seed) {
  Image<uint8_t> m(g);
  std::mt19937 rng(seed);
  std::bernoulli_distribution b(p);
  for (auto& v : m.voxels) v = b(rng) ? 1 : 0;
  return m;
}

Image<uint8_t> brute_dilate(const Image<uint8_t>& m, double r) {
  const ImageGeometry& g = m.geometry;
  Image<uint8_t> out(g);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i)
        for (int64_t c = 0; c < g.size[2] && !out.at(i, j, k); ++c)
          for (int64_t b = 0; b < g.size[1] && !out.at(i, j, k); ++b)
            for (int64_t a = 0; a < g.size[0]; ++a)
              if (m.at(a, b, c) && d2(g, i, j, k, a, b, c) <= r * r + kBallToleranceMm2) {
                out.at(i, j, k) = 1;
                break;
              }
  return out;
}

Image<uint8_t> brute_erode(const Image<uint8_t>& m, double r) {
  const ImageGeometry& g = m.geometry;
  Image<uint8_t> out(g);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        bool all = m.at(i, j, k) != 0;
        for (int64_t c = 0; c < g.size[2] && all; ++c)
          for (int64_t b = 0; b < g.size[1] && all; ++b)
            for (int64_t a = 0; a < g.size[0] && all; ++a)
              if (!m.at(a, b, c) && d2(g, i, j, k, a, b, c) <= r * r + kBallToleranceMm2) all = false;
        out.at(i, j, k) = all ? 1 : 0;
      }
  return out;
}

Image<uint8_t> run(const Image<uint8_t>& m, MorphOp op, double r) {
  MorphOptions o;
  o.op = op;
  o.radius_mm = r;
  return morph(m, o);
}

Image<uint8_t> negate(const Image<uint8_t>& m) {
  Image<uint8_t> n(m.geometry);
  for (size_t i = 0; i < n.voxels.size(); ++i) n.voxels[i] = m.voxels[i] ? 0 : 1;
  return n;
}

bool subset(const Image<uint8_t>& a, const Image<uint8_t>& b) {
  for (size_t i = 0; i < a.voxels.size(); ++i)
    if (a.voxels[i] && !b.voxels[i]) return false;
  return true;
}

int64_t count(const Image<uint8_t>& m) {
  int64_t n = 0;
  for (uint8_t v : m.voxels) n += v != 0;
  return n;
}

}  // namespace

TEST(DistanceTransform, MatchesBruteForceWithAnisotropicSpacing) {
  const ImageGeometry g = aniso();
  const Image<uint8_t> f = random_mask(g, 0.01, 5);
  const std::vector<double> d = squared_distance_transform_mm2(g, f.voxels);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        double best = INFINITY;
        for (int64_t c = 0; c < g.size[2]; ++c)
          for (int64_t b = 0; b < g.size[1]; ++b)
            for (int64_t a = 0; a < g.size[0]; ++a)
              if (f.at(a, b, c)) best = std::min(best, d2(g, i, j, k, a, b, c));
        ASSERT_NEAR(d[g.offset(i, j, k)], best, 1e-9) << i << "," << j << "," << k;
      }
  const std::vector<double> none = squared_distance_transform_mm2(g, std::vector<uint8_t>(g.voxel_count(), 0));
  EXPECT_TRUE(std::isinf(none[0]));
}

TEST(Morph, DilatingOneVoxelGivesTheEllipsoidOfOffsets) {
  const ImageGeometry g = aniso({21, 17, 13});
  Image<uint8_t> m(g);
  m.at(10, 8, 6) = 1;
  const double r = 3.2;
  const Image<uint8_t> out = run(m, MorphOp::Dilate, r);
  int64_t expected = 0;
  for (int64_t c = -6; c <= 6; ++c)
    for (int64_t b = -8; b <= 8; ++b)
      for (int64_t a = -10; a <= 10; ++a) {
        const bool in = d2(g, a, b, c, 0, 0, 0) <= r * r + kBallToleranceMm2;
        expected += in;
        EXPECT_EQ(out.at(10 + a, 8 + b, 6 + c), in ? 1 : 0);
      }
  EXPECT_EQ(count(out), expected);
  // the radius lands exactly on an offset: (0, 0, 2) at 1.6 mm spacing is 3.2 mm away
  EXPECT_EQ(out.at(10, 8, 8), 1);
  EXPECT_EQ(out.at(10, 8, 9), 0);
}

TEST(Morph, DilateAndErodeMatchBruteForce) {
  const ImageGeometry g = aniso();
  for (unsigned seed : {1u, 2u}) {
    const Image<uint8_t> sparse = random_mask(g, 0.02, seed);
    EXPECT_EQ(run(sparse, MorphOp::Dilate, 2.3).voxels, brute_dilate(sparse, 2.3).voxels);
    const Image<uint8_t> dense = random_mask(g, 0.97, seed);
    EXPECT_EQ(run(dense, MorphOp::Erode, 1.75).voxels, brute_erode(dense, 1.75).voxels);
  }
}

TEST(Morph, ErodingASphereGivesTheSmallerSphere) {
  ImageGeometry g;
  g.size = {31, 31, 21};
  g.spacing_mm = Vec3(0.5, 0.5, 0.75);
  Image<uint8_t> ball(g);
  const auto inside = [&](int64_t i, int64_t j, int64_t k, double r) { return d2(g, i, j, k, 15, 15, 10) <= r * r; };
  for (int64_t k = 0; k < 21; ++k)
    for (int64_t j = 0; j < 31; ++j)
      for (int64_t i = 0; i < 31; ++i) ball.at(i, j, k) = inside(i, j, k, 6.0);
  const Image<uint8_t> e = run(ball, MorphOp::Erode, 2.0);
  EXPECT_EQ(e.voxels, brute_erode(ball, 2.0).voxels);
  // a voxel well inside the 4 mm sphere stays, one well outside goes
  for (int64_t k = 0; k < 21; ++k)
    for (int64_t j = 0; j < 31; ++j)
      for (int64_t i = 0; i < 31; ++i) {
        if (inside(i, j, k, 3.4)) {
          EXPECT_EQ(e.at(i, j, k), 1);
        }
        if (!inside(i, j, k, 4.6)) {  // lattice: within a voxel diagonal of 4 mm
          EXPECT_EQ(e.at(i, j, k), 0);
        }
      }
}

TEST(Morph, OpenAndCloseIdentities) {
  const ImageGeometry g = aniso({24, 20, 16});
  const Image<uint8_t> m = random_mask(g, 0.5, 9);
  const double r = 1.5;
  const Image<uint8_t> opened = run(m, MorphOp::Open, r), closed = run(m, MorphOp::Close, r);
  EXPECT_TRUE(subset(opened, m));
  EXPECT_TRUE(subset(m, closed));
  EXPECT_EQ(run(opened, MorphOp::Open, r).voxels, opened.voxels);  // idempotent
  EXPECT_EQ(run(closed, MorphOp::Close, r).voxels, closed.voxels);
  EXPECT_EQ(closed.voxels, negate(run(negate(m), MorphOp::Open, r)).voxels);  // duality
  EXPECT_EQ(opened.voxels, run(run(m, MorphOp::Erode, r), MorphOp::Dilate, r).voxels);
}

TEST(Morph, FillHolesFillsAHollowSphereButNotAnOpenTube) {
  ImageGeometry g;
  g.size = {25, 25, 25};
  g.spacing_mm = Vec3(1.0, 1.0, 1.0);
  Image<uint8_t> shell(g), solid(g), tube(g), lumen(g);
  for (int64_t k = 0; k < 25; ++k)
    for (int64_t j = 0; j < 25; ++j)
      for (int64_t i = 0; i < 25; ++i) {
        const double r2 = d2(g, i, j, k, 12, 12, 12), q2 = d2(g, i, j, 0, 12, 12, 0);
        shell.at(i, j, k) = r2 <= 81 && r2 > 36;
        solid.at(i, j, k) = r2 <= 81;
        tube.at(i, j, k) = q2 <= 64 && q2 > 16;
        lumen.at(i, j, k) = q2 <= 64;
      }
  MorphOptions o;
  o.op = MorphOp::FillHoles;
  EXPECT_EQ(morph(shell, o).voxels, solid.voxels);
  EXPECT_EQ(morph(tube, o).voxels, tube.voxels);  // the lumen reaches the border along k
  o.slice_axis = 2;                                // axial slices: each ring encloses its lumen
  EXPECT_EQ(morph(tube, o).voxels, lumen.voxels);
  o.slice_axis = 0;  // sagittal slices cut the tube lengthwise: nothing enclosed
  EXPECT_EQ(morph(tube, o).voxels, tube.voxels);
  o.slice_axis = 5;
  expect_throws_input([&] { morph(tube, o); }, "--slice-wise", "axial");
  // a one-slice image fills like a 2-D one
  ImageGeometry flat = g;
  flat.size[2] = 1;
  Image<uint8_t> ring(flat), disc(flat);
  for (int64_t j = 0; j < 25; ++j)
    for (int64_t i = 0; i < 25; ++i) {
      ring.at(i, j, 0) = tube.at(i, j, 0);
      disc.at(i, j, 0) = lumen.at(i, j, 0);
    }
  o.slice_axis = -1;
  EXPECT_EQ(morph(ring, o).voxels, disc.voxels);
}

TEST(Morph, RadiusMustBePositive) {
  const Image<uint8_t> m(aniso());
  for (double r : {0.0, -1.0, double(NAN)})
    expect_throws_input([&] { run(m, MorphOp::Dilate, r); }, "--radius", "> 0");
  expect_throws_input([] { parse_morph_op("grow", "--op"); }, "--op", "dilate, erode, open, close, fill-holes");
}

// ---- measure ----------------------------------------------------------------------------------

TEST(Measure, ThreeFourFiveTriangle) {
  const PathLength p = path_length({Vec3(1, 1, 1), Vec3(4, 1, 1), Vec3(4, 5, 1), Vec3(1, 1, 1)});
  ASSERT_EQ(p.segments_mm.size(), 3u);
  EXPECT_DOUBLE_EQ(p.segments_mm[0], 3.0);
  EXPECT_DOUBLE_EQ(p.segments_mm[1], 4.0);
  EXPECT_DOUBLE_EQ(p.segments_mm[2], 5.0);
  EXPECT_DOUBLE_EQ(p.total_mm, 12.0);
  expect_throws_input([] { path_length({Vec3(0, 0, 0)}); }, "--point", "at least two");
}
