// The whole replay on simulated robots with exact ground truth: localizations,
// saved maps, the revisits the truth holds.
#include <cstdio>
#include <fstream>
#include <cstring>
#include <map>
#include <random>
#include <tuple>

#include "segmap/format/envelope.hpp"
#include "core/common/files.hpp"
#include "core/io/kitti.hpp"
#include "core/pipeline/replay.hpp"
#include "segmap/kernels/model.hpp"
#include "test_support.hpp"
#include "sim_dataset.hpp"
#include "tools/sim/simulate.hpp"

namespace segmap {
namespace {

using test::simulate_robots;

// Revisits by ground truth: a robot driving a line at 1 m/s (10 Hz) that
// another drove before, and its own loop, give the windows the rate limit
// allows; a robot that never comes back gives none.
TEST(Revisits, CountTheRateLimitsWindowsOfTrueRevisits) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  for (int trial = 0; trial < 20; ++trial) {
    const double window = 0.5 + 2 * u(rng), radius = 2 + 4 * u(rng);
    const int overlap = 100 + static_cast<int>(400 * u(rng));  // scans robot 1 drives on robot 0's line
    std::vector<std::vector<double>> times(2);
    std::vector<std::vector<Eigen::Vector3d>> pos(2);
    for (int i = 0; i < 600; ++i) {
      times[0].push_back(0.1 * i);
      pos[0].push_back({0.1 * i, 0, 0});
    }
    // Robot 1 starts later, 1000 m away, then drives robot 0's line from x = 0.
    for (int i = 0; i < 300 + overlap; ++i) {
      times[1].push_back(100 + 0.1 * i);
      pos[1].push_back(i < 300 ? Eigen::Vector3d(1000 + 0.1 * i, 500, 0) : Eigen::Vector3d(0.1 * (i - 300), 0.5, 0));
    }
    const auto v = count_revisits(times, pos, 7, radius, 30.0, window);
    ASSERT_EQ(v.size(), 1u) << "trial " << trial;
    EXPECT_EQ(v[0].source_robot, 8);
    EXPECT_EQ(v[0].target_robot, 7);
    // overlap scans = overlap / 10 s, one window per `window` s (± the first and last).
    const double expected = 0.1 * overlap / (std::ceil(window * 10 - 1e-9) / 10);
    EXPECT_NEAR(static_cast<double>(v[0].windows), expected, 1.0) << "trial " << trial;
  }
  // One robot's own loop: a circle of 600 scans (0.52 m apart) driven twice is
  // revisited from the last 3 m of the first lap on (59.5 s) to the end
  // (119.9 s): 61 windows of 1 s.
  std::vector<std::vector<double>> t(1);
  std::vector<std::vector<Eigen::Vector3d>> p(1);
  for (int i = 0; i < 1200; ++i) {
    t[0].push_back(0.1 * i);
    const double a = 2 * M_PI * i / 600;
    p[0].push_back({50 * std::cos(a), 50 * std::sin(a), 0});
  }
  auto v = count_revisits(t, p, 0, 3.0, 30.0, 1.0);
  ASSERT_EQ(v.size(), 1u);
  EXPECT_NEAR(static_cast<double>(v[0].windows), 61.0, 1.0);
  EXPECT_TRUE(count_revisits(t, p, 0, 3.0, 200.0, 1.0).empty());  // a gap longer than the whole drive
  p[0].resize(500);
  t[0].resize(500);
  EXPECT_TRUE(count_revisits(t, p, 0, 3.0, 30.0, 1.0).empty());  // most of one lap: never back
}

void expect_good_replay(const std::vector<std::string>& dirs, const std::string& what) {
  Config config;
  auto result = replay(dirs, config);
  ASSERT_TRUE(result.ok()) << result.error();
  size_t true_count = 0, false_count = 0;
  bool cross = false;
  for (const auto& l : result->localizations) {
    ASSERT_TRUE(l.truth_known);
    (l.is_true ? true_count : false_count)++;
    cross |= l.localization.source_robot != l.localization.target_robot;
  }
  std::printf("[measured] %s: %zu true, %zu false localizations; ATE odometry / optimised:", what.c_str(), true_count,
              false_count);
  for (const auto& r : result->robots) std::printf(" %.2f / %.2f m", r.ate_odometry_m, r.ate_optimised_m);
  std::printf("\n");
  EXPECT_GE(true_count, 1u) << what;
  EXPECT_EQ(false_count, 0u) << what;
  EXPECT_TRUE(cross) << what << ": the robots were never linked";
  // The localizer's breakdown adds up: every view is matched, called a
  // vehicle or came before the map; every recognition localized or was
  // rate-limited; every localization refined or not, counted by its pairs.
  const LocalizerCounts& c = result->counts;
  size_t scans = 0, views = 0;
  for (const auto& r : result->robots) scans += r.scans;
  for (const auto& k : result->costs) views += k.views;
  EXPECT_EQ(c.batches, scans) << what;
  EXPECT_EQ(c.views, views) << what;
  EXPECT_LE(c.views_vehicles + c.views_before_map, c.views) << what;
  EXPECT_EQ(c.localizations, result->localizations.size()) << what;
  EXPECT_EQ(c.recognitions, c.localizations + c.rate_limited) << what;
  EXPECT_EQ(c.refined + c.refinement_refused, c.localizations) << what;
  EXPECT_EQ(c.by_pairs[0] + c.by_pairs[1] + c.by_pairs[2] + c.by_pairs[3] + c.by_pairs[4], c.localizations) << what;
  EXPECT_GE(c.verifications, c.recognitions) << what;
  // The truth's revisits hold every true localization's pair.
  size_t windows = 0, found = 0;
  for (const auto& v : result->revisits) {
    windows += v.windows;
    found += v.true_localizations;
  }
  EXPECT_EQ(found, true_count) << what;
  EXPECT_GT(windows, 0u) << what;
  std::printf("[measured] %s: %llu recognitions, %llu rate-limited, %zu revisit windows\n", what.c_str(),
              static_cast<unsigned long long>(c.recognitions), static_cast<unsigned long long>(c.rate_limited), windows);
  double odo = 0, opt = 0;
  for (const auto& r : result->robots) { odo += r.ate_odometry_m; opt += r.ate_optimised_m; }
  EXPECT_LT(opt, odo) << what;
}

TEST(Replay, TwoRobotsOnTheSameStreetsAreLinkedWithoutFalseLocalizations) {
  // The world the daemon, saved-map and ICP tests share (one render per ctest run).
  const auto dirs = simulate_robots(sim::loop_route(600), 7, 2, "replay_loop_7", 0, 0, test::Render::kShared);
  expect_good_replay(dirs, "loop:600 seed 7");
}

TEST(Replay, RobotsDrivingOppositeWaysFindEachOther) {
  // Out along part of the loop and back: robot 1 drives robot 0's streets the other way.
  const sim::Route loop = sim::loop_route(320);
  sim::Route route;
  route.name = "out-and-back";
  for (size_t i = 0; i < loop.samples.size(); ++i) route.samples.push_back(loop.samples[i]);
  for (size_t i = loop.samples.size(); i-- > 0;) {
    sim::RouteSample s = loop.samples[i];
    s.yaw += M_PI;
    s.time = 0.1 * static_cast<double>(route.samples.size());
    route.samples.push_back(s);
  }
  const auto dirs = simulate_robots(route, 5, 2, "replay_opposite");
  expect_good_replay(dirs, "opposite directions");
}

}  // namespace
}  // namespace segmap

