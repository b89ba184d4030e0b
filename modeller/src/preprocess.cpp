// Preprocessing: roi, separable resampling (nearest, linear, cubic B-spline), the contrast curve,
// the exact Euclidean distance transform and binary morphology built on it, hole filling.
#include "vasculab/modeller/preprocess.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <sstream>
#include <thread>
#include <type_traits>

#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"

namespace vasculab {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// comma-separated doubles; InputError naming `option` on anything else
std::vector<double> split_numbers(const std::string& text, char sep, const std::string& option,
                                  const std::string& whole) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, sep)) {
    size_t used = 0;
    double d = 0;
    try {
      d = std::stod(item, &used);
    } catch (const std::exception&) {
      used = std::string::npos;
    }
    if (used != item.size() || !std::isfinite(d))
      throw InputError(option, "'" + whole + "': '" + item + "' is not a finite number");
    v.push_back(d);
  }
  if (!text.empty() && text.back() == sep) throw InputError(option, "'" + whole + "' ends with '" + sep + "'");
  return v;
}

// runs fn(row, worker) for row in [0, count) on up to 16 hardware threads; rows are independent, so
// results do not depend on the thread count. Worker 0 is the calling thread.
template <class Fn>
void parallel_rows(int64_t count, Fn&& fn) {
  const int64_t hw = std::max<int64_t>(1, static_cast<int64_t>(std::thread::hardware_concurrency()));
  const int threads = static_cast<int>(std::min<int64_t>({hw, 16, count}));
  if (threads <= 1) {
    for (int64_t r = 0; r < count; ++r) fn(r, 0);
    return;
  }
  std::atomic<int64_t> next{0};
  const auto work = [&](int w) {
    for (int64_t r = next++; r < count; r = next++) fn(r, w);
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work, t);
  work(0);
  for (auto& t : pool) t.join();
}

int worker_count() {
  return static_cast<int>(std::clamp<int64_t>(static_cast<int64_t>(std::thread::hardware_concurrency()), 1, 16));
}

template <class T>
T round_clamp(double v) {
  if constexpr (std::is_integral_v<T>) {
    const double d = std::round(v);
    constexpr double lo = static_cast<double>(std::numeric_limits<T>::lowest());
    constexpr double hi = static_cast<double>(std::numeric_limits<T>::max());
    if (!(d >= lo)) return std::numeric_limits<T>::lowest();  // NaN maps to lowest
    if (d > hi) return std::numeric_limits<T>::max();
    return static_cast<T>(d);
  } else {
    return static_cast<T>(v);
  }
}

}  // namespace

// ================================================================================================
// region of interest

std::array<int64_t, 3> IndexBox::size() const {
  std::array<int64_t, 3> s{};
  for (int a = 0; a < 3; ++a) s[a] = std::max<int64_t>(0, hi[a] - lo[a] + 1);
  return s;
}

std::string IndexBox::str() const {
  std::ostringstream s;
  s << lo[0] << "," << lo[1] << "," << lo[2] << ".." << hi[0] << "," << hi[1] << "," << hi[2];
  return s.str();
}

IndexBox parse_index_box(const std::string& text, const std::string& option) {
  const std::vector<double> v = split_numbers(text, ',', option, text);
  if (v.size() != 6)
    throw InputError(option, "'" + text + "' has " + std::to_string(v.size()) +
                                 " values; expected six voxel indices i0,j0,k0,i1,j1,k1 (inclusive)");
  IndexBox b;
  for (int a = 0; a < 3; ++a) {
    if (v[a] != std::floor(v[a]) || v[a + 3] != std::floor(v[a + 3]))
      throw InputError(option, "'" + text + "' must be whole voxel indices i0,j0,k0,i1,j1,k1");
    b.lo[a] = static_cast<int64_t>(std::min(v[a], v[a + 3]));
    b.hi[a] = static_cast<int64_t>(std::max(v[a], v[a + 3]));
  }
  return b;
}

IndexBox full_box(const ImageGeometry& g) {
  IndexBox b;
  for (int a = 0; a < 3; ++a) b.hi[a] = g.size[a] - 1;
  return b;
}

