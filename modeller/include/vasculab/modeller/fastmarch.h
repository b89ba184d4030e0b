#pragma once
// Fast-marching segmentation (the thesis's Fast Marching Segmentation Tool, section 4.3.2): a front
// grows from seed points at the speed of a speed image, the sigmoid of the gradient magnitude, so
// it runs fast inside the vessel (low gradient) and stalls on its wall (high gradient). The mask
// is every voxel the front reached by the stop time.
//
// Pipeline: float image -> optional curvature-anisotropic diffusion -> gradient magnitude by
// recursive Gaussian (sigma in mm) -> sigmoid speed -> arrival times (first-order upwind fast
// marching, anisotropic spacing, binary heap) -> stop time (given, or automatic) -> mask.
//
// Automatic sigmoid (estimate_sigmoid), the thesis's rule: K2 = the average gradient inside the
// object, K1 = the minimum gradient on its boundary; as in ITK's guide beta = (K1 + K2) / 2, and
// alpha = -(K1 - K2) / kSigmoidSteepness (negative: speed is high where the gradient is low).
//  - K2: mean gradient over balls of radius 1.5 mm (at least the 6 neighbours) around the seeds.
//  - K1: rays are cast from every seed (64 Fibonacci directions in 3-D, 32 in the slice plane in
//    2-D) and walked outwards in quarter-voxel steps up to 40 mm or the image's edge, noting
//    every crest of the gradient (a local maximum above the interior's mean + 4 standard
//    deviations, passed by half a voxel). A ray's wall is its first crest of at least 0.3 times
//    the median over rays of each ray's highest crest (this skips residual noise bumps inside
//    the lumen, e.g. after smoothing); K1 = the minimum over the rays' walls.
//  - ITK's guide divides by 6 (speed 0.047 on the weakest wall); we divide by 16 (speed 3.4e-4
//    there, 0.9997 at K2) so that the wall holds the front for far longer than the lumen takes
//    to fill: measured on the phantom, one seed at the aortic inlet fills the whole aorto-iliac
//    tree before the front leaks (Dice 0.98 on the 1.5 mm grid); with 6 it leaked at t ~ 65,
//    long before the tree was full (Dice 0.46). Limit: on the 1 mm grid the thin tissue gap
//    between the SMA and the aorta gives way at t ~ 198, before the iliacs are full (Dice 0.87
//    from the inlet alone); seeding also the aortic bifurcation and both femoral access points
//    gives 0.95 there.
//
// Automatic stop (automatic_stop_time): V(t) = number of voxels with arrival time <= t, from a
// histogram of arrival times with bins of width dt = half the smallest in-region spacing (time
// unit: mm at speed 1); g_b = voxels per bin, smoothed over 5 bins. From t = 30 on, m_b = the
// median of g over the trailing 30 time units. A leak is the first bin where g_b > 3 m_b (the
// front's growth jumps: it broke into open tissue, where the speed is high again) and which is
// confirmed by V growing by more than 30 % within the next 15 time units (a flood, not a wider
// stretch of vessel). The stop time is the end of the last bin before it, in the trailing window,
// with g <= 1.5 m_b: where the wall still held. When marching with an automatic stop the march
// itself ends once the leak is confirmed, so a large volume is never flooded whole. Without any
// leak (the front filled everything it could reach), the stop is the deepest valley of g after
// t = 30. Then the knee: if some t >= 30 with 2t <= that stop has V(2t) <= 1.02 V(t) (the lumen
// is full and the front only creeps into the wall), the first such t is the stop instead; this
// matters where the wall holds for very long (on one slice in 2-D) and the slow creep would
// otherwise eat through it. Times beyond 2^22 bins are not followed (the march ends there).
//
// Crest completion (complete_to_crest): the front stops where the speed drops, about where the
// gradient passes beta, which is inside the wall's gradient crest (the half-way intensity, where
// a lumen's surface lies). The mask is therefore grown outwards, layer by layer, by up to
// `edge_reach_mm` (default 3 mm, in whole layers of the smallest spacing): a 6-neighbour joins
// when its speed is lower than that of the voxel it grows from (higher gradient) and the crest,
// the peak of a parabola through that voxel, the neighbour and the next voxel out along the
// same axis, lies at or beyond the neighbour. edge_reach_mm = 0 gives the plain mask
// arrival <= stop time. Measured (reach 0 -> 3 mm): phantom at 1.5 mm Dice 0.82 -> 0.98, real CT
// 0.58 -> 0.96.
#include <cstdint>
#include <limits>
#include <optional>
#include <vector>

#include "vasculab/modeller/image.h"

