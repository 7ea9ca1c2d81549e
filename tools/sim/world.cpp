#include "tools/sim/world.hpp"

#include <algorithm>
#include <cmath>
#include <map>

#include <Eigen/Geometry>

#include "tools/sim/placer.hpp"
#include "tools/sim/random.hpp"
#include "tools/sim/shapes.hpp"
#include "tools/sim/street.hpp"

namespace segmap::sim {

const char* class_name(uint16_t s) {
  switch (s) {
    case kCar: return "car";
    case kBicycle: return "bicycle";
    case kTruck: return "truck";
    case kPerson: return "person";
    case kRoad: return "road";
    case kSidewalk: return "sidewalk";
    case kBuilding: return "building";
    case kFence: return "fence";
    case kVegetation: return "vegetation";
    case kTrunk: return "trunk";
    case kTerrain: return "terrain";
    case kPole: return "pole";
    case kTrafficSign: return "traffic-sign";
    default: return "other";
  }
}

bool WorldParams::IsValid(std::string* error) const {
  if (!(road_half_width_m >= 4.0 && road_half_width_m <= 20)) { *error = "road_half_width_m must be in [4, 20]"; return false; }
  if (!(change_fraction >= 0 && change_fraction <= 1)) { *error = "change_fraction must be in [0, 1]"; return false; }
  if (!(parked_car_probability >= 0 && parked_car_probability <= 1)) {
    *error = "parked_car_probability must be in [0, 1]";
    return false;
  }
  if (!(moving_car_spacing_m > 1)) { *error = "moving_car_spacing_m must be > 1"; return false; }
  return true;
}

// ---- Road ----

Road::Road(const Route& route) {
  for (const auto& s : route.samples)
    if (points_.empty() || (s.xy - points_.back()).norm() > 0.05) points_.push_back(s.xy);
  if (points_.size() < 2) points_.push_back(points_.back() + Eigen::Vector2d(1, 0));
  cumulative_.push_back(0);
  bounds_.setEmpty();
  for (size_t i = 0; i < points_.size(); ++i) {
    bounds_.extend(points_[i]);
    if (i > 0) cumulative_.push_back(cumulative_.back() + (points_[i] - points_[i - 1]).norm());
  }
  const Eigen::Vector2d size = bounds_.sizes();
  cells_ = Eigen::Vector2i(static_cast<int>(size.x() / cell_) + 1, static_cast<int>(size.y() / cell_) + 1);
  std::vector<std::vector<uint32_t>> lists(static_cast<size_t>(cells_.x()) * cells_.y());
  for (uint32_t i = 0; i + 1 < points_.size(); ++i) {
    Eigen::AlignedBox2d b(points_[i].cwiseMin(points_[i + 1]), points_[i].cwiseMax(points_[i + 1]));
    const Eigen::Vector2i lo = ((b.min() - bounds_.min()) / cell_).cast<int>();
    const Eigen::Vector2i hi = ((b.max() - bounds_.min()) / cell_).cast<int>();
    for (int x = lo.x(); x <= hi.x(); ++x)
      for (int y = lo.y(); y <= hi.y(); ++y) lists[static_cast<size_t>(y) * cells_.x() + x].push_back(i);
  }
  cell_begin_.push_back(0);
  for (const auto& l : lists) {
    cell_segments_.insert(cell_segments_.end(), l.begin(), l.end());
    cell_begin_.push_back(static_cast<uint32_t>(cell_segments_.size()));
  }
}

Road::Nearest Road::nearest(const Eigen::Vector2d& p, double max_distance) const {
  Nearest best;
  const Eigen::Vector2d rel = (p - bounds_.min()) / cell_;
  const int r = static_cast<int>(std::ceil(max_distance / cell_));
  const int cx = static_cast<int>(std::floor(rel.x())), cy = static_cast<int>(std::floor(rel.y()));
  for (int x = std::max(0, cx - r); x <= std::min(cells_.x() - 1, cx + r); ++x)
    for (int y = std::max(0, cy - r); y <= std::min(cells_.y() - 1, cy + r); ++y) {
      const size_t c = static_cast<size_t>(y) * cells_.x() + x;
      for (uint32_t k = cell_begin_[c]; k < cell_begin_[c + 1]; ++k) {
        const uint32_t i = cell_segments_[k];
        const Eigen::Vector2d a = points_[i], d = points_[i + 1] - points_[i];
        const double u = std::clamp((p - a).dot(d) / d.squaredNorm(), 0.0, 1.0);
        const Eigen::Vector2d foot = a + u * d;
        const double dist = (p - foot).norm();
        if (dist < best.distance) {
          best.distance = dist;
          best.foot = foot;
          best.direction = d.normalized();
          const double cross = best.direction.x() * (p - foot).y() - best.direction.y() * (p - foot).x();
          best.side = cross >= 0 ? 1.0 : -1.0;
        }
      }
    }
  return best;
}

void Road::at(double s, Eigen::Vector2d* point, double* heading) const {
  s = std::fmod(s, length());
  if (s < 0) s += length();
  const size_t i = std::min<size_t>(
      static_cast<size_t>(std::upper_bound(cumulative_.begin(), cumulative_.end(), s) - cumulative_.begin()),
      cumulative_.size() - 1);
  const size_t a = i == 0 ? 0 : i - 1;
  const Eigen::Vector2d d = points_[a + 1] - points_[a];
  const double u = (s - cumulative_[a]) / std::max(1e-9, cumulative_[a + 1] - cumulative_[a]);
  *point = points_[a] + u * d;
  *heading = std::atan2(d.y(), d.x());
}

// ---- Terrain ----

Terrain::Terrain(const Road& road, const WorldParams& params) : params_(params) {
  Rng rng(hash_combine(params.seed, 0x7E44A1));
  for (int k = 0; k < 3; ++k) {
    // Wavelengths 150-400 m, amplitudes 0.3-1.2 m: slopes of a few per cent.
    const double wavelength = rng.uniform(150, 400), theta = rng.uniform(0, 2 * M_PI);
    amp_[k] = static_cast<float>(rng.uniform(0.3, 1.2));
    kx_[k] = static_cast<float>(2 * M_PI / wavelength * std::cos(theta));
    ky_[k] = static_cast<float>(2 * M_PI / wavelength * std::sin(theta));
    phase_[k] = static_cast<float>(rng.uniform(0, 2 * M_PI));
  }
  // Distance-to-road raster around the route (within 12 m; farther is "far").
  const double margin = 140.0;
  origin_ = (road.bounds().min() - Eigen::Vector2d::Constant(margin)).cast<float>();
  const Eigen::Vector2d size = road.bounds().sizes() + Eigen::Vector2d::Constant(2 * margin);
  nx_ = static_cast<int>(size.x() / kRes) + 1;
  ny_ = static_cast<int>(size.y() / kRes) + 1;
  tiles_x_ = (nx_ + kTile - 1) / kTile;
  distance_.assign(static_cast<size_t>(tiles_x_) * ((ny_ + kTile - 1) / kTile) * kTile * kTile, 255);
  const auto& pts = road.points();
  const float reach = kFar;
  for (size_t i = 0; i + 1 < pts.size(); ++i) {
    const Eigen::Vector2f a = pts[i].cast<float>(), b = pts[i + 1].cast<float>();
    const Eigen::Vector2f d = b - a;
    const float len2 = std::max(1e-9f, d.squaredNorm());
    const Eigen::Vector2f lo = a.cwiseMin(b) - Eigen::Vector2f::Constant(reach), hi = a.cwiseMax(b) + Eigen::Vector2f::Constant(reach);
    const int x0 = std::max(0, static_cast<int>((lo.x() - origin_.x()) / kRes));
    const int x1 = std::min(nx_ - 1, static_cast<int>((hi.x() - origin_.x()) / kRes) + 1);
    const int y0 = std::max(0, static_cast<int>((lo.y() - origin_.y()) / kRes));
    const int y1 = std::min(ny_ - 1, static_cast<int>((hi.y() - origin_.y()) / kRes) + 1);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const Eigen::Vector2f p = origin_ + Eigen::Vector2f(x * kRes, y * kRes);
        const float u = std::clamp((p - a).dot(d) / len2, 0.f, 1.f);
        const float dist = (p - a - u * d).norm();
        const auto q = static_cast<uint8_t>(std::min(255.f, std::round(dist / 0.05f)));
        uint8_t& c = distance_[cell(x, y)];
        c = std::min(c, q);
      }
  }
}

