// VTK bridge for point sets (skeletal points, seeds): polydata with one vertex cell per point and
// double point arrays. VTK types never leave this file.
#include <vtkCellArray.h>
#include <vtkDataArray.h>
#include <vtkDoubleArray.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>

#include <system_error>

#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/mesh_io.h"
#include "vtk_polydata.h"

namespace fs = std::filesystem;

namespace vasculab {

namespace {

vtkSmartPointer<vtkPolyData> read_points_polydata(const fs::path& path) {
  const std::string ext = lower_extension(path);
  if (ext != ".vtp" && ext != ".vtk")
    throw InputError(path.string(), "point sets are read from .vtp or .vtk polydata, not '" + ext + "'");
  return detail::read_polydata(path, ext);
}

bool is_radius_name(const char* name) {
  const std::string n = name ? name : "";
  return n == "MaximumInscribedSphereRadius" || n == "Radius";
}

}  // namespace

namespace detail {

// whether a .vtp/.vtk polydata has line (polyline) cells; used by the CLI to tell a centreline
// from a point set (declared where it is used)
bool polydata_has_lines(const fs::path& path) { return read_points_polydata(path)->GetNumberOfLines() > 0; }

}  // namespace detail

void write_point_set(const PointSet& points, const fs::path& path) {
  const std::string ext = lower_extension(path);
  if (ext != ".vtp" && ext != ".vtk")
    throw InputError(path.string(), "point sets are written as .vtp (or legacy .vtk), not '" + ext + "'");
  const size_t n = points.points_mm.size();
  vtkNew<vtkPoints> pts;
  pts->SetDataTypeToDouble();
  pts->SetNumberOfPoints(static_cast<vtkIdType>(n));
  vtkNew<vtkCellArray> verts;
  for (size_t i = 0; i < n; ++i) {
    pts->SetPoint(static_cast<vtkIdType>(i), points.points_mm[i].data());
    const vtkIdType id = static_cast<vtkIdType>(i);
    verts->InsertNextCell(1, &id);
  }
  vtkNew<vtkPolyData> poly;
  poly->SetPoints(pts);
  poly->SetVerts(verts);
  for (const auto& [name, d] : points.point_data) {
    if (d.components <= 0 || d.values.size() != n * static_cast<size_t>(d.components))
      throw InputError(path.string(), "point array '" + name + "' has " + std::to_string(d.values.size()) +
                                          " values; expected " + std::to_string(d.components) + " per point for " +
                                          std::to_string(n) + " points");
    vtkNew<vtkDoubleArray> arr;
    arr->SetName(name.c_str());
    arr->SetNumberOfComponents(d.components);
    arr->SetNumberOfTuples(static_cast<vtkIdType>(n));
    std::copy(d.values.begin(), d.values.end(), arr->GetPointer(0));
    poly->GetPointData()->AddArray(arr);
  }
  detail::write_polydata(poly, path, "point set");
}

PointSet read_point_set(const fs::path& path, const MeshReadOptions& options) {
  auto poly = read_points_polydata(path);
  const vtkIdType np = poly->GetNumberOfPoints();
  if (np == 0) throw InputError(path.string(), "has no point");
  PointSet ps;
  ps.points_mm.reserve(static_cast<size_t>(np));
  for (vtkIdType i = 0; i < np; ++i) {
    const double* p = poly->GetPoint(i);
    Vec3 v = Vec3(p[0], p[1], p[2]) * options.scale_to_mm;
    if (options.from_ras) v = Vec3(-v.x(), -v.y(), v.z());
    ps.points_mm.push_back(v);
  }
  vtkPointData* pd = poly->GetPointData();
  for (int a = 0; a < pd->GetNumberOfArrays(); ++a) {
    vtkDataArray* arr = vtkDataArray::SafeDownCast(pd->GetAbstractArray(a));
    if (!arr || !arr->GetName() || arr->GetNumberOfTuples() != np) continue;
    DataArray d;
    d.components = arr->GetNumberOfComponents();
    d.values.resize(static_cast<size_t>(np) * static_cast<size_t>(d.components));
    const double scale = is_radius_name(arr->GetName()) ? options.scale_to_mm : 1.0;
    for (vtkIdType t = 0; t < np; ++t)
      for (int c = 0; c < d.components; ++c)
        d.values[static_cast<size_t>(t) * static_cast<size_t>(d.components) + static_cast<size_t>(c)] =
            arr->GetComponent(t, c) * scale;
    ps.point_data[arr->GetName()] = std::move(d);
  }
  return ps;
}

}  // namespace vasculab
