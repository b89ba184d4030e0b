#pragma once
// The `vasculab` program: assembles every module's subcommands and maps errors to exit codes
// (0 success, 2 bad input or usage, 1 runtime failure).
namespace vasculab {
/// Runs the command line; returns the exit status. Never throws.
int run_cli(int argc, char** argv);
}  // namespace vasculab
