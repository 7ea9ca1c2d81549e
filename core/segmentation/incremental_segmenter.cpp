#include "core/segmentation/incremental_segmenter.hpp"

#include <numeric>

namespace segmap {

bool SegmenterParams::IsValid(std::string* error) const {
  if (!(radius_for_growing_m > 0)) { *error = "segmentation.radius_for_growing_m: must be > 0"; return false; }
  if (min_cluster_size < 1) { *error = "segmentation.min_cluster_size: must be >= 1"; return false; }
  if (max_cluster_size < min_cluster_size) {
    *error = "segmentation.max_cluster_size: must be >= min_cluster_size";
    return false;
  }
  if (!(smoothness_threshold_deg > 0 && smoothness_threshold_deg <= 90)) {
    *error = "segmentation.smoothness_threshold_deg: must be in (0, 90]";
    return false;
  }
  if (!(curvature_threshold >= 0 && curvature_threshold <= 1.0 / 3.0)) {
    *error = "segmentation.curvature_threshold: must be in [0, 1/3]";
    return false;
  }
  if (!(normal_radius_m > 0)) { *error = "segmentation.normal_radius_m: must be > 0"; return false; }
  return true;
}

IncrementalSegmenter::IncrementalSegmenter(const SegmenterParams& params, SegmentId first_id)
    : params_(params), next_id_(first_id), clusters_(1) {}

void IncrementalSegmenter::ensure_capacity(size_t n) {
  if (cluster_.size() >= n) return;
  cluster_.resize(n, 0);
  member_pos_.resize(n, 0);
  stamp_.resize(n, 0);
}

uint32_t IncrementalSegmenter::new_cluster() {
  uint32_t c;
  if (!free_clusters_.empty()) {
    c = free_clusters_.back();
    free_clusters_.pop_back();
  } else {
    c = static_cast<uint32_t>(clusters_.size());
    clusters_.emplace_back();
  }
  clusters_[c].segment = kNoId;
  clusters_[c].members.clear();
  return c;
}

void IncrementalSegmenter::free_cluster(uint32_t c) {
  clusters_[c].members.clear();
  clusters_[c].members.shrink_to_fit();
  clusters_[c].segment = kNoId;
  free_clusters_.push_back(c);
}

void IncrementalSegmenter::add_member(uint32_t c, Slot s) {
  cluster_[s] = c;
  member_pos_[s] = static_cast<uint32_t>(clusters_[c].members.size());
  clusters_[c].members.push_back(s);
}

void IncrementalSegmenter::remove(const std::vector<Slot>& removed, SegmentationEvents* events) {
  for (Slot s : removed) {
    if (s >= cluster_.size() || cluster_[s] == 0) continue;
    const uint32_t c = cluster_[s];
    Cluster& cl = clusters_[c];
    const Slot last = cl.members.back();
    cl.members[member_pos_[s]] = last;
    member_pos_[last] = member_pos_[s];
    cl.members.pop_back();
    cluster_[s] = 0;
    if (cl.segment >= 0) {
      events->retired.push_back(cl.segment);
      segment_cluster_.erase(static_cast<uint64_t>(cl.segment));
    }
    cl.segment = kInvId;
    if (cl.members.empty()) free_cluster(c);
  }
}

void IncrementalSegmenter::resolve_regions(SegmentationEvents* events) {
  const uint32_t num_regions = static_cast<uint32_t>(region_voxel_begin_.size() - 1);
  if (num_regions == 0) return;
  // Union-find over regions (nodes 0..R-1) and the old clusters they touch
  // (nodes R..). The smaller index becomes the root, so every group's root is
  // its first region.
  if (cluster_stamp_.size() < clusters_.size()) {
    cluster_stamp_.resize(clusters_.size(), 0);
    cluster_node_.resize(clusters_.size(), 0);
  }
  node_cluster_.clear();
  parent_.resize(num_regions);
  std::iota(parent_.begin(), parent_.end(), 0u);
  auto find = [&](uint32_t a) {
    while (parent_[a] != a) a = parent_[a] = parent_[parent_[a]];
    return a;
  };
  for (uint32_t r = 0; r < num_regions; ++r) {
    for (uint32_t k = region_link_begin_[r]; k < region_link_begin_[r + 1]; ++k) {
      const uint32_t c = region_links_[k];
      if (cluster_stamp_[c] != frame_) {
        cluster_stamp_[c] = frame_;
        cluster_node_[c] = num_regions + static_cast<uint32_t>(node_cluster_.size());
        node_cluster_.push_back(c);
        parent_.push_back(cluster_node_[c]);
      }
      const uint32_t a = find(r), b = find(cluster_node_[c]);
      if (a != b) parent_[std::max(a, b)] = std::min(a, b);
    }
  }
  // Nodes bucketed by root (a counting sort, stable in node order).
  const uint32_t num_nodes = static_cast<uint32_t>(parent_.size());
  group_begin_.assign(num_regions + 1, 0);
  for (uint32_t v = 0; v < num_nodes; ++v) ++group_begin_[find(v) + 1];
  for (uint32_t r = 0; r < num_regions; ++r) group_begin_[r + 1] += group_begin_[r];
  group_nodes_.resize(num_nodes);
  group_fill_.assign(group_begin_.begin(), group_begin_.end() - 1);
  for (uint32_t v = 0; v < num_nodes; ++v) group_nodes_[group_fill_[find(v)]++] = v;

  for (uint32_t root = 0; root < num_regions; ++root) {
    const uint32_t begin = group_begin_[root], end = group_begin_[root + 1];
    if (begin == end) continue;
    bool invalid = false;
    SegmentId keep = kNoId;
    uint32_t target = 0;  // the largest old cluster absorbs the rest: members move at most log(n) times
    for (uint32_t k = begin; k < end; ++k) {
      if (group_nodes_[k] < num_regions) continue;
      const uint32_t c = node_cluster_[group_nodes_[k] - num_regions];
      const SegmentId id = clusters_[c].segment;
      if (id == kInvId) invalid = true;
      else if (id >= 0 && (keep < 0 || id < keep)) keep = id;
      if (target == 0 || clusters_[c].members.size() > clusters_[target].members.size()) target = c;
    }
    if (target == 0) target = new_cluster();
    absorbed_.clear();
    for (uint32_t k = begin; k < end; ++k) {
      const uint32_t v = group_nodes_[k];
      if (v < num_regions) {
        for (uint32_t m = region_voxel_begin_[v]; m < region_voxel_begin_[v + 1]; ++m)
          add_member(target, region_voxels_[m]);
        continue;
      }
      const uint32_t c = node_cluster_[v - num_regions];
      const SegmentId id = clusters_[c].segment;
      if (id >= 0) {
        segment_cluster_.erase(static_cast<uint64_t>(id));
        if (id != keep) absorbed_.push_back(id);
      }
      if (c == target) continue;
      for (Slot s : clusters_[c].members) add_member(target, s);
      free_cluster(c);
    }

    std::sort(absorbed_.begin(), absorbed_.end());
    const size_t size = clusters_[target].members.size();
    SegmentId final_id;
    if (invalid) {
      final_id = kInvId;
      for (SegmentId id : absorbed_) events->retired.push_back(id);
      if (keep >= 0) events->retired.push_back(keep);
    } else {
      for (SegmentId id : absorbed_) events->merges.push_back({id, keep});
      if (size > static_cast<size_t>(params_.max_cluster_size)) {
        final_id = kInvId;
        if (keep >= 0) events->retired.push_back(keep);
      } else if (keep >= 0) {
        final_id = keep;
      } else if (size >= static_cast<size_t>(params_.min_cluster_size)) {
        final_id = next_id_++;
      } else {
        final_id = kNoId;
      }
    }
    clusters_[target].segment = final_id;
    if (final_id >= 0) {
      segment_cluster_.insert(static_cast<uint64_t>(final_id), target);
      events->grown.push_back(final_id);
    }
  }
}

const std::vector<Slot>& IncrementalSegmenter::voxels_of(SegmentId id) const {
  static const std::vector<Slot> kEmpty;
  if (id < 0) return kEmpty;
  const uint32_t c = segment_cluster_.find(static_cast<uint64_t>(id));
  return c == FlatHashMap::kMissing ? kEmpty : clusters_[c].members;
}

SegmentId IncrementalSegmenter::segment_of(Slot s) const {
  const uint32_t c = cluster_of(s);
  return c == 0 ? kNoId : clusters_[c].segment;
}

std::vector<SegmentId> IncrementalSegmenter::segment_ids() const {
  std::vector<SegmentId> ids;
  for (size_t c = 1; c < clusters_.size(); ++c)
    if (clusters_[c].segment >= 0 && !clusters_[c].members.empty()) ids.push_back(clusters_[c].segment);
  std::sort(ids.begin(), ids.end());
  return ids;
}

void IncrementalSegmenter::restore(const std::vector<uint32_t>& cluster_of_slot,
                                   const std::vector<SegmentId>& cluster_to_segment, SegmentId next_id) {
  *this = IncrementalSegmenter(params_, next_id);
  ensure_capacity(cluster_of_slot.size());
  std::vector<uint32_t> ours(cluster_to_segment.size() + 1, 0);
  for (Slot s = 0; s < cluster_of_slot.size(); ++s) {
    const uint32_t ref = cluster_of_slot[s];
    if (ref == 0) continue;
    if (ref >= ours.size()) ours.resize(ref + 1, 0);
    if (ours[ref] == 0) {
      ours[ref] = new_cluster();
      clusters_[ours[ref]].segment = ref < cluster_to_segment.size() ? cluster_to_segment[ref] : kNoId;
      if (clusters_[ours[ref]].segment >= 0)
        segment_cluster_.insert(static_cast<uint64_t>(clusters_[ours[ref]].segment), ours[ref]);
    }
    add_member(ours[ref], s);
  }
}

}  // namespace segmap
