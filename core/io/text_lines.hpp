#pragma once
// Line-oriented numeric text files (poses, times, trajectories): blank lines
// and '#' comments skipped, every other line a list of numbers.
#include <string>
#include <vector>

#include "core/common/result.hpp"

namespace segmap::io {

struct NumberLine {
  int line = 0;  // 1-based line number in the file
  std::vector<double> values;
};

Result<std::vector<double>> parse_numbers(const std::string& text);
Result<std::vector<NumberLine>> read_number_lines(const std::string& path);

}  // namespace segmap::io
