// VTK bridge for iso-surfaces: flying edges in index space, then the image's index-to-LPS map.
#include <vtkCellArray.h>
#include <vtkFlyingEdges3D.h>
#include <vtkFloatArray.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPolyData.h>

#include <cmath>
#include <limits>

#include "vasculab/common/error.h"
#include "vasculab/modeller/contour.h"

namespace vasculab {

SurfaceMesh contour_surface(const Image<float>& image, const ContourOptions& options) {
  if (!std::isfinite(options.iso)) throw InputError("--iso", "must be a finite number");
  const ImageGeometry& g = image.geometry;
  VASCULAB_DEMAND(image.voxels.size() == g.voxel_count(), "voxel count differs from the geometry");
  // the solid as values above the iso-value; padding holds a value outside it
  const int pad = options.pad ? 1 : 0;
  const double sign = options.inside_above ? 1.0 : -1.0;
  const float outside = static_cast<float>(sign * options.iso - 1.0);
  const int nx = static_cast<int>(g.size[0]) + 2 * pad, ny = static_cast<int>(g.size[1]) + 2 * pad,
            nz = static_cast<int>(g.size[2]) + 2 * pad;
  vtkNew<vtkImageData> vol;
  vol->SetDimensions(nx, ny, nz);
  vol->SetOrigin(-pad, -pad, -pad);  // index space: VTK ignores our direction matrix
  vol->SetSpacing(1.0, 1.0, 1.0);
  vtkNew<vtkFloatArray> values;
  values->SetNumberOfTuples(static_cast<vtkIdType>(nx) * ny * nz);
  float* v = values->GetPointer(0);
  bool any_in = false, any_out = options.pad;
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const int64_t si = i - pad, sj = j - pad, sk = k - pad;
        float x = outside;
        if (g.contains(si, sj, sk)) {
          x = static_cast<float>(sign * static_cast<double>(image.at(si, sj, sk)));
          if (x > sign * options.iso) any_in = true;
          else any_out = true;
        }
        v[(static_cast<size_t>(k) * ny + j) * nx + i] = x;
      }
  if (!any_in || !any_out)
    throw InputError("image", std::string("has no voxel ") + (any_in ? "outside" : "inside") +
                                  " the iso-value " + std::to_string(options.iso) + ": the surface would be empty");
  vol->GetPointData()->SetScalars(values);
  vtkNew<vtkFlyingEdges3D> fe;
  fe->SetInputData(vol);
  fe->SetValue(0, sign * options.iso);
  fe->ComputeNormalsOff();
  fe->ComputeGradientsOff();
  fe->ComputeScalarsOff();
  fe->Update();
  vtkPolyData* poly = fe->GetOutput();

  SurfaceMesh out;
  const vtkIdType np = poly->GetNumberOfPoints();
  out.vertices_mm.reserve(static_cast<size_t>(np));
  for (vtkIdType p = 0; p < np; ++p) {
    const double* ijk = poly->GetPoint(p);
    out.vertices_mm.push_back(g.index_to_physical(Vec3(ijk[0], ijk[1], ijk[2])));
  }
  vtkCellArray* polys = poly->GetPolys();
  vtkNew<vtkIdList> ids;
  for (polys->InitTraversal(); polys->GetNextCell(ids);)
    if (ids->GetNumberOfIds() == 3)
      out.triangles.push_back({static_cast<int32_t>(ids->GetId(0)), static_cast<int32_t>(ids->GetId(1)),
                               static_cast<int32_t>(ids->GetId(2))});
  if (out.triangles.empty()) throw InputError("image", "the iso-surface at " + std::to_string(options.iso) + " is empty");
  // outward: flying edges' winding depends on the gradient's direction and the index-to-LPS map
  // may mirror; the oriented volume of a closed (or capped) surface says which way it faces
  double volume6 = 0.0;
  for (const auto& t : out.triangles)
    volume6 += out.vertices_mm[static_cast<size_t>(t[0])].dot(
        out.vertices_mm[static_cast<size_t>(t[1])].cross(out.vertices_mm[static_cast<size_t>(t[2])]));
  if (volume6 < 0.0)
    for (auto& t : out.triangles) std::swap(t[1], t[2]);
  return out;
}

SurfaceMesh contour_mask(const Image<uint8_t>& mask, bool pad) {
  Image<float> f(mask.geometry, 0.0f);
  for (size_t n = 0; n < f.voxels.size(); ++n) f.voxels[n] = mask.voxels[n] ? 1.0f : 0.0f;
  ContourOptions o;
  o.iso = 0.5;
  o.pad = pad;
  return contour_surface(f, o);
}

}  // namespace vasculab
