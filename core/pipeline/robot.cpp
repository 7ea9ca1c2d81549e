#include "core/pipeline/robot.hpp"

#include <chrono>

namespace segmap {

const char* DescriptorModel::name() const {
  if (!network) return "eigen";
  return precision == kernels::Precision::kInt8 ? "int8" : "fp32";
}

Result<DescriptorModel> load_descriptor(const DescriptionParams& dp) {
  DescriptorModel m;
  if (dp.descriptor != DescriptionParams::Descriptor::kCnn) {
    m.identity = {"eigen", 0, kEigenFeatureCount, 1};
    return m;
  }
  kernels::Model model;
  std::string error;
  uint32_t crc = 0;
  if (!kernels::load_model(dp.model, &model, &error, &crc)) return Error{error};
  m.identity = {"cnn", crc, model.descriptor_size, dp.turns};
  m.network = std::make_unique<kernels::Network>(std::move(model));
  if (!kernels::select_isa(&m.isa, &error)) return Error{error};
  m.precision = dp.int8 && m.network->has_int8() ? kernels::Precision::kInt8 : kernels::Precision::kFp32;
  return m;
}

RobotPipeline::RobotPipeline(const Config& config, OdometryParams::Source source, int robot,
                             const DescriptorModel& model)
    : robot_(robot), front_end_(config.front_end, robot, segment_id_base(robot) + 1) {
  if (source == OdometryParams::Source::kIcp) icp_ = std::make_unique<IcpOdometry>(config.odometry.icp);
  if (model.network) {
    workspace_ = std::make_unique<kernels::Workspace>(*model.network, 64);
    describer_.network = model.network.get();
    describer_.isa = model.isa;
    describer_.precision = model.precision;
    describer_.workspace = workspace_.get();
  }
}

const SegmentBatch& RobotPipeline::step(const PointCloud& scan, double time, const Eigen::Isometry3d& recorded) {
  using clock = std::chrono::steady_clock;
  auto t = clock::now();
  const StampedPose odometry{time, icp_ ? icp_->register_frame(scan).pose : recorded};
  times_.odometry_ms = std::chrono::duration<double, std::milli>(clock::now() - t).count();
  const FrameResult& fr = front_end_.process(scan, odometry);
  t = clock::now();
  make_batch(fr, front_end_, robot_, odometry, describer_, &batch_);
  times_.describe_ms = std::chrono::duration<double, std::milli>(clock::now() - t).count();
  times_.filter_ms = fr.times.filter_ms;
  times_.voxel_ms = fr.times.voxel_ms;
  times_.segment_ms = fr.times.segment_ms;
  times_.preprocess_ms = fr.times.describe_ms;  // views + network inputs (FrontEnd's last stage)
  return batch_;
}

}  // namespace segmap