float Terrain::road_distance(float x, float y) const {
  const float fx = (x - origin_.x()) / kRes, fy = (y - origin_.y()) / kRes;
  // Off the raster (or NaN) before truncating, so that truncation is floor:
  // std::floor is a call on baseline x86-64, and this runs ~10 times a ray.
  if (!(fx >= 0.f) || !(fy >= 0.f)) return kFar;
  const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
  if (ix + 1 >= nx_ || iy + 1 >= ny_) return kFar;
  const float u = fx - ix, v = fy - iy;
  auto at = [&](int a, int b) { return 0.05f * distance_[cell(a, b)]; };
  return (1 - v) * ((1 - u) * at(ix, iy) + u * at(ix + 1, iy)) + v * ((1 - u) * at(ix, iy + 1) + u * at(ix + 1, iy + 1));
}

float Terrain::smooth_height(float x, float y) const {
  float h = 0;
  for (int k = 0; k < 3; ++k) h += amp_[k] * std::sin(kx_[k] * x + ky_[k] * y + phase_[k]);
  return h;
}

float Terrain::height(float x, float y) const {
  const float d = road_distance(x, y);
  const float edge = static_cast<float>(params_.road_half_width_m);
  // The curb: a 10 cm wide ramp up to the sidewalk and everything beyond it.
  const float ramp = std::clamp((d - edge) / 0.1f, 0.f, 1.f);
  return smooth_height(x, y) + static_cast<float>(params_.curb_height_m) * ramp;
}

