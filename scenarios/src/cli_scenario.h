#pragma once
// internal: the `vasculab scenario ...` command group (new, validate, show, pack).
namespace CLI { class App; }
namespace vasculab {
/// Adds `scenario` and its subcommands to `app`.
void register_scenario_commands(CLI::App& app);
}  // namespace vasculab
