// A robot's thread: its scans (replayed or from the socket) through RobotPipeline
// into its batch queue, paced at the recorded rate or as fast as it goes.
#include "daemon/daemon_impl.hpp"

namespace segmap::daemon {

void Daemon::Impl::robot_loop(Robot& r) {
  const bool fast = config.daemon.rate == DaemonParams::Rate::kFast;
  const int64_t start_ns = now_ns() + static_cast<int64_t>(r.input.start_offset_s * 1e9);
  const int64_t stale_ns = static_cast<int64_t>(config.daemon.stale_after_s * 1e9);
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
      const int64_t waited_ns = now_ns() - live.received_ns;
      if (stale_ns > 0 && waited_ns > stale_ns) {
        const uint64_t n = r.stale_frames.fetch_add(1, std::memory_order_relaxed) + 1;
        if ((n & (n - 1)) == 0)  // 1, 2, 4, ...: the log says it without drowning in it
          log->warn("{}: a frame waited {:.0f} ms for the front end (stale_after_s {:.3f}): dropped ({} so far)",
                    r.input.name, waited_ns * 1e-6, config.daemon.stale_after_s, n);
        continue;
      }
      r.robot_stages.record(Stage::kIngest, waited_ns * 1e-9);
      handle(live.frame.points, live.frame.time, live.frame.pose, live.received_ns);
      continue;
    }
    if (next >= r.seq.size()) break;
    const size_t i = next++;
    const double t0 = r.seq.times.front();
    const double time = r.seq.times[i];
    int64_t arrived = now_ns();
    if (!fast) {
      arrived = start_ns + static_cast<int64_t>((time - t0) * 1e9);
      sleep_until_or_stop(arrived, stop_inputs, r.heartbeat_ns, r.wake);
      if (stop_inputs.load(std::memory_order_relaxed)) break;
    }
    const int64_t read_start = now_ns();
    auto scan = io::read_scan(r.seq, i);
    if (!scan) {
      // A bad scan costs its frame, never the robot.
      r.bad_scans.fetch_add(1, std::memory_order_relaxed);
      log->error("{}: {} (scan skipped)", r.input.name, scan.error());
      continue;
    }
    r.robot_stages.record(Stage::kIngest, seconds_between(read_start, now_ns()));
    const Eigen::Isometry3d recorded = r.pipeline->uses_icp() ? Eigen::Isometry3d::Identity() : r.seq.recorded_pose(i);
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

}  // namespace segmap::daemon
