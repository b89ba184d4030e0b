#pragma once
// Iso-surfaces of volumes (the thesis's Marching Cubes tool), through VTK's flying edges.
// Vertices are LPS mm (the image's direction matrix applied), triangles oriented outward.
#include "vasculab/modeller/image.h"
#include "vasculab/modeller/mesh.h"

namespace vasculab {

struct ContourOptions {
  double iso = 0.5;            ///< iso-value in the image's units
  bool inside_above = true;    ///< the solid is where values exceed `iso` (false: below it)
  /// Surround the volume with one voxel of outside value so that a structure cut by the image
  /// border is closed there by a flat cap (false: the surface stays open at the border).
  bool pad = true;
};

/// The iso-surface of `image` at options.iso: a triangle mesh in LPS mm whose triangles face out of
/// the solid (towards values below the iso-value, or above it when !inside_above). Throws
/// InputError("--iso") for a non-finite iso-value and InputError("image") when the surface is
/// empty (no voxel on the inside, or none outside).
SurfaceMesh contour_surface(const Image<float>& image, const ContourOptions& options = {});

/// The boundary of a mask (nonzero = inside): contour_surface of its 0/1 values at 0.5.
SurfaceMesh contour_mask(const Image<uint8_t>& mask, bool pad = true);

}  // namespace vasculab
