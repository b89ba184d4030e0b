#include "cli_common.h"

namespace vasculab::cli {

void register_image_commands(CLI::App& /*image_group*/) {}

}  // namespace vasculab::cli

namespace vasculab::cli {
void register_compare_command(CLI::App& /*app*/) {}
}  // namespace vasculab::cli
