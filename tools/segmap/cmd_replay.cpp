// segmap replay: every robot through the whole pipeline in one process,
// interleaved by time stamp (the single-threaded twin of segmapd).
#include <cstdio>
#include <filesystem>

#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/io/trajectory.hpp"
#include "core/pipeline/replay.hpp"
#include "tools/segmap/cli.hpp"

namespace segmap::cli {
namespace {

int run_replay(const std::vector<std::string>& dirs, const std::map<std::string, std::string>& opt) {
  if (dirs.empty()) return usage_error("replay", "give one or more robot folders (KITTI layout)");
  Config config;
  if (opt.count("--config")) {
    auto c = load_config(opt.at("--config"));
    if (!c) { std::fprintf(stderr, "segmap replay: %s\n", c.error().c_str()); return 2; }
    config = *c;
  }
  for (const auto& d : dirs)
    if (!std::filesystem::is_directory(d)) return usage_error("replay", d + ": no such folder");
  ReplayOptions options;
  if (opt.count("--map-in")) options.map_in = opt.at("--map-in");
  if (opt.count("--map-out")) options.map_out = opt.at("--map-out");
  auto result = replay(dirs, config, options, [](const ReplayLocalization& l) {
    std::printf("t %.1f s: robot %d localized against robot %d, %zu pairs%s\n", l.localization.time,
                l.localization.source_robot, l.localization.target_robot, l.localization.pairs,
                l.truth_known ? (l.is_true ? " (true)" : " (FALSE)") : "");
  });
  if (!result) { std::fprintf(stderr, "segmap replay: %s\n", result.error().c_str()); return 1; }
  const std::string out_dir = opt.count("--out") ? opt.at("--out") : "out/replay";
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  JsonWriter j;
  j.begin_object().key("localizations").begin_array();
  size_t true_count = 0;
  for (const auto& l : result->localizations) {
    const auto& loc = l.localization;
    j.begin_object().key("time").value(loc.time).key("robots").begin_array().value(loc.source_robot)
        .value(loc.target_robot).end_array().key("pairs").value(static_cast<uint64_t>(loc.pairs)).key("transform")
        .begin_array();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) j.value(loc.a_T_b.matrix()(r, c));
    j.end_array();
    if (l.truth_known)
      j.key("true").value(l.is_true).key("translation_error_m").value(l.translation_error_m)
          .key("rotation_error_deg").value(l.rotation_error_deg);
    j.end_object();
    true_count += l.is_true;
  }
  j.end_array().key("robots").begin_array();
  for (size_t r = 0; r < result->robots.size(); ++r) {
    const auto& rb = result->robots[r];
    const std::string base = out_dir + "/robot_" + std::to_string(r);
    std::vector<Eigen::Isometry3d> kitti;
    for (const auto& p : rb.optimised) kitti.push_back(p.pose);
    auto s1 = io::write_tum_trajectory(base + "_optimised.tum", rb.optimised);
    auto s2 = io::write_kitti_poses(base + "_optimised.kitti", kitti);
    if (!s1 || !s2) { std::fprintf(stderr, "segmap replay: %s\n", (!s1 ? s1 : s2).error().c_str()); return 1; }
    j.begin_object().key("robot").value(static_cast<int>(r)).key("dir").value(rb.dir)
        .key("scans").value(static_cast<uint64_t>(rb.scans)).key("segments").value(static_cast<uint64_t>(rb.segments));
    if (rb.has_truth) j.key("ate_odometry_m").value(rb.ate_odometry_m).key("ate_optimised_m").value(rb.ate_optimised_m);
    j.end_object();
    std::printf("robot %zu: %zu scans, %zu segments", r, rb.scans, rb.segments);
    if (rb.has_truth) std::printf(", ATE odometry %.2f m, optimised %.2f m", rb.ate_odometry_m, rb.ate_optimised_m);
    std::printf("\n");
  }
  j.end_array().key("map_segments").value(static_cast<uint64_t>(result->map_segments));
  if (!options.map_out.empty()) j.key("map_kb").value(static_cast<double>(result->map_bytes) / 1024.0);
  j.key("localization_only").value(!options.map_in.empty()).end_object();
  if (!options.map_out.empty())
    std::printf("wrote %s (%.1f kB)\n", options.map_out.c_str(), static_cast<double>(result->map_bytes) / 1024.0);
  std::printf("%zu localizations (%zu true), map of %zu segments; trajectories in %s\n", result->localizations.size(),
              true_count, result->map_segments, out_dir.c_str());
  if (opt.count("--json")) {
    auto s = write_file_atomically(opt.at("--json"), j.str() + "\n");
    if (!s) { std::fprintf(stderr, "segmap replay: %s\n", s.error().c_str()); return 1; }
  }
  return 0;
}

}  // namespace

const Command& replay_command() {
  static const Command cmd{
      "replay",
      "replay ROBOT_DIR... [--config F] [--map-out M] [--map-in M] [--json out.json] [--out DIR]",
      "Run every robot (KITTI-layout folders, e.g. from segmap sim) through front end, matching, verification and\n"
      "the pose graph in one process, interleaved by time. Uses odometry.txt when present, else poses.txt;\n"
      "with poses.txt as ground truth, says which localizations are true (< 1 m, < 2 deg) and the ATE.",
      {{"--config", true, "TOML configuration (default: built-in values)"},
       {"--json", true, "write localizations and per-robot results as JSON"},
       {"--map-out", true, "save the target map and pose graph at the end (checksummed, atomic)"},
       {"--map-in", true, "localization only: localize against this saved map without extending it"},
       {"--out", true, "folder for the optimised trajectories, TUM and KITTI (default out/replay)"}},
      run_replay};
  return cmd;
}

}  // namespace segmap::cli
