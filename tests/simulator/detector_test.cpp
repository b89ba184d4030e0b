// The detector chain (detector.h) against analytic answers: exp/log identities without noise or
// blur, Poisson statistics (variance = mean, P(0) = exp(-lambda)) with fixed seeds, the blur's
// kept sum and Gaussian shape, the window/level map, reproducible noise by (seed, frame), no
// allocation and refusals by name.
#include "vasculab/simulator/detector.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numeric>
#include <string>
#include <vector>

#include "malloc_count.h"
#include "vasculab/common/error.h"

namespace vasculab {
namespace {

Detector detector(int w, int h, DetectorNoise noise, double blur, uint64_t seed = 7) {
  DetectorOptions o;
  o.width = w;
  o.height = h;
  o.noise = noise;
  o.blur_sigma_px = blur;
  o.seed = seed;
  return make_detector(o);
}

struct Stats {
  double mean = 0.0, var = 0.0;
};
Stats stats(const std::vector<float>& v) {
  Stats s;
  for (float x : v) s.mean += x;
  s.mean /= static_cast<double>(v.size());
  for (float x : v) s.var += (x - s.mean) * (x - s.mean);
  s.var /= static_cast<double>(v.size() - 1);
  return s;
}

TEST(Detector, WithoutNoiseOrBlurTheChainIsBeerLambertAndItsLog) {
  const Detector d = detector(64, 48, DetectorNoise::kNone, 0.0);
  DetectorFrame f = make_detector_frame(d);
  std::vector<float> bg(d.pixels), a(d.pixels), b(d.pixels), ins(d.pixels);
  for (size_t i = 0; i < d.pixels; ++i) {
    bg[i] = 0.5f + 3.0f * static_cast<float>(i % 64) / 64.0f;
    a[i] = static_cast<float>(i % 7) * 0.1f;
    b[i] = static_cast<float>(i % 5) * 0.05f;
    ins[i] = (i % 11) == 0 ? 0.8f : 0.0f;
  }
  const WeightedImage extra[2] = {{a.data(), 0.5f}, {b.data(), 2.0f}};
  FrameInputs in;
  in.background = bg.data();
  in.extra = extra;
  in.extra_count = 2;
  in.instruments = ins.data();
  in.photons_per_pixel = 1e4;
  ASSERT_TRUE(compose_frame(d, in, 0, f));
  for (size_t i = 0; i < d.pixels; ++i) {
    const double L = static_cast<double>(bg[i]) + 0.5 * a[i] + 2.0 * b[i] + ins[i];
    ASSERT_NEAR(f.line_integral[i], L, 1e-6);
    ASSERT_NEAR(f.counts[i], 1e4 * std::exp(-L), 1e-5 * 1e4 * std::exp(-L));
    ASSERT_NEAR(f.measured[i], L, 2e-5);
  }
}

TEST(Detector, GaussianNoiseHasTheVarianceOfItsMean) {
  const Detector d = detector(256, 256, DetectorNoise::kGaussian, 0.0);
  DetectorFrame f = make_detector_frame(d);
  std::vector<float> bg(d.pixels, 1.0f);
  FrameInputs in;
  in.background = bg.data();
  in.photons_per_pixel = 1000.0;
  ASSERT_TRUE(compose_frame(d, in, 3, f));
  const double lam = 1000.0 * std::exp(-1.0);
  const Stats s = stats(f.counts);
  const double n = static_cast<double>(d.pixels);
  EXPECT_NEAR(s.mean, lam, 5.0 * std::sqrt(lam / n));
  EXPECT_NEAR(s.var, lam, 5.0 * lam * std::sqrt(2.0 / n));
}

TEST(Detector, PoissonNoiseMatchesPoissonStatisticsAtLowAndHighCounts) {
  const Detector d = detector(256, 256, DetectorNoise::kPoisson, 0.0);
  DetectorFrame f = make_detector_frame(d);
  const double n = static_cast<double>(d.pixels);
  for (double lam : {5.0, 100.0}) {
    std::vector<float> bg(d.pixels, static_cast<float>(std::log(1e4 / lam)));
    FrameInputs in;
    in.background = bg.data();
    in.photons_per_pixel = 1e4;
    ASSERT_TRUE(compose_frame(d, in, 11, f));
    const double lam_f = 1e4 * std::exp(-static_cast<double>(bg[0]));  // lambda as the float L gives it
    const Stats s = stats(f.counts);
    EXPECT_NEAR(s.mean, lam_f, 5.0 * std::sqrt(lam_f / n)) << "lambda " << lam;
    // var of the sample variance of a Poisson: (mu4 - sigma^4 (n-3)/(n-1)) / n, mu4 = lam (1 + 3 lam)
    EXPECT_NEAR(s.var, lam_f, 5.0 * std::sqrt((lam_f * (1.0 + 3.0 * lam_f) - lam_f * lam_f) / n)) << "lambda " << lam;
    // integer counts and one point of the distribution
    const int k0 = static_cast<int>(std::round(lam));
    double hits = 0.0;
    for (float c : f.counts) {
      ASSERT_EQ(c, std::round(c));
      if (static_cast<int>(c) == (lam < 10 ? 0 : k0)) hits += 1.0;
    }
    const double p = lam < 10 ? std::exp(-lam_f) : std::exp(-lam_f + k0 * std::log(lam_f) - std::lgamma(k0 + 1.0));
    EXPECT_NEAR(hits / n, p, 5.0 * std::sqrt(p / n)) << "lambda " << lam;
  }
}

TEST(Detector, BlurKeepsTheSumAndHasTheGaussiansShape) {
  const Detector d = detector(40, 30, DetectorNoise::kNone, 2.0);
  EXPECT_EQ(d.blur_radius, 6);
  DetectorFrame f = make_detector_frame(d);
  // one bright pixel inside, one at a corner: counts 0 elsewhere (L = 60 is below float's counts)
  std::vector<float> bg(d.pixels, 60.0f);
  bg[15 * 40 + 20] = 0.0f;
  bg[0] = 0.0f;
  FrameInputs in;
  in.background = bg.data();
  in.photons_per_pixel = 1000.0;
  ASSERT_TRUE(compose_frame(d, in, 0, f));
  const double sum = std::accumulate(f.counts.begin(), f.counts.end(), 0.0);
  EXPECT_NEAR(sum, 2000.0, 2000.0 * 1e-5);
  // the interior impulse: neighbours fall off as exp(-k^2 / (2 sigma^2))
  const double c0 = f.counts[15 * 40 + 20];
  EXPECT_NEAR(f.counts[15 * 40 + 21] / c0, std::exp(-1.0 / 8.0), 1e-5);
  EXPECT_NEAR(f.counts[17 * 40 + 20] / c0, std::exp(-4.0 / 8.0), 1e-5);
  EXPECT_NEAR(f.counts[16 * 40 + 21] / c0, std::exp(-2.0 / 8.0), 1e-5);
  // a noisy textured frame keeps its sum too
  const Detector dn = detector(40, 30, DetectorNoise::kGaussian, 1.3);
  const Detector d0 = detector(40, 30, DetectorNoise::kGaussian, 0.0);
  DetectorFrame fn = make_detector_frame(dn), f0 = make_detector_frame(d0);
  for (size_t i = 0; i < bg.size(); ++i) bg[i] = static_cast<float>((i * 37) % 17) * 0.1f;
  ASSERT_TRUE(compose_frame(dn, in, 5, fn));
  ASSERT_TRUE(compose_frame(d0, in, 5, f0));  // same seed and frame: same noise before the blur
  EXPECT_NEAR(std::accumulate(fn.counts.begin(), fn.counts.end(), 0.0),
              std::accumulate(f0.counts.begin(), f0.counts.end(), 0.0), 1e-5 * std::accumulate(f0.counts.begin(), f0.counts.end(), 0.0));
}

TEST(Detector, WindowLevelMapsTheWindowOntoTheGreysInverted) {
  const float v[] = {1.0f, 2.0f, 3.0f, 0.0f, 9.0f, 2.5f};
  uint8_t out[6];
  window_level(v, 6, 2.0, 2.0, out);  // window [1, 3]
  EXPECT_EQ(out[0], 255);  // least attenuation: white
  EXPECT_EQ(out[1], 128);  // 127.5 rounds up
  EXPECT_EQ(out[2], 0);    // most attenuation: black
  EXPECT_EQ(out[3], 255);  // clamped
  EXPECT_EQ(out[4], 0);
  EXPECT_EQ(out[5], 64);   // 255 * 0.25 = 63.75
  // the frame's display is the window/level of its measured image
  const Detector d = detector(16, 16, DetectorNoise::kGaussian, 0.7);
  DetectorFrame f = make_detector_frame(d);
  std::vector<float> bg(d.pixels, 2.0f);
  FrameInputs in;
  in.background = bg.data();
  in.window = 3.0, in.level = 1.5;
  ASSERT_TRUE(compose_frame(d, in, 1, f));
  std::vector<uint8_t> expect(d.pixels);
  window_level(f.measured.data(), d.pixels, 3.0, 1.5, expect.data());
  EXPECT_EQ(f.display, expect);
}

TEST(Detector, NoiseIsAFunctionOfSeedAndFrameIndex) {
  const Detector d = detector(32, 32, DetectorNoise::kGaussian, 0.7, 42);
  DetectorFrame a = make_detector_frame(d), b = make_detector_frame(d);
  std::vector<float> bg(d.pixels, 2.0f);
  FrameInputs in;
  in.background = bg.data();
  ASSERT_TRUE(compose_frame(d, in, 9, a));
  ASSERT_TRUE(compose_frame(d, in, 8, b));
  ASSERT_TRUE(compose_frame(d, in, 9, b));  // the same frame again, after another
  EXPECT_EQ(a.counts, b.counts);
  EXPECT_EQ(a.display, b.display);
  ASSERT_TRUE(compose_frame(d, in, 10, b));
  EXPECT_NE(a.counts, b.counts);
  const Detector d2 = detector(32, 32, DetectorNoise::kGaussian, 0.7, 43);
  DetectorFrame c = make_detector_frame(d2);
  ASSERT_TRUE(compose_frame(d2, in, 9, c));
  EXPECT_NE(a.counts, c.counts);
  EXPECT_EQ(noise_bits(1, 2, 3, 4), noise_bits(1, 2, 3, 4));
  EXPECT_NE(noise_bits(1, 2, 3, 4), noise_bits(1, 2, 3, 5));
}

TEST(Detector, ComposeAllocatesNothing) {
  if (!test::malloc_counting_available()) GTEST_SKIP() << "allocations are not counted under a sanitizer";
  for (DetectorNoise noise : {DetectorNoise::kGaussian, DetectorNoise::kPoisson}) {
    const Detector d = detector(64, 64, noise, 1.0);
    DetectorFrame f = make_detector_frame(d);
    std::vector<float> bg(d.pixels, 3.0f), c(d.pixels, 0.5f);
    const WeightedImage extra[1] = {{c.data(), 0.3f}};
    FrameInputs in;
    in.background = bg.data();
    in.extra = extra;
    in.extra_count = 1;
    test::start_counting_mallocs();
    for (uint64_t k = 0; k < 5; ++k) compose_frame(d, in, k, f);
    EXPECT_EQ(test::stop_counting_mallocs(), 0);
  }
}

TEST(Detector, BadOptionsAndInputsAreRefused) {
  auto refuses = [](DetectorOptions o, const std::string& name) {
    try {
      make_detector(o);
      ADD_FAILURE() << "accepted " << name;
    } catch (const InputError& e) {
      EXPECT_EQ(e.subject(), name);
      EXPECT_NE(std::string(e.what()).find("accepted"), std::string::npos) << e.what();
    }
  };
  DetectorOptions o;
  o.width = 0;
  refuses(o, "--width");
  o = {};
  o.height = 20000;
  refuses(o, "--height");
  o = {};
  o.blur_sigma_px = -1.0;
  refuses(o, "--blur-sigma");
  o = {};
  o.min_counts = 0.0;
  refuses(o, "--min-counts");
  const Detector d = detector(8, 8, DetectorNoise::kNone, 0.0);
  DetectorFrame f = make_detector_frame(d);
  FrameInputs in;
  EXPECT_FALSE(compose_frame(d, in, 0, f));  // no background
  std::vector<float> bg(d.pixels, 1.0f);
  in.background = bg.data();
  in.photons_per_pixel = 0.0;
  EXPECT_FALSE(compose_frame(d, in, 0, f));
  in.photons_per_pixel = 100.0;
  in.window = -1.0;
  EXPECT_FALSE(compose_frame(d, in, 0, f));
}

}  // namespace
}  // namespace vasculab
