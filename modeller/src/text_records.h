#pragma once
// internal: the lexer shared by the thesis's text formats (POINTS, LINES, SPLINES, SEEDS in
// thesis_formats.cpp, SKELETON in centreline_io.cpp). Rules in modeller/FORMATS.md: '#' comments,
// runs of spaces, tabs and commas separate fields, blank lines are not records. Errors are
// InputError("FILE:LINE", ...).
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace vasculab::text {

/// A meaningful line: its 1-based number and its tokens (comments and separators removed).
struct Record {
  int line = 0;
  std::vector<std::string> tokens;
};

/// The records of one file, read in order.
struct Reader {
  std::string source;
  std::vector<Record> records;
  size_t next = 0;
  int last_line = 0;  ///< number of the file's last line (for "file ends" errors)

  [[noreturn]] void fail(int line, const std::string& detail) const;
  bool done() const { return next >= records.size(); }
  /// The next record; "the file ends early; expected `expected`" at the last line otherwise.
  const Record& take(const std::string& expected);
};

/// Splits `text` into records; `source` names the file in errors.
Reader tokenize(const std::string& text, const std::string& source);
/// A finite C-locale number; fails naming the token and `what` otherwise.
double number(const Reader& r, const Record& rec, const std::string& tok, const char* what);
/// A whole number in digits within [min, max]; fails naming the token and `what` otherwise.
int64_t whole(const Reader& r, const Record& rec, const std::string& tok, const char* what, int64_t min,
              int64_t max = std::numeric_limits<int64_t>::max());
/// %.17g: the shortest text that reads back as the same double.
std::string fmt(double v);

}  // namespace vasculab::text
