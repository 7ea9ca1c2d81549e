// Sensor descriptions for the simulator (tools/sim/sensor.hpp): every
// built-in renders returns on its own beams and columns only, description
// files are read with file:line errors, and routes are resampled to a
// sensor's rate.
#include "tools/sim/sensor.hpp"

#include <cmath>
#include <set>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "test_support.hpp"
#include "tools/sim/route.hpp"
#include "tools/sim/world.hpp"

namespace segmap::sim {
namespace {

using ::testing::HasSubstr;

TEST(Sensor, EveryBuiltInRendersOnItsBeamsAndColumns) {
  const Route route = loop_route(200);
  WorldParams wp;
  wp.seed = 4;
  auto world = generate_world(route, wp);
  ASSERT_TRUE(world.ok()) << world.error();
  const Scene scene(*world);
  std::map<std::string, size_t> points;
  for (const std::string& name : builtin_sensor_names()) {
    auto lidar = load_sensor(name);
    ASSERT_TRUE(lidar.ok()) << name << ": " << lidar.error();
    const auto& beams = lidar->elevations_deg;
    ASSERT_TRUE(std::is_sorted(beams.rbegin(), beams.rend())) << name << ": beams top to bottom";
    PointCloud scan;
    const Eigen::Isometry3d pose = sensor_pose(*world, route.samples[60], lidar->mount_height_m);
    render_scan(scene, *lidar, pose, route.samples[60].time, 60, &scan);
    ASSERT_GT(scan.size(), beams.size() * lidar->azimuth_steps / 3) << name;
    ASSERT_LE(scan.size(), beams.size() * lidar->azimuth_steps) << name;
    std::set<size_t> beams_hit;
    for (size_t i = 0; i < scan.size(); ++i) {
      const Eigen::Vector3d q = scan.point(i).cast<double>();
      const double r = q.norm();
      ASSERT_GE(r, lidar->min_range_m - 1e-3) << name;
      ASSERT_LE(r, lidar->max_range_m + 1e-3) << name;
      // Range noise moves a return along its ray: its direction is a beam's and a column's exactly.
      const double elevation = std::atan2(q.z(), q.head<2>().norm()) * 180 / M_PI;
      size_t nearest = 0;
      for (size_t b = 1; b < beams.size(); ++b)
        if (std::abs(beams[b] - elevation) < std::abs(beams[nearest] - elevation)) nearest = b;
      ASSERT_NEAR(elevation, beams[nearest], 0.01) << name << " point " << i;
      beams_hit.insert(nearest);
      const double column = std::atan2(q.y(), q.x()) / (2 * M_PI) * lidar->azimuth_steps;
      ASSERT_NEAR(column, std::round(column), 0.01) << name << " point " << i;
    }
    // The lower beams see the road all round; the upper ones the buildings and trees.
    EXPECT_GE(beams_hit.size(), beams.size() * 3 / 4) << name;
    points[lidar->name] = scan.size();
  }
  EXPECT_EQ(points.size(), 5u);
  // Denser sensors give more returns: rays per turn order them.
  EXPECT_LT(points["VLP-16"], points["HDL-32E"]);
  EXPECT_LT(points["OS1-64"], points["OS1-128"]);
  EXPECT_LT(points["HDL-32E"], points["HDL-64E"]);
}

TEST(Sensor, DescriptionFilesAreReadAndRefusedWithTheirLine) {
  auto vlp = parse_sensor("[sensor]\nname = \"mine\"\nbeams = 3\nelevation_max_deg = 2\nelevation_min_deg = -2\n"
                          "azimuth_steps = 900\nrate_hz = 20\nmax_range_m = 60\n",
                          "mine.toml");
  ASSERT_TRUE(vlp.ok()) << vlp.error();
  EXPECT_EQ(vlp->name, "mine");
  EXPECT_THAT(vlp->elevations_deg, ::testing::ElementsAre(2.f, 0.f, -2.f));
  EXPECT_EQ(vlp->azimuth_steps, 900);
  EXPECT_EQ(vlp->rate_hz, 20);
  EXPECT_EQ(vlp->max_range_m, 60);
  EXPECT_EQ(vlp->min_range_m, LidarParams{}.min_range_m);  // left out: the HDL-64E's

  auto listed = parse_sensor("[sensor]\nelevations_deg = [-1, 3.5, 0]\n", "listed.toml");
  ASSERT_TRUE(listed.ok()) << listed.error();
  EXPECT_THAT(listed->elevations_deg, ::testing::ElementsAre(3.5f, 0.f, -1.f));

  auto refused = [](const std::string& text) {
    auto r = parse_sensor(text, "s.toml");
    EXPECT_FALSE(r.ok()) << text;
    return r.ok() ? std::string{} : r.error();
  };
  EXPECT_EQ(refused("[sensor]\nname = \"x\"\nbeam = 16\n"), "s.toml:3: sensor.beam: unknown key");
  EXPECT_EQ(refused("[sensor]\nazimuth_steps = 8\n"), "s.toml:2: sensor.azimuth_steps: 8 is outside [16, 100000]");
  EXPECT_EQ(refused("[sensor]\nelevations_deg = [1, \"up\"]\n"),
            "s.toml:2: sensor.elevations_deg: expected an array of numbers, found string");
  EXPECT_THAT(refused("[sensor]\nbeams = 16\nelevation_max_deg = 15\n"), HasSubstr("s.toml:2: sensor.beams: uniform elevations need"));
  EXPECT_THAT(refused("[sensor]\nbeams = 2\nelevation_max_deg = -5\nelevation_min_deg = 5\n"),
              HasSubstr("s.toml:3: sensor.elevation_max_deg: must lie above elevation_min_deg"));
  EXPECT_THAT(refused("[sensor]\nbeams = 2\nelevation_max_deg = 5\nelevation_min_deg = 1\nelevations_deg = [1]\n"),
              HasSubstr("give either elevations_deg or beams"));
  EXPECT_THAT(refused("[sensor]\nmin_range_m = 50\nmax_range_m = 40\n"), HasSubstr("s.toml: need 0 <= min_range_m < max_range_m"));
  EXPECT_THAT(refused("[lidar]\nbeams = 16\n"), HasSubstr("s.toml:1: lidar: unknown section"));
  EXPECT_THAT(refused("[sensor\n"), HasSubstr("s.toml:1:"));

  // Names as the makers write them; anything else must be a readable file.
  EXPECT_TRUE(load_sensor("HDL-32E").ok());
  EXPECT_TRUE(load_sensor("VLP-16").ok());
  EXPECT_TRUE(load_sensor("OS1-128").ok());
  auto missing = load_sensor("/nonexistent/velo.toml");
  ASSERT_FALSE(missing.ok());
  EXPECT_THAT(missing.error(), HasSubstr("neither a built-in sensor (hdl32e, hdl64e, os1-128, os1-64, vlp16)"));
  // The default description is the HDL-64E the rest of the project renders with.
  auto hdl64 = load_sensor("hdl64e");
  ASSERT_TRUE(hdl64.ok());
  EXPECT_EQ(hdl64->elevations_deg, LidarParams{}.elevations_deg);
  EXPECT_EQ(hdl64->azimuth_steps, LidarParams{}.azimuth_steps);
}

TEST(Sensor, RoutesAreResampledToTheSensorsRate) {
  const Route route = loop_route(300);  // 10 Hz
  EXPECT_EQ(resample_route(route, 10).samples.size(), route.samples.size());
  const Route fast = resample_route(route, 20);
  ASSERT_EQ(fast.samples.size(), 2 * route.samples.size() - 1);
  for (size_t k = 0; k < route.samples.size(); ++k) {
    ASSERT_NEAR((fast.samples[2 * k].xy - route.samples[k].xy).norm(), 0, 1e-9) << k;
    ASSERT_NEAR(fast.samples[2 * k].time, route.samples[k].time, 1e-9) << k;
  }
  for (size_t k = 0; k + 1 < route.samples.size(); ++k) {
    // Halfway in between, and the heading the short way round (the loop crosses +-180 deg).
    const Eigen::Vector2d mid = 0.5 * (route.samples[k].xy + route.samples[k + 1].xy);
    ASSERT_NEAR((fast.samples[2 * k + 1].xy - mid).norm(), 0, 1e-9) << k;
    const double turn = std::abs(std::remainder(fast.samples[2 * k + 1].yaw - route.samples[k].yaw, 2 * M_PI));
    ASSERT_LE(turn, std::abs(std::remainder(route.samples[k + 1].yaw - route.samples[k].yaw, 2 * M_PI)) + 1e-9) << k;
  }
  const Route slow = resample_route(route, 5);
  EXPECT_EQ(slow.samples.size(), (route.samples.size() + 1) / 2);
}

}  // namespace
}  // namespace segmap::sim
