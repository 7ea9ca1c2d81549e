// Front-end latency on the real scans, one thread: ms per scan for filter,
// voxel insertion (with eviction) and segmentation (+ description input),
// median and p99, and how the cost scales with the scan and with the map.
//   perf_frontend [--data DIR] [--repeats N] [--json out.json]
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "core/common/command_line.hpp"
#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/io/scan_source.hpp"
#include "core/pipeline/front_end.hpp"
#include "perf/stats.hpp"
#include "segmap/kernels/cpu_features.hpp"

using namespace segmap;

namespace {

using perf::quantile;

PointCloud every_kth(const PointCloud& in, size_t k) {
  PointCloud out;
  for (size_t i = 0; i < in.size(); i += k) out.push_back(in.x[i], in.y[i], in.z[i], in.intensity[i]);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  std::string data = std::string(SEGMAP_SHARED_DIR) + "/data/mulls_demo_16scans/demo_data/pcd";
  std::string json_out;
  int repeats = 5;
  CLI::App app("The front end per stage on real scans: filter, voxel grid, segmentation, description.", "perf_frontend");
  app.add_option("--data", data, "scan folder (default: the shared MULLS scans)");
  app.add_option("--repeats", repeats, "passes over the scans (default 5)")->check(segmap::command_line::value_check(segmap::command_line::Kind::kInteger, 1));
  app.add_option("--json", json_out, "write the results here");
  if (auto exit_code = segmap::command_line::parse(app, argc, argv, "perf_frontend")) return *exit_code;
  auto loaded = io::load_scans({data});
  if (!loaded) { std::fprintf(stderr, "perf_frontend: %s\n", loaded.error().c_str()); return 1; }
  const std::vector<PointCloud> scans = std::move(*loaded);
  const FrontEndParams params;  // reference KITTI values
  // The car moves ~0.25 m per scan along x; a constant-velocity guess keeps the map sharp.
  auto pose_of = [](size_t i) {
    StampedPose p;
    p.time = 0.1 * static_cast<double>(i);
    p.pose.translation() = Eigen::Vector3d(0.25 * static_cast<double>(i), 0, 0);
    return p;
  };

  // 1. Per-stage latency over the sequence, repeated.
  std::map<std::string, std::vector<double>> stage;
  for (int r = 0; r < repeats; ++r) {
    FrontEnd fe(params);
    for (size_t i = 0; i < scans.size(); ++i) {
      const auto& t = fe.process(scans[i], pose_of(i)).times;
      stage["filter"].push_back(t.filter_ms);
      stage["voxel"].push_back(t.voxel_ms);
      stage["segment"].push_back(t.segment_ms);
      stage["describe"].push_back(t.describe_ms);
      stage["total"].push_back(t.total_ms());
    }
  }
  // 2. Cost against scan size: the same sequence with 1/4, 1/2 and all points.
  std::vector<std::pair<size_t, double>> by_scan;
  for (size_t k : {4, 2, 1}) {
    std::vector<double> totals;
    size_t pts = 0;
    for (int r = 0; r < repeats; ++r) {
      FrontEnd fe(params);
      for (size_t i = 0; i < scans.size(); ++i) {
        const PointCloud s = every_kth(scans[i], k);
        pts = s.size();
        totals.push_back(fe.process(s, pose_of(i)).times.total_ms());
      }
    }
    by_scan.emplace_back(pts, quantile(totals, 0.5));
  }
  // 3. Cost against map size: grow the local map with earlier scans placed
  // around the robot (as after driving through a dense area), then time the
  // same last scan. A cost per map voxel would show here.
  std::vector<std::pair<size_t, double>> by_map;
  for (int fill : {0, 8, 32, 96}) {
    std::vector<double> totals;
    size_t voxels = 0;
    for (int r = 0; r < repeats; ++r) {
      FrontEnd fe(params);
      for (int k = 0; k < fill; ++k) {
        StampedPose p = pose_of(0);
        p.pose.translation() = Eigen::Vector3d(5.0 * (k % 8) - 17.5, 6.0 * (k / 8 % 4) - 9, 0.1 * (k / 32));
        fe.process(scans[static_cast<size_t>(k) % scans.size()], p);
      }
      voxels = fe.local_map().num_active();
      for (size_t i = 0; i < 4; ++i) totals.push_back(fe.process(scans[i], pose_of(i)).times.total_ms());
    }
    by_map.emplace_back(voxels, quantile(totals, 0.5));
  }

  const auto cpu = kernels::detect_cpu_features();
  std::printf("front end on %zu real scans x %d, one thread, %s\n", scans.size(), repeats, cpu.brand.c_str());
  JsonWriter j;
  j.begin_object().key("stages").begin_object();
  for (const char* name : {"filter", "voxel", "segment", "describe"}) {
    const auto& v = stage[name];
    std::printf("  %-9s median %7.3f ms  p99 %7.3f ms\n", name, quantile(v, 0.5), quantile(v, 0.99));
    j.key(name).begin_object().key("median_ms").value(quantile(v, 0.5)).key("p99_ms").value(quantile(v, 0.99)).end_object();
  }
  j.end_object();
  std::printf("  %-9s median %7.3f ms  p99 %7.3f ms\n", "total", quantile(stage["total"], 0.5),
              quantile(stage["total"], 0.99));
  j.key("total").begin_object().key("median_ms").value(quantile(stage["total"], 0.5))
      .key("p99_ms").value(quantile(stage["total"], 0.99)).end_object();
  j.key("by_scan_points").begin_array();
  for (auto [pts, ms] : by_scan) {
    std::printf("  scan of %6zu points: median %.3f ms\n", pts, ms);
    j.begin_object().key("points").value(static_cast<uint64_t>(pts)).key("median_ms").value(ms).end_object();
  }
  j.end_array().key("by_map_voxels").begin_array();
  for (auto [vox, ms] : by_map) {
    std::printf("  map of %7zu voxels: median %.3f ms per scan\n", vox, ms);
    j.begin_object().key("voxels").value(static_cast<uint64_t>(vox)).key("median_ms").value(ms).end_object();
  }
  j.end_array().key("cpu").value(cpu.brand).key("scans").value(static_cast<uint64_t>(scans.size()))
      .key("repeats").value(repeats).end_object();
  if (!json_out.empty()) {
    auto s = write_file_atomically(json_out, j.str() + "\n");
    if (!s) { std::fprintf(stderr, "perf_frontend: %s\n", s.error().c_str()); return 1; }
  }
  return 0;
}
