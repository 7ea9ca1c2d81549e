// The localization step (core/pipeline/localizer) on synthetic batches with
// exact ground truth: segments scattered over a street, described by random
// descriptors, seen by a second robot from its own frame. Properties over
// many random worlds: the transform found is the true one, vehicles and the
// rate limit hold localizations back, a localization-only localizer leaves the
// map as it was, and scrambled geometry never localizes.
#include <random>

#include "core/pipeline/localizer.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {

constexpr int kSegments = 60;  // above matching.min_map_segments (50)

struct World {
  std::vector<Eigen::Vector3f> centroids;            // world frame
  std::vector<std::vector<float>> descriptors;
  std::vector<std::vector<Eigen::Vector3f>> shapes;  // points about the centroid
};

World random_world(std::mt19937& rng) {
  std::uniform_real_distribution<float> u(-1, 1);
  std::normal_distribution<float> n(0, 1);
  World w;
  while (static_cast<int>(w.centroids.size()) < kSegments) {
    const Eigen::Vector3f c(40 * u(rng), 40 * u(rng), 1 + u(rng));
    bool apart = true;  // farther than matching.duplicate_distance_m from every other
    for (const auto& o : w.centroids) apart &= (o - c).norm() > 3.f;
    if (!apart) continue;
    w.centroids.push_back(c);
    std::vector<float> d(16);
    for (float& x : d) x = n(rng);
    w.descriptors.push_back(d);
    std::vector<Eigen::Vector3f> shape;
    const Eigen::Vector3f extent(0.3f + std::abs(u(rng)), 0.3f + std::abs(u(rng)), 0.5f + std::abs(u(rng)));
    for (int k = 0; k < 120; ++k) shape.push_back(Eigen::Vector3f(u(rng), u(rng), u(rng)).cwiseProduct(extent));
    w.shapes.push_back(shape);
  }
  return w;
}

// One scan of `robot` whose odometry frame is `world_T_odometry`: every
// segment of the world, its descriptor with a little noise.
SegmentBatch observe(const World& w, int robot, double time, const Eigen::Isometry3d& world_T_odometry,
                     std::mt19937& rng, int semantic = 0) {
  std::normal_distribution<float> noise(0, 0.05f);
  SegmentBatch b;
  b.robot = robot;
  b.time = time;
  b.odometry = Eigen::Isometry3d::Identity();  // the robot stands at its odometry origin
  const Eigen::Isometry3f to_odometry = world_T_odometry.inverse().cast<float>();
  for (int i = 0; i < kSegments; ++i) {
    SegmentObservation o;
    o.id = (static_cast<SegmentId>(robot) << 40) + 1 + i;
    o.centroid = to_odometry * w.centroids[static_cast<size_t>(i)];
    o.descriptor = w.descriptors[static_cast<size_t>(i)];
    for (float& x : o.descriptor) x += noise(rng);
    o.semantic = semantic;
    o.points = w.shapes[static_cast<size_t>(i)].size();
    for (const auto& p : w.shapes[static_cast<size_t>(i)]) o.sample.push_back(to_odometry * (w.centroids[static_cast<size_t>(i)] + p));
    b.described.push_back(std::move(o));
  }
  return b;
}

