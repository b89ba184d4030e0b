// `vasculab bench wall`: times the deformable wall's step (one core) on a tube wall with both
// openings fixed and three seeded contact loads moving over its lumen surface.
#include "cli_wall.h"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "vasculab/simulator/verify_wall.h"
#include "vasculab/simulator/wall.h"

namespace vasculab {

namespace {

using json = nlohmann::ordered_json;
using Eigen::Vector3d;

// the lumen triangle whose centroid is nearest to p (outside the timed step)
size_t nearest_triangle(const WallModel& m, const std::vector<Vector3d>& centroids, const Vector3d& p) {
  (void)m;
  size_t best = 0;
  double d = 1e300;
  for (size_t t = 0; t < centroids.size(); ++t) {
    const double e = (centroids[t] - p).squaredNorm();
    if (e < d) {
      d = e;
      best = t;
    }
  }
  return best;
}

}  // namespace

void register_wall_bench(CLI::App& bench) {
  struct Args {
    int tets = 10000, steps = 500;
    std::string model = "fem", preconditioner = "rest-cholesky";
    double tissue = 0.0, window_mm = 0.0, cg_tolerance = WallModelOptions{}.cg_tolerance, dt_s = WallModelOptions{}.dt_s;
    int cg_max = WallModelOptions{}.cg_max_iterations;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = bench.add_subcommand(
      "wall",
      "Time the deformable wall's step (one core, 1 ms implicit Euler steps, arterial defaults: E 0.7 MPa, nu 0.45) on a tube "
      "wall (inner radius 3 mm, 1 mm thick, 2 x 32 cells around, 0.7 mm cells along it, 6 tetrahedra a cell) of about --tets "
      "tetrahedra, both openings fixed, three seeded 50 mN contact loads moving over the lumen. Prints rate_hz, step_ms_median, "
      "step_ms_p99, tets, nodes and cg_iterations_per_step; with --active-window-mm only the windows near the loads step "
      "(active_nodes_per_step, active_windows_per_step).");
  sub->add_option("--tets", a->tets, "tetrahedra, about (a multiple of 384)")->check(CLI::Range(384, 2000000));
  sub->add_option("--steps", a->steps, "timed steps")->check(CLI::Range(10, 1000000));
  sub->add_option("--model", a->model, "fem (co-rotational FEM) or mass-spring")->check(CLI::IsMember({"fem", "mass-spring"}));
  sub->add_option("--tissue-N-per-mm3", a->tissue, "surrounding tissue support on the outer surface, N/mm per mm^2")
      ->check(CLI::Range(0.0, 1e3));
  sub->add_option("--preconditioner", a->preconditioner, "rest-cholesky (the rest matrix's factor) or block-jacobi")
      ->check(CLI::IsMember({"rest-cholesky", "block-jacobi"}));
  sub->add_option("--cg-tolerance", a->cg_tolerance, "CG's relative residual tolerance")->check(CLI::Range(1e-14, 0.5));
  sub->add_option("--cg-max", a->cg_max, "CG iterations per step at most")->check(CLI::Range(1, 100000));
  sub->add_option("--dt-s", a->dt_s, "step length, s")->check(CLI::Range(1e-6, 0.1));
  sub->add_option("--active-window-mm", a->window_mm,
                  "active set: windows of this radius around the loads step, the rest of the wall stays at rest (0: all of it)")
      ->check(CLI::Range(0.0, 1000.0));
  sub->add_flag("--json", a->json, "print JSON");
  sub->callback([a] {
    TubeMeshSpec spec;
    spec.inner_radius_mm = 3.0;
    spec.outer_radius_mm = 4.0;
    spec.radial = 2;
    spec.angular = 32;
    spec.axial = std::max(1, static_cast<int>(std::lround(a->tets / (6.0 * spec.radial * spec.angular))));
    spec.length_mm = 0.7 * spec.axial;
    WallModelOptions o;
    o.kind = a->model == "fem" ? WallModelKind::kFem : WallModelKind::kMassSpring;
    o.tissue_support_N_per_mm3 = a->tissue;
    o.cg_tolerance = a->cg_tolerance;
    o.cg_max_iterations = a->cg_max;
    o.dt_s = a->dt_s;
    o.preconditioner = a->preconditioner == "block-jacobi" ? WallPreconditioner::kBlockJacobi : WallPreconditioner::kRestCholesky;
    o.active_window_radius_mm = a->window_mm;
    const WallModel m = make_wall_model(make_tube_tet_mesh(spec), o);
    WallState s = init_wall_state(m);
    std::vector<Vector3d> centroids;
    for (const auto& t : m.lumen_triangles) centroids.push_back((m.rest_mm[t[0]] + m.rest_mm[t[1]] + m.rest_mm[t[2]]) / 3.0);
    // three contacts: each circles the lumen and slides along it, its load breathing
    std::mt19937 gen(8u);
    struct Contact {
      double phase, turn_hz, slide_hz, force_N;
    };
    std::vector<Contact> contacts;
    for (int c = 0; c < 3; ++c)
      contacts.push_back({2.0 * M_PI * (gen() % 1000) / 1000.0, 1.0 + (gen() % 100) / 50.0, 0.5 + (gen() % 100) / 100.0, 0.05});
    const double L = spec.length_mm, r = spec.inner_radius_mm;
    std::vector<std::pair<size_t, Vector3d>> loads(contacts.size());
    auto place = [&](int step) {
      const double t = step * m.dt_s;
      for (size_t c = 0; c < contacts.size(); ++c) {
        const Contact& k = contacts[c];
        const double th = k.phase + 2.0 * M_PI * k.turn_hz * t;
        const double z = 0.5 * L + 0.3 * L * std::sin(k.phase + 2.0 * M_PI * k.slide_hz * t);
        const Vector3d p(r * std::cos(th), r * std::sin(th), z);
        const double f = k.force_N * (0.75 + 0.25 * std::sin(2.0 * M_PI * 3.0 * t + k.phase));
        loads[c] = {nearest_triangle(m, centroids, p), Vector3d(std::cos(th), std::sin(th), 0.0) * f};
      }
    };
    const int warmup = 20;
    for (int k = 0; k < warmup; ++k) {
      place(k);
      for (const auto& [t, f] : loads) apply_wall_force(m, s, m.lumen_triangles[t], Vector3d::Constant(1.0 / 3.0), f);
      step_wall(m, s);
    }
    std::vector<double> ms;
    ms.reserve(static_cast<size_t>(a->steps));
    const long long cg0 = s.stats.cg_iterations_total, unconverged0 = s.stats.cg_unconverged_steps;
    double max_disp = 0.0, active_nodes = 0.0, active_windows = 0.0;
    for (int k = 0; k < a->steps; ++k) {
      place(warmup + k);
      const auto t0 = std::chrono::steady_clock::now();
      for (const auto& [t, f] : loads) apply_wall_force(m, s, m.lumen_triangles[t], Vector3d::Constant(1.0 / 3.0), f);
      step_wall(m, s);
      ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      max_disp = std::max(max_disp, s.stats.max_displacement_mm);
      active_nodes += s.stats.active_nodes;
      active_windows += s.stats.active_windows;
    }
    std::sort(ms.begin(), ms.end());
    const double median = ms[ms.size() / 2];
    json j = {{"rate_hz", 1000.0 / median},
              {"step_ms_median", median},
              {"step_ms_p99", ms[std::min(ms.size() - 1, ms.size() * 99 / 100)]},
              {"step_ms_max", ms.back()},
              {"tets", static_cast<long long>(6 * spec.radial * spec.angular * spec.axial)},
              {"nodes", m.nodes()},
              {"model", a->model},
              {"preconditioner", a->preconditioner},
              {"cg_iterations_per_step", double(s.stats.cg_iterations_total - cg0) / a->steps},
              {"cg_unconverged_steps", s.stats.cg_unconverged_steps - unconverged0},
              {"cg_relative_residual_last", s.stats.cg_relative_residual},
              {"inverted_element_steps", s.stats.inverted_element_steps},
              {"max_displacement_mm", max_disp},
              {"dt_s", m.dt_s},
              {"active_window_mm", a->window_mm},
              {"windows", m.windows.size()},
              {"active_nodes_per_step", active_nodes / a->steps},
              {"active_windows_per_step", active_windows / a->steps},
              {"steps", a->steps}};
    if (a->json)
      std::cout << j.dump(2) << "\n";
    else
      for (const auto& [key, v] : j.items()) std::cout << key << ": " << v << "\n";
  });
}

}  // namespace vasculab
