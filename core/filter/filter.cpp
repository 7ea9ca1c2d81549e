#include "core/filter/filter.hpp"

#include <cmath>

namespace segmap {

bool FilterParams::IsValid(std::string* error) const {
  if (decimation_step < 1) { *error = "filter.decimation_step: must be >= 1"; return false; }
  if (!(max_range_m > 0)) { *error = "filter.max_range_m: must be > 0"; return false; }
  return true;
}

void filter_scan(const PointCloud& scan, const FilterParams& p, PointCloud* out) {
  out->clear();
  const size_t step = p.decimate ? static_cast<size_t>(p.decimation_step) : 1;
  out->reserve(scan.size() / step + 1);
  const float zmin = static_cast<float>(p.ground_min_z_m);
  const float r2 = static_cast<float>(p.max_range_m * p.max_range_m);
  const bool labels = scan.has_labels();
  for (size_t i = 0; i < scan.size(); i += step) {
    const float x = scan.x[i], y = scan.y[i], z = scan.z[i];
    // NaN/inf returns (dropouts of some drivers, damaged input) never reach the voxel grid.
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) continue;
    if (p.remove_ground && z < zmin) continue;
    if (p.limit_range && x * x + y * y + z * z > r2) continue;
    out->push_back(x, y, z, scan.intensity[i]);
    if (labels) out->label.push_back(scan.label[i]);
  }
}

}  // namespace segmap
