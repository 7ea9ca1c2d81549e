#pragma once
// Training-time augmentation (reference §6.2), on points before voxelisation:
// random point removal, plane-slice occlusion, then the runtime's alignment
// and a random turn about z, then the runtime's scaling and voxelisation.
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "segmap/kernels/network_input.hpp"
#include "tools/dataset/dataset.hpp"

namespace segmap::dataset {

struct AugmentParams {
  float rotation_deg = 180.f;      // extra turn uniform in [-r, r] after the alignment
  float remove_random_max = 0.1f;  // drop a uniform fraction in [0, max] of the points
  float remove_plane_max = 0.5f;   // plane slice removing a fraction in (0, max); 0 = off
  float plane_offset_range_m = 8.f;  // offsets tried in [-r, r] (reference: max of scale_x/y/z)
  bool IsValid(std::string* error) const;
};

// The network input of one observation; with `rng` null no augmentation is
// applied (the runtime's preprocessing exactly).
void make_grid(const std::vector<Eigen::Vector3f>& points, const AugmentParams& params, std::mt19937_64* rng,
               std::vector<Eigen::Vector3f>* scratch, kernels::SegmentGrid* out);

// Up to `max_views` observations spread evenly over the dataset (indices, in
// order), and their plain network inputs (no augmentation): what standardises
// a model's descriptor, the same views whether the trainer's export or
// 'segmap model standardize' asks. Views are taken in order from contiguous
// sequences, so a class of several views keeps several of them.
std::vector<size_t> spread_views(const Dataset& d, size_t max_views);
std::vector<kernels::SegmentGrid> spread_grids(const Dataset& d, const std::vector<size_t>& views);
inline constexpr size_t kStandardizationViews = 4096;  // the export's and the CLI's default

// Plane-slice occlusion alone (exposed for tests): removes the points on one
// side of a random plane; the removed fraction is in (0, max_fraction) when
// any plane of the 100 offsets x 20 normals tried achieves it, else nothing is removed.
void remove_plane_slice(std::vector<Eigen::Vector3f>* points, float max_fraction, float offset_range_m,
                        std::mt19937_64& rng);

}  // namespace segmap::dataset
