#include "cli_common.h"

namespace vasculab::cli {

void register_segment_vesselness(CLI::App& /*segment_group*/) {}

}  // namespace vasculab::cli
