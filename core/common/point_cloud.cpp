#include "core/common/point_cloud.hpp"

namespace segmap {

void transform_in_place(PointCloud& cloud, const Eigen::Isometry3d& T) {
  const Eigen::Matrix3f R = T.linear().cast<float>();
  const Eigen::Vector3f t = T.translation().cast<float>();
  for (size_t i = 0; i < cloud.size(); ++i) {
    const Eigen::Vector3f p = R * cloud.point(i) + t;
    cloud.x[i] = p.x(); cloud.y[i] = p.y(); cloud.z[i] = p.z();
  }
}

}  // namespace segmap
