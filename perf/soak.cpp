// Soak with faults: segmapd (the real binary, as under systemd: its watchdog
// pings go to a notify socket this program holds) live on its socket for
// --minutes, fed by one `segmap send --loop` process per robot at 10 Hz, while
//   - a chaos client connects at random and sends garbage, frames with a bad
//     checksum, oversized frames, frames for a robot it does not have, frames
//     cut off in the header or the points, or only connects and disconnects;
//   - the last robot's sender is killed (SIGKILL) mid-stream and restarted;
//   - every minute SIGHUP with a live key changed in the config file, and,
//     half a minute later, SIGUSR1 (an export of the map).
// Reported (JSON): frames accepted and refused by reason beside what the chaos
// client sent; drops; localizations checked against the world's ground truth;
// resident memory, open descriptors and map segments every 10 s; per-stage
// latency over the run; the longest gap between watchdog pings.
//   perf_soak --world DIR [--minutes M] [--turns T] [--segmapd PATH] [--segmap PATH] [--seed N] [--json F]
// DIR: `segmap sim --route loop:N --robots R`; each sender loops its robot's
// stretch of the route (each pass's stamps after the last's).
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/common/command_line.hpp"
#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/io/kitti.hpp"
#include "core/pipeline/localizer.hpp"
#include "daemon/frame.hpp"
#include "perf/daemon_client.hpp"
#include "perf/process.hpp"
#include "segmap/kernels/cpu_features.hpp"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using namespace segmap;

double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

using segmap::perf::spawn;
using segmap::perf::wait_exit;

using segmap::perf::connect_to;
using segmap::perf::open_fds;
using segmap::perf::rss_mb;
using segmap::perf::write_all;

// The systemd notification socket segmapd writes READY=1, STATUS= and
// WATCHDOG=1 to (NOTIFY_SOCKET): when each ping came, and the last status.
struct Notifications {
  int fd = -1;
  std::mutex mutex;
  std::vector<double> pings;  // seconds since the start
  bool ready = false;
  std::string status;
};

void listen_notifications(Notifications* n, Clock::time_point t0, const std::atomic<bool>* stop) {
  char buf[4096];
  while (!stop->load()) {
    const ssize_t got = ::recv(n->fd, buf, sizeof buf - 1, 0);
    if (got <= 0) continue;  // the receive timeout
    buf[got] = 0;
    const std::string msg(buf);
    std::lock_guard<std::mutex> lock(n->mutex);
    if (msg.find("WATCHDOG=1") != std::string::npos) n->pings.push_back(since(t0));
    if (msg.find("READY=1") != std::string::npos) n->ready = true;
    if (const size_t s = msg.find("STATUS="); s != std::string::npos) n->status = msg.substr(s + 7, msg.find('\n', s) - s - 7);
  }
}

// What the chaos client sent, by kind.
struct Chaos {
  std::map<std::string, uint64_t> sent;
};

