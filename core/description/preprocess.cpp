#include "core/description/preprocess.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>

#include "core/common/covariance.hpp"

namespace segmap {
namespace {

constexpr float kMinVoxelSide = 0.1f;
const Eigen::Vector3f kVoxels(kernels::kGridX, kernels::kGridY, kernels::kGridZ);

Eigen::Vector3f rotate_z(const Eigen::Vector3f& p, float c, float s) {
  return {c * p.x() - s * p.y(), s * p.x() + c * p.y(), p.z()};
}

}  // namespace

float principal_angle_xy(const std::vector<Eigen::Vector3f>& points) {
  const Eigen::Matrix2d cov = mean_covariance(points).covariance.topLeftCorner<2, 2>();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(cov);
  const Eigen::Vector2d major = es.eigenvectors().col(1);  // eigenvalues ascend
  return static_cast<float>(std::atan2(major.y(), major.x()));
}

Alignment preprocess_segment(const std::vector<Eigen::Vector3f>& points, kernels::SegmentGrid* grid,
                             float extra_rotation) {
  Alignment a;
  grid->occupancy.fill(0);
  grid->occupied = 0;
  if (points.empty()) return a;

  // Axis-aligned box of the points turned by alpha about z.
  Eigen::Vector3f lo, hi;
  auto bounds = [&](float c, float s) {
    lo = Eigen::Vector3f::Constant(INFINITY);
    hi = -lo;
    for (const auto& p : points) {
      const Eigen::Vector3f q = rotate_z(p, c, s);
      lo = lo.cwiseMin(q);
      hi = hi.cwiseMax(q);
    }
  };
  // 1. Major axis onto x.
  float alpha = -principal_angle_xy(points);
  float c = std::cos(alpha), s = std::sin(alpha);
  bounds(c, s);
  // 2. Turn by pi unless at least half of the points lie below the box's mid y.
  const float y_mid = 0.5f * (lo.y() + hi.y());
  size_t below = 0;
  for (const auto& p : points) below += rotate_z(p, c, s).y() < y_mid;
  if (2 * below < points.size()) {
    alpha += static_cast<float>(M_PI);
    c = std::cos(alpha);
    s = std::sin(alpha);
    bounds(c, s);
  }
  if (extra_rotation != 0.f) {
    alpha += extra_rotation;
    c = std::cos(alpha);
    s = std::sin(alpha);
    bounds(c, s);
  }
  a.angle = alpha;
  a.min_corner = lo;
  // 3. Raw extents: the network's scale input.
  a.scale = hi - lo;
  // 4. 'Fit' scaling, each axis at least N voxels of 0.1 m.
  a.fit = a.scale.cwiseMax(kVoxels * kMinVoxelSide);
  const Eigen::Vector3f to_grid = (kVoxels - Eigen::Vector3f::Ones()).cwiseQuotient(a.fit);
  // 5. Mean centring in grid units.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += (rotate_z(p, c, s) - lo).cwiseProduct(to_grid).cast<double>();
  mean /= static_cast<double>(points.size());
  a.centre_shift = 0.5f * (kVoxels - Eigen::Vector3f::Ones()) - mean.cast<float>();
  // 6. Binary occupancy.
  for (const auto& p : points) {
    const Eigen::Vector3f q = (rotate_z(p, c, s) - lo).cwiseProduct(to_grid) + a.centre_shift;
    const int x = static_cast<int>(std::floor(q.x()));
    const int y = static_cast<int>(std::floor(q.y()));
    const int z = static_cast<int>(std::floor(q.z()));
    if (x < 0 || y < 0 || z < 0 || x >= kernels::kGridX || y >= kernels::kGridY || z >= kernels::kGridZ) continue;
    uint8_t& v = grid->occupancy[kernels::grid_index(x, y, z)];
    grid->occupied += v == 0;
    v = 1;
  }
  grid->scale = {a.scale.x(), a.scale.y(), a.scale.z()};
  return a;
}

Eigen::Vector3f voxel_to_world(const Alignment& a, int x, int y, int z) {
  const Eigen::Vector3f q = Eigen::Vector3f(x + 0.5f, y + 0.5f, z + 0.5f) - a.centre_shift;
  const Eigen::Vector3f rotated = q.cwiseProduct(a.fit).cwiseQuotient(kVoxels - Eigen::Vector3f::Ones()) + a.min_corner;
  const float c = std::cos(-a.angle), s = std::sin(-a.angle);
  return rotate_z(rotated, c, s);
}

void decoded_points(const Alignment& a, const float* probabilities, float threshold, std::vector<Eigen::Vector3f>* out) {
  out->clear();
  for (int x = 0; x < kernels::kGridX; ++x)
    for (int y = 0; y < kernels::kGridY; ++y)
      for (int z = 0; z < kernels::kGridZ; ++z)
        if (probabilities[kernels::grid_index(x, y, z)] >= threshold) out->push_back(voxel_to_world(a, x, y, z));
}

}  // namespace segmap
