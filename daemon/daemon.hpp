#pragma once
// segmapd's threads (docs/daemon.md):
//   robot r (pinned) : scan -> RobotPipeline (odometry, front end, description)
//                      -> SPSC queue r -> localization; corrections come back on SPSC r'
//   localization     : robots' batches merged in time order -> Localizer (kNN,
//                      verification, pose graph) -> localizations.jsonl
//   writer           : snapshots and PLY exports, off the localization thread
//   socket (optional): live frames -> each live robot's input SPSC queue
//   caller (main)    : signals, reports, watchdog (it owns the Daemon)
// The per-scan path takes no locks: queues are moodycamel SPSC, counters and
// histograms are single-writer atomics that the reporter reads.
#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <spdlog/logger.h>

#include "core/common/latency_histogram.hpp"
#include "core/config/config.hpp"

namespace segmap::daemon {

// The stages of the latency histograms, in data-flow order.
enum class Stage {
  kIngest, kOdometry, kFilter, kVoxel, kSegment, kPreprocess, kDescribe,  // robot thread
  kQueueWait, kMatch, kVerify, kOptimise, kEndToEnd,                       // localization thread
  kCount
};
const char* stage_name(Stage s);

struct RobotReport {
  std::string name;
  uint64_t scans = 0, bad_scans = 0, batches = 0, dropped = 0, input_dropped = 0, odometry_skipped = 0;
  uint64_t stale_frames = 0, stale_batches = 0;  // live: dropped for waiting longer than stale_after_s
  bool finished = false;
};

// Socket frames refused, by reason (daemon/frame.hpp), and connections that
// closed with a frame half sent.
struct FrameRefusals {
  uint64_t bad_magic = 0, bad_version = 0, too_large = 0, bad_checksum = 0, bad_values = 0, cut_off = 0;
};

struct DaemonReport {
  std::vector<RobotReport> robots;
  std::vector<LabelledHistogram> histograms;  // per stage and robot
  uint64_t localizations = 0, map_segments = 0, snapshots = 0, snapshot_failures = 0;
  uint64_t socket_connections = 0, frames_accepted = 0, frames_rejected = 0, frames_unknown_robot = 0;
  FrameRefusals frames_refused;
  // The heap (glibc's mallinfo2, every arena): bytes in use, and bytes freed
  // but kept for reuse (core/common/allocator.hpp keeps up to 256 MB), which
  // the resident size counts too.
  uint64_t heap_in_use_bytes = 0, heap_free_bytes = 0;
  std::string descriptor;  // eigen, fp32, int8
};

class Daemon {
 public:
  // Validates what the config file cannot (model file, replay folders,
  // snapshots); `config_path` names the file in messages.
  // `on_localization` (optional) is called on the localization thread for
  // each localization, after it is logged and written to the events file.
  using OnLocalization = std::function<void(const Localization&)>;
  static Result<std::unique_ptr<Daemon>> create(const Config& config, const std::string& config_path,
                                                std::shared_ptr<spdlog::logger> log,
                                                OnLocalization on_localization = nullptr);
  ~Daemon();

  // Loads the newest valid snapshot (saying which, and which newer ones did
  // not load), opens the socket, starts the threads. A newest intact snapshot
  // described by another model or method stops the start
  // (state_conflict(): a configuration error, not worth a restart).
  Status start();
  bool state_conflict() const;
  // Replay only: every robot's file is done and localization has caught up.
  bool finished() const;
  // Every pipeline thread has made progress within `max_stall_s` (watchdog).
  bool healthy(double max_stall_s) const;
  void request_export();
  // SIGHUP: applies the keys that can change live, names those that cannot.
  void reload(const Config& next);
  // Stops inputs, drains the queues through localization, joins the threads
  // and writes the final snapshot.
  Status stop();

  DaemonReport report() const;
  std::string status_line() const;  // systemd STATUS=
  // The report as text lines (log), JSON, and Prometheus text exposition.
  static std::string report_text(const DaemonReport& r);
  static std::string report_json(const DaemonReport& r);
  static std::string report_prometheus(const DaemonReport& r);

  const Config& config() const;

 private:
  struct Impl;
  explicit Daemon(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace segmap::daemon
