#include "daemon/daemon_impl.hpp"

#include <malloc.h>
#include <pthread.h>
#include <sched.h>

namespace segmap::daemon {
namespace {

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

}  // namespace

const char* stage_name(Stage s) {
  static const char* names[] = {"ingest", "odometry", "filter",   "voxel",  "segment",  "preprocess",
                                "describe", "queue_wait", "match", "verify", "optimise", "end_to_end"};
  return names[static_cast<size_t>(s)];
}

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
  const bool server = config.daemon.role == DaemonParams::Role::kServer;
  if (config.robots.empty() && config.daemon.socket.empty() && !(server && config.daemon.dds_max_robots > 0))
    return Error{config_path + ": no [[robot]] tables: the daemon would have nothing to do"};
  auto model = load_descriptor(config.front_end.description);
  if (!model) return Error{line_of("description.model") + "description.model: " + model.error()};
  impl->model = std::move(*model);
  LocalizerParams lp = config.localization;
  lp.defer_optimisation = config.daemon.optimise_in_background;
  impl->localizer = std::make_unique<Localizer>(lp, impl->model.identity);
  impl->robots.reserve(config.robots.size() + (server ? static_cast<size_t>(config.daemon.dds_max_robots) : 0));
  for (size_t i = 0; i < config.robots.size(); ++i) {
    const RobotInput& in = config.robots[i];
    auto r = std::make_unique<Robot>(in, static_cast<int>(i), config.daemon);
    r->remote = server;
    if (!in.replayed().empty()) {
      const std::string key = "robot[" + std::to_string(i) + "]." + (in.dir.empty() ? "recording" : "dir");
      io::RecordingTopics topics;
      topics.points = in.points_topic;
      topics.odometry = in.odometry_topic;
      topics.frame = in.frame;
      auto seq = io::open_recording(in.replayed(), topics);
      if (!seq) return Error{line_of(key) + key + ": " + seq.error()};
      r->seq = std::move(*seq);
      for (const auto& note : r->seq.notes) impl->log->warn("{}: {}: {}", in.name, in.replayed(), note);
      if (in.odometry == OdometryParams::Source::kFile && !r->seq.has_recorded_poses())
        return Error{line_of(key) + in.replayed() + ": neither odometry.txt nor poses.txt (set odometry = \"icp\" for this robot)"};
    }
    impl->robots.add(std::move(r));
  }
  return std::unique_ptr<Daemon>(new Daemon(std::move(impl)));
}

