// Instruments at haptic rate: insertion at the sheath, the implicit step (Newton on the
// incremental potential, banded solves, backtracking line search), wall contact as an SDF
// penalty with stick-anchor Coulomb friction, and the outputs (simulator/PHYSICS.md).
#include "vasculab/simulator/catheter.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <limits>
#include <string>

#include "vasculab/common/error.h"
#include "vasculab/modeller/bundle.h"
#include "vasculab/simulator/rod_hessian.h"

namespace vasculab {

using Eigen::Vector3d;

namespace {

constexpr double kInextensibleEa_N = 1e5;  // effectively inextensible: 1e-5 strain per newton
constexpr double kGramsToMassUnit = 1e-6;  // g -> N s^2 / mm

std::string num(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

Vector3d unit_or_throw(const Vector3d& v, const char* subject, const char* field) {
  const double l = v.norm();
  if (!(l > 0.0) || !std::isfinite(l)) throw InputError(subject, std::string(field) + ": must be a non-zero finite vector");
  return v / l;
}

// parallel transport of v from tangent t0 to tangent t (unit vectors, not opposite)
Vector3d transport(const Vector3d& v, const Vector3d& t0, const Vector3d& t) {
  return v - (t0 + t) * (v.dot(t) / (1.0 + t0.dot(t)));
}

Vector3d insertion_direction(const RodModel& m) { return m.sheath.direction.normalized(); }

// the unit vector perpendicular to the insertion direction towards bend_towards: the ghost
// edge's reference director, so material angle -roll puts the tip's bend plane there
Vector3d roll_reference(const RodModel& m) {
  const Vector3d d0 = insertion_direction(m);
  return (m.sheath.bend_towards - m.sheath.bend_towards.dot(d0) * d0).normalized();
}

int free_count(const RodState& rs) { return 4 * (rs.n - 2); }

// ---- rest state --------------------------------------------------------------------------------

// section data of vertex i (interior, 1..n-2) and edge lengths around it, from the node arc lengths
void refresh_vertex(const RodModel& m, RodState& rs, int i) {
  const double s = rs.node_s_mm[i];
  const double la = s - rs.node_s_mm[i - 1], lb = rs.node_s_mm[i + 1] - s;
  const InstrumentSection& sec = section_at(m.spec, s);
  rs.rest.ei_Nmm2[i - 1] = sec.ei_Nmm2;
  rs.rest.gj_Nmm2[i - 1] = sec.gj_Nmm2;
  // rest turning over the vertex's Voronoi region, as the discrete curvature binormal's length
  // (the first vertex also takes the tip's half edge, so the turning angles sum to the profile's)
  const double lower = i == 1 ? 0.0 : s - 0.5 * la;
  const double phi = rest_turning_angle_rad(m.spec, s + 0.5 * lb) - rest_turning_angle_rad(m.spec, lower);
  rs.rest.kappa_bar[i - 1] = Eigen::Vector2d(2.0 * std::tan(0.5 * phi), 0.0);
  rs.rest.twist_bar[i - 1] = 0.0;
}

void refresh_node(const RodModel& m, RodState& rs, int i) {
  const int n = rs.n;
  const double s = rs.node_s_mm[i];
  const double la = i > 0 ? s - rs.node_s_mm[i - 1] : 0.0, lb = i + 1 < n ? rs.node_s_mm[i + 1] - s : 0.0;
  const InstrumentSection& sec = section_at(m.spec, s);
  const double len = 0.5 * (la + lb);
  rs.node_mass[i] = sec.mass_per_length_g_per_mm * len * kGramsToMassUnit;
  rs.node_drag[i] = sec.fluid_drag_Ns_per_mm2 * len;
  if (i + 1 < n) {
    const InstrumentSection& es = section_at(m.spec, s + 0.5 * lb);
    const double r = 0.5 * es.outer_diameter_mm, ri = 0.5 * es.inner_diameter_mm;
    // thick tube about its axis: m (r^2 + ri^2) / 2 per length
    rs.angle_inertia[i] = es.mass_per_length_g_per_mm * lb * 0.5 * (r * r + ri * ri) * kGramsToMassUnit;
    rs.rest.edge_length_mm[i] = lb;
    rs.rest.ea_N[i] = m.ea_N;
  }
}

// refreshes everything that depends on node arc lengths from node `from` to the end
void refresh_from(const RodModel& m, RodState& rs, int from) {
  const int n = rs.n;
  rs.rest.edge_length_mm.resize(n - 1);
  rs.rest.ea_N.resize(n - 1);
  rs.rest.kappa_bar.resize(n - 2);
  rs.rest.ei_Nmm2.resize(n - 2);
  rs.rest.gj_Nmm2.resize(n - 2);
  rs.rest.twist_bar.resize(n - 2);
  rs.node_mass.resize(n);
  rs.node_drag.resize(n);
  rs.angle_inertia.resize(n - 1);
  from = std::max(0, from);
  for (int i = from; i < n; ++i) refresh_node(m, rs, i);
  for (int i = std::max(1, from); i + 1 < n; ++i) refresh_vertex(m, rs, i);
}

// the node arc lengths of the fixed sheath and ghost nodes follow the depth
void set_tail_arc_lengths(const RodModel& m, RodState& rs) {
  rs.node_s_mm[rs.n - 2] = rs.depth_mm;
  rs.node_s_mm[rs.n - 1] = rs.depth_mm + m.ghost_length_mm;
}

// ---- insertion and removal at the sheath --------------------------------------------------------

double grid_step(const RodModel& m, int k) { return k > 0 ? m.grid_s_mm[k] - m.grid_s_mm[k - 1] : m.grid_s_mm[1]; }

// moves the tail entries (from node k on) of a q-layout vector by `by` nodes
void shift_tail(Eigen::VectorXd& v, int n, int k, int by) {
  const int from = 4 * k, count = 4 * n - 1 - from;
  if (by > 0)
    for (int t = count - 1; t >= 0; --t) v[from + 4 * by + t] = v[from + t];
  else
    for (int t = 0; t < count; ++t) v[from + 4 * by + t] = v[from + t];
}

template <class T>
void insert_at(std::vector<T>& v, int k, const T& value) {
  v.push_back(v.back());  // within capacity: reserved by init_state
  for (int t = static_cast<int>(v.size()) - 2; t > k; --t) v[t] = v[t - 1];
  v[k] = value;
}

template <class T>
void erase_at(std::vector<T>& v, int k) {
  for (size_t t = static_cast<size_t>(k); t + 1 < v.size(); ++t) v[t] = v[t + 1];
  v.pop_back();
}

// adds the next grid node between the last interior node and the sheath, on the straight edge
// joining them, so the shape does not change
void insert_node(const RodModel& m, RodState& rs) {
  const int n = rs.n, k = n - 2;  // new node index; the sheath moves to k + 1
  const double s_new = m.grid_s_mm[k], s_last = rs.node_s_mm[k - 1], s_sheath = rs.node_s_mm[k];
  const double f = (s_new - s_last) / (s_sheath - s_last);
  const Vector3d to_ghost = -insertion_direction(m);
  for (Eigen::VectorXd* v : {&rs.q, &rs.q_prev, &rs.v, &rs.q_old, &rs.v_old}) {
    shift_tail(*v, n, k, 1);
    // node k: on the cubic Hermite curve from node k-1 (along its incoming edge) to the moved
    // sheath (along the clamp's direction), so the curvature near the clamp does not jump when
    // the edge is split; rates by linear interpolation. Edge k's angle: that of edge k-1.
    const Vector3d xa = v->segment<3>(4 * (k - 1)), xb = v->segment<3>(4 * (k + 1));
    const bool positions = v == &rs.q || v == &rs.q_prev || v == &rs.q_old;
    Vector3d p = xa + f * (xb - xa);
    if (positions && k >= 2) {
      const double L = (xb - xa).norm();
      const Vector3d ea = xa - v->segment<3>(4 * (k - 2));
      if (L > 0.0 && ea.norm() > 0.0) {
        const Vector3d ta = ea.normalized();
        const double u = f, u2 = u * u, u3 = u2 * u;
        p = (2 * u3 - 3 * u2 + 1) * xa + (u3 - 2 * u2 + u) * L * ta + (-2 * u3 + 3 * u2) * xb + (u3 - u2) * L * to_ghost;
      }
    }
    v->segment<3>(4 * k) = p;
    (*v)[4 * k + 3] = (*v)[4 * (k - 1) + 3];
  }
  insert_at(rs.node_s_mm, k, s_new);
  insert_at(rs.frames.tangent, k, rs.frames.tangent[k - 1]);
  insert_at(rs.frames.d1, k, rs.frames.d1[k - 1]);
  // vertex k (new, between two collinear edges with one frame) has no reference twist; the
  // sheath vertex keeps its own
  insert_at(rs.frames.twist, k - 1, 0.0);
  // contact slots: the new node and its edge start free; the split edge's midpoint moved
  insert_at(rs.slots, 2 * k, ContactSlot{});
  insert_at(rs.slots, 2 * k, ContactSlot{});
  rs.slots[2 * (k - 1) + 1] = ContactSlot{};
  rs.n = n + 1;
  set_tail_arc_lengths(m, rs);
  refresh_from(m, rs, k - 2);
}

// removes the last interior node; its edges merge into one reaching the sheath, and the sheath
// vertex takes over the removed vertex's reference twist so the material twist is kept
void remove_node(const RodModel& m, RodState& rs) {
  const int n = rs.n, k = n - 3;
  const double removed_twist = rs.frames.twist[k - 1];
  // edge k-1 keeps its angle and now reaches the sheath; the sheath, ghost angle and ghost move down
  for (Eigen::VectorXd* v : {&rs.q, &rs.q_prev, &rs.v, &rs.q_old, &rs.v_old}) shift_tail(*v, n, k + 1, -1);
  erase_at(rs.node_s_mm, k);
  erase_at(rs.frames.tangent, k);
  erase_at(rs.frames.d1, k);
  erase_at(rs.frames.twist, k - 1);
  rs.frames.twist[k - 1] += removed_twist;  // the sheath vertex, now vertex k (stored at k - 1)
  erase_at(rs.slots, 2 * k);
  erase_at(rs.slots, 2 * k);
  rs.slots[2 * (k - 1) + 1] = ContactSlot{};
  rs.n = n - 1;
  set_tail_arc_lengths(m, rs);
  refresh_from(m, rs, k - 2);
}

// grid node k is simulated while the depth reaches past it by a quarter element (add at 0.3,
// drop below 0.2: hysteresis so a depth hovering near a node does not add and drop it each step)
bool want_insert(const RodModel& m, const RodState& rs) {
  const int k = rs.n - 2;
  return k < static_cast<int>(m.grid_s_mm.size()) && rs.depth_mm >= m.grid_s_mm[k] + 0.3 * grid_step(m, k);
}
bool want_remove(const RodModel& m, const RodState& rs) {
  const int k = rs.n - 3;
  return k >= 1 && rs.depth_mm < m.grid_s_mm[k] + 0.2 * grid_step(m, k);
}

// ---- the incremental potential -------------------------------------------------------------------

struct StepContext {
  const RodModel* m;
  const ContactOptions* contact;
  const VesselModel* vessel;
  bool walls;
  double inertia_weight;  // 1 / (beta h^2)
  double drag_weight;     // 1 / h, 0 without damping
  Vector3d tip_force;
  double tip_torque;
  RodHessianMode hessian_mode;
};

double outer_radius(const RodModel& m, double s) { return 0.5 * section_at(m.spec, s).outer_diameter_mm; }

// a contact point: node i (slot 2i) or the midpoint of edge i (slot 2i+1)
struct PointRef {
  int a, b;
  double wa, wb;
};
PointRef point_of_slot(int slot) {
  const int i = slot / 2;
  if (slot % 2 == 0) return {i, i, 1.0, 0.0};
  return {i, i + 1, 0.5, 0.5};
}

Vector3d point_pos(const Eigen::VectorXd& q, const PointRef& p) {
  return p.wa * q.segment<3>(4 * p.a) + p.wb * q.segment<3>(4 * p.b);
}

double slot_arc(const RodState& rs, int slot) {
  const PointRef p = point_of_slot(slot);
  return p.wa * rs.node_s_mm[p.a] + p.wb * rs.node_s_mm[p.b];
}

void add_point_gradient(Eigen::VectorXd& g, const PointRef& p, const Vector3d& f) {
  g.segment<3>(4 * p.a) += p.wa * f;
  if (p.wb != 0.0) g.segment<3>(4 * p.b) += p.wb * f;
}

void add_point_hessian(BandedLdlt& h, const PointRef& p, const Eigen::Matrix3d& k, int nfree) {
  const int ids[2] = {p.a, p.b};
  const double w[2] = {p.wa, p.wb};
  for (int u = 0; u < 2; ++u)
    for (int v = 0; v < 2; ++v) {
      if (w[u] == 0.0 || w[v] == 0.0 || ids[u] < ids[v]) continue;
      if (u == 1 && v == 1 && ids[0] == ids[1]) continue;
      const int bu = 4 * ids[u], bv = 4 * ids[v];
      if (bu >= nfree || bv >= nfree) continue;
      const double s = w[u] * w[v];
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) {
          if (bu == bv && c > r) continue;
          h.add(bu + r, bv + c, s * k(r, c));
        }
    }
}

// the wall's penalty for a penetration g > 0 (mm): k g (1 + g / g0) — the stiffness k for light
// contact, growing with depth so a push of 200 N at the default k still stays within 0.2 mm
constexpr double kPenaltyStiffeningMm = 0.05;
double wall_energy(double k, double g) { return 0.5 * k * g * g + k * g * g * g / (3.0 * kPenaltyStiffeningMm); }
double wall_force(double k, double g) { return k * g * (1.0 + g / kPenaltyStiffeningMm); }
double wall_stiffness(double k, double g) { return k * (1.0 + 2.0 * g / kPenaltyStiffeningMm); }

// friction as a Huber potential of the tangential offset from the anchor: quadratic (stick
// spring) up to the Coulomb force, linear beyond
double friction_term(const StepContext& cx, const ContactSlot& sl, double mu, const Vector3d& p, Vector3d* grad,
                     Eigen::Matrix3d* hess) {
  const double fmax = mu * sl.normal_force_N, kt = cx.contact->friction_stiffness_N_per_mm;
  if (!(fmax > 0.0)) {
    if (grad) grad->setZero();
    if (hess) hess->setZero();
    return 0.0;
  }
  const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - sl.normal * sl.normal.transpose();
  const Vector3d u = P * (p - sl.anchor_mm);
  const double r = u.norm();
  if (kt * r <= fmax) {
    if (grad) *grad = kt * u;
    if (hess) *hess = kt * P;
    return 0.5 * kt * r * r;
  }
  const Vector3d uh = u / r;
  if (grad) *grad = fmax * uh;
  if (hess) *hess = (fmax / r) * (P - uh * uh.transpose());
  return fmax * r - 0.5 * fmax * fmax / kt;
}

// the incremental potential of one rod at q (its active head), with its gradient and
// Gauss-Newton Hessian when asked; throws InputError for a degenerate rod
double potential(const StepContext& cx, RodState& rs, const Eigen::VectorXd& q, Eigen::VectorXd* grad, BandedLdlt* hess) {
  const RodModel& m = *cx.m;
  const int n = rs.n, size = 4 * n - 1, nfree = free_count(rs);
  double phi = 0.0;
  if (hess) {
    hess->resize(size);
    phi = rod_energy_gradient_hessian(rs.rest, q.head(size), rs.frames, grad->head(size), *hess, cx.hessian_mode);
  } else if (grad) {
    phi = rod_energy_gradient_into(rs.rest, q.head(size), rs.frames, grad->head(size));
  } else {
    phi = rod_energy(rs.rest, q.head(size), rs.frames);
  }
  // inertia and drag of the free nodes and angles
  for (int i = 0; i < n - 2; ++i) {
    const double wm = cx.inertia_weight * rs.node_mass[i], wd = cx.drag_weight * rs.node_drag[i];
    const Vector3d dxm = q.segment<3>(4 * i) - rs.q_hat.segment<3>(4 * i);
    const Vector3d dxd = q.segment<3>(4 * i) - rs.q_prev.segment<3>(4 * i);
    phi += 0.5 * wm * dxm.squaredNorm() + 0.5 * wd * dxd.squaredNorm();
    const double wa = cx.inertia_weight * rs.angle_inertia[i];
    const double dth = q[4 * i + 3] - rs.q_hat[4 * i + 3];
    phi += 0.5 * wa * dth * dth;
    if (grad) {
      grad->segment<3>(4 * i) += wm * dxm + wd * dxd;
      (*grad)[4 * i + 3] += wa * dth;
    }
    if (hess) {
      for (int c = 0; c < 3; ++c) hess->add(4 * i + c, 4 * i + c, wm + wd);
      hess->add(4 * i + 3, 4 * i + 3, wa);
    }
  }
  // dead loads at the tip
  phi -= cx.tip_force.dot(q.segment<3>(0));
  phi += cx.tip_torque * q[3];
  if (grad) {
    grad->segment<3>(0) -= cx.tip_force;
    (*grad)[3] += cx.tip_torque;
  }
  // wall contact and friction at the tracked points
  if (cx.walls) {
    const double kw = cx.contact->wall_stiffness_N_per_mm;
    for (int sl = 0; sl < 2 * (n - 2); ++sl) {
      const ContactSlot& slot = rs.slots[sl];
      if (!slot.active) continue;
      const PointRef pr = point_of_slot(sl);
      const Vector3d p = point_pos(q, pr);
      // the wall as the tangent plane of the step's query: smooth within the Newton loop
      const double g = slot.gap_mm - slot.normal.dot(p - slot.queried_at_mm);
      if (g > 0.0) {
        phi += wall_energy(kw, g);
        if (grad) add_point_gradient(*grad, pr, -wall_force(kw, g) * slot.normal);
        if (hess) add_point_hessian(*hess, pr, wall_stiffness(kw, g) * slot.normal * slot.normal.transpose(), nfree);
      }
      const int c = static_cast<int>(section_at(m.spec, slot_arc(rs, sl)).coating);
      const double mu = slot.sliding ? cx.contact->mu_kinetic[c] : cx.contact->mu_static[c];
      Vector3d gf;
      Eigen::Matrix3d hf;
      phi += friction_term(cx, slot, mu, p, grad ? &gf : nullptr, hess ? &hf : nullptr);
      if (grad && slot.normal_force_N > 0.0) add_point_gradient(*grad, pr, gf);
      if (hess && slot.normal_force_N > 0.0) add_point_hessian(*hess, pr, hf, nfree);
    }
  }
  // fixed unknowns (sheath node, ghost angle, ghost node): identity rows
  if (hess) {
    const int bw = hess->bandwidth();
    for (int i = nfree; i < size; ++i)
      for (int j = std::max(0, i - bw); j <= i; ++j) {
        const double v = hess->get(i, j);
        hess->add(i, j, (i == j ? 1.0 : 0.0) - v);
      }
  }
  return phi;
}

// the incremental potential's inertia weight times h^2 for each integrator
double inertia_factor(Integrator integrator, bool has_history) {
  switch (integrator) {
    case Integrator::kBackwardEuler: return 1.0;
    case Integrator::kBdf2: return has_history ? 9.0 / 4.0 : 1.0;
  }
  return 1.0;
}

// ---- one rod's step ------------------------------------------------------------------------------

// the signed distance's gradient by central differences half a voxel wide: continuous in p,
// where the trilinear interpolant's own gradient jumps at every voxel face (a contact resting on
// a face would flip its normal from step to step and never settle). Falls back to `trilinear`.
Vector3d smooth_gradient(const VesselModel& vessel, const Vector3d& p, const Vector3d& trilinear) {
  const Eigen::Vector3d sp = vessel.lumen_sdf().geometry.spacing_mm;
  const double h = 0.5 * sp.minCoeff();
  Vector3d g;
  for (int a = 0; a < 3; ++a) {
    const Vector3d e = Vector3d::Unit(a) * h;
    g[a] = (vessel.sdf_mm(p + e) - vessel.sdf_mm(p - e)) / (2.0 * h);
  }
  return g.allFinite() && g.norm() > 1e-9 ? g : trilinear;
}

// queries one point: tracked (active) when within the margin of the wall, otherwise free with
// its clearance; an active point keeps its anchor
void query_slot(const StepContext& cx, RodState& rs, int sl, const Eigen::VectorXd& q) {
  ContactSlot& slot = rs.slots[sl];
  const PointRef pr = point_of_slot(sl);
  const Vector3d p = point_pos(q, pr);
  Vector3d gs;
  const double d = cx.vessel->sdf_mm(p, gs) + outer_radius(*cx.m, slot_arc(rs, sl));
  if (d > -cx.contact->margin_mm && gs.norm() > 1e-12) {
    if (!slot.active) {
      slot = ContactSlot{};
      slot.active = true;
      slot.anchor_mm = p;
    }
    // the smooth normal where the point touches or nearly does; farther out the trilinear one
    slot.normal = -(d > -0.25 * cx.contact->margin_mm ? smooth_gradient(*cx.vessel, p, gs) : gs).normalized();
    slot.gap_mm = d;
    slot.queried_at_mm = p;
  } else {
    slot = ContactSlot{};
    // free: beyond the margin; it may move until it is half the margin from the wall, so it can
    // always move at least half the margin before the next query
    slot.clearance_mm = std::isfinite(d) ? -d - 0.5 * cx.contact->margin_mm : 0.0;
    slot.queried_at_mm = p;
  }
}

// at the step's start: tracked points are queried again (their tangent planes move with them);
// a free point only once it has used up half of its clearance (or has never been queried)
void update_contact_set(const StepContext& cx, RodState& rs) {
  for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) {
    const ContactSlot& slot = rs.slots[sl];
    if (slot.active || !(slot.clearance_mm > 0.0) ||
        (point_pos(rs.q, point_of_slot(sl)) - slot.queried_at_mm).norm() > 0.5 * slot.clearance_mm)
      query_slot(cx, rs, sl, rs.q);
  }
}

// free points that have used up half their clearance are queried again (and may become active)
void requery_moved(const StepContext& cx, RodState& rs) {
  for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) {
    const ContactSlot& slot = rs.slots[sl];
    if (slot.active) continue;
    const double moved = (point_pos(rs.q, point_of_slot(sl)) - slot.queried_at_mm).norm();
    if (moved > 0.5 * slot.clearance_mm) query_slot(cx, rs, sl, rs.q);  // (clearance >= margin / 2)
  }
}

