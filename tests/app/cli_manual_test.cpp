// `vasculab edit draw`, `segment splines` and `segment hierarchical` as a user runs them.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>

#include "test_support.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/mesh_io.h"

namespace fs = std::filesystem;
using namespace vasculab;
using vasculab::test::run_vasculab;
using vasculab::test::shell_quote;

namespace {

std::string q(const fs::path& p) { return shell_quote(p.string()); }

void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

// a 60x50x20 int16 image at 0.8 mm (an oblique direction) with a bright disc column of radius
// 8 mm along k around index (30, 25), plus noise
fs::path disc_image(const fs::path& dir, ImageGeometry* geometry = nullptr) {
  ImageGeometry g;
  g.size = {{60, 50, 20}};
  g.spacing_mm = Vec3(0.8, 0.8, 1.5);
  g.direction = Eigen::AngleAxisd(0.3, Vec3(0, 0, 1)).toRotationMatrix();
  g.origin_mm = Vec3(-10, 5, 20);
  Image<int16_t> img(g);
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 15.0);
  for (int64_t k = 0; k < 20; ++k)
    for (int64_t j = 0; j < 50; ++j)
      for (int64_t i = 0; i < 60; ++i) {
        const double d = 0.8 * std::hypot(i - 30.0, j - 25.0);
        img.at(i, j, k) = static_cast<int16_t>(std::lround((d <= 8.0 ? 350.0 : 40.0) + noise(rng)));
      }
  const fs::path p = dir / "disc.mha";
  write_image(img, p);
  if (geometry) *geometry = g;
  return p;
}

Image<uint8_t> read_u8(const fs::path& p) { return std::get<Image<uint8_t>>(read_image(p)); }

size_t count_nonzero(const Image<uint8_t>& m, int value = -1) {
  size_t n = 0;
  for (auto v : m.voxels) n += value < 0 ? v != 0 : v == value;
  return n;
}

std::string pt(const Vec3& p) {
  char b[128];
  std::snprintf(b, sizeof b, "%.9g %.9g %.9g", p.x(), p.y(), p.z());
  return b;
}

}  // namespace

TEST(CliManual, HelpSaysUnitsAndDefaults) {
  for (const char* sub : {"edit draw", "segment splines", "segment hierarchical"}) {
    const auto r = run_vasculab(std::string(sub) + " --help");
    EXPECT_EQ(r.exit_code, 0) << sub;
    EXPECT_NE(r.out.find("mm"), std::string::npos) << sub;
    EXPECT_NE(r.out.find("default"), std::string::npos) << sub;
  }
}

