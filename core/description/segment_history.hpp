#pragma once
// Segments as observed over time (reference §5): every segment keeps its views;
// complete ones (retired, merged away) stay unless keep_complete_segments is off;
// a new view (and a new description) is made only when the segment has grown
// by at least `min_growth_for_redescription` since its last one. Merges and
// retirements from the segmenter close segments' histories.
#include <map>
#include <string>
#include <vector>

#include "core/common/point_cloud.hpp"
#include "core/description/eigen_features.hpp"
#include "core/description/preprocess.hpp"
#include "core/local_map/dynamic_voxel_grid.hpp"
#include "core/segmentation/incremental_segmenter.hpp"

namespace segmap {

struct DescriptionParams {
  double min_growth_for_redescription = 0.1;  // reference: 10 % more points
  bool keep_view_points = true;               // views keep their voxel centroids (training data, PLY)
  enum class Descriptor { kEigen, kCnn };
  Descriptor descriptor = Descriptor::kEigen;  // cnn needs `model`
  std::string model;                           // model file (docs/model-format.md)
  bool int8 = false;                           // use the model's int8 layers when it has them
  // cnn: a view's descriptor is the mean over this many turns about z
  // (core/description/turns.hpp; the encoder runs `turns` times a view).
  // The eigen features do not depend on the turn.
  int turns = 1;
  // At most this many views a scan (0: no limit). New segments come first,
  // then grown ones in the order they became due; the rest wait for the next
  // scans and are described from their voxels then. Bounds a scan's
  // description time when many segments grow at once (turns multiply it).
  int max_views_per_scan = 0;
  // Keep segments in the history once retired or merged away (their views are
  // the tools' training and evaluation data). A service sets it false: then a
  // complete segment is forgotten at the next scan, and the history holds the
  // local map's segments only, however long it runs. Not a configuration key.
  bool keep_complete_segments = true;

  bool IsValid(std::string* error) const;
};

struct SegmentView {
  double time = 0.0;
  Eigen::Isometry3d robot_pose = Eigen::Isometry3d::Identity();
  size_t num_points = 0;
  Eigen::Vector3f centroid = Eigen::Vector3f::Zero();  // mean of the voxel centroids (reference §5.1)
  std::vector<Eigen::Vector3f> points;                 // world frame; empty unless kept
  EigenFeatures eigen{};
  Alignment alignment;
  int occupied_voxels = 0;
};

struct Segment {
  SegmentId id = kNoId;
  int robot = 0;
  std::vector<SegmentView> views;
  bool complete = false;          // retired from the local map: no more views will come
  SegmentId merged_into = kNoId;  // set when a merge ended this id
};

// A view described in this frame, with its network input.
struct DescribedView {
  SegmentId id = kNoId;
  size_t view_index = 0;
  kernels::SegmentGrid grid;
  std::vector<kernels::SegmentGrid> turned;  // turns 1 … turns-1 (cnn with turns > 1)
};

struct MergeEvent {
  double time = 0.0;
  SegmentMerge merge;
};

class SegmentHistory {
 public:
  SegmentHistory(const DescriptionParams& params, int robot) : params_(params), robot_(robot) {}

  // Applies one frame's segmentation events; appends the views described now.
  void update(const SegmentationEvents& events, const IncrementalSegmenter& segmenter, const DynamicVoxelGrid& grid,
              const StampedPose& pose, std::vector<DescribedView>* described);

  const std::map<SegmentId, Segment>& segments() const { return segments_; }
  const std::vector<MergeEvent>& merge_events() const { return merges_; }
  const Segment* find(SegmentId id) const;
  // Segments due for a view that max_views_per_scan left waiting.
  size_t waiting() const { return due_.size(); }

 private:
  // A new view of `id` from its voxels now; false if it has none.
  bool describe(SegmentId id, const IncrementalSegmenter& segmenter, const DynamicVoxelGrid& grid,
                const StampedPose& pose, std::vector<DescribedView>* described);

  DescriptionParams params_;
  int robot_;
  std::map<SegmentId, Segment> segments_;  // live and complete
  std::vector<MergeEvent> merges_;
  std::vector<Eigen::Vector3f> scratch_;
  std::map<SegmentId, uint64_t> due_;  // waiting for a view -> the scan it became due at
  uint64_t scan_ = 0;
};

}  // namespace segmap
