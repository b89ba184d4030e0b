// The lexer shared by the thesis's text formats (text_records.h).
#include "text_records.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>

#include "vasculab/common/error.h"

namespace vasculab::text {

void Reader::fail(int line, const std::string& detail) const {
  throw InputError(source + ":" + std::to_string(line), detail);
}

const Record& Reader::take(const std::string& expected) {
  if (done()) fail(last_line, "the file ends early; expected " + expected);
  return records[next++];
}

Reader tokenize(const std::string& text, const std::string& source) {
  Reader r;
  r.source = source;
  std::istringstream in(text);
  std::string raw;
  int n = 0;
  while (std::getline(in, raw)) {
    ++n;
    const size_t hash = raw.find('#');
    if (hash != std::string::npos) raw.resize(hash);
    Record rec;
    rec.line = n;
    std::string tok;
    for (char c : raw) {
      if (c == ' ' || c == '\t' || c == ',' || c == '\r' || c == '\f' || c == '\v') {
        if (!tok.empty()) rec.tokens.push_back(std::move(tok)), tok.clear();
      } else {
        tok += c;
      }
    }
    if (!tok.empty()) rec.tokens.push_back(std::move(tok));
    if (!rec.tokens.empty()) r.records.push_back(std::move(rec));
  }
  r.last_line = std::max(n, 1);
  return r;
}

double number(const Reader& r, const Record& rec, const std::string& tok, const char* what) {
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(tok.c_str(), &end);
  if (end == tok.c_str() || *end != '\0' || !std::isfinite(v) || errno == ERANGE)
    r.fail(rec.line, "'" + tok + "' is not a finite number (" + what + ")");
  return v;
}

int64_t whole(const Reader& r, const Record& rec, const std::string& tok, const char* what, int64_t min, int64_t max) {
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(tok.c_str(), &end, 10);
  if (end == tok.c_str() || *end != '\0' || errno == ERANGE || v < min || v > max)
    r.fail(rec.line, "'" + tok + "' is not a whole number >= " + std::to_string(min) + " (" + what + ")");
  return v;
}

std::string fmt(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

}  // namespace vasculab::text
