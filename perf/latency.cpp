// The daemon's latency suite: a simulated world on the KITTI 00 route (exact
// ground truth, drifting odometry) replayed through segmapd's pipeline at the
// recorded 10 Hz, with 1 and 5 robots, for eigen, fp32 and int8 descriptors;
// per-stage p50/p99/max, end to end, drops, and whether every robot stayed
// inside the 100 ms budget. The baseline: single-threaded `segmap replay` of
// the same robots, as fast as it goes (ms per scan).
//
//   perf_latency [--world DIR] [--frames a:b] [--robots 1,5] [--descriptors eigen,fp32,int8]
//                [--json out.json]   (a CNN descriptor with "xK", e.g. int8x8: description.turns = K)
//
// Without --world it renders one (the whole KITTI 00 route from ../shared,
// 4541 frames split among 5 robots as the paper's multi-robot experiment,
// seed 17: revisits within and across robots) into a temp folder.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <thread>

#include <spdlog/sinks/null_sink.h>
#include <spdlog/spdlog.h>

#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/pipeline/replay.hpp"
#include "daemon/daemon.hpp"
#include "segmap/kernels/cpu_features.hpp"
#include "tools/sim/simulate.hpp"

using namespace segmap;
namespace fs = std::filesystem;

namespace {

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  for (std::string item; std::getline(in, item, ',');) out.push_back(item);
  return out;
}

// "eigen", "fp32", "int8", the CNN ones with "xK" for description.turns = K.
std::string descriptor_toml(const std::string& d) {
  if (d == "eigen") return "";
  const size_t x = d.find('x');
  const std::string precision = d.substr(0, x);
  return "[description]\ndescriptor = \"cnn\"\nmodel = \"" SEGMAP_SOURCE_DIR "/models/segmap64.segmapnn\"\nint8 = " +
         std::string(precision == "int8" ? "true" : "false") + "\nturns = " +
         (x == std::string::npos ? std::string("1") : d.substr(x + 1)) + "\n";
}

struct RunResult {
  int robots = 0;
  std::string descriptor;
  daemon::DaemonReport report;
  double wall_s = 0;
};

}  // namespace

