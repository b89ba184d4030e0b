// Hierarchical segmentation: synthetic shapes with known masks, the phantom's lumen (2.5-D, few
// marks) and the failure paths.
#include "vasculab/modeller/hierarchical.h"

#include <gtest/gtest.h>

#include "expect_input_error.h"

#include <map>
#include <random>
#include <set>

#include "vasculab/common/error.h"
#include "vasculab/modeller/phantom.h"

using namespace vasculab;

namespace {

double dice(const Image<uint8_t>& a, const Image<uint8_t>& b, int threshold = 1) {
  size_t both = 0, na = 0, nb = 0;
  for (size_t n = 0; n < a.voxels.size(); ++n) {
    const bool x = a.voxels[n] >= threshold, y = b.voxels[n] != 0;
    both += x && y;
    na += x;
    nb += y;
  }
  return na + nb ? 2.0 * both / static_cast<double>(na + nb) : 1.0;
}

// discs (2-D, nz = 1) or balls of value 200 on 0 with Gaussian noise; `truth` gets the shapes
Image<float> blobs(const ImageGeometry& g, const std::vector<std::pair<Vec3, double>>& shapes, double noise,
                   Image<uint8_t>& truth) {
  Image<float> img(g);
  truth = Image<uint8_t>(g);
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, noise);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 p = g.index_to_physical(Vec3(i, j, k));
        bool in = false;
        for (const auto& [c, r] : shapes) in |= (p - c).norm() <= r;
        truth.at(i, j, k) = in;
        img.at(i, j, k) = static_cast<float>((in ? 200.0 : 0.0) + n(rng));
      }
  return img;
}

ImageGeometry grid(int64_t nx, int64_t ny, int64_t nz, double s = 1.0) {
  ImageGeometry g;
  g.size = {{nx, ny, nz}};
  g.spacing_mm = Vec3::Constant(s);
  return g;
}

using vasculab::test::expect_input_error;

}  // namespace

TEST(Hierarchical, TwoDiscsInANoisySliceOnlyTheMarkedOneIsForeground) {
  const ImageGeometry g = grid(96, 80, 1);
  Image<uint8_t> truth;
  const Image<float> img = blobs(g, {{Vec3(30, 40, 0), 14.0}, {Vec3(70, 40, 0), 10.0}}, 25.0, truth);
  const std::vector<Mark> marks{{Vec3(30, 40, 0), true, "a"}, {Vec3(5, 5, 0), false, "b"}};
  const Image<uint8_t> out = hierarchical_segment_2d(img, 2, 0, marks);
  Image<uint8_t> left = truth;
  for (int64_t j = 0; j < 80; ++j)
    for (int64_t i = 50; i < 96; ++i) left.at(i, j, 0) = 0;
  EXPECT_GT(dice(out, left), 0.97);
  // marking the second disc too brings it in
  auto both = marks;
  both.push_back({Vec3(70, 40, 0), true, "c"});
  EXPECT_GT(dice(hierarchical_segment_2d(img, 2, 0, both), truth), 0.97);
}

TEST(Hierarchical, EverySliceOrientationOfAVolume) {
  // a ball: each orientation's central slice is a disc of the ball's radius
  const ImageGeometry g = grid(40, 44, 48, 0.9);
  Image<uint8_t> truth;
  const Vec3 c(18, 20, 21);
  const Image<float> img = blobs(g, {{c, 12.0}}, 20.0, truth);
  for (int axis = 0; axis < 3; ++axis) {
    const int64_t slice = std::llround(g.physical_to_index(c)[axis]);
    Vec3 out_pt = c;
    out_pt[(axis + 1) % 3] = 1.0;
    const Image<uint8_t> m = hierarchical_segment_2d(img, axis, slice, {{c, true, "in"}, {out_pt, false, "out"}});
    size_t agree = 0, total = 0, elsewhere = 0;
    for (int64_t k = 0; k < g.size[2]; ++k)
      for (int64_t j = 0; j < g.size[1]; ++j)
        for (int64_t i = 0; i < g.size[0]; ++i) {
          const int64_t idx[3] = {i, j, k};
          if (idx[axis] != slice) {
            elsewhere += m.at(i, j, k);
            continue;
          }
          ++total;
          agree += (m.at(i, j, k) != 0) == (truth.at(i, j, k) != 0);
        }
    EXPECT_EQ(elsewhere, 0u) << axis;
    EXPECT_GT(static_cast<double>(agree) / total, 0.99) << axis;
  }
}

TEST(Hierarchical, ThreeDBall) {
  const ImageGeometry g = grid(36, 36, 36);
  Image<uint8_t> truth;
  const Image<float> img = blobs(g, {{Vec3(17, 18, 16), 10.0}}, 25.0, truth);
  const Image<uint8_t> m = hierarchical_segment_3d(img, {{Vec3(17, 18, 16), true, "in"}, {Vec3(2, 2, 2), false, "out"}});
  EXPECT_GT(dice(m, truth), 0.97);
}

