// The synthetic CT angiogram: its ground truth checked against the voxels and against analytic
// or independently computed answers.
#include "vasculab/modeller/phantom.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"

namespace vasculab {
namespace {

constexpr double kPi = 3.14159265358979323846;

/// phantoms shared by the tests (each takes about a second to build)
const Phantom& default_phantom() {
  static const Phantom p = make_phantom(PhantomOptions{});
  return p;
}
const Phantom& arch_phantom() {
  static const Phantom p = [] {
    PhantomOptions o;
    o.anatomy = "arch";
    return make_phantom(o);
  }();
  return p;
}

std::array<int64_t, 3> nearest_voxel(const ImageGeometry& g, const Vec3& p) {
  const Vec3 c = g.physical_to_index(p);
  return {std::llround(c.x()), std::llround(c.y()), std::llround(c.z())};
}

bool in_mask(const Phantom& p, const Vec3& x) {
  const auto v = nearest_voxel(p.lumen.geometry, x);
  return p.lumen.geometry.contains(v[0], v[1], v[2]) && p.lumen.at(v[0], v[1], v[2]) != 0;
}

Vec3 landmark(const Phantom& p, const std::string& name) {
  for (const Landmark& l : p.landmarks)
    if (l.name == name) return l.position_mm;
  ADD_FAILURE() << "no landmark " << name;
  return Vec3::Zero();
}

/// distance from x to the nearest voxel centre outside the mask, searched within `reach` mm
double distance_to_outside(const Image<uint8_t>& mask, const Vec3& x, double reach) {
  const ImageGeometry& g = mask.geometry;
  const Vec3 c = g.physical_to_index(x);
  double best = std::numeric_limits<double>::infinity();
  int64_t lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::max<int64_t>(0, static_cast<int64_t>(std::floor(c[a] - reach / g.spacing_mm[a])));
    hi[a] = std::min<int64_t>(g.size[a] - 1, static_cast<int64_t>(std::ceil(c[a] + reach / g.spacing_mm[a])));
  }
  for (int64_t k = lo[2]; k <= hi[2]; ++k)
    for (int64_t j = lo[1]; j <= hi[1]; ++j)
      for (int64_t i = lo[0]; i <= hi[0]; ++i) {
        if (mask.at(i, j, k)) continue;
        const Vec3 q = g.index_to_physical(Vec3(static_cast<double>(i), static_cast<double>(j), static_cast<double>(k)));
        best = std::min(best, (q - x).norm());
      }
  return best;
}

/// node ids shared by two or more branches
std::set<int32_t> junction_nodes(const Centreline& c) {
  std::map<int32_t, int> uses;
  for (const auto& b : c.branches)
    for (int32_t id : b.nodes) ++uses[id];
  std::set<int32_t> out;
  for (const auto& [id, n] : uses)
    if (n > 1) out.insert(id);
  return out;
}

/// the radii of branch `name`'s nodes farther than `clearance` mm from every junction
std::vector<double> radii_away_from_junctions(const Centreline& c, const std::string& name, double clearance) {
  const std::set<int32_t> junctions = junction_nodes(c);
  std::vector<double> out;
  for (const auto& b : c.branches) {
    if (b.name != name) continue;
    for (int32_t id : b.nodes) {
      bool near = false;
      for (int32_t j : junctions)
        near = near || (c.nodes[id].position_mm - c.nodes[j].position_mm).norm() < clearance;
      if (!near) out.push_back(c.nodes[id].radius_mm);
    }
  }
  return out;
}

struct Stats {
  double mean = 0.0, sd = 0.0;
  size_t n = 0;
};
Stats stats(const std::vector<double>& v) {
  Stats s;
  s.n = v.size();
  if (v.empty()) return s;
  for (double x : v) s.mean += x;
  s.mean /= static_cast<double>(v.size());
  for (double x : v) s.sd += (x - s.mean) * (x - s.mean);
  s.sd = std::sqrt(s.sd / static_cast<double>(std::max<size_t>(1, v.size() - 1)));
  return s;
}

size_t mask_count(const Phantom& p) {
  size_t n = 0;
  for (uint8_t v : p.lumen.voxels) n += v != 0;
  return n;
}

double voxel_volume(const ImageGeometry& g) { return g.spacing_mm.x() * g.spacing_mm.y() * g.spacing_mm.z(); }

// ---------------------------------------------------------------------------------------------

TEST(PhantomGrid, DefaultsAndCentredGrid) {
  const Phantom& p = default_phantom();
  const ImageGeometry& g = p.ct.geometry;
  EXPECT_EQ(g.size, (std::array<int64_t, 3>{{200, 200, 300}}));
  EXPECT_TRUE(g.spacing_mm.isApprox(Vec3(1, 1, 1)));
  EXPECT_TRUE(g.direction.isIdentity());
  EXPECT_TRUE(g.same_grid(p.lumen.geometry));
  EXPECT_EQ(p.ct.voxels.size(), g.voxel_count());
  // centred on the body centre (the LPS origin)
  const Vec3 centre = g.index_to_physical(Vec3(99.5, 99.5, 149.5));
  EXPECT_LT(centre.norm(), 1e-9);
  const auto j = nlohmann::json::parse(p.parameters_json);
  EXPECT_EQ(j["anatomy"], "aorto-iliac");
  EXPECT_EQ(j["seed"], 1);
  EXPECT_DOUBLE_EQ(j["noise_hu"].get<double>(), 15.0);
  EXPECT_DOUBLE_EQ(j["psf_sigma_mm"].get<double>(), 0.6);
  EXPECT_EQ(j["landmarks"].size(), p.landmarks.size());
}

TEST(PhantomCentreline, RadiiMatchTheMask) {
  // the radius is the largest inscribed sphere: every voxel centre closer than r is lumen, and
  // the nearest non-lumen voxel centre lies within about a voxel beyond r
  const Phantom& p = default_phantom();
  const double s = p.lumen.geometry.spacing_mm.maxCoeff();
  size_t checked = 0;
  for (size_t id = 0; id < p.centreline.nodes.size(); ++id) {
    const auto& node = p.centreline.nodes[id];
    const double d_out = distance_to_outside(p.lumen, node.position_mm, node.radius_mm + 2.0 * s);
    ASSERT_LE(node.radius_mm, d_out + 1e-6) << "node " << id << " at " << node.position_mm.transpose();
    ASSERT_NEAR(d_out - 0.5 * s, node.radius_mm, 0.5 * s) << "node " << id << " at " << node.position_mm.transpose();
    ++checked;
  }
  EXPECT_GT(checked, 500u);
}

TEST(PhantomCentreline, RadiiMatchAFineMaskAroundTheBifurcation) {
  // a 40 mm cube at 0.25 mm around the body centre holds the aortic bifurcation, where the
  // radii come from the union of three tubes rather than from one
  PhantomOptions o;
  o.size = {160, 160, 160};
  o.spacing_mm = Vec3(0.25, 0.25, 0.25);
  o.noise_hu = 0.0;
  const Phantom p = make_phantom(o);
  const ImageGeometry& g = p.lumen.geometry;
  const double s = 0.25;
  const std::set<int32_t> junctions = junction_nodes(p.centreline);
  size_t checked = 0, near_junction = 0;
  for (size_t id = 0; id < p.centreline.nodes.size(); ++id) {
    const auto& node = p.centreline.nodes[id];
    const double reach = node.radius_mm + 4.0 * s;
    const Vec3 lo = g.physical_to_index(node.position_mm - Vec3::Constant(reach));
    const Vec3 hi = g.physical_to_index(node.position_mm + Vec3::Constant(reach));
    if (lo.minCoeff() < 0.0 || hi.x() > g.size[0] - 1 || hi.y() > g.size[1] - 1 || hi.z() > g.size[2] - 1) continue;
    const double d_out = distance_to_outside(p.lumen, node.position_mm, reach);
    EXPECT_LE(node.radius_mm, d_out + 1e-6) << "node " << id << " at " << node.position_mm.transpose();
    EXPECT_NEAR(d_out - 0.5 * s, node.radius_mm, 0.5 * s) << "node " << id << " at " << node.position_mm.transpose();
    ++checked;
    for (int32_t j : junctions)
      if ((p.centreline.nodes[j].position_mm - node.position_mm).norm() < 10.0) {
        ++near_junction;
        break;
      }
  }
  EXPECT_GT(checked, 10u);
  EXPECT_GT(near_junction, 10u);
}

TEST(PhantomCentreline, GraphIsConnectedWithSharedJunctions) {
  const Centreline& c = default_phantom().centreline;
  std::set<std::string> names;
  for (const auto& b : c.branches) names.insert(b.name);
  for (const char* n : {"aorta", "coeliac", "sma", "left_renal", "right_renal", "left_common_iliac", "right_common_iliac"})
    EXPECT_TRUE(names.count(n)) << n;
  // edges join consecutive nodes ~1 mm apart; all nodes are reachable from node 0
  std::vector<std::vector<int32_t>> adj(c.nodes.size());
  for (const auto& e : c.edges) {
    const double len = (c.nodes[e[0]].position_mm - c.nodes[e[1]].position_mm).norm();
    EXPECT_GT(len, 0.5);
    EXPECT_LT(len, 1.5);
    adj[e[0]].push_back(e[1]);
    adj[e[1]].push_back(e[0]);
  }
  std::vector<bool> seen(c.nodes.size(), false);
  std::vector<int32_t> stack{0};
  seen[0] = true;
  size_t reached = 0;
  while (!stack.empty()) {
    const int32_t n = stack.back();
    stack.pop_back();
    ++reached;
    for (int32_t m : adj[n])
      if (!seen[m]) seen[m] = true, stack.push_back(m);
  }
  EXPECT_EQ(reached, c.nodes.size());
  // a tree: edges = nodes - 1; one junction per side branch plus the bifurcation
  EXPECT_EQ(c.edges.size(), c.nodes.size() - 1);
  EXPECT_EQ(junction_nodes(c).size(), 5u);
}

TEST(PhantomCentreline, BranchRadiiMatchTheSpecification) {
  const Centreline& c = default_phantom().centreline;
  struct Range {
    const char* name;
    double lo, hi;
  };
  for (const Range& r : {Range{"aorta", 8.0, 10.5}, Range{"left_renal", 2.5, 3.5}, Range{"right_renal", 2.5, 3.5},
                         Range{"left_common_iliac", 4.0, 6.0}, Range{"right_common_iliac", 4.0, 6.0},
                         Range{"coeliac", 2.5, 4.5}, Range{"sma", 2.5, 4.5}}) {
    const std::vector<double> radii = radii_away_from_junctions(c, r.name, 20.0);
    ASSERT_GT(radii.size(), 5u) << r.name;
    for (double x : radii) {
      EXPECT_GE(x, r.lo) << r.name;
      EXPECT_LE(x, r.hi) << r.name;
    }
  }
  // the aorta tapers from ~10 mm at the inlet to ~8 mm at the bifurcation
  const Phantom& p = default_phantom();
  double r_top = 0, r_bottom = 0;
  for (const auto& n : c.nodes) {
    if ((n.position_mm - landmark(p, "aortic_inlet")).norm() < 1e-9) r_top = n.radius_mm;
  }
  for (const auto& b : c.branches)
    if (b.name == "aorta") r_bottom = c.nodes[b.nodes.back()].radius_mm;
  EXPECT_NEAR(r_top, 10.0, 0.5);
  EXPECT_NEAR(r_bottom, 8.0, 1.0);
}

TEST(PhantomLandmarks, InsideTheLumenWhereExpected) {
  const Phantom& p = default_phantom();
  for (const char* n : {"right_femoral_access", "left_femoral_access", "aortic_inlet", "left_renal_ostium",
                        "left_renal_target", "right_renal_target", "sma_target", "coeliac_target",
                        "aortic_bifurcation", "right_renal_ostium", "sma_ostium", "coeliac_ostium"})
    EXPECT_TRUE(in_mask(p, landmark(p, n))) << n;
  for (const Landmark& l : p.landmarks) EXPECT_TRUE(in_mask(p, l.position_mm)) << l.name;

  // femoral access points: in the iliacs, near the bottom of the grid, on their own sides
  const ImageGeometry& g = p.ct.geometry;
  const double z_bottom = g.origin_mm.z();
  const Vec3 lf = landmark(p, "left_femoral_access"), rf = landmark(p, "right_femoral_access");
  EXPECT_LT(lf.z() - z_bottom, 20.0);
  EXPECT_LT(rf.z() - z_bottom, 20.0);
  EXPECT_GT(lf.x(), 30.0);  // patient left is +x in LPS
  EXPECT_LT(rf.x(), -30.0);
  auto nearest_branch = [&](const Vec3& x) {
    std::string best;
    double bd = 1e30;
    for (const auto& b : p.centreline.branches)
      for (int32_t id : b.nodes) {
        const double d = (p.centreline.nodes[id].position_mm - x).norm();
        if (d < bd) bd = d, best = b.name;
      }
    return best;
  };
  EXPECT_EQ(nearest_branch(lf), "left_common_iliac");
  EXPECT_EQ(nearest_branch(rf), "right_common_iliac");
  EXPECT_EQ(nearest_branch(landmark(p, "left_renal_target")), "left_renal");
  EXPECT_EQ(nearest_branch(landmark(p, "right_renal_target")), "right_renal");
  EXPECT_EQ(nearest_branch(landmark(p, "sma_target")), "sma");
  // the inlet is the top of the aorta, near the top of the grid
  const double z_top = g.origin_mm.z() + static_cast<double>(g.size[2] - 1) * g.spacing_mm.z();
  EXPECT_LT(z_top - landmark(p, "aortic_inlet").z(), 25.0);
  // an ostium lies on the parent's wall: about one aortic radius from the aorta's centreline
  const Vec3 ost = landmark(p, "left_renal_ostium");
  double to_aorta = 1e30, r_aorta = 0;
  for (const auto& b : p.centreline.branches)
    if (b.name == "aorta")
      for (int32_t id : b.nodes) {
        const double d = (p.centreline.nodes[id].position_mm - ost).norm();
        if (d < to_aorta) to_aorta = d, r_aorta = p.centreline.nodes[id].radius_mm;
      }
  EXPECT_NEAR(to_aorta, r_aorta, 1.5);
  EXPECT_GT(ost.x(), landmark(p, "aortic_bifurcation").x());
}

TEST(PhantomIntensity, VertebraIsBrightBehindTheAortaAndDefeatsAThreshold) {
  const Phantom& p = default_phantom();
  const ImageGeometry& g = p.ct.geometry;
  const Centreline& c = p.centreline;
  // walk posteriorly (+y) from aortic nodes: lumen, then a few mm of soft tissue, then bone
  size_t walks = 0;
  for (const auto& b : c.branches) {
    if (b.name != "aorta") continue;
    for (size_t n = 0; n < b.nodes.size(); n += 10) {
      const Vec3 start = c.nodes[b.nodes[n]].position_mm;
      auto v0 = nearest_voxel(g, start);
      int64_t j = v0[1];
      while (j < g.size[1] && p.lumen.at(v0[0], j, v0[2])) ++j;
      const int64_t exit_j = j;
      while (j < g.size[1] && p.ct.at(v0[0], j, v0[2]) < 450) ++j;
      ASSERT_LT(j, g.size[1]);
      const double gap_mm = static_cast<double>(j - exit_j) * g.spacing_mm.y();
      EXPECT_GE(gap_mm, 2.0) << "at z " << start.z();
      EXPECT_LE(gap_mm, 12.0) << "at z " << start.z();
      // the bone's core: mean of a 5x5x5 block 8 mm deeper
      const int64_t jc = j + 8;
      std::vector<double> hu;
      for (int64_t dk = -2; dk <= 2; ++dk)
        for (int64_t dj = -2; dj <= 2; ++dj)
          for (int64_t di = -2; di <= 2; ++di) hu.push_back(p.ct.at(v0[0] + di, jc + dj, v0[2] + dk));
      EXPECT_NEAR(stats(hu).mean, 700.0, 20.0) << "at z " << start.z();
      ++walks;
    }
  }
  EXPECT_GT(walks, 8u);
  // a CTA threshold keeps plenty of non-lumen voxels (the bone): it cannot isolate the vessels
  size_t above_out = 0, above_in = 0;
  for (size_t q = 0; q < p.ct.voxels.size(); ++q) {
    const bool bright = p.ct.voxels[q] >= 200 && p.ct.voxels[q] <= 2000;
    if (bright && !p.lumen.voxels[q]) ++above_out;
    if (bright && p.lumen.voxels[q]) ++above_in;
  }
  EXPECT_GT(above_out, 2 * mask_count(p));
  EXPECT_GT(static_cast<double>(above_in), 0.95 * static_cast<double>(mask_count(p)));
}

TEST(PhantomIntensity, TissueValuesAndNoise) {
  const Phantom& p = default_phantom();
  const ImageGeometry& g = p.ct.geometry;
  const Centreline& c = p.centreline;
  const auto j = nlohmann::json::parse(p.parameters_json);
  const double noise = j["noise_hu"].get<double>();
  // deep in the aorta (more than 3 mm inside the inscribed sphere of a node)
  std::vector<double> lumen;
  for (const auto& b : c.branches) {
    if (b.name != "aorta") continue;
    for (size_t n = 0; n < b.nodes.size(); n += 5) {
      const auto& node = c.nodes[b.nodes[n]];
      const double r = node.radius_mm - 3.0;
      const auto v = nearest_voxel(g, node.position_mm);
      const int64_t w = static_cast<int64_t>(std::ceil(r));
      for (int64_t dk = -w; dk <= w; ++dk)
        for (int64_t dj = -w; dj <= w; ++dj)
          for (int64_t di = -w; di <= w; ++di) {
            const Vec3 q = g.index_to_physical(Vec3(static_cast<double>(v[0] + di), static_cast<double>(v[1] + dj),
                                                    static_cast<double>(v[2] + dk)));
            if ((q - node.position_mm).norm() > r) continue;
            EXPECT_TRUE(p.lumen.at(v[0] + di, v[1] + dj, v[2] + dk));
            lumen.push_back(p.ct.at(v[0] + di, v[1] + dj, v[2] + dk));
          }
    }
  }
  const Stats ls = stats(lumen);
  ASSERT_GT(ls.n, 10000u);
  EXPECT_NEAR(ls.mean, 350.0, 10.0);
  EXPECT_NEAR(ls.sd, noise, 0.1 * noise);

  // soft tissue: inside the inner body ellipse by 5 mm, 5 mm clear of the vertebra, 10 mm clear
  // of every vessel (balls of the centreline radii)
  auto inside_ellipse = [](const nlohmann::json& e, double x, double y, double margin) {
    const double cx = e["centre_mm"][0], cy = e["centre_mm"][1];
    const double ax = e["semi_axes_mm"][0].get<double>() + margin, ay = e["semi_axes_mm"][1].get<double>() + margin;
    return ((x - cx) / ax) * ((x - cx) / ax) + ((y - cy) / ay) * ((y - cy) / ay) < 1.0;
  };
  std::vector<double> soft, fat, air;
  for (int64_t k = 20; k < g.size[2] - 20; k += 7)
    for (int64_t jj = 0; jj < g.size[1]; jj += 3)
      for (int64_t i = 0; i < g.size[0]; i += 3) {
        const Vec3 q = g.index_to_physical(Vec3(static_cast<double>(i), static_cast<double>(jj), static_cast<double>(k)));
        const double hu = p.ct.at(i, jj, k);
        if (!inside_ellipse(j["body_outer"], q.x(), q.y(), 5.0)) {
          air.push_back(hu);
          continue;
        }
        if (inside_ellipse(j["body_outer"], q.x(), q.y(), -3.0) && !inside_ellipse(j["body_inner"], q.x(), q.y(), 3.0)) {
          fat.push_back(hu);
          continue;
        }
        if (!inside_ellipse(j["body_inner"], q.x(), q.y(), -5.0) || inside_ellipse(j["vertebra"], q.x(), q.y(), 5.0))
          continue;
        bool clear = true;
        for (const auto& n : c.nodes)
          if ((n.position_mm - q).norm() < n.radius_mm + 10.0) {
            clear = false;
            break;
          }
        if (clear) soft.push_back(hu);
      }
  const Stats ss = stats(soft), fs = stats(fat), as = stats(air);
  ASSERT_GT(ss.n, 5000u);
  ASSERT_GT(fs.n, 1000u);
  ASSERT_GT(as.n, 1000u);
  EXPECT_NEAR(ss.mean, 40.0, 3.0);
  EXPECT_NEAR(ss.sd, noise, 0.1 * noise);
  EXPECT_NEAR(fs.mean, -100.0, 3.0);
  EXPECT_NEAR(as.mean, -1000.0, 3.0);
}

TEST(PhantomIntensity, WithoutNoiseValuesAreExactAwayFromBoundaries) {
  PhantomOptions o;
  o.size = {100, 100, 150};
  o.spacing_mm = Vec3(2, 2, 2);
  o.noise_hu = 0.0;
  o.psf_sigma_mm = 0.0;
  const Phantom p = make_phantom(o);
  const ImageGeometry& g = p.ct.geometry;
  // blur sigma is the voxel's box integration alone, s / sqrt(12) = 0.58 mm: 2 mm inside an
  // inscribed sphere the lumen is 350 HU to within rounding
  size_t checked = 0;
  for (const auto& n : p.centreline.nodes) {
    const double r = n.radius_mm - 2.0;
    const Vec3 c = g.physical_to_index(n.position_mm);
    for (int64_t k = std::llround(c.z()) - 5; k <= std::llround(c.z()) + 5; ++k)
      for (int64_t j = std::llround(c.y()) - 5; j <= std::llround(c.y()) + 5; ++j)
        for (int64_t i = std::llround(c.x()) - 5; i <= std::llround(c.x()) + 5; ++i) {
          if (!g.contains(i, j, k)) continue;
          const Vec3 q = g.index_to_physical(Vec3(static_cast<double>(i), static_cast<double>(j), static_cast<double>(k)));
          if ((q - n.position_mm).norm() >= r) continue;
          ASSERT_EQ(p.ct.at(i, j, k), 350) << q.transpose();
          ++checked;
        }
  }
  EXPECT_GT(checked, 1000u);
  EXPECT_EQ(p.ct.at(0, 0, 0), -1000);                  // air in the corner
  EXPECT_EQ(p.ct.at(50, 30, 50), 40);                  // anterior abdomen, 40 mm in front of the centre
  EXPECT_EQ(p.ct.at(0, 0, 0), p.ct.at(99, 99, 149));   // no noise anywhere
}

TEST(PhantomDeterminism, SameSeedSameVoxelsOtherSeedOtherNoise) {
  PhantomOptions o;
  o.size = {100, 100, 150};
  o.spacing_mm = Vec3(2, 2, 2);
  const Phantom a = make_phantom(o);
  const Phantom b = make_phantom(o);
  EXPECT_EQ(a.ct.voxels, b.ct.voxels);
  EXPECT_EQ(a.lumen.voxels, b.lumen.voxels);
  EXPECT_EQ(a.parameters_json, b.parameters_json);
  o.seed = 2;
  const Phantom c = make_phantom(o);
  EXPECT_EQ(a.lumen.voxels, c.lumen.voxels);
  size_t differ = 0;
  for (size_t q = 0; q < a.ct.voxels.size(); ++q) differ += a.ct.voxels[q] != c.ct.voxels[q];
  EXPECT_GT(static_cast<double>(differ), 0.8 * static_cast<double>(a.ct.voxels.size()));
  // the ground truth does not depend on the seed
  ASSERT_EQ(a.centreline.nodes.size(), c.centreline.nodes.size());
  for (size_t i = 0; i < a.centreline.nodes.size(); ++i)
    EXPECT_EQ(a.centreline.nodes[i].radius_mm, c.centreline.nodes[i].radius_mm);
}

TEST(PhantomGeometry, GridChangesSamplingNotAnatomy) {
  const Phantom& fine = default_phantom();
  PhantomOptions o;
  o.size = {134, 134, 200};
  o.spacing_mm = Vec3(1.5, 1.5, 1.5);
  const Phantom coarse = make_phantom(o);
  const double v_fine = static_cast<double>(mask_count(fine)) * voxel_volume(fine.lumen.geometry);
  const double v_coarse = static_cast<double>(mask_count(coarse)) * voxel_volume(coarse.lumen.geometry);
  EXPECT_NEAR(v_coarse / v_fine, 1.0, 0.03);
  // same landmarks and centreline in mm
  ASSERT_EQ(fine.landmarks.size(), coarse.landmarks.size());
  for (size_t i = 0; i < fine.landmarks.size(); ++i)
    EXPECT_LT((fine.landmarks[i].position_mm - coarse.landmarks[i].position_mm).norm(), 1e-9);
  ASSERT_EQ(fine.centreline.nodes.size(), coarse.centreline.nodes.size());
  // a wider grid whose voxel centres coincide with the default one's: the same mask there
  o.size = {220, 240, 320};
  o.spacing_mm = Vec3(1, 1, 1);
  const Phantom wide = make_phantom(o);
  size_t mismatched = 0;
  for (int64_t k = 0; k < 300; ++k)
    for (int64_t j = 0; j < 200; ++j)
      for (int64_t i = 0; i < 200; ++i) mismatched += fine.lumen.at(i, j, k) != wide.lumen.at(i + 10, j + 20, k + 10);
  EXPECT_EQ(mismatched, 0u);
  EXPECT_EQ(mask_count(wide), mask_count(fine));

  // independent estimates of the lumen volume: (1) the union of the inscribed balls, counted on
  // the fine grid (a slight underestimate: the balls miss the scallops between nodes); (2) the
  // sum of pi r^2 * edge length over the branches, each overlap counted once
  const Centreline& c = fine.centreline;
  const ImageGeometry& g = fine.lumen.geometry;
  std::vector<uint8_t> balls(g.voxel_count(), 0);
  for (const auto& n : c.nodes) {
    const Vec3 ci = g.physical_to_index(n.position_mm);
    const int64_t w = static_cast<int64_t>(std::ceil(n.radius_mm)) + 1;
    for (int64_t k = std::llround(ci.z()) - w; k <= std::llround(ci.z()) + w; ++k)
      for (int64_t j = std::llround(ci.y()) - w; j <= std::llround(ci.y()) + w; ++j)
        for (int64_t i = std::llround(ci.x()) - w; i <= std::llround(ci.x()) + w; ++i) {
          if (!g.contains(i, j, k)) continue;
          const Vec3 q = g.index_to_physical(Vec3(static_cast<double>(i), static_cast<double>(j), static_cast<double>(k)));
          if ((q - n.position_mm).norm() < n.radius_mm) balls[g.offset(i, j, k)] = 1;
        }
  }
  size_t n_balls = 0, balls_outside = 0;
  for (size_t q = 0; q < balls.size(); ++q) {
    n_balls += balls[q];
    balls_outside += balls[q] && !fine.lumen.voxels[q];
  }
  EXPECT_EQ(balls_outside, 0u);  // inscribed spheres lie inside the lumen
  const double v_balls = static_cast<double>(n_balls) * voxel_volume(g);
  EXPECT_GT(v_balls / v_fine, 0.95);
  EXPECT_LE(v_balls / v_fine, 1.0);

  // branches in order (the aorta first); an edge counts unless its midpoint lies in a ball of a
  // differently named branch already counted; free ends add a hemispherical cap
  std::vector<std::pair<int32_t, std::string>> counted;
  double v_tubes = 0.0;
  for (const auto& b : c.branches) {
    const auto& ids = b.nodes;
    for (size_t i = 1; i < ids.size(); ++i) {
      const auto& n0 = c.nodes[ids[i - 1]];
      const auto& n1 = c.nodes[ids[i]];
      const Vec3 mid = 0.5 * (n0.position_mm + n1.position_mm);
      bool inside_earlier = false;
      for (const auto& [id, name] : counted)
        if (name != b.name && (c.nodes[id].position_mm - mid).norm() < c.nodes[id].radius_mm) {
          inside_earlier = true;
          break;
        }
      if (inside_earlier) continue;
      const double r = 0.5 * (n0.radius_mm + n1.radius_mm);
      v_tubes += kPi * r * r * (n1.position_mm - n0.position_mm).norm();
    }
    for (int32_t id : ids) counted.emplace_back(id, b.name);
  }
  std::map<int32_t, int> degree;
  for (const auto& e : c.edges) ++degree[e[0]], ++degree[e[1]];
  for (const auto& [id, d] : degree)
    if (d == 1) v_tubes += 2.0 / 3.0 * kPi * std::pow(c.nodes[id].radius_mm, 3);
  EXPECT_NEAR(v_tubes / v_fine, 1.0, 0.05);
}

TEST(PhantomOptions, BadOptionsNameTheOption) {
  auto expect_error = [](PhantomOptions o, const std::string& option) {
    try {
      (void)make_phantom(o);
      ADD_FAILURE() << "no error for " << option;
    } catch (const InputError& e) {
      EXPECT_EQ(e.subject(), option);
      EXPECT_THAT(e.what(), ::testing::HasSubstr(option));
    }
  };
  PhantomOptions o;
  o.anatomy = "liver";
  expect_error(o, "--anatomy");
  o = {};
  o.anatomy = "";
  expect_error(o, "--anatomy");
  o = {};
  o.size = {0, 200, 300};
  expect_error(o, "--size");
  o = {};
  o.size = {200, 200, 4097};
  expect_error(o, "--size");
  o = {};
  o.size = {200, -1, 300};
  expect_error(o, "--size");
  for (double bad : {0.0, -1.0, 10.5, std::nan("")}) {
    o = {};
    o.spacing_mm = Vec3(1.0, bad, 1.0);
    expect_error(o, "--spacing");
  }
  for (double bad : {-1.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    o = {};
    o.noise_hu = bad;
    expect_error(o, "--noise");
    o = {};
    o.psf_sigma_mm = bad;
    expect_error(o, "--psf");
  }
  // the limits themselves are accepted
  o = {};
  o.size = {1, 1, 1};
  o.spacing_mm = Vec3(10, 10, 10);
  o.noise_hu = 0.0;
  o.psf_sigma_mm = 0.0;
  EXPECT_NO_THROW((void)make_phantom(o));
}

TEST(PhantomArch, BuildsWithLandmarksInTheLumen) {
  const Phantom& p = arch_phantom();
  for (const char* n : {"aortic_inlet", "aortic_root", "brachiocephalic_target", "left_common_carotid_target",
                        "left_subclavian_target", "brachiocephalic_ostium", "left_common_carotid_ostium",
                        "left_subclavian_ostium"})
    EXPECT_TRUE(in_mask(p, landmark(p, n))) << n;
  for (const Landmark& l : p.landmarks) EXPECT_TRUE(in_mask(p, l.position_mm)) << l.name;
  // the inlet (where a catheter from the groin arrives) is the low end of the descending aorta
  EXPECT_LT(landmark(p, "aortic_inlet").z(), landmark(p, "aortic_root").z() - 50.0);
  EXPECT_GT(landmark(p, "aortic_inlet").y(), landmark(p, "aortic_root").y());  // posterior
  const Centreline& c = p.centreline;
  struct Range {
    const char* name;
    double lo, hi;
  };
  for (const Range& r : {Range{"ascending_aorta", 13.0, 15.0}, Range{"descending_aorta", 10.0, 12.0},
                         Range{"brachiocephalic", 5.0, 7.0}, Range{"left_common_carotid", 3.5, 4.5},
                         Range{"left_subclavian", 4.0, 5.0}}) {
    const std::vector<double> radii = radii_away_from_junctions(c, r.name, 20.0);
    ASSERT_GT(radii.size(), 5u) << r.name;
    for (double x : radii) {
      EXPECT_GE(x, r.lo) << r.name;
      EXPECT_LE(x, r.hi) << r.name;
    }
  }
  // radii agree with the mask here too (every 3rd node)
  const double s = p.lumen.geometry.spacing_mm.maxCoeff();
  for (size_t id = 0; id < c.nodes.size(); id += 3) {
    const double d_out = distance_to_outside(p.lumen, c.nodes[id].position_mm, c.nodes[id].radius_mm + 2.0 * s);
    EXPECT_LE(c.nodes[id].radius_mm, d_out + 1e-6);
    EXPECT_NEAR(d_out - 0.5 * s, c.nodes[id].radius_mm, 0.5 * s);
  }
}

TEST(PhantomProgress, ReportsToAGivenProgress) {
  PhantomOptions o;
  o.size = {20, 20, 30};
  o.spacing_mm = Vec3(10, 10, 10);
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    Progress lines(Progress::Style::Lines, f);
    (void)make_phantom(o, &lines);
  }
  std::rewind(f);
  std::string text;
  char buf[256];
  while (std::fgets(buf, sizeof buf, f)) text += buf;
  std::fclose(f);
  EXPECT_THAT(text, ::testing::HasSubstr("phantom: 0%"));
  EXPECT_THAT(text, ::testing::HasSubstr("phantom: 100%"));
  EXPECT_NO_THROW((void)make_phantom(o, nullptr));
}

TEST(PhantomWrite, WritesTheFiveFiles) {
  PhantomOptions o;
  o.size = {40, 40, 60};
  o.spacing_mm = Vec3(5, 5, 5);
  const Phantom p = make_phantom(o);
  const auto dir = test::scratch_dir() / "out" / "phantom";
  write_phantom(p, dir);
  for (const char* f : {"ct.mha", "lumen.mha", "centreline.vtp", "landmarks.json", "phantom.json"})
    EXPECT_TRUE(std::filesystem::is_regular_file(dir / f)) << f;
  std::ifstream in(dir / "landmarks.json");
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["frame"], "LPS");
  EXPECT_EQ(j["units"], "mm");
  ASSERT_EQ(j["landmarks"].size(), p.landmarks.size());
  for (const Landmark& l : p.landmarks) {
    ASSERT_TRUE(j["landmarks"].contains(l.name)) << l.name;
    for (int a = 0; a < 3; ++a) EXPECT_DOUBLE_EQ(j["landmarks"][l.name][a].get<double>(), l.position_mm[a]);
  }
  std::ifstream pj(dir / "phantom.json");
  std::stringstream ss;
  ss << pj.rdbuf();
  EXPECT_EQ(ss.str(), p.parameters_json);
}

}  // namespace
}  // namespace vasculab
