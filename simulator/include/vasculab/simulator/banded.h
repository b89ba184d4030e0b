#pragma once
// Symmetric band matrices factorised as L D L^T in place: the linear solve inside every Newton
// iteration of a rod (each energy term couples only neighbouring nodes, so a rod's Hessian is
// banded). Storage and work are allocated once, by the constructor; factorize and solve allocate
// nothing, so they may run inside the real-time step. Stored by columns; bandwidths 7, 10 (a rod's
// Hessian) and 11 are factorised by kernels unrolled at compile time (in AVX2 where the CPU has it,
// chosen at run time), 12 to 48 (the coaxial pair's system) by left-looking kernels unrolled for
// each of them (4 rows per vector operation, AVX2 likewise), any other by a generic loop.
#include <cstddef>
#include <utility>
#include <vector>

namespace vasculab {

class BandedLdlt {
 public:
  /// An n x n symmetric matrix with `bandwidth` sub-diagonals (entry (i, j) is zero when
  /// |i - j| > bandwidth), all zero. Throws InputError("banded matrix") for n < 1 or bandwidth < 0.
  BandedLdlt(int n, int bandwidth);

  int size() const { return n_; }
  int bandwidth() const { return bw_; }
  /// The largest size resize() accepts: the n given to the constructor.
  int capacity() const { return cap_; }

  /// Makes the matrix n x n (1 <= n <= capacity(), checked: a broken invariant aborts), all zero,
  /// keeping the storage: a rod whose node count changes as it is inserted reuses one matrix.
  /// The bandwidth becomes min(constructor's bandwidth, n - 1). Allocates nothing.
  void resize(int n);
  /// As resize(n), with `bandwidth` sub-diagonals (0 <= bandwidth <= the constructor's, checked):
  /// a matrix whose band changes from one use to the next keeps one storage. Allocates nothing.
  void resize(int n, int bandwidth);

  /// Sets every entry to zero (and forgets the factorisation).
  void set_zero();
  /// Adds `v` to entries (i, j) and (j, i) (once when i == j). |i - j| must be <= bandwidth and
  /// both indices in 0..n-1 (checked: a broken invariant aborts). Inline: assembly calls it per entry.
  void add(int i, int j, double v) {
    if (i < j) std::swap(i, j);
    if (!(j >= 0 && i < n_ && i - j <= bw_)) outside_band();
    at(i, i - j) += v;
  }
  /// Adds a dense block's lower triangle at once: entry (base + r, base + c) += m[c * ld + r] for
  /// columns c0 <= c < c1 and rows c <= r < rows (m column-major, ld >= rows). The block must lie
  /// in the matrix and its lower triangle in the band (rows - 1 - c0 <= bandwidth; checked once:
  /// a broken invariant aborts). Equal to add per entry, faster; allocates nothing.
  void add_lower_block(int base, int rows, int c0, int c1, const double* m, int ld);
  /// Adds `scale` times the leading count x count part of `src` (as assembled) at rows and columns
  /// index[0..count): entry (index[u], index[v]) += scale src(u, v). `index` must increase
  /// strictly, lie in 0..n-1 and keep every mapped entry within this band (checked: a broken
  /// invariant aborts). Runs of consecutive indices are added as contiguous column pieces: a
  /// rod's Hessian goes into the coaxial pair's system this way. O(count * src bandwidth), allocates nothing.
  void add_mapped(const BandedLdlt& src, int count, const int* index, double scale);
  /// Multiplies every entry by `s` (before factorize). O(n * bandwidth), allocates nothing.
  void scale(double s);
  /// Becomes a copy of `other`'s matrix as assembled (size, bandwidth, entries), keeping this
  /// storage: `other` must fit this capacity and bandwidth (checked: a broken invariant aborts).
  /// Copies only the active columns (not the whole capacity as copy-assignment does); allocates nothing.
  void copy_from(const BandedLdlt& other);
  /// Entry (i, j) of the matrix as assembled (before factorize), 0 outside the band.
  /// Inline: the coaxial pair's assembly copies rods' matrices entry by entry.
  double get(int i, int j) const {
    if (i < j) std::swap(i, j);
    if (j < 0 || i >= n_ || i - j > bw_) return 0.0;
    return at(i, i - j);
  }

  /// Factorises in place as L D L^T (unit lower-triangular L within the band, diagonal D). A
  /// pivot below min_pivot_ratio times the largest diagonal entry (an indefinite or singular
  /// Hessian) is raised to that value, which turns the Newton step into a descent direction;
  /// returns how many pivots were raised (0 for a positive definite matrix). O(n * bandwidth^2).
  int factorize(double min_pivot_ratio = 1e-12);
  /// Solves A x = b in place (b becomes x) with the factorisation; `b` holds n values.
  /// O(n * bandwidth).
  void solve(double* b) const;

 private:
  friend struct BandedLdltTester;  // the tests run the generic loops against the fixed-bandwidth kernels
  // `path` for bandwidths 7, 10, 11 and 12..48: 0 the generic loop, 1 the compile-time kernel, 2
  // that kernel in AVX2 where the CPU has it (factorize's choice). The kernels do the loop's
  // operations in its order (equal to rounding, bit for bit with gcc on x86-64, up to the sign of
  // zero); AVX2 equals portable exactly. The wide bands' solve sums its backward sweep in another
  // order (equal to rounding; its AVX2 and portable sweeps equal exactly)
  int factorize_impl(double min_pivot_ratio, int path);
  [[noreturn]] static void outside_band();  // add's broken invariant: aborts
  void solve_impl(double* b, bool kernels) const;  // kernels: unrolled sweeps for 7, 10, 11 and 12..48
  double& at(int i, int d) { return band_[static_cast<size_t>(i - d) * stride_ + d]; }  // (i, i - d)
  double at(int i, int d) const { return band_[static_cast<size_t>(i - d) * stride_ + d]; }
  int n_, bw_, cap_, bw_cap_, stride_;
  // column j: entries (j, j), (j + 1, j), ..., (j + bw, j), then zero padding up to an even stride
  // (every column starts on a pair of doubles); after factorize: D(j), L(j + 1, j), ..., L(j + bw, j)
  std::vector<double> band_;
  std::vector<double> inv_d_;  // 1 / D
  // bandwidths 12..48: the unscaled columns L D of the last pivots (two windows of the band),
  // the left-looking kernels' scratch; empty below 12
  std::vector<double> work_;
  bool factored_ = false;
};

}  // namespace vasculab
