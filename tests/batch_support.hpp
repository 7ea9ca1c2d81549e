#pragma once
// Random segment batches for the tests of what carries them (the DDS wire,
// batch records, the edge's outbox).
#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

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

// b is a as it came back: exactly, or with int8 descriptors within half a
// quantisation step; `samples`: whether the samples came too.
inline void expect_same(const SegmentBatch& a, const SegmentBatch& b, bool samples, bool int8) {
  ASSERT_EQ(a.robot, b.robot);
  EXPECT_EQ(a.time, b.time);
  EXPECT_TRUE(a.odometry.matrix() == b.odometry.matrix());
  ASSERT_EQ(a.described.size(), b.described.size());
  for (size_t i = 0; i < a.described.size(); ++i) {
    const auto &x = a.described[i], &y = b.described[i];
    EXPECT_EQ(x.id, y.id);
    EXPECT_TRUE(x.centroid == y.centroid);
    ASSERT_EQ(x.descriptor.size(), y.descriptor.size());
    auto same_values = [&](const std::vector<float>& p, const std::vector<float>& q) {
      ASSERT_EQ(p.size(), q.size());
      float peak = 0;
      for (float d : p) peak = std::max(peak, std::abs(d));
      for (size_t k = 0; k < p.size(); ++k) {
        if (int8) {
          EXPECT_LE(std::abs(p[k] - q[k]), 0.5f * peak / 127.f * 1.0001f);
        } else {
          EXPECT_EQ(p[k], q[k]);
        }
      }
    };
    same_values(x.descriptor, y.descriptor);
    same_values(x.aligned_descriptor, y.aligned_descriptor);
    EXPECT_EQ(x.semantic, y.semantic);
    EXPECT_EQ(x.points, y.points);
    if (samples) {
      EXPECT_EQ(x.sample, y.sample);
    } else {
      EXPECT_TRUE(y.sample.empty());
    }
    EXPECT_EQ(x.alignment.angle, y.alignment.angle);
    EXPECT_TRUE(x.alignment.min_corner == y.alignment.min_corner && x.alignment.scale == y.alignment.scale &&
                x.alignment.fit == y.alignment.fit && x.alignment.centre_shift == y.alignment.centre_shift);
  }
  ASSERT_EQ(a.merges.size(), b.merges.size());
  for (size_t i = 0; i < a.merges.size(); ++i)
    EXPECT_TRUE(a.merges[i].before == b.merges[i].before && a.merges[i].after == b.merges[i].after);
  EXPECT_EQ(a.retired, b.retired);
}

}  // namespace segmap
