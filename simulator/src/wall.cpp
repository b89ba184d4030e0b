// The deformable vessel wall: model building, the implicit step and its CG solve, the static
// solve of the verification cases. The equations are in WALL.md.
#include "vasculab/simulator/wall.h"

#include <Eigen/SVD>
#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <unordered_map>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"

namespace vasculab {

namespace {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

std::string idx(const std::string& field, size_t i) { return field + "[" + std::to_string(i) + "]"; }

void check_material(const WallMaterial& m, const std::string& where) {
  if (!(std::isfinite(m.youngs_N_per_mm2) && m.youngs_N_per_mm2 > 0.0))
    throw InputError(where + ".youngs_N_per_mm2", "is " + format_number(m.youngs_N_per_mm2) +
                                                      "; accepted: a finite Young's modulus > 0 N/mm^2 (MPa; 1 kPa = 1e-3 N/mm^2)");
  if (!(m.poisson > -1.0 && m.poisson < 0.5))
    throw InputError(where + ".poisson", "is " + format_number(m.poisson) + "; accepted: -1 < Poisson's ratio < 0.5");
  if (!(std::isfinite(m.density_t_per_mm3) && m.density_t_per_mm3 > 0.0))
    throw InputError(where + ".density_t_per_mm3",
                     "is " + format_number(m.density_t_per_mm3) + "; accepted: a finite density > 0 t/mm^3 (1060 kg/m^3 = 1.06e-9)");
  if (!(std::isfinite(m.rayleigh_alpha_per_s) && m.rayleigh_alpha_per_s >= 0.0))
    throw InputError(where + ".rayleigh_alpha_per_s", "is " + format_number(m.rayleigh_alpha_per_s) + "; accepted: a finite value >= 0 1/s");
  if (!(std::isfinite(m.rayleigh_beta_s) && m.rayleigh_beta_s >= 0.0))
    throw InputError(where + ".rayleigh_beta_s", "is " + format_number(m.rayleigh_beta_s) + "; accepted: a finite value >= 0 s");
}

void check_options(const WallModelOptions& o) {
  check_material(o.material, "material");
  for (const auto& [region, mat] : o.region_materials) check_material(mat, idx("region_materials", static_cast<size_t>(region)));
  if (!(std::isfinite(o.dt_s) && o.dt_s > 0.0 && o.dt_s <= 1.0))
    throw InputError("dt_s", "is " + format_number(o.dt_s) + "; accepted: 0 < dt <= 1 s");
  if (!(o.cg_tolerance > 0.0 && o.cg_tolerance < 1.0))
    throw InputError("cg_tolerance", "is " + format_number(o.cg_tolerance) + "; accepted: 0 < tolerance < 1 (relative residual)");
  if (o.cg_max_iterations < 1) throw InputError("cg_max_iterations", "is " + std::to_string(o.cg_max_iterations) + "; accepted: >= 1");
  if (o.polar_iterations < 1) throw InputError("polar_iterations", "is " + std::to_string(o.polar_iterations) + "; accepted: >= 1");
  if (!(std::isfinite(o.tissue_support_N_per_mm3) && o.tissue_support_N_per_mm3 >= 0.0))
    throw InputError("tissue_support_N_per_mm3", "is " + format_number(o.tissue_support_N_per_mm3) + "; accepted: a finite stiffness >= 0 N/mm^3");
  if (!(std::isfinite(o.opening_anchor_N_per_mm3) && o.opening_anchor_N_per_mm3 >= 0.0))
    throw InputError("opening_anchor_N_per_mm3", "is " + format_number(o.opening_anchor_N_per_mm3) + "; accepted: a finite stiffness >= 0 N/mm^3");
  if (!(std::isfinite(o.active_window_radius_mm) && o.active_window_radius_mm >= 0.0))
    throw InputError("active_window_radius_mm", "is " + format_number(o.active_window_radius_mm) + "; accepted: 0 (no active set) or a radius > 0 mm");
  if (o.active_window_radius_mm > 0.0 && o.kind != WallModelKind::kFem)
    throw InputError("active_window_radius_mm", "is " + format_number(o.active_window_radius_mm) + " with the mass-spring model; accepted: 0 (the active set needs FEM)");
  if (o.active_window_radius_mm > 0.0 && o.preconditioner != WallPreconditioner::kRestCholesky)
    throw InputError("active_window_radius_mm", "is " + format_number(o.active_window_radius_mm) + " with block-Jacobi; accepted: 0 (the active set needs kRestCholesky)");
  if (!(std::isfinite(o.active_hold_s) && o.active_hold_s >= 0.0))
    throw InputError("active_hold_s", "is " + format_number(o.active_hold_s) + "; accepted: a time >= 0 s");
  if (!(std::isfinite(o.active_release_mm) && o.active_release_mm > 0.0))
    throw InputError("active_release_mm", "is " + format_number(o.active_release_mm) + "; accepted: a distance > 0 mm");
}

double triangle_area(const Vector3d& a, const Vector3d& b, const Vector3d& c) { return 0.5 * (b - a).cross(c - a).norm(); }

// nodes and vertices for a model whose elements use `used` vertices (mesh order)
void number_nodes(WallModel& m, const std::vector<Vec3>& vertices, const std::vector<char>& used) {
  m.vertex_node.assign(vertices.size(), -1);
  for (size_t v = 0; v < vertices.size(); ++v)
    if (used[v]) {
      m.vertex_node[v] = static_cast<int32_t>(m.node_vertex.size());
      m.node_vertex.push_back(static_cast<int32_t>(v));
      m.rest_mm.push_back(vertices[v]);
    }
  const size_t n = m.rest_mm.size();
  m.fixed_axes.assign(n, 0);
  m.anchor_N_per_mm.assign(n, 0.0);
  m.lumped_mass_t.assign(n, 0.0);
  m.node_area_mm2.assign(n, 0.0);
}

int32_t node_of(const WallModel& m, int32_t vertex, const std::string& field) {
  if (vertex < 0 || static_cast<size_t>(vertex) >= m.vertex_node.size())
    throw InputError(field, "vertex " + std::to_string(vertex) + " is out of range; accepted 0.." +
                                std::to_string(static_cast<long long>(m.vertex_node.size()) - 1));
  const int32_t n = m.vertex_node[static_cast<size_t>(vertex)];
  if (n < 0) throw InputError(field, "vertex " + std::to_string(vertex) + " is not used by a simulated element; accepted: a wall vertex");
  return n;
}

// the explicit Dirichlet and anchor lists of the options
void apply_vertex_conditions(WallModel& m, const WallModelOptions& o) {
  for (size_t i = 0; i < o.fixed_vertices.size(); ++i) m.fixed_axes[node_of(m, o.fixed_vertices[i], idx("fixed_vertices", i))] = 7;
  for (size_t i = 0; i < o.fixed_dofs.size(); ++i) {
    const int32_t n = node_of(m, o.fixed_dofs[i][0], idx("fixed_dofs", i));
    const int32_t axis = o.fixed_dofs[i][1];
    if (axis < 0 || axis > 2) throw InputError(idx("fixed_dofs", i), "axis " + std::to_string(axis) + "; accepted 0 (x), 1 (y), 2 (z)");
    m.fixed_axes[n] |= static_cast<uint8_t>(1u << axis);
  }
  for (size_t i = 0; i < o.anchors.size(); ++i) {
    const int32_t n = node_of(m, o.anchors[i].vertex, idx("anchors", i));
    const double k = o.anchors[i].stiffness_N_per_mm;
    if (!(std::isfinite(k) && k >= 0.0))
      throw InputError(idx("anchors", i) + ".stiffness_N_per_mm", "is " + format_number(k) + "; accepted: a finite stiffness >= 0 N/mm");
    m.anchor_N_per_mm[n] += k;
  }
}

// the block pattern from the node pairs of the elements, and each element's block indices
int32_t find_block(const WallModel& m, int32_t row, int32_t col) {
  const auto b = m.block_col.begin() + m.row_start[row], e = m.block_col.begin() + m.row_start[row + 1];
  const auto it = std::lower_bound(b, e, col);
  VASCULAB_DEMAND(it != e && *it == col, "wall pattern is missing a block");
  return static_cast<int32_t>(it - m.block_col.begin());
}

void build_pattern(WallModel& m) {
  const int n = m.nodes();
  std::vector<std::vector<int32_t>> adj(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) adj[i].push_back(i);
  for (const auto& t : m.tets)
    for (int a = 0; a < 4; ++a)
      for (int b = 0; b < 4; ++b) adj[t[a]].push_back(t[b]);
  for (const auto& s : m.springs) {
    adj[s[0]].push_back(s[1]);
    adj[s[1]].push_back(s[0]);
  }
  m.row_start.assign(static_cast<size_t>(n) + 1, 0);
  for (int i = 0; i < n; ++i) {
    std::sort(adj[i].begin(), adj[i].end());
    adj[i].erase(std::unique(adj[i].begin(), adj[i].end()), adj[i].end());
    m.row_start[i + 1] = m.row_start[i] + static_cast<int32_t>(adj[i].size());
    m.block_col.insert(m.block_col.end(), adj[i].begin(), adj[i].end());
  }
  m.diag_block.resize(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) m.diag_block[i] = find_block(m, i, i);
  m.tet_blocks.resize(m.tets.size());
  for (size_t t = 0; t < m.tets.size(); ++t)
    for (int a = 0; a < 4; ++a)
      for (int b = 0; b < 4; ++b) m.tet_blocks[t][4 * a + b] = find_block(m, m.tets[t][a], m.tets[t][b]);
  m.spring_blocks.resize(m.springs.size());
  for (size_t s = 0; s < m.springs.size(); ++s) {
    const int32_t i = m.springs[s][0], j = m.springs[s][1];
    m.spring_blocks[s] = {find_block(m, i, i), find_block(m, i, j), find_block(m, j, i), find_block(m, j, j)};
  }
  m.block_mass_t.assign(m.block_col.size(), 0.0);
  m.block_damping_mass_t_per_s.assign(m.block_col.size(), 0.0);
}

void copy_solver_options(WallModel& m, const WallModelOptions& o) {
  m.kind = o.kind;
  m.dt_s = o.dt_s;
  m.cg_tolerance = o.cg_tolerance;
  m.cg_max_iterations = o.cg_max_iterations;
  m.polar_iterations = o.polar_iterations;
  m.preconditioner = o.preconditioner;
  m.thresholds = o.thresholds;
  m.active_hold_s = o.active_hold_s;
  m.active_release_mm = o.active_release_mm;
}

uint64_t edge_key(int32_t a, int32_t b) {
  if (a > b) std::swap(a, b);
  return (static_cast<uint64_t>(static_cast<uint32_t>(a)) << 32) | static_cast<uint32_t>(b);
}

// the spring on edge (i, j), added (stiffness 0, rest length |x_i - x_j| at rest, damping beta_s)
// the first time the edge is met; its index in m.springs
size_t spring_of_edge(WallModel& m, std::unordered_map<uint64_t, size_t>& edge, int32_t i, int32_t j, double beta_s) {
  const auto [it, fresh] = edge.emplace(edge_key(i, j), m.springs.size());
  if (fresh) {
    m.springs.push_back({std::min(i, j), std::max(i, j)});
    m.spring_k_N_per_mm.push_back(0.0);
    m.spring_rest_mm.push_back((m.rest_mm[i] - m.rest_mm[j]).norm());
    m.spring_beta_s.push_back(beta_s);
  }
  return it->second;
}

// ---- rotations -------------------------------------------------------------------------------

// the rotation of F's polar decomposition, warm-started from q: Mueller, Bender, Chentanez &
// Macklin 2016, "A robust method to extract the rotational part of deformations"; for det F <= 0
// the SVD with the sign of the smallest singular value flipped (Irving, Teran & Fedkiw 2004).
// Returns true when the element is inverted.
// With `exact` the SVD is used whatever det F (then polished by the iteration): no warm start is
// needed, for the non-real-time callers (a 180-degree turn from the warm start is a saddle of the
// iteration).
bool update_rotation(const Matrix3d& F, Quaterniond& q, int iterations, double tolerance, bool exact = false) {
  const double det = F.determinant();
  const bool inverted = !(det > 0.0);
  if (inverted || exact) {
    if (!F.allFinite()) return true;
    Eigen::JacobiSVD<Matrix3d> svd(F, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Matrix3d U = svd.matrixU(), V = svd.matrixV();
    if (U.determinant() < 0.0) U.col(2) = -U.col(2);
    if (V.determinant() < 0.0) V.col(2) = -V.col(2);
    q = Quaterniond(Matrix3d(U * V.transpose()));
    q.normalize();
    if (inverted) return true;
  }
  for (int it = 0; it < iterations; ++it) {
    const Matrix3d R = q.toRotationMatrix();
    Vector3d omega = R.col(0).cross(F.col(0)) + R.col(1).cross(F.col(1)) + R.col(2).cross(F.col(2));
    omega /= std::abs(R.col(0).dot(F.col(0)) + R.col(1).dot(F.col(1)) + R.col(2).dot(F.col(2))) + 1e-9;
    const double w = omega.norm();
    if (w < tolerance) break;
    // the rotation exp(omega) to first order, (1, omega / 2) normalised: no trigonometry, the
    // same fixed point (omega = 0)
    q = Quaterniond(1.0, 0.5 * omega.x(), 0.5 * omega.y(), 0.5 * omega.z()) * q;
    q.normalize();
  }
  return false;
}

Matrix3d deformation_gradient(const WallModel& m, const std::vector<Vector3d>& x, size_t t) {
  const auto& n = m.tets[t];
  const auto& g = m.tet_gradient_per_mm[t];
  return x[n[0]] * g[0].transpose() + x[n[1]] * g[1].transpose() + x[n[2]] * g[2].transpose() + x[n[3]] * g[3].transpose();
}

Matrix3d sym(const Matrix3d& A) { return 0.5 * (A + A.transpose()); }

// ---- assembly --------------------------------------------------------------------------------

struct Assembly {
  bool dynamic = true;        // the implicit step's system, else the static K dx = f
  bool matrix = true;         // fill state.lhs
  bool external = true;       // add the external forces
  int polar_iterations = 3;
  double polar_tolerance = 1e-12;
  bool exact_rotations = false;  // SVD first (set_wall_positions, wall_forces, the static solve)
  bool partial = false;          // the state's active lists only (the step of an active-set model)
};

// rhs = (dynamic ? h : 1) * (f_elastic + f_anchor [+ f_ext]) at x + c v, minus h alpha M v (dynamic);
// lhs = (1 + h alpha) M + h (h + beta) K (dynamic) or K. Returns the inverted element count.
int assemble(const WallModel& m, WallState& s, const Assembly& a) {
  const double h = m.dt_s;
  const int n = m.nodes();
  if (!(a.partial && m.active_set())) {
    std::fill(s.rhs.begin(), s.rhs.end(), 0.0);
    if (a.matrix) std::fill(s.lhs.begin(), s.lhs.end(), 0.0);
  }
  const double scale = a.dynamic ? h : 1.0;
  int inverted = 0;
  const Matrix3d I = Matrix3d::Identity();
  const bool partial = a.partial && m.active_set();
  if (partial) {
    // the rows the active elements add to (the whole vectors were cleared above only without an active set)
    for (int32_t i : s.touched_nodes) {
      for (int d = 0; d < 3; ++d) s.rhs[3 * static_cast<size_t>(i) + d] = 0.0;
      if (a.matrix)
        std::fill(s.lhs.begin() + 9 * static_cast<size_t>(m.row_start[i]), s.lhs.begin() + 9 * static_cast<size_t>(m.row_start[i + 1]), 0.0);
    }
  }
  const size_t tet_count = partial ? s.active_tets.size() : m.tets.size();
  for (size_t k = 0; k < tet_count; ++k) {
    const size_t t = partial ? static_cast<size_t>(s.active_tets[k]) : k;
    const auto& nd = m.tets[t];
    const auto& g = m.tet_gradient_per_mm[t];
    const Matrix3d F = deformation_gradient(m, s.x_mm, t);
    if (update_rotation(F, s.rotation[t], a.polar_iterations, a.polar_tolerance, a.exact_rotations)) ++inverted;
    const Matrix3d R = s.rotation[t].toRotationMatrix();
    const double mu = m.tet_mu[t], lambda = m.tet_lambda[t], V = m.tet_volume_mm3[t];
    const Matrix3d eps = sym(R.transpose() * F) - I;
    Matrix3d sigma = 2.0 * mu * eps + lambda * eps.trace() * I;
    const Matrix3d dev = sigma - (sigma.trace() / 3.0) * I;
    s.von_mises_N_per_mm2[t] = std::sqrt(1.5 * dev.squaredNorm());
    double kc = 1.0;
    if (a.dynamic) {
      const double c = m.tet_beta_s[t] + h;
      const Matrix3d Fv = deformation_gradient(m, s.v_mm_per_s, t);
      const Matrix3d ev = sym(R.transpose() * Fv);
      sigma += c * (2.0 * mu * ev + lambda * ev.trace() * I);
      kc = h * c;
    }
    const Matrix3d P = R * sigma;
    Vector3d rb[4];
    for (int i = 0; i < 4; ++i) {
      const Vector3d f = -scale * V * (P * g[i]);
      for (int d = 0; d < 3; ++d) s.rhs[3 * nd[i] + d] += f[d];
      rb[i] = R * g[i];
    }
    if (!a.matrix) continue;
    // block (i, j) = kc V (mu (g_i . g_j) I + mu rb_j rb_i^T + lambda rb_i rb_j^T); (j, i) is its transpose
    const double kmu = kc * V * mu, klambda = kc * V * lambda;
    for (int i = 0; i < 4; ++i)
      for (int j = i; j < 4; ++j) {
        double B[9];
        const double d = kmu * g[i].dot(g[j]);
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) B[3 * r + c] = kmu * rb[j][r] * rb[i][c] + klambda * rb[i][r] * rb[j][c];
        B[0] += d;
        B[4] += d;
        B[8] += d;
        double* bij = &s.lhs[9 * static_cast<size_t>(m.tet_blocks[t][4 * i + j])];
        for (int k = 0; k < 9; ++k) bij[k] += B[k];
        if (i == j) continue;
        double* bji = &s.lhs[9 * static_cast<size_t>(m.tet_blocks[t][4 * j + i])];
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) bji[3 * r + c] += B[3 * c + r];
      }
  }
  for (size_t e = 0; e < m.springs.size(); ++e) {
    const int32_t i = m.springs[e][0], j = m.springs[e][1];
    const double k = m.spring_k_N_per_mm[e], L0 = m.spring_rest_mm[e];
    Vector3d d = s.x_mm[j] - s.x_mm[i];
    const double l = d.norm();
    const Vector3d u = l > 1e-12 * L0 ? Vector3d(d / l) : Vector3d((m.rest_mm[j] - m.rest_mm[i]) / L0);
    if (!(l > 1e-12 * L0)) ++inverted;
    Vector3d f = k * (l - L0) * u;  // on i, towards j when stretched
    Matrix3d Pk = k * u * u.transpose();
    if (l > L0) Pk += k * (1.0 - L0 / l) * (I - u * u.transpose());
    double kc = 1.0;
    if (a.dynamic) {
      const double c = m.spring_beta_s[e] + h;
      f -= c * (Pk * (s.v_mm_per_s[i] - s.v_mm_per_s[j]));
      kc = h * c;
    }
    for (int r = 0; r < 3; ++r) {
      s.rhs[3 * i + r] += scale * f[r];
      s.rhs[3 * j + r] -= scale * f[r];
    }
    if (!a.matrix) continue;
    const auto& bl = m.spring_blocks[e];
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        const double v = kc * Pk(r, c);
        s.lhs[9 * static_cast<size_t>(bl[0]) + 3 * r + c] += v;
        s.lhs[9 * static_cast<size_t>(bl[1]) + 3 * r + c] -= v;
        s.lhs[9 * static_cast<size_t>(bl[2]) + 3 * r + c] -= v;
        s.lhs[9 * static_cast<size_t>(bl[3]) + 3 * r + c] += v;
      }
  }
  const int node_count = partial ? static_cast<int>(s.active_nodes.size()) : n;
  for (int q = 0; q < node_count; ++q) {
    const int i = partial ? s.active_nodes[q] : q;
    double* rhs = &s.rhs[3 * static_cast<size_t>(i)];
    const double k = m.anchor_N_per_mm[i];
    if (k > 0.0) {
      const Vector3d xa = a.dynamic ? Vector3d(s.x_mm[i] + h * s.v_mm_per_s[i]) : s.x_mm[i];
      for (int d = 0; d < 3; ++d) rhs[d] -= scale * k * (xa[d] - m.rest_mm[i][d]);
      if (a.matrix) {
        double* blk = &s.lhs[9 * static_cast<size_t>(m.diag_block[i])];
        const double kk = (a.dynamic ? h * h : 1.0) * k;
        blk[0] += kk;
        blk[4] += kk;
        blk[8] += kk;
      }
    }
    if (a.external)
      for (int d = 0; d < 3; ++d) rhs[d] += scale * s.external_force_N[i][d];
    if (!a.dynamic) continue;
    for (int32_t b = m.row_start[i]; b < m.row_start[i + 1]; ++b) {
      const Vector3d& vj = s.v_mm_per_s[m.block_col[b]];
      const double dm = h * m.block_damping_mass_t_per_s[b];
      for (int d = 0; d < 3; ++d) rhs[d] -= dm * vj[d];
      if (a.matrix) {
        const double mm = m.block_mass_t[b] + h * m.block_damping_mass_t_per_s[b];
        double* blk = &s.lhs[9 * static_cast<size_t>(b)];
        blk[0] += mm;
        blk[4] += mm;
        blk[8] += mm;
      }
    }
  }
  return inverted;
}

