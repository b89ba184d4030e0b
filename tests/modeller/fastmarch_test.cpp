// fast marching: analytic arrival times, the speed pipeline, the phantom's ground truth and VMTK's
// level set on a real CT.
#include "vasculab/modeller/fastmarch.h"

#include <gtest/gtest.h>

#include <cmath>

#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/phantom.h"

namespace vasculab {
namespace {

ImageGeometry grid(int64_t nx, int64_t ny, int64_t nz, const Vec3& h = Vec3(1, 1, 1)) {
  ImageGeometry g;
  g.size = {nx, ny, nz};
  g.spacing_mm = h;
  return g;
}

Image<float> as_float(const AnyImage& a) { return std::get<Image<float>>(convert_pixels(a, PixelType::Float32)); }

// the full default pipeline, as `vasculab segment fastmarch` runs it
FastMarchResult segment(const Image<float>& ct, const std::vector<Vec3>& seeds, SigmoidEstimate* est,
                        const MarchRegion& region = {}) {
  const Image<float> grad = gradient_magnitude(ct, 1.0);
  *est = estimate_sigmoid(grad, seeds, region);
  const Image<float> speed = sigmoid_speed(grad, est->alpha, est->beta);
  FastMarchOptions o;
  o.region = region;
  return fast_march(speed, seeds, o);
}

TEST(ArrivalTimes, UniformSpeedGivesDistanceAlongAxesWithAnisotropicSpacing) {
  const ImageGeometry g = grid(41, 31, 21, Vec3(0.5, 1.0, 2.0));
  const Image<float> speed(g, 1.0f);
  const Vec3 c = g.index_to_physical(Vec3(20, 15, 10));
  const Image<float> T = arrival_times(speed, {c});
  EXPECT_FLOAT_EQ(T.at(20, 15, 10), 0.0f);
  EXPECT_NEAR(T.at(40, 15, 10), 10.0, 1e-4);  // 20 voxels of 0.5 mm
  EXPECT_NEAR(T.at(20, 30, 10), 15.0, 1e-4);  // 15 of 1 mm
  EXPECT_NEAR(T.at(20, 15, 0), 20.0, 1e-4);   // 10 of 2 mm
  // off-axis: first-order upwind never underestimates the Euclidean distance, and overestimates
  // it by well under 15 % (its worst case, the 3-D diagonal of a point source, is ~13 %)
  const double d = (g.index_to_physical(Vec3(30, 25, 15)) - c).norm();
  EXPECT_GT(T.at(30, 25, 15), d * 0.999);
  EXPECT_LT(T.at(30, 25, 15), d * 1.15);
  // twice the speed, half the time
  const Image<float> T2 = arrival_times(Image<float>(g, 2.0f), {c});
  EXPECT_NEAR(T2.at(40, 15, 10), 5.0, 1e-4);
}

TEST(ArrivalTimes, MaxTimeAndSliceRegion) {
  const ImageGeometry g = grid(21, 21, 9);
  const Image<float> speed(g, 1.0f);
  const Vec3 c = g.index_to_physical(Vec3(10, 10, 4));
  const Image<float> T = arrival_times(speed, {c}, {}, 5.0);
  EXPECT_TRUE(std::isfinite(T.at(14, 10, 4)));
  EXPECT_FALSE(std::isfinite(T.at(17, 10, 4)));
  // axial slice k = 4: a one-voxel-thick image at that slice's origin
  MarchRegion axial{2, 4};
  const Image<float> S = arrival_times(speed, {c}, axial);
  EXPECT_EQ(S.geometry.size[2], 1);
  EXPECT_NEAR((S.geometry.origin_mm - g.index_to_physical(Vec3(0, 0, 4))).norm(), 0.0, 1e-9);
  EXPECT_NEAR(S.at(20, 10, 0), 10.0, 1e-4);
  // a seed off the slice, a slice outside
  try {
    (void)arrival_times(speed, {g.index_to_physical(Vec3(10, 10, 2))}, axial);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "--seed");
    EXPECT_NE(std::string(e.what()).find("not on the marched slice 4"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)arrival_times(speed, {c}, MarchRegion{2, 9}), InputError);
}

TEST(ArrivalTimes, BadSeedsAreRefused) {
  const Image<float> speed(grid(8, 8, 8), 1.0f);
  try {
    (void)arrival_times(speed, {});
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "--seed");
    EXPECT_NE(std::string(e.what()).find("no seed"), std::string::npos);
  }
  try {
    (void)arrival_times(speed, {Vec3(3, 3, 3), Vec3(30, 3, 3)});
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("seed 2"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("outside the image"), std::string::npos) << e.what();
  }
}

TEST(Speed, GradientOfARampAndTheSigmoid) {
  // I = 3 x (x in mm): |grad I| = 3 per mm away from the borders
  const ImageGeometry g = grid(40, 30, 20, Vec3(0.8, 1.0, 1.2));
  Image<float> ramp(g);
  for (int64_t k = 0; k < 20; ++k)
    for (int64_t j = 0; j < 30; ++j)
      for (int64_t i = 0; i < 40; ++i) ramp.at(i, j, k) = static_cast<float>(3.0 * 0.8 * static_cast<double>(i));
  const Image<float> G = gradient_magnitude(ramp, 1.0);
  EXPECT_NEAR(G.at(20, 15, 10), 3.0, 0.03);
  try {
    (void)gradient_magnitude(ramp, 0.0);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "--sigma");
  }
  EXPECT_THROW((void)gradient_magnitude(ramp, -1.0), InputError);
  // one-slice images are filtered in 2-D
  const Image<float> thin(grid(20, 20, 1), 5.0f);
  EXPECT_NEAR(gradient_magnitude(thin, 1.0).at(10, 10, 0), 0.0, 1e-4);
  // the sigmoid: 1/2 at beta, fast below it for alpha < 0
  const Image<float> s = sigmoid_speed(G, -0.5, 3.0);
  EXPECT_NEAR(s.at(20, 15, 10), 0.5, 0.02);
  Image<float> two(grid(2, 1, 1));
  two.voxels = {1.0f, 5.0f};
  const Image<float> s2 = sigmoid_speed(two, -0.5, 3.0);
  EXPECT_NEAR(s2.voxels[0], 1.0 / (1.0 + std::exp(-4.0)), 1e-6);
  EXPECT_NEAR(s2.voxels[1], 1.0 / (1.0 + std::exp(4.0)), 1e-6);
  EXPECT_THROW((void)sigmoid_speed(two, 0.0, 1.0), InputError);
}