uint16_t Terrain::ground_class(float x, float y) const {
  const float d = road_distance(x, y);
  if (d <= params_.road_half_width_m) return kRoad;
  if (d <= params_.road_half_width_m + params_.sidewalk_width_m) return kSidewalk;
  return kTerrain;
}

World::World(const Route& r, const WorldParams& p) : params(p), route(r), road(route), terrain(road, params) {}

// ---- Objects ----
namespace {

// Car bodies: at least three shapes (sedan, hatchback, SUV, van), 3.5-5 m long.
void make_car(Rng& rng, Object* o) {
  const int shape = static_cast<int>(rng.uniform() * 4);
  const float L = static_cast<float>(shape == 1 ? rng.uniform(3.5, 4.1) : shape == 3 ? rng.uniform(4.5, 5.0) : rng.uniform(4.2, 4.9));
  const float W = static_cast<float>(rng.uniform(1.72, 1.95));
  const float refl = static_cast<float>(rng.uniform(0.2, 0.8));
  auto& p = o->parts;
  if (shape == 3) {  // van: tall box with a short bonnet
    p.push_back(box({0.35f, 0, 1.2f}, {0.5f * L - 0.35f, W / 2, 0.85f}, kCar, refl));
    p.push_back(box({-0.5f * L + 0.35f, 0, 0.75f}, {0.35f, W / 2, 0.4f}, kCar, refl));
  } else {
    const float body_h = shape == 2 ? 0.55f : 0.42f, cabin_h = shape == 2 ? 0.32f : 0.25f;
    const float body_z = 0.33f + body_h;
    p.push_back(box({0, 0, body_z}, {L / 2, W / 2, body_h}, kCar, refl));
    const float cabin_len = shape == 1 ? 0.34f * L : 0.27f * L;       // hatchback: long cabin to the rear
    const float cabin_x = shape == 1 ? -0.12f * L : shape == 2 ? -0.05f * L : -0.04f * L;
    p.push_back(box({cabin_x, 0, body_z + body_h + cabin_h}, {cabin_len, W / 2 - 0.08f, cabin_h}, kCar, refl * 0.6f));
  }
  o->semantic = kCar;
  o->box_half = Eigen::Vector3f(L / 2, W / 2, 0.9f);
  o->box_centre = Eigen::Vector3f(0, 0, 0.9f);
}

void make_tree(Rng& rng, Object* o) {
  const float trunk_h = static_cast<float>(rng.uniform(2.0, 4.0)), r = static_cast<float>(rng.uniform(0.12, 0.3));
  const Eigen::Vector3f crown(static_cast<float>(rng.uniform(1.5, 3.5)), 0, static_cast<float>(rng.uniform(1.5, 3.0)));
  const float cx = crown.x(), cz = crown.z();
  o->parts.push_back(cylinder({0, 0, trunk_h / 2 + 0.3f * cz / 2}, r, trunk_h / 2 + 0.3f * cz / 2, kTrunk, 0.4f));
  o->parts.push_back(ellipsoid({0, 0, trunk_h + 0.7f * cz}, {cx, cx, cz}, kVegetation, 0.3f, 1.5f));
  o->semantic = kVegetation;
  o->box_half = Eigen::Vector3f(cx, cx, 0.5f * (trunk_h + 1.7f * cz));
  o->box_centre = Eigen::Vector3f(0, 0, o->box_half.z());
}

void make_building(Rng& rng, const Eigen::Vector2f& size, Object* o) {
  // x along the road, -y towards it (the object's frame is turned so that the
  // facade faces -y). Facade sections step back by up to 1.2 m; balconies stick out.
  const float L = size.x(), D = size.y();
  const float H = static_cast<float>(rng.uniform(4, 25));
  const int sections = 2 + static_cast<int>(rng.uniform() * 3);
  const float refl = static_cast<float>(rng.uniform(0.3, 0.7));
  for (int s = 0; s < sections; ++s) {
    const float x0 = -L / 2 + L * s / sections, x1 = -L / 2 + L * (s + 1) / sections;
    const float setback = static_cast<float>(rng.uniform(0, 1.2));
    const float h = s == 0 ? H : static_cast<float>(std::clamp(H + rng.uniform(-3, 3), 4.0, 25.0));
    o->parts.push_back(box({(x0 + x1) / 2, setback / 2, h / 2}, {(x1 - x0) / 2, (D - setback) / 2, h / 2}, kBuilding, refl));
    for (float z = 3.f; z + 1.5f < h; z += 3.f)
      if (rng.chance(0.35)) {
        const float w = static_cast<float>(std::min<double>(rng.uniform(1.8, 3.0), (x1 - x0) * 0.8));
        o->parts.push_back(box({(x0 + x1) / 2, setback - D / 2 - 0.5f, z + 0.55f}, {w / 2, 0.5f, 0.55f}, kBuilding, refl));
      }
  }
  if (rng.chance(0.35)) {  // L shape: a wing behind one end
    const float wl = static_cast<float>(rng.uniform(4, L * 0.5)), wd = static_cast<float>(rng.uniform(4, 10));
    o->parts.push_back(box({L / 2 - wl / 2, D / 2 + wd / 2, H / 2}, {wl / 2, wd / 2, H / 2}, kBuilding, refl));
  }
  o->semantic = kBuilding;
  fit_box(o);
}

}  // namespace

