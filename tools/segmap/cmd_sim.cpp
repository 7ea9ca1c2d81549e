// segmap sim: synthetic LiDAR sequences with exact ground truth on a route.
#include <unistd.h>

#include <charconv>
#include <chrono>
#include <cstdio>

#include "tools/segmap/cli.hpp"
#include "tools/sim/sensor.hpp"
#include "tools/sim/simulate.hpp"

namespace segmap::cli {
namespace {

int run_sim(const std::vector<std::string>& positional, const std::map<std::string, std::string>& opt) {
  if (!positional.empty()) return usage_error("sim", "unexpected argument '" + positional[0] + "'");
  if (!opt.count("--route")) return usage_error("sim", "--route is required (a KITTI/TUM poses file or loop:N)");
  if (!opt.count("--out")) return usage_error("sim", "--out is required");
  sim::SimParams p;
  const uint64_t seed = value<uint64_t>(opt, "--seed", 7);
  p.robots = value(opt, "--robots", p.robots);
  p.threads = value(opt, "--threads", p.threads);
  p.world.change_fraction = value(opt, "--change-fraction", p.world.change_fraction);
  if (opt.count("--detail")) {
    const std::string& detail = opt.at("--detail");
    if (detail == "street") p.world.detail = sim::WorldDetail::kStreet;
    else if (detail != "basic") return usage_error("sim", "--detail expects basic or street, not '" + detail + "'");
  }
  p.drift.translation = value(opt, "--drift-translation", p.drift.translation);
  p.drift.yaw_deg_per_m = value(opt, "--drift-yaw-deg-per-m", p.drift.yaw_deg_per_m);
  std::string why;
  if (!p.world.IsValid(&why) || !p.drift.IsValid(&why)) return usage_error("sim", why);
  p.world.seed = seed;

  auto sensor = sim::load_sensor(opt.count("--sensor") ? opt.at("--sensor") : "hdl64e");
  if (!sensor) { std::fprintf(stderr, "segmap sim: %s\n", sensor.error().c_str()); return 2; }
  p.lidar = *sensor;
  auto route = sim::load_route(opt.at("--route"));
  if (!route) { std::fprintf(stderr, "segmap sim: %s\n", route.error().c_str()); return 2; }
  // One scan per turn of the sensor: the route at its rate (--frames count scans at that rate).
  *route = sim::resample_route(*route, p.lidar.rate_hz);
  p.first_frame = 0;
  p.last_frame = route->samples.size();
  if (opt.count("--frames")) {
    auto r = parse_range(opt.at("--frames"), route->samples.size());
    if (!r || r->first >= r->second) return usage_error("sim", "--frames expects a:b within the route's poses");
    std::tie(p.first_frame, p.last_frame) = *r;
  }
  if (static_cast<size_t>(p.robots) > p.last_frame - p.first_frame)
    return usage_error("sim", "more robots than frames");

  const auto t0 = std::chrono::steady_clock::now();
  auto world = sim::generate_world(*route, p.world);
  if (!world) { std::fprintf(stderr, "segmap sim: %s\n", world.error().c_str()); return 1; }
  std::printf("world: %zu objects around %.0f m of road (seed %llu); sensor %s: %zu beams, %d columns, %.0f Hz\n",
              world->objects.size(), world->road.length(), static_cast<unsigned long long>(seed), p.lidar.name.c_str(),
              p.lidar.elevations_deg.size(), p.lidar.azimuth_steps, p.lidar.rate_hz);
  const bool tty = ::isatty(STDOUT_FILENO);
  size_t last_pct = 0;
  auto progress = [&](size_t done, size_t total) {
    const size_t pct = done * 100 / total;
    if (tty) {
      const int w = 40, filled = static_cast<int>(w * done / total);
      std::printf("\r[%s%s] %zu/%zu scans", std::string(filled, '#').c_str(), std::string(w - filled, ' ').c_str(), done,
                  total);
      if (done == total) std::printf("\n");
      std::fflush(stdout);
    } else if (pct / 10 != last_pct / 10 || done == total) {
      std::printf("rendered %zu/%zu scans\n", done, total);
      std::fflush(stdout);
    }
    last_pct = pct;
  };
  auto sum = sim::simulate(*world, p, opt.at("--out"), progress);
  if (!sum) { std::fprintf(stderr, "segmap sim: %s\n", sum.error().c_str()); return 1; }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("%zu scans for %d robots in %.1f s: %zu points (%.0f per scan), %zu revisit frames\nobjects:", sum->scans,
              p.robots, secs, sum->points, static_cast<double>(sum->points) / sum->scans, sum->revisit_frames);
  for (const auto& [name, n] : sum->objects_by_class) std::printf(" %s %zu,", name.c_str(), n);
  std::printf("\nwrote %s/robot_0..%d\n", opt.at("--out").c_str(), p.robots - 1);
  return 0;
}

}  // namespace

const Command& sim_command() {
  static const Command cmd{
      "sim",
      "sim --route FILE|loop:N --out DIR [--sensor NAME|FILE] [--frames a:b] [--robots N] [--seed S] [--threads T]",
      "Render a synthetic LiDAR sequence with exact ground truth along a route (KITTI or TUM poses,\n"
      "or the built-in loop:N), by default with KITTI's HDL-64E, one scan per turn of the sensor. Each robot\n"
      "gets a KITTI-odometry folder: velodyne/, labels/, poses.txt, odometry.txt (drifting), times.txt,\n"
      "calib.txt, world.json.",
      {{"--route", true, "trajectory file (KITTI 3x4 camera poses or TUM) or loop:N (N frames)"},
       {"--sensor", true, "LiDAR: hdl64e (default), hdl32e, vlp16, os1-64, os1-128, or a sensor description (TOML, docs/sim.md)"},
       {"--out", true, "output folder (robot_K/ below it)"},
       {"--frames", true, "route frames a:b to render (default all); the world always covers the whole route", Kind::kRange},
       {"--robots", true, "split the frames into N robots driving at the same time (default 1)", Kind::kInteger, 1},
       {"--seed", true, "world and noise seed (default 7)", Kind::kInteger, 0},
       {"--threads", true, "render with T threads (default 1)", Kind::kInteger, 1, 256},
       {"--detail", true, "world content: basic (default; free-standing objects) or street (docs/sim.md)"},
       {"--change-fraction", true, "fraction of parked cars moved or removed between passes (default 0.3)", Kind::kNumber},
       {"--drift-translation", true, "odometry scale error, fraction of distance (default 0.01)", Kind::kNumber},
       {"--drift-yaw-deg-per-m", true, "odometry heading drift (default 0.01)", Kind::kNumber}},
      run_sim};
  return cmd;
}

}  // namespace segmap::cli
