#include "tools/segmap/cli.hpp"

#include <charconv>
#include <cstdio>

#include "core/common/files.hpp"

namespace segmap::cli {

bool emit_report(const std::string& command, const std::map<std::string, std::string>& options,
                 const std::string& report) {
  if (const auto it = options.find("--json"); it != options.end())
    if (auto s = write_file_atomically(it->second, report, false); !s) {
      std::fprintf(stderr, "segmap %s: %s\n", command.c_str(), s.error().c_str());
      return false;
    }
  std::printf("%s", report.c_str());
  return true;
}

int usage_error(const std::string& command, const std::string& reason) {
  std::fprintf(stderr, "segmap %s: %s (see 'segmap %s --help')\n", command.c_str(), reason.c_str(), command.c_str());
  return 2;
}

void print_help(const Command& cmd) {
  std::printf("usage: segmap %s\n\n%s\n", cmd.synopsis.c_str(), cmd.summary.c_str());
  if (!cmd.options.empty()) std::printf("\noptions:\n");
  for (const auto& o : cmd.options)
    std::printf("  %-22s %s\n", (o.name + (o.takes_value ? " VALUE" : "")).c_str(), o.help.c_str());
  std::printf("  %-22s %s\n", "--help", "show this help");
}

std::optional<Parsed> parse(const Command& cmd, int argc, char** argv) {
  Parsed p;
  for (int i = 0; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") { p.help = true; return p; }
    if (a.rfind("--", 0) == 0) {
      std::string name = a, value;
      const size_t eq = a.find('=');
      if (eq != std::string::npos) { name = a.substr(0, eq); value = a.substr(eq + 1); }
      const OptionSpec* spec = nullptr;
      for (const auto& o : cmd.options)
        if (o.name == name) spec = &o;
      if (!spec) { usage_error(cmd.name, "unknown option " + name); return std::nullopt; }
      if (spec->takes_value && eq == std::string::npos) {
        if (i + 1 >= argc) { usage_error(cmd.name, name + " needs a value"); return std::nullopt; }
        value = argv[++i];
      } else if (!spec->takes_value && eq != std::string::npos) {
        usage_error(cmd.name, name + " takes no value");
        return std::nullopt;
      }
      p.options[name] = spec->takes_value ? value : "1";
    } else {
      p.positional.push_back(a);
    }
  }
  return p;
}

std::optional<std::pair<size_t, size_t>> parse_range(const std::string& text, size_t n) {
  const size_t colon = text.find(':');
  if (colon == std::string::npos) return std::nullopt;
  auto num = [](const std::string& s, size_t fallback) -> std::optional<size_t> {
    if (s.empty()) return fallback;
    size_t v = 0;
    auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (ec != std::errc() || p != s.data() + s.size()) return std::nullopt;
    return v;
  };
  const auto a = num(text.substr(0, colon), 0);
  const auto b = num(text.substr(colon + 1), n);
  if (!a || !b || *a > *b) return std::nullopt;
  return std::pair{std::min(*a, n), std::min(*b, n)};
}

}  // namespace segmap::cli