TEST(Speed, CurvatureAnisotropicSmoothingKeepsAnEdgeAndRemovesNoise) {
  const ImageGeometry g = grid(32, 24, 16, Vec3(1.5, 1.5, 1.5));
  Image<float> im(g);
  uint64_t state = 12345;
  const auto noise = [&] {  // deterministic uniform noise in [-20, 20]
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<float>((static_cast<double>(state >> 11) / 9007199254740992.0 - 0.5) * 40.0);
  };
  for (int64_t k = 0; k < 16; ++k)
    for (int64_t j = 0; j < 24; ++j)
      for (int64_t i = 0; i < 32; ++i) im.at(i, j, k) = (i < 16 ? 0.0f : 300.0f) + noise();
  const Image<float> s = curvature_anisotropic_smooth(im, 5, 1.0);
  double lo = 0.0, hi = 0.0, var_in = 0.0, var_out = 0.0;
  int n = 0;
  for (int64_t k = 4; k < 12; ++k)
    for (int64_t j = 4; j < 20; ++j) {
      lo += s.at(6, j, k);
      hi += s.at(26, j, k);
      var_in += std::pow(im.at(6, j, k) - 0.0, 2);
      var_out += std::pow(s.at(6, j, k) - 0.0, 2);
      ++n;
    }
  EXPECT_NEAR(lo / n, 0.0, 5.0);
  EXPECT_NEAR(hi / n, 300.0, 5.0);
  EXPECT_LT(var_out, 0.5 * var_in);                       // noise reduced
  EXPECT_GT(s.at(19, 12, 8) - s.at(12, 12, 8), 250.0f);  // the edge kept
  EXPECT_THROW((void)curvature_anisotropic_smooth(im, 0, 1.0), InputError);
  EXPECT_THROW((void)curvature_anisotropic_smooth(im, 3, 0.0), InputError);
}

