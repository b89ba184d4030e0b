// Skeletal points (the thesis's Skeletonisation Tool): exact distance map, then a non-strict 26-
// neighbour local-maximum scan with the thesis's thinness test.
#include "vasculab/modeller/skeleton.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <thread>

#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"
#include "vasculab/modeller/preprocess.h"

namespace vasculab {

namespace {

// runs fn(k0, k1, part) over `parts` contiguous ranges of [0, count) on their own threads (the
// calling thread takes part 0); results are gathered per part, so they do not depend on timing
template <class Fn>
void parallel_ranges(int64_t count, int parts, Fn&& fn) {
  if (parts <= 1 || count <= 1) {
    fn(int64_t{0}, count, 0);
    return;
  }
  std::vector<std::thread> pool;
  for (int p = 1; p < parts; ++p)
    pool.emplace_back([&, p] { fn(count * p / parts, count * (p + 1) / parts, p); });
  fn(int64_t{0}, count / parts, 0);
  for (auto& t : pool) t.join();
}

int thread_count(int64_t slices) {
  const int64_t hw = std::max<int64_t>(1, static_cast<int64_t>(std::thread::hardware_concurrency()));
  return static_cast<int>(std::clamp<int64_t>(std::min<int64_t>(hw, slices), 1, 16));
}

}  // namespace

Image<float> distance_map_mm(const Image<uint8_t>& mask, bool border_is_background, Progress* progress) {
  const ImageGeometry& g = mask.geometry;
  VASCULAB_DEMAND(mask.voxels.size() == g.voxel_count(), "mask voxel count differs from its geometry");
  size_t inside = 0;
  for (uint8_t v : mask.voxels) inside += v != 0;
  if (inside == 0) throw InputError("mask", "has no inside (nonzero) voxel; nothing to skeletonise");
  if (inside == mask.voxels.size() && !border_is_background)
    throw InputError("mask", "has no background voxel, so every distance is infinite; give a mask with background "
                             "or treat the image border as background");

  // squared distance to the nearest background voxel centre (feature = background)
  std::vector<double> d2;
  {
    std::vector<uint8_t> background(mask.voxels.size());
    for (size_t n = 0; n < background.size(); ++n) background[n] = mask.voxels[n] ? 0 : 1;
    d2 = squared_distance_transform_mm2(g, background, progress);
  }  // the feature buffer is freed before the float map is made

  Image<float> out(g);
  const int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  const Vec3 s = g.spacing_mm;
  parallel_ranges(nz, thread_count(nz), [&](int64_t k0, int64_t k1, int) {
    for (int64_t k = k0; k < k1; ++k)
      for (int64_t j = 0; j < ny; ++j)
        for (int64_t i = 0; i < nx; ++i) {
          const size_t n = g.offset(i, j, k);
          if (!mask.voxels[n]) {
            out.voxels[n] = 0.0f;
            continue;
          }
          double dd = d2[n];
          if (border_is_background) {
            // the one-voxel frame outside the image: along each axis the nearest frame voxel is
            // straight across, at (index+1)*spacing or (size-index)*spacing
            const double b = std::min({(i + 1) * s.x(), (nx - i) * s.x(), (j + 1) * s.y(), (ny - j) * s.y(),
                                       (k + 1) * s.z(), (nz - k) * s.z()});
            dd = std::min(dd, b * b);
          }
          out.voxels[n] = static_cast<float>(std::sqrt(dd));
        }
  });
  return out;
}

SkeletalPoints skeletal_points_from_distance(const Image<float>& distance_mm, const SkeletonOptions& options) {
  if (!std::isfinite(options.thinness_mm) || options.thinness_mm < 0)
    throw InputError("--thinness", "is " + std::to_string(options.thinness_mm) + "; give a finite thinness >= 0 mm");
  if (!std::isfinite(options.tolerance_mm) || options.tolerance_mm < 0)
    throw InputError("--ridge-tolerance", "is " + std::to_string(options.tolerance_mm) + "; give a finite tolerance >= 0 mm");
  const ImageGeometry& g = distance_mm.geometry;
  VASCULAB_DEMAND(distance_mm.voxels.size() == g.voxel_count(), "distance map voxel count differs from its geometry");
  const int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  const float* d = distance_mm.voxels.data();
  const double thin = options.thinness_mm;
  const float tol = static_cast<float>(options.tolerance_mm);
  const int parts = thread_count(nz);
  std::vector<SkeletalPoints> found(static_cast<size_t>(parts));

  parallel_ranges(nz, parts, [&](int64_t k0, int64_t k1, int part) {
    SkeletalPoints& sp = found[static_cast<size_t>(part)];
    for (int64_t k = k0; k < k1; ++k)
      for (int64_t j = 0; j < ny; ++j)
        for (int64_t i = 0; i < nx; ++i) {
          const float r = d[g.offset(i, j, k)];
          if (!(r > 0.0f)) continue;
          bool is_max = true;
          double sum = 0.0;
          int count = 0;
          for (int64_t dk = -1; dk <= 1 && is_max; ++dk) {
            const int64_t kk = k + dk;
            if (kk < 0 || kk >= nz) continue;
            for (int64_t dj = -1; dj <= 1 && is_max; ++dj) {
              const int64_t jj = j + dj;
              if (jj < 0 || jj >= ny) continue;
              const float* row = d + g.offset(0, jj, kk);
              for (int64_t di = -1; di <= 1; ++di) {
                const int64_t ii = i + di;
                if (ii < 0 || ii >= nx || (di == 0 && dj == 0 && dk == 0)) continue;
                const float v = row[ii];
                if (v > r + tol) {
                  is_max = false;
                  break;
                }
                sum += v;
                ++count;
              }
            }
          }
          if (!is_max) continue;
          // thinness: the sphere is likely covered by the neighbours' when r - T < their mean
          if (thin > 0.0 && count > 0 && static_cast<double>(r) - thin < sum / count) continue;
          sp.points_mm.push_back(g.index_to_physical(Vec3(double(i), double(j), double(k))));
          sp.radius_mm.push_back(static_cast<double>(r));
          sp.index.push_back({i, j, k});
        }
  });

  SkeletalPoints out = std::move(found[0]);
  for (size_t p = 1; p < found.size(); ++p) {
    out.points_mm.insert(out.points_mm.end(), found[p].points_mm.begin(), found[p].points_mm.end());
    out.radius_mm.insert(out.radius_mm.end(), found[p].radius_mm.begin(), found[p].radius_mm.end());
    out.index.insert(out.index.end(), found[p].index.begin(), found[p].index.end());
  }
  return out;
}

SkeletalPoints skeletal_points(const Image<uint8_t>& mask, const SkeletonOptions& options, Progress* progress) {
  if (!std::isfinite(options.thinness_mm) || options.thinness_mm < 0)
    throw InputError("--thinness", "is " + std::to_string(options.thinness_mm) + "; give a finite thinness >= 0 mm");
  const Image<float> d = distance_map_mm(mask, options.border_is_background, progress);
  if (progress) progress->begin("skeletal points");
  SkeletalPoints sp = skeletal_points_from_distance(d, options);
  if (progress) progress->end();
  return sp;
}

PointSet to_point_set(const SkeletalPoints& points) {
  VASCULAB_DEMAND(points.points_mm.size() == points.radius_mm.size(), "one radius per skeletal point");
  PointSet ps;
  ps.points_mm = points.points_mm;
  DataArray r;
  r.components = 1;
  r.values = points.radius_mm;
  ps.point_data[kRadiusArrayName] = std::move(r);
  return ps;
}

SkeletalPoints from_point_set(const PointSet& points, const std::string& source) {
  if (points.points_mm.empty()) throw InputError(source, "has no point");
  auto it = points.point_data.find(kRadiusArrayName);
  if (it == points.point_data.end()) it = points.point_data.find("Radius");
  if (it == points.point_data.end())
    throw InputError(source, std::string("has no radius point array (") + kRadiusArrayName +
                                 ", else Radius); skeletal points need one radius (mm) per point");
  const DataArray& a = it->second;
  if (a.components != 1 || a.values.size() != points.points_mm.size())
    throw InputError(source, "the radius array '" + it->first + "' must have one component per point (" +
                                 std::to_string(points.points_mm.size()) + " points)");
  SkeletalPoints sp;
  sp.points_mm = points.points_mm;
  sp.radius_mm = a.values;
  for (size_t n = 0; n < sp.radius_mm.size(); ++n)
    if (!std::isfinite(sp.radius_mm[n]) || !(sp.radius_mm[n] > 0))
      throw InputError(source, "point " + std::to_string(n) + " has radius " + std::to_string(sp.radius_mm[n]) +
                                   "; every radius must be finite and > 0 mm");
  return sp;
}

}  // namespace vasculab
