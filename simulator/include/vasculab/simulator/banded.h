#pragma once
// Symmetric band matrices factorised as L D L^T in place: the linear solve inside every Newton
// iteration of a rod (each energy term couples only neighbouring nodes, so a rod's Hessian is
// banded). Storage and work are allocated once, by the constructor; factorize and solve allocate
// nothing, so they may run inside the real-time step.
#include <cstddef>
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

  /// Sets every entry to zero (and forgets the factorisation).
  void set_zero();
  /// Adds `v` to entries (i, j) and (j, i) (once when i == j). |i - j| must be <= bandwidth and
  /// both indices in 0..n-1 (checked: a broken invariant aborts).
  void add(int i, int j, double v);
  /// Entry (i, j) of the matrix as assembled (before factorize), 0 outside the band.
  double get(int i, int j) const;

  /// Factorises in place as L D L^T (unit lower-triangular L within the band, diagonal D). A
  /// pivot below min_pivot_ratio times the largest diagonal entry (an indefinite or singular
  /// Hessian) is raised to that value, which turns the Newton step into a descent direction;
  /// returns how many pivots were raised (0 for a positive definite matrix). O(n * bandwidth^2).
  int factorize(double min_pivot_ratio = 1e-12);
  /// Solves A x = b in place (b becomes x) with the factorisation; `b` holds n values.
  /// O(n * bandwidth).
  void solve(double* b) const;

 private:
  double& at(int i, int d) { return band_[static_cast<size_t>(i) * stride_ + d]; }  // (i, i - d)
  double at(int i, int d) const { return band_[static_cast<size_t>(i) * stride_ + d]; }
  int n_, bw_, cap_, bw_cap_, stride_;
  std::vector<double> band_;  // row i: entries (i, i), (i, i-1), ..., (i, i-bw)
  std::vector<double> work_;   // one row of L D while factorising
  std::vector<double> inv_d_;  // 1 / D
  bool factored_ = false;
};

}  // namespace vasculab
