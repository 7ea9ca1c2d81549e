#pragma once
// Random segment batches for the tests of what carries them (the DDS wire,
// batch records, the edge's outbox).
#include <random>

#include <Eigen/Geometry>

#include "core/pipeline/localizer.hpp"
#include "core/pipeline/robot.hpp"

namespace segmap {

// Up to 11 views with descriptors of 64 (aligned ones half the time),
// samples of up to 256 points, a few merges and retirements, in `robot`'s id range.
inline SegmentBatch random_batch(std::mt19937_64& rng, int robot) {
  std::uniform_real_distribution<float> u(-50, 50);
  SegmentBatch b;
  b.robot = robot;
  b.time = std::uniform_real_distribution<double>(0, 1e5)(rng);
  b.odometry = Eigen::Isometry3d::Identity();
  b.odometry.linear() = Eigen::Quaterniond::UnitRandom().toRotationMatrix();
  b.odometry.translation() = Eigen::Vector3d(u(rng), u(rng), u(rng));
  for (size_t n = rng() % 12, i = 0; i < n; ++i) {
    SegmentObservation s;
    s.id = segment_id_base(robot) + static_cast<SegmentId>(rng() % 100000);
    s.centroid = {u(rng), u(rng), u(rng)};
    s.descriptor.resize(64);
    for (float& d : s.descriptor) d = 0.1f * u(rng);
    if (rng() % 2) {
      s.aligned_descriptor.resize(64);
      for (float& d : s.aligned_descriptor) d = 0.1f * u(rng);
    }
    s.semantic = static_cast<int>(rng() % 3);
    s.points = rng() % 20000;
    for (size_t k = 0, m = rng() % 257; k < m; ++k) s.sample.emplace_back(u(rng), u(rng), u(rng));
    s.alignment = {0.01f * u(rng), {u(rng), u(rng), u(rng)}, {u(rng), u(rng), u(rng)}, {u(rng), u(rng), u(rng)},
                   {u(rng), u(rng), u(rng)}};
    b.described.push_back(std::move(s));
  }
  const SegmentId base = segment_id_base(robot);
  for (size_t n = rng() % 4, i = 0; i < n; ++i)
    b.merges.push_back({base + static_cast<SegmentId>(rng() % 1000), base + static_cast<SegmentId>(rng() % 1000)});
  for (size_t n = rng() % 6, i = 0; i < n; ++i) b.retired.push_back(base + static_cast<SegmentId>(rng() % 1000));
  return b;
}

}  // namespace segmap
