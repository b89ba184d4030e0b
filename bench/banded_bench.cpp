// The banded L D L^T a rod's Newton step solves: 512 nodes x (3 positions + 1 angle) = 2048
// unknowns, bandwidth 10 (a rod's Hessian) or 11, assembled, factorised and solved once per
// iteration; and the coaxial pair's system (both rods' unknowns interleaved), bandwidths about 15
// to 46. BM_BandedLdltRowwise is the row-by-row factorisation BandedLdlt used before its
// column kernels, kept here so that every run measures the old code beside the new.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "vasculab/simulator/banded.h"

namespace {

// the previous BandedLdlt::factorize and solve (left-looking, rows of L stored contiguously)
class RowwiseLdlt {
 public:
  RowwiseLdlt(int n, int bw) : n_(n), bw_(bw), band_(static_cast<size_t>(n) * (bw + 1)), work_(bw + 1), inv_d_(n) {}
  void add(int i, int j, double v) { at(std::max(i, j), std::abs(i - j)) += v; }
  int factorize(double min_pivot_ratio = 1e-12) {
    double largest = 0.0;
    for (int i = 0; i < n_; ++i) largest = std::max(largest, std::abs(at(i, 0)));
    const double floor = std::max(min_pivot_ratio * largest, 1e-300);
    int raised = 0;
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
    return raised;
  }
  void solve(double* b) const {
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

 private:
  double& at(int i, int d) { return band_[static_cast<size_t>(i) * (bw_ + 1) + d]; }
  double at(int i, int d) const { return band_[static_cast<size_t>(i) * (bw_ + 1) + d]; }
  int n_, bw_;
  std::vector<double> band_, work_, inv_d_;
};

// diagonally dominant, so positive definite: nothing is raised
double entry(int i, int j, int bw) { return i == j ? 4.0 * (bw + 1) : -1.0 / (1 + i - j); }

void BM_BandedLdltRodSized(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0)), bw = static_cast<int>(state.range(1));
  vasculab::BandedLdlt a(n, bw);
  std::vector<double> b(static_cast<size_t>(n), 1.0);
  for (auto _ : state) {
    a.set_zero();
    for (int i = 0; i < n; ++i)
      for (int j = std::max(0, i - bw); j <= i; ++j) a.add(i, j, entry(i, j, bw));
    benchmark::DoNotOptimize(a.factorize());
    a.solve(b.data());
    benchmark::DoNotOptimize(b.data());
  }
  state.counters["unknowns"] = n;
}
// the factorisation and solve alone (the band copied in, not assembled)
template <class Ldlt>
void factor_solve(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0)), bw = static_cast<int>(state.range(1));
  Ldlt a(n, bw);
  for (int i = 0; i < n; ++i)
    for (int j = std::max(0, i - bw); j <= i; ++j) a.add(i, j, entry(i, j, bw));
  const Ldlt assembled = a;
  std::vector<double> b(static_cast<size_t>(n), 1.0);
  for (auto _ : state) {
    a = assembled;
    benchmark::DoNotOptimize(a.factorize());
    a.solve(b.data());
    benchmark::DoNotOptimize(b.data());
  }
}
void BM_BandedLdltFactorSolve(benchmark::State& state) { factor_solve<vasculab::BandedLdlt>(state); }
void BM_BandedLdltRowwise(benchmark::State& state) { factor_solve<RowwiseLdlt>(state); }
// the solve alone (a chord step reuses the factorisation)
void BM_BandedLdltSolve(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0)), bw = static_cast<int>(state.range(1));
  vasculab::BandedLdlt a(n, bw);
  for (int i = 0; i < n; ++i)
    for (int j = std::max(0, i - bw); j <= i; ++j) a.add(i, j, entry(i, j, bw));
  a.factorize();
  std::vector<double> b(static_cast<size_t>(n), 1.0);
  for (auto _ : state) {
    a.solve(b.data());
    benchmark::DoNotOptimize(b.data());
  }
}
// bandwidth 9 takes the generic loop (no compile-time kernel); 15, 22 and 26 the coaxial pair's
// in the bench, 38 to 46 in the phantom-renal session (a fine cut over a coarse one); 49 is past
// the kernels (12..48): the generic loop beside 46
BENCHMARK(BM_BandedLdltFactorSolve)
    ->Args({2048, 10})
    ->Args({2048, 11})
    ->Args({2048, 9})
    ->Args({2048, 15})
    ->Args({2048, 22})
    ->Args({2048, 26})
    ->Args({2048, 46})
    ->Args({2048, 49})
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_BandedLdltSolve)->Args({2048, 10})->Args({2048, 15})->Args({2048, 22})->Args({2048, 26})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_BandedLdltRowwise)
    ->Args({2048, 10})
    ->Args({2048, 11})
    ->Args({2048, 9})
    ->Args({2048, 22})
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_BandedLdltRodSized)->Args({2048, 10})->Args({2048, 11})->Args({1024, 11})->Unit(benchmark::kMicrosecond);

}  // namespace
