#pragma once
// Building blocks of the world's objects: primitives in an object's frame
// (origin on the ground, x along its yaw, z up) and the box that holds them.
#include <Eigen/Geometry>

#include "tools/sim/world.hpp"

namespace segmap::sim {

inline Primitive box(const Eigen::Vector3f& c, const Eigen::Vector3f& half, uint16_t sem, float refl, float yaw = 0) {
  Primitive p;
  p.shape = Primitive::Shape::kBox;
  p.centre = c; p.half = half; p.semantic = sem; p.reflectivity = refl; p.yaw = yaw;
  return p;
}
inline Primitive cylinder(const Eigen::Vector3f& c, float r, float half_h, uint16_t sem, float refl) {
  Primitive p;
  p.shape = Primitive::Shape::kCylinder;
  p.centre = c; p.half = Eigen::Vector3f(r, r, half_h); p.semantic = sem; p.reflectivity = refl;
  return p;
}
inline Primitive ellipsoid(const Eigen::Vector3f& c, const Eigen::Vector3f& radii, uint16_t sem, float refl,
                           float density) {
  Primitive p;
  p.shape = Primitive::Shape::kEllipsoid;
  p.centre = c; p.half = radii; p.semantic = sem; p.reflectivity = refl; p.density = density;
  return p;
}

// The object's box: the axis-aligned bounds of its parts in its own frame
// (a part's yaw is ignored: every part here is turned by 0 or a right angle).
inline void fit_box(Object* o) {
  Eigen::AlignedBox3f b;
  b.setEmpty();
  for (const auto& p : o->parts) { b.extend(p.centre - p.half); b.extend(p.centre + p.half); }
  o->box_centre = b.center();
  o->box_half = b.sizes() / 2;
}

}  // namespace segmap::sim
