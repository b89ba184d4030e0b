#pragma once
namespace CLI { class App; }
namespace vasculab {
/// `vasculab run`, `vasculab replay` and `vasculab report` (cli_run.cpp).
void register_session_commands(CLI::App& app);
}  // namespace vasculab
