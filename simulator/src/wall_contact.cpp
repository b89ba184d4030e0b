// The deformable wall's contact compliance and the scene's wall model (wall_contact.h).
#include "vasculab/simulator/wall_contact.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"

namespace vasculab {
namespace {

using Eigen::Vector3d;

void check_options(const WallContactOptions& o) {
  if (o.instrument_steps_per_wall_step < 1)
    throw InputError("instrument_steps_per_wall_step",
                     "is " + std::to_string(o.instrument_steps_per_wall_step) + "; accepted: >= 1");
  if (!(o.patch_radius_mm > 0.0) || !std::isfinite(o.patch_radius_mm))
    throw InputError("patch_radius_mm", "is " + format_number(o.patch_radius_mm) + "; accepted: > 0 mm");
  if (!(o.point_spacing_mm > 0.0) || !std::isfinite(o.point_spacing_mm))
    throw InputError("point_spacing_mm", "is " + format_number(o.point_spacing_mm) + "; accepted: > 0 mm");
  if (o.probes < 1) throw InputError("probes", "is " + std::to_string(o.probes) + "; accepted: >= 1");
}

// the wall's one-step normal displacement at `probe` under node forces `force` (N, per node)
double response_mm(const WallModel& m, WallState& s, const std::vector<Vector3d>& force, int probe, const Vector3d& n) {
  s = init_wall_state(m);
  for (size_t i = 0; i < force.size(); ++i) s.external_force_N[i] = force[i];
  step_wall(m, s);
  return n.dot(s.x_mm[probe] - m.rest_mm[probe]);
}

}  // namespace

double estimate_contact_compliance(const WallModel& m, const WallContactOptions& o, double* point_compliance) {
  check_options(o);
  if (m.lumen_triangles.empty())
    throw InputError("model.lumen_triangles", "is empty; accepted: a wall with lumen faces (tagged kFaceLumenSurface)");
  const int n = m.nodes();
  // per lumen node: its lumped lumen area and its normal out of the lumen (into the wall)
  const double sign = o.facing == LumenTriangleFacing::kIntoLumen ? -1.0 : 1.0;
  std::vector<double> area(n, 0.0);
  std::vector<Vector3d> normal(n, Vector3d::Zero());
  for (const auto& t : m.lumen_triangles) {
    const Vector3d c = (m.rest_mm[t[1]] - m.rest_mm[t[0]]).cross(m.rest_mm[t[2]] - m.rest_mm[t[0]]);
    for (int k = 0; k < 3; ++k) {
      area[t[k]] += c.norm() / 6.0;
      normal[t[k]] += sign * c;  // area-weighted
    }
  }
  std::vector<int> lumen;
  for (int i = 0; i < n; ++i)
    if (area[i] > 0.0 && m.fixed_axes[i] == 0 && normal[i].norm() > 0.0) {
      normal[i].normalize();
      lumen.push_back(i);
    }
  if (lumen.empty())
    throw InputError("model.lumen_triangles", "has no free node; accepted: a wall whose lumen is not all held");
  // probes: farthest-point sampling from the node nearest the lumen's centroid
  Vector3d centroid = Vector3d::Zero();
  for (int i : lumen) centroid += m.rest_mm[i];
  centroid /= static_cast<double>(lumen.size());
  std::vector<double> dist(lumen.size(), std::numeric_limits<double>::infinity());
  size_t next = 0;
  for (size_t k = 0; k < lumen.size(); ++k)
    if ((m.rest_mm[lumen[k]] - centroid).norm() < (m.rest_mm[lumen[next]] - centroid).norm()) next = k;
  const int probes = std::min<int>(o.probes, static_cast<int>(lumen.size()));
  WallState s = init_wall_state(m);
  std::vector<Vector3d> force(n, Vector3d::Zero());
  std::vector<double> point;
  double worst = 0.0;
  const double pressure = 1.0;  // N/mm^2 (the response is linear in it)
  for (int p = 0; p < probes; ++p) {
    const int probe = lumen[next];
    for (size_t k = 0; k < lumen.size(); ++k) dist[k] = std::min(dist[k], (m.rest_mm[lumen[k]] - m.rest_mm[probe]).norm());
    // the patch under a uniform pressure, per point's share of it
    std::fill(force.begin(), force.end(), Vector3d::Zero());
    for (int i : lumen)
      if ((m.rest_mm[i] - m.rest_mm[probe]).norm() <= o.patch_radius_mm) force[i] = pressure * area[i] * normal[i];
    const double u_patch = response_mm(m, s, force, probe, normal[probe]);
    worst = std::max(worst, u_patch / (pressure * o.point_spacing_mm * o.point_spacing_mm));
    // the probe pressed alone by 1 N
    std::fill(force.begin(), force.end(), Vector3d::Zero());
    force[probe] = normal[probe];
    point.push_back(response_mm(m, s, force, probe, normal[probe]));
    next = static_cast<size_t>(std::max_element(dist.begin(), dist.end()) - dist.begin());
  }
  if (point_compliance) {
    std::sort(point.begin(), point.end());
    *point_compliance = point[point.size() / 2];
  }
  return worst;
}

WallContactModel make_wall_contact_model(const WallModel& wall, const WallContactOptions& options) {
  check_options(options);
  WallContactModel w{&wall, WallCoupling(wall, options.instrument_steps_per_wall_step, options.facing), 0.0, 0.0};
  w.compliance_mm_per_N = estimate_contact_compliance(wall, options, &w.point_compliance_mm_per_N);
  return w;
}

WallContactState init_wall_contact_state(const WallContactModel& model) {
  WallContactState s;
  s.wall = init_wall_state(*model.wall);
  s.coupling = model.coupling.make_state(*model.wall, s.wall);
  return s;
}

}  // namespace vasculab