IndexBox index_box_from_bounds(const ImageGeometry& g, const Vec3& a_mm, const Vec3& b_mm) {
  Vec3 lo = Vec3::Constant(kInf), hi = Vec3::Constant(-kInf);
  for (int c = 0; c < 8; ++c) {
    const Vec3 p((c & 1) ? b_mm.x() : a_mm.x(), (c & 2) ? b_mm.y() : a_mm.y(), (c & 4) ? b_mm.z() : a_mm.z());
    const Vec3 ijk = g.physical_to_index(p);
    lo = lo.cwiseMin(ijk);
    hi = hi.cwiseMax(ijk);
  }
  // cell n spans [n-0.5, n+0.5]: keep cells overlapping [lo, hi] by more than round-off
  constexpr double eps = 1e-6;
  IndexBox box;
  for (int a = 0; a < 3; ++a) {
    box.lo[a] = static_cast<int64_t>(std::floor(lo[a] + 0.5 + eps));
    box.hi[a] = static_cast<int64_t>(std::ceil(hi[a] - 0.5 - eps));
  }
  return box;
}

IndexBox clip_box(const ImageGeometry& g, const IndexBox& box, const std::string& subject, bool* clipped) {
  IndexBox out;
  bool cut = false;
  for (int a = 0; a < 3; ++a) {
    out.lo[a] = std::max<int64_t>(box.lo[a], 0);
    out.hi[a] = std::min<int64_t>(box.hi[a], g.size[a] - 1);
    cut = cut || out.lo[a] != box.lo[a] || out.hi[a] != box.hi[a];
  }
  if (box.empty() || out.empty())
    throw InputError(subject, "the box " + box.str() + " does not overlap the image (voxels 0,0,0.." +
                                  std::to_string(g.size[0] - 1) + "," + std::to_string(g.size[1] - 1) + "," +
                                  std::to_string(g.size[2] - 1) + ")");
  if (clipped) *clipped = cut;
  return out;
}

ImageGeometry roi_geometry(const ImageGeometry& g, const IndexBox& box) {
  ImageGeometry r = g;
  r.size = box.size();
  r.origin_mm = g.index_to_physical(Vec3(static_cast<double>(box.lo[0]), static_cast<double>(box.lo[1]),
                                         static_cast<double>(box.lo[2])));
  return r;
}

template <class T>
Image<T> extract_roi(const Image<T>& image, const IndexBox& box) {
  const ImageGeometry& g = image.geometry;
  for (int a = 0; a < 3; ++a)
    if (box.empty() || box.lo[a] < 0 || box.hi[a] >= g.size[a])
      throw InputError("--index", "the box " + box.str() + " is not inside the image (voxels 0,0,0.." +
                                      std::to_string(g.size[0] - 1) + "," + std::to_string(g.size[1] - 1) + "," +
                                      std::to_string(g.size[2] - 1) + ")");
  Image<T> out(roi_geometry(g, box));
  const int64_t nx = out.geometry.size[0];
  for (int64_t k = 0; k < out.geometry.size[2]; ++k)
    for (int64_t j = 0; j < out.geometry.size[1]; ++j) {
      const T* src = &image.voxels[g.offset(box.lo[0], box.lo[1] + j, box.lo[2] + k)];
      std::copy(src, src + nx, &out.voxels[out.geometry.offset(0, j, k)]);
    }
  return out;
}

#define VASCULAB_INSTANTIATE_ROI(T) template Image<T> extract_roi<T>(const Image<T>&, const IndexBox&);
VASCULAB_INSTANTIATE_ROI(uint8_t)
VASCULAB_INSTANTIATE_ROI(int8_t)
VASCULAB_INSTANTIATE_ROI(uint16_t)
VASCULAB_INSTANTIATE_ROI(int16_t)
VASCULAB_INSTANTIATE_ROI(uint32_t)
VASCULAB_INSTANTIATE_ROI(int32_t)
VASCULAB_INSTANTIATE_ROI(float)
VASCULAB_INSTANTIATE_ROI(double)
#undef VASCULAB_INSTANTIATE_ROI

AnyImage extract_roi(const AnyImage& image, const IndexBox& box) {
  return std::visit([&](const auto& im) -> AnyImage { return extract_roi(im, box); }, image);
}

// ================================================================================================
// resampling

Interpolation parse_interpolation(const std::string& name, const std::string& option) {
  if (name == "nearest") return Interpolation::Nearest;
  if (name == "linear") return Interpolation::Linear;
  if (name == "bspline") return Interpolation::BSpline;
  throw InputError(option, "unknown interpolation '" + name + "'; accepted: nearest, linear, bspline");
}

const char* interpolation_name(Interpolation i) {
  switch (i) {
    case Interpolation::Nearest: return "nearest";
    case Interpolation::Linear: return "linear";
    case Interpolation::BSpline: return "bspline";
  }
  return "?";
}

