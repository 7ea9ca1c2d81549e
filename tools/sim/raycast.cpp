#include "tools/sim/raycast.hpp"

#include <algorithm>
#include <cmath>

#include "tools/sim/random.hpp"

namespace segmap::sim {

PrimitiveGrid::PrimitiveGrid(std::vector<Primitive> prims, float cell) : prims_(std::move(prims)), cell_(cell) {
  if (prims_.empty()) return;
  turn_.reserve(prims_.size());
  for (const auto& p : prims_) turn_.emplace_back(std::cos(-p.yaw), std::sin(-p.yaw));
  Eigen::Vector2f lo = Eigen::Vector2f::Constant(INFINITY), hi = -lo;
  for (const auto& p : prims_) {
    const float r = p.bound_radius();
    lo = lo.cwiseMin(p.centre.head<2>() - Eigen::Vector2f::Constant(r));
    hi = hi.cwiseMax(p.centre.head<2>() + Eigen::Vector2f::Constant(r));
  }
  origin_ = lo;
  nx_ = static_cast<int>((hi.x() - lo.x()) / cell_) + 1;
  ny_ = static_cast<int>((hi.y() - lo.y()) / cell_) + 1;
  std::vector<uint32_t> count(static_cast<size_t>(nx_) * ny_ + 1, 0);
  auto range = [&](const Primitive& p, int* x0, int* x1, int* y0, int* y1) {
    const float r = p.bound_radius();
    *x0 = static_cast<int>((p.centre.x() - r - origin_.x()) / cell_);
    *x1 = static_cast<int>((p.centre.x() + r - origin_.x()) / cell_);
    *y0 = static_cast<int>((p.centre.y() - r - origin_.y()) / cell_);
    *y1 = static_cast<int>((p.centre.y() + r - origin_.y()) / cell_);
  };
  for (const auto& p : prims_) {
    int x0, x1, y0, y1;
    range(p, &x0, &x1, &y0, &y1);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) ++count[static_cast<size_t>(y) * nx_ + x + 1];
  }
  for (size_t i = 1; i < count.size(); ++i) count[i] += count[i - 1];
  begin_ = count;
  items_.resize(count.back());
  for (uint32_t i = 0; i < prims_.size(); ++i) {
    int x0, x1, y0, y1;
    range(prims_[i], &x0, &x1, &y0, &y1);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) items_[count[static_cast<size_t>(y) * nx_ + x]++] = i;
  }
}

namespace {

// Ray against the slab |q| <= h on each axis, in the primitive's frame.
bool slab(const Eigen::Vector3f& o, const Eigen::Vector3f& d, const Eigen::Vector3f& h, float* t0, float* t1, int* axis) {
  float lo = -INFINITY, hi = INFINITY;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-12f) {
      if (std::abs(o[a]) > h[a]) return false;
      continue;
    }
    float ta = (-h[a] - o[a]) / d[a], tb = (h[a] - o[a]) / d[a];
    if (ta > tb) std::swap(ta, tb);
    if (ta > lo) { lo = ta; *axis = a; }
    hi = std::min(hi, tb);
  }
  *t0 = lo;
  *t1 = hi;
  return lo <= hi;
}

// `c`, `s`: cos and sin of -p.yaw.
bool intersect_turned(const Primitive& p, float c, float s, const Eigen::Vector3f& o, const Eigen::Vector3f& d,
                      float t_max, uint64_t ray_key, float* t, float* cos_incidence) {
  // Into the primitive's frame (turned by -yaw about z).
  const Eigen::Vector3f rel = o - p.centre;
  const Eigen::Vector3f lo(c * rel.x() - s * rel.y(), s * rel.x() + c * rel.y(), rel.z());
  const Eigen::Vector3f ld(c * d.x() - s * d.y(), s * d.x() + c * d.y(), d.z());
  float t0 = 0, t1 = 0;
  Eigen::Vector3f n = Eigen::Vector3f::UnitZ();
  switch (p.shape) {
    case Primitive::Shape::kBox: {
      int axis = 2;
      if (!slab(lo, ld, p.half, &t0, &t1, &axis)) return false;
      n = Eigen::Vector3f::Zero();
      n[axis] = 1;
      break;
    }
    case Primitive::Shape::kCylinder: {
      const float a = ld.head<2>().squaredNorm();
      const float b = lo.head<2>().dot(ld.head<2>());
      const float cc = lo.head<2>().squaredNorm() - p.half.x() * p.half.x();
      float c0 = -INFINITY, c1 = INFINITY;
      if (a > 1e-12f) {
        const float disc = b * b - a * cc;
        if (disc < 0) return false;
        const float sq = std::sqrt(disc);
        c0 = (-b - sq) / a;
        c1 = (-b + sq) / a;
      } else if (cc > 0) {
        return false;
      }
      float z0 = -INFINITY, z1 = INFINITY;
      if (std::abs(ld.z()) > 1e-12f) {
        z0 = (-p.half.z() - lo.z()) / ld.z();
        z1 = (p.half.z() - lo.z()) / ld.z();
        if (z0 > z1) std::swap(z0, z1);
      } else if (std::abs(lo.z()) > p.half.z()) {
        return false;
      }
      t0 = std::max(c0, z0);
      t1 = std::min(c1, z1);
      if (t0 > t1) return false;
      if (c0 >= z0) {
        const Eigen::Vector3f q = lo + t0 * ld;
        n = Eigen::Vector3f(q.x(), q.y(), 0).normalized();
      }
      break;
    }
    case Primitive::Shape::kEllipsoid: {
      const Eigen::Vector3f so = lo.cwiseQuotient(p.half), sd = ld.cwiseQuotient(p.half);
      const float a = sd.squaredNorm(), b = so.dot(sd), cc = so.squaredNorm() - 1;
      const float disc = b * b - a * cc;
      if (disc < 0) return false;
      const float sq = std::sqrt(disc);
      t0 = (-b - sq) / a;
      t1 = (-b + sq) / a;
      n = (so + t0 * sd).cwiseQuotient(p.half).normalized();
      break;
    }
  }
  if (t0 <= 0 || t0 >= t_max) return false;  // behind, beyond, or the sensor inside it
  if (p.density > 0) {
    // Porous volume: the return happens after an exponentially distributed path inside.
    Rng rng(hash_combine(ray_key, p.instance * 131u + static_cast<uint32_t>(p.shape)));
    const float depth = static_cast<float>(-std::log(1.0 - rng.uniform()) / p.density);
    if (t0 + depth > std::min(t1, t_max)) return false;
    *t = t0 + depth;
    *cos_incidence = 0.5f;
    return true;
  }
  *t = t0;
  *cos_incidence = std::abs(n.dot(ld));
  return true;
}

}  // namespace