Eigen::Isometry3d random_pose(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(M_PI * u(rng), Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(10 * u(rng), 10 * u(rng), 0.2 * u(rng));
  return T;
}

TEST(Localizer, ASecondRobotLocalizesWithTheTrueTransform) {
  std::mt19937 rng(1);
  for (int trial = 0; trial < 10; ++trial) {
    const World w = random_world(rng);
    const Eigen::Isometry3d world_T_1 = random_pose(rng);  // robot 1's odometry frame in robot 0's
    Localizer loc{LocalizerParams{}};
    EXPECT_TRUE(loc.process(observe(w, 0, 0.0, Eigen::Isometry3d::Identity(), rng)).empty());
    EXPECT_EQ(loc.map().size(), static_cast<size_t>(kSegments));
    const auto& found = loc.process(observe(w, 1, 1.0, world_T_1, rng));
    ASSERT_EQ(found.size(), 1u) << "trial " << trial;
    const Localization& l = found[0];
    EXPECT_EQ(l.source_robot, 1);
    EXPECT_EQ(l.target_robot, 0);
    EXPECT_GE(l.pairs, static_cast<size_t>(LocalizerParams{}.recognition.min_cluster_size));
    const PoseError e = pose_error(l.transform, world_T_1);
    EXPECT_LT(e.translation_m, 0.05) << "trial " << trial;
    EXPECT_LT(e.rotation_deg, 0.2) << "trial " << trial;
    EXPECT_TRUE(loc.graph().linked(0, 1));
    // A localizing scan's segments do not join the map (they duplicate what they matched).
    EXPECT_EQ(loc.map().size(), static_cast<size_t>(kSegments));
    EXPECT_EQ(loc.counts().localizations, 1u);
  }
}

TEST(Localizer, VehiclesAndTheRateLimitHoldLocalizationsBack) {
  std::mt19937 rng(2);
  for (int trial = 0; trial < 5; ++trial) {
    const World w = random_world(rng);
    const Eigen::Isometry3d world_T_1 = random_pose(rng);
    LocalizerParams p;
    Localizer loc{p};
    loc.process(observe(w, 0, 0.0, Eigen::Isometry3d::Identity(), rng));
    // Everything robot 1 sees is called a vehicle: nothing is matched.
    EXPECT_TRUE(loc.process(observe(w, 1, 1.0, world_T_1, rng, kSemanticVehicle)).empty());
    EXPECT_EQ(loc.counts().views_vehicles, static_cast<uint64_t>(kSegments));
    // Then seen as what it is: one localization, then none until the rate limit has passed.
    size_t found = 0;
    for (int k = 0; k < 10; ++k) {
      const double t = 2.0 + 0.1 * k;  // 1 s of scans at 10 Hz
      found += loc.process(observe(w, 1, t, world_T_1, rng)).size();
    }
    EXPECT_EQ(found, 2u) << "trial " << trial << ": 1 s at one localization per " << p.min_time_between_localizations_s << " s";
    EXPECT_EQ(loc.counts().rate_limited + loc.counts().localizations, loc.counts().recognitions);
    EXPECT_GE(loc.counts().rate_limited, 1u);
  }
}

TEST(Localizer, LocalizationOnlyLeavesTheMapAsItWas) {
  std::mt19937 rng(3);
  const World w = random_world(rng);
  LocalizerParams p;
  p.localization_only = true;
  Localizer loc{p};
  // A localization-only localizer starts from a loaded map: build one first.
  Localizer builder{LocalizerParams{}};
  builder.process(observe(w, 0, 0.0, Eigen::Isometry3d::Identity(), rng));
  ASSERT_TRUE(loc.deserialize(builder.serialize(), "built map").ok());
  const size_t before = loc.map().size();
  const Eigen::Isometry3d world_T_1 = random_pose(rng);
  const auto& found = loc.process(observe(w, 1, 1.0, world_T_1, rng));
  ASSERT_EQ(found.size(), 1u);
  EXPECT_LT(pose_error(found[0].transform, world_T_1).translation_m, 0.05);
  EXPECT_EQ(loc.map().size(), before);
  EXPECT_TRUE(loc.graph().closures().empty());
}

TEST(Localizer, ScrambledGeometryNeverLocalizes) {
  std::mt19937 rng(4);
  for (int trial = 0; trial < 10; ++trial) {
    const World w = random_world(rng);
    Localizer loc{LocalizerParams{}};
    loc.process(observe(w, 0, 0.0, Eigen::Isometry3d::Identity(), rng));
    // The same descriptors at other places: every match is a descriptor match,
    // no seven of them agree on where they are.
    World scrambled = random_world(rng);
    scrambled.descriptors = w.descriptors;
    EXPECT_TRUE(loc.process(observe(scrambled, 1, 1.0, random_pose(rng), rng)).empty()) << "trial " << trial;
    EXPECT_GT(loc.counts().candidates, 0u);
    EXPECT_EQ(loc.counts().recognitions, 0u) << "trial " << trial;
  }
}

}  // namespace
}  // namespace segmap
