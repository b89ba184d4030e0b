// Fast marching on a speed image: sigmoid speed, automatic sigmoid parameters, first-order upwind
// arrival times with a binary heap, and the automatic stop time (rules in fastmarch.h).
#include "vasculab/modeller/fastmarch.h"

#include <algorithm>
#include <cmath>
#include <queue>
#include <sstream>

#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"

namespace vasculab {

namespace {

std::string fmt_point(const Vec3& p) {
  std::ostringstream s;
  s << p.x() << "," << p.y() << "," << p.z();
  return s.str();
}

// nearest voxel to an LPS point; InputError when outside the image
std::array<int64_t, 3> seed_voxel(const ImageGeometry& g, const Vec3& p, size_t number) {
  const Vec3 c = g.physical_to_index(p);
  std::array<int64_t, 3> v{};
  for (int a = 0; a < 3; ++a) {
    v[a] = static_cast<int64_t>(std::llround(c[a]));
    if (!std::isfinite(c[a]) || v[a] < 0 || v[a] >= g.size[a]) {
      std::ostringstream m;
      m << "seed " << number << " at LPS " << fmt_point(p) << " mm lies outside the image (voxel index "
        << fmt_point(c) << "; size " << g.size[0] << "x" << g.size[1] << "x" << g.size[2] << ")";
      throw InputError("--seed", m.str());
    }
  }
  return v;
}

void check_seeds(const std::vector<Vec3>& seeds) {
  if (seeds.empty()) throw InputError("--seed", "no seed point given; give at least one --seed, --seed-ras or --seed-index");
}

// trilinear sample at a continuous index (clamped to the grid)
float sample(const Image<float>& img, const Vec3& c) {
  const ImageGeometry& g = img.geometry;
  int64_t i0[3];
  double f[3];
  for (int a = 0; a < 3; ++a) {
    const double x = std::clamp(c[a], 0.0, static_cast<double>(g.size[a] - 1));
    i0[a] = std::min<int64_t>(static_cast<int64_t>(std::floor(x)), std::max<int64_t>(g.size[a] - 2, 0));
    f[a] = g.size[a] > 1 ? x - static_cast<double>(i0[a]) : 0.0;
  }
  double v = 0.0;
  for (int dz = 0; dz < 2; ++dz)
    for (int dy = 0; dy < 2; ++dy)
      for (int dx = 0; dx < 2; ++dx) {
        const double w = (dx ? f[0] : 1 - f[0]) * (dy ? f[1] : 1 - f[1]) * (dz ? f[2] : 1 - f[2]);
        if (w == 0.0) continue;
        const int64_t i = std::min(i0[0] + dx, g.size[0] - 1), j = std::min(i0[1] + dy, g.size[1] - 1),
                      k = std::min(i0[2] + dz, g.size[2] - 1);
        v += w * img.at(i, j, k);
      }
  return static_cast<float>(v);
}

constexpr double kWallShare = 0.3;  // a wall crest is at least this share of the median ray's highest

// unit directions: a Fibonacci sphere (3-D) or a circle in the plane of index axes a, b (2-D)
std::vector<Vec3> ray_directions(int plane_axis, int count) {
  std::vector<Vec3> dirs;
  if (plane_axis < 0) {
    const double golden = M_PI * (3.0 - std::sqrt(5.0));
    for (int n = 0; n < count; ++n) {
      const double z = 1.0 - 2.0 * (n + 0.5) / count, r = std::sqrt(1.0 - z * z), t = golden * n;
      dirs.emplace_back(r * std::cos(t), r * std::sin(t), z);
    }
  } else {
    for (int n = 0; n < count; ++n) {
      const double t = 2.0 * M_PI * n / count;
      Vec3 d = Vec3::Zero();
      int a = (plane_axis + 1) % 3, b = (plane_axis + 2) % 3;
      d[a] = std::cos(t);
      d[b] = std::sin(t);
      dirs.push_back(d);
    }
  }
  return dirs;
}

}  // namespace

Image<float> sigmoid_speed(const Image<float>& gradient, double alpha, double beta) {
  if (!(alpha != 0.0) || !std::isfinite(alpha))
    throw InputError("--alpha", "alpha must be a finite non-zero number (negative: fast where the gradient is low)");
  if (!std::isfinite(beta)) throw InputError("--beta", "beta must be a finite number");
  Image<float> out(gradient.geometry);
  const double inv = 1.0 / alpha;
  for (size_t n = 0; n < out.voxels.size(); ++n)
    out.voxels[n] = static_cast<float>(1.0 / (1.0 + std::exp(-(gradient.voxels[n] - beta) * inv)));
  return out;
}

SigmoidEstimate estimate_sigmoid(const Image<float>& gradient, const std::vector<Vec3>& seeds_lps,
                                 const MarchRegion& region) {
  check_seeds(seeds_lps);
  const ImageGeometry& g = gradient.geometry;
  // interior: balls of radius 1.5 mm (at least the voxel's neighbours) around each seed
  double sum = 0.0, sum2 = 0.0;
  size_t count = 0;
  std::vector<Vec3> seed_index;
  for (size_t s = 0; s < seeds_lps.size(); ++s) {
    const auto v = seed_voxel(g, seeds_lps[s], s + 1);
    seed_index.push_back(g.physical_to_index(seeds_lps[s]));
    int64_t r[3];
    for (int a = 0; a < 3; ++a) r[a] = std::max<int64_t>(1, static_cast<int64_t>(std::ceil(1.5 / g.spacing_mm[a])));
    if (region.axis >= 0) r[region.axis] = 0;
    for (int64_t dk = -r[2]; dk <= r[2]; ++dk)
      for (int64_t dj = -r[1]; dj <= r[1]; ++dj)
        for (int64_t di = -r[0]; di <= r[0]; ++di) {
          const int64_t i = v[0] + di, j = v[1] + dj, k = v[2] + dk;
          if (!g.contains(i, j, k)) continue;
          const double dx = di * g.spacing_mm[0], dy = dj * g.spacing_mm[1], dz = dk * g.spacing_mm[2];
          const bool nb = std::abs(di) + std::abs(dj) + std::abs(dk) <= 1;
          if (!nb && dx * dx + dy * dy + dz * dz > 1.5 * 1.5) continue;
          const double x = gradient.at(i, j, k);
          sum += x;
          sum2 += x * x;
          ++count;
        }
  }
  const double mean = sum / static_cast<double>(count);
  const double sd = std::sqrt(std::max(0.0, sum2 / static_cast<double>(count) - mean * mean));
  const double rise = mean + 4.0 * sd;

  // boundary: the crests (local maxima above `rise`) of the gradient along rays from each seed
  const double hmin = std::min({g.spacing_mm[0], g.spacing_mm[1], g.spacing_mm[2]});
  const double step_mm = 0.25 * hmin, reach_mm = 40.0;
  const std::vector<Vec3> dirs = ray_directions(region.axis, region.axis < 0 ? 64 : 32);
  std::vector<std::vector<double>> ray_crests;
  for (const Vec3& c0 : seed_index)
    for (const Vec3& d : dirs) {
      Vec3 dstep;  // index step for step_mm along physical direction d (in index-axis terms)
      for (int a = 0; a < 3; ++a) dstep[a] = d[a] * step_mm / g.spacing_mm[a];
      std::vector<double> found;
      bool above = false;
      double best = 0.0;
      int since_best = 0;
      for (double t = step_mm; t <= reach_mm; t += step_mm) {
        const Vec3 c = c0 + dstep * (t / step_mm);
        bool inside = true;
        for (int a = 0; a < 3; ++a)
          if (c[a] < -0.5 || c[a] > g.size[a] - 0.5) inside = false;
        if (!inside) break;
        const double x = sample(gradient, c);
        if (!above) {
          if (x > rise) {
            above = true;
            best = x;
            since_best = 0;
          }
          continue;
        }
        if (x > best) {
          best = x;
          since_best = 0;
        } else if (++since_best * step_mm >= 0.5 * hmin + 1e-9) {
          found.push_back(best);
          above = false;
        }
      }
      if (!found.empty()) ray_crests.push_back(std::move(found));
    }
  // a wall is a crest at least kWallShare of the typical ray's highest crest (median over rays),
  // which skips the small bumps of residual noise inside the lumen; each ray's wall is its first
  std::vector<double> highest;
  for (const auto& f : ray_crests) highest.push_back(*std::max_element(f.begin(), f.end()));
  std::vector<double> crests;
  if (!highest.empty()) {
    std::vector<double> h = highest;
    std::nth_element(h.begin(), h.begin() + static_cast<std::ptrdiff_t>(h.size() / 2), h.end());
    const double floor = kWallShare * h[h.size() / 2];
    for (const auto& f : ray_crests)
      for (double v : f)
        if (v >= floor) {
          crests.push_back(v);
          break;
        }
  }
  if (crests.empty())
    throw InputError("--seed", "no wall found around the seeds within 40 mm (the gradient never rises above the "
                               "interior's); give --alpha and --beta");
  std::sort(crests.begin(), crests.end());
  const double k1 = crests.front();  // the minimum: the weakest wall must still hold the front
  SigmoidEstimate e;
  e.inside_gradient = mean;
  e.boundary_gradient = k1;
  e.rays_used = static_cast<int>(crests.size());
  const double spread = std::max(k1 - mean, 1e-6 * std::max(1.0, std::abs(k1)));
  e.beta = 0.5 * (k1 + mean);
  e.alpha = -spread / kSigmoidSteepness;
  return e;
}

// ---- automatic stop: the leak detector over the arrival-time histogram (rule in fastmarch.h) ----
namespace {

constexpr double kWindowTime = 30.0;     // trailing window of the running median, time units
constexpr double kStartTime = 30.0;      // no leak is looked for before this time
constexpr double kJump = 3.0;            // growth above this many times the running median ...
constexpr double kConfirmTime = 15.0;    // ... that adds kConfirmGrowth of the volume within this time
constexpr double kConfirmGrowth = 0.3;
constexpr double kKnee = 0.02;           // knee: V(2t) <= (1 + kKnee) V(t)
constexpr double kSettle = 1.5;          // the stop is the last bin before the jump below kSettle x median
constexpr size_t kMaxBins = size_t{1} << 22;  // histogram horizon: 4 M bins (2 M mm at 1 mm spacing)

class LeakDetector {
 public:
  explicit LeakDetector(double dt) : dt_(dt) {}
  double dt() const { return dt_; }
  // adds one voxel arriving at time t (t non-decreasing when online)
  // true when t lies beyond the histogram's horizon (kMaxBins bins): the front only crawls
  // through walls by then, and the rule no longer looks
  bool add(double t) {
    const double bb = std::max(0.0, t / dt_);
    if (!(bb < static_cast<double>(kMaxBins))) return true;
    const size_t b = static_cast<size_t>(bb);
    if (b >= counts_.size()) counts_.resize(b + 1, 0);
    ++counts_[b];
    return false;
  }
  // scans the complete bins (those before `complete_bins`); true once a leak is confirmed
  bool scan(size_t complete_bins, bool all_data) {
    if (result_.leak_found) return true;
    const size_t n = std::min(complete_bins, counts_.size());
    if (cum_.empty()) cum_.push_back(0);
    while (cum_.size() < n + 1) cum_.push_back(cum_.back() + counts_[cum_.size() - 1]);
    const size_t W = std::max<size_t>(4, static_cast<size_t>(std::lround(kWindowTime / dt_)));
    const size_t start = std::max(W, static_cast<size_t>(std::ceil(kStartTime / dt_)));
    const size_t C = std::max<size_t>(1, static_cast<size_t>(std::lround(kConfirmTime / dt_)));
    std::vector<double> win;
    for (size_t b = std::max(next_, start); b + 2 < n || (all_data && b < n); ++b) {
      const double sb = smooth(b, n);
      win.clear();
      for (size_t w = b - W; w < b; ++w) win.push_back(smooth(w, n));
      std::nth_element(win.begin(), win.begin() + static_cast<std::ptrdiff_t>(win.size() / 2), win.end());
      const double med = std::max(win[win.size() / 2], 1.0);
      if (sb > kJump * med) {
        if (b + C >= n && !all_data) return false;  // wait for the confirmation window
        const size_t bc = std::min(b + C, n);
        const double grown = static_cast<double>(cum_[bc] - cum_[b + 1]);
        if (grown > kConfirmGrowth * static_cast<double>(cum_[b + 1])) {
          size_t last = b - W;
          for (size_t w = b - W; w < b; ++w)
            if (smooth(w, n) <= kSettle * med) last = w;
          result_.leak_found = true;
          result_.leak_time = static_cast<double>(b) * dt_;
          result_.stop_time = static_cast<double>(last + 1) * dt_;
          return true;
        }
      }
      next_ = b + 1;
    }
    return false;
  }
  // final answer over all the data
  StopAnalysis finish() {
    const size_t n = counts_.size();
    cum_.clear();
    scan(n, true);
    if (!result_.leak_found && n > 0) {
      // no leak: the deepest valley of the growth after the start, else the last arrival
      const size_t start = std::min(n - 1, static_cast<size_t>(std::ceil(kStartTime / dt_)));
      size_t best = n - 1;
      double lowest = INFINITY;
      for (size_t b = start; b + 1 < n; ++b)
        if (smooth(b, n) < lowest) {
          lowest = smooth(b, n);
          best = b;
        }
      result_.stop_time = static_cast<double>(best + 1) * dt_;
    }
    return result_;
  }

