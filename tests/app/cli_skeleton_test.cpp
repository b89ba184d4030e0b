// `vasculab skeleton` and `vasculab reconstruct` as a user runs them: outputs in both formats,
// reconstruction from points and from a centreline, and every refusal with its message (exit 2).
#include <gtest/gtest.h>

#include <fstream>

#include "test_support.h"
#include "vasculab/modeller/centreline_io.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/mesh_io.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/modeller/preprocess.h"
#include "vasculab/modeller/reconstruct.h"
#include "vasculab/modeller/skeleton.h"
#include "vasculab/modeller/thesis_formats.h"

namespace fs = std::filesystem;
using namespace vasculab;
using vasculab::test::run_vasculab;
using vasculab::test::shell_quote;

namespace {

std::string q(const fs::path& p) { return shell_quote(p.string()); }
bool has(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// a tube of radius 4 mm along k through a small image (1 mm voxels), written as a float level set
// (negative inside) and as a plain 0/1 mask
struct Tube {
  fs::path mask, level;
  Image<uint8_t> m;
};
Tube write_tube(const fs::path& dir) {
  ImageGeometry g;
  g.size = {20, 20, 16};
  g.origin_mm = Vec3(-10, -10, 40);
  Tube t;
  t.m = Image<uint8_t>(g);
  Image<float> level(g);
  for (int64_t k = 0; k < 16; ++k)
    for (int64_t j = 0; j < 20; ++j)
      for (int64_t i = 0; i < 20; ++i) {
        const double r = std::hypot(i - 9.5, j - 9.5);
        t.m.at(i, j, k) = r < 4.0;
        level.at(i, j, k) = static_cast<float>(r - 4.0);
      }
  t.mask = dir / "tube.mha";
  t.level = dir / "level.mha";
  write_image(t.m, t.mask);
  write_image(level, t.level);
  return t;
}

size_t count(const Image<uint8_t>& m) {
  size_t n = 0;
  for (uint8_t v : m.voxels) n += v != 0;
  return n;
}

}  // namespace

TEST(CliSkeleton, WritesVtpAndPointsWithRadii) {
  const fs::path dir = test::scratch_dir();
  const Tube t = write_tube(dir);
  auto r = run_vasculab("skeleton -i " + q(t.mask) + " -o " + q(dir / "s.vtp"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(has(r.err, "points, radius")) << r.err;
  const SkeletalPoints want = skeletal_points(t.m);
  const SkeletalPoints got = from_point_set(read_point_set(dir / "s.vtp"), "s.vtp");
  EXPECT_EQ(got.points_mm, want.points_mm);
  EXPECT_EQ(got.radius_mm, want.radius_mm);
  // the tube's axis lies between voxel centres 9 and 10: points sit beside it, radius about 4 mm
  for (size_t n = 0; n < got.points_mm.size(); ++n) {
    EXPECT_LT(std::hypot(got.points_mm[n].x() + 0.5, got.points_mm[n].y() + 0.5), 1.5);
    EXPECT_NEAR(got.radius_mm[n], 4.0, 1.0);
  }

  // the level set with --below 0, thinned, as a POINTS text file; quiet
  r = run_vasculab("skeleton -i " + q(t.level) + " --below 0 --thinness 0.3 -o " + q(dir / "s.txt") + " -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  SkeletonOptions o;
  o.thinness_mm = 0.3;
  const PointsWithRadii txt = read_points_with_radii_file(dir / "s.txt");
  const SkeletalPoints thin = skeletal_points(t.m, o);
  EXPECT_EQ(txt.points_mm, thin.points_mm);
  EXPECT_EQ(txt.radius_mm, thin.radius_mm);

  // --border-background: the end slices' points shrink to the frame distance
  r = run_vasculab("skeleton -i " + q(t.mask) + " --border-background -o " + q(dir / "b.vtp") + " -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const SkeletalPoints b = from_point_set(read_point_set(dir / "b.vtp"), "b.vtp");
  for (size_t n = 0; n < b.points_mm.size(); ++n) {
    const double k = b.points_mm[n].z() - 40.0;
    EXPECT_LE(b.radius_mm[n], std::min(k + 1, 16 - k) + 1e-5);
  }
}

TEST(CliSkeleton, Refusals) {
  const fs::path dir = test::scratch_dir();
  const Tube t = write_tube(dir);
  auto r = run_vasculab("skeleton -i " + q(t.mask) + " -o " + q(dir / "s.vtp") + " --thinness -1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "vasculab: error: --thinness: ")) << r.err;
  EXPECT_TRUE(has(r.err, ">= 0")) << r.err;
  r = run_vasculab("skeleton -i " + q(t.mask) + " -o " + q(dir / "s.stl"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "unknown output extension '.stl'")) << r.err;
  EXPECT_TRUE(has(r.err, ".vtp")) << r.err;
  Image<uint8_t> empty(t.m.geometry, 0);
  write_image(empty, dir / "empty.mha");
  r = run_vasculab("skeleton -i " + q(dir / "empty.mha") + " -o " + q(dir / "s.vtp"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "vasculab: error: " + (dir / "empty.mha").string() + ": has no inside")) << r.err;
  r = run_vasculab("skeleton -i " + q(t.mask) + " -o " + q(dir / "s.vtp") + " --below 0 --above 1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_FALSE(fs::exists(dir / "s.vtp"));
}

TEST(CliReconstruct, FromPointsOnAReferenceGridAndAroundTheSpheres) {
  const fs::path dir = test::scratch_dir();
  const Tube t = write_tube(dir);
  ASSERT_EQ(run_vasculab("skeleton -i " + q(t.mask) + " -o " + q(dir / "s.vtp") + " -q").exit_code, 0);
  ASSERT_EQ(run_vasculab("skeleton -i " + q(t.mask) + " -o " + q(dir / "s.txt") + " -q").exit_code, 0);
  const SkeletalPoints sp = skeletal_points(t.m);
  const Image<uint8_t> want = draw_spheres(t.m.geometry, sp.points_mm, sp.radius_mm);
  for (const char* in : {"s.vtp", "s.txt"}) {
    const fs::path out = dir / (std::string(in) + ".mha");
    auto r = run_vasculab("reconstruct -i " + q(dir / in) + " -o " + q(out) + " --like " + q(t.mask) + " --value 7");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(has(r.err, "spheres")) << r.err;
    const auto m = std::get<Image<uint8_t>>(read_image(out));
    ASSERT_TRUE(m.geometry.same_grid(t.m.geometry));
    for (size_t n = 0; n < m.voxels.size(); ++n) {
      ASSERT_EQ(m.voxels[n], want.voxels[n] ? 7 : 0) << in << " voxel " << n;
      ASSERT_TRUE(!m.voxels[n] || t.m.voxels[n]) << "outside the tube";
    }
  }
  // a grid of its own at 0.5 mm with a 1 mm margin, closed by 1.5 mm: what the library gives
  auto r = run_vasculab("reconstruct -i " + q(dir / "s.vtp") + " -o " + q(dir / "fine.mha") +
                        " --spacing 0.5 --margin 1 --close-mm 1.5 -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  const auto fine = std::get<Image<uint8_t>>(read_image(dir / "fine.mha"));
  const ImageGeometry g = grid_around_spheres(sp.points_mm, sp.radius_mm, Vec3(0.5, 0.5, 0.5), 1.0);
  ASSERT_TRUE(fine.geometry.same_grid(g, 1e-4));
  MorphOptions close;
  close.op = MorphOp::Close;
  close.radius_mm = 1.5;
  const Image<uint8_t> lib = morph(draw_spheres(g, sp.points_mm, sp.radius_mm), close);
  EXPECT_EQ(fine.voxels, lib.voxels);
  // at least the tube's 15 mm between the first and last slice centres, radius 4 mm
  EXPECT_GT(double(count(fine)) * 0.125, M_PI * 16.0 * 15.0 * 0.8);
}

TEST(CliReconstruct, FromACentreline) {
  const fs::path dir = test::scratch_dir();
  PhantomOptions po;
  po.size = {60, 60, 90};
  po.spacing_mm = Vec3(3.3, 3.3, 3.3);
  po.noise_hu = 0;
  const Phantom ph = make_phantom(po);
  write_image(ph.lumen, dir / "lumen.mha");
  write_centreline(ph.centreline, dir / "cl.vtp");
  auto r = run_vasculab("reconstruct -i " + q(dir / "cl.vtp") + " -o " + q(dir / "tubes.mha") + " --like " +
                        q(dir / "lumen.mha"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(has(r.err, "centreline edges")) << r.err;
  const auto m = std::get<Image<uint8_t>>(read_image(dir / "tubes.mha"));
  ASSERT_TRUE(m.geometry.same_grid(ph.lumen.geometry));
  size_t both = 0, a = 0, b = 0;
  for (size_t n = 0; n < m.voxels.size(); ++n) {
    both += m.voxels[n] && ph.lumen.voxels[n];
    a += m.voxels[n] != 0;
    b += ph.lumen.voxels[n] != 0;
  }
  EXPECT_GE(2.0 * double(both) / double(a + b), 0.9);
  // the same centreline as JSON and as the thesis's SKELETON text (.skel and .txt) draws the same
  write_centreline_as(ph.centreline, dir / "cl.json", CentrelineFormat::Json);
  write_centreline_as(ph.centreline, dir / "cl.skel", CentrelineFormat::Skeleton);
  write_centreline_as(ph.centreline, dir / "cl.txt", CentrelineFormat::Skeleton);
  for (const char* name : {"cl.json", "cl.skel", "cl.txt"}) {
    r = run_vasculab("reconstruct -i " + q(dir / name) + " -o " + q(dir / "other.mha") + " --like " +
                     q(dir / "lumen.mha") + " -q");
    ASSERT_EQ(r.exit_code, 0) << name << ": " << r.err;
    EXPECT_EQ(std::get<Image<uint8_t>>(read_image(dir / "other.mha")).voxels, m.voxels) << name;
  }
  // around the centreline at its own spacing
  r = run_vasculab("reconstruct -i " + q(dir / "cl.vtp") + " -o " + q(dir / "own.mha") + " --spacing 2 -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto own = std::get<Image<uint8_t>>(read_image(dir / "own.mha"));
  EXPECT_EQ(own.geometry.spacing_mm, Vec3(2, 2, 2));
  EXPECT_GT(count(own), 1000u);
}

TEST(CliReconstruct, Refusals) {
  const fs::path dir = test::scratch_dir();
  const Tube t = write_tube(dir);
  write_points_file(dir / "plain.txt", {Vec3(0, 0, 45), Vec3(0, 0, 46)});
  PointsWithRadii pr;
  pr.points_mm = {Vec3(0, 0, 45)};
  pr.radius_mm = {2.0};
  write_points_with_radii_file(dir / "r.txt", pr);
  const std::string out = " -o " + q(dir / "out.mha");
  auto r = run_vasculab("reconstruct -i " + q(dir / "r.txt") + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "vasculab: error: --like: give exactly one of --like IMAGE")) << r.err;
  r = run_vasculab("reconstruct -i " + q(dir / "r.txt") + out + " --like " + q(t.mask) + " --spacing 1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "exactly one of --like")) << r.err;
  r = run_vasculab("reconstruct -i " + q(dir / "r.txt") + out + " --like " + q(t.mask) + " --margin 3");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "--margin: applies to --spacing only")) << r.err;
  r = run_vasculab("reconstruct -i " + q(dir / "plain.txt") + out + " --spacing 1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "has no radii")) << r.err;
  r = run_vasculab("reconstruct -i " + q(t.mask) + out + " --spacing 1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "unknown input extension '.mha'")) << r.err;
  r = run_vasculab("reconstruct -i " + q(dir / "r.txt") + out + " --spacing 0");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "vasculab: error: --spacing: ")) << r.err;
  r = run_vasculab("reconstruct -i " + q(dir / "r.txt") + out + " --spacing 1 --close-mm -2");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "--close-mm")) << r.err;
  r = run_vasculab("reconstruct -i " + q(dir / "r.txt") + out + " --spacing 1 --value 300");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "--value")) << r.err;
  // a .vtp point set without a radius array
  PointSet bare;
  bare.points_mm = {Vec3(0, 0, 45)};
  write_point_set(bare, dir / "bare.vtp");
  r = run_vasculab("reconstruct -i " + q(dir / "bare.vtp") + out + " --spacing 1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(has(r.err, "no radius point array")) << r.err;
  EXPECT_FALSE(fs::exists(dir / "out.mha"));
}