// the largest step fraction that keeps every free point within its clearance
double free_point_step_limit(const RodState& rs) {
  double alpha = 1.0;
  for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) {
    const ContactSlot& slot = rs.slots[sl];
    if (slot.active) continue;
    const PointRef pr = point_of_slot(sl);
    const double dp = point_pos(rs.dq, pr).norm();
    if (!(dp > 0.0)) continue;
    const double room = slot.clearance_mm - (point_pos(rs.q, pr) - slot.queried_at_mm).norm();
    alpha = std::min(alpha, std::max(room, 0.0) / dp);
  }
  return alpha;
}

// after the step: the normal forces, the friction return map (stick, slip, re-stick)
void finish_contacts(const StepContext& cx, RodState& rs) {
  const double kw = cx.contact->wall_stiffness_N_per_mm, kt = cx.contact->friction_stiffness_N_per_mm;
  for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) {
    ContactSlot& slot = rs.slots[sl];
    if (!slot.active) continue;
    const PointRef pr = point_of_slot(sl);
    const Vector3d p = point_pos(rs.q, pr);
    const double s = slot_arc(rs, sl);
    const double g = slot.gap_mm - slot.normal.dot(p - slot.queried_at_mm);
    const double nf = g > 0.0 ? wall_force(kw, g) : 0.0;
    const int c = static_cast<int>(section_at(cx.m->spec, s).coating);
    const double mus = cx.contact->mu_static[c], muk = cx.contact->mu_kinetic[c];
    // the friction this step applied (lagged normal force, anchor before the update)
    Vector3d gf;
    friction_term(cx, slot, slot.sliding ? muk : mus, p, &gf, nullptr);
    slot.friction_force_N = -gf;
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - slot.normal * slot.normal.transpose();
    const Vector3d u = P * (p - slot.anchor_mm);
    const double r = u.norm();
    const double trail_start = 2.0 * muk * slot.normal_force_N / kt;  // where a sliding anchor trailed
    if (nf <= 0.0) {
      slot.sliding = false;
      slot.anchor_mm = p;  // free: the anchor follows
    } else if (!slot.sliding ? kt * r > mus * nf : r > trail_start * (1.0 + 1e-9) + 1e-12) {
      // sliding (it broke loose, or kept moving away from its anchor): the anchor trails at twice
      // the stick spring's Coulomb stretch, so the next step starts inside the potential's linear
      // (constant-force) part, not on its kink
      slot.sliding = true;
      slot.anchor_mm = p - u * (2.0 * muk * nf / (kt * r));
    } else if (slot.sliding) {
      // it stopped (or turned back): it sticks, its spring holding the kinetic force it had
      slot.sliding = false;
      if (r > 0.0) slot.anchor_mm = p - u * (std::min(r, muk * nf / kt) / r);
    }
    slot.normal_force_N = nf;
  }
}

