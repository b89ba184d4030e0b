#pragma once
// `vasculab journal FILE` and `vasculab bench journal` (cli_journal.cpp) and `vasculab results` (cli_results.cpp).
namespace CLI { class App; }
namespace vasculab {
/// Adds `journal FILE [--json]`: lists a session journal's records (counts and payload bytes per
/// type, the simulation time span) and where and why reading stopped; exits 1 on corruption.
void register_journal_command(CLI::App& app);
/// Adds `bench journal` to the `bench` group (made when absent): append's cost per record and the
/// flusher's write and fsync times at 1 kHz.
void register_journal_bench(CLI::App& app);
/// Adds `results [--trainee ID] [--scenario ID] [--db FILE] [--json]`: each trainee's sessions
/// from the results database and the trend (first, last and best score).
void register_results_command(CLI::App& app);
}  // namespace vasculab
