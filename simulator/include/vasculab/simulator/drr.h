#pragma once
// Digitally reconstructed radiographs (simulator/FLUORO.md): a CT's HU turned once into linear
// attenuation (mu, 1/mm), then line integrals of mu along the rays of a C-arm pose (carm.h), by
// exact voxel traversal (Siddon/Jacobs: the integral of the piecewise-constant voxel volume) or
// trilinear sampling (once per slice of the ray's dominant axis, Joseph's method), over row blocks
// on several threads.
#include <cstdint>
#include <string>
#include <vector>

#include <array>

#include "vasculab/modeller/image.h"
#include "vasculab/simulator/carm.h"

namespace vasculab {

/// HU to attenuation. Physical: a bilinear model at 60 keV (NIST XCOM water and ICRU-44 cortical
/// bone; FLUORO.md), air at or below -950 HU taken as 0 (its attenuation, 0.1% of water's, is
/// below a CT's noise about -1000). Plastimatch: exactly `plastimatch drr`'s, mu = 0.022 (1 + HU/1000) per mm for
/// HU > -800, else 0.
enum class HuMode { kPhysical, kPlastimatch };

/// Physical mode's constants: mu of water and of cortical bone at 60 keV (1/mm) and the CT number
/// the bone is taken to have on the CT (HU).
inline constexpr double kMuWater60keVPerMm = 0.02059;
inline constexpr double kMuBone60keVPerMm = 0.3148 * 1.92 / 10.0;
inline constexpr double kBoneHu = 1600.0;

/// mu in 1/mm of a voxel of `hu` under `mode`; never negative.
float mu_per_mm_from_hu(double hu, HuMode mode);
/// "physical" or "plastimatch"; InputError("--hu-mode") otherwise.
HuMode parse_hu_mode(const std::string& name);

/// A volume of mu (1/mm) on the CT's grid, voxels x-fastest as in Image.
struct AttenuationVolume {
  ImageGeometry geometry;
  std::vector<float> mu_per_mm;
  /// When has_nonzero_box: the box of voxels with mu != 0, index ranges [lo, hi) per axis (empty
  /// when every voxel is 0), which exact rays alone traverse; set by make_attenuation_volume.
  /// Otherwise (a volume filled by hand) rays traverse the whole grid.
  bool has_nonzero_box = false;
  std::array<int64_t, 3> nonzero_lo{{0, 0, 0}}, nonzero_hi{{0, 0, 0}};
};
/// Converts every voxel of `ct` (read as HU whatever its pixel type) with `mode`. Throws
/// InputError("CT") for an empty image.
AttenuationVolume make_attenuation_volume(const AnyImage& ct, HuMode mode);

enum class DrrAlgorithm { kExact, kTrilinear };
/// "exact" or "trilinear"; InputError("--algorithm") otherwise.
DrrAlgorithm parse_drr_algorithm(const std::string& name);

struct DrrOptions {
  DrrAlgorithm algorithm = DrrAlgorithm::kExact;
  int threads = 2;  ///< worker threads, >= 1 (the calling thread is one of them)
};

/// Line integrals of mu (unitless, sum of mu x mm) for every pixel: width x height, row v = 0
/// first, u fastest (the orientation plastimatch writes). Pixels outside the collimation hold
/// +infinity (no photon reaches them); rays that miss the volume hold 0.
struct DrrImage {
  int width = 0, height = 0;
  std::vector<float> line_integral;
  float at(int u, int v) const { return line_integral[static_cast<size_t>(v) * width + u]; }
};

/// Renders `volume` in `frame` into `out` (resized as needed: no allocation once sized), with
/// `options.threads` threads over blocks of rows. Throws InputError("--threads") for threads < 1.
void render_drr(const AttenuationVolume& volume, const ProjectionFrame& frame, const DrrOptions& options, DrrImage& out);

/// The exact line integral of `volume` along one ray from `p_from_mm` to `p_to_mm` (LPS mm), the
/// reference the image's pixels use (a segment, so the part of the volume beyond p_to_mm counts
/// not).
double line_integral_exact(const AttenuationVolume& volume, const Vec3& p_from_mm, const Vec3& p_to_mm);

/// Holds the attenuation volume and the last pose's image: render() re-casts rays only when the
/// pose, table, zoom or detector changed since the previous call (the background image of a
/// fluoroscopy run, cached per C-arm pose).
class DrrRenderer {
 public:
  DrrRenderer(AttenuationVolume volume, DrrOptions options);
  /// The image of pose `g` (throws as resolve does); the reference stays valid until the next call.
  const DrrImage& render(const CArmGeometry& g);
  const ProjectionFrame& frame() const { return frame_; }
  const AttenuationVolume& volume() const { return volume_; }
  /// Whether the latest render() reused the cached image, and how many times rays were cast.
  bool last_was_cached() const { return cached_; }
  long renders() const { return renders_; }

 private:
  AttenuationVolume volume_;
  DrrOptions options_;
  ProjectionFrame frame_;
  DrrImage image_;
  bool have_ = false, cached_ = false;
  long renders_ = 0;
};

/// Display image of a DRR, 8-bit grey, width x height row-major as `drr`: attenuation dark as on a
/// clinical fluoroscopy monitor, grey = 255 (L_hi - L) / (L_hi - L_lo) clamped, with L_lo and L_hi
/// the 0.5th and 99.5th percentiles of the exposed pixels' line integrals L; unexposed pixels 0.
std::vector<uint8_t> drr_display_gray8(const DrrImage& drr);

/// Writes `drr`'s line integrals as a PFM ("Pf", little-endian float32), rows in the image's order
/// (row v = 0 first, as plastimatch writes them), atomically. Throws RuntimeError on I/O failure.
void write_pfm(const DrrImage& drr, const std::string& path);
/// Reads a one-channel PFM written as write_pfm (or by plastimatch) back; InputError(path) otherwise.
DrrImage read_pfm(const std::string& path);

}  // namespace vasculab
