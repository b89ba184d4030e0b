// bundle.cpp: the lumen's signed distance against analytic shapes, openings, the openings and
// landmarks files, load_bundle and validate_bundle on a bundle made here from the 2 mm phantom and
// on purpose-broken copies of it.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "test_shapes.h"
#include "test_support.h"
#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/common/hash.h"
#include "vasculab/modeller/bundle.h"
#include "vasculab/modeller/centreline.h"
#include "vasculab/modeller/contour.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/mesh_io.h"
#include "vasculab/modeller/mesh_repair.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/modeller/snapshot.h"
#include "vasculab/modeller/tetra.h"

namespace fs = std::filesystem;

namespace vasculab {
namespace {

// a rotation about a tilted axis, as a direction matrix
Mat3 tilted_direction() {
  return Eigen::AngleAxisd(0.4, Vec3(1, 2, 3).normalized()).toRotationMatrix();
}

ImageGeometry aniso_grid(std::array<int64_t, 3> size) {
  ImageGeometry g;
  g.size = size;
  g.spacing_mm = Vec3(0.8, 1.0, 1.3);
  g.origin_mm = Vec3(-12.0, 5.0, 30.0);
  g.direction = tilted_direction();
  return g;
}

template <class F>
Image<uint8_t> mask_where(const ImageGeometry& g, F inside) {
  Image<uint8_t> m(g, 0);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i)
        m.at(i, j, k) = inside(g.index_to_physical(Vec3(double(i), double(j), double(k)))) ? 1 : 0;
  return m;
}

size_t sign_disagreements(const Image<uint8_t>& m, const Image<float>& sdf) {
  size_t bad = 0;
  for (size_t o = 0; o < m.voxels.size(); ++o) bad += (m.voxels[o] && sdf.voxels[o] > 0) || (!m.voxels[o] && sdf.voxels[o] < 0);
  return bad;
}

TEST(BundleSdf, SphereOnAnAnisotropicRotatedGrid) {
  const ImageGeometry g = aniso_grid({{40, 34, 28}});
  const Vec3 c = g.index_to_physical(Vec3(19.3, 16.6, 13.8));
  const double r = 9.0;
  const Image<uint8_t> m = mask_where(g, [&](const Vec3& p) { return (p - c).norm() < r; });
  const Image<float> sdf = lumen_signed_distance_mm(m);
  ASSERT_TRUE(sdf.geometry.same_grid(g));
  EXPECT_EQ(sign_disagreements(m, sdf), 0u);
  // within half the largest spacing of the analytic distance everywhere
  double worst = 0.0;
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 p = g.index_to_physical(Vec3(double(i), double(j), double(k)));
        worst = std::max(worst, std::abs(double(sdf.at(i, j, k)) - ((p - c).norm() - r)));
      }
  EXPECT_LE(worst, 0.5 * 1.3) << "largest error " << worst << " mm";

  // against the exact distance to the marching-cubes wall (an independent point-to-triangle
  // computation): exact next to the wall, within a quarter of the largest spacing beyond
  const SurfaceMesh wall = contour_mask(m);
  std::vector<Vec3> pts;
  std::vector<std::array<int64_t, 3>> ids;
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        pts.push_back(g.index_to_physical(Vec3(double(i), double(j), double(k))));
        ids.push_back({{i, j, k}});
      }
  const std::vector<double> exact = distance_to_surface_mm(wall, pts);
  double worst_band = 0.0, worst_far = 0.0;
  for (size_t n = 0; n < pts.size(); ++n) {
    const auto [i, j, k] = ids[n];
    bool band = false;
    for (int dk = -1; dk <= 1; ++dk)
      for (int dj = -1; dj <= 1; ++dj)
        for (int di = -1; di <= 1; ++di) {
          const bool in = g.contains(i + di, j + dj, k + dk) && m.at(i + di, j + dj, k + dk);
          band = band || in != (m.at(i, j, k) != 0);
        }
    const double e = std::abs(std::abs(double(sdf.at(i, j, k))) - exact[n]);
    (band ? worst_band : worst_far) = std::max(band ? worst_band : worst_far, e);
  }
  EXPECT_LE(worst_band, 1e-5);
  EXPECT_LE(worst_far, 0.25 * 1.3) << "largest error beyond the wall's voxels " << worst_far << " mm";
}

TEST(BundleSdf, TubeOnAnAnisotropicRotatedGrid) {
  const ImageGeometry g = aniso_grid({{44, 40, 30}});
  const Vec3 a = g.index_to_physical(Vec3(21.5, 19.2, 14.7));
  const Vec3 axis = Vec3(0.3, -0.5, 1.0).normalized();
  const double r = 6.5;
  auto axis_distance = [&](const Vec3& p) { return ((p - a) - (p - a).dot(axis) * axis).norm(); };
  const Image<uint8_t> m = mask_where(g, [&](const Vec3& p) { return axis_distance(p) < r; });
  const Image<float> sdf = lumen_signed_distance_mm(m);
  EXPECT_EQ(sign_disagreements(m, sdf), 0u);
  // away from where the tube meets the image border (its caps there are part of the wall)
  double worst = 0.0;
  size_t checked = 0;
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 p = g.index_to_physical(Vec3(double(i), double(j), double(k)));
        if (std::abs((p - a).dot(axis)) > 8.0) continue;
        worst = std::max(worst, std::abs(double(sdf.at(i, j, k)) - (axis_distance(p) - r)));
        ++checked;
      }
  EXPECT_GT(checked, 1000u);
  EXPECT_LE(worst, 0.5 * 1.3) << "largest error " << worst << " mm";
}

