#include "core/recognition/refine.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>

namespace segmap {
namespace {

// Target points hashed into cubes of the correspondence distance: the points
// sorted by cube (in their order within one), and an open-addressing table
// from cube to its run of points. A source point looks in its cube and the 26
// around it, nearest first found wins, as a plain hash of cubes would do.
struct Grid {
  double cell = 0;
  std::vector<Eigen::Vector3d> points;  // by cube
  struct Slot {
    uint64_t key = kEmpty;
    uint32_t begin = 0, end = 0;
  };
  static constexpr uint64_t kEmpty = ~0ull;
  std::vector<Slot> slots;
  uint64_t mask = 0;

  static uint64_t key(int x, int y, int z) {
    return (static_cast<uint64_t>(static_cast<uint32_t>(x) & 0x1FFFFF) << 42) |
           (static_cast<uint64_t>(static_cast<uint32_t>(y) & 0x1FFFFF) << 21) | (static_cast<uint32_t>(z) & 0x1FFFFF);
  }
  int shift = 60;  // 64 - log2(slots): Fibonacci hashing, the product's top bits (x lives in the key's)
  uint64_t slot_of(uint64_t k) const { return (k * 0x9E3779B97F4A7C15ull) >> shift; }
  Eigen::Vector3i at(const Eigen::Vector3d& p) const { return (p / cell).array().floor().cast<int>(); }

  Grid(const std::vector<Eigen::Vector3f>& target, double cell_size) : cell(cell_size) {
    const size_t n = target.size();
    std::vector<uint64_t> keys(n);
    std::vector<Eigen::Vector3d> td(n);
    for (size_t i = 0; i < n; ++i) {
      td[i] = target[i].cast<double>();
      const Eigen::Vector3i c = at(td[i]);
      keys[i] = key(c.x(), c.y(), c.z());
    }
    std::vector<int> order(n);
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return keys[static_cast<size_t>(a)] < keys[static_cast<size_t>(b)]; });
    points.resize(n);
    size_t cubes = 0;
    for (size_t k = 0; k < n; ++k) {
      points[k] = td[static_cast<size_t>(order[k])];
      cubes += k == 0 || keys[static_cast<size_t>(order[k])] != keys[static_cast<size_t>(order[k - 1])];
    }
    size_t size = 16;
    while (size < 2 * cubes) size *= 2, --shift;
    slots.assign(size, Slot{});
    mask = size - 1;
    for (size_t k = 0; k < n;) {
      const uint64_t kk = keys[static_cast<size_t>(order[k])];
      size_t e = k + 1;
      while (e < n && keys[static_cast<size_t>(order[e])] == kk) ++e;
      uint64_t s = slot_of(kk);
      while (slots[s].key != kEmpty) s = (s + 1) & mask;
      slots[s] = {kk, static_cast<uint32_t>(k), static_cast<uint32_t>(e)};
      k = e;
    }
  }
  const Slot* find(uint64_t k) const {
    for (uint64_t s = slot_of(k);; s = (s + 1) & mask) {
      if (slots[s].key == k) return &slots[s];
      if (slots[s].key == kEmpty) return nullptr;
    }
  }
};

}  // namespace

IcpResult refine_icp(const std::vector<Eigen::Vector3f>& source, const std::vector<Eigen::Vector3f>& target,
                     const Eigen::Isometry3d& initial, double max_distance, int iterations) {
  IcpResult r;
  r.transform = initial;
  if (source.size() < 10 || target.size() < 10) return r;
  const Grid g(target, max_distance);
  const double d2max = max_distance * max_distance;
  std::vector<Eigen::Vector3d> src(source.size());
  for (size_t i = 0; i < source.size(); ++i) src[i] = source[i].cast<double>();
  Eigen::Matrix3Xd a(3, source.size()), b(3, source.size());
  size_t inliers = 0;
  for (int it = 0; it < iterations; ++it) {
    inliers = 0;
    for (const auto& s : src) {
      const Eigen::Vector3d p = r.transform * s;
      const Eigen::Vector3i c = g.at(p);
      double best = d2max;
      int best_k = -1;
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) {
            const Grid::Slot* cube = g.find(Grid::key(c.x() + dx, c.y() + dy, c.z() + dz));
            if (cube == nullptr) continue;
            for (uint32_t k = cube->begin; k < cube->end; ++k) {
              const double d = (g.points[k] - p).squaredNorm();
              if (d < best) { best = d; best_k = static_cast<int>(k); }
            }
          }
      if (best_k < 0) continue;
      a.col(static_cast<Eigen::Index>(inliers)) = s;
      b.col(static_cast<Eigen::Index>(inliers)) = g.points[static_cast<size_t>(best_k)];
      ++inliers;
    }
    if (inliers < 10) return r;
    Eigen::Isometry3d next = Eigen::Isometry3d::Identity();
    next.matrix() = Eigen::umeyama(a.leftCols(static_cast<Eigen::Index>(inliers)), b.leftCols(static_cast<Eigen::Index>(inliers)), false);
    const double step = (next.translation() - r.transform.translation()).norm() +
                        Eigen::AngleAxisd(next.linear() * r.transform.linear().transpose()).angle() * 10.0;
    r.transform = next;
    if (step < 1e-4) {
      r.converged = true;
      break;
    }
  }
  r.inlier_fraction = static_cast<double>(inliers) / static_cast<double>(source.size());
  return r;
}

}  // namespace segmap
