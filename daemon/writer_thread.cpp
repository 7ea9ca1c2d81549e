// The writer thread: snapshots of the map (atomic, checksummed); and the
// exporter thread: PLY exports of its reconstruction. Both off the
// localization thread, each on its own so that a long export never holds a
// snapshot back.
#include "daemon/daemon_impl.hpp"

namespace segmap::daemon {

void Daemon::Impl::writer_loop() {
  WriteJob job;
  while (true) {
    writer_heartbeat.store(now_ns(), std::memory_order_relaxed);
    if (!jobs.try_pop(&job)) {
      if (stop_writer.load(std::memory_order_acquire)) break;
      writer_wake.wait_for(kHeartbeatPeriod);
      continue;
    }
    write_snapshot(job.map_bytes, job.streams);
  }
}

// Not watched by the watchdog: an export is asked for, not the service's
// duty, and may take longer than any stall bound on a large map.
void Daemon::Impl::exporter_loop() {
  WriteJob job;
  while (true) {
    if (!exports.try_pop(&job)) {
      if (stop_exporter.load(std::memory_order_acquire)) break;
      exporter_wake.wait_for(kHeartbeatPeriod);
      continue;
    }
    export_map(job);
  }
}

// False when it failed (counted and logged; the last good snapshot stays).
bool Daemon::Impl::write_snapshot(const std::string& bytes, const std::vector<StreamPosition>& streams) {
  auto f = snapshots.write(bytes);
  if (f) {
    // Durable now: the edges may forget these batches.
    for (const auto& st : streams)
      for (auto& r : robots)
        if (r->remote && r->input.name == st.robot) r->persisted_seq.store(st.seq, std::memory_order_release);
    if (f->made_directory)
      log->warn("snapshot: the state directory {} was gone (removed while running): made again",
                fs::path(f->path).parent_path().string());
    snapshots_written.fetch_add(1, std::memory_order_relaxed);
    log->info("snapshot {} written ({} bytes)", f->path, bytes.size());
    return true;
  }
  snapshot_failures.fetch_add(1, std::memory_order_relaxed);
  log->error("snapshot: {}", f.error());
  return false;
}

void Daemon::Impl::export_map(const WriteJob& job) {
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

}  // namespace segmap::daemon
