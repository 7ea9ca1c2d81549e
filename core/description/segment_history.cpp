#include "core/description/segment_history.hpp"

#include "core/description/turns.hpp"

namespace segmap {

bool DescriptionParams::IsValid(std::string* error) const {
  if (!(min_growth_for_redescription >= 0 && min_growth_for_redescription <= 10)) {
    *error = "description.min_growth_for_redescription: must be in [0, 10]";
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
  for (const auto& m : events.merges) {
    merges_.push_back({pose.time, m});
    auto it = segments_.find(m.before);
    if (it != segments_.end()) {
      it->second.complete = true;
      it->second.merged_into = m.after;
    }
  }
  for (SegmentId id : events.retired) {
    auto it = segments_.find(id);
    if (it != segments_.end()) it->second.complete = true;
  }
  for (SegmentId id : events.grown) {
    const auto& voxels = segmenter.voxels_of(id);
    Segment& seg = segments_[id];
    if (seg.views.empty()) {
      seg.id = id;
      seg.robot = robot_;
    }
    const size_t last = seg.views.empty() ? 0 : seg.views.back().num_points;
    if (!seg.views.empty() &&
        static_cast<double>(voxels.size()) < (1.0 + params_.min_growth_for_redescription) * static_cast<double>(last))
      continue;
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
  }
}

}  // namespace segmap
