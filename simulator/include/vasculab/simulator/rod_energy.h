#pragma once
// The elastic energy of one discrete elastic rod (Bergou et al. 2008, "Discrete Elastic Rods";
// 2010, "Discrete Viscous Threads"): stretching, bending with rest curvature, and twist, with
// its gradient and its Hessian added into a banded matrix (simulator/PHYSICS.md, "Unknowns and
// energy").
//
// Unknowns: n nodes x_i (mm) and n - 1 material angles theta_j (rad), interleaved as
// q = [x0 (3), theta0, x1 (3), theta1, ..., theta_{n-2}, x_{n-1} (3)]: 4n - 1 values.
// The material frame of edge j is its reference frame (d1_j, d2_j = t_j x d1_j) turned by
// theta_j about the edge tangent t_j.
//
// Reference frames are time-parallel: a RodFrames holds, per edge, the unit tangent the frame
// was set at and d1 there, plus the reference twist per interior vertex at those tangents. For
// positions whose edges differ from those tangents, every function here first carries each d1 to
// the current edge by parallel transport (the rotation taking the old tangent to the new one) and
// updates the reference twist by the change of the transported frames' twist. The energy is
// therefore a function of q alone (for fixed RodFrames), and its gradient and Hessian are its
// exact derivatives, including the reference twist's dependence on positions (the holonomy of
// Bergou 2008 section 7: where the frames sit on the current edges, dm_i/dx_{i-1} =
// -kb_i / (2|e_{i-1}|) and dm_i/dx_{i+1} = kb_i / (2|e_i|), kb with current lengths). All Hessian
// terms are kept (none dropped, none made positive). Keep one RodFrames through the Newton
// iterations of a time step and move it with rod_update_frames between steps: transport is
// path-dependent, so frames moved to an intermediate state give the same energy there but a
// gradient that differs at first order in how far the frames had lagged.
#include <Eigen/Dense>
#include <vector>

#include "vasculab/simulator/banded.h"

