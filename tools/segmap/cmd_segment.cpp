// segmap segment: the front end (filter, local map, incremental segmentation,
// views and network preprocessing, eigen features) over a sequence of scans.
#include <cstdio>

#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/config/config.hpp"
#include "core/io/ply.hpp"
#include "core/io/recording.hpp"
#include "core/io/scan_source.hpp"
#include "core/pipeline/front_end.hpp"
#include "tools/segmap/cli.hpp"

namespace segmap::cli {
namespace {

// The scans of a sequence folder, of .pcd/.ply/.bin files, or of an MCAP
// recording, with their stamps and poses (a folder's poses.txt, a recording's
// odometry).
Result<io::Recording> open_scans(const std::vector<std::string>& inputs, const io::RecordingTopics& topics) {
  if (inputs.size() == 1 && io::is_recording_file(inputs[0])) return io::open_recording(inputs[0], topics);
  auto src = io::open_scan_source(inputs);
  if (!src) return Error{src.error()};
  io::Recording r;
  r.source = inputs.size() == 1 ? inputs[0] : std::to_string(inputs.size()) + " scan files";
  r.scan_files = src->files;
  for (size_t i = 0; i < src->files.size(); ++i)
    r.times.push_back(src->times.empty() ? 0.1 * static_cast<double>(i) : src->times[i]);
  r.poses = src->poses;
  return r;
}

int run_segment(const std::vector<std::string>& inputs, const std::map<std::string, std::string>& opt) {
  if (inputs.empty()) return usage_error("segment", "no input: give a sequence folder or .pcd/.ply/.bin files");
  Config config;
  if (opt.count("--config")) {
    auto c = load_config(opt.at("--config"));
    if (!c) { std::fprintf(stderr, "segmap segment: %s\n", c.error().c_str()); return 2; }
    config = *c;
  }
  auto src = open_scans(inputs, recording_topics(opt));
  if (!src) { std::fprintf(stderr, "segmap segment: %s\n", src.error().c_str()); return 2; }
  for (const auto& note : src->notes) std::fprintf(stderr, "segmap segment: %s: %s\n", src->source.c_str(), note.c_str());
  size_t first = 0, last = src->size();
  if (opt.count("--frames")) {
    auto r = parse_range(opt.at("--frames"), src->size());
    if (!r) return usage_error("segment", "--frames expects a:b (frame indices, b exclusive)");
    std::tie(first, last) = *r;
  }
  const bool quiet = opt.count("--quiet") > 0;

  FrontEnd front_end(config.front_end);
  JsonWriter json;
  json.begin_object().key("scans").begin_array();
  for (size_t i = first; i < last; ++i) {
    auto scan = io::read_scan(*src, i);
    if (!scan) { std::fprintf(stderr, "segmap segment: %s\n", scan.error().c_str()); return 1; }
    StampedPose pose;
    pose.time = src->times[i];
    if (src->has_recorded_poses()) pose.pose = src->recorded_pose(i);
    const FrameResult& r = front_end.process(*scan, pose);
    const size_t live = front_end.segmenter().num_segments();
    if (!quiet)
      std::printf("scan %zu: %zu points, %zu kept, %zu new voxels, %zu segments (%zu described, %zu merges, "
                  "%zu retired)  filter %.2f  voxel %.2f  segment %.2f  describe %.2f  total %.2f ms\n",
                  i, r.input_points, r.filtered_points, r.new_voxels, live, r.described.size(), r.events.merges.size(),
                  r.events.retired.size(), r.times.filter_ms, r.times.voxel_ms, r.times.segment_ms,
                  r.times.describe_ms, r.times.total_ms());
    json.begin_object()
        .key("index").value(static_cast<uint64_t>(i))
        .key("file").value(src->scan_files.empty() ? src->source : src->scan_files[i])
        .key("input_points").value(static_cast<uint64_t>(r.input_points))
        .key("filtered_points").value(static_cast<uint64_t>(r.filtered_points))
        .key("new_voxels").value(static_cast<uint64_t>(r.new_voxels))
        .key("evicted_voxels").value(static_cast<uint64_t>(r.evicted_voxels))
        .key("segments").value(static_cast<uint64_t>(live))
        .key("described").value(static_cast<uint64_t>(r.described.size()))
        .key("merges").value(static_cast<uint64_t>(r.events.merges.size()))
        .key("retired").value(static_cast<uint64_t>(r.events.retired.size()))
        .key("filter_ms").value(r.times.filter_ms)
        .key("voxel_ms").value(r.times.voxel_ms)
        .key("segment_ms").value(r.times.segment_ms)
        .key("describe_ms").value(r.times.describe_ms)
        .key("total_ms").value(r.times.total_ms())
        .end_object();
  }
  json.end_array().key("segments").begin_array();

  io::PlyPoints ply;
  size_t segments = 0;
  for (const auto& [id, seg] : front_end.history().segments()) {
    if (seg.merged_into != kNoId || seg.views.empty()) continue;
    const SegmentView& v = seg.views.back();
    ++segments;
    json.begin_object()
        .key("id").value(static_cast<int64_t>(id))
        .key("points").value(static_cast<uint64_t>(v.num_points))
        .key("views").value(static_cast<uint64_t>(seg.views.size()))
        .key("complete").value(seg.complete)
        .key("centroid").array(v.centroid.data(), v.centroid.data() + 3)
        .key("extents").array(v.alignment.scale.data(), v.alignment.scale.data() + 3)
        .key("occupied_voxels").value(v.occupied_voxels)
        .key("eigen").begin_object();
    for (int k = 0; k < kEigenFeatureCount; ++k) json.key(eigen_feature_names()[k]).value(static_cast<double>(v.eigen[k]));
    json.end_object().end_object();
    const auto colour = io::colour_for_id(static_cast<uint64_t>(id));
    for (const auto& p : v.points) {
      ply.positions.push_back(p);
      ply.colours.push_back(colour);
      ply.labels.push_back(static_cast<uint32_t>(id));
    }
  }
  json.end_array().key("merge_events").value(static_cast<uint64_t>(front_end.history().merge_events().size()));
  json.end_object();
  std::printf("%zu scans, %zu segments\n", last - first, segments);

  if (opt.count("--ply")) {
    auto s = io::write_ply(opt.at("--ply"), ply);
    if (!s) { std::fprintf(stderr, "segmap segment: %s\n", s.error().c_str()); return 1; }
    std::printf("wrote %s (%zu points)\n", opt.at("--ply").c_str(), ply.positions.size());
  }
  if (opt.count("--json")) {
    auto s = write_file_atomically(opt.at("--json"), json.str() + "\n");
    if (!s) { std::fprintf(stderr, "segmap segment: %s\n", s.error().c_str()); return 1; }
    std::printf("wrote %s\n", opt.at("--json").c_str());
  }
  return 0;
}

}  // namespace

const Command& segment_command() {
  static const Command cmd{
      "segment",
      "segment <sequence-dir | scans.pcd|.ply|.bin ... | FILE.mcap[#/NS]> [--config F] [--frames a:b] [--ply out.ply] [--json out.json]",
      "Run the front end (filter, local map, incremental segmentation, description input) over scans.\n"
      "A KITTI-layout folder supplies poses (poses.txt), a ROS 2 MCAP recording its odometry (see segmap\n"
      "replay --help); otherwise every scan is at the identity pose.",
      with_recording_topics({{"--config", true, "TOML configuration (default: built-in KITTI values, as config/kitti.toml)"},
       {"--frames", true, "frame range a:b, b exclusive (default: all)", Kind::kRange},
       {"--ply", true, "write the segments' points as binary PLY, coloured by segment id"},
       {"--json", true, "write per-scan counts/timings and per-segment summaries as JSON"},
       {"--quiet", false, "no per-scan lines"}}),
      run_segment};
  return cmd;
}

}  // namespace segmap::cli
