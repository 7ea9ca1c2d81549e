#include "core/local_map/dynamic_voxel_grid.hpp"

#include <algorithm>

namespace segmap {

bool LocalMapParams::IsValid(std::string* error) const {
  if (!(voxel_size_m >= 0.01 && voxel_size_m <= 10.0)) { *error = "local_map.voxel_size_m: must be in [0.01, 10]"; return false; }
  if (min_points_per_voxel < 1) { *error = "local_map.min_points_per_voxel: must be >= 1"; return false; }
  if (!(radius_m > 0)) { *error = "local_map.radius_m: must be > 0"; return false; }
  if (!(min_vertical_distance_m < max_vertical_distance_m)) {
    *error = "local_map.min_vertical_distance_m: must be below max_vertical_distance_m";
    return false;
  }
  return true;
}

DynamicVoxelGrid::DynamicVoxelGrid(double voxel_size, int min_points_per_voxel, const Eigen::Vector3d& origin)
    : voxel_size_(voxel_size),
      inv_voxel_(static_cast<float>(1.0 / voxel_size)),
      min_points_(min_points_per_voxel),
      origin_(origin.cast<float>()),
      block_map_(1 << 16) {
  // Growing these while the robot drives would copy them in the middle of a
  // scan (the p99 spikes); reserving only maps address space, pages are
  // touched as voxels arrive.
  constexpr size_t kSlots = 1 << 18, kBlocks = 1 << 15;
  for (auto* v : {&cx_, &cy_, &cz_}) v->reserve(kSlots);
  count_.reserve(kSlots); cell_key_.reserve(kSlots); block_of_slot_.reserve(kSlots);
  used_.reserve(kSlots); active_pos_.reserve(kSlots); active_.reserve(kSlots);
  blocks_.reserve(kBlocks);
}

Eigen::Vector3f DynamicVoxelGrid::grid_point(const Eigen::Vector3f& world) const {
  return grid_R_ * world + grid_t_ - origin_;
}

Eigen::Vector3i DynamicVoxelGrid::cell_of(const Eigen::Vector3f& world_point) const {
  const Eigen::Vector3f q = grid_point(world_point) * inv_voxel_;
  return {static_cast<int32_t>(std::floor(q.x())), static_cast<int32_t>(std::floor(q.y())),
          static_cast<int32_t>(std::floor(q.z()))};
}

namespace {
constexpr uint64_t kKeyMask = (1u << 21) - 1;
constexpr int32_t kKeyBias = 1 << 20;
}  // namespace

uint64_t DynamicVoxelGrid::key_of(const Eigen::Vector3i& c) {
  return (static_cast<uint64_t>(c.x() + kKeyBias) & kKeyMask) |
         ((static_cast<uint64_t>(c.y() + kKeyBias) & kKeyMask) << 21) |
         ((static_cast<uint64_t>(c.z() + kKeyBias) & kKeyMask) << 42);
}

Eigen::Vector3i DynamicVoxelGrid::cell_of_key(uint64_t key) {
  return {static_cast<int32_t>(key & kKeyMask) - kKeyBias, static_cast<int32_t>((key >> 21) & kKeyMask) - kKeyBias,
          static_cast<int32_t>((key >> 42) & kKeyMask) - kKeyBias};
}

Slot DynamicVoxelGrid::new_slot() {
  Slot s;
  if (!free_slots_.empty()) {
    s = free_slots_.back();
    free_slots_.pop_back();
  } else {
    s = static_cast<Slot>(used_.size());
    cx_.push_back(0); cy_.push_back(0); cz_.push_back(0);
    count_.push_back(0); cell_key_.push_back(0); block_of_slot_.push_back(0);
    used_.push_back(0); active_pos_.push_back(kNoSlot);
  }
  used_[s] = 1;
  count_[s] = 0;
  active_pos_[s] = kNoSlot;
  ++num_used_;
  return s;
}

uint32_t DynamicVoxelGrid::block_index(const Eigen::Vector3i& block, bool create) {
  const uint64_t key = key_of(block);
  uint32_t b = block_map_.find(key);
  if (b != FlatHashMap::kMissing || !create) return b;
  if (!free_blocks_.empty()) {
    b = free_blocks_.back();
    free_blocks_.pop_back();
  } else {
    b = static_cast<uint32_t>(blocks_.size());
    blocks_.emplace_back();
  }
  Block& blk = blocks_[b];
  std::fill(std::begin(blk.cell), std::end(blk.cell), kNoSlot);
  blk.key = key;
  blk.used = 0;
  block_map_.insert(key, b);
  return b;
}

void DynamicVoxelGrid::insert(const PointCloud& pts, std::vector<Slot>* newly_active) {
  newly_active->clear();
  // Scans arrive in ring order: consecutive points mostly share a block.
  uint64_t last_block_key = ~0ull;
  uint32_t last_block = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    const Eigen::Vector3f p(pts.x[i], pts.y[i], pts.z[i]);
    const Eigen::Vector3i c = cell_of(p);
    if (c.cwiseAbs().maxCoeff() > kMaxCell) { ++out_of_range_; continue; }
    const Eigen::Vector3i bc = block_of(c);
    const uint64_t bkey = key_of(bc);
    if (bkey != last_block_key) {
      last_block = block_index(bc, true);
      last_block_key = bkey;
    }
    const uint32_t li = local_index(c);
    Slot s = blocks_[last_block].cell[li];
    if (s == kNoSlot) {
      s = new_slot();
      blocks_[last_block].cell[li] = s;
      cell_key_[s] = key_of(c);
      block_of_slot_[s] = last_block;
      ++blocks_[last_block].used;
    }
    const uint32_t n = ++count_[s];
    const float w = 1.0f / static_cast<float>(n);
    cx_[s] += (p.x() - cx_[s]) * w;
    cy_[s] += (p.y() - cy_[s]) * w;
    cz_[s] += (p.z() - cz_[s]) * w;
    if (n == static_cast<uint32_t>(min_points_)) {
      active_pos_[s] = static_cast<Slot>(active_.size());
      active_.push_back(s);
      newly_active->push_back(s);
    }
  }
}