ImageGeometry resampled_geometry(const ImageGeometry& g, const ResampleOptions& o) {
  if (o.spacing_mm.has_value() == o.size.has_value())
    throw InputError("--spacing", "give exactly one of a target spacing (--spacing) and a target size (--size)");
  ImageGeometry r = g;
  for (int a = 0; a < 3; ++a) {
    const double extent = static_cast<double>(g.size[a]) * g.spacing_mm[a];
    if (o.spacing_mm) {
      const double s = (*o.spacing_mm)[a];
      if (!(s > 0) || !std::isfinite(s))
        throw InputError("--spacing", num(s) + " mm is not a valid spacing; accepted: a number > 0");
      r.size[a] = std::max<int64_t>(1, static_cast<int64_t>(std::llround(extent / s)));
    } else {
      const int64_t n = (*o.size)[a];
      if (n < 1) throw InputError("--size", std::to_string(n) + " voxels is not a valid size; accepted: >= 1");
      r.size[a] = n;
    }
    r.spacing_mm[a] = extent / static_cast<double>(r.size[a]);
  }
  // same outer corner: origin - D*spacing/2 is unchanged
  r.origin_mm = g.origin_mm + g.direction * (0.5 * (r.spacing_mm - g.spacing_mm));
  return r;
}

namespace {

// one axis of a separable resampling: for output sample n, input taps and weights
struct AxisPlan {
  int64_t in_len = 0, out_len = 0;
  int taps = 1;
  std::vector<int64_t> index;  // out_len * taps
  std::vector<double> weight;  // out_len * taps
};

int64_t mirror_index(int64_t k, int64_t n) {
  if (n == 1) return 0;
  const int64_t period = 2 * n - 2;
  k %= period;
  if (k < 0) k += period;
  return k >= n ? period - k : k;
}

AxisPlan plan_axis(int64_t in_len, int64_t out_len, double scale, Interpolation interp) {
  // continuous input index of output sample n: (n+0.5)*scale - 0.5, scale = new/old spacing
  AxisPlan p;
  p.in_len = in_len;
  p.out_len = out_len;
  p.taps = interp == Interpolation::Nearest ? 1 : interp == Interpolation::Linear ? 2 : 4;
  p.index.resize(static_cast<size_t>(out_len * p.taps));
  p.weight.resize(p.index.size());
  for (int64_t n = 0; n < out_len; ++n) {
    const double x = (static_cast<double>(n) + 0.5) * scale - 0.5;
    int64_t* idx = &p.index[static_cast<size_t>(n * p.taps)];
    double* w = &p.weight[static_cast<size_t>(n * p.taps)];
    if (interp == Interpolation::Nearest) {
      idx[0] = std::clamp<int64_t>(static_cast<int64_t>(std::floor(x + 0.5)), 0, in_len - 1);
      w[0] = 1.0;
    } else if (interp == Interpolation::Linear) {
      const double xc = std::clamp(x, 0.0, static_cast<double>(in_len - 1));
      const int64_t i0 = std::min<int64_t>(static_cast<int64_t>(std::floor(xc)), in_len - 1);
      const double t = xc - static_cast<double>(i0);
      idx[0] = i0;
      idx[1] = std::min<int64_t>(i0 + 1, in_len - 1);
      w[0] = 1.0 - t;
      w[1] = t;
    } else {
      const int64_t i = static_cast<int64_t>(std::floor(x));
      const double t = x - static_cast<double>(i), t2 = t * t, t3 = t2 * t;
      w[0] = (1 - t) * (1 - t) * (1 - t) / 6.0;
      w[1] = (4 - 6 * t2 + 3 * t3) / 6.0;
      w[2] = (1 + 3 * t + 3 * t2 - 3 * t3) / 6.0;
      w[3] = t3 / 6.0;
      for (int q = 0; q < 4; ++q) idx[q] = mirror_index(i - 1 + q, in_len);
    }
  }
  return p;
}

// cubic B-spline interpolation coefficients of a line, in place (Unser 1993; mirror boundaries)
template <class W>
void bspline_prefilter(W* c, int64_t n) {
  if (n < 2) return;
  const double z = std::sqrt(3.0) - 2.0;
  for (int64_t k = 0; k < n; ++k) c[k] = static_cast<W>(c[k] * 6.0);
  // causal initial value: truncated sum where the horizon is shorter than the line, exact otherwise
  const int64_t horizon = static_cast<int64_t>(std::ceil(std::log(1e-12) / std::log(std::fabs(z))));
  double c0;
  if (horizon < n) {
    double zn = z, sum = c[0];
    for (int64_t k = 1; k < horizon; ++k) {
      sum += zn * c[k];
      zn *= z;
    }
    c0 = sum;
  } else {
    double zn = z;
    const double iz = 1.0 / z;
    double z2n = std::pow(z, static_cast<double>(n - 1));
    double sum = c[0] + z2n * c[n - 1];
    z2n *= z2n * iz;
    for (int64_t k = 1; k <= n - 2; ++k) {
      sum += (zn + z2n) * c[k];
      zn *= z;
      z2n *= iz;
    }
    c0 = sum / (1.0 - zn * zn);
  }
  c[0] = static_cast<W>(c0);
  for (int64_t k = 1; k < n; ++k) c[k] = static_cast<W>(c[k] + z * c[k - 1]);
  c[n - 1] = static_cast<W>((z / (z * z - 1.0)) * (z * c[n - 2] + c[n - 1]));
  for (int64_t k = n - 2; k >= 0; --k) c[k] = static_cast<W>(z * (c[k + 1] - c[k]));
}

// lines along `axis` are handled in chunks of kChunk neighbours along the first other axis, so that
// gathering and scattering strided lines reads and writes whole cache lines
constexpr int64_t kChunk = 32;

// resamples the volume `in` (dims) along `axis` into a new buffer (dims with axis -> out_len)
template <class W>
std::vector<W> resample_axis(const std::vector<W>& in, std::array<int64_t, 3>& dims, int axis, const AxisPlan& plan,
                             bool prefilter) {
  std::array<int64_t, 3> od = dims;
  od[axis] = plan.out_len;
  std::vector<W> out(static_cast<size_t>(od[0] * od[1] * od[2]));
  const int64_t L = plan.in_len, M = plan.out_len;
  const int64_t in_stride = axis == 0 ? 1 : axis == 1 ? dims[0] : dims[0] * dims[1];
  const int64_t out_stride = axis == 0 ? 1 : axis == 1 ? od[0] : od[0] * od[1];
  const int u = axis == 0 ? 1 : 0, v = axis == 2 ? 1 : 2;  // the two other axes
  const int64_t in_ustride = u == 0 ? 1 : dims[0], out_ustride = u == 0 ? 1 : od[0];
  std::vector<std::vector<W>> line_buf(static_cast<size_t>(worker_count())), out_buf(line_buf.size());
  const int taps = plan.taps;
  parallel_rows(dims[v], [&](int64_t b, int worker) {
    std::vector<W>& lines = line_buf[static_cast<size_t>(worker)];
    std::vector<W>& outs = out_buf[static_cast<size_t>(worker)];
    lines.resize(static_cast<size_t>(kChunk * L));
    outs.resize(static_cast<size_t>(kChunk * M));
    for (int64_t a0 = 0; a0 < dims[u]; a0 += kChunk) {
      const int64_t nb = std::min(kChunk, dims[u] - a0);
      std::array<int64_t, 3> p{0, 0, 0};
      p[u] = a0;
      p[v] = b;
      const int64_t in0 = p[0] + dims[0] * (p[1] + dims[1] * p[2]);
      const int64_t out0 = p[0] + od[0] * (p[1] + od[1] * p[2]);
      for (int64_t n = 0; n < L; ++n) {
        const W* src = &in[static_cast<size_t>(in0 + n * in_stride)];
        for (int64_t t = 0; t < nb; ++t) lines[static_cast<size_t>(t * L + n)] = src[t * in_ustride];
      }
      for (int64_t t = 0; t < nb; ++t) {
        W* line = &lines[static_cast<size_t>(t * L)];
        W* o = &outs[static_cast<size_t>(t * M)];
        if (prefilter) bspline_prefilter(line, L);
        if (taps == 1) {
          for (int64_t n = 0; n < M; ++n) o[n] = line[plan.index[static_cast<size_t>(n)]];
        } else {
          for (int64_t n = 0; n < M; ++n) {
            const int64_t* idx = &plan.index[static_cast<size_t>(n * taps)];
            const double* w = &plan.weight[static_cast<size_t>(n * taps)];
            double sum = 0;
            for (int q = 0; q < taps; ++q) sum += w[q] * static_cast<double>(line[idx[q]]);
            o[n] = static_cast<W>(sum);
          }
        }
      }
      for (int64_t n = 0; n < M; ++n) {
        W* dst = &out[static_cast<size_t>(out0 + n * out_stride)];
        for (int64_t t = 0; t < nb; ++t) dst[t * out_ustride] = outs[static_cast<size_t>(t * M + n)];
      }
    }
  });
  dims = od;
  return out;
}

template <class W, class T>
Image<T> resample_typed(const Image<T>& image, const ImageGeometry& target, Interpolation interp, Progress* progress) {
  const ImageGeometry& g = image.geometry;
  std::vector<W> buf(image.voxels.begin(), image.voxels.end());
  std::array<int64_t, 3> dims = g.size;
  // shrink first: do the axes in order of increasing out/in ratio
  std::array<int, 3> order{0, 1, 2};
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    return static_cast<double>(target.size[a]) / static_cast<double>(g.size[a]) <
           static_cast<double>(target.size[b]) / static_cast<double>(g.size[b]);
  });
  if (progress) progress->begin(std::string("resampling (") + interpolation_name(interp) + ")");
  int done = 0;
  for (int axis : order) {
    if (target.size[axis] != g.size[axis] || std::fabs(target.spacing_mm[axis] - g.spacing_mm[axis]) > 0) {
      const AxisPlan plan = plan_axis(g.size[axis], target.size[axis], target.spacing_mm[axis] / g.spacing_mm[axis], interp);
      buf = resample_axis(buf, dims, axis, plan, interp == Interpolation::BSpline);
    }
    if (progress) progress->update(++done / 3.0);
  }
  if (progress) progress->end();
  Image<T> out;
  out.geometry = target;
  out.voxels.resize(buf.size());
  std::transform(buf.begin(), buf.end(), out.voxels.begin(), [](W v) { return round_clamp<T>(static_cast<double>(v)); });
  return out;
}

}  // namespace