TEST(CliManual, DrawSphereOnABlankGridAndEraseABoxOnACopy) {
  const fs::path dir = test::scratch_dir();
  ImageGeometry g;
  const fs::path in = disc_image(dir, &g);
  const Vec3 c = g.index_to_physical(Vec3(30, 25, 10));
  char sphere[128];
  std::snprintf(sphere, sizeof sphere, "%.9g,%.9g,%.9g,6", c.x(), c.y(), c.z());
  auto r = run_vasculab("edit draw -q --like " + q(in) + " --sphere " + sphere + " --value 7 -o " + q(dir / "s.mha"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Image<uint8_t> s = read_u8(dir / "s.mha");
  EXPECT_NEAR(count_nonzero(s, 7) * g.spacing_mm.prod(), 4.0 / 3.0 * M_PI * 216, 0.05 * 4.0 / 3.0 * M_PI * 216);
  // value 0 inside a box on a copy of the CT: int16 kept, the box erased, the rest untouched
  const Vec3 lo = c - Vec3(3, 3, 3), hi = c + Vec3(3, 3, 3);
  char box[200];
  std::snprintf(box, sizeof box, "%.9g,%.9g,%.9g,%.9g,%.9g,%.9g", lo.x(), lo.y(), lo.z(), hi.x(), hi.y(), hi.z());
  r = run_vasculab("edit draw -q -i " + q(in) + " --box " + box + " --value 0 -o " + q(dir / "b.mha"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto before = std::get<Image<int16_t>>(read_image(in));
  const auto after = std::get<Image<int16_t>>(read_image(dir / "b.mha"));
  EXPECT_EQ(after.at(30, 25, 10), 0);
  EXPECT_EQ(after.at(5, 5, 5), before.at(5, 5, 5));
  size_t zeroed = 0;
  for (size_t n = 0; n < after.voxels.size(); ++n) zeroed += after.voxels[n] == 0 && before.voxels[n] != 0;
  EXPECT_NEAR(zeroed * g.spacing_mm.prod(), 216.0, 0.25 * 216.0);
}

TEST(CliManual, DrawLinesWithValuesAndPoints) {
  const fs::path dir = test::scratch_dir();
  ImageGeometry g;
  const fs::path in = disc_image(dir, &g);
  const Vec3 a = g.index_to_physical(Vec3(10, 10, 5)), b = g.index_to_physical(Vec3(50, 10, 5));
  write(dir / "l.txt", "LINES\n1\n2 " + pt(a) + " 0 " + pt(b) + " 200\n");
  write(dir / "p.txt", "POINTS\n1\n" + pt(g.index_to_physical(Vec3(3, 4, 6))) + "\n");
  const auto r = run_vasculab("edit draw -q --like " + q(in) + " --type float32 --lines " + q(dir / "l.txt") +
                              " --points " + q(dir / "p.txt") + " --value 9 -o " + q(dir / "o.mha"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto o = std::get<Image<float>>(read_image(dir / "o.mha"));
  EXPECT_NEAR(o.at(30, 10, 5), 100.0, 5.1);  // halfway: 200 * 20 / 40
  EXPECT_EQ(o.at(3, 4, 6), 9.0f);
}

TEST(CliManual, DrawErrorsNameTheOptionOrTheLine) {
  const fs::path dir = test::scratch_dir();
  const fs::path in = disc_image(dir);
  auto r = run_vasculab("edit draw --sphere 0,0,0,1 -o " + q(dir / "o.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("vasculab: error: -i: give exactly one of"), std::string::npos) << r.err;
  write(dir / "bad.txt", "POINTS\n2\n1 2 3\n1 2\n");
  r = run_vasculab("edit draw --like " + q(in) + " --points " + q(dir / "bad.txt") + " -o " + q(dir / "o.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("vasculab: error: " + (dir / "bad.txt").string() + ":4: 2 numbers"), std::string::npos) << r.err;
  r = run_vasculab("edit draw --like " + q(in) + " --sphere 0,0,0,-1 -o " + q(dir / "o.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--sphere: radius"), std::string::npos) << r.err;
  r = run_vasculab("edit draw --like " + q(in) + " -o " + q(dir / "o.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("nothing to draw"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "o.mha"));
}

TEST(CliManual, SplinesFillAClosedCurveOnItsSlice) {
  const fs::path dir = test::scratch_dir();
  ImageGeometry g;
  const fs::path in = disc_image(dir, &g);
  // a circle of radius 8 mm in axial slice k = 7 (the grid is rotated about z)
  std::string rec = "12";
  for (int i = 0; i < 12; ++i) {
    const double t = i * M_PI / 6;
    rec += " " + pt(g.index_to_physical(Vec3(30, 25, 7)) + 8.0 * (std::cos(t) * g.direction.col(0) + std::sin(t) * g.direction.col(1)));
  }
  write(dir / "s.txt", "SPLINES\n1\n" + rec + " 1\n");
  auto r = run_vasculab("segment splines -q -i " + q(in) + " --splines " + q(dir / "s.txt") +
                        " --foreground 200 --background 5 -o " + q(dir / "m.mha"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Image<uint8_t> m = read_u8(dir / "m.mha");
  EXPECT_NEAR(count_nonzero(m, 200) * 0.64, M_PI * 64, 0.05 * M_PI * 64);
  EXPECT_EQ(count_nonzero(m, 200) + count_nonzero(m, 5), m.voxels.size());
  // a spline across slices: refused naming its line
  write(dir / "t.txt", "# tilted\nSPLINES\n1\n3 " + pt(g.index_to_physical(Vec3(10, 10, 2))) + " " +
                           pt(g.index_to_physical(Vec3(20, 10, 2))) + " " + pt(g.index_to_physical(Vec3(15, 20, 9))) + " 1\n");
  r = run_vasculab("segment splines -i " + q(in) + " --splines " + q(dir / "t.txt") + " -o " + q(dir / "m2.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find((dir / "t.txt").string() + ":4: spline 1 does not lie in one slice"), std::string::npos) << r.err;
}

TEST(CliManual, Hierarchical2dAnd3dFromASeedFile) {
  const fs::path dir = test::scratch_dir();
  ImageGeometry g;
  const fs::path in = disc_image(dir, &g);
  write(dir / "m.txt", "SEEDS\n1\nVIEW axial 10 2\n" + pt(g.index_to_physical(Vec3(30, 25, 10))) + " 1\n" +
                           pt(g.index_to_physical(Vec3(5, 5, 10))) + " 0\n");
  auto r = run_vasculab("segment hierarchical -q --mode 2d --axis axial --slice 10 -i " + q(in) + " --marks " +
                        q(dir / "m.txt") + " -o " + q(dir / "h.mha"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Image<uint8_t> h = read_u8(dir / "h.mha");
  size_t agree = 0, in_slice = 0;
  for (int64_t j = 0; j < 50; ++j)
    for (int64_t i = 0; i < 60; ++i) {
      agree += (h.at(i, j, 10) != 0) == (0.8 * std::hypot(i - 30.0, j - 25.0) <= 8.0);
      in_slice += h.at(i, j, 10) != 0;
    }
  EXPECT_GT(agree, 0.99 * 3000);
  EXPECT_EQ(count_nonzero(h), in_slice);  // nothing outside slice 10
  // 3d from the same marks: the whole column
  r = run_vasculab("segment hierarchical -q --mode 3d -i " + q(in) + " --marks " + q(dir / "m.txt") + " --value 3 -o " +
                   q(dir / "h3.mha"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Image<uint8_t> h3 = read_u8(dir / "h3.mha");
  EXPECT_NEAR(static_cast<double>(count_nonzero(h3, 3)), 20.0 * M_PI * 100.0, 0.06 * 20.0 * M_PI * 100.0);
  // 2.5d: the axial view extended along coronal and sagittal: the column, counted twice
  r = run_vasculab("segment hierarchical -q --mode 2.5d -i " + q(in) + " --marks " + q(dir / "m.txt") + " -o " +
                   q(dir / "h25.mha"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Image<uint8_t> h25 = read_u8(dir / "h25.mha");
  EXPECT_NEAR(static_cast<double>(count_nonzero(h25, 2)), 20.0 * M_PI * 100.0, 0.1 * 20.0 * M_PI * 100.0);
}

TEST(CliManual, HierarchicalErrors) {
  const fs::path dir = test::scratch_dir();
  ImageGeometry g;
  const fs::path in = disc_image(dir, &g);
  write(dir / "one.txt", "SEEDS\n1\nVIEW axial 10 1\n" + pt(g.index_to_physical(Vec3(30, 25, 10))) + " 1\n");
  auto r = run_vasculab("segment hierarchical --mode 2d --slice 10 -i " + q(in) + " --marks " + q(dir / "one.txt") +
                        " -o " + q(dir / "h.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("vasculab: error: --marks: axial slice 10 holds only interior marks"), std::string::npos) << r.err;
  r = run_vasculab("segment hierarchical --mode 2d --slice 10 -i " + q(in) + " -o " + q(dir / "h.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--marks: no marks given"), std::string::npos) << r.err;
  r = run_vasculab("segment hierarchical --mode 4d -i " + q(in) + " --marks " + q(dir / "one.txt") + " -o " + q(dir / "h.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--mode"), std::string::npos) << r.err;
  r = run_vasculab("segment hierarchical --mode 2d -i " + q(in) + " --marks " + q(dir / "one.txt") + " -o " + q(dir / "h.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--slice"), std::string::npos) << r.err;
  write(dir / "bad.txt", "SEEDS\n1\nVIEW axial 10 1\n1 2 3 7\n");
  r = run_vasculab("segment hierarchical --mode 3d -i " + q(in) + " --marks " + q(dir / "bad.txt") + " -o " + q(dir / "h.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find((dir / "bad.txt").string() + ":4: the flag is '7'"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "h.mha"));
}

TEST(CliManual, DrawAClosedMeshFilledOrAsASurface) {
  const fs::path dir = test::scratch_dir();
  ImageGeometry g;
  const fs::path in = disc_image(dir, &g);
  // an octahedron of "radius" 6 mm around the grid centre: volume 4/3 r^3
  const Vec3 c = g.index_to_physical(Vec3(30, 25, 10));
  SurfaceMesh m;
  for (const Vec3& d : {Vec3(6, 0, 0), Vec3(-6, 0, 0), Vec3(0, 6, 0), Vec3(0, -6, 0), Vec3(0, 0, 6), Vec3(0, 0, -6)})
    m.vertices_mm.push_back(c + d);
  m.triangles = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4}, {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  write_surface(m, dir / "o.stl");
  auto r = run_vasculab("edit draw -q --like " + q(in) + " --mesh " + q(dir / "o.stl") + " --fill -o " + q(dir / "f.mha"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const double filled = count_nonzero(read_u8(dir / "f.mha")) * g.spacing_mm.prod();
  EXPECT_NEAR(filled, 4.0 / 3.0 * 216.0, 0.1 * 4.0 / 3.0 * 216.0);
  r = run_vasculab("edit draw -q --like " + q(in) + " --mesh " + q(dir / "o.stl") + " --ray-axes z -o " + q(dir / "s.mha"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const size_t surface = count_nonzero(read_u8(dir / "s.mha"));
  EXPECT_GT(surface, 0u);
  EXPECT_LT(surface * g.spacing_mm.prod(), filled);
  r = run_vasculab("edit draw --like " + q(in) + " --mesh " + q(dir / "o.stl") + " --ray-axes w -o " + q(dir / "s.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--ray-axes: 'w' is not an axis"), std::string::npos) << r.err;
}

TEST(CliManual, HierarchicalTakesSkeletalPointsAsInteriorMarks) {
  const fs::path dir = test::scratch_dir();
  ImageGeometry g;
  const fs::path in = disc_image(dir, &g);
  // the skeleton runs down the column's axis; the seed file holds only an exterior mark
  std::string pts = "POINTS\n4\n";
  for (int k : {2, 7, 12, 17}) pts += pt(g.index_to_physical(Vec3(30, 25, k))) + "\n";
  write(dir / "skel.txt", pts);
  write(dir / "ext.txt", "SEEDS 1\nVIEW 3d 1\n" + pt(g.index_to_physical(Vec3(4, 4, 10))) + " 0\n");
  auto r = run_vasculab("segment hierarchical -q --mode 3d -i " + q(in) + " --marks " + q(dir / "ext.txt") +
                        " --skeleton " + q(dir / "skel.txt") + " -o " + q(dir / "h.mha"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NEAR(static_cast<double>(count_nonzero(read_u8(dir / "h.mha"))), 20.0 * M_PI * 100.0, 0.06 * 20.0 * M_PI * 100.0);
  // without the skeleton the marks are of one kind only
  r = run_vasculab("segment hierarchical --mode 3d -i " + q(in) + " --marks " + q(dir / "ext.txt") + " -o " + q(dir / "h2.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--marks: the volume holds only exterior marks"), std::string::npos) << r.err;
}

TEST(CliManual, DrawSplinesSubdividedByCountOrLength) {
  const fs::path dir = test::scratch_dir();
  ImageGeometry g;
  const fs::path in = disc_image(dir, &g);
  const Vec3 c = g.index_to_physical(Vec3(30, 25, 10));
  std::string rec = "8";
  for (int i = 0; i < 8; ++i) {
    const double t = i * M_PI / 4;
    rec += " " + pt(c + 10.0 * (std::cos(t) * g.direction.col(0) + std::sin(t) * g.direction.col(1)));
  }
  write(dir / "s.txt", "SPLINES 1\n" + rec + " 1\n");
  for (const std::string sub : {"--subdivide-count 200", "--subdivide-length 0.3"}) {
    const auto r = run_vasculab("edit draw -q --like " + q(in) + " --splines " + q(dir / "s.txt") + " " + sub + " -o " +
                                q(dir / "o.mha"));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const Image<uint8_t> o = read_u8(dir / "o.mha");
    size_t on = 0;
    for (int64_t j = 0; j < 50; ++j)
      for (int64_t i = 0; i < 60; ++i)
        if (o.at(i, j, 10)) {
          ++on;
          EXPECT_NEAR((g.index_to_physical(Vec3(i, j, 10)) - c).norm(), 10.0, 0.8) << sub;
        }
    // a gapless ring: at least one voxel per spacing of its 62.8 mm length
    EXPECT_GE(on, static_cast<size_t>(62.8 / 0.8 * 0.9)) << sub;
    EXPECT_EQ(count_nonzero(o), on) << sub;
  }
  const auto r = run_vasculab("edit draw --like " + q(in) + " --splines " + q(dir / "s.txt") +
                              " --subdivide-length 0 -o " + q(dir / "o.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--subdivide-length"), std::string::npos) << r.err;
}

TEST(CliManual, Hierarchical25dAlongChosenAxes) {
  const fs::path dir = test::scratch_dir();
  ImageGeometry g;
  const fs::path in = disc_image(dir, &g);
  write(dir / "m.txt", "SEEDS\n1\nVIEW axial 10 2\n" + pt(g.index_to_physical(Vec3(30, 25, 10))) + " 1\n" +
                           pt(g.index_to_physical(Vec3(5, 5, 10))) + " 0\n");
  auto r = run_vasculab("segment hierarchical -q --mode 2.5d --axes coronal -i " + q(in) + " --marks " + q(dir / "m.txt") +
                        " --value 4 -o " + q(dir / "h.mha"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NEAR(static_cast<double>(count_nonzero(read_u8(dir / "h.mha"), 4)), 20.0 * M_PI * 100.0, 0.1 * 20.0 * M_PI * 100.0);
  r = run_vasculab("segment hierarchical --mode 2d --slice 10 --axes coronal -i " + q(in) + " --marks " + q(dir / "m.txt") +
                   " -o " + q(dir / "h2.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--axes"), std::string::npos) << r.err;
  r = run_vasculab("segment hierarchical --mode 2.5d --axes oblique -i " + q(in) + " --marks " + q(dir / "m.txt") +
                   " -o " + q(dir / "h2.mha"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--axes: 'oblique' is not an orientation"), std::string::npos) << r.err;
}
