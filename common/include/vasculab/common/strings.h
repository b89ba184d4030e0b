#pragma once
#include <algorithm>
#include <cstddef>
#include <cstdio>
#include <string>
#include <vector>

namespace vasculab {

/// `v` with `digits` significant digits, as printf's %g writes it ("0.004", "1e-09"): the number
/// format of error messages.
inline std::string format_number(double v, int digits = 6) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*g", digits, v);
  return b;
}

/// Joins `parts` with `sep` between them: {"a","b"} gives "a, b" by default.
inline std::string join(const std::vector<std::string>& parts, const std::string& sep = ", ") {
  std::string out;
  for (size_t i = 0; i < parts.size(); ++i) out += (i ? sep : "") + parts[i];
  return out;
}

/// Levenshtein distance between `a` and `b`: the fewest one-character insertions, deletions and
/// substitutions turning one into the other. O(|a| |b|) time, O(|b|) memory.
inline size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diag = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

/// The candidate nearest to `given` by edit_distance (the first of equals), "" when there is none;
/// `distance` (when not null) receives its distance. For "did you mean" messages.
inline std::string closest_name(const std::string& given, const std::vector<std::string>& candidates,
                                size_t* distance = nullptr) {
  std::string best;
  size_t best_d = std::string::npos;
  for (const auto& c : candidates)
    if (const size_t d = edit_distance(given, c); d < best_d) best_d = d, best = c;
  if (distance) *distance = best_d;
  return best;
}

}  // namespace vasculab