// moves the material by `delta_mm` along the line the rod forms now, keeping every edge's
// length: the node next to the sheath goes to the point of that line at its edge's length plus
// delta from the sheath, and each next node to the first point further along at its edge's length
// from the node placed before it (follow the leader; beyond the tip the line continues along the
// tip's direction). Reads q_prev, writes q. O(n), no allocation.
void slide_along(RodState& rs, double delta_mm) {
  if (delta_mm == 0.0) return;
  const int n = rs.n;
  const Eigen::VectorXd& x = rs.q_prev;
  auto node = [&](int i) { return Vector3d(x.segment<3>(4 * i)); };
  // the line: segment k runs from old node k+1 to old node k (k = n-3 .. 0), then a ray beyond
  // node 0; a point on it is (k, t)
  int k = n - 3;
  double t = 0.0;
  Vector3d c = node(n - 2);  // the sheath, fixed
  for (int i = n - 3; i >= 0; --i) {
    double l = (node(i + 1) - node(i)).norm();
    if (i == n - 3) l = std::max(l + delta_mm, 1e-3);
    // first point at distance l from c, from (k, t) on
    bool found = false;
    for (; !found; --k, t = 0.0) {
      const bool ray = k < 0;
      const Vector3d a = ray ? node(0) : node(k + 1);
      Vector3d d = ray ? Vector3d(node(0) - node(1)) : Vector3d(node(k) - node(k + 1));
      if (ray) d.normalize();
      // |a + s d - c|^2 = l^2 for s >= t (s <= 1 on a segment)
      const Vector3d w = a - c;
      const double A = d.squaredNorm(), B = 2.0 * w.dot(d), C = w.squaredNorm() - l * l;
      const double disc = B * B - 4.0 * A * C;
      if (A > 0.0 && disc >= 0.0) {
        const double sq = std::sqrt(disc);
        const double s1 = (-B - sq) / (2.0 * A), s2 = (-B + sq) / (2.0 * A);
        for (double sv : {s1, s2})
          if (sv >= t - 1e-12 && (ray || sv <= 1.0)) {
            t = std::max(sv, t);
            found = true;
            break;
          }
      }
      if (found) {
        c = a + t * d;
        rs.q.segment<3>(4 * i) = c;
        if (ray) k = -1;
        break;
      }
      if (ray) {  // cannot happen for l > 0 from a point behind the ray's start; keep the node
        rs.q.segment<3>(4 * i) = node(i);
        c = node(i);
        found = true;
        break;
      }
    }
  }
}

