#include "vasculab/simulator/cli.h"

#include <CLI/CLI.hpp>

namespace vasculab {

// no simulator commands yet: the rod physics arrives with issue #7.
void register_simulator_commands(CLI::App& /*app*/) {}

}  // namespace vasculab
