// segmapd under overload: live robots over the socket sending faster than
// 10 Hz (--rate) and denser scans than recorded (--points: each scan's points
// repeated with 1 cm of jitter) for --seconds, then at the recorded 10 Hz for
// --recover-seconds, then nothing. Reports, per phase, the frames sent,
// accepted and dropped (input queue) and the batches dropped (localization
// queue), the end-to-end latency of what was kept; every second the resident
// memory and open descriptors; every 0.1 s whether the watchdog would be fed
// (Daemon::healthy, as segmapd asks it); and how long the daemon took to
// catch up once the senders stopped. JSON with --json.
//   perf_overload [--world DIR | --route R] [--robots N] [--rate HZ] [--points K] [--seconds S] [--recover-seconds S]
//                 [--turns T] [--queue-capacity N] [--stale-after S] [--max-stall S] [--json F]
#include <dirent.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <thread>

#include <spdlog/sinks/null_sink.h>
#include <spdlog/spdlog.h>

#include "core/common/allocator.hpp"
#include "core/common/command_line.hpp"
#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/config/config.hpp"
#include "core/io/kitti.hpp"
#include "daemon/daemon.hpp"
#include "daemon/frame.hpp"
#include "perf/daemon_client.hpp"
#include "segmap/kernels/cpu_features.hpp"
#include "tools/sim/simulate.hpp"

using namespace segmap;
namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;

using perf::connect_to;
using perf::open_fds;
using perf::rss_mb;
using perf::write_all;

// One robot's recording, read scan by scan as it is sent (the benchmark's
// own memory stays out of the resident size it reports).
struct Recording {
  std::vector<std::string> scans;
  std::vector<Eigen::Isometry3d> poses;
};

Result<Recording> open_recording(const std::string& dir) {
  auto seq = io::open_kitti_sequence(dir);
  if (!seq) return Error{seq.error()};
  return Recording{seq->scan_files, seq->odometry.empty() ? seq->poses : seq->odometry};
}

// A scan `copies` times denser: its points repeated, each copy 1 cm off the
// last (no random numbers: the senders share the daemon's cores).
PointCloud densify(const PointCloud& scan, int copies) {
  PointCloud dense = scan;
  dense.reserve(scan.size() * static_cast<size_t>(copies));
  for (int c = 1; c < copies; ++c) {
    const float d = 0.01f * static_cast<float>(c);
    for (size_t i = 0; i < scan.size(); ++i) dense.push_back(scan.x[i] + d, scan.y[i] - d, scan.z[i] + d, scan.intensity[i]);
  }
  return dense;
}

double thread_cpu_s() {
  timespec ts{};
  ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

struct Phase {
  const char* name;
  double rate_hz, seconds;
  bool dense;
};

struct Totals {  // summed over robots, from the report
  uint64_t accepted = 0, scans = 0, input_dropped = 0, batches = 0, dropped = 0;
  uint64_t stale_frames = 0, stale_batches = 0;  // dropped for waiting longer than daemon.stale_after_s
  HistogramSnapshot end_to_end;
};
Totals totals(const daemon::DaemonReport& r) {
  Totals t;
  t.accepted = r.frames_accepted;
  for (const auto& rb : r.robots) {
    t.scans += rb.scans;
    t.input_dropped += rb.input_dropped;
    t.batches += rb.batches;
    t.dropped += rb.dropped;
    t.stale_frames += rb.stale_frames;
    t.stale_batches += rb.stale_batches;
  }
  for (const auto& h : r.histograms)
    if (h.stage == "end_to_end") t.end_to_end.merge(h.data);
  return t;
}

HistogramSnapshot minus(HistogramSnapshot a, const HistogramSnapshot& b) {
  for (size_t i = 0; i < a.counts.size(); ++i) a.counts[i] -= b.counts[i];
  a.count -= b.count;
  a.sum -= b.sum;
  return a;  // max stays the run's
}

}  // namespace

