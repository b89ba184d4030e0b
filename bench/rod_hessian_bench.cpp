// The hand-written fused energy + gradient + Hessian (rod_hessian.h), both modes, next to the
// automatic-differentiation Hessian, the gradient and the energy alone of rod_energy.h, on a rod of N nodes bent
// into a gentle helix with a curved, twisted rest shape and frames lagging the state, as one
// Newton iteration of a step evaluates them.
#include <benchmark/benchmark.h>

#include <cmath>
#include <vector>

#include "../simulator/src/rod_detail.h"  // the automatic-differentiation gradient, for the ratio
#include "vasculab/simulator/banded.h"
#include "vasculab/simulator/rod_energy.h"
#include "vasculab/simulator/rod_hessian.h"

namespace {

struct Rod {
  vasculab::RodRest rest;
  vasculab::RodFrames frames;
  Eigen::VectorXd q;
};

// a helix of radius 20 mm and pitch 40 mm with 1 mm edges, twisted by 0.05 rad per edge; rest
// shape a wider, flatter helix (rest curvature and twist); frames set 0.1 mm away from the state
Rod helix_rod(int n) {
  std::vector<Eigen::Vector3d> rest_x, bent, lagged;
  std::vector<double> rest_th(static_cast<size_t>(n - 1), 0.0), thetas;
  for (int i = 0; i < n; ++i) {
    const double t = i / 20.0, r = i / 30.0;
    rest_x.emplace_back(30.0 * std::cos(r), 30.0 * std::sin(r), 10.0 * r / (2 * M_PI));
    bent.emplace_back(20.0 * std::cos(t), 20.0 * std::sin(t), 40.0 * t / (2 * M_PI));
    lagged.push_back(bent.back() + Eigen::Vector3d(0.1 * std::sin(i), 0.1 * std::cos(i), 0.0));
    if (i + 1 < n) thetas.push_back(0.05 * i);
  }
  Rod rod;
  const vasculab::RodFrames rest_frames = vasculab::rod_space_parallel_frames(rest_x);
  rod.rest = vasculab::rod_rest_from_state(rest_x, rest_th, rest_frames, 50.0, 37.0, 5e4);
  rod.frames = vasculab::rod_space_parallel_frames(lagged);
  rod.q = vasculab::rod_pack(bent, thetas);
  return rod;
}

void BM_RodHessianHand(benchmark::State& state) {
  const Rod r = helix_rod(static_cast<int>(state.range(0)));
  const auto mode = state.range(1) ? vasculab::RodHessianMode::kGaussNewton : vasculab::RodHessianMode::kExact;
  vasculab::BandedLdlt h(static_cast<int>(r.q.size()), vasculab::kRodHessianBandwidth);
  Eigen::VectorXd g(r.q.size());
  for (auto _ : state) {
    h.set_zero();
    benchmark::DoNotOptimize(vasculab::rod_energy_gradient_hessian(r.rest, r.q, r.frames, g, h, mode));
    benchmark::ClobberMemory();
  }
}
// second argument: 0 exact, 1 Gauss-Newton
BENCHMARK(BM_RodHessianHand)->ArgNames({"nodes", "gn"})->Args({256, 0})->Args({512, 0})->Args({256, 1})->Args({512, 1})->Unit(benchmark::kMicrosecond);

// the automatic-differentiation Hessian it replaces, and the gradient alone, on the same rod
void BM_RodHessianAutodiff(benchmark::State& state) {
  const Rod r = helix_rod(static_cast<int>(state.range(0)));
  vasculab::BandedLdlt h(static_cast<int>(r.q.size()), vasculab::kRodHessianBandwidth);
  for (auto _ : state) {
    h.set_zero();
    vasculab::rod_add_hessian(r.rest, r.q, r.frames, h);
    benchmark::ClobberMemory();
  }
  state.counters["nodes"] = static_cast<double>(state.range(0));
}
BENCHMARK(BM_RodHessianAutodiff)->Arg(256)->Arg(512)->Unit(benchmark::kMicrosecond);

// rod_energy_gradient (now the hand-written gradient) and the automatic differentiation it replaced
void BM_RodHessianGradientOnly(benchmark::State& state) {
  const Rod r = helix_rod(static_cast<int>(state.range(0)));
  Eigen::VectorXd g(r.q.size());
  for (auto _ : state) benchmark::DoNotOptimize(vasculab::rod_energy_gradient(r.rest, r.q, r.frames, g));
  state.counters["nodes"] = static_cast<double>(state.range(0));
}
BENCHMARK(BM_RodHessianGradientOnly)->Arg(256)->Arg(512)->Unit(benchmark::kMicrosecond);

// rod_energy alone (the line search's evaluations) on the same rod, frames lagging
void BM_RodHessianEnergyOnly(benchmark::State& state) {
  const Rod r = helix_rod(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(vasculab::rod_energy(r.rest, r.q, r.frames));
  state.counters["nodes"] = static_cast<double>(state.range(0));
}
BENCHMARK(BM_RodHessianEnergyOnly)->Arg(256)->Arg(512)->Unit(benchmark::kMicrosecond);

void BM_RodHessianGradientAutodiff(benchmark::State& state) {
  const Rod r = helix_rod(static_cast<int>(state.range(0)));
  Eigen::VectorXd g(r.q.size());
  const int n = static_cast<int>(state.range(0));
  for (auto _ : state) {
    g.setZero();
    benchmark::DoNotOptimize(vasculab::rod_detail::energy_gradient_autodiff(r.rest, r.q, r.frames, n, g));
    benchmark::ClobberMemory();
  }
  state.counters["nodes"] = static_cast<double>(state.range(0));
}
BENCHMARK(BM_RodHessianGradientAutodiff)->Arg(256)->Arg(512)->Unit(benchmark::kMicrosecond);

}  // namespace
