// Configuration: the shipped file equals the documented defaults; every kind
// of mistake is reported as file:line: key: reason.
#include "core/config/config.hpp"

#include <fstream>

#include <nlohmann/json.hpp>

#include "test_support.hpp"

namespace segmap {
namespace {

using ::testing::HasSubstr;

TEST(Config, ShippedKittiFileEqualsTheDefaults) {
  auto c = load_config(std::string(SEGMAP_SOURCE_DIR) + "/config/kitti.toml");
  ASSERT_TRUE(c.ok()) << c.error();
  const FrontEndParams d;
  const auto& p = c->front_end;
  EXPECT_EQ(p.filter.decimation_step, d.filter.decimation_step);
  EXPECT_EQ(p.filter.max_range_m, d.filter.max_range_m);
  EXPECT_EQ(p.filter.ground_min_z_m, d.filter.ground_min_z_m);
  EXPECT_EQ(p.local_map.voxel_size_m, d.local_map.voxel_size_m);
  EXPECT_EQ(p.local_map.radius_m, d.local_map.radius_m);
  EXPECT_EQ(p.segmentation.radius_for_growing_m, d.segmentation.radius_for_growing_m);
  EXPECT_EQ(p.segmentation.min_cluster_size, d.segmentation.min_cluster_size);
  EXPECT_EQ(p.segmentation.max_cluster_size, d.segmentation.max_cluster_size);
  EXPECT_EQ(p.description.min_growth_for_redescription, d.description.min_growth_for_redescription);
  EXPECT_EQ(p.description.turns, d.description.turns);
  const IcpOdometryParams icp;
  EXPECT_EQ(c->odometry.source, OdometryParams::Source::kFile);
  EXPECT_EQ(c->odometry.icp.max_range_m, icp.max_range_m);
  EXPECT_EQ(c->odometry.icp.voxel_size_m, icp.voxel_size_m);
  EXPECT_EQ(c->odometry.icp.max_points_per_voxel, icp.max_points_per_voxel);
}

// Each sensor's configuration holds the front end its measurement chose
// (docs/sensors.json, from scripts/eval-sensors): of the candidates, the one
// with the most true localizations whose false ones, if any, are within 1 m.
TEST(Config, SensorConfigsHoldTheMeasuredChoice) {
  std::ifstream in(std::string(SEGMAP_SOURCE_DIR) + "/docs/sensors.json");
  ASSERT_TRUE(in) << "docs/sensors.json";
  const auto runs = nlohmann::json::parse(in).at("runs");
  for (const std::string sensor : {"hdl32e", "vlp16", "os1-64", "os1-128"}) {
    const nlohmann::json* best = nullptr;
    size_t candidates = 0;
    for (const auto& r : runs) {
      if (r.at("sensor") != sensor) continue;
      ++candidates;
      if (r.at("worst_false_m").get<double>() > 1.0) continue;
      if (!best || r.at("true").get<int>() > best->at("true").get<int>()) best = &r;
    }
    ASSERT_GE(candidates, 2u) << sensor << ": a choice needs candidates";
    ASSERT_NE(best, nullptr) << sensor;
    auto c = load_config(std::string(SEGMAP_SOURCE_DIR) + "/config/" + sensor + ".toml");
    ASSERT_TRUE(c.ok()) << c.error();
    EXPECT_EQ(c->front_end.filter.decimation_step, best->at("decimation_step").get<int>()) << sensor;
    EXPECT_EQ(c->front_end.segmentation.min_cluster_size, best->at("min_cluster_size").get<int>()) << sensor;
    EXPECT_EQ(c->localization.recognition.min_cluster_size, best->at("recognition_min_cluster_size").get<int>()) << sensor;
    EXPECT_EQ(c->front_end.description.descriptor, DescriptionParams::Descriptor::kCnn) << sensor;
  }
}

TEST(Config, ShippedModelConfigNamesTheShippedModel) {
  auto c = load_config(std::string(SEGMAP_SOURCE_DIR) + "/config/segmap64.toml");
  ASSERT_TRUE(c.ok()) << c.error();
  EXPECT_EQ(c->front_end.description.descriptor, DescriptionParams::Descriptor::kCnn);
  EXPECT_TRUE(c->front_end.description.int8);
  EXPECT_EQ(c->front_end.description.turns, 8);
  EXPECT_EQ(DescriptionParams{}.turns, 1);  // the reference's single view unless a config asks
  EXPECT_TRUE(std::filesystem::exists(std::string(SEGMAP_SOURCE_DIR) + "/" + c->front_end.description.model))
      << c->front_end.description.model;
}

TEST(Config, DaemonConfigsParseWithTheirDocumentedValues) {
  // The service's example: the defaults written out, two live robots.
  auto c = load_config(std::string(SEGMAP_SOURCE_DIR) + "/config/segmapd.toml");
  ASSERT_TRUE(c.ok()) << c.error();
  const DaemonParams defaults;
  EXPECT_EQ(c->daemon.state_dir, defaults.state_dir);
  EXPECT_EQ(c->daemon.queue_capacity, defaults.queue_capacity);
  EXPECT_EQ(c->daemon.merge_wait_s, defaults.merge_wait_s);
  EXPECT_EQ(c->daemon.snapshot_interval_s, defaults.snapshot_interval_s);
  EXPECT_EQ(c->daemon.drop_policy, defaults.drop_policy);
  EXPECT_EQ(c->daemon.export_threshold, defaults.export_threshold);
  EXPECT_EQ(c->daemon.socket, "/run/segmap/segmapd.sock");
  ASSERT_EQ(c->robots.size(), 2u);
  EXPECT_TRUE(c->robots[0].dir.empty());
  EXPECT_EQ(c->robots[1].name, "car_1");
  // The demo: two replayed robots, fast.
  auto d = load_config(std::string(SEGMAP_SOURCE_DIR) + "/config/demo.toml");
  ASSERT_TRUE(d.ok()) << d.error();
  EXPECT_EQ(d->daemon.rate, DaemonParams::Rate::kFast);
  ASSERT_EQ(d->robots.size(), 2u);
  EXPECT_EQ(d->robots[1].dir, "out/sim/robot_1");
  EXPECT_EQ(d->robots[1].odometry, OdometryParams::Source::kFile);
  // A robot's own odometry source overrides [odometry].
  auto e = parse_config("[odometry]\nsource = \"icp\"\n[[robot]]\ndir = \"a\"\n[[robot]]\ndir = \"b\"\nodometry = \"file\"\n", "r.toml");
  ASSERT_TRUE(e.ok()) << e.error();
  EXPECT_EQ(e->robots[0].odometry, OdometryParams::Source::kIcp);
  EXPECT_EQ(e->robots[1].odometry, OdometryParams::Source::kFile);
  EXPECT_EQ(e->key_lines.at("robot[1].odometry"), "7");
}

TEST(Config, OdometrySourceAndIcpKeys) {
  auto c = parse_config("[odometry]\nsource = \"icp\"\nicp_voxel_size_m = 0.5\n", "t.toml");
  ASSERT_TRUE(c.ok()) << c.error();
  EXPECT_EQ(c->odometry.source, OdometryParams::Source::kIcp);
  EXPECT_EQ(c->odometry.icp.voxel_size_m, 0.5);
  EXPECT_THAT(parse_config("[odometry]\nsource = \"gps\"\n", "t.toml").error(), HasSubstr("t.toml:2: odometry.source"));
  EXPECT_THAT(parse_config("[odometry]\nicp_min_range_m = 50\nicp_max_range_m = 20\n", "t.toml").error(),
              HasSubstr("odometry.icp_max_range_m must exceed min_range_m"));
}

TEST(Config, OverridesAndChoices) {
  auto c = parse_config("[filter]\ndecimate = false\nmax_range_m = 40\n[segmentation]\npolicy = \"smoothness\"\n", "t.toml");
  ASSERT_TRUE(c.ok()) << c.error();
  EXPECT_FALSE(c->front_end.filter.decimate);
  EXPECT_EQ(c->front_end.filter.max_range_m, 40.0);
  EXPECT_EQ(c->front_end.segmentation.policy, SegmenterParams::Policy::kSmoothness);
}

TEST(Config, MistakesNameFileLineAndKey) {
  struct Bad { std::string text, expect; };
  const std::vector<Bad> cases = {
      {"[filter]\ndecimate = true\nmax_rnage_m = 3\n", "t.toml:3: filter.max_rnage_m: unknown key"},
      {"[filtre]\n", "t.toml:1: filtre: unknown section"},
      {"[filter]\nmax_range_m = \"far\"\n", "t.toml:2: filter.max_range_m: expected a number, got string"},
      {"[filter]\ndecimation_step = 2.5\n", "t.toml:2: filter.decimation_step: expected an integer"},
      {"[filter]\ndecimation_step = 0\n", "t.toml:2: filter.decimation_step: 0 is outside [1, 1000]"},
      {"\n[local_map]\nvoxel_size_m = -1\n", "t.toml:3: local_map.voxel_size_m: -1 is outside"},
      {"[segmentation]\nmin_cluster_size = 500\nmax_cluster_size = 100\n",
       "t.toml:3: segmentation.max_cluster_size: must be >= min_cluster_size"},
      {"[segmentation]\npolicy = \"kmeans\"\n", "t.toml:2: segmentation.policy: \"kmeans\" is not one of"},
      {"[filter]\nremove_ground = 1\n", "t.toml:2: filter.remove_ground: expected true or false"},
      {"filter = 3\n", "t.toml:1: filter: expected a [filter] table"},
      {"[filter\n", "t.toml:1:"},
      {"[description]\ndescriptor = \"cnn\"\n", "t.toml:2: description.descriptor: \"cnn\" needs description.model"},
      {"[description]\nturns = 0\n", "t.toml:2: description.turns: 0 is outside [1, 32]"},
      {"[description]\nturns = 2.5\n", "t.toml:2: description.turns: expected an integer"},
      {"[recognition]\nmin_cluster_size = 2\n", "t.toml:2: recognition.min_cluster_size: 2 is outside [3, 100000]"},
      {"[backend]\nclosure_sigma_rotation_rad = 0\n", "t.toml:2: backend.closure_sigma_rotation_rad: 0 is outside"},
      {"[daemon]\nexport_threshold = 1.5\n", "t.toml:2: daemon.export_threshold: 1.5 is outside [0.01, 1]"},
  };
  for (const auto& c : cases) {
    auto r = parse_config(c.text, "t.toml");
    ASSERT_FALSE(r.ok()) << c.expect;
    EXPECT_THAT(r.error(), HasSubstr(c.expect));
  }
  EXPECT_THAT(load_config("/nonexistent.toml").error(), HasSubstr("/nonexistent.toml: cannot open"));
}

}  // namespace
}  // namespace segmap