void place_parts(const Object& o, const Placement& at, std::vector<Primitive>* out) {
  const float c = std::cos(at.yaw), s = std::sin(at.yaw);
  for (Primitive p : o.parts) {
    p.centre = at.position + Eigen::Vector3f(c * p.centre.x() - s * p.centre.y(), s * p.centre.x() + c * p.centre.y(),
                                             p.centre.z());
    p.yaw += at.yaw;
    p.instance = o.id;
    out->push_back(p);
  }
}

bool placement_at(const World& w, const Object& o, double t, Placement* at) {
  if (o.moving) {
    Eigen::Vector2d p;
    double heading;
    w.road.at(o.s0 + o.speed * t, &p, &heading);
    const Eigen::Vector2d left(-std::sin(heading), std::cos(heading));
    p += o.lane * left;
    at->position = Eigen::Vector3f(static_cast<float>(p.x()), static_cast<float>(p.y()),
                                   w.terrain.height(static_cast<float>(p.x()), static_cast<float>(p.y())));
    at->yaw = static_cast<float>(heading + (o.speed < 0 ? M_PI : 0.0));
    return true;
  }
  if (o.changes && t >= o.change_time) {
    if (o.removed) return false;
    *at = o.moved_to;
    return true;
  }
  *at = o.placement;
  return true;
}

