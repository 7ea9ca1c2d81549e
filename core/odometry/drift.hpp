#pragma once
// The KITTI odometry metric: over every sub-path of a given length (starting
// every `step` frames), the translational error as a fraction of the length
// and the rotational error in degrees per metre, averaged.
#include <vector>

#include <Eigen/Geometry>

namespace segmap {

struct RelativeDrift {
  size_t segments = 0;
  double translation = 0;       // fraction of distance travelled
  double rotation_deg_per_m = 0;
};

RelativeDrift relative_drift(const std::vector<Eigen::Isometry3d>& truth, const std::vector<Eigen::Isometry3d>& estimate,
                             double length_m, size_t step = 10);

}  // namespace segmap
