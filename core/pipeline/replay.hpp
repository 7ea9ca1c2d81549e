#pragma once
// Replay of recorded robots (KITTI-layout folders) through the whole pipeline
// in one thread, interleaved by time stamp: the single-threaded twin of the
// daemon, on the same FrontEnd and Localizer.
#include <functional>
#include <string>
#include <vector>

#include "core/common/result.hpp"
#include "core/config/config.hpp"
#include "core/io/kitti.hpp"

namespace segmap {

struct ReplayLocalization {
  Localization localization;
  bool truth_known = false, is_true = false;
  double translation_error_m = 0, rotation_error_deg = 0;
};

struct ReplayRobot {
  std::string dir;
  size_t scans = 0, segments = 0;
  size_t odometry_skipped = 0;  // ICP odometry: scans it could not register
  bool has_truth = false;
  double ate_odometry_m = 0, ate_optimised_m = 0;
  std::vector<StampedPose> optimised;  // one per scan, world frame of its component
  std::vector<Eigen::Vector3d> odometry_positions, truth_positions;  // per scan (truth: empty without poses.txt)
};

struct ReplayResult {
  std::vector<ReplayLocalization> localizations;
  std::vector<ReplayRobot> robots;
  size_t map_segments = 0;
  size_t map_bytes = 0;      // of the map written with map_out
  int first_robot = 0;       // robot id of robot_dirs[0] (after a loaded map's robots)
};

struct ReplayOptions {
  std::string map_in;   // localization only, against this saved map
  std::string map_out;  // save the map and pose graph at the end
  // Per robot, where its poses come from; empty: [odometry] source for all.
  std::vector<OdometryParams::Source> odometry;
};

// A localization is true when its relative pose is within 1 m and 2 degrees of
// the ground truth (poses.txt; PoseError::is_true).
Result<ReplayResult> replay(const std::vector<std::string>& robot_dirs, const Config& config,
                            const ReplayOptions& options = {},
                            const std::function<void(const ReplayLocalization&)>& on_localization = nullptr);

// RMSE of positions after the best rigid alignment of est onto truth.
double absolute_trajectory_error(const std::vector<Eigen::Vector3d>& est, const std::vector<Eigen::Vector3d>& truth);

}  // namespace segmap
