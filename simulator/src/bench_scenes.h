#pragma once
// The scenes the simulator's benchmarks share (internal to the simulator target): a winding tube
// with its lumen surface, a guidewire (and a catheter holding it) laid along its axis, and the
// inputs that push, pull and roll them. Units mm, s.
#include <Eigen/Dense>
#include <cstddef>

#include "vasculab/modeller/bundle.h"
#include "vasculab/simulator/catheter.h"

namespace vasculab {

/// The tube's axis: y = kBenchAmplitudeMm sin(2 pi x / kBenchWavelengthMm), z = 0; radius kBenchRadiusMm.
constexpr double kBenchAmplitudeMm = 6.0, kBenchWavelengthMm = 80.0, kBenchRadiusMm = 3.0;

/// A tube of radius r whose axis winds in the xy-plane, y = A sin(2 pi x / lambda), from x = -5 to
/// x = length: the signed distance on a grid of `spacing_mm` (mm, negative inside).
Image<float> winding_tube_sdf(double length_mm, double amplitude_mm, double wavelength_mm, double radius_mm, double spacing_mm);

/// The bench tube for instruments of `nodes` nodes (1 mm apart): nodes + 60 mm long, its lumen
/// surface (the SDF's zero level set, refined until it has at least min_triangles) attached unless
/// sdf_only. `triangles` receives the surface's triangle count.
VesselModel bench_tube(int nodes, int min_triangles, bool sdf_only, std::size_t& triangles);

/// A 0.035" guidewire (EI 98 N mm^2) of `nodes` nodes, inside a 5F catheter of as many when
/// coaxial (rods: catheter 0, wire 1); the wire's index is bench_wire(coaxial).
InstrumentModel bench_instruments(int nodes, bool coaxial);
inline int bench_wire(bool coaxial) { return coaxial ? 1 : 0; }

/// Both laid along the tube's axis at rest, the wire inserted nodes - 1.5 mm, the catheter 20 mm
/// less; `inputs` sized and set to velocity mode.
SimState bench_start(const InstrumentModel& model, int nodes, bool coaxial, Inputs& inputs);

/// Step s's inputs: push and pull at up to 20 mm/s (period 1 s), roll the wire at up to 3 rad/s
/// (0.7 s); the catheter moves with the wire and the wire slides in it by up to 5 mm/s more (0.4 s).
void bench_inputs(int s, bool coaxial, Inputs& inputs);

/// The tube's axis point at parameter x and its unit tangent.
Eigen::Vector3d bench_axis_mm(double x);
Eigen::Vector3d bench_tangent(double x);

}  // namespace vasculab
