// segmap replay: every robot through the whole pipeline in one process,
// interleaved by time stamp (the single-threaded twin of segmapd).
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/io/trajectory.hpp"
#include "core/pipeline/replay.hpp"
#include "tools/segmap/cli.hpp"
#include "tools/segmap/plot.hpp"

namespace segmap::cli {
namespace {

// Rigid alignment (Umeyama) of a onto b, as a 4x4 matrix (identity when too short).
Eigen::Matrix4d align(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b) {
  if (a.size() < 3 || a.size() != b.size()) return Eigen::Matrix4d::Identity();
  Eigen::Matrix3Xd A(3, a.size()), B(3, b.size());
  for (size_t i = 0; i < a.size(); ++i) { A.col(static_cast<long>(i)) = a[i]; B.col(static_cast<long>(i)) = b[i]; }
  return Eigen::umeyama(A, B, false);
}

// Trajectories from above, one PNG: ground truth, odometry and optimised
// (each aligned onto the ground truth when there is one), localizations marked.
int draw_plots(const ReplayResult& r, const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  std::string data, plot = "set terminal png size 1200,1000\nset output '" + dir + "/trajectories.png'\n"
                            "set size ratio -1\nset key outside\nset title 'segmap replay: trajectories from above'\nplot ";
  std::vector<Eigen::Matrix4d> optimised_to_truth(r.robots.size(), Eigen::Matrix4d::Identity());
  // Linked robots share robot 0's frame: one alignment for them, from robot 0.
  for (size_t k = 0; k < r.robots.size(); ++k) {
    std::vector<Eigen::Vector3d> est;
    for (const auto& p : r.robots[k].optimised) est.push_back(p.pose.translation());
    optimised_to_truth[k] = align(est, r.robots[k].truth_positions);
  }
  auto apply = [](const Eigen::Matrix4d& T, const Eigen::Vector3d& p) -> Eigen::Vector3d {
    return T.topLeftCorner<3, 3>() * p + T.topRightCorner<3, 1>();
  };
  bool first = true;
  for (size_t k = 0; k < r.robots.size(); ++k) {
    const auto& rb = r.robots[k];
    const std::string file = dir + "/robot_" + std::to_string(k) + ".dat";
    const Eigen::Matrix4d odo_to_truth = align(rb.odometry_positions, rb.truth_positions);
    std::string rows;
    char buf[256];
    for (size_t i = 0; i < rb.optimised.size(); ++i) {
      const Eigen::Vector3d o = apply(odo_to_truth, rb.odometry_positions[i]);
      const Eigen::Vector3d e = apply(optimised_to_truth[k], rb.optimised[i].pose.translation());
      const Eigen::Vector3d t = rb.truth_positions.empty() ? Eigen::Vector3d(NAN, NAN, NAN) : rb.truth_positions[i];
      std::snprintf(buf, sizeof buf, "%.3f %.3f %.3f %.3f %.3f %.3f\n", o.x(), o.y(), e.x(), e.y(), t.x(), t.y());
      rows += buf;
    }
    auto s = write_file_atomically(file, rows);
    if (!s) { std::fprintf(stderr, "segmap replay: %s\n", s.error().c_str()); return 1; }
    const std::string n = std::to_string(k);
    plot += std::string(first ? "" : ", ") + "'" + file + "' using 5:6 with lines lc rgb 'grey70' lw 4 title 'robot " + n +
            " truth', '" + file + "' using 1:2 with lines dt 2 title 'robot " + n + " odometry', '" + file +
            "' using 3:4 with lines lw 2 title 'robot " + n + " optimised'";
    first = false;
  }
  std::string marks;
  for (const auto& l : r.localizations) {
    const int k = l.localization.b.robot - r.first_robot;
    if (k < 0 || static_cast<size_t>(k) >= r.robots.size()) continue;
    const auto& rb = r.robots[static_cast<size_t>(k)];
    const size_t i = l.localization.b.index;
    if (i >= rb.optimised.size()) continue;
    const Eigen::Vector3d p = apply(optimised_to_truth[static_cast<size_t>(k)], rb.optimised[i].pose.translation());
    char buf[128];
    std::snprintf(buf, sizeof buf, "%.3f %.3f %d\n", p.x(), p.y(), !l.truth_known || l.is_true ? 1 : 0);
    marks += buf;
  }
  if (!marks.empty()) {
    auto s = write_file_atomically(dir + "/localizations.dat", marks);
    if (!s) { std::fprintf(stderr, "segmap replay: %s\n", s.error().c_str()); return 1; }
    plot += ", '" + dir + "/localizations.dat' using 1:($3 == 1 ? $2 : 1/0) with points pt 7 ps 1.5 lc rgb 'forest-green' title 'localization'"
            ", '" + dir + "/localizations.dat' using 1:($3 == 0 ? $2 : 1/0) with points pt 2 ps 2 lc rgb 'red' title 'false localization'";
  }
  plot += "\n";
  if (int rc = run_gnuplot("replay", dir + "/trajectories.gp", plot); rc != 0) return rc;
  std::printf("wrote %s/trajectories.png\n", dir.c_str());
  return 0;
}

int run_replay(const std::vector<std::string>& dirs, const std::map<std::string, std::string>& opt) {
  if (dirs.empty()) return usage_error("replay", "give one or more robot folders (KITTI layout) or MCAP recordings");
  Config config;
  if (opt.count("--config")) {
    auto c = load_config(opt.at("--config"));
    if (!c) { std::fprintf(stderr, "segmap replay: %s\n", c.error().c_str()); return 2; }
    config = *c;
  }
  for (const auto& d : dirs)
    if (!io::is_recording_file(d) && !std::filesystem::is_directory(d)) return usage_error("replay", d + ": no such folder");
  ReplayOptions options;
  options.topics = recording_topics(opt);
  if (opt.count("--map-in")) options.map_in = opt.at("--map-in");
  if (opt.count("--map-out")) options.map_out = opt.at("--map-out");
  auto result = replay(dirs, config, options, [](const ReplayLocalization& l) {
    std::printf("t %.1f s: robot %d localized against robot %d, %zu pairs%s\n", l.localization.time,
                l.localization.source_robot, l.localization.target_robot, l.localization.pairs,
                l.truth_known ? (l.is_true ? " (true)" : " (FALSE)") : "");
  });
  if (!result) { std::fprintf(stderr, "segmap replay: %s\n", result.error().c_str()); return 1; }
  for (const auto& rb : result->robots)
    for (const auto& note : rb.notes) std::fprintf(stderr, "segmap replay: %s: %s\n", rb.dir.c_str(), note.c_str());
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
    if (rb.odometry_skipped > 0) std::printf(", %zu scans ICP odometry could not register", rb.odometry_skipped);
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
  if (opt.count("--plots")) return draw_plots(*result, opt.at("--plots"));
  return 0;
}

}  // namespace

const Command& replay_command() {
  static const Command cmd{
      "replay",
      "replay ROBOT... [--config F] [--map-out M] [--map-in M] [--json out.json] [--out DIR] [--plots DIR]",
      "Run every robot through front end, matching, verification and the pose graph in one process,\n"
      "interleaved by time. A robot is a KITTI-layout folder (e.g. from segmap sim: odometry.txt when present,\n"
      "else poses.txt) or a ROS 2 MCAP recording, FILE.mcap or FILE.mcap#/NS for the robot whose topics lie\n"
      "under /NS (PointCloud2 scans, posed from Odometry or /tf). With ground truth (poses.txt, --truth-topic),\n"
      "says which localizations are true (< 1 m, < 2 deg) and the ATE.",
      with_recording_topics({{"--config", true, "TOML configuration (default: built-in values)"},
       {"--json", true, "write localizations and per-robot results as JSON"},
       {"--map-out", true, "save the target map and pose graph at the end (checksummed, atomic)"},
       {"--map-in", true, "localization only: localize against this saved map without extending it"},
       {"--plots", true, "draw the trajectories from above with the localizations (gnuplot PNG) into this folder"},
       {"--out", true, "folder for the optimised trajectories, TUM and KITTI (default out/replay)"}}),
      run_replay};
  return cmd;
}

}  // namespace segmap::cli