namespace segmap {
namespace {

TEST(Replay, SavedMapLocalizesANewSequenceAndCorruptFilesAreRefused) {
  // The map from the first half of the loop; the second half revisits its start.
  const sim::Route route = sim::loop_route(600);
  sim::WorldParams wp;
  wp.seed = 3;
  auto world = sim::generate_world(route, wp);
  ASSERT_TRUE(world.ok());
  const auto dir = test::temp_dir("replay_map");
  for (auto [name, a, b] : {std::tuple{"a", 0, 300}, std::tuple{"b", 300, 600}}) {
    sim::SimParams sp;
    sp.first_frame = static_cast<size_t>(a);
    sp.last_frame = static_cast<size_t>(b);
    sp.threads = 2;
    ASSERT_TRUE(sim::simulate(*world, sp, dir + "/" + name, nullptr).ok());
  }
  Config config;
  ReplayOptions save;
  save.map_out = dir + "/map.bin";
  auto first = replay({dir + "/a/robot_0"}, config, save);
  ASSERT_TRUE(first.ok()) << first.error();
  ASSERT_GT(first->map_bytes, 0u);
  const std::string saved = *read_file(save.map_out);

  ReplayOptions load;
  load.map_in = save.map_out;
  auto second = replay({dir + "/b/robot_0"}, config, load);
  ASSERT_TRUE(second.ok()) << second.error();
  EXPECT_EQ(second->first_robot, 1);
  EXPECT_EQ(second->map_segments, first->map_segments);  // not extended
  auto a = io::open_kitti_sequence(dir + "/a/robot_0"), b = io::open_kitti_sequence(dir + "/b/robot_0");
  size_t good = 0, same_place = 0;
  for (const auto& l : second->localizations) {
    const auto& loc = l.localization;
    ASSERT_EQ(loc.a.robot, 0);
    ASSERT_EQ(loc.b.robot, 1);
    const Eigen::Isometry3d truth = a->poses[loc.a.index].inverse() * b->poses[loc.b.index];
    const PoseError err = pose_error(loc.a_T_b, truth);
    if (!err.is_true())
      std::printf("  t %.1f: %zu pairs, error %.2f m %.2f deg\n", loc.time, loc.pairs, err.translation_m, err.rotation_deg);
    good += err.is_true();
    same_place += err.translation_m < 2.0 && err.rotation_deg < 3.0;
  }
  std::printf("[measured] localization only: %zu of %zu localizations true; map %.1f kB\n", good,
              second->localizations.size(), first->map_bytes / 1024.0);
  // Neither the map robot's drift nor the new robot's is corrected in this
  // mode; measured 13 of 15 within 1 m / 2 deg, the other two at 1.02 m.
  ASSERT_GE(second->localizations.size(), 1u);
  EXPECT_EQ(same_place, second->localizations.size()) << "a localization at the wrong place";
  EXPECT_GE(good * 10, second->localizations.size() * 8);

  // Version 2 keeps every segment's alignment: the grid centre maps back onto
  // the segment's centroid in the world frame (what reconstruction relies on).
  {
    Localizer loc{LocalizerParams{}};
    ASSERT_TRUE(loc.load(save.map_out).ok());
    const auto decodable = loc.decodable();
    EXPECT_EQ(decodable.size(), loc.map().size());
    for (const auto& d : decodable) {
      const Eigen::Vector3f centre = d.world_T_odometry * voxel_to_world(d.alignment, 15, 15, 7);
      EXPECT_LT((centre - loc.world_centroid(d.id)).norm(), 0.05f) << "segment " << d.id;
    }
  }

  // Damaged maps are refused with the reason; a failed load keeps the localizer as it was.
  auto refuse = [&](const std::string& bytes, const std::string& why) {
    const std::string path = dir + "/bad.bin";
    std::ofstream(path, std::ios::binary) << bytes;
    Localizer loc{LocalizerParams{}};
    ASSERT_TRUE(loc.load(save.map_out).ok());
    const size_t before = loc.map().size();
    auto s = loc.load(path);
    ASSERT_FALSE(s.ok()) << why;
    EXPECT_THAT(s.error(), ::testing::HasSubstr(why));
    EXPECT_EQ(loc.map().size(), before);
  };
  refuse(saved.substr(0, saved.size() / 3), "checksum mismatch");
  std::string flipped = saved;
  flipped[saved.size() / 2] ^= 1;
  refuse(flipped, "bad.bin: checksum mismatch");
  refuse("SEGMAPXX" + saved.substr(8), "bad magic");
  std::string version = saved;
  version[8] = 7;
  const uint32_t crc = format::crc32(version.data(), version.size() - 4);
  std::memcpy(version.data() + version.size() - 4, &crc, 4);
  refuse(version, "map format version 7");
  // The map records what described it; a replay describing otherwise refuses
  // it before reading a scan.
  EXPECT_EQ(read_map_descriptor(saved, "map.bin")->describe(), "eigen features, 7 values");
  Config cnn = config;
  cnn.front_end.description.descriptor = DescriptionParams::Descriptor::kCnn;
  cnn.front_end.description.model = std::string(SEGMAP_SOURCE_DIR) + "/models/segmap64.segmapnn";
  auto foreign = replay({dir + "/b/robot_0"}, cnn, load);
  ASSERT_FALSE(foreign.ok());
  EXPECT_THAT(foreign.error(), ::testing::HasSubstr("map.bin: its descriptors were made by eigen features, 7 values, "
                                                    "this process describes with cnn, 64 values, model crc 0x"));
  // The saved map is untouched by all of this.
  EXPECT_EQ(*read_file(save.map_out), saved);
}

}  // namespace
}  // namespace segmap

