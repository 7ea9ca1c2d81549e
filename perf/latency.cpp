// The daemon's latency suite: a simulated world on the KITTI 00 route (exact
// ground truth, drifting odometry) replayed through segmapd's pipeline at the
// recorded 10 Hz, with 1 and 5 robots, for eigen, fp32 and int8 descriptors;
// per-stage p50/p99/max, end to end, drops, and whether every robot stayed
// inside the 100 ms budget. The baseline: single-threaded `segmap replay` of
// the same robots, as fast as it goes (ms per scan).
//
//   perf_latency [--world DIR[,DIR…]] [--frames a:b] [--robots 1,5,10] [--descriptors eigen,fp32,int8]
//                [--set section.key=value]… [--json out.json]
//   (a CNN descriptor with "xK", e.g. int8x8: description.turns = K; --set
//   adds a configuration key to every run, e.g. --set daemon.merge_wait_s=0)
//
// Without --world it renders the whole KITTI 00 route from ../shared (4541
// frames, seed 17: revisits within and across robots) split among each robot
// count above 1 (5: the paper's multi-robot experiment) into a temp folder.
// The replay twin also gives the CPU per scan by stage, the localizer's
// breakdown (where views stopped short of a localization) beside the revisits
// the ground truth holds, and every robot's ATE before and after optimising.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <thread>

#include <spdlog/sinks/null_sink.h>
#include <spdlog/spdlog.h>

#include "core/common/allocator.hpp"
#include "core/common/command_line.hpp"
#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/pipeline/replay.hpp"
#include "perf/config_sections.hpp"
#include "perf/stats.hpp"
#include "daemon/daemon.hpp"
#include "segmap/kernels/cpu_features.hpp"
#include "tools/sim/simulate.hpp"

using namespace segmap;
namespace fs = std::filesystem;

