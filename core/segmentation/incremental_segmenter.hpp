#pragma once
// Incremental region growing (reference §4.2), seeded by newly active voxels.
// Each voxel remembers its cluster; a cluster knows its members and segment id,
// so a frame costs what its new voxels touch, never a sweep of the map.
// Semantics kept from the reference: segment ids persist, a merge keeps the
// older (smaller) id and is reported as an event, a cluster larger than
// max_cluster_size is invalid for good, and a segment retires the moment one
// of its voxels leaves the local map (it is then complete).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "core/local_map/dynamic_voxel_grid.hpp"
#include "core/segmentation/normals.hpp"

namespace segmap {

using SegmentId = int64_t;
inline constexpr SegmentId kNoId = -1;   // a cluster that is not (yet) a segment
inline constexpr SegmentId kInvId = -2;  // invalidated: never becomes a segment again

struct SegmenterParams {
  enum class Policy { kEuclidean, kSmoothness };
  Policy policy = Policy::kEuclidean;
  double radius_for_growing_m = 0.2;
  int min_cluster_size = 100;    // voxels, not raw points
  int max_cluster_size = 15000;
  // Smoothness policy only (planar indoor scenes). The reference sets none of
  // these; ours follow common region-growing practice.
  double smoothness_threshold_deg = 10.0;
  double curvature_threshold = 0.05;
  double normal_radius_m = 0.3;

  bool IsValid(std::string* error) const;
};

struct SegmentMerge {
  SegmentId before = 0;  // the younger id, gone from now on
  SegmentId after = 0;   // the older id that survives
};

struct SegmentationEvents {
  std::vector<SegmentId> grown;      // valid segments that are new or gained voxels
  std::vector<SegmentMerge> merges;
  std::vector<SegmentId> retired;    // left the local map, grew too large, or touched a retired one
  void clear() { grown.clear(); merges.clear(); retired.clear(); }
};

class IncrementalSegmenter {
 public:
  explicit IncrementalSegmenter(const SegmenterParams& params, SegmentId first_id = 1);

  // Voxels that left the local map (before their slots are reused).
  void remove(const std::vector<Slot>& removed, SegmentationEvents* events);

  // Grows regions from `seeds`. `normals` is required by the smoothness policy.
  template <typename Cloud>
  void grow(const Cloud& cloud, const std::vector<Slot>& seeds, const NormalEstimator* normals,
            SegmentationEvents* events);

  // Members (voxel slots) of a valid segment; empty for an unknown id.
  const std::vector<Slot>& voxels_of(SegmentId id) const;
  uint32_t cluster_of(Slot s) const { return s < cluster_.size() ? cluster_[s] : 0; }
  SegmentId segment_of(Slot s) const;
  std::vector<SegmentId> segment_ids() const;
  size_t num_segments() const { return segment_cluster_.size(); }
  SegmentId next_id() const { return next_id_; }

  // Prior state in the reference's terms: a cluster id per slot (0 = none) and
  // the cluster -> segment table. Lets the reference's test cases be replayed.
  void restore(const std::vector<uint32_t>& cluster_of_slot, const std::vector<SegmentId>& cluster_to_segment,
               SegmentId next_id);

 private:
  struct Cluster {
    SegmentId segment = kNoId;
    std::vector<Slot> members;
  };
  void ensure_capacity(size_t n);
  uint32_t new_cluster();
  void free_cluster(uint32_t c);
  void add_member(uint32_t c, Slot s);
  void resolve_regions(SegmentationEvents* events);

  SegmenterParams params_;
  SegmentId next_id_;
  std::vector<uint32_t> cluster_;     // per slot, 0 = none
  std::vector<uint32_t> member_pos_;  // per slot, index in its cluster's members
  std::vector<uint32_t> stamp_;       // per slot, frame in which it was reached
  uint32_t frame_ = 0;
  std::vector<Cluster> clusters_;     // index 0 unused
  std::vector<uint32_t> free_clusters_;
  FlatHashMap segment_cluster_{256};  // segment id -> cluster

  // Per-frame scratch: regions of new voxels and the old clusters each touches.
  std::vector<Slot> region_voxels_;
  std::vector<uint32_t> region_voxel_begin_;
  std::vector<uint32_t> region_links_;
  std::vector<uint32_t> region_link_begin_;
  std::vector<Slot> queue_;
  std::vector<Slot> ordered_seeds_;
  std::vector<uint32_t> cluster_stamp_, cluster_node_;
  std::vector<uint32_t> parent_;
  std::vector<uint32_t> node_cluster_;  // union-find node - R -> old cluster
  std::vector<uint32_t> group_begin_, group_fill_, group_nodes_;
  std::vector<SegmentId> absorbed_;
};

template <typename Cloud>
void IncrementalSegmenter::grow(const Cloud& cloud, const std::vector<Slot>& seeds, const NormalEstimator* normals,
                                SegmentationEvents* events) {
  ensure_capacity(cloud.capacity());
  ++frame_;
  const bool smooth = params_.policy == SegmenterParams::Policy::kSmoothness && normals != nullptr;
  const float radius = static_cast<float>(params_.radius_for_growing_m);
  const float cos_thr = static_cast<float>(std::cos(params_.smoothness_threshold_deg * M_PI / 180.0));
  const float curv_thr = static_cast<float>(params_.curvature_threshold);
  // NaN normals and curvatures fail both tests (comparisons with NaN are false).
  auto seed_ok = [&](Slot s) { return !smooth || normals->curvature(s) <= curv_thr; };
  auto growth_ok = [&](Slot from, Slot to) {
    return !smooth || std::abs(normals->normal(from).dot(normals->normal(to))) >= cos_thr;
  };

  ordered_seeds_.clear();
  for (Slot s : seeds)
    if (cluster_[s] == 0 && seed_ok(s)) ordered_seeds_.push_back(s);
  if (smooth)
    std::stable_sort(ordered_seeds_.begin(), ordered_seeds_.end(),
                     [&](Slot a, Slot b) { return normals->curvature(a) < normals->curvature(b); });

  region_voxels_.clear(); region_voxel_begin_.clear();
  region_links_.clear(); region_link_begin_.clear();
  for (Slot seed : ordered_seeds_) {
    if (stamp_[seed] == frame_) continue;
    region_voxel_begin_.push_back(static_cast<uint32_t>(region_voxels_.size()));
    region_link_begin_.push_back(static_cast<uint32_t>(region_links_.size()));
    const size_t links_begin = region_links_.size();
    stamp_[seed] = frame_;
    region_voxels_.push_back(seed);
    queue_.clear();
    queue_.push_back(seed);
    for (size_t head = 0; head < queue_.size(); ++head) {
      const Slot q = queue_[head];
      cloud.for_each_neighbor(cloud.centroid(q), radius, [&](Slot n) {
        if (!growth_ok(q, n)) return;
        const uint32_t c = cluster_[n];
        if (c != 0) {
          if (std::find(region_links_.begin() + links_begin, region_links_.end(), c) == region_links_.end())
            region_links_.push_back(c);
        } else if (stamp_[n] != frame_) {
          stamp_[n] = frame_;
          region_voxels_.push_back(n);
          if (seed_ok(n)) queue_.push_back(n);
        }
      });
    }
  }
  region_voxel_begin_.push_back(static_cast<uint32_t>(region_voxels_.size()));
  region_link_begin_.push_back(static_cast<uint32_t>(region_links_.size()));
  resolve_regions(events);
}

}  // namespace segmap
