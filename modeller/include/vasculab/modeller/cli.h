#pragma once
namespace CLI { class App; }
namespace vasculab {
/// Adds the modeller's subcommands (info, convert, phantom, ...) to the `vasculab` program.
void register_modeller_commands(CLI::App& app);
}  // namespace vasculab
