#pragma once
// Command-line plumbing shared by the subcommands: options declared up front
// with what their values must be, parsed by CLI11 (core/common/command_line.hpp)
// in one pass; misuse ends with one line on stderr and exit code 2.
#include <charconv>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/common/command_line.hpp"
#include "core/io/recording.hpp"

namespace segmap::cli {
using command_line::Kind;
inline constexpr double kUnbounded = command_line::kUnbounded;

struct OptionSpec {
  std::string name;    // "--ply"
  bool takes_value;
  std::string help;
  Kind kind = Kind::kText;  // checked by the parser, with the range below
  double min = -kUnbounded, max = kUnbounded;
};

struct Command {
  std::string name;
  std::string synopsis;   // "segment <inputs>... [--ply F]"
  std::string summary;
  std::vector<OptionSpec> options;
  int (*run)(const std::vector<std::string>& positional, const std::map<std::string, std::string>& options);
};

// Parses argv of one subcommand. On misuse prints "segmap NAME: reason" and
// returns nullopt (the caller exits 2). --help prints the command's generated help.
struct Parsed {
  std::vector<std::string> positional;
  std::map<std::string, std::string> options;
  bool help = false;
};
std::optional<Parsed> parse(const Command& cmd, int argc, char** argv);
int usage_error(const std::string& command, const std::string& reason);
// A command's JSON report: written to --json when given, and printed. False
// (the reason on stderr) when the file cannot be written.
bool emit_report(const std::string& command, const std::map<std::string, std::string>& options,
                 const std::string& report);

// True when option `key` is absent (*out untouched) or its whole value reads
// as a T ("12x", "", "1e999" for a float are not numbers). Range checks are
// the caller's, so that its message can name the range.
template <typename T>
bool number(const std::map<std::string, std::string>& options, const std::string& key, T* out) {
  const auto it = options.find(key);
  if (it == options.end()) return true;
  const std::string& s = it->second;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), *out);
  return ec == std::errc() && p == s.data() + s.size();
}

// The value of an option the parser has checked (its kind and range), or
// `fallback` when it is absent.
template <typename T>
T value(const std::map<std::string, std::string>& options, const std::string& key, T fallback) {
  T v = fallback;
  return number(options, key, &v) ? v : fallback;
}

// `options` and those naming an MCAP recording's topics (replay, send), and
// the topics they give (io::RecordingTopics).
std::vector<OptionSpec> with_recording_topics(std::vector<OptionSpec> options);
io::RecordingTopics recording_topics(const std::map<std::string, std::string>& options);

// "a:b" (either side may be empty) -> [a, b) clipped to [0, n).
std::optional<std::pair<size_t, size_t>> parse_range(const std::string& text, size_t n);

}  // namespace segmap::cli
