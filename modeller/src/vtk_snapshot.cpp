// Off-screen VTK pictures of surfaces, centrelines and slices (snapshot.h), with a private Xvfb
// when there is no X display.
#include <vtkActor.h>
#include <vtkCamera.h>
#include <vtkCellArray.h>
#include <vtkCellData.h>
#include <vtkDoubleArray.h>
#include <vtkImageData.h>
#include <vtkLookupTable.h>
#include <vtkNew.h>
#include <vtkPNGWriter.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkPolyDataMapper.h>
#include <vtkProperty.h>
#include <vtkRenderWindow.h>
#include <vtkRenderer.h>
#include <vtkScalarBarActor.h>
#include <vtkTextProperty.h>
#include <vtkTubeFilter.h>
#include <vtkUnsignedCharArray.h>
#include <vtkWindowToImageFilter.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <optional>
#include <set>

#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/common/private_display.h"
#include "vasculab/modeller/png_io.h"
#include "vasculab/modeller/snapshot.h"

namespace vasculab {

namespace {

// ---- scene items as polydata ------------------------------------------------------------------

void add_arrays(const std::map<std::string, DataArray>& arrays, size_t count, vtkDataSetAttributes* out) {
  for (const auto& [name, a] : arrays) {
    if (a.components < 1 || a.values.size() != count * static_cast<size_t>(a.components)) continue;
    vtkNew<vtkDoubleArray> d;
    d->SetName(name.c_str());
    d->SetNumberOfComponents(a.components);
    d->SetNumberOfTuples(static_cast<vtkIdType>(count));
    std::copy(a.values.begin(), a.values.end(), d->GetPointer(0));
    out->AddArray(d);
  }
}

vtkSmartPointer<vtkPolyData> surface_poly(const SurfaceMesh& m) {
  vtkNew<vtkPoints> pts;
  pts->SetDataTypeToDouble();
  for (const auto& v : m.vertices_mm) pts->InsertNextPoint(v.data());
  vtkNew<vtkCellArray> polys;
  const auto n = static_cast<int64_t>(m.vertices_mm.size());
  for (const auto& t : m.triangles) {
    for (int32_t v : t)
      if (v < 0 || v >= n) throw InputError("surface", "triangle index " + std::to_string(v) + " out of range");
    const vtkIdType ids[3] = {t[0], t[1], t[2]};
    polys->InsertNextCell(3, ids);
  }
  auto poly = vtkSmartPointer<vtkPolyData>::New();
  poly->SetPoints(pts);
  poly->SetPolys(polys);
  add_arrays(m.point_data, m.vertices_mm.size(), poly->GetPointData());
  add_arrays(m.cell_data, m.triangles.size(), poly->GetCellData());
  return poly;
}

// branches as polylines with the radius as the active scalars (the tube filter's radius)
vtkSmartPointer<vtkPolyData> centreline_poly(const Centreline& c) {
  vtkNew<vtkPoints> pts;
  pts->SetDataTypeToDouble();
  vtkNew<vtkDoubleArray> radius;
  radius->SetName("MaximumInscribedSphereRadius");
  for (const auto& n : c.nodes) {
    pts->InsertNextPoint(n.position_mm.data());
    radius->InsertNextValue(std::max(n.radius_mm, 0.05));
  }
  vtkNew<vtkCellArray> lines;
  for (const auto& b : c.branches) {
    if (b.nodes.size() < 2) continue;
    lines->InsertNextCell(static_cast<vtkIdType>(b.nodes.size()));
    for (int32_t id : b.nodes) lines->InsertCellPoint(id);
  }
  auto poly = vtkSmartPointer<vtkPolyData>::New();
  poly->SetPoints(pts);
  poly->SetLines(lines);
  poly->GetPointData()->SetScalars(radius);
  return poly;
}

// one voxel plane as quads at the voxels' LPS corners, with the voxel values as cell scalars
vtkSmartPointer<vtkPolyData> slice_poly(const SnapshotSlice& s, double* lo, double* hi) {
  const ImageGeometry& g = s.image.geometry;
  if (s.axis < 0 || s.axis > 2) throw InputError("--slice", "axis must be 0, 1 or 2");
  const int64_t k = s.index < 0 ? g.size[s.axis] / 2 : s.index;
  if (k >= g.size[s.axis])
    throw InputError("--slice", "index " + std::to_string(k) + " is outside 0.." + std::to_string(g.size[s.axis] - 1));
  const int u = (s.axis + 1) % 3, v = (s.axis + 2) % 3;
  const int64_t nu = g.size[u], nv = g.size[v];
  vtkNew<vtkPoints> pts;
  pts->SetDataTypeToDouble();
  for (int64_t b = 0; b <= nv; ++b)
    for (int64_t a = 0; a <= nu; ++a) {
      Vec3 ijk;
      ijk[s.axis] = static_cast<double>(k);
      ijk[u] = static_cast<double>(a) - 0.5;
      ijk[v] = static_cast<double>(b) - 0.5;
      const Vec3 p = g.index_to_physical(ijk);
      pts->InsertNextPoint(p.data());
    }
  vtkNew<vtkCellArray> quads;
  vtkNew<vtkDoubleArray> value;
  value->SetName("value");
  std::vector<double> values;
  values.reserve(static_cast<size_t>(nu * nv));
  for (int64_t b = 0; b < nv; ++b)
    for (int64_t a = 0; a < nu; ++a) {
      const vtkIdType p0 = b * (nu + 1) + a;
      const vtkIdType ids[4] = {p0, p0 + 1, p0 + nu + 2, p0 + nu + 1};
      quads->InsertNextCell(4, ids);
      std::array<int64_t, 3> idx{};
      idx[s.axis] = k;
      idx[u] = a;
      idx[v] = b;
      const double x = s.image.voxels[g.offset(idx[0], idx[1], idx[2])];
      value->InsertNextValue(x);
      values.push_back(x);
    }
  *lo = s.window_lo;
  *hi = s.window_hi;
  if (!(*hi > *lo)) {
    std::sort(values.begin(), values.end());
    *lo = values[values.size() / 100];
    *hi = values[values.size() - 1 - values.size() / 100];
    if (!(*hi > *lo)) *hi = *lo + 1;
  }
  auto poly = vtkSmartPointer<vtkPolyData>::New();
  poly->SetPoints(pts);
  poly->SetPolys(quads);
  poly->GetCellData()->SetScalars(value);
  return poly;
}

// camera axes for a named view in LPS: the direction of projection, then the view up
std::pair<Vec3, Vec3> view_axes(SnapshotView view) {
  if (view == SnapshotView::Front) return {Vec3(0, 1, 0), Vec3(0, 0, 1)};   // from anterior (-y)
  if (view == SnapshotView::Side) return {Vec3(-1, 0, 0), Vec3(0, 0, 1)};   // from the left (+x)
  if (view == SnapshotView::Top) return {Vec3(0, 0, -1), Vec3(0, -1, 0)};   // from above, anterior up
  const Vec3 dop = Vec3(-1, 1, -1).normalized();                            // from anterior-left-above
  return {dop, (Vec3(0, 0, 1) - dop.z() * dop).normalized()};
}

}  // namespace

SnapshotView parse_snapshot_view(const std::string& name) {
  if (name == "front") return SnapshotView::Front;
  if (name == "side") return SnapshotView::Side;
  if (name == "top") return SnapshotView::Top;
  if (name == "iso") return SnapshotView::Iso;
  throw InputError("--view", "'" + name + "' is not a view; accepted: front, side, top, iso");
}

RgbImage render_snapshot(const SnapshotScene& scene, const SnapshotOptions& o) {
  if (scene.surfaces.empty() && scene.centrelines.empty() && scene.slices.empty())
    throw InputError("scene", "nothing to draw: give at least one surface, centreline or image");
  if (o.width < 16 || o.height < 16 || o.width > 8192 || o.height > 8192)
    throw InputError("--size", std::to_string(o.width) + "x" + std::to_string(o.height) + " is out of range; accepted: 16..8192 pixels each way");

  // the items, and the colour-by array's range over all of them
  struct Item {
    vtkSmartPointer<vtkPolyData> poly;
    enum { Surface, Centreline, Slice } kind;
    double lo = 0, hi = 0;  // slices: grey window
  };
  std::vector<Item> items;
  for (const auto& s : scene.surfaces) items.push_back({surface_poly(s), Item::Surface});
  // with surfaces around them, centrelines are thin tubes seen through translucent walls
  const bool see_through = !scene.surfaces.empty() && !scene.centrelines.empty();
  for (const auto& c : scene.centrelines) {
    vtkNew<vtkTubeFilter> tube;
    vtkSmartPointer<vtkPolyData> lines = centreline_poly(c);
    if (see_through) {
      vtkDataArray* r = lines->GetPointData()->GetScalars();
      for (vtkIdType i = 0; i < r->GetNumberOfTuples(); ++i) r->SetTuple1(i, 0.3 * r->GetTuple1(i));
    }
    tube->SetInputData(lines);
    tube->SetVaryRadiusToVaryRadiusByAbsoluteScalar();
    tube->SetNumberOfSides(16);
    tube->CappingOn();
    tube->Update();
    items.push_back({tube->GetOutput(), Item::Centreline});
  }
  for (const auto& sl : scene.slices) {
    Item it{nullptr, Item::Slice};
    it.poly = slice_poly(sl, &it.lo, &it.hi);
    items.push_back(it);
  }
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  std::optional<bool> by_cells;
  std::set<std::string> available;
  for (auto& it : items) {
    if (it.kind == Item::Slice) continue;
    for (vtkDataSetAttributes* attr : {static_cast<vtkDataSetAttributes*>(it.poly->GetPointData()),
                                       static_cast<vtkDataSetAttributes*>(it.poly->GetCellData())})
      for (int a = 0; a < attr->GetNumberOfArrays(); ++a)
        if (attr->GetArrayName(a)) available.insert(attr->GetArrayName(a));
    if (o.color_by.empty()) continue;
    vtkDataArray* arr = it.poly->GetPointData()->GetArray(o.color_by.c_str());
    bool cells = false;
    if (!arr) {
      arr = it.poly->GetCellData()->GetArray(o.color_by.c_str());
      cells = arr != nullptr;
    }
    if (!arr) continue;
    by_cells = cells;
    double r[2];
    arr->GetRange(r, -1);
    lo = std::min(lo, r[0]);
    hi = std::max(hi, r[1]);
  }
  if (!o.color_by.empty() && !by_cells) {
    std::string list;
    for (const auto& a : available) list += (list.empty() ? "" : ", ") + a;
    throw InputError("--color-by", "no surface or centreline has an array '" + o.color_by +
                                       "'; arrays present: " + (list.empty() ? "none" : list));
  }
  if (by_cells && !(hi > lo)) hi = lo + 1;

  PrivateDisplay display("snapshot");
  vtkNew<vtkRenderer> renderer;
  renderer->SetBackground(o.background[0], o.background[1], o.background[2]);
  renderer->SetUseDepthPeeling(1);
  vtkNew<vtkLookupTable> colours;
  colours->SetHueRange(0.667, 0.0);  // blue (low) to red (high)
  if (by_cells) colours->SetTableRange(lo, hi);
  colours->Build();
  const double palette[4][3] = {{0.85, 0.33, 0.28}, {0.25, 0.55, 0.85}, {0.35, 0.7, 0.35}, {0.8, 0.65, 0.2}};
  int surface_count = 0;
  for (auto& it : items) {
    vtkNew<vtkPolyDataMapper> mapper;
    mapper->SetInputData(it.poly);
    vtkNew<vtkActor> actor;
    if (it.kind == Item::Slice) {
      vtkNew<vtkLookupTable> grey;
      grey->SetSaturationRange(0, 0);
      grey->SetValueRange(0, 1);
      grey->SetTableRange(it.lo, it.hi);
      grey->Build();
      mapper->SetLookupTable(grey);
      mapper->SetScalarModeToUseCellData();
      mapper->SetScalarRange(it.lo, it.hi);
      mapper->ScalarVisibilityOn();
      actor->GetProperty()->LightingOff();
    } else if (by_cells && (it.poly->GetPointData()->GetArray(o.color_by.c_str()) ||
                            it.poly->GetCellData()->GetArray(o.color_by.c_str()))) {
      const bool point = it.poly->GetPointData()->GetArray(o.color_by.c_str()) != nullptr;
      if (point)
        mapper->SetScalarModeToUsePointFieldData();
      else
        mapper->SetScalarModeToUseCellFieldData();
      mapper->SelectColorArray(o.color_by.c_str());
      mapper->SetLookupTable(colours);
      mapper->SetScalarRange(lo, hi);
      mapper->UseLookupTableScalarRangeOff();
      mapper->ScalarVisibilityOn();
    } else {
      mapper->ScalarVisibilityOff();
      const double* c = it.kind == Item::Centreline ? palette[3] : palette[surface_count++ % 3];
      actor->GetProperty()->SetColor(c[0], c[1], c[2]);
    }
    if (it.kind != Item::Slice) {
      // a little ambient light keeps silhouettes visible on dark backgrounds
      actor->GetProperty()->SetAmbient(0.15);
      actor->GetProperty()->SetDiffuse(0.85);
    }
    if (see_through && it.kind == Item::Surface) actor->GetProperty()->SetOpacity(0.4);
    actor->SetMapper(mapper);
    renderer->AddActor(actor);
  }
  if (by_cells && o.color_bar) {
    vtkNew<vtkScalarBarActor> bar;
    bar->SetLookupTable(colours);
    bar->SetTitle(o.color_by.c_str());
    bar->SetNumberOfLabels(5);
    bar->GetTitleTextProperty()->SetColor(0.1, 0.1, 0.1);
    bar->GetLabelTextProperty()->SetColor(0.1, 0.1, 0.1);
    bar->SetPosition(0.88, 0.1);
    bar->SetWidth(0.1);
    bar->SetHeight(0.8);
    renderer->AddActor2D(bar);
  }

  // parallel projection fitted to the scene's bounds, 5% margin
  double b[6];
  renderer->ComputeVisiblePropBounds(b);
  const Vec3 centre((b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2);
  const auto [dop, up] = view_axes(o.view);
  const Vec3 right = dop.cross(up);
  double half_up = 0, half_right = 0, depth = 0;
  for (int c = 0; c < 8; ++c) {
    const Vec3 corner(b[c & 1], b[2 + ((c >> 1) & 1)], b[4 + ((c >> 2) & 1)]);
    const Vec3 d = corner - centre;
    half_up = std::max(half_up, std::abs(d.dot(up)));
    half_right = std::max(half_right, std::abs(d.dot(right)));
    depth = std::max(depth, d.norm());
  }
  const double aspect = static_cast<double>(o.width) / o.height;
  double scale = std::max(half_up, half_right / aspect) * 1.05;
  if (!(scale > 0)) scale = 1;
  vtkCamera* cam = renderer->GetActiveCamera();
  cam->ParallelProjectionOn();
  cam->SetFocalPoint(centre.data());
  const Vec3 eye = centre - dop * (depth * 2 + 1);
  cam->SetPosition(eye.data());
  cam->SetViewUp(up.data());
  cam->SetParallelScale(scale);
  renderer->ResetCameraClippingRange();

  vtkNew<vtkRenderWindow> window;
  window->SetOffScreenRendering(1);
  window->SetSize(o.width, o.height);
  window->SetMultiSamples(0);
  window->AddRenderer(renderer);
  window->Render();
  vtkNew<vtkWindowToImageFilter> grab;
  grab->SetInput(window);
  grab->SetInputBufferTypeToRGB();
  grab->ReadFrontBufferOff();
  grab->Update();
  vtkImageData* img = grab->GetOutput();
  int dims[3];
  img->GetDimensions(dims);
  if (dims[0] != o.width || dims[1] != o.height)
    throw RuntimeError("snapshot: the renderer gave a " + std::to_string(dims[0]) + "x" + std::to_string(dims[1]) +
                       " picture instead of " + std::to_string(o.width) + "x" + std::to_string(o.height));
  RgbImage out;
  out.width = o.width;
  out.height = o.height;
  out.rgb.resize(static_cast<size_t>(o.width) * o.height * 3);
  auto* px = static_cast<unsigned char*>(img->GetScalarPointer());
  const size_t row = static_cast<size_t>(o.width) * 3;
  // VTK's rows run from the bottom
  for (int y = 0; y < o.height; ++y)
    std::memcpy(&out.rgb[static_cast<size_t>(y) * row], px + static_cast<size_t>(o.height - 1 - y) * row, row);
  return out;
}

void write_png(const RgbImage& image, const std::filesystem::path& path) {
  if (image.width <= 0 || image.height <= 0 || image.rgb.size() != static_cast<size_t>(image.width) * image.height * 3)
    throw InputError("image", "an RGB picture of width x height x 3 bytes is expected");
  vtkNew<vtkImageData> img;
  img->SetDimensions(image.width, image.height, 1);
  img->AllocateScalars(VTK_UNSIGNED_CHAR, 3);
  auto* px = static_cast<unsigned char*>(img->GetScalarPointer());
  const size_t row = static_cast<size_t>(image.width) * 3;
  for (int y = 0; y < image.height; ++y)
    std::memcpy(px + static_cast<size_t>(image.height - 1 - y) * row, &image.rgb[static_cast<size_t>(y) * row], row);
  AtomicOutput out(path);
  vtkNew<vtkPNGWriter> w;
  w->SetFileName(out.temp_path().c_str());
  w->SetInputData(img);
  w->Write();
  if (w->GetErrorCode() != 0) throw RuntimeError(path.string() + ": cannot write the PNG picture");
  out.commit();
}

void write_png_gray8(const std::vector<uint8_t>& pixels, int width, int height, const std::filesystem::path& path) {
  if (width <= 0 || height <= 0 || pixels.size() != static_cast<size_t>(width) * height)
    throw InputError("image", "a grey picture of width x height bytes is expected, got " + std::to_string(pixels.size()) +
                                  " bytes for " + std::to_string(width) + "x" + std::to_string(height));
  vtkNew<vtkImageData> img;
  img->SetDimensions(width, height, 1);
  img->AllocateScalars(VTK_UNSIGNED_CHAR, 1);
  auto* px = static_cast<unsigned char*>(img->GetScalarPointer());
  const size_t row = static_cast<size_t>(width);
  // VTK's rows run from the bottom
  for (int y = 0; y < height; ++y)
    std::memcpy(px + static_cast<size_t>(height - 1 - y) * row, &pixels[static_cast<size_t>(y) * row], row);
  AtomicOutput out(path);
  vtkNew<vtkPNGWriter> w;
  w->SetFileName(out.temp_path().c_str());
  w->SetInputData(img);
  w->Write();
  if (w->GetErrorCode() != 0) throw RuntimeError(path.string() + ": cannot write the PNG picture");
  out.commit();
}

}  // namespace vasculab
