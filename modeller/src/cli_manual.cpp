#include "cli_common.h"

namespace vasculab::cli {

void register_segment_manual(CLI::App& /*segment_group*/) {}

}  // namespace vasculab::cli

namespace vasculab::cli {
void register_edit_commands(CLI::App& /*edit_group*/) {}
}  // namespace vasculab::cli
