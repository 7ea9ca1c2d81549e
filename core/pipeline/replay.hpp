#pragma once
// Replay of recorded robots (KITTI-layout folders or MCAP recordings,
// io/recording.hpp) through the whole pipeline
// in one thread, interleaved by time stamp: the single-threaded twin of the
// daemon, on the same FrontEnd and Localizer.
#include <functional>
#include <string>
#include <vector>

#include "core/common/result.hpp"
#include "core/config/config.hpp"
#include "core/io/recording.hpp"

namespace segmap {

struct ReplayLocalization {
  Localization localization;
  bool truth_known = false, is_true = false;
  double translation_error_m = 0, rotation_error_deg = 0;
};

struct ReplayRobot {
  std::string dir;                 // the folder or recording replayed
  std::vector<std::string> notes;  // what the recording's reader assumed or skipped (io::Recording::notes)
  size_t scans = 0, segments = 0;
  size_t odometry_skipped = 0;  // ICP odometry: scans it could not register
  bool has_truth = false;
  double ate_odometry_m = 0, ate_optimised_m = 0;
  std::vector<StampedPose> optimised;  // one per scan, world frame of its component
  std::vector<Eigen::Vector3d> odometry_positions, truth_positions;  // per scan (truth: empty without poses.txt)
};

// The CPU time one scan cost, stage by stage (ms, one thread).
struct ScanCost {
  int robot = 0;
  size_t views = 0;          // described in this scan
  size_t views_waiting = 0;  // due but left for later scans (description.max_views_per_scan)
  double odometry_ms = 0, filter_ms = 0, voxel_ms = 0, segment_ms = 0, preprocess_ms = 0, describe_ms = 0;
  double match_ms = 0, verify_ms = 0, optimise_ms = 0;
  double total_ms() const {
    return odometry_ms + filter_ms + voxel_ms + segment_ms + preprocess_ms + describe_ms + match_ms + verify_ms +
           optimise_ms;
  }
};

// Where a robot came back to a place that it or another robot mapped before
// (ground truth): the localizations one could expect, against those found.
struct Revisit {
  int source_robot = 0, target_robot = 0;  // robot ids (first_robot + index)
  // Windows of recognition.min_time_between_localizations_s in which one of
  // the source's scans lies within revisit_radius_m of a target scan earlier
  // by at least matching.min_time_between_segments_s (same robot) or any (another):
  // the most localizations the rate limit allows.
  size_t windows = 0;
  size_t localizations = 0, true_localizations = 0;  // found between the pair (source -> target)
};

struct ReplayResult {
  std::vector<ReplayLocalization> localizations;
  std::vector<ReplayRobot> robots;
  std::vector<ScanCost> costs;       // one per scan, in replay order
  LocalizerCounts counts;            // the localizer's, at the end
  std::vector<Revisit> revisits;     // robot pairs with ground truth and at least one window or localization
  size_t map_segments = 0;
  size_t map_bytes = 0;      // of the map written with map_out
  int first_robot = 0;       // robot id of robot_dirs[0] (after a loaded map's robots)
};

struct ReplayOptions {
  std::string map_in;   // localization only, against this saved map
  std::string map_out;  // save the map and pose graph at the end
  // Per robot, where its poses come from; empty: [odometry] source for all.
  std::vector<OdometryParams::Source> odometry;
  double revisit_radius_m = 5.0;  // ReplayResult::revisits
  io::RecordingTopics topics;     // for MCAP inputs (each "file.mcap#/ns" gives its namespace)
};

// A localization is true when its relative pose is within 1 m and 2 degrees of
// the ground truth (poses.txt or a truth topic; PoseError::is_true).
Result<ReplayResult> replay(const std::vector<std::string>& robot_inputs, const Config& config,
                            const ReplayOptions& options = {},
                            const std::function<void(const ReplayLocalization&)>& on_localization = nullptr);

// Revisits by ground truth: per robot `times` and true `positions` (one per
// scan; robots without truth have none), robot ids from first_robot.
std::vector<Revisit> count_revisits(const std::vector<std::vector<double>>& times,
                                   const std::vector<std::vector<Eigen::Vector3d>>& positions, int first_robot,
                                   double radius_m, double min_gap_same_robot_s, double window_s);

// RMSE of positions after the best rigid alignment of est onto truth.
double absolute_trajectory_error(const std::vector<Eigen::Vector3d>& est, const std::vector<Eigen::Vector3d>& truth);

}  // namespace segmap
