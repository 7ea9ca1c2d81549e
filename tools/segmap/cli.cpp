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

std::vector<OptionSpec> with_recording_topics(std::vector<OptionSpec> options) {
  options.insert(options.end(), {
      {"--points-topic", true, "MCAP: the sensor_msgs/msg/PointCloud2 topic (default: the only one, under FILE.mcap#/NS)"},
      {"--odometry-topic", true, "MCAP: the nav_msgs/msg/Odometry topic, or /tf (default: the only Odometry topic, else /tf)"},
      {"--frame", true, "MCAP with /tf: the robot's frame (default: the clouds' frame, or its parent in /tf_static)"},
      {"--truth-topic", true, "MCAP: a nav_msgs/msg/Odometry topic of the true pose, to judge localizations"},
  });
  return options;
}

io::RecordingTopics recording_topics(const std::map<std::string, std::string>& options) {
  io::RecordingTopics t;
  const auto get = [&](const char* key, std::string* out) {
    if (auto it = options.find(key); it != options.end()) *out = it->second;
  };
  get("--points-topic", &t.points);
  get("--odometry-topic", &t.odometry);
  get("--frame", &t.frame);
  get("--truth-topic", &t.truth);
  return t;
}

int usage_error(const std::string& command, const std::string& reason) {
  std::fprintf(stderr, "segmap %s: %s (see 'segmap %s --help')\n", command.c_str(), reason.c_str(), command.c_str());
  return 2;
}

std::optional<Parsed> parse(const Command& cmd, int argc, char** argv) {
  Parsed p;
  CLI::App app("segmap " + cmd.synopsis + "\n\n" + cmd.summary, "segmap " + cmd.name);
  app.add_option("arguments", p.positional, "the command's inputs (see usage)")->type_name("ARG");
  for (const OptionSpec& o : cmd.options) {
    const std::string name = o.name;
    if (!o.takes_value) {
      app.add_flag_callback(name, [&p, name] { p.options[name] = "1"; }, o.help)->disable_flag_override();
      continue;
    }
    app.add_option_function<std::string>(name, [&p, name](const std::string& v) { p.options[name] = v; }, o.help)
        ->check(command_line::value_check(o.kind, o.min, o.max))
        ->type_name(command_line::type_name(o.kind));
  }
  // argv[0] is the program; CLI11 parses from argv[1], so hand it the command's name in front.
  std::vector<char*> args{const_cast<char*>(cmd.name.c_str())};
  args.insert(args.end(), argv, argv + argc);
  if (auto exit_code = command_line::parse(app, static_cast<int>(args.size()), args.data(), "segmap " + cmd.name)) {
    if (*exit_code != 0) return std::nullopt;
    p.help = true;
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