int main(int argc, char** argv) {
  std::string world_dir, json_out, frames = "0:4541";
  std::vector<int> robot_counts = {1, 5};
  std::vector<std::string> descriptors = {"eigen", "fp32", "int8"};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--world" && i + 1 < argc) world_dir = argv[++i];
    else if (a == "--frames" && i + 1 < argc) frames = argv[++i];
    else if (a == "--json" && i + 1 < argc) json_out = argv[++i];
    else if (a == "--robots" && i + 1 < argc) { robot_counts.clear(); for (auto& s : split(argv[++i])) robot_counts.push_back(std::stoi(s)); }
    else if (a == "--descriptors" && i + 1 < argc) descriptors = split(argv[++i]);
    else {
      std::fprintf(stderr, "usage: perf_latency [--world DIR] [--frames a:b] [--robots 1,5] [--descriptors eigen,fp32,int8] [--json F]\n");
      return 2;
    }
  }
  const int max_robots = *std::max_element(robot_counts.begin(), robot_counts.end());
  std::string route_name;
  std::string tmp;
  if (world_dir.empty()) {
    const std::string kitti = std::string(SEGMAP_SHARED_DIR) + "/data/kitti00_gt_poses/KITTI_00_gt.txt";
    auto route = sim::load_route(fs::exists(kitti) ? kitti : std::string("loop:1000:3"));
    if (!route) { std::fprintf(stderr, "perf_latency: %s\n", route.error().c_str()); return 1; }
    route_name = fs::exists(kitti) ? "KITTI 00 frames " + frames : "loop:1000:3 (../shared absent)";
    sim::WorldParams wp;
    wp.seed = 17;
    sim::SimParams sp;
    const size_t colon = frames.find(':');
    sp.first_frame = std::stoul(frames.substr(0, colon));
    sp.last_frame = std::min(route->samples.size(), static_cast<size_t>(std::stoul(frames.substr(colon + 1))));
    sp.robots = max_robots;
    sp.threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    auto world = sim::generate_world(*route, wp);
    if (!world) { std::fprintf(stderr, "perf_latency: %s\n", world.error().c_str()); return 1; }
    tmp = (fs::temp_directory_path() / ("segmap_perf_latency_" + std::to_string(::getpid()))).string();
    world_dir = tmp + "/world";
    std::fprintf(stderr, "rendering %s for %d robots into %s ...\n", route_name.c_str(), max_robots, world_dir.c_str());
    if (auto s = sim::simulate(*world, sp, world_dir, nullptr); !s) { std::fprintf(stderr, "perf_latency: %s\n", s.error().c_str()); return 1; }
  } else {
    route_name = world_dir;
  }
  std::vector<std::string> dirs;
  for (int r = 0; r < max_robots; ++r) dirs.push_back(world_dir + "/robot_" + std::to_string(r));

  auto quiet = std::make_shared<spdlog::logger>("perf", std::make_shared<spdlog::sinks::null_sink_mt>());
  std::vector<RunResult> runs;
  std::vector<std::pair<std::string, double>> baseline;  // descriptor/robots -> ms per scan
  const std::string state_root = (tmp.empty() ? (fs::temp_directory_path() / ("segmap_perf_latency_" + std::to_string(::getpid()))).string() : tmp) + "/state";
  for (const auto& d : descriptors) {
    for (int n : robot_counts) {
      std::string toml = descriptor_toml(d) + "[daemon]\nstate_dir = \"" + state_root + "/" + d + std::to_string(n) +
                         "\"\nrate = \"recorded\"\nsnapshot_interval_s = 0\n";
      for (int r = 0; r < n; ++r) toml += "[[robot]]\ndir = \"" + dirs[static_cast<size_t>(r)] + "\"\n";
      auto cfg = parse_config(toml, "perf_latency.toml");
      if (!cfg) { std::fprintf(stderr, "perf_latency: %s\n", cfg.error().c_str()); return 1; }
      auto dm = daemon::Daemon::create(*cfg, "perf_latency.toml", quiet);
      if (!dm) { std::fprintf(stderr, "perf_latency: %s\n", dm.error().c_str()); return 1; }
      const auto t0 = std::chrono::steady_clock::now();
      if (auto s = (*dm)->start(); !s) { std::fprintf(stderr, "perf_latency: %s\n", s.error().c_str()); return 1; }
      while (!(*dm)->finished()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
      (void)(*dm)->stop();
      RunResult rr{n, d, (*dm)->report(), std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()};
      std::fprintf(stderr, "%s, %d robot(s): %.1f s\n", d.c_str(), n, rr.wall_s);
      runs.push_back(std::move(rr));
      // The single-threaded twin on the same robots, as fast as it goes.
      std::vector<std::string> some(dirs.begin(), dirs.begin() + n);
      const auto b0 = std::chrono::steady_clock::now();
      auto rep = replay(some, *cfg);
      const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - b0).count();
      size_t scans = 0;
      if (rep) for (const auto& r : rep->robots) scans += r.scans;
      baseline.push_back({d + "/" + std::to_string(n), scans ? wall * 1e3 / static_cast<double>(scans) : 0.0});
    }
  }

  const std::string cpu = kernels::detect_cpu_features().brand;
  const unsigned cores = std::thread::hardware_concurrency();
  std::printf("perf_latency on %s (%u cores), %s, 10 Hz per robot, budget 100 ms end to end\n", cpu.c_str(), cores,
              route_name.c_str());
  std::printf("%-6s %6s | %-30s | %-15s | %6s %6s | %s\n", "desc", "robots", "p50/p99 ms: describe  match  verify",
              "end-to-end p50/p99", "drops", "held", "replay ms/scan");
  JsonWriter j;
  j.begin_object().key("cpu").value(cpu).key("cores").value(static_cast<uint64_t>(cores)).key("world").value(route_name);
  j.key("runs").begin_array();
  for (size_t k = 0; k < runs.size(); ++k) {
    const RunResult& rr = runs[k];
    std::map<std::string, HistogramSnapshot> stages;
    std::vector<HistogramSnapshot> per_robot_e2e(static_cast<size_t>(rr.robots));
    for (const auto& h : rr.report.histograms) {
      stages[h.stage].merge(h.data);
      if (h.stage == "end_to_end" && h.robot >= 0 && h.robot < rr.robots) per_robot_e2e[static_cast<size_t>(h.robot)].merge(h.data);
    }
    uint64_t drops = 0;
    for (const auto& r : rr.report.robots) drops += r.dropped + r.input_dropped;
    bool held = drops == 0;
    for (const auto& h : per_robot_e2e) held &= h.quantile(0.99) <= 0.100;
    const auto& e2e = stages["end_to_end"];
    auto ms = [](const HistogramSnapshot& h, double q) { return h.quantile(q) * 1e3; };
    std::printf("%-6s %6d | %8.1f/%-5.1f %5.1f/%-5.1f %5.1f/%-5.1f | %6.1f/%-8.1f | %6llu %6s | %.1f\n",
                rr.descriptor.c_str(), rr.robots, ms(stages["describe"], 0.5), ms(stages["describe"], 0.99),
                ms(stages["match"], 0.5), ms(stages["match"], 0.99), ms(stages["verify"], 0.5),
                ms(stages["verify"], 0.99), ms(e2e, 0.5), ms(e2e, 0.99), static_cast<unsigned long long>(drops),
                held ? "yes" : "NO", baseline[k].second);
    j.begin_object().key("robots").value(rr.robots).key("descriptor").value(rr.descriptor);
    j.key("stages").begin_object();
    for (const auto& [name, h] : stages) {
      if (h.count == 0 || name == "end_to_end") continue;
      j.key(name).begin_object().key("p50_ms").value(ms(h, 0.5)).key("p99_ms").value(ms(h, 0.99));
      j.key("max_ms").value(h.max * 1e3).key("count").value(h.count).end_object();
    }
    j.end_object();
    j.key("end_to_end").begin_object().key("p50_ms").value(ms(e2e, 0.5)).key("p99_ms").value(ms(e2e, 0.99));
    j.key("max_ms").value(e2e.max * 1e3).end_object();
    j.key("drops").value(drops).key("budget_held").value(held);
    j.key("localizations").value(rr.report.localizations).key("wall_s").value(rr.wall_s);
    j.key("replay_ms_per_scan").value(baseline[k].second);
    j.end_object();
  }
  j.end_array().end_object();
  if (!json_out.empty())
    if (auto s = write_file_atomically(json_out, j.str() + "\n", false); !s) {
      std::fprintf(stderr, "perf_latency: %s\n", s.error().c_str());
      return 1;
    }
  if (!tmp.empty()) {
    std::error_code ec;
    fs::remove_all(tmp, ec);
  } else {
    std::error_code ec;
    fs::remove_all(state_root, ec);
  }
  return 0;
}
