#pragma once
namespace CLI { class App; }
namespace vasculab {
/// Adds the scenarios module's subcommands to the `vasculab` program.
void register_scenarios_commands(CLI::App& app);
}  // namespace vasculab