void park(Placer& placer, Rng& rng, Object& o, const Road::Nearest& near, double t_end) {
  const WorldParams& params = placer.world().params;
  const Eigen::Vector2d normal = near.side * Eigen::Vector2d(-near.direction.y(), near.direction.x());
  const float road_yaw = static_cast<float>(std::atan2(near.direction.y(), near.direction.x()));
  o.kind = "parked_car";
  const Eigen::Vector2d at = near.foot + normal * (params.road_half_width_m - 1.15);
  const float yaw = road_yaw + (rng.chance(0.5) ? static_cast<float>(M_PI) : 0.f);
  float radius = o.box_half.head<2>().norm() + 0.4f;
  Eigen::Vector2d centre = at;
  if (rng.chance(params.change_fraction)) {
    o.changes = true;
    o.change_time = rng.uniform(0, std::max(1.0, t_end));
    o.removed = rng.chance(0.5);
    const double shift = (rng.chance(0.5) ? 1 : -1) * rng.uniform(1.5, 3.0);
    const Eigen::Vector2d b = at + shift * near.direction;
    o.moved_to = placer.stand(b, yaw);
    if (!o.removed) {  // reserve room for both stands
      radius += static_cast<float>(std::abs(shift)) / 2;
      centre = 0.5 * (at + b);
    }
  }
  placer.add(o, placer.stand(at, yaw), centre.cast<float>(), radius);
}

bool place_building(Placer& placer, Rng& rng, const Road::Nearest& near,
                    void (*make)(Rng&, const Eigen::Vector2f&, Object*), Frontage* frontage) {
  const World& w = placer.world();
  const double walk_end = w.params.road_half_width_m + w.params.sidewalk_width_m;
  const Eigen::Vector2d normal = near.side * Eigen::Vector2d(-near.direction.y(), near.direction.x());
  const Eigen::Vector2f size(static_cast<float>(rng.uniform(8, 20)), static_cast<float>(rng.uniform(8, 16)));
  // Facades line the street a few metres behind the sidewalk; the object's -y faces the road.
  const double front = walk_end + rng.uniform(1.0, 7.0);
  const Eigen::Vector2d centre = near.foot + normal * (front + size.y() / 2 + 0.6);
  const Eigen::Vector2d along = near.direction;
  for (double a : {-0.5, 0.5})
    for (double b : {-0.5, 0.5}) {
      const Eigen::Vector2d corner = centre + a * size.x() * along + b * size.y() * normal;
      if (w.road.nearest(corner, walk_end + 2).distance < walk_end + 0.5) return false;
    }
  Object o;
  make(rng, size, &o);
  o.kind = "building";
  // Object frame: x along the road, +y away from it.
  const float yaw = static_cast<float>(std::atan2(normal.y(), normal.x()) - M_PI / 2);
  const float radius = o.box_half.head<2>().norm() + 0.5f;
  // Sink the base to the lowest corner so the building never floats.
  float base = INFINITY;
  for (double a : {-0.5, 0.5})
    for (double b : {-0.5, 0.5}) {
      const Eigen::Vector2d q = centre + a * size.x() * along + b * size.y() * normal;
      base = std::min(base, w.terrain.height(static_cast<float>(q.x()), static_cast<float>(q.y())));
    }
  Placement at = placer.stand(centre, yaw);
  at.position.z() = base - 0.2f;
  if (!placer.add(o, at, centre.cast<float>(), radius)) return false;
  if (frontage) *frontage = {centre - normal * (size.y() / 2), along, normal, size.x()};
  return true;
}

