#include "core/odometry/drift.hpp"

#include <algorithm>
#include <cmath>

namespace segmap {

RelativeDrift relative_drift(const std::vector<Eigen::Isometry3d>& truth, const std::vector<Eigen::Isometry3d>& estimate,
                             double length_m, size_t step) {
  RelativeDrift d;
  const size_t n = std::min(truth.size(), estimate.size());
  std::vector<double> travelled(n, 0.0);
  for (size_t i = 1; i < n; ++i)
    travelled[i] = travelled[i - 1] + (truth[i].translation() - truth[i - 1].translation()).norm();
  for (size_t i = 0; i < n; i += step) {
    const auto it = std::lower_bound(travelled.begin() + i, travelled.end(), travelled[i] + length_m);
    if (it == travelled.end()) break;
    const size_t j = static_cast<size_t>(it - travelled.begin());
    const Eigen::Isometry3d dt = truth[i].inverse() * truth[j];
    const Eigen::Isometry3d de = estimate[i].inverse() * estimate[j];
    const Eigen::Isometry3d err = dt.inverse() * de;
    d.translation += err.translation().norm() / length_m;
    d.rotation_deg_per_m += Eigen::AngleAxisd(err.linear()).angle() * 180.0 / M_PI / length_m;
    ++d.segments;
  }
  if (d.segments > 0) {
    d.translation /= double(d.segments);
    d.rotation_deg_per_m /= double(d.segments);
  }
  return d;
}

}  // namespace segmap