// ---- the block-Jacobi preconditioned conjugate gradient ---------------------------------------

// the unknowns a solve works on: every node, or (the step of an active-set model) the active ones;
// vectors stay zero on the others
struct Span {
  const int32_t* nodes = nullptr;  // null: all
  int count = 0;
  int operator[](int k) const { return nodes ? nodes[k] : k; }
};
Span all_nodes(const WallModel& m) { return Span{nullptr, m.nodes()}; }
Span step_nodes(const WallModel& m, const WallState& s) {
  return m.active_set() ? Span{s.active_nodes.data(), static_cast<int>(s.active_nodes.size())} : all_nodes(m);
}

void mask(const WallModel& m, const Span& sp, std::vector<double>& v) {
  for (int k = 0; k < sp.count; ++k) {
    const int i = sp[k];
    if (m.fixed_axes[i])
      for (int d = 0; d < 3; ++d)
        if (m.fixed_axes[i] & (1u << d)) v[3 * static_cast<size_t>(i) + d] = 0.0;
  }
}
void mask(const WallModel& m, std::vector<double>& v) { mask(m, all_nodes(m), v); }

void multiply(const WallModel& m, const Span& sp, const std::vector<double>& A, const std::vector<double>& x, std::vector<double>& y) {
  for (int k = 0; k < sp.count; ++k) {
    const int i = sp[k];
    double y0 = 0.0, y1 = 0.0, y2 = 0.0;
    for (int32_t b = m.row_start[i]; b < m.row_start[i + 1]; ++b) {
      const double* blk = &A[9 * static_cast<size_t>(b)];
      const double* xj = &x[3 * static_cast<size_t>(m.block_col[b])];
      y0 += blk[0] * xj[0] + blk[1] * xj[1] + blk[2] * xj[2];
      y1 += blk[3] * xj[0] + blk[4] * xj[1] + blk[5] * xj[2];
      y2 += blk[6] * xj[0] + blk[7] * xj[1] + blk[8] * xj[2];
    }
    y[3 * static_cast<size_t>(i)] = y0;
    y[3 * static_cast<size_t>(i) + 1] = y1;
    y[3 * static_cast<size_t>(i) + 2] = y2;
  }
  mask(m, sp, y);
}