AnyImage resample(const AnyImage& image, const ResampleOptions& options) {
  const ImageGeometry target = resampled_geometry(geometry_of(image), options);
  const Interpolation interp = options.interpolation.value_or(
      pixel_type_of(image) == PixelType::UInt8 ? Interpolation::Nearest : Interpolation::Linear);
  return std::visit(
      [&](const auto& im) -> AnyImage {
        using T = typename std::decay_t<decltype(im)>::value_type;
        if (interp == Interpolation::Nearest) return resample_typed<T>(im, target, interp, options.progress);
        constexpr bool wide = std::is_same_v<T, double> || std::is_same_v<T, int32_t> || std::is_same_v<T, uint32_t>;
        using W = std::conditional_t<wide, double, float>;
        return resample_typed<W>(im, target, interp, options.progress);
      },
      image);
}

Image<uint8_t> resample_nearest_onto(const Image<uint8_t>& image, const ImageGeometry& target, uint8_t outside) {
  const ImageGeometry& s = image.geometry;
  // source continuous index = A*(o_t - o_s) + (A*M_t)*ijk, A = inverse of the source's index matrix
  const Mat3 a = s.index_to_physical_matrix().inverse();
  const Vec3 base = a * (target.origin_mm - s.origin_mm);
  const Mat3 step = a * target.index_to_physical_matrix();
  Image<uint8_t> out(target, outside);
  size_t n = 0;
  for (int64_t k = 0; k < target.size[2]; ++k)
    for (int64_t j = 0; j < target.size[1]; ++j)
      for (int64_t i = 0; i < target.size[0]; ++i, ++n) {
        const Vec3 x = base + step * Vec3(static_cast<double>(i), static_cast<double>(j), static_cast<double>(k));
        const double fi = std::floor(x[0] + 0.5), fj = std::floor(x[1] + 0.5), fk = std::floor(x[2] + 0.5);
        if (fi < 0 || fj < 0 || fk < 0 || fi >= static_cast<double>(s.size[0]) ||
            fj >= static_cast<double>(s.size[1]) || fk >= static_cast<double>(s.size[2]))
          continue;
        out.voxels[n] = image.at(static_cast<int64_t>(fi), static_cast<int64_t>(fj), static_cast<int64_t>(fk));
      }
  return out;
}

