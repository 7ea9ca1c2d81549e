// The simulator: determinism, returns on the labelled surfaces, the same world
// on every visit, drifting odometry, and a round trip through the KITTI reader
// and the front end.
#include <algorithm>
#include <filesystem>
#include <map>
#include <set>

#include "core/common/files.hpp"
#include "core/io/kitti.hpp"
#include "core/pipeline/front_end.hpp"
#include "test_support.hpp"
#include "tools/sim/simulate.hpp"

namespace segmap::sim {
namespace {

namespace fs = std::filesystem;

World make_world(const Route& route, uint64_t seed, WorldDetail detail = WorldDetail::kBasic) {
  WorldParams p;
  p.seed = seed;
  p.detail = detail;
  auto w = generate_world(route, p);
  EXPECT_TRUE(w.ok()) << w.error();
  return std::move(*w);
}

SimParams frames(size_t a, size_t b, int robots = 1) {
  SimParams p;
  p.first_frame = a;
  p.last_frame = b;
  p.robots = robots;
  return p;
}

std::map<std::string, std::string> read_tree(const std::string& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) files[fs::relative(e.path(), dir).string()] = *read_file(e.path().string());
  return files;
}

TEST(Sim, SameSeedGivesByteIdenticalOutputAndOtherSeedsOtherWorlds) {
  const Route route = loop_route(200);
  for (const auto detail : {WorldDetail::kBasic, WorldDetail::kStreet}) {
    SCOPED_TRACE(detail == WorldDetail::kStreet ? "street" : "basic");
    const World w7 = make_world(route, 7, detail);
    const auto a = test::temp_dir("sim_a"), b = test::temp_dir("sim_b"), c = test::temp_dir("sim_c");
    SimParams p = frames(10, 13);
    p.threads = 2;
    ASSERT_TRUE(simulate(w7, p, a, nullptr).ok());
    p.threads = 1;
    ASSERT_TRUE(simulate(make_world(route, 7, detail), p, b, nullptr).ok());
    const auto ta = read_tree(a), tb = read_tree(b);
    ASSERT_EQ(ta.size(), 3u * 2 + 5);  // 3 scans + 3 label files + poses, odometry, times, calib, world.json
    EXPECT_TRUE(ta == tb) << "same seed, different output";
    ASSERT_TRUE(simulate(make_world(route, 8, detail), p, c, nullptr).ok());
    const auto tc = read_tree(c);
    EXPECT_NE(ta.at("robot_0/world.json"), tc.at("robot_0/world.json"));
    EXPECT_NE(ta.at("robot_0/velodyne/000000.bin"), tc.at("robot_0/velodyne/000000.bin"));
  }
}

TEST(Sim, FrameRangeDoesNotChangeTheWorld) {
  const Route route = loop_route(200);
  const World w = make_world(route, 3);
  const auto a = test::temp_dir("sim_range_a"), b = test::temp_dir("sim_range_b");
  ASSERT_TRUE(simulate(w, frames(20, 26), a, nullptr).ok());
  ASSERT_TRUE(simulate(make_world(route, 3), frames(25, 26), b, nullptr).ok());
  EXPECT_EQ(*read_file(a + "/robot_0/velodyne/000005.bin"), *read_file(b + "/robot_0/velodyne/000000.bin"));
  EXPECT_EQ(*read_file(a + "/robot_0/world.json"), *read_file(b + "/robot_0/world.json"));
}

// Distance from a world point to the surface of what its label names.
float surface_distance(const World& w, uint32_t label, const Eigen::Vector3f& p, double t) {
  const uint16_t cls = label & 0xFFFF;
  const uint32_t inst = label >> 16;
  if (inst == 0) return std::abs(p.z() - w.terrain.height(p.x(), p.y()));
  const Object& o = w.objects.at(inst - 1);
  Placement at;
  if (!placement_at(w, o, t, &at)) return INFINITY;
  std::vector<Primitive> parts;
  place_parts(o, at, &parts);
  float best = INFINITY;
  for (const auto& part : parts)
    if (part.semantic == cls) {
      const float d = signed_distance(part, p);
      best = std::min(best, part.density > 0 ? std::max(0.f, d) : std::abs(d));  // porous: anywhere inside
    }
  return best;
}

void expect_returns_on_labelled_surfaces(WorldDetail detail, std::map<uint16_t, size_t>* by_class) {
  const Route route = loop_route(300);
  const World w = make_world(route, 11, detail);
  const Scene scene(w);
  LidarParams lidar;
  for (size_t f : {0, 90, 170}) {
    const Eigen::Isometry3d pose = sensor_pose(w, route.samples[f], lidar.mount_height_m);
    PointCloud scan;
    render_scan(scene, lidar, pose, route.samples[f].time, f, &scan);
    ASSERT_GT(scan.size(), 100000u);  // ~120k returns of 133k rays
    for (size_t i = 0; i < scan.size(); ++i) {
      const Eigen::Vector3f q = scan.point(i);
      ASSERT_LE(q.norm(), 120.f + 0.1f);
      const Eigen::Vector3f p = (pose * q.cast<double>()).cast<float>();
      // 5 sigma of the 2 cm range noise (ground: plus the 15 cm curb ramp seen at grazing angles).
      const float tol = (scan.label[i] >> 16) == 0 ? 0.12f : 0.1f;
      ASSERT_LE(surface_distance(w, scan.label[i], p, route.samples[f].time), tol)
          << "frame " << f << " point " << i << " label " << (scan.label[i] & 0xFFFF) << "/" << (scan.label[i] >> 16);
      ++(*by_class)[scan.label[i] & 0xFFFF];
    }
  }
}

TEST(Sim, EveryReturnLiesOnTheSurfaceItsLabelNames) {
  std::map<uint16_t, size_t> by_class;
  expect_returns_on_labelled_surfaces(WorldDetail::kBasic, &by_class);
  for (uint16_t c : {kCar, kRoad, kSidewalk, kBuilding, kVegetation, kTerrain}) EXPECT_GT(by_class[c], 100u) << c;
}

// The street world: what it adds is there, seen, and on its surfaces.
TEST(Sim, StreetDetailHoldsWhatRealStreetsShow) {
  std::map<uint16_t, size_t> by_class;
  expect_returns_on_labelled_surfaces(WorldDetail::kStreet, &by_class);
  for (uint16_t c : {kCar, kRoad, kSidewalk, kBuilding, kVegetation, kTrunk, kTerrain, kPerson, kBicycle, kPole})
    EXPECT_GT(by_class[c], 50u) << class_name(c);

  // A loop long enough (about 1.5 km) for every kind to be drawn somewhere.
  const Route route = loop_route(1500);
  const World basic = make_world(route, 5), street = make_world(route, 5, WorldDetail::kStreet);
  std::map<std::string, size_t> kinds;
  size_t glass = 0, lobed_trees = 0, trees = 0, touching = 0;
  for (const Object& o : street.objects) {
    ++kinds[o.kind];
    for (const Primitive& p : o.parts) glass += p.reflectivity <= 0.f;
    if (o.kind == "tree") {
      ++trees;
      lobed_trees += std::count_if(o.parts.begin(), o.parts.end(),
                                   [](const Primitive& p) { return p.semantic == kVegetation; }) >= 3;
    }
  }
  for (const char* k : {"person", "bicycle", "hedge", "lamp", "parked_car", "building", "tree", "bush", "wall"})
    EXPECT_GT(kinds[k], 0u) << k;
  EXPECT_GT(glass, 100u) << "glazed facades and car windows";
  EXPECT_EQ(lobed_trees, trees) << "every crown of several lobes or tiers";
  // Hedges and planting stand against what is behind them: their footprints touch another object's box.
  for (const Object& h : street.objects) {
    if (h.kind != "hedge") continue;
    const float rh = h.box_half.head<2>().norm();
    for (const Object& o : street.objects)
      if (&o != &h && !o.moving &&
          (o.placement.position - h.placement.position).head<2>().norm() < rh + o.box_half.head<2>().norm()) {
        ++touching;
        break;
      }
  }
  EXPECT_GT(touching, kinds["hedge"] / 2);
  for (const Object& o : basic.objects) EXPECT_NE(o.kind, "person");
}

TEST(Sim, StaticObjectsAreTheSameOnEveryVisit) {
  // The built-in loop drives 1.25 laps: frame k and the frame one lap later
  // see the same place from the same spot.
  const Route route = loop_route(400);
  const World w = make_world(route, 5);
  const Scene scene(w);
  LidarParams lidar;
  const double lap = (route.samples[1].xy - route.samples[0].xy).norm();
  size_t second = 0;
  for (size_t k = 250; k < route.samples.size(); ++k)
    if ((route.samples[k].xy - route.samples[20].xy).norm() < (route.samples[second].xy - route.samples[20].xy).norm() ||
        second == 0)
      second = k;
  ASSERT_LT((route.samples[second].xy - route.samples[20].xy).norm(), 2 * lap);
  // Per view: the static instances seen, and the largest distance of their
  // returns from that object's surface where the world says it stands.
  std::map<uint32_t, std::pair<float, size_t>> seen[2];
  const size_t f[2] = {20, second};
  for (int v = 0; v < 2; ++v) {
    const Eigen::Isometry3d pose = sensor_pose(w, route.samples[f[v]], lidar.mount_height_m);
    PointCloud scan;
    render_scan(scene, lidar, pose, route.samples[f[v]].time, f[v], &scan);
    for (size_t i = 0; i < scan.size(); ++i) {
      const uint32_t inst = scan.label[i] >> 16;
      if (inst == 0 || w.objects[inst - 1].moving || w.objects[inst - 1].changes) continue;
      const Eigen::Vector3f p = (pose * scan.point(i).cast<double>()).cast<float>();
      auto& e = seen[v][inst];
      e.first = std::max(e.first, surface_distance(w, scan.label[i], p, 0.0));
      ++e.second;
    }
  }
  size_t common = 0;
  for (const auto& [inst, a] : seen[0]) {
    auto it = seen[1].find(inst);
    if (it == seen[1].end() || a.second < 100 || it->second.second < 100) continue;
    ++common;
    EXPECT_LE(a.first, 0.1f) << "instance " << inst;
    EXPECT_LE(it->second.first, 0.1f) << "instance " << inst;
  }
  // Most of what the first pass saw well is seen again, under the same id.
  size_t first_well = 0;
  for (const auto& [inst, a] : seen[0]) first_well += a.second >= 100;
  std::cout << "[measured] revisit: " << common << " of " << first_well << " well-seen static objects seen again\n";
  EXPECT_GE(common, 5u);
  EXPECT_GE(common * 10, first_well * 7);
}

TEST(Sim, ParkedCarsMeantToChangeAreMovedOrRemovedBetweenPasses) {
  const Route route = loop_route(600);
  WorldParams wp;
  wp.seed = 4;
  wp.change_fraction = 1.0;
  auto w = generate_world(route, wp);
  ASSERT_TRUE(w.ok()) << w.error();
  const Scene scene(*w);
  LidarParams lidar;
  int removed_checked = 0, moved_checked = 0;
  for (const Object& o : w->objects) {
    if (o.kind != "parked_car" || !o.changes || (o.removed ? removed_checked : moved_checked) >= 3) continue;
    // View it from the nearest route sample, just before and just after the change.
    size_t best = 0;
    for (size_t k = 0; k < route.samples.size(); ++k)
      if ((route.samples[k].xy.cast<float>() - o.placement.position.head<2>()).norm() <
          (route.samples[best].xy.cast<float>() - o.placement.position.head<2>()).norm())
        best = k;
    const Eigen::Isometry3d pose = sensor_pose(*w, route.samples[best], lidar.mount_height_m);
    size_t hits[2] = {0, 0};
    float worst_after = 0;
    for (int phase = 0; phase < 2; ++phase) {
      const double t = o.change_time + (phase == 0 ? -1.0 : 1.0);
      PointCloud scan;
      render_scan(scene, lidar, pose, t, 77 + phase, &scan);
      for (size_t i = 0; i < scan.size(); ++i) {
        if ((scan.label[i] >> 16) != o.id) continue;
        ++hits[phase];
        if (phase == 1) {
          const Eigen::Vector3f p = (pose * scan.point(i).cast<double>()).cast<float>();
          worst_after = std::max(worst_after, surface_distance(*w, scan.label[i], p, t));
        }
      }
    }
    if (hits[0] < 50) continue;  // hidden behind another car: says nothing
    if (o.removed) {
      EXPECT_EQ(hits[1], 0u) << "car " << o.id << " should be gone";
      ++removed_checked;
    } else if (hits[1] >= 50) {
      EXPECT_LE(worst_after, 0.1f) << "car " << o.id << " should stand at its new place";
      ++moved_checked;
    }
  }
  EXPECT_GE(removed_checked, 1);
  EXPECT_GE(moved_checked, 1);
}

TEST(Sim, KittiRevisitSeesTheSameObjects) {
  SEGMAP_REQUIRE_SHARED("data/kitti00_gt_poses/KITTI_00_gt.txt");
  auto route = load_route(test::shared_path("data/kitti00_gt_poses/KITTI_00_gt.txt"));
  ASSERT_TRUE(route.ok()) << route.error();
  const World w = make_world(*route, 7);
  const Scene scene(w);
  LidarParams lidar;
  std::map<uint32_t, size_t> seen[2];
  const size_t f[2] = {2362, 3305};  // 0.03 m apart, 94 s between the passes
  for (int v = 0; v < 2; ++v) {
    const Eigen::Isometry3d pose = sensor_pose(w, route->samples[f[v]], lidar.mount_height_m);
    PointCloud scan;
    render_scan(scene, lidar, pose, route->samples[f[v]].time, f[v], &scan);
    for (size_t i = 0; i < scan.size(); ++i) {
      const uint32_t inst = scan.label[i] >> 16;
      if (inst == 0 || w.objects[inst - 1].moving || w.objects[inst - 1].changes) continue;
      ++seen[v][inst];
    }
  }
  size_t well = 0, again = 0;
  for (auto [inst, n] : seen[0]) {
    if (n < 100) continue;
    ++well;
    again += seen[1].count(inst) && seen[1][inst] >= 50;
  }
  std::cout << "[measured] KITTI 00 frames 2362/3305: " << again << " of " << well << " static objects seen again\n";
  EXPECT_GE(well, 10u);
  EXPECT_GE(again * 10, well * 8);
}

TEST(Sim, RobotsSplitTheFramesAndOdometryDrifts) {
  const Route route = loop_route(1000);
  const World w = make_world(route, 2);
  SimParams p = frames(0, 1000, 4);
  const auto plans = plan_robots(w, p);
  ASSERT_EQ(plans.size(), 4u);
  for (int r = 0; r < 4; ++r) {
    const auto& plan = plans[r];
    ASSERT_EQ(plan.frames.size(), 250u);
    EXPECT_EQ(plan.frames.front(), 250u * r);
    EXPECT_EQ(plan.times.front(), 0.0);
    EXPECT_TRUE(plan.odometry.front().isApprox(Eigen::Isometry3d::Identity()));
    // Odometry relative to the start vs the truth relative to the start.
    double dist = 0;
    for (size_t k = 1; k < plan.truth.size(); ++k)
      dist += (plan.truth[k].translation() - plan.truth[k - 1].translation()).norm();
    const Eigen::Isometry3d truth_rel = plan.truth.front().inverse() * plan.truth.back();
    const double err = (truth_rel.translation() - plan.odometry.back().translation()).norm();
    EXPECT_GT(err, 0.002 * dist) << "no drift to correct";
    EXPECT_LT(err, 0.05 * dist);
  }
}

TEST(Sim, RoundTripThroughTheKittiReaderAndTheFrontEnd) {
  const Route route = loop_route(120);
  const World w = make_world(route, 9);
  const auto dir = test::temp_dir("sim_roundtrip");
  SimParams p = frames(0, 30);
  p.threads = 2;
  ASSERT_TRUE(simulate(w, p, dir, nullptr).ok());
  auto seq = io::open_kitti_sequence(dir + "/robot_0");
  ASSERT_TRUE(seq.ok()) << seq.error();
  ASSERT_EQ(seq->scan_files.size(), 30u);
  ASSERT_EQ(seq->label_files.size(), 30u);
  ASSERT_EQ(seq->poses.size(), 30u);
  ASSERT_EQ(seq->odometry.size(), 30u);
  FrontEndParams fp;
  FrontEnd fe(fp);
  // Majority instance per voxel, from the labelled points that fell into it.
  std::map<std::array<int, 3>, std::map<uint32_t, int>> votes;
  for (size_t i = 0; i < 30; ++i) {
    auto scan = io::read_kitti_bin(seq->scan_files[i]);
    ASSERT_TRUE(scan.ok()) << scan.error();
    auto labels = io::read_semantic_kitti_labels(seq->label_files[i], scan->size());
    ASSERT_TRUE(labels.ok()) << labels.error();
    scan->label = *labels;
    fe.process(*scan, StampedPose{seq->times[i], seq->poses[i]});
    PointCloud kept;
    filter_scan(*scan, fp.filter, &kept);
    transform_in_place(kept, seq->poses[i]);
    for (size_t k = 0; k < kept.size(); ++k) {
      const Eigen::Vector3i c = fe.local_map().cell_of(kept.point(k));
      ++votes[{c.x(), c.y(), c.z()}][kept.label[k] >> 16];
    }
  }
  size_t in_majority = 0, total = 0, segments = 0, ground_segments = 0;
  for (SegmentId id : fe.segmenter().segment_ids()) {
    std::map<uint32_t, size_t> count;
    for (Slot s : fe.segmenter().voxels_of(id)) {
      const Eigen::Vector3i c = fe.local_map().cell_of(fe.local_map().centroid(s));
      const auto& v = votes[{c.x(), c.y(), c.z()}];
      uint32_t best = 0;
      int n = -1;
      for (auto [inst, k] : v)
        if (k > n) { best = inst; n = k; }
      ++count[best];
    }
    size_t top = 0, all = 0;
    uint32_t top_inst = 0;
    for (auto [inst, k] : count) {
      if (k > top) { top = k; top_inst = inst; }
      all += k;
    }
    ground_segments += top_inst == 0;
    in_majority += top;
    total += all;
    ++segments;
  }
  const double purity = static_cast<double>(in_majority) / total;
  std::cout << "[measured] sim round trip: " << segments << " segments (" << ground_segments
            << " of ground left above the cut on slopes), majority-instance purity " << purity << "\n";
  EXPECT_GE(segments, 10u);
  EXPECT_GE(purity, 0.95);
}

TEST(Sim, KittiRouteIsConvertedToAZUpVehicleFrame) {
  SEGMAP_REQUIRE_SHARED("data/kitti00_gt_poses/KITTI_00_gt.txt");
  auto route = load_route(test::shared_path("data/kitti00_gt_poses/KITTI_00_gt.txt"));
  ASSERT_TRUE(route.ok()) << route.error();
  ASSERT_EQ(route->samples.size(), 4541u);
  // KITTI 00 starts driving forward (camera z): the vehicle's x.
  const Eigen::Vector2d step = route->samples[20].xy - route->samples[0].xy;
  EXPECT_GT(step.x(), 5.0);
  EXPECT_LT(std::abs(step.y()), 1.0);
  EXPECT_NEAR(route->samples[0].yaw, 0.0, 0.05);
  // Times from KITTI_00_gt_times.txt, about 10 Hz.
  EXPECT_NEAR(route->samples[4540].time / 4540, 0.1036, 0.01);
  // The known revisit: frames 2362 and 3305 are 0.03 m apart.
  EXPECT_LT((route->samples[2362].xy - route->samples[3305].xy).norm(), 0.1);
  EXPECT_THAT(load_route("loop:x").error(), ::testing::HasSubstr("expected loop:N"));
}

}  // namespace
}  // namespace segmap::sim
