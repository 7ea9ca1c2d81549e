#include "daemon/daemon.hpp"

#include <pthread.h>
#include <sched.h>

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
#include "core/io/kitti.hpp"
#include "core/io/ply.hpp"
#include "core/pipeline/reconstruction.hpp"
#include "core/pipeline/robot.hpp"
#include "core/pipeline/schedule.hpp"
#include "daemon/drop_queue.hpp"
#include "daemon/snapshots.hpp"
#include "daemon/socket_input.hpp"
#include "daemon/wakeup.hpp"

namespace segmap::daemon {
namespace fs = std::filesystem;
namespace {

using Clock = std::chrono::steady_clock;
int64_t now_ns() { return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count(); }
double seconds_between(int64_t a, int64_t b) { return static_cast<double>(b - a) * 1e-9; }

std::string or_default(const std::string& path, const std::string& dir, const char* file) {
  return path.empty() ? (fs::path(dir) / file).string() : path;
}

// One scan's batch on its way to localization.
struct BatchMsg {
  SegmentBatch batch;
  int64_t arrived_ns = 0;   // the scan was due (replay) or received (socket)
  int64_t enqueued_ns = 0;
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
  io::KittiSequence seq;     // replay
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
  Histograms robot_stages;   // robot thread's stages
  // Written by the localization thread.
  Histograms loc_stages;
  std::atomic<uint64_t> batches{0};
  std::vector<SegmentMerge> carried_merges;   // from dropped batches
  std::vector<SegmentId> carried_retired;
  double last_time = -1e300;                  // of the last batch localized
  BatchMsg* head = nullptr;                   // this round's queue head
  bool was_running = false;                   // this round's running()
  // Written by the socket thread.
  std::atomic<int> connections{0};
  bool is_live() const { return input.dir.empty(); }
  // Still able to send a batch: replaying, or a sender is connected.
  bool running() const {
    return is_live() ? connections.load(std::memory_order_relaxed) > 0 : !finished.load(std::memory_order_acquire);
  }
};

void pin(std::thread& t, int cpu, const std::string& what, spdlog::logger& log) {
  if (cpu < 0) return;
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  if (sched_getaffinity(0, sizeof allowed, &allowed) != 0 || cpu >= CPU_SETSIZE || !CPU_ISSET(cpu, &allowed)) {
    log.warn("{}: CPU {} is not in this process's affinity set; running unpinned", what, cpu);
    return;
  }
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  if (pthread_setaffinity_np(t.native_handle(), sizeof set, &set) != 0)
    log.warn("{}: could not pin to CPU {}; running unpinned", what, cpu);
  else
    log.info("{}: pinned to CPU {}", what, cpu);
}

// The longest a waiting thread goes without beating its heartbeat.
constexpr std::chrono::milliseconds kHeartbeatPeriod{20};

void sleep_until_or_stop(int64_t deadline_ns, const std::atomic<bool>& stop, std::atomic<int64_t>& heartbeat,
                         Wakeup& wake) {
  while (!stop.load(std::memory_order_relaxed)) {
    const int64_t now = now_ns();
    heartbeat.store(now, std::memory_order_relaxed);
    if (now >= deadline_ns) return;
    wake.wait_for(std::min<std::chrono::nanoseconds>(std::chrono::nanoseconds(deadline_ns - now), kHeartbeatPeriod));
  }
}

}  // namespace

const char* stage_name(Stage s) {
  static const char* names[] = {"ingest", "odometry", "filter",   "voxel",  "segment",  "preprocess",
                                "describe", "queue_wait", "match", "verify", "optimise", "end_to_end"};
  return names[static_cast<size_t>(s)];
}

struct Daemon::Impl {
  Config config;
  std::string config_path;
  std::shared_ptr<spdlog::logger> log;
  DescriptorModel model;
  bool state_conflict = false;  // start() found a foreign map in state_dir
  std::vector<std::unique_ptr<Robot>> robots;
  std::unique_ptr<Localizer> localizer;
  SnapshotStore snapshots;
  std::unique_ptr<SocketInput> socket;
  int first_robot = 0;

  std::atomic<bool> stop_socket{false}, stop_inputs{false}, stop_localization{false}, stop_writer{false};
  std::atomic<bool> localization_idle_done{false}, export_requested{false};
  std::atomic<int64_t> localization_heartbeat{0}, writer_heartbeat{0};
  std::atomic<uint64_t> localizations{0}, map_segments{0}, snapshots_written{0}, snapshot_failures{0};
  DropQueue<Control> control{4, DaemonParams::DropPolicy::kDropOldest};
  DropQueue<WriteJob> jobs{2, DaemonParams::DropPolicy::kDropNewest};
  // The pose graph's optimisation, off the localization thread: one job in flight.
  struct OptimisedGraph {
    PoseGraph graph{BackendParams{}};
    double seconds = 0;
  };
  DropQueue<PoseGraph> optimise_jobs{1, DaemonParams::DropPolicy::kDropNewest};
  DropQueue<OptimisedGraph> optimised{1, DaemonParams::DropPolicy::kDropNewest};
  std::atomic<bool> stop_optimiser{false};
  // Doorbells of the consumer threads (wakeup.hpp); drained_wake: stop() waits on it for localization to drain.
  Wakeup localization_wake, optimiser_wake, writer_wake, drained_wake;
  std::atomic<int64_t> optimiser_heartbeat{0};
  Histograms optimiser_stages;  // written by the optimiser thread
  std::thread localization_thread, writer_thread, socket_thread, optimiser_thread;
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

