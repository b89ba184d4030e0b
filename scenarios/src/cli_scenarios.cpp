#include "vasculab/scenarios/cli.h"

#include <CLI/CLI.hpp>

#include "cli_journal.h"

namespace vasculab {

// authoring, sessions and scoring arrive with issue #11; the journal and results commands are here
void register_scenarios_commands(CLI::App& app) {
  register_journal_command(app);
  register_journal_bench(app);
  register_results_command(app);
}

}  // namespace vasculab
