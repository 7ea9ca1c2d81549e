#include "core/io/trajectory.hpp"

#include <cmath>
#include <cstdio>

#include "core/common/files.hpp"
#include "core/io/text_lines.hpp"

namespace segmap::io {

Result<std::vector<StampedPose>> read_tum_trajectory(const std::string& path) {
  auto lines = read_number_lines(path);
  if (!lines) return Error{lines.error()};
  std::vector<StampedPose> poses;
  for (const auto& l : *lines) {
    const auto where = path + ":" + std::to_string(l.line) + ": ";
    if (l.values.size() != 8)
      return Error{where + std::to_string(l.values.size()) + " numbers where TUM needs 8 (t tx ty tz qx qy qz qw)"};
    const auto& v = l.values;
    Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    const double norm = q.norm();
    if (std::abs(norm - 1.0) > 1e-3)
      return Error{where + "quaternion norm " + std::to_string(norm) + " is not 1"};
    if (!poses.empty() && v[0] < poses.back().time) return Error{where + "time stamps go backwards"};
    StampedPose p;
    p.time = v[0];
    p.pose.linear() = q.normalized().toRotationMatrix();
    p.pose.translation() = Eigen::Vector3d(v[1], v[2], v[3]);
    poses.push_back(p);
  }
  return poses;
}

Status write_tum_trajectory(const std::string& path, const std::vector<StampedPose>& poses) {
  std::string out;
  char buf[256];
  for (const auto& p : poses) {
    const Eigen::Quaterniond q(p.pose.linear());
    const Eigen::Vector3d t = p.pose.translation();
    std::snprintf(buf, sizeof buf, "%.6f %.9g %.9g %.9g %.9g %.9g %.9g %.9g\n", p.time, t.x(), t.y(), t.z(),
                  q.x(), q.y(), q.z(), q.w());
    out += buf;
  }
  return write_file_atomically(path, out);
}

Status write_kitti_poses(const std::string& path, const std::vector<Eigen::Isometry3d>& poses) {
  std::string out;
  char buf[64];
  for (const auto& T : poses) {
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) {
        std::snprintf(buf, sizeof buf, "%.9e%c", T.matrix()(r, c), (r == 2 && c == 3) ? '\n' : ' ');
        out += buf;
      }
  }
  return write_file_atomically(path, out);
}

}  // namespace segmap::io
