// L D L^T of a symmetric band matrix, right-looking: each pivot's column, scaled, updates the
// window of columns below it. The band is stored by columns, so every update reads and writes
// contiguous memory. Bandwidths 7, 10 and 11 run a kernel unrolled at compile time that takes two
// pivots per pass over pairs of doubles (in AVX2 encoding where the CPU has it); it does the same
// operations, in the same order, as the generic loop, which handles every other bandwidth and the
// last columns of those matrices. Bandwidths 12 to 48 (the coaxial pair's system, up to its
// default limit) run a left-looking kernel per bandwidth, 4 rows per vector operation, again in
// the generic loop's order. The solve sweeps are unrolled likewise.
#include "vasculab/simulator/banded.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <string>
#include <utility>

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

// entries per column: bandwidth + 1 rounded up to even, so that every column starts on a pair;
// from kWideMin up, bandwidth + 4 rounded up to a multiple of 4: at least 3 zero entries below
// each column, so that the wide kernels read whole groups of 4 past a column's end
constexpr int kWideMin = 12, kWideMax = 48;  // bandwidths of the wide kernels (48: the coaxial default limit)
constexpr int stride_for(int bandwidth) { return bandwidth < kWideMin ? (bandwidth + 2) & ~1 : (bandwidth + 7) & ~3; }
// columns of unscaled pivots the wide kernels keep (two windows of the bandwidth)
constexpr int wide_work_for(int bandwidth) {
  return bandwidth < kWideMin ? 0 : 2 * std::min(bandwidth, kWideMax) * stride_for(std::min(bandwidth, kWideMax));
}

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

// wide bands (kWideMin..kWideMax), left-looking: column j is formed at once from the BW columns
// before it, in registers, then scaled and stored. Column j loses L(j, k) times the unscaled
// column k (U = L D, kept in `work`) for k = j - BW .. j - 1 in that order: the right-looking
// loop's operations in its order, so the factors equal factor_columns' (up to the sign of zero).
// `work` holds U of columns j - BW .. j - 1 in slots p - BW .. p - 1 of 2 BW slots (stride S); a
// full window is moved back to the front.

// columns 0 .. j1 - 1 (j1 <= BW) by scalar loops, their U into work slots 0 .. j1 - 1
int wide_head(double* band, double* inv_d, double* work, int bw, int stride, int j1, double floor) {
  int raised = 0;
  double acc[kWideMax + 1] = {};  // (zeroed: GCC cannot see that bw >= 0 fills acc[0])
  for (int j = 0; j < j1; ++j) {
    double* c = band + static_cast<size_t>(j) * stride;
    for (int e = 0; e <= bw; ++e) acc[e] = c[e];
    for (int k = 0; k < j; ++k) {
      const int dk = j - k;
      const double f = band[static_cast<size_t>(k) * stride + dk];
      const double* u = work + static_cast<size_t>(k) * stride + dk;
      for (int e = 0; e <= bw - dk; ++e) acc[e] -= u[e] * f;
    }
    const double d = raised_pivot(acc[0], floor, raised), inv = 1.0 / d;
    double* w = work + static_cast<size_t>(j) * stride;
    for (int e = 0; e <= bw; ++e) w[e] = acc[e];
    for (int e = bw + 1; e < stride; ++e) w[e] = 0.0;  // the padding the kernel reads
    c[0] = d;
    for (int e = 1; e <= bw; ++e) c[e] = acc[e] * inv;
    inv_d[j] = inv;
  }
  return raised;
}

// four doubles in one vector (one AVX register, or two SSE2 ones in the baseline build)
typedef double Quad __attribute__((vector_size(32)));
typedef long long Lanes __attribute__((vector_size(32)));  // a shuffle's lane indices
// (by reference: a function returning a 32-byte vector would change the baseline build's ABI)
inline __attribute__((always_inline)) void load4(Quad& v, const double* p) { std::memcpy(&v, p, sizeof v); }

