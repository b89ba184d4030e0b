// BandedLdlt (banded.cpp) against Eigen's dense LDL^T on random band matrices of many bandwidths,
// resize to smaller sizes and back, the pivot floor on indefinite matrices built with known
// negative pivots (the count and the raised matrix are known exactly), the compile-time kernels
// (bandwidths 7, 10, 11 and 12..48) against the generic loop, a band narrowed by resize, and its
// refusals and broken invariants.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "expect_input_error.h"
#include "vasculab/common/error.h"
#include "vasculab/simulator/banded.h"

namespace vasculab {

// reaches the generic loops and the portable kernel, which factorize() and solve() bypass for
// bandwidths 7, 10, 11 and 12..48
struct BandedLdltTester {
  // path 0: generic loop, 1: portable kernel, 2: AVX2 kernel where the CPU has it
  static int factorize(BandedLdlt& a, double ratio, int path) { return a.factorize_impl(ratio, path); }
  static void solve(const BandedLdlt& a, double* b, bool kernels) { a.solve_impl(b, kernels); }
};

namespace {

// fills `a` (already sized, all zero) with `dense`'s band
void fill(BandedLdlt& a, const Eigen::MatrixXd& dense) {
  for (int i = 0; i < a.size(); ++i)
    for (int j = std::max(0, i - a.bandwidth()); j <= i; ++j) a.add(i, j, dense(i, j));
}

// R R^T for a random lower band matrix R of bandwidth bw with diagonal entries in 1..2: symmetric
// positive definite, bandwidth bw, not diagonally dominant
Eigen::MatrixXd random_spd(std::mt19937& rng, int n, int bw) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::MatrixXd r = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = std::max(0, i - bw); j <= i; ++j) r(i, j) = i == j ? 1.5 + 0.5 * u(rng) : u(rng);
  return r * r.transpose();
}

// L D L^T for a random unit lower band L of bandwidth bw and D in 1..2, except that every
// `every`-th pivot (from `first`) is D = -1 with L's column below it zero: symmetric indefinite,
// bandwidth bw, those pivots negative in any L D L^T without pivoting. `negative` lists them.
Eigen::MatrixXd random_indefinite(std::mt19937& rng, int n, int bw, int first, int every, std::vector<int>* negative) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::MatrixXd l = Eigen::MatrixXd::Identity(n, n);
  Eigen::VectorXd d(n);
  negative->clear();
  for (int j = 0; j < n; ++j) {
    const bool neg = j >= first && (j - first) % every == 0;
    d[j] = neg ? -1.0 : 1.5 + 0.5 * u(rng);
    if (neg) negative->push_back(j);
    for (int i = j + 1; i <= std::min(n - 1, j + bw); ++i) l(i, j) = neg ? 0.0 : u(rng);
  }
  return l * d.asDiagonal() * l.transpose();
}

// as random_spd with R's off-diagonal entries scaled by 1 / sqrt(bw): wide bands of long
// matrices stay well conditioned (random_spd's condition number grows with both)
Eigen::MatrixXd random_spd_wide(std::mt19937& rng, int n, int bw) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double s = 1.0 / std::sqrt(std::max(bw, 1));
  Eigen::MatrixXd r = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = std::max(0, i - bw); j <= i; ++j) r(i, j) = i == j ? 1.5 + 0.5 * u(rng) : s * u(rng);
  return r * r.transpose();
}

Eigen::VectorXd random_vector(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::VectorXd v(n);
  for (int i = 0; i < n; ++i) v[i] = u(rng);
  return v;
}

// factorises `a` (assembled from `dense`) and solves for b: no raised pivot, the solution equal to
// Eigen's dense LDL^T one and satisfying the system
void expect_solves_like_dense(BandedLdlt& a, const Eigen::MatrixXd& dense, const Eigen::VectorXd& b, int bw) {
  const int n = static_cast<int>(b.size());
  Eigen::VectorXd x = b;
  EXPECT_EQ(a.factorize(), 0);
  a.solve(x.data());
  const Eigen::VectorXd ref = dense.ldlt().solve(b);
  EXPECT_LT((x - ref).norm(), 1e-10 * ref.norm()) << "n " << n << " bandwidth " << bw;
  EXPECT_LT((dense * x - b).norm(), 1e-11 * b.norm()) << "n " << n << " bandwidth " << bw;
}