TEST(Speed, SigmoidEstimateOnABrightSphere) {
  // a 350 HU ball of radius 8 mm in 40 HU: K2 ~ 0 inside, K1 = the edge's crest
  const ImageGeometry g = grid(40, 40, 40);
  Image<float> im(g, 40.0f);
  for (int64_t k = 0; k < 40; ++k)
    for (int64_t j = 0; j < 40; ++j)
      for (int64_t i = 0; i < 40; ++i) {
        const double r = (Vec3(static_cast<double>(i), static_cast<double>(j), static_cast<double>(k)) - Vec3(20, 20, 20)).norm();
        im.at(i, j, k) = static_cast<float>(40.0 + 310.0 / (1.0 + std::exp((r - 8.0) / 0.5)));
      }
  const Image<float> G = gradient_magnitude(im, 1.0);
  float crest = 0.0f;
  for (int64_t i = 20; i < 40; ++i) crest = std::max(crest, G.at(i, 20, 20));
  const SigmoidEstimate e = estimate_sigmoid(G, {Vec3(20, 20, 20)});
  EXPECT_EQ(e.rays_used, 64);
  EXPECT_LT(e.inside_gradient, 0.05 * crest);
  // the minimum over rays: a little below the crest sampled along a grid axis (rays between
  // voxel centres see it interpolated)
  EXPECT_LE(e.boundary_gradient, crest * 1.001);
  EXPECT_GT(e.boundary_gradient, 0.9 * crest);
  EXPECT_NEAR(e.beta, 0.5 * (e.boundary_gradient + e.inside_gradient), 1e-9);
  EXPECT_NEAR(e.alpha, -(e.boundary_gradient - e.inside_gradient) / kSigmoidSteepness, 1e-9);
  // the sphere itself, from its centre, automatic stop
  const FastMarchResult r = fast_march(sigmoid_speed(G, e.alpha, e.beta), {Vec3(20, 20, 20)});
  int64_t in = 0, both = 0, truth = 0;
  for (int64_t k = 0; k < 40; ++k)
    for (int64_t j = 0; j < 40; ++j)
      for (int64_t i = 0; i < 40; ++i) {
        const bool t = (Vec3(static_cast<double>(i), static_cast<double>(j), static_cast<double>(k)) - Vec3(20, 20, 20)).norm() <= 8.0;
        const bool m = r.mask.at(i, j, k) != 0;
        truth += t;
        in += m;
        both += t && m;
      }
  EXPECT_GT(2.0 * static_cast<double>(both) / static_cast<double>(in + truth), 0.92);
  EXPECT_TRUE(r.stop.leak_found);
  // no wall anywhere: refused
  EXPECT_THROW((void)estimate_sigmoid(Image<float>(g, 0.0f), {Vec3(20, 20, 20)}), InputError);
}

struct Dice {
  int64_t a = 0, b = 0, both = 0;
  double value() const { return 2.0 * static_cast<double>(both) / static_cast<double>(a + b); }
};

TEST(FastMarchAccuracy, PhantomFromTheAorticInletAlone) {
  PhantomOptions po;  // aorto-iliac, noise 15 HU, PSF 0.6 mm
  po.spacing_mm = Vec3(1.5, 1.5, 1.5);
  po.size = {134, 134, 200};
  const Phantom ph = make_phantom(po);
  Vec3 inlet = Vec3::Zero();
  for (const Landmark& l : ph.landmarks)
    if (l.name == "aortic_inlet") inlet = l.position_mm;
  SigmoidEstimate est;
  const FastMarchResult r = segment(as_float(ph.ct), {inlet}, &est);
  Dice d;
  int64_t vertebra = 0;
  for (size_t n = 0; n < r.mask.voxels.size(); ++n) {
    const bool m = r.mask.voxels[n] != 0, t = ph.lumen.voxels[n] != 0;
    d.a += m;
    d.b += t;
    d.both += m && t;
    if (m && !t && ph.ct.voxels[n] > 600) ++vertebra;
  }
  std::printf("phantom fastmarch: alpha %.3f beta %.3f stop %.2f (leak at %.2f) dice %.4f vertebra voxels %lld\n",
              est.alpha, est.beta, r.stop.stop_time, r.stop.leak_time, d.value(), static_cast<long long>(vertebra));
  EXPECT_GE(d.value(), 0.90);
  EXPECT_EQ(vertebra, 0);
}

TEST(FastMarchAccuracy, PhantomWithCurvatureAnisotropicSmoothingFirst) {
  PhantomOptions po;
  po.spacing_mm = Vec3(1.5, 1.5, 1.5);
  po.size = {134, 134, 200};
  const Phantom ph = make_phantom(po);
  Vec3 inlet = Vec3::Zero();
  for (const Landmark& l : ph.landmarks)
    if (l.name == "aortic_inlet") inlet = l.position_mm;
  // smoothing lowers the lumen's noise gradient; the wall estimate must still find the wall
  SigmoidEstimate raw, est;
  const Image<float> ct = as_float(ph.ct);
  raw = estimate_sigmoid(gradient_magnitude(ct, 1.0), {inlet});
  const FastMarchResult r = segment(curvature_anisotropic_smooth(ct, 3, 1.0), {inlet}, &est);
  EXPECT_LT(est.inside_gradient, raw.inside_gradient);
  EXPECT_NEAR(est.boundary_gradient, raw.boundary_gradient, 0.2 * raw.boundary_gradient);
  Dice d;
  for (size_t n = 0; n < r.mask.voxels.size(); ++n) {
    const bool m = r.mask.voxels[n] != 0, t = ph.lumen.voxels[n] != 0;
    d.a += m;
    d.b += t;
    d.both += m && t;
  }
  EXPECT_GE(d.value(), 0.90);
}

