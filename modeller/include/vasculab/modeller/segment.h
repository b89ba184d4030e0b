#pragma once
// Basic segmentation: intensity thresholds and connected components of binary masks.
#include <cstdint>
#include <optional>
#include <vector>

#include "vasculab/modeller/image.h"

namespace vasculab {

/// Binary mask of the voxels whose value v satisfies lower <= v <= upper (1 inside, 0 outside),
/// on the image's grid. Throws InputError("--lower", ...) when lower > upper or either is not finite.
Image<uint8_t> threshold_mask(const AnyImage& image, double lower, double upper);

/// The image with its values kept inside [lower, upper] and every other voxel set to
/// `background` (default: the image's minimum value), same voxel type and grid. Throws like
/// threshold_mask.
AnyImage threshold_keep(const AnyImage& image, double lower, double upper,
                        std::optional<double> background = std::nullopt);

/// Voxel neighbourhood for connectivity: 6 (faces), 18 (faces and edges) or 26 (all).
/// Throws InputError("--connectivity", ...) for any other number.
void check_connectivity(int connectivity);

/// Labels of the connected components of the non-zero voxels of `mask` (0 = background, labels
/// 1..N ordered by decreasing size, ties by first voxel in x-fastest order). `sizes_out`, when
/// given, receives the sizes in voxels: sizes_out[l-1] is label l's.
Image<int32_t> label_components(const Image<uint8_t>& mask, int connectivity,
                                std::vector<int64_t>* sizes_out = nullptr);

struct ComponentsOptions {
  int connectivity = 26;          ///< 6, 18 or 26
  std::vector<Vec3> seeds_lps;    ///< keep the components holding these points (LPS mm)
  int largest = 0;                ///< or: keep the N largest components (N >= 1)
};

struct ComponentsResult {
  Image<uint8_t> mask;                ///< kept components, 1 inside
  std::vector<int64_t> sizes;         ///< every component's size in voxels, largest first
  std::vector<int32_t> kept_labels;   ///< labels kept (1 = largest), ascending
};

/// Keeps the components of `mask` that hold a seed (nearest voxel to each LPS point), or the
/// `largest` N. Exactly one of seeds / largest must be given (InputError "--seed"/"--largest"
/// otherwise). A seed outside the image or on a background voxel throws InputError("--seed", ...)
/// naming the seed's number (1-based), its position and its voxel.
ComponentsResult keep_components(const Image<uint8_t>& mask, const ComponentsOptions& options);

}  // namespace vasculab