void run_chaos(const std::string& sock, const std::string& good_frame, uint16_t unknown_robot, uint64_t seed,
               const std::atomic<bool>* stop, Chaos* chaos) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> pause(0.3, 1.5);
  const char* kinds[] = {"garbage", "bad_checksum", "oversized", "unknown_robot", "cut_in_header", "cut_in_points", "reconnects"};
  while (!stop->load()) {
    std::this_thread::sleep_for(std::chrono::duration<double>(pause(rng)));
    const std::string kind = kinds[rng() % 7];
    const int fd = connect_to(sock);
    if (fd < 0) continue;
    if (kind == "garbage") {
      std::string g(64 + rng() % 4000, '\0');
      for (char& c : g) c = static_cast<char>(rng());
      write_all(fd, g);
    } else if (kind == "bad_checksum") {
      std::string f = good_frame;
      f[daemon::kFrameHeaderBytes + rng() % (f.size() - daemon::kFrameHeaderBytes - 4)] ^= 0x10;
      write_all(fd, f);
    } else if (kind == "oversized") {
      std::string f = good_frame.substr(0, daemon::kFrameHeaderBytes);
      const uint32_t too_many = 40'000'000;
      std::memcpy(f.data() + 112, &too_many, 4);
      write_all(fd, f);
    } else if (kind == "unknown_robot") {
      std::string f = good_frame;  // robot id and CRC are rewritten by encoding it again
      daemon::FrameParser parser(1u << 24);
      std::vector<daemon::Frame> frames;
      parser.feed(f.data(), f.size(), &frames);
      if (!frames.empty()) {
        frames[0].robot = unknown_robot;
        write_all(fd, daemon::encode_frame(frames[0]));
      }
    } else if (kind == "cut_in_header") {
      write_all(fd, good_frame.substr(0, 1 + rng() % (daemon::kFrameHeaderBytes - 1)));
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    } else if (kind == "cut_in_points") {
      write_all(fd, good_frame.substr(0, daemon::kFrameHeaderBytes + 1 + rng() % (good_frame.size() - daemon::kFrameHeaderBytes - 8)));
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    } else {
      for (int i = 0; i < 5; ++i) {
        const int again = connect_to(sock);
        if (again >= 0) ::close(again);
      }
    }
    ::close(fd);
    ++chaos->sent[kind];
  }
}

struct Sample {
  double t = 0, rss_mb = 0;
  double heap_mb = -1;  // in use, from the daemon's last report (-1: none yet)
  size_t fds = 0, segments = 0;
};

size_t status_segments(const std::string& status) {
  // "5 robots, 1234 scans, 567 segments, ..."
  const size_t s = status.find(" segments");
  if (s == std::string::npos) return 0;
  const size_t b = status.rfind(' ', s - 1);
  return std::strtoul(status.c_str() + (b == std::string::npos ? 0 : b + 1), nullptr, 10);
}

}  // namespace