void build_preconditioner(const WallModel& m, const Span& sp, WallState& s) {
  for (int k = 0; k < sp.count; ++k) {
    const int i = sp[k];
    Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> D(&s.lhs[9 * static_cast<size_t>(m.diag_block[i])]);
    Matrix3d Dm = D;
    for (int d = 0; d < 3; ++d)
      if (m.fixed_axes[i] & (1u << d)) {
        Dm.row(d).setZero();
        Dm.col(d).setZero();
        Dm(d, d) = 1.0;
      }
    Matrix3d inv;
    const double det = Dm.determinant();
    if (det > 0.0 && std::isfinite(det)) {
      inv = Dm.inverse();
    } else {
      inv.setZero();
      for (int d = 0; d < 3; ++d) inv(d, d) = Dm(d, d) > 0.0 ? 1.0 / Dm(d, d) : 1.0;
    }
    Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(&s.precond[9 * static_cast<size_t>(i)]) = inv;
  }
}

// y = L^-T L^-1 y in place, y in the factor's (permuted, local) order
void block_solve(const WallBlockFactor& f, double* y) {
  const int n = f.size();
  const int32_t* row = f.row.data();
  const float* val = f.value.data();
  for (int J = 0; J < n; ++J) {
    const double* D = &f.diag[9 * static_cast<size_t>(J)];
    double* yJ = y + 3 * J;
    const double y0 = yJ[0] / D[0];
    const double y1 = (yJ[1] - D[3] * y0) / D[4];
    const double y2 = (yJ[2] - D[6] * y0 - D[7] * y1) / D[8];
    yJ[0] = y0;
    yJ[1] = y1;
    yJ[2] = y2;
    for (int32_t k = f.col_start[J]; k < f.col_start[J + 1]; ++k) {
      const float* B = val + 9 * static_cast<size_t>(k);
      double* yI = y + 3 * row[k];
      yI[0] -= B[0] * y0 + B[1] * y1 + B[2] * y2;
      yI[1] -= B[3] * y0 + B[4] * y1 + B[5] * y2;
      yI[2] -= B[6] * y0 + B[7] * y1 + B[8] * y2;
    }
  }
  for (int J = n; J-- > 0;) {
    double* yJ = y + 3 * J;
    double t0 = yJ[0], t1 = yJ[1], t2 = yJ[2];
    for (int32_t k = f.col_start[J]; k < f.col_start[J + 1]; ++k) {
      const float* B = val + 9 * static_cast<size_t>(k);
      const double* yI = y + 3 * row[k];
      t0 -= B[0] * yI[0] + B[3] * yI[1] + B[6] * yI[2];
      t1 -= B[1] * yI[0] + B[4] * yI[1] + B[7] * yI[2];
      t2 -= B[2] * yI[0] + B[5] * yI[1] + B[8] * yI[2];
    }
    const double* D = &f.diag[9 * static_cast<size_t>(J)];
    const double x2 = t2 / D[8];
    const double x1 = (t1 - D[7] * x2) / D[4];
    const double x0 = (t0 - D[3] * x1 - D[6] * x2) / D[0];
    yJ[0] = x0;
    yJ[1] = x1;
    yJ[2] = x2;
  }
}

