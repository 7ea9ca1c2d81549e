// Network preprocessing and eigenvalue features: properties on many random
// segments (the reference has no tests for these; §14.8 suggests these).
#include <random>

#include "core/description/eigen_features.hpp"
#include "core/description/preprocess.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {

using kernels::kGridX;
using kernels::kGridY;
using kernels::kGridZ;

std::vector<Eigen::Vector3f> random_segment(std::mt19937& rng, const Eigen::Vector3f& extent) {
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::vector<Eigen::Vector3f> pts;
  // An L-shaped object: clearly anisotropic and asymmetric, so alignment is defined.
  for (int i = 0; i < 600; ++i) {
    Eigen::Vector3f p(u(rng) * extent.x(), u(rng) * 0.2f * extent.y(), u(rng) * extent.z());
    if (i % 3 == 0) p = Eigen::Vector3f(u(rng) * 0.2f * extent.x(), u(rng) * extent.y() * 0.5f, u(rng) * extent.z());
    pts.push_back(p + Eigen::Vector3f(20, -7, 1));
  }
  return pts;
}

std::vector<Eigen::Vector3f> rigid(const std::vector<Eigen::Vector3f>& pts, float yaw, const Eigen::Vector3f& t) {
  const Eigen::Matrix3f R = Eigen::AngleAxisf(yaw, Eigen::Vector3f::UnitZ()).toRotationMatrix();
  std::vector<Eigen::Vector3f> out;
  for (const auto& p : pts) out.push_back(R * p + t);
  return out;
}

TEST(Preprocess, GridIsInvariantToRotationAboutZAndTranslation) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  for (int trial = 0; trial < 50; ++trial) {
    const auto pts = random_segment(rng, {1.f + 6 * u(rng), 1.f + 4 * u(rng), 0.5f + 3 * u(rng)});
    kernels::SegmentGrid a, b;
    preprocess_segment(pts, &a);
    preprocess_segment(rigid(pts, static_cast<float>(2 * M_PI) * u(rng), {30 * u(rng), -30 * u(rng), 0.f}), &b);
    int differ = 0;
    for (int i = 0; i < kernels::kGridVoxels; ++i) differ += a.occupancy[i] != b.occupancy[i];
    // Points exactly on a voxel boundary may fall either way after rotation.
    EXPECT_LE(differ, std::max(2, a.occupied / 50)) << "trial " << trial;
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(a.scale[k], b.scale[k], 1e-3f);
  }
}

TEST(Preprocess, MostPointsLieInTheLowerHalfAlongY) {
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  for (int trial = 0; trial < 50; ++trial) {
    const auto pts = rigid(random_segment(rng, {3.f, 2.f, 1.f}), static_cast<float>(2 * M_PI) * u(rng), Eigen::Vector3f::Zero());
    kernels::SegmentGrid g;
    const Alignment al = preprocess_segment(pts, &g);
    const Eigen::Matrix3f R = Eigen::AngleAxisf(al.angle, Eigen::Vector3f::UnitZ()).toRotationMatrix();
    float lo = INFINITY, hi = -INFINITY;
    for (const auto& p : pts) { lo = std::min(lo, (R * p).y()); hi = std::max(hi, (R * p).y()); }
    size_t below = 0;
    for (const auto& p : pts) below += (R * p).y() < 0.5f * (lo + hi);
    EXPECT_GE(2 * below, pts.size());
    EXPECT_GE(al.scale.x(), al.scale.y() * 0.99f) << "the major axis lies along x";
  }
}

