#pragma once
// Per-voxel normals and curvature for the smoothness-constraint segmenter
// (reference §4.3). Unlike the reference's running sums, a touched voxel's
// normal is recomputed from its current neighbourhood, so evicted neighbours
// never linger in it.
#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <vector>

#include "core/common/covariance.hpp"
#include "core/local_map/dynamic_voxel_grid.hpp"

namespace segmap {

class NormalEstimator {
 public:
  explicit NormalEstimator(double radius) : radius_(static_cast<float>(radius)) {}

  // Recomputes the normals of `new_slots` and of every voxel within the radius
  // of one of them. affected() lists them afterwards.
  template <typename Cloud>
  void update(const Cloud& cloud, const std::vector<Slot>& new_slots);

  const std::vector<Slot>& affected() const { return affected_; }
  // NaN components when fewer than 3 voxels lie within the radius.
  Eigen::Vector3f normal(Slot s) const { return {nx_[s], ny_[s], nz_[s]}; }
  float curvature(Slot s) const { return curvature_[s]; }

 private:
  template <typename Cloud>
  void estimate(const Cloud& cloud, Slot s);

  float radius_;
  std::vector<float> nx_, ny_, nz_, curvature_;
  std::vector<uint32_t> stamp_;
  uint32_t frame_ = 0;
  std::vector<Slot> affected_;
  std::vector<Eigen::Vector3f> scratch_;
};

template <typename Cloud>
void NormalEstimator::update(const Cloud& cloud, const std::vector<Slot>& new_slots) {
  const size_t n = cloud.capacity();
  if (nx_.size() < n) {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    nx_.resize(n, nan); ny_.resize(n, nan); nz_.resize(n, nan); curvature_.resize(n, nan);
    stamp_.resize(n, 0);
  }
  ++frame_;
  affected_.clear();
  for (Slot s : new_slots) {
    cloud.for_each_neighbor(cloud.centroid(s), radius_, [&](Slot m) {
      if (stamp_[m] == frame_) return;
      stamp_[m] = frame_;
      affected_.push_back(m);
    });
  }
  for (Slot s : affected_) estimate(cloud, s);
}

template <typename Cloud>
void NormalEstimator::estimate(const Cloud& cloud, Slot s) {
  scratch_.clear();
  cloud.for_each_neighbor(cloud.centroid(s), radius_, [&](Slot m) { scratch_.push_back(cloud.centroid(m)); });
  const float nan = std::numeric_limits<float>::quiet_NaN();
  if (scratch_.size() < 3) {
    nx_[s] = ny_[s] = nz_[s] = curvature_[s] = nan;
    return;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(mean_covariance(scratch_).covariance);
  Eigen::Vector3d normal = es.eigenvectors().col(0);
  const double sum = es.eigenvalues().sum();
  // Oriented toward the viewpoint (+inf, +inf, +inf), as the reference.
  if (normal.sum() < 0) normal = -normal;
  nx_[s] = static_cast<float>(normal.x());
  ny_[s] = static_cast<float>(normal.y());
  nz_[s] = static_cast<float>(normal.z());
  curvature_[s] = sum > 0 ? static_cast<float>(es.eigenvalues()(0) / sum) : 0.f;
}

}  // namespace segmap
