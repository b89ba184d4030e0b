// The wall side of the instrument-wall coupling: rest lumen index, deformed wall points and
// normals interpolated in time, impulse accumulation and the multi-rate wall step.
#include "vasculab/simulator/wall_coupling.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "vasculab/common/error.h"

namespace vasculab {

using Eigen::Vector3d;

namespace {

// barycentric coordinates of q (on or near the plane of a, b, c), clamped to the triangle
Vector3d barycentric(const Vector3d& a, const Vector3d& b, const Vector3d& c, const Vector3d& q) {
  const Vector3d v0 = b - a, v1 = c - a, v2 = q - a;
  const double d00 = v0.dot(v0), d01 = v0.dot(v1), d11 = v1.dot(v1), d20 = v2.dot(v0), d21 = v2.dot(v1);
  const double den = d00 * d11 - d01 * d01;
  if (!(den > 0.0)) return Vector3d::Constant(1.0 / 3.0);
  const double v = (d11 * d20 - d01 * d21) / den, w = (d00 * d21 - d01 * d20) / den;
  Vector3d l(1.0 - v - w, v, w);
  l = l.cwiseMax(0.0);
  const double s = l.sum();
  return s > 0.0 ? Vector3d(l / s) : Vector3d::Constant(1.0 / 3.0);
}

Vector3d unit_or(const Vector3d& v, const Vector3d& fallback) {
  const double n = v.norm();
  return n > 0.0 && std::isfinite(n) ? Vector3d(v / n) : fallback;
}

}  // namespace

WallCoupling::WallCoupling(const WallModel& model, int instrument_steps_per_wall_step, LumenTriangleFacing facing) {
  if (instrument_steps_per_wall_step < 1)
    throw InputError("instrument_steps_per_wall_step",
                     "is " + std::to_string(instrument_steps_per_wall_step) + "; accepted: an integer >= 1 (instrument steps per wall step)");
  if (model.lumen_triangles.empty())
    throw InputError("model.lumen_triangles",
                     "is empty; accepted: a wall model with lumen triangles (TetMesh faces tagged kFaceLumenSurface, or a surface model)");
  k_ = instrument_steps_per_wall_step;
  sign_ = facing == LumenTriangleFacing::kIntoLumen ? -1.0 : 1.0;
  const int nodes = model.nodes();
  SurfaceMesh rest;
  rest.vertices_mm = model.rest_mm;
  rest.triangles.reserve(model.lumen_triangles.size());
  index_to_lumen_.reserve(model.lumen_triangles.size());
  rest_face_normal_.reserve(model.lumen_triangles.size());
  rest_triangle_mm_.reserve(model.lumen_triangles.size());
  for (size_t t = 0; t < model.lumen_triangles.size(); ++t) {
    std::array<int32_t, 3> tri = model.lumen_triangles[t];
    for (int k = 0; k < 3; ++k)
      if (tri[k] < 0 || tri[k] >= nodes)
        throw InputError("model.lumen_triangles[" + std::to_string(t) + "]",
                         "node " + std::to_string(tri[k]) + " is out of range; accepted 0.." + std::to_string(nodes - 1));
    if (sign_ < 0.0) std::swap(tri[1], tri[2]);  // the index's outward = out of the lumen
    rest.triangles.push_back(tri);
    index_to_lumen_.push_back(static_cast<int32_t>(t));
    const auto& o = model.lumen_triangles[t];
    const Vector3d n = (model.rest_mm[o[1]] - model.rest_mm[o[0]]).cross(model.rest_mm[o[2]] - model.rest_mm[o[0]]);
    rest_face_normal_.push_back(sign_ * unit_or(n, Vector3d::UnitZ()));
    rest_triangle_mm_.push_back({model.rest_mm[o[0]], model.rest_mm[o[1]], model.rest_mm[o[2]]});
  }
  index_ = SurfaceIndex(rest);
}

WallCouplingState WallCoupling::make_state(const WallModel& model, const WallState& wall) const {
  WallCouplingState cs;
  cs.previous_x_mm = wall.x_mm;
  cs.impulse_Ns.assign(model.nodes(), Vector3d::Zero());
  cs.counter = 0;
  return cs;
}

bool WallCoupling::locate(const Vector3d& p_mm, double reach_mm, WallPoint& out) const {
  SurfaceHit hit;
  if (!index_.closest(p_mm, reach_mm, hit)) return false;
  const int t = index_to_lumen_[hit.triangle];
  out.lumen_triangle = t;
  out.rest_signed_mm = hit.signed_distance_mm;
  out.rest_normal = hit.smooth_normal;
  const auto& x = rest_triangle_mm_[t];
  out.bary = barycentric(x[0], x[1], x[2], hit.point_mm);
  return true;
}

Vector3d WallCoupling::point_mm(const WallModel& model, const WallState& wall, const WallCouplingState& cs,
                                const WallPoint& wp, double phase) const {
  const auto& t = model.lumen_triangles[wp.lumen_triangle];
  Vector3d p = Vector3d::Zero();
  for (int k = 0; k < 3; ++k) p += wp.bary[k] * ((1.0 - phase) * cs.previous_x_mm[t[k]] + phase * wall.x_mm[t[k]]);
  return p;
}

Vector3d WallCoupling::displacement_mm(const WallModel& model, const WallState& wall, const WallCouplingState& cs,
                                       const WallPoint& wp, double phase) const {
  const auto& t = model.lumen_triangles[wp.lumen_triangle];
  Vector3d rest = Vector3d::Zero();
  for (int k = 0; k < 3; ++k) rest += wp.bary[k] * model.rest_mm[t[k]];
  return point_mm(model, wall, cs, wp, phase) - rest;
}

Vector3d WallCoupling::interpolated_face_normal(const WallModel& model, const WallState& wall, const WallCouplingState& cs,
                                                int tri, double phase) const {
  const auto& t = model.lumen_triangles[tri];
  Vector3d x[3];
  for (int k = 0; k < 3; ++k) x[k] = (1.0 - phase) * cs.previous_x_mm[t[k]] + phase * wall.x_mm[t[k]];
  return sign_ * unit_or((x[1] - x[0]).cross(x[2] - x[0]), sign_ * rest_face_normal_[tri]);
}

Vector3d WallCoupling::face_normal(const WallModel& model, const WallState& wall, const WallCouplingState& cs,
                                   const WallPoint& wp, double phase) const {
  return interpolated_face_normal(model, wall, cs, wp.lumen_triangle, phase);
}

Vector3d WallCoupling::outward_normal(const WallModel& model, const WallState& wall, const WallCouplingState& cs,
                                      const WallPoint& wp, double phase) const {
  const Vector3d& a = rest_face_normal_[wp.lumen_triangle];
  const Vector3d b = interpolated_face_normal(model, wall, cs, wp.lumen_triangle, phase);
  const double c = a.dot(b);
  if (!(1.0 + c > 1e-9)) return b;  // the triangle turned over: its own normal
  const Vector3d v = a.cross(b), x = wp.rest_normal;
  return unit_or(c * x + v.cross(x) + v * (v.dot(x) / (1.0 + c)), b);
}

double WallCoupling::signed_distance_mm(const WallModel& model, const WallState& wall, const WallCouplingState& cs,
                                        const WallPoint& wp, const Vector3d& p_mm, double phase) const {
  return (p_mm - point_mm(model, wall, cs, wp, phase)).dot(outward_normal(model, wall, cs, wp, phase));
}

void WallCoupling::add_contact_force(const WallModel& model, WallCouplingState& cs, const WallPoint& wp,
                                     const Vector3d& force_on_wall_N, double dt_s) const {
  const auto& t = model.lumen_triangles[wp.lumen_triangle];
  const Vector3d J = force_on_wall_N * dt_s;
  for (int k = 0; k < 3; ++k) cs.impulse_Ns[t[k]] += wp.bary[k] * J;
}

bool WallCoupling::advance(const WallModel& model, WallState& wall, WallCouplingState& cs) const {
  if (++cs.counter < k_) return false;
  cs.counter = 0;
  const double inv_h = 1.0 / model.dt_s;
  const size_t n = cs.impulse_Ns.size();
  for (size_t i = 0; i < n; ++i) {
    wall.external_force_N[i] += cs.impulse_Ns[i] * inv_h;
    cs.impulse_Ns[i].setZero();
  }
  std::copy(wall.x_mm.begin(), wall.x_mm.end(), cs.previous_x_mm.begin());
  step_wall(model, wall);
  return true;
}

}  // namespace vasculab