// an analytic sphere distance sampled on a rotated anisotropic grid, wrapped as a model
VesselModel sphere_model(const Vec3& c, double r) {
  const ImageGeometry g = aniso_grid({{30, 26, 20}});
  Image<float> sdf(g, 0.0f);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i)
        sdf.at(i, j, k) = float((g.index_to_physical(Vec3(double(i), double(j), double(k))) - c).norm() - r);
  return vessel_model_from_sdf(sdf);
}

TEST(BundleSdf, GradientIsTheDerivativeOfTheInterpolantInsideAndBeyondTheGrid) {
  const ImageGeometry g = aniso_grid({{30, 26, 20}});
  const Vec3 c = g.index_to_physical(Vec3(14.3, 12.6, 9.8));
  const VesselModel m = sphere_model(c, 7.0);
  ASSERT_TRUE(m.has_lumen());
  EXPECT_EQ(m.lumen().voxels.size(), g.voxel_count());
  EXPECT_FALSE(VesselModel().has_lumen());
  std::srand(7);
  auto uniform = [] { return double(std::rand()) / RAND_MAX; };
  int near_wall = 0;
  for (int t = 0; t < 300; ++t) {
    // points inside the grid, and some beyond it (index up to 6 past either end)
    const Vec3 ijk(-6.0 + 41.0 * uniform(), -6.0 + 37.0 * uniform(), -6.0 + 31.0 * uniform());
    const Vec3 p = g.index_to_physical(ijk);
    Vec3 grad;
    const double v = m.sdf_mm(p, grad);
    EXPECT_DOUBLE_EQ(v, m.sdf_mm(p));
    const double h = 1e-6;
    for (int a = 0; a < 3; ++a) {
      const Vec3 e = Vec3::Unit(a) * h;
      const double fd = (m.sdf_mm(p + e) - m.sdf_mm(p - e)) / (2 * h);
      EXPECT_NEAR(grad[a], fd, 1e-5) << "point " << p.transpose() << " axis " << a;
    }
    // near the sphere's surface, inside the grid, the gradient points away from its centre
    const bool inside_grid = (ijk.array() >= 0.0).all() && ijk[0] <= 29 && ijk[1] <= 25 && ijk[2] <= 19;
    if (inside_grid && std::abs((p - c).norm() - 7.0) < 2.0) {
      ++near_wall;
      EXPECT_GT(grad.normalized().dot((p - c).normalized()), 0.97);
      EXPECT_NEAR(grad.norm(), 1.0, 0.1);
    }
  }
  EXPECT_GT(near_wall, 10);
  Vec3 grad;
  EXPECT_EQ(VesselModel().sdf_mm(Vec3::Zero(), grad), std::numeric_limits<double>::infinity());
  EXPECT_EQ(grad, Vec3::Zero());
}

TEST(BundleSdf, ModelFromAnEmptyImageIsRefused) {
  try {
    vessel_model_from_sdf(Image<float>());
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("non-empty"), std::string::npos) << e.what();
  }
}

TEST(BundleSurface, ModelWithASurfaceAnswersLikeItsIndex) {
  // a sphere's mask on the rotated anisotropic grid, its marching cubes and its signed distance
  const ImageGeometry g = aniso_grid({{30, 26, 20}});
  const Vec3 c = g.index_to_physical(Vec3(14.3, 12.6, 9.8));
  const Image<uint8_t> mask = mask_where(g, [&](const Vec3& p) { return (p - c).norm() < 7.0; });
  const SurfaceMesh surface = contour_mask(mask);
  const Image<float> sdf = lumen_signed_distance_mm(mask);
  const VesselModel m = vessel_model_from_sdf(sdf, surface);
  ASSERT_TRUE(m.has_surface());
  EXPECT_TRUE(m.has_lumen());
  EXPECT_EQ(m.surface().triangles, surface.triangles);
  EXPECT_EQ(m.surface().vertices_mm, surface.vertices_mm);
  const SurfaceIndex index(surface);
  std::srand(11);
  auto uniform = [] { return double(std::rand()) / RAND_MAX; };
  int compared = 0;
  for (int t = 0; t < 400; ++t) {
    const Vec3 p = g.index_to_physical(Vec3(-2.0 + 33.0 * uniform(), -2.0 + 29.0 * uniform(), -2.0 + 23.0 * uniform()));
    SurfaceHit a, b;
    const double bound = t % 2 ? std::numeric_limits<double>::infinity() : 2.0;
    const bool found = m.closest_on_surface(p, bound, a);
    ASSERT_EQ(found, index.closest(p, bound, b));
    if (!found) continue;
    EXPECT_EQ(a.signed_distance_mm, b.signed_distance_mm);
    EXPECT_EQ(a.point_mm, b.point_mm);
    EXPECT_EQ(a.normal, b.normal);
    EXPECT_EQ(a.triangle, b.triangle);
    // the sign agrees with the interpolated signed distance away from the wall
    if (std::abs(m.sdf_mm(p)) > 1.0) {
      EXPECT_EQ(a.signed_distance_mm < 0, m.sdf_mm(p) < 0) << p.transpose();
      ++compared;
    }
  }
  EXPECT_GT(compared, 100);
}

