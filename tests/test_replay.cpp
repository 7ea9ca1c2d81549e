// Matching, the pose graph and the whole replay on simulated robots with
// exact ground truth.
#include <cstdio>
#include <fstream>
#include <cstring>
#include <map>
#include <random>
#include <tuple>

#include "core/backend/pose_graph.hpp"
#include "core/matching/target_map.hpp"
#include "core/common/files.hpp"
#include "core/pipeline/replay.hpp"
#include "segmap/kernels/model.hpp"
#include "test_support.hpp"
#include "sim_dataset.hpp"
#include "tools/sim/simulate.hpp"

namespace segmap {
namespace {

TEST(TargetMap, KnnEqualsBruteForceForEveryIndexKind) {
  for (int dim : {7, 64})
    for (int n : {100, 3000}) {  // linear search, and (7-d, 3000) a kd-tree
      std::mt19937 rng(dim * 1000 + n);
      std::uniform_real_distribution<float> u(0, 1);
      MatchingParams p;
      p.exclude_vehicles = true;
      TargetMap map(p);
      std::vector<std::vector<float>> rows;
      for (int i = 0; i < n; ++i) {
        MapSegment s;
        s.id = i + 1;
        s.descriptor.resize(dim);
        for (auto& v : s.descriptor) v = u(rng);
        s.semantic = i % 10 == 0 ? kSemanticVehicle : 0;  // vehicles stay out
        rows.push_back(s.descriptor);
        map.upsert(s);
      }
      for (int q = 0; q < 20; ++q) {
        std::vector<float> query(dim);
        for (auto& v : query) v = u(rng);
        std::vector<std::pair<float, SegmentId>> truth;
        for (int i = 0; i < n; ++i) {
          if (i % 10 == 0) continue;
          float d = 0;
          for (int k = 0; k < dim; ++k) d += (rows[i][k] - query[k]) * (rows[i][k] - query[k]);
          truth.push_back({d, i + 1});
        }
        std::sort(truth.begin(), truth.end());
        std::vector<Neighbour> got;
        map.knn(query, 10, &got);
        ASSERT_EQ(got.size(), 10u);
        for (int k = 0; k < 10; ++k) EXPECT_EQ(got[k].id, truth[k].second) << "dim " << dim << " n " << n;
      }
    }
}

TEST(TargetMap, IncrementalIndexStaysExactThroughInsertsUpdatesAndErasures) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(0, 1);
  MatchingParams p;
  TargetMap map(p);
  std::map<SegmentId, std::vector<float>> truth;
  SegmentId next = 1;
  auto random_descriptor = [&] {
    std::vector<float> d(7);
    for (auto& v : d) v = u(rng);
    return d;
  };
  for (int round = 0; round < 40; ++round) {
    // Mostly inserts, some updates and erasures, as a growing map sees them.
    for (int op = 0; op < 150; ++op) {
      const double r = u(rng);
      if (r < 0.75 || truth.empty()) {
        const SegmentId id = next++;
        truth[id] = random_descriptor();
        map.upsert({id, 0, 0.0, Eigen::Vector3f::Zero(), truth[id], 0, 10});
      } else {
        auto it = truth.begin();
        std::advance(it, static_cast<long>(rng() % truth.size()));
        if (r < 0.9) {
          it->second = random_descriptor();
          map.upsert({it->first, 0, 0.0, Eigen::Vector3f::Zero(), it->second, 0, 10});
        } else {
          map.erase(it->first);
          truth.erase(it);
        }
      }
    }
    for (int q = 0; q < 5; ++q) {
      const auto query = random_descriptor();
      std::vector<std::pair<float, SegmentId>> want;
      for (const auto& [id, d] : truth) {
        float s = 0;
        for (int k = 0; k < 7; ++k) s += (d[k] - query[k]) * (d[k] - query[k]);
        want.push_back({s, id});
      }
      std::sort(want.begin(), want.end());
      std::vector<Neighbour> got;
      map.knn(query, 20, &got);
      ASSERT_EQ(got.size(), std::min<size_t>(20, want.size()));
      for (size_t k = 0; k < got.size(); ++k) ASSERT_EQ(got[k].id, want[k].second) << "round " << round;
    }
  }
}

TEST(TargetMap, DuplicatesOfOneRobotMergeKeepingTheOlderGeometry) {
  MatchingParams p;
  TargetMap map(p);
  map.upsert({1, 0, 10.0, {0, 0, 0}, {1, 0}, 0, 100});
  map.upsert({2, 0, 20.0, {1.5f, 0, 0}, {0, 1}, 2, 120});  // within 2 m, newer
  map.upsert({3, 1, 20.0, {0.5f, 0, 0}, {5, 5}, 0, 80});   // another robot's frame: untouched
  map.upsert({4, 0, 30.0, {10, 0, 0}, {9, 9}, 0, 50});
  const auto removed = map.filter_duplicates();
  EXPECT_EQ(removed, std::vector<SegmentId>({2}));
  ASSERT_NE(map.find(1), nullptr);
  EXPECT_EQ(map.find(1)->descriptor, std::vector<float>({0, 1}));  // the newer description
  EXPECT_EQ(map.find(1)->semantic, 2);
  EXPECT_NE(map.find(3), nullptr);
  EXPECT_EQ(map.size(), 3u);
}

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

using test::simulate_robots;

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
  double odo = 0, opt = 0;
  for (const auto& r : result->robots) { odo += r.ate_odometry_m; opt += r.ate_optimised_m; }
  EXPECT_LT(opt, odo) << what;
}

