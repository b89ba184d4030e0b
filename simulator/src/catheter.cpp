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
#include "vasculab/common/strings.h"
#include "vasculab/modeller/bundle.h"
#include "vasculab/simulator/rod_hessian.h"
#include "vasculab/simulator/wall_contact.h"

namespace vasculab {

using Eigen::Vector3d;

namespace {

constexpr double kInextensibleEa_N = 1e5;  // effectively inextensible: 1e-5 strain per newton
constexpr double kGramsToMassUnit = 1e-6;  // g -> N s^2 / mm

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
  // the sheath's material arc length is this step's depth (node_s_mm's tail still holds the last
  // step's until set_tail_arc_lengths): the edge from node k - 1 already has that length
  const double s_new = m.grid_s_mm[k], s_last = rs.node_s_mm[k - 1], s_sheath = rs.depth_mm;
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
  insert_at(rs.links, 2 * k, CoaxialLink{});
  insert_at(rs.links, 2 * k, CoaxialLink{});
  rs.links[2 * (k - 1) + 1] = CoaxialLink{};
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
  erase_at(rs.links, 2 * k);
  erase_at(rs.links, 2 * k);
  rs.links[2 * (k - 1) + 1] = CoaxialLink{};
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
  double internal_damping = 0.0;  // tau / h (Kelvin-Voigt, stiffness-proportional), 0 without damping
  Vector3d tip_force;
  double tip_torque;
  RodHessianMode hessian_mode;
  // coaxial: the instrument this one runs inside (its links), and the one running inside it
  const RodState* outer = nullptr;
  const RodState* inner = nullptr;
  // true when the pair is solved together: the links are then pair_coupling's, not potential's
  bool pair = false;
  // a deformable wall (or null): its model and state, the interpolation phase of this step, and
  // how far it may have moved into the lumen (its largest displacement, plus a tenth of the margin)
  const WallContactModel* wall = nullptr;
  const WallContactState* wall_state = nullptr;
  double wall_phase = 1.0;
  double wall_give_mm = 0.0;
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

// the normal penalty at an active point whose tangent-plane gap is g: energy (N mm), force (N)
// and stiffness (N/mm) for g > 0. On the deformable wall the contact spring acts in series with
// the wall's compliance c at the point: the wall gives c (f - f_ref) more under a force f than
// under the f_ref it has already been given, so the spring's own compression d solves
// g + c f_ref = d + c f(d), f(d) the rigid law. The energy is the spring's plus c f^2 / 2 (its
// derivative in g is f), the stiffness f' / (1 + c f'). At rest (f = f_ref) this is the rigid law
// against the deformed wall; the series form is what keeps the staggered exchange with a soft
// wall stable (WALL.md)
struct Penalty {
  double g, energy = 0.0, force = 0.0, stiffness = 0.0;
};
Penalty normal_penalty(const StepContext& cx, const ContactSlot& slot, double g) {
  const double k = cx.contact->wall_stiffness_N_per_mm;
  const double c = cx.wall && slot.wall_triangle >= 0 ? cx.wall->compliance_mm_per_N : 0.0;
  Penalty p{g + c * slot.wall_force_ref_N};
  if (!(p.g > 0.0)) return p;
  // d from c k d^2 / g0 + (1 + c k) d - g = 0, in the form that stays exact as c -> 0
  const double a = c * k / kPenaltyStiffeningMm, b = 1.0 + c * k;
  const double d = 2.0 * p.g / (b + std::sqrt(b * b + 4.0 * a * p.g));
  p.force = wall_force(k, d);
  const double fd = wall_stiffness(k, d);
  p.energy = wall_energy(k, d) + 0.5 * c * p.force * p.force;
  p.stiffness = fd / (1.0 + c * fd);
  return p;
}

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

// ---- coaxial coupling -------------------------------------------------------------------------------

// a point on edge `edge` of a rod at fraction t (0: node edge, 1: node edge + 1)
Vector3d edge_point(const Eigen::VectorXd& q, int edge, double t) {
  return (1.0 - t) * q.segment<3>(4 * edge) + t * q.segment<3>(4 * (edge + 1));
}
PointRef edge_ref(int edge, double t) { return {edge, edge + 1, 1.0 - t, t}; }

// the edge holding material arc length s of a rod (its edges from the tip up to the sheath), and
// the fraction along it; s is clamped to [0, the sheath's arc length]
void edge_at_arc(const RodState& rs, double s, int& edge, double& t) {
  const int last = rs.n - 3;  // the edge into the sheath
  const auto begin = rs.node_s_mm.begin();
  int e = static_cast<int>(std::upper_bound(begin, begin + (rs.n - 1), s) - begin) - 1;
  e = std::clamp(e, 0, last);
  const double s0 = rs.node_s_mm[e], s1 = rs.node_s_mm[e + 1];
  edge = e;
  t = s1 > s0 ? std::clamp((s - s0) / (s1 - s0), 0.0, 1.0) : 0.0;
}

// the smallest lumen of an instrument and its largest outer diameter, over its sections
double min_inner_diameter(const InstrumentSpec& spec) {
  double d = std::numeric_limits<double>::infinity();
  for (const InstrumentSection& sec : spec.sections) d = std::min(d, sec.inner_diameter_mm);
  return d;
}
double max_outer_diameter(const InstrumentSpec& spec) {
  double d = 0.0;
  for (const InstrumentSection& sec : spec.sections) d = std::max(d, sec.outer_diameter_mm);
  return d;
}

// the projection of inner point `p` on the outer's axis: the closest point of the outer's edges
// (tip to sheath) near the edge at arc `s_guess` (where it would be if both ran along one line).
// Past the outer's tip the tip edge's line is extended (t < 0), so that the force between the
// two points stays perpendicular to the line joining them and no spurious couple arises.
void project_on_outer(const RodState& outer, const Vector3d& p, double s_guess, int& edge, double& t) {
  int e0;
  double t0;
  edge_at_arc(outer, s_guess, e0, t0);
  const int last = outer.n - 3;
  double best = std::numeric_limits<double>::infinity();
  edge = e0;
  t = t0;
  for (int k = std::max(0, e0 - 3); k <= std::min(last, e0 + 3); ++k) {
    const Vector3d a = outer.q.segment<3>(4 * k), d = outer.q.segment<3>(4 * (k + 1)) - a;
    const double dd = d.squaredNorm();
    const double tt = dd > 0.0 ? std::clamp((p - a).dot(d) / dd, k == 0 ? -1.0 : 0.0, 1.0) : 0.0;
    const double dist = (a + tt * d - p).squaredNorm();
    if (dist < best) best = dist, edge = k, t = tt;
  }
}

// one link's potential, a function of p - c (radial: the inner point p held on the outer's axis at
// c by a spring in the plane across the axis) and of p - A (friction along the axis against the
// anchor A in the outer's material), with its gradients and Hessians with respect to p (the
// outer's are minus the gradients and the same Hessians). The lumen's play (about 0.04 mm for a
// 0.035" wire in a 5F catheter) is neglected: a spring that acts only beyond it switches on and
// off as the wire rattles in the lumen and kept about half the steps from converging in 4 Newton
// iterations; the quadratic spring is exact for Newton (its Hessian is k P, constant in a step).
struct LinkTerms {
  double energy = 0.0;
  bool friction = false;    // a friction force acts (it has a gradient)
  bool friction_stiff = false;  // ... and stiffness: the stick spring (k_t a a^T), else none
  Vector3d g_radial, g_friction;  // set when derivatives are asked
  double offset_mm = 0.0;   // radial distance of p from the outer's axis
};
LinkTerms link_terms(const ContactOptions& co, const CoaxialLink& L, const Vector3d& p, const Vector3d& c, const Vector3d& A,
                     bool derivatives) {
  LinkTerms t;
  const Vector3d& a = L.axis;
  const Vector3d d = p - c;
  const Vector3d w = d - a * a.dot(d);  // across the axis
  const double k = co.coaxial_stiffness_N_per_mm, r2 = w.squaredNorm();
  t.offset_mm = std::sqrt(r2);
  t.energy = 0.5 * k * r2;
  if (derivatives) {
    t.g_radial = k * w;
    t.g_friction.setZero();
  }
  if (L.anchored && L.normal_force_N > 0.0) {
    const double mu = L.sliding ? co.coaxial_mu_kinetic : co.coaxial_mu_static;
    const double fmax = mu * L.normal_force_N, kt = co.friction_stiffness_N_per_mm;
    const double u = a.dot(p - A);
    if (kt * std::abs(u) <= fmax) {
      t.energy += 0.5 * kt * u * u;
      if (derivatives) t.g_friction = kt * u * a;
      t.friction_stiff = true;
    } else {
      t.energy += fmax * std::abs(u) - 0.5 * fmax * fmax / kt;
      if (derivatives) t.g_friction = std::copysign(fmax, u) * a;
    }
    t.friction = fmax > 0.0;
  }
  return t;
}

// the link's Hessian blocks (with respect to p; the outer's own are the same, the cross ones minus
// them): k (I - a a^T) across the axis, k_t a a^T for a sticking anchor
Eigen::Matrix3d radial_hessian(const ContactOptions& co, const Vector3d& a) {
  return co.coaxial_stiffness_N_per_mm * (Eigen::Matrix3d::Identity() - a * a.transpose());
}
Eigen::Matrix3d friction_hessian(const ContactOptions& co, const Vector3d& a) {
  return co.friction_stiffness_N_per_mm * (a * a.transpose());
}

// an inner point inside the outer instrument is held on its axis when it is a node (slot 2i), or
// a midpoint (2i + 1) on the outer's two distal edges; other midpoints are neither held nor wall
// points: a straight edge whose ends are on the axis is on it to within l^2 kappa / 8 (6 um for a
// 1 mm edge in a 20 mm bend), well inside the lumen's play, and holding them as well made the
// coupling over-determined (three points of each straight edge on a polyline with a vertex
// between them) and half the coupled steps unconverged. Near the outer's tip the midpoints stay:
// with nodes alone its tip edge could pivot about a single held point (and kept a sixth of its
// rest curvature against a stiff wire)
inline bool held(const CoaxialLink& L, int sl) { return L.inside && (sl % 2 == 0 || L.edge <= 1); }

// the links' part of the incremental potential of rod `rs` at q: as the inner instrument (its
// own points against the outer, held fixed) and as the outer one (the inner's points, fixed,
// against its axis)
double coaxial_potential(const StepContext& cx, const RodState& rs, const Eigen::VectorXd& q, Eigen::VectorXd* grad,
                         BandedLdlt* hess) {
  double phi = 0.0;
  const bool d = grad || hess;
  const int nfree = free_count(rs);
  const ContactOptions& co = *cx.contact;
  if (cx.outer) {
    const RodState& o = *cx.outer;
    for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) {
      const CoaxialLink& L = rs.links[sl];
      if (!held(L, sl)) continue;
      const PointRef pr = point_of_slot(sl);
      const LinkTerms t = link_terms(co, L, point_pos(q, pr), edge_point(o.q, L.edge, L.t), edge_point(o.q, L.anchor_edge, L.anchor_t), d);
      phi += t.energy;
      if (grad) add_point_gradient(*grad, pr, t.g_radial + t.g_friction);
      if (hess) add_point_hessian(*hess, pr, radial_hessian(co, L.axis), nfree);
      if (hess && t.friction_stiff) add_point_hessian(*hess, pr, friction_hessian(co, L.axis), nfree);
    }
  }
  if (cx.inner) {
    const RodState& in = *cx.inner;
    for (int sl = 0; sl < 2 * (in.n - 2); ++sl) {
      const CoaxialLink& L = in.links[sl];
      if (!held(L, sl)) continue;
      const PointRef pc = edge_ref(L.edge, L.t), pa = edge_ref(L.anchor_edge, L.anchor_t);
      const LinkTerms t = link_terms(co, L, point_pos(in.q, point_of_slot(sl)), point_pos(q, pc), point_pos(q, pa), d);
      phi += t.energy;
      if (grad) {
        add_point_gradient(*grad, pc, -t.g_radial);
        if (t.friction) add_point_gradient(*grad, pa, -t.g_friction);
      }
      if (hess) add_point_hessian(*hess, pc, radial_hessian(co, L.axis), nfree);
      if (hess && t.friction_stiff) add_point_hessian(*hess, pa, friction_hessian(co, L.axis), nfree);
    }
  }
  return phi;
}

void add_cross_block(BandedLdlt& h, const RodState& ra, const PointRef& pa, const RodState& rb, const PointRef& pb,
                     const Eigen::Matrix3d& k);

// a coaxial pair solved together: the links' energy once, their gradients into both rods'
// gradients, their own blocks into both rods' Hessians and the cross blocks into the pair matrix,
// as asked (qi, qo: the inner's and the outer's unknowns)
double pair_coupling(const ContactOptions& co, RodState& in, const Eigen::VectorXd& qi, RodState& out, const Eigen::VectorXd& qo,
                     bool gradients, bool own_blocks, bool cross_blocks) {
  double phi = 0.0;
  const int fi = free_count(in), fo = free_count(out);
  const bool d = gradients;
  for (int sl = 0; sl < 2 * (in.n - 2); ++sl) {
    const CoaxialLink& L = in.links[sl];
    if (!held(L, sl)) continue;
    const PointRef pr = point_of_slot(sl), pc = edge_ref(L.edge, L.t), pa = edge_ref(L.anchor_edge, L.anchor_t);
    const LinkTerms t = link_terms(co, L, point_pos(qi, pr), point_pos(qo, pc), point_pos(qo, pa), d);
    phi += t.energy;
    if (gradients) {
      add_point_gradient(in.grad, pr, t.g_radial + t.g_friction);
      add_point_gradient(out.grad, pc, -t.g_radial);
      if (t.friction) add_point_gradient(out.grad, pa, -t.g_friction);
    }
    if (!own_blocks && !cross_blocks) continue;
    const Eigen::Matrix3d hr = radial_hessian(co, L.axis);
    if (own_blocks) {
      add_point_hessian(in.hessian, pr, hr, fi);
      add_point_hessian(out.hessian, pc, hr, fo);
    }
    if (cross_blocks) add_cross_block(out.pair_hessian, in, pr, out, pc, -hr);
    if (t.friction_stiff) {
      const Eigen::Matrix3d hf = friction_hessian(co, L.axis);
      if (own_blocks) {
        add_point_hessian(in.hessian, pr, hf, fi);
        add_point_hessian(out.hessian, pa, hf, fo);
      }
      if (cross_blocks) add_cross_block(out.pair_hessian, in, pr, out, pa, -hf);
    }
  }
  return phi;
}

// at the step's start (both instruments' nodes in place for this step): which points of the
// inner instrument lie within the outer's inserted length, their projections and anchors. A point
// going inside leaves the wall (its wall slot is cleared); one coming out gets a fresh wall slot.
// A point within half the outer's tip element past its tip still counts as inside (projected on
// the tip edge's line): the tip edge is then held by points at both of its ends, so it cannot
// pivot about a single one.
void begin_links(const RodModel& om, RodState& in, const RodState& out) {
  const double reach = out.depth_mm + 0.5 * om.discretisation.tip_element_mm;
  for (int sl = 0; sl < 2 * (in.n - 2); ++sl) {
    CoaxialLink& L = in.links[sl];
    const double from_sheath = in.depth_mm - slot_arc(in, sl);
    if (!(from_sheath <= reach)) {
      if (L.inside) L = CoaxialLink{};
      continue;
    }
    if (!L.inside) {
      L = CoaxialLink{};
      L.inside = true;
      in.slots[sl] = ContactSlot{};
    }
    const Vector3d p = point_pos(in.q, point_of_slot(sl));
    project_on_outer(out, p, out.depth_mm - from_sheath, L.edge, L.t);
    if (!L.anchored) {
      L.anchored = true;
      L.anchor_s_mm = (1.0 - L.t) * out.node_s_mm[L.edge] + L.t * out.node_s_mm[L.edge + 1];
    }
    edge_at_arc(out, L.anchor_s_mm, L.anchor_edge, L.anchor_t);
  }
}

// before each solve of the inner instrument: its points' projections on the outer's axis where the
// outer is now, and the axis direction there
void project_links(const RodModel& om, RodState& in, const RodState& out) {
  for (int sl = 0; sl < 2 * (in.n - 2); ++sl) {
    CoaxialLink& L = in.links[sl];
    if (!L.inside) continue;
    const double s_in = slot_arc(in, sl);
    const Vector3d p = point_pos(in.q, point_of_slot(sl));
    project_on_outer(out, p, out.depth_mm - (in.depth_mm - s_in), L.edge, L.t);
    const Vector3d e = out.q.segment<3>(4 * (L.edge + 1)) - out.q.segment<3>(4 * L.edge);
    L.axis = e.norm() > 0.0 ? Vector3d(e.normalized()) : Vector3d(insertion_direction(om));
  }
}

// after the step: the radial forces and the friction return map along the axis (stick, slip,
// re-stick), the anchor moving in the outer's material
void finish_links(const ContactOptions& co, RodState& in, const RodState& out) {
  const double kc = co.coaxial_stiffness_N_per_mm, kt = co.friction_stiffness_N_per_mm;
  const double mus = co.coaxial_mu_static, muk = co.coaxial_mu_kinetic;
  for (int sl = 0; sl < 2 * (in.n - 2); ++sl) {
    CoaxialLink& L = in.links[sl];
    if (!L.inside) continue;
    if (!held(L, sl)) {
      // not held: no force, its anchor at its projection (ready should it be held later)
      L.anchor_s_mm = std::clamp((1.0 - L.t) * out.node_s_mm[L.edge] + L.t * out.node_s_mm[L.edge + 1], 0.0, out.node_s_mm[out.n - 2]);
      L.sliding = false;
      L.normal_force_N = L.friction_force_N = 0.0;
      continue;
    }
    const Vector3d p = point_pos(in.q, point_of_slot(sl));
    const LinkTerms t = link_terms(co, L, p, edge_point(out.q, L.edge, L.t), edge_point(out.q, L.anchor_edge, L.anchor_t), true);
    L.friction_force_N = -t.g_friction.dot(L.axis);
    const double nf = kc * t.offset_mm;
    const double u = L.axis.dot(p - edge_point(out.q, L.anchor_edge, L.anchor_t));
    const double trail = 2.0 * muk * L.normal_force_N / kt;
    double move = 0.0;  // along the outer's material (towards its proximal end) that the anchor moves
    if (nf <= 0.0) {
      L.sliding = false;
      move = u;  // free: the anchor follows the point
    } else if (!L.sliding ? kt * std::abs(u) > mus * nf : std::abs(u) > trail * (1.0 + 1e-9) + 1e-12) {
      L.sliding = true;
      move = u - std::copysign(2.0 * muk * nf / kt, u);
    } else if (L.sliding) {
      L.sliding = false;
      const double hold = muk * nf / kt;
      if (std::abs(u) > hold) move = u - std::copysign(hold, u);
    }
    L.anchor_s_mm = std::clamp(L.anchor_s_mm + move, 0.0, out.node_s_mm[out.n - 2]);
    L.normal_force_N = nf;
  }
}

// the incremental potential of one rod at q (its active head), with its gradient and
// Gauss-Newton Hessian when asked; throws InputError for a degenerate rod
// (with `reuse_elastic`, the elastic part of the Hessian is the one kept in rs.elastic_hessian by
// the last call that computed it; every other part is exact at q)
double potential(const StepContext& cx, RodState& rs, const Eigen::VectorXd& q, Eigen::VectorXd* grad, BandedLdlt* hess,
                 bool reuse_elastic = false) {
  const RodModel& m = *cx.m;
  const int n = rs.n, size = 4 * n - 1, nfree = free_count(rs);
  double phi = 0.0;
  if (hess && reuse_elastic) {
    phi = rod_energy_gradient_into(rs.rest, q.head(size), rs.frames, grad->head(size));
    hess->copy_from(rs.elastic_hessian);
  } else if (hess) {
    hess->resize(size);
    phi = rod_energy_gradient_hessian(rs.rest, q.head(size), rs.frames, grad->head(size), *hess, cx.hessian_mode);
    rs.elastic_hessian.copy_from(*hess);
  } else if (grad) {
    phi = rod_energy_gradient_into(rs.rest, q.head(size), rs.frames, grad->head(size));
  } else {
    phi = rod_energy(rs.rest, q.head(size), rs.frames);
  }
  // internal (Kelvin-Voigt) damping as the Bregman distance of the elastic energy from the step's
  // starting iterate q0, c [E(q) - E(q0) - grad E(q0) . (q - q0)] with c = tau / h: its gradient
  // c (grad E(q) - grad E(q0)) is tau K v to first order (a damping moment tau EI dkappa/dt), its
  // Hessian c K; exact within the Newton loop and one gradient per step
  if (const double c = cx.internal_damping; c > 0.0) {
    const double lin = rs.grad_prev.head(size).dot(q.head(size) - rs.q_damp_ref.head(size));
    phi = (1.0 + c) * phi - c * (rs.energy_prev + lin);
    if (grad) grad->head(size) = (1.0 + c) * grad->head(size) - c * rs.grad_prev.head(size);
    if (hess) hess->scale(1.0 + c);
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
    for (int sl = 0; sl < 2 * (n - 2); ++sl) {
      const ContactSlot& slot = rs.slots[sl];
      if (!slot.active) continue;
      const PointRef pr = point_of_slot(sl);
      const Vector3d p = point_pos(q, pr);
      // the wall as the tangent plane of the step's query: smooth within the Newton loop
      const Penalty pen = normal_penalty(cx, slot, slot.gap_mm - slot.normal.dot(p - slot.queried_at_mm));
      if (pen.g > 0.0) {
        phi += pen.energy;
        if (grad) add_point_gradient(*grad, pr, -pen.force * slot.normal);
        if (hess) add_point_hessian(*hess, pr, pen.stiffness * slot.normal * slot.normal.transpose(), nfree);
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
  if ((cx.outer || cx.inner) && !cx.pair) phi += coaxial_potential(cx, rs, q, grad, hess);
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

// the exact distance to the wall near point p (mm, negative inside): to the vessel's surface
// mesh, within `reach_mm`, starting from triangle `hint` (updated to the one found); false when
// the model has no surface or none lies that near
bool exact_wall(const VesselModel& vessel, const Vector3d& p, double reach_mm, double& signed_mm, int& hint) {
  SurfaceHit hit;
  if (!vessel.closest_on_surface(p, reach_mm, hit, hint)) return false;
  signed_mm = hit.signed_distance_mm;
  hint = hit.triangle;
  return true;
}

constexpr int kMaxAnticipated = 8;

// the share of a tracked point's gap jump taken at once on top of ContactOptions::relinearise_mm:
// a jump well above the wall's noise (a ridge, a crease) is real geometry and goes in within tens
// of steps
constexpr double kRelinearisedShare = 0.1;
// ... while the normal turned by less than about 25 degrees since the last query (beyond that
// the point has moved to another part of the wall: the old tangent plane says nothing there)
constexpr double kRelinearisedCos = 0.9;

// queries one point: tracked (active) when within the margin of the wall, otherwise free with
// its clearance; an active point keeps its anchor. The SDF finds the points near the wall; for
// them the gap is the distance to the surface mesh where the vessel has one and
// ContactOptions::exact_surface asks for it (the trilinear SDF rounds a curved wall by up to
// about h^2 / 8R), else the SDF's. The normal is the SDF's smoothed gradient either way: the
// mesh's own normals are those of its facets, which jump by their dihedral angle from one facet
// to the next (a contact sliding over them flipped its tangent plane each step), and even the
// vertex normals blended over a marching-cubes mesh were off by up to 6 degrees; with either,
// every step of the bench ran to the Newton limit
void query_slot(const StepContext& cx, RodState& rs, int sl, const Eigen::VectorXd& q) {
  ContactSlot& slot = rs.slots[sl];
  const PointRef pr = point_of_slot(sl);
  const Vector3d p = point_pos(q, pr);
  Vector3d gs;
  const double radius = outer_radius(*cx.m, slot_arc(rs, sl));
  const double sdf = cx.vessel->sdf_mm(p, gs);
  const double d = sdf + radius;
  const double give = cx.wall_give_mm;  // a deformable wall may have come this far into the lumen
  if (d + give > -cx.contact->margin_mm && gs.norm() > 1e-12) {
    // a point tracked on the rigid wall since the last query: the gap its tangent plane gives here
    const bool tracked = slot.active && slot.wall_triangle < 0;
    const double planar_gap = slot.gap_mm - slot.normal.dot(p - slot.queried_at_mm);
    const Vector3d last_normal = slot.normal;
    if (!slot.active) {
      slot = ContactSlot{};
      slot.active = true;
      slot.anchor_mm = p;
    }
    const bool was_on_wall = slot.wall_triangle >= 0;
    slot.wall_triangle = -1;
    // on a deformable wall's lumen: the gap to the deformed, time-interpolated wall along the rest normal
    if (cx.wall) {
      const WallCoupling& wc = cx.wall->coupling;
      const WallModel& wm = *cx.wall->wall;
      WallPoint wp;
      const double reach = std::abs(sdf) + give + cx.contact->margin_mm + 2.0 * cx.vessel->lumen_sdf().geometry.spacing_mm.maxCoeff();
      if (wc.locate(p, reach, wp)) {
        const WallState& ws = cx.wall_state->wall;
        const WallCouplingState& cs = cx.wall_state->coupling;
        // small-deformation contact: the rest normal, smooth over the lumen, and the gap to the
        // wall moved by its displacement along it. The deformed triangles' normals turn through a
        // dent's slopes from one step to the next; with them a tip pressed into its own dent was
        // pushed sideways each step, back and forth, and never settled
        const Vector3d u = wc.displacement_mm(wm, ws, cs, wp, cx.wall_phase);
        // the stick anchor is a point of the wall: it moves with the wall's material (held fixed
        // in space, the wall's own give under the friction force fed a stick-slip cycle that
        // never settled)
        if (was_on_wall) slot.anchor_mm += u - slot.wall_u_mm;
        slot.wall_u_mm = u;
        slot.normal = -wp.rest_normal;
        slot.gap_mm = wp.rest_signed_mm - wp.rest_normal.dot(u) + radius;
        slot.wall_triangle = wp.lumen_triangle;
        slot.wall_bary = wp.bary;
        slot.wall_force_ref_N = slot.normal_force_N;
        slot.queried_at_mm = p;
        return;
      }
    }
    // the smooth normal where the point touches or nearly does; farther out the trilinear one
    slot.normal = -(d > -0.25 * cx.contact->margin_mm ? smooth_gradient(*cx.vessel, p, gs) : gs).normalized();
    slot.gap_mm = d;
    // the mesh's distance where the point touches or nearly does (a quarter of the margin: the
    // two differ by hundredths of a mm, which matter only there)
    double exact_mm = 0.0;
    const double reach = std::abs(sdf) + 2.0 * cx.vessel->lumen_sdf().geometry.spacing_mm.maxCoeff();
    if (cx.contact->exact_surface && d > -0.25 * cx.contact->margin_mm && cx.vessel->has_surface() &&
        exact_wall(*cx.vessel, p, reach, exact_mm, slot.surface_triangle))
      slot.gap_mm = exact_mm + radius;
    // the wall's geometric noise enters a tracked point's gap gradually (ContactOptions::relinearise_mm)
    if (tracked && cx.contact->relinearise_mm > 0.0 && slot.normal.dot(last_normal) > kRelinearisedCos) {
      const double jump = slot.gap_mm - planar_gap;
      const double allowed = cx.contact->relinearise_mm + kRelinearisedShare * std::abs(jump);
      slot.gap_mm = planar_gap + std::clamp(jump, -allowed, allowed);
    }
    slot.queried_at_mm = p;
  } else {
    slot = ContactSlot{};
    // free: beyond the margin; it may move until it is half the margin from the wall, so it can
    // always move at least half the margin before the next query
    slot.clearance_mm = std::isfinite(d) ? -d - give - 0.5 * cx.contact->margin_mm : 0.0;
    slot.queried_at_mm = p;
  }
}

// at the step's start: tracked points are queried again (their tangent planes move with them);
// a free point only once it has used up half of its clearance (or has never been queried)
void update_contact_set(const StepContext& cx, RodState& rs) {
  for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) {
    const ContactSlot& slot = rs.slots[sl];
    if (rs.links[sl].inside) continue;  // inside the outer instrument: its lumen holds it
    if (slot.active || !(slot.clearance_mm > 0.0) ||
        (point_pos(rs.q, point_of_slot(sl)) - slot.queried_at_mm).norm() > 0.5 * slot.clearance_mm)
      query_slot(cx, rs, sl, rs.q);
  }
}

// free points that have used up half their clearance are queried again (and may become active)
void requery_moved(const StepContext& cx, RodState& rs) {
  for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) {
    const ContactSlot& slot = rs.slots[sl];
    if (slot.active || rs.links[sl].inside) continue;
    const double moved = (point_pos(rs.q, point_of_slot(sl)) - slot.queried_at_mm).norm();
    if (moved > 0.5 * slot.clearance_mm) query_slot(cx, rs, sl, rs.q);  // (clearance >= margin / 2)
  }
}

// the largest step fraction that keeps every free point within its clearance
double free_point_step_limit(const RodState& rs) {
  double alpha = 1.0;
  for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) {
    const ContactSlot& slot = rs.slots[sl];
    if (slot.active || rs.links[sl].inside) continue;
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
  const double kt = cx.contact->friction_stiffness_N_per_mm;
  for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) {
    ContactSlot& slot = rs.slots[sl];
    if (!slot.active) continue;
    const PointRef pr = point_of_slot(sl);
    const Vector3d p = point_pos(rs.q, pr);
    const double s = slot_arc(rs, sl);
    const double nf = normal_penalty(cx, slot, slot.gap_mm - slot.normal.dot(p - slot.queried_at_mm)).force;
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

// Newton on the step's incremental potential from the current q (the other instruments held
// where they are); false when the solve failed (degenerate rod). Adds its iterations to
// `iterations` and leaves the free generalised force it ended with in `residual`.
// Levenberg-Marquardt: the diagonal shift (relative to the largest diagonal entry) to use this
// time, given the last one that factorised: none first when the last was none (or tiny), else a
// decade below the last; growing tenfold up to 1e3 while `factorises(ratio)` says it did not
// (the last try stands either way). Returns the ratio used.
template <class F>
double next_lm_shift(double last, F&& factorises) {
  double ratio = last >= 1e-7 ? 0.1 * last : 0.0;
  for (;;) {
    if (factorises(ratio) || ratio >= 1e3) return ratio;
    ratio = ratio == 0.0 ? 1e-8 : 10.0 * ratio;
  }
}

// ---- contact anticipation (ContactOptions::anticipate_mm) -----------------------------------------

// a point tracked off the wall that the Newton step just solved would carry into it: its rod, its
// point, the wall's normal and its gap now (<= 0)
struct Entering {
  const RodState* rs;
  PointRef p;
  Vector3d normal;
  double g0;
};

// adds rod rs's entering points within near_mm of the wall to `out` (from `count`, at most `cap`
// in all: the nearest-first order of the slots is the rod's, tip first); false when some did not fit
bool collect_entering(const RodState& rs, Entering* out, int& count, int cap, double near_mm) {
  for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) {
    const ContactSlot& slot = rs.slots[sl];
    if (!slot.active || slot.wall_triangle >= 0) continue;
    const PointRef pr = point_of_slot(sl);
    const double g0 = slot.gap_mm - slot.normal.dot(point_pos(rs.q, pr) - slot.queried_at_mm);
    if (g0 > 0.0 || g0 < -near_mm || g0 - slot.normal.dot(point_pos(rs.dq, pr)) <= 0.0) continue;
    if (count >= cap) return false;
    out[count++] = Entering{&rs, pr, slot.normal, g0};
  }
  return true;
}

// y (the system's unknowns, in place) holds the Newton step H^-1 r of the factorised matrix H; it
// becomes the step with each entering point's contact added as the quadratic penalty
// k/2 (g0 - u^T x)^2 from the wall's plane (u: the point's normal at its nodes' unknowns), by
// Sherman-Morrison-Woodbury: x = y1 - Z (I/k + U^T Z)^-1 U^T y1 with Z = H^-1 U (one solve per
// point, in `columns`) and y1 = y + k Z g0. Points that this step leaves off the wall are dropped
// and the rest solved again (three rounds at most). `index_of(rs, u)` maps a rod's unknown to the
// system's, or -1 for a fixed one. Returns the points kept.
template <class IndexOf>
int semismooth_entering(const BandedLdlt& factor, double k, Entering* pts, int m, double* y, Eigen::MatrixXd& columns, IndexOf&& index_of) {
  struct Entry {
    int index[6];
    double value[6];
    int n = 0;
  };
  Entry u[kMaxAnticipated];
  for (int j = 0; j < m; ++j) {
    const int nodes[2] = {pts[j].p.a, pts[j].p.b};
    const double w[2] = {pts[j].p.wa, pts[j].p.wb};
    for (int t = 0; t < 2; ++t) {
      if (w[t] == 0.0 || (t == 1 && nodes[1] == nodes[0])) continue;
      for (int c = 0; c < 3; ++c) {
        const int g = index_of(*pts[j].rs, 4 * nodes[t] + c);
        if (g < 0) continue;
        u[j].index[u[j].n] = g;
        u[j].value[u[j].n++] = w[t] * pts[j].normal[c];
      }
    }
  }
  const int size = factor.size();
  auto dot = [&](const Entry& e, const double* x) {
    double s = 0.0;
    for (int t = 0; t < e.n; ++t) s += e.value[t] * x[e.index[t]];
    return s;
  };
  for (int j = 0; j < m; ++j) {
    double* z = columns.col(j).data();
    std::fill(z, z + size, 0.0);
    for (int t = 0; t < u[j].n; ++t) z[u[j].index[t]] = u[j].value[t];
    factor.solve(z);
  }
  bool on[kMaxAnticipated];
  for (int j = 0; j < m; ++j) on[j] = true;
  Eigen::Matrix<double, kMaxAnticipated, 1> applied = Eigen::Matrix<double, kMaxAnticipated, 1>::Zero();  // the multiples of z_j added to y
  int used = 0;
  for (int round = 0; round < 3; ++round) {
    // undo the last round's corrections
    for (int j = 0; j < m; ++j)
      if (applied[j] != 0.0) {
        const double* z = columns.col(j).data();
        for (int t = 0; t < size; ++t) y[t] -= applied[j] * z[t];
        applied[j] = 0.0;
      }
    int idx[kMaxAnticipated], a = 0;
    for (int j = 0; j < m; ++j)
      if (on[j]) idx[a++] = j;
    used = a;
    if (a == 0) break;
    // y1 = y0 + k sum g0_j z_j; x = y1 - Z (I/k + U^T Z)^-1 U^T y1
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxAnticipated, kMaxAnticipated> S(a, a);
    Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxAnticipated, 1> rhs(a);
    for (int i = 0; i < a; ++i) {
      double uy = dot(u[idx[i]], y);
      for (int j = 0; j < a; ++j) {
        const double uz = dot(u[idx[i]], columns.col(idx[j]).data());
        S(i, j) = uz + (i == j ? 1.0 / k : 0.0);
        uy += k * pts[idx[j]].g0 * uz;
      }
      rhs[i] = uy;
    }
    const Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxAnticipated, 1> w = S.ldlt().solve(rhs);
    for (int i = 0; i < a; ++i) applied[idx[i]] = k * pts[idx[i]].g0 - w[i];
    for (int j = 0; j < m; ++j)
      if (applied[j] != 0.0) {
        const double* z = columns.col(j).data();
        for (int t = 0; t < size; ++t) y[t] += applied[j] * z[t];
      }
    // the model's gap at each point: off the wall -> drop it
    bool dropped = false;
    for (int i = 0; i < a; ++i)
      if (pts[idx[i]].g0 - dot(u[idx[i]], y) < 0.0) {
        on[idx[i]] = false;
        dropped = true;
      }
    if (!dropped) break;
  }
  return used;
}

// the most Newton iterations a step may take: max_newton_iterations, and rescue_iterations more
// while the residual stays above rescue_force_N
int iteration_limit(const SolverOptions& so) { return so.max_newton_iterations + so.rescue_iterations; }
bool stop_iterating(const SolverOptions& so, int it, double residual) {
  return it >= iteration_limit(so) || (it >= so.max_newton_iterations && !(residual > so.rescue_force_N));
}

// the trust shift: true (with `shift`, N/mm, set for the next try) when the Newton step just
// solved would be cut by the free points' clearance to under half (`alpha_limit`) and tries are
// left. A soft mode — a floppy distal segment pivoting about a contact that is out of balance —
// gets a Newton step of millimetres to centimetres, which the clearance cuts to a thousandth
// of itself, and the step ends unconverged with its contact force unopposed; the shift
// (the largest free force over trust_step_mm, then four times that, up to three tries) turns
// the step towards the forces, so the contact is resolved where it is out of balance
bool trust_shift(const SolverOptions& so, double residual, int attempt, double alpha_limit, double& shift) {
  if (!(so.trust_step_mm > 0.0) || attempt >= 3 || alpha_limit >= 0.5) return false;
  shift = attempt == 0 ? residual / so.trust_step_mm : 4.0 * shift;
  return std::isfinite(shift) && shift > 0.0;
}

// the inertial prediction (backward Euler q_n + h v_n; BDF2 from the two previous states) and the
// fixed unknowns, before a step's Newton loop
void begin_solve(const InstrumentModel& model, const StepContext& cx, RodState& rs) {
  const SolverOptions& so = model.solver;
  const int size = 4 * rs.n - 1;
  const double h = so.dt_s;
  const bool bdf2 = !so.quasi_static && so.integrator == Integrator::kBdf2 && rs.has_history;
  for (int t = 0; t < size; ++t)
    rs.q_hat[t] = bdf2 ? (4.0 * rs.q_prev[t] - rs.q_old[t]) / 3.0 + (2.0 * h / 9.0) * (4.0 * rs.v[t] - rs.v_old[t])
                       : rs.q_prev[t] + h * rs.v[t];
  set_fixed(*cx.m, rs, rs.q);
  // internal damping's reference: the step's starting iterate (the material slid along the rod
  // and the proximal end moved), not q_prev, whose sheath edge still has the last step's length
  // while its rest length already follows this step's depth
  if (cx.internal_damping > 0.0) {
    rs.q_damp_ref.head(size) = rs.q.head(size);
    rs.energy_prev = rod_energy_gradient_into(rs.rest, rs.q.head(size), rs.frames, rs.grad_prev.head(size));
  }
}

// Armijo backtracking from step fraction alpha (halved up to 12 times): `trial_energy(alpha)` sets
// the trial iterate and returns its potential (a throw or a non-finite value rejects it). True
// when a fraction was accepted, the trial iterate then holding it.
// the sufficient-decrease (Armijo) test of a trial's potential at step fraction alpha
bool sufficient_decrease(double phi, double slope, double alpha, double trial) {
  return std::isfinite(trial) && trial <= phi + 1e-4 * alpha * std::min(slope, 0.0) + 1e-12 * std::abs(phi);
}

template <class F>
bool backtrack(double phi, double slope, double alpha, F&& trial_energy) {
  for (int ls = 0; ls < 12; ++ls, alpha *= 0.5) {
    double trial = std::numeric_limits<double>::infinity();
    try {
      trial = trial_energy(alpha);
    } catch (const std::exception&) {
      trial = std::numeric_limits<double>::infinity();
    }
    if (sufficient_decrease(phi, slope, alpha, trial)) return true;
  }
  return false;
}

// true when step fraction alpha fails backtrack's first test, the trial's potential left in
// `trial` (infinite when it threw); `trial_energy` as backtrack's
template <class F>
bool fails_first_test(double phi, double slope, double alpha, double& trial, F&& trial_energy) {
  trial = std::numeric_limits<double>::infinity();
  try {
    trial = trial_energy(alpha);
  } catch (const std::exception&) {
    return true;
  }
  return !sufficient_decrease(phi, slope, alpha, trial);
}

bool newton_solve(const InstrumentModel& model, const StepContext& cx, RodState& rs, int& iterations, double& residual) {
  const SolverOptions& so = model.solver;
  const int n = rs.n, size = 4 * n - 1, nfree = free_count(rs);
  begin_solve(model, cx, rs);
  residual = std::numeric_limits<double>::infinity();
  int it = 0;
  // after a full Newton step the next iteration reuses the factorisation (a chord step: no
  // assembly, no factorisation); a chord step the line search rejects is retried with a fresh one
  bool reuse_factorisation = false;
  double max_diag = 1.0;  // the last assembled Hessian's largest diagonal entry (scales a fallback step)
  // the elastic Hessian computed at this step's first iterate may serve the later iterations
  // (rs.elastic_hessian) while the last one was a full step (alpha 1)
  bool elastic_kept = false, last_full_step = false;
  for (;; ++it) {
    // the gradient, with the Hessian in the same pass when a full Newton step is likely to follow
    // (the first iteration, a kept elastic Hessian, or the last residual far above the
    // tolerance); otherwise the gradient alone first, and the Hessian only if not converged
    const bool full = !reuse_factorisation && it < iteration_limit(so);
    const bool reuse = full && so.reuse_elastic_hessian && elastic_kept && last_full_step;
    const bool fused = full && (it == 0 || reuse || residual > 10.0 * so.force_tolerance_N);
    const double phi = potential(cx, rs, rs.q, &rs.grad, fused ? &rs.hessian : nullptr, reuse);
    const double last_residual = residual;
    residual = rs.grad.head(nfree).cwiseAbs().maxCoeff();
    if (!std::isfinite(phi) || !std::isfinite(residual)) return false;
    // at least one Newton step every step: a residual under the tolerance still acts, so a slow
    // drift (a rod turning in free space) is never frozen by the stopping rule
    if ((it > 0 && residual <= so.force_tolerance_N) || stop_iterating(so, it, residual)) break;
    if (full) {
      // a fresh elastic Hessian when none was assembled, or the kept one's last step did not
      // cut the residual a hundredfold (the rod's shape changed too much within the step: with a
      // tenfold rule the random soak's median residual was three times that of fresh Hessians)
      if (!fused || (reuse && residual > 0.01 * last_residual)) potential(cx, rs, rs.q, &rs.grad, &rs.hessian);
      elastic_kept = true;
      // an indefinite Hessian (a compressed or pre-curved rod far from rest) gets a growing
      // diagonal shift until it factorises without raised pivots (Levenberg-Marquardt), up to
      // 1000 times its largest diagonal entry, starting a decade below the last one that did
      max_diag = 0.0;
      for (int t = 0; t < nfree; ++t) max_diag = std::max(max_diag, rs.hessian.get(t, t));
      rs.lm_shift = next_lm_shift(rs.lm_shift, [&](double ratio) {
        rs.factor = rs.hessian;  // same capacity: no allocation
        if (ratio > 0.0)
          for (int t = 0; t < nfree; ++t) rs.factor.add(t, t, ratio * max_diag);
        return rs.factor.factorize(1e-10) == 0;
      });
    }
    // the Newton step; solved again with a trust shift while it would carry free points far past
    // their clearance (trust_shift)
    double shift = 0.0;
    for (int attempt = 0;; ++attempt) {
      rs.dq.head(size) = -rs.grad.head(size);
      rs.dq.segment(nfree, size - nfree).setZero();
      rs.factor.solve(rs.dq.data());
      if (!full || !cx.walls || !trust_shift(so, residual, attempt, free_point_step_limit(rs), shift)) break;
      rs.factor = rs.hessian;
      for (int t = 0; t < nfree; ++t) rs.factor.add(t, t, rs.lm_shift * max_diag + shift);
      if (rs.factor.factorize(1e-10) != 0) return false;
    }
    double slope = rs.grad.head(nfree).dot(rs.dq.head(nfree));
    if (!(slope < 0.0)) {
      // no descent (a factorisation that raised pivots all the same): a scaled gradient step
      rs.dq.head(nfree) = rs.grad.head(nfree) * (-1.0 / std::max(max_diag, 1e-12));
      slope = rs.grad.head(nfree).dot(rs.dq.head(nfree));
    }
    // backtracking line search on the potential; a full step that fails its first test is
    // solved again with the contacts it would make (ContactOptions::anticipate_mm), and the first
    // trial's energy serves the search while the step is unchanged (q_trial holds its iterate)
    double alpha0 = cx.walls ? std::max(free_point_step_limit(rs), 1e-6) : 1.0;
    bool probed = false;
    double probe = 0.0;
    if (full && cx.walls && cx.contact->anticipate_mm > 0.0) {
      probed = true;
      if (fails_first_test(phi, slope, alpha0, probe, [&](double a) {
            rs.q_trial.head(size) = rs.q.head(size) + a * rs.dq.head(size);
            return potential(cx, rs, rs.q_trial, nullptr, nullptr);
          })) {
        Entering pts[kMaxAnticipated];
        int m = 0;
        collect_entering(rs, pts, m, kMaxAnticipated, cx.contact->anticipate_mm);
        if (m > 0) {
          rs.q_trial.head(size) = rs.dq.head(size);  // the plain step, should the new one not descend
          probed = false;                            // (so q_trial no longer holds the probe's iterate)
          semismooth_entering(rs.factor, cx.contact->wall_stiffness_N_per_mm, pts, m, rs.dq.data(), rs.low_rank,
                              [nfree](const RodState&, int u) { return u < nfree ? u : -1; });
          const double s2 = rs.grad.head(nfree).dot(rs.dq.head(nfree));
          if (s2 < 0.0)
            slope = s2;
          else
            rs.dq.head(size) = rs.q_trial.head(size);
          alpha0 = std::max(free_point_step_limit(rs), 1e-6);
        }
      }
    }
    double alpha = alpha0;
    const bool accepted = backtrack(phi, slope, alpha0, [&](double a) {
      alpha = a;
      if (probed && a == alpha0) {
        probed = false;
        return probe;
      }
      rs.q_trial.head(size) = rs.q.head(size) + a * rs.dq.head(size);
      return potential(cx, rs, rs.q_trial, nullptr, nullptr);
    });
    if (!accepted) {
      if (!reuse_factorisation) break;
      reuse_factorisation = false;  // the old matrix misled: assemble a fresh one and retry
      continue;
    }
    rs.q.head(size) = rs.q_trial.head(size);
    if (cx.walls) requery_moved(cx, rs);
    last_full_step = alpha == 1.0;
    reuse_factorisation = so.reuse_factorisation && alpha == 1.0 && !reuse_factorisation;
  }
  iterations += it;
  return true;
}

// ---- a coaxial pair solved together ---------------------------------------------------------------

// the global unknown of local unknown u of a rod in the pair system
inline int pair_index(const RodState& rs, int u) { return 4 * rs.pair_block[u / 4] + u % 4; }

// orders both rods' free nodes by distance from the sheath (deepest first) as the pair system's
// node blocks, and returns the bandwidth its Hessian needs (each rod's own band, and every link's
// inner nodes against its outer nodes), or -1 when that exceeds `max_bandwidth`
int order_pair(int max_bandwidth, RodState& in, RodState& out) {
  const int ni = in.n - 2, no = out.n - 2;
  int a = 0, b = 0, g = 0;
  while (a < ni || b < no) {
    const double sa = a < ni ? in.depth_mm - in.node_s_mm[a] : -std::numeric_limits<double>::infinity();
    const double sb = b < no ? out.depth_mm - out.node_s_mm[b] : -std::numeric_limits<double>::infinity();
    if (sa >= sb)
      in.pair_block[a++] = g++;
    else
      out.pair_block[b++] = g++;
  }
  int bw = 0;
  for (RodState* rs : {&in, &out}) {
    const int nfree = free_count(*rs);
    for (int u = 0; u < nfree; ++u) rs->pair_map[u] = pair_index(*rs, u);
    for (int u = 0; u + 1 < nfree; ++u) {
      const int v = std::min(u + kRodHessianBandwidth, nfree - 1);
      bw = std::max(bw, pair_index(*rs, v) - pair_index(*rs, u));
    }
  }
  for (int sl = 0; sl < 2 * ni; ++sl) {
    const CoaxialLink& L = in.links[sl];
    if (!held(L, sl)) continue;
    const PointRef p = point_of_slot(sl);
    for (int x : {p.a, p.b}) {
      if (x >= ni) continue;
      for (int y : {L.edge, L.edge + 1, L.anchor_edge, L.anchor_edge + 1}) {
        if (y >= no) continue;
        bw = std::max(bw, 4 * std::abs(in.pair_block[x] - out.pair_block[y]) + 3);
      }
    }
  }
  return bw <= max_bandwidth ? bw : -1;
}

// a 3x3 block k between the point (a, b, wa, wb) of one rod and (c, d, wc, wd) of the other,
// added to the pair system at their global unknowns (free nodes only)
void add_cross_block(BandedLdlt& h, const RodState& ra, const PointRef& pa, const RodState& rb, const PointRef& pb,
                     const Eigen::Matrix3d& k) {
  const int ia[2] = {pa.a, pa.b}, ib[2] = {pb.a, pb.b};
  const double wa[2] = {pa.wa, pa.wb}, wb[2] = {pb.wa, pb.wb};
  const int fa = ra.n - 2, fb = rb.n - 2;
  for (int u = 0; u < 2; ++u) {
    if (wa[u] == 0.0 || ia[u] >= fa || (u == 1 && ia[1] == ia[0])) continue;
    for (int v = 0; v < 2; ++v) {
      if (wb[v] == 0.0 || ib[v] >= fb || (v == 1 && ib[1] == ib[0])) continue;
      const double w = wa[u] * wb[v];
      const int ga = 4 * ra.pair_block[ia[u]], gb = 4 * rb.pair_block[ib[v]];
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) h.add(ga + r, gb + c, w * k(r, c));
    }
  }
}

// the pair system's matrix: both rods' own Hessians (in rs.hessian, their link blocks included)
// copied in, with a diagonal shift (the links' cross blocks are added by pair_coupling)
void copy_into_pair(RodState& in, RodState& out, double shift) {
  BandedLdlt& h = out.pair_hessian;
  for (const RodState* rs : {&in, &out}) h.add_mapped(rs->hessian, free_count(*rs), rs->pair_map.data(), 1.0);
  if (shift != 0.0)
    for (int i = 0; i < h.size(); ++i) h.add(i, i, shift);
}

// Newton on the pair's summed incremental potential, both rods' unknowns in one banded solve
// (pair_hessian, in the outer's state); as newton_solve otherwise
bool pair_newton(const InstrumentModel& model, const StepContext& ci, const StepContext& co, RodState& in, RodState& out, int bw,
                 int& iterations, double& residual) {
  const SolverOptions& so = model.solver;
  const ContactOptions& cc = *ci.contact;
  const int si = 4 * in.n - 1, so_ = 4 * out.n - 1, fi = free_count(in), fo = free_count(out), total = fi + fo;
  begin_solve(model, ci, in);
  begin_solve(model, co, out);
  residual = std::numeric_limits<double>::infinity();
  int it = 0;
  bool reuse_factorisation = false;
  Eigen::VectorXd& g = out.pair_grad;
  double max_diag = 1.0;
  bool elastic_kept = false, last_full_step = false;
  for (;; ++it) {
    // the gradients, with the Hessians in the same pass when a full Newton step is likely to
    // follow, the elastic parts kept from the step's first iterate while steps are full (as
    // newton_solve)
    const bool full = !reuse_factorisation && it < iteration_limit(so);
    const bool reuse = full && so.reuse_elastic_hessian && elastic_kept && last_full_step;
    const bool fused = full && (it == 0 || reuse || residual > 10.0 * so.force_tolerance_N);
    double phi = potential(ci, in, in.q, &in.grad, fused ? &in.hessian : nullptr, reuse) +
                 potential(co, out, out.q, &out.grad, fused ? &out.hessian : nullptr, reuse);
    phi += pair_coupling(cc, in, in.q, out, out.q, true, fused, false);
    const double last_residual = residual;
    residual = std::max(in.grad.head(fi).cwiseAbs().maxCoeff(), out.grad.head(fo).cwiseAbs().maxCoeff());
    if (!std::isfinite(phi) || !std::isfinite(residual)) return false;
    if ((it > 0 && residual <= so.force_tolerance_N) || stop_iterating(so, it, residual)) break;
    if (full) {
      if (!fused || (reuse && residual > 0.01 * last_residual)) {
        potential(ci, in, in.q, &in.grad, &in.hessian);
        potential(co, out, out.q, &out.grad, &out.hessian);
        pair_coupling(cc, in, in.q, out, out.q, true, true, false);
      }
      elastic_kept = true;
      // the pair matrix: the links' cross blocks, both rods' own Hessians, and a diagonal shift
      // growing until it factorises (Levenberg-Marquardt)
      max_diag = 0.0;
      for (const RodState* rs : {&in, &out})
        for (int t = 0; t < free_count(*rs); ++t) max_diag = std::max(max_diag, rs->hessian.get(t, t));
      out.lm_shift = next_lm_shift(out.lm_shift, [&](double ratio) {
        out.pair_hessian.resize(total, bw);
        pair_coupling(cc, in, in.q, out, out.q, false, false, true);
        copy_into_pair(in, out, ratio * max_diag);
        return out.pair_hessian.factorize(1e-10) == 0;
      });
    }
    // the Newton step with the factorised pair matrix, into both rods' dq
    auto newton_step = [&] {
      for (int u = 0; u < fi; ++u) g[pair_index(in, u)] = -in.grad[u];
      for (int u = 0; u < fo; ++u) g[pair_index(out, u)] = -out.grad[u];
      out.pair_hessian.solve(g.data());
      in.dq.head(si).setZero();
      out.dq.head(so_).setZero();
      for (int u = 0; u < fi; ++u) in.dq[u] = g[pair_index(in, u)];
      for (int u = 0; u < fo; ++u) out.dq[u] = g[pair_index(out, u)];
    };
    double shift = 0.0;
    for (int attempt = 0;; ++attempt) {
      newton_step();
      if (!full || !ci.walls ||
          !trust_shift(so, residual, attempt, std::min(free_point_step_limit(in), free_point_step_limit(out)), shift))
        break;
      out.pair_hessian.resize(total, bw);
      pair_coupling(cc, in, in.q, out, out.q, false, false, true);
      copy_into_pair(in, out, out.lm_shift * max_diag + shift);
      if (out.pair_hessian.factorize(1e-10) != 0) return false;
    }
    double slope = in.grad.head(fi).dot(in.dq.head(fi)) + out.grad.head(fo).dot(out.dq.head(fo));
    if (!(slope < 0.0)) {
      const double scale = -1.0 / std::max(max_diag, 1e-12);
      in.dq.head(fi) = scale * in.grad.head(fi);
      out.dq.head(fo) = scale * out.grad.head(fo);
      slope = in.grad.head(fi).dot(in.dq.head(fi)) + out.grad.head(fo).dot(out.dq.head(fo));
    }
    double alpha0 = ci.walls ? std::max(std::min(free_point_step_limit(in), free_point_step_limit(out)), 1e-6) : 1.0;
    bool probed = false;
    double probe = 0.0;
    if (full && ci.walls && cc.anticipate_mm > 0.0) {
      probed = true;
      if (fails_first_test(phi, slope, alpha0, probe, [&](double a) {
            in.q_trial.head(si) = in.q.head(si) + a * in.dq.head(si);
            out.q_trial.head(so_) = out.q.head(so_) + a * out.dq.head(so_);
            return potential(ci, in, in.q_trial, nullptr, nullptr) + potential(co, out, out.q_trial, nullptr, nullptr) +
                   pair_coupling(cc, in, in.q_trial, out, out.q_trial, false, false, false);
          })) {
        Entering pts[kMaxAnticipated];
        int m = 0;
        collect_entering(in, pts, m, kMaxAnticipated, cc.anticipate_mm);
        collect_entering(out, pts, m, kMaxAnticipated, cc.anticipate_mm);
        if (m > 0) {
          for (int u = 0; u < fi; ++u) g[pair_index(in, u)] = in.dq[u];
          for (int u = 0; u < fo; ++u) g[pair_index(out, u)] = out.dq[u];
          semismooth_entering(out.pair_hessian, cc.wall_stiffness_N_per_mm, pts, m, g.data(), out.low_rank,
                              [](const RodState& r, int u) { return u < free_count(r) ? pair_index(r, u) : -1; });
          for (int u = 0; u < fi; ++u) in.dq[u] = g[pair_index(in, u)];
          for (int u = 0; u < fo; ++u) out.dq[u] = g[pair_index(out, u)];
          const double s2 = in.grad.head(fi).dot(in.dq.head(fi)) + out.grad.head(fo).dot(out.dq.head(fo));
          if (s2 < 0.0) {
            slope = s2;
            probed = false;
          } else {
            newton_step();  // not a descent direction for the true potential: the plain step
          }
          alpha0 = std::max(std::min(free_point_step_limit(in), free_point_step_limit(out)), 1e-6);
        }
      }
    }
    double alpha = alpha0;
    const bool accepted = backtrack(phi, slope, alpha0, [&](double a) {
      alpha = a;
      if (probed && a == alpha0) {
        probed = false;
        return probe;
      }
      in.q_trial.head(si) = in.q.head(si) + a * in.dq.head(si);
      out.q_trial.head(so_) = out.q.head(so_) + a * out.dq.head(so_);
      return potential(ci, in, in.q_trial, nullptr, nullptr) + potential(co, out, out.q_trial, nullptr, nullptr) +
             pair_coupling(*ci.contact, in, in.q_trial, out, out.q_trial, false, false, false);
    });
    if (!accepted) {
      if (!reuse_factorisation) break;
      reuse_factorisation = false;
      continue;
    }
    in.q.head(si) = in.q_trial.head(si);
    out.q.head(so_) = out.q_trial.head(so_);
    if (ci.walls) {
      requery_moved(ci, in);
      requery_moved(co, out);
    }
    last_full_step = alpha == 1.0;
    reuse_factorisation = so.reuse_factorisation && alpha == 1.0 && !reuse_factorisation;
  }
  iterations += it;
  return true;
}

// after the last solve of the step: the rates (and BDF2's history), the clamp's reaction, the
// reference frames
void finish_rod(const InstrumentModel& model, const StepContext& cx, RodState& rs) {
  const SolverOptions& so = model.solver;
  const int n = rs.n, size = 4 * n - 1, nfree = free_count(rs);
  const double h = so.dt_s;
  const bool bdf2 = !so.quasi_static && so.integrator == Integrator::kBdf2 && rs.has_history;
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
    throw InputError("path", "starts " + format_number((path_mm.front() - m.sheath.point_mm).norm()) + " mm from the sheath point: it must start there");
  double total = 0.0;
  for (size_t k = 1; k < path_mm.size(); ++k) total += (path_mm[k] - path_mm[k - 1]).norm();
  if (total + 1e-9 < rs.depth_mm)
    throw InputError("path", "is " + format_number(total) + " mm long: accepted at least the inserted depth, " + format_number(rs.depth_mm) + " mm");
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
    throw InputError("discretisation", "tip_element_mm: " + format_number(disc.tip_element_mm) + " is out of range: accepted (0, 5] mm");
  if (!(disc.fine_length_mm >= 0.0))
    throw InputError("discretisation", "fine_length_mm: " + format_number(disc.fine_length_mm) + " must be >= 0 mm");
  if (!(disc.proximal_element_mm >= disc.tip_element_mm && disc.proximal_element_mm <= 10.0))
    throw InputError("discretisation", "proximal_element_mm: " + format_number(disc.proximal_element_mm) +
                                           " is out of range: accepted tip_element_mm (" + format_number(disc.tip_element_mm) + ") to 10 mm");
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
  double tau_length = 0.0, length = 0.0;
  for (const InstrumentSection& sec : spec.sections) tau_length += sec.internal_damping_s * sec.length_mm, length += sec.length_mm;
  m.damping_s = length > 0.0 ? tau_length / length : 0.0;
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

namespace {

// the rules of run_inside, for a pair (the sheath excepted: run_inside copies it, check_coaxial
// requires it)
void check_pair(const InstrumentModel& model, int inner, int outer) {
  const int count = static_cast<int>(model.rods.size());
  if (inner < 0 || inner >= count || outer < 0 || outer >= count)
    throw InputError("coaxial", "instrument " + std::to_string(inner) + " inside " + std::to_string(outer) + ": the scene has " +
                                    std::to_string(count) + " instruments (0 to " + std::to_string(count - 1) + ")");
  const RodModel& in = model.rods[static_cast<size_t>(inner)];
  const RodModel& out = model.rods[static_cast<size_t>(outer)];
  if (inner == outer) throw InputError("coaxial", in.spec.id + ": an instrument cannot run inside itself");
  if (out.inside >= 0)
    throw InputError("coaxial", out.spec.id + " runs inside another instrument: accepted one level (a wire inside a catheter)");
  for (int k = 0; k < count; ++k) {
    if (k != inner && model.rods[static_cast<size_t>(k)].inside == outer)
      throw InputError("coaxial", out.spec.id + " already holds " + model.rods[static_cast<size_t>(k)].spec.id + ": accepted one inner instrument each");
    if (model.rods[static_cast<size_t>(k)].inside == inner)
      throw InputError("coaxial", in.spec.id + " holds " + model.rods[static_cast<size_t>(k)].spec.id + ": accepted one level (a wire inside a catheter)");
  }
  const double lumen = min_inner_diameter(out.spec), od = max_outer_diameter(in.spec);
  if (!(lumen > 0.0)) throw InputError("coaxial", out.spec.id + " has no lumen (inner diameter 0): nothing can run inside it");
  if (!(od < lumen))
    throw InputError("coaxial", in.spec.id + " (outer diameter up to " + format_number(od) + " mm) does not fit inside " + out.spec.id +
                                    " (lumen down to " + format_number(lumen) + " mm)");
}

void check_coaxial(const InstrumentModel& model, int inner, int outer) {
  check_pair(model, inner, outer);
  const Sheath& a = model.rods[static_cast<size_t>(inner)].sheath;
  const Sheath& b = model.rods[static_cast<size_t>(outer)].sheath;
  if ((a.point_mm - b.point_mm).norm() > 1e-9 || (a.direction - b.direction).norm() > 1e-9)
    throw InputError("coaxial", model.rods[static_cast<size_t>(inner)].spec.id + " runs inside " +
                                    model.rods[static_cast<size_t>(outer)].spec.id + " but enters at another sheath: use run_inside");
}

}  // namespace

void run_inside(InstrumentModel& model, int inner, int outer) {
  check_pair(model, inner, outer);
  RodModel& in = model.rods[static_cast<size_t>(inner)];
  in.sheath = model.rods[static_cast<size_t>(outer)].sheath;
  in.inside = outer;
}

void validate_options(const ContactOptions& c, const SolverOptions& s) {
  auto positive = [](double v, const char* subject, const char* field) {
    if (!(v > 0.0) || !std::isfinite(v)) throw InputError(subject, std::string(field) + ": " + format_number(v) + " must be > 0");
  };
  positive(c.wall_stiffness_N_per_mm, "contact", "wall_stiffness_N_per_mm");
  positive(c.friction_stiffness_N_per_mm, "contact", "friction_stiffness_N_per_mm");
  positive(c.event_force_N, "contact", "event_force_N");
  positive(c.coaxial_stiffness_N_per_mm, "contact", "coaxial_stiffness_N_per_mm");
  if (!(c.coaxial_mu_kinetic >= 0.0 && c.coaxial_mu_static >= c.coaxial_mu_kinetic))
    throw InputError("contact", "coaxial_mu_static/coaxial_mu_kinetic: " + format_number(c.coaxial_mu_static) + "/" + format_number(c.coaxial_mu_kinetic) +
                                    ": accepted static >= kinetic >= 0");
  auto non_negative = [](double v, const char* subject, const char* field) {
    if (!(v >= 0.0) || !std::isfinite(v)) throw InputError(subject, std::string(field) + ": " + format_number(v) + " must be >= 0");
  };
  non_negative(c.margin_mm, "contact", "margin_mm");
  non_negative(c.relinearise_mm, "contact", "relinearise_mm");
  non_negative(c.anticipate_mm, "contact", "anticipate_mm");
  non_negative(s.trust_step_mm, "solver", "trust_step_mm");
  for (int k = 0; k < 4; ++k)
    if (!(c.mu_kinetic[k] >= 0.0 && c.mu_static[k] >= c.mu_kinetic[k]))
      throw InputError("contact", "mu_static/mu_kinetic[" + std::to_string(k) + "]: " + format_number(c.mu_static[k]) + "/" +
                                      format_number(c.mu_kinetic[k]) + ": accepted static >= kinetic >= 0");
  if (!(s.dt_s > 0.0 && s.dt_s <= 0.05)) throw InputError("solver", "dt_s: " + format_number(s.dt_s) + " is out of range: accepted (0, 0.05] s");
  if (s.max_newton_iterations < 1)
    throw InputError("solver", "max_newton_iterations: " + std::to_string(s.max_newton_iterations) + " must be >= 1");
  if (s.rescue_iterations < 0 || s.rescue_iterations > 20)
    throw InputError("solver", "rescue_iterations: " + std::to_string(s.rescue_iterations) + ": accepted 0 to 20");
  positive(s.rescue_force_N, "solver", "rescue_force_N");
  positive(s.force_tolerance_N, "solver", "force_tolerance_N");
  if (s.coaxial_sweeps < 1 || s.coaxial_sweeps > 20)
    throw InputError("solver", "coaxial_sweeps: " + std::to_string(s.coaxial_sweeps) + ": accepted 1 to 20");
  if (s.coaxial_max_bandwidth < 12 || s.coaxial_max_bandwidth > 200)
    throw InputError("solver", "coaxial_max_bandwidth: " + std::to_string(s.coaxial_max_bandwidth) + ": accepted 12 to 200");
  positive(s.max_insertion_speed_mm_per_s, "solver", "max_insertion_speed_mm_per_s");
  positive(s.max_roll_speed_rad_per_s, "solver", "max_roll_speed_rad_per_s");
}

SimState init_state(const InstrumentModel& model, const std::vector<double>& depth_mm, const std::vector<double>& roll_rad,
                    InitialShape shape) {
  validate_options(model.contact, model.solver);
  for (size_t r = 0; r < model.rods.size(); ++r)
    if (model.rods[r].inside >= 0) check_coaxial(model, static_cast<int>(r), model.rods[r].inside);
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
      throw InputError("initial depth", m.spec.id + ": " + format_number(depth) + " mm is out of range: accepted " + format_number(min_depth) + " to " +
                                            format_number(max_depth) + " mm");
    RodState rs;
    const int cap = m.capacity_nodes;
    rs.depth_mm = depth;
    rs.roll_rad = roll_rad.empty() ? 0.0 : roll_rad[r];
    // active nodes: the grid nodes the depth reaches past by a quarter element
    int count = 1;
    while (count < static_cast<int>(m.grid_s_mm.size()) && m.grid_s_mm[count] + 0.25 * grid_step(m, count) <= depth) ++count;
    if (count + 2 > cap)
      throw InputError("initial depth", m.spec.id + ": " + format_number(depth) + " mm needs " + std::to_string(count + 2) +
                                            " nodes; the pool holds " + std::to_string(cap));
    rs.n = count + 2;
    const size_t qcap = static_cast<size_t>(4 * cap - 1);
    for (Eigen::VectorXd* v : {&rs.q, &rs.q_prev, &rs.v, &rs.q_old, &rs.v_old, &rs.grad, &rs.dq, &rs.q_trial, &rs.q_hat, &rs.grad_prev, &rs.q_damp_ref})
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
    rs.links.reserve(2 * static_cast<size_t>(cap));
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
    rs.links.assign(2 * static_cast<size_t>(n), CoaxialLink{});
    rs.pair_block.assign(static_cast<size_t>(cap), 0);
    rs.pair_map.assign(4 * static_cast<size_t>(cap), 0);
    rs.hessian = BandedLdlt(4 * cap - 1, kRodHessianBandwidth);
    rs.factor = rs.hessian;
    rs.low_rank.setZero(4 * cap - 1, kMaxAnticipated);
    rs.elastic_hessian = rs.hessian;
    contact_capacity += (m.inside >= 0 ? 4 : 2) * static_cast<size_t>(cap);  // wall slots, and links
    st.rods.push_back(std::move(rs));
  }
  st.contacts.resize(contact_capacity);
  // a rod holding another solves the pair's system: room for both rods' free unknowns
  for (size_t r = 0; r < model.rods.size(); ++r) {
    const int o = model.rods[r].inside;
    if (o < 0) continue;
    const int unknowns = 4 * (model.rods[r].capacity_nodes - 2) + 4 * (model.rods[static_cast<size_t>(o)].capacity_nodes - 2);
    st.rods[static_cast<size_t>(o)].pair_hessian = BandedLdlt(unknowns, model.solver.coaxial_max_bandwidth);
    st.rods[static_cast<size_t>(o)].pair_grad.setZero(unknowns);
    st.rods[static_cast<size_t>(o)].low_rank.setZero(std::max<Eigen::Index>(unknowns, st.rods[static_cast<size_t>(o)].low_rank.rows()), kMaxAnticipated);
  }
  // an inner instrument starts along its outer's axis, continuing straight beyond the outer's tip
  for (size_t r = 0; r < model.rods.size(); ++r) {
    const int o = model.rods[r].inside;
    if (o < 0) continue;
    const RodState& out = st.rods[static_cast<size_t>(o)];
    std::vector<Vector3d> path;
    for (int i = out.n - 2; i >= 0; --i) path.push_back(out.q.segment<3>(4 * i));
    const double beyond = st.rods[r].depth_mm - out.depth_mm;
    if (beyond > 0.0) path.push_back(path.back() + (beyond + 1.0) * Vector3d(out.q.segment<3>(0) - out.q.segment<3>(4)).normalized());
    place_rod_along(model, st, static_cast<int>(r), path);
  }
  return st;
}

// ---- the step --------------------------------------------------------------------------------------

namespace {

void step_impl(const InstrumentModel& model, const VesselModel& vessel, const Inputs& inputs, SimState& state,
               const WallContactModel* wall, WallContactState* wall_state) {
  const SolverOptions& so = model.solver;
  StepStats& stats = state.stats;
  stats.newton_iterations = 0;
  stats.residual_N = 0.0;
  bool limited = false;
  const bool walls = model.contact.enabled && vessel.has_lumen();
  const double h = so.dt_s;
  const int rods = static_cast<int>(std::min(model.rods.size(), state.rods.size()));
  state.contact_count = 0;
  stats.wall_events = 0;
  stats.max_wall_force_N = 0.0;
  stats.coaxial_contacts = 0;
  const InstrumentInput none{};
  auto input_of = [&](int r) -> const InstrumentInput& {
    return r < static_cast<int>(inputs.instruments.size()) ? inputs.instruments[r] : none;
  };
  // the instrument running inside rod r, or -1 (run_inside allows at most one)
  auto inner_of = [&](int r) {
    for (int k = 0; k < rods; ++k)
      if (model.rods[k].inside == r) return k;
    return -1;
  };
  auto context = [&](int r) {
    const RodModel& m = model.rods[r];
    const RodState& rs = state.rods[r];
    const InstrumentInput& in = input_of(r);
    StepContext cx{&m, &model.contact, &vessel, walls,
                   so.quasi_static ? 0.0 : inertia_factor(so.integrator, rs.has_history) / (h * h),
                   so.damping && !so.quasi_static ? 1.0 / h : 0.0, 0.0, in.tip_force_N, in.tip_torque_Nmm,
                   so.exact_hessian ? RodHessianMode::kExact : RodHessianMode::kGaussNewton};
    cx.internal_damping = so.damping && !so.quasi_static ? m.damping_s / h : 0.0;
    if (m.inside >= 0 && m.inside < rods) cx.outer = &state.rods[m.inside];
    const int k = inner_of(r);
    if (k >= 0) cx.inner = &state.rods[k];
    if (wall && walls) {
      cx.wall = wall;
      cx.wall_state = wall_state;
      cx.wall_phase = wall->coupling.phase(wall_state->coupling);
      cx.wall_give_mm = wall_state->wall.stats.max_displacement_mm + 0.1 * model.contact.margin_mm;
    }
    return cx;
  };
  // 1. the proximal ends move; the material slides along each rod's current line by the depth
  // change (the Newton loop starts from there; q_prev keeps where each material node was); nodes
  // enter or leave at the sheath
  for (int r = 0; r < rods; ++r) {
    const RodModel& m = model.rods[r];
    RodState& rs = state.rods[r];
    const double depth_before = rs.depth_mm;
    limited |= apply_inputs(m, so, input_of(r), rs);
    rs.q_prev.head(4 * rs.n - 1) = rs.q.head(4 * rs.n - 1);
    slide_along(rs, rs.depth_mm - depth_before);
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
    rs.step_failed = false;
    rs.step_residual_N = 0.0;
  }
  // 2. coaxial links (which inner points lie inside their outer), then the wall contact sets
  for (int r = 0; r < rods; ++r) {
    const int o = model.rods[r].inside;
    if (o < 0 || o >= rods) continue;
    begin_links(model.rods[o], state.rods[r], state.rods[o]);
    project_links(model.rods[o], state.rods[r], state.rods[o]);
  }
  for (int r = 0; r < rods; ++r) {
    if (!walls) break;
    try {
      update_contact_set(context(r), state.rods[r]);
    } catch (const std::exception&) {
      state.rods[r].step_failed = true;
    }
  }
  // 3. the solves: each rod alone, or a coaxial pair together in one banded system (block
  // Gauss-Seidel sweeps between the two when that system's band would be too wide)
  for (int r = 0; r < rods; ++r) {
    RodState& rs = state.rods[r];
    if (model.rods[r].inside >= 0 && model.rods[r].inside < rods) continue;  // solved with its outer
    const int k = inner_of(r);
    try {
      if (k < 0) {
        if (!rs.step_failed && !newton_solve(model, context(r), rs, stats.newton_iterations, rs.step_residual_N))
          rs.step_failed = true;
        continue;
      }
      RodState& in = state.rods[k];
      if (rs.step_failed || in.step_failed) {
        rs.step_failed = in.step_failed = true;
        continue;
      }
      const int bw = order_pair(so.coaxial_max_bandwidth, in, rs);
      if (bw >= 0) {
        StepContext co = context(r), ci = context(k);
        co.pair = ci.pair = true;
        double residual = 0.0;
        if (!pair_newton(model, ci, co, in, rs, bw, stats.newton_iterations, residual))
          rs.step_failed = in.step_failed = true;
        rs.step_residual_N = in.step_residual_N = residual;
      } else {
        ++stats.coaxial_fallback_steps;
        for (int sweep = 0; sweep < so.coaxial_sweeps && !rs.step_failed && !in.step_failed; ++sweep) {
          if (sweep > 0) project_links(model.rods[r], in, rs);
          if (!newton_solve(model, context(k), in, stats.newton_iterations, in.step_residual_N)) in.step_failed = true;
          if (!in.step_failed && !newton_solve(model, context(r), rs, stats.newton_iterations, rs.step_residual_N))
            rs.step_failed = true;
        }
        if (rs.step_failed || in.step_failed) rs.step_failed = in.step_failed = true;
      }
    } catch (const std::exception&) {
      rs.step_failed = true;
      if (k >= 0) state.rods[k].step_failed = true;
    }
  }
  // 4. rates, reactions, the friction return maps; a failed rod rolls back
  for (int r = 0; r < rods; ++r) {
    const RodModel& m = model.rods[r];
    RodState& rs = state.rods[r];
    const int size = 4 * rs.n - 1;
    if (!rs.step_failed) {
      try {
        const StepContext cx = context(r);
        finish_rod(model, cx, rs);
        if (walls) finish_contacts(cx, rs);
        if (m.inside >= 0 && m.inside < rods) finish_links(model.contact, rs, state.rods[m.inside]);
      } catch (const std::exception&) {
        rs.step_failed = true;
      }
    }
    if (rs.step_failed) {
      // roll back: the rod stays where it was, at rest
      ++stats.solver_failures;
      rs.q.head(size) = rs.q_prev.head(size);
      rs.v.head(size).setZero();
      rs.has_history = false;
      for (ContactSlot& s : rs.slots) s = ContactSlot{};
      for (CoaxialLink& l : rs.links) l = CoaxialLink{};
    } else {
      stats.residual_N = std::max(stats.residual_N, rs.step_residual_N);
      if (rs.step_residual_N > so.force_tolerance_N) ++stats.unconverged_steps;
    }
    rs.tip_mm = rs.q.segment<3>(0);
    rs.tip_direction = (rs.q.segment<3>(0) - rs.q.segment<3>(4)).normalized();
  }
  // 5. the contact list: wall contacts, then inner points pressing on their outer's lumen
  for (int r = 0; r < rods && walls; ++r) {
    const RodState& rs = state.rods[r];
    for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) {
      const ContactSlot& slot = rs.slots[sl];
      if (!slot.active || !(slot.normal_force_N > 0.0)) continue;
      if (state.contact_count >= static_cast<int>(state.contacts.size())) break;
      RodContact& c = state.contacts[state.contact_count++];
      const PointRef pr = point_of_slot(sl);
      c.rod = r;
      c.with = -1;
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
  stats.contacts = state.contact_count;
  for (int r = 0; r < rods; ++r) {
    const RodState& rs = state.rods[r];
    const int o = model.rods[r].inside;
    if (o < 0 || o >= rods) continue;
    const RodState& out = state.rods[o];
    for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) {
      const CoaxialLink& L = rs.links[sl];
      if (!held(L, sl) || !(L.normal_force_N > so.force_tolerance_N)) continue;
      ++stats.coaxial_contacts;
      if (state.contact_count >= static_cast<int>(state.contacts.size())) continue;
      RodContact& c = state.contacts[state.contact_count++];
      c.rod = r;
      c.with = o;
      c.s_mm = slot_arc(rs, sl);
      c.point_mm = point_pos(rs.q, point_of_slot(sl));
      const Vector3d w = c.point_mm - edge_point(out.q, L.edge, L.t);
      const Vector3d radial = w - L.axis.dot(w) * L.axis;
      c.normal = radial.norm() > 0.0 ? Vector3d(-radial.normalized()) : Vector3d::Zero();
      c.normal_force_N = L.normal_force_N;
      c.friction_force_N = L.friction_force_N * L.axis;
      c.sliding = L.sliding;
    }
  }
  // 6. a deformable wall takes the contact forces (normal and friction, the rods' on it) as
  // impulses of this step and steps every K-th call
  if (wall && walls) {
    const WallModel& wm = *wall->wall;
    for (int r = 0; r < rods; ++r) {
      const RodState& rs = state.rods[r];
      for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) {
        const ContactSlot& slot = rs.slots[sl];
        if (!slot.active || slot.wall_triangle < 0 || !(slot.normal_force_N > 0.0)) continue;
        WallPoint wp;
        wp.lumen_triangle = slot.wall_triangle;
        wp.bary = slot.wall_bary;
        const Vector3d on_rod = slot.normal_force_N * slot.normal + slot.friction_force_N;
        if (on_rod.allFinite()) wall->coupling.add_contact_force(wm, wall_state->coupling, wp, -on_rod, h);
      }
    }
    wall->coupling.advance(wm, wall_state->wall, wall_state->coupling);
  }
  if (limited) ++stats.rate_limited_steps;
  state.time_s += h;
  ++state.steps;
}

}  // namespace

void step(const InstrumentModel& model, const VesselModel& vessel, const Inputs& inputs, SimState& state) {
  step_impl(model, vessel, inputs, state, nullptr, nullptr);
}

void step(const InstrumentModel& model, const VesselModel& vessel, const Inputs& inputs, SimState& state,
          const WallContactModel& wall, WallContactState& wall_state) {
  step_impl(model, vessel, inputs, state, &wall, &wall_state);
}

void check_wall_contact(const InstrumentModel& model, const WallContactModel& wall) {
  const double K = wall.coupling.instrument_steps_per_wall_step();
  const double want = K * model.solver.dt_s, have = wall.wall->dt_s;
  if (!(std::abs(have - want) <= 1e-9 * want))
    throw InputError("wall.dt_s", "is " + format_number(have) + " s; accepted: " + format_number(want) + " s (instrument_steps_per_wall_step " +
                                      format_number(K) + " x solver.dt_s " + format_number(model.solver.dt_s) + " s)");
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