// z += R^T (factor solve) R r over the factor's nodes; s.chol_work is the permuted scratch
void factor_apply(const WallBlockFactor& f, WallState& s, const std::vector<double>& r, std::vector<double>& z) {
  double* y = s.chol_work.data();
  const int n = f.size();
  for (int l = 0; l < n; ++l)
    for (int d = 0; d < 3; ++d) y[f.perm[3 * l + d]] = r[3 * static_cast<size_t>(f.nodes[l]) + d];
  block_solve(f, y);
  for (int l = 0; l < n; ++l)
    for (int d = 0; d < 3; ++d) z[3 * static_cast<size_t>(f.nodes[l]) + d] += y[f.perm[3 * l + d]];
}

void precondition(const WallModel& m, const Span& sp, WallState& s, const std::vector<double>& r, std::vector<double>& z, bool factor) {
  if (factor) {
    for (int k = 0; k < sp.count; ++k)
      for (int d = 0; d < 3; ++d) z[3 * static_cast<size_t>(sp[k]) + d] = 0.0;
    if (m.active_set()) {
      // additive Schwarz: the active windows' local solves added up
      for (size_t w = 0; w < m.windows.size(); ++w)
        if (s.window_active[w]) factor_apply(m.windows[w], s, r, z);
    } else {
      factor_apply(m.rest_factor, s, r, z);
    }
    mask(m, sp, z);
    return;
  }
  for (int k = 0; k < sp.count; ++k) {
    const int i = sp[k];
    const double* P = &s.precond[9 * static_cast<size_t>(i)];
    const double* ri = &r[3 * static_cast<size_t>(i)];
    double* zi = &z[3 * static_cast<size_t>(i)];
    zi[0] = P[0] * ri[0] + P[1] * ri[1] + P[2] * ri[2];
    zi[1] = P[3] * ri[0] + P[4] * ri[1] + P[5] * ri[2];
    zi[2] = P[6] * ri[0] + P[7] * ri[1] + P[8] * ri[2];
  }
  mask(m, sp, z);
}

