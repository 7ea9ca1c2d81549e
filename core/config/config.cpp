#include "core/config/config.hpp"

#include <toml++/toml.h>

#include <map>
#include <set>
#include <sstream>
#include <vector>

#include "core/common/files.hpp"
#include "core/config/schema.hpp"

namespace segmap {
namespace {

std::string line_of(const toml::source_region& src) { return std::to_string(src.begin.line); }

// Binds the keys of one TOML table to fields of a Params struct and collects
// errors; whatever it has not bound is an unknown key.
class Section {
 public:
  Section(const std::string& file, const std::string& name, const toml::table* table,
          std::vector<std::string>* errors)
      : file_(file), name_(name), table_(table), errors_(errors) {}

  void number(const char* key, double* out, double lo, double hi) {
    const toml::node* n = take(key);
    if (!n) return;
    if (!n->is_number()) return fail(n, key, "expected a number, got " + type_name(*n));
    const double v = n->is_integer() ? static_cast<double>(n->as_integer()->get()) : n->as_floating_point()->get();
    if (!(v >= lo && v <= hi)) return fail(n, key, range(lo, hi, v));
    *out = v;
  }
  void integer(const char* key, int* out, long long lo, long long hi) {
    const toml::node* n = take(key);
    if (!n) return;
    if (!n->is_integer()) return fail(n, key, "expected an integer, got " + type_name(*n));
    const long long v = n->as_integer()->get();
    if (v < lo || v > hi) return fail(n, key, range(static_cast<double>(lo), static_cast<double>(hi), static_cast<double>(v)));
    *out = static_cast<int>(v);
  }
  void boolean(const char* key, bool* out) {
    const toml::node* n = take(key);
    if (!n) return;
    if (!n->is_boolean()) return fail(n, key, "expected true or false, got " + type_name(*n));
    *out = n->as_boolean()->get();
  }
  void string(const char* key, std::string* out) {
    const toml::node* n = take(key);
    if (!n) return;
    if (!n->is_string()) return fail(n, key, "expected a string, got " + type_name(*n));
    *out = n->as_string()->get();
  }
  // A string that must be one of `choices`; returns the index chosen, or -1 if absent/bad.
  int choice(const char* key, const std::vector<std::string>& choices) {
    const toml::node* n = take(key);
    if (!n) return -1;
    if (!n->is_string()) return fail(n, key, "expected a string, got " + type_name(*n)), -1;
    const std::string v = n->as_string()->get();
    for (size_t i = 0; i < choices.size(); ++i)
      if (choices[i] == v) return static_cast<int>(i);
    std::string all;
    for (const auto& c : choices) all += (all.empty() ? "" : ", ") + ("\"" + c + "\"");
    fail(n, key, "\"" + v + "\" is not one of " + all);
    return -1;
  }
  void integers(const char* key, std::vector<int>* out, long long lo, long long hi) {
    const toml::node* n = take(key);
    if (!n) return;
    const toml::array* a = n->as_array();
    if (!a) return fail(n, key, "expected an array of integers, got " + type_name(*n));
    std::vector<int> v;
    for (const toml::node& e : *a) {
      if (!e.is_integer()) return fail(&e, key, "expected an array of integers, found " + type_name(e));
      const long long x = e.as_integer()->get();
      if (x < lo || x > hi) return fail(&e, key, range(static_cast<double>(lo), static_cast<double>(hi), static_cast<double>(x)));
      v.push_back(static_cast<int>(x));
    }
    *out = std::move(v);
  }
  // Reports keys of the table that no binder asked for.
  void finish() {
    if (!table_) return;
    for (auto&& [k, v] : *table_)
      if (!bound_.count(std::string(k.str())))
        errors_->push_back(file_ + ":" + line_of(k.source()) + ": " + name_ + "." + std::string(k.str()) +
                           ": unknown key");
  }
  // Every key this section's table set, as "section.key" -> its value's text.
  void record(std::map<std::string, std::string>* out, std::map<std::string, std::string>* lines) const {
    if (!table_) return;
    for (auto&& [k, v] : *table_) {
      std::ostringstream text;
      v.visit([&](auto&& x) { text << x; });
      (*out)[name_ + "." + std::string(k.str())] = text.str();
      (*lines)[name_ + "." + std::string(k.str())] = line_of(k.source());
    }
  }
  // A Params::IsValid message ("section.key: reason") placed on that key's line.
  void invalid(const std::string& message) {
    const std::string key = message.substr(0, message.find(':'));
    const std::string leaf = key.substr(key.find('.') + 1);
    const toml::node* n = table_ ? table_->get(leaf) : nullptr;
    const std::string line = n ? line_of(n->source()) : (table_ ? line_of(table_->source()) : "1");
    errors_->push_back(file_ + ":" + line + ": " + message);
  }

 private:
  const toml::node* take(const char* key) {
    bound_.insert(key);
    return table_ ? table_->get(key) : nullptr;
  }
  void fail(const toml::node* n, const char* key, const std::string& why) {
    errors_->push_back(file_ + ":" + line_of(n->source()) + ": " + name_ + "." + key + ": " + why);
  }
  static std::string type_name(const toml::node& n) {
    std::ostringstream s;
    s << n.type();
    return s.str();
  }
  static std::string range(double lo, double hi, double v) {
    std::ostringstream s;
    s << v << " is outside [" << lo << ", " << hi << "]";
    return s.str();
  }

  std::string file_, name_;
  const toml::table* table_;
  std::vector<std::string>* errors_;
  std::set<std::string> bound_;
};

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
    if (cfg.robots[i].dir.empty() && cfg.daemon.socket.empty())
      errors.push_back(name + ": robot[" + std::to_string(i) + "]: no dir and no daemon.socket: it has no input");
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