// Map format 3: a segment described as the mean over turns keeps its
// descriptor as aligned beside it, and that one is what decodes, after a save
// and a load too; a segment without one decodes from its map descriptor; an
// aligned descriptor of another size than the map's is refused on load.
TEST(MapFile, AlignedDescriptorsSurviveTheFileAndAreWhatDecodes) {
  std::mt19937 rng(5);
  std::normal_distribution<float> g;
  auto random_values = [&](size_t n) {
    std::vector<float> v(n);
    for (auto& x : v) x = g(rng);
    return v;
  };
  auto build = [&](size_t aligned_size) {
    Localizer loc{LocalizerParams{}};
    std::map<SegmentId, std::vector<float>> decodes;
    for (int i = 0; i < 6; ++i) {
      SegmentBatch b;
      b.time = 0.1 * i;
      b.odometry.translation() = Eigen::Vector3d(i, 0, 0);
      SegmentObservation o;
      o.id = 100 + i;
      o.centroid = Eigen::Vector3f(10.f * i, 5.f, 1.f);
      o.points = 200;
      o.descriptor = random_values(8);
      if (i % 2 == 0) o.aligned_descriptor = random_values(aligned_size);
      o.alignment.fit = Eigen::Vector3f(4, 4, 2);
      o.alignment.min_corner = o.centroid - Eigen::Vector3f(2, 2, 1);
      decodes[o.id] = o.aligned_descriptor.empty() ? o.descriptor : o.aligned_descriptor;
      b.described.push_back(o);
      loc.process(b);
    }
    return std::pair{loc.serialize(), decodes};
  };
  const auto [bytes, decodes] = build(8);
  Localizer loc{LocalizerParams{}};
  ASSERT_TRUE(loc.deserialize(bytes, "turns.segmap").ok());
  const auto decodable = loc.decodable();
  ASSERT_EQ(decodable.size(), decodes.size());
  for (const auto& d : decodable) EXPECT_EQ(*d.descriptor, decodes.at(d.id)) << "segment " << d.id;

  const auto bad = build(5).first;
  Localizer other{LocalizerParams{}};
  ASSERT_TRUE(other.deserialize(bytes, "turns.segmap").ok());
  auto s = other.deserialize(bad, "bad.segmap");
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error(), ::testing::HasSubstr("bad.segmap: segment 100 has an aligned descriptor of 5 values beside one of 8"));
  EXPECT_EQ(other.map().size(), decodes.size());  // the map it held is kept
}

// A map of `size`-value descriptors made by `made_by`.
std::string map_described_by(const DescriptorIdentity& made_by, size_t size, std::mt19937* rng) {
  std::normal_distribution<float> g;
  Localizer loc{LocalizerParams{}, made_by};
  for (int i = 0; i < 4; ++i) {
    SegmentBatch b;
    b.time = 0.1 * i;
    SegmentObservation o;
    o.id = 10 + i;
    o.centroid = Eigen::Vector3f(3.f * i, 1.f, 0.f);
    o.descriptor.resize(size);
    for (auto& x : o.descriptor) x = g(*rng);
    b.described.push_back(o);
    loc.process(b);
  }
  return loc.serialize();
}

