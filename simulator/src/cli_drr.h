#pragma once
// `vasculab drr` (one DRR of a CT) and `vasculab bench drr` (its speed against plastimatch and on
// a moving C-arm), cli_drr.cpp.
namespace CLI { class App; }
namespace vasculab {
/// Adds the `drr` command to the `vasculab` program `app`.
void register_drr_command(CLI::App& app);
/// Adds the `drr` subcommand to the `bench` command group `bench`.
void register_drr_bench(CLI::App& bench);
}  // namespace vasculab
