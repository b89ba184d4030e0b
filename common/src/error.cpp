#include "vasculab/common/error.h"

#include <cstdio>
#include <cstdlib>

namespace vasculab {

void demand_failed(const char* condition, const char* file, int line, const char* message) {
  std::fprintf(stderr, "vasculab: internal error: %s:%d: %s (%s)\n", file, line, message, condition);
  std::fflush(stderr);
  std::abort();
}

}  // namespace vasculab