TEST(Preprocess, FitScalingKeepsAMinimumVoxelSide) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::vector<Eigen::Vector3f> cube, bar;
  for (int i = 0; i < 3000; ++i) {
    cube.emplace_back(u(rng), 0.6f * u(rng), u(rng));  // major axis x: no rotation
    bar.emplace_back(6.4f * u(rng), 0.5f * u(rng), 0.5f * u(rng));
  }
  kernels::SegmentGrid g;
  const Alignment a = preprocess_segment(cube, &g);
  // A 1 m box stays at the minimum box: voxels of 3.2/31 m in x, y and 1.6/15 m in z.
  EXPECT_TRUE(a.fit.isApprox(Eigen::Vector3f(3.2f, 3.2f, 1.6f), 1e-5f)) << a.fit.transpose();
  int xs = 0, zs = 0;
  for (int x = 0; x < kGridX; ++x)
    for (int y = 0; y < kGridY; ++y)
      for (int z = 0; z < kGridZ; ++z)
        if (g.occupancy[kernels::grid_index(x, y, z)]) { xs = std::max(xs, x); zs = std::max(zs, z); }
  int x0 = kGridX, z0 = kGridZ;
  for (int x = 0; x < kGridX; ++x)
    for (int y = 0; y < kGridY; ++y)
      for (int z = 0; z < kGridZ; ++z)
        if (g.occupancy[kernels::grid_index(x, y, z)]) { x0 = std::min(x0, x); z0 = std::min(z0, z); }
  // 1 m at 3.2/31 m per voxel spans 9.7 voxels, so 10 or 11 cells; in z 1.6/15 m: 9.4, 10 or 11 cells.
  EXPECT_GE(xs - x0 + 1, 10);
  EXPECT_LE(xs - x0 + 1, 11);
  EXPECT_GE(zs - z0 + 1, 10);
  EXPECT_LE(zs - z0 + 1, 11);
  const Alignment b = preprocess_segment(bar, &g);
  EXPECT_NEAR(b.fit.x(), 6.4f, 0.01f);  // long objects fill the grid: 6.4/31 m per voxel along x
  EXPECT_NEAR(b.fit.y(), 3.2f, 1e-5f);
}

TEST(Preprocess, CentredOnTheGridAndMappableBack) {
  std::mt19937 rng(4);
  const auto pts = random_segment(rng, {4.f, 3.f, 2.f});
  kernels::SegmentGrid g;
  const Alignment a = preprocess_segment(pts, &g);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  int n = 0;
  for (int x = 0; x < kGridX; ++x)
    for (int y = 0; y < kGridY; ++y)
      for (int z = 0; z < kGridZ; ++z)
        if (g.occupancy[kernels::grid_index(x, y, z)]) { mean += Eigen::Vector3d(x, y, z); ++n; }
  ASSERT_EQ(n, g.occupied);
  mean /= n;
  EXPECT_NEAR(mean.x(), 15.5, 2.0);
  EXPECT_NEAR(mean.y(), 15.5, 2.0);
  EXPECT_NEAR(mean.z(), 7.5, 2.0);
  // Every occupied voxel maps back to within a voxel of some input point.
  const float voxel_diag = (a.fit.cwiseQuotient(Eigen::Vector3f(31, 31, 15))).norm();
  for (int x = 0; x < kGridX; ++x)
    for (int y = 0; y < kGridY; ++y)
      for (int z = 0; z < kGridZ; ++z) {
        if (!g.occupancy[kernels::grid_index(x, y, z)]) continue;
        const Eigen::Vector3f w = voxel_to_world(a, x, y, z);
        float best = INFINITY;
        for (const auto& p : pts) best = std::min(best, (p - w).norm());
        ASSERT_LE(best, voxel_diag) << x << " " << y << " " << z;
      }
}

TEST(EigenFeatures, LinePlaneAndVolumeAreRecognised) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  std::vector<Eigen::Vector3f> line, plane, ball;
  for (int i = 0; i < 2000; ++i) {
    line.emplace_back(5 * u(rng), 0.01f * u(rng), 0.01f * u(rng));
    plane.emplace_back(3 * u(rng), 3 * u(rng), 0.01f * u(rng));
    ball.emplace_back(u(rng), u(rng), u(rng));
  }
  const auto l = eigen_features(line), p = eigen_features(plane), b = eigen_features(ball);
  EXPECT_GT(l[0], 0.99f);  // linearity
  EXPECT_GT(p[1], 0.95f);  // planarity
  EXPECT_GT(b[2], 0.8f);   // scattering
  EXPECT_NEAR(b[5], std::log(3.f), 0.01f);  // eigenentropy of an isotropic cloud
  EXPECT_LT(l[5], 0.1f);
}

TEST(EigenFeatures, BoundedAndInvariantToRigidMotion) {
  std::mt19937 rng(6);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  for (int trial = 0; trial < 100; ++trial) {
    const auto pts = random_segment(rng, {0.2f + 5 * u(rng), 0.2f + 5 * u(rng), 0.2f + 3 * u(rng)});
    const auto f = eigen_features(pts);
    for (int k = 0; k < kEigenFeatureCount; ++k) {
      EXPECT_GE(f[k], -1e-6f);
      EXPECT_LE(f[k], k == 5 ? std::log(3.f) + 1e-5f : 1.f + 1e-6f);
    }
    const auto g = eigen_features(rigid(pts, 6.f * u(rng), {10, 20, 3}));
    for (int k = 0; k < kEigenFeatureCount; ++k) EXPECT_NEAR(f[k], g[k], 2e-3f);
  }
}

}  // namespace
}  // namespace segmap
