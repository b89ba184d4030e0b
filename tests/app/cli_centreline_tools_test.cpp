// `vasculab centreline info | join | seeds` end to end, on the phantom's true centreline.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>

#include "test_support.h"
#include "vasculab/modeller/centreline_io.h"
#include "vasculab/modeller/mesh_io.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/modeller/thesis_formats.h"

namespace vasculab {
namespace {

using test::run_vasculab;
using test::shell_quote;
namespace fs = std::filesystem;
using json = nlohmann::json;

// one coarse phantom (2 mm voxels) for the whole suite, its true centreline written as .vtp
struct Fixture {
  Phantom phantom;
  fs::path dir, centreline;
};

const Fixture& fixture() {
  static const Fixture f = [] {
    Fixture x;
    PhantomOptions o;
    o.size = {100, 100, 150};
    o.spacing_mm = Vec3(2, 2, 2);
    x.phantom = make_phantom(o);
    x.dir = test::scratch_dir();
    x.centreline = x.dir / "truth.vtp";
    write_centreline(x.phantom.centreline, x.centreline);
    return x;
  }();
  return f;
}

std::string q(const fs::path& p) { return shell_quote(p.string()); }

double total_length(const Centreline& c) {
  double s = 0;
  for (size_t b = 0; b < c.branches.size(); ++b) s += c.branch_length_mm(b);
  return s;
}

bool inside_lumen(const Image<uint8_t>& lumen, const Vec3& p) {
  const Vec3 ix = lumen.geometry.physical_to_index(p);
  const int64_t i = std::llround(ix[0]), j = std::llround(ix[1]), k = std::llround(ix[2]);
  return lumen.geometry.contains(i, j, k) && lumen.at(i, j, k) != 0;
}

TEST(CliCentrelineTools, InfoMatchesThePhantomsBranches) {
  const Fixture& f = fixture();
  const Centreline& truth = f.phantom.centreline;
  const auto r = run_vasculab("centreline info " + q(f.centreline) + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  ASSERT_EQ(j["branches"].get<size_t>(), truth.branches.size());
  EXPECT_EQ(j["parts"], 1);
  EXPECT_EQ(j["loops"], 0);
  // the aorto-iliac phantom: the aorta's five pieces, coeliac, SMA, renals and iliacs
  EXPECT_EQ(j["bifurcations"], 5);
  EXPECT_EQ(j["endpoints"], 7);
  EXPECT_NEAR(j["total_length_mm"].get<double>(), total_length(truth), 1e-9);
  for (size_t b = 0; b < truth.branches.size(); ++b) {
    const json& jb = j["per_branch"][b];
    EXPECT_EQ(jb["name"], truth.branches[b].name);
    EXPECT_EQ(jb["parent"], truth.branches[b].parent);
    EXPECT_NEAR(jb["length_mm"].get<double>(), truth.branch_length_mm(b), 1e-9);
    double lo = INFINITY, hi = 0;
    for (int32_t n : truth.branches[b].nodes) {
      lo = std::min(lo, truth.nodes[n].radius_mm);
      hi = std::max(hi, truth.nodes[n].radius_mm);
    }
    EXPECT_DOUBLE_EQ(jb["radius_mm"]["min"].get<double>(), lo);
    EXPECT_DOUBLE_EQ(jb["radius_mm"]["max"].get<double>(), hi);
  }
  // text form
  const auto t = run_vasculab("centreline info " + q(f.centreline));
  ASSERT_EQ(t.exit_code, 0) << t.err;
  EXPECT_NE(t.out.find("branches: " + std::to_string(truth.branches.size())), std::string::npos) << t.out;
  EXPECT_NE(t.out.find(truth.branches.back().name), std::string::npos);
  // cm: every length ten times larger
  const auto cm = run_vasculab("centreline info " + q(f.centreline) + " --json --units cm");
  ASSERT_EQ(cm.exit_code, 0) << cm.err;
  EXPECT_NEAR(json::parse(cm.out)["total_length_mm"].get<double>(), 10 * total_length(truth), 1e-7);
}

TEST(CliCentrelineTools, InfoOneBranch) {
  const Fixture& f = fixture();
  const Centreline& truth = f.phantom.centreline;
  const auto r = run_vasculab("centreline info " + q(f.centreline) + " --json --branch 1");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  ASSERT_EQ(j["points"].size(), truth.branches[1].nodes.size());
  EXPECT_NEAR(j["points"].back()["arc_length_mm"].get<double>(), truth.branch_length_mm(1), 1e-9);
  EXPECT_NEAR(j["length_mm"].get<double>(), truth.branch_length_mm(1), 1e-9);
  const auto& n0 = truth.nodes[truth.branches[1].nodes.front()];
  EXPECT_DOUBLE_EQ(j["points"][0]["position_mm"][2].get<double>(), n0.position_mm.z());
  EXPECT_DOUBLE_EQ(j["points"][0]["radius_mm"].get<double>(), n0.radius_mm);
  const auto t = run_vasculab("centreline info " + q(f.centreline) + " --branch 1");
  ASSERT_EQ(t.exit_code, 0) << t.err;
  EXPECT_NE(t.out.find("arc_mm"), std::string::npos);
}

TEST(CliCentrelineTools, InfoFailures) {
  const Fixture& f = fixture();
  auto r = run_vasculab("centreline info " + q(f.centreline) + " --branch 99");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--branch"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("(0..10)"), std::string::npos) << r.err;
  const fs::path none = f.dir / "none.vtp";
  r = run_vasculab("centreline info " + q(none));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(none.string()), std::string::npos) << r.err;
  r = run_vasculab("centreline info " + q(f.dir / "c.stl"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(".skeleton"), std::string::npos) << r.err;
  r = run_vasculab("centreline info " + q(f.centreline) + " --units inch");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--units"), std::string::npos) << r.err;
  // a bad SKELETON file: FILE:LINE
  const fs::path bad = f.dir / "bad.skel";
  {
    std::ofstream out(bad);
    out << "SKELETON\nBRANCHES 1\n2 0 5\nPOINTS 2\n0 0 0 1\n1 0 0 1\n";
  }
  r = run_vasculab("centreline info " + q(bad));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(bad.string() + ":3: point number 5 is out of range"), std::string::npos) << r.err;
}

TEST(CliCentrelineTools, JoinTheTwoHalvesOfThePhantom) {
  const Fixture& f = fixture();
  const Centreline& truth = f.phantom.centreline;
  // cut every edge that crosses the middle of the aorta's longest piece: the node runs above go to
  // one piece, those below to the other
  double zmin = INFINITY, zmax = -INFINITY;
  for (int32_t n : truth.branches[4].nodes) {
    zmin = std::min(zmin, truth.nodes[n].position_mm.z());
    zmax = std::max(zmax, truth.nodes[n].position_mm.z());
  }
  const double cut = 0.5 * (zmin + zmax) + 0.1234;
  Centreline top, bottom;
  top.nodes = bottom.nodes = truth.nodes;
  size_t crossings = 0;
  for (const auto& b : truth.branches) {
    std::vector<int32_t> run;
    auto flush = [&] {
      if (run.size() >= 2) {
        (truth.nodes[run[0]].position_mm.z() > cut ? top : bottom).add_branch(b.name, run);
      }
      run.clear();
    };
    for (int32_t n : b.nodes) {
      if (!run.empty() && (truth.nodes[run.back()].position_mm.z() > cut) != (truth.nodes[n].position_mm.z() > cut)) {
        flush();
        ++crossings;
      }
      run.push_back(n);
    }
    flush();
  }
  ASSERT_GE(crossings, 1u);
  const fs::path a = f.dir / "top.json", bpath = f.dir / "bottom.skel", out = f.dir / "joined.vtp";
  write_centreline_as(top, a, CentrelineFormat::Json);
  write_centreline_as(bottom, bpath, CentrelineFormat::Skeleton);
  auto r = run_vasculab("centreline join " + q(a) + " " + q(bpath) + " -o " + q(out));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("-> 1 part"), std::string::npos) << r.err;
  r = run_vasculab("centreline info " + q(out) + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j["parts"], 1);
  EXPECT_EQ(j["branches"].get<size_t>(), truth.branches.size());
  EXPECT_EQ(j["bifurcations"], 5);
  // the links replace the cut edges: the same total length
  EXPECT_NEAR(j["total_length_mm"].get<double>(), total_length(truth), 1e-6);
  // rooted at the aorta's top, as the phantom is
  const Vec3 top_end = truth.nodes[truth.branches[0].nodes.front()].position_mm;
  const Centreline joined = read_centreline_file(out);
  EXPECT_EQ(joined.nodes[joined.branches[0].nodes.front()].position_mm, top_end);

