#include "vasculab/devices/cli.h"

#include <CLI/CLI.hpp>

namespace vasculab {

// no device commands yet: the drivers and mock/scripted/replay devices arrive with the haptics and devices issue (#9).
void register_devices_commands(CLI::App& /*app*/) {}

}  // namespace vasculab
