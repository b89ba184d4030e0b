#include "vasculab/haptics/cli.h"

#include <CLI/CLI.hpp>

namespace vasculab {

// no haptics commands yet: the 1 kHz loop and its safety chain arrive with issue #9.
void register_haptics_commands(CLI::App& /*app*/) {}

}  // namespace vasculab