TEST(BundleSurface, ModelsWithoutASurfaceAndBadSurfaces) {
  SurfaceHit hit;
  hit.triangle = 7;
  const VesselModel lumen_only = sphere_model(Vec3(0, 0, 0), 5.0);
  EXPECT_FALSE(lumen_only.has_surface());
  EXPECT_FALSE(lumen_only.closest_on_surface(Vec3::Zero(), std::numeric_limits<double>::infinity(), hit));
  EXPECT_FALSE(VesselModel().has_surface());
  EXPECT_FALSE(VesselModel().closest_on_surface(Vec3::Zero(), std::numeric_limits<double>::infinity(), hit));
  EXPECT_EQ(hit.triangle, 7);
  const Image<float> sdf = sphere_model(Vec3(0, 0, 0), 5.0).lumen_sdf();
  const std::string empty = test::input_error_of([&] { vessel_model_from_sdf(sdf, SurfaceMesh()); });
  EXPECT_EQ(empty.rfind("surface: has no triangles", 0), 0u) << empty;
  SurfaceMesh bad = test::cylinder_surface(3.0, 10.0, 12, 4, true);
  bad.triangles[9][2] = 1000;
  const std::string index = test::input_error_of([&] { vessel_model_from_sdf(sdf, bad); });
  EXPECT_EQ(index.rfind("surface: triangle 9 has vertex index 1000", 0), 0u) << index;
  // the signed distance is checked first
  EXPECT_EQ(test::input_error_of([&] { vessel_model_from_sdf(Image<float>(), bad); }).rfind("signed distance", 0), 0u);
}

TEST(BundleSdf, PlaneWallSitsHalfwayBetweenVoxelCentres) {
  // lumen i <= 10 on a 2.5 mm axis: the wall is the plane i = 10.5, exactly
  ImageGeometry g;
  g.size = {{30, 12, 12}};
  g.spacing_mm = Vec3(2.5, 1.0, 1.5);
  Image<uint8_t> m(g, 0);
  for (int64_t k = 0; k < 12; ++k)
    for (int64_t j = 0; j < 12; ++j)
      for (int64_t i = 0; i <= 10; ++i) m.at(i, j, k) = 1;
  const Image<float> sdf = lumen_signed_distance_mm(m);
  // (where the plane is nearer than the caps at the y and z borders, 0.5 and 0.75 mm beyond them)
  for (int64_t k = 3; k < 9; ++k)
    for (int64_t j = 4; j < 8; ++j) {
      EXPECT_NEAR(sdf.at(10, j, k), -1.25, 1e-5);
      EXPECT_NEAR(sdf.at(9, j, k), -2.5 - 1.25, 1e-5);
      EXPECT_NEAR(sdf.at(11, j, k), 1.25, 1e-5);
      EXPECT_NEAR(sdf.at(29, j, k), 18.5 * 2.5, 1e-4);
    }
}

