#include "core/description/segment_history.hpp"

#include "core/description/turns.hpp"

namespace segmap {

bool DescriptionParams::IsValid(std::string* error) const {
  if (!(min_growth_for_redescription >= 0 && min_growth_for_redescription <= 10)) {
    *error = "description.min_growth_for_redescription: must be in [0, 10]";
    return false;
  }
  if (max_views_per_scan < 0) {
    *error = "description.max_views_per_scan: must be >= 0 (0: no limit)";
    return false;
  }
  if (turns < 1 || turns > kMaxTurns) {
    *error = "description.turns: must be in [1, " + std::to_string(kMaxTurns) + "]";
    return false;
  }
  return true;
}

const Segment* SegmentHistory::find(SegmentId id) const {
  auto it = segments_.find(id);
  return it == segments_.end() ? nullptr : &it->second;
}

void SegmentHistory::update(const SegmentationEvents& events, const IncrementalSegmenter& segmenter,
                            const DynamicVoxelGrid& grid, const StampedPose& pose,
                            std::vector<DescribedView>* described) {
  described->clear();
  ++scan_;
  // Completed in an earlier scan, whose batch has been made from them.
  if (!params_.keep_complete_segments) std::erase_if(segments_, [](const auto& e) { return e.second.complete; });
  for (const auto& m : events.merges) {
    if (params_.keep_complete_segments) merges_.push_back({pose.time, m});
    due_.erase(m.before);
    auto it = segments_.find(m.before);
    if (it != segments_.end()) {
      it->second.complete = true;
      it->second.merged_into = m.after;
    }
  }
  for (SegmentId id : events.retired) {
    due_.erase(id);
    auto it = segments_.find(id);
    if (it != segments_.end()) it->second.complete = true;
  }
  const bool limited = params_.max_views_per_scan > 0;
  for (SegmentId id : events.grown) {
    // A segment has an entry once it has a view.
    const auto it = segments_.find(id);
    const size_t now = segmenter.voxels_of(id).size();
    if (it != segments_.end() && !it->second.views.empty() &&
        static_cast<double>(now) <
            (1.0 + params_.min_growth_for_redescription) * static_cast<double>(it->second.views.back().num_points))
      continue;
    if (!limited) describe(id, segmenter, grid, pose, described);
    else due_.emplace(id, scan_);
  }
  if (!limited || due_.empty()) return;
  // New segments first (a segment without a view cannot be matched at all),
  // then the longest waiting.
  std::vector<std::pair<SegmentId, uint64_t>> order(due_.begin(), due_.end());
  auto is_new = [&](SegmentId id) { return segments_.find(id) == segments_.end(); };
  std::stable_sort(order.begin(), order.end(), [&](const auto& a, const auto& b) {
    const bool na = is_new(a.first), nb = is_new(b.first);
    return na != nb ? na : a.second < b.second;
  });
  size_t made = 0;
  for (const auto& [id, since] : order) {
    if (made == static_cast<size_t>(params_.max_views_per_scan)) break;
    due_.erase(id);
    made += describe(id, segmenter, grid, pose, described);
  }
}

bool SegmentHistory::describe(SegmentId id, const IncrementalSegmenter& segmenter, const DynamicVoxelGrid& grid,
                              const StampedPose& pose, std::vector<DescribedView>* described) {
  const auto& voxels = segmenter.voxels_of(id);
  if (voxels.empty()) return false;
  Segment& seg = segments_[id];
  if (seg.views.empty()) {
    seg.id = id;
    seg.robot = robot_;
  }
  scratch_.clear();
  scratch_.reserve(voxels.size());
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (Slot s : voxels) {
    scratch_.push_back(grid.centroid(s));
    sum += scratch_.back().cast<double>();
  }
  SegmentView view;
  view.time = pose.time;
  view.robot_pose = pose.pose;
  view.num_points = voxels.size();
  view.centroid = (sum / static_cast<double>(voxels.size())).cast<float>();
  view.eigen = eigen_features(scratch_);
  DescribedView out;
  out.id = id;
  out.view_index = seg.views.size();
  view.alignment = preprocess_segment(scratch_, &out.grid);
  view.occupied_voxels = out.grid.occupied;
  if (params_.descriptor == DescriptionParams::Descriptor::kCnn) append_turned_grids(scratch_, params_.turns, &out.turned);
  if (params_.keep_view_points) view.points = scratch_;
  seg.views.push_back(std::move(view));
  described->push_back(std::move(out));
  return true;
}

}  // namespace segmap