TEST(BandedLdlt, SolvesLikeADenseFactorisation) {
  std::mt19937 rng(7);
  for (int n : {1, 2, 5, 12, 13, 24, 61}) {
    for (int bw : {0, 1, 3, 7, 9, 10, 11, n - 1}) {
      if (bw < 0 || bw > n - 1) continue;
      BandedLdlt a(n, bw);
      ASSERT_EQ(a.bandwidth(), bw);
      const Eigen::MatrixXd dense = random_spd(rng, n, bw);
      fill(a, dense);
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) ASSERT_EQ(a.get(i, j), std::abs(i - j) <= bw ? dense(i, j) : 0.0);
      expect_solves_like_dense(a, dense, random_vector(rng, n), bw);
    }
  }
}

TEST(BandedLdlt, SolvesWideBandsLikeADenseFactorisation) {
  // the coaxial pair's bandwidths (left-looking kernels for 12..48, the generic loop beyond)
  std::mt19937 rng(19);
  for (int bw : {12, 15, 22, 26, 32, 40, 46, 48, 56}) {
    for (int n : {bw + 1, bw + 2, 2 * bw + 3, 61, 100, 257}) {
      BandedLdlt a(n, bw);
      ASSERT_EQ(a.bandwidth(), bw);
      const Eigen::MatrixXd dense = random_spd_wide(rng, n, bw);
      fill(a, dense);
      for (int i = 0; i < n; ++i)  // the lower triangle (the product is symmetric to rounding)
        for (int j = 0; j <= i; ++j) ASSERT_EQ(a.get(i, j), i - j <= bw ? dense(i, j) : 0.0);
      expect_solves_like_dense(a, dense, random_vector(rng, n), bw);
    }
  }
}

TEST(BandedLdlt, ResizesToSmallerSizesAndBack) {
  std::mt19937 rng(11);
  BandedLdlt a(64, 10);
  EXPECT_EQ(a.capacity(), 64);
  // below, at and above the sizes where the bandwidth-10 kernel starts to run
  for (int n : {64, 5, 11, 12, 13, 1, 40, 64}) {
    a.resize(n);
    const int bw = std::min(10, n - 1);
    ASSERT_EQ(a.size(), n);
    ASSERT_EQ(a.bandwidth(), bw);
    ASSERT_EQ(a.capacity(), 64);
    // resize forgets the previous matrix and its factorisation
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) ASSERT_EQ(a.get(i, j), 0.0) << "n " << n;
    const Eigen::MatrixXd dense = random_spd(rng, n, bw);
    fill(a, dense);
    const Eigen::VectorXd b = random_vector(rng, n);
    Eigen::VectorXd x = b;
    EXPECT_EQ(a.factorize(), 0);
    a.solve(x.data());
    EXPECT_LT((dense * x - b).norm(), 1e-11 * b.norm()) << "n " << n;
  }
}

TEST(BandedLdlt, ResizesToANarrowerBandAfterAWiderOne) {
  // the coaxial pair's system: one storage, a band that changes from one use to the next
  std::mt19937 rng(17);
  BandedLdlt a(160, 48);
  for (int bw : {48, 26, 22, 30, 15, 12, 11, 10, 7, 26, 3, 22}) {
    for (int n : {160, 97, bw + 1}) {
      a.resize(n, bw);
      ASSERT_EQ(a.size(), n);
      ASSERT_EQ(a.bandwidth(), bw);
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) ASSERT_EQ(a.get(i, j), 0.0) << "n " << n << " bandwidth " << bw;
      const Eigen::MatrixXd dense = random_spd_wide(rng, n, bw);
      fill(a, dense);
      expect_solves_like_dense(a, dense, random_vector(rng, n), bw);
    }
  }
}

TEST(BandedLdlt, SetZeroForgetsTheMatrixAndTheFactorisation) {
  std::mt19937 rng(5);
  BandedLdlt a(30, 10);
  fill(a, random_spd(rng, 30, 10));
  a.factorize();
  a.set_zero();
  for (int i = 0; i < 30; ++i)
    for (int j = 0; j < 30; ++j) ASSERT_EQ(a.get(i, j), 0.0);
  const Eigen::MatrixXd dense = random_spd(rng, 30, 10);
  fill(a, dense);
  const Eigen::VectorXd b = random_vector(rng, 30);
  Eigen::VectorXd x = b;
  EXPECT_EQ(a.factorize(), 0);
  a.solve(x.data());
  EXPECT_LT((dense * x - b).norm(), 1e-11 * b.norm());
}

