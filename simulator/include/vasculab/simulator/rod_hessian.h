#pragma once
// The discrete elastic rod's energy, gradient and Hessian in one hand-derived pass (the energy of
// rod_energy.h, exactly: transported time-parallel reference frames, their smooth reference twist,
// material frames and the curvature binormal), for the Newton iterations of the real-time step.
//
// Derivatives (per interior vertex, with e_a = e_{i-1}, e_b = e_i): each edge's material frame
// turns with angular velocity t x dt + (psi + dtheta) t, where its reference frame's twist rate
// under parallel transport from the frame tangent t0 is psi = -kb(t0, t) . de / (2 |e|),
// kb(a, b) = 2 a x b / (1 + a . b); the reference twist has dm/de_a = (kb(t0_a, t_a) + kb(t_a,
// t_b)) / (2 |e_a|) and dm/de_b = (kb(t_a, t_b) - kb(t0_b, t_b)) / (2 |e_b|) (Bergou 2008's
// holonomy where the frames sit on the edges). The Hessian differentiates these once more.
#include "vasculab/simulator/banded.h"
#include "vasculab/simulator/rod_energy.h"

namespace vasculab {

/// Which Hessian rod_energy_gradient_hessian adds.
enum class RodHessianMode {
  /// every term of the exact Hessian (indefinite away from rest).
  kExact,
  /// positive semi-definite: per interior vertex J^T W J with J the 3 x 11 Jacobian of (kappa_1,
  /// kappa_2, twist) and W = diag(EI, EI, GJ) / l_bar; stretching exact except its transverse
  /// term EA strain / |e| (I - t t^T), kept only in tension (strain > 0). Equals kExact at rest.
  kGaussNewton,
};

/// Energy (N mm) of the rod q (4n - 1 values, layout of rod_energy.h) as rod_energy computes it;
/// its gradient (N, N mm per rad) written into `grad`, which must hold 4n - 1 values; the Hessian
/// of `mode` ADDED into `hessian`, which must be of size 4n - 1 and bandwidth >= min(
/// kRodHessianBandwidth, 4n - 2). One pass, no allocation; about 0.45 us per node exact and
/// 0.27 us Gauss-Newton on one core (rod_hessian_bench, 512 nodes), 20 to 35 times faster than
/// rod_add_hessian.
/// Throws InputError("rod") as rod_energy does, and for a gradient or Hessian of the wrong size.
double rod_energy_gradient_hessian(const RodRest& rest, const ConstQ& q, const RodFrames& frames, MutQ grad,
                                   BandedLdlt& hessian, RodHessianMode mode = RodHessianMode::kExact);

}  // namespace vasculab
