// The simulator benchmarks' shared scenes (bench_scenes.h).
#include "bench_scenes.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "vasculab/modeller/contour.h"
#include "vasculab/simulator/verify_physics.h"

namespace vasculab {

using Eigen::Vector3d;

// the signed distance by projecting each voxel on the axis
Image<float> winding_tube_sdf(double length_mm, double amplitude_mm, double wavelength_mm, double radius_mm, double spacing_mm) {
  const double pad = radius_mm + 2.0, k = 2.0 * M_PI / wavelength_mm;
  ImageGeometry g;
  g.origin_mm = Vector3d(-5.0 - pad, -amplitude_mm - pad, -pad);
  const Vector3d hi(length_mm + pad, amplitude_mm + pad, pad);
  for (int a = 0; a < 3; ++a) g.size[a] = static_cast<int64_t>(std::ceil((hi[a] - g.origin_mm[a]) / spacing_mm)) + 1;
  g.spacing_mm = Vector3d::Constant(spacing_mm);
  Image<float> sdf(g, 0.0f);
  for (int64_t i = 0; i < g.size[0]; ++i) {
    const double x = g.origin_mm.x() + spacing_mm * double(i);
    for (int64_t j = 0; j < g.size[1]; ++j) {
      const double y = g.origin_mm.y() + spacing_mm * double(j);
      // nearest axis point: Newton on t for (t - x)^2 + (A sin kt - y)^2, from t = x
      double t = std::clamp(x, -5.0, length_mm);
      for (int it = 0; it < 8; ++it) {
        const double s = amplitude_mm * std::sin(k * t), ds = amplitude_mm * k * std::cos(k * t), dds = -amplitude_mm * k * k * std::sin(k * t);
        const double f = (t - x) + (s - y) * ds, df = 1.0 + ds * ds + (s - y) * dds;
        t = std::clamp(t - f / std::max(df, 0.1), -5.0, length_mm);
      }
      const double dxy = std::hypot(t - x, amplitude_mm * std::sin(k * t) - y);
      for (int64_t kk = 0; kk < g.size[2]; ++kk) {
        const double z = g.origin_mm.z() + spacing_mm * double(kk);
        sdf.at(i, j, kk) = float(std::hypot(dxy, z) - radius_mm);
      }
    }
  }
  return sdf;
}

VesselModel bench_tube(int nodes, int min_triangles, bool sdf_only, std::size_t& triangles) {
  // long enough for the wire, fine enough for the asked surface size
  const double length = nodes + 60.0;
  double spacing = 0.5;
  Image<float> sdf = winding_tube_sdf(length, kBenchAmplitudeMm, kBenchWavelengthMm, kBenchRadiusMm, spacing);
  // the lumen's surface: the signed distance's zero level set (marching cubes on the smooth
  // field; a binary mask's contour would be terraced by a voxel)
  ContourOptions zero;
  zero.iso = 0.0;
  zero.inside_above = false;
  SurfaceMesh surface;
  for (;;) {
    surface = contour_surface(sdf, zero);
    if (static_cast<int>(surface.triangles.size()) >= min_triangles || spacing < 0.1) break;
    spacing *= 0.8;
    sdf = winding_tube_sdf(length, kBenchAmplitudeMm, kBenchWavelengthMm, kBenchRadiusMm, spacing);
  }
  triangles = surface.triangles.size();
  // contact against that surface (exact where points are near the wall), or the SDF alone
  return sdf_only ? vessel_model_from_sdf(std::move(sdf)) : vessel_model_from_sdf(std::move(sdf), std::move(surface));
}

InstrumentModel bench_instruments(int nodes, bool coaxial) {
  // a stiff guidewire (0.035 in nitinol shaft) along the axis, pushed and twisted
  InstrumentModel model;
  Sheath sh;
  sh.direction = Vector3d(1, 0, 0);
  sh.bend_towards = Vector3d(0, 1, 0);
  RodDiscretisation d;
  d.tip_element_mm = 1.0;
  d.fine_length_mm = 5000.0;
  d.proximal_element_mm = 1.0;
  d.max_nodes = nodes + 8;
  const InstrumentSpec wire = uniform_instrument(nodes + 200.0, 98.0, 74.0, 0.89, 2e-3, 1e-8, "hydrophilic");
  // the coaxial pair: a 5F braided catheter (EI 269 N mm^2, lumen 0.965 mm) holding the wire
  const InstrumentSpec catheter = uniform_instrument(nodes + 200.0, 269.0, 192.0, 1.667, 2.03e-3, 1e-8, "none", 0.0, 0.0, 0.965);
  if (coaxial) model.rods.push_back(make_rod_model(catheter, sh, d));
  model.rods.push_back(make_rod_model(wire, sh, d));
  if (coaxial) run_inside(model, 1, 0);
  return model;
}

Vector3d bench_axis_mm(double x) {
  return Vector3d(x, kBenchAmplitudeMm * std::sin(2.0 * M_PI * x / kBenchWavelengthMm), 0.0);
}

Vector3d bench_tangent(double x) {
  const double k = 2.0 * M_PI / kBenchWavelengthMm;
  return Vector3d(1.0, kBenchAmplitudeMm * k * std::cos(k * x), 0.0).normalized();
}

SimState bench_start(const InstrumentModel& model, int nodes, bool coaxial, Inputs& in) {
  const double depth = nodes - 1.5, length = nodes + 60.0;
  SimState st = coaxial ? init_state(model, {depth - 20.0, depth}) : init_state(model, {depth});
  std::vector<Vector3d> path;
  for (double x = 0.0; x <= length; x += 0.25) path.push_back(bench_axis_mm(x));
  for (int r = 0; r < static_cast<int>(model.rods.size()); ++r) place_rod_along(model, st, r, path);
  in.instruments.assign(model.rods.size(), InstrumentInput{});
  for (InstrumentInput& i : in.instruments) {
    i.depth_mode = InstrumentInput::Mode::kVelocity;
    i.roll_mode = InstrumentInput::Mode::kVelocity;
  }
  return st;
}

void bench_inputs(int s, bool coaxial, Inputs& in) {
  const int w = bench_wire(coaxial);
  const double push = 20.0 * std::sin(2.0 * M_PI * s / 1000.0);
  in.instruments[w].depth_speed_mm_per_s = push + (coaxial ? 5.0 * std::sin(2.0 * M_PI * s / 400.0) : 0.0);
  in.instruments[w].roll_speed_rad_per_s = 3.0 * std::sin(2.0 * M_PI * s / 700.0);
  if (coaxial) in.instruments[0].depth_speed_mm_per_s = push;
}

}  // namespace vasculab
