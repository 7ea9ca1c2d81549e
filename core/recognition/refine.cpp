#include "core/recognition/refine.hpp"

#include <cmath>
#include <unordered_map>

namespace segmap {
namespace {

// Target points hashed into cubes of the correspondence distance.
struct Grid {
  double cell;
  std::unordered_map<uint64_t, std::vector<int>> cells;
  static uint64_t key(int x, int y, int z) {
    return (static_cast<uint64_t>(static_cast<uint32_t>(x) & 0x1FFFFF) << 42) |
           (static_cast<uint64_t>(static_cast<uint32_t>(y) & 0x1FFFFF) << 21) | (static_cast<uint32_t>(z) & 0x1FFFFF);
  }
  Eigen::Vector3i at(const Eigen::Vector3d& p) const { return (p / cell).array().floor().cast<int>(); }
};

}  // namespace

IcpResult refine_icp(const std::vector<Eigen::Vector3f>& source, const std::vector<Eigen::Vector3f>& target,
                     const Eigen::Isometry3d& initial, double max_distance, int iterations) {
  IcpResult r;
  r.transform = initial;
  if (source.size() < 10 || target.size() < 10) return r;
  Grid g{max_distance, {}};
  for (int i = 0; i < static_cast<int>(target.size()); ++i) {
    const Eigen::Vector3i c = g.at(target[i].cast<double>());
    g.cells[Grid::key(c.x(), c.y(), c.z())].push_back(i);
  }
  const double d2max = max_distance * max_distance;
  size_t inliers = 0;
  for (int it = 0; it < iterations; ++it) {
    Eigen::Matrix3Xd a(3, source.size()), b(3, source.size());
    inliers = 0;
    for (const auto& s : source) {
      const Eigen::Vector3d p = r.transform * s.cast<double>();
      const Eigen::Vector3i c = g.at(p);
      double best = d2max;
      int best_i = -1;
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) {
            auto cell = g.cells.find(Grid::key(c.x() + dx, c.y() + dy, c.z() + dz));
            if (cell == g.cells.end()) continue;
            for (int i : cell->second) {
              const double d = (target[i].cast<double>() - p).squaredNorm();
              if (d < best) { best = d; best_i = i; }
            }
          }
      if (best_i < 0) continue;
      a.col(static_cast<Eigen::Index>(inliers)) = s.cast<double>();
      b.col(static_cast<Eigen::Index>(inliers)) = target[best_i].cast<double>();
      ++inliers;
    }
    if (inliers < 10) return r;
    Eigen::Isometry3d next = Eigen::Isometry3d::Identity();
    next.matrix() = Eigen::umeyama(a.leftCols(static_cast<Eigen::Index>(inliers)), b.leftCols(static_cast<Eigen::Index>(inliers)), false);
    const double step = (next.translation() - r.transform.translation()).norm() +
                        Eigen::AngleAxisd(next.linear() * r.transform.linear().transpose()).angle() * 10.0;
    r.transform = next;
    if (step < 1e-4) {
      r.converged = true;
      break;
    }
  }
  r.inlier_fraction = static_cast<double>(inliers) / static_cast<double>(source.size());
  return r;
}

}  // namespace segmap
