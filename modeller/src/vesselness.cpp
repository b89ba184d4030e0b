// Multi-scale Hessian vesselness (Sato / Frangi), hand-written to match ITK's
// HessianRecursiveGaussianImageFilter + Hessian3DToVesselnessMeasureImageFilter while keeping
// memory small and the work vectorised:
//  - per scale, the image is filtered along z by Deriche's recursive Gaussian of orders 0, 1, 2
//    into three float volumes (exact IIR along the whole z line, as ITK);
//  - then slice by slice (threads take whole slices): along y from those three volumes into six
//    planes, a transpose, along x into the six Hessian components, and the measure per voxel,
//    combined into the output at once. Only one slice of Hessian components per thread exists.
// The recursions run over many lines at once (lanes contiguous in memory), so the inner loops
// are plain element-wise loops the compiler vectorises.
#include "vasculab/modeller/vesselness.h"

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cmath>
#include <limits>
#include <memory>
#include <sstream>
#include <thread>
#if defined(__SSE2__)
#include <xmmintrin.h>
#endif

#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"

// hot loops get an AVX2+FMA clone picked at load time on x86-64; not under the sanitizers,
// whose instrumented ifunc resolvers crash before their runtime starts (TSan)
#if defined(__x86_64__) && !defined(__SANITIZE_THREAD__) && !defined(__SANITIZE_ADDRESS__)
#define VASCULAB_SIMD_CLONES __attribute__((target_clones("arch=haswell", "default")))
#else
#define VASCULAB_SIMD_CLONES
#endif