namespace vasculab {

class Progress;

/// Slope divisor of the automatic sigmoid: alpha = -(K1 - K2) / kSigmoidSteepness.
constexpr double kSigmoidSteepness = 16.0;

/// Smooths `image` with ITK's CurvatureAnisotropicDiffusionImageFilter: `iterations` steps (>= 1)
/// with conductance `conductance` (> 0; lower keeps edges sharper) and the stable time step
/// min spacing / 2^(N+1) (N = 3, or 2 for a one-slice image). Same grid. Throws InputError
/// ("--smooth-iterations" / "--smooth-conductance") for bad values.
Image<float> curvature_anisotropic_smooth(const Image<float>& image, int iterations, double conductance,
                                          Progress* progress = nullptr);

/// Gradient magnitude (intensity units per mm) by ITK's GradientMagnitudeRecursiveGaussianImageFilter
/// with Gaussian sigma `sigma_mm` (> 0, in physical mm). Images thinner than 4 voxels along one
/// axis are filtered slice by slice in 2-D. Throws InputError("--sigma", ...) for sigma <= 0 and
/// InputError("image", ...) for an image thinner than 4 voxels along two axes.
Image<float> gradient_magnitude(const Image<float>& image, double sigma_mm, Progress* progress = nullptr);

/// speed = 1 / (1 + exp(-(G - beta) / alpha)) per voxel, G the gradient magnitude. alpha must be
/// non-zero (negative: fast where the gradient is low); InputError("--alpha") otherwise.
Image<float> sigmoid_speed(const Image<float>& gradient, double alpha, double beta);

/// A 2-D slice to march on: index axis `axis` (0 = i sagittal, 1 = j coronal, 2 = k axial) held
/// at `index`. axis < 0 means the whole volume (3-D).
struct MarchRegion {
  int axis = -1;
  int64_t index = 0;
};

struct SigmoidEstimate {
  double alpha = 0.0;               ///< negative, gradient units
  double beta = 0.0;                ///< gradient units
  double inside_gradient = 0.0;     ///< K2: mean gradient around the seeds
  double boundary_gradient = 0.0;   ///< K1: minimum wall-crest gradient over the rays (robust)
  int rays_used = 0;                ///< rays that found a wall
};

/// Estimates the sigmoid from the seeds (LPS mm) on the gradient-magnitude image, as described at
/// the top of this header. `region` restricts the rays to the slice plane in 2-D. Throws
/// InputError("--seed", ...) when there is no seed, a seed is outside the image, or no ray finds
/// a wall (then give --alpha and --beta).
SigmoidEstimate estimate_sigmoid(const Image<float>& gradient, const std::vector<Vec3>& seeds_lps,
                                 const MarchRegion& region = {});

/// Arrival times of the front (time units: mm at speed 1) started at the voxels nearest to the
/// seeds (time 0), over the whole volume or one slice: first-order upwind (6 neighbours, each
/// axis with its own spacing), binary heap. `stop_after_leak` ends the march once the automatic
/// stop rule has confirmed a leak. The result covers only the marched
/// region (the slice as a one-voxel-thick image with its own origin) and holds +inf where the
/// front never arrived (beyond `max_time`, or speed 0). Speeds below 1e-12 count as 1e-12.
/// Throws InputError("--seed", ...) for no seed, a seed outside the image or (2-D) off the slice;
/// InputError("--slice", ...) for a slice outside the image.
Image<float> arrival_times(const Image<float>& speed, const std::vector<Vec3>& seeds_lps,
                           const MarchRegion& region = {},
                           double max_time = std::numeric_limits<double>::infinity(),
                           Progress* progress = nullptr, bool stop_after_leak = false);

struct StopAnalysis {
  double stop_time = 0.0;     ///< chosen stop time
  bool leak_found = false;    ///< a leak was detected; stop_time is the valley before it
  double leak_time = 0.0;     ///< time the jump in growth was detected (when leak_found)
  bool knee = false;          ///< stopped at the knee of V(t), before the leak's stop
  int64_t volume_voxels = 0;  ///< voxels with arrival time <= stop_time
};

/// Automatic stop time from an arrival-time map over `region` (the rule at the top of this
/// header). volume_voxels counts arrival <= stop_time.
StopAnalysis automatic_stop_time(const Image<float>& arrival, const MarchRegion& region = {});

/// Grows `mask` (1 inside) outwards by at most `reach_mm` (whole layers of the smallest spacing)
/// up the wall's gradient to its crest (the rule at the top of this header). `speed_region` is
/// the speed over the mask's grid.
void complete_to_crest(Image<uint8_t>& mask, const Image<float>& speed_region, double reach_mm);

struct FastMarchOptions {
  std::optional<double> stop_time;  ///< time units (mm at speed 1); unset: automatic
  MarchRegion region;               ///< whole volume (default) or one slice
  double edge_reach_mm = 3.0;       ///< crest completion reach, mm (0: mask = arrival <= stop only)
};

struct FastMarchResult {
  Image<uint8_t> mask;    ///< over the marched region (the slice in 2-D), 1 inside
  Image<float> arrival;   ///< arrival times over the marched region, +inf where not reached
  StopAnalysis stop;      ///< stop time used (given or automatic); volume_voxels = mask's count
};

/// Marches from the seeds on `speed`, stops at options.stop_time or automatically, and returns
/// the mask of arrival <= stop, completed to the wall's crest. Throws like arrival_times.
FastMarchResult fast_march(const Image<float>& speed, const std::vector<Vec3>& seeds_lps,
                           const FastMarchOptions& options = {}, Progress* progress = nullptr);

}  // namespace vasculab