TEST(Hierarchical, TwoAndAHalfDOnThePhantomWithTwelveMarksOnFiveSlices) {
  // a coarse aorto-iliac phantom (1.5 mm) cropped around the vessels; marks picked from truth
  PhantomOptions o;
  o.spacing_mm = Vec3::Constant(1.5);
  o.size = {{96, 72, 200}};
  const Phantom ph = make_phantom(o);
  const ImageGeometry& g = ph.ct.geometry;
  Image<float> ct(g);
  for (size_t n = 0; n < ct.voxels.size(); ++n) ct.voxels[n] = ph.ct.voxels[n];
  // 5 axial views, 12 marks: one interior mark on each vessel cross-section (the lumen voxel
  // nearest the cross-section's centroid, from the truth) and one exterior mark in soft tissue;
  // extended along coronal and sagittal slices (the default for axial views)
  SeedFile seeds;
  size_t marks = 0;
  for (double z : {120.0, 88.0, 40.0, -2.0, -110.0}) {
    SeedView v;
    v.axis = 2;
    v.slice = std::llround(g.physical_to_index(Vec3(0, 0, z)).z());
    // interior: centre of each connected cross-section (flood fill per component)
    Image<uint8_t> seen(g);
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        if (!ph.lumen.at(i, j, v.slice) || seen.at(i, j, v.slice)) continue;
        std::vector<std::array<int64_t, 2>> stack{{i, j}}, comp;
        seen.at(i, j, v.slice) = 1;
        while (!stack.empty()) {
          const auto p = stack.back();
          stack.pop_back();
          comp.push_back(p);
          for (const auto& d : std::vector<std::array<int64_t, 2>>{{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
            const int64_t a = p[0] + d[0], b = p[1] + d[1];
            if (a < 0 || b < 0 || a >= g.size[0] || b >= g.size[1]) continue;
            if (!ph.lumen.at(a, b, v.slice) || seen.at(a, b, v.slice)) continue;
            seen.at(a, b, v.slice) = 1;
            stack.push_back({a, b});
          }
        }
        if (comp.size() < 10) continue;
        Vec3 mean = Vec3::Zero();
        for (const auto& p : comp) mean += Vec3(p[0], p[1], v.slice);
        mean /= static_cast<double>(comp.size());
        // the component voxel nearest its centroid
        std::array<int64_t, 2> bestp = comp[0];
        for (const auto& p : comp)
          if ((Vec3(p[0], p[1], v.slice) - mean).norm() < (Vec3(bestp[0], bestp[1], v.slice) - mean).norm()) bestp = p;
        v.points_mm.push_back(g.index_to_physical(Vec3(bestp[0], bestp[1], v.slice)));
        v.interior.push_back(1);
      }
    // exterior: soft tissue 25 mm anterior-right of the body centre (never lumen)
    const Vec3 ext(-30, -25, z);
    ASSERT_EQ(ph.lumen.at(std::llround(g.physical_to_index(ext).x()), std::llround(g.physical_to_index(ext).y()), v.slice), 0);
    v.points_mm.push_back(ext);
    v.interior.push_back(0);
    marks += v.points_mm.size();
    seeds.views.push_back(v);
  }
  ASSERT_LE(marks, 12u);  // 7 interior (one per vessel cross-section) + 5 exterior (soft tissue)
  ASSERT_EQ(seeds.views.size(), 5u);
  const Image<uint8_t> m = hierarchical_segment_25d(ct, seeds, "seeds", {}, {{false, false, false}});
  const double d1 = dice(m, ph.lumen, 1), d2 = dice(m, ph.lumen, 2);
  std::cout << "2.5d on the phantom: " << marks << " marks on 5 axial slices; Dice (>= 1 direction) " << d1
            << ", (both directions) " << d2 << "\n";
  EXPECT_GE(d1, 0.90);
}

TEST(Hierarchical, Errors) {
  const ImageGeometry g = grid(20, 20, 3);
  Image<uint8_t> truth;
  const Image<float> img = blobs(g, {{Vec3(10, 10, 1), 5.0}}, 5.0, truth);
  expect_input_error([&] { hierarchical_segment_2d(img, 2, 1, {{Vec3(10, 10, 1), true, "m:3"}}); }, "--marks", "only interior");
  expect_input_error([&] { hierarchical_segment_2d(img, 2, 1, {{Vec3(10, 10, 0), true, "m:3"}, {Vec3(1, 1, 0), false, "m:4"}}); },
               "--marks", "no marks");
  expect_input_error([&] { hierarchical_segment_2d(img, 2, 1, {{Vec3(10, 10, 1), true, "m:3"}, {Vec3(10, 10, 1), false, "m:4"}}); },
               "m:4", "same voxel");
  expect_input_error([&] { hierarchical_segment_3d(img, {{Vec3(10, 10, 1), true, "m:3"}, {Vec3(50, 1, 1), false, "m:4"}}); },
               "m:4", "outside the image");
  expect_input_error([&] { hierarchical_segment_2d(img, 2, 3, {}); }, "--slice", "0..2");
  expect_input_error([&] { hierarchical_segment_3d(img, {}); }, "--marks", "no marks");
  SeedFile s;
  s.views.resize(1);
  s.views[0].axis = 2;
  s.views[0].slice = 1;
  s.views[0].source_line = 3;
  s.views[0].points_mm = {Vec3(10, 10, 2)};
  s.views[0].interior = {1};
  s.views[0].source_lines = {4};
  expect_input_error([&] { hierarchical_segment_25d(img, s, "f", {}, {{false, false, false}}); }, "f:4", "not on its view 1");
  s.views[0].points_mm = {Vec3(10, 10, 1)};
  expect_input_error([&] { hierarchical_segment_25d(img, s, "f", {}, {{false, false, false}}); }, "f:3", "only interior");
  expect_input_error([&] { hierarchical_segment_25d(img, SeedFile{}, "f", {}, {{false, false, false}}); }, "--marks", "no slice view");
}

// the rule of hierarchical.h written the slow, obvious way: every round recomputes every region's
// statistics from the labels and every region's weakest mergeable edge (std::atan2), then merges
// the mutual minima
static std::vector<uint8_t> reference_merge(int64_t nx, int64_t ny, const std::vector<float>& v, const std::vector<uint8_t>& marks) {
  const size_t n = v.size();
  std::vector<double> lapl(n);
  for (int64_t j = 0; j < ny; ++j)
    for (int64_t i = 0; i < nx; ++i) {
      const size_t at = static_cast<size_t>(i + nx * j);
      const double c = v[at];
      const double l = i > 0 ? v[at - 1] : c, r = i + 1 < nx ? v[at + 1] : c;
      const double d = j > 0 ? v[at - nx] : c, u = j + 1 < ny ? v[at + nx] : c;
      lapl[at] = (l - 2 * c + r) + (d - 2 * c + u);
    }
  std::vector<size_t> label(n);
  for (size_t i = 0; i < n; ++i) label[i] = i;
  for (;;) {
    std::map<size_t, double> sum, lap, cnt;
    std::map<size_t, int> mk;
    for (size_t i = 0; i < n; ++i) {
      sum[label[i]] += v[i];
      lap[label[i]] += lapl[i];
      cnt[label[i]] += 1;
      mk[label[i]] |= marks[i];
    }
    std::set<std::pair<size_t, size_t>> edges;
    for (int64_t j = 0; j < ny; ++j)
      for (int64_t i = 0; i < nx; ++i) {
        const size_t a = label[static_cast<size_t>(i + nx * j)];
        for (size_t b : {i + 1 < nx ? label[static_cast<size_t>(i + 1 + nx * j)] : a,
                         j + 1 < ny ? label[static_cast<size_t>(i + nx * (j + 1))] : a})
          if (a != b && (mk[a] | mk[b]) != 3) edges.insert({std::min(a, b), std::max(a, b)});
      }
    std::map<size_t, std::pair<double, size_t>> best;
    for (const auto& [a, b] : edges) {
      const double di = std::abs(sum[a] / cnt[a] - sum[b] / cnt[b]);
      const double s = di * std::atan2(di, std::abs(0.5 * (lap[a] / cnt[a] + lap[b] / cnt[b])));
      for (const auto& [x, y] : {std::pair{a, b}, std::pair{b, a}})
        if (!best.count(x) || s < best[x].first) best[x] = {s, y};
    }
    std::map<size_t, size_t> to;
    for (const auto& [a, sb] : best)
      if (best.count(sb.second) && best[sb.second].second == a) to[std::max(a, sb.second)] = std::min(a, sb.second);
    if (to.empty()) break;
    for (auto& l : label)
      if (to.count(l)) l = to[l];
  }
  std::map<size_t, int> mk;
  for (size_t i = 0; i < n; ++i) mk[label[i]] |= marks[i];
  std::vector<uint8_t> fg(n);
  for (size_t i = 0; i < n; ++i) fg[i] = (mk[label[i]] & 1) ? 1 : 0;
  return fg;
}

TEST(Hierarchical, MergeMatchesAStraightforwardImplementationOfTheRule) {
  // random smooth-ish images large enough (> 4096 voxels) to run both phases of the fast version
  for (unsigned seed : {1u, 2u, 3u}) {
    const int64_t nx = 72, ny = 64;
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, 20.0);
    std::vector<float> v(static_cast<size_t>(nx * ny));
    std::vector<uint8_t> marks(v.size(), 0);
    for (int64_t j = 0; j < ny; ++j)
      for (int64_t i = 0; i < nx; ++i)
        v[static_cast<size_t>(i + nx * j)] =
            static_cast<float>(100.0 * std::sin(0.15 * i + seed) * std::cos(0.11 * j) + noise(rng));
    for (int m = 0; m < 6; ++m) marks[static_cast<size_t>(rng() % v.size())] = m % 2 ? 2 : 1;
    const auto fast = hierarchical_merge({{nx, ny, 1}}, Vec3(1, 1, 1), v, marks);
    const auto ref = reference_merge(nx, ny, v, marks);
    size_t differ = 0, fg = 0;
    for (size_t i = 0; i < v.size(); ++i) differ += fast[i] != ref[i], fg += ref[i];
    EXPECT_EQ(differ, 0u) << "seed " << seed;
    EXPECT_GT(fg, 0u);
    EXPECT_LT(fg, v.size());
  }
}
