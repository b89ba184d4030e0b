// `vasculab bench coupled`: the coaxial pair of `bench catheter --coaxial` in the winding tube,
// with a deformable wall (co-rotational FEM) around the distal part of the tube, timed against
// the same scene with a rigid wall in the same run.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <vector>

#include "bench_scenes.h"
#include "cli_wall.h"
#include "vasculab/simulator/verify_wall.h"
#include "vasculab/simulator/wall_contact.h"

namespace vasculab {

namespace {

using json = nlohmann::ordered_json;
using Eigen::Vector3d;

constexpr double kSofaStepsPerS = 113.7;  // SOFA's deformable 3-instrument scene, as published

// a tube wall (r 3..4 mm, 32 x 2 cells around and across) of about `tets` tetrahedra over
// `length_mm` of the bench tube's axis from x0, each cross-section in the axis's normal plane
TetMesh winding_wall(double x0, double length_mm, int tets) {
  TubeMeshSpec spec;
  spec.inner_radius_mm = kBenchRadiusMm;
  spec.outer_radius_mm = kBenchRadiusMm + 1.0;
  spec.length_mm = length_mm;
  spec.axial = std::max(2, static_cast<int>(std::lround(tets / double(spec.angular * spec.radial * 6))));
  TetMesh mesh = make_tube_tet_mesh(spec);
  for (Vec3& v : mesh.vertices_mm) {
    const double x = x0 + v.z();
    const Vector3d t = bench_tangent(x), n(-t.y(), t.x(), 0.0), b(0.0, 0.0, 1.0);
    const Vector3d p = bench_axis_mm(x) + v.x() * n + v.y() * b;
    v = Vec3(p.x(), p.y(), p.z());
  }
  return mesh;
}

int wall_contacts(const SimState& st) {
  int c = 0;
  for (const RodState& rs : st.rods)
    for (int sl = 0; sl < 2 * (rs.n - 2); ++sl) c += rs.slots[sl].active && rs.slots[sl].wall_triangle >= 0 && rs.slots[sl].normal_force_N > 0.0;
  return c;
}

struct Timing {
  double median = 0, p99 = 0, mean = 0;
};
Timing summarise(std::vector<double> ms) {
  Timing t;
  for (double v : ms) t.mean += v / ms.size();
  std::sort(ms.begin(), ms.end());
  t.median = ms[ms.size() / 2];
  t.p99 = ms[std::min(ms.size() - 1, ms.size() * 99 / 100)];
  return t;
}

}  // namespace

void register_coupled_bench(CLI::App& bench) {
  struct Args {
    int nodes = 256, steps = 2000, tets = 10000, every = 1;
    double length_mm = 40.0, tissue = 0.05, window_mm = 0.0;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = bench.add_subcommand(
      "coupled",
      "Time the coupled scene (one core): the coaxial pair of `bench catheter --coaxial` (a 0.035\" wire inside a 5F "
      "catheter, --nodes each, pushed, pulled and rolled in the winding tube) with a deformable wall (co-rotational FEM, "
      "E 0.7 MPa, 1 mm thick, openings held, in tissue of --tissue-N-per-mm3) of about --tets tetrahedra over the distal "
      "--length-mm of the tube, stepping every --wall-every instrument steps (with --active-window-mm only the windows near "
      "the contacts); and the same scene with a rigid wall, in the same run. Prints step_ms_median, "
      "step_ms_p99, steps_per_s, the rigid scene's figures and ratio_to_sofa: steps_per_s over SOFA's published 113.7 "
      "steps/s for its deformable 3-instrument scene (measured on another machine).");
  sub->add_option("--nodes", a->nodes, "nodes per instrument (1 mm apart)")->check(CLI::Range(32, 2000));
  sub->add_option("--tets", a->tets, "wall tetrahedra, about (a multiple of 384)")->check(CLI::Range(768, 400000));
  sub->add_option("--length-mm", a->length_mm, "length of the tube the wall covers, from 10 mm beyond the wire's tip")
      ->check(CLI::Range(10.0, 200.0));
  sub->add_option("--wall-every", a->every, "instrument steps per wall step (the wall at 1 kHz / K)")->check(CLI::Range(1, 20));
  sub->add_option("--steps", a->steps, "timed steps")->check(CLI::Range(10, 1000000));
  sub->add_option("--tissue-N-per-mm3", a->tissue,
                  "the surrounding tissue's support on the wall's outer surface, N/mm per mm^2 (a scene choice; without it a "
                  "long tube held only at its ends bends away as a whole)")
      ->check(CLI::Range(0.0, 1e3));
  sub->add_option("--active-window-mm", a->window_mm, "active set: windows of this radius near the contacts step (0: all the wall)")
      ->check(CLI::Range(0.0, 1000.0));
  sub->add_flag("--json", a->json, "print JSON");
  sub->callback([a] {
    size_t tris = 0;
    const VesselModel vessel = bench_tube(a->nodes, 50000, false, tris);
    const InstrumentModel model = bench_instruments(a->nodes, true);
    Inputs in;
    SimState st = bench_start(model, a->nodes, true, in);
    for (int s = 0; s < 100; ++s) step(model, vessel, in, st);  // settle in the rigid tube
    // the wall: over the tube's distal part, from 10 mm beyond the wire's tip back
    const double x_end = std::min(st.rods[bench_wire(true)].tip_mm.x() + 10.0, a->nodes + 55.0);
    WallModelOptions wo;
    wo.dt_s = a->every * model.solver.dt_s;
    wo.tissue_support_N_per_mm3 = a->tissue;
    wo.active_window_radius_mm = a->window_mm;
    const WallModel wall = make_wall_model(winding_wall(x_end - a->length_mm, a->length_mm, a->tets), wo);
    WallContactOptions co;
    co.instrument_steps_per_wall_step = a->every;
    const WallContactModel contact = make_wall_contact_model(wall, co);
    check_wall_contact(model, contact);
    WallContactState ws = init_wall_contact_state(contact);
    // the same steps, rigid then coupled, each from the settled state
    const SimState start = st;
    std::vector<double> rigid_ms, coupled_ms;
    rigid_ms.reserve(a->steps);
    coupled_ms.reserve(a->steps);
    for (int s = 0; s < a->steps; ++s) {
      bench_inputs(s, true, in);
      const auto t0 = std::chrono::steady_clock::now();
      step(model, vessel, in, st);
      rigid_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
    st = start;
    double contacts = 0.0, largest_displacement = 0.0, largest_pressure = 0.0, active_nodes = 0.0;
    int64_t wall_steps = 0;
    for (int s = 0; s < a->steps; ++s) {
      bench_inputs(s, true, in);
      const int64_t before = ws.wall.stats.steps;
      const auto t0 = std::chrono::steady_clock::now();
      step(model, vessel, in, st, contact, ws);
      coupled_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      contacts += wall_contacts(st);
      wall_steps += ws.wall.stats.steps - before;
      largest_displacement = std::max(largest_displacement, ws.wall.stats.max_displacement_mm);
      largest_pressure = std::max(largest_pressure, ws.wall.stats.max_contact_pressure_N_per_mm2);
      active_nodes += ws.wall.stats.active_nodes;
    }
    const Timing r = summarise(rigid_ms), c = summarise(coupled_ms);
    json j = {{"step_ms_median", c.median},
              {"step_ms_p99", c.p99},
              {"steps_per_s", 1000.0 / c.mean},
              {"rigid_step_ms_median", r.median},
              {"rigid_step_ms_p99", r.p99},
              {"rigid_steps_per_s", 1000.0 / r.mean},
              {"ratio_to_sofa", 1000.0 / c.mean / kSofaStepsPerS},
              {"sofa_steps_per_s", kSofaStepsPerS},
              {"sofa_note", "SOFA BeamAdapter's deformable 3-instrument scene, published figure, another machine"},
              {"real_time_at_1kHz", c.mean < 1.0},
              {"wall_tets", wall.tets.size()},
              {"wall_nodes", wall.nodes()},
              {"wall_ms_per_wall_step", wall_steps > 0 ? (c.mean - r.mean) * a->steps / wall_steps : 0.0},
              {"tissue_N_per_mm3", a->tissue},
              {"active_window_mm", a->window_mm},
              {"wall_active_nodes_per_step", active_nodes / a->steps},
              {"wall_steps", wall_steps},
              {"wall_contacts_per_step", contacts / a->steps},
              {"max_wall_displacement_mm", largest_displacement},
              {"max_contact_pressure_N_per_mm2", largest_pressure},
              {"wall_cg_iterations_per_step", wall_steps > 0 ? double(ws.wall.stats.cg_iterations_total) / wall_steps : 0.0},
              {"contact_compliance_mm_per_N", contact.compliance_mm_per_N},
              {"unconverged_steps", st.stats.unconverged_steps},
              {"solver_failures", st.stats.solver_failures},
              {"surface_triangles", tris},
              {"nodes_per_instrument", a->nodes},
              {"steps", a->steps}};
    if (a->json)
      std::cout << j.dump(2) << "\n";
    else
      for (const auto& [key, v] : j.items()) std::cout << key << ": " << v << "\n";
  });
}

}  // namespace vasculab
