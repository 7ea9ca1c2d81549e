#pragma once
// The majority label of each local-map voxel, voted by the labelled points
// that fell in it: how a view (whose points are voxel centroids) gets its
// ground truth, for simulated and real SemanticKITTI-labelled scans alike.
#include <cstdint>
#include <vector>

#include "core/common/flat_hash_map.hpp"

namespace segmap::dataset {

// Majority label of one voxel (Boyer-Moore vote over the points that fell in it).
struct Vote {
  uint32_t label = 0;
  int32_t count = 0;
  void add(uint32_t l) {
    if (count == 0) { label = l; count = 1; }
    else count += label == l ? 1 : -1;
  }
};

// Labelled voxels near the robot, keyed like the local map's cells.
class LabelVotes {
 public:
  void add(uint64_t key, uint32_t label) {
    const uint32_t i = index_.insert(key, static_cast<uint32_t>(votes_.size()));
    if (i == votes_.size()) { votes_.push_back({}); keys_.push_back(key); }
    votes_[i].add(label);
  }
  uint32_t label(uint64_t key) const {
    const uint32_t i = index_.find(key);
    return i == FlatHashMap::kMissing ? 0 : votes_[i].label;
  }
  // Keeps only voxels for which keep(key) holds: the whole route would not fit.
  template <typename Keep>
  void prune(Keep keep) {
    std::vector<uint64_t> keys;
    std::vector<Vote> votes;
    for (size_t i = 0; i < keys_.size(); ++i)
      if (keep(keys_[i])) { keys.push_back(keys_[i]); votes.push_back(votes_[i]); }
    index_ = FlatHashMap(keys.size() * 2 + 1024);
    for (size_t i = 0; i < keys.size(); ++i) index_.insert(keys[i], static_cast<uint32_t>(i));
    keys_ = std::move(keys);
    votes_ = std::move(votes);
  }

 private:
  FlatHashMap index_{1 << 16};
  std::vector<uint64_t> keys_;
  std::vector<Vote> votes_;
};

}  // namespace segmap::dataset
