// ICP odometry latency on the real scans, one thread: ms per scan (median,
// p99) over the 16 scans, each run from a fresh odometry `--repeats` times.
//   perf_icp [--data DIR] [--repeats N] [--json out.json]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "core/common/command_line.hpp"
#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/io/scan_source.hpp"
#include "core/odometry/icp_odometry.hpp"
#include "segmap/kernels/cpu_features.hpp"

using namespace segmap;

int main(int argc, char** argv) {
  std::string data = std::string(SEGMAP_SHARED_DIR) + "/data/mulls_demo_16scans/demo_data/pcd";
  std::string json_out;
  int repeats = 5;
  CLI::App app("ICP odometry per scan on real scans.", "perf_icp");
  app.add_option("--data", data, "scan folder (default: the shared MULLS scans)");
  app.add_option("--repeats", repeats, "passes over the scans (default 5)")->check(segmap::command_line::value_check(segmap::command_line::Kind::kInteger, 1));
  app.add_option("--json", json_out, "write the results here");
  if (auto exit_code = segmap::command_line::parse(app, argc, argv, "perf_icp")) return *exit_code;
  auto loaded = io::load_scans({data});
  if (!loaded) { std::fprintf(stderr, "perf_icp: %s\n", loaded.error().c_str()); return 1; }
  const std::vector<PointCloud> scans = std::move(*loaded);
  std::vector<double> ms;  // the first scan of a run only seeds the map: not timed
  size_t points = 0;
  for (int r = 0; r < repeats; ++r) {
    IcpOdometry icp{IcpOdometryParams{}};
    for (size_t i = 0; i < scans.size(); ++i) {
      const auto t0 = std::chrono::steady_clock::now();
      icp.register_frame(scans[i]);
      const double t = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      if (i > 0) ms.push_back(t);
      points += scans[i].size();
    }
  }
  std::sort(ms.begin(), ms.end());
  const double median = ms[ms.size() / 2], p99 = ms[std::min(ms.size() - 1, ms.size() * 99 / 100)];
  const std::string cpu = kernels::detect_cpu_features().brand;
  std::printf("perf_icp on %s: %zu scans x %d, %.0f points per scan: median %.2f ms, p99 %.2f ms per scan\n",
              cpu.c_str(), scans.size(), repeats, double(points) / double(scans.size() * repeats), median, p99);
  if (!json_out.empty()) {
    JsonWriter j;
    j.begin_object().key("cpu").value(cpu).key("scans").value(static_cast<uint64_t>(ms.size()));
    j.key("median_ms").value(median).key("p99_ms").value(p99).end_object();
    if (auto s = write_file_atomically(json_out, j.str() + "\n", false); !s) {
      std::fprintf(stderr, "perf_icp: %s\n", s.error().c_str());
      return 1;
    }
  }
  return 0;
}
