#pragma once
// One robot's front end, one scan at a time (reference §1 steps 3-4):
// filter -> local map -> incremental segmentation -> views + network input.
#include <memory>
#include <vector>

#include "core/common/point_cloud.hpp"
#include "core/description/segment_history.hpp"
#include "core/filter/filter.hpp"
#include "core/local_map/dynamic_voxel_grid.hpp"
#include "core/segmentation/incremental_segmenter.hpp"
#include "core/segmentation/normals.hpp"

namespace segmap {

struct FrontEndParams {
  FilterParams filter;
  LocalMapParams local_map;
  SegmenterParams segmentation;
  DescriptionParams description;
};

struct StageTimes {
  double filter_ms = 0, voxel_ms = 0, segment_ms = 0, describe_ms = 0;
  double total_ms() const { return filter_ms + voxel_ms + segment_ms + describe_ms; }
};

// What one scan produced: the segment batch handed to localization.
struct FrameResult {
  size_t input_points = 0;
  size_t filtered_points = 0;
  size_t new_voxels = 0;
  size_t evicted_voxels = 0;
  SegmentationEvents events;
  std::vector<DescribedView> described;
  StageTimes times;
};

class FrontEnd {
 public:
  FrontEnd(const FrontEndParams& params, int robot = 0, SegmentId first_segment_id = 1);

  // `scan` is in the sensor frame; `pose` places the sensor in the world.
  const FrameResult& process(const PointCloud& scan, const StampedPose& pose);

  const DynamicVoxelGrid& local_map() const { return grid_; }
  const IncrementalSegmenter& segmenter() const { return segmenter_; }
  const SegmentHistory& history() const { return history_; }
  const FrameResult& last() const { return result_; }
  // The last scan's points after filtering, in the world frame (labels kept).
  const PointCloud& filtered() const { return filtered_; }

 private:
  FrontEndParams params_;
  DynamicVoxelGrid grid_;
  IncrementalSegmenter segmenter_;
  std::unique_ptr<NormalEstimator> normals_;  // smoothness policy only
  SegmentHistory history_;
  // Reused every scan: the hot path does not allocate after warm-up.
  PointCloud filtered_;
  std::vector<Slot> new_voxels_, evicted_;
  FrameResult result_;
};

}  // namespace segmap