namespace vasculab {

namespace {

std::string number(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// ---------------------------------------------------------------------------------------------
// Deriche recursive Gaussian: coefficients exactly as itk::RecursiveGaussianImageFilter::SetUp

struct Iir {
  float n0, n1, n2, n3;  // causal numerator
  float m1, m2, m3, m4;  // anticausal numerator
  float d1, d2, d3, d4;  // shared denominator
  float causal_ss;       // causal steady-state output per unit constant input: SN / SD
  float anti_ss;         // anticausal steady state: SM / SD
};

void n_coefficients(double sigmad, double a1, double b1, double w1, double l1, double a2, double b2, double w2,
                    double l2, double& n0, double& n1, double& n2, double& n3, double& sn, double& dn, double& en) {
  const double sin1 = std::sin(w1 / sigmad), sin2 = std::sin(w2 / sigmad);
  const double cos1 = std::cos(w1 / sigmad), cos2 = std::cos(w2 / sigmad);
  const double exp1 = std::exp(l1 / sigmad), exp2 = std::exp(l2 / sigmad);
  n0 = a1 + a2;
  n1 = exp2 * (b2 * sin2 - (a2 + 2 * a1) * cos2);
  n1 += exp1 * (b1 * sin1 - (a1 + 2 * a2) * cos1);
  n2 = (a1 + a2) * cos2 * cos1;
  n2 -= b1 * cos2 * sin1 + b2 * cos1 * sin2;
  n2 *= 2 * exp1 * exp2;
  n2 += a2 * exp1 * exp1 + a1 * exp2 * exp2;
  n3 = exp2 * exp1 * exp1 * (b2 * sin2 - a2 * cos2);
  n3 += exp1 * exp2 * exp2 * (b1 * sin1 - a1 * cos1);
  sn = n0 + n1 + n2 + n3;
  dn = n1 + 2 * n2 + 3 * n3;
  en = n1 + 4 * n2 + 9 * n3;
}

/// Coefficients for a Gaussian derivative of `order` (0, 1, 2) of `sigma_mm` on a line with
/// samples `spacing_mm` apart; per-sample derivatives (divide by spacing^order for per mm).
/// `normalize` multiplies derivatives by sigma^order (ITK's NormalizeAcrossScale).
Iir deriche(double sigma_mm, double spacing_mm, int order, bool normalize) {
  const double sigmad = sigma_mm / spacing_mm;
  const double a1[3] = {1.3530, -0.6724, -1.3563}, b1[3] = {1.8151, -3.4327, 5.2318};
  const double a2[3] = {-0.3531, 0.6724, 0.3446}, b2[3] = {0.0902, 0.6100, -2.2355};
  const double w1 = 0.6681, l1 = -1.3932, w2 = 2.0787, l2 = -1.3732;

  // denominator
  const double cos1 = std::cos(w1 / sigmad), cos2 = std::cos(w2 / sigmad);
  const double exp1 = std::exp(l1 / sigmad), exp2 = std::exp(l2 / sigmad);
  const double d4 = exp1 * exp1 * exp2 * exp2;
  const double d3 = -2 * cos1 * exp1 * exp2 * exp2 - 2 * cos2 * exp2 * exp1 * exp1;
  const double d2 = 4 * cos2 * cos1 * exp1 * exp2 + exp1 * exp1 + exp2 * exp2;
  const double d1 = -2 * (exp2 * cos2 + exp1 * cos1);
  const double sd = 1.0 + d1 + d2 + d3 + d4;
  const double dd = d1 + 2 * d2 + 3 * d3 + 4 * d4;
  const double ed = d1 + 4 * d2 + 9 * d3 + 16 * d4;

  double n0 = 0, n1 = 0, n2 = 0, n3 = 0, sn = 0, dn = 0, en = 0;
  bool symmetric = true;
  if (order == 0) {
    n_coefficients(sigmad, a1[0], b1[0], w1, l1, a2[0], b2[0], w2, l2, n0, n1, n2, n3, sn, dn, en);
    const double alpha0 = 2 * sn / sd - n0;
    n0 /= alpha0, n1 /= alpha0, n2 /= alpha0, n3 /= alpha0;
  } else if (order == 1) {
    const double scale = normalize ? sigma_mm : 1.0;
    n_coefficients(sigmad, a1[1], b1[1], w1, l1, a2[1], b2[1], w2, l2, n0, n1, n2, n3, sn, dn, en);
    const double alpha1 = 2 * (sn * dd - dn * sd) / (sd * sd);
    n0 *= scale / alpha1, n1 *= scale / alpha1, n2 *= scale / alpha1, n3 *= scale / alpha1;
    symmetric = false;
  } else {
    const double scale = normalize ? sigma_mm * sigma_mm : 1.0;
    double n00, n10, n20, n30, sn0, dn0, en0, n02, n12, n22, n32, sn2, dn2, en2;
    n_coefficients(sigmad, a1[0], b1[0], w1, l1, a2[0], b2[0], w2, l2, n00, n10, n20, n30, sn0, dn0, en0);
    n_coefficients(sigmad, a1[2], b1[2], w1, l1, a2[2], b2[2], w2, l2, n02, n12, n22, n32, sn2, dn2, en2);
    const double beta = -(2 * sn2 - sd * n02) / (2 * sn0 - sd * n00);
    n0 = n02 + beta * n00, n1 = n12 + beta * n10, n2 = n22 + beta * n20, n3 = n32 + beta * n30;
    sn = sn2 + beta * sn0, dn = dn2 + beta * dn0, en = en2 + beta * en0;
    double alpha2 = en * sd * sd - ed * sn * sd - 2 * dn * dd * sd + 2 * dd * dd * sn;
    alpha2 /= sd * sd * sd;
    n0 *= scale / alpha2, n1 *= scale / alpha2, n2 *= scale / alpha2, n3 *= scale / alpha2;
  }
  double m1, m2, m3, m4;
  if (symmetric) {
    m1 = n1 - d1 * n0, m2 = n2 - d2 * n0, m3 = n3 - d3 * n0, m4 = -d4 * n0;
  } else {
    m1 = -(n1 - d1 * n0), m2 = -(n2 - d2 * n0), m3 = -(n3 - d3 * n0), m4 = d4 * n0;
  }
  const double s_n = n0 + n1 + n2 + n3, s_m = m1 + m2 + m3 + m4;
  Iir c;
  c.n0 = float(n0), c.n1 = float(n1), c.n2 = float(n2), c.n3 = float(n3);
  c.m1 = float(m1), c.m2 = float(m2), c.m3 = float(m3), c.m4 = float(m4);
  c.d1 = float(d1), c.d2 = float(d2), c.d3 = float(d3), c.d4 = float(d4);
  c.causal_ss = float(s_n / sd);
  c.anti_ss = float(s_m / sd);
  return c;
}

// ---------------------------------------------------------------------------------------------
// the recursion over `m` interleaved lines: sample t of lane l is row(t)[l]

VASCULAB_SIMD_CLONES
void causal_row(float* __restrict y, const float* __restrict x0, const float* __restrict x1,
                const float* __restrict x2, const float* __restrict x3, const float* __restrict y1,
                const float* __restrict y2, const float* __restrict y3, const float* __restrict y4, size_t m,
                const Iir& c) {
  const float n0 = c.n0, n1 = c.n1, n2 = c.n2, n3 = c.n3, d1 = c.d1, d2 = c.d2, d3 = c.d3, d4 = c.d4;
  for (size_t l = 0; l < m; ++l)
    y[l] = (n0 * x0[l] + n1 * x1[l] + n2 * x2[l] + n3 * x3[l]) - (d1 * y1[l] + d2 * y2[l] + d3 * y3[l] + d4 * y4[l]);
}

// w holds y2[t+4] on entry and y2[t] on exit; out[t] += y2[t]
VASCULAB_SIMD_CLONES
void anticausal_row(float* __restrict out, float* __restrict w, const float* __restrict x1,
                    const float* __restrict x2, const float* __restrict x3, const float* __restrict x4,
                    const float* __restrict y1, const float* __restrict y2, const float* __restrict y3, size_t m,
                    const Iir& c) {
  const float m1 = c.m1, m2 = c.m2, m3 = c.m3, m4 = c.m4, d1 = c.d1, d2 = c.d2, d3 = c.d3, d4 = c.d4;
  for (size_t l = 0; l < m; ++l) {
    const float v =
        (m1 * x1[l] + m2 * x2[l] + m3 * x3[l] + m4 * x4[l]) - (d1 * y1[l] + d2 * y2[l] + d3 * y3[l] + d4 * w[l]);
    w[l] = v;
    out[l] += v;
  }
}

/// Filters `m` lines of `len` (>= 4) samples: input sample t of lane l at in[t*in_stride + l],
/// output at out[t*out_stride + l]. Boundaries as ITK: the signal continues with its end values.
/// `edge` is 2*m floats, `ring` 4*m floats of scratch.
void iir_lines(const float* in, size_t in_stride, float* out, size_t out_stride, size_t m, size_t len, const Iir& c,
               float* edge, float* ring) {
  const auto X = [&](ptrdiff_t t) {
    t = std::clamp<ptrdiff_t>(t, 0, static_cast<ptrdiff_t>(len) - 1);
    return in + static_cast<size_t>(t) * in_stride;
  };
  // causal: outputs before the start are the steady state of the first value
  float* ss = edge;
  for (size_t l = 0; l < m; ++l) ss[l] = c.causal_ss * in[l];
  const auto Y = [&](ptrdiff_t t) -> const float* { return t < 0 ? ss : out + static_cast<size_t>(t) * out_stride; };
  for (size_t t = 0; t < len; ++t) {
    const ptrdiff_t s = static_cast<ptrdiff_t>(t);
    causal_row(out + t * out_stride, X(s), X(s - 1), X(s - 2), X(s - 3), Y(s - 1), Y(s - 2), Y(s - 3), Y(s - 4), m, c);
  }
  // anticausal: the ring holds y2[t+1..t+4]; beyond the end, the steady state of the last value
  const float* last = X(static_cast<ptrdiff_t>(len) - 1);
  for (int r = 0; r < 4; ++r)
    for (size_t l = 0; l < m; ++l) ring[static_cast<size_t>(r) * m + l] = c.anti_ss * last[l];
  for (ptrdiff_t t = static_cast<ptrdiff_t>(len) - 1; t >= 0; --t) {
    const auto R = [&](ptrdiff_t u) { return ring + static_cast<size_t>(u & 3) * m; };
    anticausal_row(out + static_cast<size_t>(t) * out_stride, R(t), X(t + 1), X(t + 2), X(t + 3), X(t + 4), R(t + 1),
                   R(t + 2), R(t + 3), m, c);
  }
}

/// dst[i*rows + j] = src[j*cols + i] for a rows x cols plane: 4x4 SSE tiles within 32x32 blocks.
void transpose(const float* __restrict src, float* __restrict dst, size_t rows, size_t cols) {
  constexpr size_t B = 32;
  for (size_t j0 = 0; j0 < rows; j0 += B)
    for (size_t i0 = 0; i0 < cols; i0 += B) {
      const size_t j1 = std::min(rows, j0 + B), i1 = std::min(cols, i0 + B);
      size_t j = j0;
#if defined(__SSE2__)
      for (; j + 4 <= j1; j += 4) {
        size_t i = i0;
        for (; i + 4 <= i1; i += 4) {
          __m128 r0 = _mm_loadu_ps(src + j * cols + i), r1 = _mm_loadu_ps(src + (j + 1) * cols + i);
          __m128 r2 = _mm_loadu_ps(src + (j + 2) * cols + i), r3 = _mm_loadu_ps(src + (j + 3) * cols + i);
          _MM_TRANSPOSE4_PS(r0, r1, r2, r3);
          _mm_storeu_ps(dst + i * rows + j, r0);
          _mm_storeu_ps(dst + (i + 1) * rows + j, r1);
          _mm_storeu_ps(dst + (i + 2) * rows + j, r2);
          _mm_storeu_ps(dst + (i + 3) * rows + j, r3);
        }
        for (; i < i1; ++i)
          for (size_t jj = j; jj < j + 4; ++jj) dst[i * rows + jj] = src[jj * cols + i];
      }
#endif
      for (; j < j1; ++j)
        for (size_t i = i0; i < i1; ++i) dst[i * rows + j] = src[j * cols + i];
    }
}

// ---------------------------------------------------------------------------------------------
// per-voxel measures

// eigenvalues of the symmetric matrix ((a00 a01 a02) (a01 a11 a12) (a02 a12 a22)), ascending,
// by the trigonometric method
template <class T>
std::array<T, 3> eigen_sym3(T a00, T a11, T a22, T a01, T a02, T a12) {
  const T p1 = a01 * a01 + a02 * a02 + a12 * a12;
  const T q = (a00 + a11 + a22) / T(3);
  const T b00 = a00 - q, b11 = a11 - q, b22 = a22 - q;
  const T p2 = b00 * b00 + b11 * b11 + b22 * b22 + T(2) * p1;
  if (!(p2 > T(0))) return {q, q, q};
  const T p = std::sqrt(p2 / T(6));
  // r = det(B) / 2 with B = (A - qI) / p
  const T det = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02);
  const T r = std::clamp(det / (T(2) * p * p * p), T(-1), T(1));
  const T phi = std::acos(r) / T(3);
  const T c = std::cos(phi), s = std::sin(phi);
  const T hi = q + T(2) * p * c;
  // cos(phi + 2 pi / 3) = -c/2 - (sqrt 3 / 2) s
  const T lo = q + T(2) * p * (T(-0.5) * c - T(0.8660254037844386) * s);
  const T mid = T(3) * q - hi - lo;
  return {lo, std::clamp(mid, lo, hi), hi};
}

// scales the six components by `f` in place (per-sample to per-mm derivatives, the dark sign)
// and lists the voxels with at least two negative eigenvalues in `cand` (returns how many),
// decided from the signs of the characteristic polynomial's coefficients (Descartes' rule, exact
// for real-rooted polynomials; a zero coefficient counted as positive can only add candidates).
// With `norm`, also writes the Frobenius norm per voxel.
VASCULAB_SIMD_CLONES
size_t scale_and_select(float* __restrict xx, float* __restrict yy, float* __restrict zz, float* __restrict xy,
                        float* __restrict xz, float* __restrict yz, size_t n, const float* f, uint32_t* __restrict cand,
                        float* __restrict norm) {
  size_t count = 0;
  for (size_t v = 0; v < n; ++v) {
    const float a00 = f[0] * xx[v], a11 = f[1] * yy[v], a22 = f[2] * zz[v];
    const float a01 = f[3] * xy[v], a02 = f[4] * xz[v], a12 = f[5] * yz[v];
    xx[v] = a00, yy[v] = a11, zz[v] = a22, xy[v] = a01, xz[v] = a02, yz[v] = a12;
    const float c2 = a00 + a11 + a22;
    const float c1 = a00 * a11 + a00 * a22 + a11 * a22 - a01 * a01 - a02 * a02 - a12 * a12;
    const float c0 = a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02);
    const int s2 = c2 >= 0, s1 = c1 >= 0, s0 = c0 >= 0;
    const int changes = (1 - s2) + (s2 != s1) + (s1 != s0);
    if (norm) norm[v] = std::sqrt(a00 * a00 + a11 * a11 + a22 * a22 + 2.0f * (a01 * a01 + a02 * a02 + a12 * a12));
    cand[count] = static_cast<uint32_t>(v);
    count += changes >= 2;
  }
  return count;
}

// Sato's measure from ascending eigenvalues, exactly as itk::Hessian3DToVesselnessMeasureImageFilter
template <class T>
T sato_from_eigen(const std::array<T, 3>& e, T alpha1, T alpha2) {
  const T lc = std::min(-e[1], -e[0]);
  if (!(lc > T(0))) return T(0);
  const T a = e[2] <= T(0) ? alpha1 : alpha2;
  const T t = e[2] / (a * lc);
  return std::exp(T(-0.5) * t * t) * lc;
}

// Frangi's shape factor (without the structureness term)
inline double frangi_shape(const std::array<double, 3>& e, double alpha, double beta) {
  std::array<double, 3> a = e;
  std::sort(a.begin(), a.end(), [](double u, double v) { return std::abs(u) < std::abs(v); });
  if (!(a[1] < 0 && a[2] < 0)) return 0.0;
  const double ra = std::abs(a[1]) / std::abs(a[2]);
  const double rb = std::abs(a[0]) / std::sqrt(std::abs(a[1] * a[2]));
  return (1.0 - std::exp(-ra * ra / (2 * alpha * alpha))) * std::exp(-rb * rb / (2 * beta * beta));
}

// runs fn(unit, worker) for unit in [0, n) on `threads` workers (worker 0 is the caller, which
// reports progress); units are independent, so the result does not depend on the thread count
template <class Fn>
void parallel_units(size_t n, int threads, Fn fn, Progress* progress, double p0, double p1) {
  std::atomic<size_t> next{0}, done{0};
  const auto work = [&](int worker) {
    for (;;) {
      const size_t u = next.fetch_add(1);
      if (u >= n) break;
      fn(u, worker);
      const size_t d = done.fetch_add(1) + 1;
      if (worker == 0 && progress)
        progress->update(p0 + (p1 - p0) * static_cast<double>(d) / static_cast<double>(n));
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work, t);
  work(0);
  for (auto& th : pool) th.join();
}

}  // namespace

// ---------------------------------------------------------------------------------------------

double radius_to_sigma_mm(double radius_mm) { return radius_mm / std::sqrt(2.0); }

std::vector<double> sigmas_for_radii(double min_mm, double max_mm, double step_mm) {
  const std::string got = number(min_mm) + ":" + number(max_mm) + ":" + number(step_mm);
  if (!(std::isfinite(min_mm) && std::isfinite(max_mm) && std::isfinite(step_mm)))
    throw InputError("--radii", "'" + got + "' has a value that is not finite; expected MIN:MAX:STEP in mm");
  if (!(min_mm > 0))
    throw InputError("--radii", "MIN must be > 0 mm; got " + got + " (expected MIN:MAX:STEP with 0 < MIN <= MAX, STEP > 0)");
  if (min_mm > max_mm)
    throw InputError("--radii", "MIN > MAX in " + got + "; expected MIN:MAX:STEP with 0 < MIN <= MAX, STEP > 0");
  if (!(step_mm > 0))
    throw InputError("--radii", "STEP must be > 0 mm; got " + got + " (expected MIN:MAX:STEP with 0 < MIN <= MAX, STEP > 0)");
  const double n = std::floor((max_mm - min_mm) / step_mm + 1e-9);
  if (n > 1000) throw InputError("--radii", "'" + got + "' gives over 1000 radii; use a larger STEP");
  std::vector<double> s;
  for (int k = 0; k <= static_cast<int>(n); ++k) s.push_back(radius_to_sigma_mm(min_mm + k * step_mm));
  return s;
}

void validate(const VesselnessOptions& o) {
  if (o.sigmas_mm.empty()) throw InputError("--sigmas", "no scale given; give at least one sigma > 0 mm");
  for (double s : o.sigmas_mm)
    if (!(s > 0 && std::isfinite(s)))
      throw InputError("--sigmas", "sigma " + number(s) + " mm is not accepted; every sigma must be a finite number > 0 mm");
  const auto positive = [](double v, const char* option, const char* what) {
    if (!(v > 0 && std::isfinite(v)))
      throw InputError(option, number(v) + " is not accepted; " + what + " must be a finite number > 0");
  };
  positive(o.alpha1, "--alpha1", "alpha1");
  positive(o.alpha2, "--alpha2", "alpha2");
  positive(o.frangi_alpha, "--alpha", "Frangi's alpha");
  positive(o.frangi_beta, "--beta", "Frangi's beta");
  if (!(o.frangi_c >= 0 && std::isfinite(o.frangi_c)))
    throw InputError("--c", number(o.frangi_c) + " is not accepted; c must be >= 0 (0: half the largest Hessian norm)");
  if (!(o.threshold >= 0 && std::isfinite(o.threshold)))
    throw InputError("--threshold", number(o.threshold) + " is not accepted; the threshold must be >= 0 (0 keeps everything)");
  if (o.threads < 1 || o.threads > 256)
    throw InputError("--threads", std::to_string(o.threads) + " is not accepted; use 1..256 threads");
  if (std::isinf(o.clip_above)) throw InputError("--clip-above", "must be a finite HU value");
}

std::array<double, 3> symmetric_eigenvalues(const std::array<double, 6>& h) {
  return eigen_sym3<double>(h[0], h[1], h[2], h[3], h[4], h[5]);
}

double sato_measure(const std::array<double, 6>& h, double alpha1, double alpha2) {
  return sato_from_eigen<double>(symmetric_eigenvalues(h), alpha1, alpha2);
}

double rescale_to_unit(Image<float>& image) {
  float mx = 0.0f;
  for (float v : image.voxels) mx = std::max(mx, v);
  if (mx > 0.0f) {
    const float inv = 1.0f / mx;
    for (float& v : image.voxels) v *= inv;
  }
  return mx;
}

Image<float> vesselness(const Image<float>& image, const VesselnessOptions& o) {
  validate(o);
  const ImageGeometry& g = image.geometry;
  for (int a = 0; a < 3; ++a)
    if (g.size[a] < 4)
      throw InputError("image", "has " + std::to_string(g.size[a]) + " voxels along axis " + std::to_string(a) +
                                    "; the Hessian filter needs at least 4 along each axis");
  VASCULAB_DEMAND(image.voxels.size() == g.voxel_count(), "voxel count matches the geometry");
  const size_t nx = static_cast<size_t>(g.size[0]), ny = static_cast<size_t>(g.size[1]),
               nz = static_cast<size_t>(g.size[2]);
  const size_t plane = nx * ny, total = plane * nz;
  const int threads = o.threads;
  const bool sato = o.measure == VesselnessMeasure::Sato;
  const bool auto_c = !sato && o.frangi_c == 0.0;

  Image<float> out(g, 0.0f);
  // z-filtered volumes, fully overwritten at every scale (no need to initialise them)
  std::unique_ptr<float[]> zf[3];
  for (auto& z : zf) z.reset(new float[total]);
  std::vector<float> frangi_shape_vol, frangi_norm_vol;  // per scale, Frangi with automatic c
  if (auto_c) {
    frangi_shape_vol.assign(total, 0.0f);
    frangi_norm_vol.assign(total, 0.0f);
  }

  // optional clipping of the input (a copy only when asked)
  std::vector<float> clipped;
  const float* src = image.voxels.data();
  if (!std::isnan(o.clip_above)) {
    clipped.resize(total);
    const float c = static_cast<float>(o.clip_above);
    for (size_t n = 0; n < total; ++n) clipped[n] = std::min(src[n], c);
    src = clipped.data();
  }

  // per-worker scratch: z pass (edge + ring per chunk of lanes); slices: 6 planes laid out
  // [j][i], 6 laid out [i][j], and the recursion's scratch
  constexpr size_t kChunk = 512;
  const size_t lanes = std::max(nx, ny);
  std::vector<std::vector<float>> zscratch(static_cast<size_t>(threads), std::vector<float>(6 * kChunk));
  std::vector<std::vector<float>> slice_scratch(static_cast<size_t>(threads),
                                                std::vector<float>(12 * plane + 6 * lanes));
  std::vector<std::vector<uint32_t>> cand_scratch(static_cast<size_t>(threads), std::vector<uint32_t>(plane));

  if (o.progress) o.progress->begin("vesselness");
  const size_t nscales = o.sigmas_mm.size();
  const Vec3 sp = g.spacing_mm;
  for (size_t si = 0; si < nscales; ++si) {
    const double sigma = o.sigmas_mm[si];
    const double p0 = static_cast<double>(si) / static_cast<double>(nscales);
    const double pw = 1.0 / static_cast<double>(nscales);
    Iir cx[3], cy[3], cz[3];
    for (int ord = 0; ord < 3; ++ord) {
      cx[ord] = deriche(sigma, sp[0], ord, o.normalize_scale);
      cy[ord] = deriche(sigma, sp[1], ord, o.normalize_scale);
      cz[ord] = deriche(sigma, sp[2], ord, o.normalize_scale);
    }

    // 1. along z, orders 0, 1, 2, in chunks of lanes of the xy plane
    const size_t nchunks = (plane + kChunk - 1) / kChunk;
    parallel_units(
        nchunks, threads,
        [&](size_t u, int worker) {
          float* scratch = zscratch[static_cast<size_t>(worker)].data();
          const size_t l0 = u * kChunk, m = std::min(kChunk, plane - l0);
          for (int ord = 0; ord < 3; ++ord)
            iir_lines(src + l0, plane, zf[ord].get() + l0, plane, m, nz, cz[ord], scratch, scratch + 2 * kChunk);
        },
        o.progress, p0, p0 + 0.25 * pw);

    // 2. slice by slice: along y, transpose, along x, measure
    // per-axis factors: per-sample derivatives to per mm; dark vessels flip the sign
    const double sign = o.dark ? -1.0 : 1.0;
    const double fxx = sign / (sp[0] * sp[0]), fyy = sign / (sp[1] * sp[1]), fzz = sign / (sp[2] * sp[2]);
    const double fxy = sign / (sp[0] * sp[1]), fxz = sign / (sp[0] * sp[2]), fyz = sign / (sp[1] * sp[2]);
    const float factors[6] = {static_cast<float>(fxx), static_cast<float>(fyy), static_cast<float>(fzz),
                              static_cast<float>(fxy), static_cast<float>(fxz), static_cast<float>(fyz)};
    const float alpha1f = static_cast<float>(o.alpha1), alpha2f = static_cast<float>(o.alpha2);
    const double c_fixed = o.frangi_c;
    std::vector<double> worker_max_norm(static_cast<size_t>(threads), 0.0);
    parallel_units(
        nz, threads,
        [&](size_t k, int worker) {
          std::vector<float>& buf = slice_scratch[static_cast<size_t>(worker)];
          float* a[6];
          float* b[6];
          for (int q = 0; q < 6; ++q) a[q] = buf.data() + static_cast<size_t>(q) * plane;
          for (int q = 0; q < 6; ++q) b[q] = buf.data() + static_cast<size_t>(6 + q) * plane;
          float* edge = buf.data() + 12 * plane;
          float* ring = edge + 2 * lanes;
          const float* f0 = zf[0].get() + k * plane;
          const float* f1 = zf[1].get() + k * plane;
          const float* f2 = zf[2].get() + k * plane;
          // along y (lanes i, recursion over j): a = {y0z0, y1z0, y2z0, y0z1, y1z1, y0z2}
          iir_lines(f0, nx, a[0], nx, nx, ny, cy[0], edge, ring);
          iir_lines(f0, nx, a[1], nx, nx, ny, cy[1], edge, ring);
          iir_lines(f0, nx, a[2], nx, nx, ny, cy[2], edge, ring);
          iir_lines(f1, nx, a[3], nx, nx, ny, cy[0], edge, ring);
          iir_lines(f1, nx, a[4], nx, nx, ny, cy[1], edge, ring);
          iir_lines(f2, nx, a[5], nx, nx, ny, cy[0], edge, ring);
          for (int q = 0; q < 6; ++q) transpose(a[q], b[q], ny, nx);
          // along x (lanes j, recursion over i), into a (now laid out [i][j]):
          // xx = x2 y0 z0, xy = x1 y1 z0, yy = x0 y2 z0, xz = x1 y0 z1, yz = x0 y1 z1, zz = x0 y0 z2
          float* hxx = a[0];
          float* hxy = a[1];
          float* hyy = a[2];
          float* hxz = a[3];
          float* hyz = a[4];
          float* hzz = a[5];
          iir_lines(b[0], ny, hxx, ny, ny, nx, cx[2], edge, ring);
          iir_lines(b[1], ny, hxy, ny, ny, nx, cx[1], edge, ring);
          iir_lines(b[2], ny, hyy, ny, ny, nx, cx[0], edge, ring);
          iir_lines(b[3], ny, hxz, ny, ny, nx, cx[1], edge, ring);
          iir_lines(b[4], ny, hyz, ny, ny, nx, cx[0], edge, ring);
          iir_lines(b[5], ny, hzz, ny, ny, nx, cx[0], edge, ring);
          // measure per voxel, into b[0] laid out [i][j]: components to per mm (and the sign for
          // dark vessels), a cheap exact test that drops voxels with fewer than two negative
          // eigenvalues (most of them), then the eigenvalues of the rest
          float* meas = b[0];
          float* norm = b[1];
          uint32_t* cand = cand_scratch[static_cast<size_t>(worker)].data();
          const size_t ncand = scale_and_select(hxx, hyy, hzz, hxy, hxz, hyz, plane, factors, cand, sato ? nullptr : norm);
          std::fill(meas, meas + plane, 0.0f);
          double max_norm = 0.0;
          if (!sato)
            for (size_t n = 0; n < plane; ++n) max_norm = std::max(max_norm, static_cast<double>(norm[n]));
          for (size_t c = 0; c < ncand; ++c) {
            const size_t n = cand[c];
            const auto e = eigen_sym3<float>(hxx[n], hyy[n], hzz[n], hxy[n], hxz[n], hyz[n]);
            if (sato) {
              meas[n] = sato_from_eigen<float>(e, alpha1f, alpha2f);
            } else {
              const double shape = frangi_shape({e[0], e[1], e[2]}, o.frangi_alpha, o.frangi_beta);
              const double sn = norm[n];
              meas[n] = static_cast<float>(auto_c ? shape : shape * (1.0 - std::exp(-sn * sn / (2 * c_fixed * c_fixed))));
            }
          }
          double& wmax = worker_max_norm[static_cast<size_t>(worker)];
          wmax = std::max(wmax, max_norm);
          // back to [j][i]: into the output, or the Frangi buffers
          if (auto_c) {
            transpose(meas, frangi_shape_vol.data() + k * plane, nx, ny);
            transpose(norm, frangi_norm_vol.data() + k * plane, nx, ny);
            return;
          }
          float* dst = out.voxels.data() + k * plane;
          transpose(meas, a[0], nx, ny);
          const float thr = static_cast<float>(o.threshold);
          const bool clamp = o.clamp, sum = o.combine == ScaleCombination::Sum;
          for (size_t n = 0; n < plane; ++n) {
            float v = a[0][n];
            if (v < thr) v = 0.0f;
            if (clamp) v = std::min(v, 1.0f);
            dst[n] = sum ? dst[n] + v : std::max(dst[n], v);
          }
        },
        o.progress, p0 + 0.25 * pw, p0 + (auto_c ? 0.9 : 1.0) * pw);

    // Frangi with automatic c: c = half the largest Hessian norm at this scale
    if (auto_c) {
      double max_norm = 0.0;
      for (double v : worker_max_norm) max_norm = std::max(max_norm, v);
      const double c = 0.5 * max_norm;
      const double inv = c > 0 ? 1.0 / (2 * c * c) : 0.0;
      const float thr = static_cast<float>(o.threshold);
      const bool sum = o.combine == ScaleCombination::Sum;
      for (size_t n = 0; n < total; ++n) {
        const double s = frangi_norm_vol[n];
        float v = c > 0 ? static_cast<float>(frangi_shape_vol[n] * (1.0 - std::exp(-s * s * inv))) : 0.0f;
        if (v < thr) v = 0.0f;
        if (o.clamp) v = std::min(v, 1.0f);
        out.voxels[n] = sum ? out.voxels[n] + v : std::max(out.voxels[n], v);
      }
      if (o.progress) o.progress->update(p0 + pw);
    }
  }
  if (o.progress) o.progress->end();
  return out;
}

}  // namespace vasculab
