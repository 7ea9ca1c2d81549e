#include "tools/dataset/augment.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "core/description/preprocess.hpp"

namespace segmap::dataset {

bool AugmentParams::IsValid(std::string* error) const {
  if (!(rotation_deg >= 0.f && rotation_deg <= 180.f)) { *error = "rotation_deg must be in [0, 180]"; return false; }
  if (!(remove_random_max >= 0.f && remove_random_max < 1.f)) { *error = "remove_random_max must be in [0, 1)"; return false; }
  if (!(remove_plane_max >= 0.f && remove_plane_max < 1.f)) { *error = "remove_plane_max must be in [0, 1)"; return false; }
  if (!(plane_offset_range_m > 0.f)) { *error = "plane_offset_range_m must be positive"; return false; }
  return true;
}

void remove_plane_slice(std::vector<Eigen::Vector3f>* points, float max_fraction, float offset_range_m,
                        std::mt19937_64& rng) {
  const size_t n = points->size();
  if (n < 2 || max_fraction <= 0.f) return;
  Eigen::Vector3f mean = Eigen::Vector3f::Zero();
  for (const auto& p : *points) mean += p;
  mean /= static_cast<float>(n);
  std::uniform_real_distribution<float> cube(-0.5f, 0.5f);
  constexpr int kOffsets = 100;
  std::array<int, kOffsets> order;
  std::iota(order.begin(), order.end(), 0);
  std::vector<float> dot(n);
  for (int attempt = 0; attempt < 20; ++attempt) {
    Eigen::Vector3f normal(cube(rng), cube(rng), cube(rng));
    if (normal.norm() < 1e-6f) continue;
    normal.normalize();
    for (size_t i = 0; i < n; ++i) dot[i] = ((*points)[i] - mean).dot(normal);
    std::shuffle(order.begin(), order.end(), rng);
    for (int k : order) {
      const float offset = -offset_range_m + 2.f * offset_range_m * static_cast<float>(k) / (kOffsets - 1);
      size_t kept = 0;
      for (float d : dot) kept += d + offset > 0.f;
      const float removed = 1.f - static_cast<float>(kept) / static_cast<float>(n);
      if (removed > 0.f && removed < max_fraction) {
        size_t w = 0;
        for (size_t i = 0; i < n; ++i)
          if (dot[i] + offset > 0.f) (*points)[w++] = (*points)[i];
        points->resize(w);
        return;
      }
    }
  }
}

void make_grid(const std::vector<Eigen::Vector3f>& points, const AugmentParams& params, std::mt19937_64* rng,
               std::vector<Eigen::Vector3f>* scratch, kernels::SegmentGrid* out) {
  if (rng == nullptr) {
    preprocess_segment(points, out);
    return;
  }
  // 1. Random removal of a uniform fraction of the points.
  std::uniform_real_distribution<float> unit(0.f, 1.f);
  const float drop = unit(*rng) * params.remove_random_max;
  scratch->clear();
  for (const auto& p : points)
    if (unit(*rng) >= drop) scratch->push_back(p);
  if (scratch->size() < 2) *scratch = points;
  // 2. Occlusion by a slicing plane.
  remove_plane_slice(scratch, params.remove_plane_max, params.plane_offset_range_m, *rng);
  // 3-6. Alignment, random turn, scaling, centring, voxels.
  const float turn = (2.f * unit(*rng) - 1.f) * params.rotation_deg * static_cast<float>(M_PI / 180.0);
  preprocess_segment(*scratch, out, turn);
}

std::vector<size_t> spread_views(const Dataset& d, size_t max_views) {
  const size_t n = d.observations.size();
  const size_t count = std::min(n, max_views);
  std::vector<size_t> views(count);
  for (size_t k = 0; k < count; ++k) views[k] = k * n / count;
  return views;
}

std::vector<kernels::SegmentGrid> spread_grids(const Dataset& d, const std::vector<size_t>& views) {
  std::vector<kernels::SegmentGrid> grids(views.size());
  for (size_t k = 0; k < views.size(); ++k) preprocess_segment(d.observations[views[k]].points, &grids[k]);
  return grids;
}

}  // namespace segmap::dataset
