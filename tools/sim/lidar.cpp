#include "tools/sim/lidar.hpp"

#include <cmath>

#include "tools/sim/random.hpp"

namespace segmap::sim {

bool LidarParams::IsValid(std::string* error) const {
  if (elevations_deg.empty() || elevations_deg.size() > 512) { *error = "a sensor needs 1 to 512 beams"; return false; }
  for (float e : elevations_deg)
    if (!(e > -90.f && e < 90.f)) { *error = "beam elevations must lie in (-90, 90) degrees"; return false; }
  if (azimuth_steps < 16 || azimuth_steps > 100000) { *error = "azimuth_steps must be in [16, 100000]"; return false; }
  if (!(rate_hz >= 1 && rate_hz <= 100)) { *error = "rate_hz must be in [1, 100]"; return false; }
  if (!(max_range_m > min_range_m && min_range_m >= 0)) { *error = "need 0 <= min_range_m < max_range_m"; return false; }
  if (!(range_noise_m >= 0 && dropout >= 0 && dropout < 1)) { *error = "noise must be >= 0, dropout in [0, 1)"; return false; }
  return true;
}

const std::vector<float>& hdl64_elevations_deg() {
  static const std::vector<float> e = [] {
    std::vector<float> v;
    for (int i = 0; i < 32; ++i) v.push_back(2.0f - i * (10.33f / 31.f));          // upper block
    for (int i = 0; i < 32; ++i) v.push_back(-8.83f - i * ((24.8f - 8.83f) / 31.f));  // lower block
    return v;
  }();
  return e;
}

Scene::Scene(const World& world) : world_(world) {
  std::vector<Primitive> prims;
  for (uint32_t i = 0; i < world.objects.size(); ++i) {
    const Object& o = world.objects[i];
    if (o.moving || o.changes) dynamic_objects_.push_back(i);
    else place_parts(o, o.placement, &prims);
  }
  static_grid_ = PrimitiveGrid(std::move(prims), 4.f);
}

PrimitiveGrid Scene::dynamic_grid(double t, const Eigen::Vector3d& where, double radius) const {
  std::vector<Primitive> prims;
  for (uint32_t i : dynamic_objects_) {
    const Object& o = world_.objects[i];
    Placement at;
    if (!placement_at(world_, o, t, &at)) continue;
    const double d = (at.position.head<2>().cast<double>() - where.head<2>()).norm();
    // Beyond range, or so close that the sensor would sit inside it.
    if (d > radius + 10 || d < 2.5) continue;
    place_parts(o, at, &prims);
  }
  return PrimitiveGrid(std::move(prims), 8.f);
}

Eigen::Isometry3d sensor_pose(const World& world, const RouteSample& s, double mount_height) {
  const float x = static_cast<float>(s.xy.x()), y = static_cast<float>(s.xy.y());
  const Eigen::Vector2f fwd(std::cos(static_cast<float>(s.yaw)), std::sin(static_cast<float>(s.yaw)));
  const Eigen::Vector2f left(-fwd.y(), fwd.x());
  // Slope over the vehicle's wheelbase-sized footprint (ignores the curb: the car stays on the road).
  const float h = 1.5f;
  auto ground = [&](const Eigen::Vector2f& q) { return world.terrain.height(q.x(), q.y()); };
  const Eigen::Vector2f c(x, y);
  const float slope_fwd = (ground(c + h * fwd) - ground(c - h * fwd)) / (2 * h);
  const float slope_left = (ground(c + 0.8f * left) - ground(c - 0.8f * left)) / 1.6f;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(s.yaw, Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(-std::atan(slope_fwd), Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(std::atan(slope_left), Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, ground(c)) + T.linear() * Eigen::Vector3d(0, 0, mount_height);
  return T;
}

void render_scan(const Scene& scene, const LidarParams& lidar, const Eigen::Isometry3d& pose, double time,
                 uint64_t scan_key, PointCloud* out) {
  out->clear();
  const auto& elev = lidar.elevations_deg;
  const int beams = static_cast<int>(elev.size());
  out->reserve(static_cast<size_t>(beams) * lidar.azimuth_steps);
  const PrimitiveGrid dynamic = scene.dynamic_grid(time, pose.translation(), lidar.max_range_m);
  std::vector<uint32_t> stamp_static(scene.static_grid().primitives().size(), UINT32_MAX);
  std::vector<uint32_t> stamp_dynamic(dynamic.primitives().size(), UINT32_MAX);
  const Eigen::Matrix3f R = pose.linear().cast<float>();
  const Eigen::Vector3f o = pose.translation().cast<float>();
  const float t_max = static_cast<float>(lidar.max_range_m);
  std::vector<float> sin_e(beams), cos_e(beams);
  for (int b = 0; b < beams; ++b) {
    sin_e[b] = std::sin(elev[b] * static_cast<float>(M_PI) / 180.f);
    cos_e[b] = std::cos(elev[b] * static_cast<float>(M_PI) / 180.f);
  }
  const Terrain& terrain = scene.world().terrain;
  const float ground_at_o = terrain.height(o.x(), o.y());
  uint32_t ray_id = 0;
  // Column by column, beams top to bottom: the ring order of a real spinning sensor.
  for (int a = 0; a < lidar.azimuth_steps; ++a) {
    const float az = 2.f * static_cast<float>(M_PI) * a / lidar.azimuth_steps;
    const float ca = std::cos(az), sa = std::sin(az);
    for (int b = 0; b < beams; ++b, ++ray_id) {
      const uint64_t key = hash_combine(scan_key, ray_id);
      Rng rng(key);
      if (rng.chance(lidar.dropout)) continue;
      const Eigen::Vector3f ds(cos_e[b] * ca, cos_e[b] * sa, sin_e[b]);
      const Eigen::Vector3f d = R * ds;
      Hit hit;
      float best = t_max;
      bool any = false;
      float tg;
      if (intersect_terrain(terrain, o, ground_at_o, d, t_max, &tg)) {
        const Eigen::Vector3f g = o + tg * d;
        best = tg;
        any = true;
        hit.t = tg;
        hit.semantic = terrain.ground_class(g.x(), g.y());
        hit.instance = 0;
        hit.reflectivity = hit.semantic == kRoad ? 0.15f : 0.3f;
        hit.cos_incidence = std::abs(d.z());
      }
      Hit h2;
      if (scene.static_grid().cast(o, d, best, key, &stamp_static, ray_id, &h2)) { hit = h2; best = h2.t; any = true; }
      if (dynamic.cast(o, d, best, key, &stamp_dynamic, ray_id, &h2)) { hit = h2; best = h2.t; any = true; }
      if (!any) continue;
      // Glass: most rays pass or glance off without a return; a quarter come back weak from the pane.
      if (hit.reflectivity <= 0.f) {
        if (!rng.chance(0.25)) continue;
        hit.reflectivity = 0.05f;
      }
      const float range = hit.t + static_cast<float>(lidar.range_noise_m * rng.normal());
      if (range < lidar.min_range_m || range > lidar.max_range_m) continue;
      const Eigen::Vector3f p = range * ds;
      const float intensity = std::clamp(hit.reflectivity * (0.3f + 0.7f * hit.cos_incidence), 0.f, 1.f);
      out->push_back(p.x(), p.y(), p.z(), intensity);
      out->label.push_back(static_cast<uint32_t>(hit.semantic) | (hit.instance << 16));
    }
  }
}

}  // namespace segmap::sim