// columns BW .. n - 1 (after wide_head), unrolled for bandwidth BW: 4 rows per vector operation;
// a column's last group reads zeros below it (the stride's padding), which add nothing
template <int BW>
inline __attribute__((always_inline)) int wide_body(double* band, double* inv_d, double* work, int n, double floor) {
  constexpr int S = stride_for(BW), Q = (BW + 4) / 4;  // groups of 4 rows per column
  int raised = 0, p = BW;
  Quad prev[Q];  // U of column j - 1 (rows past BW zero)
#pragma GCC unroll 16
  for (int q = 0; q < Q; ++q) load4(prev[q], work + (p - 1) * S + 4 * q);
  for (int j = BW; j < n; ++j) {
    double* c = band + static_cast<size_t>(j) * S;
    Quad acc[Q];
#pragma GCC unroll 16
    for (int q = 0; q < Q; ++q) load4(acc[q], c + 4 * q);
#pragma GCC unroll 64
    for (int dk = BW; dk >= 2; --dk) {
      const double l = c[-dk * S + dk];  // L(j, j - dk)
      const Quad f = {l, l, l, l};
      const double* u = work + (p - dk) * S + dk;
#pragma GCC unroll 16
      for (int q = 0; 4 * q <= BW - dk; ++q) {
        Quad x;
        load4(x, u + 4 * q);
        acc[q] -= x * f;
      }
    }
    // the previous column's U, rows 1 .. BW, from registers: read back from memory at once, it
    // would wait for its stores (a load spanning two of them is not forwarded)
    {
      const double l = c[-S + 1];
      const Quad f = {l, l, l, l};
#pragma GCC unroll 16
      for (int q = 0; 4 * q <= BW - 1; ++q) {
        const Quad next = q + 1 < Q ? prev[q + 1] : Quad{0.0, 0.0, 0.0, 0.0};
        acc[q] -= __builtin_shuffle(prev[q], next, Lanes{1, 2, 3, 4}) * f;
      }
    }
    const double d = raised_pivot(acc[0][0], floor, raised), inv = 1.0 / d;
    // U into the work slot and L into the band, whole groups: rows past BW hold zero times the
    // padding (zero), so the padding stays zero
    double* w = work + p * S;
    const Quad vinv = {inv, inv, inv, inv};
#pragma GCC unroll 16
    for (int q = 0; q < Q; ++q) {
      const Quad l = acc[q] * vinv;
      std::memcpy(w + 4 * q, &acc[q], sizeof l);
      std::memcpy(c + 4 * q, &l, sizeof l);
    }
    c[0] = d;  // after the vector store (a lane set in a register would pass through memory)
    inv_d[j] = inv;
#pragma GCC unroll 16
    for (int q = 0; q < Q; ++q) prev[q] = acc[q];
    if (++p == 2 * BW) {
      std::memcpy(work, work + BW * S, sizeof(double) * BW * S);
      p = BW;
    }
  }
  return raised;
}

template <int BW>
int wide_portable(double* band, double* inv_d, double* work, int n, double floor) {
  return wide_body<BW>(band, inv_d, work, n, floor);
}
#ifdef VASCULAB_BANDED_AVX2
template <int BW>
__attribute__((target("avx2"))) int wide_avx2(double* band, double* inv_d, double* work, int n, double floor) {
  return wide_body<BW>(band, inv_d, work, n, floor);
}
#endif

using WideFn = int (*)(double*, double*, double*, int, double);
// the kernels of bandwidths kWideMin..kWideMax, portable ([0]) and AVX2 ([1], null without it)
struct WideTable {
  WideFn fn[2][kWideMax - kWideMin + 1];
};
template <int... I>
constexpr WideTable make_wide_table(std::integer_sequence<int, I...>) {
#ifdef VASCULAB_BANDED_AVX2
  return WideTable{{{&wide_portable<kWideMin + I>...}, {&wide_avx2<kWideMin + I>...}}};
#else
  return WideTable{{{&wide_portable<kWideMin + I>...}, {((void)I, nullptr)...}}};
#endif
}
constexpr WideTable kWide = make_wide_table(std::make_integer_sequence<int, kWideMax - kWideMin + 1>{});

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

