#pragma once
// Internals shared by rod_energy.cpp and rod_hessian.cpp (private to the simulator library): the
// input checks, the parallel transport of a director, the frames' angle and the two gradients.
#include <Eigen/Dense>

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

/// cos and sin (c, s) of the angle about tb from u to d1b (both perpendicular to tb); throws
/// InputError("rod") when they are not.
void unit_angle(const Eigen::Vector3d& u, const Eigen::Vector3d& d1b, const Eigen::Vector3d& tb, double& c, double& s);

/// Energy (N mm) of a checked rod of n nodes, and its gradient ADDED into `grad` (4n - 1 values):
/// by hand (rod_hessian.cpp; what rod_energy_gradient uses), and by forward-mode automatic
/// differentiation of each bend/twist term (rod_energy.cpp; the reference tests compare with).
double energy_gradient_by_hand(const RodRest& rest, const ConstQ& q, const RodFrames& frames, int n, MutQ grad);
double energy_gradient_autodiff(const RodRest& rest, const ConstQ& q, const RodFrames& frames, int n, MutQ grad);

}  // namespace rod_detail
}  // namespace vasculab
