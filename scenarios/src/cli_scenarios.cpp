#include "vasculab/scenarios/cli.h"

#include <CLI/CLI.hpp>

#include "cli_journal.h"
#include "cli_run.h"
#include "cli_scenario.h"

namespace vasculab {

// the scenario files (`scenario new|validate|show|pack`), the journal and results commands, and sessions (`run`, `replay`, `report`)
void register_scenarios_commands(CLI::App& app) {
  register_scenario_commands(app);
  register_journal_command(app);
  register_journal_bench(app);
  register_results_command(app);
  register_session_commands(app);
}

}  // namespace vasculab
