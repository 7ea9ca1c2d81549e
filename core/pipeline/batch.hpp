#pragma once
// From a front end's frame result to the batch localization consumes: each
// described view gets its descriptor (eigen features, or the CNN when a
// network is given) and, with the CNN, its semantic class.
#include "core/pipeline/front_end.hpp"
#include "core/pipeline/localizer.hpp"
#include "segmap/kernels/inference.hpp"

namespace segmap {

struct Describer {
  const kernels::Network* network = nullptr;  // null: eigen features
  kernels::Isa isa = kernels::Isa::kScalar;
  kernels::Precision precision = kernels::Precision::kFp32;
  kernels::Workspace* workspace = nullptr;
};

void make_batch(const FrameResult& r, const FrontEnd& fe, int robot, const StampedPose& odometry,
                const Describer& describer, SegmentBatch* out);

}  // namespace segmap