// the sweeps for wide bands (kWideMin..kWideMax), 4 rows per vector operation. L y = b by columns
// in groups of 4: the group's own rows by scalars, then its 4 columns times y taken from the rows
// below in aligned groups of 4 (each row still loses the columns in increasing order: the
// generic sweep's operations); the last rows column by column. D z = y and L^T x = z by rows,
// the 4 newest x in registers and the rest as a vector dot product (a load of the newest would
// wait for their stores), the last rows by backward_rows.
template <int BW>
inline __attribute__((always_inline)) void wide_solve_body(const double* band, const double* inv_d, int n, double* b) {
  constexpr int S = stride_for(BW), G = (BW + 3) / 4;  // groups of 4 rows below a group of columns
  int k = 0;
  for (; k + 4 + 4 * G <= n; k += 4) {
    const double *c0 = band + static_cast<size_t>(k) * S, *c1 = c0 + S, *c2 = c1 + S, *c3 = c2 + S;
    const double y0 = b[k];
    const double y1 = b[k + 1] - c0[1] * y0;
    const double y2 = (b[k + 2] - c0[2] * y0) - c1[1] * y1;
    const double y3 = ((b[k + 3] - c0[3] * y0) - c1[2] * y1) - c2[1] * y2;
    b[k + 1] = y1;
    b[k + 2] = y2;
    b[k + 3] = y3;
    const Quad f0 = {y0, y0, y0, y0}, f1 = {y1, y1, y1, y1}, f2 = {y2, y2, y2, y2}, f3 = {y3, y3, y3, y3};
#pragma GCC unroll 16
    for (int r = 0; r < G; ++r) {
      // rows k + 4 + 4 r ..: entries 4 + 4 r - c of column k + c (none where that passes BW)
      double* t = b + k + 4 + 4 * r;
      Quad x, l;
      load4(x, t);
      if (4 + 4 * r <= BW) load4(l, c0 + 4 + 4 * r), x -= l * f0;
      if (3 + 4 * r <= BW) load4(l, c1 + 3 + 4 * r), x -= l * f1;
      if (2 + 4 * r <= BW) load4(l, c2 + 2 + 4 * r), x -= l * f2;
      if (1 + 4 * r <= BW) load4(l, c3 + 1 + 4 * r), x -= l * f3;
      std::memcpy(t, &x, sizeof x);
    }
  }
  for (; k < n; ++k) {
    const double* c = band + static_cast<size_t>(k) * S;
    const double y = b[k];
    for (int e = 1; e <= std::min(BW, n - 1 - k); ++e) b[k + e] -= c[e] * y;
  }
  // rows i with i + BW + 3 < n by the kernel, the others first by backward_rows
  const int top = std::max(n - 1 - (BW + 3), -1);
  backward_rows(band, inv_d, n, BW, S, n - 1, top, b);
  if (top < 0) return;
  constexpr int V = (BW - 4 + 3) / 4;  // groups of entries 5, 6, ... of a column
  double x1 = b[top + 1], x2 = b[top + 2], x3 = b[top + 3], x4 = b[top + 4];  // x_{i+1} .. x_{i+4}
  for (int i = top; i >= 0; --i) {
    const double* c = band + static_cast<size_t>(i) * S;
    Quad acc = {0.0, 0.0, 0.0, 0.0};
#pragma GCC unroll 16
    for (int v = 0; v < V; ++v) {
      Quad l, x;
      load4(l, c + 5 + 4 * v);
      load4(x, b + i + 5 + 4 * v);
      acc += l * x;
    }
    const double s = b[i] * inv_d[i] - ((acc[0] + acc[1]) + (acc[2] + acc[3])) - c[4] * x4 - c[3] * x3 - c[2] * x2 - c[1] * x1;
    b[i] = s;
    x4 = x3;
    x3 = x2;
    x2 = x1;
    x1 = s;
  }
}

template <int BW>
void wide_solve_portable(const double* band, const double* inv_d, int n, double* b) {
  wide_solve_body<BW>(band, inv_d, n, b);
}
#ifdef VASCULAB_BANDED_AVX2
template <int BW>
__attribute__((target("avx2"))) void wide_solve_avx2(const double* band, const double* inv_d, int n, double* b) {
  wide_solve_body<BW>(band, inv_d, n, b);
}
#endif

using SolveFn = void (*)(const double*, const double*, int, double*);
// the sweeps of bandwidths kWideMin..kWideMax, portable ([0]) and AVX2 ([1], null without it)
struct WideSolveTable {
  SolveFn fn[2][kWideMax - kWideMin + 1];
};
template <int... I>
constexpr WideSolveTable make_solve_table(std::integer_sequence<int, I...>) {
#ifdef VASCULAB_BANDED_AVX2
  return WideSolveTable{{{&wide_solve_portable<kWideMin + I>...}, {&wide_solve_avx2<kWideMin + I>...}}};
#else
  return WideSolveTable{{{&wide_solve_portable<kWideMin + I>...}, {((void)I, nullptr)...}}};
#endif
}
constexpr WideSolveTable kWideSolve = make_solve_table(std::make_integer_sequence<int, kWideMax - kWideMin + 1>{});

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
  work_.assign(static_cast<size_t>(wide_work_for(bw_cap_)), 0.0);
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

void BandedLdlt::add_lower_block(int base, int rows, int c0, int c1, const double* m, int ld) {
  if (c0 >= c1) return;
  if (!(base >= 0 && c0 >= 0 && c1 <= rows && rows <= ld && base + rows <= n_ && rows - 1 - c0 <= bw_)) outside_band();
  for (int c = c0; c < c1; ++c) {
    double* col = &at(base + c, 0);  // rows base + c .. of column base + c, contiguous
    const double* src = m + static_cast<size_t>(c) * ld;
    for (int r = c; r < rows; ++r) col[r - c] += src[r];
  }
}