double dot(const Span& sp, const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0.0;
  for (int k = 0; k < sp.count; ++k) {
    const size_t i = 3 * static_cast<size_t>(sp[k]);
    s += a[i] * b[i] + a[i + 1] * b[i + 1] + a[i + 2] * b[i + 2];
  }
  return s;
}
double dot(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0.0;
  for (size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

// solves lhs dv = rhs over the span's unknowns from the warm start in s.dv; returns the
// iterations, the relative residual in `relative`, `converged` when it reached the tolerance
int conjugate_gradient(const WallModel& m, const Span& sp, WallState& s, double tolerance, int max_iterations, double& relative,
                       bool& converged, bool factor) {
  mask(m, sp, s.rhs);
  mask(m, sp, s.dv);
  if (!factor) build_preconditioner(m, sp, s);
  const double bnorm = std::sqrt(dot(sp, s.rhs, s.rhs));
  converged = true;
  relative = 0.0;
  if (!(bnorm > 0.0)) {
    for (int k = 0; k < sp.count; ++k)
      for (int d = 0; d < 3; ++d) s.dv[3 * static_cast<size_t>(sp[k]) + d] = 0.0;
    return 0;
  }
  multiply(m, sp, s.lhs, s.dv, s.q);
  for (int k = 0; k < sp.count; ++k)
    for (int d = 0; d < 3; ++d) {
      const size_t i = 3 * static_cast<size_t>(sp[k]) + d;
      s.r[i] = s.rhs[i] - s.q[i];
    }
  precondition(m, sp, s, s.r, s.z, factor);
  for (int k = 0; k < sp.count; ++k)
    for (int d = 0; d < 3; ++d) s.p[3 * static_cast<size_t>(sp[k]) + d] = s.z[3 * static_cast<size_t>(sp[k]) + d];
  double rz = dot(sp, s.r, s.z);
  int it = 0;
  for (;; ++it) {
    relative = std::sqrt(dot(sp, s.r, s.r)) / bnorm;
    if (relative <= tolerance) break;
    if (it >= max_iterations) {
      converged = false;
      break;
    }
    multiply(m, sp, s.lhs, s.p, s.q);
    const double pq = dot(sp, s.p, s.q);
    if (!(pq > 0.0)) {
      converged = false;
      break;
    }
    const double alpha = rz / pq;
    for (int k = 0; k < sp.count; ++k)
      for (int d = 0; d < 3; ++d) {
        const size_t i = 3 * static_cast<size_t>(sp[k]) + d;
        s.dv[i] += alpha * s.p[i];
        s.r[i] -= alpha * s.q[i];
      }
    precondition(m, sp, s, s.r, s.z, factor);
    const double rz1 = dot(sp, s.r, s.z);
    const double beta = rz1 / rz;
    rz = rz1;
    for (int k = 0; k < sp.count; ++k)
      for (int d = 0; d < 3; ++d) {
        const size_t i = 3 * static_cast<size_t>(sp[k]) + d;
        s.p[i] = s.z[i] + beta * s.p[i];
      }
  }
  return it;
}

// the largest displacement, pressure and stress (over the active set: the rest of the wall is at
// rest, unstressed and untouched) and the events of their upward crossings
void update_outputs(const WallModel& m, const Span& sp, WallState& s) {
  const WallStats before = s.stats;
  double dmax = 0.0, pmax = 0.0, vmax = 0.0;
  for (int k = 0; k < sp.count; ++k) {
    const int i = sp[k];
    dmax = std::max(dmax, (s.x_mm[i] - m.rest_mm[i]).squaredNorm());
    pmax = std::max(pmax, s.contact_pressure_N_per_mm2[i]);
  }
  if (m.active_set())
    for (int32_t t : s.active_tets) vmax = std::max(vmax, s.von_mises_N_per_mm2[t]);
  else
    for (double v : s.von_mises_N_per_mm2) vmax = std::max(vmax, v);
  s.stats.max_displacement_mm = std::sqrt(dmax);
  s.stats.max_contact_pressure_N_per_mm2 = pmax;
  s.stats.max_von_mises_N_per_mm2 = vmax;
  s.events = 0;
  const WallThresholds& th = m.thresholds;
  if (before.max_displacement_mm < th.displacement_mm && s.stats.max_displacement_mm >= th.displacement_mm) s.events |= kWallEventDisplacement;
  if (before.max_contact_pressure_N_per_mm2 < th.contact_pressure_N_per_mm2 && pmax >= th.contact_pressure_N_per_mm2)
    s.events |= kWallEventPressure;
  if (before.max_von_mises_N_per_mm2 < th.von_mises_N_per_mm2 && vmax >= th.von_mises_N_per_mm2) s.events |= kWallEventStress;
}

void converge_rotations(const WallModel& m, WallState& s) {
  for (size_t t = 0; t < m.tets.size(); ++t) update_rotation(deformation_gradient(m, s.x_mm, t), s.rotation[t], 60, 1e-15, true);
}

}  // namespace

// ---- the rest factor ---------------------------------------------------------------------------

namespace {

// the fill-reducing order of the local nodes (AMD on their graph, so that the factor keeps whole
// 3x3 blocks): perm[local node] = its position in the factor. `local` maps model nodes to local ones (-1: outside)
std::vector<int32_t> node_order(const WallModel& m, const std::vector<int32_t>& nodes, const std::vector<int32_t>& local) {
  const int n = static_cast<int>(nodes.size());
  std::vector<Eigen::Triplet<double>> e;
  for (int l = 0; l < n; ++l)
    for (int32_t b = m.row_start[nodes[l]]; b < m.row_start[nodes[l] + 1]; ++b)
      if (local[m.block_col[b]] >= 0) e.emplace_back(l, local[m.block_col[b]], 1.0);
  Eigen::SparseMatrix<double> G(n, n);
  G.setFromTriplets(e.begin(), e.end());
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> inverse;
  Eigen::AMDOrdering<int>()(G, inverse);  // new position -> node
  std::vector<int32_t> perm(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) perm[inverse.indices()[i]] = i;
  return perm;
}

// the Cholesky factor of the rest step matrix (values `lhs`, the model's block pattern) restricted
// to `nodes` (the others held: their couplings dropped); held unknowns as identity rows. False
// when the factorisation fails (it cannot for a positive mass).
bool factor_nodes(const WallModel& m, const std::vector<double>& lhs, const std::vector<int32_t>& nodes, std::vector<int32_t>& local,
                  WallBlockFactor& f) {
  const int n = static_cast<int>(nodes.size()), n3 = 3 * n;
  for (int l = 0; l < n; ++l) local[nodes[l]] = l;
  std::vector<Eigen::Triplet<double>> entries;
  for (int l = 0; l < n; ++l) {
    const int i = nodes[l];
    for (int32_t b = m.row_start[i]; b < m.row_start[i + 1]; ++b) {
      const int j = m.block_col[b], lj = local[j];
      if (lj < 0) continue;
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) {
          const int row = 3 * l + r, col = 3 * lj + c;
          if (row < col) continue;  // the lower triangle
          const bool held = (m.fixed_axes[i] & (1u << r)) || (m.fixed_axes[j] & (1u << c));
          const double v = held ? (row == col ? 1.0 : 0.0) : lhs[9 * static_cast<size_t>(b) + 3 * r + c];
          if (v != 0.0) entries.emplace_back(row, col, v);
        }
    }
  }
  Eigen::SparseMatrix<double> A0(n3, n3);
  A0.setFromTriplets(entries.begin(), entries.end());
  // the fill-reducing order, by nodes (3x3 blocks stay whole)
  const std::vector<int32_t> node_perm = node_order(m, nodes, local);
  for (int l = 0; l < n; ++l) local[nodes[l]] = -1;
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> P(n3);
  for (int l = 0; l < n; ++l)
    for (int d = 0; d < 3; ++d) P.indices()[3 * l + d] = 3 * node_perm[l] + d;
  Eigen::SparseMatrix<double> A(n3, n3);
  A.selfadjointView<Eigen::Lower>() = A0.selfadjointView<Eigen::Lower>().twistedBy(P);
  Eigen::SimplicialLLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::NaturalOrdering<int>> llt(A);
  if (llt.info() != Eigen::Success) return false;
  const Eigen::SparseMatrix<double>& L = llt.matrixL().nestedExpression();
  f = WallBlockFactor{};
  f.nodes = nodes;
  f.perm.resize(static_cast<size_t>(n3));
  for (int i = 0; i < n3; ++i) f.perm[i] = P.indices()[i];
  // node blocks: column J's diagonal 3x3 (lower triangle) and its dense 3x3 blocks below
  f.diag.assign(9 * static_cast<size_t>(n), 0.0);
  f.col_start.assign(static_cast<size_t>(n) + 1, 0);
  std::vector<int32_t> slot(static_cast<size_t>(n), -1);
  for (int J = 0; J < n; ++J) {
    const size_t first = f.row.size();
    for (int c = 0; c < 3; ++c)
      for (Eigen::SparseMatrix<double>::InnerIterator it(L, 3 * J + c); it; ++it) {
        const int I = static_cast<int>(it.row()) / 3, r = static_cast<int>(it.row()) % 3;
        VASCULAB_DEMAND(it.row() >= 3 * J + c, "the Cholesky factor is not lower triangular");
        if (I == J) {
          f.diag[9 * static_cast<size_t>(J) + 3 * r + c] = it.value();
          continue;
        }
        if (slot[I] < 0) {
          slot[I] = static_cast<int32_t>(f.row.size());
          f.row.push_back(I);
          f.value.resize(f.value.size() + 9, 0.0f);
        }
        f.value[9 * static_cast<size_t>(slot[I]) + 3 * r + c] = static_cast<float>(it.value());
      }
    // rows ascending (memory order of y)
    std::vector<std::pair<int32_t, std::array<float, 9>>> blocks;
    for (size_t k = first; k < f.row.size(); ++k) {
      std::array<float, 9> v;
      std::copy(f.value.begin() + 9 * k, f.value.begin() + 9 * k + 9, v.begin());
      blocks.emplace_back(f.row[k], v);
      slot[f.row[k]] = -1;
    }
    std::sort(blocks.begin(), blocks.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
    for (size_t k = 0; k < blocks.size(); ++k) {
      f.row[first + k] = blocks[k].first;
      std::copy(blocks[k].second.begin(), blocks[k].second.end(), f.value.begin() + 9 * (first + k));
    }
    f.col_start[J + 1] = static_cast<int32_t>(f.row.size());
    for (int d = 0; d < 3; ++d)
      VASCULAB_DEMAND(f.diag[9 * static_cast<size_t>(J) + 4 * d] > 0.0, "the Cholesky factor has a non-positive diagonal");
  }
  return true;
}

// the active set's windows: centres by farthest-point sampling until every node lies within 0.7
// of the radius of one (from the node nearest the nodes' centroid), each window the nodes within
// the radius of its centre; node_core gives each node the window of the nearest centre
void build_windows(WallModel& m, double radius_mm, const std::vector<double>& lhs) {
  const int n = m.nodes();
  const double core = 0.7 * radius_mm;
  Vector3d centroid = Vector3d::Zero();
  for (const Vector3d& p : m.rest_mm) centroid += p / n;
  int next = 0;
  for (int i = 1; i < n; ++i)
    if ((m.rest_mm[i] - centroid).squaredNorm() < (m.rest_mm[next] - centroid).squaredNorm()) next = i;
  std::vector<double> dist(static_cast<size_t>(n), std::numeric_limits<double>::infinity());
  std::vector<int32_t> centres;
  for (;;) {
    centres.push_back(next);
    for (int i = 0; i < n; ++i) dist[i] = std::min(dist[i], (m.rest_mm[i] - m.rest_mm[next]).norm());
    next = static_cast<int>(std::max_element(dist.begin(), dist.end()) - dist.begin());
    if (dist[next] <= core) break;
  }
  std::vector<int32_t> local(static_cast<size_t>(n), -1);
  std::vector<std::vector<int32_t>> core_of(static_cast<size_t>(n));
  m.windows.resize(centres.size());
  for (size_t w = 0; w < centres.size(); ++w) {
    std::vector<int32_t> nodes;
    const Vector3d c = m.rest_mm[centres[w]];
    for (int i = 0; i < n; ++i) {
      const double d = (m.rest_mm[i] - c).norm();
      if (d <= radius_mm) nodes.push_back(i);
    }
    if (!factor_nodes(m, lhs, nodes, local, m.windows[w]))
      throw InputError("active_window_radius_mm", "window " + std::to_string(w) + " of radius " + format_number(radius_mm) +
                                                      " mm could not be factorised; accepted: a wall with positive masses");
  }
  // each node's window: the one with the nearest centre (within 0.7 of a radius, so the node lies
  // at least 0.3 of a radius inside it)
  for (int i = 0; i < n; ++i) {
    size_t best = 0;
    for (size_t w = 1; w < centres.size(); ++w)
      if ((m.rest_mm[i] - m.rest_mm[centres[w]]).squaredNorm() < (m.rest_mm[i] - m.rest_mm[centres[best]]).squaredNorm()) best = w;
    core_of[i].push_back(static_cast<int32_t>(best));
  }
  m.node_core_start.assign(1, 0);
  m.node_core.clear();
  for (int i = 0; i < n; ++i) {
    m.node_core.insert(m.node_core.end(), core_of[i].begin(), core_of[i].end());
    m.node_core_start.push_back(static_cast<int32_t>(m.node_core.size()));
  }
  std::vector<std::vector<int32_t>> tets_of(static_cast<size_t>(n));
  for (size_t t = 0; t < m.tets.size(); ++t)
    for (int32_t v : m.tets[t]) tets_of[v].push_back(static_cast<int32_t>(t));
  m.node_tet_start.assign(1, 0);
  m.node_tet.clear();
  for (int i = 0; i < n; ++i) {
    m.node_tet.insert(m.node_tet.end(), tets_of[i].begin(), tets_of[i].end());
    m.node_tet_start.push_back(static_cast<int32_t>(m.node_tet.size()));
  }
}

// the rest factor (kRestCholesky), or the active set's windows; falls back to block Jacobi when
// the whole wall's factorisation fails (it cannot for a positive mass)
void factor_rest_matrix(WallModel& m, double window_radius_mm) {
  if (m.preconditioner != WallPreconditioner::kRestCholesky) return;
  WallState s = init_wall_state(m);
  Assembly a;
  assemble(m, s, a);
  if (window_radius_mm > 0.0) {
    build_windows(m, window_radius_mm, s.lhs);
    return;
  }
  std::vector<int32_t> nodes(static_cast<size_t>(m.nodes())), local(static_cast<size_t>(m.nodes()), -1);
  for (int i = 0; i < m.nodes(); ++i) nodes[i] = i;
  if (!factor_nodes(m, s.lhs, nodes, local, m.rest_factor)) m.preconditioner = WallPreconditioner::kBlockJacobi;
}

}  // namespace


// ---- model building --------------------------------------------------------------------------

std::vector<std::array<int32_t, 3>> tet_boundary_faces(const std::vector<std::array<int32_t, 4>>& tets) {
  static const int kFace[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
  std::map<std::array<int32_t, 3>, std::pair<int, std::array<int32_t, 3>>> count;
  std::vector<std::array<int32_t, 3>> order, out;
  for (const auto& t : tets)
    for (const auto& f : kFace) {
      std::array<int32_t, 3> tri = {t[f[0]], t[f[1]], t[f[2]]}, key = tri;
      std::sort(key.begin(), key.end());
      auto& c = count[key];
      if (c.first++ == 0) {
        c.second = tri;
        order.push_back(key);
      }
    }
  for (const auto& k : order)
    if (count[k].first == 1) out.push_back(count[k].second);
  return out;
}

WallModel make_wall_model(const TetMesh& mesh, const WallModelOptions& o) {
  check_options(o);
  if (mesh.vertices_mm.empty() || mesh.tetrahedra.empty())
    throw InputError("mesh", "has " + std::to_string(mesh.vertices_mm.size()) + " vertices and " +
                                 std::to_string(mesh.tetrahedra.size()) + " tetrahedra; accepted: a non-empty tetrahedral mesh");
  if (!mesh.region.empty() && mesh.region.size() != mesh.tetrahedra.size())
    throw InputError("mesh.region", "has " + std::to_string(mesh.region.size()) + " labels for " +
                                        std::to_string(mesh.tetrahedra.size()) + " tetrahedra; accepted: none or one per tetrahedron");
  if (mesh.face_tag.size() != mesh.faces.size())
    throw InputError("mesh.face_tag", "has " + std::to_string(mesh.face_tag.size()) + " tags for " + std::to_string(mesh.faces.size()) +
                                          " faces; accepted: one per face");
  const size_t nv = mesh.vertices_mm.size();
  for (size_t v = 0; v < nv; ++v)
    if (!mesh.vertices_mm[v].allFinite()) throw InputError(idx("mesh.vertices_mm", v), "is not finite; accepted: finite positions in mm");
  const std::set<int32_t> simulated(o.simulated_regions.begin(), o.simulated_regions.end());
  std::vector<size_t> selected;
  std::vector<char> used(nv, 0);
  for (size_t t = 0; t < mesh.tetrahedra.size(); ++t) {
    if (!mesh.region.empty() && !simulated.count(mesh.region[t])) continue;
    for (int32_t v : mesh.tetrahedra[t])
      if (v < 0 || static_cast<size_t>(v) >= nv)
        throw InputError(idx("mesh.tetrahedra", t), "vertex index " + std::to_string(v) + " is out of range; accepted 0.." + std::to_string(nv - 1));
    selected.push_back(t);
    for (int32_t v : mesh.tetrahedra[t]) used[static_cast<size_t>(v)] = 1;
  }
  if (selected.empty())
    throw InputError("mesh.region", "no tetrahedron carries a simulated region label; accepted: at least one tetrahedron labelled with one of "
                                    "WallModelOptions::simulated_regions (the wall is 2)");
  WallModel m;
  copy_solver_options(m, o);
  number_nodes(m, mesh.vertices_mm, used);
  auto material_of = [&](size_t t) -> const WallMaterial& {
    if (mesh.region.empty()) return o.material;
    const auto it = o.region_materials.find(mesh.region[t]);
    return it == o.region_materials.end() ? o.material : it->second;
  };
  // elements: gradients, volumes, Lame parameters; lumped mass
  std::vector<double> tet_mass, tet_alpha;
  for (size_t t : selected) {
    const auto& tv = mesh.tetrahedra[t];
    const std::array<int32_t, 4> nd = {m.vertex_node[tv[0]], m.vertex_node[tv[1]], m.vertex_node[tv[2]], m.vertex_node[tv[3]]};
    Matrix3d Dm;
    for (int k = 0; k < 3; ++k) Dm.col(k) = m.rest_mm[nd[k + 1]] - m.rest_mm[nd[0]];
    const double det = Dm.determinant();
    double longest = 0.0;
    for (int a = 0; a < 4; ++a)
      for (int b = a + 1; b < 4; ++b) longest = std::max(longest, (m.rest_mm[nd[a]] - m.rest_mm[nd[b]]).norm());
    if (!(det > 1e-9 * longest * longest * longest))
      throw InputError(idx("mesh.tetrahedra", t), "has volume " + format_number(det / 6.0) +
                                                      " mm^3 at rest (inverted or flat); accepted: positive orientation, det[p1-p0, p2-p0, p3-p0] > 0");
    const Matrix3d inv = Dm.inverse();
    std::array<Vector3d, 4> g;
    for (int k = 0; k < 3; ++k) g[k + 1] = inv.row(k).transpose();
    g[0] = -(g[1] + g[2] + g[3]);
    const WallMaterial& mat = material_of(t);
    const double V = det / 6.0, E = mat.youngs_N_per_mm2, nu = mat.poisson;
    m.tets.push_back(nd);
    m.tet_gradient_per_mm.push_back(g);
    m.tet_volume_mm3.push_back(V);
    m.tet_mu.push_back(E / (2.0 * (1.0 + nu)));
    m.tet_lambda.push_back(E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)));
    m.tet_beta_s.push_back(mat.rayleigh_beta_s);
    m.tet_mesh_index.push_back(static_cast<int32_t>(t));
    tet_mass.push_back(mat.density_t_per_mm3 * V);
    tet_alpha.push_back(mat.rayleigh_alpha_per_s);
    for (int32_t a : nd) m.lumped_mass_t[a] += 0.25 * mat.density_t_per_mm3 * V;
  }
  // boundary faces of the simulated tetrahedra, outward
  for (const auto& tri : tet_boundary_faces(m.tets)) {
    m.boundary_triangles.push_back(tri);
    const double A = triangle_area(m.rest_mm[tri[0]], m.rest_mm[tri[1]], m.rest_mm[tri[2]]);
    for (int32_t v : tri) m.node_area_mm2[v] += A / 3.0;
  }
  // tagged faces: lumen surface, tissue support, openings
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    std::array<int32_t, 3> tri;
    bool ours = true;
    for (int k = 0; k < 3; ++k) {
      const int32_t v = mesh.faces[f][k];
      if (v < 0 || static_cast<size_t>(v) >= nv)
        throw InputError(idx("mesh.faces", f), "vertex index " + std::to_string(v) + " is out of range; accepted 0.." + std::to_string(nv - 1));
      tri[k] = m.vertex_node[v];
      ours = ours && tri[k] >= 0;
    }
    if (!ours) continue;
    const int32_t tag = mesh.face_tag[f];
    const double A = triangle_area(m.rest_mm[tri[0]], m.rest_mm[tri[1]], m.rest_mm[tri[2]]);
    if (tag == kFaceLumenSurface) m.lumen_triangles.push_back(tri);
    if (tag == kFaceOuterSurface)
      for (int32_t n : tri) m.anchor_N_per_mm[n] += o.tissue_support_N_per_mm3 * A / 3.0;
    if (tag >= kFaceOpeningBase) {
      for (int32_t n : tri) {
        if (o.openings == OpeningCondition::kFixed) m.fixed_axes[n] = 7;
        if (o.openings == OpeningCondition::kAnchored) m.anchor_N_per_mm[n] += o.opening_anchor_N_per_mm3 * A / 3.0;
      }
    }
  }
  apply_vertex_conditions(m, o);
  // springs on the edges (mass-spring): k = sum over the tetrahedra sharing the edge of E V / L^2
  if (o.kind == WallModelKind::kMassSpring) {
    std::unordered_map<uint64_t, size_t> edge;
    for (size_t t = 0; t < m.tets.size(); ++t) {
      const WallMaterial& mat = material_of(static_cast<size_t>(m.tet_mesh_index[t]));
      for (int a = 0; a < 4; ++a)
        for (int b = a + 1; b < 4; ++b) {
          const int32_t i = m.tets[t][a], j = m.tets[t][b];
          const size_t e = spring_of_edge(m, edge, i, j, 0.0);
          const double L = m.spring_rest_mm[e];
          const double k = mat.youngs_N_per_mm2 * m.tet_volume_mm3[t] / (L * L);
          m.spring_k_N_per_mm[e] += k;
          m.spring_beta_s[e] += k * mat.rayleigh_beta_s;  // stiffness-weighted mean, divided below
        }
    }
    for (size_t e = 0; e < m.springs.size(); ++e) m.spring_beta_s[e] /= m.spring_k_N_per_mm[e];
    // the tetrahedra served only to build the springs and the mass
    m.tets.clear();
    m.tet_gradient_per_mm.clear();
    m.tet_volume_mm3.clear();
    m.tet_mu.clear();
    m.tet_lambda.clear();
    m.tet_beta_s.clear();
    m.tet_mesh_index.clear();
  }
  build_pattern(m);
  // mass blocks
  if (o.mass == WallMassKind::kConsistent && o.kind == WallModelKind::kFem) {
    for (size_t t = 0; t < m.tets.size(); ++t)
      for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) {
          const double mab = tet_mass[t] * (a == b ? 2.0 : 1.0) / 20.0;
          const int32_t blk = m.tet_blocks[t][4 * a + b];
          m.block_mass_t[blk] += mab;
          m.block_damping_mass_t_per_s[blk] += tet_alpha[t] * mab;
        }
  } else {
    if (o.mass == WallMassKind::kConsistent)
      throw InputError("mass", "consistent mass needs FEM elements; accepted: WallMassKind::kLumped with the mass-spring model");
    for (size_t t = 0; t < selected.size(); ++t) {
      const auto& tv = mesh.tetrahedra[selected[t]];
      for (int32_t v : tv) {
        const int32_t n = m.vertex_node[v];
        m.block_mass_t[m.diag_block[n]] += 0.25 * tet_mass[t];
        m.block_damping_mass_t_per_s[m.diag_block[n]] += 0.25 * tet_alpha[t] * tet_mass[t];
      }
    }
  }
  factor_rest_matrix(m, o.active_window_radius_mm);
  return m;
}