  // ---- robot thread ----
  void robot_loop(Robot& r) {
    const bool fast = config.daemon.rate == DaemonParams::Rate::kFast;
    const int64_t start_ns = now_ns() + static_cast<int64_t>(r.input.start_offset_s * 1e9);
    size_t next = 0;
    LiveFrame live;
    auto handle = [&](const PointCloud& scan, double time, const Eigen::Isometry3d& recorded, int64_t arrived) {
      const SegmentBatch& b = r.pipeline->step(scan, time, recorded);
      const RobotStepTimes& t = r.pipeline->times();
      if (r.pipeline->uses_icp()) r.robot_stages.record_ms(Stage::kOdometry, t.odometry_ms);
      r.robot_stages.record_ms(Stage::kFilter, t.filter_ms);
      r.robot_stages.record_ms(Stage::kVoxel, t.voxel_ms);
      r.robot_stages.record_ms(Stage::kSegment, t.segment_ms);
      r.robot_stages.record_ms(Stage::kPreprocess, t.preprocess_ms);
      r.robot_stages.record_ms(Stage::kDescribe, t.describe_ms);
      r.odometry_skipped.store(r.pipeline->odometry_skipped(), std::memory_order_relaxed);
      BatchMsg msg{b, arrived, now_ns()};
      const bool ok = fast && !r.is_live() ? r.out.push_waiting(std::move(msg), stop_inputs, r.wake)
                                           : r.out.push(std::move(msg));
      localization_wake.ring();
      if (!ok && !stop_inputs.load(std::memory_order_relaxed))
        log->warn("{}: localization queue full, batch of scan at t={:.3f} dropped ({} so far)", r.input.name, time,
                  r.out.dropped());
      r.scans.fetch_add(1, std::memory_order_relaxed);
    };
    // On stop, a live robot still processes the frames it has accepted.
    while (!stop_inputs.load(std::memory_order_relaxed) || (r.is_live() && r.live.size() > 0)) {
      r.heartbeat_ns.store(now_ns(), std::memory_order_relaxed);
      r.out.flush();
      Correction c;
      while (r.corrections.try_pop(&c)) {
        log->debug("{}: corrected, odometry frame now at ({:.2f}, {:.2f}, {:.2f}) in the world", r.input.name,
                   c.world_T_odometry.translation().x(), c.world_T_odometry.translation().y(),
                   c.world_T_odometry.translation().z());
      }
      if (r.is_live()) {
        if (!r.live.try_pop(&live)) {
          r.wake.wait_for(kHeartbeatPeriod);
          continue;
        }
        // Ingest of a live frame: from parsed (socket thread) to taken up here.
        r.robot_stages.record(Stage::kIngest, seconds_between(live.received_ns, now_ns()));
        handle(live.frame.points, live.frame.time, live.frame.pose, live.received_ns);
        continue;
      }
      if (next >= r.seq.scan_files.size()) break;
      const size_t i = next++;
      const double t0 = r.seq.times.empty() ? 0.0 : r.seq.times.front();
      const double time = r.seq.times.empty() ? 0.1 * static_cast<double>(i) : r.seq.times[i];
      int64_t arrived = now_ns();
      if (!fast) {
        arrived = start_ns + static_cast<int64_t>((time - t0) * 1e9);
        sleep_until_or_stop(arrived, stop_inputs, r.heartbeat_ns, r.wake);
        if (stop_inputs.load(std::memory_order_relaxed)) break;
      }
      const int64_t read_start = now_ns();
      auto scan = io::read_kitti_bin(r.seq.scan_files[i]);
      if (!scan) {
        // A bad scan costs its frame, never the robot.
        r.bad_scans.fetch_add(1, std::memory_order_relaxed);
        log->error("{}: {} (scan skipped)", r.input.name, scan.error());
        continue;
      }
      r.robot_stages.record(Stage::kIngest, seconds_between(read_start, now_ns()));
      const Eigen::Isometry3d recorded = r.pipeline->uses_icp()      ? Eigen::Isometry3d::Identity()
                                         : !r.seq.odometry.empty()   ? r.seq.odometry[i]
                                                                     : r.seq.poses[i];
      handle(*scan, time, recorded, fast ? read_start : arrived);
    }
    // A batch the full queue made us hold goes in before we say we are done.
    while (!r.out.flush() && !stop_inputs.load(std::memory_order_relaxed)) {
      localization_wake.ring();
      sleep_until_or_stop(now_ns() + 20'000'000, stop_inputs, r.heartbeat_ns, r.wake);
    }
    r.heartbeat_ns.store(now_ns(), std::memory_order_relaxed);
    r.finished.store(true, std::memory_order_release);
    localization_wake.ring();
    if (!r.is_live()) log->info("{}: replay done ({} scans)", r.input.name, r.scans.load());
  }

