// The closures' ICP refinement (core/recognition/refine): it recovers a known
// offset on random segment-like clouds, and its cube search finds exactly the
// correspondences of a plain search of the 27 cubes (a straightforward hash of
// cubes, below), so its transforms are the same to the last bit.
#include <random>
#include <unordered_map>

#include "core/recognition/refine.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {

// The refinement as its definition reads: every target point in the 27 cubes
// of the correspondence distance around the source point, the first nearest wins.
IcpResult plain_icp(const std::vector<Eigen::Vector3f>& source, const std::vector<Eigen::Vector3f>& target,
                    const Eigen::Isometry3d& initial, double max_distance, int iterations) {
  IcpResult r;
  r.transform = initial;
  if (source.size() < 10 || target.size() < 10) return r;
  auto key = [](int x, int y, int z) {
    return (static_cast<uint64_t>(static_cast<uint32_t>(x) & 0x1FFFFF) << 42) |
           (static_cast<uint64_t>(static_cast<uint32_t>(y) & 0x1FFFFF) << 21) | (static_cast<uint32_t>(z) & 0x1FFFFF);
  };
  auto cube = [&](const Eigen::Vector3d& p) -> Eigen::Vector3i { return (p / max_distance).array().floor().cast<int>(); };
  std::unordered_map<uint64_t, std::vector<int>> cells;
  for (int i = 0; i < static_cast<int>(target.size()); ++i) {
    const Eigen::Vector3i c = cube(target[static_cast<size_t>(i)].cast<double>());
    cells[key(c.x(), c.y(), c.z())].push_back(i);
  }
  size_t inliers = 0;
  for (int it = 0; it < iterations; ++it) {
    Eigen::Matrix3Xd a(3, source.size()), b(3, source.size());
    inliers = 0;
    for (const auto& s : source) {
      const Eigen::Vector3d p = r.transform * s.cast<double>();
      const Eigen::Vector3i c = cube(p);
      double best = max_distance * max_distance;
      int best_i = -1;
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) {
            auto cell = cells.find(key(c.x() + dx, c.y() + dy, c.z() + dz));
            if (cell == cells.end()) continue;
            for (int i : cell->second) {
              const double d = (target[static_cast<size_t>(i)].cast<double>() - p).squaredNorm();
              if (d < best) best = d, best_i = i;
            }
          }
      if (best_i < 0) continue;
      a.col(static_cast<Eigen::Index>(inliers)) = s.cast<double>();
      b.col(static_cast<Eigen::Index>(inliers)) = target[static_cast<size_t>(best_i)].cast<double>();
      ++inliers;
    }
    if (inliers < 10) return r;
    Eigen::Isometry3d next = Eigen::Isometry3d::Identity();
    next.matrix() = Eigen::umeyama(a.leftCols(static_cast<Eigen::Index>(inliers)), b.leftCols(static_cast<Eigen::Index>(inliers)), false);
    const double step = (next.translation() - r.transform.translation()).norm() +
                        Eigen::AngleAxisd(next.linear() * r.transform.linear().transpose()).angle() * 10.0;
    r.transform = next;
    if (step < 1e-4) {
      r.converged = true;
      break;
    }
  }
  r.inlier_fraction = static_cast<double>(inliers) / static_cast<double>(source.size());
  return r;
}

// A few segments: boxes and poles of surface points, somewhere in a 100 m square
// (negative coordinates too), some on a voxel lattice so that points tie.
std::vector<Eigen::Vector3f> segments(std::mt19937& rng, int count) {
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::vector<Eigen::Vector3f> pts;
  for (int k = 0; k < count; ++k) {
    const Eigen::Vector3f at(100 * u(rng) - 50, 100 * u(rng) - 50, 3 * u(rng) - 1);
    const Eigen::Vector3f size(0.3f + 4 * u(rng), 0.3f + 4 * u(rng), 0.5f + 3 * u(rng));
    const bool lattice = rng() % 3 == 0;
    const int n = 50 + static_cast<int>(rng() % 250);
    for (int i = 0; i < n; ++i) {
      Eigen::Vector3f p(u(rng), u(rng), u(rng));
      p[static_cast<int>(rng() % 3)] = static_cast<float>(rng() % 2);  // on a face
      p = at + p.cwiseProduct(size);
      if (lattice) p = (p / 0.1f).array().round().matrix() * 0.1f;
      pts.push_back(p);
    }
  }
  return pts;
}

