// segmapd: the multi-robot SegMap daemon. See docs/daemon.md.
//
//   segmapd --config FILE [--state-dir DIR] [--rate recorded|fast] [--check-config]
//
// Runs until SIGTERM/SIGINT (or, with only replayed robots and no socket,
// until the replay is done). SIGHUP reloads what can change live, SIGUSR1
// exports the decoded map to PLY. Under systemd (Type=notify) it reports
// READY=1 once the map is loaded, STATUS= with every report, WATCHDOG=1 only
// while every pipeline thread makes progress, and STOPPING=1.
#include <signal.h>
#include <systemd/sd-daemon.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>

#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

#include "core/common/allocator.hpp"
#include "core/common/command_line.hpp"
#include "core/common/files.hpp"
#include "core/pipeline/robot.hpp"
#include "daemon/daemon.hpp"
#include "daemon/snapshots.hpp"

namespace {

void write_reports(const segmap::daemon::Daemon& d, spdlog::logger& log, bool to_log) {
  using segmap::daemon::Daemon;
  const auto r = d.report();
  const auto& dp = d.config().daemon;
  if (to_log) {
    std::string text = Daemon::report_text(r);
    if (!text.empty() && text.back() == '\n') text.pop_back();
    log.info("latency (all robots):\n{}", text);
  }
  const std::string json_path = dp.latency_json.empty() ? dp.state_dir + "/latency.json" : dp.latency_json;
  // The state directory removed while running comes back with whichever write comes first.
  if (bool made = false; segmap::ensure_parent_directory(json_path, nullptr, &made) && made)
    log.warn("report: the state directory {} was gone (removed while running): made again",
             std::filesystem::path(json_path).parent_path().string());
  if (auto s = segmap::write_file_atomically(json_path, Daemon::report_json(r) + "\n", false); !s) log.error("{}", s.error());
  if (!dp.prometheus_textfile.empty())
    if (auto s = segmap::write_file_atomically(dp.prometheus_textfile, Daemon::report_prometheus(r), false); !s)
      log.error("{}", s.error());
}

}  // namespace