// moves the proximal end to this step's depth and roll; true when an input was rate-limited
bool apply_inputs(const RodModel& m, const SolverOptions& so, const InstrumentInput& in, RodState& rs) {
  bool limited = false;
  const double h = so.dt_s;
  const double max_dd = so.max_insertion_speed_mm_per_s * h, max_dr = so.max_roll_speed_rad_per_s * h;
  double dd = in.depth_mode == InstrumentInput::Mode::kPosition ? in.depth_mm - rs.depth_mm : in.depth_speed_mm_per_s * h;
  double dr = in.roll_mode == InstrumentInput::Mode::kPosition ? in.roll_rad - rs.roll_rad : in.roll_speed_rad_per_s * h;
  if (!std::isfinite(dd)) dd = 0.0, limited = true;
  if (!std::isfinite(dr)) dr = 0.0, limited = true;
  if (std::abs(dd) > max_dd) dd = std::copysign(max_dd, dd), limited = true;
  if (std::abs(dr) > max_dr) dr = std::copysign(max_dr, dr), limited = true;
  const double min_depth = 0.5 * grid_step(m, 1), max_depth = m.spec.total_length_mm - m.ghost_length_mm;
  rs.depth_mm = std::clamp(rs.depth_mm + dd, min_depth, max_depth);
  rs.roll_rad += dr;
  return limited;
}