TEST(MapFile, DescriptorIdentityIsRecordedAndAMapOfAnotherIsRefused) {
  std::mt19937 rng(11);
  const DescriptorIdentity shipped{"cnn", 0x5e6a0064u, 8, 8};
  const std::string bytes = map_described_by(shipped, 8, &rng);
  auto read = read_map_descriptor(bytes, "m.segmap");
  ASSERT_TRUE(read.ok()) << read.error();
  EXPECT_EQ(read->describe(), "cnn, 8 values, model crc 0x5e6a0064, 8 turns");

  // Unknown takes the file's and writes it again.
  Localizer any{LocalizerParams{}};
  ASSERT_TRUE(any.deserialize(bytes, "m.segmap").ok());
  EXPECT_EQ(any.descriptor().describe(), shipped.describe());
  EXPECT_EQ(read_map_descriptor(any.serialize(), "again")->describe(), shipped.describe());

  // Random identities near the shipped one: a load succeeds exactly when
  // identity_mismatch is empty, and a refusal names both and keeps the map held.
  std::uniform_int_distribution<int> pick(0, 3);
  size_t refused = 0;
  for (int trial = 0; trial < 60; ++trial) {
    DescriptorIdentity ours = shipped;
    switch (pick(rng)) {
      case 0: ours.model_crc ^= 1u << pick(rng); break;
      case 1: ours.turns = 1 + pick(rng) * 5; break;
      case 2: ours.size = 8 * (1 + pick(rng) % 2); break;
      default: if (pick(rng) == 0) ours = {"eigen", 0, 7, 1};
    }
    const std::string why = identity_mismatch(shipped, ours);
    EXPECT_EQ(why.empty(), identity_mismatch(ours, shipped).empty());
    Localizer loc{LocalizerParams{}, ours};
    ASSERT_TRUE(loc.deserialize(map_described_by(ours, static_cast<size_t>(ours.size), &rng), "held.segmap").ok());
    auto s = loc.deserialize(bytes, "m.segmap");
    ASSERT_EQ(s.ok(), why.empty()) << ours.describe() << ": " << s.error();
    if (!s.ok()) {
      ++refused;
      EXPECT_THAT(s.error(), ::testing::HasSubstr("m.segmap: its descriptors were made by " + shipped.describe() +
                                                  ", this process describes with " + ours.describe() + " (" + why + ")"));
      EXPECT_EQ(loc.map().size(), 4u);  // the held map, not a mix
      EXPECT_EQ(loc.map().segments().begin()->second.descriptor.size(), static_cast<size_t>(ours.size));
    } else {
      EXPECT_EQ(loc.descriptor().describe(), ours.describe());  // the process's own (turns too) goes on
    }
  }
  EXPECT_GT(refused, 10u);
  EXPECT_LT(refused, 50u);
  // Turn counts describe alike (descriptor_identity.hpp): not a mismatch.
  EXPECT_EQ(identity_mismatch(shipped, {"cnn", 0x5e6a0064u, 8, 1}), "");
  EXPECT_THAT(identity_mismatch(shipped, {"cnn", 1, 8, 8}), ::testing::HasSubstr("another model file"));
  EXPECT_THAT(identity_mismatch(shipped, {"eigen", 0, 7, 1}), ::testing::HasSubstr("method cnn vs eigen; descriptor size 8 vs 7"));

  // A map of version 3 (no identity) loads under any; its descriptors are taken to be ours.
  std::string v3 = bytes.substr(0, 8) + std::string("\x03\0\0\0", 4) + bytes.substr(12 + 13);
  const uint32_t crc = kernels::crc32(v3.data(), v3.size() - 4);
  std::memcpy(v3.data() + v3.size() - 4, &crc, 4);
  Localizer other{LocalizerParams{}, {"cnn", 7, 8, 1}};
  ASSERT_TRUE(other.deserialize(v3, "v3.segmap").ok());
  EXPECT_EQ(other.map().size(), 4u);
  EXPECT_FALSE(read_map_descriptor(v3, "v3.segmap")->known());

  // Descriptors that disagree with the file's own identity are a damaged file.
  const std::string lying = map_described_by({"cnn", 3, 16, 1}, 8, &rng);
  auto s = Localizer{LocalizerParams{}}.deserialize(lying, "lying.segmap");
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error(), ::testing::HasSubstr("lying.segmap: segment 10 has a descriptor of 8 values in a map of cnn, 16 values"));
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
  const uint32_t crc = kernels::crc32(version.data(), version.size() - 4);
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
