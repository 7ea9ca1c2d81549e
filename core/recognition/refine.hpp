#pragma once
// Refinement of a recognition's centroid-based transform on the matched
// segments' points (point-to-point ICP). Centroids of partial views move with
// the viewpoint (a car seen from the other side), so the points fix what the
// centroids bias; with a few hundred points per segment it is cheap.
#include <vector>

#include <Eigen/Geometry>

namespace segmap {

struct IcpResult {
  Eigen::Isometry3d transform = Eigen::Isometry3d::Identity();
  double inlier_fraction = 0.0;  // source points within max_distance of a target point at the end
  bool converged = false;
};

IcpResult refine_icp(const std::vector<Eigen::Vector3f>& source, const std::vector<Eigen::Vector3f>& target,
                     const Eigen::Isometry3d& initial, double max_distance, int iterations);

}  // namespace segmap
