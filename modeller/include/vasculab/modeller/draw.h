#pragma once
// Drawing geometry into volumes (the thesis's vtkPolyVoxelFilter and its Points, Lines, Splines,
// Objects, Planes, Spheres and Boxes tools) and filling closed splines drawn on slices. All
// geometry is LPS mm and is mapped through the image's full geometry (direction matrix included),
// so an oblique grid is drawn correctly.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "vasculab/modeller/image.h"
#include "vasculab/modeller/mesh.h"
#include "vasculab/modeller/thesis_formats.h"

namespace vasculab {

class Progress;

/// Sets the voxel nearest each point (LPS mm) to `value`; points outside the grid are skipped.
/// Returns how many points landed inside.
size_t draw_points(Image<float>& image, const std::vector<Vec3>& points_mm, double value);

/// Rasterises the polyline through `points_mm` (LPS mm; closed joins the last point to the first):
/// each segment is sampled every half of the smallest voxel spacing or closer and the nearest voxel
/// of each sample is set. With `values` (one per point) the drawn value is interpolated linearly
/// along each segment; otherwise every voxel gets `value`. Throws InputError("values", ...) for a
/// value count that is neither 0 nor the point count.
void draw_polyline(Image<float>& image, const std::vector<Vec3>& points_mm, const std::vector<double>& values,
                   double value, bool closed = false);

/// How finely a spline is subdivided: into segments of about `segment_length_mm` (> 0) or into
/// exactly `segment_count` (> 0) segments of equal arc length. Exactly one of the two is set;
/// default: segments of 1 mm.
struct SplineSampling {
  double segment_length_mm = 1.0;
  int segment_count = 0;  ///< > 0 overrides segment_length_mm
};

/// Points along the centripetal Catmull-Rom spline through `control_mm` (LPS mm; at least 2
/// points, 3 when closed), at equal arc-length steps. An open spline starts and ends at its first
/// and last control points (end tangents by reflection); a closed one returns N points and the
/// segment from the last back to the first is implied. Throws InputError("spline", ...) for too
/// few points or bad sampling.
std::vector<Vec3> sample_spline(const std::vector<Vec3>& control_mm, bool closed, const SplineSampling& sampling);

/// How a closed mesh is voxelised. Rays run along the chosen index axes (0 = i, 1 = j, 2 = k:
/// rows of voxels), through voxel centres.
struct MeshDrawOptions {
  /// true: voxels inside the surface (parity of ray crossings), voted over the chosen axes: a
  /// voxel is inside when more than half of the chosen axes say so (1 of 1, 2 of 2, 2 of 3).
  /// false: only the voxels nearest each ray-surface crossing (the union over the chosen axes).
  bool fill = true;
  std::array<bool, 3> ray_axes{{true, true, true}};  ///< at least one
};

/// 0/1 mask of `mesh` (LPS mm) on grid `g`, as MeshDrawOptions says. Throws InputError("--ray-axes",
/// ...) when no axis is chosen and InputError("mesh", ...) for an empty mesh.
Image<uint8_t> mesh_mask(const ImageGeometry& g, const SurfaceMesh& mesh, const MeshDrawOptions& options,
                         Progress* progress = nullptr);

/// 0/1 masks of primitives on grid `g` (LPS mm): voxel centres inside the axis-aligned box
/// [lo, hi], the ball |p - centre| <= radius, or the half-space (p - point) . normal >= 0 (the side
/// the normal points to). `outline`: only the inside voxels that have a face neighbour (inside the
/// grid) outside, a one-voxel-thick surface. Throw InputError naming "--box", "--sphere" or
/// "--half-space" for lo > hi, radius <= 0 or a zero normal.
Image<uint8_t> box_mask(const ImageGeometry& g, const Vec3& lo_mm, const Vec3& hi_mm, bool outline);
Image<uint8_t> sphere_mask(const ImageGeometry& g, const Vec3& centre_mm, double radius_mm, bool outline);
Image<uint8_t> half_space_mask(const ImageGeometry& g, const Vec3& point_mm, const Vec3& normal, bool outline);

/// Sets `image` to `value` wherever `mask` is non-zero (same grid; demanded).
void paint(Image<float>& image, const Image<uint8_t>& mask, double value);

/// Result of filling closed splines on slices.
struct SplineFill {
  Image<uint8_t> mask;  ///< 1 inside any spline, 0 elsewhere, on the given grid
  /// per spline: the index axis (0 i / sagittal, 1 j / coronal, 2 k / axial) and slice it lies in
  std::vector<std::array<int64_t, 2>> slices;
};

/// Fills each closed spline of `splines` on the slice of grid `g` it lies in. The slice is found
/// from the control points: the index axis along which they all round to the same slice (the
/// flattest axis when several do). Inside is decided by the even-odd rule at voxel centres
/// against the spline sampled every quarter of the smallest spacing. Throws InputError whose
/// subject is "source:LINE" (the spline's record) for an open spline, a spline whose points do
/// not share one slice, or one whose slice lies outside the grid.
SplineFill fill_closed_splines(const ImageGeometry& g, const std::vector<ThesisCurve>& splines, const std::string& source);

}  // namespace vasculab
