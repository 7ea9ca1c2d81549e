#pragma once
// A synthetic urban world generated around a route, deterministic from a seed.
// Content is a function of position and seed (generated per 20 m cell in a
// fixed order), never of which frames get rendered; only parked cars meant to
// change and the moving cars depend on time.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "tools/sim/route.hpp"

namespace segmap::sim {

// SemanticKITTI class ids.
enum SemanticClass : uint16_t {
  kCar = 10, kBicycle = 11, kTruck = 18, kPerson = 30, kRoad = 40, kSidewalk = 48, kBuilding = 50, kFence = 51,
  kVegetation = 70, kTrunk = 71, kTerrain = 72, kPole = 80, kTrafficSign = 81, kOther = 99,
};
const char* class_name(uint16_t semantic);

// A solid (or porous, density > 0: returns per metre of travel inside) shape.
struct Primitive {
  enum class Shape : uint8_t { kBox, kCylinder, kEllipsoid };
  Shape shape = Shape::kBox;
  Eigen::Vector3f centre = Eigen::Vector3f::Zero();
  float yaw = 0.f;                                 // about z
  Eigen::Vector3f half = Eigen::Vector3f::Ones();  // box half sizes; cylinder (r, r, half height); ellipsoid radii
  float density = 0.f;
  float reflectivity = 0.5f;  // 0: glass, which returns nothing (the ray ends there)
  uint16_t semantic = kOther;
  uint32_t instance = 0;
  float bound_radius() const { return half.norm(); }
};

// Parts are given in the object's frame (origin on the ground, x along yaw).
struct Placement {
  Eigen::Vector3f position = Eigen::Vector3f::Zero();
  float yaw = 0.f;
};

struct Object {
  uint32_t id = 0;  // instance id in the labels (1..65535)
  uint16_t semantic = kOther;
  std::string kind;  // "building", "parked_car", "moving_car", "tree", ...
  Placement placement;
  Eigen::Vector3f box_centre = Eigen::Vector3f::Zero();  // object frame
  Eigen::Vector3f box_half = Eigen::Vector3f::Zero();
  std::vector<Primitive> parts;  // object frame
  // Parked cars meant to change between passes: from change_time on the car
  // is gone (removed) or stands at `moved_to`.
  bool changes = false;
  double change_time = 0.0;
  bool removed = false;
  Placement moved_to;
  // Moving cars drive along the route at `speed` (m/s, negative = against it)
  // with a lateral offset `lane` (m, left positive), from arc length s0.
  bool moving = false;
  double s0 = 0.0, speed = 0.0, lane = 0.0;
};

// How much a world holds. kBasic: free-standing objects, each clear of the
// others by 0.8 m (a segment never spans two). kStreet: what real streets show
// and the basic world lacks (docs/sim.md, "Street detail"): irregular tree
// crowns, hedges and bushes against walls and fences, glazed and corniced
// facades, cars with wheels and windows, lorries, pedestrians, bicycles, lamps.
enum class WorldDetail : uint8_t { kBasic, kStreet };

struct WorldParams {
  uint64_t seed = 7;
  WorldDetail detail = WorldDetail::kBasic;
  double road_half_width_m = 5.5;  // driving lanes +-3.2 m, parking lane to 5.5 m
  double sidewalk_width_m = 2.5;
  double curb_height_m = 0.15;
  double content_radius_m = 45.0;   // objects up to this far from the road
  double parked_car_probability = 0.7;
  double change_fraction = 0.3;     // parked cars moved or removed between passes
  double moving_car_spacing_m = 80.0;
  bool IsValid(std::string* error) const;
};

// The road: the route's centreline with arc lengths, and distance queries.
class Road {
 public:
  explicit Road(const Route& route);
  struct Nearest {
    double distance = 1e18;
    Eigen::Vector2d foot = Eigen::Vector2d::Zero();
    Eigen::Vector2d direction = Eigen::Vector2d::UnitX();
    double side = 1.0;  // +1 left of the direction of travel, -1 right
  };
  Nearest nearest(const Eigen::Vector2d& p, double max_distance) const;
  // Point and heading at arc length s (wrapped to the route length).
  void at(double s, Eigen::Vector2d* point, double* heading) const;
  double length() const { return cumulative_.back(); }
  const std::vector<Eigen::Vector2d>& points() const { return points_; }
  Eigen::AlignedBox2d bounds() const { return bounds_; }

 private:
  std::vector<Eigen::Vector2d> points_;
  std::vector<double> cumulative_;
  Eigen::AlignedBox2d bounds_;
  double cell_ = 10.0;
  Eigen::Vector2i cells_;
  std::vector<uint32_t> cell_begin_, cell_segments_;  // CSR: segments per cell
};

// Ground: a gentle heightfield plus a curb where the road ends.
class Terrain {
 public:
  Terrain(const Road& road, const WorldParams& params);
  float height(float x, float y) const;
  uint16_t ground_class(float x, float y) const;
  float road_distance(float x, float y) const;  // capped at kFar beyond 12 m

  static constexpr float kFar = 12.75f;

 private:
  float smooth_height(float x, float y) const;
  // The raster is stored in 16 x 16 tiles (256 bytes, 4 cache lines): a scan
  // reads it ~10 times per ray all around the sensor, and row-major rows of a
  // kilometre-wide route lie pages apart.
  static constexpr int kTile = 16;
  size_t cell(int x, int y) const {
    return (static_cast<size_t>(y / kTile) * tiles_x_ + static_cast<size_t>(x / kTile)) * (kTile * kTile) +
           static_cast<size_t>(y % kTile) * kTile + static_cast<size_t>(x % kTile);
  }
  WorldParams params_;
  std::array<float, 3> amp_{}, kx_{}, ky_{}, phase_{};
  Eigen::Vector2f origin_;
  // A power of two: dividing by it, as the lookups do, is multiplying by 4.
  static constexpr float kRes = 0.25f;
  int nx_ = 0, ny_ = 0, tiles_x_ = 0;
  std::vector<uint8_t> distance_;  // 0.05 m units, 255 = far; tiled (cell())
};

struct World {
  WorldParams params;
  Route route;
  Road road;
  Terrain terrain;
  std::vector<Object> objects;
  World(const Route& r, const WorldParams& p);
};

// Builds the world around the whole route. Errors if it would need more than
// 65535 instance ids.
Result<World> generate_world(const Route& route, const WorldParams& params);

// Primitives of an object in the world frame for a placement.
void place_parts(const Object& o, const Placement& at, std::vector<Primitive>* out);
// Where an object stands at time t; false when it is absent then.
bool placement_at(const World& w, const Object& o, double t, Placement* at);

// Signed distance from p to a primitive's surface (negative inside).
float signed_distance(const Primitive& p, const Eigen::Vector3f& point);

}  // namespace segmap::sim
