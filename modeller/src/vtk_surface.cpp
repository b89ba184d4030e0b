// VTK bridge for surfaces as solids: scan conversion of a (capped) surface into a mask and exact
// point-to-surface distances. VTK types never leave this file.
#include <vtkCellArray.h>
#include <vtkFillHolesFilter.h>
#include <vtkGenericCell.h>
#include <vtkImageStencilData.h>
#include <vtkNew.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkPolyDataToImageStencil.h>
#include <vtkSmartPointer.h>
#include <vtkStaticCellLocator.h>

#include <cmath>

#include "vasculab/common/error.h"
#include "vasculab/modeller/centreline.h"
#include "vasculab/modeller/mesh_stats.h"

namespace vasculab {

namespace {

vtkSmartPointer<vtkPolyData> to_polydata(const SurfaceMesh& mesh) {
  vtkNew<vtkPoints> points;
  points->SetDataTypeToDouble();
  points->SetNumberOfPoints(static_cast<vtkIdType>(mesh.vertices_mm.size()));
  for (size_t i = 0; i < mesh.vertices_mm.size(); ++i)
    points->SetPoint(static_cast<vtkIdType>(i), mesh.vertices_mm[i].data());
  vtkNew<vtkCellArray> polys;
  for (const auto& t : mesh.triangles) {
    const vtkIdType ids[3] = {t[0], t[1], t[2]};
    polys->InsertNextCell(3, ids);
  }
  auto poly = vtkSmartPointer<vtkPolyData>::New();
  poly->SetPoints(points);
  poly->SetPolys(polys);
  return poly;
}

}  // namespace

Image<uint8_t> voxelise_surface(const SurfaceMesh& surface, const ImageGeometry& g) {
  if (surface.triangles.empty()) throw InputError("surface", "has no triangles to voxelise");
  VASCULAB_DEMAND(g.direction.isIdentity(1e-9), "voxelise_surface needs an axis-aligned grid");
  vtkSmartPointer<vtkPolyData> poly = to_polydata(surface);
  // open vessel ends (VMTK and Slicer clip inlets and outlets) are capped so the solid is closed
  if (surface_stats(surface).boundary_edges > 0) {
    vtkNew<vtkFillHolesFilter> fill;
    fill->SetInputData(poly);
    fill->SetHoleSize(1e30);
    fill->Update();
    poly = fill->GetOutput();
  }
  vtkNew<vtkPolyDataToImageStencil> stencil;
  stencil->SetInputData(poly);
  double origin[3] = {g.origin_mm[0], g.origin_mm[1], g.origin_mm[2]};
  double spacing[3] = {g.spacing_mm[0], g.spacing_mm[1], g.spacing_mm[2]};
  stencil->SetOutputOrigin(origin);
  stencil->SetOutputSpacing(spacing);
  stencil->SetOutputWholeExtent(0, static_cast<int>(g.size[0] - 1), 0, static_cast<int>(g.size[1] - 1), 0,
                                static_cast<int>(g.size[2] - 1));
  stencil->Update();
  vtkImageStencilData* data = stencil->GetOutput();
  Image<uint8_t> mask(g, 0);
  const int nx = static_cast<int>(g.size[0]);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j) {
      int iter = 0, r1 = 0, r2 = 0;
      while (data->GetNextExtent(r1, r2, 0, nx - 1, static_cast<int>(j), static_cast<int>(k), iter)) {
        for (int i = std::max(r1, 0); i <= std::min(r2, nx - 1); ++i) mask.at(i, j, k) = 1;
      }
    }
  return mask;
}

std::vector<double> distance_to_surface_mm(const SurfaceMesh& surface, const std::vector<Vec3>& points_mm) {
  if (surface.triangles.empty()) throw InputError("surface", "has no triangles to measure distances to");
  vtkSmartPointer<vtkPolyData> poly = to_polydata(surface);
  vtkNew<vtkStaticCellLocator> locator;
  locator->SetDataSet(poly);
  locator->BuildLocator();
  vtkNew<vtkGenericCell> cell;
  std::vector<double> out(points_mm.size(), 0.0);
  for (size_t i = 0; i < points_mm.size(); ++i) {
    double x[3] = {points_mm[i][0], points_mm[i][1], points_mm[i][2]};
    double closest[3];
    vtkIdType cell_id = -1;
    int sub_id = 0;
    double d2 = 0.0;
    locator->FindClosestPoint(x, closest, cell, cell_id, sub_id, d2);
    out[i] = std::sqrt(d2);
  }
  return out;
}

}  // namespace vasculab
