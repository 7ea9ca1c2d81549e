#pragma once
// segmapd's insides, shared by the files of its threads (daemon.cpp: start,
// stop, reload, reports; robot_thread.cpp; localization_thread.cpp, with the
// optimiser; writer_thread.cpp): the messages between the threads, a robot's
// state, and Daemon::Impl. Not part of the daemon's interface.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <sstream>
#include <thread>

#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/config/schema.hpp"
#include "core/io/recording.hpp"
#include "core/io/ply.hpp"
#include "core/pipeline/reconstruction.hpp"
#include "core/pipeline/robot.hpp"
#include "core/pipeline/schedule.hpp"
#include "daemon/drop_queue.hpp"
#include "dds/transport.hpp"
#include "dds/wire.hpp"
#include "daemon/snapshots.hpp"
#include "daemon/socket_input.hpp"
#include "daemon/wakeup.hpp"
#include "daemon/daemon.hpp"

namespace segmap::daemon {
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
inline int64_t now_ns() { return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count(); }
inline double seconds_between(int64_t a, int64_t b) { return static_cast<double>(b - a) * 1e-9; }

inline std::string or_default(const std::string& path, const std::string& dir, const char* file) {
  return path.empty() ? (fs::path(dir) / file).string() : path;
}

// One scan's batch on its way to localization.
struct BatchMsg {
  SegmentBatch batch;
  int64_t arrived_ns = 0;   // the scan was due (replay) or received (socket)
  int64_t enqueued_ns = 0;
  uint64_t wire_seq = 0;    // server: its seq on its edge's stream
  int64_t sent_ns = 0;      // server: when its edge published it, on this clock (0: as arrived_ns)
};

// Socket -> robot: a parsed frame and when it was complete.
struct LiveFrame {
  Frame frame;
  int64_t received_ns = 0;
};

// Localization -> robot: where the pose graph now puts the robot's odometry frame.
struct Correction {
  Eigen::Isometry3d world_T_odometry = Eigen::Isometry3d::Identity();
  double time = 0;
};

// Main -> localization: what SIGHUP may change.
struct Control {
  LocalizerParams localization;
  std::string events_path, export_path;
  double export_threshold = 0.75;
  double snapshot_interval_s = 0;
};

// Localization -> writer.
struct WriteJob {
  enum class Kind { kSnapshot, kExport } kind = Kind::kSnapshot;
  std::string map_bytes;
  LocalizerParams localization;  // export: what the map is read back with (the settings of the moment)
  std::string path;         // export
  float threshold = 0.75f;  // export: decoder probability of a point
  std::vector<StreamPosition> streams;  // snapshot (server): how far each edge's stream is in it
};

struct Histograms {
  std::array<LatencyHistogram, static_cast<size_t>(Stage::kCount)> stage;
  void record(Stage s, double seconds) { stage[static_cast<size_t>(s)].record(seconds); }
  void record_ms(Stage s, double ms) { record(s, ms * 1e-3); }
};

struct Robot {
  Robot(const RobotInput& in, int id, const DaemonParams& d)
      : input(in), id(id), out(static_cast<size_t>(d.queue_capacity), d.drop_policy),
        corrections(8, DaemonParams::DropPolicy::kDropOldest),
        live(static_cast<size_t>(d.queue_capacity), d.drop_policy) {}
  RobotInput input;
  int id;                    // pose graph robot id
  bool remote = false;       // server: an edge runs its front end; its batches come over DDS
  io::Recording seq;         // replay
  std::unique_ptr<RobotPipeline> pipeline;
  DropQueue<BatchMsg> out;
  DropQueue<Correction> corrections;
  DropQueue<LiveFrame> live;  // socket -> this robot
  // Rung by the socket thread after a live frame, by localization after it
  // takes a batch (room in `out`), and on stop.
  Wakeup wake;
  std::thread thread;
  // Written by the robot thread.
  std::atomic<bool> finished{false};
  std::atomic<int64_t> heartbeat_ns{0};
  std::atomic<uint64_t> scans{0}, bad_scans{0}, odometry_skipped{0};
  std::atomic<uint64_t> stale_frames{0}, stale_batches{0};  // live: dropped for waiting longer than stale_after_s
  Histograms robot_stages;   // robot thread's stages
  // Written by the localization thread.
  Histograms loc_stages;
  std::atomic<uint64_t> batches{0};
  std::vector<SegmentMerge> carried_merges;   // from dropped batches
  std::vector<SegmentId> carried_retired;
  double last_time = -1e300;                  // of the last batch localized
  BatchMsg* head = nullptr;                   // this round's queue head
  bool was_running = false;                   // this round's running()
  // Written by the socket thread (server: by the DDS thread, 1 until the edge's end of stream).
  std::atomic<int> connections{0};
  // Server: the edge's stream. The last batch taken (the DDS thread), the
  // last localized or dropped (localization), the last in a written snapshot
  // (the writer); the end of stream's seq once taken (the DDS thread).
  uint64_t wire_seq = 0;
  uint64_t applied_seq = 0;
  std::atomic<uint64_t> persisted_seq{0};
  uint64_t end_seq = 0, end_after = 0;  // and the last batch taken before it
  std::string refusal;                  // why its batches are refused (the DDS thread); empty: taken
  bool is_live() const { return input.replayed().empty(); }
  // Still able to send a batch: replaying, or a sender is connected.
  bool running() const {
    return is_live() ? connections.load(std::memory_order_relaxed) > 0 : !finished.load(std::memory_order_acquire);
  }
};

// The daemon's robots in the order they joined: the config's [[robot]]s at
// start, then (server) the robots its edges announce with their first batch,
// added by the DDS thread while the others read. Slots never move and the
// table never shrinks: a reader sees every robot added before its size()
// (release/acquire), complete.
class RobotTable {
 public:
  using Slots = std::vector<std::unique_ptr<Robot>>;
  void reserve(size_t capacity) { slots_.resize(capacity); }
  size_t capacity() const { return slots_.size(); }
  size_t size() const { return size_.load(std::memory_order_acquire); }
  bool empty() const { return size() == 0; }
  const std::unique_ptr<Robot>& operator[](size_t k) const { return slots_[k]; }
  Slots::const_iterator begin() const { return slots_.begin(); }
  Slots::const_iterator end() const { return slots_.begin() + static_cast<std::ptrdiff_t>(size()); }
  // One thread adds (create(), then the server's DDS thread). False when full.
  bool add(std::unique_ptr<Robot> r) {
    const size_t n = size_.load(std::memory_order_relaxed);
    if (n == slots_.size()) return false;
    slots_[n] = std::move(r);
    size_.store(n + 1, std::memory_order_release);
    return true;
  }

