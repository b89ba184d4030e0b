// Dice, Jaccard, volume difference and symmetric surface distances between two masks.
#include "vasculab/modeller/compare.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"

namespace vasculab {

Image<uint8_t> mask_from_level(const AnyImage& image, double level, bool inside_negative) {
  return std::visit(
      [&](const auto& im) {
        Image<uint8_t> m(im.geometry);
        for (size_t n = 0; n < im.voxels.size(); ++n) {
          const double v = static_cast<double>(im.voxels[n]);
          m.voxels[n] = (inside_negative ? v < level : v > level) ? 1 : 0;
        }
        return m;
      },
      image);
}

std::string grid_difference(const ImageGeometry& a, const ImageGeometry& b, double tol) {
  std::ostringstream s;
  const auto vec = [](const Vec3& v) {
    std::ostringstream t;
    t << v.x() << "," << v.y() << "," << v.z();
    return t.str();
  };
  std::string sep;
  if (a.size != b.size) {
    s << "size differs: " << a.size[0] << "," << a.size[1] << "," << a.size[2] << " vs " << b.size[0] << ","
      << b.size[1] << "," << b.size[2] << " voxels";
    sep = "; ";
  }
  if ((a.spacing_mm - b.spacing_mm).cwiseAbs().maxCoeff() > tol) {
    s << sep << "spacing differs: " << vec(a.spacing_mm) << " mm vs " << vec(b.spacing_mm) << " mm";
    sep = "; ";
  }
  if ((a.origin_mm - b.origin_mm).cwiseAbs().maxCoeff() > tol) {
    s << sep << "origin differs: " << vec(a.origin_mm) << " mm vs " << vec(b.origin_mm) << " mm";
    sep = "; ";
  }
  if ((a.direction - b.direction).cwiseAbs().maxCoeff() > tol) {
    s << sep << "direction differs: ";
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) s << a.direction(r, c) << (r * 3 + c < 8 ? "," : "");
    s << " vs ";
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) s << b.direction(r, c) << (r * 3 + c < 8 ? "," : "");
  }
  return s.str();
}

namespace {

// inside voxels with a face neighbour outside the mask or outside the grid
std::vector<uint8_t> surface_of(const Image<uint8_t>& m, int64_t* count) {
  const auto& d = m.geometry.size;
  std::vector<uint8_t> s(m.voxels.size(), 0);
  int64_t c = 0;
  for (int64_t k = 0; k < d[2]; ++k)
    for (int64_t j = 0; j < d[1]; ++j)
      for (int64_t i = 0; i < d[0]; ++i) {
        const size_t n = m.geometry.offset(i, j, k);
        if (!m.voxels[n]) continue;
        const bool edge = i == 0 || j == 0 || k == 0 || i == d[0] - 1 || j == d[1] - 1 || k == d[2] - 1;
        if (edge || !m.voxels[n - 1] || !m.voxels[n + 1] || !m.voxels[n - d[0]] || !m.voxels[n + d[0]] ||
            !m.voxels[n - d[0] * d[1]] || !m.voxels[n + d[0] * d[1]]) {
          s[n] = 1;
          ++c;
        }
      }
  *count = c;
  return s;
}

}  // namespace

CompareResult compare_masks(const Image<uint8_t>& a_full, const Image<uint8_t>& b_full, const CompareOptions& o) {
  const std::string diff = grid_difference(a_full.geometry, b_full.geometry);
  if (!diff.empty()) throw InputError("B", "the two masks are not on the same grid: " + diff);
  Image<uint8_t> a, b;
  if (o.box) {
    const IndexBox box = clip_box(a_full.geometry, *o.box, "--box");
    a = extract_roi(a_full, box);
    b = extract_roi(b_full, box);
  } else {
    a = a_full;
    b = b_full;
  }
  for (auto& v : a.voxels) v = v ? 1 : 0;
  for (auto& v : b.voxels) v = v ? 1 : 0;

  CompareResult r;
  for (size_t n = 0; n < a.voxels.size(); ++n) {
    r.voxels_a += a.voxels[n];
    r.voxels_b += b.voxels[n];
    r.voxels_both += a.voxels[n] & b.voxels[n];
  }
  const double voxel_mm3 = a.geometry.spacing_mm.prod();
  r.volume_a_mm3 = static_cast<double>(r.voxels_a) * voxel_mm3;
  r.volume_b_mm3 = static_cast<double>(r.voxels_b) * voxel_mm3;
  const double na = static_cast<double>(r.voxels_a), nb = static_cast<double>(r.voxels_b),
               nab = static_cast<double>(r.voxels_both);
  r.dice = na + nb > 0 ? 2.0 * nab / (na + nb) : 1.0;
  r.jaccard = na + nb - nab > 0 ? nab / (na + nb - nab) : 1.0;
  r.volume_difference_percent = na > 0 ? (nb - na) / na * 100.0 : std::numeric_limits<double>::quiet_NaN();

  const std::vector<uint8_t> sa = surface_of(a, &r.surface_voxels_a);
  const std::vector<uint8_t> sb = surface_of(b, &r.surface_voxels_b);
  if (r.surface_voxels_a == 0 || r.surface_voxels_b == 0) {
    const double d = (r.surface_voxels_a == 0 && r.surface_voxels_b == 0) ? 0.0 : std::numeric_limits<double>::infinity();
    r.mean_surface_distance_mm = r.hd95_mm = r.hausdorff_mm = d;
    return r;
  }
  if (o.progress) o.progress->begin("surface distances");
  std::vector<double> pooled;
  pooled.reserve(static_cast<size_t>(r.surface_voxels_a + r.surface_voxels_b));
  {
    const std::vector<double> to_b = squared_distance_transform_mm2(b.geometry, sb);
    if (o.progress) o.progress->update(0.5);
    for (size_t n = 0; n < sa.size(); ++n)
      if (sa[n]) pooled.push_back(std::sqrt(to_b[n]));
  }
  {
    const std::vector<double> to_a = squared_distance_transform_mm2(a.geometry, sa);
    for (size_t n = 0; n < sb.size(); ++n)
      if (sb[n]) pooled.push_back(std::sqrt(to_a[n]));
  }
  if (o.progress) o.progress->end();
  double sum = 0;
  for (double d : pooled) sum += d;
  r.mean_surface_distance_mm = sum / static_cast<double>(pooled.size());
  const size_t rank = static_cast<size_t>(std::ceil(0.95 * static_cast<double>(pooled.size())));
  const size_t at = std::clamp<size_t>(rank, 1, pooled.size()) - 1;
  std::nth_element(pooled.begin(), pooled.begin() + static_cast<std::ptrdiff_t>(at), pooled.end());
  r.hd95_mm = pooled[at];
  r.hausdorff_mm = *std::max_element(pooled.begin(), pooled.end());
  return r;
}

}  // namespace vasculab
