#include "tools/sim/street.hpp"

#include <algorithm>
#include <cmath>

#include "tools/sim/shapes.hpp"

namespace segmap::sim {
namespace {

float u(Rng& rng, double lo, double hi) { return static_cast<float>(rng.uniform(lo, hi)); }

// Three draws in x, y, z order (a constructor's arguments have no order of evaluation).
Eigen::Vector3f draw(Rng& rng, double xy_lo, double xy_hi, double z_lo, double z_hi) {
  const float x = u(rng, xy_lo, xy_hi);
  const float y = u(rng, xy_lo, xy_hi);
  const float z = u(rng, z_lo, z_hi);
  return {x, y, z};
}

// A bush of these radii, its base on the ground.
void make_bush(const Eigen::Vector3f& r, Object* o) {
  o->parts.push_back(ellipsoid({0, 0, r.z() * 0.8f}, r, kVegetation, 0.3f, 3.0f));
  o->semantic = kVegetation;
  o->kind = "bush";
  fit_box(o);
}

Primitive porous_box(const Eigen::Vector3f& c, const Eigen::Vector3f& half, uint16_t sem, float refl,
                     float density) {
  Primitive p = box(c, half, sem, refl);
  p.density = density;
  return p;
}

constexpr float kGlass = 0.f;  // reflectivity of glass: no return

void make_lorry(Rng& rng, Object* o) {
  const float L = u(rng, 7.0, 10.0), W = u(rng, 2.35, 2.55), refl = u(rng, 0.2, 0.8);
  auto& p = o->parts;
  p.push_back(box({L / 2 - 1.1f, 0, 1.75f}, {1.1f, W / 2, 1.25f}, kTruck, refl));               // cab
  p.push_back(box({L / 2 + 0.0f, 0, 2.35f}, {0.03f, W / 2 - 0.15f, 0.45f}, kTruck, kGlass));     // windscreen
  const float cargo_len = L - 2.35f, cargo_h = u(rng, 1.3, 1.7);
  p.push_back(box({-L / 2 + cargo_len / 2, 0, 1.0f + cargo_h}, {cargo_len / 2, W / 2 + 0.02f, cargo_h}, kTruck,
                  u(rng, 0.3, 0.8)));
  for (float x : {L / 2 - 1.3f, -L / 2 + 1.6f, -L / 2 + 2.7f})
    for (float y : {-W / 2 + 0.15f, W / 2 - 0.15f}) p.push_back(box({x, y, 0.5f}, {0.5f, 0.13f, 0.5f}, kTruck, 0.08f));
  o->semantic = kTruck;
}

}  // namespace

void make_street_vehicle(Rng& rng, Object* o) {
  const double k = rng.uniform();
  if (k < 0.06) { make_lorry(rng, o); fit_box(o); return; }
  enum { kSaloon, kHatchback, kEstate, kSuv, kVan } type =
      k < 0.38 ? kSaloon : k < 0.58 ? kHatchback : k < 0.72 ? kEstate : k < 0.88 ? kSuv : kVan;
  const float L = type == kHatchback ? u(rng, 3.6, 4.2) : type == kVan ? u(rng, 4.7, 5.4) : u(rng, 4.3, 4.9);
  const float W = type == kVan ? u(rng, 1.9, 2.05) : u(rng, 1.72, 1.95);
  // Dark paint returns little: reflectivity as low as 0.05.
  const float refl = u(rng, 0.05, 0.8);
  const float clearance = type == kSuv || type == kVan ? 0.26f : 0.17f;
  const float body_h = type == kVan ? u(rng, 0.8, 0.95) : type == kSuv ? 0.42f : u(rng, 0.3, 0.36);  // half
  auto& p = o->parts;
  const float axle = L / 2 - std::min(0.8f, 0.18f * L);
  for (float x : {axle, -axle})
    for (float y : {-W / 2 + 0.12f, W / 2 - 0.12f}) p.push_back(box({x, y, 0.31f}, {0.31f, 0.11f, 0.31f}, kCar, 0.08f));
  const float top = clearance + 2 * body_h;
  if (type == kVan) {
    p.push_back(box({0.3f, 0, clearance + body_h}, {L / 2 - 0.3f, W / 2, body_h}, kCar, refl));
    p.push_back(box({-L / 2 + 0.3f, 0, clearance + 0.45f}, {0.3f, W / 2, 0.45f}, kCar, refl));  // bonnet
    // Windscreen and the cab's side windows.
    p.push_back(box({L / 2 - 0.3f + 0.0f, 0, top - 0.35f}, {0.03f, W / 2 - 0.12f, 0.3f}, kCar, kGlass));
    for (float y : {-W / 2, W / 2}) p.push_back(box({L / 2 - 0.85f, y, top - 0.35f}, {0.45f, 0.03f, 0.28f}, kCar, kGlass));
  } else {
    p.push_back(box({0, 0, clearance + body_h}, {L / 2, W / 2, body_h}, kCar, refl));
    // The cabin: glass all round (no returns, as real windows give few) under a roof that returns.
    const float cabin_half = type == kSaloon ? 0.25f * L : type == kHatchback ? 0.31f * L : 0.34f * L;
    const float cabin_x = type == kSaloon ? -0.05f * L : type == kHatchback ? -0.5f * L + cabin_half + 0.1f
                                                                             : -0.5f * L + cabin_half + 0.05f;
    const float cabin_h = type == kSuv ? u(rng, 0.27, 0.33) : u(rng, 0.21, 0.27);  // half
    p.push_back(box({cabin_x, 0, top + cabin_h}, {cabin_half, W / 2 - 0.1f, cabin_h}, kCar, kGlass));
    p.push_back(box({cabin_x, 0, top + 2 * cabin_h + 0.03f}, {cabin_half - 0.12f, W / 2 - 0.13f, 0.03f}, kCar, refl));
    for (float y : {-W / 2 - 0.1f, W / 2 + 0.1f})  // mirrors
      p.push_back(box({cabin_x + cabin_half - 0.05f, y, top + 0.12f}, {0.06f, 0.1f, 0.07f}, kCar, refl));
  }
  o->semantic = kCar;
  fit_box(o);
}

void make_street_tree(Rng& rng, Object* o) {
  const float trunk_h = u(rng, 1.6, 3.8), r = u(rng, 0.1, 0.35);
  const float R = u(rng, 1.2, 3.6), H = u(rng, 1.8, 5.5);  // crown radius and height
  const float density = u(rng, 1.0, 3.0);
  auto& p = o->parts;
  if (rng.chance(0.2)) {  // a conifer: tiers narrowing to the top
    const float base = 0.6f * trunk_h;
    for (int i = 0; i < 4; ++i) {
      const float ri = R * (1.f - 0.22f * i);
      p.push_back(ellipsoid({0, 0, base + H * (0.15f + 0.22f * i)}, {ri, ri, H / 5}, kVegetation, 0.3f, density));
    }
    p.push_back(cylinder({0, 0, (base + 0.8f * H) / 2}, r, (base + 0.8f * H) / 2, kTrunk, 0.4f));
  } else {  // a broadleaf crown of lobes, lopsided as real ones are
    const int lobes = 3 + static_cast<int>(rng.uniform() * 5);
    for (int i = 0; i < lobes; ++i) {
      const Eigen::Vector3f c = draw(rng, -0.5, 0.5, 0.25, 0.75).cwiseProduct(Eigen::Vector3f(R, R, H)) +
                                Eigen::Vector3f(0, 0, trunk_h);
      const Eigen::Vector3f radii = draw(rng, 0.45, 0.75, 0.3, 0.5).cwiseProduct(Eigen::Vector3f(R, R, H));
      p.push_back(ellipsoid(c, radii, kVegetation, 0.3f, density * u(rng, 0.7, 1.3)));
    }
    p.push_back(cylinder({0, 0, (trunk_h + 0.4f * H) / 2}, r, (trunk_h + 0.4f * H) / 2, kTrunk, 0.4f));
  }
  o->semantic = kVegetation;
  fit_box(o);
}

void make_hedge(Rng& rng, float length, Object* o) {
  const float h = u(rng, 0.7, 2.0), thick = u(rng, 0.5, 1.2), density = u(rng, 3.0, 8.0);
  // Stretches of 1.5-3 m, each of its own height and depth: a clipped hedge is not a box.
  for (float x = -length / 2; x < length / 2 - 0.3f;) {
    const float w = std::min(u(rng, 1.5, 3.0), length / 2 - x);
    const float hh = h * u(rng, 0.85, 1.1), tt = thick * u(rng, 0.85, 1.15);
    o->parts.push_back(porous_box({x + w / 2, 0, hh / 2}, {w / 2 + 0.05f, tt / 2, hh / 2}, kVegetation, 0.3f, density));
    x += w;
  }
  o->semantic = kVegetation;
  o->kind = "hedge";
  fit_box(o);
}

void make_person(Rng& rng, Object* o) {
  const float h = u(rng, 1.5, 1.95), refl = u(rng, 0.15, 0.6);
  const float leg = 0.47f * h, stance = u(rng, 0.06, 0.14);
  auto& p = o->parts;
  for (float y : {-stance, stance}) p.push_back(cylinder({0, y, leg / 2}, 0.07f, leg / 2, kPerson, refl));
  p.push_back(box({0, 0, leg + 0.17f * h}, {0.12f, 0.2f, 0.17f * h}, kPerson, refl));
  for (float y : {-0.26f, 0.26f}) p.push_back(cylinder({0, y, leg + 0.17f * h}, 0.05f, 0.15f * h, kPerson, refl));
  p.push_back(ellipsoid({0, 0, h - 0.115f}, {0.1f, 0.085f, 0.115f}, kPerson, 0.3f, 0.f));
  o->semantic = kPerson;
  o->kind = "person";
  fit_box(o);
}

void make_bicycle(Rng& rng, Object* o) {
  const float refl = u(rng, 0.2, 0.7);
  auto& p = o->parts;
  for (float x : {-0.52f, 0.52f}) p.push_back(box({x, 0, 0.34f}, {0.33f, 0.02f, 0.33f}, kBicycle, 0.15f));
  p.push_back(box({0, 0, 0.62f}, {0.45f, 0.02f, 0.03f}, kBicycle, refl));
  p.push_back(box({0.08f, 0, 0.48f}, {0.05f, 0.02f, 0.16f}, kBicycle, refl));
  p.push_back(box({-0.25f, 0, 0.9f}, {0.12f, 0.05f, 0.03f}, kBicycle, 0.1f));
  p.push_back(box({0.45f, 0, 1.0f}, {0.03f, 0.28f, 0.02f}, kBicycle, refl));
  o->semantic = kBicycle;
  o->kind = "bicycle";
  fit_box(o);
}

void make_street_building(Rng& rng, const Eigen::Vector2f& size, Object* o) {
  // x along the road, -y towards it. Each section of the facade has its own
  // setback and height, rows of glass panes (no returns) with a ledge under
  // each row, balconies and a cornice; some ground floors are shop windows.
  const float L = size.x(), D = size.y();
  const float H = u(rng, 4, 25), storey = u(rng, 2.8, 3.5);
  const int sections = 2 + static_cast<int>(rng.uniform() * 3);
  const float refl = u(rng, 0.25, 0.7);
  const bool shops = rng.chance(0.35);
  const float pitch = u(rng, 2.2, 3.6);
  const float win_w = std::min(u(rng, 0.8, 1.6), pitch - 0.5f), win_h = u(rng, 1.1, 1.8);
  auto& p = o->parts;
  for (int s = 0; s < sections; ++s) {
    const float x0 = -L / 2 + L * s / sections, x1 = -L / 2 + L * (s + 1) / sections, width = x1 - x0;
    const float mid = (x0 + x1) / 2;
    const float setback = u(rng, 0, 1.2);
    const float h = s == 0 ? H : std::clamp(H + u(rng, -3, 3), 4.f, 25.f);
    const float front = setback - D / 2;  // the facade's y
    p.push_back(box({mid, setback / 2, h / 2}, {width / 2, (D - setback) / 2, h / 2}, kBuilding, refl));
    const int windows = std::max(0, static_cast<int>((width - 0.8f) / pitch));
    for (float z = 0; z + storey <= h + 0.01f; z += storey) {
      if (z == 0 && shops) {
        p.push_back(box({mid, front - 0.03f, 1.5f}, {0.4f * width, 0.03f, 1.2f}, kBuilding, kGlass));
        continue;
      }
      if (z == 0 && rng.chance(0.5)) continue;  // a plain ground floor
      for (int i = 0; i < windows; ++i) {
        const float x = mid + (static_cast<float>(i) - 0.5f * static_cast<float>(windows - 1)) * pitch;
        p.push_back(box({x, front - 0.03f, z + 0.9f + win_h / 2}, {win_w / 2, 0.03f, win_h / 2}, kBuilding, kGlass));
      }
      if (windows > 0 && rng.chance(0.6))
        p.push_back(box({mid, front - 0.07f, z + 0.85f}, {width / 2, 0.07f, 0.05f}, kBuilding, refl));
      if (z > 0 && rng.chance(0.3)) {
        const float w = std::min(u(rng, 1.8, 3.0), width * 0.8f);
        p.push_back(box({mid, front - 0.5f, z + 0.55f}, {w / 2, 0.5f, 0.55f}, kBuilding, refl));
      }
    }
    if (rng.chance(0.7)) p.push_back(box({mid, front - 0.15f, h - 0.2f}, {width / 2, 0.15f, 0.2f}, kBuilding, refl));
  }
  if (rng.chance(0.35)) {  // L shape: a wing behind one end
    const float wl = u(rng, 4, L * 0.5), wd = u(rng, 4, 10);
    p.push_back(box({L / 2 - wl / 2, D / 2 + wd / 2, H / 2}, {wl / 2, wd / 2, H / 2}, kBuilding, refl));
  }
  o->semantic = kBuilding;
  fit_box(o);
}

void place_street_candidate(Placer& placer, Rng& rng, const Eigen::Vector2d& p, const Road::Nearest& near,
                            double t_end) {
  const WorldParams& params = placer.world().params;
  const double d = near.distance, road = params.road_half_width_m, walk_end = road + params.sidewalk_width_m;
  const Eigen::Vector2d normal = near.side * Eigen::Vector2d(-near.direction.y(), near.direction.x());
  const float road_yaw = static_cast<float>(std::atan2(near.direction.y(), near.direction.x()));
  // An object turned so that its -y faces the road (lamps reach over it).
  const float facing_yaw = static_cast<float>(std::atan2(normal.y(), normal.x()) - M_PI / 2);
  const double kind = rng.uniform();
  Object o;
  // Gone at a random time of the route: people walk on, bicycles are ridden away.
  auto leaves = [&](Object* x) {
    x->changes = true;
    x->removed = true;
    x->change_time = rng.uniform(0, std::max(1.0, t_end));
  };
  if (d >= 3.4 && d < road) {  // the parking lane
    if (kind >= params.parked_car_probability) return;
    make_street_vehicle(rng, &o);
    park(placer, rng, o, near, t_end);
  } else if (d >= road + 0.3 && d < walk_end - 0.2) {  // the sidewalk
    if (kind < 0.28) {
      make_street_tree(rng, &o);
      o.kind = "tree";
      placer.add_here(o, p, 0.f, o.box_half.x() * 0.6f + 0.3f);
    } else if (kind < 0.42) {
      const float h = u(rng, 4, 9), r = u(rng, 0.08, 0.15);
      o.parts.push_back(cylinder({0, 0, h / 2}, r, h / 2, kPole, 0.6f));
      o.kind = "pole";
      if (rng.chance(0.5)) {  // a street lamp: an arm over the road and its head
        o.parts.push_back(box({0, -0.8f, h - 0.1f}, {0.05f, 0.8f, 0.05f}, kPole, 0.6f));
        o.parts.push_back(box({0, -1.5f, h - 0.22f}, {0.15f, 0.28f, 0.08f}, kPole, 0.5f));
        o.kind = "lamp";
      }
      o.semantic = kPole;
      fit_box(&o);
      placer.add_here(o, p, facing_yaw, 0.6f);
    } else if (kind < 0.52) {
      const float h = u(rng, 2.2, 3.0);
      o.parts.push_back(cylinder({0, 0, h / 2}, 0.05f, h / 2, kPole, 0.6f));
      o.parts.push_back(box({0, 0, h + 0.3f}, {0.3f, 0.03f, 0.3f}, kTrafficSign, 0.95f));
      o.semantic = kTrafficSign; o.kind = "sign";
      fit_box(&o);
      placer.add_here(o, p, road_yaw, 0.7f);
    } else if (kind < 0.58) {
      o.parts.push_back(box({0, 0, 0.5f}, {0.3f, 0.3f, 0.5f}, kOther, 0.4f));
      o.semantic = kOther; o.kind = "bin";
      fit_box(&o);
      placer.add_here(o, p, road_yaw, 0.6f);
    } else if (kind < 0.70) {
      const Eigen::Vector3f r = draw(rng, 0.5, 1.1, 0.4, 0.9);
      make_bush(r, &o);
      placer.add_here(o, p, 0.f, std::max(r.x(), r.y()) + 0.2f);
    } else if (kind < 0.85) {
      make_person(rng, &o);
      leaves(&o);
      placer.add_here(o, p, static_cast<float>(rng.uniform(-M_PI, M_PI)), 0.4f);
    } else {
      make_bicycle(rng, &o);
      if (rng.chance(0.5)) leaves(&o);
      placer.add_here(o, p, rng.chance(0.5) ? road_yaw : facing_yaw + static_cast<float>(M_PI / 2), 0.9f);
    }
  } else if (d >= walk_end && d < walk_end + 1.0) {  // the sidewalk's back edge
    if (kind < 0.35) {  // a hedge along it, against whatever stands behind
      make_hedge(rng, u(rng, 3, 14), &o);
      const Eigen::Vector2d at = near.foot + normal * (walk_end + 0.05 + o.box_half.y());
      placer.add_touching(o, placer.stand(at, road_yaw));
    } else if (kind < 0.5) {
      const float len = u(rng, 4, 12), h = u(rng, 0.5, 1.3);
      o.parts.push_back(box({0, 0, h / 2}, {len / 2, 0.12f, h / 2}, kFence, 0.35f));
      o.semantic = kFence; o.kind = "wall";
      fit_box(&o);
      const Eigen::Vector2d at = near.foot + normal * (walk_end + 0.2);
      placer.add(o, placer.stand(at, road_yaw), at.cast<float>(), len / 2);
    }
  } else if (d >= walk_end + 1.0 && d < params.content_radius_m) {
    if (kind < 0.5) {
      Frontage front;
      if (!place_building(placer, rng, near, make_street_building, &front)) return;
      if (!rng.chance(0.6)) return;
      // Planting against the facade: a hedge or a few bushes.
      if (rng.chance(0.5)) {
        Object hedge;
        make_hedge(rng, std::min(front.length * 0.8f, u(rng, 3, 12)), &hedge);
        const Eigen::Vector2d at = front.middle + front.along * rng.uniform(-0.2, 0.2) * front.length -
                                   front.normal * (hedge.box_half.y() + 0.05);
        placer.add_touching(hedge, placer.stand(at, static_cast<float>(std::atan2(front.along.y(), front.along.x()))));
      } else {
        const int bushes = 1 + static_cast<int>(rng.uniform() * 3);
        for (int i = 0; i < bushes; ++i) {
          Object bush;
          const Eigen::Vector3f r = draw(rng, 0.5, 1.3, 0.4, 1.1);
          make_bush(r, &bush);
          const Eigen::Vector2d at = front.middle + front.along * rng.uniform(-0.45, 0.45) * front.length -
                                     front.normal * (0.6 * r.y());
          placer.add_touching(bush, placer.stand(at, 0.f));
        }
      }
    } else if (kind < 0.62) {
      make_street_tree(rng, &o);
      o.kind = "tree";
      placer.add_here(o, p, 0.f, o.box_half.x() + 0.3f);
    } else if (kind < 0.74) {
      const float len = u(rng, 6, 15), h = u(rng, 1.0, 2.2);
      const float thick = rng.chance(0.5) ? 0.06f : 0.3f;
      o.parts.push_back(box({0, 0, h / 2}, {len / 2, thick / 2, h / 2}, kFence, thick < 0.1f ? 0.5f : 0.35f));
      o.semantic = kFence; o.kind = thick < 0.1f ? "fence" : "wall";
      fit_box(&o);
      if (!placer.add_here(o, p, road_yaw, len / 2 + 0.3f) || !rng.chance(0.4)) return;
      Object hedge;  // planting along the fence, on the road's side
      make_hedge(rng, len * u(rng, 0.5, 1.0), &hedge);
      const Eigen::Vector2d at = p - normal * (thick / 2 + hedge.box_half.y() + 0.02);
      placer.add_touching(hedge, placer.stand(at, road_yaw));
    } else if (kind < 0.84) {
      const Eigen::Vector3f r = draw(rng, 0.6, 1.5, 0.5, 1.2);
      make_bush(r, &o);
      placer.add_here(o, p, 0.f, std::max(r.x(), r.y()) + 0.2f);
    }
  }
}

}  // namespace segmap::sim