TEST(BundleSdf, RefusesEmptyAndOneSidedMasks) {
  ImageGeometry g;
  g.size = {{5, 5, 5}};
  try {
    (void)lumen_signed_distance_mm(Image<uint8_t>(g, 0));
    FAIL() << "no lumen voxel accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), "mask");
    EXPECT_NE(e.detail().find("no lumen voxel"), std::string::npos) << e.what();
  }
  try {
    (void)lumen_signed_distance_mm(Image<uint8_t>(g, 1));
    FAIL() << "no outside voxel accepted";
  } catch (const InputError& e) {
    EXPECT_NE(e.detail().find("no outside voxel"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)lumen_signed_distance_mm(Image<uint8_t>()), InputError);
}

// ---- openings ----------------------------------------------------------------------------------

TEST(BundleOpenings, CylinderEndsAreNamedFromTheCentreline) {
  const double r = 5.0, h = 40.0;
  const SurfaceMesh closed = test::cylinder_surface(r, h, 48, 17, true);
  Centreline c;
  std::vector<int32_t> ids;
  for (int k = 0; k < 11; ++k) ids.push_back(c.add_node(Vec3(0, 0, 4.0 + 3.2 * k), r));
  c.add_branch("vessel", ids);
  ClipEndsOptions o;
  o.inset_mm = 3.0;
  const SurfaceMesh open = clip_ends(closed, c, o).surface;
  const auto openings = bundle_openings(open, c);
  ASSERT_EQ(openings.size(), 2u);
  for (const BundleOpening& op : openings) {
    EXPECT_NEAR(op.radius_mm, std::sqrt(op.area_mm2 / M_PI), 1e-12);
    EXPECT_NEAR(op.radius_mm, r, 0.02 * r);
    EXPECT_NEAR(op.normal.norm(), 1.0, 1e-9);
    EXPECT_EQ(op.branch, "vessel");
    if (op.name == "vessel_inlet") {
      EXPECT_NEAR((op.centre_mm - Vec3(0, 0, 3.0)).norm(), 0.0, 1e-9);
      EXPECT_LT(op.normal.z(), -0.999);
    } else {
      EXPECT_EQ(op.name, "vessel_outlet");
      EXPECT_NEAR((op.centre_mm - Vec3(0, 0, 37.0)).norm(), 0.0, 1e-9);
      EXPECT_GT(op.normal.z(), 0.999);
    }
  }
  // a centreline whose ends are far from the openings names none
  Centreline far;
  far.add_branch("elsewhere", {far.add_node(Vec3(100, 0, 0), 1.0), far.add_node(Vec3(120, 0, 0), 1.0)});
  const auto unnamed = bundle_openings(open, far);
  ASSERT_EQ(unnamed.size(), 2u);
  EXPECT_EQ(unnamed[0].name, "opening_0");
  EXPECT_EQ(unnamed[1].name, "opening_1");
  EXPECT_EQ(unnamed[0].branch, "");
}

TEST(BundleOpenings, JsonRoundTripAndRefusals) {
  const fs::path dir = test::scratch_dir();
  auto opening = [](const std::string& name, const Vec3& c, const Vec3& n, double r, double area, const std::string& b) {
    BundleOpening o;
    o.name = name;
    o.centre_mm = c;
    o.normal = n;
    o.radius_mm = r;
    o.area_mm2 = area;
    o.branch = b;
    return o;
  };
  std::vector<BundleOpening> in{
      opening("aorta_inlet", Vec3(1.0 / 3.0, -2.5, 1e-7), Vec3(0, 0, 1), 9.75, M_PI * 9.75 * 9.75, "aorta"),
      opening("opening_1", Vec3(5, 6, 7), Vec3(0.6, 0.8, 0), 2.0, 4.0 * M_PI, "")};
  write_text_file(dir / "openings.json", openings_json(in));
  const auto out = read_openings_json(dir / "openings.json");
  ASSERT_EQ(out.size(), 2u);
  for (size_t k = 0; k < 2; ++k) {
    EXPECT_EQ(out[k].name, in[k].name);
    EXPECT_EQ(out[k].branch, in[k].branch);
    EXPECT_EQ(out[k].centre_mm, in[k].centre_mm);  // exactly
    EXPECT_EQ(out[k].normal, in[k].normal);
    EXPECT_EQ(out[k].radius_mm, in[k].radius_mm);
    EXPECT_EQ(out[k].area_mm2, in[k].area_mm2);
  }
  auto refused = [&](const std::string& text) -> std::string {
    write_text_file(dir / "bad.json", text);
    try {
      (void)read_openings_json(dir / "bad.json");
    } catch (const InputError& e) {
      EXPECT_EQ(e.subject(), (dir / "bad.json").string());
      return e.detail();
    }
    return "(accepted)";
  };
  EXPECT_NE(refused(R"({"frame":"LPS","units":"cm","openings":[]})").find("/units"), std::string::npos);
  EXPECT_NE(refused(R"({"frame":"RAS","units":"mm","openings":[]})").find("/frame"), std::string::npos);
  EXPECT_NE(refused(R"({"frame":"LPS","units":"mm","openings":[{"name":"a","normal":[0,0,1],"radius_mm":1,"area_mm2":3}]})")
                .find("/openings/0/centre_mm: is missing"),
            std::string::npos);
  EXPECT_NE(refused(R"({"frame":"LPS","units":"mm","openings":[{"name":"a","centre_mm":[0,0],"normal":[0,0,1],"radius_mm":1,"area_mm2":3}]})")
                .find("three numbers"),
            std::string::npos);
  EXPECT_NE(refused("{not json").find("not valid JSON"), std::string::npos);
}

// ---- a bundle made from the 2 mm phantom, once per test program ---------------------------------

void write_manifest(const fs::path& dir, const std::string& units = "mm") {
  nlohmann::ordered_json arts = nlohmann::ordered_json::object();
  for (const std::string& name : bundle_artefact_names())
    if (fs::exists(dir / name)) arts[name] = {{"sha256", sha256_file(dir / name)}, {"bytes", fs::file_size(dir / name)}};
  const Image<uint8_t> lumen = std::get<Image<uint8_t>>(read_image(dir / "lumen.mha"));
  const ImageGeometry& g = lumen.geometry;
  nlohmann::ordered_json dir9 = nlohmann::ordered_json::array();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) dir9.push_back(g.direction(r, c));
  const nlohmann::ordered_json m = {
      {"format", "vasculab-bundle"},
      {"format_version", 1},
      {"units", units},
      {"frame", "LPS"},
      {"created_by", "vasculab 0.1.0"},
      {"source",
       {{"kind", "image"},
        {"path_name", "ct.mha"},
        {"geometry",
         {{"size", {g.size[0], g.size[1], g.size[2]}},
          {"spacing_mm", {g.spacing_mm.x(), g.spacing_mm.y(), g.spacing_mm.z()}},
          {"origin_mm", {g.origin_mm.x(), g.origin_mm.y(), g.origin_mm.z()}},
          {"direction", dir9}}},
        {"content_sha256", std::string(64, 'a')}}},
      {"recipe", {{"format", "vasculab-recipe"}, {"format_version", 1}, {"name", "test"}}},
      {"steps", {{{"id", "lumen"}, {"tool", "phantom"}, {"tool_version", "0.1.0"}, {"key", std::string(64, 'b')},
                  {"seconds", 1.5}, {"cached", false}}}},
      {"artefacts", arts}};
  write_text_file(dir / "manifest.json", m.dump(2) + "\n");
}