 private:
  Slots slots_;
  std::atomic<size_t> size_{0};
};

// The longest a waiting thread goes without beating its heartbeat.
inline constexpr std::chrono::milliseconds kHeartbeatPeriod{20};

inline void sleep_until_or_stop(int64_t deadline_ns, const std::atomic<bool>& stop, std::atomic<int64_t>& heartbeat,
                                Wakeup& wake) {
  while (!stop.load(std::memory_order_relaxed)) {
    const int64_t now = now_ns();
    heartbeat.store(now, std::memory_order_relaxed);
    if (now >= deadline_ns) return;
    wake.wait_for(std::min<std::chrono::nanoseconds>(std::chrono::nanoseconds(deadline_ns - now), kHeartbeatPeriod));
  }
}

// edge, server: the DDS participant and the two topics of a role: an edge
// writes batches and reads corrections, a server the other way round.
struct FleetLink {
  wire::Participant participant;
  wire::Endpoint batches, corrections, acks;
};

struct Daemon::Impl {
  Config config;
  std::string config_path;
  std::shared_ptr<spdlog::logger> log;
  DescriptorModel model;
  bool state_conflict = false;  // start() found a foreign map in state_dir
  RobotTable robots;
  std::unique_ptr<Localizer> localizer;
  SnapshotStore snapshots;
  std::unique_ptr<SocketInput> socket;
  std::unique_ptr<FleetLink> fleet;  // edge, server
  int first_robot = 0;
  // Server: the edges' streams the loaded map holds (an announced robot takes
  // its own on), and the pose-graph id the next announced robot gets.
  std::vector<StreamPosition> loaded_streams;
  int next_robot_id = 0;