int main(int argc, char** argv) {
  segmap::keep_freed_memory_for_reuse();  // frames are megabytes: core/common/allocator.hpp
  std::string config_path, state_dir, rate;
  bool check_only = false, check_state = false;
  CLI::App app("The SegMap daemon: robots' scans in, segments described, matched and closed into one map (docs/daemon.md).",
               "segmapd");
  app.add_option("--config", config_path, "TOML configuration (config/segmapd.toml is the service's)")->required();
  app.add_option("--state-dir", state_dir, "state directory (overrides daemon.state_dir)");
  app.add_option("--rate", rate, "replayed robots at their recorded rate or as fast as they go (overrides daemon.rate)")
      ->check(CLI::IsMember({"recorded", "fast"}));
  app.add_flag("--check-config", check_only, "validate the config (and model, replay folders) and exit");
  app.add_flag("--check-state", check_state, "load the newest valid snapshot of the state directory, say which, and exit");
  if (auto exit_code = segmap::command_line::parse(app, argc, argv, "segmapd")) return *exit_code;

  auto log = spdlog::stderr_logger_mt("segmapd");
  // journald stamps lines itself; keep ours short and uncoloured.
  log->set_pattern("[%H:%M:%S.%e] [%l] %v");
  log->flush_on(spdlog::level::info);

  auto config = segmap::load_config(config_path);
  if (!config) {
    std::fprintf(stderr, "%s\n", config.error().c_str());
    return 2;
  }
  if (!state_dir.empty()) config->daemon.state_dir = state_dir;
  if (!rate.empty()) config->daemon.rate = rate == "fast" ? segmap::DaemonParams::Rate::kFast : segmap::DaemonParams::Rate::kRecorded;
  log->set_level(spdlog::level::from_str(config->daemon.log_level));

  // A file-size limit (RLIMIT_FSIZE) must fail a write with EFBIG, which the
  // writers report and retry at their next period, not kill the daemon.
  signal(SIGXFSZ, SIG_IGN);
  // Signals are taken synchronously by this thread; block them before any
  // other thread exists so that every thread inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  for (int s : {SIGTERM, SIGINT, SIGHUP, SIGUSR1}) sigaddset(&signals, s);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  if (check_state) {
    // What a restart would load; changes nothing on disk.
    segmap::daemon::SnapshotStore store(config->daemon.state_dir, config->daemon.snapshots_kept);
    auto model = segmap::load_descriptor(config->front_end.description);
    if (!model) {
      std::fprintf(stderr, "%s: description.model: %s\n", config_path.c_str(), model.error().c_str());
      return 2;
    }
    segmap::Localizer localizer(config->localization, model->identity);
    const auto loaded = store.load_newest(&localizer);
    for (const auto& why : loaded.rejected) std::printf("rejected: %s\n", why.c_str());
    if (!loaded.foreign.empty()) {
      std::printf("foreign: %s\n", loaded.foreign.c_str());
      return 1;
    }
    if (loaded.found) {
      std::printf("loaded: %s (%zu segments, %zu robots)\n", loaded.file.path.c_str(), localizer.map().size(),
                  localizer.graph().robots().size());
      return 0;
    }
    std::printf("no valid snapshot in %s\n", config->daemon.state_dir.c_str());
    return loaded.rejected.empty() ? 0 : 1;
  }
  auto daemon = segmap::daemon::Daemon::create(*config, config_path, log);
  if (!daemon) {
    std::fprintf(stderr, "%s\n", daemon.error().c_str());
    return 2;
  }
  if (check_only) {
    std::printf("%s: ok (%zu robots)\n", config_path.c_str(), config->robots.size());
    return 0;
  }
  segmap::daemon::Daemon& d = **daemon;
  if (auto s = d.start(); !s) {
    log->critical("{}", s.error());
    sd_notifyf(0, "STATUS=failed: %s", s.error().c_str());
    return d.state_conflict() ? 2 : 1;
  }
  sd_notifyf(0, "READY=1\nSTATUS=%s", d.status_line().c_str());
  log->info("ready: {}", d.status_line());

  uint64_t watchdog_usec = 0;
  const bool watchdog = sd_watchdog_enabled(0, &watchdog_usec) > 0;
  // A thread that has not moved for half the watchdog period (or 10 s) is stuck.
  const double max_stall_s = watchdog ? static_cast<double>(watchdog_usec) * 1e-6 / 2 : 10.0;
  using clock = std::chrono::steady_clock;
  auto last_report = clock::now(), last_ping = clock::now();
  bool unhealthy_logged = false;
  int exit_code = 0;
  while (true) {
    timespec wait{0, 100'000'000};
    const int sig = sigtimedwait(&signals, nullptr, &wait);
    if (sig == SIGTERM || sig == SIGINT) {
      log->info("{}: shutting down", strsignal(sig));
      break;
    }
    if (sig == SIGHUP) {
      auto next = segmap::load_config(config_path);
      if (!next) {
        log->error("reload refused, the running configuration stays:\n{}", next.error());
      } else {
        if (!state_dir.empty()) next->daemon.state_dir = state_dir;
        sd_notify(0, "RELOADING=1");
        d.reload(*next);
        sd_notify(0, "READY=1");
      }
    }
    if (sig == SIGUSR1) d.request_export();
    if (d.finished()) {
      log->info("replay finished");
      break;
    }
    const auto now = clock::now();
    const bool healthy = d.healthy(max_stall_s);
    if (watchdog && std::chrono::duration<double>(now - last_ping).count() * 1e6 >= static_cast<double>(watchdog_usec) / 4) {
      if (healthy) sd_notify(0, "WATCHDOG=1");
      last_ping = now;
    }
    if (!healthy && !unhealthy_logged) log->error("a pipeline thread has made no progress for {:.1f} s", max_stall_s);
    unhealthy_logged = !healthy;
    if (std::chrono::duration<double>(now - last_report).count() >= d.config().daemon.report_interval_s) {
      write_reports(d, *log, true);
      sd_notifyf(0, "STATUS=%s", d.status_line().c_str());
      last_report = now;
    }
  }
  sd_notify(0, "STOPPING=1");
  if (auto s = d.stop(); !s) {
    log->error("{}", s.error());
    exit_code = 1;
  }
  write_reports(d, *log, true);
  log->info("exit: {}", d.status_line());
  return exit_code;
}
