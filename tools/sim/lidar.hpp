#pragma once
// A spinning LiDAR: beams at fixed elevations, swept in azimuth steps, Gaussian
// range noise and random dropouts. The default is the Velodyne HDL-64E (32
// upper beams from +2.0 deg to -8.33 deg and 32 lower beams to -24.8 deg,
// 0.1728 deg azimuth steps: 2083 per turn at 10 Hz, 120 m range); other
// sensors come from descriptions (tools/sim/sensor.hpp). A scan is taken at
// one pose (motion-compensated, as KITTI's).
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "core/common/point_cloud.hpp"
#include "tools/sim/raycast.hpp"
#include "tools/sim/world.hpp"

namespace segmap::sim {

const std::vector<float>& hdl64_elevations_deg();

struct LidarParams {
  std::string name = "HDL-64E";
  std::vector<float> elevations_deg = hdl64_elevations_deg();  // one per beam, any order
  int azimuth_steps = 2083;   // columns per turn
  double rate_hz = 10.0;      // turns per second: one scan each
  double max_range_m = 120.0;
  double min_range_m = 1.0;
  double range_noise_m = 0.02;
  double dropout = 0.03;
  double mount_height_m = 1.73;
  bool IsValid(std::string* error) const;
};

// The world's static primitives indexed once; moving and changing objects are
// placed for each scan's time.
class Scene {
 public:
  explicit Scene(const World& world);
  const World& world() const { return world_; }
  const PrimitiveGrid& static_grid() const { return static_grid_; }
  // The primitives of time-dependent objects near `where` at time t.
  PrimitiveGrid dynamic_grid(double t, const Eigen::Vector3d& where, double radius) const;

 private:
  const World& world_;
  PrimitiveGrid static_grid_;
  std::vector<uint32_t> dynamic_objects_;
};

// The sensor pose on the terrain for a route sample: heading from the route,
// pitch and roll from the terrain's slope, 1.73 m above the ground.
Eigen::Isometry3d sensor_pose(const World& world, const RouteSample& s, double mount_height);

// Renders one scan in the sensor frame, with SemanticKITTI labels
// (class | instance << 16). `scan_key` makes the noise of this scan unique.
void render_scan(const Scene& scene, const LidarParams& lidar, const Eigen::Isometry3d& pose, double time,
                 uint64_t scan_key, PointCloud* out);

}  // namespace segmap::sim
