// `vasculab verify physics` (the verification scenes of verify_physics.h) and `vasculab bench
// catheter` (the step's speed on a stiff wire in a winding tube).
#include "vasculab/simulator/cli.h"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>

#include "vasculab/common/error.h"
#include "vasculab/modeller/bundle.h"
#include "vasculab/simulator/catheter.h"
#include "vasculab/simulator/verify_physics.h"
#include "vasculab/simulator/verify_wall.h"
#include "bench_scenes.h"
#include "cli_drr.h"
#include "cli_fluoro_demo.h"
#include "cli_wall.h"

namespace vasculab {

namespace {

using json = nlohmann::ordered_json;
using Eigen::Vector3d;

void print_result(const VerifyResult& r, bool as_json) {
  if (as_json) {
    json values = json::object();
    for (const auto& [k, v] : r.values) values[k] = v;
    std::cout << json{{"case", r.case_name}, {"values", values}, {"steps", r.steps}, {"settled", r.settled}}.dump(2) << "\n";
    return;
  }
  std::cout << "case " << r.case_name << " (" << r.steps << " steps, " << (r.settled ? "at rest" : "NOT at rest") << ")\n";
  for (const auto& [k, v] : r.values) std::cout << "  " << k << ": " << v << "\n";
}

void register_verify(CLI::App& app) {
  CLI::App* verify = app.add_subcommand("verify", "Verification runs of the simulator against analytic answers.");
  verify->require_subcommand(1);
  struct Args {
    std::string name;
    bool json = false;
    double length_mm = NAN, ei = NAN, gj = NAN, tip_force_N = NAN, torque_Nmm = NAN, bend_deg = NAN, bend_radius_mm = NAN,
           mu = NAN, back_tension_N = NAN, angle_deg = NAN, tube_radius_mm = NAN, catheter_ei = NAN, wire_ei = NAN,
           curve_length_mm = NAN, catheter_depth_mm = NAN, wire_beyond_mm = NAN, width_mm = NAN, youngs_kPa = NAN,
           poisson = NAN, inner_radius_mm = NAN, outer_radius_mm = NAN, pressure_kPa = NAN;
    int elements = 0, resolution = 0;
    std::string shape;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = verify->add_subcommand(
      "physics",
      "Build one scene from the parameters, run the real instrument step to rest and print what it measured (lengths mm, "
      "forces N, torques N mm, stiffnesses N mm^2). Cases and their parameters: cantilever (--length-mm --ei "
      "--tip-force-N [--elements]: tip_deflection_mm, tip_x_mm, tip_y_mm; clamped along x, dead load along y); torsion "
      "(--length-mm --gj --torque-Nmm [--elements]: twist_rad); capstan (--bend-deg --bend-radius-mm --mu "
      "--back-tension-N [--tube-radius-mm]: pull_force_N while pulled back through a rigid curved tube); tip-rest "
      "(--shape angled --angle-deg --length-mm: tip_angle_deg); coaxial-straighten (--catheter-ei --wire-ei --angle-deg "
      "--curve-length-mm [--catheter-depth-mm --wire-beyond-mm]: tip_angle_before_deg and "
      "tip_angle_after_deg of a curved catheter before and after a straight wire is advanced through its curve). The "
      "deformable wall's (co-rotational FEM on tetrahedra, solved by the wall's own solver; simulator/WALL.md): patch-test "
      "(max_error_mm, relative_error of a block under a uniform strain); fem-cantilever (--length-mm --width-mm "
      "--youngs-kPa --tip-force-N [--resolution --poisson]: tip_deflection_mm, euler_bernoulli_mm); lame-cylinder "
      "(--inner-radius-mm --outer-radius-mm --youngs-kPa --poisson --pressure-kPa: inner_displacement_mm, lame_mm, plane "
      "strain); rigid-rotation ([--angle-deg]: relative_force, drift_mm). Unset parameters take the case's defaults.");
  sub->add_option("--case", a->name,
                  "cantilever, torsion, capstan, tip-rest, coaxial-straighten, patch-test, fem-cantilever, lame-cylinder or "
                  "rigid-rotation")
      ->required();
  sub->add_option("--length-mm", a->length_mm, "rod length (cantilever, torsion) or bend length (tip-rest), mm");
  sub->add_option("--ei", a->ei, "bending stiffness, N mm^2 (cantilever)");
  sub->add_option("--gj", a->gj, "torsional stiffness, N mm^2 (torsion)");
  sub->add_option("--tip-force-N", a->tip_force_N, "dead tip load, N (cantilever)");
  sub->add_option("--torque-Nmm", a->torque_Nmm, "dead tip torque, N mm (torsion)");
  sub->add_option("--elements", a->elements, "elements along the rod (cantilever, torsion; default one per mm)");
  sub->add_option("--bend-deg", a->bend_deg, "bend angle, degrees (capstan)");
  sub->add_option("--bend-radius-mm", a->bend_radius_mm, "bend radius, mm (capstan)");
  sub->add_option("--mu", a->mu, "friction coefficient, static = kinetic (capstan)");
  sub->add_option("--back-tension-N", a->back_tension_N, "dead tension on the rod's tip, N (capstan)");
  sub->add_option("--tube-radius-mm", a->tube_radius_mm, "tube radius, mm (capstan)");
  sub->add_option("--shape", a->shape, "rest shape: angled (tip-rest)");
  sub->add_option("--angle-deg", a->angle_deg, "tip angle, degrees (tip-rest), or the catheter curve's turning angle (coaxial-straighten)");
  sub->add_option("--catheter-ei", a->catheter_ei, "the catheter's bending stiffness, N mm^2 (coaxial-straighten)");
  sub->add_option("--wire-ei", a->wire_ei, "the wire's bending stiffness, N mm^2 (coaxial-straighten)");
  sub->add_option("--curve-length-mm", a->curve_length_mm, "length of the catheter's distal curve, mm (coaxial-straighten)");
  sub->add_option("--catheter-depth-mm", a->catheter_depth_mm, "catheter inserted, mm (coaxial-straighten)");
  sub->add_option("--wire-beyond-mm", a->wire_beyond_mm, "how far the wire ends past the catheter's tip, mm (coaxial-straighten)");
  sub->add_option("--width-mm", a->width_mm, "beam width and height, mm (fem-cantilever)");
  sub->add_option("--youngs-kPa", a->youngs_kPa, "Young's modulus, kPa (fem-cantilever, lame-cylinder)");
  sub->add_option("--poisson", a->poisson, "Poisson's ratio (fem-cantilever, lame-cylinder)");
  sub->add_option("--resolution", a->resolution, "elements across the beam's section (fem-cantilever)");
  sub->add_option("--inner-radius-mm", a->inner_radius_mm, "tube inner radius, mm (lame-cylinder)");
  sub->add_option("--outer-radius-mm", a->outer_radius_mm, "tube outer radius, mm (lame-cylinder)");
  sub->add_option("--pressure-kPa", a->pressure_kPa, "internal pressure, kPa (lame-cylinder)");
  sub->add_flag("--json", a->json, "print JSON");
  sub->callback([a, sub] {
    static const std::map<std::string, std::set<std::string>> allowed = {
        {"cantilever", {"--length-mm", "--ei", "--tip-force-N", "--elements"}},
        {"torsion", {"--length-mm", "--gj", "--torque-Nmm", "--elements"}},
        {"capstan", {"--bend-deg", "--bend-radius-mm", "--mu", "--back-tension-N", "--tube-radius-mm"}},
        {"tip-rest", {"--shape", "--angle-deg", "--length-mm"}},
        {"coaxial-straighten", {"--catheter-ei", "--wire-ei", "--angle-deg", "--curve-length-mm", "--catheter-depth-mm",
                                "--wire-beyond-mm"}},
        {"patch-test", {}},
        {"fem-cantilever", {"--length-mm", "--width-mm", "--youngs-kPa", "--poisson", "--tip-force-N", "--resolution"}},
        {"lame-cylinder", {"--inner-radius-mm", "--outer-radius-mm", "--youngs-kPa", "--poisson", "--pressure-kPa"}},
        {"rigid-rotation", {"--angle-deg"}}};
    const auto it = allowed.find(a->name);
    if (it == allowed.end())
      throw InputError("--case", "\"" + a->name +
                                     "\" is not a case: accepted cantilever, torsion, capstan, tip-rest, coaxial-straighten, "
                                     "patch-test, fem-cantilever, lame-cylinder, rigid-rotation");
    for (const CLI::Option* o : sub->get_options()) {
      const std::string name = o->get_name();
      if (o->count() == 0 || name == "--case" || name == "--json" || name == "--help") continue;
      if (!it->second.count(name)) throw InputError(name, "does not apply to --case " + a->name);
    }
    auto set = [](double& field, double v) {
      if (!std::isnan(v)) field = v;
    };
    VerifyResult r;
    if (a->name == "cantilever") {
      CantileverCase c;
      set(c.length_mm, a->length_mm);
      set(c.ei_Nmm2, a->ei);
      set(c.tip_force_N, a->tip_force_N);
      c.elements = a->elements;
      r = verify_cantilever(c);
    } else if (a->name == "torsion") {
      TorsionCase c;
      set(c.length_mm, a->length_mm);
      set(c.gj_Nmm2, a->gj);
      set(c.torque_Nmm, a->torque_Nmm);
      c.elements = a->elements;
      r = verify_torsion(c);
    } else if (a->name == "capstan") {
      CapstanCase c;
      set(c.bend_deg, a->bend_deg);
      set(c.bend_radius_mm, a->bend_radius_mm);
      set(c.mu, a->mu);
      set(c.back_tension_N, a->back_tension_N);
      set(c.tube_radius_mm, a->tube_radius_mm);
      r = verify_capstan(c);
    } else if (a->name == "patch-test") {
      r = verify_patch_test(PatchTestCase{});
    } else if (a->name == "fem-cantilever") {
      FemCantileverCase c;
      set(c.length_mm, a->length_mm);
      set(c.width_mm, a->width_mm);
      set(c.youngs_kPa, a->youngs_kPa);
      set(c.poisson, a->poisson);
      set(c.tip_force_N, a->tip_force_N);
      if (a->resolution != 0) c.resolution = a->resolution;
      r = verify_fem_cantilever(c);
    } else if (a->name == "lame-cylinder") {
      LameCase c;
      set(c.inner_radius_mm, a->inner_radius_mm);
      set(c.outer_radius_mm, a->outer_radius_mm);
      set(c.youngs_kPa, a->youngs_kPa);
      set(c.poisson, a->poisson);
      set(c.pressure_kPa, a->pressure_kPa);
      r = verify_lame_cylinder(c);
    } else if (a->name == "rigid-rotation") {
      RigidRotationCase c;
      set(c.angle_deg, a->angle_deg);
      r = verify_rigid_rotation(c);
    } else if (a->name == "coaxial-straighten") {
      CoaxialStraightenCase c;
      set(c.catheter_ei_Nmm2, a->catheter_ei);
      set(c.wire_ei_Nmm2, a->wire_ei);
      set(c.angle_deg, a->angle_deg);
      set(c.curve_length_mm, a->curve_length_mm);
      set(c.catheter_depth_mm, a->catheter_depth_mm);
      set(c.wire_beyond_mm, a->wire_beyond_mm);
      r = verify_coaxial_straighten(c);
    } else {
      TipRestCase c;
      if (!a->shape.empty()) c.shape = a->shape;
      set(c.angle_deg, a->angle_deg);
      set(c.length_mm, a->length_mm);
      r = verify_tip_rest(c);
    }
    print_result(r, a->json);
  });
}

// ---- bench catheter ------------------------------------------------------------------------------

void register_bench(CLI::App& app) {
  CLI::App* bench = app.add_subcommand("bench", "Speed measurements of the real-time parts.");
  bench->require_subcommand(1);
  register_wall_bench(*bench);
  register_coupled_bench(*bench);
  register_drr_bench(*bench);
  struct Args {
    int nodes = 256, steps = 2000, iterations = 4;
    int triangles = 50000;
    double tolerance_N = SolverOptions{}.force_tolerance_N;
    bool coaxial = false, json = false, fresh_hessians = false, sdf_only = false;
    std::string instrument;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = bench->add_subcommand(
      "catheter",
      "Time the instrument step (one core, 1 ms steps) for a guidewire of --nodes nodes (1 mm elements) pushed and "
      "twisted inside a winding tube whose surface has at least --triangles triangles, pressing on its wall (contact "
      "from that surface where points are near the wall, --sdf-only from the signed-distance image alone); with "
      "--coaxial the wire runs inside a 5F catheter of as many nodes, both pushed and pulled, the wire leading by 20 mm "
      "and sliding in the catheter. Prints step_ms_median, step_ms_p99, nodes and contacts per step.");
  sub->add_option("--nodes", a->nodes, "nodes per instrument (1 mm apart)")->check(CLI::Range(16, 4000));
  sub->add_option("--triangles", a->triangles, "lower bound on the lumen surface's triangles")->check(CLI::Range(1000, 2000000));
  sub->add_option("--steps", a->steps, "timed steps")->check(CLI::Range(10, 1000000));
  sub->add_option("--newton", a->iterations, "Newton iterations per step at most")->check(CLI::Range(1, 100));
  sub->add_option("--tolerance-N", a->tolerance_N, "Newton's force tolerance (N)")->check(CLI::Range(1e-9, 1.0));
  sub->add_flag("--fresh-hessians", a->fresh_hessians,
                "assemble the elastic Hessian at every Newton iteration (SolverOptions::reuse_elastic_hessian off)");
  sub->add_flag("--sdf-only", a->sdf_only, "wall contact from the signed-distance image alone, not the surface mesh");
  sub->add_flag("--coaxial", a->coaxial, "a guidewire inside a catheter, --nodes each");
  sub->add_flag("--json", a->json, "print JSON");
  sub->callback([a] {
    size_t tris = 0;
    const VesselModel vessel = bench_tube(a->nodes, a->triangles, a->sdf_only, tris);
    InstrumentModel model = bench_instruments(a->nodes, a->coaxial);
    model.solver.max_newton_iterations = a->iterations;
    model.solver.force_tolerance_N = a->tolerance_N;
    model.solver.reuse_elastic_hessian = !a->fresh_hessians;
    Inputs in;
    SimState st = bench_start(model, a->nodes, a->coaxial, in);
    // settle, then time: push and pull at up to 20 mm/s, roll the wire at up to 3 rad/s; the
    // catheter moves with the wire, the wire slides in it by up to 5 mm/s more
    for (int s = 0; s < 100; ++s) step(model, vessel, in, st);
    std::vector<double> ms;
    ms.reserve(a->steps);
    double contacts = 0.0, coaxial_contacts = 0.0, nodes = 0.0, iterations = 0.0, residual = 0.0;
    std::vector<int> by_iterations(static_cast<size_t>(a->iterations) + 1, 0);
    for (int s = 0; s < a->steps; ++s) {
      bench_inputs(s, a->coaxial, in);
      const auto t0 = std::chrono::steady_clock::now();
      step(model, vessel, in, st);
      ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      contacts += st.stats.contacts;
      coaxial_contacts += st.stats.coaxial_contacts;
      for (const RodState& rs : st.rods) nodes += rs.n - 2;
      iterations += st.stats.newton_iterations;
      ++by_iterations[static_cast<size_t>(std::clamp(st.stats.newton_iterations, 0, a->iterations))];
      residual = std::max(residual, st.stats.residual_N);
    }
    std::sort(ms.begin(), ms.end());
    const double median = ms[ms.size() / 2], p99 = ms[std::min(ms.size() - 1, ms.size() * 99 / 100)];
    json j = {{"step_ms_median", median},
              {"step_ms_p90", ms[ms.size() * 9 / 10]},
              {"step_ms_p99", p99},
              {"step_ms_max", ms.back()},
              {"nodes", nodes / a->steps},
              {"contacts_per_step", contacts / a->steps},
              {"coaxial_contacts_per_step", coaxial_contacts / a->steps},
              {"newton_iterations_per_step", iterations / a->steps},
              {"steps_by_newton_iterations", by_iterations},
              {"largest_residual_N", residual},
              {"unconverged_steps", st.stats.unconverged_steps},
              {"solver_failures", st.stats.solver_failures},
              {"surface_triangles", tris},
              {"contact_from", a->sdf_only ? "sdf" : "surface"},
              {"instruments", model.rods.size()},
              {"steps", a->steps}};
    if (a->json)
      std::cout << j.dump(2) << "\n";
    else
      for (const auto& [key, v] : j.items()) std::cout << key << ": " << v << "\n";
  });
}

}  // namespace

void register_simulator_commands(CLI::App& app) {
  register_verify(app);
  register_bench(app);
  register_drr_command(app);
  register_fluoro_demo_command(app);
}

}  // namespace vasculab