bool intersect(const Primitive& p, const Eigen::Vector3f& o, const Eigen::Vector3f& d, float t_max, uint64_t ray_key,
               float* t, float* cos_incidence) {
  return intersect_turned(p, std::cos(-p.yaw), std::sin(-p.yaw), o, d, t_max, ray_key, t, cos_incidence);
}

bool PrimitiveGrid::cast(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float t_max, uint64_t ray_key,
                         std::vector<uint32_t>* stamp, uint32_t ray_id, Hit* hit) const {
  if (prims_.empty()) return false;
  // 2-D DDA over the cells the ray's x-y projection crosses.
  const Eigen::Vector2f p = (o.head<2>() - origin_) / cell_;
  int cx = static_cast<int>(std::floor(p.x())), cy = static_cast<int>(std::floor(p.y()));
  const float dx = d.x(), dy = d.y();
  const int sx = dx > 0 ? 1 : -1, sy = dy > 0 ? 1 : -1;
  const float inv_x = std::abs(dx) > 1e-12f ? cell_ / std::abs(dx) : INFINITY;
  const float inv_y = std::abs(dy) > 1e-12f ? cell_ / std::abs(dy) : INFINITY;
  float next_x = std::abs(dx) > 1e-12f ? ((dx > 0 ? (cx + 1 - p.x()) : (p.x() - cx)) * inv_x) : INFINITY;
  float next_y = std::abs(dy) > 1e-12f ? ((dy > 0 ? (cy + 1 - p.y()) : (p.y() - cy)) * inv_y) : INFINITY;
  float best = t_max;
  bool found = false;
  float t_cell = 0;
  while (t_cell < best) {
    if (cx >= 0 && cy >= 0 && cx < nx_ && cy < ny_) {
      const size_t c = static_cast<size_t>(cy) * nx_ + cx;
      for (uint32_t k = begin_[c]; k < begin_[c + 1]; ++k) {
        const uint32_t i = items_[k];
        if ((*stamp)[i] == ray_id) continue;
        (*stamp)[i] = ray_id;
        float t, cosi;
        if (intersect_turned(prims_[i], turn_[i].x(), turn_[i].y(), o, d, best, ray_key, &t, &cosi)) {
          best = t;
          found = true;
          hit->t = t;
          hit->cos_incidence = cosi;
          hit->semantic = prims_[i].semantic;
          hit->instance = prims_[i].instance;
          hit->reflectivity = prims_[i].reflectivity;
        }
      }
    } else if ((cx < 0 && sx < 0) || (cy < 0 && sy < 0) || (cx >= nx_ && sx > 0) || (cy >= ny_ && sy > 0)) {
      break;  // left the grid for good
    }
    if (next_x < next_y) { t_cell = next_x; next_x += inv_x; cx += sx; }
    else { t_cell = next_y; next_y += inv_y; cy += sy; }
    if (t_cell == INFINITY) break;
  }
  return found;
}

bool intersect_terrain(const Terrain& terrain, const Eigen::Vector3f& o, float ground_at_o, const Eigen::Vector3f& d,
                       float t_max, float* t) {
  if (d.z() > -1e-3f) return false;  // the gentle terrain never rises into a level ray within range
  auto f = [&](float s) {
    const Eigen::Vector3f q = o + s * d;
    return q.z() - terrain.height(q.x(), q.y());
  };
  // Bracket: above ground at the sensor, below at the local plane's crossing (or the range).
  float a = 0, fa = o.z() - ground_at_o;  // f(0)
  if (fa <= 0) return false;
  float b = std::min(t_max, (ground_at_o - 0.5f - o.z()) / d.z());
  float fb = f(b);
  while (fb > 0 && b < t_max) {
    a = b; fa = fb;
    b = std::min(t_max, b * 1.5f + 1.f);
    fb = f(b);
  }
  if (fb > 0) return false;
  // Illinois regula falsi: a few evaluations on a smooth surface.
  int side = 0;
  for (int it = 0; it < 30 && b - a > 1e-3f; ++it) {
    const float c = (a * fb - b * fa) / (fb - fa);
    const float fc = f(c);
    if (fc > 0) {
      a = c; fa = fc;
      if (side == -1) fb *= 0.5f;
      side = -1;
    } else {
      b = c; fb = fc;
      if (side == 1) fa *= 0.5f;
      side = 1;
    }
  }
  *t = b;
  return true;
}

}  // namespace segmap::sim
