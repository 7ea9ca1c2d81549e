#include "core/io/text_lines.hpp"

#include <charconv>
#include <cmath>

#include "core/common/files.hpp"

namespace segmap::io {

Result<std::vector<double>> parse_numbers(const std::string& text) {
  std::vector<double> values;
  const char* b = text.data();
  const char* e = b + text.size();
  while (b < e) {
    while (b < e && (*b == ' ' || *b == '\t' || *b == '\r' || *b == ',')) ++b;
    if (b == e) break;
    const char* t = b;
    while (t < e && *t != ' ' && *t != '\t' && *t != '\r' && *t != ',') ++t;
    double v = 0;
    auto [p, ec] = std::from_chars(b, t, v);
    if (ec != std::errc() || p != t) return Error{"'" + std::string(b, t) + "' is not a number"};
    if (!std::isfinite(v)) return Error{"non-finite value '" + std::string(b, t) + "'"};
    values.push_back(v);
    b = t;
  }
  return values;
}

Result<std::vector<NumberLine>> read_number_lines(const std::string& path) {
  auto bytes = read_file(path);
  if (!bytes) return Error{bytes.error()};
  std::vector<NumberLine> out;
  size_t pos = 0;
  int line_no = 0;
  while (pos < bytes->size()) {
    size_t eol = bytes->find('\n', pos);
    if (eol == std::string::npos) eol = bytes->size();
    std::string line = bytes->substr(pos, eol - pos);
    pos = eol + 1;
    ++line_no;
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    auto values = parse_numbers(line);
    if (!values) return Error{path + ":" + std::to_string(line_no) + ": " + values.error()};
    out.push_back({line_no, std::move(*values)});
  }
  return out;
}

}  // namespace segmap::io
