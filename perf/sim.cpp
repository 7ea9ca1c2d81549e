// Simulator speed: seconds per rendered scan on one core (goal <= 0.5 s for
// ~120k returns), and the world generation time, as JSON.
//   perf_sim [--route loop:N|FILE] [--detail basic|street] [--sensor NAME|FILE] [--scans N] [--max-range M]
//            [--json out.json]
// --max-range: the sensor's range (default the sensor's: the HDL-64E's 120 m); the tests
// render replays at the front end's 50 m crop plus a margin (tests/sim_dataset.hpp).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "core/common/command_line.hpp"
#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "segmap/kernels/cpu_features.hpp"
#include "tools/sim/lidar.hpp"
#include "tools/sim/sensor.hpp"

using namespace segmap;

int main(int argc, char** argv) {
  std::string route_spec = "loop:2000", json_out;
  int scans = 20;
  std::string sensor = "hdl64e", detail = "basic";
  double max_range_m = 0;
  CLI::App app("The simulator's LiDAR ray casting per scan.", "perf_sim");
  app.add_option("--route", route_spec, "loop:N or a KITTI/TUM poses file (default loop:2000)");
  app.add_option("--detail", detail, "world content: basic (default) or street")->check(CLI::IsMember({"basic", "street"}));
  app.add_option("--sensor", sensor, "a built-in LiDAR (hdl64e, hdl32e, vlp16, os1-64, os1-128) or a description file");
  app.add_option("--scans", scans, "scans rendered (default 20)")
      ->check(segmap::command_line::value_check(segmap::command_line::Kind::kInteger, 1));
  app.add_option("--max-range", max_range_m, "the LiDAR's range, m (default the sensor's)")
      ->check(segmap::command_line::value_check(segmap::command_line::Kind::kNumber, 1));
  app.add_option("--json", json_out, "write the results here");
  if (auto exit_code = segmap::command_line::parse(app, argc, argv, "perf_sim")) return *exit_code;
  auto described = sim::load_sensor(sensor);
  if (!described) { std::fprintf(stderr, "perf_sim: %s\n", described.error().c_str()); return 2; }
  sim::LidarParams lidar = *described;
  if (max_range_m > 0) lidar.max_range_m = max_range_m;
  auto route = sim::load_route(route_spec);
  if (!route) { std::fprintf(stderr, "perf_sim: %s\n", route.error().c_str()); return 1; }
  using clock = std::chrono::steady_clock;
  auto t0 = clock::now();
  sim::WorldParams world_params;
  if (detail == "street") world_params.detail = sim::WorldDetail::kStreet;
  auto world = sim::generate_world(*route, world_params);
  if (!world) { std::fprintf(stderr, "perf_sim: %s\n", world.error().c_str()); return 1; }
  const sim::Scene scene(*world);
  const double world_s = std::chrono::duration<double>(clock::now() - t0).count();
  std::string why;
  if (!lidar.IsValid(&why)) { std::fprintf(stderr, "perf_sim: %s\n", why.c_str()); return 2; }
  std::vector<double> ms;
  size_t points = 0;
  PointCloud scan;
  const size_t stride = std::max<size_t>(1, route->samples.size() / static_cast<size_t>(scans));
  for (int k = 0; k < scans; ++k) {
    const size_t f = (static_cast<size_t>(k) * stride) % route->samples.size();
    const auto pose = sim::sensor_pose(*world, route->samples[f], lidar.mount_height_m);
    t0 = clock::now();
    sim::render_scan(scene, lidar, pose, route->samples[f].time, f, &scan);
    ms.push_back(std::chrono::duration<double, std::milli>(clock::now() - t0).count());
    points += scan.size();
  }
  std::sort(ms.begin(), ms.end());
  const double median = ms[ms.size() / 2], p99 = ms[std::min(ms.size() - 1, ms.size() * 99 / 100)];
  const auto cpu = kernels::detect_cpu_features();
  std::printf("sim on %s (%s), %s, %.0f m range, one thread, %s: world %.2f s (%zu objects); scan median %.1f ms, p99 %.1f ms, "
              "%.0f returns\n",
              route_spec.c_str(), detail.c_str(), lidar.name.c_str(), lidar.max_range_m, cpu.brand.c_str(), world_s, world->objects.size(),
              median, p99, static_cast<double>(points) / scans);
  JsonWriter j;
  j.begin_object().key("route").value(route_spec).key("detail").value(detail).key("sensor").value(lidar.name).key("max_range_m").value(lidar.max_range_m).key("cpu").value(cpu.brand).key("world_s").value(world_s)
      .key("objects").value(static_cast<uint64_t>(world->objects.size()))
      .key("scan").begin_object().key("median_ms").value(median).key("p99_ms").value(p99)
      .key("returns").value(static_cast<double>(points) / scans).end_object()
      .key("scans").value(scans).end_object();
  if (!json_out.empty()) {
    auto s = write_file_atomically(json_out, j.str() + "\n");
    if (!s) { std::fprintf(stderr, "perf_sim: %s\n", s.error().c_str()); return 1; }
  }
  return 0;
}
