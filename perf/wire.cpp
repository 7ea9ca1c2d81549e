// Bytes a robot puts on the wire: its scans as segmapd's socket frames take
// them (what a robot streams to a map on another machine today) beside its
// segment batches as DDS carries them (dds/segmap_wire.idl, serialised as the
// writer does), with float and int8 descriptors, with and without the views'
// point samples. Each robot's scans go through the daemon's own robot step
// (odometry, front end, description) under the given configuration.
//   perf_wire --world DIR|--recording PATH [--config FILE] [--scans N] [--json F]
// DIR: robot_K folders (segmap sim --robots K); PATH: one KITTI folder or recording.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "core/common/command_line.hpp"
#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/io/recording.hpp"
#include "core/pipeline/robot.hpp"
#include "daemon/frame.hpp"
#include "dds/samples.hpp"
#include "dds/wire.hpp"
#include "perf/stats.hpp"
#include "segmap/kernels/cpu_features.hpp"

namespace {

using namespace segmap;
namespace fs = std::filesystem;

struct Encoding {
  const char* name;
  wire::WireOptions options;
  bool samples_once = false;  // daemon.dds_samples_once (dds/samples.hpp)
  std::vector<double> bytes;  // per batch
};

}  // namespace

int main(int argc, char** argv) {
  std::string world, recording, config_path = SEGMAP_SOURCE_DIR "/config/segmap64.toml", json_out;
  size_t max_scans = 0;
  CLI::App app("Bytes per robot on the wire: raw scans beside DDS segment batches.", "perf_wire");
  auto* w = app.add_option("--world", world, "a segmap sim output with robot_K folders");
  app.add_option("--recording", recording, "one robot: a KITTI folder or FILE.mcap")->excludes(w);
  app.add_option("--config", config_path, "the front end and description (default config/segmap64.toml: the shipped descriptor, 8 turns; run from the repository root)");
  app.add_option("--scans", max_scans, "at most this many scans per robot (default all)");
  app.add_option("--json", json_out, "write the results here");
  if (auto exit_code = command_line::parse(app, argc, argv, "perf_wire")) return *exit_code;
  std::vector<std::string> inputs;
  if (!recording.empty()) inputs.push_back(recording);
  for (int k = 0; !world.empty() && fs::exists(world + "/robot_" + std::to_string(k)); ++k)
    inputs.push_back(world + "/robot_" + std::to_string(k));
  if (inputs.empty()) { std::fprintf(stderr, "perf_wire: no robots (--world DIR with robot_K folders, or --recording)\n"); return 2; }

  auto config = load_config(config_path);
  if (!config) { std::fprintf(stderr, "perf_wire: %s\n", config.error().c_str()); return 2; }
  auto model = load_descriptor(config->front_end.description);
  if (!model) { std::fprintf(stderr, "perf_wire: %s\n", model.error().c_str()); return 2; }

  std::vector<Encoding> encodings = {{"float, samples", {false, true}, false, {}},
                                     {"float, no samples", {false, false}, false, {}},
                                     {"int8, samples", {true, true}, false, {}},
                                     {"int8, samples once", {true, true}, true, {}},
                                     {"int8, no samples", {true, false}, false, {}}};
  std::vector<double> scan_bytes, views;
  double seconds = 0;
  for (size_t k = 0; k < inputs.size(); ++k) {
    auto rec = io::open_recording(inputs[k]);
    if (!rec) { std::fprintf(stderr, "perf_wire: %s\n", rec.error().c_str()); return 2; }
    RobotPipeline robot(*config, config->odometry.source, static_cast<int>(k), *model);
    std::vector<wire::SampleThinning> thinning(encodings.size());
    const size_t n = max_scans ? std::min(max_scans, rec->size()) : rec->size();
    if (n > 1) seconds += rec->times[n - 1] - rec->times[0] + (rec->times[n - 1] - rec->times[0]) / double(n - 1);
    for (size_t i = 0; i < n; ++i) {
      auto scan = io::read_scan(*rec, i);
      if (!scan) { std::fprintf(stderr, "perf_wire: %s\n", scan.error().c_str()); return 1; }
      // As `segmap send` frames it (x, y, z, intensity).
      scan_bytes.push_back(static_cast<double>(daemon::kFrameHeaderBytes + 16 * scan->size() + 4));
      const Eigen::Isometry3d pose = rec->has_recorded_poses() ? rec->recorded_pose(i) : Eigen::Isometry3d::Identity();
      const SegmentBatch& b = robot.step(*scan, rec->times[i], pose);
      views.push_back(static_cast<double>(b.described.size()));
      for (size_t x = 0; x < encodings.size(); ++x) {
        auto& e = encodings[x];
        wire::OutgoingBatch out;
        SegmentBatch thinned;
        if (e.samples_once) thinning[x].apply(&(thinned = b));
        auto s = wire::to_wire(e.samples_once ? thinned : b, "robot_" + std::to_string(k), i + 1, model->identity, e.options, &out);
        if (!s) { std::fprintf(stderr, "perf_wire: %s\n", s.error().c_str()); return 1; }
        e.bytes.push_back(static_cast<double>(wire::cdr_bytes(out.message())));
      }
    }
  }
  auto sum = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return s;
  };
  const double robot_seconds = seconds;  // summed over robots
  const double raw_per_s = sum(scan_bytes) / robot_seconds;
  JsonWriter j;
  j.begin_object().key("cpu").value(kernels::detect_cpu_features().brand).key("config").value(config_path);
  j.key("descriptor").value(model->name()).key("turns").value(config->front_end.description.turns);
  j.key("robots").value(static_cast<uint64_t>(inputs.size())).key("scans").value(static_cast<uint64_t>(scan_bytes.size()));
  j.key("recorded_s_per_robot").value(robot_seconds / static_cast<double>(inputs.size()));
  j.key("views_per_scan").begin_object().key("mean").value(sum(views) / static_cast<double>(views.size()));
  j.key("p99").value(perf::quantile(views, 0.99)).end_object();
  j.key("raw_scans").begin_object().key("bytes_per_s").value(raw_per_s).key("bytes_per_scan_median").value(perf::quantile(scan_bytes, 0.5)).end_object();
  std::printf("perf_wire: %zu robots, %zu scans (%s, %d turns): raw scans %.2f MB/s a robot", inputs.size(), scan_bytes.size(),
              model->name(), config->front_end.description.turns, raw_per_s / 1e6);
  j.key("batches").begin_array();
  for (const auto& e : encodings) {
    const double per_s = sum(e.bytes) / robot_seconds;
    j.begin_object().key("encoding").value(e.name).key("bytes_per_s").value(per_s);
    j.key("bytes_per_batch_median").value(perf::quantile(e.bytes, 0.5)).key("bytes_per_batch_p99").value(perf::quantile(e.bytes, 0.99));
    j.key("bytes_per_batch_max").value(*std::max_element(e.bytes.begin(), e.bytes.end()));
    j.key("fraction_of_raw").value(per_s / raw_per_s).end_object();
    std::printf("; %s %.1f kB/s (%.2f %% of raw)", e.name, per_s / 1e3, 100 * per_s / raw_per_s);
  }
  j.end_array().end_object();
  std::printf("\n");
  if (!json_out.empty()) {
    auto s = write_file_atomically(json_out, j.str() + "\n");
    if (!s) { std::fprintf(stderr, "perf_wire: %s\n", s.error().c_str()); return 1; }
  }
  return 0;
}
