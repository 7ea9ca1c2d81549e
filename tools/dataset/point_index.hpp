#pragma once
// Radius queries on one cloud: a hash of cubic cells as wide as the radius, so
// a query looks at its cell and the 26 around it. Used for the overlap of two
// views (ground-truth correspondences) and for the reconstruction metric.
#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/common/flat_hash_map.hpp"

namespace segmap::dataset {

class PointIndex {
 public:
  // `pts` must outlive the index; queries take radii <= cell.
  PointIndex(const std::vector<Eigen::Vector3f>& pts, float cell) : pts_(pts), cell_(cell) {
    for (uint32_t i = 0; i < pts.size(); ++i) {
      const uint32_t slot = cells_.insert(key(pts[i]), static_cast<uint32_t>(members_.size()));
      if (slot == members_.size()) members_.emplace_back();
      members_[slot].push_back(i);
    }
  }
  bool any_within(const Eigen::Vector3f& p, float r) const {
    const int cx = coord(p.x()), cy = coord(p.y()), cz = coord(p.z());
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          const uint32_t slot = cells_.find(pack(cx + dx, cy + dy, cz + dz));
          if (slot == FlatHashMap::kMissing) continue;
          for (uint32_t i : members_[slot])
            if ((pts_[i] - p).squaredNorm() <= r * r) return true;
        }
    return false;
  }
  // The fraction of `query` with a point of this cloud within r (0 for none).
  double fraction_within(const std::vector<Eigen::Vector3f>& query, float r) const {
    if (query.empty()) return 0.0;
    size_t n = 0;
    for (const auto& p : query) n += any_within(p, r);
    return double(n) / double(query.size());
  }

 private:
  int coord(float v) const { return static_cast<int>(std::floor(v / cell_)); }
  static uint64_t pack(int x, int y, int z) {
    return (uint64_t(x) & 0x1FFFFF) | ((uint64_t(y) & 0x1FFFFF) << 21) | ((uint64_t(z) & 0x1FFFFF) << 42);
  }
  uint64_t key(const Eigen::Vector3f& p) const { return pack(coord(p.x()), coord(p.y()), coord(p.z())); }
  const std::vector<Eigen::Vector3f>& pts_;
  float cell_;
  FlatHashMap cells_;                         // cell -> index into members_
  std::vector<std::vector<uint32_t>> members_;  // the points of each cell
};

}  // namespace segmap::dataset
