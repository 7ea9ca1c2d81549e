#pragma once
// Ray casting against the world's primitives through a uniform 2-D grid
// (outdoor scenes are spread in x-y, shallow in z), plus the terrain.
#include <vector>

#include "tools/sim/world.hpp"

namespace segmap::sim {

struct Hit {
  float t = 0.f;           // distance along the (unit) ray
  float cos_incidence = 1.f;
  uint16_t semantic = 0;
  uint32_t instance = 0;   // 0 for the ground
  float reflectivity = 0.f;
};

// Primitives bucketed into square cells by their bounding circles.
class PrimitiveGrid {
 public:
  PrimitiveGrid() = default;
  PrimitiveGrid(std::vector<Primitive> prims, float cell);
  // Nearest hit in (0, t_max) or false. `ray_key` seeds the porous draws;
  // `stamp` is per-thread mailbox scratch (sized to primitives()).
  bool cast(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float t_max, uint64_t ray_key,
            std::vector<uint32_t>* stamp, uint32_t ray_id, Hit* hit) const;
  const std::vector<Primitive>& primitives() const { return prims_; }

 private:
  std::vector<Primitive> prims_;
  std::vector<Eigen::Vector2f> turn_;  // (cos, sin) of each primitive's -yaw: most of a cast's trigonometry
  float cell_ = 4.f;
  Eigen::Vector2f origin_ = Eigen::Vector2f::Zero();
  int nx_ = 0, ny_ = 0;
  std::vector<uint32_t> begin_, items_;  // CSR
};

// One primitive: entry distance in (t_min, t_max), false on a miss.
bool intersect(const Primitive& p, const Eigen::Vector3f& o, const Eigen::Vector3f& d, float t_max, uint64_t ray_key,
               float* t, float* cos_incidence);

// First crossing of the terrain along a downward ray within t_max.
// `ground_at_o`: terrain.height(o.x(), o.y()), the same for every ray of a
// scan (a fifth of a ray's terrain evaluations when computed per ray).
bool intersect_terrain(const Terrain& terrain, const Eigen::Vector3f& o, float ground_at_o, const Eigen::Vector3f& d,
                       float t_max, float* t);

}  // namespace segmap::sim
