#pragma once
// A dataset from a freshly simulated built-in loop: `frames` scans of one
// robot in the world of `seed`, rendered into a temp folder (removed at exit)
// and turned into segment views by the front end on the ground truth.
#include "test_support.hpp"
#include "tools/dataset/dataset.hpp"
#include "tools/sim/simulate.hpp"

namespace segmap::test {

struct SimulatedDataset {
  sim::World world;
  dataset::Dataset data;
};

inline SimulatedDataset simulate_dataset(size_t frames, uint64_t seed, const std::string& name) {
  const sim::Route route = sim::loop_route(frames);
  sim::WorldParams wp;
  wp.seed = seed;
  auto world = sim::generate_world(route, wp);
  EXPECT_TRUE(world.ok()) << world.error();
  sim::SimParams p;
  p.first_frame = 0;
  p.last_frame = frames;
  p.threads = 2;
  p.world = wp;
  const std::string dir = temp_dir(name);
  EXPECT_TRUE(sim::simulate(*world, p, dir, nullptr).ok());
  SimulatedDataset out{std::move(*world), {}};
  const Status s = dataset::build_from_sequence(dir + "/robot_0", 0, 0, dataset::BuildParams{}, &out.data);
  EXPECT_TRUE(s.ok()) << s.error();
  return out;
}

}  // namespace segmap::test