  // ---- localization thread ----
  // `ctl`: the live settings at the start; later ones come through `control`
  // (the running config is the main thread's: reload writes it).
  void localization_loop(Control ctl) {
    FILE* events = std::fopen(ctl.events_path.c_str(), "a");
    if (!events) log->error("{}: cannot open for appending; localizations only go to the log", ctl.events_path);
    int64_t last_snapshot = now_ns();
    const int64_t merge_wait_ns = static_cast<int64_t>(config.daemon.merge_wait_s * 1e9);
    const bool background_optimisation = config.daemon.optimise_in_background;
    const bool strict_order = config.daemon.rate == DaemonParams::Rate::kFast && !socket;
    BatchMsg msg;
    auto enqueue_job = [&](WriteJob::Kind kind, const std::string& path, double threshold) {
      WriteJob job{kind, localizer->serialize(), ctl.localization, path, static_cast<float>(threshold)};
      if (!jobs.push(std::move(job))) log->warn("writer busy: {} skipped", kind == WriteJob::Kind::kSnapshot ? "snapshot" : "export");
      writer_wake.ring();
    };
    bool optimising = false;
    double last_batch_time = 0;
    auto manage_optimisation = [&] {
      if (!background_optimisation) return;
      OptimisedGraph done;
      if (optimising && optimised.try_pop(&done)) {
        optimising = false;
        if (localizer->adopt_optimisation(done.graph)) send_corrections(last_batch_time);
      }
      if (!optimising && localizer->optimisation_pending()) {
        optimising = optimise_jobs.push(localizer->optimisation_job());
        optimiser_wake.ring();
      }
    };
    while (true) {
      const int64_t now = now_ns();
      localization_heartbeat.store(now, std::memory_order_relaxed);
      manage_optimisation();
      Control next_ctl;
      while (control.try_pop(&next_ctl)) {
        localizer->set_live_params(next_ctl.localization);
        if (next_ctl.events_path != ctl.events_path) {
          if (FILE* f = std::fopen(next_ctl.events_path.c_str(), "a")) {
            if (events) std::fclose(events);
            events = f;
          } else {
            log->error("{}: cannot open; keeping {}", next_ctl.events_path, ctl.events_path);
            next_ctl.events_path = ctl.events_path;
          }
        }
        ctl = next_ctl;
      }
      if (export_requested.exchange(false)) enqueue_job(WriteJob::Kind::kExport, ctl.export_path, ctl.export_threshold);
      if (ctl.snapshot_interval_s > 0 && seconds_between(last_snapshot, now) >= ctl.snapshot_interval_s) {
        enqueue_job(WriteJob::Kind::kSnapshot, "", 0);
        last_snapshot = now;
      }
      // The next batch in time order (ties: lower robot); wait for a robot
      // that is still running, but not beyond merge_wait.
      bool any_running = false;
      int64_t oldest_enqueued = now;
      for (size_t k = 0; k < robots.size(); ++k) {
        Robot& r = *robots[k];
        // Read before the queue: a robot that finishes in between has queued its last batch already.
        r.was_running = r.running();
        r.head = r.out.peek([&](const BatchMsg& dropped) {
          // Its descriptions are lost; its merges and retirements must not be.
          r.carried_merges.insert(r.carried_merges.end(), dropped.batch.merges.begin(), dropped.batch.merges.end());
          r.carried_retired.insert(r.carried_retired.end(), dropped.batch.retired.begin(), dropped.batch.retired.end());
        });
        any_running |= r.was_running || r.head != nullptr;
        if (r.head) oldest_enqueued = std::min(oldest_enqueued, r.head->enqueued_ns);
      }
      const int pick = earliest_robot(robots.size(), [&](size_t k) -> std::optional<double> {
        if (!robots[k]->head) return std::nullopt;
        return robots[k]->head->batch.time;
      });
      if (pick < 0) {
        if (!any_running && !socket) localization_idle_done.store(true, std::memory_order_release);
        drained_wake.ring();
        if (stop_localization.load(std::memory_order_relaxed)) break;
        localization_wake.wait_for(kHeartbeatPeriod);
        continue;
      }
      // A running robot without a queued batch may still send one older than
      // the pick (its last one was older): wait for it, in a fast replay as
      // long as it takes (the order then equals segmap replay's), otherwise
      // at most merge_wait_s (latency).
      const double pick_time = robots[static_cast<size_t>(pick)]->head->batch.time;
      bool wait = false;
      for (const auto& r : robots) wait |= !r->head && r->was_running && r->last_time < pick_time;
      if (wait && !stop_localization.load(std::memory_order_relaxed) &&
          (strict_order || now - oldest_enqueued < merge_wait_ns)) {
        const auto left = std::chrono::nanoseconds(strict_order ? INT64_MAX : merge_wait_ns - (now - oldest_enqueued));
        localization_wake.wait_for(std::min<std::chrono::nanoseconds>(left, kHeartbeatPeriod));
        continue;
      }
      Robot& r = *robots[static_cast<size_t>(pick)];
      r.out.try_pop(&msg);
      r.wake.ring();  // room in its queue for a batch it holds or waits to push
      SegmentBatch& b = msg.batch;
      r.last_time = b.time;
      if (!r.carried_merges.empty() || !r.carried_retired.empty()) {
        b.merges.insert(b.merges.begin(), r.carried_merges.begin(), r.carried_merges.end());
        b.retired.insert(b.retired.begin(), r.carried_retired.begin(), r.carried_retired.end());
        r.carried_merges.clear();
        r.carried_retired.clear();
      }
      const int64_t t0 = now_ns();
      r.loc_stages.record(Stage::kQueueWait, seconds_between(msg.enqueued_ns, t0));
      const auto& found = localizer->process(b);
      const LocalizerTimes& lt = localizer->last_times();
      r.loc_stages.record_ms(Stage::kMatch, lt.match_ms);
      r.loc_stages.record_ms(Stage::kVerify, lt.verify_ms);
      if (lt.optimise_ms > 0) r.loc_stages.record_ms(Stage::kOptimise, lt.optimise_ms);
      r.loc_stages.record(Stage::kEndToEnd, seconds_between(msg.arrived_ns, now_ns()));
      r.batches.fetch_add(1, std::memory_order_relaxed);
      map_segments.store(localizer->map().size(), std::memory_order_relaxed);
      for (const Localization& loc : found) {
        localizations.fetch_add(1, std::memory_order_relaxed);
        const std::string line = localization_json(loc);
        log->info("localization: {}", line);
        // The file removed (its folder too) while running: opened again where it belongs.
        if (std::error_code ec; events && !std::filesystem::exists(ctl.events_path, ec)) {
          std::fclose(events);
          ensure_parent_directory(ctl.events_path);
          events = std::fopen(ctl.events_path.c_str(), "a");
          if (!events) log->error("{}: cannot open again; localizations only go to the log", ctl.events_path);
          else log->warn("{}: was gone; opened again", ctl.events_path);
        }
        if (events) {
          std::fputs(line.c_str(), events);
          std::fputc('\n', events);
          std::fflush(events);
        }
        if (on_localization) on_localization(loc);
      }
      last_batch_time = b.time;
      // Every robot of the linked component may have moved.
      if (!found.empty() && !background_optimisation) send_corrections(b.time);
    }
    // The final map is optimised: wait for the job in flight, then once more
    // here if closures came after it.
    while (optimising) {
      localization_heartbeat.store(now_ns(), std::memory_order_relaxed);
      manage_optimisation();
      if (optimising) localization_wake.wait_for(kHeartbeatPeriod);
    }
    if (localizer->optimisation_pending()) {
      PoseGraph g = localizer->optimisation_job();
      g.optimise();
      localizer->adopt_optimisation(g);
    }
    if (events) std::fclose(events);
  }

