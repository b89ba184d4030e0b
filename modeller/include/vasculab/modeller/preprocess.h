#pragma once
// Preprocessing of volumes (`vasculab image ...`): region of interest, resampling, the thesis's
// Contrast Tool (piecewise-linear intensity curve), binary morphology with a ball in mm, hole
// filling, path lengths, and the exact Euclidean distance transform they share. LPS mm throughout.
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "vasculab/modeller/image.h"

namespace vasculab {

class Progress;

// ---- region of interest ------------------------------------------------------------------------

/// A box of voxel indices, both corners inclusive. Empty when hi < lo along any axis.
struct IndexBox {
  std::array<int64_t, 3> lo{{0, 0, 0}};    ///< first voxel (i, j, k)
  std::array<int64_t, 3> hi{{-1, -1, -1}};  ///< last voxel (i, j, k), inclusive
  bool empty() const { return hi[0] < lo[0] || hi[1] < lo[1] || hi[2] < lo[2]; }
  /// Voxels along each axis (0 when empty along it).
  std::array<int64_t, 3> size() const;
  /// "i0,j0,k0..i1,j1,k1" for messages.
  std::string str() const;
};

/// Parses "i0,j0,k0,i1,j1,k1" (whole numbers, inclusive, any corner order). Throws InputError
/// naming `option` for anything else.
IndexBox parse_index_box(const std::string& text, const std::string& option);

/// The whole image as an IndexBox.
IndexBox full_box(const ImageGeometry& g);

/// The smallest index box whose voxel cells (centre +- half a voxel) overlap the LPS box with
/// corners `a_mm` and `b_mm` (any order), for any direction matrix: the eight corners are mapped to
/// continuous index and their bounding box is taken; cells only touching it are left out. The
/// result may reach outside the image (see clip_box).
IndexBox index_box_from_bounds(const ImageGeometry& g, const Vec3& a_mm, const Vec3& b_mm);

/// Intersects `box` with the image. Throws InputError(subject, ...) naming the box and the image
/// size when the intersection is empty; `*clipped` (optional) says whether anything was cut off.
IndexBox clip_box(const ImageGeometry& g, const IndexBox& box, const std::string& subject, bool* clipped = nullptr);

/// Geometry of the sub-volume `box` (inside the image): same spacing and direction, size of the
/// box, origin at the physical position of voxel box.lo.
ImageGeometry roi_geometry(const ImageGeometry& g, const IndexBox& box);

/// Copies the voxels of `box` (which must lie inside the image: InputError otherwise) into a new
/// image of the same pixel type; voxel (0,0,0) of the result is voxel box.lo of the input and lies
/// at the same physical position.
AnyImage extract_roi(const AnyImage& image, const IndexBox& box);
template <class T>
Image<T> extract_roi(const Image<T>& image, const IndexBox& box);

// ---- resampling --------------------------------------------------------------------------------

enum class Interpolation { Nearest, Linear, BSpline };
/// "nearest", "linear" or "bspline" (cubic); InputError naming `option` otherwise.
Interpolation parse_interpolation(const std::string& name, const std::string& option);
const char* interpolation_name(Interpolation i);

struct ResampleOptions {
  /// Target spacing in mm (> 0) along i, j, k; the size follows as round(size*spacing/new), at
  /// least 1, and the spacing is then adjusted so that size*spacing (the extent) is unchanged.
  std::optional<Vec3> spacing_mm;
  /// Target size in voxels (>= 1) along i, j, k; the spacing follows as size*spacing/new.
  /// Exactly one of spacing_mm and size must be set.
  std::optional<std::array<int64_t, 3>> size;
  /// Unset: nearest for uint8 images (masks, labels), linear for every other type.
  std::optional<Interpolation> interpolation;
  Progress* progress = nullptr;  ///< may be nullptr
};

/// The grid resample() produces: same direction and same outer corner (origin - D*spacing/2), same
/// physical extent size*spacing along each axis. Throws InputError ("--spacing"/"--size") for
/// non-positive values or when both or neither are given.
ImageGeometry resampled_geometry(const ImageGeometry& g, const ResampleOptions& options);

/// Resamples onto resampled_geometry(): nearest (ties round up, as ITK), trilinear (edge voxels
/// replicated beyond the outermost centres) or cubic B-spline interpolation (Unser's prefilter,
/// mirror boundaries; exact for polynomials up to degree 3 away from the border). The pixel type is
/// kept; integer types are rounded to nearest and clamped to their range. No anti-aliasing:
/// shrinking by a large factor samples rather than averages. Separable and multi-threaded (up to
/// 16 threads, results independent of the count): cost is
/// linear in the voxel count, memory about two float (double for 32-bit integer and float64
/// inputs) copies of the larger grid.
AnyImage resample(const AnyImage& image, const ResampleOptions& options);

/// Resamples `image` onto an arbitrary grid `target` (any direction, spacing, origin) with nearest
/// neighbour lookup; target voxels whose centre falls outside the source's voxel cells get
/// `outside`. Pixel type kept.
Image<uint8_t> resample_nearest_onto(const Image<uint8_t>& image, const ImageGeometry& target, uint8_t outside = 0);

// ---- window: the Contrast Tool's piecewise-linear curve -----------------------------------------

/// A piecewise-linear map from input voxel values to output values, through control points with
/// strictly increasing inputs; below the first point it gives the first output, above the last
/// the last output (clamped), as the thesis's Contrast Tool maps scalars to displayed intensity.
struct ContrastCurve {
  std::vector<std::pair<double, double>> points;  ///< (input value, output value), >= 2 points
  /// The mapped value of `v`.
  double operator()(double v) const;
};

/// Parses "v0:o0,v1:o1,..." (at least two points, inputs strictly increasing). Throws InputError
/// naming `option`, the offending point and what is accepted.
ContrastCurve parse_contrast_curve(const std::string& text, const std::string& option);

/// Maps every voxel through `curve` into an image of type `out` (float32 by default); integer
/// outputs are rounded and clamped. Same geometry.
AnyImage apply_contrast_curve(const AnyImage& image, const ContrastCurve& curve,
                              PixelType out = PixelType::Float32);

// ---- distance transform and morphology --------------------------------------------------------

/// Exact squared Euclidean distance (mm^2) from each voxel centre to the nearest voxel centre with
/// feature[n] != 0, with the image's anisotropic spacing (the direction matrix is assumed
/// orthonormal, as in every scanner file); +infinity everywhere when there is no feature voxel.
/// Felzenszwalb-Huttenlocher lower envelopes of parabolas, one pass per axis: O(voxels), on up to
/// 16 threads; 8 bytes per voxel.
/// `feature` has g.voxel_count() entries in x-fastest order.
std::vector<double> squared_distance_transform_mm2(const ImageGeometry& g, const std::vector<uint8_t>& feature,
                                                   Progress* progress = nullptr);

/// Tolerance (mm^2) on the ball membership |offset|^2 <= r^2 used by the morphology below.
constexpr double kBallToleranceMm2 = 1e-6;

enum class MorphOp { Dilate, Erode, Open, Close, FillHoles };
/// "dilate", "erode", "open", "close" or "fill-holes"; InputError naming `option` otherwise.
MorphOp parse_morph_op(const std::string& name, const std::string& option);

struct MorphOptions {
  MorphOp op = MorphOp::Dilate;
  /// Ball radius in mm (> 0) for dilate/erode/open/close. The structuring element is the set of
  /// voxel offsets o with sum_a (spacing_a*o_a)^2 <= r^2 (+ kBallToleranceMm2): an ellipsoid in
  /// index space when the spacing is anisotropic.
  double radius_mm = 1.0;
  /// fill-holes only: -1 fills in 3-D; 0, 1, 2 fill each slice of constant index i (sagittal),
  /// j (coronal) or k (axial) separately.
  int slice_axis = -1;
  Progress* progress = nullptr;  ///< may be nullptr
};

/// Binary morphology on a mask (nonzero = inside) giving a 0/1 mask on the same grid.
/// Dilation: voxels within radius_mm of an inside voxel. Erosion: voxels whose ball, clipped to
/// the image, lies wholly inside (the outside of the image does not erode). Open = dilate(erode),
/// close = erode(dilate); both are idempotent and dual (close(M) = not open(not M)). Fill-holes:
/// background regions (6-connected in 3-D, 4-connected per slice) that do not reach the image
/// border (the slice border) become inside; an axis one voxel long has no border (a one-slice
/// image fills like a 2-D one). Throws InputError("--radius") for radius <= 0 and
/// InputError("--slice-wise") for a bad axis.
Image<uint8_t> morph(const Image<uint8_t>& mask, const MorphOptions& options);

/// Nonzero voxels of any image as a 0/1 uint8 mask.
Image<uint8_t> nonzero_mask(const AnyImage& image);

// ---- measure -----------------------------------------------------------------------------------

struct PathLength {
  std::vector<double> segments_mm;  ///< |p[n+1]-p[n]| for each consecutive pair
  double total_mm = 0.0;
};
/// Length in mm of the polyline through `points_mm` (LPS); InputError("--point") for fewer than two.
PathLength path_length(const std::vector<Vec3>& points_mm);

}  // namespace vasculab