// ================================================================================================
// contrast curve

double ContrastCurve::operator()(double v) const {
  if (std::isnan(v)) return v;
  if (v <= points.front().first) return points.front().second;
  if (v >= points.back().first) return points.back().second;
  const auto it = std::upper_bound(points.begin(), points.end(), v,
                                   [](double x, const std::pair<double, double>& p) { return x < p.first; });
  const auto& [x1, y1] = *it;
  const auto& [x0, y0] = *(it - 1);
  const double t = (v - x0) / (x1 - x0);
  return y0 + t * (y1 - y0);
}

ContrastCurve parse_contrast_curve(const std::string& text, const std::string& option) {
  ContrastCurve c;
  std::stringstream ss(text);
  std::string item;
  int n = 0;
  while (std::getline(ss, item, ',')) {
    ++n;
    const std::vector<double> v = split_numbers(item, ':', option, text);
    if (v.size() != 2)
      throw InputError(option, "'" + text + "': point " + std::to_string(n) + " '" + item +
                                   "' is not INPUT:OUTPUT; accepted: v0:o0,v1:o1,... with increasing inputs");
    if (!c.points.empty() && !(v[0] > c.points.back().first))
      throw InputError(option, "'" + text + "': inputs must be strictly increasing, but point " + std::to_string(n) +
                                   " (" + item + ") does not exceed point " + std::to_string(n - 1) + " (" +
                                   num(c.points.back().first) + ":" + num(c.points.back().second) + ")");
    c.points.emplace_back(v[0], v[1]);
  }
  if (c.points.size() < 2 || (!text.empty() && text.back() == ','))
    throw InputError(option, "'" + text + "' must have at least two points v0:o0,v1:o1,... (input:output, "
                                          "inputs strictly increasing)");
  return c;
}

