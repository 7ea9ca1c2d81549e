#pragma once
// The local map: a dynamic voxel grid of running-mean centroids around the
// robot (reference §3). Voxels live in stable slots, indexed by a hash of 4x4x4
// voxel blocks, so that insertion and neighbour queries cost per point, not
// per map, and slots can carry per-voxel data of later stages (cluster ids,
// normals) without being renumbered. Raw points are not stored.
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "core/common/flat_hash_map.hpp"
#include "core/common/point_cloud.hpp"

namespace segmap {

struct LocalMapParams {
  double voxel_size_m = 0.10;
  int min_points_per_voxel = 1;  // a voxel is active (part of the map) from this count on
  double radius_m = 50.0;        // horizontal radius of the cylinder kept around the robot
  double min_vertical_distance_m = -999.0;  // relative to the robot's z
  double max_vertical_distance_m = 999.0;

  bool IsValid(std::string* error) const;
};

using Slot = uint32_t;

class DynamicVoxelGrid {
 public:
  static constexpr Slot kNoSlot = 0xFFFFFFFFu;
  // Cells are addressed with 21 signed bits per axis: +-104 km at 0.1 m.
  static constexpr int32_t kMaxCell = (1 << 20) - 1;

  explicit DynamicVoxelGrid(double voxel_size, int min_points_per_voxel = 1,
                            const Eigen::Vector3d& origin = Eigen::Vector3d::Zero());

  // Integer voxel coordinates of a world point (through the inverse of the
  // accumulated transform, so points hash consistently after transform()).
  Eigen::Vector3i cell_of(const Eigen::Vector3f& world_point) const;
  static uint64_t key_of(const Eigen::Vector3i& cell);
  static Eigen::Vector3i cell_of_key(uint64_t key);

  // Adds world-frame points. Appends to `newly_active` (cleared first) the slots of
  // voxels that became active with this call. Points outside the addressable
  // range are skipped and counted in points_out_of_range().
  void insert(const PointCloud& world_points, std::vector<Slot>* newly_active);

  // Removes voxels that left the cylinder of `radius` around `robot` or the
  // vertical band; appends the removed *active* slots to `removed_active`.
  void evict(const Eigen::Vector3d& robot, double radius, double min_dz, double max_dz,
             std::vector<Slot>* removed_active);

  // Removes every voxel for which pred(centroid) is true.
  template <typename Pred>
  void remove_if(Pred pred, std::vector<Slot>* removed_active) {
    removed_active->clear();
    for (Slot s = 0; s < capacity(); ++s)
      if (used_[s] && pred(centroid(s))) remove_slot(s, removed_active);
  }

  // Moves the map rigidly (pose-graph correction): centroids move, and the
  // transform is composed into the grid pose used to hash future points.
  void transform(const Eigen::Isometry3d& T);
  void clear();

  size_t num_active() const { return active_.size(); }
  size_t num_inactive() const { return num_used_ - active_.size(); }
  size_t capacity() const { return used_.size(); }
  size_t points_out_of_range() const { return out_of_range_; }
  double voxel_size() const { return voxel_size_; }

  bool is_active(Slot s) const { return s < used_.size() && active_pos_[s] != kNoSlot; }
  Eigen::Vector3f centroid(Slot s) const { return {cx_[s], cy_[s], cz_[s]}; }
  uint32_t point_count(Slot s) const { return count_[s]; }
  const std::vector<Slot>& active_slots() const { return active_; }

  // Calls f(slot) for every active voxel whose centroid lies within `radius` of p.
  template <typename F>
  void for_each_neighbor(const Eigen::Vector3f& p, float radius, F&& f) const;

 private:
  struct Block {
    Slot cell[64];
    uint64_t key;
    int used;
  };
  static uint32_t local_index(const Eigen::Vector3i& c) { return (c.x() & 3) | ((c.y() & 3) << 2) | ((c.z() & 3) << 4); }
  static Eigen::Vector3i block_of(const Eigen::Vector3i& c) { return {c.x() >> 2, c.y() >> 2, c.z() >> 2}; }
  Eigen::Vector3f grid_point(const Eigen::Vector3f& world) const;
  Slot new_slot();
  uint32_t block_index(const Eigen::Vector3i& block, bool create);
  void remove_slot(Slot s, std::vector<Slot>* removed_active);

  double voxel_size_;
  float inv_voxel_;
  int min_points_;
  Eigen::Vector3f origin_;
  Eigen::Matrix3f grid_R_ = Eigen::Matrix3f::Identity();  // grid-from-world rotation
  Eigen::Vector3f grid_t_ = Eigen::Vector3f::Zero();
  Eigen::Isometry3d world_from_grid_ = Eigen::Isometry3d::Identity();

  // Slot data (structure of arrays).
  std::vector<float> cx_, cy_, cz_;
  std::vector<uint32_t> count_;
  std::vector<uint64_t> cell_key_;
  std::vector<uint32_t> block_of_slot_;
  std::vector<uint8_t> used_;
  std::vector<Slot> active_pos_;  // position in active_, or kNoSlot
  std::vector<Slot> active_;
  std::vector<Slot> free_slots_;
  size_t num_used_ = 0;
  size_t out_of_range_ = 0;

  std::vector<Block> blocks_;
  std::vector<uint32_t> free_blocks_;
  FlatHashMap block_map_;
};

template <typename F>
void DynamicVoxelGrid::for_each_neighbor(const Eigen::Vector3f& p, float radius, F&& f) const {
  const Eigen::Vector3f q = grid_point(p);
  const float r2 = radius * radius;
  Eigen::Vector3i lo, hi;
  for (int a = 0; a < 3; ++a) {
    lo[a] = static_cast<int32_t>(std::floor((q[a] - radius) * inv_voxel_));
    hi[a] = static_cast<int32_t>(std::floor((q[a] + radius) * inv_voxel_));
  }
  const Eigen::Vector3i blo = block_of(lo), bhi = block_of(hi);
  for (int bx = blo.x(); bx <= bhi.x(); ++bx)
    for (int by = blo.y(); by <= bhi.y(); ++by)
      for (int bz = blo.z(); bz <= bhi.z(); ++bz) {
        const uint32_t b = block_map_.find(key_of({bx, by, bz}));
        if (b == FlatHashMap::kMissing) continue;
        const Block& block = blocks_[b];
        const int x0 = std::max(lo.x(), bx * 4), x1 = std::min(hi.x(), bx * 4 + 3);
        const int y0 = std::max(lo.y(), by * 4), y1 = std::min(hi.y(), by * 4 + 3);
        const int z0 = std::max(lo.z(), bz * 4), z1 = std::min(hi.z(), bz * 4 + 3);
        for (int z = z0; z <= z1; ++z)
          for (int y = y0; y <= y1; ++y)
            for (int x = x0; x <= x1; ++x) {
              const Slot s = block.cell[(x & 3) | ((y & 3) << 2) | ((z & 3) << 4)];
              if (s == kNoSlot || active_pos_[s] == kNoSlot) continue;
              const float dx = cx_[s] - p.x(), dy = cy_[s] - p.y(), dz = cz_[s] - p.z();
              if (dx * dx + dy * dy + dz * dz <= r2) f(s);
            }
      }
}

}  // namespace segmap
