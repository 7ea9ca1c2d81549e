#include "core/description/eigen_features.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "core/common/covariance.hpp"

namespace segmap {

const std::array<const char*, kEigenFeatureCount>& eigen_feature_names() {
  static const std::array<const char*, kEigenFeatureCount> names = {
      "linearity", "planarity", "scattering", "omnivariance", "anisotropy", "eigenentropy", "change_of_curvature"};
  return names;
}

EigenFeatures eigen_features(const std::vector<Eigen::Vector3f>& points) {
  EigenFeatures f{};
  if (points.size() < 3) return f;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(mean_covariance(points).covariance, Eigen::EigenvaluesOnly);
  Eigen::Vector3d ev = es.eigenvalues().cwiseMax(0.0);
  const double sum = ev.sum();
  if (!(sum > 0)) return f;
  ev /= sum;
  const double l1 = ev(2), l2 = ev(1), l3 = ev(0);
  auto xlogx = [](double v) { return v > 0 ? v * std::log(v) : 0.0; };
  f[0] = static_cast<float>((l1 - l2) / l1);
  f[1] = static_cast<float>((l2 - l3) / l1);
  f[2] = static_cast<float>(l3 / l1);
  f[3] = static_cast<float>(std::cbrt(l1 * l2 * l3));
  f[4] = static_cast<float>((l1 - l3) / l1);
  f[5] = static_cast<float>(-(xlogx(l1) + xlogx(l2) + xlogx(l3)));
  f[6] = static_cast<float>(l3);
  return f;
}

}  // namespace segmap
