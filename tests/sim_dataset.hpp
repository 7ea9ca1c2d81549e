#pragma once
// Simulated data for tests, rendered into temp folders (removed at exit):
// robots driving a route in the world of a seed, and a dataset of segment
// views built from one of them by the front end on the ground truth.
#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "test_support.hpp"
#include "tools/dataset/dataset.hpp"
#include "tools/sim/simulate.hpp"

namespace segmap::test {

struct SimulatedDataset {
  sim::World world;
  dataset::Dataset data;
};

// Whether a render may be shared with other tests of the same ctest run.
enum class Render { kOwn, kShared };

// What names a render's bytes: the simulator is deterministic (Sim.SameSeed...),
// so the route's samples, the world's parameters and the frames and robots do.
inline std::string render_key(const sim::Route& route, const sim::SimParams& p) {
  static_assert(sizeof(sim::WorldParams) == 72, "a new world parameter: add it to the render key");
  static_assert(sizeof(sim::LidarParams) == 112 && sizeof(sim::OdometryDrift) == 16,
                "a new sensor or drift parameter: add it to the render key");
  uint64_t h = 1469598103934665603ull;  // FNV-1a
  auto mix = [&](const void* data, size_t n) {
    for (size_t i = 0; i < n; ++i) h = (h ^ static_cast<const unsigned char*>(data)[i]) * 1099511628211ull;
  };
  for (const auto& s : route.samples) {
    const double v[4] = {s.xy.x(), s.xy.y(), s.yaw, s.time};
    mix(v, sizeof v);
  }
  const sim::WorldParams& w = p.world;
  const double wd[7] = {w.road_half_width_m, w.sidewalk_width_m, w.curb_height_m, w.content_radius_m,
                        w.parked_car_probability, w.change_fraction, w.moving_car_spacing_m};
  mix(&w.seed, sizeof w.seed);
  mix(&w.detail, sizeof w.detail);
  mix(wd, sizeof wd);
  const double ld[6] = {p.lidar.max_range_m, p.lidar.min_range_m, p.lidar.range_noise_m, p.lidar.dropout,
                        p.lidar.mount_height_m, p.lidar.rate_hz};
  mix(p.lidar.elevations_deg.data(), p.lidar.elevations_deg.size() * sizeof(float));
  mix(&p.lidar.azimuth_steps, sizeof p.lidar.azimuth_steps);
  mix(ld, sizeof ld);
  const double dd[2] = {p.drift.translation, p.drift.yaw_deg_per_m};
  mix(dd, sizeof dd);
  const uint64_t frames[3] = {p.first_frame, p.last_frame, static_cast<uint64_t>(p.robots)};
  mix(frames, sizeof frames);
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
  return hex;
}

// Renders `robots` robots splitting frames [first, last) of the world's
// route; returns each robot's folder.
// kOwn: into a temp folder of this process. kShared, under ctest: into the
// run's render cache (SEGMAP_TEST_WORLDS, emptied before and after the run by
// the test_worlds fixture), where the first test to ask renders it and the
// others, in other processes, wait for it and read it: several tests drive
// the same world, and rendering is most of their time on 2 cores. Shared
// renders are read only.
inline std::vector<std::string> render_robots(const sim::World& world, size_t first, size_t last, int robots,
                                              const std::string& name, Render sharing = Render::kOwn) {
  sim::SimParams p;
  p.first_frame = first;
  p.last_frame = last;
  p.robots = robots;
  p.threads = 2;
  p.world = world.params;
  const char* cache = std::getenv("SEGMAP_TEST_WORLDS");
  std::string dir;
  if (sharing == Render::kShared && cache && *cache) {
    std::filesystem::create_directories(cache);
    dir = std::string(cache) + "/" + render_key(world.route, p);
    const int lock = ::open((dir + ".lock").c_str(), O_CREAT | O_RDWR | O_CLOEXEC, 0644);
    EXPECT_GE(lock, 0) << dir << ".lock: " << std::strerror(errno);
    if (lock >= 0) {
      EXPECT_EQ(::flock(lock, LOCK_EX), 0) << std::strerror(errno);
    }
    if (!std::filesystem::exists(dir)) {
      // Complete or absent: a render that died half-way is never renamed.
      const std::string partial = dir + ".partial";
      std::filesystem::remove_all(partial);
      EXPECT_TRUE(sim::simulate(world, p, partial, nullptr).ok());
      std::filesystem::rename(partial, dir);
    }
    if (lock >= 0) ::close(lock);  // releases the lock
  } else {
    dir = temp_dir(name);
    EXPECT_TRUE(sim::simulate(world, p, dir, nullptr).ok());
  }
  std::vector<std::string> dirs;
  for (int r = 0; r < p.robots; ++r) dirs.push_back(dir + "/robot_" + std::to_string(r));
  return dirs;
}

// The same in a fresh world of `seed` along `route` (all of it when last is 0).
inline std::vector<std::string> simulate_robots(const sim::Route& route, uint64_t seed, int robots,
                                                const std::string& name, size_t first = 0, size_t last = 0,
                                                Render sharing = Render::kOwn) {
  sim::WorldParams wp;
  wp.seed = seed;
  auto world = sim::generate_world(route, wp);
  EXPECT_TRUE(world.ok()) << world.error();
  if (!world.ok()) return {};
  return render_robots(*world, first, last ? last : route.samples.size(), robots, name, sharing);
}

// Five robots in one world (seed 7) on the real KITTI 00 route, each on a
// stretch that another one drives too, at another time (the route's
// revisits: 1559-1641 passes 113-204 again, 2432-2470 passes 382-413,
// 3274-3394 passes 2342-2445, 3434-3550 passes 431-580, 4437- passes the
// start): 1361 scans. Robot 0's render is shared (the ICP test reads it).
inline std::vector<std::string> kitti_revisit_robots(const sim::Route& kitti00, int only_robot = -1) {
  sim::WorldParams wp;
  wp.seed = 7;
  auto world = sim::generate_world(kitti00, wp);
  EXPECT_TRUE(world.ok()) << world.error();
  if (!world.ok()) return {};
  const std::pair<size_t, size_t> stretches[] = {{0, 500}, {1500, 1700}, {2300, 2500}, {3250, 3550}, {4380, 4541}};
  std::vector<std::string> dirs;
  for (int r = 0; r < 5; ++r) {
    if (only_robot >= 0 && r != only_robot) continue;
    dirs.push_back(render_robots(*world, stretches[r].first, stretches[r].second, 1,
                                 "kitti_revisit_" + std::to_string(r), r == 0 ? Render::kShared : Render::kOwn)[0]);
  }
  return dirs;
}

inline SimulatedDataset simulate_dataset(size_t frames, uint64_t seed, const std::string& name,
                                         Render sharing = Render::kOwn) {
  const sim::Route route = sim::loop_route(static_cast<int>(frames));
  sim::WorldParams wp;
  wp.seed = seed;
  auto world = sim::generate_world(route, wp);
  EXPECT_TRUE(world.ok()) << world.error();
  const auto dirs = render_robots(*world, 0, frames, 1, name, sharing);
  SimulatedDataset out{std::move(*world), {}};
  const Status s = dataset::build_from_sequence(dirs[0], 0, 0, dataset::BuildParams{}, &out.data);
  EXPECT_TRUE(s.ok()) << s.error();
  return out;
}

}  // namespace segmap::test
