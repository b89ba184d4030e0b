// Iso-surfaces: closed and outward on the phantom, the right place on mirrored and rotated grids,
// and the same surface VMTK made from the shared aorta level set.
#include <gtest/gtest.h>

#include "expect_input_error.h"

#include <algorithm>
#include <cmath>

#include "test_support.h"
#include "vasculab/modeller/centreline.h"
#include "vasculab/modeller/contour.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/mesh_io.h"
#include "vasculab/modeller/mesh_stats.h"
#include "vasculab/modeller/phantom.h"

namespace vasculab {
namespace {

using test::expect_input_error;

TEST(Contour, PhantomLumenIsClosedOutwardAndOnTheWall) {
  PhantomOptions o;
  o.size = {75, 65, 150};
  o.spacing_mm = Vec3::Constant(2.0);
  const Phantom ph = make_phantom(o);
  const SurfaceMesh s = contour_mask(ph.lumen);
  const SurfaceStats st = surface_stats(s);
  EXPECT_TRUE(st.closed);
  EXPECT_TRUE(st.manifold);
  size_t inside = 0;
  for (uint8_t v : ph.lumen.voxels) inside += v ? 1 : 0;
  const double voxel_volume = 8.0;
  EXPECT_NEAR(st.volume_mm3, static_cast<double>(inside) * voxel_volume, 0.03 * static_cast<double>(inside) * voxel_volume);
  // every vertex lies between an inside and an outside voxel centre: within one voxel of both
  for (const Vec3& p : s.vertices_mm) {
    const Vec3 c = ph.lumen.geometry.physical_to_index(p);
    bool in = false, out = false;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int64_t i = std::llround(c[0]) + dx, j = std::llround(c[1]) + dy, k = std::llround(c[2]) + dz;
          const bool inside_voxel = ph.lumen.geometry.contains(i, j, k) && ph.lumen.at(i, j, k) != 0;
          in = in || inside_voxel;
          out = out || !inside_voxel;
        }
    ASSERT_TRUE(in && out) << p.transpose();
  }
}

TEST(Contour, SphereOnMirroredAndRotatedGrids) {
  const double r = 6.0;
  const Vec3 centre(3.0, -7.0, 11.0);
  for (int variant = 0; variant < 2; ++variant) {
    ImageGeometry g;
    g.size = {24, 24, 24};
    g.spacing_mm = Vec3(0.8, 0.9, 1.0);
    g.direction = variant == 0 ? Mat3(Vec3(-1, 1, 1).asDiagonal())  // one mirrored axis
                               : Mat3(Eigen::AngleAxisd(0.5, Vec3(1, 2, 3).normalized()).toRotationMatrix());
    g.origin_mm = Vec3::Zero();
    g.origin_mm = centre - g.index_to_physical(Vec3(11.5, 11.5, 11.5));
    Image<float> f(g, 0.0f);
    for (int64_t k = 0; k < 24; ++k)
      for (int64_t j = 0; j < 24; ++j)
        for (int64_t i = 0; i < 24; ++i)
          f.at(i, j, k) = static_cast<float>(r - (g.index_to_physical(Vec3(double(i), double(j), double(k))) - centre).norm());
    ContourOptions o;
    o.iso = 0.0;  // a signed distance, positive inside
    const SurfaceMesh s = contour_surface(f, o);
    for (const Vec3& p : s.vertices_mm) EXPECT_NEAR((p - centre).norm(), r, 0.05) << variant;
    const SurfaceStats st = surface_stats(s);
    EXPECT_TRUE(st.closed);
    EXPECT_NEAR(st.volume_mm3, 4.0 / 3.0 * 3.14159265358979 * r * r * r, 0.03 * 904.8) << variant;  // outward: positive
    // the same sphere as a level set, negative inside
    for (float& v : f.voxels) v = -v;
    o.inside_above = false;
    EXPECT_NEAR(surface_stats(contour_surface(f, o)).volume_mm3, st.volume_mm3, 1e-6) << variant;
  }
}

TEST(Contour, SameSurfaceAsVmtkFromTheAortaLevelSet) {
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta-final-levelset.mha");
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta-surface.stl");
  const auto level = std::get<Image<float>>(read_image(test::data_dir() / "vmtk-aorta/aorta-final-levelset.mha"));
  ContourOptions o;
  o.iso = 0.0;
  o.inside_above = false;
  const SurfaceMesh ours = contour_surface(level, o);
  MeshReadOptions ro;
  ro.from_ras = true;
  const SurfaceMesh vmtk = read_surface(test::data_dir() / "vmtk-aorta/aorta-surface.stl", ro);
  EXPECT_EQ(ours.triangles.size(), vmtk.triangles.size());
  EXPECT_NEAR(surface_stats(ours).area_mm2, surface_stats(vmtk).area_mm2, 1e-3 * surface_stats(vmtk).area_mm2);
  const std::vector<double> d = distance_to_surface_mm(vmtk, ours.vertices_mm);
  EXPECT_LT(*std::max_element(d.begin(), d.end()), 1e-3);
  EXPECT_GT(surface_stats(ours).volume_mm3, 0.0);
}

TEST(Contour, RefusesWhatHasNoSurface) {
  ImageGeometry g;
  g.size = {4, 4, 4};
  Image<float> f(g, 1.0f);
  ContourOptions o;
  o.iso = std::nan("");
  expect_input_error([&] { contour_surface(f, o); }, "--iso", "finite");
  o.iso = 2.0;
  expect_input_error([&] { contour_surface(f, o); }, "image", "inside");
  const Image<uint8_t> empty(g, 0);
  expect_input_error([&] { contour_mask(empty); }, "image", "inside");
}

}  // namespace
}  // namespace vasculab