Status Daemon::start() {
  Impl& d = *impl_;
  auto s = d.snapshots.open();
  if (!s) return s;
  d.log->info("descriptor: {}{}", d.model.identity.describe(),
              d.model.network ? std::string(", ") + d.model.name() + " inference" : std::string());
  // An edge holds no map: its batches are the server's to localize.
  const LoadedSnapshot loaded = d.is_edge() ? LoadedSnapshot{} : d.snapshots.load_newest(d.localizer.get());
  for (const auto& why : loaded.rejected) d.log->warn("snapshot not loaded: {}", why);
  d.state_conflict = !loaded.foreign.empty();
  // Reports count the loaded map before any batch comes (a restarted server's edges may have nothing new).
  d.map_segments.store(d.localizer->map().size(), std::memory_order_relaxed);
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
  d.loaded_streams = d.localizer->streams();
  d.next_robot_id = d.first_robot + static_cast<int>(d.robots.size());
  for (const auto& st : d.loaded_streams) d.next_robot_id = std::max(d.next_robot_id, st.id + 1);
  // A service runs for weeks: its front ends forget segments once complete (the
  // map has them), so a robot's history is its local map's, not all it ever saw.
  Config robot_config = d.config;
  robot_config.front_end.description.keep_complete_segments = false;
  for (size_t i = 0; i < d.robots.size(); ++i) {
    Robot& r = *d.robots[i];
    r.id = d.first_robot + static_cast<int>(i);
    if (r.remote) {
      d.expect_edge(r);
      continue;
    }
    r.pipeline = std::make_unique<RobotPipeline>(robot_config, r.input.odometry, r.id, d.model);
  }
  if (d.is_edge() || d.is_server())
    if (auto f = d.open_fleet(); !f) return f;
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
  // An export a killed process was writing (snapshots' temp files are the store's to clean).
  const std::string export_path = d.control_from(d.config).export_path;
  if (const size_t n = remove_stale_temp_files(export_path))
    d.log->info("removed {} unfinished export temp file(s) beside {}", n, export_path);
  d.fleet_heartbeat = t;
  if (d.is_edge()) {
    d.fleet_thread = std::thread([&d] { d.uplink_loop(); });
  } else {
    d.writer_thread = std::thread([&d] { d.writer_loop(); });
    d.exporter_thread = std::thread([&d] { d.exporter_loop(); });
    if (d.config.daemon.optimise_in_background) d.optimiser_thread = std::thread([&d] { d.optimiser_loop(); });
    d.localization_thread = std::thread([&d, ctl = d.control_from(d.config)] { d.localization_loop(ctl); });
    pin(d.localization_thread, d.config.daemon.localization_cpu, "localization", *d.log);
    if (d.is_server()) d.fleet_thread = std::thread([&d] { d.downlink_loop(); });
  }
  const auto& cpus = d.config.daemon.cpus;
  for (size_t i = 0; i < d.robots.size(); ++i) {
    Robot& r = *d.robots[i];
    r.heartbeat_ns = t;
    if (r.remote) {
      d.log->info("{}: from its edge over DDS (robot id {})", r.input.name, r.id);
      continue;
    }
    r.thread = std::thread([&d, &r] { d.robot_loop(r); });
    if (!cpus.empty()) pin(r.thread, cpus[i % cpus.size()], r.input.name, *d.log);
    d.log->info("{}: {} ({} odometry, robot id {})", r.input.name,
                r.is_live() ? std::string("live on the socket") : r.input.replayed() + ", " + std::to_string(r.seq.size()) + " scans",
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
  if ((d.is_edge() || d.is_server()) && !fresh(d.fleet_heartbeat)) return false;
  if (!d.is_edge() && (!fresh(d.localization_heartbeat) || !fresh(d.writer_heartbeat))) return false;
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
  if (d.is_edge()) {
    // The uplink publishes what the robots queued, closes every stream and waits for the server's acknowledgements.
    d.stop_fleet.store(true, std::memory_order_release);
    d.localization_wake.ring();
    if (d.fleet_thread.joinable()) d.fleet_thread.join();
    d.log->info("stopped: {} robots' streams closed", d.robots.size());
    if (d.undelivered) return Error{std::to_string(d.undelivered) + " batches were not delivered to a server"};
    return Status::Ok();
  }
  if (d.is_server()) {
    // No more batches come in; what is queued is localized below.
    d.stop_fleet.store(true, std::memory_order_release);
    for (auto& r : d.robots) r->wake.ring();
    if (d.fleet_thread.joinable()) d.fleet_thread.join();
    for (auto& r : d.robots) r->connections.store(0);
  }
  // Localization drains what the robots queued (every robot is finished now;
  // live robots never "finish" by replay: their queues must be empty).
  const auto drained = [&d] {
    if (!d.socket && !d.is_server()) return d.localization_idle_done.load(std::memory_order_acquire);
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
  d.stop_exporter.store(true, std::memory_order_release);  // an export under way finishes first
  d.exporter_wake.ring();
  d.exporter_thread.join();
  // Every thread has stopped: the map is ours to serialise here.
  // Only the final snapshot decides: earlier failures (a full or missing disk since recovered) cost nothing now.
  const auto streams = d.stream_positions();
  const bool saved = d.write_snapshot(d.localizer->serialize(streams), streams);
  if (d.is_server()) {
    // What the edges may now forget, on the way before this process goes.
    d.publish_acks();
    // An edge that has them exits at once, often before its reader confirms them: not a failure.
    if (dds_wait_for_acks(d.fleet->acks.handle(), DDS_SECS(2)) < 0)
      d.log->info("DDS: not every edge confirmed the final acknowledgements within 2 s");
  }
  d.log->info("stopped: {} segments in the map, {} localizations", d.localizer->map().size(), d.localizations.load());
  return saved ? Status::Ok() : Status(Error{"the final snapshot could not be written"});
}

DaemonReport Daemon::report() const {
  const Impl& d = *impl_;
  DaemonReport r;
  r.descriptor = d.model.name();
  const struct mallinfo2 heap = mallinfo2();
  r.heap_in_use_bytes = heap.uordblks + heap.hblkhd;  // small blocks in the arenas, and mmap()ed ones
  r.heap_free_bytes = heap.fordblks;
  for (const auto& rb : d.robots) {
    RobotReport rr;
    rr.name = rb->input.name;
    rr.scans = rb->scans.load(std::memory_order_relaxed);
    rr.bad_scans = rb->bad_scans.load(std::memory_order_relaxed);
    rr.batches = rb->batches.load(std::memory_order_relaxed);
    rr.dropped = rb->out.dropped();
    rr.input_dropped = rb->live.dropped();
    rr.stale_frames = rb->stale_frames.load(std::memory_order_relaxed);
    rr.stale_batches = rb->stale_batches.load(std::memory_order_relaxed);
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
    r.frames_refused = {s.frames.bad_magic, s.frames.bad_version, s.frames.too_large,
                        s.frames.bad_checksum, s.frames.bad_values, s.cut_off};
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
      << " batches dropped, " << rb.input_dropped << " frames dropped, " << rb.stale_frames << " frames and "
      << rb.stale_batches << " batches stale, " << rb.bad_scans << " bad scans\n";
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
  j.key("memory").begin_object().key("heap_in_use_bytes").value(r.heap_in_use_bytes);
  j.key("heap_free_bytes").value(r.heap_free_bytes).end_object();
  j.key("frames").begin_object().key("connections").value(r.socket_connections);
  j.key("accepted").value(r.frames_accepted).key("rejected").value(r.frames_rejected);
  j.key("unknown_robot").value(r.frames_unknown_robot);
  const FrameRefusals& f = r.frames_refused;
  j.key("refused").begin_object().key("bad_magic").value(f.bad_magic).key("bad_version").value(f.bad_version);
  j.key("too_large").value(f.too_large).key("bad_checksum").value(f.bad_checksum).key("bad_values").value(f.bad_values);
  j.key("cut_off").value(f.cut_off).end_object().end_object();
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
    j.key("stale_frames").value(rb.stale_frames).key("stale_batches").value(rb.stale_batches);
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
  std::vector<std::pair<std::string, uint64_t>> drops, stale, scans;
  for (const auto& rb : r.robots) {
    drops.push_back({"{robot=\"" + rb.name + "\",queue=\"localization\"}", rb.dropped});
    drops.push_back({"{robot=\"" + rb.name + "\",queue=\"input\"}", rb.input_dropped});
    stale.push_back({"{robot=\"" + rb.name + "\",queue=\"input\"}", rb.stale_frames});
    stale.push_back({"{robot=\"" + rb.name + "\",queue=\"localization\"}", rb.stale_batches});
    scans.push_back({"{robot=\"" + rb.name + "\"}", rb.scans});
  }
  counter("segmap_dropped_total", "Items dropped by a full queue", drops);
  counter("segmap_stale_total", "Live frames dropped for waiting longer than stale_after_s", stale);
  counter("segmap_scans_total", "Scans through the front end", scans);
  counter("segmap_frames_total", "Socket frames",
          {{"{result=\"accepted\"}", r.frames_accepted}, {"{result=\"rejected\"}", r.frames_rejected},
           {"{result=\"unknown_robot\"}", r.frames_unknown_robot}});
  const FrameRefusals& f = r.frames_refused;
  counter("segmap_frames_refused_total", "Socket frames refused by reason; cut_off: connections closed mid-frame",
          {{"{reason=\"bad_magic\"}", f.bad_magic}, {"{reason=\"bad_version\"}", f.bad_version},
           {"{reason=\"too_large\"}", f.too_large}, {"{reason=\"bad_checksum\"}", f.bad_checksum},
           {"{reason=\"bad_values\"}", f.bad_values}, {"{reason=\"cut_off\"}", f.cut_off}});
  counter("segmap_localizations_total", "Localizations found", {{"", r.localizations}});
  counter("segmap_map_segments", "Segments in the target map", {{"", r.map_segments}}, "gauge");
  counter("segmap_heap_bytes", "Heap bytes in use, and freed but kept for reuse",
          {{"{state=\"in_use\"}", r.heap_in_use_bytes}, {"{state=\"free\"}", r.heap_free_bytes}}, "gauge");
  return out;
}

}  // namespace segmap::daemon