AnyImage apply_contrast_curve(const AnyImage& image, const ContrastCurve& curve, PixelType out_type) {
  return std::visit(
      [&](const auto& im) -> AnyImage {
        if (out_type == PixelType::Float32) {
          Image<float> out;
          out.geometry = im.geometry;
          out.voxels.resize(im.voxels.size());
          for (size_t n = 0; n < im.voxels.size(); ++n)
            out.voxels[n] = static_cast<float>(curve(static_cast<double>(im.voxels[n])));
          return out;
        }
        Image<double> mapped;
        mapped.geometry = im.geometry;
        mapped.voxels.resize(im.voxels.size());
        for (size_t n = 0; n < im.voxels.size(); ++n) mapped.voxels[n] = curve(static_cast<double>(im.voxels[n]));
        return out_type == PixelType::Float64 ? AnyImage(std::move(mapped)) : convert_pixels(mapped, out_type);
      },
      image);
}

// ================================================================================================
// exact Euclidean distance transform (Felzenszwalb & Huttenlocher 2012)

namespace {

// d[q] = min_p (s*(q-p))^2 + f[p] over a line of n samples; v, z are scratch of n and n+1
void edt_line(const double* f, int64_t n, double s, double* d, int64_t* v, double* z) {
  int64_t k = -1;
  for (int64_t q = 0; q < n; ++q) {
    if (f[q] == kInf) continue;
    const double xq = static_cast<double>(q) * s, fq = f[q] + xq * xq;
    double cut = -kInf;
    while (k >= 0) {
      const double xp = static_cast<double>(v[k]) * s;
      cut = (fq - (f[v[k]] + xp * xp)) / (2.0 * (xq - xp));
      if (cut > z[k]) break;
      --k;
    }
    ++k;
    v[k] = q;
    z[k] = k == 0 ? -kInf : cut;
    z[k + 1] = kInf;
  }
  if (k < 0) {
    std::fill(d, d + n, kInf);
    return;
  }
  int64_t j = 0;
  for (int64_t q = 0; q < n; ++q) {
    const double x = static_cast<double>(q) * s;
    while (z[j + 1] < x) ++j;
    const double dx = x - static_cast<double>(v[j]) * s;
    d[q] = dx * dx + f[v[j]];
  }
}

}  // namespace