void DynamicVoxelGrid::remove_slot(Slot s, std::vector<Slot>* removed_active) {
  if (active_pos_[s] != kNoSlot) {
    const Slot pos = active_pos_[s];
    const Slot last = active_.back();
    active_[pos] = last;
    active_pos_[last] = pos;
    active_.pop_back();
    active_pos_[s] = kNoSlot;
    removed_active->push_back(s);
  }
  const uint32_t b = block_of_slot_[s];
  Block& blk = blocks_[b];
  blk.cell[local_index(cell_of_key(cell_key_[s]))] = kNoSlot;
  if (--blk.used == 0) {
    block_map_.erase(blk.key);
    free_blocks_.push_back(b);
  }
  used_[s] = 0;
  count_[s] = 0;
  free_slots_.push_back(s);
  --num_used_;
}

void DynamicVoxelGrid::evict(const Eigen::Vector3d& robot, double radius, double min_dz, double max_dz,
                             std::vector<Slot>* removed_active) {
  removed_active->clear();
  const float block_side = 4.0f * static_cast<float>(voxel_size_);
  // A sphere around the block centre that contains the whole block.
  const float block_radius = 0.5f * block_side * std::sqrt(3.0f);
  const Eigen::Vector2f rxy = robot.head<2>().cast<float>();
  const float rz = static_cast<float>(robot.z());
  const float R = static_cast<float>(radius);
  const float zlo = static_cast<float>(min_dz), zhi = static_cast<float>(max_dz);
  const Eigen::Matrix3f world_R = world_from_grid_.linear().cast<float>();
  const Eigen::Vector3f world_t = world_from_grid_.translation().cast<float>();
  auto outside = [&](float x, float y, float z) {
    const float dx = x - rxy.x(), dy = y - rxy.y(), dz = z - rz;
    return dx * dx + dy * dy > R * R || dz < zlo || dz > zhi;
  };
  for (uint32_t b = 0; b < blocks_.size(); ++b) {
    Block& blk = blocks_[b];
    if (blk.used == 0) continue;
    const Eigen::Vector3i bc = cell_of_key(blk.key);
    const Eigen::Vector3f centre_grid = (bc.cast<float>() + Eigen::Vector3f::Constant(0.5f)) * block_side + origin_;
    const Eigen::Vector3f centre = world_R * centre_grid + world_t;
    const float d = (centre.head<2>() - rxy).norm();
    const float dz = centre.z() - rz;
    const bool all_inside = d + block_radius <= R && dz - block_radius >= zlo && dz + block_radius <= zhi;
    if (all_inside) continue;
    for (int k = 0; k < 64 && blk.used > 0; ++k) {
      const Slot s = blk.cell[k];
      if (s == kNoSlot) continue;
      if (outside(cx_[s], cy_[s], cz_[s])) remove_slot(s, removed_active);
    }
  }
}

void DynamicVoxelGrid::transform(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3f R = T.linear().cast<float>();
  const Eigen::Vector3f t = T.translation().cast<float>();
  for (Slot s = 0; s < used_.size(); ++s) {
    if (!used_[s]) continue;
    const Eigen::Vector3f c = R * centroid(s) + t;
    cx_[s] = c.x(); cy_[s] = c.y(); cz_[s] = c.z();
  }
  world_from_grid_ = T * world_from_grid_;
  const Eigen::Isometry3d grid_from_world = world_from_grid_.inverse();
  grid_R_ = grid_from_world.linear().cast<float>();
  grid_t_ = grid_from_world.translation().cast<float>();
}

void DynamicVoxelGrid::clear() {
  cx_.clear(); cy_.clear(); cz_.clear(); count_.clear(); cell_key_.clear(); block_of_slot_.clear();
  used_.clear(); active_pos_.clear(); active_.clear(); free_slots_.clear();
  blocks_.clear(); free_blocks_.clear(); block_map_.clear();
  num_used_ = 0;
}

}  // namespace segmap
