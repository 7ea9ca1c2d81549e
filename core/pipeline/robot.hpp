#pragma once
// One robot's whole per-scan step, shared by `segmap replay` and the daemon's
// robot threads: odometry (recorded, or ICP) -> front end -> description ->
// the segment batch handed to localization.
#include <memory>

#include "core/config/config.hpp"
#include "core/description/descriptor_identity.hpp"
#include "core/pipeline/batch.hpp"

namespace segmap {

// The descriptor: eigen features (no network), or the CNN of a model file on
// the best ISA path the CPU has. One per process, shared const by the robots.
struct DescriptorModel {
  std::unique_ptr<kernels::Network> network;
  kernels::Isa isa = kernels::Isa::kScalar;
  kernels::Precision precision = kernels::Precision::kFp32;
  DescriptorIdentity identity;  // what the map records of these descriptors
  const char* name() const;  // "eigen", "fp32" or "int8"
};
Result<DescriptorModel> load_descriptor(const DescriptionParams& params);

// Segment ids of robot r lie in [r << 40, (r + 1) << 40): disjoint per robot.
inline constexpr int kSegmentIdRobotShift = 40;
inline SegmentId segment_id_base(int robot) { return static_cast<SegmentId>(robot) << kSegmentIdRobotShift; }

struct RobotStepTimes {
  double odometry_ms = 0, filter_ms = 0, voxel_ms = 0, segment_ms = 0, preprocess_ms = 0, describe_ms = 0;
};

class RobotPipeline {
 public:
  // `robot` is the id in the pose graph; segment ids get a disjoint range per robot.
  RobotPipeline(const Config& config, OdometryParams::Source source, int robot, const DescriptorModel& model);

  // `recorded` is the odometry pose that came with the scan (ignored with ICP).
  const SegmentBatch& step(const PointCloud& scan, double time, const Eigen::Isometry3d& recorded);

  int robot() const { return robot_; }
  bool uses_icp() const { return icp_ != nullptr; }
  size_t odometry_skipped() const { return icp_ ? icp_->skipped() : 0; }
  const FrontEnd& front_end() const { return front_end_; }
  const RobotStepTimes& times() const { return times_; }
  const SegmentBatch& batch() const { return batch_; }

 private:
  int robot_;
  std::unique_ptr<IcpOdometry> icp_;
  FrontEnd front_end_;
  Describer describer_;
  std::unique_ptr<kernels::Workspace> workspace_;  // this robot's own: inference is per thread
  SegmentBatch batch_;
  RobotStepTimes times_;
};

}  // namespace segmap
