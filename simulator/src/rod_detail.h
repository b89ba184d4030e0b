#pragma once
// Internals shared by rod_energy.cpp and rod_hessian.cpp (private to the simulator library): the
// input checks, the stretching term and the parallel transport of a director.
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

/// Stretching of edge j: returns its energy (N mm); its gradient with respect to the edge vector
/// (N) into *g and its exact 3x3 Hessian (N/mm) into *h when not null.
double stretch(const RodRest& rest, const ConstQ& q, int j, Eigen::Vector3d* g, Eigen::Matrix3d* h);

/// Parallel transport of v (perpendicular to unit t0) to unit t.
inline Eigen::Vector3d transport_d(const Eigen::Vector3d& v, const Eigen::Vector3d& t0, const Eigen::Vector3d& t) {
  return v - (t0 + t) * (v.dot(t) / (1.0 + t0.dot(t)));
}

/// cos and sin (c, s) of the angle about tb from u to d1b (both perpendicular to tb); throws
/// InputError("rod") when they are not.
void unit_angle(const Eigen::Vector3d& u, const Eigen::Vector3d& d1b, const Eigen::Vector3d& tb, double& c, double& s);

}  // namespace rod_detail
}  // namespace vasculab
