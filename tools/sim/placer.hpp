#pragma once
// Placing a world's objects: each placement's footprint circle must be free of
// the earlier ones (kept per 20 m cell), objects stand on the terrain, and ids
// are given in the order of placement.
#include <cmath>
#include <map>
#include <utility>
#include <vector>

#include "tools/sim/random.hpp"
#include "tools/sim/world.hpp"

namespace segmap::sim {

class Placer {
 public:
  explicit Placer(World* world) : world_(*world) {}

  bool free_at(const Eigen::Vector2f& c, float r) const {
    const Key k = key(c);
    for (int dx = -2; dx <= 2; ++dx)
      for (int dy = -2; dy <= 2; ++dy) {
        auto it = placed_.find({k.first + dx, k.second + dy});
        if (it == placed_.end()) continue;
        for (const auto& q : it->second)
          if ((q.centre - c).norm() < q.radius + r) return false;
      }
    return true;
  }
  void reserve(const Eigen::Vector2f& c, float r) { placed_[key(c)].push_back({c, r}); }

  Placement stand(const Eigen::Vector2d& xy, float yaw) const {
    Placement at;
    at.position = Eigen::Vector3f(static_cast<float>(xy.x()), static_cast<float>(xy.y()),
                                  world_.terrain.height(static_cast<float>(xy.x()), static_cast<float>(xy.y())));
    at.yaw = yaw;
    return at;
  }
  // Places o at `at` if the circle (centre, radius) is free of earlier objects.
  bool add(Object& o, const Placement& at, const Eigen::Vector2f& centre, float radius) {
    if (!free_at(centre, radius)) return false;
    reserve(centre, radius);
    add_touching(o, at);
    return true;
  }
  bool add_here(Object& o, const Eigen::Vector2d& xy, float yaw, float radius) {
    return add(o, stand(xy, yaw), xy.cast<float>(), radius);
  }
  // Places o without a footprint check or reservation: things that stand
  // against others (a hedge along a wall, a bush before a facade).
  void add_touching(Object& o, const Placement& at) {
    o.placement = at;
    o.id = static_cast<uint32_t>(world_.objects.size() + 1);
    world_.objects.push_back(std::move(o));
  }

  const World& world() const { return world_; }

 private:
  using Key = std::pair<int, int>;
  struct Circle {
    Eigen::Vector2f centre;
    float radius;
  };
  static constexpr double kCell = 20.0;
  static Key key(const Eigen::Vector2f& c) {
    return {static_cast<int>(std::floor(c.x() / kCell)), static_cast<int>(std::floor(c.y() / kCell))};
  }
  World& world_;
  std::map<Key, std::vector<Circle>> placed_;
};

// A parked car (its parts already made) on the parking lane by `near`, turned
// either way; with probability change_fraction it is removed or moved along the
// curb at a random time of the route (room reserved for both stands).
void park(Placer& placer, Rng& rng, Object& o, const Road::Nearest& near, double t_end);

// The line of a building's front (at section setback 0), in the world's x-y.
struct Frontage {
  Eigen::Vector2d middle, along, normal;  // normal: away from the road
  float length = 0;
};
// A building of `make` behind the sidewalk by `near`, its facade towards the
// road; false when its footprint would reach the sidewalk or touch an earlier
// object. `frontage`, if given, receives where its front stands.
bool place_building(Placer& placer, Rng& rng, const Road::Nearest& near,
                    void (*make)(Rng&, const Eigen::Vector2f&, Object*), Frontage* frontage);

}  // namespace segmap::sim