  // --root at the far end of an iliac, --format skeleton, -q
  const Vec3 iliac_end = truth.nodes[truth.branches.back().nodes.back()].position_mm;
  const fs::path skel = f.dir / "joined.anything";
  char root[128];
  std::snprintf(root, sizeof root, "%.17g,%.17g,%.17g", iliac_end.x(), iliac_end.y(), iliac_end.z());
  r = run_vasculab("centreline join " + q(a) + " " + q(bpath) + " -o " + q(skel) + " --format skeleton -q --root " +
                   root);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << r.err;
  const Centreline rooted = parse_skeleton(
      [&] {
        std::ifstream in(skel);
        return std::string(std::istreambuf_iterator<char>(in), {});
      }(),
      skel.string());
  EXPECT_EQ(rooted.nodes[0].position_mm, iliac_end);

  // a tolerance below the 1 mm gaps at the cut keeps the halves apart
  r = run_vasculab("centreline join " + q(a) + " " + q(bpath) + " -o " + q(out) + " --tolerance 0.01");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("-> 2 parts"), std::string::npos) << r.err;
}

TEST(CliCentrelineTools, JoinFailures) {
  const Fixture& f = fixture();
  const fs::path out = f.dir / "j.vtp";
  auto r = run_vasculab("centreline join " + q(f.centreline) + " -o " + q(out));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("inputs: join needs at least two"), std::string::npos) << r.err;
  r = run_vasculab("centreline join " + q(f.centreline) + " " + q(f.centreline) + " -o " + q(out) + " --tolerance -1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--tolerance"), std::string::npos) << r.err;
  r = run_vasculab("centreline join " + q(f.centreline) + " " + q(f.centreline) + " -o " + q(out) + " --format obj");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--format"), std::string::npos) << r.err;
  r = run_vasculab("centreline join " + q(f.centreline) + " " + q(f.centreline) + " -o " + q(f.dir / "j.stl"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("j.stl"), std::string::npos) << r.err;
  r = run_vasculab("centreline join " + q(f.centreline) + " " + q(f.centreline) + " -o " + q(out) + " --root 1,2");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--root"), std::string::npos) << r.err;
  const fs::path none = f.dir / "missing.json";
  r = run_vasculab("centreline join " + q(f.centreline) + " " + q(none) + " -o " + q(out));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(none.string()), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST(CliCentrelineTools, SeedsLieInTheLumenInEveryFormat) {
  const Fixture& f = fixture();
  const Image<uint8_t>& lumen = f.phantom.lumen;
  const fs::path txt = f.dir / "seeds.txt", pts = f.dir / "seeds.points", vtp = f.dir / "seeds.vtp";
  auto r = run_vasculab("centreline seeds -i " + q(f.centreline) + " -o " + q(txt) + " -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const SeedFile seeds = read_seed_file(txt);
  ASSERT_EQ(seeds.views.size(), 1u);
  EXPECT_EQ(seeds.views[0].axis, -1);
  // interior marks (the seeds) in the lumen, exterior marks outside it
  std::vector<Vec3> marks, outside;
  for (size_t k = 0; k < seeds.views[0].points_mm.size(); ++k)
    (seeds.views[0].interior[k] ? marks : outside).push_back(seeds.views[0].points_mm[k]);
  ASSERT_GT(marks.size(), 20u);
  ASSERT_GT(outside.size(), marks.size());
  size_t in = 0, out_of = 0;
  for (const Vec3& p : marks) in += inside_lumen(lumen, p);
  for (const Vec3& p : outside) out_of += !inside_lumen(lumen, p);
  EXPECT_EQ(in, marks.size());
  EXPECT_EQ(out_of, outside.size());
  // about one seed per 5 mm of vessel (each branch: floor((L - 2 r_end) / 5) + 1, or its middle)
  const double length = [&] {
    double s = 0;
    for (size_t b = 0; b < f.phantom.centreline.branches.size(); ++b) s += f.phantom.centreline.branch_length_mm(b);
    return s;
  }();
  EXPECT_LE(static_cast<double>(marks.size()), length / 5.0 + f.phantom.centreline.branches.size());
  r = run_vasculab("centreline seeds -i " + q(f.centreline) + " -o " + q(txt) + " -q --no-exterior");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(read_seed_file(txt).views[0].points_mm, marks);

  r = run_vasculab("centreline seeds -i " + q(f.centreline) + " -o " + q(pts) + " -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(read_points_file(pts), marks);
  r = run_vasculab("centreline seeds -i " + q(f.centreline) + " -o " + q(vtp));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(read_point_set(vtp).points_mm.size(), marks.size());

  // one branch, 2 mm apart, no inset: its length / 2 + 1 seeds, the first at its first node
  const Centreline& c = f.phantom.centreline;
  r = run_vasculab("centreline seeds -i " + q(f.centreline) + " -o " + q(pts) + " -q --branch 9 --spacing 2 --inset 0");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<Vec3> one = read_points_file(pts);
  EXPECT_EQ(one.size(), static_cast<size_t>(std::floor(c.branch_length_mm(9) / 2.0)) + 1);
  EXPECT_EQ(one.front(), c.nodes[c.branches[9].nodes.front()].position_mm);
}

TEST(CliCentrelineTools, SeedsFailures) {
  const Fixture& f = fixture();
  const fs::path out = f.dir / "s.txt";
  auto r = run_vasculab("centreline seeds -i " + q(f.centreline) + " -o " + q(out) + " --spacing 0");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--spacing"), std::string::npos) << r.err;
  r = run_vasculab("centreline seeds -i " + q(f.centreline) + " -o " + q(out) + " --inset -2");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--inset"), std::string::npos) << r.err;
  r = run_vasculab("centreline seeds -i " + q(f.centreline) + " -o " + q(out) + " --exterior-margin 0");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--exterior-margin"), std::string::npos) << r.err;
  r = run_vasculab("centreline seeds -i " + q(f.centreline) + " -o " + q(out) + " --branch 11");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--branch"), std::string::npos) << r.err;
  r = run_vasculab("centreline seeds -i " + q(f.centreline) + " -o " + q(f.dir / "s.csv"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("s.csv"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(".points"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace vasculab
