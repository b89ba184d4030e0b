#pragma once
// The detector and display chain of the simulated fluoroscope (issue 10): a line-integral image
// (dimensionless mu * length) through Beer-Lambert transmission, quantum noise at a dose level,
// scintillator blur, the log transform and a window/level display, inverted as clinical
// fluoroscopy shows it (attenuating material dark). Images are float, row-major, W x H:
// pixel (x, y) at index y * W + x. A const Detector (size, options, blur kernel) and a mutable
// DetectorFrame (preallocated buffers) as everywhere in the simulator: compose_frame() never
// throws and allocates nothing. Noise is a function of (seed, frame index, pixel) only, so any
// frame can be reproduced. The chain is written down in CONTRAST.md.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace vasculab {

/// Quantum noise of the detected counts.
enum class DetectorNoise {
  kNone,      ///< the expected counts N0 exp(-L)
  kGaussian,  ///< counts + sqrt(counts) z, z a unit-variance bell from four uniforms (fast; good above ~20 counts)
  kPoisson,   ///< exact Poisson samples (inversion below 30 counts, Hörmann's PTRS above; slower)
};

struct DetectorOptions {
  int width = 512, height = 512;       ///< pixels (1..16384 each)
  DetectorNoise noise = DetectorNoise::kGaussian;
  /// Gaussian blur of the detected counts (scintillator light spread and the pixel's aperture),
  /// standard deviation in pixels (0..16; 0: none). Kernel radius ceil(3 sigma), edges mirrored,
  /// which keeps the image's sum.
  double blur_sigma_px = 0.7;
  /// Counts below this are read as this before the log (a count of 0 has no logarithm), quanta (> 0).
  double min_counts = 0.5;
  uint64_t seed = 1;                   ///< noise seed
};

struct Detector {
  DetectorOptions options;
  size_t pixels = 0;                   ///< width * height
  int blur_radius = 0;                 ///< kernel half-width, pixels
  std::vector<float> blur_kernel;      ///< 2 blur_radius + 1 weights summing to 1
};

/// A detector with `options`. Throws InputError naming the option ("--width", "--height",
/// "--blur-sigma", "--min-counts") for a value out of range.
Detector make_detector(const DetectorOptions& options);

/// Every per-frame buffer (width * height each), allocated once by make_detector_frame.
struct DetectorFrame {
  std::vector<float> line_integral;    ///< the summed line integral L (dimensionless)
  std::vector<float> counts;           ///< detected quanta per pixel after noise and blur
  std::vector<float> measured;         ///< -ln(counts / N0): the log image, what DSA subtracts
  std::vector<uint8_t> display;        ///< 8-bit display image, 0 black
  std::vector<float> scratch;          ///< the blur's intermediate
};

DetectorFrame make_detector_frame(const Detector& detector);

/// A line-integral image and its weight in the sum (e.g. a contrast segment's path-length image,
/// mm, weighted by concentration times the agent's mu per mm).
struct WeightedImage {
  const float* image = nullptr;        ///< width * height values
  float weight = 1.0f;
};

/// What one frame is made of. `background` (required) and `instruments` (may be null) are line
/// integrals (dimensionless), `extra` images are added with their weights.
struct FrameInputs {
  const float* background = nullptr;
  const WeightedImage* extra = nullptr;
  size_t extra_count = 0;
  const float* instruments = nullptr;
  /// Unattenuated quanta per pixel per frame, N0 (> 0): the dose level of the frame.
  double photons_per_pixel = 30000.0;
  /// Display window over the measured log image (> 0) and its centre: L <= level - window/2 is
  /// white (255), L >= level + window/2 black (0).
  double window = 4.0, level = 4.0;
};

/// Composes and detects one frame: L = background + sum(weight_k image_k) + instruments, counts =
/// N0 exp(-L) with noise drawn from (seed, frame_index), blurred, measured = -ln(max(counts,
/// min_counts) / N0), display = the inverted window/level of measured. Fills every buffer of
/// `frame`. Returns false, touching nothing, for a null background or an N0 or window that is not
/// finite and > 0 (a real-time path does not throw). No allocation.
bool compose_frame(const Detector& detector, const FrameInputs& inputs, uint64_t frame_index, DetectorFrame& frame);

/// The detection part alone, from frame.line_integral as it stands (same law as compose_frame).
bool detect_frame(const Detector& detector, double photons_per_pixel, double window, double level, uint64_t frame_index,
                  DetectorFrame& frame);

/// The inverted window/level map of `n` log-domain values: out = round(255 (level + window/2 - L)
/// / window) clamped to 0..255, so attenuation is dark. No allocation.
void window_level(const float* values, size_t n, double window, double level, uint8_t* out);

/// The seeded counter-based generator behind the noise: 64 well-mixed bits for (seed, frame,
/// pixel, draw). Pure; exposed for tests.
uint64_t noise_bits(uint64_t seed, uint64_t frame_index, uint64_t pixel, uint64_t draw);

}  // namespace vasculab