// the fixed unknowns: sheath node at the access point, ghost node behind it, ghost angle = -roll
void set_fixed(const RodModel& m, RodState& rs, Eigen::VectorXd& q) {
  const int n = rs.n;
  const Vector3d d0 = insertion_direction(m);
  q.segment<3>(4 * (n - 2)) = m.sheath.point_mm;
  q[4 * (n - 2) + 3] = -rs.roll_rad;
  q.segment<3>(4 * (n - 1)) = m.sheath.point_mm - m.ghost_length_mm * d0;
}

// returns false when the solve failed (degenerate rod)
bool solve_rod(const InstrumentModel& model, const StepContext& cx, RodState& rs, StepStats& stats) {
  const SolverOptions& so = model.solver;
  const int n = rs.n, size = 4 * n - 1, nfree = free_count(rs);
  const double h = so.dt_s;
  // the inertial prediction
  // the inertial prediction: backward Euler q_n + h v_n; BDF2 from the two previous states
  const bool bdf2 = !so.quasi_static && so.integrator == Integrator::kBdf2 && rs.has_history;
  for (int t = 0; t < size; ++t)
    rs.q_hat[t] = bdf2 ? (4.0 * rs.q_prev[t] - rs.q_old[t]) / 3.0 + (2.0 * h / 9.0) * (4.0 * rs.v[t] - rs.v_old[t])
                       : rs.q_prev[t] + h * rs.v[t];
  set_fixed(*cx.m, rs, rs.q);
  double residual = std::numeric_limits<double>::infinity();
  int it = 0;
  // after a full Newton step the next iteration reuses the factorisation (a chord step: no
  // assembly, no factorisation); a chord step the line search rejects is retried with a fresh one
  bool reuse_factorisation = false;
  for (;; ++it) {
    // the gradient first: the Hessian (several times its cost) only when another step follows
    const double phi = potential(cx, rs, rs.q, &rs.grad, nullptr);
    residual = rs.grad.head(nfree).cwiseAbs().maxCoeff();
    if (!std::isfinite(phi) || !std::isfinite(residual)) return false;
    // at least one Newton step every step: a residual under the tolerance still acts, so a slow
    // drift (a rod turning in free space) is never frozen by the stopping rule
    if ((it > 0 && residual <= so.force_tolerance_N) || it >= so.max_newton_iterations) break;
    if (!reuse_factorisation) {
      potential(cx, rs, rs.q, &rs.grad, &rs.hessian);
      // an indefinite Hessian (a compressed or pre-curved rod far from rest) gets a growing
      // diagonal shift until it factorises without raised pivots (Levenberg-Marquardt)
      double max_diag = 0.0;
      for (int t = 0; t < nfree; ++t) max_diag = std::max(max_diag, rs.hessian.get(t, t));
      double shift = 0.0;
      for (int attempt = 0; rs.hessian.factorize(1e-10) > 0 && attempt < 8; ++attempt) {
        shift = shift == 0.0 ? 1e-8 * max_diag : shift * 10.0;
        potential(cx, rs, rs.q, &rs.grad, &rs.hessian);
        for (int t = 0; t < nfree; ++t) rs.hessian.add(t, t, shift);
      }
    }
    rs.dq.head(size) = -rs.grad.head(size);
    rs.dq.segment(nfree, size - nfree).setZero();
    rs.hessian.solve(rs.dq.data());
    // backtracking line search on the potential
    const double slope = rs.grad.head(nfree).dot(rs.dq.head(nfree));
    double alpha = cx.walls ? std::max(free_point_step_limit(rs), 1e-6) : 1.0;
    bool accepted = false;
    for (int ls = 0; ls < 12; ++ls, alpha *= 0.5) {
      rs.q_trial.head(size) = rs.q.head(size) + alpha * rs.dq.head(size);
      double trial = std::numeric_limits<double>::infinity();
      try {
        trial = potential(cx, rs, rs.q_trial, nullptr, nullptr);
      } catch (const std::exception&) {
        trial = std::numeric_limits<double>::infinity();
      }
      if (std::isfinite(trial) && trial <= phi + 1e-4 * alpha * std::min(slope, 0.0) + 1e-12 * std::abs(phi)) {
        accepted = true;
        break;
      }
    }
    if (!accepted) {
      if (!reuse_factorisation) break;
      reuse_factorisation = false;  // the old matrix misled: assemble a fresh one and retry
      continue;
    }
    rs.q.head(size) = rs.q_trial.head(size);
    if (cx.walls) requery_moved(cx, rs);
    reuse_factorisation = so.reuse_factorisation && alpha == 1.0 && !reuse_factorisation;
  }
  stats.newton_iterations += it;
  stats.residual_N = std::max(stats.residual_N, residual);
  if (residual > so.force_tolerance_N) ++stats.unconverged_steps;
  // rates
  if (so.integrator == Integrator::kBdf2) {
    // v_n+1 from the three states; the history moves on by one step
    for (int t = 0; t < size; ++t) {
      const double v_new = bdf2 ? (3.0 * rs.q[t] - 4.0 * rs.q_prev[t] + rs.q_old[t]) / (2.0 * h) : (rs.q[t] - rs.q_prev[t]) / h;
      rs.v_old[t] = rs.v[t];
      rs.q_old[t] = rs.q_prev[t];
      rs.v[t] = so.quasi_static ? 0.0 : v_new;
    }
    rs.has_history = !so.quasi_static;
  } else {
    for (int t = 0; t < size; ++t) rs.v[t] = so.quasi_static ? 0.0 : (rs.q[t] - rs.q_prev[t]) / h;
  }
  for (int t = nfree; t < size; ++t) rs.v[t] = 0.0;
  // the clamp's reaction: what the operator pushes and twists against
  const Vector3d d0 = insertion_direction(*cx.m);
  rs.axial_force_N = (rs.grad.segment<3>(4 * (n - 2)) + rs.grad.segment<3>(4 * (n - 1))).dot(d0);
  rs.torque_Nmm = -rs.grad[4 * (n - 2) + 3];
  rod_update_frames(rs.q.head(size), rs.frames);
  return true;
}

