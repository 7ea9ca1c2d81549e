#pragma once
// Mean and covariance (divided by N) of a point set, accumulated in double:
// the one computation behind normals, eigen features and alignment.
#include <Eigen/Core>
#include <vector>

namespace segmap {

struct MeanCovariance {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
};

inline MeanCovariance mean_covariance(const std::vector<Eigen::Vector3f>& points) {
  MeanCovariance mc;
  if (points.empty()) return mc;
  for (const auto& p : points) mc.mean += p.cast<double>();
  mc.mean /= static_cast<double>(points.size());
  for (const auto& p : points) {
    const Eigen::Vector3d d = p.cast<double>() - mc.mean;
    mc.covariance += d * d.transpose();
  }
  mc.covariance /= static_cast<double>(points.size());
  return mc;
}

}  // namespace segmap
