#pragma once
// `vasculab bench wall` (the deformable wall's step speed, cli_wall.cpp) and `vasculab bench
// coupled` (the instruments on the deformable wall, cli_coupled.cpp).
namespace CLI { class App; }
namespace vasculab {
/// Adds the `wall` subcommand to the `bench` command group `bench`: it times step_wall on a
/// structured tube wall of about --tets tetrahedra with moving contact loads and prints rate_hz,
/// step_ms_median, step_ms_p99, tets, nodes and cg_iterations_per_step (JSON with --json).
void register_wall_bench(CLI::App& bench);
/// Adds the `coupled` subcommand: the coaxial pair on a deformable wall, against a rigid one.
void register_coupled_bench(CLI::App& bench);
}  // namespace vasculab
