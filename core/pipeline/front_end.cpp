#include "core/pipeline/front_end.hpp"

#include "core/common/stage_timer.hpp"

namespace segmap {

FrontEnd::FrontEnd(const FrontEndParams& params, int robot, SegmentId first_segment_id)
    : params_(params),
      grid_(params.local_map.voxel_size_m, params.local_map.min_points_per_voxel),
      segmenter_(params.segmentation, first_segment_id),
      history_(params.description, robot) {
  if (params.segmentation.policy == SegmenterParams::Policy::kSmoothness)
    normals_ = std::make_unique<NormalEstimator>(params.segmentation.normal_radius_m);
}

// One scan (reference §1 steps 3-4): filter it, place it in the local map,
// grow segments from the voxels it activated, describe the segments that grew.
const FrameResult& FrontEnd::process(const PointCloud& scan, const StampedPose& pose) {
  FrameResult& r = result_;
  r.events.clear();
  r.times = {};
  r.input_points = scan.size();
  {
    StageTimer timer(&r.times.filter_ms);
    filter_scan(scan, params_.filter, &filtered_);
    transform_in_place(filtered_, pose.pose);
    r.filtered_points = filtered_.size();
  }
  {
    StageTimer timer(&r.times.voxel_ms);
    const auto& lm = params_.local_map;
    grid_.evict(pose.pose.translation(), lm.radius_m, lm.min_vertical_distance_m, lm.max_vertical_distance_m, &evicted_);
    segmenter_.remove(evicted_, &r.events);
    grid_.insert(filtered_, &new_voxels_);
    r.evicted_voxels = evicted_.size();
    r.new_voxels = new_voxels_.size();
  }
  {
    StageTimer timer(&r.times.segment_ms);
    if (normals_) {
      normals_->update(grid_, new_voxels_);
      segmenter_.grow(grid_, normals_->affected(), normals_.get(), &r.events);
    } else {
      segmenter_.grow(grid_, new_voxels_, nullptr, &r.events);
    }
  }
  {
    StageTimer timer(&r.times.describe_ms);
    history_.update(r.events, segmenter_, grid_, pose, &r.described);
  }
  return r;
}

}  // namespace segmap
