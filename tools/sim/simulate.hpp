#pragma once
// Robots on a route: the selected frames split into N robots driving at the
// same time, each written as a KITTI-odometry folder with ground truth:
//   velodyne/NNNNNN.bin, labels/NNNNNN.label, poses.txt (ground truth),
//   odometry.txt (drifting), times.txt, calib.txt (identity Tr), world.json.
// Poses are LiDAR poses in the world frame (z up). Odometry starts at the
// identity in each robot's own frame: robots begin in unknown relative frames.
#include <functional>
#include <string>
#include <vector>

#include "core/common/result.hpp"
#include "tools/sim/lidar.hpp"
#include "tools/sim/world.hpp"

namespace segmap::sim {

struct OdometryDrift {
  double translation = 0.01;        // scale error, fraction of distance travelled
  double yaw_deg_per_m = 0.01;      // heading drift
  bool IsValid(std::string* error) const;
};

struct SimParams {
  size_t first_frame = 0, last_frame = 0;  // [first, last) of the route
  int robots = 1;
  int threads = 1;
  WorldParams world;
  LidarParams lidar;
  OdometryDrift drift;
};

struct RobotPlan {
  int robot = 0;
  std::vector<size_t> frames;            // route indices
  std::vector<Eigen::Isometry3d> truth;  // LiDAR poses
  std::vector<Eigen::Isometry3d> odometry;
  std::vector<double> times;             // seconds since the robot's start
};

// Ground truth and drifting odometry of every robot, without rendering.
std::vector<RobotPlan> plan_robots(const World& world, const SimParams& params);

struct SimSummary {
  size_t scans = 0, points = 0;
  std::vector<std::pair<std::string, size_t>> objects_by_class;
  size_t revisit_frames = 0;  // frames within 5 m of a frame more than 200 frames (20 s) older
};

// Renders and writes everything under out_dir/robot_K. `progress(done, total)`
// is called from the workers (serialised) after each scan.
Result<SimSummary> simulate(const World& world, const SimParams& params, const std::string& out_dir,
                            const std::function<void(size_t, size_t)>& progress);

// world.json: every object with id, class, kind, pose and box.
std::string world_json(const World& world);

}  // namespace segmap::sim
