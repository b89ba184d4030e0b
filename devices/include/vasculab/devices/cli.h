#pragma once
namespace CLI { class App; }
namespace vasculab {
/// Adds the devices module's subcommands to the `vasculab` program.
void register_devices_commands(CLI::App& app);
}  // namespace vasculab
