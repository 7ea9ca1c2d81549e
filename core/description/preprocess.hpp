#pragma once
// Network preprocessing of one segment view (reference §6.1, the C++ runtime
// rules): 2-D PCA alignment about the world z axis, direction disambiguation
// (at least half of the points in the lower half of the box along y), 'fit'
// scaling with a minimum voxel side of 0.1 m, mean centring, binary
// occupancy. The alignment is kept so that a decoded grid can be mapped back.
#include <vector>

#include <Eigen/Core>

#include "segmap/kernels/network_input.hpp"

namespace segmap {

struct Alignment {
  float angle = 0.f;                                     // rotation about world z applied to the points
  Eigen::Vector3f min_corner = Eigen::Vector3f::Zero();  // of the rotated points
  Eigen::Vector3f scale = Eigen::Vector3f::Zero();       // raw extents (the network's scale input)
  Eigen::Vector3f fit = Eigen::Vector3f::Zero();         // thresholded extents used for scaling
  Eigen::Vector3f centre_shift = Eigen::Vector3f::Zero();  // (N-1)/2 - mean of the scaled points
};

// Angle (radians) of the major axis of the x-y covariance, in (-pi, pi].
float principal_angle_xy(const std::vector<Eigen::Vector3f>& points);

// Fills `grid` (occupancy, scale, occupied) and returns the alignment used.
// `extra_rotation` (radians, about z, after the alignment) is the training
// augmentation's random turn (reference §6.2); the runtime passes 0.
Alignment preprocess_segment(const std::vector<Eigen::Vector3f>& points, kernels::SegmentGrid* grid,
                             float extra_rotation = 0.f);

// Maps a voxel index (x, y, z) of the grid back to the world frame (centre of the voxel).
Eigen::Vector3f voxel_to_world(const Alignment& a, int x, int y, int z);

// The reconstruction of a segment (reference §11.1): every voxel whose decoded
// occupancy probability is >= threshold (reference: 0.75), back in the world frame.
void decoded_points(const Alignment& a, const float* probabilities, float threshold, std::vector<Eigen::Vector3f>* out);

}  // namespace segmap