Result<World> generate_world(const Route& route, const WorldParams& params) {
  std::string why;
  if (!params.IsValid(&why)) return Error{"world: " + why};
  if (route.samples.size() < 2) return Error{"world: the route needs at least 2 poses"};
  World w(route, params);
  const double cell = 20.0;
  // Cells within reach of the route, in a fixed (sorted) order.
  std::map<std::pair<int, int>, bool> cells;
  const int reach = static_cast<int>(std::ceil(params.content_radius_m / cell)) + 1;
  for (const auto& p : w.road.points()) {
    const int cx = static_cast<int>(std::floor(p.x() / cell)), cy = static_cast<int>(std::floor(p.y() / cell));
    for (int dx = -reach; dx <= reach; ++dx)
      for (int dy = -reach; dy <= reach; ++dy) cells[{cx + dx, cy + dy}] = true;
  }
  const double t_end = route.samples.back().time;
  const double road = params.road_half_width_m, walk_end = road + params.sidewalk_width_m;
  Placer placer(&w);
  auto add_here = [&](Object& o, const Eigen::Vector2d& xy, float yaw, float radius) {
    return placer.add_here(o, xy, yaw, radius);
  };
  for (const auto& [key, unused] : cells) {
    Rng rng(hash_combine(params.seed, hash_combine(static_cast<uint64_t>(key.first) * 73856093u,
                                                   static_cast<uint64_t>(key.second) * 19349663u)));
    // The street's clutter leaves less open ground (real KITTI 00: 67 % of a scan's returns on the
    // ground, the basic world 80 %: scripts/compare-sim-real).
    const int candidates = params.detail == WorldDetail::kStreet ? 20 : 14;
    for (int cand = 0; cand < candidates; ++cand) {
      const Eigen::Vector2d p((key.first + rng.uniform()) * cell, (key.second + rng.uniform()) * cell);
      const auto near = w.road.nearest(p, params.content_radius_m + 5);
      const double d = near.distance;
      const float road_yaw = static_cast<float>(std::atan2(near.direction.y(), near.direction.x()));
      const double kind = rng.uniform();
      Object o;
      if (params.detail == WorldDetail::kStreet) {
        place_street_candidate(placer, rng, p, near, t_end);
      } else if (d >= 3.4 && d < road) {
        if (kind >= params.parked_car_probability) continue;
        make_car(rng, &o);
        park(placer, rng, o, near, t_end);
      } else if (d >= road + 0.3 && d < walk_end - 0.2) {
        if (kind < 0.35) {
          make_tree(rng, &o);
          o.kind = "tree";
          add_here(o, p, 0.f, o.box_half.x() * 0.6f + 0.3f);
        } else if (kind < 0.6) {
          const float h = static_cast<float>(rng.uniform(4, 9)), r = static_cast<float>(rng.uniform(0.08, 0.15));
          o.parts.push_back(cylinder({0, 0, h / 2}, r, h / 2, kPole, 0.6f));
          o.semantic = kPole; o.kind = "pole";
          o.box_half = Eigen::Vector3f(r, r, h / 2); o.box_centre = Eigen::Vector3f(0, 0, h / 2);
          add_here(o, p, 0.f, 0.6f);
        } else if (kind < 0.75) {
          const float h = static_cast<float>(rng.uniform(2.2, 3.0));
          o.parts.push_back(cylinder({0, 0, h / 2}, 0.05f, h / 2, kPole, 0.6f));
          o.parts.push_back(box({0, 0, h + 0.3f}, {0.3f, 0.03f, 0.3f}, kTrafficSign, 0.95f));
          o.semantic = kTrafficSign; o.kind = "sign";
          o.box_half = Eigen::Vector3f(0.3f, 0.05f, (h + 0.6f) / 2); o.box_centre = Eigen::Vector3f(0, 0, (h + 0.6f) / 2);
          add_here(o, p, road_yaw, 0.7f);
        } else if (kind < 0.85) {
          o.parts.push_back(box({0, 0, 0.5f}, {0.3f, 0.3f, 0.5f}, kOther, 0.4f));
          o.semantic = kOther; o.kind = "bin";
          o.box_half = Eigen::Vector3f(0.3f, 0.3f, 0.5f); o.box_centre = Eigen::Vector3f(0, 0, 0.5f);
          add_here(o, p, road_yaw, 0.6f);
        } else {
          const Eigen::Vector3f r(static_cast<float>(rng.uniform(0.5, 1.1)), static_cast<float>(rng.uniform(0.5, 1.1)),
                                  static_cast<float>(rng.uniform(0.4, 0.9)));
          o.parts.push_back(ellipsoid({0, 0, r.z() * 0.8f}, r, kVegetation, 0.3f, 3.0f));
          o.semantic = kVegetation; o.kind = "bush";
          o.box_half = r; o.box_centre = Eigen::Vector3f(0, 0, r.z() * 0.8f);
          add_here(o, p, 0.f, std::max(r.x(), r.y()) + 0.2f);
        }
      } else if (d >= walk_end + 1.0 && d < params.content_radius_m) {
        if (kind < 0.55) {
          place_building(placer, rng, near, make_building, nullptr);
        } else if (kind < 0.65) {
          make_tree(rng, &o);
          o.kind = "tree";
          add_here(o, p, 0.f, o.box_half.x() + 0.3f);
        } else if (kind < 0.77) {
          const float len = static_cast<float>(rng.uniform(6, 15)), h = static_cast<float>(rng.uniform(1.0, 2.2));
          const float thick = rng.chance(0.5) ? 0.06f : 0.3f;
          o.parts.push_back(box({0, 0, h / 2}, {len / 2, thick / 2, h / 2}, kFence, thick < 0.1f ? 0.5f : 0.35f));
          o.semantic = kFence; o.kind = thick < 0.1f ? "fence" : "wall";
          o.box_half = Eigen::Vector3f(len / 2, thick / 2, h / 2); o.box_centre = Eigen::Vector3f(0, 0, h / 2);
          add_here(o, p, road_yaw, len / 2 + 0.3f);
        } else if (kind < 0.83) {
          const Eigen::Vector3f r(static_cast<float>(rng.uniform(0.6, 1.5)), static_cast<float>(rng.uniform(0.6, 1.5)),
                                  static_cast<float>(rng.uniform(0.5, 1.2)));
          o.parts.push_back(ellipsoid({0, 0, r.z() * 0.8f}, r, kVegetation, 0.3f, 3.0f));
          o.semantic = kVegetation; o.kind = "bush";
          o.box_half = r; o.box_centre = Eigen::Vector3f(0, 0, r.z() * 0.8f);
          add_here(o, p, 0.f, std::max(r.x(), r.y()) + 0.2f);
        }
      }
    }
  }
  // Moving cars on the road, either with the route (right of it) or against it (left).
  Rng rng(hash_combine(params.seed, 0x3C0FFEE));
  const int moving = std::max(1, static_cast<int>(w.road.length() / params.moving_car_spacing_m));
  for (int i = 0; i < moving; ++i) {
    Object o;
    make_car(rng, &o);
    o.kind = "moving_car";
    o.moving = true;
    o.s0 = rng.uniform(0, w.road.length());
    const bool against = rng.chance(0.5);
    o.speed = (against ? -1 : 1) * rng.uniform(5, 12);
    o.lane = against ? 2.0 : -2.0;
    o.id = static_cast<uint32_t>(w.objects.size() + 1);
    w.objects.push_back(std::move(o));
  }
  if (w.objects.size() > 65535)
    return Error{"world: " + std::to_string(w.objects.size()) + " objects exceed the 65535 instance ids of the labels"};
  return w;
}

float signed_distance(const Primitive& p, const Eigen::Vector3f& x) {
  const float c = std::cos(-p.yaw), s = std::sin(-p.yaw);
  const Eigen::Vector3f d = x - p.centre;
  const Eigen::Vector3f q(c * d.x() - s * d.y(), s * d.x() + c * d.y(), d.z());
  switch (p.shape) {
    case Primitive::Shape::kBox: {
      const Eigen::Vector3f e = q.cwiseAbs() - p.half;
      return e.cwiseMax(0.f).norm() + std::min(e.maxCoeff(), 0.f);
    }
    case Primitive::Shape::kCylinder: {
      const Eigen::Vector2f e(q.head<2>().norm() - p.half.x(), std::abs(q.z()) - p.half.z());
      return e.cwiseMax(0.f).norm() + std::min(e.maxCoeff(), 0.f);
    }
    default: {
      // Ellipsoid: distance in the scaled space times the smallest radius (a bound, exact for spheres).
      const float k = q.cwiseQuotient(p.half).norm();
      return (k - 1.f) * p.half.minCoeff();
    }
  }
}

}  // namespace segmap::sim