WallModel make_wall_model(const SurfaceMesh& surface, double thickness_mm, const WallModelOptions& o) {
  check_options(o);
  if (o.kind != WallModelKind::kMassSpring)
    throw InputError("kind", "a surface-only wall is a mass-spring network; accepted: WallModelKind::kMassSpring");
  if (o.mass != WallMassKind::kLumped) throw InputError("mass", "a surface-only wall has lumped mass; accepted: WallMassKind::kLumped");
  if (!(std::isfinite(thickness_mm) && thickness_mm > 0.0))
    throw InputError("thickness_mm", "is " + format_number(thickness_mm) + "; accepted: a finite wall thickness > 0 mm");
  if (surface.vertices_mm.empty() || surface.triangles.empty())
    throw InputError("surface", "has " + std::to_string(surface.vertices_mm.size()) + " vertices and " +
                                    std::to_string(surface.triangles.size()) + " triangles; accepted: a non-empty triangle surface");
  const size_t nv = surface.vertices_mm.size();
  std::vector<char> used(nv, 0);
  for (size_t t = 0; t < surface.triangles.size(); ++t)
    for (int32_t v : surface.triangles[t]) {
      if (v < 0 || static_cast<size_t>(v) >= nv)
        throw InputError(idx("surface.triangles", t), "vertex index " + std::to_string(v) + " is out of range; accepted 0.." + std::to_string(nv - 1));
      used[static_cast<size_t>(v)] = 1;
    }
  WallModel m;
  copy_solver_options(m, o);
  number_nodes(m, surface.vertices_mm, used);
  const WallMaterial& mat = o.material;
  std::unordered_map<uint64_t, size_t> edge;
  for (size_t t = 0; t < surface.triangles.size(); ++t) {
    std::array<int32_t, 3> tri;
    for (int k = 0; k < 3; ++k) tri[k] = m.vertex_node[surface.triangles[t][k]];
    const double A = triangle_area(m.rest_mm[tri[0]], m.rest_mm[tri[1]], m.rest_mm[tri[2]]);
    double longest = 0.0;
    for (int k = 0; k < 3; ++k) longest = std::max(longest, (m.rest_mm[tri[k]] - m.rest_mm[tri[(k + 1) % 3]]).norm());
    if (!(A > 1e-9 * longest * longest))
      throw InputError(idx("surface.triangles", t), "has area " + format_number(A) + " mm^2 (degenerate); accepted: triangles of positive area");
    m.boundary_triangles.push_back(tri);
    m.lumen_triangles.push_back(tri);
    for (int k = 0; k < 3; ++k) {
      m.node_area_mm2[tri[k]] += A / 3.0;
      m.lumped_mass_t[tri[k]] += mat.density_t_per_mm3 * thickness_mm * A / 3.0;
      m.anchor_N_per_mm[tri[k]] += o.tissue_support_N_per_mm3 * A / 3.0;
      const int32_t i = tri[k], j = tri[(k + 1) % 3];
      const size_t e = spring_of_edge(m, edge, i, j, mat.rayleigh_beta_s);
      const double L = m.spring_rest_mm[e];
      m.spring_k_N_per_mm[e] += mat.youngs_N_per_mm2 * thickness_mm * A / (L * L);
    }
  }
  apply_vertex_conditions(m, o);
  build_pattern(m);
  for (int i = 0; i < m.nodes(); ++i) {
    m.block_mass_t[m.diag_block[i]] = m.lumped_mass_t[i];
    m.block_damping_mass_t_per_s[m.diag_block[i]] = mat.rayleigh_alpha_per_s * m.lumped_mass_t[i];
  }
  factor_rest_matrix(m, 0.0);
  return m;
}