// places the active nodes at `pos` (n, tip first, ending with the sheath and ghost), untwisted:
// the ghost edge's director is the roll reference and the others its parallel transport, every
// material angle -roll; velocities zero
void set_positions(const RodModel& m, RodState& rs, const std::vector<Vector3d>& pos) {
  const int n = rs.n;
  const Vector3d b = roll_reference(m);
  rs.frames.tangent.resize(n - 1);
  rs.frames.d1.resize(n - 1);
  rs.frames.twist.assign(n - 2, 0.0);
  for (int j = n - 2; j >= 0; --j) {
    rs.frames.tangent[j] = (pos[j + 1] - pos[j]).normalized();
    rs.frames.d1[j] = j == n - 2 ? b : transport(rs.frames.d1[j + 1], rs.frames.tangent[j + 1], rs.frames.tangent[j]).normalized();
  }
  for (int i = 0; i < n; ++i) {
    rs.q.segment<3>(4 * i) = pos[i];
    if (i + 1 < n) rs.q[4 * i + 3] = -rs.roll_rad;
  }
  const int size = 4 * n - 1;
  rs.q_prev.head(size) = rs.q.head(size);
  rs.v.head(size).setZero();
  rs.has_history = false;
  for (ContactSlot& sl : rs.slots) sl = ContactSlot{};
}

}  // namespace

void place_rod_along(const InstrumentModel& model, SimState& state, int r, const std::vector<Vector3d>& path_mm) {
  const RodModel& m = model.rods.at(static_cast<size_t>(r));
  RodState& rs = state.rods.at(static_cast<size_t>(r));
  if (path_mm.size() < 2) throw InputError("path", std::to_string(path_mm.size()) + " points: accepted at least 2");
  if ((path_mm.front() - m.sheath.point_mm).norm() > 1e-6)
    throw InputError("path", "starts " + num((path_mm.front() - m.sheath.point_mm).norm()) + " mm from the sheath point: it must start there");
  double total = 0.0;
  for (size_t k = 1; k < path_mm.size(); ++k) total += (path_mm[k] - path_mm[k - 1]).norm();
  if (total + 1e-9 < rs.depth_mm)
    throw InputError("path", "is " + num(total) + " mm long: accepted at least the inserted depth, " + num(rs.depth_mm) + " mm");
  const int n = rs.n;
  std::vector<Vector3d> pos(n);
  pos[n - 1] = m.sheath.point_mm - m.ghost_length_mm * insertion_direction(m);
  // node i at arc length depth - s_i along the path
  size_t seg = 1;
  double seg_start = 0.0;
  for (int i = n - 2; i >= 0; --i) {
    const double want = rs.depth_mm - rs.node_s_mm[i];
    while (seg + 1 < path_mm.size() && seg_start + (path_mm[seg] - path_mm[seg - 1]).norm() < want) {
      seg_start += (path_mm[seg] - path_mm[seg - 1]).norm();
      ++seg;
    }
    const double len = (path_mm[seg] - path_mm[seg - 1]).norm();
    const double f = len > 0.0 ? std::clamp((want - seg_start) / len, 0.0, 1.0) : 0.0;
    pos[i] = path_mm[seg - 1] + f * (path_mm[seg] - path_mm[seg - 1]);
  }
  pos[n - 2] = m.sheath.point_mm;
  set_positions(m, rs, pos);
}

// ---- model -----------------------------------------------------------------------------------------

