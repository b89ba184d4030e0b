#pragma once
// Reconstruction of a lumen from skeletal spheres or a centreline (the thesis's reconstruction
// from skeletal points), with an optional closing that merges the spheres into a smooth lumen.
#include <vector>

#include "vasculab/modeller/image.h"
#include "vasculab/modeller/mesh.h"

namespace vasculab {

class Progress;

/// A grid with the given spacing (mm, > 0 each), identity direction, covering every sphere
/// (centre +- radius) plus `margin_mm` (>= 0) on each side, centred on that box. Throws
/// InputError("--spacing") for a bad spacing, InputError("--margin") for a bad margin and
/// InputError("points") for no sphere, a bad radius or a grid over 2^31 voxels.
ImageGeometry grid_around_spheres(const std::vector<Vec3>& centres_mm, const std::vector<double>& radii_mm,
                                  const Vec3& spacing_mm, double margin_mm);

/// Union of spheres on grid `g`: a voxel is 1 when its centre lies strictly inside some sphere
/// (|x - c| < r), else 0, so a sphere whose radius is the distance to the nearest background voxel
/// centre (skeletal_points) never covers a background voxel (r^2 is shrunk by a relative 1e-6 so
/// radii rounded to float keep that voxel out). Centres LPS mm, radii mm (> 0; sizes equal):
/// InputError("points") otherwise. Any direction matrix; parts outside the grid are clipped. Cost
/// proportional to the spheres' voxel volume; parallel over k-slabs.
Image<uint8_t> draw_spheres(const ImageGeometry& g, const std::vector<Vec3>& centres_mm,
                            const std::vector<double>& radii_mm, Progress* progress = nullptr);

/// Union of the round cones along every edge of a centreline (the convex hull of the two end
/// spheres of each edge, radius varying linearly): a voxel is 1 when its centre is strictly inside
/// one; a node on no edge is drawn as its sphere. Any direction matrix. Radii mm (finite, >= 0:
/// InputError("centreline") otherwise). Cost proportional to the cones' bounding-box volume.
Image<uint8_t> draw_centreline_tubes(const ImageGeometry& g, const Centreline& centreline,
                                     Progress* progress = nullptr);

}  // namespace vasculab
