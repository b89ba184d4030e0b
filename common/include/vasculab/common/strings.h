#pragma once
#include <string>
#include <vector>

namespace vasculab {

/// Joins `parts` with `sep` between them: {"a","b"} gives "a, b" by default.
inline std::string join(const std::vector<std::string>& parts, const std::string& sep = ", ") {
  std::string out;
  for (size_t i = 0; i < parts.size(); ++i) out += (i ? sep : "") + parts[i];
  return out;
}

}  // namespace vasculab