std::vector<double> squared_distance_transform_mm2(const ImageGeometry& g, const std::vector<uint8_t>& feature,
                                                   Progress* progress) {
  VASCULAB_DEMAND(feature.size() == g.voxel_count(), "feature mask size differs from the grid");
  const auto& dims = g.size;
  std::vector<double> d(feature.size());
  for (size_t n = 0; n < d.size(); ++n) d[n] = feature[n] ? 0.0 : kInf;
  const int64_t longest = std::max({dims[0], dims[1], dims[2]});
  struct Scratch {
    std::vector<double> f, out, z;
    std::vector<int64_t> v;
  };
  std::vector<Scratch> scratch(static_cast<size_t>(worker_count()));
  for (auto& s : scratch) {
    s.f.resize(static_cast<size_t>(kChunk * longest));
    s.out.resize(static_cast<size_t>(longest));
    s.z.resize(static_cast<size_t>(longest + 1));
    s.v.resize(static_cast<size_t>(longest));
  }
  if (progress) progress->begin("distance transform");
  const double rows_total = static_cast<double>(dims[2] + dims[2] + dims[1]);
  double rows_before = 0;
  for (int axis = 0; axis < 3; ++axis) {
    const int64_t n = dims[axis];
    const int64_t stride = axis == 0 ? 1 : axis == 1 ? dims[0] : dims[0] * dims[1];
    const int u = axis == 0 ? 1 : 0, w = axis == 2 ? 1 : 2;
    const int64_t ustride = u == 0 ? 1 : dims[0];
    parallel_rows(dims[w], [&](int64_t b, int worker) {
      std::vector<double>& f = scratch[static_cast<size_t>(worker)].f;
      std::vector<double>& out = scratch[static_cast<size_t>(worker)].out;
      std::vector<double>& z = scratch[static_cast<size_t>(worker)].z;
      std::vector<int64_t>& v = scratch[static_cast<size_t>(worker)].v;
      for (int64_t a0 = 0; a0 < dims[u]; a0 += kChunk) {
        const int64_t nb = std::min(kChunk, dims[u] - a0);
        std::array<int64_t, 3> p{0, 0, 0};
        p[u] = a0;
        p[w] = b;
        const int64_t base = p[0] + dims[0] * (p[1] + dims[1] * p[2]);
        // gather a chunk of lines, [line][q]
        for (int64_t q = 0; q < n; ++q) {
          const double* src = &d[static_cast<size_t>(base + q * stride)];
          for (int64_t t = 0; t < nb; ++t) f[static_cast<size_t>(t * n + q)] = src[t * ustride];
        }
        for (int64_t t = 0; t < nb; ++t) {
          double* line = &f[static_cast<size_t>(t * n)];
          if (std::all_of(line, line + n, [](double x) { return x == kInf; })) continue;
          edt_line(line, n, g.spacing_mm[axis], out.data(), v.data(), z.data());
          std::copy(out.begin(), out.begin() + n, line);
        }
        for (int64_t q = 0; q < n; ++q) {
          double* dst = &d[static_cast<size_t>(base + q * stride)];
          for (int64_t t = 0; t < nb; ++t) dst[t * ustride] = f[static_cast<size_t>(t * n + q)];
        }
      }
      if (progress && worker == 0 && (b & 7) == 0) progress->update((rows_before + static_cast<double>(b)) / rows_total);
    });
    rows_before += static_cast<double>(dims[w]);
  }
  if (progress) progress->end();
  return d;
}

// ================================================================================================
// morphology

MorphOp parse_morph_op(const std::string& name, const std::string& option) {
  if (name == "dilate") return MorphOp::Dilate;
  if (name == "erode") return MorphOp::Erode;
  if (name == "open") return MorphOp::Open;
  if (name == "close") return MorphOp::Close;
  if (name == "fill-holes") return MorphOp::FillHoles;
  throw InputError(option, "unknown operation '" + name + "'; accepted: dilate, erode, open, close, fill-holes");
}

