#pragma once
// The built-in synthetic CT angiogram with exact ground truth: the reference for accuracy tests
// and the demo's input. Anatomy is defined in physical mm (LPS), independent of the grid, so a
// finer or wider grid samples the same body.
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "vasculab/modeller/image.h"
#include "vasculab/modeller/mesh.h"

namespace vasculab {

class Progress;

struct PhantomOptions {
  std::string anatomy = "aorto-iliac";          ///< "aorto-iliac" or "arch"
  std::array<int64_t, 3> size{{200, 200, 300}};  ///< voxels
  Vec3 spacing_mm{1.0, 1.0, 1.0};               ///< mm, > 0
  double noise_hu = 15.0;                       ///< Gaussian noise sigma, HU (>= 0)
  double psf_sigma_mm = 0.6;                    ///< partial-volume Gaussian PSF sigma, mm (>= 0)
  uint64_t seed = 1;                            ///< noise seed
};

struct Landmark {
  std::string name;
  Vec3 position_mm;  ///< LPS
};

struct Phantom {
  Image<int16_t> ct;          ///< HU
  Image<uint8_t> lumen;       ///< ground-truth lumen mask, 1 inside
  Centreline centreline;      ///< ground truth; radius = largest inscribed sphere, mm
  std::vector<Landmark> landmarks;
  std::string parameters_json;  ///< every parameter, as written to phantom.json
};

/// Builds the phantom. Throws InputError naming the option for a bad anatomy, size, spacing,
/// noise or PSF. Deterministic for given options.
Phantom make_phantom(const PhantomOptions& options, Progress* progress = nullptr);

/// Writes ct.mha, lumen.mha, centreline.vtp, landmarks.json and phantom.json into `folder`
/// (created if missing), each atomically.
void write_phantom(const Phantom& phantom, const std::filesystem::path& folder);

}  // namespace vasculab