Eigen::Isometry3d small_motion(std::mt19937& rng, double metres, double radians) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(radians * n(rng), Eigen::Vector3d(0.1 * n(rng), 0.1 * n(rng), 1).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(n(rng), n(rng), 0.3 * n(rng)) * metres;
  return T;
}

TEST(Refine, CubeSearchGivesThePlainSearchsTransformsBitForBit) {
  size_t converged = 0;
  for (int seed = 0; seed < 60; ++seed) {
    std::mt19937 rng(seed);
    const auto target = segments(rng, 1 + seed % 8);
    std::vector<Eigen::Vector3f> source;
    const Eigen::Isometry3d truth = small_motion(rng, 0.2, 0.02);
    std::normal_distribution<float> noise(0, 0.02f);
    for (const auto& p : target)
      if (rng() % 2) source.push_back((truth.inverse().cast<float>() * p) + Eigen::Vector3f(noise(rng), noise(rng), noise(rng)));
    const Eigen::Isometry3d start = small_motion(rng, 0.05, 0.005);
    for (double max_distance : {0.3, 0.7}) {
      const IcpResult want = plain_icp(source, target, start, max_distance, 30);
      const IcpResult got = refine_icp(source, target, start, max_distance, 30);
      ASSERT_TRUE(got.transform.matrix() == want.transform.matrix()) << "seed " << seed << "\n" << got.transform.matrix()
                                                                     << "\n" << want.transform.matrix();
      EXPECT_EQ(got.inlier_fraction, want.inlier_fraction) << seed;
      EXPECT_EQ(got.converged, want.converged) << seed;
      converged += got.converged;
    }
  }
  EXPECT_GT(converged, 60u) << "most runs converge: the comparison covers whole refinements";
}

// Point-to-point ICP can slide along a flat box's faces, so a few of the random
// layouts may stop short; nearly all land on the truth.
TEST(Refine, RecoversAKnownOffsetOnSegmentClouds) {
  int recovered = 0;
  for (int seed = 0; seed < 30; ++seed) {
    std::mt19937 rng(100 + seed);
    const auto target = segments(rng, 4);
    const Eigen::Isometry3d truth = small_motion(rng, 0.1, 0.01);
    std::vector<Eigen::Vector3f> source;
    for (const auto& p : target) source.push_back(truth.inverse().cast<float>() * p);
    const IcpResult r = refine_icp(source, target, Eigen::Isometry3d::Identity(), 0.3, 30);
    recovered += r.converged && r.inlier_fraction > 0.95 && (r.transform.translation() - truth.translation()).norm() < 0.01 &&
                 Eigen::AngleAxisd(r.transform.linear() * truth.linear().transpose()).angle() < 1e-3;
  }
  EXPECT_GE(recovered, 27);
  // Too few points on either side: the initial transform back, no inliers.
  std::vector<Eigen::Vector3f> few(9, Eigen::Vector3f::Zero()), many(100, Eigen::Vector3f::Ones());
  const Eigen::Isometry3d start(Eigen::Translation3d(1, 2, 3));
  EXPECT_TRUE(refine_icp(few, many, start, 0.3, 30).transform.isApprox(start));
  EXPECT_EQ(refine_icp(many, few, start, 0.3, 30).inlier_fraction, 0.0);
}

}  // namespace
}  // namespace segmap
