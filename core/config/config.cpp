#include "core/config/config.hpp"

#include <toml++/toml.h>

#include <map>
#include <set>
#include <sstream>
#include <vector>

#include "core/common/files.hpp"
#include "core/config/schema.hpp"
#include "core/config/toml_section.hpp"
#include "core/io/recording.hpp"

namespace segmap {
namespace {

using toml_binding::line_of;
using toml_binding::Section;

// Binds one schema key's TOML value to its field.
void bind(Section& s, const ConfigKey& k, Config* cfg) {
  const char* key = k.key.c_str();
  switch (k.type) {
    case ConfigKey::Type::kNumber: s.number(key, k.number(*cfg), k.lo, k.hi); break;
    case ConfigKey::Type::kInteger:
      s.integer(key, k.integer(*cfg), static_cast<long long>(k.lo), static_cast<long long>(k.hi));
      break;
    case ConfigKey::Type::kBoolean: s.boolean(key, k.boolean(*cfg)); break;
    case ConfigKey::Type::kString: s.string(key, k.string(*cfg)); break;
    case ConfigKey::Type::kIntegers:
      s.integers(key, k.integers(*cfg), static_cast<long long>(k.lo), static_cast<long long>(k.hi));
      break;
    case ConfigKey::Type::kChoice:
      if (const int i = s.choice(key, k.choices); i >= 0) k.set_choice(*cfg, i);
      break;
  }
}

// Each stage's own checks across its keys (Params::IsValid), once its section is bound.
void validate(const std::string& section, const Config& cfg, Section& s) {
  std::string e;
  const auto& fe = cfg.front_end;
  const auto& loc = cfg.localization;
  if (section == "odometry") {
    if (!cfg.odometry.icp.IsValid(&e)) s.invalid("odometry.icp_" + e);
  } else if (section == "filter") {
    if (!fe.filter.IsValid(&e)) s.invalid(e);
  } else if (section == "local_map") {
    if (!fe.local_map.IsValid(&e)) s.invalid(e);
  } else if (section == "segmentation") {
    if (!fe.segmentation.IsValid(&e)) s.invalid(e);
  } else if (section == "description") {
    if (fe.description.descriptor == DescriptionParams::Descriptor::kCnn && fe.description.model.empty())
      s.invalid("description.descriptor: \"cnn\" needs description.model");
    if (!fe.description.IsValid(&e)) s.invalid(e);
  } else if (section == "matching") {
    if (!loc.matching.IsValid(&e)) s.invalid(e);
  } else if (section == "recognition") {
    if (!loc.recognition.IsValid(&e)) s.invalid(e);
  } else if (section == "backend") {
    if (!loc.backend.IsValid(&e)) s.invalid(e);
  } else if (section == "daemon") {
    if (!cfg.daemon.IsValid(&e)) s.invalid(e);
  }
}

}  // namespace

Result<Config> parse_config(const std::string& text, const std::string& name) {
  toml::table root;
  try {
    root = toml::parse(text, name);
  } catch (const toml::parse_error& e) {
    return Error{name + ":" + line_of(e.source()) + ": " + std::string(e.description())};
  }
  Config cfg;
  std::vector<std::string> errors;
  std::set<std::string> sections;  // sorted: errors come in section order
  for (const ConfigKey& k : config_schema()) sections.insert(k.section);

  // [[robot]]: an array of tables, bound one by one.
  if (const toml::node* rn = root.get("robot")) {
    const toml::array* arr = rn->as_array();
    if (!arr || !arr->is_array_of_tables()) {
      errors.push_back(name + ":" + line_of(rn->source()) + ": robot: expected [[robot]] tables");
    } else {
      for (size_t i = 0; i < arr->size(); ++i) {
        const toml::table* t = arr->get(i)->as_table();
        RobotInput in;
        in.name = "robot_" + std::to_string(i);
        Section s(name, "robot[" + std::to_string(i) + "]", t, &errors);
        s.string("name", &in.name);
        s.string("dir", &in.dir);
        s.string("recording", &in.recording);
        s.string("points_topic", &in.points_topic);
        s.string("odometry_topic", &in.odometry_topic);
        s.string("frame", &in.frame);
        s.number("start_offset_s", &in.start_offset_s, 0, 1e6);
        const int src = s.choice("odometry", {"file", "icp"});
        if (src >= 0) { in.odometry_set = true; in.odometry = static_cast<OdometryParams::Source>(src); }
        s.finish();
        s.record(&cfg.set_keys, &cfg.key_lines);
        cfg.robots.push_back(std::move(in));
      }
    }
  }

  for (auto&& [k, v] : root) {
    const std::string key(k.str());
    if (key == "robot") continue;
    if (!sections.count(key)) {
      errors.push_back(name + ":" + line_of(k.source()) + ": " + key + ": unknown section");
    } else if (!v.is_table()) {
      errors.push_back(name + ":" + line_of(k.source()) + ": " + key + ": expected a [" + key + "] table");
    }
  }
  for (const std::string& section : sections) {
    const toml::table* t = root.get(section) ? root.get(section)->as_table() : nullptr;
    Section s(name, section, t, &errors);
    for (const ConfigKey& k : config_schema())
      if (k.section == section) bind(s, k, &cfg);
    validate(section, cfg, s);
    s.finish();
    s.record(&cfg.set_keys, &cfg.key_lines);
  }
  for (size_t i = 0; i < cfg.robots.size(); ++i) {
    if (!cfg.robots[i].odometry_set) cfg.robots[i].odometry = cfg.odometry.source;
    for (size_t j = 0; j < i; ++j)
      if (cfg.robots[j].name == cfg.robots[i].name)
        errors.push_back(name + ": robot[" + std::to_string(i) + "].name: \"" + cfg.robots[i].name +
                         "\" is also robot[" + std::to_string(j) + "]'s");
    const RobotInput& in = cfg.robots[i];
    const std::string at = name + ":" + (cfg.key_lines.count("robot[" + std::to_string(i) + "].recording")
                                             ? cfg.key_lines.at("robot[" + std::to_string(i) + "].recording") + ":" : "");
    if (!in.dir.empty() && !in.recording.empty())
      errors.push_back(at + " robot[" + std::to_string(i) + "]: both dir and recording: give one");
    if (!in.recording.empty() && !io::is_recording_file(in.recording))
      errors.push_back(at + " robot[" + std::to_string(i) + "].recording: \"" + in.recording +
                       "\" is not an MCAP recording (FILE.mcap or FILE.mcap#/NS)");
    if (in.recording.empty() && (!in.points_topic.empty() || !in.odometry_topic.empty() || !in.frame.empty()))
      errors.push_back(at + " robot[" + std::to_string(i) + "]: points_topic, odometry_topic and frame need a recording");
    const bool server = cfg.daemon.role == DaemonParams::Role::kServer;
    if (server && !in.replayed().empty())
      errors.push_back(name + ": robot[" + std::to_string(i) + "]: a server's robots are its edges' (daemon.role = \"server\"): "
                       "no dir or recording here");
    if (!server && in.replayed().empty() && cfg.daemon.socket.empty())
      errors.push_back(name + ": robot[" + std::to_string(i) + "]: no dir, no recording and no daemon.socket: it has no input");
  }
  if (cfg.daemon.role == DaemonParams::Role::kServer && cfg.robots.empty()) {
    if (cfg.daemon.rate == DaemonParams::Rate::kFast)
      errors.push_back(name + ": daemon.rate = \"fast\": a fast server replays the streams of its [[robot]]s in time order "
                       "and ends with them: name them, or serve live (rate = \"recorded\")");
    else if (cfg.daemon.dds_max_robots == 0)
      errors.push_back(name + ": daemon.dds_max_robots = 0 and no [[robot]] tables: this server would take no robot");
  }
  // The recognizer's partitions follow the local map's size.
  cfg.localization.recognition.local_map_radius_m = cfg.front_end.local_map.radius_m;
  if (!errors.empty()) {
    std::string all = errors.front();
    for (size_t i = 1; i < errors.size(); ++i) all += "\n" + errors[i];
    return Error{all};
  }
  return cfg;
}

bool DaemonParams::IsValid(std::string* error) const {
  if (state_dir.empty()) return *error = "daemon.state_dir: must not be empty", false;
  if (role != Role::kFull && dds_interface.empty()) return *error = "daemon.dds_interface: must not be empty", false;
  if (role == Role::kServer && !socket.empty())
    return *error = "daemon.socket: a server takes its robots' batches over DDS, not scans on a socket", false;
  if (socket.size() >= 108) return *error = "daemon.socket: a UNIX socket path must be shorter than 108 bytes", false;
  return true;
}

bool reloadable_key(const std::string& k) {
  const ConfigKey* key = find_config_key(k);
  return key && key->live;
}

Result<Config> load_config(const std::string& path) {
  auto text = read_file(path);
  if (!text) return Error{text.error()};
  return parse_config(*text, path);
}

}  // namespace segmap