RodModel make_rod_model(const InstrumentSpec& spec, const Sheath& sheath, const RodDiscretisation& disc) {
  if (!(disc.tip_element_mm > 0.0 && disc.tip_element_mm <= 5.0))
    throw InputError("discretisation", "tip_element_mm: " + num(disc.tip_element_mm) + " is out of range: accepted (0, 5] mm");
  if (!(disc.fine_length_mm >= 0.0))
    throw InputError("discretisation", "fine_length_mm: " + num(disc.fine_length_mm) + " must be >= 0 mm");
  if (!(disc.proximal_element_mm >= disc.tip_element_mm && disc.proximal_element_mm <= 10.0))
    throw InputError("discretisation", "proximal_element_mm: " + num(disc.proximal_element_mm) +
                                           " is out of range: accepted tip_element_mm (" + num(disc.tip_element_mm) + ") to 10 mm");
  if (disc.max_nodes != 0 && disc.max_nodes < 4)
    throw InputError("discretisation", "max_nodes: " + std::to_string(disc.max_nodes) + ": accepted 0 (automatic) or >= 4");
  if (spec.sections.empty() || !(spec.total_length_mm > 2.0))
    throw InputError("instrument", spec.id + ": has no sections or is shorter than 2 mm");
  RodModel m;
  m.spec = spec;
  m.discretisation = disc;
  m.sheath = sheath;
  m.sheath.direction = unit_or_throw(sheath.direction, "sheath", "direction");
  const Vector3d b = sheath.bend_towards - sheath.bend_towards.dot(m.sheath.direction) * m.sheath.direction;
  if (!(b.norm() > 1e-6 * std::max(1.0, sheath.bend_towards.norm())))
    throw InputError("sheath", "bend_towards: must not be parallel to the insertion direction");
  m.sheath.bend_towards = b.normalized();
  if (!m.sheath.point_mm.allFinite()) throw InputError("sheath", "point_mm: must be finite");
  // a short ghost edge: the clamp acts at the sheath point, not half an element behind it (the
  // sheath vertex's Voronoi region reaches half the ghost edge back)
  m.ghost_length_mm = 0.1 * disc.tip_element_mm;
  m.ea_N = spec.axial.kind == AxialModel::Kind::kStiff ? spec.axial.ea_N : kInextensibleEa_N;
  // the grid: fine from the tip, then coarse, ending where the ghost edge still fits
  const double end = spec.total_length_mm - m.ghost_length_mm;
  m.grid_s_mm.push_back(0.0);
  while (m.grid_s_mm.back() < end - 1e-9) {
    const double s = m.grid_s_mm.back();
    const double hstep = s + 1e-9 < disc.fine_length_mm ? disc.tip_element_mm : disc.proximal_element_mm;
    m.grid_s_mm.push_back(std::min(end, s + hstep));
    if (end - m.grid_s_mm.back() < 0.3 * hstep && m.grid_s_mm.back() < end) m.grid_s_mm.back() = end;
  }
  const int all = static_cast<int>(m.grid_s_mm.size()) + 2;
  m.capacity_nodes = disc.max_nodes > 0 ? std::min(disc.max_nodes, all) : all;
  return m;
}

void validate_options(const ContactOptions& c, const SolverOptions& s) {
  auto positive = [](double v, const char* subject, const char* field) {
    if (!(v > 0.0) || !std::isfinite(v)) throw InputError(subject, std::string(field) + ": " + num(v) + " must be > 0");
  };
  positive(c.wall_stiffness_N_per_mm, "contact", "wall_stiffness_N_per_mm");
  positive(c.friction_stiffness_N_per_mm, "contact", "friction_stiffness_N_per_mm");
  positive(c.event_force_N, "contact", "event_force_N");
  if (!(c.margin_mm >= 0.0)) throw InputError("contact", "margin_mm: " + num(c.margin_mm) + " must be >= 0");
  for (int k = 0; k < 4; ++k)
    if (!(c.mu_kinetic[k] >= 0.0 && c.mu_static[k] >= c.mu_kinetic[k]))
      throw InputError("contact", "mu_static/mu_kinetic[" + std::to_string(k) + "]: " + num(c.mu_static[k]) + "/" +
                                      num(c.mu_kinetic[k]) + ": accepted static >= kinetic >= 0");
  if (!(s.dt_s > 0.0 && s.dt_s <= 0.05)) throw InputError("solver", "dt_s: " + num(s.dt_s) + " is out of range: accepted (0, 0.05] s");
  if (s.max_newton_iterations < 1)
    throw InputError("solver", "max_newton_iterations: " + std::to_string(s.max_newton_iterations) + " must be >= 1");
  positive(s.force_tolerance_N, "solver", "force_tolerance_N");
  positive(s.max_insertion_speed_mm_per_s, "solver", "max_insertion_speed_mm_per_s");
  positive(s.max_roll_speed_rad_per_s, "solver", "max_roll_speed_rad_per_s");
}

SimState init_state(const InstrumentModel& model, const std::vector<double>& depth_mm, const std::vector<double>& roll_rad,
                    InitialShape shape) {
  validate_options(model.contact, model.solver);
  if (depth_mm.size() != model.rods.size())
    throw InputError("initial depth", std::to_string(depth_mm.size()) + " values for " + std::to_string(model.rods.size()) +
                                          " instruments: give one each");
  if (!roll_rad.empty() && roll_rad.size() != model.rods.size())
    throw InputError("initial roll", std::to_string(roll_rad.size()) + " values for " + std::to_string(model.rods.size()) +
                                         " instruments: give one each, or none");
  SimState st;
  size_t contact_capacity = 0;
  for (size_t r = 0; r < model.rods.size(); ++r) {
    const RodModel& m = model.rods[r];
    const double depth = depth_mm[r];
    const double min_depth = 0.5 * grid_step(m, 1), max_depth = m.spec.total_length_mm - m.ghost_length_mm;
    if (!(depth >= min_depth && depth <= max_depth))
      throw InputError("initial depth", m.spec.id + ": " + num(depth) + " mm is out of range: accepted " + num(min_depth) + " to " +
                                            num(max_depth) + " mm");
    RodState rs;
    const int cap = m.capacity_nodes;
    rs.depth_mm = depth;
    rs.roll_rad = roll_rad.empty() ? 0.0 : roll_rad[r];
    // active nodes: the grid nodes the depth reaches past by a quarter element
    int count = 1;
    while (count < static_cast<int>(m.grid_s_mm.size()) && m.grid_s_mm[count] + 0.25 * grid_step(m, count) <= depth) ++count;
    if (count + 2 > cap)
      throw InputError("initial depth", m.spec.id + ": " + num(depth) + " mm needs " + std::to_string(count + 2) +
                                            " nodes; the pool holds " + std::to_string(cap));
    rs.n = count + 2;
    const size_t qcap = static_cast<size_t>(4 * cap - 1);
    for (Eigen::VectorXd* v : {&rs.q, &rs.q_prev, &rs.v, &rs.q_old, &rs.v_old, &rs.grad, &rs.dq, &rs.q_trial, &rs.q_hat})
      v->setZero(qcap);
    rs.node_s_mm.reserve(cap);
    rs.node_s_mm.assign(m.grid_s_mm.begin(), m.grid_s_mm.begin() + count);
    rs.node_s_mm.push_back(0.0);
    rs.node_s_mm.push_back(0.0);
    set_tail_arc_lengths(m, rs);
    rs.rest.edge_length_mm.reserve(cap);
    rs.rest.ea_N.reserve(cap);
    rs.rest.kappa_bar.reserve(cap);
    rs.rest.ei_Nmm2.reserve(cap);
    rs.rest.gj_Nmm2.reserve(cap);
    rs.rest.twist_bar.reserve(cap);
    rs.node_mass.reserve(cap);
    rs.node_drag.reserve(cap);
    rs.angle_inertia.reserve(cap);
    rs.frames.tangent.reserve(cap);
    rs.frames.d1.reserve(cap);
    rs.frames.twist.reserve(cap);
    rs.slots.reserve(2 * static_cast<size_t>(cap));
    refresh_from(m, rs, 0);
    // the rest shape, laid out from the sheath towards the tip: the direction turns towards the
    // material director m1 by each vertex's rest turning angle
    const int n = rs.n;
    const Vector3d d0 = insertion_direction(m), b = roll_reference(m);
    const Eigen::AngleAxisd roll(rs.roll_rad, d0);
    Vector3d u = d0, m1 = roll * b;
    Vector3d x = m.sheath.point_mm;
    std::vector<Vector3d> pos(n);
    pos[n - 1] = m.sheath.point_mm - m.ghost_length_mm * d0;
    pos[n - 2] = x;
    for (int i = n - 2; i >= 1; --i) {
      const double phi = shape == InitialShape::kStraight ? 0.0 : 2.0 * std::atan(0.5 * rs.rest.kappa_bar[i - 1].x());
      const Vector3d un = std::cos(phi) * u + std::sin(phi) * m1;
      m1 = std::cos(phi) * m1 - std::sin(phi) * u;
      u = un;
      x += u * (rs.node_s_mm[i] - rs.node_s_mm[i - 1]);
      pos[i - 1] = x;
    }
    set_positions(m, rs, pos);
    rs.slots.assign(2 * static_cast<size_t>(n), ContactSlot{});
    rs.hessian = BandedLdlt(4 * cap - 1, kRodHessianBandwidth);
    contact_capacity += 2 * static_cast<size_t>(cap);
    st.rods.push_back(std::move(rs));
  }
  st.contacts.resize(contact_capacity);
  return st;
}

