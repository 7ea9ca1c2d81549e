#include "core/config/schema.hpp"

#include <algorithm>
#include <sstream>

#include "core/description/turns.hpp"

namespace segmap {
namespace {

using Type = ConfigKey::Type;
constexpr double kBig = 1e9;

ConfigKey number(const char* section, const char* key, double* (*field)(Config&), double lo, double hi,
                 const char* doc, bool live = false) {
  ConfigKey k{section, key, Type::kNumber, lo, hi, {}, doc, live};
  k.number = field;
  return k;
}
ConfigKey integer(const char* section, const char* key, int* (*field)(Config&), double lo, double hi,
                  const char* doc, bool live = false) {
  ConfigKey k{section, key, Type::kInteger, lo, hi, {}, doc, live};
  k.integer = field;
  return k;
}
ConfigKey boolean(const char* section, const char* key, bool* (*field)(Config&), const char* doc, bool live = false) {
  ConfigKey k{section, key, Type::kBoolean, 0, 0, {}, doc, live};
  k.boolean = field;
  return k;
}
ConfigKey string(const char* section, const char* key, std::string* (*field)(Config&), const char* doc,
                 bool live = false) {
  ConfigKey k{section, key, Type::kString, 0, 0, {}, doc, live};
  k.string = field;
  return k;
}
ConfigKey integers(const char* section, const char* key, std::vector<int>* (*field)(Config&), double lo, double hi,
                   const char* doc) {
  ConfigKey k{section, key, Type::kIntegers, lo, hi, {}, doc, false};
  k.integers = field;
  return k;
}
ConfigKey choice(const char* section, const char* key, std::vector<std::string> choices, int (*get)(const Config&),
                 void (*set)(Config&, int), const char* doc, bool live = false) {
  ConfigKey k{section, key, Type::kChoice, 0, 0, std::move(choices), doc, live};
  k.get_choice = get;
  k.set_choice = set;
  return k;
}

const std::vector<std::string> kLogLevels = {"trace", "debug", "info", "warn", "error"};

std::vector<ConfigKey> make_schema() {
  const bool live = true;
  return {
      // [odometry]
      choice("odometry", "source", {"file", "icp"},
             [](const Config& c) { return static_cast<int>(c.odometry.source); },
             [](Config& c, int i) { c.odometry.source = static_cast<OdometryParams::Source>(i); },
             "where each robot's poses come from: \"file\" (odometry.txt, else poses.txt) or \"icp\" (scan-to-map ICP "
             "of the scans); a [[robot]]'s `odometry` overrides it"),
      number("odometry", "icp_max_range_m", [](Config& c) { return &c.odometry.icp.max_range_m; }, 1, 1000,
             "ICP: returns farther than this are dropped; also the radius of its map"),
      number("odometry", "icp_min_range_m", [](Config& c) { return &c.odometry.icp.min_range_m; }, 0, 100,
             "ICP: returns nearer than this (the robot itself) are dropped"),
      number("odometry", "icp_voxel_size_m", [](Config& c) { return &c.odometry.icp.voxel_size_m; }, 0.05, 10,
             "ICP: voxel of its map (KISS-ICP: max range / 100)"),
      integer("odometry", "icp_max_points_per_voxel", [](Config& c) { return &c.odometry.icp.max_points_per_voxel; }, 1,
              32, "ICP: points kept per map voxel"),
      number("odometry", "icp_initial_threshold_m", [](Config& c) { return &c.odometry.icp.initial_threshold_m; }, 0.01,
             100, "ICP: correspondence threshold until the motion model is learned"),
      // [filter]
      boolean("filter", "decimate", [](Config& c) { return &c.front_end.filter.decimate; },
              "keep one point in `decimation_step` (reference FixStepSampling)"),
      integer("filter", "decimation_step", [](Config& c) { return &c.front_end.filter.decimation_step; }, 1, 1000,
              "the step of the decimation"),
      boolean("filter", "limit_range", [](Config& c) { return &c.front_end.filter.limit_range; },
              "drop points farther than `max_range_m` from the sensor"),
      number("filter", "max_range_m", [](Config& c) { return &c.front_end.filter.max_range_m; }, 0.1, 1000,
             "the range limit (reference MaxDist)"),
      boolean("filter", "remove_ground", [](Config& c) { return &c.front_end.filter.remove_ground; },
              "drop points below `ground_min_z_m`"),
      number("filter", "ground_min_z_m", [](Config& c) { return &c.front_end.filter.ground_min_z_m; }, -100, 100,
             "sensor frame: keep z >= this (the ground of a sensor 1.73 m above the road)"),
      // [local_map]
      number("local_map", "voxel_size_m", [](Config& c) { return &c.front_end.local_map.voxel_size_m; }, 0.01, 10,
             "voxel of the dynamic voxel grid"),
      integer("local_map", "min_points_per_voxel", [](Config& c) { return &c.front_end.local_map.min_points_per_voxel; },
              1, 1000000, "a voxel joins the map from this many points on"),
      number("local_map", "radius_m", [](Config& c) { return &c.front_end.local_map.radius_m; }, 0.1, 10000,
             "horizontal radius of the cylinder kept around the robot (also the recognizer's partition size)"),
      number("local_map", "min_vertical_distance_m", [](Config& c) { return &c.front_end.local_map.min_vertical_distance_m; },
             -kBig, kBig, "voxels lower than this relative to the robot leave the map"),
      number("local_map", "max_vertical_distance_m", [](Config& c) { return &c.front_end.local_map.max_vertical_distance_m; },
             -kBig, kBig, "voxels higher than this relative to the robot leave the map"),
      // [segmentation]
      choice("segmentation", "policy", {"euclidean", "smoothness"},
             [](const Config& c) { return static_cast<int>(c.front_end.segmentation.policy); },
             [](Config& c, int i) { c.front_end.segmentation.policy = static_cast<SegmenterParams::Policy>(i); },
             "incremental region growing: \"euclidean\" (distance only) or \"smoothness\" (normals; planar indoor scenes)"),
      number("segmentation", "radius_for_growing_m", [](Config& c) { return &c.front_end.segmentation.radius_for_growing_m; },
             0.001, 100, "voxels closer than this grow into one segment"),
      integer("segmentation", "min_cluster_size", [](Config& c) { return &c.front_end.segmentation.min_cluster_size; }, 1,
              100000000, "voxels a cluster needs to be a segment"),
      integer("segmentation", "max_cluster_size", [](Config& c) { return &c.front_end.segmentation.max_cluster_size; }, 1,
              100000000, "larger clusters are invalid for good"),
      number("segmentation", "smoothness_threshold_deg",
             [](Config& c) { return &c.front_end.segmentation.smoothness_threshold_deg; }, 0.001, 90,
             "smoothness policy: the largest angle between neighbouring normals"),
      number("segmentation", "curvature_threshold", [](Config& c) { return &c.front_end.segmentation.curvature_threshold; },
             0, 1.0 / 3.0, "smoothness policy: voxels flatter than this seed growth"),
      number("segmentation", "normal_radius_m", [](Config& c) { return &c.front_end.segmentation.normal_radius_m; }, 0.001,
             100, "smoothness policy: radius of the normal estimate"),
      // [description]
      number("description", "min_growth_for_redescription",
             [](Config& c) { return &c.front_end.description.min_growth_for_redescription; }, 0, 10,
             "a segment gets a new view once it grew by this fraction"),
      boolean("description", "keep_view_points", [](Config& c) { return &c.front_end.description.keep_view_points; },
              "views keep their points (training data, PLY export)"),
      choice("description", "descriptor", {"eigen", "cnn"},
             [](const Config& c) { return static_cast<int>(c.front_end.description.descriptor); },
             [](Config& c, int i) { c.front_end.description.descriptor = static_cast<DescriptionParams::Descriptor>(i); },
             "\"eigen\" (the 7 eigenvalue features) or \"cnn\" (the network of `model`)"),
      string("description", "model", [](Config& c) { return &c.front_end.description.model; },
             "the model file of the cnn descriptor (e.g. \"models/segmap64.segmapnn\")"),
      boolean("description", "int8", [](Config& c) { return &c.front_end.description.int8; },
              "cnn: run the model's int8 layers when it has them"),
      integer("description", "turns", [](Config& c) { return &c.front_end.description.turns; }, 1, kMaxTurns,
              "cnn: a view's descriptor is the mean over this many turns about z (docs/training.md, \"Turns\")"),
      integer("description", "max_views_per_scan", [](Config& c) { return &c.front_end.description.max_views_per_scan; },
              0, 100000, "at most this many views a scan (0: no limit): new segments first, grown ones wait for later scans"),
      // [matching]
      integer("matching", "knn", [](Config& c) { return &c.localization.matching.knn; }, 1, 1000,
              "candidates per segment by kNN in descriptor space", live),
      integer("matching", "min_map_segments", [](Config& c) { return &c.localization.matching.min_map_segments; }, 0,
              100000000, "no matching below this map size", live),
      number("matching", "min_time_between_segments_s",
             [](Config& c) { return &c.localization.matching.min_time_between_segments_s; }, 0, 1e6,
             "a robot's segments match its own map segments only this much older", live),
      number("matching", "duplicate_distance_m", [](Config& c) { return &c.localization.matching.duplicate_distance_m; },
             0, 100, "a robot's map segments closer than this are one"),
      boolean("matching", "exclude_vehicles", [](Config& c) { return &c.localization.matching.exclude_vehicles; },
              "with a cnn descriptor, segments it calls vehicles are kept out of matching", live),
      // [recognition]
      choice("recognition", "recognizer", {"greedy", "partitioned", "incremental"},
             [](const Config& c) { return static_cast<int>(c.localization.recognition.kind); },
             [](Config& c, int i) { c.localization.recognition.kind = static_cast<RecognizerParams::Kind>(i); },
             "geometric verification: \"incremental\" (cached consistency, the paper's large-scale choice), "
             "\"partitioned\" or \"greedy\""),
      number("recognition", "resolution_m", [](Config& c) { return &c.localization.recognition.resolution_m; }, 0.001, 100,
             "two matches are consistent when they keep their centroids' distance within this"),
      integer("recognition", "min_cluster_size", [](Config& c) { return &c.localization.recognition.min_cluster_size; },
              3, 100000, "consistent pairs a localization needs"),
      number("recognition", "max_consistency_distance_for_caching_m",
             [](Config& c) { return &c.localization.recognition.max_consistency_distance_for_caching_m; }, 0.001, 1000,
             "incremental recognizer: consistency tests are cached between matches this close"),
      number("recognition", "min_time_between_localizations_s",
             [](Config& c) { return &c.localization.min_time_between_localizations_s; }, 0, 1e6,
             "per robot pair: one localization per place, not one per scan", live),
      number("recognition", "icp_min_inlier_fraction", [](Config& c) { return &c.localization.icp_min_inlier_fraction; },
             0, 1,
             "ICP of the matched segments' points refines a localization when this share of them ends within 0.3 m",
             live),
      // [backend]
      number("backend", "odometry_sigma_translation_m",
             [](Config& c) { return &c.localization.backend.odometry_sigma_translation_m; }, 1e-6, 1e3,
             "pose graph: odometry edges' translation standard deviation"),
      number("backend", "odometry_sigma_rotation_rad",
             [](Config& c) { return &c.localization.backend.odometry_sigma_rotation_rad; }, 1e-6, 10,
             "odometry edges' rotation standard deviation"),
      number("backend", "closure_sigma_translation_m",
             [](Config& c) { return &c.localization.backend.closure_sigma_translation_m; }, 1e-6, 1e3,
             "closure edges' translation standard deviation"),
      number("backend", "closure_sigma_rotation_rad",
             [](Config& c) { return &c.localization.backend.closure_sigma_rotation_rad; }, 1e-6, 10,
             "closure edges' rotation standard deviation"),
      number("backend", "cauchy_scale", [](Config& c) { return &c.localization.backend.cauchy_scale; }, 1e-6, 1e6,
             "the closures' robust (Cauchy) loss scale"),
      integer("backend", "max_iterations", [](Config& c) { return &c.localization.backend.max_iterations; }, 1, 100000,
              "solver iterations per optimisation"),
      number("backend", "max_solver_time_s", [](Config& c) { return &c.localization.backend.max_solver_time_s; }, 1e-3,
             3600, "the time budget of one optimisation"),
      integer("backend", "keyframe_stride", [](Config& c) { return &c.localization.backend.keyframe_stride; }, 1, 100000,
              "the optimisation solves for every this-many-th keyframe (and closures' ones); those between follow"),
      // [daemon]
      choice("daemon", "role", {"full", "edge", "server"}, [](const Config& c) { return static_cast<int>(c.daemon.role); },
             [](Config& c, int i) { c.daemon.role = static_cast<DaemonParams::Role>(i); },
             "what this process runs: everything (full), a robot's front end publishing its batches over DDS (edge), "
             "or localization and the map fed by edges (server; its robots have no input)"),
      integer("daemon", "dds_domain", [](Config& c) { return &c.daemon.dds_domain; }, 0, 232,
              "edge, server: the DDS domain id"),
      string("daemon", "dds_interface", [](Config& c) { return &c.daemon.dds_interface; },
             "edge, server: the address or interface DDS speaks on (discovery by unicast to it)"),
      boolean("daemon", "dds_int8_descriptors", [](Config& c) { return &c.daemon.dds_int8_descriptors; },
              "edge: descriptors as int8 with one scale per view on the wire"),
      boolean("daemon", "dds_samples", [](Config& c) { return &c.daemon.dds_samples; },
              "edge: the views' point samples on the wire (closures are refined on them)"),
      boolean("daemon", "dds_samples_once", [](Config& c) { return &c.daemon.dds_samples_once; },
              "edge: a segment's sample only with its first view and once it has twice the points (the server keeps the last)"),
      integer("daemon", "dds_outbox_batches", [](Config& c) { return &c.daemon.dds_outbox_batches; }, 1, 10000000,
              "edge: batches per robot held in memory until a server has them; beyond, spooled to state_dir"),
      integer("daemon", "dds_outbox_disk_mb", [](Config& c) { return &c.daemon.dds_outbox_disk_mb; }, 0, 10000000,
              "edge: the spool file's bound per robot (MB); beyond memory and spool, batches are lost"),
      number("daemon", "dds_ack_wait_s", [](Config& c) { return &c.daemon.dds_ack_wait_s; }, 0, 1e6,
             "edge: once its streams ended, how long it waits with no server acknowledging them before it exits"),
      boolean("daemon", "dds_record_batches", [](Config& c) { return &c.daemon.dds_record_batches; },
              "edge: also record every robot's batches to state_dir/batches-<robot>.smbt (perf_server replays them)"),
      integer("daemon", "dds_max_robots", [](Config& c) { return &c.daemon.dds_max_robots; }, 0, 100000,
              "server: robots beyond its [[robot]]s that edges may bring, each announced by its first batch; 0: only its [[robot]]s"),
      string("daemon", "state_dir", [](Config& c) { return &c.daemon.state_dir; },
             "snapshots, localizations.jsonl, latency.json"),
      string("daemon", "socket", [](Config& c) { return &c.daemon.socket; },
             "live input: a UNIX stream socket path (shorter than 108 bytes); empty: none"),
      integer("daemon", "max_points_per_frame", [](Config& c) { return &c.daemon.max_points_per_frame; }, 1, 100000000,
              "larger socket frames are refused from their header"),
      choice("daemon", "rate", {"recorded", "fast"}, [](const Config& c) { return static_cast<int>(c.daemon.rate); },
             [](Config& c, int i) { c.daemon.rate = static_cast<DaemonParams::Rate>(i); },
             "replay folders at their recorded time stamps, or as fast as possible (then in segmap replay's order)"),
      integers("daemon", "cpus", [](Config& c) { return &c.daemon.cpus; }, 0, 4095,
               "robot i's thread runs on cpus[i % size]; empty: unpinned"),
      integer("daemon", "localization_cpu", [](Config& c) { return &c.daemon.localization_cpu; }, -1, 4095,
              "the localization thread's CPU; -1: unpinned"),
      integer("daemon", "queue_capacity", [](Config& c) { return &c.daemon.queue_capacity; }, 1, 100000,
              "segment batches per robot queue"),
      choice("daemon", "drop_policy", {"drop_oldest", "drop_newest"},
             [](const Config& c) { return static_cast<int>(c.daemon.drop_policy); },
             [](Config& c, int i) { c.daemon.drop_policy = static_cast<DaemonParams::DropPolicy>(i); },
             "what a full robot queue drops"),
      number("daemon", "stale_after_s", [](Config& c) { return &c.daemon.stale_after_s; }, 0, 3600,
             "live robots: a frame whose turn comes (front end, then localization) longer than this after it was "
             "received is dropped as stale and counted; 0: no bound"),
      number("daemon", "merge_wait_s", [](Config& c) { return &c.daemon.merge_wait_s; }, 0, 3600,
             "live: how long localization waits for a robot that may still send an older batch (latency against order)"),
      boolean("daemon", "optimise_in_background", [](Config& c) { return &c.daemon.optimise_in_background; },
              "optimise the pose graph on its own thread, never holding up localization"),
      number("daemon", "snapshot_interval_s", [](Config& c) { return &c.daemon.snapshot_interval_s; }, 0, 1e6,
             "map snapshots this often; 0: only at shutdown", live),
      integer("daemon", "snapshots_kept", [](Config& c) { return &c.daemon.snapshots_kept; }, 1, 1000,
              "snapshots kept in state_dir"),
      number("daemon", "report_interval_s", [](Config& c) { return &c.daemon.report_interval_s; }, 0.1, 1e6,
             "latency report to the log, JSON and Prometheus textfile this often", live),
      choice("daemon", "log_level", kLogLevels,
             [](const Config& c) {
               const auto it = std::find(kLogLevels.begin(), kLogLevels.end(), c.daemon.log_level);
               return static_cast<int>(it - kLogLevels.begin());
             },
             [](Config& c, int i) { c.daemon.log_level = kLogLevels[static_cast<size_t>(i)]; }, "the log's level", live),
      string("daemon", "events", [](Config& c) { return &c.daemon.events; },
             "localizations as JSON lines; empty: state_dir/localizations.jsonl", live),
      string("daemon", "latency_json", [](Config& c) { return &c.daemon.latency_json; },
             "the latency report; empty: state_dir/latency.json", live),
      string("daemon", "prometheus_textfile", [](Config& c) { return &c.daemon.prometheus_textfile; },
             "the latency report as a Prometheus textfile; empty: none", live),
      string("daemon", "export_ply", [](Config& c) { return &c.daemon.export_ply; },
             "SIGUSR1's map reconstruction; empty: state_dir/map.ply", live),
      number("daemon", "export_threshold", [](Config& c) { return &c.daemon.export_threshold; }, 0.01, 1.0,
             "decoder probability at which a voxel of the export becomes a point", live),
  };
}

std::string number_text(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

const std::vector<ConfigKey>& config_schema() {
  static const std::vector<ConfigKey> schema = make_schema();
  return schema;
}

const ConfigKey* find_config_key(const std::string& section_key) {
  for (const ConfigKey& k : config_schema())
    if (k.name() == section_key) return &k;
  return nullptr;
}

std::string config_value_text(const ConfigKey& k, const Config& c) {
  Config& m = const_cast<Config&>(c);  // the accessors point into the Config; nothing is written
  switch (k.type) {
    case Type::kNumber: return number_text(*k.number(m));
    case Type::kInteger: return std::to_string(*k.integer(m));
    case Type::kBoolean: return *k.boolean(m) ? "true" : "false";
    case Type::kString: return "\"" + *k.string(m) + "\"";
    case Type::kChoice: return "\"" + k.choices[static_cast<size_t>(k.get_choice(c))] + "\"";
    case Type::kIntegers: {
      std::string s = "[";
      for (int v : *k.integers(m)) s += (s.size() > 1 ? ", " : "") + std::to_string(v);
      return s + "]";
    }
  }
  return "";
}

void copy_config_value(const ConfigKey& k, const Config& from, Config* to) {
  Config& f = const_cast<Config&>(from);  // read only
  switch (k.type) {
    case Type::kNumber: *k.number(*to) = *k.number(f); break;
    case Type::kInteger: *k.integer(*to) = *k.integer(f); break;
    case Type::kBoolean: *k.boolean(*to) = *k.boolean(f); break;
    case Type::kString: *k.string(*to) = *k.string(f); break;
    case Type::kChoice: k.set_choice(*to, k.get_choice(from)); break;
    case Type::kIntegers: *k.integers(*to) = *k.integers(f); break;
  }
}

std::string config_reference_markdown() {
  const Config defaults;
  std::string md =
      "# Configuration reference\n\n"
      "Generated from the configuration schema (`core/config/schema.cpp`) by `segmap config-reference`; a test "
      "fails when this page and the schema disagree.\n\n"
      "Every key is optional: an absent key keeps its default. Unknown sections and keys, wrong types and values "
      "out of range are refused with `file:line: section.key: reason`. `segmap` and `segmapd` take the file with "
      "`--config`; `segmapd --check-config` checks one. *Live* keys are applied by a running `segmapd` on SIGHUP; "
      "a change of any other key is logged as needing a restart and the running value stays.\n";
  std::string section;
  for (const ConfigKey& k : config_schema()) {
    if (k.section != section) {
      section = k.section;
      md += "\n## [" + section + "]\n\n| key | default | range | live | meaning |\n|---|---|---|---|---|\n";
    }
    std::string range;
    switch (k.type) {
      case Type::kNumber: range = "[" + number_text(k.lo) + ", " + number_text(k.hi) + "]"; break;
      case Type::kInteger: range = "integer in [" + number_text(k.lo) + ", " + number_text(k.hi) + "]"; break;
      case Type::kBoolean: range = "true, false"; break;
      case Type::kString: range = "a string"; break;
      case Type::kIntegers: range = "integers in [" + number_text(k.lo) + ", " + number_text(k.hi) + "]"; break;
      case Type::kChoice:
        for (const auto& c : k.choices) range += (range.empty() ? "" : ", ") + ("`\"" + c + "\"`");
        break;
    }
    std::string value = config_value_text(k, defaults);
    md += "| `" + k.key + "` | `" + value + "` | " + range + " | " + (k.live ? "yes" : "no") + " | " + k.doc + " |\n";
  }
  md +=
      "\n## [[robot]]\n\nOne table per robot of `segmapd`, in order (the index is its id); none is live.\n\n"
      "| key | default | meaning |\n|---|---|---|\n"
      "| `name` | `\"robot_<index>\"` | logs and metric labels; unique |\n"
      "| `dir` | `\"\"` | replay this KITTI-layout folder |\n"
      "| `recording` | `\"\"` | or replay this ROS 2 MCAP recording: `FILE.mcap`, or `FILE.mcap#/NS` for the topics under /NS; "
      "neither `dir` nor `recording`: live, over `daemon.socket` |\n"
      "| `points_topic` | found | the recording's `sensor_msgs/msg/PointCloud2` topic; default: the only one (under /NS) |\n"
      "| `odometry_topic` | found | its `nav_msgs/msg/Odometry` topic, or `/tf`; default: the only Odometry topic, else /tf |\n"
      "| `frame` | the clouds' | with `/tf`: the robot's frame; default: the clouds' frame, or its parent in /tf_static |\n"
      "| `start_offset_s` | `0` | replay: start this long after the daemon, in [0, 1e+06] |\n"
      "| `odometry` | `[odometry] source` | `\"file\"` or `\"icp\"`: where this robot's poses come from |\n";
  return md;
}

}  // namespace segmap
