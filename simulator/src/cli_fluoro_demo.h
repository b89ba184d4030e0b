#pragma once
namespace CLI { class App; }
namespace vasculab {
/// `vasculab fluoro-demo` (cli_fluoro_demo.cpp).
void register_fluoro_demo_command(CLI::App& app);
}  // namespace vasculab
