// L D L^T of a symmetric band matrix, row by row (the band of L is the band of A).
#include "vasculab/simulator/banded.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "vasculab/common/error.h"

namespace vasculab {

BandedLdlt::BandedLdlt(int n, int bandwidth) : n_(n), bw_(bandwidth), cap_(n), bw_cap_(bandwidth), stride_(0) {
  if (n < 1 || bandwidth < 0)
    throw InputError("banded matrix", "size " + std::to_string(n) + " and bandwidth " + std::to_string(bandwidth) +
                                          ": accepted size >= 1, bandwidth >= 0");
  bw_cap_ = std::min(bw_cap_, n_ - 1);
  bw_ = bw_cap_;
  stride_ = bw_cap_ + 1;
  band_.assign(static_cast<size_t>(n_) * stride_, 0.0);
  work_.assign(static_cast<size_t>(bw_) + 1, 0.0);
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
  set_zero();
}

void BandedLdlt::add(int i, int j, double v) {
  if (i < j) std::swap(i, j);
  VASCULAB_DEMAND(j >= 0 && i < n_ && i - j <= bw_, "banded matrix entry outside the band");
  at(i, i - j) += v;
}

double BandedLdlt::get(int i, int j) const {
  if (i < j) std::swap(i, j);
  if (j < 0 || i >= n_ || i - j > bw_) return 0.0;
  return at(i, i - j);
}

int BandedLdlt::factorize(double min_pivot_ratio) {
  VASCULAB_DEMAND(!factored_, "factorize called twice without set_zero");
  double largest = 0.0;
  for (int i = 0; i < n_; ++i) largest = std::max(largest, std::abs(at(i, 0)));
  const double floor = std::max(min_pivot_ratio * largest, 1e-300);
  int raised = 0;
  // row i: with v_k = L(i, k) D(k) (kept in work_ as it is found),
  // L(i, j) D(j) = A(i, j) - sum_{k<j} v_k L(j, k), then D(i) = A(i, i) - sum_k v_k L(i, k)
  double* v = work_.data();
  for (int i = 0; i < n_; ++i) {
    const int j0 = std::max(0, i - bw_);
    for (int j = j0; j < i; ++j) {
      double s = at(i, i - j);
      for (int k = std::max(j0, j - bw_); k < j; ++k) s -= v[k - j0] * at(j, j - k);
      v[j - j0] = s;
      at(i, i - j) = s * inv_d_[j];
    }
    double d = at(i, 0);
    for (int k = j0; k < i; ++k) d -= v[k - j0] * at(i, i - k);
    if (!(d >= floor)) {
      d = floor;
      ++raised;
    }
    at(i, 0) = d;
    inv_d_[i] = 1.0 / d;
  }
  factored_ = true;
  return raised;
}

void BandedLdlt::solve(double* b) const {
  VASCULAB_DEMAND(factored_, "solve called before factorize");
  // L y = b, D z = y, L^T x = z
  for (int i = 0; i < n_; ++i) {
    double s = b[i];
    for (int k = std::max(0, i - bw_); k < i; ++k) s -= at(i, i - k) * b[k];
    b[i] = s;
  }
  for (int i = 0; i < n_; ++i) b[i] *= inv_d_[i];
  for (int i = n_ - 1; i >= 0; --i) {
    double s = b[i];
    for (int k = i + 1; k <= std::min(n_ - 1, i + bw_); ++k) s -= at(k, k - i) * b[k];
    b[i] = s;
  }
}

}  // namespace vasculab
