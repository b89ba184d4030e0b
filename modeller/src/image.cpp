#include "vasculab/modeller/image.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <type_traits>

#include "vasculab/common/error.h"

namespace vasculab {

Mat3 ImageGeometry::index_to_physical_matrix() const { return direction * spacing_mm.asDiagonal(); }

Vec3 ImageGeometry::index_to_physical(const Vec3& ijk) const {
  return origin_mm + index_to_physical_matrix() * ijk;
}

Vec3 ImageGeometry::physical_to_index(const Vec3& p_lps_mm) const {
  // D need not be orthonormal in a file, so solve rather than transpose
  return index_to_physical_matrix().partialPivLu().solve(p_lps_mm - origin_mm);
}

bool ImageGeometry::same_grid(const ImageGeometry& o, double tol) const {
  return size == o.size && (spacing_mm - o.spacing_mm).cwiseAbs().maxCoeff() <= tol &&
         (origin_mm - o.origin_mm).cwiseAbs().maxCoeff() <= tol &&
         (direction - o.direction).cwiseAbs().maxCoeff() <= tol;
}

const char* pixel_type_name(PixelType t) {
  switch (t) {
    case PixelType::UInt8: return "uint8";
    case PixelType::Int8: return "int8";
    case PixelType::UInt16: return "uint16";
    case PixelType::Int16: return "int16";
    case PixelType::UInt32: return "uint32";
    case PixelType::Int32: return "int32";
    case PixelType::Float32: return "float32";
    case PixelType::Float64: return "float64";
  }
  return "?";
}

PixelType parse_pixel_type(const std::string& name, const std::string& option) {
  for (PixelType t : {PixelType::UInt8, PixelType::Int8, PixelType::UInt16, PixelType::Int16, PixelType::UInt32,
                      PixelType::Int32, PixelType::Float32, PixelType::Float64})
    if (name == pixel_type_name(t)) return t;
  throw InputError(option, "unknown pixel type '" + name +
                               "'; accepted: uint8, int8, uint16, int16, uint32, int32, float32, float64");
}

const ImageGeometry& geometry_of(const AnyImage& image) {
  return std::visit([](const auto& im) -> const ImageGeometry& { return im.geometry; }, image);
}

PixelType pixel_type_of(const AnyImage& image) {
  return std::visit([](const auto& im) { return im.pixel_type(); }, image);
}

std::array<double, 2> value_range(const AnyImage& image) {
  return std::visit(
      [](const auto& im) -> std::array<double, 2> {
        if (im.voxels.empty()) return {0.0, 0.0};
        const auto [lo, hi] = std::minmax_element(im.voxels.begin(), im.voxels.end());
        return {static_cast<double>(*lo), static_cast<double>(*hi)};
      },
      image);
}

namespace {
template <class To, class From>
Image<To> convert_to(const Image<From>& in) {
  Image<To> out;
  out.geometry = in.geometry;
  out.voxels.resize(in.voxels.size());
  std::transform(in.voxels.begin(), in.voxels.end(), out.voxels.begin(), [](From v) {
    if constexpr (std::is_integral_v<To>) {
      const double d = std::round(static_cast<double>(v));
      constexpr double lo = static_cast<double>(std::numeric_limits<To>::lowest());
      constexpr double hi = static_cast<double>(std::numeric_limits<To>::max());
      if (!(d >= lo)) return std::numeric_limits<To>::lowest();  // NaN maps to lowest
      if (d > hi) return std::numeric_limits<To>::max();
      return static_cast<To>(d);
    } else {
      return static_cast<To>(v);
    }
  });
  return out;
}
}  // namespace

AnyImage convert_pixels(const AnyImage& image, PixelType target) {
  return std::visit(
      [&](const auto& im) -> AnyImage {
        switch (target) {
          case PixelType::UInt8: return convert_to<uint8_t>(im);
          case PixelType::Int8: return convert_to<int8_t>(im);
          case PixelType::UInt16: return convert_to<uint16_t>(im);
          case PixelType::Int16: return convert_to<int16_t>(im);
          case PixelType::UInt32: return convert_to<uint32_t>(im);
          case PixelType::Int32: return convert_to<int32_t>(im);
          case PixelType::Float32: return convert_to<float>(im);
          case PixelType::Float64: return convert_to<double>(im);
        }
        VASCULAB_DEMAND(false, "unhandled pixel type");
      },
      image);
}

}  // namespace vasculab