namespace {

Image<uint8_t> dilate(const Image<uint8_t>& m, double r, Progress* progress) {
  const std::vector<double> d = squared_distance_transform_mm2(m.geometry, m.voxels, progress);
  Image<uint8_t> out(m.geometry);
  const double r2 = r * r + kBallToleranceMm2;
  for (size_t n = 0; n < d.size(); ++n) out.voxels[n] = d[n] <= r2 ? 1 : 0;
  return out;
}

Image<uint8_t> erode(const Image<uint8_t>& m, double r, Progress* progress) {
  std::vector<uint8_t> background(m.voxels.size());
  for (size_t n = 0; n < background.size(); ++n) background[n] = m.voxels[n] ? 0 : 1;
  const std::vector<double> d = squared_distance_transform_mm2(m.geometry, background, progress);
  Image<uint8_t> out(m.geometry);
  const double r2 = r * r + kBallToleranceMm2;
  for (size_t n = 0; n < d.size(); ++n) out.voxels[n] = d[n] > r2 ? 1 : 0;
  return out;
}

// flood of background from the border; 6-connected in 3-D, 4-connected in slices across `axis`
Image<uint8_t> fill_holes(const Image<uint8_t>& m, int axis, Progress* progress) {
  const ImageGeometry& g = m.geometry;
  const auto& dims = g.size;
  std::vector<uint8_t> reached(m.voxels.size(), 0);
  std::vector<size_t> stack;
  const int64_t stride[3] = {1, dims[0], dims[0] * dims[1]};
  const auto seed = [&](int64_t i, int64_t j, int64_t k) {
    const size_t n = g.offset(i, j, k);
    if (!m.voxels[n] && !reached[n]) {
      reached[n] = 1;
      stack.push_back(n);
    }
  };
  // border voxels: on a face of the volume (3-D) or of the slice (the faces across the other axes)
  if (progress) progress->begin("filling holes");
  for (int64_t k = 0; k < dims[2]; ++k)
    for (int64_t j = 0; j < dims[1]; ++j)
      for (int64_t i = 0; i < dims[0]; ++i) {
        const int64_t idx[3] = {i, j, k};
        bool border = false;
        for (int a = 0; a < 3; ++a)
          if (a != axis && dims[a] > 1 && (idx[a] == 0 || idx[a] == dims[a] - 1)) border = true;
        if (border) seed(i, j, k);
      }
  while (!stack.empty()) {
    const size_t n = stack.back();
    stack.pop_back();
    const int64_t i = static_cast<int64_t>(n) % dims[0];
    const int64_t j = (static_cast<int64_t>(n) / dims[0]) % dims[1];
    const int64_t k = static_cast<int64_t>(n) / (dims[0] * dims[1]);
    const int64_t idx[3] = {i, j, k};
    for (int a = 0; a < 3; ++a) {
      if (a == axis) continue;
      for (int s = -1; s <= 1; s += 2) {
        const int64_t c = idx[a] + s;
        if (c < 0 || c >= dims[a]) continue;
        const size_t nn = static_cast<size_t>(static_cast<int64_t>(n) + s * stride[a]);
        if (!m.voxels[nn] && !reached[nn]) {
          reached[nn] = 1;
          stack.push_back(nn);
        }
      }
    }
  }
  if (progress) progress->end();
  Image<uint8_t> out(g);
  for (size_t n = 0; n < out.voxels.size(); ++n) out.voxels[n] = (m.voxels[n] || !reached[n]) ? 1 : 0;
  return out;
}

}  // namespace

Image<uint8_t> morph(const Image<uint8_t>& mask, const MorphOptions& o) {
  if (o.op == MorphOp::FillHoles) {
    if (o.slice_axis < -1 || o.slice_axis > 2)
      throw InputError("--slice-wise", "index axis " + std::to_string(o.slice_axis) + " is not -1 (3-D), 0 (sagittal), 1 (coronal) or 2 (axial)");
    return fill_holes(mask, o.slice_axis, o.progress);
  }
  if (!(o.radius_mm > 0) || !std::isfinite(o.radius_mm))
    throw InputError("--radius", num(o.radius_mm) + " mm is not a valid ball radius; accepted: a number > 0 (mm)");
  switch (o.op) {
    case MorphOp::Dilate: return dilate(mask, o.radius_mm, o.progress);
    case MorphOp::Erode: return erode(mask, o.radius_mm, o.progress);
    case MorphOp::Open: return dilate(erode(mask, o.radius_mm, o.progress), o.radius_mm, o.progress);
    case MorphOp::Close: return erode(dilate(mask, o.radius_mm, o.progress), o.radius_mm, o.progress);
    case MorphOp::FillHoles: break;
  }
  VASCULAB_DEMAND(false, "unhandled morphology operation");
}

Image<uint8_t> nonzero_mask(const AnyImage& image) {
  return std::visit(
      [](const auto& im) {
        Image<uint8_t> m(im.geometry);
        for (size_t n = 0; n < im.voxels.size(); ++n) m.voxels[n] = im.voxels[n] != 0 ? 1 : 0;
        return m;
      },
      image);
}

// ================================================================================================
// measure

PathLength path_length(const std::vector<Vec3>& points_mm) {
  if (points_mm.size() < 2)
    throw InputError("--point", "a path needs at least two points; got " + std::to_string(points_mm.size()));
  PathLength p;
  for (size_t n = 1; n < points_mm.size(); ++n) {
    p.segments_mm.push_back((points_mm[n] - points_mm[n - 1]).norm());
    p.total_mm += p.segments_mm.back();
  }
  return p;
}

}  // namespace vasculab