int main(int argc, char** argv) {
  keep_freed_memory_for_reuse();  // as segmapd does
  std::string world_dir, json_out, route_spec = "loop:1200:3";
  int robots = 2, points = 3, turns = 8, queue_capacity = 32;
  double rate = 20, seconds = 30, recover_seconds = 15, max_stall_s = 5, stale_after_s = 1.0;
  CLI::App app("segmapd under overload: faster and denser live input, then the recorded rate, then none.", "perf_overload");
  using command_line::Kind;
  using command_line::value_check;
  app.add_option("--world", world_dir, "a rendered world (robot_K folders; default: render --route)");
  app.add_option("--route", route_spec, "the route rendered when no --world is given (default loop:1200:3)");
  app.add_option("--robots", robots, "live robots (default 2)")->check(value_check(Kind::kInteger, 1, 16));
  app.add_option("--rate", rate, "overload: frames per second per robot (default 20)")->check(value_check(Kind::kNumber, 1, 1000));
  app.add_option("--points", points, "overload: each scan's points this many times (default 3)")->check(value_check(Kind::kInteger, 1, 10));
  app.add_option("--seconds", seconds, "overload phase, s (default 30)")->check(value_check(Kind::kNumber, 1, 3600));
  app.add_option("--recover-seconds", recover_seconds, "10 Hz phase after it, s (default 15)")->check(value_check(Kind::kNumber, 0, 3600));
  app.add_option("--queue-capacity", queue_capacity, "daemon.queue_capacity (default 32, the service's)")
      ->check(value_check(Kind::kInteger, 1, 100000));
  app.add_option("--stale-after", stale_after_s, "daemon.stale_after_s (default 1, the service's; 0: no bound)")
      ->check(value_check(Kind::kNumber, 0, 3600));
  app.add_option("--turns", turns, "description.turns (default 8, the service's)")->check(value_check(Kind::kInteger, 1, 32));
  app.add_option("--max-stall", max_stall_s, "a thread this long without progress starves the watchdog, s (default 5)")
      ->check(value_check(Kind::kNumber, 0.1, 600));
  app.add_option("--json", json_out, "write the results here");
  if (auto exit_code = command_line::parse(app, argc, argv, "perf_overload")) return *exit_code;

  const std::string tmp = (fs::temp_directory_path() / ("segmap_perf_overload_" + std::to_string(::getpid()))).string();
  if (world_dir.empty()) {
    auto route = sim::load_route(route_spec);
    if (!route) { std::fprintf(stderr, "perf_overload: %s\n", route.error().c_str()); return 1; }
    sim::WorldParams wp;
    wp.seed = 17;
    auto world = sim::generate_world(*route, wp);
    if (!world) { std::fprintf(stderr, "perf_overload: %s\n", world.error().c_str()); return 1; }
    sim::SimParams sp;
    sp.first_frame = 0;
    sp.last_frame = route->samples.size();
    sp.robots = robots;
    sp.threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    world_dir = tmp + "/world";
    std::fprintf(stderr, "rendering %s for %d robots into %s ...\n", route_spec.c_str(), robots, world_dir.c_str());
    if (auto s = sim::simulate(*world, sp, world_dir, nullptr); !s) { std::fprintf(stderr, "perf_overload: %s\n", s.error().c_str()); return 1; }
  }
  std::vector<Recording> recordings;
  for (int r = 0; r < robots; ++r) {
    auto rec = open_recording(world_dir + "/robot_" + std::to_string(r));
    if (!rec) { std::fprintf(stderr, "perf_overload: %s\n", rec.error().c_str()); return 1; }
    recordings.push_back(std::move(*rec));
  }

  // The service's configuration (config/segmapd.toml) with live robots on a socket of our own.
  const std::string sock = tmp + "/segmapd.sock";
  std::string toml = "[description]\ndescriptor = \"cnn\"\nmodel = \"" SEGMAP_SOURCE_DIR "/models/segmap64.segmapnn\"\n"
                     "int8 = true\nturns = " + std::to_string(turns) + "\nmax_views_per_scan = 8\n"
                     "[daemon]\nstate_dir = \"" + tmp + "/state\"\nsocket = \"" + sock + "\"\nsnapshot_interval_s = 0\n"
                     "max_points_per_frame = " + std::to_string(400000 * points) + "\nqueue_capacity = " +
                     std::to_string(queue_capacity) + "\nstale_after_s = " + std::to_string(stale_after_s) + "\n";
  for (int r = 0; r < robots; ++r) toml += "[[robot]]\nname = \"robot_" + std::to_string(r) + "\"\n";
  auto cfg = parse_config(toml, "perf_overload.toml");
  if (!cfg) { std::fprintf(stderr, "perf_overload: %s\n", cfg.error().c_str()); return 1; }
  // segmapd feeds the watchdog while every thread moved within half of WatchdogSec (systemd/segmapd.service).
  const double watchdog_s = max_stall_s;
  auto quiet = std::make_shared<spdlog::logger>("perf", std::make_shared<spdlog::sinks::null_sink_mt>());
  auto dm = daemon::Daemon::create(*cfg, "perf_overload.toml", quiet);
  if (!dm) { std::fprintf(stderr, "perf_overload: %s\n", dm.error().c_str()); return 1; }
  daemon::Daemon& d = **dm;
  if (auto s = d.start(); !s) { std::fprintf(stderr, "perf_overload: %s\n", s.error().c_str()); return 1; }

  const Phase phases[] = {{"overload", rate, seconds, true}, {"recorded", 10.0, recover_seconds, false}};
  std::atomic<bool> sampling{true};
  std::atomic<uint64_t> samples{0}, starved{0};
  struct Sample {
    double t_s, rss_mb;
    int open_fds;
    uint64_t map_segments;
  };
  std::vector<Sample> memory;
  // The senders connect first: the descriptors sampled are those of a daemon serving them.
  std::vector<int> fds;
  for (int r = 0; r < robots; ++r) fds.push_back(connect_to(sock, 200));
  for (int fd : fds)
    if (fd < 0) { std::fprintf(stderr, "perf_overload: cannot connect to %s\n", sock.c_str()); return 1; }
  const auto t0 = Clock::now();
  std::thread sampler([&] {
    for (int k = 0; sampling.load(); ++k) {
      ++samples;
      starved += !d.healthy(watchdog_s);
      if (k % 10 == 0)
        memory.push_back({std::chrono::duration<double>(Clock::now() - t0).count(), rss_mb(), open_fds(), d.report().map_segments});
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });

  std::vector<uint64_t> sent_per_phase(std::size(phases), 0);
  std::vector<double> phase_s(std::size(phases), 0.0);  // how long the senders took: longer when the socket pushes back
  std::vector<double> sender_cpu_s(std::size(phases), 0.0);  // the load generator's share of the cores
  std::vector<Totals> after;
  std::vector<std::thread> senders;
  std::atomic<uint64_t> sent{0};
  std::vector<size_t> next_scan(static_cast<size_t>(robots), 0);
  std::vector<double> stamp(static_cast<size_t>(robots), 0.0);
  for (size_t p = 0; p < std::size(phases); ++p) {
    const Phase& ph = phases[p];
    const uint64_t before = sent.load();
    const auto phase_start = Clock::now();
    std::vector<double> cpu_of_robot(static_cast<size_t>(robots), 0.0);
    senders.clear();
    for (int r = 0; r < robots; ++r)
      senders.emplace_back([&, r] {
        const auto start = Clock::now();
        const size_t frames = static_cast<size_t>(ph.rate_hz * ph.seconds);
        const Recording& rec = recordings[static_cast<size_t>(r)];
        const double cpu0 = thread_cpu_s();
        for (size_t k = 0; k < frames; ++k) {
          const size_t i = next_scan[static_cast<size_t>(r)]++ % rec.scans.size();
          auto scan = io::read_kitti_bin(rec.scans[i]);
          if (!scan) return;
          daemon::Frame f;
          f.robot = static_cast<uint16_t>(r);
          f.time = (stamp[static_cast<size_t>(r)] += 1.0 / ph.rate_hz);
          f.pose = rec.poses[i];
          f.points = ph.dense ? densify(*scan, points) : std::move(*scan);
          std::this_thread::sleep_until(start + std::chrono::duration<double>(static_cast<double>(k) / ph.rate_hz));
          if (!write_all(fds[static_cast<size_t>(r)], daemon::encode_frame(f, true))) break;
          ++sent;
        }
        // Reading, densifying, encoding and sending (sleeping and blocking on the socket cost none).
        cpu_of_robot[static_cast<size_t>(r)] = thread_cpu_s() - cpu0;
      });
    for (auto& t : senders) t.join();
    sent_per_phase[p] = sent.load() - before;
    phase_s[p] = std::chrono::duration<double>(Clock::now() - phase_start).count();
    for (double c : cpu_of_robot) sender_cpu_s[p] += c;
    after.push_back(totals(d.report()));
  }
  // Caught up: every accepted frame described or dropped, every batch localized or dropped.
  const auto quiet_from = Clock::now();
  double catch_up_s = -1;
  while (std::chrono::duration<double>(Clock::now() - quiet_from).count() < 120) {
    const Totals t = totals(d.report());
    if (t.accepted == sent.load() && t.scans + t.input_dropped + t.stale_frames == t.accepted &&
        t.batches + t.dropped + t.stale_batches == t.scans) {
      catch_up_s = std::chrono::duration<double>(Clock::now() - quiet_from).count();
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const Totals end = totals(d.report());
  sampling = false;
  sampler.join();
  for (int fd : fds) ::close(fd);
  (void)d.stop();
  std::error_code ec;
  fs::remove_all(tmp, ec);

  const std::string cpu = kernels::detect_cpu_features().brand;
  std::printf("perf_overload on %s (%u cores): %d live robots, %d turns\n", cpu.c_str(), std::thread::hardware_concurrency(),
              robots, turns);
  JsonWriter j;
  j.begin_object().key("cpu").value(cpu).key("cores").value(static_cast<uint64_t>(std::thread::hardware_concurrency()));
  j.key("robots").value(robots).key("turns").value(turns).key("queue_capacity").value(cfg->daemon.queue_capacity);
  j.key("stale_after_s").value(cfg->daemon.stale_after_s);
  j.key("phases").begin_array();
  Totals prev;
  for (size_t p = 0; p < std::size(phases); ++p) {
    const Totals& t = after[p];
    const HistogramSnapshot e2e = minus(t.end_to_end, prev.end_to_end);
    const double achieved_hz = static_cast<double>(sent_per_phase[p]) / robots / std::max(phase_s[p], 1e-9);
    std::printf("%-9s %5.0f Hz x%d points, %4.0f s: sent %llu in %.0f s (%.1f Hz a robot; senders' CPU %.0f s), accepted %llu, "
                "frames dropped %llu (stale %llu), batches dropped %llu (stale %llu); kept end-to-end p50 %.0f ms p99 %.0f ms\n",
                phases[p].name, phases[p].rate_hz, phases[p].dense ? points : 1, phases[p].seconds,
                static_cast<unsigned long long>(sent_per_phase[p]), phase_s[p], achieved_hz, sender_cpu_s[p], static_cast<unsigned long long>(t.accepted - prev.accepted),
                static_cast<unsigned long long>(t.input_dropped - prev.input_dropped),
                static_cast<unsigned long long>(t.stale_frames - prev.stale_frames),
                static_cast<unsigned long long>(t.dropped - prev.dropped),
                static_cast<unsigned long long>(t.stale_batches - prev.stale_batches), e2e.quantile(0.5) * 1e3,
                e2e.quantile(0.99) * 1e3);
    j.begin_object().key("name").value(phases[p].name).key("rate_hz").value(phases[p].rate_hz);
    j.key("points_factor").value(phases[p].dense ? points : 1).key("seconds").value(phases[p].seconds);
    j.key("sent").value(sent_per_phase[p]).key("sending_s").value(phase_s[p]).key("achieved_hz").value(achieved_hz);
    j.key("sender_cpu_s").value(sender_cpu_s[p]);
    j.key("accepted").value(t.accepted - prev.accepted);
    j.key("frames_dropped").value(t.input_dropped - prev.input_dropped).key("batches_dropped").value(t.dropped - prev.dropped);
    j.key("frames_stale").value(t.stale_frames - prev.stale_frames).key("batches_stale").value(t.stale_batches - prev.stale_batches);
    j.key("end_to_end_ms").begin_object().key("count").value(e2e.count).key("p50").value(e2e.quantile(0.5) * 1e3);
    j.key("p99").value(e2e.quantile(0.99) * 1e3).end_object().end_object();
    prev = t;
  }
  j.end_array();
  double rss_first = memory.empty() ? 0 : memory.front().rss_mb, rss_max = 0;
  int fd_min = 1 << 30, fd_max = 0;
  j.key("every_second").begin_array();
  for (const Sample& m : memory) {
    rss_max = std::max(rss_max, m.rss_mb);
    fd_min = std::min(fd_min, m.open_fds);
    fd_max = std::max(fd_max, m.open_fds);
    j.begin_object().key("t_s").value(m.t_s).key("rss_mb").value(m.rss_mb).key("open_fds").value(m.open_fds);
    j.key("map_segments").value(m.map_segments).end_object();
  }
  j.end_array();
  j.key("watchdog").begin_object().key("samples").value(samples.load()).key("starved").value(starved.load()).end_object();
  j.key("catch_up_s").value(catch_up_s).key("final").begin_object().key("accepted").value(end.accepted);
  j.key("scans").value(end.scans).key("frames_dropped").value(end.input_dropped).key("batches").value(end.batches);
  j.key("batches_dropped").value(end.dropped).key("frames_stale").value(end.stale_frames);
  j.key("batches_stale").value(end.stale_batches).end_object().end_object();
  std::printf("memory: RSS %.0f MB at start, %.0f MB at most; open descriptors %d..%d; watchdog starved in %llu of %llu "
              "samples; caught up %.1f s after the senders stopped\n",
              rss_first, rss_max, fd_min, fd_max, static_cast<unsigned long long>(starved.load()),
              static_cast<unsigned long long>(samples.load()), catch_up_s);
  if (!json_out.empty())
    if (auto s = write_file_atomically(json_out, j.str() + "\n"); !s) { std::fprintf(stderr, "perf_overload: %s\n", s.error().c_str()); return 1; }
  return catch_up_s >= 0 ? 0 : 1;
}