 private:
  double smooth(size_t b, size_t n) const {
    const size_t lo = b >= 2 ? b - 2 : 0, hi = std::min(b + 2, n - 1);
    double sum = 0.0;
    for (size_t x = lo; x <= hi; ++x) sum += static_cast<double>(counts_[x]);
    return sum / static_cast<double>(hi - lo + 1);
  }
  double dt_;
  std::vector<int64_t> counts_;
  std::vector<int64_t> cum_;
  size_t next_ = 0;
  StopAnalysis result_;
};

double histogram_bin(const ImageGeometry& g, const MarchRegion& region) {
  double h = INFINITY;
  for (int a = 0; a < 3; ++a)
    if (a != region.axis && g.size[a] > 1) h = std::min(h, g.spacing_mm[a]);
  return std::isfinite(h) ? 0.5 * h : 0.5;
}

}  // namespace

Image<float> arrival_times(const Image<float>& speed, const std::vector<Vec3>& seeds_lps, const MarchRegion& region,
                           double max_time, Progress* progress, bool stop_after_leak) {
  LeakDetector leak(histogram_bin(speed.geometry, region));
  size_t bins_done = 0;
  check_seeds(seeds_lps);
  const ImageGeometry& g = speed.geometry;
  // the marched box
  int64_t lo[3] = {0, 0, 0}, n[3] = {g.size[0], g.size[1], g.size[2]};
  if (region.axis > 2) throw InputError("--axis", "axis must be 0 (sagittal, i), 1 (coronal, j) or 2 (axial, k)");
  if (region.axis >= 0) {
    if (region.index < 0 || region.index >= g.size[region.axis]) {
      std::ostringstream m;
      m << "slice " << region.index << " is outside the image; accepted along this axis: 0.." << g.size[region.axis] - 1;
      throw InputError("--slice", m.str());
    }
    lo[region.axis] = region.index;
    n[region.axis] = 1;
  }
  ImageGeometry bg = g;
  bg.size = {n[0], n[1], n[2]};
  bg.origin_mm = g.index_to_physical(Vec3(static_cast<double>(lo[0]), static_cast<double>(lo[1]), static_cast<double>(lo[2])));
  Image<float> T(bg, std::numeric_limits<float>::infinity());
  const size_t total = bg.voxel_count();
  std::vector<uint8_t> known(total, 0);
  const int64_t stride[3] = {1, n[0], n[0] * n[1]};
  const double inv_h2[3] = {1.0 / (g.spacing_mm[0] * g.spacing_mm[0]), 1.0 / (g.spacing_mm[1] * g.spacing_mm[1]),
                            1.0 / (g.spacing_mm[2] * g.spacing_mm[2])};
  using Entry = std::pair<float, int64_t>;
  std::priority_queue<Entry, std::vector<Entry>, std::greater<Entry>> heap;
  for (size_t s = 0; s < seeds_lps.size(); ++s) {
    const auto v = seed_voxel(g, seeds_lps[s], s + 1);
    if (region.axis >= 0 && v[region.axis] != region.index) {
      std::ostringstream m;
      m << "seed " << s + 1 << " at LPS " << fmt_point(seeds_lps[s]) << " mm is on slice " << v[region.axis]
        << ", not on the marched slice " << region.index;
      throw InputError("--seed", m.str());
    }
    const int64_t l = (v[0] - lo[0]) + n[0] * ((v[1] - lo[1]) + n[1] * (v[2] - lo[2]));
    T.voxels[static_cast<size_t>(l)] = 0.0f;
    heap.push({0.0f, l});
  }
  if (progress) progress->begin("fast marching");
  size_t done = 0;
  const size_t report_every = std::max<size_t>(total / 100, 1 << 16);
  while (!heap.empty()) {
    const auto [t, l] = heap.top();
    heap.pop();
    if (known[static_cast<size_t>(l)] || t > T.voxels[static_cast<size_t>(l)]) continue;
    if (t > max_time) {
      T.voxels[static_cast<size_t>(l)] = std::numeric_limits<float>::infinity();
      break;
    }
    known[static_cast<size_t>(l)] = 1;
    if (stop_after_leak) {
      if (leak.add(t)) {
        T.voxels[static_cast<size_t>(l)] = std::numeric_limits<float>::infinity();
        known[static_cast<size_t>(l)] = 0;
        break;
      }
      const size_t complete = static_cast<size_t>(t / leak.dt());
      if (complete > bins_done) {
        bins_done = complete;
        if (leak.scan(complete, false)) break;
      }
    }
    if (progress && ++done % report_every == 0) progress->update(static_cast<double>(done) / static_cast<double>(total));
    int64_t ijk[3] = {l % n[0], (l / n[0]) % n[1], l / (n[0] * n[1])};
    for (int a = 0; a < 3; ++a)
      for (int side = -1; side <= 1; side += 2) {
        const int64_t q = ijk[a] + side;
        if (q < 0 || q >= n[a]) continue;
        const int64_t m = l + side * stride[a];
        if (known[static_cast<size_t>(m)]) continue;
        int64_t mi[3] = {ijk[0], ijk[1], ijk[2]};
        mi[a] = q;
        // upwind neighbour value per axis (known only)
        double av[3];
        double wv[3];
        int cnt = 0;
        for (int b = 0; b < 3; ++b) {
          double best = INFINITY;
          for (int sd = -1; sd <= 1; sd += 2) {
            const int64_t r = mi[b] + sd;
            if (r < 0 || r >= n[b]) continue;
            const int64_t o = m + sd * stride[b];
            if (known[static_cast<size_t>(o)]) best = std::min(best, static_cast<double>(T.voxels[static_cast<size_t>(o)]));
          }
          if (best < INFINITY) {
            av[cnt] = best;
            wv[cnt] = inv_h2[b];
            ++cnt;
          }
        }
        // sort by value
        for (int x = 1; x < cnt; ++x)
          for (int y = x; y > 0 && av[y] < av[y - 1]; --y) {
            std::swap(av[y], av[y - 1]);
            std::swap(wv[y], wv[y - 1]);
          }
        const size_t go = g.offset(mi[0] + lo[0], mi[1] + lo[1], mi[2] + lo[2]);
        const double F = std::max(static_cast<double>(speed.voxels[go]), 1e-12);
        const double rhs = 1.0 / (F * F);
        double A = 0.0, B = 0.0, C = -rhs, sol = INFINITY;
        for (int u = 0; u < cnt; ++u) {
          A += wv[u];
          B += -2.0 * av[u] * wv[u];
          C += av[u] * av[u] * wv[u];
          const double disc = B * B - 4.0 * A * C;
          if (disc < 0.0) break;
          const double cand = (-B + std::sqrt(disc)) / (2.0 * A);
          if (cand < av[u]) break;
          sol = cand;
          if (u + 1 < cnt && cand <= av[u + 1]) break;
        }
        if (sol < T.voxels[static_cast<size_t>(m)]) {
          T.voxels[static_cast<size_t>(m)] = static_cast<float>(sol);
          heap.push({static_cast<float>(sol), m});
        }
      }
  }
  // anything never finalised has not arrived
  for (size_t v = 0; v < total; ++v)
    if (!known[v]) T.voxels[v] = std::numeric_limits<float>::infinity();
  if (progress) progress->end();
  return T;
}

StopAnalysis automatic_stop_time(const Image<float>& arrival, const MarchRegion& region) {
  LeakDetector leak(histogram_bin(arrival.geometry, region));
  int64_t reached = 0;
  for (float t : arrival.voxels)
    if (std::isfinite(t) && !leak.add(t)) ++reached;
  StopAnalysis s = leak.finish();
  if (reached == 0) return s;
  // the knee: the first time t >= kStartTime after which the volume grows by at most kKnee by 2 t
  // (the lumen is full and the front only creeps into the wall); earlier than the leak's stop
  std::vector<float> times;
  times.reserve(static_cast<size_t>(reached));
  for (float t : arrival.voxels)
    if (std::isfinite(t)) times.push_back(t);
  std::sort(times.begin(), times.end());
  const auto volume = [&](double t) {
    return static_cast<double>(std::upper_bound(times.begin(), times.end(), static_cast<float>(t)) - times.begin());
  };
  const double dt = histogram_bin(arrival.geometry, region);
  for (double t = kStartTime; 2.0 * t <= s.stop_time; t += dt)
    if (volume(2.0 * t) <= (1.0 + kKnee) * volume(t)) {
      s.stop_time = t;
      s.knee = true;
      break;
    }
  s.volume_voxels = 0;
  for (float t : arrival.voxels)
    if (t <= s.stop_time) ++s.volume_voxels;
  return s;
}

void complete_to_crest(Image<uint8_t>& mask, const Image<float>& speed_region, double reach_mm) {
  const ImageGeometry& g = mask.geometry;
  VASCULAB_DEMAND(speed_region.geometry.size == g.size, "speed and mask cover the same region");
  double h = INFINITY;
  for (int a = 0; a < 3; ++a)
    if (g.size[a] > 1) h = std::min(h, g.spacing_mm[a]);
  const int layers = std::max(1, static_cast<int>(std::lround(reach_mm / h)));
  std::vector<int64_t> front, next;
  for (size_t n = 0; n < mask.voxels.size(); ++n)
    if (mask.voxels[n]) front.push_back(static_cast<int64_t>(n));
  const int64_t nx = g.size[0], ny = g.size[1];
  // layer by layer: a neighbour joins when its speed is below that of the voxel it grows from
  // and the crest (a parabola through that voxel, the neighbour and the next voxel out along
  // the same axis) lies at or beyond the neighbour
  for (int layer = 0; layer < layers && !front.empty(); ++layer) {
    next.clear();
    for (int64_t l : front) {
      const int64_t i = l % nx, j = (l / nx) % ny, k = l / (nx * ny);
      const float here = speed_region.voxels[static_cast<size_t>(l)];
      for (int a = 0; a < 3; ++a)
        for (int side = -1; side <= 1; side += 2) {
          int64_t q[3] = {i, j, k};
          q[a] += side;
          if (!g.contains(q[0], q[1], q[2])) continue;
          const size_t o = g.offset(q[0], q[1], q[2]);
          if (mask.voxels[o] || !(speed_region.voxels[o] < here)) continue;
          q[a] += side;
          if (g.contains(q[0], q[1], q[2]) && !(speed_region.voxels[g.offset(q[0], q[1], q[2])] < here)) continue;
          mask.voxels[o] = 1;
          next.push_back(static_cast<int64_t>(o));
        }
    }
    front.swap(next);
  }
}

FastMarchResult fast_march(const Image<float>& speed, const std::vector<Vec3>& seeds_lps, const FastMarchOptions& options,
                           Progress* progress) {
  if (options.stop_time && !(*options.stop_time > 0.0))
    throw InputError("--stop-time", "the stop time must be > 0 (mm at speed 1)");
  FastMarchResult r;
  const double cap = options.stop_time ? *options.stop_time : std::numeric_limits<double>::infinity();
  r.arrival = arrival_times(speed, seeds_lps, options.region, cap, progress, !options.stop_time);
  if (options.stop_time) {
    r.stop.stop_time = *options.stop_time;
  } else {
    r.stop = automatic_stop_time(r.arrival, options.region);
  }
  r.mask = Image<uint8_t>(r.arrival.geometry, 0);
  for (size_t n = 0; n < r.mask.voxels.size(); ++n) r.mask.voxels[n] = r.arrival.voxels[n] <= r.stop.stop_time ? 1 : 0;
  if (options.edge_reach_mm > 0.0) {
    // the speed over the marched region
    Image<float> local(r.arrival.geometry);
    const ImageGeometry& lg = local.geometry;
    const Vec3 lo = speed.geometry.physical_to_index(lg.origin_mm);
    const int64_t o[3] = {std::llround(lo[0]), std::llround(lo[1]), std::llround(lo[2])};
    for (int64_t k = 0; k < lg.size[2]; ++k)
      for (int64_t j = 0; j < lg.size[1]; ++j)
        for (int64_t i = 0; i < lg.size[0]; ++i) local.at(i, j, k) = speed.at(i + o[0], j + o[1], k + o[2]);
    complete_to_crest(r.mask, local, options.edge_reach_mm);
  }
  r.stop.volume_voxels = 0;
  for (uint8_t v : r.mask.voxels) r.stop.volume_voxels += v;
  return r;
}

}  // namespace vasculab
