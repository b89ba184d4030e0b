#include "vasculab/scenarios/cli.h"

#include <CLI/CLI.hpp>

namespace vasculab {

// no scenario commands yet: authoring, sessions and scoring arrive with issue #11.
void register_scenarios_commands(CLI::App& /*app*/) {}

}  // namespace vasculab
