#pragma once
// 3-D scalar volumes in the LPS patient frame. Geometry follows ITK/DICOM: the physical position
// (mm, LPS) of continuous index (i,j,k) is origin + D * diag(spacing) * (i,j,k), where column c of
// the 3x3 direction matrix D is the physical direction of index axis c.
#include <Eigen/Dense>
#include <array>
#include <cstdint>
#include <string>
#include <variant>
#include <vector>

namespace vasculab {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

/// Grid geometry of a volume: size in voxels, spacing and origin in mm, direction cosines in LPS.
struct ImageGeometry {
  std::array<int64_t, 3> size{{0, 0, 0}};   ///< voxels along index axes i, j, k
  Vec3 spacing_mm{1.0, 1.0, 1.0};           ///< voxel spacing along i, j, k, mm (> 0)
  Vec3 origin_mm{0.0, 0.0, 0.0};            ///< LPS position of voxel (0,0,0)'s centre, mm
  Mat3 direction = Mat3::Identity();        ///< column c: LPS direction of index axis c

  /// Number of voxels, size[0]*size[1]*size[2].
  size_t voxel_count() const {
    return static_cast<size_t>(size[0]) * static_cast<size_t>(size[1]) * static_cast<size_t>(size[2]);
  }
  /// Linear offset of voxel (i,j,k) in x-fastest order (i varies fastest).
  size_t offset(int64_t i, int64_t j, int64_t k) const {
    return static_cast<size_t>(i + size[0] * (j + size[1] * k));
  }
  bool contains(int64_t i, int64_t j, int64_t k) const {
    return i >= 0 && j >= 0 && k >= 0 && i < size[0] && j < size[1] && k < size[2];
  }
  /// LPS position in mm of continuous index (i,j,k).
  Vec3 index_to_physical(const Vec3& ijk) const;
  /// Continuous index of the LPS position `p_lps_mm`; inverse of index_to_physical.
  Vec3 physical_to_index(const Vec3& p_lps_mm) const;
  /// The 3x3 matrix M with physical = origin + M * index (D * diag(spacing)).
  Mat3 index_to_physical_matrix() const;
  /// Same grid: sizes equal, spacing/origin/direction within `tol` (mm, or unitless for D).
  bool same_grid(const ImageGeometry& other, double tol = 1e-6) const;
};

enum class PixelType { UInt8, Int8, UInt16, Int16, UInt32, Int32, Float32, Float64 };

/// Lower-case name used in files and `info`: "uint8", "int16", "float32", ...
const char* pixel_type_name(PixelType t);
/// Parses a pixel type name; throws InputError naming `option` and the accepted names.
PixelType parse_pixel_type(const std::string& name, const std::string& option);

template <class T> struct PixelTypeOf;
template <> struct PixelTypeOf<uint8_t> { static constexpr PixelType value = PixelType::UInt8; };
template <> struct PixelTypeOf<int8_t> { static constexpr PixelType value = PixelType::Int8; };
template <> struct PixelTypeOf<uint16_t> { static constexpr PixelType value = PixelType::UInt16; };
template <> struct PixelTypeOf<int16_t> { static constexpr PixelType value = PixelType::Int16; };
template <> struct PixelTypeOf<uint32_t> { static constexpr PixelType value = PixelType::UInt32; };
template <> struct PixelTypeOf<int32_t> { static constexpr PixelType value = PixelType::Int32; };
template <> struct PixelTypeOf<float> { static constexpr PixelType value = PixelType::Float32; };
template <> struct PixelTypeOf<double> { static constexpr PixelType value = PixelType::Float64; };

/// A scalar volume: geometry plus voxels in x-fastest order (voxels.size() == voxel_count()).
template <class T>
struct Image {
  using value_type = T;
  ImageGeometry geometry;
  std::vector<T> voxels;

  Image() = default;
  /// Allocates voxels for `g`, all set to `fill`.
  explicit Image(const ImageGeometry& g, T fill = T{}) : geometry(g), voxels(g.voxel_count(), fill) {}

  static constexpr PixelType pixel_type() { return PixelTypeOf<T>::value; }
  T& at(int64_t i, int64_t j, int64_t k) { return voxels[geometry.offset(i, j, k)]; }
  const T& at(int64_t i, int64_t j, int64_t k) const { return voxels[geometry.offset(i, j, k)]; }
};

/// Any of the supported voxel types; image I/O reads into and writes from this.
using AnyImage = std::variant<Image<uint8_t>, Image<int8_t>, Image<uint16_t>, Image<int16_t>,
                              Image<uint32_t>, Image<int32_t>, Image<float>, Image<double>>;

const ImageGeometry& geometry_of(const AnyImage& image);
PixelType pixel_type_of(const AnyImage& image);
/// Minimum and maximum voxel value (as double); {0,0} for an empty image.
std::array<double, 2> value_range(const AnyImage& image);

/// Converts voxel values to another type, clamping to the target range and rounding to nearest
/// for integer targets.
AnyImage convert_pixels(const AnyImage& image, PixelType target);

}  // namespace vasculab