TEST(BandedLdlt, IndefinitePivotsAreRaisedToADescentDirection) {
  // diag(2, -1, 3): the negative pivot is raised, so the "Newton step" -A^-1 g still descends
  BandedLdlt a(3, 1);
  a.add(0, 0, 2.0);
  a.add(1, 1, -1.0);
  a.add(2, 2, 3.0);
  EXPECT_EQ(a.factorize(1e-3), 1);
  double g[3] = {1.0, 1.0, 1.0};
  a.solve(g);
  EXPECT_NEAR(g[0], 0.5, 1e-15);
  EXPECT_NEAR(g[1], 1.0 / 3e-3, 1e-9);  // 1 / (1e-3 * 3)
  EXPECT_NEAR(g[2], 1.0 / 3.0, 1e-15);
}

TEST(BandedLdlt, RaisesTheNegativePivotsOfAnIndefiniteMatrix) {
  std::mt19937 rng(3);
  const double ratio = 1e-3;
  for (int bw : {1, 6, 7, 10, 11, 15, 22, 26}) {
    const int n = 61;
    std::vector<int> negative;
    const Eigen::MatrixXd dense = random_indefinite(rng, n, bw, 2, 9, &negative);
    BandedLdlt a(n, bw);
    fill(a, dense);
    EXPECT_EQ(a.factorize(ratio), static_cast<int>(negative.size())) << "bandwidth " << bw;
    // with L's column below each negative pivot zero, raising it to the floor factorises
    // A + (floor - D) e e^T exactly
    const double floor = ratio * dense.diagonal().cwiseAbs().maxCoeff();
    Eigen::MatrixXd raised = dense;
    for (int i : negative) raised(i, i) += floor + 1.0;
    const Eigen::VectorXd g = random_vector(rng, n);
    Eigen::VectorXd x = g;
    a.solve(x.data());
    EXPECT_LT((raised * x - g).norm(), 1e-10 * raised.norm() * x.norm()) << "bandwidth " << bw;
    // x = (raised)^-1 g with `raised` positive definite: g . x > 0, so -x descends along -g
    EXPECT_GT(g.dot(x), 0.0) << "bandwidth " << bw;
  }
}

TEST(BandedLdlt, KernelsMatchTheGenericLoop) {
  std::mt19937 rng(13);
  // 7, 10, 11: the two-pivot kernels; 12..48 (15, 22, 26, 38, 46, 48 here): the left-looking ones
  for (int bw : {7, 10, 11, 12, 15, 22, 26, 32, 38, 46, 48}) {
    for (int n : {bw + 1, bw + 2, bw + 3, 2 * bw, 2 * bw + 1, 3 * bw + 5, 64, 65, 150}) {
      for (bool indefinite : {false, true}) {
        const std::string where = "bandwidth " + std::to_string(bw) + " n " + std::to_string(n);
        std::vector<int> negative;
        const Eigen::MatrixXd dense = indefinite ? random_indefinite(rng, n, bw, 1, 4, &negative) : random_spd(rng, n, bw);
        BandedLdlt generic(n, bw), portable(n, bw), fastest(n, bw);
        fill(generic, dense);
        fill(portable, dense);
        fill(fastest, dense);
        const int raised = BandedLdltTester::factorize(generic, 1e-3, 0);
        EXPECT_EQ(raised, static_cast<int>(negative.size())) << where;
        EXPECT_EQ(BandedLdltTester::factorize(portable, 1e-3, 1), raised) << where;
        EXPECT_EQ(BandedLdltTester::factorize(fastest, 1e-3, 2), raised) << where;
        // the factors themselves (get reads the factorised band): the kernels against the loop to
        // rounding, the AVX2 kernel (no fused multiply-add) against the portable one exactly
        for (int i = 0; i < n; ++i)
          for (int j = std::max(0, i - bw); j <= i; ++j) {
            ASSERT_NEAR(portable.get(i, j), generic.get(i, j), 1e-13 * std::max(1.0, std::abs(generic.get(i, j))))
                << where << " (" << i << ", " << j << ")";
            ASSERT_EQ(fastest.get(i, j), portable.get(i, j)) << where << " (" << i << ", " << j << ")";
          }
        const Eigen::VectorXd b = random_vector(rng, n);
        Eigen::VectorXd x_fast = b, x_generic = b;
        BandedLdltTester::solve(portable, x_fast.data(), true);
        BandedLdltTester::solve(generic, x_generic.data(), false);
        EXPECT_LT((x_fast - x_generic).norm(), 1e-12 * x_generic.norm()) << where;
      }
    }
  }
}

