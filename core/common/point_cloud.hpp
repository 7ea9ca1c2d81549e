#pragma once
// Points as a structure of arrays: every stage streams over one or two fields,
// and SoA keeps those streams contiguous.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

namespace segmap {

struct PointCloud {
  std::vector<float> x, y, z, intensity;
  std::vector<uint32_t> label;  // empty, or one SemanticKITTI label per point

  size_t size() const { return x.size(); }
  bool empty() const { return x.empty(); }
  bool has_labels() const { return !label.empty(); }
  void reserve(size_t n) {
    x.reserve(n); y.reserve(n); z.reserve(n); intensity.reserve(n);
  }
  void clear() {
    x.clear(); y.clear(); z.clear(); intensity.clear(); label.clear();
  }
  void push_back(float px, float py, float pz, float pi = 0.f) {
    x.push_back(px); y.push_back(py); z.push_back(pz); intensity.push_back(pi);
  }
  Eigen::Vector3f point(size_t i) const { return {x[i], y[i], z[i]}; }
};

// A robot (sensor) pose with its time stamp in seconds.
struct StampedPose {
  double time = 0.0;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
};

// Applies T to every point in place.
void transform_in_place(PointCloud& cloud, const Eigen::Isometry3d& T);

}  // namespace segmap