void BandedLdlt::add_mapped(const BandedLdlt& src, int count, const int* index, double scale) {
  VASCULAB_DEMAND(count >= 0 && count <= src.n_, "banded add_mapped: count beyond the source's size");
  for (int u = 0; u < count; ++u) {
    const int gu = index[u];
    const int last = std::min(u + src.bw_, count - 1);
    const double* col = src.band_.data() + static_cast<size_t>(u) * src.stride_;  // rows u .. u + bw of column u
    // runs of consecutive target rows: contiguous in the target's column gu
    for (int r = u; r <= last;) {
      int e = r;
      while (e < last && index[e + 1] == index[e] + 1) ++e;
      const int d0 = index[r] - gu, d1 = index[e] - gu;
      if (!(gu >= 0 && index[e] < n_ && d0 >= 0 && d1 <= bw_ && (r == u) == (d0 == 0))) outside_band();
      double* t = &band_[static_cast<size_t>(gu) * stride_ + d0];
      const double* s = col + (r - u);
      for (int k = 0; k <= e - r; ++k) t[k] += scale * s[k];
      r = e + 1;
    }
  }
}

void BandedLdlt::scale(double s) {
  for (int j = 0; j < n_; ++j) {
    double* c = &band_[static_cast<size_t>(j) * stride_];
    for (int d = 0; d <= bw_; ++d) c[d] *= s;
  }
}

void BandedLdlt::copy_from(const BandedLdlt& other) {
  VASCULAB_DEMAND(other.n_ <= cap_ && other.bw_ <= bw_cap_, "banded copy_from beyond this capacity");
  n_ = other.n_;
  bw_ = other.bw_;
  stride_ = other.stride_;
  VASCULAB_DEMAND(static_cast<size_t>(n_) * stride_ <= band_.size(), "banded copy_from beyond this storage");
  std::copy(other.band_.begin(), other.band_.begin() + static_cast<ptrdiff_t>(n_) * stride_, band_.begin());
  factored_ = false;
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
  else if (path > 0 && bw_ >= kWideMin && bw_ <= kWideMax && stride_ == stride_for(bw_)) {
    // left-looking: every column, the first bw by scalar loops; the scratch zeroed, as rows past
    // a column's end are read as zeros (a previous use may have left another stride's values)
    std::fill(work_.begin(), work_.begin() + static_cast<ptrdiff_t>(2 * bw_ * stride_), 0.0);
    raised = wide_head(band_.data(), inv_d_.data(), work_.data(), bw_, stride_, bw_, floor);
    WideFn fn = kWide.fn[0][bw_ - kWideMin];
#ifdef VASCULAB_BANDED_AVX2
    if (path >= 2 && cpu_has_avx2()) fn = kWide.fn[1][bw_ - kWideMin];
#endif
    raised += fn(band_.data(), inv_d_.data(), work_.data(), n_, floor);
    k = n_;
  }
  raised += factor_columns(band_.data(), inv_d_.data(), n_, bw_, stride_, k, floor);
  factored_ = true;
  return raised;
}

void BandedLdlt::solve_impl(double* b, bool kernels) const {
  VASCULAB_DEMAND(factored_, "solve called before factorize");
  if (kernels && bw_ == 10 && stride_ == stride_for(10)) return solve_fixed<10>(band_.data(), inv_d_.data(), n_, b);
  if (kernels && bw_ == 11 && stride_ == stride_for(11)) return solve_fixed<11>(band_.data(), inv_d_.data(), n_, b);
  if (kernels && bw_ == 7 && stride_ == stride_for(7)) return solve_fixed<7>(band_.data(), inv_d_.data(), n_, b);
  if (kernels && bw_ >= kWideMin && bw_ <= kWideMax && stride_ == stride_for(bw_)) {
    SolveFn fn = kWideSolve.fn[0][bw_ - kWideMin];
#ifdef VASCULAB_BANDED_AVX2
    if (cpu_has_avx2()) fn = kWideSolve.fn[1][bw_ - kWideMin];
#endif
    return fn(band_.data(), inv_d_.data(), n_, b);
  }
  forward_rows(band_.data(), bw_, stride_, 0, n_, b);
  backward_rows(band_.data(), inv_d_.data(), n_, bw_, stride_, n_ - 1, -1, b);
}

}  // namespace vasculab
