#pragma once
// The street-detail world's content (WorldDetail::kStreet): one candidate
// placement, chosen by the zone it falls in, as the basic world does but with
// what the comparison with real KITTI scans showed it lacks (docs/sim.md).
#include <Eigen/Core>

#include "tools/sim/placer.hpp"

namespace segmap::sim {

// Places what fits at `p` (nearest road point `near`) in the street world, or
// nothing; `t_end` is the route's last time (for objects that change).
void place_street_candidate(Placer& placer, Rng& rng, const Eigen::Vector2d& p, const Road::Nearest& near,
                            double t_end);

// The objects, in their own frames (origin on the ground, x along the yaw).
void make_street_vehicle(Rng& rng, Object* o);  // saloon, hatchback, estate, SUV, van or lorry
void make_street_tree(Rng& rng, Object* o);     // a crown of several lobes, or a conifer's tiers
void make_hedge(Rng& rng, float length, Object* o);
void make_person(Rng& rng, Object* o);
void make_bicycle(Rng& rng, Object* o);
void make_street_building(Rng& rng, const Eigen::Vector2f& size, Object* o);

}  // namespace segmap::sim
