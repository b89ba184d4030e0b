// L D L^T of a symmetric band matrix, right-looking: each pivot's column, scaled, updates the
// window of columns below it. The band is stored by columns, so every update reads and writes
// contiguous memory. Bandwidths 7, 10 and 11 run a kernel unrolled at compile time that takes two
// pivots per pass over pairs of doubles (in AVX2 encoding where the CPU has it); it does the same
// operations, in the same order, as the generic loop, which handles every other bandwidth and the
// last columns of every matrix. The solve sweeps are unrolled likewise.
#include "vasculab/simulator/banded.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "vasculab/common/error.h"

namespace vasculab {
namespace {

// two doubles in one vector register (SSE2 on x86-64, NEON on arm64): a GCC/Clang vector extension
typedef double Pair __attribute__((vector_size(16)));

Pair load(const double* p) {
  Pair v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
void store(double* p, Pair v) { std::memcpy(p, &v, sizeof v); }
Pair both(double x) { return Pair{x, x}; }

// entries per column: bandwidth + 1 rounded up to even, so that every column starts on a pair
constexpr int stride_for(int bandwidth) { return (bandwidth + 2) & ~1; }

// a pivot below `floor`, or NaN, is raised to it and counted
inline double raised_pivot(double d, double floor, int& raised) {
  raised += !(d >= floor);
  return d > floor ? d : floor;
}

// pivots k0, k0 + 1, ..., n - 1 of a band stored by columns of `stride` entries
int factor_columns(double* band, double* inv_d, int n, int bw, int stride, int k0, double floor) {
  int raised = 0;
  for (int k = k0; k < n; ++k) {
    double* c = band + static_cast<size_t>(k) * stride;
    const double d = raised_pivot(c[0], floor, raised);
    const double inv = 1.0 / d;
    c[0] = d;
    inv_d[k] = inv;
    // column k + l loses L(k + l, k) times column k, rows k + l .. k + m
    const int m = std::min(bw, n - 1 - k);
    for (int l = 1; l <= m; ++l) {
      const double f = c[l] * inv;
      double* t = c + static_cast<size_t>(l) * stride;
      for (int e = 0; e <= m - l; ++e) t[e] -= c[l + e] * f;
    }
    for (int l = 1; l <= m; ++l) c[l] *= inv;
  }
  return raised;
}

// pivots 0, 1, ... two at a time while both windows lie inside the matrix; *k_end is the first
// pivot left to factor_columns. Same arithmetic as factor_columns, unrolled for bandwidth BW.
template <int BW>
inline __attribute__((always_inline)) int factor_pairs(double* band, double* inv_d, int n, double floor, int* k_end) {
  constexpr int S = stride_for(BW), P = S / 2;
  int raised = 0, k = 0;
  for (; k + 1 + BW < n; k += 2) {
    double* c = band + static_cast<size_t>(k) * S;
    // a: column k, b: column k + 1 after column k's update; a zero pair past each (rows below the band)
    Pair a[P + 1], b[P + 1];
#pragma GCC unroll 8
    for (int p = 0; p < P; ++p) a[p] = load(c + 2 * p);
    if (S > BW + 1) a[P - 1][1] = 0.0;  // the padding entry
    a[P] = Pair{0.0, 0.0};
    // entries m, m + 1 of a column held as pairs
    auto pair_a = [&](int m) { return m % 2 == 0 ? a[m / 2] : Pair{a[m / 2][1], a[m / 2 + 1][0]}; };
    auto pair_b = [&](int m) { return m % 2 == 0 ? b[m / 2] : Pair{b[m / 2][1], b[m / 2 + 1][0]}; };

    const double d0 = raised_pivot(a[0][0], floor, raised), inv0 = 1.0 / d0;
    Pair l0[P];  // L(k + e, k)
#pragma GCC unroll 8
    for (int p = 0; p < P; ++p) l0[p] = a[p] * inv0;
    const Pair f01 = both(l0[0][1]);
#pragma GCC unroll 8
    for (int p = 0; p < P; ++p) b[p] = load(c + S + 2 * p) - pair_a(2 * p + 1) * f01;
    if (S > BW + 1) b[P - 1][1] = 0.0;
    b[P] = Pair{0.0, 0.0};

    const double d1 = raised_pivot(b[0][0], floor, raised), inv1 = 1.0 / d1;
    Pair l1[P];  // L(k + 1 + e, k + 1)
#pragma GCC unroll 8
    for (int p = 0; p < P; ++p) l1[p] = b[p] * inv1;

    // column k + 1 + m loses L(k + 1 + m, k) column k, then L(k + 1 + m, k + 1) column k + 1, in rows
    // k + 1 + m .. k + 1 + BW (taken in pairs: a pair's second row past BW meets only zeros)
#pragma GCC unroll 16
    for (int m = 1; m <= BW; ++m) {
      double* t = c + static_cast<size_t>(1 + m) * S;
      const Pair f0 = both(1 + m <= BW ? l0[(1 + m) / 2][(1 + m) % 2] : 0.0);
      const Pair f1 = both(l1[m / 2][m % 2]);
#pragma GCC unroll 8
      for (int q = 0; 2 * q <= BW - m; ++q) {
        Pair x = load(t + 2 * q);
        if (1 + m + 2 * q <= BW) x -= pair_a(1 + m + 2 * q) * f0;
        x -= pair_b(m + 2 * q) * f1;
        store(t + 2 * q, x);
      }
    }
    l0[0][0] = d0;
    l1[0][0] = d1;
#pragma GCC unroll 8
    for (int p = 0; p < P; ++p) {
      store(c + 2 * p, l0[p]);
      store(c + S + 2 * p, l1[p]);
    }
    inv_d[k] = inv0;
    inv_d[k + 1] = inv1;
  }
  *k_end = k;
  return raised;
}

// the kernel in the build's instruction set (SSE2 on x86-64, NEON on arm64)
template <int BW>
int factor_pairs_portable(double* band, double* inv_d, int n, double floor, int* k_end) {
  return factor_pairs<BW>(band, inv_d, n, floor, k_end);
}

// the same kernel in AVX2's three-operand encoding where the CPU has it (chosen at run time; the
// build's flags stay baseline x86-64). AVX2 without FMA: no fused multiply-add, so the result
// is identical, bit for bit, to the portable kernel's.
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define VASCULAB_BANDED_AVX2 1
template <int BW>
__attribute__((target("avx2"))) int factor_pairs_avx2(double* band, double* inv_d, int n, double floor, int* k_end) {
  return factor_pairs<BW>(band, inv_d, n, floor, k_end);
}
bool cpu_has_avx2() {
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
}
#endif

// the fastest kernel for bandwidth BW allowed by `path` (1: portable, 2: AVX2 where available)
template <int BW>
int factor_kernel(int path, double* band, double* inv_d, int n, double floor, int* k_end) {
#ifdef VASCULAB_BANDED_AVX2
  if (path >= 2 && cpu_has_avx2()) return factor_pairs_avx2<BW>(band, inv_d, n, floor, k_end);
#endif
  (void)path;
  return factor_pairs_portable<BW>(band, inv_d, n, floor, k_end);
}

// L y = b in place, rows i0 .. i1 - 1 (row i of L runs along a diagonal of the column storage)
void forward_rows(const double* band, int bw, int stride, int i0, int i1, double* b) {
  for (int i = i0; i < i1; ++i) {
    double s = b[i];
    for (int k = std::max(0, i - bw); k < i; ++k) s -= band[static_cast<size_t>(k) * stride + (i - k)] * b[k];
    b[i] = s;
  }
}
// D z = y and L^T x = z in place, rows i0 down to i1 + 1 (column i of L is contiguous)
void backward_rows(const double* band, const double* inv_d, int n, int bw, int stride, int i0, int i1, double* b) {
  for (int i = i0; i > i1; --i) {
    const double* c = band + static_cast<size_t>(i) * stride;
    double s = b[i] * inv_d[i];
    // the newest x last: it ends the dependency chain
    for (int e = std::min(bw, n - 1 - i); e >= 1; --e) s -= c[e] * b[i + e];
    b[i] = s;
  }
}

// the same sweeps unrolled for bandwidth BW
template <int BW>
void solve_fixed(const double* band, const double* inv_d, int n, double* b) {
  constexpr int S = stride_for(BW);
  const int head = std::min(BW, n);
  forward_rows(band, BW, S, 0, head, b);
  for (int i = head; i < n; ++i) {
    const double* p = band + static_cast<size_t>(i) * S;  // L(i, i - m) = p[-m (S - 1)]
    double s = b[i];
#pragma GCC unroll 16
    for (int m = BW; m >= 1; --m) s -= p[-m * (S - 1)] * b[i - m];
    b[i] = s;
  }
  const int tail = std::max(n - 1 - BW, -1);
  backward_rows(band, inv_d, n, BW, S, n - 1, tail, b);
  for (int i = tail; i >= 0; --i) {
    const double* c = band + static_cast<size_t>(i) * S;
    double s = b[i] * inv_d[i];
#pragma GCC unroll 16
    for (int e = BW; e >= 1; --e) s -= c[e] * b[i + e];
    b[i] = s;
  }
}

}  // namespace

BandedLdlt::BandedLdlt(int n, int bandwidth) : n_(n), bw_(bandwidth), cap_(n), bw_cap_(bandwidth), stride_(0) {
  if (n < 1 || bandwidth < 0)
    throw InputError("banded matrix", "size " + std::to_string(n) + " and bandwidth " + std::to_string(bandwidth) +
                                          ": accepted size >= 1, bandwidth >= 0");
  bw_cap_ = std::min(bw_cap_, n_ - 1);
  bw_ = bw_cap_;
  stride_ = stride_for(bw_cap_);
  band_.assign(static_cast<size_t>(n_) * stride_, 0.0);
  inv_d_.assign(static_cast<size_t>(n_), 0.0);
}

void BandedLdlt::set_zero() {
  std::fill(band_.begin(), band_.begin() + static_cast<ptrdiff_t>(n_) * stride_, 0.0);
  factored_ = false;
}

void BandedLdlt::resize(int n) {
  VASCULAB_DEMAND(n >= 1 && n <= cap_, "banded matrix resized beyond its capacity");
  n_ = n;
  bw_ = std::min(bw_cap_, n_ - 1);
  stride_ = stride_for(bw_cap_);
  set_zero();
}

void BandedLdlt::resize(int n, int bandwidth) {
  VASCULAB_DEMAND(n >= 1 && n <= cap_, "banded matrix resized beyond its capacity");
  VASCULAB_DEMAND(bandwidth >= 0 && bandwidth <= bw_cap_, "banded matrix resized beyond its bandwidth");
  n_ = n;
  bw_ = std::min(bandwidth, n_ - 1);
  stride_ = stride_for(bw_);  // fits: n * stride_for(bw) <= capacity * stride_for(bw_cap)
  set_zero();
}

void BandedLdlt::outside_band() {
  demand_failed("j >= 0 && i < n_ && i - j <= bw_", __FILE__, __LINE__, "banded matrix entry outside the band");
}

double BandedLdlt::get(int i, int j) const {
  if (i < j) std::swap(i, j);
  if (j < 0 || i >= n_ || i - j > bw_) return 0.0;
  return at(i, i - j);
}

int BandedLdlt::factorize(double min_pivot_ratio) { return factorize_impl(min_pivot_ratio, 2); }

void BandedLdlt::solve(double* b) const { solve_impl(b, true); }

int BandedLdlt::factorize_impl(double min_pivot_ratio, int path) {
  VASCULAB_DEMAND(!factored_, "factorize called twice without set_zero");
  double largest = 0.0;
  for (int i = 0; i < n_; ++i) largest = std::max(largest, std::abs(at(i, 0)));
  const double floor = std::max(min_pivot_ratio * largest, 1e-300);
  // a kernel needs its own stride: a matrix built wider and resized keeps the wider one
  int k = 0, raised = 0;
  if (path > 0 && bw_ == 10 && stride_ == stride_for(10))
    raised = factor_kernel<10>(path, band_.data(), inv_d_.data(), n_, floor, &k);
  else if (path > 0 && bw_ == 11 && stride_ == stride_for(11))
    raised = factor_kernel<11>(path, band_.data(), inv_d_.data(), n_, floor, &k);
  else if (path > 0 && bw_ == 7 && stride_ == stride_for(7))
    raised = factor_kernel<7>(path, band_.data(), inv_d_.data(), n_, floor, &k);
  raised += factor_columns(band_.data(), inv_d_.data(), n_, bw_, stride_, k, floor);
  factored_ = true;
  return raised;
}

void BandedLdlt::solve_impl(double* b, bool kernels) const {
  VASCULAB_DEMAND(factored_, "solve called before factorize");
  if (kernels && bw_ == 10 && stride_ == stride_for(10)) return solve_fixed<10>(band_.data(), inv_d_.data(), n_, b);
  if (kernels && bw_ == 11 && stride_ == stride_for(11)) return solve_fixed<11>(band_.data(), inv_d_.data(), n_, b);
  if (kernels && bw_ == 7 && stride_ == stride_for(7)) return solve_fixed<7>(band_.data(), inv_d_.data(), n_, b);
  forward_rows(band_.data(), bw_, stride_, 0, n_, b);
  backward_rows(band_.data(), inv_d_.data(), n_, bw_, stride_, n_ - 1, -1, b);
}

}  // namespace vasculab
