#pragma once
// Per-scan input filter in the sensor frame, as the reference's KITTI chain:
// keep 1 point in `decimation_step`, keep z >= ground_min_z_m (the ground of a
// sensor mounted 1.73 m above the road), keep range <= max_range_m.
#include <string>

#include "core/common/point_cloud.hpp"

namespace segmap {

struct FilterParams {
  bool decimate = true;
  int decimation_step = 9;       // reference FixStepSampling startStep
  bool limit_range = true;
  double max_range_m = 50.0;     // reference MaxDist
  bool remove_ground = true;
  double ground_min_z_m = -1.0;  // reference BoundingBox zMin, sensor frame

  bool IsValid(std::string* error) const;
};

// Appends the kept points of `scan` to `out` (cleared first).
void filter_scan(const PointCloud& scan, const FilterParams& params, PointCloud* out);

}  // namespace segmap