struct TestBundle {
  fs::path root, dir;
  Phantom phantom;
  size_t surface_triangles = 0, wall_tetrahedra = 0, open_loops = 0;
  TestBundle() {
    std::string tmpl = (fs::temp_directory_path() / "vasculab-bundle-test-XXXXXX").string();
    if (!mkdtemp(tmpl.data())) std::abort();
    root = tmpl;
    dir = root / "bundle";
    fs::create_directories(dir);
    PhantomOptions po;
    po.size = {{100, 100, 150}};
    po.spacing_mm = Vec3(2.0, 2.0, 2.0);
    po.noise_hu = 0.0;
    phantom = make_phantom(po);
    write_image(phantom.lumen, dir / "lumen.mha");
    write_image(lumen_signed_distance_mm(phantom.lumen), dir / "lumen_sdf.mha");
    const SurfaceMesh surface = contour_mask(phantom.lumen);
    surface_triangles = surface.triangles.size();
    write_surface(surface, dir / "surface.vtp");
    ClipEndsOptions co;
    co.all_ends = true;
    const SurfaceMesh open = clip_ends(surface, phantom.centreline, co).surface;
    open_loops = mesh_boundary_loops(open).size();
    write_surface(open, dir / "surface_open.vtp");
    write_centreline(phantom.centreline, dir / "centreline.vtp");
    TetraOptions to;
    to.wall_mm = 1.0;
    const TetMesh wall = tetrahedralise_surface(open, to);
    wall_tetrahedra = wall.tetrahedra.size();
    write_tet_mesh(wall, dir / "wall.vtu");
    write_text_file(dir / "openings.json", openings_json(bundle_openings(open, phantom.centreline)));
    write_phantom(phantom, root / "phantom");
    fs::copy_file(root / "phantom" / "landmarks.json", dir / "landmarks.json");
    RgbImage px;
    px.width = px.height = 1;
    px.rgb = {200, 30, 30};
    write_png(px, dir / "preview.png");
    write_manifest(dir);
  }
  ~TestBundle() {
    std::error_code ec;
    if (!std::getenv("VASCULAB_KEEP_SCRATCH")) fs::remove_all(root, ec);
  }
  // a fresh copy of the valid bundle to break
  fs::path copy(const std::string& name) const {
    const fs::path to = root / name;
    fs::remove_all(to);
    fs::copy(dir, to, fs::copy_options::recursive);
    return to;
  }
};

const TestBundle& bundle() {
  static const TestBundle b;
  return b;
}

TEST(BundleLandmarks, ReadsWhatThePhantomWrites) {
  const fs::path dir = test::scratch_dir();
  const Phantom& ph = bundle().phantom;
  ASSERT_GE(ph.landmarks.size(), 2u);
  const auto lm = read_landmarks_json(bundle().root / "phantom" / "landmarks.json");
  ASSERT_EQ(lm.size(), ph.landmarks.size());
  for (size_t k = 0; k < lm.size(); ++k) {
    EXPECT_EQ(lm[k].name, ph.landmarks[k].name);
    EXPECT_EQ(lm[k].position_mm, ph.landmarks[k].position_mm);
  }
  write_text_file(dir / "empty.json", R"({"frame":"LPS","units":"mm","landmarks":{}})");
  EXPECT_TRUE(read_landmarks_json(dir / "empty.json").empty());
  write_text_file(dir / "bad.json", R"({"frame":"LPS","units":"mm","landmarks":{"a":[1,2]}})");
  try {
    (void)read_landmarks_json(dir / "bad.json");
    FAIL() << "a two-number landmark accepted";
  } catch (const InputError& e) {
    EXPECT_NE(e.detail().find("/landmarks/a: must be an array of three numbers"), std::string::npos) << e.what();
  }
}

std::string issues_text(const std::vector<BundleIssue>& issues) {
  std::string s;
  for (const auto& i : issues) s += i.file + ": " + i.check + ": " + i.detail + "\n";
  return s.empty() ? "(no issue)" : s;
}

bool has_issue(const std::vector<BundleIssue>& issues, const std::string& file, const std::string& check) {
  for (const auto& i : issues)
    if (i.file == file && i.check == check) return true;
  return false;
}

std::string load_error(const fs::path& dir) {
  try {
    (void)load_bundle(dir);
  } catch (const InputError& e) {
    return e.what();
  }
  return "(loaded)";
}

