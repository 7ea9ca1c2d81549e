#include "tools/sim/simulate.hpp"

#include <atomic>
#include <cstring>
#include <filesystem>
#include <map>
#include <mutex>
#include <thread>

#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/io/trajectory.hpp"
#include "tools/sim/random.hpp"

namespace segmap::sim {

bool OdometryDrift::IsValid(std::string* error) const {
  if (!(translation >= 0 && translation < 0.5)) { *error = "drift translation must be in [0, 0.5)"; return false; }
  if (!(yaw_deg_per_m >= 0 && yaw_deg_per_m < 10)) { *error = "drift yaw must be in [0, 10) deg/m"; return false; }
  return true;
}

std::vector<RobotPlan> plan_robots(const World& world, const SimParams& params) {
  std::vector<RobotPlan> plans;
  const size_t n = params.last_frame - params.first_frame;
  const size_t per = n / static_cast<size_t>(params.robots);
  for (int r = 0; r < params.robots; ++r) {
    RobotPlan plan;
    plan.robot = r;
    const size_t a = params.first_frame + per * r;
    const size_t b = r + 1 == params.robots ? params.last_frame : a + per;
    // Per-robot biases: scale error and heading drift of random sign, plus noise.
    Rng rng(hash_combine(world.params.seed, 0x0D0 + r));
    const double scale = 1.0 + (rng.chance(0.5) ? 1 : -1) * params.drift.translation;
    const double yaw_rate = (rng.chance(0.5) ? 1 : -1) * params.drift.yaw_deg_per_m * M_PI / 180.0;
    Eigen::Isometry3d odom = Eigen::Isometry3d::Identity();
    for (size_t f = a; f < b; ++f) {
      const RouteSample& s = world.route.samples[f];
      plan.frames.push_back(f);
      plan.truth.push_back(sensor_pose(world, s, params.lidar.mount_height_m));
      plan.times.push_back(s.time - world.route.samples[a].time);
      if (plan.truth.size() > 1) {
        const Eigen::Isometry3d delta = plan.truth[plan.truth.size() - 2].inverse() * plan.truth.back();
        const double dist = delta.translation().norm();
        Eigen::Isometry3d noisy = delta;
        noisy.translation() = delta.translation() * scale +
                              Eigen::Vector3d(rng.normal(), rng.normal(), 0) * 0.2 * params.drift.translation * dist;
        const double dyaw = yaw_rate * dist + rng.normal() * 0.2 * std::abs(yaw_rate) * dist;
        noisy.linear() = Eigen::AngleAxisd(dyaw, Eigen::Vector3d::UnitZ()).toRotationMatrix() * delta.linear();
        odom = odom * noisy;
      }
      plan.odometry.push_back(odom);
    }
    plans.push_back(std::move(plan));
  }
  return plans;
}

std::string world_json(const World& w) {
  JsonWriter j;
  j.begin_object().key("route").value(w.route.name).key("seed").value(w.params.seed).key("detail").value(w.params.detail == WorldDetail::kStreet ? "street" : "basic").key("objects").begin_array();
  for (const auto& o : w.objects) {
    const Eigen::Vector3f& p = o.placement.position;
    j.begin_object()
        .key("id").value(static_cast<uint64_t>(o.id))
        .key("class").value(static_cast<int>(o.semantic))
        .key("class_name").value(class_name(o.semantic))
        .key("kind").value(o.kind)
        .key("pose").begin_object().key("x").value(static_cast<double>(p.x())).key("y").value(static_cast<double>(p.y()))
        .key("z").value(static_cast<double>(p.z())).key("yaw").value(static_cast<double>(o.placement.yaw)).end_object()
        .key("box").begin_object().key("centre").array(o.box_centre.data(), o.box_centre.data() + 3)
        .key("size").begin_array().value(2.0 * o.box_half.x()).value(2.0 * o.box_half.y()).value(2.0 * o.box_half.z())
        .end_array().end_object();
    if (o.changes) {
      j.key("change").begin_object().key("time").value(o.change_time).key("removed").value(o.removed);
      if (!o.removed)
        j.key("moved_to").begin_object().key("x").value(static_cast<double>(o.moved_to.position.x()))
            .key("y").value(static_cast<double>(o.moved_to.position.y())).end_object();
      j.end_object();
    }
    if (o.moving)
      j.key("moving").begin_object().key("s0").value(o.s0).key("speed").value(o.speed).key("lane").value(o.lane)
          .end_object();
    j.end_object();
  }
  j.end_array().end_object();
  return j.str() + "\n";
}

namespace {

std::string frame_name(size_t i, const char* ext) {
  char b[32];
  std::snprintf(b, sizeof b, "%06zu%s", i, ext);
  return b;
}

}  // namespace

Result<SimSummary> simulate(const World& world, const SimParams& params, const std::string& out_dir,
                            const std::function<void(size_t, size_t)>& progress) {
  namespace fs = std::filesystem;
  std::string why;
  if (!params.lidar.IsValid(&why) || !params.drift.IsValid(&why)) return Error{"sim: " + why};
  if (params.last_frame > world.route.samples.size() || params.first_frame >= params.last_frame)
    return Error{"sim: frames [" + std::to_string(params.first_frame) + ", " + std::to_string(params.last_frame) +
                 ") outside the route's " + std::to_string(world.route.samples.size()) + " poses"};
  if (params.robots < 1 || static_cast<size_t>(params.robots) > params.last_frame - params.first_frame)
    return Error{"sim: need between 1 and one robot per frame"};
  const auto plans = plan_robots(world, params);
  const std::string objects = world_json(world);
  std::vector<std::string> dirs;
  for (const auto& plan : plans) {
    const fs::path dir = fs::path(out_dir) / ("robot_" + std::to_string(plan.robot));
    std::error_code ec;
    fs::create_directories(dir / "velodyne", ec);
    fs::create_directories(dir / "labels", ec);
    if (ec) return Error{dir.string() + ": cannot create: " + ec.message()};
    dirs.push_back(dir.string());
    std::string times;
    char buf[64];
    for (double t : plan.times) { std::snprintf(buf, sizeof buf, "%.6e\n", t); times += buf; }
    for (const auto& [name, text] : {std::pair<std::string, std::string>{"times.txt", times},
                                     {"calib.txt", "Tr: 1 0 0 0 0 1 0 0 0 0 1 0\n"}, {"world.json", objects}}) {
      auto s = write_file_atomically((dir / name).string(), text);
      if (!s) return Error{s.error()};
    }
    for (const auto& [name, poses] : {std::pair{"poses.txt", &plan.truth}, std::pair{"odometry.txt", &plan.odometry}}) {
      auto s = io::write_kitti_poses((dir / name).string(), *poses);
      if (!s) return Error{s.error()};
    }
  }

  // Every scan is one job; scans are independent and seeded by their route index.
  std::vector<std::pair<size_t, size_t>> jobs;  // (robot, index in robot)
  for (size_t r = 0; r < plans.size(); ++r)
    for (size_t k = 0; k < plans[r].frames.size(); ++k) jobs.emplace_back(r, k);
  const Scene scene(world);
  std::atomic<size_t> next{0}, done{0}, points{0};
  std::mutex mutex;
  std::string failure;
  auto worker = [&] {
    PointCloud cloud;
    std::string bytes;
    for (size_t j; (j = next.fetch_add(1)) < jobs.size();) {
      const auto [r, k] = jobs[j];
      const size_t f = plans[r].frames[k];
      render_scan(scene, params.lidar, plans[r].truth[k], world.route.samples[f].time,
                  hash_combine(world.params.seed, 0x5CA7 + f), &cloud);
      bytes.resize(cloud.size() * 16);
      for (size_t i = 0; i < cloud.size(); ++i) {
        const float v[4] = {cloud.x[i], cloud.y[i], cloud.z[i], cloud.intensity[i]};
        std::memcpy(bytes.data() + 16 * i, v, 16);
      }
      const std::string base = dirs[r] + "/";
      auto s1 = write_file_atomically(base + "velodyne/" + frame_name(k, ".bin"), bytes, /*durable=*/false);
      auto s2 = write_file_atomically(
          base + "labels/" + frame_name(k, ".label"),
          std::string_view(reinterpret_cast<const char*>(cloud.label.data()), cloud.label.size() * 4), false);
      points += cloud.size();
      std::lock_guard<std::mutex> lock(mutex);
      if (!s1 && failure.empty()) failure = s1.error();
      if (!s2 && failure.empty()) failure = s2.error();
      if (!failure.empty()) { next = jobs.size(); return; }
      if (progress) progress(++done, jobs.size());
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < std::max(1, params.threads); ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (!failure.empty()) return Error{failure};

  SimSummary sum;
  sum.scans = jobs.size();
  sum.points = points;
  std::map<std::string, size_t> by_class;
  for (const auto& o : world.objects) ++by_class[o.kind == "moving_car" ? "car (moving)" : class_name(o.semantic)];
  sum.objects_by_class.assign(by_class.begin(), by_class.end());
  const auto& s = world.route.samples;
  for (size_t i = params.first_frame; i < params.last_frame; ++i)
    for (size_t k = params.first_frame; k + 200 < i; ++k)
      if ((s[i].xy - s[k].xy).norm() < 5.0) { ++sum.revisit_frames; break; }
  return sum;
}

}  // namespace segmap::sim
