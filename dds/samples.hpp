#pragma once
// Point samples once per segment, not once per view (daemon.dds_samples_once):
// a view's 256 sample points are most of its bytes on the wire, and the views
// of one segment scan by scan repeat them. The edge sends a segment's sample
// with its first view and again once the segment has twice the points of the
// sample it last sent; the server gives each view that came without one the
// last sample its segment came with (both in the robot's odometry frame).
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "core/pipeline/localizer.hpp"

namespace segmap::wire {

// Edge: drops the samples a server already has well enough.
class SampleThinning {
 public:
  void apply(SegmentBatch* batch);

 private:
  std::unordered_map<SegmentId, size_t> sent_points_;  // the segment's points when its sample last went out
};

// Server: fills in the samples the edge left out.
class SampleCache {
 public:
  void fill(SegmentBatch* batch);
  size_t segments() const { return last_.size(); }

 private:
  std::unordered_map<SegmentId, std::vector<Eigen::Vector3f>> last_;
};

}  // namespace segmap::wire
