// Thresholds and connected components (segment.h).
#include "vasculab/modeller/segment.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>

#include "vasculab/common/error.h"

namespace vasculab {

namespace {

void check_bounds(double lower, double upper) {
  if (!std::isfinite(lower)) throw InputError("--lower", "the lower bound must be a finite number");
  if (!std::isfinite(upper)) throw InputError("--upper", "the upper bound must be a finite number");
  if (lower > upper) {
    std::ostringstream m;
    m << "the lower bound " << lower << " is above the upper bound " << upper << "; accepted: lower <= upper";
    throw InputError("--lower", m.str());
  }
}

}  // namespace

Image<uint8_t> threshold_mask(const AnyImage& image, double lower, double upper) {
  check_bounds(lower, upper);
  return std::visit(
      [&](const auto& img) {
        Image<uint8_t> out(img.geometry);
        for (size_t n = 0; n < img.voxels.size(); ++n) {
          const double v = static_cast<double>(img.voxels[n]);
          out.voxels[n] = (v >= lower && v <= upper) ? 1 : 0;
        }
        return out;
      },
      image);
}

AnyImage threshold_keep(const AnyImage& image, double lower, double upper, std::optional<double> background) {
  check_bounds(lower, upper);
  if (background && !std::isfinite(*background)) throw InputError("--background", "must be a finite number");
  const double bg = background ? *background : value_range(image)[0];
  return std::visit(
      [&](const auto& img) -> AnyImage {
        using T = typename std::decay_t<decltype(img)>::value_type;
        auto out = img;
        // clamp the background into the voxel type's range
        const double lo = static_cast<double>(std::numeric_limits<T>::lowest());
        const double hi = static_cast<double>(std::numeric_limits<T>::max());
        double b = std::clamp(bg, lo, hi);
        if (std::is_integral_v<T>) b = std::round(b);
        const T fill = static_cast<T>(b);
        for (auto& v : out.voxels) {
          const double d = static_cast<double>(v);
          if (!(d >= lower && d <= upper)) v = fill;
        }
        return out;
      },
      image);
}

void check_connectivity(int connectivity) {
  if (connectivity != 6 && connectivity != 18 && connectivity != 26)
    throw InputError("--connectivity", std::to_string(connectivity) + " is not a voxel connectivity; accepted: 6, 18, 26");
}

Image<int32_t> label_components(const Image<uint8_t>& mask, int connectivity, std::vector<int64_t>* sizes_out) {
  check_connectivity(connectivity);
  const ImageGeometry& g = mask.geometry;
  // neighbour offsets
  std::vector<std::array<int, 3>> nb;
  for (int dk = -1; dk <= 1; ++dk)
    for (int dj = -1; dj <= 1; ++dj)
      for (int di = -1; di <= 1; ++di) {
        const int m = std::abs(di) + std::abs(dj) + std::abs(dk);
        if (m == 0 || (connectivity == 6 && m > 1) || (connectivity == 18 && m > 2)) continue;
        nb.push_back({di, dj, dk});
      }
  // flood fill in scan order (first-voxel order), then relabel by size
  Image<int32_t> lab(g, 0);
  std::vector<int64_t> sizes;
  std::vector<int64_t> stack;
  const int64_t nx = g.size[0], ny = g.size[1];
  for (size_t start = 0; start < mask.voxels.size(); ++start) {
    if (!mask.voxels[start] || lab.voxels[start]) continue;
    const int32_t id = static_cast<int32_t>(sizes.size()) + 1;
    int64_t count = 0;
    lab.voxels[start] = id;
    stack.assign(1, static_cast<int64_t>(start));
    while (!stack.empty()) {
      const int64_t l = stack.back();
      stack.pop_back();
      ++count;
      const int64_t i = l % nx, j = (l / nx) % ny, k = l / (nx * ny);
      for (const auto& d : nb) {
        const int64_t a = i + d[0], b = j + d[1], c = k + d[2];
        if (!g.contains(a, b, c)) continue;
        const size_t o = g.offset(a, b, c);
        if (mask.voxels[o] && !lab.voxels[o]) {
          lab.voxels[o] = id;
          stack.push_back(static_cast<int64_t>(o));
        }
      }
    }
    sizes.push_back(count);
  }
  std::vector<int32_t> order(sizes.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int32_t a, int32_t b) { return sizes[a] > sizes[b]; });
  std::vector<int32_t> remap(sizes.size() + 1, 0);
  for (size_t r = 0; r < order.size(); ++r) remap[static_cast<size_t>(order[r]) + 1] = static_cast<int32_t>(r) + 1;
  for (auto& v : lab.voxels) v = remap[static_cast<size_t>(v)];
  if (sizes_out) {
    sizes_out->resize(sizes.size());
    for (size_t r = 0; r < order.size(); ++r) (*sizes_out)[r] = sizes[static_cast<size_t>(order[r])];
  }
  return lab;
}

ComponentsResult keep_components(const Image<uint8_t>& mask, const ComponentsOptions& options) {
  check_connectivity(options.connectivity);
  const bool by_seed = !options.seeds_lps.empty();
  if (by_seed && options.largest > 0)
    throw InputError("--largest", "give either seeds or --largest N, not both");
  if (!by_seed && options.largest <= 0) {
    if (options.largest < 0)
      throw InputError("--largest", std::to_string(options.largest) + " is not a count; accepted: N >= 1");
    throw InputError("--seed", "no seed given; give --seed/--seed-ras/--seed-index points or --largest N");
  }
  ComponentsResult res;
  const Image<int32_t> lab = label_components(mask, options.connectivity, &res.sizes);
  const ImageGeometry& g = mask.geometry;
  std::vector<uint8_t> keep(res.sizes.size() + 1, 0);
  if (by_seed) {
    for (size_t s = 0; s < options.seeds_lps.size(); ++s) {
      const Vec3& p = options.seeds_lps[s];
      const Vec3 c = g.physical_to_index(p);
      int64_t v[3];
      bool inside = true;
      for (int a = 0; a < 3; ++a) {
        v[a] = static_cast<int64_t>(std::llround(c[a]));
        if (!std::isfinite(c[a]) || v[a] < 0 || v[a] >= g.size[a]) inside = false;
      }
      std::ostringstream where;
      where << "seed " << s + 1 << " at LPS " << p.x() << "," << p.y() << "," << p.z() << " mm";
      if (!inside) {
        where << " lies outside the image (voxel index " << c.x() << "," << c.y() << "," << c.z() << ")";
        throw InputError("--seed", where.str());
      }
      const int32_t l = lab.at(v[0], v[1], v[2]);
      if (l == 0) {
        where << " (voxel " << v[0] << "," << v[1] << "," << v[2]
              << ") is not inside the mask; every seed must lie on a non-zero voxel";
        throw InputError("--seed", where.str());
      }
      keep[static_cast<size_t>(l)] = 1;
    }
  } else {
    for (size_t l = 1; l <= res.sizes.size() && l <= static_cast<size_t>(options.largest); ++l) keep[l] = 1;
  }
  for (size_t l = 1; l < keep.size(); ++l)
    if (keep[l]) res.kept_labels.push_back(static_cast<int32_t>(l));
  res.mask = Image<uint8_t>(g, 0);
  for (size_t n = 0; n < lab.voxels.size(); ++n) res.mask.voxels[n] = keep[static_cast<size_t>(lab.voxels[n])];
  return res;
}

}  // namespace vasculab