TEST(Bundle, ValidBundleValidatesAndLoads) {
  const TestBundle& b = bundle();
  const auto issues = validate_bundle(b.dir);
  EXPECT_TRUE(issues.empty()) << issues_text(issues);

  const VesselModel m = load_bundle(b.dir);
  EXPECT_EQ(m.path(), b.dir);
  EXPECT_EQ(m.manifest().format_version, 1);
  EXPECT_EQ(m.manifest().units, "mm");
  ASSERT_TRUE(m.manifest().has_source_geometry);
  EXPECT_TRUE(m.manifest().source_geometry.same_grid(b.phantom.lumen.geometry, 1e-9));
  ASSERT_EQ(m.manifest().steps.size(), 1u);
  EXPECT_DOUBLE_EQ(m.manifest().steps[0].seconds, 1.5);
  EXPECT_EQ(m.manifest().artefacts.size(), 9u);
  EXPECT_NE(m.manifest_json().find("\"vasculab-bundle\""), std::string::npos);
  EXPECT_TRUE(m.lumen().geometry.same_grid(b.phantom.lumen.geometry, 1e-9));
  EXPECT_EQ(m.lumen().voxels, b.phantom.lumen.voxels);
  EXPECT_TRUE(m.lumen_sdf().geometry.same_grid(m.lumen().geometry));
  EXPECT_EQ(m.surface().triangles.size(), b.surface_triangles);
  EXPECT_EQ(mesh_boundary_loops(m.surface_open()).size(), b.open_loops);
  EXPECT_EQ(m.centreline().branches.size(), b.phantom.centreline.branches.size());
  EXPECT_EQ(m.wall().tetrahedra.size(), b.wall_tetrahedra);
  EXPECT_EQ(m.landmarks().size(), b.phantom.landmarks.size());
  ASSERT_EQ(m.openings().size(), b.open_loops);
  bool aorta_inlet = false;
  for (const BundleOpening& o : m.openings()) {
    EXPECT_NEAR(o.radius_mm, std::sqrt(o.area_mm2 / M_PI), 1e-9);
    if (o.name == "aorta_inlet") {
      aorta_inlet = true;
      EXPECT_EQ(o.branch, "aorta");
      EXPECT_GT(o.normal.z(), 0.9);
    }
  }
  EXPECT_TRUE(aorta_inlet);

  // copies share the data
  const VesselModel copy = m;
  EXPECT_EQ(&copy.lumen(), &m.lumen());
}

TEST(Bundle, SdfAtTheAortaCentreIsMinusItsRadius) {
  const VesselModel m = load_bundle(bundle().dir);
  const Centreline& c = bundle().phantom.centreline;
  size_t checked = 0;
  for (const auto& br : c.branches) {
    if (br.name != "aorta") continue;
    // away from the ends, where the lumen is cut by the image border. Within one voxel (2 mm): the
    // marching-cubes wall of the voxelised tube lies up to half a voxel inside the analytic radius,
    // and trilinear interpolation rounds off the distance's ridge on the axis by up to about as much
    for (size_t k = 3; k + 3 < br.nodes.size(); ++k) {
      const auto& n = c.nodes[static_cast<size_t>(br.nodes[k])];
      EXPECT_NEAR(m.sdf_mm(n.position_mm), -n.radius_mm, 2.0) << "node " << k << " radius " << n.radius_mm;
      ++checked;
    }
  }
  EXPECT_GT(checked, 10u);
  // far outside the vessels, and beyond the grid: positive, growing with the distance to the grid
  const ImageGeometry& g = m.lumen_sdf().geometry;
  const Vec3 corner = g.index_to_physical(Vec3(0, 0, 0));
  EXPECT_GT(m.sdf_mm(corner), 30.0);
  const Vec3 beyond = corner - Vec3(0, 0, 50.0);
  EXPECT_NEAR(m.sdf_mm(beyond), m.sdf_mm(corner) + 50.0, 1e-6);
  // at a voxel centre: the voxel's value
  EXPECT_NEAR(m.sdf_mm(g.index_to_physical(Vec3(10, 20, 30))), m.lumen_sdf().at(10, 20, 30), 1e-6);
  EXPECT_EQ(VesselModel().sdf_mm(Vec3::Zero()), std::numeric_limits<double>::infinity());
}

TEST(Bundle, SdfVoxelsMatchTheExactDistanceToTheSurface) {
  // every other voxel within 12 mm of the wall, against the exact point-to-triangle distance
  const VesselModel m = load_bundle(bundle().dir);
  const ImageGeometry& g = m.lumen().geometry;
  std::vector<Vec3> pts;
  std::vector<float> values;
  for (int64_t k = 0; k < g.size[2]; k += 3)
    for (int64_t j = 0; j < g.size[1]; j += 2)
      for (int64_t i = 0; i < g.size[0]; i += 2)
        if (std::abs(m.lumen_sdf().at(i, j, k)) < 12.0f) {
          pts.push_back(g.index_to_physical(Vec3(double(i), double(j), double(k))));
          values.push_back(m.lumen_sdf().at(i, j, k));
        }
  ASSERT_GT(pts.size(), 1000u);
  const std::vector<double> exact = distance_to_surface_mm(m.surface(), pts);
  double worst = 0.0;
  for (size_t n = 0; n < pts.size(); ++n) worst = std::max(worst, std::abs(std::abs(double(values[n])) - exact[n]));
  EXPECT_LE(worst, 0.25) << "largest error " << worst << " mm at 2 mm spacing";
}