namespace segmap {
namespace {

// Every robot linked to robot 0's component through the closures, and
// every localization true; returns the replay for the drift checks.
Result<ReplayResult> expect_five_robots_linked(const std::vector<std::string>& dirs, const std::string& what) {
  Config config;
  auto result = replay(dirs, config);
  EXPECT_TRUE(result.ok()) << result.error();
  if (!result.ok()) return result;
  std::map<int, int> parent;
  for (int r = 0; r < 5; ++r) parent[r] = r;
  auto find = [&](int r) {
    while (parent[r] != r) r = parent[r];
    return r;
  };
  size_t true_count = 0;
  for (const auto& l : result->localizations) {
    true_count += l.is_true;
    parent[std::max(find(l.localization.a.robot), find(l.localization.b.robot))] =
        std::min(find(l.localization.a.robot), find(l.localization.b.robot));
  }
  std::printf("[measured] %s: %zu localizations, %zu true; ATE odometry / optimised:", what.c_str(),
              result->localizations.size(), true_count);
  for (const auto& r : result->robots) std::printf(" %.2f / %.2f m", r.ate_odometry_m, r.ate_optimised_m);
  std::printf("\n");
  for (int r = 1; r < 5; ++r) EXPECT_EQ(find(r), 0) << what << ": robot " << r << " never linked";
  EXPECT_EQ(true_count, result->localizations.size()) << what;
  return result;
}

TEST(Replay, FiveRobotsOnTheKittiRevisitsAreLinked) {
  SEGMAP_REQUIRE_SHARED("data/kitti00_gt_poses/KITTI_00_gt.txt");
  auto route = sim::load_route(test::shared_path("data/kitti00_gt_poses/KITTI_00_gt.txt"));
  ASSERT_TRUE(route.ok()) << route.error();
  // Five robots on stretches of the real route that another one drives too
  // (sim_dataset.hpp): 1361 scans, a third of the whole route below.
  const auto result = expect_five_robots_linked(test::kitti_revisit_robots(*route), "KITTI 00 revisits, 5 robots");
  ASSERT_TRUE(result.ok());
  // Stretches of 160-500 m drift 0.4-1.3 m: too little for the closures
  // to correct (measured 1.29 -> 1.24 m at most), so what holds here is that
  // linking the robots' graphs bends no trajectory. Correction is shown on
  // the loops (Replay.TwoRobots..., Replay.RobotsDriving...) and the whole route.
  for (const auto& r : result->robots) EXPECT_LT(r.ate_optimised_m, r.ate_odometry_m + 0.1) << r.dir;
}

// The paper's multi-robot experiment: the whole route (4541 scans, ~908 per
// robot) split five ways. 13 minutes of a 2-core machine's CPU, so it is
// not in the ctest suite (tests/CMakeLists.txt); run it with
//   build/tests/test_replay --gtest_filter=Replay.KittiRouteSplitIntoFiveRobotsIsLinkedAndCorrected
TEST(Replay, KittiRouteSplitIntoFiveRobotsIsLinkedAndCorrected) {
  SEGMAP_REQUIRE_SHARED("data/kitti00_gt_poses/KITTI_00_gt.txt");
  auto route = sim::load_route(test::shared_path("data/kitti00_gt_poses/KITTI_00_gt.txt"));
  ASSERT_TRUE(route.ok()) << route.error();
  const auto dirs = simulate_robots(*route, 7, 5, "replay_kitti5");
  const auto result = expect_five_robots_linked(dirs, "KITTI 00, 5 robots");
  ASSERT_TRUE(result.ok());
  for (const auto& r : result->robots) EXPECT_LT(r.ate_optimised_m, r.ate_odometry_m) << r.dir;
}

}  // namespace
}  // namespace segmap
