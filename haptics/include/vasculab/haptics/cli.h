#pragma once
namespace CLI { class App; }
namespace vasculab {
/// Adds the haptics module's subcommands to the `vasculab` program.
void register_haptics_commands(CLI::App& app);
}  // namespace vasculab
