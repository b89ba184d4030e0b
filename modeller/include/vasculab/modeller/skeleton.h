#pragma once
// Skeletal points (the thesis's Skeletonisation Tool): voxels whose distance to the background is a
// local maximum, each with the radius (mm) of its maximal inscribed sphere. Positions LPS mm.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "vasculab/modeller/image.h"
#include "vasculab/modeller/mesh.h"

namespace vasculab {

class Progress;

struct SkeletonOptions {
  /// Thinness (mm, >= 0): a local maximum is dropped when radius - thinness < the mean distance of
  /// its in-image 26 neighbours (background neighbours count 0), i.e. its sphere is likely covered
  /// by theirs. 0 keeps the thick skeleton (every local maximum).
  double thinness_mm = 0.0;
  /// Ridge tolerance (mm, >= 0): a voxel still counts as a local maximum when no neighbour's
  /// distance exceeds its own by more than this. 0 is the thesis's non-strict local maximum; a
  /// fraction of a voxel keeps the ridge of a tapering vessel, whose distance rises along its axis
  /// and so has few exact maxima.
  double tolerance_mm = 0.0;
  /// false (default): the outside of the image counts as inside the object, so a vessel cut by
  /// the image border keeps its full radius and centred ridge up to the border (no fragmentation,
  /// no points forced onto the border). true: the outside is background, as a plain distance
  /// transform would have it.
  bool border_is_background = false;
};

/// Skeletal points of a mask: positions (LPS mm, voxel centres), the radius of each (mm: the exact
/// Euclidean distance from the voxel centre to the nearest background voxel centre, anisotropic
/// spacing) and the voxel index each came from. All three vectors have the same size, ordered by
/// voxel offset (k, then j, then i).
struct SkeletalPoints {
  std::vector<Vec3> points_mm;
  std::vector<double> radius_mm;
  std::vector<std::array<int64_t, 3>> index;  ///< voxel (i,j,k); empty when read from a file
};

/// Name of the per-point radius array in VTP files (VMTK's name), mm.
inline constexpr const char* kRadiusArrayName = "MaximumInscribedSphereRadius";

/// Distance map (mm) of a mask (nonzero = inside): for an inside voxel the exact Euclidean
/// distance from its centre to the nearest background voxel centre, 0 on background voxels.
/// Outside the image counts as inside unless `border_is_background` (then a one-voxel frame around
/// the image is background). Throws InputError("mask") when the mask has no inside voxel, or no
/// background voxel at all without `border_is_background` (then every distance is infinite).
/// Memory: 8 bytes per voxel for the exact transform plus the 4-byte map; parallel over k-slices.
Image<float> distance_map_mm(const Image<uint8_t>& mask, bool border_is_background = false,
                             Progress* progress = nullptr);

/// Skeletal points of `mask` (nonzero = inside): inside voxels whose distance is >= that of each of
/// their in-image 26 neighbours (a non-strict local maximum), thinned by `options.thinness_mm`.
/// Throws InputError("--thinness") for a negative or non-finite thinness, InputError("mask") as
/// distance_map_mm does.
SkeletalPoints skeletal_points(const Image<uint8_t>& mask, const SkeletonOptions& options = {},
                               Progress* progress = nullptr);
/// The same from a distance map made by distance_map_mm (0 = background).
SkeletalPoints skeletal_points_from_distance(const Image<float>& distance_mm, const SkeletonOptions& options = {});

/// Points plus the kRadiusArrayName point array (mm).
PointSet to_point_set(const SkeletalPoints& points);
/// Positions and radii from a point set; throws InputError(source) when it has no radius array
/// (kRadiusArrayName, else "Radius"), a radius that is not finite and > 0, or no point.
SkeletalPoints from_point_set(const PointSet& points, const std::string& source);

}  // namespace vasculab
