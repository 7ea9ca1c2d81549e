#pragma once
// Eigenvalue-based shape features (Weinmann et al. 2014), the baseline
// descriptor before a trained network exists. With the covariance eigenvalues
// sorted l1 >= l2 >= l3 and normalised to sum 1 (textbook definitions, not the
// reference's ascending-order variant, see docs/frontend.md):
//   linearity     (l1 - l2) / l1        planarity   (l2 - l3) / l1
//   scattering    l3 / l1               omnivariance (l1 l2 l3)^(1/3)
//   anisotropy    (l1 - l3) / l1        eigenentropy -sum(li ln li)
//   change of curvature l3 / (l1 + l2 + l3)
// All lie in [0, 1] except eigenentropy, in [0, ln 3].
#include <array>
#include <vector>

#include <Eigen/Core>

namespace segmap {

inline constexpr int kEigenFeatureCount = 7;
using EigenFeatures = std::array<float, kEigenFeatureCount>;

EigenFeatures eigen_features(const std::vector<Eigen::Vector3f>& points);
const std::array<const char*, kEigenFeatureCount>& eigen_feature_names();

}  // namespace segmap