namespace vasculab {

/// A rod state q (4n - 1 values) or a vector of the same layout: any contiguous Eigen vector or
/// segment of one (e.g. the active head of a preallocated buffer), so no copy is made.
using ConstQ = Eigen::Ref<const Eigen::VectorXd>;
using MutQ = Eigen::Ref<Eigen::VectorXd>;

/// Rest state and section properties of a rod of n nodes.
struct RodRest {
  std::vector<double> edge_length_mm;           ///< rest length of each edge (n - 1 values, > 0), mm
  std::vector<Eigen::Vector2d> kappa_bar;       ///< rest material curvature per interior vertex (n - 2), dimensionless like kb
  std::vector<double> ei_Nmm2;                  ///< bending stiffness per interior vertex (n - 2), N mm^2
  std::vector<double> gj_Nmm2;                  ///< torsional stiffness per interior vertex (n - 2), N mm^2
  std::vector<double> twist_bar;                ///< rest (natural) twist per interior vertex (n - 2), rad
  std::vector<double> ea_N;                     ///< axial stiffness per edge (n - 1), N
};

/// Time-parallel reference frames of a rod of n nodes.
struct RodFrames {
  std::vector<Eigen::Vector3d> tangent;  ///< unit tangent of each edge at which d1 was set (n - 1)
  std::vector<Eigen::Vector3d> d1;       ///< unit reference director per edge, perpendicular to tangent (n - 1)
  std::vector<double> twist;             ///< reference twist per interior vertex i = 1..n-2, stored at [i - 1], rad
};

/// Hessian bandwidth every rod_add_hessian needs: a bend/twist term couples 11 consecutive
/// unknowns (x_{i-1}, theta_{i-1}, x_i, theta_i, x_{i+1}), so 10 sub-diagonals.
constexpr int kRodHessianBandwidth = 10;

/// Space-parallel frames for positions (n >= 2 nodes, mm): d1 of the first edge is the unit vector
/// perpendicular to it closest to `d1_hint` (any vector not parallel to the first edge), each
/// next d1 its parallel transport, so every reference twist is 0. Throws InputError("rod") for
/// fewer than 2 nodes, a zero-length edge, a hint parallel to the first edge or two opposite edges.
RodFrames rod_space_parallel_frames(const std::vector<Eigen::Vector3d>& positions,
                                    const Eigen::Vector3d& d1_hint = Eigen::Vector3d(1.0, 0.0, 0.0));

/// Moves `frames` to the edges of `positions` (n nodes, mm) by parallel transport in time and
/// updates the reference twists (kept continuous, not wrapped), in place without allocating.
/// Throws InputError("rod") on sizes that do not match, a zero-length edge or an edge that
/// points against its frame's tangent.
void rod_update_frames(const std::vector<Eigen::Vector3d>& positions, RodFrames& frames);
/// The same for the positions held in a rod state q (4n - 1 values).
void rod_update_frames(const ConstQ& q, RodFrames& frames);

/// The rest state that makes (positions, thetas, frames) stress-free: rest lengths and material
/// curvatures and twists measured from them, with uniform stiffnesses ei, gj (N mm^2) and ea (N).
RodRest rod_rest_from_state(const std::vector<Eigen::Vector3d>& positions, const std::vector<double>& thetas,
                            const RodFrames& frames, double ei_Nmm2, double gj_Nmm2, double ea_N);

/// Elastic energy (N mm) of the rod q (4n - 1 values, layout above) with rest state `rest`
/// and reference frames `frames`: sum of stretching 1/2 EA (|e|/e_bar - 1)^2 e_bar, bending
/// 1/2 EI |kappa - kappa_bar|^2 / l_bar and twist 1/2 GJ (theta_i - theta_{i-1} + m_i - twist_bar_i)^2 / l_bar,
/// l_bar = (e_bar_{i-1} + e_bar_i)/2. kappa is the curvature binormal
/// kb = 2 e_{i-1} x e_i / (e_bar_{i-1} e_bar_i + e_{i-1}.e_i) projected on the material frames of
/// both edges, (kb.m2, -kb.m1), averaged. Throws InputError("rod") when sizes do not match
/// (n >= 2), an edge has zero length or points against its frame's tangent (transport undefined),
/// or a rest length is not > 0. Allocates nothing.
double rod_energy(const RodRest& rest, const ConstQ& q, const RodFrames& frames);

/// The same energy, and its gradient (N, N mm per rad) written into `grad` (resized to 4n - 1;
/// no allocation when it already has that size), by the hand-written derivatives of
/// rod_hessian.h. Throws as rod_energy.
double rod_energy_gradient(const RodRest& rest, const ConstQ& q, const RodFrames& frames,
                           Eigen::VectorXd& grad);
/// The same into `grad`, which must already hold 4n - 1 values (InputError("rod") otherwise);
/// never allocates.
double rod_energy_gradient_into(const RodRest& rest, const ConstQ& q, const RodFrames& frames, MutQ grad);

/// Adds the energy's exact Hessian (all terms, positive or not) into `hessian`, which must be of
/// size 4n - 1 and bandwidth >= min(kRodHessianBandwidth, 4n - 2) (InputError("rod") otherwise;
/// throws as rod_energy). Allocates nothing. Cost: about 10 us per node (forward-mode automatic
/// differentiation), far above the real-time budget of PHYSICS.md: the step uses the hand-written
/// rod_energy_gradient_hessian (rod_hessian.h), which is checked against this one.
void rod_add_hessian(const RodRest& rest, const ConstQ& q, const RodFrames& frames, BandedLdlt& hessian);

/// Convenience: pack positions (n, mm) and thetas (n - 1, rad) into q, and back.
Eigen::VectorXd rod_pack(const std::vector<Eigen::Vector3d>& positions, const std::vector<double>& thetas);
void rod_unpack(const Eigen::VectorXd& q, std::vector<Eigen::Vector3d>& positions, std::vector<double>& thetas);

}  // namespace vasculab