WallState init_wall_state(const WallModel& m) {
  WallState s;
  const size_t n = static_cast<size_t>(m.nodes());
  s.x_mm = m.rest_mm;
  s.v_mm_per_s.assign(n, Vector3d::Zero());
  s.external_force_N.assign(n, Vector3d::Zero());
  s.rotation.assign(m.tets.size(), Quaterniond::Identity());
  s.von_mises_N_per_mm2.assign(m.tets.size(), 0.0);
  s.contact_pressure_N_per_mm2.assign(n, 0.0);
  s.lhs.assign(9 * m.block_col.size(), 0.0);
  for (std::vector<double>* v : {&s.rhs, &s.dv, &s.r, &s.z, &s.p, &s.q}) v->assign(3 * n, 0.0);
  s.precond.assign(9 * n, 0.0);
  size_t work = static_cast<size_t>(m.rest_factor.size());
  for (const WallBlockFactor& f : m.windows) work = std::max(work, static_cast<size_t>(f.size()));
  s.chol_work.assign(3 * work, 0.0);
  // the active lists: everything without an active set, nothing (all at rest) with one
  const size_t w = m.windows.size();
  s.window_active.assign(w, 0);
  s.window_last_force.assign(w, 0);
  s.node_active.assign(n, m.active_set() ? 0 : 1);
  s.node_touched.assign(n, m.active_set() ? 0 : 1);
  s.tet_active.assign(m.tets.size(), m.active_set() ? 0 : 1);
  s.active_nodes.reserve(n);
  s.touched_nodes.reserve(n);
  s.active_tets.reserve(m.tets.size());
  if (!m.active_set()) {
    for (size_t i = 0; i < n; ++i) s.active_nodes.push_back(static_cast<int32_t>(i));
    for (size_t i = 0; i < n; ++i) s.touched_nodes.push_back(static_cast<int32_t>(i));
    for (size_t t = 0; t < m.tets.size(); ++t) s.active_tets.push_back(static_cast<int32_t>(t));
  }
  return s;
}

// ---- the step --------------------------------------------------------------------------------

namespace {

// the active set for this step (model.active_set()): the window of each node with a contact force
// (its nearest centre's) joins it, so the set reaches at least 0.3 of a radius beyond every loaded
// node, typically 0.6 (windows holding every such node would overlap about three deep and cost
// three times as much in the preconditioner); a window with no force for active_hold_s whose nodes are all within
// active_release_mm of rest (and move less than that per step) leaves it, its nodes that no other
// active window holds put at rest exactly. Rebuilds the active lists when the set changed.
// Allocation-free (the lists have their capacity).
void update_active_set(const WallModel& m, WallState& s) {
  const int n = m.nodes();
  const long long step = s.stats.steps;
  bool changed = false;
  for (int i = 0; i < n; ++i) {
    if (s.external_force_N[i].isZero(0.0)) continue;
    for (int32_t k = m.node_core_start[i]; k < m.node_core_start[i + 1]; ++k) {
      const int32_t w = m.node_core[k];
      s.window_last_force[w] = step;
      if (!s.window_active[w]) {
        s.window_active[w] = 1;
        ++s.stats.window_activations;
        changed = true;
      }
    }
  }
  const long long hold = static_cast<long long>(std::ceil(m.active_hold_s / m.dt_s));
  const double release = m.active_release_mm, release_v = m.active_release_mm / m.dt_s;
  for (size_t w = 0; w < m.windows.size(); ++w) {
    if (!s.window_active[w] || step - s.window_last_force[w] < hold) continue;
    bool at_rest = true;
    for (int32_t i : m.windows[w].nodes)
      if ((s.x_mm[i] - m.rest_mm[i]).norm() > release || s.v_mm_per_s[i].norm() > release_v) {
        at_rest = false;
        break;
      }
    if (!at_rest) continue;
    s.window_active[w] = 0;
    changed = true;
  }
  if (!changed) return;
  // the nodes of the active windows
  std::fill(s.node_active.begin(), s.node_active.end(), 0);
  for (size_t w = 0; w < m.windows.size(); ++w)
    if (s.window_active[w])
      for (int32_t i : m.windows[w].nodes) s.node_active[i] = 1;
  // nodes leaving the set go to rest exactly, their solver vectors to zero
  for (int32_t i : s.active_nodes)
    if (!s.node_active[i]) {
      s.x_mm[i] = m.rest_mm[i];
      s.v_mm_per_s[i].setZero();
      s.contact_pressure_N_per_mm2[i] = 0.0;
      for (std::vector<double>* v : {&s.dv, &s.r, &s.z, &s.p, &s.q, &s.rhs})
        for (int d = 0; d < 3; ++d) (*v)[3 * static_cast<size_t>(i) + d] = 0.0;
    }
  s.active_nodes.clear();
  for (int i = 0; i < n; ++i)
    if (s.node_active[i]) s.active_nodes.push_back(i);
  // the tets with an active node, and all of their nodes (the rows the assembly clears)
  std::fill(s.tet_active.begin(), s.tet_active.end(), 0);
  std::fill(s.node_touched.begin(), s.node_touched.end(), 0);
  s.active_tets.clear();
  s.touched_nodes.clear();
  for (int32_t i : s.active_nodes)
    for (int32_t k = m.node_tet_start[i]; k < m.node_tet_start[i + 1]; ++k) {
      const int32_t t = m.node_tet[k];
      if (s.tet_active[t]) continue;
      s.tet_active[t] = 1;
      s.active_tets.push_back(t);
    }
  std::sort(s.active_tets.begin(), s.active_tets.end());  // memory order
  for (size_t t = 0; t < m.tets.size(); ++t)
    if (!s.tet_active[t]) {
      s.rotation[t] = Eigen::Quaterniond::Identity();  // at rest
      s.von_mises_N_per_mm2[t] = 0.0;
    }
  for (int32_t t : s.active_tets)
    for (int32_t v : m.tets[t])
      if (!s.node_touched[v]) {
        s.node_touched[v] = 1;
        s.touched_nodes.push_back(v);
      }
  int count = 0;
  for (uint8_t a : s.window_active) count += a;
  s.stats.active_windows = count;
}

}  // namespace

