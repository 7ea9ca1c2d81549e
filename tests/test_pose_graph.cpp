// The pose graph (core/backend): robots linked by closures, drift pulled
// back, and the reduced solve (backend.keyframe_stride) against the full one
// on many random drifting loops.
#include <random>

#include "core/backend/pose_graph.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {

TEST(PoseGraph, ClosuresLinkRobotsAndPullDriftBack) {
  // Two robots on one straight line; robot 1 starts 50 m ahead in its own frame.
  // Their odometry over-reports distance by 2 %; exact closures pull it back.
  std::vector<Eigen::Isometry3d> truth[2];
  BackendParams bp;
  PoseGraph g(bp);
  for (int r = 0; r < 2; ++r)
    for (int i = 0; i <= 100; ++i) {
      Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
      t.translation() = Eigen::Vector3d(50.0 * r + i, 0, 0);
      truth[r].push_back(t);
      Eigen::Isometry3d odo = Eigen::Isometry3d::Identity();
      odo.translation() = Eigen::Vector3d(1.02 * i, 0, 0);
      g.add_keyframe(r, i, odo);
    }
  EXPECT_FALSE(g.linked(0, 1));
  EXPECT_FALSE(g.add_closure({{0, 500}, {1, 0}, Eigen::Isometry3d::Identity()}));
  for (int i = 50; i <= 100; i += 10) {
    const NodeId a{0, static_cast<size_t>(i)}, b{1, static_cast<size_t>(i - 50)};
    ASSERT_TRUE(g.add_closure({a, b, truth[0][i].inverse() * truth[1][i - 50]}));
  }
  EXPECT_TRUE(g.linked(0, 1));
  const double before = (g.pose({0, 100}).translation() - Eigen::Vector3d(100, 0, 0)).norm();
  g.optimise();
  // Robot 1 now sits in robot 0's frame, and where they met the poses agree.
  for (int i = 50; i <= 100; i += 10)
    EXPECT_LT((g.pose({0, static_cast<size_t>(i)}).translation() - g.pose({1, static_cast<size_t>(i - 50)}).translation()).norm(),
              0.2);
  EXPECT_NEAR(g.pose({1, 0}).translation().x(), 50.0, 1.5);
  EXPECT_GT(before, 1.5);
}

Eigen::Isometry3d pose_at(double x, double y, double yaw) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, 0);
  return T;
}

// A robot driving a random loop twice at 10 Hz (scale and heading drift in
// its odometry), with exact closures where the second lap passes the first:
// the full graph of every keyframe, and the same graph solved on a stride.
struct Loop {
  std::vector<Eigen::Isometry3d> truth;
  PoseGraph graph;
};

Loop random_loop(uint32_t seed, const BackendParams& bp) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  const double radius = 40 + 60 * u(rng), wobble = 5 * u(rng), scale_err = 0.01 + 0.02 * u(rng),
               yaw_err = (u(rng) - 0.5) * 2e-4;
  const int per_lap = 300 + static_cast<int>(200 * u(rng));
  Loop loop{{}, PoseGraph(bp)};
  Eigen::Isometry3d odo = Eigen::Isometry3d::Identity();
  for (int i = 0; i < 2 * per_lap; ++i) {
    // Odometry starts at the truth and drifts from there.
    const double a = 2 * M_PI * i / per_lap;
    const double r = radius + wobble * std::sin(3 * a);
    loop.truth.push_back(pose_at(r * std::cos(a), r * std::sin(a), a + M_PI / 2));
    if (i == 0) odo = loop.truth[0];
    if (i > 0) {
      Eigen::Isometry3d step = loop.truth[i - 1].inverse() * loop.truth[i];
      step.translation() *= 1 + scale_err;
      step.linear() = step.linear() * Eigen::AngleAxisd(yaw_err * i / per_lap, Eigen::Vector3d::UnitZ()).toRotationMatrix();
      odo = odo * step;
    }
    loop.graph.add_keyframe(0, 0.1 * i, odo);
  }
  // Closures every 25 keyframes of the second lap, to the first lap's same place.
  for (int i = per_lap + 10; i < 2 * per_lap; i += 25) {
    const size_t a = static_cast<size_t>(i - per_lap), b = static_cast<size_t>(i);
    EXPECT_TRUE(loop.graph.add_closure({{0, a}, {0, b}, loop.truth[a].inverse() * loop.truth[b]}));
  }
  return loop;
}

// How far the second lap lies from the first where they overlap, against the
// truth (m, RMS): what the closures correct; the laps' common drift against
// the world they cannot see.
double lap_error(const PoseGraph& g, const std::vector<Eigen::Isometry3d>& truth) {
  const size_t lap = truth.size() / 2;
  double s = 0;
  for (size_t i = lap; i < truth.size(); ++i) {
    const Eigen::Vector3d est = (g.pose({0, i - lap}).inverse() * g.pose({0, i})).translation();
    const Eigen::Vector3d real = (truth[i - lap].inverse() * truth[i]).translation();
    s += (est - real).squaredNorm();
  }
  return std::sqrt(s / static_cast<double>(lap));
}

TEST(PoseGraph, StridedSolveKeepsTheFullSolutionOnRandomLoops) {
  for (uint32_t seed = 1; seed <= 8; ++seed) {
    BackendParams every;
    every.keyframe_stride = 1;
    Loop full = random_loop(seed, every);
    const double odometry = lap_error(full.graph, full.truth);
    full.graph.optimise();
    const double e_full = lap_error(full.graph, full.truth);
    EXPECT_LT(e_full, 0.5 * odometry) << "loop " << seed;
    for (int stride : {5, 10, 25}) {  // 10: the default
      BackendParams bp;
      bp.keyframe_stride = stride;
      Loop strided = random_loop(seed, bp);  // the same keyframes and closures
      strided.graph.optimise();
      const double e = lap_error(strided.graph, strided.truth);
      std::printf("[measured] loop %u: odometry %.2f m, every keyframe %.3f m, stride %d %.3f m\n", seed, odometry,
                  e_full, stride, e);
      EXPECT_LT(e, e_full + 0.1) << "loop " << seed << ", stride " << stride;
      // The keyframes between the solved ones follow the odometry: each
      // step of the solution stays close to the odometry's.
      double worst = 0;
      for (size_t i = 1; i < strided.truth.size(); ++i) {
        const Eigen::Isometry3d step = strided.graph.pose({0, i - 1}).inverse() * strided.graph.pose({0, i});
        const Eigen::Isometry3d odo = strided.graph.odometry({0, i - 1}).inverse() * strided.graph.odometry({0, i});
        worst = std::max(worst, (step.translation() - odo.translation()).norm());
      }
      EXPECT_LT(worst, 0.05) << "loop " << seed << ", stride " << stride;
    }
  }
}

}  // namespace
}  // namespace segmap