// add_mapped against the same scatter done entry by entry on dense matrices: two small band
// matrices interleaved into a wider one (the coaxial pair's layout), with runs of consecutive
// indices and gaps between them, scaled; then scale and copy_from on the result
TEST(BandedLdlt, AddsAMappedMatrixScalesAndCopies) {
  std::mt19937 rng(11);
  const int na = 24, nb = 20, bw = 7, n = na + nb;
  const Eigen::MatrixXd da = random_spd(rng, na, bw), db = random_spd(rng, nb, bw);
  // blocks of 4 alternate between the two sources while both have some left
  std::vector<int> ia, ib;
  for (int g = 0, a = 0, b = 0; a < na || b < nb; ++g) {
    const bool take_a = (g % 2 == 0 && a < na) || b >= nb;
    for (int k = 0; k < 4; ++k) (take_a ? ia : ib).push_back(4 * g + k);
    (take_a ? a : b) += 4;
  }
  ASSERT_EQ(static_cast<int>(ia.size() + ib.size()), n);
  BandedLdlt a(na, bw), b(nb, bw), pair(n, 2 * bw + 4);
  fill(a, da);
  fill(b, db);
  pair.add_mapped(a, na, ia.data(), 1.0);
  pair.add_mapped(b, nb, ib.data(), -0.5);
  Eigen::MatrixXd want = Eigen::MatrixXd::Zero(n, n);
  for (int u = 0; u < na; ++u)
    for (int v = 0; v < na; ++v) want(ia[u], ia[v]) += da(u, v);
  for (int u = 0; u < nb; ++u)
    for (int v = 0; v < nb; ++v) want(ib[u], ib[v]) += -0.5 * db(u, v);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) ASSERT_DOUBLE_EQ(pair.get(i, j), want(i, j)) << i << " " << j;
  // a leading part only: the source's first 12 unknowns
  BandedLdlt part(n, 2 * bw + 4);
  part.add_mapped(a, 12, ia.data(), 2.0);
  for (int u = 0; u < na; ++u)
    for (int v = 0; v < na; ++v)
      ASSERT_EQ(part.get(ia[u], ia[v]), u < 12 && v < 12 ? 2.0 * da(u, v) : 0.0) << u << " " << v;
  pair.scale(3.0);
  BandedLdlt copy(n, 2 * bw + 4);
  copy.copy_from(pair);
  ASSERT_EQ(copy.size(), n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) ASSERT_DOUBLE_EQ(copy.get(i, j), 3.0 * want(i, j)) << i << " " << j;
  // the copy factorises and solves like its dense matrix (a - 0.5 b is indefinite in b's part:
  // solve a positive definite one instead)
  BandedLdlt spd(na, bw), spd_copy(na, bw);
  fill(spd, da);
  spd_copy.copy_from(spd);
  expect_solves_like_dense(spd_copy, da, random_vector(rng, na), bw);
}

TEST(BandedLdlt, RefusesAShapeWithoutEntries) {
  test::expect_input_error([] { BandedLdlt(0, 2); }, "banded matrix", "size 0 and bandwidth 2: accepted size >= 1");
  test::expect_input_error([] { BandedLdlt(5, -1); }, "banded matrix", "bandwidth -1: accepted size >= 1, bandwidth >= 0");
  BandedLdlt a(4, 9);  // a band wider than the matrix is clamped to it
  EXPECT_EQ(a.bandwidth(), 3);
}

TEST(BandedLdltDeathTest, BrokenInvariantsAbort) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  BandedLdlt a(6, 2);
  EXPECT_DEATH(a.add(0, 3, 1.0), "entry outside the band");
  EXPECT_DEATH(a.add(6, 6, 1.0), "entry outside the band");
  EXPECT_DEATH(a.resize(7), "resized beyond its capacity");
  EXPECT_DEATH(a.resize(0), "resized beyond its capacity");
  double b[6] = {};
  EXPECT_DEATH(a.solve(b), "solve called before factorize");
  a.add(0, 0, 1.0);
  a.factorize();
  EXPECT_DEATH(a.factorize(), "factorize called twice");
  // a mapped entry outside the band, and a copy beyond the capacity
  BandedLdlt src(4, 1), narrow(8, 1), small(3, 1);
  src.add(1, 0, 1.0);
  const int spread[4] = {0, 3, 4, 5};
  EXPECT_DEATH(narrow.add_mapped(src, 4, spread, 1.0), "entry outside the band");
  EXPECT_DEATH(small.copy_from(src), "copy_from beyond this capacity");
}

}  // namespace
}  // namespace vasculab