  std::atomic<bool> stop_socket{false}, stop_inputs{false}, stop_localization{false}, stop_writer{false};
  std::atomic<bool> localization_idle_done{false}, export_requested{false};
  std::atomic<int64_t> localization_heartbeat{0}, writer_heartbeat{0};
  std::atomic<uint64_t> localizations{0}, map_segments{0}, snapshots_written{0}, snapshot_failures{0};
  DropQueue<Control> control{4, DaemonParams::DropPolicy::kDropOldest};
  DropQueue<WriteJob> jobs{2, DaemonParams::DropPolicy::kDropNewest};  // snapshots, for the writer
  // Exports, on their own thread: a reconstruction takes seconds on a large
  // map, and snapshots must not wait behind it (perf_crash measured a kill
  // during one losing 1.6 s of a 0.25 s snapshot interval).
  DropQueue<WriteJob> exports{1, DaemonParams::DropPolicy::kDropNewest};
  std::atomic<bool> stop_exporter{false};
  // The pose graph's optimisation, off the localization thread: one job in flight.
  struct OptimisedGraph {
    PoseGraph graph{BackendParams{}};
    double seconds = 0;
  };
  DropQueue<PoseGraph> optimise_jobs{1, DaemonParams::DropPolicy::kDropNewest};
  DropQueue<OptimisedGraph> optimised{1, DaemonParams::DropPolicy::kDropNewest};
  std::atomic<bool> stop_optimiser{false};
  // Doorbells of the consumer threads (wakeup.hpp); drained_wake: stop() waits on it for localization to drain.
  Wakeup localization_wake, optimiser_wake, writer_wake, exporter_wake, drained_wake;
  std::atomic<int64_t> optimiser_heartbeat{0};
  Histograms optimiser_stages;  // written by the optimiser thread
  std::thread localization_thread, writer_thread, exporter_thread, socket_thread, optimiser_thread;
  // edge: the uplink (batches out, corrections in); server: the downlink (the other way round).
  std::thread fleet_thread;
  std::atomic<bool> stop_fleet{false};
  std::atomic<int64_t> fleet_heartbeat{0};
  std::atomic<uint64_t> wire_refused{0}, wire_unknown_robot{0};
  // Server: batches an edge sent again that it holds (dropped), ones ahead of
  // one still coming (dropped: the edge sends again from the gap), and ones
  // an edge's outbox lost (never coming).
  std::atomic<uint64_t> wire_repeats{0}, wire_ahead{0}, wire_lost{0};
  uint64_t incarnation = 0;  // server: this process's, in its acknowledgements
  size_t undelivered = 0;    // edge: batches no server acknowledged before it gave up (uplink, then stop())
  Daemon::OnLocalization on_localization;
  bool started = false, stopped = false;

  Impl(const Config& c, std::string path, std::shared_ptr<spdlog::logger> l)
      : config(c), config_path(std::move(path)), log(std::move(l)),
        snapshots(c.daemon.state_dir, c.daemon.snapshots_kept) {}

  Control control_from(const Config& c) const {
    return {c.localization, or_default(c.daemon.events, c.daemon.state_dir, "localizations.jsonl"),
            or_default(c.daemon.export_ply, c.daemon.state_dir, "map.ply"), c.daemon.export_threshold,
            c.daemon.snapshot_interval_s};
  }

  // robot_thread.cpp
  void robot_loop(Robot& r);
  // localization_thread.cpp
  void localization_loop(Control ctl);
  void send_corrections(double time);
  std::string localization_json(const Localization& loc) const;
  void optimiser_loop();
  // fleet_thread.cpp
  bool is_edge() const { return config.daemon.role == DaemonParams::Role::kEdge; }
  bool is_server() const { return config.daemon.role == DaemonParams::Role::kServer; }
  Status open_fleet();
  void uplink_loop();
  void downlink_loop();
  // Server: a remote robot's stream, taken on where the loaded map holds it
  // (the same pose-graph robot, its segment ids); its edge is then expected
  // until its end of stream (a fast replay waits for it).
  void expect_edge(Robot& r);
  // Server: a robot its edge announced (its first batch): a slot in `robots`,
  // its stream taken on where the loaded map holds one. Null when full.
  Robot* announce_robot(const std::string& name);
  // Server: what the edges may forget: each remote robot's seq in the newest
  // snapshot (or taken, when no snapshots are written), and its end of
  // stream once everything before it is.
  void publish_acks();
  std::vector<StreamPosition> stream_positions() const;
  // writer_thread.cpp
  void writer_loop();
  void exporter_loop();
  bool write_snapshot(const std::string& bytes, const std::vector<StreamPosition>& streams = {});
  void export_map(const WriteJob& job);
};

}  // namespace segmap::daemon
