// `vasculab centreline -i ... -o ...` as a user runs it: masks, surfaces (mm and cm, RAS), skeletal
// points, output formats, and the failure paths.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "test_support.h"
#include "vasculab/modeller/centreline_io.h"
#include "vasculab/modeller/centreline_tools.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/mesh_io.h"

namespace fs = std::filesystem;
using vasculab::test::run_vasculab;
using vasculab::test::shell_quote;

namespace {

constexpr double kPi = 3.14159265358979323846;

std::string q(const fs::path& p) { return shell_quote(p.string()); }

/// a closed tube along z: radius r, from z0 to z1, flat caps, `seg` sides; written as ASCII STL,
/// coordinates multiplied by `scale` (0.1 writes centimetres), x and y negated when `ras`
void write_tube_stl(const fs::path& path, double r, double z0, double z1, double scale, bool ras, bool caps = true) {
  const int seg = 64, rings = 40;
  std::ofstream f(path);
  f << "solid tube\n";
  auto P = [&](double x, double y, double z) {
    const double s = ras ? -1.0 : 1.0;
    return std::array<double, 3>{s * x * scale, s * y * scale, z * scale};
  };
  auto tri = [&](std::array<double, 3> a, std::array<double, 3> b, std::array<double, 3> c) {
    f << "facet normal 0 0 0\nouter loop\n";
    for (auto& v : {a, b, c}) f << "vertex " << v[0] << " " << v[1] << " " << v[2] << "\n";
    f << "endloop\nendfacet\n";
  };
  for (int ring = 0; ring < rings; ++ring) {
    const double za = z0 + (z1 - z0) * ring / rings, zb = z0 + (z1 - z0) * (ring + 1) / rings;
    for (int s = 0; s < seg; ++s) {
      // (s + 1) % seg: the last side closes on the very first vertices (no seam)
      const double a0 = 2 * kPi * s / seg, a1 = 2 * kPi * ((s + 1) % seg) / seg;
      const auto p00 = P(r * std::cos(a0), r * std::sin(a0), za), p10 = P(r * std::cos(a1), r * std::sin(a1), za);
      const auto p01 = P(r * std::cos(a0), r * std::sin(a0), zb), p11 = P(r * std::cos(a1), r * std::sin(a1), zb);
      tri(p00, p10, p11);
      tri(p00, p11, p01);
    }
  }
  for (int s = 0; caps && s < seg; ++s) {
    const double a0 = 2 * kPi * s / seg, a1 = 2 * kPi * ((s + 1) % seg) / seg;
    tri(P(0, 0, z0), P(r * std::cos(a1), r * std::sin(a1), z0), P(r * std::cos(a0), r * std::sin(a0), z0));
    tri(P(0, 0, z1), P(r * std::cos(a0), r * std::sin(a0), z1), P(r * std::cos(a1), r * std::sin(a1), z1));
  }
  f << "endsolid tube\n";
}

/// checks a tube's centreline: one branch on the axis, radius ~ r
void expect_tube(const vasculab::Centreline& c, double r, double z0, double z1) {
  const auto s = vasculab::summarize_centreline(c);
  EXPECT_EQ(s.branches, 1u);
  EXPECT_EQ(s.bifurcations, 0u);
  double worst = 0.0;
  for (const auto& n : c.nodes) {
    worst = std::max(worst, std::hypot(n.position_mm.x(), n.position_mm.y()));
    EXPECT_GE(n.position_mm.z(), z0);
    EXPECT_LE(n.position_mm.z(), z1);
  }
  EXPECT_LT(worst, 0.3);
  // radii away from the flat caps: the exact distance to the surface, ~ r (the polygon's inradius is r cos(pi/64))
  for (const auto& n : c.nodes) {
    if (n.position_mm.z() > z0 + 1.5 * r && n.position_mm.z() < z1 - 1.5 * r) {
      EXPECT_NEAR(n.radius_mm, r, 0.05 * r);
    }
  }
  // the tube's length minus about a radius at each flat end
  EXPECT_GT(s.total_length_mm, (z1 - z0) - 2.5 * r);
}

struct Agreement {
  double mean_mm = 0, within_2mm = 0, median_radius_rel = 0;
};

/// points of `a` against the polylines of `b`, leaving out a's points within one radius of an end
/// of a or of b
Agreement agreement(const vasculab::Centreline& a, const vasculab::Centreline& b) {
  auto ends = [](const vasculab::Centreline& c) {
    std::vector<int> deg(c.nodes.size(), 0);
    for (const auto& e : c.edges) ++deg[static_cast<size_t>(e[0])], ++deg[static_cast<size_t>(e[1])];
    std::vector<vasculab::Centreline::Node> out;
    for (size_t i = 0; i < c.nodes.size(); ++i)
      if (deg[i] == 1) out.push_back(c.nodes[i]);
    return out;
  };
  const auto ea = ends(a), eb = ends(b);
  std::vector<double> d, rel;
  for (const auto& n : a.nodes) {
    bool end_zone = false;
    for (const auto* es : {&ea, &eb})
      for (const auto& e : *es) end_zone = end_zone || (e.position_mm - n.position_mm).norm() < e.radius_mm;
    if (end_zone) continue;
    double best = 1e300, rb = 0;
    for (const auto& e : b.edges) {
      const auto& p = b.nodes[static_cast<size_t>(e[0])];
      const auto& q = b.nodes[static_cast<size_t>(e[1])];
      const vasculab::Vec3 ab = q.position_mm - p.position_mm;
      const double t = std::clamp((n.position_mm - p.position_mm).dot(ab) / std::max(ab.squaredNorm(), 1e-12), 0.0, 1.0);
      const double dist = (p.position_mm + t * ab - n.position_mm).norm();
      if (dist < best) best = dist, rb = p.radius_mm + t * (q.radius_mm - p.radius_mm);
    }
    d.push_back(best);
    rel.push_back(std::abs(n.radius_mm - rb) / rb);
  }
  Agreement g;
  if (d.empty()) return g;
  for (double x : d) g.mean_mm += x / static_cast<double>(d.size());
  g.within_2mm = static_cast<double>(std::count_if(d.begin(), d.end(), [](double x) { return x <= 2.0; })) /
                 static_cast<double>(d.size());
  std::sort(rel.begin(), rel.end());
  g.median_radius_rel = rel[rel.size() / 2];
  return g;
}

TEST(CliCentreline, PhantomMaskToAllFormats) {
  const fs::path dir = vasculab::test::scratch_dir();
  ASSERT_EQ(run_vasculab("phantom -q --out " + q(dir / "ph") + " --size 75,65,150 --spacing 2").exit_code, 0);
  const auto vtp = run_vasculab("centreline -i " + q(dir / "ph/lumen.mha") + " -o " + q(dir / "c.vtp"));
  ASSERT_EQ(vtp.exit_code, 0) << vtp.err;
  EXPECT_NE(vtp.err.find("branches"), std::string::npos) << vtp.err;
  const vasculab::Centreline c = vasculab::read_centreline_file(dir / "c.vtp");
  const vasculab::Centreline truth = vasculab::read_centreline_file(dir / "ph/centreline.vtp");
  EXPECT_EQ(vasculab::summarize_centreline(c).branches, vasculab::summarize_centreline(truth).branches);
  for (const char* out : {"c.json", "c.skel"}) {
    const auto r = run_vasculab("centreline -q -i " + q(dir / "ph/lumen.mha") + " -o " + q(dir / out));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const vasculab::Centreline back = vasculab::read_centreline_file(dir / out);
    EXPECT_EQ(back.branches.size(), c.branches.size()) << out;
  }
  // --format overrides the extension
  const auto fj = run_vasculab("centreline -q -i " + q(dir / "ph/lumen.mha") + " -o " + q(dir / "c.out.txt") + " --format json");
  ASSERT_EQ(fj.exit_code, 0) << fj.err;
  std::ifstream f(dir / "c.out.txt");
  EXPECT_NO_THROW(nlohmann::json::parse(f));
}

TEST(CliCentreline, SurfaceInMillimetresCentimetresAndRas) {
  const fs::path dir = vasculab::test::scratch_dir();
  write_tube_stl(dir / "tube_mm.stl", 4.0, -30.0, 30.0, 1.0, false);
  write_tube_stl(dir / "tube_cm_ras.stl", 4.0, -30.0, 30.0, 0.1, true);
  const auto a = run_vasculab("centreline -q -i " + q(dir / "tube_mm.stl") + " -o " + q(dir / "a.vtp"));
  ASSERT_EQ(a.exit_code, 0) << a.err;
  expect_tube(vasculab::read_centreline_file(dir / "a.vtp"), 4.0, -30.0, 30.0);
  const auto b = run_vasculab("centreline -q -i " + q(dir / "tube_cm_ras.stl") + " --units cm --from-ras -o " + q(dir / "b.vtp"));
  ASSERT_EQ(b.exit_code, 0) << b.err;
  expect_tube(vasculab::read_centreline_file(dir / "b.vtp"), 4.0, -30.0, 30.0);
}

TEST(CliCentreline, OpenSurfaceRunsToTheOpeningsCentres) {
  // an uncapped tube, as VMTK and Slicer clip vessels: the ends reach the openings' centres
  const fs::path dir = vasculab::test::scratch_dir();
  write_tube_stl(dir / "open.stl", 3.0, -25.0, 25.0, 1.0, false, false);
  const auto r = run_vasculab("centreline -q -i " + q(dir / "open.stl") + " -o " + q(dir / "c.vtp"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const vasculab::Centreline c = vasculab::read_centreline_file(dir / "c.vtp");
  ASSERT_EQ(c.branches.size(), 1u);
  const auto& ids = c.branches[0].nodes;
  const vasculab::Vec3 a = c.nodes[static_cast<size_t>(ids.front())].position_mm;
  const vasculab::Vec3 b = c.nodes[static_cast<size_t>(ids.back())].position_mm;
  const double lo = std::min(a.z(), b.z()), hi = std::max(a.z(), b.z());
  EXPECT_NEAR(lo, -25.0, 1e-6);
  EXPECT_NEAR(hi, 25.0, 1e-6);
  EXPECT_LT(std::hypot(a.x(), a.y()), 1e-6);
  EXPECT_LT(std::hypot(b.x(), b.y()), 1e-6);
  expect_tube(c, 3.0, -25.0, 25.0);
}

TEST(CliCentreline, SkeletalPointsWithAndWithoutMask) {
  const fs::path dir = vasculab::test::scratch_dir();
  ASSERT_EQ(run_vasculab("phantom -q --out " + q(dir / "ph") + " --size 75,65,150 --spacing 2").exit_code, 0);
  ASSERT_EQ(run_vasculab("skeleton -q -i " + q(dir / "ph/lumen.mha") + " -o " + q(dir / "pts.vtp")).exit_code, 0);
  const auto bare = run_vasculab("centreline -q -i " + q(dir / "pts.vtp") + " -o " + q(dir / "bare.vtp"));
  ASSERT_EQ(bare.exit_code, 0) << bare.err;
  const auto with = run_vasculab("centreline -q -i " + q(dir / "pts.vtp") + " --mask " + q(dir / "ph/lumen.mha") +
                                 " -o " + q(dir / "with.vtp"));
  ASSERT_EQ(with.exit_code, 0) << with.err;
  const auto truth = vasculab::summarize_centreline(vasculab::read_centreline_file(dir / "ph/centreline.vtp"));
  EXPECT_EQ(vasculab::summarize_centreline(vasculab::read_centreline_file(dir / "with.vtp")).branches, truth.branches);
}

TEST(CliCentreline, VmtkAortaSurfaceAndLevelSet) {
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta-surface.stl");
  const fs::path dir = vasculab::test::scratch_dir();
  const fs::path data = vasculab::test::data_dir() / "vmtk-aorta";
  const auto s = run_vasculab("centreline -q -i " + q(data / "aorta-surface.stl") + " --from-ras -o " + q(dir / "s.vtp"));
  ASSERT_EQ(s.exit_code, 0) << s.err;
  const auto m = run_vasculab("centreline -q -i " + q(data / "aorta-final-levelset.mha") + " --below 0 -o " + q(dir / "m.vtp"));
  ASSERT_EQ(m.exit_code, 0) << m.err;
  const vasculab::Centreline cs = vasculab::read_centreline_file(dir / "s.vtp");
  const vasculab::Centreline cm = vasculab::read_centreline_file(dir / "m.vtp");
  EXPECT_EQ(vasculab::summarize_centreline(cs).branches, 3u);
  EXPECT_EQ(vasculab::summarize_centreline(cm).branches, 3u);
  // the surface (RAS -> LPS, VMTK's marching cubes) and the level set (LPS voxels) are two
  // independent descriptions of one lumen: their centrelines must agree as the issue asks of a
  // reference (end zones within one radius of an end left out)
  const Agreement ab = agreement(cs, cm), ba = agreement(cm, cs);
  std::printf("aorta surface vs level set: mean %.3f / %.3f mm, within 2 mm %.1f%% / %.1f%%, median radius diff %.1f%%\n",
              ab.mean_mm, ba.mean_mm, 100 * ab.within_2mm, 100 * ba.within_2mm, 100 * ab.median_radius_rel);
  EXPECT_LT(ab.mean_mm, 1.0);
  EXPECT_LT(ba.mean_mm, 1.0);
  EXPECT_GE(ab.within_2mm, 0.95);
  EXPECT_GE(ba.within_2mm, 0.95);
  EXPECT_LE(ab.median_radius_rel, 0.15);
}

TEST(CliCentreline, BadInputIsRefusedWithItsName) {
  const fs::path dir = vasculab::test::scratch_dir();
  write_tube_stl(dir / "t.stl", 3.0, -10.0, 10.0, 1.0, false);
  auto r = run_vasculab("centreline -o " + q(dir / "c.vtp"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("-i"), std::string::npos) << r.err;
  r = run_vasculab("centreline -i " + q(dir / "t.stl") + " -o " + q(dir / "c.xyz"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("c.xyz"), std::string::npos) << r.err;
  r = run_vasculab("centreline -i " + q(dir / "t.stl") + " -o " + q(dir / "c.vtp") + " --merge-radius huge");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--merge-radius"), std::string::npos) << r.err;
  r = run_vasculab("centreline -i " + q(dir / "t.stl") + " -o " + q(dir / "c.vtp") + " --units inch");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--units"), std::string::npos) << r.err;
  r = run_vasculab("centreline -i " + q(dir / "t.stl") + " -o " + q(dir / "c.vtp") + " --root-index 1,2,3");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--root-index"), std::string::npos) << r.err;
  r = run_vasculab("centreline -i " + q(dir / "missing.mha") + " -o " + q(dir / "c.vtp"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("missing.mha"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "c.vtp"));
}

}  // namespace
