#pragma once
// The whole configuration, parsed and validated in one place. Every stage's
// Params struct keeps its documented defaults; a TOML file overrides them.
// Unknown sections or keys, wrong types and out-of-range values are rejected
// with "file:line: section.key: reason".
#include <map>
#include <string>
#include <vector>

#include "core/common/result.hpp"
#include "core/odometry/icp_odometry.hpp"
#include "core/pipeline/front_end.hpp"
#include "core/pipeline/localizer.hpp"

namespace segmap {

// Where a robot's poses come from: its recorded odometry (odometry.txt, else
// poses.txt), or ICP scan-to-map registration of its scans (docs/odometry.md).
struct OdometryParams {
  enum class Source { kFile, kIcp };
  Source source = Source::kFile;
  IcpOdometryParams icp;
};

// One robot of the daemon ([[robot]] tables, in order; the index is its id).
struct RobotInput {
  const std::string& replayed() const { return dir.empty() ? recording : dir; }  // empty: live
  std::string name;               // logs and metric labels; default "robot_<index>"
  std::string dir;                // replay from this KITTI-layout folder...
  std::string recording;          // ...or this ROS 2 MCAP recording (FILE.mcap[#/NS]); neither: live, over the socket
  std::string points_topic, odometry_topic, frame;  // the recording's topics (io::RecordingTopics); empty: found
  double start_offset_s = 0.0;    // replay: start this long after the daemon
  // Where its poses come from; unset: [odometry] source.
  bool odometry_set = false;
  OdometryParams::Source odometry = OdometryParams::Source::kFile;
};

// segmapd ([daemon]); paths are relative to the working directory, empty
// output paths fall back to files in state_dir.
struct DaemonParams {
  // What this process runs (docs/fleet.md): everything (full); a robot's
  // front end and description, its batches published over DDS (edge); or
  // localization and the map, fed over DDS by edges (server: its [[robot]]
  // tables, with no input of their own, name robots it expects; others are
  // taken as their edges announce them, up to dds_max_robots).
  enum class Role { kFull, kEdge, kServer };
  Role role = Role::kFull;
  int dds_domain = 0;                   // edge, server: the DDS domain id
  std::string dds_interface = "127.0.0.1";  // edge, server: the interface DDS speaks on (unicast discovery)
  bool dds_int8_descriptors = false;    // edge: descriptors as int8 on the wire (a quarter of their bytes)
  bool dds_samples = true;              // edge: the views' point samples on the wire (verification's ICP)
  bool dds_samples_once = false;        // edge: a segment's sample with its first view, again once it doubled (dds/samples.hpp)
  // edge: each robot's batches are held until a server has them for good
  // (docs/fleet.md): this many in memory, then up to dds_outbox_disk_mb in a
  // spool file in state_dir; beyond both, batches are lost (counted).
  int dds_outbox_batches = 600;
  int dds_outbox_disk_mb = 1024;
  // edge: once its streams have ended (or it is told to stop), how long it
  // waits with no server acknowledging its robots before it exits saying what
  // is not delivered (a server that refuses them does not count).
  double dds_ack_wait_s = 30.0;
  // edge: every batch of each robot also recorded to
  // state_dir/batches-<robot>.smbt (core/io/batch_file.hpp), the stream a
  // server can be fed again (perf_server) or examined (segmap batches).
  bool dds_record_batches = false;
  // server: robots beyond its [[robot]]s that edges may bring, each announced
  // by its first batch (docs/fleet.md); 0: only its [[robot]]s are taken.
  int dds_max_robots = 256;
  std::string state_dir = "/var/lib/segmap";  // snapshots, localizations.jsonl, latency.json
  std::string socket;                         // live input (UNIX stream socket); empty: none
  int max_points_per_frame = 400000;          // larger frames are refused from their header
  enum class Rate { kRecorded, kFast };
  Rate rate = Rate::kRecorded;                // replay at the recorded time stamps, or as fast as possible
  std::vector<int> cpus;                      // robot i runs on cpus[i % size]; empty: unpinned
  int localization_cpu = -1;                  // -1: unpinned
  int queue_capacity = 32;                    // segment batches per robot queue
  // Live robots: a frame whose turn comes this long after it was received (in
  // the robot's input queue, or as a batch before localization) is dropped as
  // stale and counted, so that what is kept stays within it. 0: no bound.
  double stale_after_s = 1.0;
  enum class DropPolicy { kDropOldest, kDropNewest };
  DropPolicy drop_policy = DropPolicy::kDropOldest;  // when a robot's queue is full
  // Localization takes the robots' batches in time order. A fast replay
  // waits for every running robot (the order, and so the result, equals
  // `segmap replay`'s); otherwise it waits at most this long for a robot
  // that may still send an older batch (latency against order). 0: the
  // oldest batch queued goes at once; robots scanning at the same instants
  // then go in the order their batches were ready. The order decides only
  // which of the others' segments are in the map when a batch is matched:
  // waiting for it cost five robots on two cores 15 ms of every batch's
  // latency (perf_latency).
  double merge_wait_s = 0.0;
  // The pose graph optimises on its own thread, so a long optimisation never
  // holds up localization; false: inside each localization (as segmap replay).
  bool optimise_in_background = true;
  double snapshot_interval_s = 60.0;          // 0: only at shutdown
  int snapshots_kept = 3;
  double report_interval_s = 10.0;            // latency report to the log, JSON and Prometheus textfile
  std::string log_level = "info";             // trace, debug, info, warn, error
  std::string events;                         // localizations as JSON lines; default state_dir/localizations.jsonl
  std::string latency_json;                   // default state_dir/latency.json
  std::string prometheus_textfile;            // empty: none (e.g. /var/lib/node_exporter/segmap.prom)
  std::string export_ply;                     // SIGUSR1's map reconstruction; default state_dir/map.ply
  // Decoder probability at which a voxel of the export becomes a point: the
  // reference's 0.75; lower decodes more of each segment and invents more
  // (docs/training.md, the evaluation's reconstruction_by_threshold).
  double export_threshold = 0.75;
  bool IsValid(std::string* error) const;
};

struct Config {
  OdometryParams odometry;
  FrontEndParams front_end;
  LocalizerParams localization;
  DaemonParams daemon;
  std::vector<RobotInput> robots;
  // "section.key" -> line, of every key the file set (the daemon's SIGHUP
  // compares two files key by key).
  std::map<std::string, std::string> set_keys;
  std::map<std::string, std::string> key_lines;  // "section.key" -> line number, for messages after parsing
};

// The keys SIGHUP applies while running; a change of any other key is
// reported as needing a restart.
bool reloadable_key(const std::string& section_key);

Result<Config> load_config(const std::string& path);
Result<Config> parse_config(const std::string& text, const std::string& name);

}  // namespace segmap
