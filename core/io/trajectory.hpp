#pragma once
// Trajectory files. TUM: "time tx ty tz qx qy qz qw" per line. KITTI: the
// row-major 3x4 pose per line (no time stamps).
#include <string>
#include <vector>

#include "core/common/point_cloud.hpp"
#include "core/common/result.hpp"

namespace segmap::io {

Result<std::vector<StampedPose>> read_tum_trajectory(const std::string& path);
Status write_tum_trajectory(const std::string& path, const std::vector<StampedPose>& poses);
Status write_kitti_poses(const std::string& path, const std::vector<Eigen::Isometry3d>& poses);

}  // namespace segmap::io
