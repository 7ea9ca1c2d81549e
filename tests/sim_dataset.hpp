#pragma once
// Simulated data for tests, rendered into temp folders (removed at exit):
// robots driving a route in the world of a seed, and a dataset of segment
// views built from one of them by the front end on the ground truth.
#include "test_support.hpp"
#include "tools/dataset/dataset.hpp"
#include "tools/sim/simulate.hpp"

namespace segmap::test {

struct SimulatedDataset {
  sim::World world;
  dataset::Dataset data;
};

// Renders `robots` robots splitting frames [first, last) of the world's
// route into a temp folder; returns each robot's folder.
inline std::vector<std::string> render_robots(const sim::World& world, const sim::WorldParams& wp, size_t first,
                                              size_t last, int robots, const std::string& name) {
  sim::SimParams p;
  p.first_frame = first;
  p.last_frame = last;
  p.robots = robots;
  p.threads = 2;
  p.world = wp;
  const std::string dir = temp_dir(name);
  EXPECT_TRUE(sim::simulate(world, p, dir, nullptr).ok());
  std::vector<std::string> dirs;
  for (int r = 0; r < robots; ++r) dirs.push_back(dir + "/robot_" + std::to_string(r));
  return dirs;
}

// The same in a fresh world of `seed` along `route` (all of it when last is 0).
inline std::vector<std::string> simulate_robots(const sim::Route& route, uint64_t seed, int robots,
                                                const std::string& name, size_t first = 0, size_t last = 0) {
  sim::WorldParams wp;
  wp.seed = seed;
  auto world = sim::generate_world(route, wp);
  EXPECT_TRUE(world.ok()) << world.error();
  if (!world.ok()) return {};
  return render_robots(*world, wp, first, last ? last : route.samples.size(), robots, name);
}

inline SimulatedDataset simulate_dataset(size_t frames, uint64_t seed, const std::string& name) {
  const sim::Route route = sim::loop_route(static_cast<int>(frames));
  sim::WorldParams wp;
  wp.seed = seed;
  auto world = sim::generate_world(route, wp);
  EXPECT_TRUE(world.ok()) << world.error();
  const auto dirs = render_robots(*world, wp, 0, frames, 1, name);
  SimulatedDataset out{std::move(*world), {}};
  const Status s = dataset::build_from_sequence(dirs[0], 0, 0, dataset::BuildParams{}, &out.data);
  EXPECT_TRUE(s.ok()) << s.error();
  return out;
}

}  // namespace segmap::test