void step_wall(const WallModel& m, WallState& s) {
  const double h = m.dt_s;
  if (m.active_set()) update_active_set(m, s);
  const Span sp = step_nodes(m, s);
  for (int k = 0; k < sp.count; ++k) {
    const int i = sp[k];
    s.contact_pressure_N_per_mm2[i] = m.node_area_mm2[i] > 0.0 ? s.external_force_N[i].norm() / m.node_area_mm2[i] : 0.0;
  }
  Assembly a;
  a.polar_iterations = m.polar_iterations;
  a.partial = true;
  s.stats.inverted_elements = assemble(m, s, a);
  s.stats.inverted_element_steps += s.stats.inverted_elements;
  double relative = 0.0;
  bool converged = true;
  s.stats.cg_iterations = conjugate_gradient(m, sp, s, m.cg_tolerance, m.cg_max_iterations, relative, converged,
                                             m.preconditioner == WallPreconditioner::kRestCholesky);
  s.stats.cg_relative_residual = relative;
  s.stats.cg_iterations_total += s.stats.cg_iterations;
  if (!converged) ++s.stats.cg_unconverged_steps;
  bool finite = true;
  for (int k = 0; k < sp.count; ++k)
    for (int d = 0; d < 3; ++d) finite = finite && std::isfinite(s.dv[3 * static_cast<size_t>(sp[k]) + d]);
  if (!finite) {
    // drop the step: stop the wall where it is (safe output) and restart the warm start
    ++s.stats.nonfinite_resets;
    std::fill(s.dv.begin(), s.dv.end(), 0.0);
    for (int k = 0; k < sp.count; ++k) s.v_mm_per_s[sp[k]].setZero();
  } else {
    for (int k = 0; k < sp.count; ++k) {
      const int i = sp[k];
      const Vector3d dv(s.dv[3 * static_cast<size_t>(i)], s.dv[3 * static_cast<size_t>(i) + 1], s.dv[3 * static_cast<size_t>(i) + 2]);
      s.v_mm_per_s[i] += dv;
      s.x_mm[i] += h * s.v_mm_per_s[i];
    }
  }
  // (with an active set every node with a force is active: update_active_set saw to it)
  for (int k = 0; k < sp.count; ++k) s.external_force_N[sp[k]].setZero();
  ++s.stats.steps;
  s.stats.active_nodes = sp.count;
  update_outputs(m, sp, s);
}

void apply_wall_force(const WallModel& m, WallState& s, const std::array<int32_t, 3>& tri, const Vector3d& bary, const Vector3d& force_N) {
  (void)m;
  for (int k = 0; k < 3; ++k) s.external_force_N[tri[k]] += bary[k] * force_N;
}

Vector3d wall_point_mm(const WallState& s, const std::array<int32_t, 3>& tri, const Vector3d& bary) {
  return bary[0] * s.x_mm[tri[0]] + bary[1] * s.x_mm[tri[1]] + bary[2] * s.x_mm[tri[2]];
}

Vector3d wall_displacement_mm(const WallModel& m, const WallState& s, int node) { return s.x_mm[node] - m.rest_mm[node]; }

double wall_max_displacement_mm(const WallModel& m, const WallState& s) {
  double d = 0.0;
  for (int i = 0; i < m.nodes(); ++i) d = std::max(d, (s.x_mm[i] - m.rest_mm[i]).squaredNorm());
  return std::sqrt(d);
}

void set_wall_positions(const WallModel& m, WallState& s, const std::vector<Vector3d>& positions_mm) {
  if (positions_mm.size() != static_cast<size_t>(m.nodes()))
    throw InputError("positions_mm", "has " + std::to_string(positions_mm.size()) + " positions; accepted: one per node (" +
                                         std::to_string(m.nodes()) + ")");
  s.x_mm = positions_mm;
  for (auto& v : s.v_mm_per_s) v.setZero();
  std::fill(s.dv.begin(), s.dv.end(), 0.0);
  converge_rotations(m, s);
}

void wall_forces(const WallModel& m, WallState& s, std::vector<Vector3d>& force_N) {
  Assembly a;
  a.dynamic = false;
  a.matrix = false;
  a.external = false;
  a.polar_iterations = 60;
  a.polar_tolerance = 1e-15;
  a.exact_rotations = true;
  assemble(m, s, a);
  force_N.resize(static_cast<size_t>(m.nodes()));
  for (int i = 0; i < m.nodes(); ++i) force_N[i] = Vector3d(s.rhs[3 * static_cast<size_t>(i)], s.rhs[3 * static_cast<size_t>(i) + 1], s.rhs[3 * static_cast<size_t>(i) + 2]);
}

WallStaticResult solve_wall_static(const WallModel& m, WallState& s, const WallStaticOptions& o) {
  WallStaticResult res;
  for (auto& v : s.v_mm_per_s) v.setZero();
  Assembly a;
  a.dynamic = false;
  a.polar_iterations = 60;
  a.polar_tolerance = 1e-15;
  a.exact_rotations = true;
  double reference = -1.0;
  for (int it = 0;; ++it) {
    assemble(m, s, a);
    mask(m, s.rhs);
    const double fnorm = std::sqrt(dot(s.rhs, s.rhs));
    if (reference < 0.0) {
      double ext = 0.0;
      for (int i = 0; i < m.nodes(); ++i) ext += s.external_force_N[i].squaredNorm();
      reference = std::sqrt(ext) + fnorm;
    }
    res.residual_N = fnorm;
    if (fnorm <= o.force_tolerance * reference) {
      res.converged = true;
      break;
    }
    if (it >= o.max_newton_iterations) break;
    std::fill(s.dv.begin(), s.dv.end(), 0.0);
    double relative = 0.0;
    bool converged = true;
    res.cg_iterations += conjugate_gradient(m, all_nodes(m), s, o.cg_tolerance, o.cg_max_iterations, relative, converged, false);
    for (int i = 0; i < m.nodes(); ++i)
      for (int d = 0; d < 3; ++d) s.x_mm[i][d] += s.dv[3 * static_cast<size_t>(i) + d];
    res.newton_iterations = it + 1;
  }
  std::fill(s.dv.begin(), s.dv.end(), 0.0);
  return res;
}

double wall_energy_Nmm(const WallModel& m, const WallState& s) {
  double e = 0.0;
  for (int i = 0; i < m.nodes(); ++i) {
    for (int32_t b = m.row_start[i]; b < m.row_start[i + 1]; ++b) e += 0.5 * m.block_mass_t[b] * s.v_mm_per_s[i].dot(s.v_mm_per_s[m.block_col[b]]);
    e += 0.5 * m.anchor_N_per_mm[i] * (s.x_mm[i] - m.rest_mm[i]).squaredNorm();
  }
  const Matrix3d I = Matrix3d::Identity();
  for (size_t t = 0; t < m.tets.size(); ++t) {
    const Matrix3d F = deformation_gradient(m, s.x_mm, t);
    Quaterniond q = s.rotation[t];
    update_rotation(F, q, 60, 1e-15, true);
    const Matrix3d eps = sym(q.toRotationMatrix().transpose() * F) - I;
    e += m.tet_volume_mm3[t] * (m.tet_mu[t] * eps.squaredNorm() + 0.5 * m.tet_lambda[t] * eps.trace() * eps.trace());
  }
  for (size_t k = 0; k < m.springs.size(); ++k) {
    const double l = (s.x_mm[m.springs[k][1]] - s.x_mm[m.springs[k][0]]).norm() - m.spring_rest_mm[k];
    e += 0.5 * m.spring_k_N_per_mm[k] * l * l;
  }
  return e;
}

}  // namespace vasculab
