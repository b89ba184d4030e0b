#pragma once
namespace CLI { class App; }
namespace vasculab {
/// Adds the simulator module's subcommands to the `vasculab` program.
void register_simulator_commands(CLI::App& app);
}  // namespace vasculab