namespace {

using perf::Sections;
using perf::to_toml;
void add_descriptor(const std::string& d, Sections* s) { perf::add_descriptor(d, SEGMAP_SOURCE_DIR "/models/segmap64.segmapnn", s); }

struct RunResult {
  int robots = 0;
  std::string descriptor;
  daemon::DaemonReport report;
  double wall_s = 0;
};


using perf::quantile;

// One ScanCost figure of every scan.
template <typename F>
std::vector<double> per_scan(const std::vector<ScanCost>& costs, F figure) {
  std::vector<double> v;
  v.reserve(costs.size());
  for (const auto& c : costs) v.push_back(static_cast<double>(figure(c)));
  return v;
}

// {"p50": …, "p99": …, then "mean" or "max"}
void write_summary(JsonWriter& j, const char* name, const std::vector<double>& v, bool mean) {
  j.key(name).begin_object().key("p50").value(quantile(v, 0.5)).key("p99").value(quantile(v, 0.99));
  if (mean) {
    double sum = 0;
    for (double x : v) sum += x;
    j.key("mean").value(v.empty() ? 0.0 : sum / static_cast<double>(v.size()));
  } else {
    j.key("max").value(v.empty() ? 0.0 : *std::max_element(v.begin(), v.end()));
  }
  j.end_object();
}

// CPU per scan by stage (the replay twin: one thread, no waiting), and the views a scan described and left waiting.
void write_costs(JsonWriter& j, const std::vector<ScanCost>& costs) {
  using Field = double ScanCost::*;
  const std::pair<const char*, Field> stages[] = {
      {"odometry", &ScanCost::odometry_ms}, {"filter", &ScanCost::filter_ms},     {"voxel", &ScanCost::voxel_ms},
      {"segment", &ScanCost::segment_ms},   {"preprocess", &ScanCost::preprocess_ms},
      {"describe", &ScanCost::describe_ms}, {"match", &ScanCost::match_ms},       {"verify", &ScanCost::verify_ms},
      {"optimise", &ScanCost::optimise_ms}};
  j.key("cpu_per_scan_ms").begin_object();
  for (const auto& [name, field] : stages)
    write_summary(j, name, per_scan(costs, [f = field](const ScanCost& c) { return c.*f; }), true);
  write_summary(j, "total", per_scan(costs, [](const ScanCost& c) { return c.total_ms(); }), true);
  j.end_object();
  write_summary(j, "views_per_scan", per_scan(costs, [](const ScanCost& c) { return c.views; }), false);
  write_summary(j, "views_waiting", per_scan(costs, [](const ScanCost& c) { return c.views_waiting; }), false);
}

// The replay's localizations against the truth, summed over robot pairs.
struct Tally {
  size_t windows = 0, found = 0, good = 0, bad = 0;
  double worst_m = 0, worst_deg = 0;
};
Tally tally(const ReplayResult& r) {
  Tally t;
  for (const auto& v : r.revisits) {
    t.windows += v.windows;
    t.found += v.localizations;
    t.good += v.true_localizations;
  }
  for (const auto& l : r.localizations) {
    t.bad += l.truth_known && !l.is_true;
    t.worst_m = std::max(t.worst_m, l.translation_error_m);
    t.worst_deg = std::max(t.worst_deg, l.rotation_error_deg);
  }
  return t;
}

// What became of the views on their way to a localization, and the revisits
// the ground truth says there were.
void write_breakdown(JsonWriter& j, const ReplayResult& r) {
  const LocalizerCounts& c = r.counts;
  j.key("localization_breakdown").begin_object();
  j.key("views").value(c.views).key("views_vehicles").value(c.views_vehicles);
  j.key("views_before_map").value(c.views_before_map).key("candidates").value(c.candidates);
  j.key("verifications").value(c.verifications).key("recognitions").value(c.recognitions);
  j.key("rate_limited").value(c.rate_limited).key("refined").value(c.refined);
  j.key("refinement_refused").value(c.refinement_refused).key("localizations").value(c.localizations);
  j.key("by_pairs_from_min").array(c.by_pairs.begin(), c.by_pairs.end());
  const Tally t = tally(r);
  j.key("worst_error").begin_object().key("m").value(t.worst_m).key("deg").value(t.worst_deg).end_object();
  j.key("revisit_windows").value(static_cast<uint64_t>(t.windows));
  j.key("replay_localizations").value(static_cast<uint64_t>(t.found)).key("replay_true").value(static_cast<uint64_t>(t.good));
  j.key("replay_false").value(static_cast<uint64_t>(t.bad));
  j.key("pairs").begin_array();
  for (const auto& v : r.revisits) {
    j.begin_object().key("source").value(v.source_robot).key("target").value(v.target_robot);
    j.key("windows").value(static_cast<uint64_t>(v.windows)).key("localizations").value(static_cast<uint64_t>(v.localizations));
    j.key("true").value(static_cast<uint64_t>(v.true_localizations)).end_object();
  }
  j.end_array().end_object();
  j.key("ate_m").begin_array();
  for (const auto& rb : r.robots)
    j.begin_object().key("odometry").value(rb.ate_odometry_m).key("optimised").value(rb.ate_optimised_m).end_object();
  j.end_array();
}

struct World {
  int robots = 0;  // the route split this many ways
  std::string dir;
};

}  // namespace

