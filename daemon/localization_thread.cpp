// The localization thread: the robots' batches in time order through the
// Localizer, localizations to the events file, corrections back to the
// robots; and the optimiser thread it hands the pose graph to.
#include "daemon/daemon_impl.hpp"

namespace segmap::daemon {

// `ctl`: the live settings at the start; later ones come through `control`
// (the running config is the main thread's: reload writes it).
void Daemon::Impl::localization_loop(Control ctl) {
  FILE* events = std::fopen(ctl.events_path.c_str(), "a");
  if (!events) log->error("{}: cannot open for appending; localizations only go to the log", ctl.events_path);
  int64_t last_snapshot = now_ns();
  const int64_t merge_wait_ns = static_cast<int64_t>(config.daemon.merge_wait_s * 1e9);
  const int64_t stale_ns = static_cast<int64_t>(config.daemon.stale_after_s * 1e9);
  const bool background_optimisation = config.daemon.optimise_in_background;
  const bool strict_order = config.daemon.rate == DaemonParams::Rate::kFast && !socket;
  BatchMsg msg;
  auto enqueue_job = [&](WriteJob::Kind kind, const std::string& path, double threshold) {
    const bool snapshot = kind == WriteJob::Kind::kSnapshot;
    std::vector<StreamPosition> streams = snapshot ? stream_positions() : std::vector<StreamPosition>{};
    WriteJob job{kind, localizer->serialize(streams), ctl.localization, path, static_cast<float>(threshold), std::move(streams)};
    if (!(snapshot ? jobs : exports).push(std::move(job)))
      log->warn("{} busy: {} skipped", snapshot ? "writer" : "exporter", snapshot ? "snapshot" : "export");
    (snapshot ? writer_wake : exporter_wake).ring();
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
    // A server's DDS thread may announce robots meanwhile: this round takes those there now.
    const size_t n_robots = robots.size();
    for (size_t k = 0; k < n_robots; ++k) {
      Robot& r = *robots[k];
      // Read before the queue: a robot that finishes in between has queued its last batch already.
      r.was_running = r.running();
      r.head = r.out.peek([&](const BatchMsg& dropped) {
        r.applied_seq = std::max(r.applied_seq, dropped.wire_seq);
        // Its descriptions are lost; its merges and retirements must not be.
        r.carried_merges.insert(r.carried_merges.end(), dropped.batch.merges.begin(), dropped.batch.merges.end());
        r.carried_retired.insert(r.carried_retired.end(), dropped.batch.retired.begin(), dropped.batch.retired.end());
      });
      any_running |= r.was_running || r.head != nullptr;
      if (r.head) oldest_enqueued = std::min(oldest_enqueued, r.head->enqueued_ns);
    }
    const int pick = earliest_robot(n_robots, [&](size_t k) -> std::optional<double> {
      if (!robots[k]->head) return std::nullopt;
      return robots[k]->head->batch.time;
    });
    if (pick < 0) {
      // A server replaying recorded streams (fast) is done when every edge's stream has ended; a live one serves on.
      if (!any_running && !socket && (!is_server() || config.daemon.rate == DaemonParams::Rate::kFast))
        localization_idle_done.store(true, std::memory_order_release);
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
    r.applied_seq = std::max(r.applied_seq, msg.wire_seq);
    SegmentBatch& b = msg.batch;
    r.last_time = b.time;
    // An edge's stream replayed fast is a replay: nothing is too late (its batches wait for the others' here).
    if (r.is_live() && !(r.remote && strict_order) && stale_ns > 0 && now_ns() - msg.arrived_ns > stale_ns) {
      // Too late to be worth localizing: its descriptions go, its merges and retirements stay.
      r.carried_merges.insert(r.carried_merges.end(), b.merges.begin(), b.merges.end());
      r.carried_retired.insert(r.carried_retired.end(), b.retired.begin(), b.retired.end());
      const uint64_t n = r.stale_batches.fetch_add(1, std::memory_order_relaxed) + 1;
      if ((n & (n - 1)) == 0)
        log->warn("{}: a batch reached localization {:.0f} ms after its frame (stale_after_s {:.3f}): dropped ({} so far)",
                  r.input.name, (now_ns() - msg.arrived_ns) * 1e-6, config.daemon.stale_after_s, n);
      continue;
    }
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
    r.loc_stages.record(Stage::kEndToEnd, seconds_between(msg.sent_ns ? msg.sent_ns : msg.arrived_ns, now_ns()));
    r.batches.fetch_add(1, std::memory_order_relaxed);
    map_segments.store(localizer->map().size(), std::memory_order_relaxed);
    for (const Localization& loc : found) {
      localizations.fetch_add(1, std::memory_order_relaxed);
      const std::string line = localization_json(loc);
      log->info("localization: {}", line);
      // The file removed (its folder too) while running: opened again where it belongs.
      if (std::error_code ec; events && !std::filesystem::exists(ctl.events_path, ec)) {
        std::fclose(events);
        if (bool made = false; ensure_parent_directory(ctl.events_path, nullptr, &made) && made)
          log->warn("events: the state directory {} was gone (removed while running): made again",
                    std::filesystem::path(ctl.events_path).parent_path().string());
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

void Daemon::Impl::send_corrections(double time) {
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

std::string Daemon::Impl::localization_json(const Localization& loc) const {
  JsonWriter j;
  // A robot of this run (a server's edge robot may keep the id a loaded map gave it), or one of the map's.
  auto name_of = [&](int id) -> std::string {
    for (const auto& r : robots)
      if (r->id == id) return r->input.name;
    return "map_robot_" + std::to_string(id);
  };
  j.begin_object();
  j.key("time").value(loc.time);
  // The keyframes' own scan times: what a check against ground truth looks the poses up by.
  j.key("source_robot").value(name_of(loc.b.robot)).key("source_id").value(loc.b.robot);
  j.key("source_keyframe").value(static_cast<uint64_t>(loc.b.index)).key("source_time").value(localizer->graph().time(loc.b));
  j.key("target_robot").value(name_of(loc.a.robot)).key("target_id").value(loc.a.robot);
  j.key("target_keyframe").value(static_cast<uint64_t>(loc.a.index)).key("target_time").value(localizer->graph().time(loc.a));
  j.key("pairs").value(static_cast<uint64_t>(loc.pairs));
  j.key("target_T_source").begin_array();
  for (int row = 0; row < 3; ++row)
    for (int col = 0; col < 4; ++col) j.value(loc.a_T_b.matrix()(row, col));
  j.end_array().end_object();
  return j.str();
}

void Daemon::Impl::optimiser_loop() {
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

}  // namespace segmap::daemon