// ---- the step --------------------------------------------------------------------------------------

void step(const InstrumentModel& model, const VesselModel& vessel, const Inputs& inputs, SimState& state) {
  const SolverOptions& so = model.solver;
  StepStats& stats = state.stats;
  stats.newton_iterations = 0;
  stats.residual_N = 0.0;
  bool limited = false;
  const bool walls = model.contact.enabled && vessel.has_lumen();
  const double h = so.dt_s;
  state.contact_count = 0;
  stats.wall_events = 0;
  stats.max_wall_force_N = 0.0;
  for (size_t r = 0; r < model.rods.size() && r < state.rods.size(); ++r) {
    const RodModel& m = model.rods[r];
    RodState& rs = state.rods[r];
    const InstrumentInput none{};
    const InstrumentInput& in = r < inputs.instruments.size() ? inputs.instruments[r] : none;
    const double depth_before = rs.depth_mm;
    limited |= apply_inputs(m, so, in, rs);
    // the material slides along the rod's current line by the depth change: the Newton loop
    // starts from there (q_prev keeps where each material node was)
    rs.q_prev.head(4 * rs.n - 1) = rs.q.head(4 * rs.n - 1);
    slide_along(rs, rs.depth_mm - depth_before);
    // nodes enter or leave at the sheath
    while (want_insert(m, rs)) {
      if (rs.n >= m.capacity_nodes) {
        ++stats.pool_full_steps;
        rs.depth_mm = std::min(rs.depth_mm, m.grid_s_mm[rs.n - 2] + 0.25 * grid_step(m, rs.n - 2));
        break;
      }
      insert_node(m, rs);
    }
    while (want_remove(m, rs)) remove_node(m, rs);
    set_tail_arc_lengths(m, rs);
    refresh_from(m, rs, rs.n - 3);
    const int size = 4 * rs.n - 1;
    StepContext cx{&m, &model.contact, &vessel, walls,
                   so.quasi_static ? 0.0 : inertia_factor(so.integrator, rs.has_history) / (h * h),
                   so.damping && !so.quasi_static ? 1.0 / h : 0.0, in.tip_force_N, in.tip_torque_Nmm,
                   so.exact_hessian ? RodHessianMode::kExact : RodHessianMode::kGaussNewton};
    bool ok = true;
    try {
      if (walls) update_contact_set(cx, rs);
      ok = solve_rod(model, cx, rs, stats);
      if (ok && walls) finish_contacts(cx, rs);
    } catch (const std::exception&) {
      ok = false;
    }
    if (!ok) {
      // roll back: the rod stays where it was, at rest
      ++stats.solver_failures;
      rs.q.head(size) = rs.q_prev.head(size);
      rs.v.head(size).setZero();
      rs.has_history = false;
      for (ContactSlot& s : rs.slots) s = ContactSlot{};
    }
    // outputs
    rs.tip_mm = rs.q.segment<3>(0);
    rs.tip_direction = (rs.q.segment<3>(0) - rs.q.segment<3>(4)).normalized();
    if (walls) {
      for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) {
        const ContactSlot& slot = rs.slots[sl];
        if (!slot.active || !(slot.normal_force_N > 0.0)) continue;
        if (state.contact_count >= static_cast<int>(state.contacts.size())) break;
        RodContact& c = state.contacts[state.contact_count++];
        const PointRef pr = point_of_slot(sl);
        c.rod = static_cast<int>(r);
        c.s_mm = slot_arc(rs, sl);
        c.point_mm = point_pos(rs.q, pr);
        c.normal = slot.normal;
        c.normal_force_N = slot.normal_force_N;
        c.friction_force_N = slot.friction_force_N;
        c.sliding = slot.sliding;
        stats.max_wall_force_N = std::max(stats.max_wall_force_N, c.normal_force_N);
        if (c.normal_force_N > model.contact.event_force_N) ++stats.wall_events;
      }
    }
  }
  stats.contacts = state.contact_count;
  if (limited) ++stats.rate_limited_steps;
  state.time_s += h;
  ++state.steps;
}

std::vector<Vector3d> rod_positions(const SimState& state, int r) {
  const RodState& rs = state.rods.at(static_cast<size_t>(r));
  std::vector<Vector3d> x(static_cast<size_t>(rs.n - 1));
  for (int i = 0; i + 1 < rs.n; ++i) x[i] = rs.q.segment<3>(4 * i);
  return x;
}

double rod_mechanical_energy(const InstrumentModel& model, const SimState& state, int r) {
  (void)model;
  const RodState& rs = state.rods.at(static_cast<size_t>(r));
  const int size = 4 * rs.n - 1;
  double e = rod_energy(rs.rest, rs.q.head(size), rs.frames);
  for (int i = 0; i < rs.n - 2; ++i) {
    e += 0.5 * rs.node_mass[i] * rs.v.segment<3>(4 * i).squaredNorm();
    e += 0.5 * rs.angle_inertia[i] * rs.v[4 * i + 3] * rs.v[4 * i + 3];
  }
  return e;
}

}  // namespace vasculab