int main(int argc, char** argv) {
  keep_freed_memory_for_reuse();  // as segmapd does
  std::string json_out, frames = "0:4541";
  std::vector<std::string> world_dirs;
  std::vector<int> robot_counts = {1, 5};
  std::vector<std::string> descriptors = {"eigen", "fp32", "int8"};
  Sections extra;  // --set section.key=value
  std::vector<std::string> sets;
  CLI::App app("segmapd's end-to-end latency on simulated KITTI 00 worlds, per robot count and descriptor (docs/daemon.md).",
               "perf_latency");
  app.add_option("--world", world_dirs, "rendered world folders, comma-separated (default: render KITTI 00, seed 17)")
      ->delimiter(',');
  app.add_option("--frames", frames, "route frames a:b (default 0:4541)")
      ->check(segmap::command_line::value_check(segmap::command_line::Kind::kRange));
  app.add_option("--robots", robot_counts, "robot counts, comma-separated (default 1,5)")->delimiter(',')->check(segmap::command_line::value_check(segmap::command_line::Kind::kInteger, 1));
  app.add_option("--descriptors", descriptors, "eigen, fp32, int8, or a CNN one with xK for K turns (int8x8), comma-separated")
      ->delimiter(',')
      ->check([](const std::string& d) {
        const std::string base = d.substr(0, d.find('x'));
        const std::string turns = d.find('x') == std::string::npos ? "1" : d.substr(d.find('x') + 1);
        const bool ok = d == "eigen" || ((base == "fp32" || base == "int8") && !turns.empty() &&
                                         turns.find_first_not_of("0123456789") == std::string::npos);
        return ok ? std::string{} : "expects eigen, fp32[xK] or int8[xK], not '" + d + "'";
      });
  app.add_option("--set", sets, "section.key=value added to every run's configuration (repeatable)")
      ->check(perf::check_set);
  app.add_option("--json", json_out, "write the results here");
  if (auto exit_code = segmap::command_line::parse(app, argc, argv, "perf_latency")) return *exit_code;
  for (const std::string& kv : sets) perf::add_set(kv, &extra);
  // One world per robot count above 1: the route split that many ways (one
  // robot drives the first split's robot 0). --world names rendered ones.
  std::vector<int> splits;
  for (int n : robot_counts)
    if (n > 1 && std::find(splits.begin(), splits.end(), n) == splits.end()) splits.push_back(n);
  if (splits.empty()) splits.push_back(robot_counts.front());
  std::vector<World> worlds;
  std::string route_name;
  std::string tmp;
  if (world_dirs.empty()) {
    const std::string kitti = std::string(SEGMAP_SHARED_DIR) + "/data/kitti00_gt_poses/KITTI_00_gt.txt";
    auto route = sim::load_route(fs::exists(kitti) ? kitti : std::string("loop:1000:3"));
    if (!route) { std::fprintf(stderr, "perf_latency: %s\n", route.error().c_str()); return 1; }
    route_name = fs::exists(kitti) ? "KITTI 00 frames " + frames : "loop:1000:3 (../shared absent)";
    sim::WorldParams wp;
    wp.seed = 17;
    auto world = sim::generate_world(*route, wp);
    if (!world) { std::fprintf(stderr, "perf_latency: %s\n", world.error().c_str()); return 1; }
    tmp = (fs::temp_directory_path() / ("segmap_perf_latency_" + std::to_string(::getpid()))).string();
    for (int n : splits) {
      sim::SimParams sp;
      const size_t colon = frames.find(':');
      sp.first_frame = std::stoul(frames.substr(0, colon));
      sp.last_frame = std::min(route->samples.size(), static_cast<size_t>(std::stoul(frames.substr(colon + 1))));
      sp.robots = n;
      sp.threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
      const std::string dir = tmp + "/world_" + std::to_string(n);
      std::fprintf(stderr, "rendering %s for %d robots into %s ...\n", route_name.c_str(), n, dir.c_str());
      if (auto s = sim::simulate(*world, sp, dir, nullptr); !s) { std::fprintf(stderr, "perf_latency: %s\n", s.error().c_str()); return 1; }
      worlds.push_back({n, dir});
    }
  } else {
    for (size_t k = 0; k < world_dirs.size(); ++k) {
      int n = 0;  // the robots it holds: robot_0, robot_1, ...
      while (fs::is_directory(world_dirs[k] + "/robot_" + std::to_string(n))) ++n;
      worlds.push_back({n, world_dirs[k]});
      route_name += (k ? ", " : "") + world_dirs[k];
    }
  }
  // The world a run of n robots drives: the one split n ways, else the first
  // that holds n robots or more (its first n drive).
  auto world_for = [&](int n) -> const World* {
    for (const auto& w : worlds)
      if (w.robots == n) return &w;
    for (const auto& w : worlds)
      if (w.robots >= n) return &w;
    return nullptr;
  };

  auto quiet = std::make_shared<spdlog::logger>("perf", std::make_shared<spdlog::sinks::null_sink_mt>());
  std::vector<RunResult> runs;
  std::vector<std::pair<std::string, double>> baseline;  // descriptor/robots -> ms per scan
  std::vector<ReplayResult> twins;                       // the replay baseline of each run
  const std::string state_root = (tmp.empty() ? (fs::temp_directory_path() / ("segmap_perf_latency_" + std::to_string(::getpid()))).string() : tmp) + "/state";
  for (const auto& d : descriptors) {
    for (int n : robot_counts) {
      const World* w = world_for(n);
      if (!w) { std::fprintf(stderr, "perf_latency: no world for %d robots\n", n); return 1; }
      std::vector<std::string> dirs;
      for (int r = 0; r < n; ++r) dirs.push_back(w->dir + "/robot_" + std::to_string(r));
      Sections sections = extra;
      add_descriptor(d, &sections);
      auto& daemon = sections["daemon"];
      daemon.push_back("state_dir = \"" + state_root + "/" + d + std::to_string(n) + "\"");
      daemon.push_back("rate = \"recorded\"");
      daemon.push_back("snapshot_interval_s = 0");
      std::string toml = to_toml(sections);
      for (const auto& dir : dirs) toml += "[[robot]]\ndir = \"" + dir + "\"\n";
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
      const auto b0 = std::chrono::steady_clock::now();
      auto rep = replay(dirs, *cfg);
      const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - b0).count();
      if (!rep) { std::fprintf(stderr, "perf_latency: replay: %s\n", rep.error().c_str()); return 1; }
      size_t scans = 0;
      for (const auto& r : rep->robots) scans += r.scans;
      baseline.push_back({d + "/" + std::to_string(n), scans ? wall * 1e3 / static_cast<double>(scans) : 0.0});
      twins.push_back(std::move(*rep));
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
  j.key("set").begin_array();
  for (const auto& [section, lines] : extra)
    for (const auto& l : lines) j.value(section + "." + l);
  j.end_array();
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
    j.key("end_to_end_per_robot").begin_array();
    for (const auto& h : per_robot_e2e)
      j.begin_object().key("p50_ms").value(ms(h, 0.5)).key("p99_ms").value(ms(h, 0.99)).key("max_ms").value(h.max * 1e3).end_object();
    j.end_array();
    j.key("drops").value(drops).key("budget_held").value(held);
    j.key("localizations").value(rr.report.localizations).key("wall_s").value(rr.wall_s);
    j.key("replay_ms_per_scan").value(baseline[k].second);
    write_costs(j, twins[k].costs);
    write_breakdown(j, twins[k]);
    j.end_object();
  }
  j.end_array().end_object();
  std::printf("\n%-6s %6s | %-22s | %-26s | %s\n", "desc", "robots", "CPU ms/scan p50 (desc.)",
              "localizations daemon/replay", "replay: revisit windows, recognitions, rate-limited, false; ATE odo/opt m");
  for (size_t k = 0; k < runs.size(); ++k) {
    const ReplayResult& t = twins[k];
    const auto total = per_scan(t.costs, [](const ScanCost& c) { return c.total_ms(); });
    const auto describe = per_scan(t.costs, [](const ScanCost& c) { return c.describe_ms; });
    const Tally sum = tally(t);
    double ate_odo = 0, ate_opt = 0;
    for (const auto& rb : t.robots) {
      ate_odo = std::max(ate_odo, rb.ate_odometry_m);
      ate_opt = std::max(ate_opt, rb.ate_optimised_m);
    }
    std::printf("%-6s %6d | %8.1f (%.1f)%9s | %12llu / %-11zu | %zu, %llu, %llu, %zu; worst %.1f / %.1f\n",
                runs[k].descriptor.c_str(), runs[k].robots, quantile(total, 0.5), quantile(describe, 0.5), "",
                static_cast<unsigned long long>(runs[k].report.localizations), t.localizations.size(), sum.windows,
                static_cast<unsigned long long>(t.counts.recognitions), static_cast<unsigned long long>(t.counts.rate_limited),
                sum.bad, ate_odo, ate_opt);
  }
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
