#pragma once
// Overlap and surface-distance measures between two segmentations on the same grid
// (`vasculab compare`). Distances in mm, from exact Euclidean distance transforms.
#include <cstdint>
#include <optional>
#include <string>

#include "vasculab/modeller/image.h"
#include "vasculab/modeller/preprocess.h"

namespace vasculab {

class Progress;

/// Turns a level-set image into a 0/1 mask: inside where value < level (`inside_negative`, as
/// VMTK writes them) or value > level (otherwise). Voxels exactly at the level are outside.
Image<uint8_t> mask_from_level(const AnyImage& image, double level, bool inside_negative);

struct CompareOptions {
  /// Compare only inside this index box (inclusive, clipped to the grid; InputError("--box") when
  /// it misses the grid). Unset: the whole grid.
  std::optional<IndexBox> box;
  Progress* progress = nullptr;  ///< may be nullptr
};

/// What compare_masks measures. Volumes count voxels inside (nonzero) within the compared region.
/// Surface voxels are inside voxels with at least one of their six face neighbours outside the
/// mask (the outside of the compared region counts as outside). Surface distances: from every
/// surface voxel centre of A to the nearest surface voxel centre of B and from every surface voxel
/// of B to the nearest of A, pooled into one list of |SA|+|SB| distances (symmetric).
struct CompareResult {
  int64_t voxels_a = 0, voxels_b = 0, voxels_both = 0;  ///< inside A, inside B, inside both
  double volume_a_mm3 = 0, volume_b_mm3 = 0;
  double dice = 0;     ///< 2|A∩B|/(|A|+|B|); 1 when both are empty
  double jaccard = 0;  ///< |A∩B|/|A∪B|; 1 when both are empty
  /// (|B|-|A|)/|A|*100: positive when B is larger than A (A is the reference); NaN when A is empty.
  double volume_difference_percent = 0;
  int64_t surface_voxels_a = 0, surface_voxels_b = 0;
  double mean_surface_distance_mm = 0;  ///< mean of the pooled distances
  /// 95th percentile of the pooled distances, nearest rank: the ceil(0.95*n)-th smallest.
  double hd95_mm = 0;
  double hausdorff_mm = 0;  ///< largest pooled distance (the symmetric Hausdorff distance)
  // surface distances are 0 when both masks are empty and +infinity when exactly one is.
};

/// Compares mask `a` (the reference) with mask `b` (nonzero = inside) on the same grid
/// (ImageGeometry::same_grid within 1e-4, else InputError naming both grids' difference).
CompareResult compare_masks(const Image<uint8_t>& a, const Image<uint8_t>& b, const CompareOptions& options = {});

/// Empty when the grids match within `tol` (size exactly; spacing, origin in mm; direction
/// unitless); otherwise a sentence naming what differs with both values, e.g.
/// "spacing differs: 1,1,1 mm vs 0.5,1,1 mm".
std::string grid_difference(const ImageGeometry& a, const ImageGeometry& b, double tol = 1e-4);

}  // namespace vasculab
