#pragma once
// A small map file for the snapshot tests: `scans` empty batches of robot 0
// one metre apart, described by `made_by`.
#include <string>

#include "core/pipeline/localizer.hpp"

namespace segmap::test {

inline std::string small_map(int scans, const DescriptorIdentity& made_by = {}) {
  Localizer loc{LocalizerParams{}, made_by};
  for (int i = 0; i < scans; ++i) {
    SegmentBatch b;
    b.time = 0.1 * i;
    b.odometry.translation() = Eigen::Vector3d(i, 0, 0);
    loc.process(b);
  }
  return loc.serialize();
}

}  // namespace segmap::test
