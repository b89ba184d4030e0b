#pragma once
// Internals shared by rod_energy.cpp and rod_hessian.cpp (private to the simulator library): the
// input checks, the parallel transport of a director, the frames' angle, a fast atan2 for small
// angles and the passes.
#include <Eigen/Dense>
#include <cmath>

#include "vasculab/simulator/banded.h"
#include "vasculab/simulator/rod_energy.h"

namespace vasculab {
namespace rod_detail {

/// Checks sizes of rest state, state and frames, rest lengths > 0 and every edge against its
/// frame's tangent (rod_energy's refusals); returns the node count n.
int check_all(const RodRest& rest, const ConstQ& q, const RodFrames& frames);

/// Checks that `h` is of size 4n - 1 with bandwidth >= min(kRodHessianBandwidth, 4n - 2).
void check_hessian(const BandedLdlt& h, int n);

/// Parallel transport of v (perpendicular to unit t0) to unit t.
inline Eigen::Vector3d transport_d(const Eigen::Vector3d& v, const Eigen::Vector3d& t0, const Eigen::Vector3d& t) {
  return v - (t0 + t) * (v.dot(t) / (1.0 + t0.dot(t)));
}

/// The same transport times 1 + t0 . t (> 0 where transport is defined), without its division:
/// for angles, which a positive factor leaves unchanged.
inline Eigen::Vector3d transport_d_scaled(const Eigen::Vector3d& v, const Eigen::Vector3d& t0, const Eigen::Vector3d& t) {
  return (1.0 + t0.dot(t)) * v - (t0 + t) * v.dot(t);
}

/// atan2(y, x) (rad), fast for the small angles a reference twist turns by between frame updates:
/// for x > 0 and |y| <= x / 4 (|angle| <= 0.245 rad) atan(z) = z + z w P(w), z = y / x, w = z^2,
/// with P the degree-8 Chebyshev fit of (atan(z) / z - 1) / w on w in [0, 1/16] (error below
/// 5e-18), evaluated by Estrin's scheme (a short dependency chain); within 2.3e-16 relative of
/// std::atan2 (1 ulp). std::atan2 elsewhere (large angles, x <= 0, NaN and infinities).
inline double small_atan2(double y, double x) {
  if (x > 0.0 && std::abs(y) <= 0.25 * x) {
    const double z = y / x, w = z * z, w2 = w * w, w4 = w2 * w2;
    const double a0 = -0.3333333333333333 + 0.19999999999998933 * w;
    const double a1 = -0.1428571428525851 + 0.11111111035986847 * w;
    const double a2 = -0.09090902874969416 + 0.07692017877237385 * w;
    const double a3 = -0.06658687414697743 + 0.057529943904780285 * w;
    const double p = (a0 + a1 * w2) + ((a2 + a3 * w2) + -0.041034266985419496 * w4) * w4;
    return z + z * (w * p);
  }
  return std::atan2(y, x);
}

/// cos and sin (c, s) of the angle about tb from u to d1b (both perpendicular to tb); throws
/// InputError("rod") when they are not.
void unit_angle(const Eigen::Vector3d& u, const Eigen::Vector3d& d1b, const Eigen::Vector3d& tb, double& c, double& s);

/// Energy (N mm) of a checked rod of n nodes by the hand-written pass without its derivatives
/// (what rod_energy uses): the same operations as energy_gradient_by_hand's energy, so the same
/// value bit for bit (the line search compares them). Allocates nothing.
double energy_by_hand(const RodRest& rest, const ConstQ& q, const RodFrames& frames, int n);
/// Energy (N mm) of a checked rod of n nodes, and its gradient ADDED into `grad` (4n - 1 values):
/// by hand (rod_hessian.cpp; what rod_energy_gradient uses), and by forward-mode automatic
/// differentiation of each bend/twist term (rod_energy.cpp; the reference tests compare with).
double energy_gradient_by_hand(const RodRest& rest, const ConstQ& q, const RodFrames& frames, int n, MutQ grad);
double energy_gradient_autodiff(const RodRest& rest, const ConstQ& q, const RodFrames& frames, int n, MutQ grad);

}  // namespace rod_detail
}  // namespace vasculab
