// The wall's verification cases and the structured tetrahedral meshes they use.
#include "vasculab/simulator/verify_wall.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <string>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"
#include "vasculab/simulator/wall.h"

namespace vasculab {

namespace {

using Eigen::Vector3d;

void require_range(const char* option, double v, double lo, double hi, const std::string& what) {
  if (!(std::isfinite(v) && v >= lo && v <= hi))
    throw InputError(option, "is " + format_number(v) + "; accepted: " + what + " in [" + format_number(lo) + ", " + format_number(hi) + "]");
}

// the 6 tetrahedra of the Kuhn split of a cell whose 8 corners are given as vertex indices,
// corner b = (b & 1, (b >> 1) & 1, (b >> 2) & 1); each path 000 -> 111 along the axes in one order
void kuhn_cell(const std::array<int32_t, 8>& c, const std::vector<Vec3>& p, std::vector<std::array<int32_t, 4>>& tets) {
  static const int kOrder[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (const auto& o : kOrder) {
    const int b1 = 1 << o[0], b2 = b1 | (1 << o[1]);
    std::array<int32_t, 4> t = {c[0], c[b1], c[b2], c[7]};
    const double det = (p[t[1]] - p[t[0]]).cross(p[t[2]] - p[t[0]]).dot(p[t[3]] - p[t[0]]);
    if (det < 0.0) std::swap(t[2], t[3]);
    tets.push_back(t);
  }
}


// uniform in [-1, 1) from a seeded Mersenne twister (its raw output is the same everywhere)
double jitter_value(std::mt19937& g) { return 2.0 * (static_cast<double>(g()) / 4294967296.0) - 1.0; }

// a cube of cells^3 cells, interior vertices jittered (seeded)
TetMesh jittered_cube(int cells, double size_mm, double jitter) {
  TetMesh mesh = make_box_tet_mesh(Vec3::Constant(size_mm), {cells, cells, cells});
  std::mt19937 gen(20240817u);
  const double h = size_mm / cells;
  for (int k = 1; k < cells; ++k)
    for (int j = 1; j < cells; ++j)
      for (int i = 1; i < cells; ++i) {
        Vec3& p = mesh.vertices_mm[static_cast<size_t>((k * (cells + 1) + j) * (cells + 1) + i)];
        for (int d = 0; d < 3; ++d) p[d] += jitter * h * jitter_value(gen);
      }
  return mesh;
}

WallMaterial material_kPa(double youngs_kPa, double poisson) {
  WallMaterial m;
  m.youngs_N_per_mm2 = youngs_kPa * 1e-3;
  m.poisson = poisson;
  return m;
}

}  // namespace

TetMesh make_box_tet_mesh(const Vec3& size_mm, const std::array<int, 3>& cells, const Vec3& origin_mm) {
  for (int a = 0; a < 3; ++a) {
    if (!(std::isfinite(size_mm[a]) && size_mm[a] > 0.0))
      throw InputError("size_mm", "is " + format_number(size_mm[a]) + " along axis " + std::to_string(a) + "; accepted: > 0 mm");
    if (cells[a] < 1 || cells[a] > 4096)
      throw InputError("cells", "is " + std::to_string(cells[a]) + " along axis " + std::to_string(a) + "; accepted: 1..4096");
  }
  TetMesh mesh;
  const int nx = cells[0] + 1, ny = cells[1] + 1, nz = cells[2] + 1;
  auto vid = [&](int i, int j, int k) { return static_cast<int32_t>((k * ny + j) * nx + i); };
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i)
        mesh.vertices_mm.push_back(origin_mm + Vec3(size_mm[0] * i / cells[0], size_mm[1] * j / cells[1], size_mm[2] * k / cells[2]));
  for (int k = 0; k < cells[2]; ++k)
    for (int j = 0; j < cells[1]; ++j)
      for (int i = 0; i < cells[0]; ++i) {
        std::array<int32_t, 8> c;
        for (int b = 0; b < 8; ++b) c[b] = vid(i + (b & 1), j + ((b >> 1) & 1), k + ((b >> 2) & 1));
        kuhn_cell(c, mesh.vertices_mm, mesh.tetrahedra);
      }
  mesh.region.assign(mesh.tetrahedra.size(), kRegionWall);
  mesh.region_names[kRegionWall] = "wall";
  return mesh;
}

TetMesh make_tube_tet_mesh(const TubeMeshSpec& s) {
  if (!(s.inner_radius_mm > 0.0 && s.outer_radius_mm > s.inner_radius_mm && std::isfinite(s.outer_radius_mm)))
    throw InputError("outer_radius_mm", "is " + format_number(s.outer_radius_mm) + " with inner_radius_mm " + format_number(s.inner_radius_mm) +
                                            "; accepted: 0 < inner < outer (mm)");
  if (!(std::isfinite(s.length_mm) && s.length_mm > 0.0)) throw InputError("length_mm", "is " + format_number(s.length_mm) + "; accepted: > 0 mm");
  if (!(s.angle_deg > 0.0 && s.angle_deg <= 360.0)) throw InputError("angle_deg", "is " + format_number(s.angle_deg) + "; accepted: (0, 360]");
  if (s.radial < 1 || s.axial < 1 || s.angular < (s.angle_deg == 360.0 ? 3 : 1))
    throw InputError("cells", "radial " + std::to_string(s.radial) + ", angular " + std::to_string(s.angular) + ", axial " +
                                  std::to_string(s.axial) + "; accepted: >= 1 each (>= 3 angular for a closed ring)");
  const bool closed = s.angle_deg == 360.0;
  const int nr = s.radial + 1, na = closed ? s.angular : s.angular + 1, nz = s.axial + 1;
  TetMesh mesh;
  auto vid = [&](int ir, int ia, int iz) { return static_cast<int32_t>((iz * na + (ia % na)) * nr + ir); };
  for (int iz = 0; iz < nz; ++iz)
    for (int ia = 0; ia < na; ++ia)
      for (int ir = 0; ir < nr; ++ir) {
        const double r = s.inner_radius_mm + (s.outer_radius_mm - s.inner_radius_mm) * ir / s.radial;
        const double th = s.angle_deg * M_PI / 180.0 * ia / s.angular;
        mesh.vertices_mm.push_back(Vec3(r * std::cos(th), r * std::sin(th), s.length_mm * iz / s.axial));
      }
  for (int iz = 0; iz < s.axial; ++iz)
    for (int ia = 0; ia < s.angular; ++ia)
      for (int ir = 0; ir < s.radial; ++ir) {
        std::array<int32_t, 8> c;
        for (int b = 0; b < 8; ++b) c[b] = vid(ir + (b & 1), ia + ((b >> 1) & 1), iz + ((b >> 2) & 1));
        kuhn_cell(c, mesh.vertices_mm, mesh.tetrahedra);
      }
  mesh.region.assign(mesh.tetrahedra.size(), kRegionWall);
  mesh.region_names[kRegionWall] = "wall";
  for (const auto& f : tet_boundary_faces(mesh.tetrahedra)) {
    int all_r0 = 1, all_r1 = 1, all_z0 = 1, all_z1 = 1;
    for (int32_t v : f) {
      const int ir = v % nr, iz = v / (nr * na);
      all_r0 &= ir == 0;
      all_r1 &= ir == s.radial;
      all_z0 &= iz == 0;
      all_z1 &= iz == s.axial;
    }
    int tag = 0;
    if (all_r0) tag = kFaceLumenSurface;
    else if (all_r1) tag = kFaceOuterSurface;
    else if (all_z0) tag = kFaceOpeningBase;
    else if (all_z1) tag = kFaceOpeningBase + 1;
    if (tag == 0) continue;
    mesh.faces.push_back(f);
    mesh.face_tag.push_back(tag);
  }
  mesh.face_tag_names = {{kFaceLumenSurface, "lumen_surface"},
                         {kFaceOuterSurface, "outer_surface"},
                         {kFaceOpeningBase, "opening_0"},
                         {kFaceOpeningBase + 1, "opening_1"}};
  return mesh;
}

VerifyResult verify_patch_test(const PatchTestCase& c) {
  if (c.cells < 2 || c.cells > 16) throw InputError("--cells", "is " + std::to_string(c.cells) + "; accepted: 2..16 cells a side");
  require_range("--size-mm", c.size_mm, 1e-3, 1e4, "a cube side (mm)");
  require_range("--jitter", c.jitter, 0.0, 0.3, "a fraction of a cell");
  require_range("--strain", c.strain, 1e-8, 0.1, "a strain magnitude");
  require_range("--youngs-kPa", c.youngs_kPa, 1e-3, 1e9, "Young's modulus (kPa)");
  require_range("--poisson", c.poisson, 0.0, 0.499, "Poisson's ratio");
  const TetMesh mesh = jittered_cube(c.cells, c.size_mm, c.jitter);
  Eigen::Matrix3d G;
  G << 1.0, 0.3, -0.2, 0.1, -0.5, 0.4, 0.25, 0.15, 0.8;
  G *= c.strain;
  WallModelOptions o;
  o.material = material_kPa(c.youngs_kPa, c.poisson);
  o.preconditioner = WallPreconditioner::kBlockJacobi;  // the static solve uses block Jacobi: no rest factor needed
  const int n1 = c.cells + 1;
  for (int k = 0; k < n1; ++k)
    for (int j = 0; j < n1; ++j)
      for (int i = 0; i < n1; ++i)
        if (i == 0 || j == 0 || k == 0 || i == c.cells || j == c.cells || k == c.cells) o.fixed_vertices.push_back((k * n1 + j) * n1 + i);
  const WallModel m = make_wall_model(mesh, o);
  WallState s = init_wall_state(m);
  std::vector<Vector3d> x = m.rest_mm;
  for (int32_t v : o.fixed_vertices) x[m.vertex_node[v]] += G * m.rest_mm[m.vertex_node[v]];
  set_wall_positions(m, s, x);
  const WallStaticResult r = solve_wall_static(m, s);
  double err = 0.0, umax = 0.0;
  for (int i = 0; i < m.nodes(); ++i) {
    const Vector3d exact = m.rest_mm[i] + G * m.rest_mm[i];
    err = std::max(err, (s.x_mm[i] - exact).norm());
    umax = std::max(umax, (G * m.rest_mm[i]).norm());
  }
  VerifyResult out;
  out.case_name = "patch-test";
  out.values = {{"max_error_mm", err}, {"relative_error", err / umax}, {"max_displacement_mm", umax}, {"tets", double(m.tets.size())}};
  out.steps = r.newton_iterations;
  out.settled = r.converged;
  return out;
}

VerifyResult verify_fem_cantilever(const FemCantileverCase& c) {
  require_range("--length-mm", c.length_mm, 1e-2, 1e4, "a beam length (mm)");
  require_range("--width-mm", c.width_mm, 1e-3, 1e3, "a section width (mm)");
  require_range("--length-mm", c.length_mm / c.width_mm, 1.0, 100.0, "length / width");
  require_range("--youngs-kPa", c.youngs_kPa, 1e-3, 1e9, "Young's modulus (kPa)");
  require_range("--poisson", c.poisson, 0.0, 0.499, "Poisson's ratio");
  require_range("--tip-force-N", c.tip_force_N, -1e6, 1e6, "a tip load (N)");
  if (c.resolution < 1 || c.resolution > 32)
    throw InputError("--resolution", "is " + std::to_string(c.resolution) + "; accepted: 1..32 cells across the section");
  const int N = c.resolution;
  const int nx = std::max(1, static_cast<int>(std::lround(N * c.length_mm / c.width_mm)));
  if (6.0 * nx * N * N > 2e6)
    throw InputError("--resolution", "is " + std::to_string(N) + ", which makes " + format_number(6.0 * nx * N * N) +
                                         " tetrahedra for this length / width; accepted: up to 2e6");
  const TetMesh mesh = make_box_tet_mesh(Vec3(c.length_mm, c.width_mm, c.width_mm), {nx, N, N}, Vec3(0.0, -0.5 * c.width_mm, -0.5 * c.width_mm));
  WallModelOptions o;
  o.material = material_kPa(c.youngs_kPa, c.poisson);
  o.preconditioner = WallPreconditioner::kBlockJacobi;  // the static solve uses block Jacobi: no rest factor needed
  const int px = nx + 1, py = N + 1;
  auto vid = [&](int i, int j, int k) { return (k * py + j) * px + i; };
  for (int k = 0; k <= N; ++k)
    for (int j = 0; j <= N; ++j) o.fixed_vertices.push_back(vid(0, j, k));
  const WallModel m = make_wall_model(mesh, o);
  WallState s = init_wall_state(m);
  // a uniform traction on the end face: quad-consistent weights (1/4 at corners, 1/2 on edges)
  std::vector<std::pair<int, double>> end;
  double wsum = 0.0;
  for (int k = 0; k <= N; ++k)
    for (int j = 0; j <= N; ++j) {
      const double w = (j == 0 || j == N ? 0.5 : 1.0) * (k == 0 || k == N ? 0.5 : 1.0);
      end.push_back({m.vertex_node[vid(nx, j, k)], w});
      wsum += w;
    }
  for (const auto& [n, w] : end) s.external_force_N[n] = Vector3d(0.0, c.tip_force_N * w / wsum, 0.0);
  WallStaticOptions so;
  so.force_tolerance = 1e-8;
  so.cg_tolerance = 1e-9;
  so.cg_max_iterations = 50000;
  const WallStaticResult r = solve_wall_static(m, s, so);
  double uy = 0.0;
  for (const auto& [n, w] : end) uy += w / wsum * (s.x_mm[n].y() - m.rest_mm[n].y());
  const double E = c.youngs_kPa * 1e-3, I = std::pow(c.width_mm, 4) / 12.0;
  VerifyResult out;
  out.case_name = "fem-cantilever";
  out.values = {{"tip_deflection_mm", uy},
                {"euler_bernoulli_mm", c.tip_force_N * std::pow(c.length_mm, 3) / (3.0 * E * I)},
                {"tets", double(m.tets.size())},
                {"nodes", double(m.nodes())},
                {"cg_iterations", double(r.cg_iterations)}};
  out.steps = r.newton_iterations;
  out.settled = r.converged;
  return out;
}

VerifyResult verify_lame_cylinder(const LameCase& c) {
  require_range("--inner-radius-mm", c.inner_radius_mm, 1e-3, 1e4, "an inner radius (mm)");
  require_range("--outer-radius-mm", c.outer_radius_mm, c.inner_radius_mm * 1.01, c.inner_radius_mm * 100.0,
                "an outer radius (mm) beyond the inner one");
  require_range("--youngs-kPa", c.youngs_kPa, 1e-3, 1e9, "Young's modulus (kPa)");
  require_range("--poisson", c.poisson, 0.0, 0.499, "Poisson's ratio");
  require_range("--pressure-kPa", c.pressure_kPa, -1e6, 1e6, "an internal pressure (kPa)");
  if (c.radial < 1 || c.radial > 64) throw InputError("--radial", "is " + std::to_string(c.radial) + "; accepted: 1..64 cells");
  if (c.angular < 2 || c.angular > 512) throw InputError("--angular", "is " + std::to_string(c.angular) + "; accepted: 2..512 cells");
  TubeMeshSpec spec;
  spec.inner_radius_mm = c.inner_radius_mm;
  spec.outer_radius_mm = c.outer_radius_mm;
  spec.angle_deg = 90.0;
  spec.radial = c.radial;
  spec.angular = c.angular;
  spec.axial = 1;
  spec.length_mm = (c.outer_radius_mm - c.inner_radius_mm) / c.radial;
  const TetMesh mesh = make_tube_tet_mesh(spec);
  WallModelOptions o;
  o.material = material_kPa(c.youngs_kPa, c.poisson);
  o.preconditioner = WallPreconditioner::kBlockJacobi;  // the static solve uses block Jacobi: no rest factor needed
  o.openings = OpeningCondition::kFree;
  const int nr = c.radial + 1, na = c.angular + 1;
  for (int32_t v = 0; v < static_cast<int32_t>(mesh.vertices_mm.size()); ++v) {
    o.fixed_dofs.push_back({v, 2});                            // plane strain: the ends held axially
    const int ia = (v / nr) % na;
    if (ia == 0) o.fixed_dofs.push_back({v, 1});               // y = 0 symmetry plane
    if (ia == c.angular) o.fixed_dofs.push_back({v, 0});       // x = 0 symmetry plane
  }
  const WallModel m = make_wall_model(mesh, o);
  WallState s = init_wall_state(m);
  const double p = c.pressure_kPa * 1e-3;
  for (const auto& tri : m.lumen_triangles) {
    const Vector3d a = m.rest_mm[tri[0]], b = m.rest_mm[tri[1]], d = m.rest_mm[tri[2]];
    const Vector3d area_normal = 0.5 * (b - a).cross(d - a);  // outward from the wall: towards the axis
    for (int32_t n : tri) s.external_force_N[n] += -p * area_normal / 3.0;
  }
  WallStaticOptions so;
  so.force_tolerance = 1e-9;
  const WallStaticResult r = solve_wall_static(m, s, so);
  double ur = 0.0;
  int count = 0;
  for (int v = 0; v < static_cast<int>(mesh.vertices_mm.size()); v += nr) {  // ir = 0: the inner surface
    const int n = m.vertex_node[v];
    const Vector3d X = m.rest_mm[n], u = s.x_mm[n] - X;
    ur += u.head<2>().dot(X.head<2>().normalized());
    ++count;
  }
  ur /= count;
  const double E = c.youngs_kPa * 1e-3, nu = c.poisson, a = c.inner_radius_mm, b = c.outer_radius_mm;
  VerifyResult out;
  out.case_name = "lame-cylinder";
  out.values = {{"inner_displacement_mm", ur},
                {"lame_mm", (1.0 + nu) * a * p * ((1.0 - 2.0 * nu) * a * a + b * b) / (E * (b * b - a * a))},
                {"tets", double(m.tets.size())}};
  out.steps = r.newton_iterations;
  out.settled = r.converged;
  return out;
}

VerifyResult verify_rigid_rotation(const RigidRotationCase& c) {
  require_range("--angle-deg", c.angle_deg, -360.0, 360.0, "a rotation angle (degrees)");
  if (!(c.axis.allFinite() && c.axis.norm() > 0.0)) throw InputError("--axis", "is not a finite non-zero vector; accepted: any direction");
  const TetMesh mesh = jittered_cube(2, 2.0, 0.25);
  const WallModel m = make_wall_model(mesh, WallModelOptions{});
  WallState s = init_wall_state(m);
  std::vector<Vector3d> x(m.rest_mm.size()), f;
  const Eigen::Matrix3d Q = Eigen::AngleAxisd(c.angle_deg * M_PI / 180.0, c.axis.normalized()).toRotationMatrix();
  const Vector3d shift(1.0, -2.0, 0.5);
  // the force of a unit strain: a 1% stretch along x, over 0.01
  for (size_t i = 0; i < x.size(); ++i) x[i] = m.rest_mm[i] + Vector3d(0.01 * m.rest_mm[i].x(), 0.0, 0.0);
  set_wall_positions(m, s, x);
  wall_forces(m, s, f);
  double unit = 0.0, rotated = 0.0;
  for (const Vector3d& fi : f) unit += fi.squaredNorm();
  unit = std::sqrt(unit) / 0.01;
  for (size_t i = 0; i < x.size(); ++i) x[i] = Q * m.rest_mm[i] + shift;
  set_wall_positions(m, s, x);
  wall_forces(m, s, f);
  for (const Vector3d& fi : f) rotated += fi.squaredNorm();
  rotated = std::sqrt(rotated);
  const int steps = 20;
  for (int k = 0; k < steps; ++k) step_wall(m, s);
  double drift = 0.0;
  for (size_t i = 0; i < x.size(); ++i) drift = std::max(drift, (s.x_mm[i] - x[i]).norm());
  VerifyResult out;
  out.case_name = "rigid-rotation";
  out.values = {{"relative_force", rotated / unit}, {"drift_mm", drift}};
  out.steps = steps;
  out.settled = true;
  return out;
}

}  // namespace vasculab