TEST(Bundle, LoadedSurfaceIsIndexedAndAgreesWithTheMask) {
  // every third voxel centre: the sign of the surface's distance is the mask's (no voxel centre
  // lies on a marching-cubes wall), its size within the signed distance image's accuracy
  const VesselModel m = load_bundle(bundle().dir);
  ASSERT_TRUE(m.has_surface());
  const ImageGeometry& g = m.lumen().geometry;
  size_t inside = 0, outside = 0;
  double worst = 0.0;
  for (int64_t k = 1; k < g.size[2]; k += 3)
    for (int64_t j = 1; j < g.size[1]; j += 3)
      for (int64_t i = 1; i < g.size[0]; i += 3) {
        const Vec3 p = g.index_to_physical(Vec3(double(i), double(j), double(k)));
        SurfaceHit hit;
        ASSERT_TRUE(m.closest_on_surface(p, std::numeric_limits<double>::infinity(), hit));
        const bool in = m.lumen().at(i, j, k) != 0;
        ASSERT_EQ(hit.signed_distance_mm < 0, in) << "voxel " << i << " " << j << " " << k;
        (in ? inside : outside) += 1;
        if (std::abs(hit.signed_distance_mm) < 12.0)
          worst = std::max(worst, std::abs(hit.signed_distance_mm - double(m.lumen_sdf().at(i, j, k))));
      }
  EXPECT_GT(inside, 100u);
  EXPECT_GT(outside, 1000u);
  EXPECT_LE(worst, 0.25) << "largest difference from lumen_sdf, mm, at 2 mm spacing";
  // bounded: a voxel far from the wall finds nothing within 1 mm
  SurfaceHit hit;
  EXPECT_FALSE(m.closest_on_surface(g.index_to_physical(Vec3(0, 0, 0)), 1.0, hit));
}