  void send_corrections(double time) {
    for (auto& rr : robots) {
      const size_t n = localizer->graph().keyframes(rr->id);
      if (n == 0) continue;
      const NodeId last{rr->id, n - 1};
      Correction c;
      c.world_T_odometry = localizer->graph().pose(last) * localizer->graph().odometry(last).inverse();
      c.time = time;
      rr->corrections.push(std::move(c));
    }
  }

  void optimiser_loop() {
    PoseGraph job{BackendParams{}};
    while (!stop_optimiser.load(std::memory_order_acquire)) {
      optimiser_heartbeat.store(now_ns(), std::memory_order_relaxed);
      if (!optimise_jobs.try_pop(&job)) {
        optimiser_wake.wait_for(kHeartbeatPeriod);
        continue;
      }
      const int64_t t0 = now_ns();
      job.optimise();
      const double seconds = seconds_between(t0, now_ns());
      optimiser_stages.record(Stage::kOptimise, seconds);
      optimised.push(OptimisedGraph{std::move(job), seconds});
      localization_wake.ring();
    }
  }

  std::string localization_json(const Localization& loc) const {
    JsonWriter j;
    auto name_of = [&](int id) -> std::string {
      const int k = id - first_robot;
      return k >= 0 && k < static_cast<int>(robots.size()) ? robots[static_cast<size_t>(k)]->input.name
                                                           : "map_robot_" + std::to_string(id);
    };
    j.begin_object();
    j.key("time").value(loc.time);
    j.key("source_robot").value(name_of(loc.b.robot)).key("source_id").value(loc.b.robot);
    j.key("source_keyframe").value(static_cast<uint64_t>(loc.b.index));
    j.key("target_robot").value(name_of(loc.a.robot)).key("target_id").value(loc.a.robot);
    j.key("target_keyframe").value(static_cast<uint64_t>(loc.a.index));
    j.key("pairs").value(static_cast<uint64_t>(loc.pairs));
    j.key("target_T_source").begin_array();
    for (int row = 0; row < 3; ++row)
      for (int col = 0; col < 4; ++col) j.value(loc.a_T_b.matrix()(row, col));
    j.end_array().end_object();
    return j.str();
  }