int main(int argc, char** argv) {
  std::string world, segmapd, segmap_cli, json_out;
  double minutes = 10;
  int turns = 8;
  uint64_t seed = 1;
  CLI::App app("segmapd live for minutes under bad clients, a killed sender, reloads and exports.", "perf_soak");
  app.add_option("--world", world, "a segmap sim output with robot_K folders (each sent by one looping sender)")->required();
  app.add_option("--minutes", minutes, "how long the senders send (default 10)")
      ->check(command_line::value_check(command_line::Kind::kNumber, 0.2));
  app.add_option("--turns", turns, "description.turns (default 8, the service's; with max_views_per_scan 8)")
      ->check(command_line::value_check(command_line::Kind::kInteger, 1, 64));
  app.add_option("--segmapd", segmapd, "the daemon (default ../daemon/segmapd beside this program)");
  app.add_option("--segmap", segmap_cli, "the CLI for segmap send (default ../tools/segmap beside this program)");
  app.add_option("--seed", seed, "the chaos client's and the kill's draws (default 1)");
  app.add_option("--json", json_out, "write the results here");
  if (auto exit_code = command_line::parse(app, argc, argv, "perf_soak")) return *exit_code;
  const fs::path build = fs::canonical("/proc/self/exe").parent_path().parent_path();
  if (segmapd.empty()) segmapd = (build / "daemon" / "segmapd").string();
  if (segmap_cli.empty()) segmap_cli = (build / "tools" / "segmap").string();

  std::vector<io::KittiSequence> robots;
  for (int k = 0;; ++k) {
    const std::string dir = world + "/robot_" + std::to_string(k);
    if (!fs::exists(dir)) break;
    auto seq = io::open_kitti_sequence(dir);
    if (!seq) { std::fprintf(stderr, "perf_soak: %s\n", seq.error().c_str()); return 2; }
    if (seq->poses.size() != seq->times.size() || seq->times.size() < 2) {
      std::fprintf(stderr, "perf_soak: %s: needs poses.txt and times.txt (ground truth)\n", dir.c_str());
      return 2;
    }
    robots.push_back(std::move(*seq));
  }
  if (robots.empty()) { std::fprintf(stderr, "perf_soak: %s holds no robot_K folders\n", world.c_str()); return 2; }
  const size_t n_robots = robots.size();

  char templ[] = "/tmp/segmap_soak_XXXXXX";
  if (!::mkdtemp(templ)) { std::perror("perf_soak: mkdtemp"); return 1; }
  const std::string work = templ, state = work + "/state", sock = work + "/segmapd.sock", config = work + "/soak.toml";
  const std::string notify = work + "/notify", log = work + "/segmapd.log";
  auto write_config = [&](double export_threshold) {
    std::ofstream c(config + ".tmp");
    c << "[description]\ndescriptor = \"cnn\"\nmodel = \"" SEGMAP_SOURCE_DIR "/models/segmap64.segmapnn\"\nint8 = true\n"
      << "turns = " << turns << "\nmax_views_per_scan = 8\n[daemon]\nstate_dir = \"" << state << "\"\nsocket = \""
      << sock << "\"\nsnapshot_interval_s = 60\nreport_interval_s = 10\nexport_threshold = " << export_threshold << "\n";
    for (size_t k = 0; k < n_robots; ++k) c << "[[robot]]\nname = \"robot_" << k << "\"\n";
    c.close();
    fs::rename(config + ".tmp", config);
  };
  write_config(0.75);

  Notifications notes;
  notes.fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  {
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::memcpy(addr.sun_path, notify.c_str(), notify.size() + 1);
    if (::bind(notes.fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) { std::perror("perf_soak: notify socket"); return 1; }
    timeval tv{0, 200'000};
    ::setsockopt(notes.fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  }
  // The unit's WatchdogSec=30 (systemd/segmapd.service): segmapd pings every quarter of it while healthy.
  const double watchdog_s = 30;
  std::atomic<bool> stop_notes{false}, stop_chaos{false};
  const auto t0 = Clock::now();
  std::thread note_thread(listen_notifications, &notes, t0, &stop_notes);
  const pid_t daemon_pid = spawn({segmapd, "--config", config}, log,
                                 {"NOTIFY_SOCKET=" + notify, "WATCHDOG_USEC=" + std::to_string(static_cast<long>(watchdog_s * 1e6))});
  if (daemon_pid < 0) { std::fprintf(stderr, "perf_soak: cannot start %s\n", segmapd.c_str()); return 1; }
  for (int i = 0; i < 600; ++i) {
    {
      std::lock_guard<std::mutex> lock(notes.mutex);
      if (notes.ready) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }

  // Senders: each loops its robot's stretch for the run's length.
  const double run_s = minutes * 60;
  std::vector<unsigned> passes(n_robots);
  std::vector<pid_t> senders(n_robots);
  std::vector<double> pass_s(n_robots);
  for (size_t k = 0; k < n_robots; ++k) {
    const auto& t = robots[k].times;
    pass_s[k] = (t.back() - t.front()) * double(t.size()) / double(t.size() - 1);
    passes[k] = static_cast<unsigned>(std::ceil(run_s / pass_s[k]));
    senders[k] = spawn({segmap_cli, "send", robots[k].dir, "--socket", sock, "--robot", std::to_string(k), "--rate", "10",
                        "--loop", std::to_string(passes[k])},
                       work + "/send_" + std::to_string(k) + ".log");
  }
  const auto sending = Clock::now();

  // The chaos client's good frame: robot 0's first scan.
  daemon::Frame good;
  good.robot = 0;
  good.time = 0;
  auto points = io::read_kitti_bin(robots[0].scan_files[0]);
  if (!points) { std::fprintf(stderr, "perf_soak: %s\n", points.error().c_str()); return 1; }
  good.points = std::move(*points);
  Chaos chaos;
  std::thread chaos_thread(run_chaos, sock, daemon::encode_frame(good), static_cast<uint16_t>(n_robots + 70), seed,
                           &stop_chaos, &chaos);

  std::mt19937_64 rng(seed);
  const double kill_at = std::uniform_real_distribution<double>(0.3, 0.6)(rng) * run_s;
  bool killed = false;
  int restarted_at_pass = -1;
  std::vector<Sample> samples;
  int reloads = 0, exports = 0;
  double next_sample = 0, next_reload = 60, next_export = 30;
  while (true) {
    const double t = since(sending);
    bool all_done = true;
    for (size_t k = 0; k < n_robots; ++k) {
      int status = 0;
      if (senders[k] > 0 && ::waitpid(senders[k], &status, WNOHANG) == senders[k]) senders[k] = 0;
      all_done &= senders[k] == 0;
    }
    if (all_done || t > run_s + 120) break;
    if (!killed && t >= kill_at) {
      const size_t k = n_robots - 1;
      ::kill(senders[k], SIGKILL);
      wait_exit(senders[k]);
      std::this_thread::sleep_for(std::chrono::seconds(2));
      // It comes back at its next pass, as a restarted robot would: later stamps, its stretch again.
      restarted_at_pass = static_cast<int>(std::floor(since(sending) / pass_s[k])) + 1;
      if (restarted_at_pass < static_cast<int>(passes[k]))
        senders[k] = spawn({segmap_cli, "send", robots[k].dir, "--socket", sock, "--robot", std::to_string(k), "--rate",
                            "10", "--loop", std::to_string(passes[k]), "--first-pass", std::to_string(restarted_at_pass)},
                           work + "/send_" + std::to_string(k) + "_restarted.log");
      else
        senders[k] = 0;
      killed = true;
    }
    if (t >= next_reload) {
      write_config(reloads % 2 == 0 ? 0.7 : 0.75);
      ::kill(daemon_pid, SIGHUP);
      ++reloads;
      next_reload += 60;
    }
    if (t >= next_export) {
      ::kill(daemon_pid, SIGUSR1);
      ++exports;
      next_export += 60;
    }
    if (t >= next_sample) {
      Sample s;
      s.t = t;
      s.rss_mb = rss_mb(daemon_pid);
      s.fds = static_cast<size_t>(std::max(0, open_fds(daemon_pid)));
      {
        std::lock_guard<std::mutex> lock(notes.mutex);
        s.segments = status_segments(notes.status);
      }
      // The heap in use (the resident size also holds freed memory kept for reuse: core/common/allocator.hpp).
      if (auto text = read_file(state + "/latency.json"); text) {
        const auto r = nlohmann::json::parse(*text, nullptr, false);
        if (r.is_object() && r.contains("memory")) s.heap_mb = r["memory"].value("heap_in_use_bytes", 0.0) / (1 << 20);
      }
      samples.push_back(s);
      std::printf("t %5.0f s: RSS %.0f MB, heap in use %.0f MB, %zu descriptors, %zu segments\n", t, s.rss_mb, s.heap_mb,
                  s.fds, s.segments);
      std::fflush(stdout);
      next_sample += 10;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  stop_chaos = true;
  chaos_thread.join();
  std::this_thread::sleep_for(std::chrono::seconds(5));  // the last frames through
  ::kill(daemon_pid, SIGTERM);
  const int daemon_exit = wait_exit(daemon_pid);
  stop_notes = true;
  note_thread.join();
  const double total_s = since(t0);

  // What segmapd reported at shutdown, and its log's reloads and exports.
  nlohmann::json report;
  if (auto text = read_file(state + "/latency.json"); text) report = nlohmann::json::parse(*text, nullptr, false);
  size_t reloads_applied = 0, exports_written = 0, watchdog_errors = 0;
  {
    std::ifstream in(log);
    for (std::string line; std::getline(in, line);) {
      reloads_applied += line.find("reload: daemon.export_threshold applied") != std::string::npos;
      exports_written += line.find("export: ") != std::string::npos && line.find(" -> ") != std::string::npos;
      watchdog_errors += line.find("made no progress") != std::string::npos;
    }
  }
  // Localizations against the truth: a keyframe's scan time, taken modulo its
  // sender's pass, names the frame of the robot's recording.
  size_t located = 0, true_ones = 0;
  double worst_m = 0, worst_deg = 0;
  auto truth_at = [&](int robot, double t) -> const Eigen::Isometry3d* {
    if (robot < 0 || static_cast<size_t>(robot) >= n_robots) return nullptr;
    const auto& r = robots[static_cast<size_t>(robot)];
    const double rem = std::fmod(t - r.times.front() + 1e-6, pass_s[static_cast<size_t>(robot)]) + r.times.front() - 1e-6;
    const auto it = std::lower_bound(r.times.begin(), r.times.end(), rem - 1e-4);
    if (it == r.times.end() || std::abs(*it - rem) > 1e-3) return nullptr;
    return &r.poses[static_cast<size_t>(it - r.times.begin())];
  };
  {
    std::ifstream in(state + "/localizations.jsonl");
    for (std::string line; std::getline(in, line);) {
      const auto j = nlohmann::json::parse(line, nullptr, false);
      if (j.is_discarded()) continue;
      const Eigen::Isometry3d* a = truth_at(j.value("target_id", -1), j.value("target_time", -1.0));
      const Eigen::Isometry3d* b = truth_at(j.value("source_id", -1), j.value("source_time", -1.0));
      ++located;
      if (!a || !b) continue;
      Eigen::Isometry3d est = Eigen::Isometry3d::Identity();
      const auto& m = j["target_T_source"];
      for (int row = 0; row < 3; ++row)
        for (int col = 0; col < 4; ++col) est.matrix()(row, col) = m[static_cast<size_t>(row * 4 + col)].get<double>();
      const PoseError e = pose_error(est, a->inverse() * *b);
      true_ones += e.is_true();
      if (!e.is_true()) {
        worst_m = std::max(worst_m, e.translation_m);
        worst_deg = std::max(worst_deg, e.rotation_deg);
      }
    }
  }
  double max_gap = 0;
  {
    std::lock_guard<std::mutex> lock(notes.mutex);
    for (size_t i = 1; i < notes.pings.size(); ++i) max_gap = std::max(max_gap, notes.pings[i] - notes.pings[i - 1]);
  }
  // Memory after warm-up (the first two minutes): growth, and what the map's growth explains.
  double rss_warm = 0, rss_end = 0, heap_warm = -1, heap_end = -1, t_warm = 0, t_end = 0;
  size_t seg_warm = 0, seg_end = 0;
  size_t fds_min = SIZE_MAX, fds_max = 0;
  for (const Sample& s : samples) {
    fds_min = std::min(fds_min, s.fds);
    fds_max = std::max(fds_max, s.fds);
    if (rss_warm == 0 && s.t >= std::min(120.0, run_s / 3)) { rss_warm = s.rss_mb; seg_warm = s.segments; heap_warm = s.heap_mb; t_warm = s.t; }
    rss_end = s.rss_mb;
    seg_end = s.segments;
    heap_end = s.heap_mb;
    t_end = s.t;
  }
  const double bytes_per_segment =
      seg_end > seg_warm ? (rss_end - rss_warm) * (1 << 20) / static_cast<double>(seg_end - seg_warm) : 0.0;

  const auto cpu = kernels::detect_cpu_features();
  JsonWriter j;
  j.begin_object().key("cpu").value(cpu.brand).key("world").value(world).key("robots").value(static_cast<uint64_t>(n_robots));
  j.key("minutes").value(minutes).key("turns").value(turns).key("wall_s").value(total_s).key("daemon_exit").value(daemon_exit);
  j.key("chaos_sent").begin_object();
  for (const auto& [kind, n] : chaos.sent) j.key(kind).value(n);
  j.end_object();
  j.key("sender_killed_at_s").value(kill_at).key("sender_restarted_at_pass").value(restarted_at_pass);
  j.key("reloads").value(reloads).key("reloads_applied").value(static_cast<uint64_t>(reloads_applied));
  j.key("exports_requested").value(exports).key("exports_written").value(static_cast<uint64_t>(exports_written));
  j.key("watchdog").begin_object().key("period_s").value(watchdog_s).key("pings").value(static_cast<uint64_t>(notes.pings.size()));
  j.key("longest_gap_s").value(max_gap).key("starved_logged").value(static_cast<uint64_t>(watchdog_errors)).end_object();
  j.key("localizations").begin_object().key("found").value(static_cast<uint64_t>(located));
  j.key("true").value(static_cast<uint64_t>(true_ones)).key("worst_false_m").value(worst_m).key("worst_false_deg").value(worst_deg).end_object();
  j.key("memory").begin_object().key("rss_after_warmup_mb").value(rss_warm).key("rss_end_mb").value(rss_end);
  j.key("segments_after_warmup").value(static_cast<uint64_t>(seg_warm)).key("segments_end").value(static_cast<uint64_t>(seg_end));
  j.key("rss_bytes_per_new_segment").value(bytes_per_segment);
  // Per scan of all robots (10 Hz each) after warm-up: what grows with time rather than with the map.
  const double scans_after_warmup = (t_end - t_warm) * 10.0 * static_cast<double>(n_robots);
  j.key("heap_in_use_after_warmup_mb").value(heap_warm).key("heap_in_use_end_mb").value(heap_end);
  j.key("heap_bytes_per_scan_after_warmup")
      .value(scans_after_warmup > 0 && heap_warm >= 0 ? (heap_end - heap_warm) * (1 << 20) / scans_after_warmup : 0.0);
  j.key("rss_bytes_per_scan_after_warmup")
      .value(scans_after_warmup > 0 ? (rss_end - rss_warm) * (1 << 20) / scans_after_warmup : 0.0).end_object();
  j.key("fds").begin_object().key("min").value(static_cast<uint64_t>(fds_min == SIZE_MAX ? 0 : fds_min));
  j.key("max").value(static_cast<uint64_t>(fds_max)).end_object();
  j.key("samples").begin_array();
  for (const Sample& s : samples)
    j.begin_object().key("t_s").value(s.t).key("rss_mb").value(s.rss_mb).key("heap_in_use_mb").value(s.heap_mb)
        .key("fds").value(static_cast<uint64_t>(s.fds))
        .key("segments").value(static_cast<uint64_t>(s.segments)).end_object();
  j.end_array().end_object();
  // The daemon's own report beside: frames by reason, drops, per-stage latency over the run.
  nlohmann::json whole = nlohmann::json::parse(j.str());
  whole["daemon_report"] = report;
  const std::string out = whole.dump(1);
  uint64_t chaos_total = 0;
  for (const auto& [kind, n] : chaos.sent) chaos_total += n;
  std::printf("perf_soak on %s: %zu robots, %.1f min; chaos %zu connections; localizations %zu (%zu true); RSS %.0f -> %.0f MB "
              "(%zu -> %zu segments); descriptors %zu-%zu; watchdog longest gap %.1f s of %.0f; reloads %zu/%d, exports %zu/%d; "
              "exit %d\n",
              cpu.brand.c_str(), n_robots, minutes, static_cast<size_t>(chaos_total), located, true_ones,
              rss_warm, rss_end, seg_warm, seg_end, fds_min, fds_max, max_gap, watchdog_s, reloads_applied, reloads,
              exports_written, exports, daemon_exit);
  if (!json_out.empty()) {
    auto s = write_file_atomically(json_out, out + "\n");
    if (!s) { std::fprintf(stderr, "perf_soak: %s\n", s.error().c_str()); return 1; }
  }
  std::error_code ec;
  fs::remove_all(work, ec);
  return daemon_exit == 0 ? 0 : 1;
}
