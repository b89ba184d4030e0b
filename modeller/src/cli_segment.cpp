#include "cli_common.h"

namespace vasculab::cli {

void register_segment_basic(CLI::App& /*segment_group*/) {}

}  // namespace vasculab::cli