  // ---- writer thread ----
  void writer_loop() {
    WriteJob job;
    while (true) {
      writer_heartbeat.store(now_ns(), std::memory_order_relaxed);
      if (!jobs.try_pop(&job)) {
        if (stop_writer.load(std::memory_order_acquire)) break;
        writer_wake.wait_for(kHeartbeatPeriod);
        continue;
      }
      if (job.kind == WriteJob::Kind::kSnapshot) {
        write_snapshot(job.map_bytes);
      } else {
        export_map(job);
      }
    }
  }

  // False when it failed (counted and logged; the last good snapshot stays).
  bool write_snapshot(const std::string& bytes) {
    auto f = snapshots.write(bytes);
    if (f) {
      snapshots_written.fetch_add(1, std::memory_order_relaxed);
      log->info("snapshot {} written ({} bytes)", f->path, bytes.size());
      return true;
    }
    snapshot_failures.fetch_add(1, std::memory_order_relaxed);
    log->error("snapshot: {}", f.error());
    return false;
  }

  void export_map(const WriteJob& job) {
    const std::string& path = job.path;
    const float threshold = job.threshold;
    if (!model.network) {
      log->error("export: the map holds eigen features; decoding needs description.descriptor = \"cnn\"");
      return;
    }
    Localizer copy(job.localization, model.identity);
    auto s = copy.deserialize(job.map_bytes, "map in memory");
    if (!s) return log->error("export: {}", s.error());
    ReconstructionStats stats;
    auto ply = reconstruct_map(copy, *model.network, threshold, &stats);
    if (!ply) return log->error("export: {}", ply.error());
    auto w = io::write_ply(path, *ply);
    if (!w) return log->error("export: {}", w.error());
    log->info("export: {} segments ({} without alignment skipped), {} points at decoder probability >= {:.2f} -> {}",
              stats.segments, stats.skipped, stats.points, threshold, path);
  }
};

Daemon::Daemon(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Daemon::~Daemon() {
  if (impl_ && impl_->started && !impl_->stopped) (void)stop();
}
const Config& Daemon::config() const { return impl_->config; }

Result<std::unique_ptr<Daemon>> Daemon::create(const Config& config, const std::string& config_path,
                                               std::shared_ptr<spdlog::logger> log, OnLocalization on_localization) {
  auto impl = std::make_unique<Impl>(config, config_path, std::move(log));
  impl->on_localization = std::move(on_localization);
  const auto line_of = [&](const std::string& key) {
    auto it = config.key_lines.find(key);
    return config_path + ":" + (it == config.key_lines.end() ? std::string("1") : it->second) + ": ";
  };
  if (config.robots.empty() && config.daemon.socket.empty())
    return Error{config_path + ": no [[robot]] tables: the daemon would have nothing to do"};
  auto model = load_descriptor(config.front_end.description);
  if (!model) return Error{line_of("description.model") + "description.model: " + model.error()};
  impl->model = std::move(*model);
  LocalizerParams lp = config.localization;
  lp.defer_optimisation = config.daemon.optimise_in_background;
  impl->localizer = std::make_unique<Localizer>(lp, impl->model.identity);
  for (size_t i = 0; i < config.robots.size(); ++i) {
    const RobotInput& in = config.robots[i];
    auto r = std::make_unique<Robot>(in, static_cast<int>(i), config.daemon);
    if (!in.dir.empty()) {
      auto seq = io::open_kitti_sequence(in.dir);
      if (!seq) return Error{line_of("robot[" + std::to_string(i) + "].dir") + "robot[" + std::to_string(i) + "].dir: " + seq.error()};
      r->seq = std::move(*seq);
      if (in.odometry == OdometryParams::Source::kFile && r->seq.odometry.empty() && r->seq.poses.empty())
        return Error{line_of("robot[" + std::to_string(i) + "].dir") + in.dir +
                     ": neither odometry.txt nor poses.txt (set odometry = \"icp\" for this robot)"};
    }
    impl->robots.push_back(std::move(r));
  }
  return std::unique_ptr<Daemon>(new Daemon(std::move(impl)));
}

Status Daemon::start() {
  Impl& d = *impl_;
  auto s = d.snapshots.open();
  if (!s) return s;
  d.log->info("descriptor: {}{}", d.model.identity.describe(),
              d.model.network ? std::string(", ") + d.model.name() + " inference" : std::string());
  const LoadedSnapshot loaded = d.snapshots.load_newest(d.localizer.get());
  for (const auto& why : loaded.rejected) d.log->warn("snapshot not loaded: {}", why);
  d.state_conflict = !loaded.foreign.empty();
  if (d.state_conflict)
    return Error{loaded.foreign + ": restore the [description] settings that made it, or move the snapshots out of " +
                 d.config.daemon.state_dir + " to begin a new map"};
  if (loaded.found) {
    d.log->info("map loaded from {} ({} segments, robots {})", loaded.file.path, d.localizer->map().size(),
                d.localizer->graph().robots().size());
    if (!loaded.rejected.empty()) d.log->warn("fell back to an older snapshot: {}", loaded.file.path);
  } else {
    d.log->info("no snapshot in {}: starting with an empty map", d.config.daemon.state_dir);
  }
  // This run's robots follow a loaded map's in the pose graph.
  for (int r : d.localizer->graph().robots()) d.first_robot = std::max(d.first_robot, r + 1);
  for (size_t i = 0; i < d.robots.size(); ++i) {
    Robot& r = *d.robots[i];
    r.id = d.first_robot + static_cast<int>(i);
    r.pipeline = std::make_unique<RobotPipeline>(d.config, r.input.odometry, r.id, d.model);
  }
  if (!d.config.daemon.socket.empty()) {
    d.socket = std::make_unique<SocketInput>(d.config.daemon.socket, static_cast<uint32_t>(d.config.daemon.max_points_per_frame));
    auto so = d.socket->open();
    if (!so) return so;
    d.log->info("listening on {}", d.config.daemon.socket);
  }
  const int64_t t = now_ns();
  d.localization_heartbeat = t;
  d.writer_heartbeat = t;
  d.optimiser_heartbeat = t;
  d.writer_thread = std::thread([&d] { d.writer_loop(); });
  if (d.config.daemon.optimise_in_background) d.optimiser_thread = std::thread([&d] { d.optimiser_loop(); });
  d.localization_thread = std::thread([&d, ctl = d.control_from(d.config)] { d.localization_loop(ctl); });
  pin(d.localization_thread, d.config.daemon.localization_cpu, "localization", *d.log);
  const auto& cpus = d.config.daemon.cpus;
  for (size_t i = 0; i < d.robots.size(); ++i) {
    Robot& r = *d.robots[i];
    r.heartbeat_ns = t;
    r.thread = std::thread([&d, &r] { d.robot_loop(r); });
    if (!cpus.empty()) pin(r.thread, cpus[i % cpus.size()], r.input.name, *d.log);
    d.log->info("{}: {} ({} odometry, robot id {})", r.input.name,
                r.is_live() ? std::string("live on the socket") : r.input.dir + ", " + std::to_string(r.seq.scan_files.size()) + " scans",
                r.input.odometry == OdometryParams::Source::kIcp ? "ICP" : "recorded", r.id);
  }
  if (d.socket) {
    d.socket_thread = std::thread([&d] {
      d.socket->run(
          d.stop_socket,
          [&d](uint16_t robot) {
            if (robot < d.robots.size() && d.robots[robot]->is_live()) {
              d.robots[robot]->connections.fetch_add(1, std::memory_order_relaxed);
              d.localization_wake.ring();
              d.log->info("{}: sender connected", d.robots[robot]->input.name);
            }
          },
          [&d](Frame&& f) {
            if (f.robot >= d.robots.size() || !d.robots[f.robot]->is_live()) return false;
            Robot& r = *d.robots[f.robot];
            if (!r.live.push(LiveFrame{std::move(f), now_ns()}))
              d.log->warn("{}: input queue full, frame dropped", r.input.name);
            r.wake.ring();
            return true;
          },
          [&d](const std::vector<uint16_t>& robots) {
            for (uint16_t id : robots)
              if (id < d.robots.size()) {
                d.robots[id]->connections.fetch_sub(1, std::memory_order_relaxed);
                d.localization_wake.ring();
                d.log->info("{}: sender disconnected", d.robots[id]->input.name);
              }
          },
          [&d] {
            for (auto& r : d.robots)
              if (!r->live.flush()) r->wake.ring();
          });
    });
  }
  d.started = true;
  return Status::Ok();
}

bool Daemon::state_conflict() const { return impl_->state_conflict; }
bool Daemon::finished() const { return impl_->localization_idle_done.load(std::memory_order_acquire); }

bool Daemon::healthy(double max_stall_s) const {
  const Impl& d = *impl_;
  const int64_t now = now_ns();
  auto fresh = [&](const std::atomic<int64_t>& hb) { return seconds_between(hb.load(std::memory_order_relaxed), now) <= max_stall_s; };
  if (!fresh(d.localization_heartbeat) || !fresh(d.writer_heartbeat)) return false;
  // A long optimisation is progress too, up to the solver's own time limit.
  if (d.optimiser_thread.joinable() &&
      seconds_between(d.optimiser_heartbeat.load(std::memory_order_relaxed), now) > max_stall_s + d.config.localization.backend.max_solver_time_s)
    return false;
  for (const auto& r : d.robots)
    if (!r->finished.load(std::memory_order_relaxed) && !fresh(r->heartbeat_ns)) return false;
  return true;
}

void Daemon::request_export() {
  impl_->export_requested.store(true);
  impl_->localization_wake.ring();
}

void Daemon::reload(const Config& next) {
  Impl& d = *impl_;
  std::vector<std::string> changed;
  for (const auto& [k, v] : next.set_keys) {
    auto it = d.config.set_keys.find(k);
    if (it == d.config.set_keys.end() || it->second != v) changed.push_back(k);
  }
  for (const auto& [k, v] : d.config.set_keys)
    if (!next.set_keys.count(k)) changed.push_back(k);
  if (changed.empty()) return d.log->info("reload: nothing changed");
  std::vector<std::string> restart;
  for (const auto& k : changed) (reloadable_key(k) ? d.log->info("reload: {} applied", k) : restart.push_back(k));
  for (const auto& k : restart) d.log->warn("reload: {} changed but needs a restart; the running value stays", k);
  // Only the live keys move into the running config.
  Config& c = d.config;
  for (const ConfigKey& k : config_schema())
    if (k.live) copy_config_value(k, next, &c);
  for (const auto& k : changed)
    if (reloadable_key(k)) {
      auto it = next.set_keys.find(k);
      if (it != next.set_keys.end()) c.set_keys[k] = it->second; else c.set_keys.erase(k);
    }
  d.log->set_level(spdlog::level::from_str(c.daemon.log_level));
  d.control.push(d.control_from(c));
  d.localization_wake.ring();
}

Status Daemon::stop() {
  Impl& d = *impl_;
  if (!d.started || d.stopped) return Status::Ok();
  d.stopped = true;
  d.log->info("stopping: inputs first, then draining the queues");
  // The socket first, so that every frame it accepted is in a robot's queue
  // before the robots are told to stop (they finish what they hold).
  d.stop_socket.store(true);
  if (d.socket_thread.joinable()) d.socket_thread.join();
  d.stop_inputs.store(true);
  for (auto& r : d.robots) {
    r->wake.ring();
    if (r->thread.joinable()) r->thread.join();
  }
  // Localization drains what the robots queued (every robot is finished now;
  // live robots never "finish" by replay: their queues must be empty).
  const auto drained = [&d] {
    if (!d.socket) return d.localization_idle_done.load(std::memory_order_acquire);
    for (auto& r : d.robots)
      if (r->out.size() != 0) return false;
    return true;
  };
  while (!drained()) {
    d.localization_wake.ring();
    d.drained_wake.wait_for(kHeartbeatPeriod);
  }
  d.stop_localization.store(true);
  d.localization_wake.ring();
  d.localization_thread.join();
  d.stop_optimiser.store(true, std::memory_order_release);
  d.optimiser_wake.ring();
  if (d.optimiser_thread.joinable()) d.optimiser_thread.join();
  d.stop_writer.store(true, std::memory_order_release);
  d.writer_wake.ring();
  d.writer_thread.join();
  // Every thread has stopped: the map is ours to serialise here.
  // Only the final snapshot decides: earlier failures (a full or missing disk since recovered) cost nothing now.
  const bool saved = d.write_snapshot(d.localizer->serialize());
  d.log->info("stopped: {} segments in the map, {} localizations", d.localizer->map().size(), d.localizations.load());
  return saved ? Status::Ok() : Status(Error{"the final snapshot could not be written"});
}

DaemonReport Daemon::report() const {
  const Impl& d = *impl_;
  DaemonReport r;
  r.descriptor = d.model.name();
  for (const auto& rb : d.robots) {
    RobotReport rr;
    rr.name = rb->input.name;
    rr.scans = rb->scans.load(std::memory_order_relaxed);
    rr.bad_scans = rb->bad_scans.load(std::memory_order_relaxed);
    rr.batches = rb->batches.load(std::memory_order_relaxed);
    rr.dropped = rb->out.dropped();
    rr.input_dropped = rb->live.dropped();
    rr.odometry_skipped = rb->odometry_skipped.load(std::memory_order_relaxed);
    rr.finished = rb->finished.load(std::memory_order_relaxed);
    r.robots.push_back(rr);
    for (size_t s = 0; s < static_cast<size_t>(Stage::kCount); ++s) {
      HistogramSnapshot h = rb->robot_stages.stage[s].snapshot();
      h.merge(rb->loc_stages.stage[s].snapshot());
      r.histograms.push_back({stage_name(static_cast<Stage>(s)), rb->id, h});
    }
  }
  r.histograms.push_back({stage_name(Stage::kOptimise), -1, d.optimiser_stages.stage[static_cast<size_t>(Stage::kOptimise)].snapshot()});
  r.localizations = d.localizations.load(std::memory_order_relaxed);
  r.map_segments = d.map_segments.load(std::memory_order_relaxed);
  r.snapshots = d.snapshots_written.load(std::memory_order_relaxed);
  r.snapshot_failures = d.snapshot_failures.load(std::memory_order_relaxed);
  if (d.socket) {
    const SocketStats s = d.socket->stats();
    r.socket_connections = s.connections;
    r.frames_accepted = s.frames.frames;
    r.frames_rejected = s.frames.rejected();
    r.frames_unknown_robot = s.unknown_robot;
  }
  return r;
}

std::string Daemon::status_line() const {
  const DaemonReport r = report();
  uint64_t drops = 0, scans = 0;
  for (const auto& rb : r.robots) drops += rb.dropped + rb.input_dropped, scans += rb.scans;
  std::ostringstream s;
  s << r.robots.size() << " robots, " << scans << " scans, " << r.map_segments << " segments, " << r.localizations
    << " localizations, " << drops << " drops";
  return s.str();
}

namespace {
// Stage totals over robots, in stage order.
std::vector<std::pair<std::string, HistogramSnapshot>> by_stage(const DaemonReport& r) {
  std::vector<std::pair<std::string, HistogramSnapshot>> out;
  for (size_t s = 0; s < static_cast<size_t>(Stage::kCount); ++s) out.push_back({stage_name(static_cast<Stage>(s)), {}});
  for (const auto& h : r.histograms)
    for (auto& [name, snap] : out)
      if (name == h.stage) snap.merge(h.data);
  return out;
}
}  // namespace

std::string Daemon::report_text(const DaemonReport& r) {
  std::ostringstream s;
  char line[160];
  std::snprintf(line, sizeof line, "%-11s %9s %9s %9s %9s %9s", "stage", "count", "p50 ms", "p90 ms", "p99 ms", "max ms");
  s << line << "\n";
  for (const auto& [name, h] : by_stage(r)) {
    if (h.count == 0) continue;
    std::snprintf(line, sizeof line, "%-11s %9llu %9.2f %9.2f %9.2f %9.2f", name.c_str(),
                  static_cast<unsigned long long>(h.count), h.quantile(0.5) * 1e3, h.quantile(0.9) * 1e3,
                  h.quantile(0.99) * 1e3, h.max * 1e3);
    s << line << "\n";
  }
  for (const auto& rb : r.robots)
    s << rb.name << ": " << rb.scans << " scans, " << rb.batches << " batches localized, " << rb.dropped
      << " batches dropped, " << rb.input_dropped << " frames dropped, " << rb.bad_scans << " bad scans\n";
  return s.str();
}

std::string Daemon::report_json(const DaemonReport& r) {
  JsonWriter j;
  auto stats = [&](const HistogramSnapshot& h) {
    j.begin_object();
    j.key("count").value(h.count);
    j.key("p50_ms").value(h.quantile(0.5) * 1e3).key("p90_ms").value(h.quantile(0.9) * 1e3);
    j.key("p99_ms").value(h.quantile(0.99) * 1e3).key("max_ms").value(h.max * 1e3);
    j.end_object();
  };
  j.begin_object();
  j.key("descriptor").value(r.descriptor);
  j.key("localizations").value(r.localizations).key("map_segments").value(r.map_segments);
  j.key("snapshots").value(r.snapshots).key("snapshot_failures").value(r.snapshot_failures);
  j.key("frames").begin_object().key("connections").value(r.socket_connections);
  j.key("accepted").value(r.frames_accepted).key("rejected").value(r.frames_rejected);
  j.key("unknown_robot").value(r.frames_unknown_robot).end_object();
  j.key("stages").begin_object();
  for (const auto& [name, h] : by_stage(r)) {
    j.key(name);
    stats(h);
  }
  j.end_object();
  j.key("robots").begin_array();
  for (size_t i = 0; i < r.robots.size(); ++i) {
    const RobotReport& rb = r.robots[i];
    j.begin_object().key("name").value(rb.name).key("scans").value(rb.scans).key("bad_scans").value(rb.bad_scans);
    j.key("batches").value(rb.batches).key("dropped").value(rb.dropped).key("input_dropped").value(rb.input_dropped);
    j.key("odometry_skipped").value(rb.odometry_skipped).key("finished").value(rb.finished);
    j.key("stages").begin_object();
    for (size_t s = 0; s < static_cast<size_t>(Stage::kCount); ++s) {
      const auto& h = r.histograms[i * static_cast<size_t>(Stage::kCount) + s];
      if (h.data.count == 0) continue;
      j.key(h.stage);
      stats(h.data);
    }
    j.end_object().end_object();
  }
  j.end_array().end_object();
  return j.str();
}

std::string Daemon::report_prometheus(const DaemonReport& r) {
  std::string out = prometheus_histograms("segmap_stage_latency_seconds", "Per-stage latency of segmapd's pipeline",
                                          r.histograms);
  auto counter = [&](const char* name, const char* help, const std::vector<std::pair<std::string, uint64_t>>& v,
                     const char* type = "counter") {
    out += std::string("# HELP ") + name + " " + help + "\n# TYPE " + name + " " + type + "\n";
    for (const auto& [labels, value] : v) out += std::string(name) + labels + " " + std::to_string(value) + "\n";
  };
  std::vector<std::pair<std::string, uint64_t>> drops, scans;
  for (const auto& rb : r.robots) {
    drops.push_back({"{robot=\"" + rb.name + "\",queue=\"localization\"}", rb.dropped});
    drops.push_back({"{robot=\"" + rb.name + "\",queue=\"input\"}", rb.input_dropped});
    scans.push_back({"{robot=\"" + rb.name + "\"}", rb.scans});
  }
  counter("segmap_dropped_total", "Items dropped by a full queue", drops);
  counter("segmap_scans_total", "Scans through the front end", scans);
  counter("segmap_frames_total", "Socket frames",
          {{"{result=\"accepted\"}", r.frames_accepted}, {"{result=\"rejected\"}", r.frames_rejected},
           {"{result=\"unknown_robot\"}", r.frames_unknown_robot}});
  counter("segmap_localizations_total", "Localizations found", {{"", r.localizations}});
  counter("segmap_map_segments", "Segments in the target map", {{"", r.map_segments}}, "gauge");
  return out;
}

}  // namespace segmap::daemon
