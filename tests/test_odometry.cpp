// ICP odometry: on simulated sequences (exact ground truth) the KITTI drift
// metric within the goal; on the real scans smooth forward motion that
// independent estimates agree on, a sharper map than without it; bad scans
// skipped without corrupting the pose.
#include <Eigen/Eigenvalues>
#include <map>

#include "core/io/kitti.hpp"
#include "core/io/scan_source.hpp"
#include "core/odometry/drift.hpp"
#include "core/odometry/icp_odometry.hpp"
#include "test_support.hpp"
#include "sim_dataset.hpp"

namespace segmap {
namespace {

std::vector<PointCloud> real_scans() {
  auto scans = io::load_scans({test::shared_path("data/mulls_demo_16scans/demo_data/pcd")});
  EXPECT_TRUE(scans.ok()) << scans.error();
  return scans.ok() ? std::move(*scans) : std::vector<PointCloud>{};
}

// The goal, on the KITTI metric: <= 1 % and <= 0.005 deg/m over 100 m.
// Also a regression test: the constant-velocity prediction amplified rounding
// in the rotation ~2.4x per scan; after 60 scans the "rotation" scaled points
// by 4 %, registration slid onto the last scan (75 % drift) and saved maps
// were refused on load.
void expect_sim_drift_within_goal(const io::KittiSequence& seq, const std::string& what) {
  IcpOdometry icp{IcpOdometryParams{}};
  std::vector<Eigen::Isometry3d> est;
  double worst = 0;
  for (const auto& file : seq.scan_files) {
    const Eigen::Isometry3d T = icp.register_frame(*io::read_kitti_bin(file)).pose;
    const Eigen::Matrix3d R = T.linear();
    worst = std::max(worst, (R.transpose() * R - Eigen::Matrix3d::Identity()).norm());
    est.push_back(T);
  }
  const RelativeDrift d = relative_drift(seq.poses, est, 100.0);
  std::printf("[measured] ICP on %s: %.3f %% and %.5f deg/m over 100 m (%zu segments), %zu skipped\n", what.c_str(),
              d.translation * 100, d.rotation_deg_per_m, d.segments, icp.skipped());
  EXPECT_LT(worst, 1e-9) << "|R^T R - I| grew over the sequence";
  EXPECT_GE(d.segments, 5u);
  EXPECT_LE(d.translation, 0.01) << what;
  EXPECT_LE(d.rotation_deg_per_m, 0.005) << what;
  EXPECT_EQ(icp.skipped(), 0u);
}

TEST(IcpOdometry, SimulatedLoopDriftsLessThanOnePercent) {
  // The first half of loop:600 (240 m, two corners): robot 0 of the world
  // that the replay and daemon tests share, rendered once per ctest run.
  const auto dirs = test::simulate_robots(sim::loop_route(600), 7, 2, "icp_loop", 0, 0, test::Render::kShared);
  auto seq = io::open_kitti_sequence(dirs.empty() ? std::string() : dirs[0]);
  ASSERT_TRUE(seq.ok()) << seq.error();
  expect_sim_drift_within_goal(*seq, "loop:600 seed 7, frames 0:300");
}

TEST(IcpOdometry, SimulatedKittiRouteDriftsLessThanOnePercent) {
  SEGMAP_REQUIRE_SHARED("data/kitti00_gt_poses/KITTI_00_gt.txt");
  auto route = sim::load_route(test::shared_path("data/kitti00_gt_poses/KITTI_00_gt.txt"));
  ASSERT_TRUE(route.ok()) << route.error();
  // The first 300 of the 500 scans robot 0 of the KITTI replay test drives
  // (seed 7, rendered once per ctest run; ICP reads only scans and truth).
  const auto dirs = test::kitti_revisit_robots(*route, 0);
  ASSERT_EQ(dirs.size(), 1u);
  auto seq = io::open_kitti_sequence(dirs[0]);
  ASSERT_TRUE(seq.ok()) << seq.error();
  ASSERT_GE(seq->scan_files.size(), 300u);
  seq->scan_files.resize(300);
  seq->poses.resize(300);
  expect_sim_drift_within_goal(*seq, "KITTI 00 frames 0:300 seed 7");
}

TEST(IcpOdometry, BadScansAreSkippedAndDoNotCorruptThePose) {
  SEGMAP_REQUIRE_SHARED("data/mulls_demo_16scans/demo_data/pcd");
  const auto scans = real_scans();
  IcpOdometry clean{IcpOdometryParams{}}, dirty{IcpOdometryParams{}};
  PointCloud empty, nans;
  for (int i = 0; i < 5000; ++i) nans.push_back(NAN, 1.f, 2.f);
  for (size_t i = 0; i < scans.size(); ++i) {
    clean.register_frame(scans[i]);
    if (i == 6) {  // two bad frames arrive between scans 6 and 7
      EXPECT_FALSE(dirty.register_frame(empty).registered);
      EXPECT_FALSE(dirty.register_frame(nans).registered);
      EXPECT_THAT(dirty.register_frame(nans).skipped_because, ::testing::HasSubstr("returns in range"));
    }
    dirty.register_frame(scans[i]);
  }
  EXPECT_EQ(dirty.skipped(), 3u);
  EXPECT_EQ(clean.skipped(), 0u);
  // After the gap the robot is found where the clean run has it.
  const auto& a = clean.poses().back();
  const auto& b = dirty.poses().back();
  for (const auto& p : dirty.poses()) EXPECT_TRUE(p.matrix().allFinite());
  EXPECT_LT((a.translation() - b.translation()).norm(), 0.1);
  IcpOdometryParams bad;
  bad.min_range_m = 200;
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_THAT(why, ::testing::HasSubstr("max_range_m"));
}

// Mean distance of points to the plane of their neighbours in the other scans.
double point_to_plane(const std::vector<std::vector<Eigen::Vector3f>>& scans) {
  std::map<std::array<int, 3>, std::vector<std::pair<int, Eigen::Vector3f>>> cells;
  const float cell = 0.5f;
  auto key = [&](const Eigen::Vector3f& p) {
    return std::array<int, 3>{int(std::floor(p.x() / cell)), int(std::floor(p.y() / cell)), int(std::floor(p.z() / cell))};
  };
  for (int s = 0; s < int(scans.size()); ++s)
    for (const auto& p : scans[s]) cells[key(p)].push_back({s, p});
  double sum = 0;
  size_t n = 0;
  for (int s = 0; s < int(scans.size()); s += 3)
    for (size_t i = 0; i < scans[s].size(); i += 50) {
      const Eigen::Vector3f& p = scans[s][i];
      std::vector<Eigen::Vector3f> nb;
      const auto k = key(p);
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) {
            auto it = cells.find({k[0] + dx, k[1] + dy, k[2] + dz});
            if (it == cells.end()) continue;
            for (const auto& [t, q] : it->second)
              if (t != s && (q - p).norm() < 0.5f) nb.push_back(q);
          }
      if (nb.size() < 10) continue;
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (const auto& q : nb) mean += q.cast<double>();
      mean /= double(nb.size());
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      for (const auto& q : nb) cov += (q.cast<double>() - mean) * (q.cast<double>() - mean).transpose();
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
      const Eigen::Vector3d normal = es.eigenvectors().col(0);
      sum += std::abs(normal.dot(p.cast<double>() - mean));
      ++n;
    }
  return n ? sum / double(n) : 1e9;
}

TEST(IcpOdometry, RealScansMoveSmoothlyForwardAndBuildASharpMap) {
  SEGMAP_REQUIRE_SHARED("data/mulls_demo_16scans/demo_data/pcd");
  const auto scans = real_scans();
  IcpOdometry icp{IcpOdometryParams{}};
  for (const auto& s : scans) icp.register_frame(s);
  const auto& poses = icp.poses();
  ASSERT_EQ(poses.size(), 16u);
  EXPECT_EQ(icp.skipped(), 0u);
  std::vector<double> steps;
  for (size_t i = 1; i < poses.size(); ++i) {
    const Eigen::Isometry3d d = poses[i - 1].inverse() * poses[i];
    steps.push_back(d.translation().norm());
    EXPECT_GT(d.translation().x(), 0.15) << "scan " << i << " should move forward";
    EXPECT_LT(std::abs(d.translation().y()), 0.05);
    EXPECT_LT(Eigen::AngleAxisd(d.linear()).angle(), 0.02);
  }
  for (size_t i = 1; i < steps.size(); ++i) EXPECT_NEAR(steps[i], steps[i - 1], 0.05) << "scan " << i + 1;
  double mean_step = 0;
  for (double s : steps) mean_step += s / double(steps.size());
  // The motion is not known for these scans (SOURCE.md guesses ~4 m in all
  // from a rough alignment; we measure ~0.78 m per scan, 11.7 m). Independent
  // estimates must agree: every second and every third scan alone.
  for (int stride : {2, 3}) {
    IcpOdometry sparse{IcpOdometryParams{}};
    for (size_t i = 0; i < 16; i += stride) sparse.register_frame(scans[i]);
    const size_t last = (15 / stride) * stride;
    const double gap = (sparse.poses().back().translation() - poses[last].translation()).norm();
    std::printf("[measured] every %d scans: scan %zu at %.3f m, %.3f m from the full estimate\n", stride, last,
                sparse.poses().back().translation().norm(), gap);
    EXPECT_LT(gap, 0.1);
  }
  // Sharpness: the scans put together with the estimated poses, against the
  // same scans left where the sensor saw them (no motion compensation).
  std::vector<std::vector<Eigen::Vector3f>> placed(16), unplaced(16);
  for (size_t s = 0; s < 16; ++s)
    for (size_t i = 0; i < scans[s].size(); i += 4) {
      const Eigen::Vector3f p = scans[s].point(i);
      if (!p.allFinite() || p.norm() > 40.f) continue;
      unplaced[s].push_back(p);
      placed[s].push_back((poses[s] * p.cast<double>()).cast<float>());
    }
  const double sharp = point_to_plane(placed), blurred = point_to_plane(unplaced);
  std::printf("[measured] real scans: %.3f m per scan, point-to-plane residual %.4f m (without the poses %.4f m)\n",
              mean_step, sharp, blurred);
  EXPECT_LT(sharp, 0.05);
  EXPECT_LT(sharp, 0.7 * blurred);
}

}  // namespace
}  // namespace segmap
