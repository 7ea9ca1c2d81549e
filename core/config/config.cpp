#include "core/config/config.hpp"

#include <toml++/toml.h>

#include <functional>
#include <map>
#include <set>
#include <sstream>
#include <vector>

#include "core/common/files.hpp"
#include "core/description/turns.hpp"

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

constexpr double kBig = 1e9;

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
  std::map<std::string, std::function<void(Section&)>> sections;
  auto& fe = cfg.front_end;
  sections["odometry"] = [&](Section& s) {
    auto& p = cfg.odometry;
    const int src = s.choice("source", {"file", "icp"});
    if (src >= 0) p.source = static_cast<OdometryParams::Source>(src);
    s.number("icp_max_range_m", &p.icp.max_range_m, 1, 1000);
    s.number("icp_min_range_m", &p.icp.min_range_m, 0, 100);
    s.number("icp_voxel_size_m", &p.icp.voxel_size_m, 0.05, 10);
    s.integer("icp_max_points_per_voxel", &p.icp.max_points_per_voxel, 1, 32);
    s.number("icp_initial_threshold_m", &p.icp.initial_threshold_m, 0.01, 100);
    std::string e;
    if (!p.icp.IsValid(&e)) s.invalid("odometry.icp_" + e);
  };
  sections["filter"] = [&](Section& s) {
    auto& p = fe.filter;
    s.boolean("decimate", &p.decimate);
    s.integer("decimation_step", &p.decimation_step, 1, 1000);
    s.boolean("limit_range", &p.limit_range);
    s.number("max_range_m", &p.max_range_m, 0.1, 1000);
    s.boolean("remove_ground", &p.remove_ground);
    s.number("ground_min_z_m", &p.ground_min_z_m, -100, 100);
    std::string e;
    if (!p.IsValid(&e)) s.invalid(e);
  };
  sections["local_map"] = [&](Section& s) {
    auto& p = fe.local_map;
    s.number("voxel_size_m", &p.voxel_size_m, 0.01, 10);
    s.integer("min_points_per_voxel", &p.min_points_per_voxel, 1, 1000000);
    s.number("radius_m", &p.radius_m, 0.1, 10000);
    s.number("min_vertical_distance_m", &p.min_vertical_distance_m, -kBig, kBig);
    s.number("max_vertical_distance_m", &p.max_vertical_distance_m, -kBig, kBig);
    std::string e;
    if (!p.IsValid(&e)) s.invalid(e);
  };
  sections["segmentation"] = [&](Section& s) {
    auto& p = fe.segmentation;
    const int policy = s.choice("policy", {"euclidean", "smoothness"});
    if (policy >= 0) p.policy = static_cast<SegmenterParams::Policy>(policy);
    s.number("radius_for_growing_m", &p.radius_for_growing_m, 0.001, 100);
    s.integer("min_cluster_size", &p.min_cluster_size, 1, 100000000);
    s.integer("max_cluster_size", &p.max_cluster_size, 1, 100000000);
    s.number("smoothness_threshold_deg", &p.smoothness_threshold_deg, 0.001, 90);
    s.number("curvature_threshold", &p.curvature_threshold, 0, 1.0 / 3.0);
    s.number("normal_radius_m", &p.normal_radius_m, 0.001, 100);
    std::string e;
    if (!p.IsValid(&e)) s.invalid(e);
  };
  sections["description"] = [&](Section& s) {
    auto& p = fe.description;
    s.number("min_growth_for_redescription", &p.min_growth_for_redescription, 0, 10);
    s.boolean("keep_view_points", &p.keep_view_points);
    const int d = s.choice("descriptor", {"eigen", "cnn"});
    if (d >= 0) p.descriptor = static_cast<DescriptionParams::Descriptor>(d);
    s.string("model", &p.model);
    s.boolean("int8", &p.int8);
    s.integer("turns", &p.turns, 1, kMaxTurns);
    if (p.descriptor == DescriptionParams::Descriptor::kCnn && p.model.empty())
      s.invalid("description.descriptor: \"cnn\" needs description.model");
    std::string e;
    if (!p.IsValid(&e)) s.invalid(e);
  };

  auto& loc = cfg.localization;
  sections["matching"] = [&](Section& s) {
    auto& p = loc.matching;
    s.integer("knn", &p.knn, 1, 1000);
    s.integer("min_map_segments", &p.min_map_segments, 0, 100000000);
    s.number("min_time_between_segments_s", &p.min_time_between_segments_s, 0, 1e6);
    s.number("duplicate_distance_m", &p.duplicate_distance_m, 0, 100);
    s.boolean("exclude_vehicles", &p.exclude_vehicles);
    std::string e;
    if (!p.IsValid(&e)) s.invalid(e);
  };
  sections["recognition"] = [&](Section& s) {
    auto& p = loc.recognition;
    const int kind = s.choice("recognizer", {"greedy", "partitioned", "incremental"});
    if (kind >= 0) p.kind = static_cast<RecognizerParams::Kind>(kind);
    s.number("resolution_m", &p.resolution_m, 0.001, 100);
    s.integer("min_cluster_size", &p.min_cluster_size, 3, 100000);
    s.number("max_consistency_distance_for_caching_m", &p.max_consistency_distance_for_caching_m, 0.001, 1000);
    s.number("min_time_between_localizations_s", &loc.min_time_between_localizations_s, 0, 1e6);
    std::string e;
    if (!p.IsValid(&e)) s.invalid(e);
  };
  sections["backend"] = [&](Section& s) {
    auto& p = loc.backend;
    s.number("odometry_sigma_translation_m", &p.odometry_sigma_translation_m, 1e-6, 1e3);
    s.number("odometry_sigma_rotation_rad", &p.odometry_sigma_rotation_rad, 1e-6, 10);
    s.number("closure_sigma_translation_m", &p.closure_sigma_translation_m, 1e-6, 1e3);
    s.number("closure_sigma_rotation_rad", &p.closure_sigma_rotation_rad, 1e-6, 10);
    s.number("cauchy_scale", &p.cauchy_scale, 1e-6, 1e6);
    s.integer("max_iterations", &p.max_iterations, 1, 100000);
    s.number("max_solver_time_s", &p.max_solver_time_s, 1e-3, 3600);
    std::string e;
    if (!p.IsValid(&e)) s.invalid(e);
  };

  sections["daemon"] = [&](Section& s) {
    auto& p = cfg.daemon;
    s.string("state_dir", &p.state_dir);
    s.string("socket", &p.socket);
    s.integer("max_points_per_frame", &p.max_points_per_frame, 1, 100000000);
    const int rate = s.choice("rate", {"recorded", "fast"});
    if (rate >= 0) p.rate = static_cast<DaemonParams::Rate>(rate);
    s.integers("cpus", &p.cpus, 0, 4095);
    s.integer("localization_cpu", &p.localization_cpu, -1, 4095);
    s.integer("queue_capacity", &p.queue_capacity, 1, 100000);
    const int drop = s.choice("drop_policy", {"drop_oldest", "drop_newest"});
    if (drop >= 0) p.drop_policy = static_cast<DaemonParams::DropPolicy>(drop);
    s.number("merge_wait_s", &p.merge_wait_s, 0, 3600);
    s.boolean("optimise_in_background", &p.optimise_in_background);
    s.number("snapshot_interval_s", &p.snapshot_interval_s, 0, 1e6);
    s.integer("snapshots_kept", &p.snapshots_kept, 1, 1000);
    s.number("report_interval_s", &p.report_interval_s, 0.1, 1e6);
    s.choice("log_level", {"trace", "debug", "info", "warn", "error"});  // bound below as a string
    s.string("events", &p.events);
    s.string("latency_json", &p.latency_json);
    s.string("prometheus_textfile", &p.prometheus_textfile);
    s.string("export_ply", &p.export_ply);
    s.number("export_threshold", &p.export_threshold, 0.01, 1.0);
    std::string e;
    if (!p.IsValid(&e)) s.invalid(e);
  };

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
  for (auto& [key, bind] : sections) {
    const toml::table* t = root.get(key) ? root.get(key)->as_table() : nullptr;
    Section s(name, key, t, &errors);
    bind(s);
    s.finish();
    s.record(&cfg.set_keys, &cfg.key_lines);
  }
  if (const toml::node* n = root.at_path("daemon.log_level").node(); n && n->is_string())
    cfg.daemon.log_level = n->as_string()->get();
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
  static const std::set<std::string> live = {
      "daemon.log_level", "daemon.events", "daemon.latency_json", "daemon.prometheus_textfile",
      "daemon.export_ply", "daemon.export_threshold", "daemon.report_interval_s", "daemon.snapshot_interval_s",
      "matching.knn", "matching.min_map_segments", "matching.min_time_between_segments_s",
      "matching.exclude_vehicles", "recognition.min_time_between_localizations_s"};
  return live.count(k) > 0;
}

Result<Config> load_config(const std::string& path) {
  auto text = read_file(path);
  if (!text) return Error{text.error()};
  return parse_config(*text, path);
}

}  // namespace segmap