TEST(Bundle, FlippedByteIsAHashMismatch) {
  const fs::path d = bundle().copy("flipped");
  {
    std::fstream f(d / "surface.vtp", std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(-100, std::ios::end);
    char c = 0;
    f.read(&c, 1);
    f.seekp(-100, std::ios::end);
    c = static_cast<char>(c ^ 0x20);
    f.write(&c, 1);
  }
  const auto issues = validate_bundle(d);
  EXPECT_TRUE(has_issue(issues, "surface.vtp", "sha256")) << issues_text(issues);
  const std::string err = load_error(d);
  EXPECT_NE(err.find("surface.vtp: sha256"), std::string::npos) << err;
  EXPECT_NE(err.find("differs from manifest.json's"), std::string::npos) << err;
}

TEST(Bundle, DeletedWallIsMissing) {
  const fs::path d = bundle().copy("no_wall");
  fs::remove(d / "wall.vtu");
  const auto issues = validate_bundle(d);
  ASSERT_EQ(issues.size(), 1u) << issues_text(issues);
  EXPECT_TRUE(has_issue(issues, "wall.vtu", "present")) << issues_text(issues);
  EXPECT_NE(load_error(d).find("wall.vtu: is missing"), std::string::npos) << load_error(d);
}

TEST(Bundle, FlippedSdfSignFailsOnlyTheSignCheck) {
  const fs::path d = bundle().copy("sdf_sign");
  Image<float> sdf = std::get<Image<float>>(read_image(d / "lumen_sdf.mha"));
  for (float& v : sdf.voxels) v = -v;
  write_image(sdf, d / "lumen_sdf.mha");
  write_manifest(d);
  const auto issues = validate_bundle(d);
  ASSERT_EQ(issues.size(), 1u) << issues_text(issues);
  EXPECT_EQ(issues[0].file, "lumen_sdf.mha");
  EXPECT_EQ(issues[0].check, "sign");
  EXPECT_NE(issues[0].detail.find("must be negative inside"), std::string::npos) << issues[0].detail;
}

TEST(Bundle, CentrelineMovedOutsideTheLumen) {
  const fs::path d = bundle().copy("centreline_out");
  Centreline c = bundle().phantom.centreline;
  for (auto& n : c.nodes) n.position_mm += Vec3(30.0, 0, 0);
  write_centreline(c, d / "centreline.vtp");
  write_manifest(d);
  const auto issues = validate_bundle(d);
  ASSERT_EQ(issues.size(), 1u) << issues_text(issues);
  EXPECT_TRUE(has_issue(issues, "centreline.vtp", "inside")) << issues_text(issues);
  EXPECT_NE(issues[0].detail.find("points lie outside the lumen"), std::string::npos) << issues[0].detail;
}

TEST(Bundle, OpeningMovedOffTheSurface) {
  const fs::path d = bundle().copy("opening_off");
  auto openings = read_openings_json(d / "openings.json");
  ASSERT_FALSE(openings.empty());
  openings[0].centre_mm += Vec3(0, 0, 5.0);
  write_text_file(d / "openings.json", openings_json(openings));
  write_manifest(d);
  const auto issues = validate_bundle(d);
  ASSERT_EQ(issues.size(), 1u) << issues_text(issues);
  EXPECT_TRUE(has_issue(issues, "openings.json", "on-surface")) << issues_text(issues);
  EXPECT_NE(issues[0].detail.find("'" + openings[0].name + "'"), std::string::npos) << issues[0].detail;
}

TEST(Bundle, OpenSurfaceIsNotClosed) {
  const fs::path d = bundle().copy("open_surface");
  fs::copy_file(d / "surface_open.vtp", d / "surface.vtp", fs::copy_options::overwrite_existing);
  write_manifest(d);
  const auto issues = validate_bundle(d);
  EXPECT_TRUE(has_issue(issues, "surface.vtp", "closed")) << issues_text(issues);
  for (const auto& i : issues) EXPECT_EQ(i.file, "surface.vtp") << issues_text(issues);
}

TEST(Bundle, ManifestInCentimetresIsRefused) {
  const fs::path d = bundle().copy("units_cm");
  write_manifest(d, "cm");
  const auto issues = validate_bundle(d);
  ASSERT_EQ(issues.size(), 1u) << issues_text(issues);
  EXPECT_TRUE(has_issue(issues, "manifest.json", "units")) << issues_text(issues);
  const std::string err = load_error(d);
  EXPECT_NE(err.find("manifest.json: units are 'cm'; only \"mm\" is accepted"), std::string::npos) << err;
}

TEST(Bundle, EveryProblemIsReportedAtOnce) {
  const fs::path d = bundle().copy("many");
  fs::remove(d / "wall.vtu");
  fs::remove(d / "preview.png");
  write_text_file(d / "landmarks.json", "{broken");
  {
    // an unlisted artefact and an unsupported version
    nlohmann::json m = nlohmann::json::parse(std::ifstream(d / "manifest.json"));
    m["format_version"] = 2;
    m["artefacts"].erase("openings.json");
    write_text_file(d / "manifest.json", m.dump());
  }
  const auto issues = validate_bundle(d);
  EXPECT_TRUE(has_issue(issues, "wall.vtu", "present")) << issues_text(issues);
  EXPECT_TRUE(has_issue(issues, "preview.png", "present")) << issues_text(issues);
  EXPECT_TRUE(has_issue(issues, "landmarks.json", "sha256")) << issues_text(issues);
  EXPECT_TRUE(has_issue(issues, "landmarks.json", "readable")) << issues_text(issues);
  EXPECT_TRUE(has_issue(issues, "manifest.json", "format_version")) << issues_text(issues);
  EXPECT_TRUE(has_issue(issues, "openings.json", "listed")) << issues_text(issues);
  EXPECT_NE(load_error(d).find("format_version 2 is not supported"), std::string::npos) << load_error(d);

  fs::remove(d / "manifest.json");
  EXPECT_TRUE(has_issue(validate_bundle(d), "manifest.json", "present"));
  EXPECT_NE(load_error(d).find("manifest.json: is missing"), std::string::npos) << load_error(d);
  const auto none = validate_bundle(d / "nowhere");
  ASSERT_EQ(none.size(), 1u);
  EXPECT_EQ(none[0].check, "present");
}

TEST(Bundle, FlatTetrahedronAndNoWallRegion) {
  const fs::path d = bundle().copy("bad_wall");
  TetMesh wall = read_tet_mesh(d / "wall.vtu");
  for (int32_t& r : wall.region) r = kRegionLumen;
  // a flat element: four coplanar corners
  const auto v0 = static_cast<int32_t>(wall.vertices_mm.size());
  for (const Vec3& p : {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(1, 1, 0)}) wall.vertices_mm.push_back(p);
  wall.tetrahedra.push_back({v0, v0 + 1, v0 + 2, v0 + 3});
  wall.region.push_back(kRegionLumen);
  wall.cell_data.clear();
  write_tet_mesh(wall, d / "wall.vtu");
  write_manifest(d);
  const auto issues = validate_bundle(d);
  ASSERT_EQ(issues.size(), 2u) << issues_text(issues);
  EXPECT_TRUE(has_issue(issues, "wall.vtu", "inverted")) << issues_text(issues);
  EXPECT_TRUE(has_issue(issues, "wall.vtu", "regions")) << issues_text(issues);
  EXPECT_NE(issues[0].detail.find("1 of "), std::string::npos) << issues_text(issues);
}

TEST(Bundle, UnreadableManifestIsReportedWithItsField) {
  const fs::path d = bundle().copy("bad_manifest");
  write_text_file(d / "manifest.json", "{\"format\": \"vasculab-bundle\",");
  auto issues = validate_bundle(d);
  ASSERT_EQ(issues.size(), 1u) << issues_text(issues);
  EXPECT_TRUE(has_issue(issues, "manifest.json", "parse")) << issues_text(issues);
  EXPECT_NE(issues[0].detail.find("is not valid JSON"), std::string::npos) << issues[0].detail;

  write_text_file(d / "manifest.json", R"({"format": "vasculab-bundle", "format_version": 1, "units": "mm", "frame": "LPS",
                                          "artefacts": {"lumen.mha": {"sha256": 7}}})");
  issues = validate_bundle(d);
  ASSERT_EQ(issues.size(), 1u) << issues_text(issues);
  EXPECT_EQ(issues[0].detail, "/artefacts/lumen.mha/sha256: must be a string");
  EXPECT_NE(load_error(d).find("manifest.json: /artefacts/lumen.mha/sha256: must be a string"), std::string::npos)
      << load_error(d);
}

}  // namespace
}  // namespace vasculab
