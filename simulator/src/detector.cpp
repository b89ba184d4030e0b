// The detector and display chain (detector.h): line integrals to counts (Beer-Lambert), seeded
// counter-based quantum noise, separable Gaussian blur with mirrored edges, log and an inverted
// window/level. Rows are processed in one pass each (sum, transmit, noise, horizontal blur; then
// vertical blur, log, display) so that a 512 x 512 frame stays in cache.
#include "vasculab/simulator/detector.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"

namespace vasculab {

namespace {

constexpr uint64_t kGolden = 0x9E3779B97F4A7C15ull;
constexpr uint64_t kDrawStep = 0xD1B54A32D192ED03ull;

// splitmix64's finaliser: a bijective, well-mixing 64-bit hash
inline uint64_t mix64(uint64_t z) {
  z += kGolden;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

inline uint64_t frame_key(uint64_t seed, uint64_t frame) { return mix64(mix64(seed) ^ (frame * kGolden)); }

inline uint64_t draw_bits(uint64_t key, uint64_t pixel, uint64_t draw) {
  return mix64(key + pixel * kGolden + draw * kDrawStep);
}

// a double in (0, 1) from 53 bits
inline double uniform01(uint64_t bits) { return (static_cast<double>(bits >> 11) + 0.5) * (1.0 / 9007199254740992.0); }

// unit-variance bell from four 16-bit uniforms (Irwin-Hall n = 4, centred and scaled by sqrt(3))
inline float bell(uint64_t bits) {
  const uint32_t s = static_cast<uint32_t>(bits & 0xFFFF) + static_cast<uint32_t>((bits >> 16) & 0xFFFF) +
                     static_cast<uint32_t>((bits >> 32) & 0xFFFF) + static_cast<uint32_t>(bits >> 48);
  // each uniform is (b + 0.5) / 65536: the sum's mean is 2
  return (static_cast<float>(s) * (1.0f / 65536.0f) + 2.0f / 65536.0f - 2.0f) * 1.7320508f;
}

// exact Poisson(lambda) with the draws of one pixel
double poisson(double lam, uint64_t key, uint64_t pixel) {
  if (!(lam > 0.0)) return 0.0;
  uint64_t draw = 0;
  if (lam < 30.0) {
    // inversion: the smallest k whose cumulative probability reaches u
    const double u = uniform01(draw_bits(key, pixel, draw));
    double p = std::exp(-lam), cdf = p;
    int k = 0;
    while (u > cdf && k < 200) {
      ++k;
      p *= lam / k;
      cdf += p;
    }
    return k;
  }
  // transformed rejection with squeeze (Hörmann 1993, "The transformed rejection method for
  // generating Poisson random variables", Insurance: Mathematics and Economics 12:39)
  const double slam = std::sqrt(lam), loglam = std::log(lam);
  const double b = 0.931 + 2.53 * slam;
  const double a = -0.059 + 0.02483 * b;
  const double inv_alpha = 1.1239 + 1.1328 / (b - 3.4);
  const double vr = 0.9277 - 3.6224 / (b - 2.0);
  for (;;) {
    const double U = uniform01(draw_bits(key, pixel, draw++)) - 0.5;
    const double V = uniform01(draw_bits(key, pixel, draw++));
    const double us = 0.5 - std::abs(U);
    const double k = std::floor((2.0 * a / us + b) * U + lam + 0.43);
    if (us >= 0.07 && V <= vr) return k;
    if (k < 0.0 || (us < 0.013 && V > us)) continue;
    if (std::log(V) + std::log(inv_alpha) - std::log(a / (us * us) + b) <= -lam + k * loglam - std::lgamma(k + 1.0))
      return k;
  }
}

// half-sample mirror: ... 1 0 | 0 1 2 ... n-1 | n-1 n-2 ...; any offset
inline int mirror(int i, int n) {
  const int period = 2 * n;
  i %= period;
  if (i < 0) i += period;
  return i < n ? i : period - 1 - i;
}

}  // namespace

uint64_t noise_bits(uint64_t seed, uint64_t frame_index, uint64_t pixel, uint64_t draw) {
  return draw_bits(frame_key(seed, frame_index), pixel, draw);
}

Detector make_detector(const DetectorOptions& o) {
  if (o.width < 1 || o.width > 16384)
    throw InputError("--width", std::to_string(o.width) + " pixels is out of range; accepted: 1..16384");
  if (o.height < 1 || o.height > 16384)
    throw InputError("--height", std::to_string(o.height) + " pixels is out of range; accepted: 1..16384");
  if (!std::isfinite(o.blur_sigma_px) || o.blur_sigma_px < 0.0 || o.blur_sigma_px > 16.0)
    throw InputError("--blur-sigma", format_number(o.blur_sigma_px) + " pixels is out of range; accepted: 0..16");
  if (!std::isfinite(o.min_counts) || o.min_counts <= 0.0)
    throw InputError("--min-counts", format_number(o.min_counts) + " is out of range; accepted: a finite count > 0");
  Detector d;
  d.options = o;
  d.pixels = static_cast<size_t>(o.width) * static_cast<size_t>(o.height);
  d.blur_radius = o.blur_sigma_px > 0.0 ? static_cast<int>(std::ceil(3.0 * o.blur_sigma_px)) : 0;
  std::vector<double> g(static_cast<size_t>(2 * d.blur_radius + 1));
  double sum = 0.0;
  for (int k = -d.blur_radius; k <= d.blur_radius; ++k) {
    const double w = d.blur_radius > 0 ? std::exp(-0.5 * k * k / (o.blur_sigma_px * o.blur_sigma_px)) : 1.0;
    g[static_cast<size_t>(k + d.blur_radius)] = w;
    sum += w;
  }
  for (double w : g) d.blur_kernel.push_back(static_cast<float>(w / sum));
  return d;
}

DetectorFrame make_detector_frame(const Detector& d) {
  DetectorFrame f;
  f.line_integral.assign(d.pixels, 0.0f);
  f.counts.assign(d.pixels, 0.0f);
  f.measured.assign(d.pixels, 0.0f);
  f.display.assign(d.pixels, 0);
  f.scratch.assign(d.blur_radius > 0 ? d.pixels : 0, 0.0f);
  return f;
}

void window_level(const float* values, size_t n, double window, double level, uint8_t* out) {
  const float scale = static_cast<float>(255.0 / window);
  const float top = static_cast<float>(level + 0.5 * window);
  for (size_t i = 0; i < n; ++i) {
    const float v = std::clamp((top - values[i]) * scale, 0.0f, 255.0f);
    out[i] = static_cast<uint8_t>(v + 0.5f);
  }
}

namespace {

// counts of one row from its line integrals
void transmit_row(const Detector& d, const float* L, float* counts, size_t row_start, uint64_t key, float n0) {
  const int w = d.options.width;
  switch (d.options.noise) {
    case DetectorNoise::kNone:
      for (int x = 0; x < w; ++x) counts[x] = n0 * std::exp(-L[x]);
      break;
    case DetectorNoise::kGaussian:
      for (int x = 0; x < w; ++x) {
        const float lam = n0 * std::exp(-L[x]);
        const float z = bell(draw_bits(key, row_start + static_cast<size_t>(x), 0));
        counts[x] = std::max(0.0f, lam + std::sqrt(lam) * z);
      }
      break;
    case DetectorNoise::kPoisson:
      for (int x = 0; x < w; ++x)
        counts[x] = static_cast<float>(poisson(static_cast<double>(n0) * std::exp(-static_cast<double>(L[x])), key,
                                               row_start + static_cast<size_t>(x)));
      break;
  }
}

void blur_row(const Detector& d, const float* in, float* out) {
  const int w = d.options.width, r = d.blur_radius;
  const float* g = d.blur_kernel.data();
  auto border = [&](int x) {
    float s = 0.0f;
    for (int k = -r; k <= r; ++k) s += g[k + r] * in[mirror(x + k, w)];
    out[x] = s;
  };
  const int lo = std::min(r, w), hi = std::max(lo, w - r);
  for (int x = 0; x < lo; ++x) border(x);
  for (int x = lo; x < hi; ++x) {
    float s = 0.0f;
    const float* p = in + x - r;
    for (int k = 0; k <= 2 * r; ++k) s += g[k] * p[k];
    out[x] = s;
  }
  for (int x = hi; x < w; ++x) border(x);
}

// measured log and display of one row of (blurred) counts
void log_display_row(const float* counts, float* measured, uint8_t* display, int w, float log_n0, float min_counts,
                     float top, float scale) {
  for (int x = 0; x < w; ++x) {
    const float m = log_n0 - std::log(std::max(counts[x], min_counts));
    measured[x] = m;
    display[x] = static_cast<uint8_t>(std::clamp((top - m) * scale, 0.0f, 255.0f) + 0.5f);
  }
}

}  // namespace

bool detect_frame(const Detector& d, double photons_per_pixel, double window, double level, uint64_t frame_index,
                  DetectorFrame& f) {
  if (!std::isfinite(photons_per_pixel) || photons_per_pixel <= 0.0 || !std::isfinite(window) || window <= 0.0 ||
      !std::isfinite(level))
    return false;
  const int w = d.options.width, h = d.options.height, r = d.blur_radius;
  const uint64_t key = frame_key(d.options.seed, frame_index);
  const float n0 = static_cast<float>(photons_per_pixel);
  float* counts = f.counts.data();
  // rows: counts, then the horizontal blur into scratch
  for (int y = 0; y < h; ++y) {
    const size_t at = static_cast<size_t>(y) * static_cast<size_t>(w);
    transmit_row(d, f.line_integral.data() + at, counts + at, at, key, n0);
    if (r > 0) blur_row(d, counts + at, f.scratch.data() + at);
  }
  const float log_n0 = std::log(n0), min_counts = static_cast<float>(d.options.min_counts);
  const float top = static_cast<float>(level + 0.5 * window), scale = static_cast<float>(255.0 / window);
  const float* g = d.blur_kernel.data();
  for (int y = 0; y < h; ++y) {
    const size_t at = static_cast<size_t>(y) * static_cast<size_t>(w);
    if (r > 0) {
      // the vertical blur of scratch into this row of counts
      float* out = counts + at;
      const float* src0 = f.scratch.data() + static_cast<size_t>(mirror(y - r, h)) * static_cast<size_t>(w);
      for (int x = 0; x < w; ++x) out[x] = g[0] * src0[x];
      for (int k = 1; k <= 2 * r; ++k) {
        const float gk = g[k];
        const float* src = f.scratch.data() + static_cast<size_t>(mirror(y - r + k, h)) * static_cast<size_t>(w);
        for (int x = 0; x < w; ++x) out[x] += gk * src[x];
      }
    }
    log_display_row(counts + at, f.measured.data() + at, f.display.data() + at, w, log_n0, min_counts, top, scale);
  }
  return true;
}

bool compose_frame(const Detector& d, const FrameInputs& in, uint64_t frame_index, DetectorFrame& f) {
  if (!in.background || !std::isfinite(in.photons_per_pixel) || in.photons_per_pixel <= 0.0 ||
      !std::isfinite(in.window) || in.window <= 0.0 || !std::isfinite(in.level))
    return false;
  for (size_t k = 0; k < in.extra_count; ++k)
    if (!in.extra[k].image) return false;
  // the line integral, row by row so that the inputs stream through cache once
  const size_t w = static_cast<size_t>(d.options.width);
  for (size_t at = 0; at < d.pixels; at += w) {
    float* L = f.line_integral.data() + at;
    const float* bg = in.background + at;
    if (in.instruments) {
      const float* ins = in.instruments + at;
      for (size_t x = 0; x < w; ++x) L[x] = bg[x] + ins[x];
    } else {
      std::copy(bg, bg + w, L);
    }
    for (size_t k = 0; k < in.extra_count; ++k) {
      const float wk = in.extra[k].weight;
      if (wk == 0.0f) continue;
      const float* img = in.extra[k].image + at;
      for (size_t x = 0; x < w; ++x) L[x] += wk * img[x];
    }
  }
  return detect_frame(d, in.photons_per_pixel, in.window, in.level, frame_index, f);
}

}  // namespace vasculab