TEST(FastMarchAccuracy, PhantomAxialSliceIn2D) {
  PhantomOptions po;
  po.spacing_mm = Vec3(1.5, 1.5, 1.5);
  po.size = {134, 134, 200};
  const Phantom ph = make_phantom(po);
  // an axial slice through the abdominal aorta at z = 40 mm, seeded on the centreline there
  const int64_t k = std::llround(ph.ct.geometry.physical_to_index(Vec3(0, 0, 40)).z());
  Vec3 seed = Vec3::Zero();
  double best = INFINITY;
  for (const auto& nd : ph.centreline.nodes) {
    const double dz = std::abs(ph.ct.geometry.physical_to_index(nd.position_mm).z() - static_cast<double>(k));
    if (nd.radius_mm > 7.0 && dz < best) {
      best = dz;
      seed = nd.position_mm;
    }
  }
  Vec3 c = ph.ct.geometry.physical_to_index(seed);
  c.z() = static_cast<double>(k);
  seed = ph.ct.geometry.index_to_physical(c);
  SigmoidEstimate est;
  const FastMarchResult r = segment(as_float(ph.ct), {seed}, &est, MarchRegion{2, k});
  ASSERT_EQ(r.mask.geometry.size[2], 1);
  Dice d;
  for (int64_t j = 0; j < 134; ++j)
    for (int64_t i = 0; i < 134; ++i) {
      const bool m = r.mask.at(i, j, 0) != 0, t = ph.lumen.at(i, j, k) != 0;
      d.a += m;
      d.b += t;
      d.both += m && t;
    }
  EXPECT_GE(d.value(), 0.90) << "slice " << k << " mask " << d.a << " truth " << d.b << " stop " << r.stop.stop_time
                              << " leak " << r.stop.leak_found << " at " << r.stop.leak_time << " alpha " << est.alpha
                              << " beta " << est.beta << " rays " << est.rays_used << " K1 " << est.boundary_gradient;
  std::printf("phantom fastmarch 2d (axial slice %lld): dice %.4f\n", static_cast<long long>(k), d.value());
}

TEST(FastMarchAccuracy, RealCtAgainstVmtkLevelSet) {
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta.mha");
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta-final-levelset.mha");
  const auto dir = test::data_dir() / "vmtk-aorta";
  const Image<float> ct = as_float(read_image(dir / "aorta.mha"));
  const Image<float> ls = as_float(read_image(dir / "aorta-final-levelset.mha"));
  ASSERT_TRUE(ct.geometry.same_grid(ls.geometry, 1e-4));
  const ImageGeometry& g = ct.geometry;
  // the level set's bounding box, and the deepest inside voxel in each of five stretches along j
  int64_t lo[3] = {g.size[0], g.size[1], g.size[2]}, hi[3] = {-1, -1, -1};
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i)
        if (ls.at(i, j, k) < 0) {
          const int64_t v[3] = {i, j, k};
          for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], v[a]);
            hi[a] = std::max(hi[a], v[a]);
          }
        }
  ASSERT_EQ(lo[1], 84);
  ASSERT_EQ(hi[1], 178);
  std::vector<float> deepest(5, 0.0f);
  std::vector<Vec3> seeds(5);
  for (int64_t k = lo[2]; k <= hi[2]; ++k)
    for (int64_t j = lo[1]; j <= hi[1]; ++j)
      for (int64_t i = lo[0]; i <= hi[0]; ++i) {
        const size_t q = static_cast<size_t>((j - lo[1]) * 5 / (hi[1] - lo[1] + 1));
        if (ls.at(i, j, k) < deepest[q]) {
          deepest[q] = ls.at(i, j, k);
          seeds[q] = g.index_to_physical(Vec3(static_cast<double>(i), static_cast<double>(j), static_cast<double>(k)));
        }
      }
  for (float d : deepest) ASSERT_LT(d, -2.5f) << "a seed less than 2.5 deep";
  SigmoidEstimate est;
  const FastMarchResult r = segment(ct, seeds, &est);
  Dice d;
  for (int64_t k = lo[2]; k <= hi[2]; ++k)
    for (int64_t j = lo[1]; j <= hi[1]; ++j)
      for (int64_t i = lo[0]; i <= hi[0]; ++i) {
        const bool m = r.mask.at(i, j, k) != 0, t = ls.at(i, j, k) < 0;
        d.a += m;
        d.b += t;
        d.both += m && t;
      }
  EXPECT_EQ(d.b, 11590);
  std::printf("real CT fastmarch: alpha %.3f beta %.3f stop %.2f (leak at %.2f) dice in the box %.4f\n", est.alpha,
              est.beta, r.stop.stop_time, r.stop.leak_time, d.value());
  EXPECT_GE(d.value(), 0.85);
}

}  // namespace
}  // namespace vasculab
