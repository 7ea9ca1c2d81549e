#pragma once
// Command lines on CLI11 for every executable (segmap, segmapd, perf/): typed
// options with their ranges checked by the parser, generated help, and one
// way to say a usage error — one line on stderr, "PROG: reason (see 'PROG
// --help')", exit code 2. Header-only; an executable links CLI11::CLI11.
#include <charconv>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

namespace segmap::command_line {

// What an option's value must be.
enum class Kind { kText, kInteger, kNumber, kRange };

inline constexpr double kUnbounded = std::numeric_limits<double>::infinity();

// A check in our words: "an integer >= 1", "a number in [0, 1]", "a:b".
inline CLI::Validator value_check(Kind kind, double min = -kUnbounded, double max = kUnbounded) {
  std::string what = kind == Kind::kInteger ? "an integer" : kind == Kind::kNumber ? "a number" : "text";
  auto fmt = [](double v) {
    std::string s = std::to_string(v);
    s.erase(s.find_last_not_of('0') + 1);
    if (!s.empty() && s.back() == '.') s.pop_back();
    return s;
  };
  if (kind == Kind::kRange) what = "a frame range a:b (either side may be empty)";
  else if (min > -kUnbounded && max < kUnbounded) what += " in [" + fmt(min) + ", " + fmt(max) + "]";
  else if (min > -kUnbounded) what += " >= " + fmt(min);
  else if (max < kUnbounded) what += " <= " + fmt(max);
  auto check = [kind, min, max, what](const std::string& text) -> std::string {
    const std::string refusal = "expects " + what + ", not '" + text + "'";
    if (kind == Kind::kText) return {};
    if (kind == Kind::kRange) {
      const size_t colon = text.find(':');
      if (colon == std::string::npos) return refusal;
      for (const std::string& side : {text.substr(0, colon), text.substr(colon + 1)})
        if (!side.empty() && side.find_first_not_of("0123456789") != std::string::npos) return refusal;
      return {};
    }
    // Read as the commands read them (std::from_chars, base 10, the whole text).
    double v = 0;
    const char* end = text.data() + text.size();
    if (kind == Kind::kInteger) {
      long long i = 0;
      auto [p, ec] = std::from_chars(text.data(), end, i);
      if (ec != std::errc() || p != end) return refusal;
      v = static_cast<double>(i);
    } else {
      auto [p, ec] = std::from_chars(text.data(), end, v);
      if (ec != std::errc() || p != end || !std::isfinite(v)) return refusal;
    }
    return v < min || v > max ? refusal : std::string{};
  };
  return CLI::Validator(check, "");
}

inline const char* type_name(Kind kind) {
  return kind == Kind::kInteger ? "INT" : kind == Kind::kNumber ? "NUMBER" : kind == Kind::kRange ? "A:B" : "TEXT";
}

// Parses argv. nullopt: go on; otherwise the exit code (0 after --help, 2 on
// misuse, the reason printed as one line).
inline std::optional<int> parse(CLI::App& app, int argc, char** argv, const std::string& prog) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::printf("%s", app.help().c_str());
    return 0;
  } catch (const CLI::ParseError& e) {
    std::string why = e.what();
    // CLI11 prefixes a failed check with the option's name and "Check" words; keep it one line.
    for (char& c : why)
      if (c == '\n') c = ' ';
    std::fprintf(stderr, "%s: %s (see '%s --help')\n", prog.c_str(), why.c_str(), prog.c_str());
    return 2;
  }
  return std::nullopt;
}

}  // namespace segmap::command_line
