#pragma once
// Centrelines with radii from a mask, skeletal points or a surface mesh: skeletal points ->
// centreline graph -> branches, then each branch resampled, smoothed and recentred inside the
// lumen, with radii measured again at the final points. Positions LPS mm, radii mm.
#include <optional>
#include <vector>

#include "vasculab/modeller/centreline_graph.h"
#include "vasculab/modeller/image.h"
#include "vasculab/modeller/mesh.h"
#include "vasculab/modeller/skeleton.h"

namespace vasculab {

class Progress;

struct CentrelineOptions {
  SkeletonOptions skeleton;          ///< thinness, ridge tolerance and border handling of the skeletal points
  CentrelineGraphOptions graph;      ///< MST, merging, pruning, loops
  /// Point spacing along each branch, mm (0: the smallest voxel spacing of the mask, or the
  /// points' median nearest-neighbour distance for bare skeletal points).
  double spacing_mm = 0.0;
  /// Smoothing passes (each a Laplacian step with weight 0.5, ends and junctions fixed), followed
  /// by recentring in the lumen when a mask is known. 0 keeps the skeletal positions.
  int smooth_iterations = 10;
  bool recentre = true;              ///< move points to their cross-section's centroid (mask known)
  std::optional<Vec3> root_mm;       ///< root: the node nearest this point (else the largest end)
};

/// A centreline of `mask` (nonzero = lumen). Radii: the distance map at each final point, or the
/// exact distance to `surface` (LPS mm) when one is given. Every point lies inside the mask.
/// Throws InputError as skeletal_points and build_centreline_graph do.
Centreline centreline_from_mask(const Image<uint8_t>& mask, const CentrelineOptions& options = {},
                                const SurfaceMesh* surface = nullptr, Progress* progress = nullptr);

/// A centreline from skeletal points alone (no recentring unless `mask` is given; radii then come
/// from the mask's distance map or `surface`, else interpolated from the points' radii).
Centreline centreline_from_points(const SkeletalPoints& points, const CentrelineOptions& options = {},
                                  const Image<uint8_t>* mask = nullptr, const SurfaceMesh* surface = nullptr,
                                  Progress* progress = nullptr);

/// Voxel spacing (mm) used for a surface when none is given: a fifth of the smallest expected
/// radius (the 5th percentile of skeletal radii on a coarse trial grid), at least 1/400 of the
/// bounding box's largest side and large enough to keep the grid under 40 million voxels.
double default_surface_voxel_mm(const SurfaceMesh& surface);

/// A centreline of a closed (or nearly closed: holes are capped) lumen surface in LPS mm:
/// voxelised at `voxel_mm` (0: options.spacing_mm, and when that is 0 too,
/// default_surface_voxel_mm) with a margin, then centreline_from_mask
/// with exact distances to the surface as radii. Throws InputError("surface") for an empty mesh.
Centreline centreline_from_surface(const SurfaceMesh& surface, const CentrelineOptions& options = {},
                                   double voxel_mm = 0.0, Progress* progress = nullptr);

/// Inside mask of a surface on grid `g` (identity direction required): a voxel is 1 when its
/// centre is inside the surface (VTK's polydata-to-stencil scan conversion; boundary loops are
/// capped first). Throws InputError("surface") for an empty mesh.
Image<uint8_t> voxelise_surface(const SurfaceMesh& surface, const ImageGeometry& g);

/// Exact distance (mm) from each point to the nearest point of the surface's triangles.
std::vector<double> distance_to_surface_mm(const SurfaceMesh& surface, const std::vector<Vec3>& points_mm);

}  // namespace vasculab
